# Friction identification on IIT's iCub (Sec. IV-B, Eq. (18)), as diagrams/talos_identification.yaml
# for TALOS: the robot hangs (pelvis welded at its description's hung_base_height_m), each leg
# joint in turn follows a sine of growing amplitude; afc-identify fits the friction from the motor
# currents. The excitation's servo gains are accelerations (1/s^2, 1/s), the same for any robot.
name: icub_identification
duration: 96.0      # 12 joints x 8 s
random_seed: 0
logging: {period_s: 0.001}
plant:
  robot: icub
  hung: true
  friction_scale: 1.0
controller:
  kind: identification
  rate_hz: 1000.0
  excitation:
    seconds_per_joint: 8.0
    period_s: 2.0
    amplitude_start_rad: 0.01
    amplitude_end_rad: 0.4
    kp_per_s2: 4000.0
    kd_per_s: 120.0
