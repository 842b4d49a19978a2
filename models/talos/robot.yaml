# PAL Robotics' TALOS, from the URDF that ships in the PyPI package example-robot-data
# (robots/talos_data/robots/talos_full_v2.urdf; pip install 'afc_drake[robots]'). The file is
# used where it lies, never copied; afc_drake.robot.models adjusts its text in memory (mesh URIs,
# collision geometry, locked joints). docs/adding_a_robot.md explains every key.
name: talos
kind: humanoid
model: installed://example-robot-data/cmeel.prefix/share/example-robot-data/robots/talos_data/robots/talos_full_v2.urdf
base_body: base_link
# imu_link: x and y exchanged and z down from base_link (the URDF); standing upright, the
# accelerometer reads about [0, 0, -9.81] m/s^2 (docs/protocol.md, "The IMU frame").
imu_frame: imu_link
legs:
  roles: [hip_yaw, hip_roll, hip_pitch, knee, ankle_pitch, ankle_roll]
  left: [leg_left_1_joint, leg_left_2_joint, leg_left_3_joint, leg_left_4_joint, leg_left_5_joint, leg_left_6_joint]
  right: [leg_right_1_joint, leg_right_2_joint, leg_right_3_joint, leg_right_4_joint, leg_right_5_joint, leg_right_6_joint]
feet:
  # The URDF's collision meshes are STL (Drake's point contact cannot use them); four point
  # contacts per sole replace them. Rectangle: PAL's foot_frames.urdf.xacro (talos_robot,
  # talos_description/urdf/leg/): foot length 0.2 m and width 0.1 m, centred on the sole frame.
  contact: corners
  left: {frame: left_sole_link, x_m: [-0.10, 0.10], y_m: [-0.05, 0.05]}
  right: {frame: right_sole_link, x_m: [-0.10, 0.10], y_m: [-0.05, 0.05]}
  # The same contact as our REEM-C model's sole points.
  contact_stiffness_n_per_m: 1.0e+6
  contact_dissipation_s_per_m: 20.0
  contact_relaxation_time_s: 0.002
  friction_coefficient: 1.0
# Standing: TALOS's "half_sitting" posture (example-robot-data's srdf/talos.srdf): hip pitch
# -0.411354, knee 0.859395; its ankle pitch -0.448041 is -(hip + knee), the level sole.
standing: {hip_pitch_rad: -0.411354, knee_rad: 0.859395}
# A squat suited to TALOS: its thigh and shank (0.38 m, 0.325 m) are longer than REEM-C's (0.3 m,
# 0.3 m), so 8 cm from half-sitting bends the knee to about 1.1 rad, well inside its 2.6 rad range
# and torque limit; 4 s a cycle, as REEM-C's.
squat: {depth_m: 0.08, period_s: 4.0}
# Hung for friction identification: the soles (1.02 m below the base in half-sitting, 1.13 m
# with straight legs) clear the floor.
hung_base_height_m: 1.3
# The upper body (torso, arms, head, grippers) is held in half_sitting (srdf/talos.srdf): every
# joint the balance controller does not drive is locked there; joints not listed (head, wrists,
# grippers, the torso yaw) at 0 (the nearest limit where 0 is outside the range).
locked_joints_rad:
  torso_2_joint: 0.006761
  arm_left_1_joint: 0.25847
  arm_left_2_joint: 0.173046
  arm_left_3_joint: -0.0002
  arm_left_4_joint: -0.525366
  arm_left_7_joint: 0.1
  arm_right_1_joint: -0.25847
  arm_right_2_joint: -0.173046
  arm_right_3_joint: 0.0002
  arm_right_4_joint: -0.525366
  arm_right_7_joint: 0.1
# Drives: the simulated robot's truth.
# torque_per_amp_nm: PAL's nominal motor torque constant times reduction ratio
#   (talos_robot, talos_controller_configuration/config/local_joint_control/actuator_parameters/
#   leg_*_joint.yaml: motor_torque_constant 0.098/0.1031/0.1031/0.065/0.1031/0.106 N m/A,
#   reduction_ratio 150/101/100/144/100/101), both legs alike.
# gear_ratio: the same reduction ratios. rotor_inertia_kgm2: not set (0). PAL's files list a
#   motor_inertia (8.6e-5..2.07e-4) without units; read as kg m^2 and reflected through N^2 it
#   would add 2-4 kg m^2 to each joint, more than the leg links themselves, so it is left out
#   until the number is confirmed.
# effort_limit_nm: not set, so the URDF's (100/160/160/300/160/100 N m).
# friction: no identified TALOS leg friction is public. Coulomb and viscous from the identified
#   current model in stack-of-tasks/talos-torque-control (python/dynamic_graph/sot/torque_control/
#   talos/motors_parameters.py: Kf/Kt and Kv/Kt, left and right averaged; its provenance is
#   uncertain, possibly HRP-2 identifications of the same drive class); stiction 1.25x Coulomb,
#   Stribeck velocity 0.05 rad/s, bristles sigma0 1e4 N m/rad and sigma1 5 N m s/rad as in our
#   REEM-C table (the same harmonic-drive class).
drives:
  leg_left_1_joint:  # hip yaw
    torque_per_amp_nm: 14.7
    gear_ratio: 150
    friction: {coulomb_nm: 6.3, stiction_nm: 7.9, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e+4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 14.7}
  leg_left_2_joint:  # hip roll
    torque_per_amp_nm: 10.41
    gear_ratio: 101
    friction: {coulomb_nm: 6.0, stiction_nm: 7.5, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e+4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 7.5}
  leg_left_3_joint:  # hip pitch
    torque_per_amp_nm: 10.31
    gear_ratio: 100
    friction: {coulomb_nm: 6.8, stiction_nm: 8.5, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e+4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 2.3}
  leg_left_4_joint:  # knee
    torque_per_amp_nm: 9.36
    gear_ratio: 144
    friction: {coulomb_nm: 7.9, stiction_nm: 9.9, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e+4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 4.6}
  leg_left_5_joint:  # ankle pitch
    torque_per_amp_nm: 10.31
    gear_ratio: 100
    friction: {coulomb_nm: 4.8, stiction_nm: 6.0, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e+4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 4.1}
  leg_left_6_joint:  # ankle roll
    torque_per_amp_nm: 10.71
    gear_ratio: 101
    friction: {coulomb_nm: 2.6, stiction_nm: 3.2, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e+4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 2.8}
  leg_right_1_joint:  # hip yaw
    torque_per_amp_nm: 14.7
    gear_ratio: 150
    friction: {coulomb_nm: 6.3, stiction_nm: 7.9, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e+4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 14.7}
  leg_right_2_joint:  # hip roll
    torque_per_amp_nm: 10.41
    gear_ratio: 101
    friction: {coulomb_nm: 6.0, stiction_nm: 7.5, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e+4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 7.5}
  leg_right_3_joint:  # hip pitch
    torque_per_amp_nm: 10.31
    gear_ratio: 100
    friction: {coulomb_nm: 6.8, stiction_nm: 8.5, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e+4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 2.3}
  leg_right_4_joint:  # knee
    torque_per_amp_nm: 9.36
    gear_ratio: 144
    friction: {coulomb_nm: 7.9, stiction_nm: 9.9, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e+4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 4.6}
  leg_right_5_joint:  # ankle pitch
    torque_per_amp_nm: 10.31
    gear_ratio: 100
    friction: {coulomb_nm: 4.8, stiction_nm: 6.0, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e+4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 4.1}
  leg_right_6_joint:  # ankle roll
    torque_per_amp_nm: 10.71
    gear_ratio: 101
    friction: {coulomb_nm: 2.6, stiction_nm: 3.2, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 1.0e+4, sigma1_nms_per_rad: 5.0, viscous_nms_per_rad: 2.8}
