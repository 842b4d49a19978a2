"""Walking and recovery steps: footstep plan, contact schedule, swing foot."""
