# Drives of the REEM-C-class humanoid: the simulated robot's truth.
# torque_per_amp_nm: joint N m per motor A (REEM-C's nominal factors, the inverse of its
#   'motor_torque_constant' in PAL's public REEM-C description). The controller and the LCM bridge use these.
# friction: LuGre parameters, Eq. (8). No identified REEM-C friction exists; these are chosen in
#   the ranges typical of harmonic-drive joints of this size (Coulomb 2-8 N m, larger at hip yaw and knee; stiction ~1.25x
#   Coulomb; pre-sliding deflection alpha_0/sigma_0 ~ 2.5e-4..7.5e-4 rad), for both legs alike.
joints:
  leg_left_1_joint:  # hip yaw
    torque_per_amp_nm: 14.7
    friction: {coulomb_nm: 6.0, stiction_nm: 7.5, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 8.0}
  leg_left_2_joint:  # hip roll
    torque_per_amp_nm: 10.41
    friction: {coulomb_nm: 5.0, stiction_nm: 6.3, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 6.0}
  leg_left_3_joint:  # hip pitch
    torque_per_amp_nm: 10.31
    friction: {coulomb_nm: 5.5, stiction_nm: 7.0, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 3.0}
  leg_left_4_joint:  # knee
    torque_per_amp_nm: 9.36
    friction: {coulomb_nm: 7.5, stiction_nm: 9.5, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 5.0}
  leg_left_5_joint:  # ankle pitch
    torque_per_amp_nm: 10.31
    friction: {coulomb_nm: 4.5, stiction_nm: 5.6, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 4.0}
  leg_left_6_joint:  # ankle roll
    torque_per_amp_nm: 10.71
    friction: {coulomb_nm: 2.5, stiction_nm: 3.2, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 3.0}
  leg_right_1_joint:  # hip yaw
    torque_per_amp_nm: 14.7
    friction: {coulomb_nm: 6.0, stiction_nm: 7.5, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 8.0}
  leg_right_2_joint:  # hip roll
    torque_per_amp_nm: 10.41
    friction: {coulomb_nm: 5.0, stiction_nm: 6.3, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 6.0}
  leg_right_3_joint:  # hip pitch
    torque_per_amp_nm: 10.31
    friction: {coulomb_nm: 5.5, stiction_nm: 7.0, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 3.0}
  leg_right_4_joint:  # knee
    torque_per_amp_nm: 9.36
    friction: {coulomb_nm: 7.5, stiction_nm: 9.5, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 5.0}
  leg_right_5_joint:  # ankle pitch
    torque_per_amp_nm: 10.31
    friction: {coulomb_nm: 4.5, stiction_nm: 5.6, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 4.0}
  leg_right_6_joint:  # ankle roll
    torque_per_amp_nm: 10.71
    friction: {coulomb_nm: 2.5, stiction_nm: 3.2, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 3.0}
