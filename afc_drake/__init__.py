"""afc_drake: adaptive LuGre friction compensation for humanoids without joint-torque sensors.

A Drake implementation of the system of "Adaptive Friction Compensation for Humanoid Robots
without Joint-Torque Sensors" (Fig. 2): each block is a `LeafSystem`, wired around a
`MultibodyPlant` humanoid, and the same controller diagram faces the simulator or a robot over LCM.
"""

__version__ = "0.1.0"
