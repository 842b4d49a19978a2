# IIT's iCub, from the URDF that ships in the PyPI package example-robot-data
# (robots/icub_description/robots/icub.urdf; pip install 'afc_drake[robots]'): 28.35 kg (the sum
# of its <inertial> masses), 1.04 m. The file is used where it lies, never copied; afc_drake.robot
# .models adjusts its text in memory (mesh URIs, collision geometry, locked joints, the base).
# docs/adding_a_robot.md explains every key.
name: icub
kind: humanoid
model: installed://example-robot-data/cmeel.prefix/share/example-robot-data/robots/icub_description/robots/icub.urdf
# The URDF's root link is a massless base_link welded to the pelvis root_link (4.72 kg, its legs'
# parent): the loader makes the named body the floating base; the two are one rigid base.
base_body: root_link
# The URDF's only IMU frame is in the head (its inertial sensor, behind the neck and torso joints
# that the description locks); the estimator takes a pelvis IMU, so the pelvis frame stands in
# for it (the IMU frame need only be fixed to the base; newer iCubs carry a waist IMU).
# The pelvis's own axes (z up): standing upright, the accelerometer reads about [0, 0, +9.81] m/s^2.
imu_frame: root_link
legs:
  # The URDF's leg joints, from the pelvis down (hip pitch, roll, yaw, knee, ankle pitch, roll).
  # Its joint frames are DH-style: the pitch axes do not point the same way and the knee bends to
  # negative angles (range -2.18..0.40 rad), so the standing pose is solved (below), not a bend.
  roles: [hip_pitch, hip_roll, hip_yaw, knee, ankle_pitch, ankle_roll]
  left: [l_hip_pitch, l_hip_roll, l_hip_yaw, l_knee, l_ankle_pitch, l_ankle_roll]
  right: [r_hip_pitch, r_hip_roll, r_hip_yaw, r_knee, r_ankle_pitch, r_ankle_roll]
feet:
  # l_sole / r_sole: the URDF's sole frames (on the sole surface, x forward, z up). Its collision
  # meshes are COLLADA (Drake's point contact cannot use them); four point contacts per sole
  # replace them. Rectangle: the bounding box of the URDF's foot collision mesh
  # (meshes/upmc/collision/icub_simple_collision_l_foot.dae, in l_sole: x -0.029..0.127 m, y
  # -0.030..0.031 m), rounded; IIT's WBI-Toolbox walking visualiser gives the foot as 0.15 x
  # 0.08 m (robotology-legacy/WBI-Toolbox-controllers, utilities/walking/playback).
  contact: corners
  left: {frame: l_sole, x_m: [-0.03, 0.125], y_m: [-0.03, 0.03]}
  right: {frame: r_sole, x_m: [-0.03, 0.125], y_m: [-0.03, 0.03]}
  contact_stiffness_n_per_m: 1.0e+6
  contact_dissipation_s_per_m: 20.0
  contact_relaxation_time_s: 0.002
  friction_coefficient: 1.0
# Standing: solved (afc_drake.robot.standing): soles flat side by side, the CoM over their centre
# 0.46 m above them, 2 cm below its 0.479 m with straight legs (knees bent 0.85 rad, as a squat
# needs; its 4 cm squat then reaches ankle pitch -0.63 of its -0.73 rad limit);
# the solver starts from knees bent 0.5 rad the way their range allows (negative).
standing: {com_height_m: 0.46}
# A squat scaled to iCub's legs (thigh 0.224 m, shank 0.213 m, about 0.7 x REEM-C's): 4 cm down.
squat: {depth_m: 0.04, period_s: 4.0}
# Hung for friction identification: the soles are 0.60 m below the pelvis with straight legs.
hung_base_height_m: 0.8
# The upper body is held in iCub's usual "home" arm posture (shoulder pitch -30 deg, roll 30 deg,
# elbow 45 deg; the yarpmotorgui home of the iCub's arms), torso and neck at 0; every joint the
# balance controller does not drive is locked (the wrists at 0).
locked_joints_rad:
  l_shoulder_pitch: -0.5236
  l_shoulder_roll: 0.5236
  l_elbow: 0.7854
  r_shoulder_pitch: -0.5236
  r_shoulder_roll: 0.5236
  r_elbow: 0.7854
# Drives: the simulated robot's truth.
# gear_ratio: 100, the harmonic drives of iCub's leg joints (Parmiggiani, Metta, Tsagarakis, "The
#   mechatronic design of the new legs of the iCub robot", Humanoids 2012). rotor_inertia_kgm2:
#   not set (0), no public figure.
# torque_per_amp_nm: no public motor table; 5 N m/A is a plausible joint-side factor for its
#   frameless brushless motors (about 0.05 N m/A) through the 100:1 drive. The controller and the
#   LCM bridge convert with it; the simulated robot's own dynamics do not depend on it.
# effort_limit_nm: not set, so the URDF's (hip pitch and roll 84, hip yaw 40, knee 30, ankle
#   pitch 24, ankle roll 11 N m).
# friction: no identified iCub leg friction is public here. Coulomb levels of 1-2 N m, a few
#   percent of each joint's effort limit, as for small harmonic drives of this size (REEM-C's
#   and TALOS's larger drives: 2.5-8 N m at 100-300 N m limits); stiction 1.25x Coulomb;
#   viscous about half the Coulomb per rad/s; Stribeck velocity 0.05 rad/s; bristles sigma0
#   5e3 N m/rad (pre-sliding deflection 2-4e-4 rad) and sigma1 2 N m s/rad.
drives:
  l_hip_pitch:
    torque_per_amp_nm: 5.0
    gear_ratio: 100
    friction: {coulomb_nm: 2.0, stiction_nm: 2.5, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 5.0e+3, sigma1_nms_per_rad: 2.0, viscous_nms_per_rad: 1.0}
  l_hip_roll:
    torque_per_amp_nm: 5.0
    gear_ratio: 100
    friction: {coulomb_nm: 2.0, stiction_nm: 2.5, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 5.0e+3, sigma1_nms_per_rad: 2.0, viscous_nms_per_rad: 1.0}
  l_hip_yaw:
    torque_per_amp_nm: 5.0
    gear_ratio: 100
    friction: {coulomb_nm: 1.5, stiction_nm: 1.88, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 5.0e+3, sigma1_nms_per_rad: 2.0, viscous_nms_per_rad: 0.8}
  l_knee:
    torque_per_amp_nm: 5.0
    gear_ratio: 100
    friction: {coulomb_nm: 2.0, stiction_nm: 2.5, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 5.0e+3, sigma1_nms_per_rad: 2.0, viscous_nms_per_rad: 1.0}
  l_ankle_pitch:
    torque_per_amp_nm: 5.0
    gear_ratio: 100
    friction: {coulomb_nm: 1.5, stiction_nm: 1.88, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 5.0e+3, sigma1_nms_per_rad: 2.0, viscous_nms_per_rad: 0.8}
  l_ankle_roll:
    torque_per_amp_nm: 5.0
    gear_ratio: 100
    friction: {coulomb_nm: 1.0, stiction_nm: 1.25, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 5.0e+3, sigma1_nms_per_rad: 2.0, viscous_nms_per_rad: 0.5}
  r_hip_pitch:
    torque_per_amp_nm: 5.0
    gear_ratio: 100
    friction: {coulomb_nm: 2.0, stiction_nm: 2.5, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 5.0e+3, sigma1_nms_per_rad: 2.0, viscous_nms_per_rad: 1.0}
  r_hip_roll:
    torque_per_amp_nm: 5.0
    gear_ratio: 100
    friction: {coulomb_nm: 2.0, stiction_nm: 2.5, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 5.0e+3, sigma1_nms_per_rad: 2.0, viscous_nms_per_rad: 1.0}
  r_hip_yaw:
    torque_per_amp_nm: 5.0
    gear_ratio: 100
    friction: {coulomb_nm: 1.5, stiction_nm: 1.88, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 5.0e+3, sigma1_nms_per_rad: 2.0, viscous_nms_per_rad: 0.8}
  r_knee:
    torque_per_amp_nm: 5.0
    gear_ratio: 100
    friction: {coulomb_nm: 2.0, stiction_nm: 2.5, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 5.0e+3, sigma1_nms_per_rad: 2.0, viscous_nms_per_rad: 1.0}
  r_ankle_pitch:
    torque_per_amp_nm: 5.0
    gear_ratio: 100
    friction: {coulomb_nm: 1.5, stiction_nm: 1.88, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 5.0e+3, sigma1_nms_per_rad: 2.0, viscous_nms_per_rad: 0.8}
  r_ankle_roll:
    torque_per_amp_nm: 5.0
    gear_ratio: 100
    friction: {coulomb_nm: 1.0, stiction_nm: 1.25, stribeck_velocity_radps: 0.05, sigma0_nm_per_rad: 5.0e+3, sigma1_nms_per_rad: 2.0, viscous_nms_per_rad: 0.5}
