# Walking (issue 18) on IIT's iCub from its description alone: walk.yaml's plan and controller
# (10 footsteps, 0.8 s swing, 0.2 s double support; EKF; QP distribution; contact detection) with
# the adaptive compensator (hosm), the steps sized to iCub's legs (thigh and shank about 0.7 x
# REEM-C's): 8 cm long, 3 cm high. Nothing else robot-specific: every gain is the controller's
# default (derived from the robot description where it depends on the robot).
name: icub_walk
duration: 14.0
random_seed: 0
plant:
  robot: icub
  friction_scale: 1.0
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
    step_length_m: 0.08
    step_duration_s: 0.8
    double_support_s: 0.2
    step_height_m: 0.03
    landing_speed_mps: 0.15
    contact_detection:
      enabled: true
      earliest_touchdown_fraction: 0.85
      baseline_time_constant_s: 0.05
      late_hold_s: 0.06
      touchdown_height_m: 0.003
  ekf:
    contact_min_load_share: 0.5
