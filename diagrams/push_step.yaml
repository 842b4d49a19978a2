# Recovery steps (issue 18, item 3): REEM-C stands on the friction-affected plant, on the EKF,
# with the adaptive compensator (hosm), and a 47.5 N s forward push on the pelvis at 1 s (0.1 s)
# moves its DCM out of the support polygon: it steps where the capture point says
# (controller.recovery_steps, docs/equations.md (R1)-(R6)) and stands again over its new feet.
# To the side (R2)'s step cannot catch the push (it would be with the loaded foot; a cross-over
# with the other foot is beyond the torque limits, docs/equations.md (R5)): REEM-C stands it on
# one foot, the unloaded sole released (C3) until it is back on the floor. What it survives:
# docs/results.md, "Recovery steps".
name: push_step
duration: 4.0
random_seed: 0
plant:
  robot: reemc_c
  friction_scale: 1.0
  imu: {accelerometer_mean_over_tick: true}
  pushes: [{start_s: 1.0, duration_s: 0.1, impulse_ns: [47.5, 0.0, 0.0]}]
controller:
  kind: balance
  rate_hz: 200.0
  state_source: ekf
  compensator: hosm
  # The standing-push settings: every sole corner loaded (3 % of the weight each), a soft
  # horizontal CoM (3 rad/s) that gives way under the push, and a split that stays off the light
  # sole's limits.
  centroidal:
    distribution: qp
    cop_region: corners
    min_corner_force_fraction_of_weight: 0.03
    com_horizontal_frequency_radps: 3.0
    regularization: 0.01
    # The angular rows 5x the linear ones: on one sole the base's orientation holds, and the
    # robot stands harder sideways pushes than with equal or lower angular weights.
    wrench_weights: [1.0, 1.0, 1.0, 5.0, 5.0, 5.0]
  # The walking controller (swing-foot task, touch-downs from the estimated sole wrench), with
  # no footstep plan: recovery_steps replaces it.
  walking:
    enabled: true
    # The base's orientation task damped a little more than walk.yaml's 20 1/s: more of the
    # sideways pushes and forward steps stand (docs/results.md, "Scenario tuning").
    base_kd_per_s: 30.0
    step_height_m: 0.05
    landing_speed_mps: 0.15
    # (S6): a sole the push lifts while the schedule has it down is held where it stood instead
    # of flung by the stance torques; (C3) needs it, as the released sole's target.
    swing_foot: {stance_hold: true}
    contact_detection:
      enabled: true
      earliest_touchdown_fraction: 0.85
      baseline_time_constant_s: 0.05
      late_hold_s: 0.06
      touchdown_height_m: 0.003
      # (C3): the sole a sideways push unloads hovers a millimetre up and slides under the stance
      # torques; released (share 0) when it moves faster than this, and back once it is still and
      # down. The sideways pushes are not stood without it.
      release_speed_mps: 0.03
  recovery_steps:
    enabled: true
    # (R5): no step out of reach while the DCM is inside the feet (the default, said here because
    # it decides the sideways pushes: such a step is with the loaded foot).
    stand_while_inside: true
  ekf:
    contact_min_load_share: 0.5
  compensator_gains:
    # Every gain of Eq. (14b), (16) is the controller's default, the bounds and rates derived
    # from the drive table (docs/equations.md, "Gains from the robot description"), but for one:
    # the push is a task error too, and with the knee's 15 N m on every joint the compensator
    # answers it on the hips with torques beyond their friction before the step, and the soles
    # lose corners. 5 N m is within REEM-C's Coulomb range (2.5-7.5 N m): a deliberate tuning of
    # this scenario in N m over the table's rule (bounds_per_joint, each joint's bound from its
    # own friction, stands more sideways pushes but not all of these: docs/results.md).
    theta_c_max_nm: 5.0
    coulomb_nm: 4.0
    viscous_nm_s_per_rad: 3.0
