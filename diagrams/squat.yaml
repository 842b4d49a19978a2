# The squat of Fig. 5: the humanoid stands on bent knees and squats three times (CoM down 8 cm
# and back, 4 s a cycle, orientation held), balance controller of Fig. 2 on the EKF, nominal
# LuGre friction, compensated by the adaptive LuGre compensator (hosm, Sec. III-B).
name: squat
duration: 14.0
random_seed: 0
plant:
  robot: reemc_c
  friction_scale: 1.0
controller:
  kind: balance
  rate_hz: 200.0
  state_source: ekf
  compensator: hosm
  centroidal: {distribution: pseudoinverse}
  reference: {depth_m: 0.08, period_s: 4.0, cycles: 3, start_delay_s: 1.0}
  compensator_gains:
    # theta_c_max, theta_s_max, gamma_c, gamma_s: from the drive table (docs/equations.md,
    # "Gains from the robot description").
    # Eq. (14b), (16); theta_hat(0) = 0 (or from controller.friction_fit). Tuned on this squat:
    # lambda 200 s/rad and gamma_2 5 1/s let u swing through zero at each velocity reversal;
    # gamma_1 stays small because u1 = -gamma_1 sqrt|s| tanh(lambda s) reacts to estimate noise
    # (what other values did: docs/results.md, "Scenario tuning").
    gamma_1: 1.0
    gamma_2: 5.0
    lambda_: 200.0
    s_0: 1.0
    # coulomb_viscous (the classical model-based baseline): values as from a datasheet, the same
    # for every joint, not the simulated plant's (true Coulomb 2.5-7.5 N m, viscous 3-8).
    coulomb_nm: 4.0
    viscous_nm_s_per_rad: 3.0
logging:
  # afc-simulate also runs the squat without compensation, for Fig. 5's "without" curves
  # (fig5.png) and baseline_metrics.json.
  baseline_compensator: none
