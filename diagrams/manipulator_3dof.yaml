# The 3-DoF arm study of Sec. IV-A (paper Fig. 4): the end effector's z follows a sine (x, y
# held) under the task-space controller of Eq. (17), with LuGre friction in every joint
# (models/arm3dof/drives.yaml: Coulomb 2-3 N m, stiction 2.6-3.8 N m).
#   afc-simulate diagrams/manipulator_3dof.yaml                      (hosm, Fig. 4 plot)
#   afc-compare diagrams/manipulator_3dof.yaml --modes none,coulomb_viscous,first_order,hosm,oracle
# Friction doubled mid-run: --scenario-text '{plant: {friction_change: {time_s: 8.0, scale: 2.0}}}'
name: manipulator_3dof
duration: 16.0            # 8 periods of the sine
plant:
  robot: arm3dof
  initial:
    # Elbow up, end effector at (0.54, 0, 0.23) m, far from the singular stretched pose.
    joint_positions_rad: {arm_joint_1: 0.0, arm_joint_2: -0.6, arm_joint_3: 1.2}
controller:
  kind: arm_task_space
  # The plant's step: the paper's arm is a continuous-time Simulink model, and the sampling
  # chatter of the sliding-mode compensators shrinks with the controller period.
  rate_hz: 1000.0
  compensator: hosm
  arm:
    z_amplitude_m: 0.05   # z goes 0.10 m up and back down each period
    period_s: 2.0
    start_s: 0.0
    # w = 20 rad/s, critically damped: soft enough that friction leaves a visible z error
    # without compensation (docs/results.md, "3-DoF arm").
    k_p_per_s2: 400.0
    k_d_per_s: 40.0
  compensator_gains:
    # Adaptive modes (first_order, hosm), Eq. (14b), (16); theta_hat(0) = 0. The rates and the
    # bounds are this scenario's tuning (chosen together, at 1 kHz on the arm's fast sine), set
    # in absolute units over the drive table's rule.
    gamma_c: 6000.0
    gamma_s: 100.0
    gamma_1: 3.0
    # u must swing through zero within a few ms at each velocity reversal; too large a gamma_2
    # pumps theta_c of a pitch joint to its bound. Chosen on the noise seeds 0-3, not on one
    # (docs/results.md, "Scenario tuning").
    gamma_2: 150.0
    lambda_: 100.0
    s_0: 1.0
    theta_c_max_nm: 15.0
    theta_s_max: 20.0
    # ~4 sigma of the encoder velocity noise (2e-3 rad/s): noise alone hardly pumps theta_hat.
    adaptation_dead_zone_rad_per_s: 0.0075
    # coulomb_viscous: values "as from a datasheet", not the plant's truth (true Coulomb
    # 2.5 / 3.0 / 2.0 N m, stiction 3.2 / 3.8 / 2.6 N m, viscous 1.0 / 1.0 / 0.8 N m s/rad).
    coulomb_nm: 2.2
    viscous_nm_s_per_rad: 0.6
