# Walking (issue 18) on PAL's TALOS from its description alone: walk.yaml's plan and controller
# (10 footsteps of 0.15 m, 0.8 s swing, 0.2 s double support; EKF; QP distribution) with the
# adaptive compensator (hosm) evaluated implicitly (compensator_gains.implicit_direction): with
# the paper's explicit law one 5 ms sample of theta_c reverses a light swinging foot's ankle and
# the direction chatters from bound to bound (docs/results.md, "Scenario tuning").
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
  centroidal: {distribution: qp}
  walking:
    enabled: true
    steps: 10
    step_length_m: 0.15
    step_duration_s: 0.8
    double_support_s: 0.2
    step_height_m: 0.05
  compensator_gains:
    # Every gain of Eq. (14b), (16) is the controller's default, the bounds and rates derived
    # from the drive table (docs/equations.md, "Gains from the robot description").
    # Eq. (16b) at the s it leads to, from each joint's mobility in the controller's model (a
    # swinging foot's ankle moves far more per N m than a stance leg's joints). The response
    # factor is left at its default.
    implicit_direction: true
    # coulomb_viscous: datasheet-like values, the same for every joint (TALOS's true Coulomb
    # 2.6-7.9 N m, viscous 2.3-14.7 N m s/rad), as in talos_squat.yaml.
    coulomb_nm: 4.0
    viscous_nm_s_per_rad: 3.0
