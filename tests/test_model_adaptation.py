"""The model adaptation's math (afc_drake.adaptation.model_adaptation) against Drake's dynamics.

The regression ``Y phi = z`` must hold exactly where the robot obeys (1a): a humanoid whose upper
body is heavier and off-centre, whose drives deliver kappa times the command and whose joints
lose friction, standing on both soles. Drake's own plant gives the dynamics, so a dropped term or
a sign fails here, not only in a closed loop.
"""

import numpy as np
import pytest

from afc_drake.adaptation.model_adaptation import ModelAdaptationConfig, ModelErrorConfig
from afc_drake.adaptation.parameter_estimation import (
    ParameterLayout,
    base_row_regression,
    consistent_body_parameters,
    kalman_parameter_update,
    motion_step,
    prior,
    upper_body_regressor,
)
from afc_drake.kinematics.com_kinematics import compute_task_kinematics
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.kinematics.upper_body import body_mass_and_com, set_body_mass_and_com
from afc_drake.numerics.small_linalg import quat_to_rotation
from afc_drake.robot.description import describe
from afc_drake.robot.models import standing_positions

REEMC = describe("reemc_c")


def _state(plant, rng):
    """A standing pose, slightly perturbed, and a random velocity (base angular velocity zero)."""
    context = plant.CreateDefaultContext()
    q = standing_positions(plant, context, REEMC)
    q[7:] += rng.uniform(-0.05, 0.05, plant.num_positions() - 7)
    v = rng.uniform(-0.3, 0.3, plant.num_velocities())
    v[0:3] = 0.0
    return q, v


def _true_robot_and_model(rng):
    """The truth (upper body 15 % heavier than the model thinks, CoM 3 cm forward) and the model."""
    truth, model = make_model_plant(REEMC), make_model_plant(REEMC)
    truth_context, model_context = truth.CreateDefaultContext(), model.CreateDefaultContext()
    base = truth.GetBodyByName(REEMC.base_body)
    m, com = body_mass_and_com(base, truth_context)
    set_body_mass_and_com(base, truth_context, 1.15 * m, com + np.array([0.03, -0.01, 0.02]))
    return truth, truth_context, model, model_context


def test_the_regression_holds_exactly_where_the_robot_obeys_its_dynamics():
    """Pick an acceleration (no base angular acceleration, so the rotational inertia the regressor
    leaves out plays no part) and solve (1a) of the TRUE robot for torques and sole wrenches that
    realise it; then the regression on the WRONG model, with the true parameters, has no residual."""
    rng = np.random.default_rng(1)
    truth, tc, model, mc = _true_robot_and_model(rng)
    q, v = _state(truth, rng)
    x = np.concatenate([q, v])
    kin_true = compute_task_kinematics(truth, tc, x, REEMC)
    kin = compute_task_kinematics(model, mc, x, REEMC)
    n = len(REEMC.joint_names)
    vdot = rng.uniform(-1.0, 1.0, 6 + n)
    vdot[0:3] = 0.0
    # M vdot + h = S^T tau + J_c^T F: 18 equations, 24 unknowns [tau; F]; any solution will do.
    A = np.hstack([np.vstack([np.zeros((6, n)), np.eye(n)]), kin_true.J_c.T])
    tau_F = np.linalg.lstsq(A, kin_true.M @ vdot + kin_true.h, rcond=None)[0]
    tau_true = tau_F[:n]
    assert np.allclose(A @ tau_F, kin_true.M @ vdot + kin_true.h)
    kappa = rng.uniform(0.7, 1.2, n)
    theta_c, theta_s = rng.uniform(2.0, 8.0, n), rng.uniform(1.0, 6.0, n)
    friction = theta_c * np.sign(kin.qdot_j) + theta_s * kin.qdot_j  # every joint slides
    tau_cmd = (tau_true + friction) / kappa  # what the drives must be told to deliver tau_true

    base = model.GetBodyByName(REEMC.base_body)
    m_model, com_model = body_mass_and_com(base, mc)
    m_true, com_true = body_mass_and_com(truth.GetBodyByName(REEMC.base_body), tc)
    R_WB = quat_to_rotation(kin.base_quaternion_wxyz)
    Y, z, _ = base_row_regression(kin.M, kin.h, kin.J_c, vdot, tau_cmd, kin.qdot_j, R_WB,
                               kin.base_angular_velocity_rps, np.concatenate([[m_model], m_model * com_model]),
                               np.ones(n), np.ones(n))
    phi_true = np.concatenate([[m_true], m_true * com_true, kappa, theta_c, theta_s])
    scale = np.abs(z).max()
    np.testing.assert_allclose(Y @ phi_true, z, rtol=0, atol=1e-9 * scale)
    # ... and the model's own parameters do not fit: the test can tell them apart.
    phi_model = np.concatenate([[m_model], m_model * com_model, kappa, theta_c, theta_s])
    assert np.abs(Y @ phi_model - z).max() > 0.05 * m_true


def test_the_upper_body_regressor_is_drakes_change_of_the_base_rows():
    """The base rows of M vdot + h change, when the base body's mass and CoM change, by exactly
    ``upper_body_regressor (phi' - phi)`` (state and acceleration without base rotation)."""
    rng = np.random.default_rng(2)
    truth, tc, model, mc = _true_robot_and_model(rng)
    q, v = _state(truth, rng)
    v[6:] = 0.0  # nothing moves but the base's translation: no Coriolis term of the legs
    vdot = rng.uniform(-1.0, 1.0, truth.num_velocities())
    vdot[0:3] = 0.0
    rows = []
    for plant, context in ((truth, tc), (model, mc)):
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)
        rows.append((plant.CalcMassMatrix(context) @ vdot + plant.CalcBiasTerm(context)
                     - plant.CalcGravityGeneralizedForces(context))[0:6])
    params = []
    for plant, context in ((truth, tc), (model, mc)):
        m, com = body_mass_and_com(plant.GetBodyByName(REEMC.base_body), context)
        params.append(np.concatenate([[m], m * com]))
    R_WB = quat_to_rotation(q[0:4] / np.linalg.norm(q[0:4]))
    Y = upper_body_regressor(R_WB, vdot[3:6].copy(), vdot[0:3].copy(), np.zeros(3))
    np.testing.assert_allclose(rows[0] - rows[1], Y @ (params[0] - params[1]), rtol=0, atol=1e-9)


def test_the_kalman_update_finds_excited_parameters_and_keeps_the_prior_elsewhere():
    """Noise-free samples that excite only the first 3 of 5 parameters: those converge to the
    truth; the other two keep their prior mean, and their variance stays at the prior's."""
    rng = np.random.default_rng(3)
    truth = np.array([2.0, -1.0, 0.5, 7.0, 7.0])
    phi, P = np.zeros(5), np.eye(5)
    lo, hi = np.full(5, -10.0), np.full(5, 10.0)
    for _ in range(200):
        Y = np.zeros((2, 5))
        Y[:, 0:3] = rng.normal(size=(2, 3))
        phi, P = kalman_parameter_update(phi, P, Y, Y @ truth, 1e-4 * np.eye(2), np.zeros(5), np.ones(5), lo, hi)
    np.testing.assert_allclose(phi[0:3], truth[0:3], atol=1e-3)
    np.testing.assert_allclose(phi[3:], 0.0, atol=1e-12)
    np.testing.assert_allclose(np.diag(P)[3:], 1.0, atol=1e-12)


def test_the_estimates_stay_physical():
    """The bounds: a mass and factors pushed out of range are clipped, and the CoM implied by the
    first moment is held inside its box."""
    config = ModelAdaptationConfig()
    n = 2
    phi0, P0, Q, lo, hi = prior(config, 50.0, [0.0, 0.0, 0.1], n)
    L = ParameterLayout(n)
    Y = np.zeros((1, L.size))
    Y[0, 0] = Y[0, L.kappa.start] = 1.0
    phi, _ = kalman_parameter_update(phi0, P0, Y, np.array([1e6]), 1e-6 * np.eye(1),
                                     np.zeros(L.size), np.diag(P0).copy(), lo, hi)
    assert phi[0] == pytest.approx((1 + config.mass_bound_fraction) * 50.0)
    assert phi[L.kappa.start] == pytest.approx(config.torque_factor_max)
    body = consistent_body_parameters([40.0, 40.0 * 0.5, 0.0, 40.0 * 0.1], [0.0, 0.0, 0.1], config.com_bound_m)
    np.testing.assert_allclose(body[1:4] / body[0], [config.com_bound_m, 0.0, 0.1])


def test_bad_model_error_and_adaptation_settings_name_the_key():
    with pytest.raises(ValueError, match="controller.model_error.upper_body_com_offset_m"):
        ModelErrorConfig(upper_body_com_offset_m=[0.0, 0.1]).validate()
    with pytest.raises(ValueError, match="controller.model_error.mass_fraction"):
        ModelErrorConfig(mass_fraction=-1.5).validate()
    with pytest.raises(ValueError, match="controller.model_adaptation.filter_cutoff_hz"):
        ModelAdaptationConfig(filter_cutoff_hz=0.0).validate()
    with pytest.raises(ValueError, match="torque_factor_min < 1 < torque_factor_max"):
        ModelAdaptationConfig(torque_factor_max=0.9).validate()


def test_the_model_error_and_the_estimate_reach_the_controllers_model():
    """``controller.model_error`` makes the controller's upper body lighter and off-centre as
    asked, and an estimate on ``upper_body_parameters`` replaces it in the kinematics (the total
    mass the centroidal PD and the TSID then use)."""
    from afc_drake.kinematics.com_kinematics import CenterOfMassKinematics  # noqa: PLC0415

    plant = make_model_plant(REEMC)
    m, com = body_mass_and_com(plant.GetBodyByName(REEMC.base_body), plant.CreateDefaultContext())
    total = plant.CalcTotalMass(plant.CreateDefaultContext())
    fk = CenterOfMassKinematics(plant, REEMC, upper_body_mass_fraction=-0.15, upper_body_com_offset_m=[0.03, 0, 0])
    m_model, com_model = fk.upper_body()
    assert m_model == pytest.approx(0.85 * m)
    np.testing.assert_allclose(com_model, com + [0.03, 0, 0])
    context = fk.CreateDefaultContext()
    q = standing_positions(plant, plant.CreateDefaultContext(), REEMC)
    fk.get_input_port(0).FixValue(context, np.concatenate([q, np.zeros(plant.num_velocities())]))
    assert fk.GetOutputPort("kinematics").Eval(context).mass_kg == pytest.approx(total - 0.15 * m)
    fk.GetInputPort("upper_body_parameters").FixValue(context, np.concatenate([[m + 5.0], com]))
    assert fk.GetOutputPort("kinematics").Eval(context).mass_kg == pytest.approx(total + 5.0)


@pytest.mark.parametrize("apply", [True, False])
def test_the_balance_diagram_runs_with_the_adaptation_wired_in(apply):
    """The estimator closes no algebraic loop (its outputs come from its state) and logs its
    estimates. Standing 2 s with the model right, nothing slides: a robot at rest cannot tell its
    load from its static friction, so the estimates must keep the (true) model they start from."""
    from afc_drake.analysis.metrics import compute  # noqa: PLC0415
    from afc_drake.robot.resources import scenario_path  # noqa: PLC0415
    from afc_drake.scenario import load_scenario  # noqa: PLC0415
    from afc_drake.simulation import simulate  # noqa: PLC0415

    scenario = load_scenario(scenario_path("squat"), [
        f"{{duration: 2.0, controller: {{reference: {{cycles: 0}}, "
        f"model_adaptation: {{enabled: true, apply_to_controller: {str(apply).lower()}}}}}, "
        "logging: {baseline_compensator: ''}}"])
    log, wall, _, station, _ = simulate(scenario, progress=False)
    metrics = compute(scenario, log, wall, station)
    assert not metrics["fell"]
    assert abs(metrics["model_upper_body_mass_error_fraction"]) < 0.005
    assert np.abs(metrics["model_upper_body_com_error_m"]).max() < 0.001
    assert np.asarray(log["controller_model_parameter_std_si"]).shape[1] == ParameterLayout(12).size


def test_mirrored_joints_share_their_parameters():
    """``tie_matrix``: with joint 1 mirroring joint 0 (of 3), the full vector repeats joint 0's
    factor and friction for joint 1 and keeps joint 2's own."""
    from afc_drake.adaptation.parameter_estimation import tie_matrix  # noqa: PLC0415

    T, keep = tie_matrix(3, [(0, 1)])
    L = ParameterLayout(3)
    assert T.shape == (L.size, 4 + 3 * 2) and len(keep) == 4 + 3 * 2
    phi_r = np.arange(T.shape[1], dtype=float)
    phi = T @ phi_r
    for group in (L.kappa, L.theta_c, L.theta_s):
        a, b, c = phi[group]
        assert a == b and c != a
    np.testing.assert_array_equal(phi[keep], phi_r)
    # The CoM height held: the first moment along z follows the mass.
    T, keep = tie_matrix(3, [], fixed_com_axes=[2], com_m=[0.0, 0.0, 0.2])
    phi = T @ np.arange(1.0, T.shape[1] + 1)
    assert phi[3] / phi[0] == pytest.approx(0.2) and 3 not in keep


def test_a_joint_at_rest_enters_at_its_estimated_factor_and_without_friction():
    """With joints at rest (``sliding`` 0), the regression still holds at the true parameters when
    those joints' factors are given (``kappa_rest``) and they lose no sliding friction."""
    rng = np.random.default_rng(4)
    truth, tc, model, mc = _true_robot_and_model(rng)
    q, v = _state(truth, rng)
    x = np.concatenate([q, v])
    kin_true, kin = compute_task_kinematics(truth, tc, x, REEMC), compute_task_kinematics(model, mc, x, REEMC)
    n = len(REEMC.joint_names)
    vdot = rng.uniform(-1.0, 1.0, 6 + n)
    vdot[0:3] = 0.0
    A = np.hstack([np.vstack([np.zeros((6, n)), np.eye(n)]), kin_true.J_c.T])
    tau_true = np.linalg.lstsq(A, kin_true.M @ vdot + kin_true.h, rcond=None)[0][:n]
    sliding = (np.arange(n) % 3 == 0).astype(float)
    kappa, theta_c, theta_s = rng.uniform(0.7, 1.2, n), rng.uniform(2.0, 8.0, n), rng.uniform(1.0, 6.0, n)
    friction = sliding * (theta_c * np.sign(kin.qdot_j) + theta_s * kin.qdot_j)
    tau_cmd = (tau_true + friction) / kappa
    m_model, com_model = body_mass_and_com(model.GetBodyByName(REEMC.base_body), mc)
    m_true, com_true = body_mass_and_com(truth.GetBodyByName(REEMC.base_body), tc)
    R_WB = quat_to_rotation(kin.base_quaternion_wxyz)
    Y, z, _ = base_row_regression(kin.M, kin.h, kin.J_c, vdot, tau_cmd, kin.qdot_j, R_WB,
                                  kin.base_angular_velocity_rps, np.concatenate([[m_model], m_model * com_model]),
                                  sliding, kappa)
    phi = np.concatenate([[m_true], m_true * com_true, np.where(sliding > 0, kappa, 123.0),
                          np.where(sliding > 0, theta_c, 123.0), np.where(sliding > 0, theta_s, 123.0)])
    np.testing.assert_allclose(Y @ phi, z, rtol=0, atol=1e-9 * np.abs(z).max())


def test_a_joint_that_never_moves_learns_its_factor_from_those_that_do():
    """The correlated prior of the factors: samples about joint 0 alone move joint 1's factor
    too, by the common share (prior covariance), and its variance shrinks."""
    config = ModelAdaptationConfig(torque_factor_prior_std=0.15, torque_factor_spread_std=0.05)
    phi, P0, _, lo, hi = prior(config, 50.0, [0.0, 0.0, 0.1], 2)
    L = ParameterLayout(2)
    Y = np.zeros((1, L.size))
    Y[0, L.kappa.start] = 100.0  # 100 N m on joint 0
    phi1, P1 = kalman_parameter_update(phi, P0, Y, np.array([80.0]), 1e-4 * np.eye(1), np.zeros(L.size),
                                       np.diag(P0).copy(), lo, hi)
    k0, k1 = phi1[L.kappa]
    assert k0 == pytest.approx(0.8, abs=1e-4)
    assert k1 == pytest.approx(1.0 - 0.2 * 0.15**2 / (0.15**2 + 0.05**2), abs=1e-3)
    assert P1[L.kappa.start + 1, L.kappa.start + 1] < P0[L.kappa.start + 1, L.kappa.start + 1]


def test_a_sliding_joint_slowing_to_reverse_stops_the_updates_and_a_resting_joint_that_dithers_does_not():
    """The motion classes of `motion_step` (still below 0.02 rad/s, sliding above 0.05): a joint
    that slides and slows into the band between is reversing (its friction is neither Coulomb nor
    static: no update); a joint at rest whose velocity wanders into the band (noise, or a
    feed-forward that rocks it) stays at rest, its friction static, and does not stop the
    others' updates; crossing a threshold changes the class (the hold-off starts)."""
    still, slide = 0.02, 0.05
    sliding, unsettled = motion_step(np.array([0.03, 0.03]), np.array([1.0, 0.0]), still, slide)
    np.testing.assert_array_equal(sliding, [1.0, 0.0])
    assert unsettled
    sliding, unsettled = motion_step(np.array([0.0, 0.04]), np.array([0.0, 0.0]), still, slide)
    np.testing.assert_array_equal(sliding, [0.0, 0.0])
    assert not unsettled
    sliding, unsettled = motion_step(np.array([0.0, -0.06]), np.array([0.0, 0.0]), still, slide)
    np.testing.assert_array_equal(sliding, [0.0, 1.0])
    assert unsettled
    sliding, unsettled = motion_step(np.array([0.0, 0.01]), np.array([0.0, 1.0]), still, slide)
    np.testing.assert_array_equal(sliding, [0.0, 0.0])
    assert unsettled


# --- The estimator's kernels, called directly (the block reaches them only in closed loops) ---


def test_the_low_pass_holds_a_constant_and_follows_a_step_geometrically():
    from afc_drake.adaptation.parameter_estimation import low_pass

    rng = np.random.default_rng(3)
    Y, z, alpha = rng.normal(size=(6, 7)), rng.normal(size=6), 0.8
    Y_f, z_f = low_pass(Y.copy(), z.copy(), Y, z, alpha)  # a constant passes unchanged
    np.testing.assert_allclose(Y_f, Y, rtol=1e-15)
    np.testing.assert_allclose(z_f, z, rtol=1e-15)
    Y_f, z_f = np.zeros((6, 7)), np.zeros(6)
    for _ in range(5):
        Y_f, z_f = low_pass(Y_f, z_f, Y, z, alpha)
    np.testing.assert_allclose(Y_f, (1.0 - alpha**5) * Y, rtol=1e-12)
    np.testing.assert_allclose(z_f, (1.0 - alpha**5) * z, rtol=1e-12)


def test_the_friction_feed_forward_is_coulomb_smoothed_plus_viscous():
    from afc_drake.adaptation.parameter_estimation import friction_feedforward_torque

    theta_c, theta_s, band = np.array([2.0, 0.5]), np.array([0.3, 0.1]), 0.01
    for qdot in (np.array([0.004, -0.02]), np.array([-1.0, 3.0])):
        tau = friction_feedforward_torque(theta_c, theta_s, qdot, band)
        np.testing.assert_allclose(tau, theta_c * np.tanh(qdot / band) + theta_s * qdot, rtol=1e-14)
        np.testing.assert_allclose(friction_feedforward_torque(theta_c, theta_s, -qdot, band), -tau, rtol=1e-14)
    fast = friction_feedforward_torque(theta_c, theta_s, np.array([1.0, -1.0]), band)
    np.testing.assert_allclose(fast, [2.0 + 0.3, -0.5 - 0.1], rtol=1e-12)  # tanh(100) = 1


def test_one_estimate_step_is_the_kalman_update_with_rest_noise_then_the_consistent_body():
    """With no ties (T = I) a step is `kalman_parameter_update` with the joints at rest's static
    friction W diag(var) W^T added to the noise, then the upper body's CoM clipped into its box;
    phi_r keeps the clipped body, and std is the square root of P's diagonal."""
    from afc_drake.adaptation.parameter_estimation import estimate_step

    n = 1
    p = 4 + 3 * n
    rng = np.random.default_rng(7)
    phi0 = np.array([10.0, 0.0, 0.0, 1.0, 1.0, 0.5, 0.1])
    P = np.diag(rng.uniform(0.5, 2.0, p))
    Y, z = rng.normal(size=(6, p)), rng.normal(size=6) * 5.0
    W, var = rng.normal(size=(6, n)), np.array([0.7])
    R_diag, Q, P_max = np.full(6, 0.2), np.full(p, 1e-3), np.full(p, 4.0)
    lo, hi = np.full(p, -1e3), np.full(p, 1e3)
    lo[0] = 1.0
    com0, bound = np.array([0.0, 0.0, 0.1]), 0.02
    phi_r, P_new, phi, std = estimate_step(phi0.copy(), P.copy(), Y, z, np.eye(p), W, var, R_diag, Q, P_max,
                                           lo, hi, com0, bound, np.arange(4, dtype=np.int64))
    R = np.diag(R_diag) + W @ np.diag(var) @ W.T
    phi_k, P_k = kalman_parameter_update(phi0.copy(), P.copy(), Y, z, R, Q, P_max, lo, hi)
    np.testing.assert_allclose(P_new, P_k, rtol=1e-12, atol=1e-15)
    expected = phi_k.copy()
    expected[:4] = consistent_body_parameters(phi_k[:4], com0, bound)
    assert not np.allclose(expected[:4], phi_k[:4])  # the body was clipped: the case is tested
    np.testing.assert_allclose(phi, expected, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(phi_r, expected, rtol=1e-12, atol=1e-15)
    com = phi[1:4] / phi[0]
    assert np.all(np.abs(com - com0) <= bound + 1e-12)
    np.testing.assert_allclose(std, np.sqrt(np.diag(P_k)), rtol=1e-12)


def test_before_any_update_the_block_outputs_its_prior():
    """`ModelParameterEstimator` before its first update: the upper body it was given (mass, CoM
    in the base frame), the fitted torque factors where there are some and their median elsewhere,
    the friction priors, the prior's standard deviations (a fixed CoM axis spreads only with the
    mass), and no feed-forward while ``friction_feedforward`` is off; the documented
    port sizes."""
    from afc_drake.adaptation.model_adaptation import ModelParameterEstimator  # noqa: PLC0415

    n = 12
    config = ModelAdaptationConfig(enabled=True, coulomb_prior_nm=1.5, viscous_prior_nms_per_rad=0.5, friction_feedforward=False,
                                   com_prior_std_m=[0.02, 0.0, 0.03])
    fitted = np.full(n, np.nan)
    fitted[[1, 2]] = [0.9, 0.96]
    com = np.array([0.01, -0.02, 0.25])
    block = ModelParameterEstimator(7 + 6 + n, 6 + n, 40.0, com, config, 0.005,
                                    mirror_pairs=[(k, k + 6) for k in range(6)], fitted_factors=fitted)
    context = block.CreateDefaultContext()
    out = {block.get_output_port(k).get_name(): block.get_output_port(k).Eval(context)
           for k in range(block.num_output_ports()) if block.get_output_port(k).get_name() != "friction_feedforward"}
    assert {k: v.size for k, v in out.items()} == {"upper_body_parameters": 4, "torque_factors": n,
                                                   "friction_parameters": 2 * n, "parameter_std": 4 + 3 * n}
    np.testing.assert_allclose(out["upper_body_parameters"], [40.0, *com], rtol=1e-12)
    factors = out["torque_factors"]
    np.testing.assert_allclose(factors[[1, 2]], [0.9, 0.96], rtol=1e-12)
    np.testing.assert_allclose(np.delete(factors, [1, 2]), np.median([0.9, 0.96]), rtol=1e-12)
    np.testing.assert_allclose(out["friction_parameters"], np.r_[np.full(n, 1.5), np.full(n, 0.5)], rtol=1e-12)
    std = out["parameter_std"]
    assert std[0] == pytest.approx(config.mass_prior_std_fraction * 40.0)
    # The CoM's y fixed: h_B,y = m p_y spreads only with the mass.
    assert std[2] == pytest.approx(abs(com[1]) * std[0]) and std[1] > std[2] and std[3] > std[2]
    L = ParameterLayout(n)
    np.testing.assert_allclose(std[L.theta_c], config.coulomb_prior_std_nm, rtol=1e-12)
    np.testing.assert_allclose(std[L.theta_s], config.viscous_prior_std_nms_per_rad, rtol=1e-12)
    block.get_input_port(block.GetInputPort("kinematics").get_index()).FixValue(context, None)
    np.testing.assert_array_equal(block.GetOutputPort("friction_feedforward").Eval(context), np.zeros(n))
