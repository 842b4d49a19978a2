"""The controller's rigid-body model: its plant, and the CoM kinematics block of Fig. 2."""
