# Walking (issue 18) on PAL's TALOS from its description alone: walk.yaml's plan and controller
# (10 footsteps of 0.15 m, 0.8 s swing, 0.2 s double support; EKF; QP distribution) with the
# fixed Coulomb + viscous compensation. The adaptive compensator (hosm) makes TALOS fall at its
# first single support: from 2.2 s it puts ~-170 N m on the swinging ankle pitch (the URDF's
# effort limit is 160 N m; the TSID asks ~-43) and the stance sole rolls. Without compensation
# TALOS also walks the 10 footsteps (placement max 4.6 mm on the EKF).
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
  compensator: coulomb_viscous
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
    # coulomb_viscous: datasheet-like values, the same for every joint (TALOS's true Coulomb
    # 2.6-7.9 N m, viscous 2.3-14.7 N m s/rad), as in talos_squat.yaml.
    coulomb_nm: 4.0
    viscous_nm_s_per_rad: 3.0
