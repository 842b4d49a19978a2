# squat.yaml with the LCM interface and nothing else changed: run afc-lcm-robot and
# afc-lcm-controller on this file in two shells (lock-step); its metrics compare with squat.yaml.
# The squat of Fig. 5: the humanoid stands on bent knees and squats three times (CoM down 8 cm
# and back, 4 s a cycle, orientation held), balance controller of Fig. 2 on the EKF, nominal
# LuGre friction, compensated by the adaptive LuGre compensator (hosm, Sec. III-B).
name: squat_lcm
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
    # Every gain of Eq. (14b), (16) is the controller's default, the bounds and rates derived
    # from the drive table (docs/equations.md, "Gains from the robot description").
    # coulomb_viscous (the classical model-based baseline): values as from a datasheet, the same
    # for every joint, not the simulated plant's (true Coulomb 2.5-7.5 N m, viscous 3-8).
    coulomb_nm: 4.0
    viscous_nm_s_per_rad: 3.0
logging:
  # afc-simulate also runs the squat without compensation, for Fig. 5's "without" curves
  # (fig5.png) and baseline_metrics.json.
  baseline_compensator: none
lcm:
  url: "udpm://239.255.76.67:7667?ttl=0"
  lockstep: true
