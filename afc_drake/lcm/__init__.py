"""The robot reached over LCM: the controller-side interface, the simulated robot, the message types.

This file imports nothing: every module is imported by its full name."""
