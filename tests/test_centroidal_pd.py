"""Centroidal PD, Eq. (4)-(7), and the constrained distribution: statics, signs, contact limits."""

import dataclasses

import numpy as np
import pytest
from gains import centroidal
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from afc_drake.balance.centroidal_config import CentroidalPdConfig
from afc_drake.balance.centroidal_pd import CentroidalPd, centroidal_pd, com_gains
from afc_drake.balance.contact_wrenches import (
    centers_of_pressure,
    constraint_margins,
    corner_forces,
    distribute_pseudoinverse,
    gravity_wrench,
    wrench_map,
)
from afc_drake.balance.wrench_qp import ContactWrenchQp
from afc_drake.kinematics.com_kinematics import CenterOfMassKinematics, compute_task_kinematics
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.robot.description import describe
from afc_drake.robot.models import standing_positions

REEMC = describe("reemc_c")

G = 9.81
UPRIGHT = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def plant():
    return make_model_plant("reemc_c")


def standing_state(plant, roll_rad=0.0):
    """Bent-knee stance at rest; with ``roll_rad`` the whole robot is rolled about world x."""
    ctx = plant.CreateDefaultContext()
    q = standing_positions(plant, ctx, "reemc_c", hip_pitch_rad=-0.3, knee_rad=0.6)
    if roll_rad:
        plant.SetPositions(ctx, q)
        base = plant.GetBodyByName(REEMC.base_body)
        X = plant.EvalBodyPoseInWorld(ctx, base)
        R = RollPitchYaw(roll_rad, 0, 0).ToRotationMatrix() @ X.rotation()
        plant.SetFreeBodyPose(ctx, base, RigidTransform(R, X.translation()))
        q = plant.GetPositions(ctx)
    return np.concatenate([q, np.zeros(plant.num_velocities())])


def holding_reference(kin):
    """Hold the current CoM at rest."""
    return np.concatenate([kin.com_position_m, np.zeros(6)])


@pytest.fixture(scope="module")
def standing(plant):
    return compute_task_kinematics(plant, plant.CreateDefaultContext(), standing_state(plant), "reemc_c")


def test_wrench_map_is_the_wrench_about_the_com():
    """X F equals the sum of forces and of moments about the CoM computed point by point."""
    rng = np.random.default_rng(0)
    soles = rng.standard_normal((2, 3))
    com = rng.standard_normal(3)
    F = rng.standard_normal(12)
    total_f = F[0:3] + F[6:9]
    total_n = sum(
        F[6 * k + 3 : 6 * k + 6] + np.cross(soles[k] - com, F[6 * k : 6 * k + 3]) for k in range(2)
    )
    np.testing.assert_allclose(
        wrench_map(soles, com) @ F, np.concatenate([total_f, total_n]), atol=1e-12
    )


@pytest.mark.parametrize("distribution", ["pseudoinverse", "qp"])
def test_static_equilibrium_carries_the_weight(standing, distribution):
    """At rest on the reference, e^d = 0 and the soles carry m g with no moment about the CoM."""
    config = centroidal(distribution=distribution)
    error = centroidal_pd(config, standing, holding_reference(standing), UPRIGHT)
    np.testing.assert_allclose(error.e_d, 0.0, atol=1e-9)
    np.testing.assert_allclose(error.sigma, 0.0, atol=1e-12)
    X = wrench_map(standing.sole_positions_m, standing.com_position_m)
    target = error.e_d - gravity_wrench(standing.mass_kg)
    if distribution == "pseudoinverse":
        F, rtol = distribute_pseudoinverse(X, target), 1e-6
    else:
        F, ok = ContactWrenchQp(config, REEMC.sole_rectangles_m).solve(X, target, standing.sole_rotations)
        assert ok
        rtol = 10 * config.qp_tolerance  # solver tolerance (plus regularisation ~1e-6 of F)
    weight = standing.mass_kg * G
    np.testing.assert_allclose(F[0:3] + F[6:9], [0.0, 0.0, weight], rtol=0, atol=rtol * weight)
    np.testing.assert_allclose(X @ F, target, rtol=0, atol=rtol * weight)
    assert np.all(constraint_margins(config, REEMC.sole_rectangles_m, standing.sole_rotations, F) > 0.0)


def test_qp_equals_pseudoinverse_when_no_limit_binds(standing):
    """With no contact limit active, the regularised QP is the minimum-norm split of Eq. (7)."""
    config = centroidal(distribution="qp")
    X = wrench_map(standing.sole_positions_m, standing.com_position_m)
    target = np.array([5.0, -8.0, 20.0, 3.0, -2.0, 1.0]) - gravity_wrench(standing.mass_kg)
    F_pinv = distribute_pseudoinverse(X, target)
    assert np.all(constraint_margins(config, REEMC.sole_rectangles_m, standing.sole_rotations, F_pinv) > 1.0)
    F_qp, ok = ContactWrenchQp(config, REEMC.sole_rectangles_m).solve(X, target, standing.sole_rotations)
    assert ok
    weight = standing.mass_kg * G
    np.testing.assert_allclose(X @ F_qp, target, atol=10 * config.qp_tolerance * weight)
    # The internal wrench is left to the (small) regularisation: equal to ~0.02% of the weight.
    np.testing.assert_allclose(F_qp, F_pinv, atol=2e-4 * weight)


@pytest.mark.parametrize("roll_rad", [0.05, -0.05])
def test_pelvis_roll_is_rotated_back(plant, roll_rad):
    """A rolled pelvis (held upright by the reference) gets a centroidal angular momentum rate
    about x of the opposite sign, Eq. (6) with Q_e = Q Q_d^{-1}, and the soles deliver it."""
    config = centroidal()
    x = standing_state(plant, roll_rad)
    kin = compute_task_kinematics(plant, plant.CreateDefaultContext(), x, "reemc_c")
    assert kin.base_quaternion_wxyz[1] * roll_rad > 0.0  # really rolled that way
    error = centroidal_pd(config, kin, holding_reference(kin), UPRIGHT)
    L_dot = error.e_d[3:6]
    assert L_dot[0] * roll_rad < 0.0
    # Small angle: a rotational spring of stiffness K_PO.
    assert L_dot[0] == pytest.approx(-config.kp_orientation_nm_per_rad * roll_rad, rel=1e-3)
    np.testing.assert_allclose(L_dot[1:], 0.0, atol=1e-3 * abs(L_dot[0]))
    # The sliding variable is actual minus desired: positive roll error, positive sigma_x.
    assert error.sigma[3] * roll_rad > 0.0
    X = wrench_map(kin.sole_positions_m, kin.com_position_m)
    F = distribute_pseudoinverse(X, error.e_d - gravity_wrench(kin.mass_kg))
    H_dot = X @ F + gravity_wrench(kin.mass_kg)  # Eq. (5)
    np.testing.assert_allclose(H_dot, error.e_d, atol=1e-8)


def test_rolling_back_reduces_the_error(plant):
    """Integrating the commanded Ldot about a pure roll axis decreases the roll: Ldot opposes the
    error and, with the pelvis rolling at the speed Ldot pushes towards, the damping opposes it."""
    config = centroidal()
    kin = compute_task_kinematics(plant, plant.CreateDefaultContext(), standing_state(plant, 0.05), "reemc_c")
    moving = dataclasses.replace(kin, base_angular_velocity_rps=np.array([0.2, 0.0, 0.0]))
    e = centroidal_pd(config, moving, holding_reference(kin), UPRIGHT).e_d
    expected = -config.kp_orientation_nm_per_rad * 0.05 - config.kd_orientation_nms_per_rad * 0.2
    assert e[3] == pytest.approx(expected, rel=1e-3)


def test_com_pd_and_sigma_are_consistent(standing):
    """CoM error restores (N per m of K_PC), feed-forward adds m a_d, and the feedback part of
    e^d is -K_D sigma, Eq. (6) and (13)."""
    config = centroidal()
    ref = holding_reference(standing)
    offset = np.array([0.01, -0.02, 0.005])
    ref[0:3] -= offset  # actual is above/beside the desired by `offset`
    ref[3:6] = [0.1, 0.0, -0.05]
    ref[6:9] = [0.0, 0.0, 0.3]
    error = centroidal_pd(config, standing, ref, UPRIGHT)
    v_err = standing.com_velocity_mps - ref[3:6]
    np.testing.assert_allclose(
        error.sigma[0:3], v_err + config.kp_com_n_per_m / config.kd_com_ns_per_m * offset
    )
    feedback = error.e_d[0:3] - standing.mass_kg * ref[6:9]
    np.testing.assert_allclose(feedback, -config.kd_com_ns_per_m * error.sigma[0:3], rtol=1e-12)
    # The position part restores: it pushes against the offset.
    np.testing.assert_allclose(
        feedback + config.kd_com_ns_per_m * v_err, -config.kp_com_n_per_m * offset, rtol=1e-12
    )


@pytest.mark.parametrize("kp_o, kd_o", [(1000.0, 200.0), (400.0, 50.0)])
def test_every_row_of_sigma_is_the_velocity_error_plus_kd_inverse_kp_times_the_pose_error(
        standing, kp_o, kd_o):
    """Eq. (13), "Scaling": sigma = [(rdot - rdot_d) + K_DC^-1 K_PC (r - r_d);
    (w - w_d) + K_DO^-1 K_PO 2 eta eps], and the feedback part of e^d (Eq. (6)) is -K_D sigma row
    by row. The truth is built independently: the desired orientation is the actual one turned back
    by a known angle theta about a known axis a (world), so Q_e = Q Q_d^-1 = (cos theta/2,
    sin theta/2 a) and 2 eta eps = sin(theta) a exactly; K_PC, K_DC differ per axis."""
    config = centroidal(kp_orientation_nm_per_rad=kp_o, kd_orientation_nms_per_rad=kd_o,
                                kp_com_horizontal_n_per_m=774.0, kd_com_horizontal_ns_per_m=464.4)
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    theta = 0.4  # rad: large enough that sin(theta) != theta
    Q = Quaternion(standing.base_quaternion_wxyz / np.linalg.norm(standing.base_quaternion_wxyz))
    Q_d = (AngleAxis(-theta, axis).quaternion().multiply(Q))  # Q_e = Q Q_d^-1 = Exp(theta a)
    w, w_d = np.array([0.2, -0.1, 0.05]), np.array([-0.03, 0.04, 0.1])
    moving = dataclasses.replace(standing, base_angular_velocity_rps=w)
    r_err, v_err = np.array([0.01, -0.02, 0.005]), np.array([-0.1, 0.05, 0.02])
    ref = holding_reference(standing)
    ref[0:3] -= r_err
    ref[3:6] = standing.com_velocity_mps - v_err
    error = centroidal_pd(config, moving, ref, np.concatenate([Q_d.wxyz(), w_d]))

    kp_c, kd_c = np.array([774.0, 774.0, config.kp_com_n_per_m]), np.array([464.4, 464.4, config.kd_com_ns_per_m])
    np.testing.assert_allclose(error.sigma[0:3], v_err + kp_c / kd_c * r_err, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(error.sigma[3:6], (w - w_d) + kp_o / kd_o * np.sin(theta) * axis,
                               rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(error.e_d[3:6], -kp_o * np.sin(theta) * axis - kd_o * (w - w_d),
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(error.e_d[0:3], -kd_c * error.sigma[0:3], rtol=1e-12)
    np.testing.assert_allclose(error.e_d[3:6], -kd_o * error.sigma[3:6], rtol=1e-12)


def test_horizontal_com_gains_soften_x_and_y_only(standing):
    """K_PC = diag(kp_h, kp_h, kp), K_DC likewise (Eq. (6) with diagonal gain matrices): the
    horizontal restoring force is the soft gain's, the vertical the default's, and the feedback
    is still -K_DC sigma per axis with K_DC^{-1} K_PC of Eq. (13)."""
    stiff = centroidal()
    soft = dataclasses.replace(stiff, kp_com_horizontal_n_per_m=774.0, kd_com_horizontal_ns_per_m=464.4)
    kp, kd = com_gains(soft)
    np.testing.assert_array_equal(kp, [774.0, 774.0, stiff.kp_com_n_per_m])
    np.testing.assert_array_equal(kd, [464.4, 464.4, stiff.kd_com_ns_per_m])
    for config in (stiff, dataclasses.replace(stiff, kp_com_horizontal_n_per_m=None)):
        np.testing.assert_array_equal(com_gains(config)[0], np.full(3, stiff.kp_com_n_per_m))
    ref = holding_reference(standing)
    offset = np.array([0.01, -0.02, 0.005])
    ref[0:3] -= offset
    ref[3:6] = [0.1, 0.2, -0.05]  # desired velocity: actual minus desired is -ref[3:6]
    error = centroidal_pd(soft, standing, ref, UPRIGHT)
    v_err = standing.com_velocity_mps - ref[3:6]
    np.testing.assert_allclose(error.e_d[0:3], -kp * offset - kd * v_err, rtol=1e-12)
    np.testing.assert_allclose(error.e_d[2], centroidal_pd(stiff, standing, ref, UPRIGHT).e_d[2])
    np.testing.assert_allclose(error.e_d[0:3], -kd * error.sigma[0:3], rtol=1e-12)


def test_soft_horizontal_com_delivers_the_push_recovery_wrench_with_every_corner_loaded(standing):
    """The admittance of the centroidal task (kp_com_horizontal_n_per_m): at the end of a 15 N s
    lateral push the CoM moves at v = 15 N s / m sideways and has drifted a = 150 N / m over
    the 0.1 s, ~9 mm. The stiff CoM (15 rad/s) asks for K_DC v + K_PC d ~ 570 N sideways, a roll
    moment about the CoM (Eq. (5)) no stance with every sole corner loaded can carry: the QP
    delivers only part of it. The soft one (3 rad/s) asks for ~90 N, which the QP delivers
    with every corner above 25 N and the weight carried."""
    m = standing.mass_kg
    v_mps = 15.0 / m
    drift_m = 0.5 * (150.0 / m) * 0.1**2
    moving = dataclasses.replace(standing, com_velocity_mps=np.array([0.0, v_mps, 0.0]))
    ref = holding_reference(standing)
    ref[1] -= drift_m
    X = wrench_map(standing.sole_positions_m, standing.com_position_m)
    R = standing.sole_rotations
    corners = centroidal(distribution="qp", cop_region="corners", min_corner_force_n=25.0)
    soft = dataclasses.replace(corners, kp_com_horizontal_n_per_m=774.0, kd_com_horizontal_ns_per_m=464.4)
    delivered = {}
    for name, config in (("stiff", corners), ("soft", soft)):
        target = centroidal_pd(config, moving, ref, UPRIGHT).e_d - gravity_wrench(m)
        F, ok = ContactWrenchQp(config, REEMC.sole_rectangles_m).solve(X, target, R)
        assert ok
        assert constraint_margins(config, REEMC.sole_rectangles_m, R, F)[2] >= 25.0 - 1e-4  # weakest corner, N
        delivered[name] = (X @ F, target)
    wrench, target = delivered["stiff"]
    assert target[1] < -500.0 and np.linalg.norm(wrench - target) > 100.0  # ~250 short
    wrench, target = delivered["soft"]
    assert -100.0 < target[1] < -80.0
    # Delivered up to the trade against the internal-wrench regularisation (the corner limits
    # touch: the split that keeps them costs internal wrench), ~0.03 N of 850.
    assert np.linalg.norm(wrench - target) < 0.1
    assert wrench[2] == pytest.approx(m * G, rel=1e-4)  # vertical balance: m g


def test_a_costly_internal_wrench_keeps_the_saturated_split_off_the_light_soles_limits(standing):
    """Past what the corners can carry (a 139 N lateral request: the soft CoM's answer ~0.15 s
    after a 30 N s push), the QP with the default regularization (1e-5) delivers the most it can:
    the whole weight but the corners' minimum onto one sole and the other sole's tangential force
    at its friction bound, where a compliant contact slips. With 0.01 (the push settings) it
    stops short: the light sole keeps ~230 N and half its friction, the lateral force comes
    within 15 % and the rest of the shortfall is a roll moment, which the body takes as a roll."""
    m = standing.mass_kg
    X = wrench_map(standing.sole_positions_m, standing.com_position_m)
    R = standing.sole_rotations
    target = np.array([0.0, -139.0, 0.0, 0.0, 0.0, 0.0]) - gravity_wrench(m)
    split = {}
    for rho in (1e-5, 1e-2):
        config = centroidal(distribution="qp", cop_region="corners", min_corner_force_n=25.0,
                                    regularization=rho)
        F, ok = ContactWrenchQp(config, REEMC.sole_rectangles_m).solve(X, target, R)
        assert ok
        margins = constraint_margins(config, REEMC.sole_rectangles_m, R, F)
        assert min(margins) >= -1e-4  # every limit holds
        light = int(np.argmin(F[[2, 8]]))
        friction_use = np.abs(F[6 * light:6 * light + 2]).max() / (config.friction_coefficient * F[6 * light + 2])
        split[rho] = (F[6 * light + 2], friction_use, X @ F)
    f_z, use, _ = split[1e-5]
    assert f_z == pytest.approx(4 * 25.0, abs=0.5) and use == pytest.approx(1.0, abs=1e-3)
    f_z, use, delivered = split[1e-2]
    assert f_z > 200.0 and use < 0.6
    assert delivered[1] == pytest.approx(-139.0, rel=0.15)
    assert delivered[2] == pytest.approx(m * G, rel=5e-3)  # the weight is carried (1.3 N over)
    assert delivered[3] < -10.0  # the rest of the shortfall: a roll moment


def roll_moment_request(standing, roll_moment_nm):
    """A large roll-moment request about the CoM, as a lateral push would cause."""
    X = wrench_map(standing.sole_positions_m, standing.com_position_m)
    e_d = np.array([0.0, 0.0, 0.0, roll_moment_nm, 0.0, 0.0])
    return X, e_d - gravity_wrench(standing.mass_kg)


def cop_inside(cops, margin):
    return all(
        REEMC.sole_rectangles_m[k][0] + margin <= cops[k, 0] <= REEMC.sole_rectangles_m[k][1] - margin
        and REEMC.sole_rectangles_m[k][2] + margin <= cops[k, 1] <= REEMC.sole_rectangles_m[k][3] - margin
        for k in range(2)
    )


def test_qp_keeps_cop_in_the_sole_where_the_pseudoinverse_does_not(standing):
    config = centroidal(distribution="qp")
    X, target = roll_moment_request(standing, 80.0)
    F_pinv = distribute_pseudoinverse(X, target)
    F_qp, ok = ContactWrenchQp(config, REEMC.sole_rectangles_m).solve(X, target, standing.sole_rotations)
    assert ok
    R = standing.sole_rotations
    # Eq. (7) puts the moment into the sole moments: both CoPs leave their soles.
    assert not cop_inside(centers_of_pressure(R, F_pinv), 0.0)
    assert constraint_margins(config, REEMC.sole_rectangles_m, R, F_pinv)[2] < 0.0
    # The QP shifts weight between the feet instead, keeping every CoP inside with its margin ...
    tol = 1e-6
    assert cop_inside(centers_of_pressure(R, F_qp), config.cop_margin_m - tol)
    margins = constraint_margins(config, REEMC.sole_rectangles_m, R, F_qp)
    assert margins[0] >= -tol and margins[1] >= -tol and margins[2] > 0.0
    assert F_qp[2] > F_pinv[2] + 100.0  # more weight on the left foot (positive roll moment)
    # ... and still delivers the request, which is feasible (within 0.1%: the regularisation
    # of the internal wrench the limits need costs a little).
    np.testing.assert_allclose(X @ F_qp, target, atol=1e-3 * 80.0)


def test_qp_respects_unilateral_and_friction_when_the_request_is_infeasible(standing):
    """A request that would need a pulling foot and too much tangential force: the QP stays within
    the minimum normal force and the friction pyramid, and does its best on the rest."""
    config = centroidal(distribution="qp", torsion_coefficient_m=0.02)
    X = wrench_map(standing.sole_positions_m, standing.com_position_m)
    target = np.array([600.0, 0.0, 0.0, 400.0, 0.0, 50.0]) - gravity_wrench(standing.mass_kg)
    F, ok = ContactWrenchQp(config, REEMC.sole_rectangles_m).solve(X, target, standing.sole_rotations)
    assert ok
    for k in range(2):
        f, n = F[6 * k : 6 * k + 3], F[6 * k + 3 : 6 * k + 6]
        assert f[2] >= config.min_normal_force_n - 1e-4
        assert abs(f[0]) <= config.friction_coefficient * f[2] + 1e-4
        assert abs(f[1]) <= config.friction_coefficient * f[2] + 1e-4
        assert abs(n[2]) <= config.torsion_coefficient_m * f[2] + 1e-4
    assert min(constraint_margins(config, REEMC.sole_rectangles_m, standing.sole_rotations, F)) >= -1e-4
    F_pinv = distribute_pseudoinverse(X, target)
    pinv_margins = constraint_margins(config, REEMC.sole_rectangles_m, standing.sole_rotations, F_pinv)
    assert pinv_margins[1] < 0.0 and pinv_margins[2] < 0.0  # Eq. (7) slips and tips


def test_solver_clarabel_agrees_with_osqp(standing):
    X, target = roll_moment_request(standing, 80.0)
    solutions = {}
    for solver in ("osqp", "clarabel"):
        qp = ContactWrenchQp(centroidal(distribution="qp", qp_solver=solver), REEMC.sole_rectangles_m)
        solutions[solver], ok = qp.solve(X, target, standing.sole_rotations)
        assert ok
    F_o, F_c = solutions["osqp"], solutions["clarabel"]
    # Same delivered wrench and weight split; the internal wrench is only as sharp as its small
    # regularisation makes it, so it is not compared.
    np.testing.assert_allclose(X @ F_o, X @ F_c, atol=1e-3 * 80.0)
    np.testing.assert_allclose(F_o[[2, 8]], F_c[[2, 8]], atol=0.1)


@pytest.mark.parametrize("distribution", ["pseudoinverse", "qp"])
def test_system_in_a_diagram(plant, distribution):
    """FK -> centroidal PD: ports, the optional orientation reference, and a static stance."""
    x = standing_state(plant, roll_rad=0.03)
    builder = DiagramBuilder()
    fk = builder.AddSystem(CenterOfMassKinematics(plant, "reemc_c"))
    pd = builder.AddSystem(CentroidalPd(centroidal(distribution=distribution), sole_rectangles_m=REEMC.sole_rectangles_m))
    state = builder.AddSystem(ConstantVectorSource(x))
    kin0 = compute_task_kinematics(plant, plant.CreateDefaultContext(), x, "reemc_c")
    ref = builder.AddSystem(ConstantVectorSource(holding_reference(kin0)))
    builder.Connect(state.get_output_port(), fk.GetInputPort("state_estimate"))
    builder.Connect(fk.GetOutputPort("kinematics"), pd.GetInputPort("kinematics"))
    builder.Connect(ref.get_output_port(), pd.GetInputPort("com_reference"))
    diagram = builder.Build()
    ctx = pd.GetMyContextFromRoot(diagram.CreateDefaultContext())
    F = pd.GetOutputPort("desired_wrenches").Eval(ctx)
    e_d = pd.GetOutputPort("task_error").Eval(ctx)
    sigma = pd.GetOutputPort("sliding_sigma").Eval(ctx)
    status = pd.GetOutputPort("constraint_status").Eval(ctx)
    assert e_d[3] < 0.0 and sigma[3] > 0.0  # upright held when no orientation reference is wired
    np.testing.assert_allclose((F[0:3] + F[6:9])[2], kin0.mass_kg * G + e_d[2], rtol=1e-5)
    expected = constraint_margins(centroidal(), REEMC.sole_rectangles_m, kin0.sole_rotations, F)
    np.testing.assert_allclose(status, expected)
    if distribution == "qp":
        assert np.all(status > -1e-6)
    # An orientation reference equal to the actual pose removes the orientation error.
    pd_ctx = pd.CreateDefaultContext()
    pd.GetInputPort("kinematics").FixValue(pd_ctx, kin0)
    pd.GetInputPort("com_reference").FixValue(pd_ctx, holding_reference(kin0))
    pd.GetInputPort("orientation_reference").FixValue(
        pd_ctx, np.concatenate([kin0.base_quaternion_wxyz, kin0.base_angular_velocity_rps])
    )
    np.testing.assert_allclose(pd.GetOutputPort("task_error").Eval(pd_ctx), 0.0, atol=1e-9)


@pytest.mark.parametrize(
    "field,value",
    [
        ("kp_com_n_per_m", 0.0),
        ("kd_orientation_nms_per_rad", -1.0),
        ("distribution", "lsq"),
        ("qp_solver", "gurobi"),
        ("min_normal_force_n", -1.0),
        ("cop_margin_m", 0.5),
        ("wrench_weights", [1.0, 1.0]),
        ("cop_region", "circle"),
        ("min_corner_force_n", -1.0),
        ("kp_com_horizontal_n_per_m", 0.0),
        ("kd_com_horizontal_ns_per_m", -1.0),
    ],
)
def test_config_validation_names_field(field, value):
    with pytest.raises(ValueError, match=f"centroidal_pd.{field}"):
        CentroidalPd(centroidal(**{field: value}), sole_rectangles_m=REEMC.sole_rectangles_m)


def test_config_loads_from_yaml():
    from pydrake.common.yaml import yaml_load_typed

    config = yaml_load_typed(
        schema=CentroidalPdConfig, data="{distribution: qp, wrench_weights: [1, 1, 1, 2, 2, 2]}"
    )
    assert config.distribution == "qp" and config.wrench_weights[3] == 2.0
    assert config.kp_com_horizontal_n_per_m is None and config.kd_com_horizontal_ns_per_m is None
    config.validate()
    soft = yaml_load_typed(schema=CentroidalPdConfig, data="{kp_com_horizontal_n_per_m: 774.0}")
    assert soft.kp_com_horizontal_n_per_m == 774.0 and soft.kd_com_horizontal_ns_per_m is None
    soft.validate()


def test_corner_forces_are_the_sole_wrench_of_four_equal_springs():
    """The four plane-model corner forces carry f_z and the moments about the sole origin; their
    plane is that of a rigid sole's penetrations (one least-squares plane, no residual)."""
    rng = np.random.default_rng(0)
    for k, side in enumerate(("left", "right")):
        corners = REEMC.sole_corners(side)
        f_z, n_x, n_y = 500.0, *(20.0 * rng.standard_normal(2))
        f = corner_forces(REEMC.sole_rectangles_m[k], f_z, n_x, n_y)
        assert f.sum() == pytest.approx(f_z)
        assert (f * corners[:, 1]).sum() == pytest.approx(n_x)  # n_x = sum y_i f_i
        assert -(f * corners[:, 0]).sum() == pytest.approx(n_y)  # n_y = -sum x_i f_i
        plane = np.column_stack([np.ones(4), corners[:, 0], corners[:, 1]])
        coef, *_ = np.linalg.lstsq(plane, f, rcond=None)
        np.testing.assert_allclose(plane @ coef, f, atol=1e-9)


def test_every_corner_is_loaded_exactly_inside_the_diamond():
    """All four corner forces >= 0 iff |x_p - x_c| / a + |y_p - y_c| / b <= 1 (CoP x_p, y_p)."""
    rng = np.random.default_rng(1)
    x_min, x_max, y_min, y_max = REEMC.sole_rectangles_m[0]
    x_c, a, y_c, b = (x_min + x_max) / 2, (x_max - x_min) / 2, (y_min + y_max) / 2, (y_max - y_min) / 2
    inside_rectangle_outside_diamond = 0
    for x_p, y_p in zip(rng.uniform(x_min, x_max, 400), rng.uniform(y_min, y_max, 400)):
        f = corner_forces(REEMC.sole_rectangles_m[0], 400.0, y_p * 400.0, -x_p * 400.0)
        in_diamond = abs(x_p - x_c) / a + abs(y_p - y_c) / b <= 1.0
        assert (f.min() >= -1e-9) == in_diamond
        inside_rectangle_outside_diamond += not in_diamond
    assert inside_rectangle_outside_diamond > 100  # the rectangle alone would let corners lift


def test_qp_with_corner_limits_keeps_every_corner_loaded(standing):
    """A roll moment the rectangle limits deliver by lifting corners: with ``cop_region:
    corners`` every corner keeps its minimum, at the cost of delivering less of the request."""
    X, target = roll_moment_request(standing, 110.0)
    R = standing.sole_rotations

    def weakest_corner(F):
        weakest = np.inf
        for k in range(2):
            f_S, n_S = R[k].T @ F[6 * k : 6 * k + 3], R[k].T @ F[6 * k + 3 : 6 * k + 6]
            weakest = min(weakest, corner_forces(REEMC.sole_rectangles_m[k], f_S[2], n_S[0], n_S[1]).min())
        return weakest

    rectangle = centroidal(distribution="qp")
    F_rect, ok = ContactWrenchQp(rectangle, REEMC.sole_rectangles_m).solve(X, target, R)
    assert ok and weakest_corner(F_rect) < 0.0
    corners = centroidal(distribution="qp", cop_region="corners", min_corner_force_n=25.0)
    F_corn, ok = ContactWrenchQp(corners, REEMC.sole_rectangles_m).solve(X, target, R)
    assert ok and weakest_corner(F_corn) >= 25.0 - 1e-4
    assert constraint_margins(corners, REEMC.sole_rectangles_m, R, F_corn)[2] >= 25.0 - 1e-4  # margin = weakest corner, N
    residual = lambda F: np.linalg.norm(X @ F - target)  # noqa: E731
    assert residual(F_corn) > residual(F_rect)
