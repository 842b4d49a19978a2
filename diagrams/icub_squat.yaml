# The Fig. 5 squat on IIT's iCub (plant.robot: icub, from example-robot-data; pip install
# 'afc_drake[robots]'): from its standing pose the CoM goes down by the robot's squat depth
# (4 cm, models/icub/robot.yaml) and back three times, 4 s a cycle, balance controller of Fig. 2
# on the EKF, iCub's LuGre friction, compensated by the adaptive LuGre compensator (hosm).
# squat.yaml's structure with nothing robot-specific but the robot: every gain is the
# controller's default (derived from the robot description where it depends on the robot).
name: icub_squat
duration: 14.0
random_seed: 0
plant:
  robot: icub
  friction_scale: 1.0
controller:
  kind: balance
  rate_hz: 200.0
  state_source: ekf
  compensator: hosm
  centroidal: {distribution: pseudoinverse}
  reference: {cycles: 3, start_delay_s: 1.0}
logging:
  baseline_compensator: none
