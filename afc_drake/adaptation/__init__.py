"""Online model adaptation: the upper body's mass and CoM."""
