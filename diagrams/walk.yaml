# Walking (issue 18): REEM-C walks 10 footsteps of 0.15 m (0.8 s swing, 0.2 s double support)
# on the balance controller of Fig. 2, with the contact schedule of the plan corrected by the
# estimated sole wrenches: single support in the distribution, a swing-foot task in the TSID, the
# stance task Jacobian in the sliding variable of the adaptive LuGre compensator (hosm).
name: walk
duration: 14.0
random_seed: 0
plant:
  robot: reemc_c
  friction_scale: 1.0
  # The soles land moving (below): the accelerometer read as its latest 1 kHz sample misses the
  # few ms of each impact and leaves the EKF's vertical velocity off; read as the mean of the
  # tick's samples (an IMU's decimation filter) it does not.
  imu: {accelerometer_mean_over_tick: true}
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
    # Touch-downs decided from the estimated sole wrench (docs/equations.md (C1), (C2)): the
    # sole meets the ground moving down at landing_speed_mps at the planned time, so that the
    # landing shows as a jump in the estimate; the threshold (touchdown_force_fraction_of_weight,
    # docs/equations.md (G6)) sits above the estimate's noise on a swinging sole.
    landing_speed_mps: 0.15
    contact_detection:
      enabled: true
      earliest_touchdown_fraction: 0.85
      baseline_time_constant_s: 0.05
      late_hold_s: 0.06
      touchdown_height_m: 0.003
  ekf:
    # A sole that is being unloaded rises out of the ground and rolls onto its toe while it
    # still carries part of the load: it anchors the estimate ((E7)) only down to half the load.
    contact_min_load_share: 0.5
  compensator_gains:
    # Every gain of Eq. (14b), (16) is the controller's default, the bounds and rates derived
    # from the drive table (docs/equations.md, "Gains from the robot description").
    coulomb_nm: 4.0
    viscous_nm_s_per_rad: 3.0
