# Plant check: the 3-DoF arm under gravity compensation plus a constant extra torque at the
# elbow. Below the elbow's stiction torque (2.6 N m) the arm stays put; raise
# controller.extra_torque_nm.arm_joint_3 above it and the arm moves.
name: arm_hold_check
duration: 2.0
plant:
  robot: arm3dof
  initial:
    joint_positions_rad: {arm_joint_1: 0.0, arm_joint_2: -0.6, arm_joint_3: 1.2}
controller:
  kind: gravity_hold
  rate_hz: 1000.0
  extra_torque_nm: {arm_joint_3: 2.0}
