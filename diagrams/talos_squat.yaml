# The Fig. 5 squat on PAL's TALOS (plant.robot: talos, from example-robot-data; pip install
# 'afc_drake[robots]'): from half-sitting, the CoM goes down 8 cm and back three times, 4 s a
# cycle (the robot's squat, models/talos/robot.yaml), balance controller of Fig. 2 on the EKF,
# TALOS's LuGre friction, compensated by the adaptive LuGre compensator (hosm). The same
# controller settings as REEM-C's squat.yaml: only the robot changed.
name: talos_squat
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
  centroidal: {distribution: pseudoinverse}
  reference: {cycles: 3, start_delay_s: 1.0}
  compensator_gains:
    # Every gain of Eq. (14b), (16) is the controller's default, the bounds and rates derived
    # from the drive table (docs/equations.md, "Gains from the robot description").
    # coulomb_viscous: datasheet-like values, the same for every joint (true Coulomb 2.6-7.9 N m,
    # viscous 2.3-14.7 N m s/rad).
    coulomb_nm: 4.0
    viscous_nm_s_per_rad: 3.0
logging:
  baseline_compensator: none
