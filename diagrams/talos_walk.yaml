# Walking (issue 18) on PAL's TALOS from its description alone: walk.yaml's plan and controller
# (10 footsteps of 0.15 m, 0.8 s swing, 0.2 s double support; EKF; QP distribution) with the
# adaptive compensator (hosm) evaluated implicitly (compensator_gains.implicit_direction). With
# the paper's explicit law TALOS falls at its first single support: one 5 ms sample of theta_c
# reverses the swinging foot's ankle, the direction chatters from bound to bound, and from 2.2 s
# it put ~-170 N m on the swinging ankle pitch (the URDF's limit is 160 N m; the TSID asks ~-43).
# Without compensation, or with fixed Coulomb + viscous, TALOS also walks the 10 footsteps.
name: talos_walk
duration: 14.0
random_seed: 0
plant:
  robot: talos
  friction_scale: 1.0
controller:
  kind: balance
  rate_hz: 200.0
  state_source: ekf
  compensator: hosm
  distribution: qp
  walking:
    enabled: true
    steps: 10
    step_length_m: 0.15
    step_duration_s: 0.8
    double_support_s: 0.2
    step_height_m: 0.05
  compensator_gains:
    gamma_c: 1000.0
    gamma_s: 100.0
    gamma_1: 1.0
    gamma_2: 5.0
    lambda_: 200.0
    s_0: 1.0
    theta_c_max_nm: 15.0
    theta_s_max: 8.0
    # Eq. (16b) at the s it leads to, from each joint's mobility in the controller's model (a
    # foot's ankle: ~9 1/(kg m^2); a stance leg's joints: 0.1-1.2). With a response factor of
    # 0.5 TALOS falls before its first step; 1 and 2 (the default) walk.
    implicit_direction: true
    # coulomb_viscous: datasheet-like values, the same for every joint (TALOS's true Coulomb
    # 2.6-7.9 N m, viscous 2.3-14.7 N m s/rad), as in talos_squat.yaml.
    coulomb_nm: 4.0
    viscous_nm_s_per_rad: 3.0
