"""The friction-affected plant of Fig. 2: the simulated station (MultibodyPlant, LuGre joint friction, drives, encoders, IMU).

This file imports nothing: every module is imported by its full name."""
