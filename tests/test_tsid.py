"""TSID, Eq. (2): the torque that realises desired contact wrenches, checked against Drake."""

import numpy as np
import pytest
from pydrake.geometry import HalfSpace
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import MultibodyForces
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from stances import bent_knee_stance

from afc_drake.balance.contact_wrenches import distribute_pseudoinverse, gravity_wrench, wrench_map
from afc_drake.balance.tsid import TsidConfig, TsidTorqueSolver, solve_tsid, tsid_torque
from afc_drake.kinematics.com_kinematics import compute_task_kinematics, paper_to_drake_order
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.robot import models
from afc_drake.robot.description import describe
from afc_drake.robot.models import standing_positions

REEMC = describe("reemc_c")

DAMPING = 1.0
PLANT_STEP_S = 1e-3


@pytest.fixture(scope="module")
def model():
    return make_model_plant("reemc_c")


def random_kinematics(plant, seed):
    rng = np.random.default_rng(seed)
    q, v, ctx = bent_knee_stance(plant, rng, joint_sigma_rad=0.05, velocity_sigma=1.0)
    return compute_task_kinematics(plant, ctx, np.concatenate([q, v]), "reemc_c"), ctx, rng


def static_wrenches(kin, e_d=np.zeros(6)):
    """The Eq. (7) split of e^d - F_g (world, WRENCH_ORDER)."""
    X = wrench_map(kin.sole_positions_m, kin.com_position_m)
    return distribute_pseudoinverse(X, e_d - gravity_wrench(kin.mass_kg))


def test_agrees_with_drake_inverse_dynamics(model):
    """Drake's inverse dynamics, given Eq. (2)'s accelerations and F^d as external sole wrenches,
    needs no base force and exactly tau^d + D qdot_j at the joints; the soles do not accelerate."""
    plant = model
    kin, ctx, rng = random_kinematics(plant, 0)
    F_d = static_wrenches(kin) + 20.0 * rng.standard_normal(12)
    sol = solve_tsid(kin.M, kin.h, kin.J_c, kin.Jcdot_v, F_d, kin.qdot_j, DAMPING)
    vdot = np.concatenate([sol.vdot_base, sol.qddot_j])
    forces = MultibodyForces(plant)
    plant.CalcForceElementsContribution(ctx, forces)  # gravity
    for k, name in enumerate(REEMC.sole_frames):
        frame = plant.GetFrameByName(name)
        assert frame.is_body_frame()
        wrench = paper_to_drake_order(F_d[6 * k : 6 * k + 6])  # [torque; force] about the origin
        frame.body().AddInForceInWorld(ctx, SpatialForce(wrench[0:3], wrench[3:6]), forces)
    tau_id = plant.CalcInverseDynamics(ctx, vdot, forces)
    np.testing.assert_allclose(tau_id[:6], 0.0, atol=1e-8)
    np.testing.assert_allclose(tau_id[6:], sol.tau + DAMPING * kin.qdot_j, atol=1e-8)
    np.testing.assert_allclose(kin.J_c @ vdot + kin.Jcdot_v, 0.0, atol=1e-8)  # Eq. (1b)
    assert np.abs(kin.qdot_j).max() > 0.1  # the damping term was exercised


def test_null_space_acceleration_only_where_contacts_leave_freedom(model):
    """qddot_j0 changes nothing in double support (J_c S_bar square, full rank); with one sole it
    moves the joints without changing that sole's acceleration (Eq. (1b) still holds)."""
    kin, _, rng = random_kinematics(model, 1)
    F_d = static_wrenches(kin)
    qddot_j0 = rng.standard_normal(kin.num_joints)
    args = (kin.M, kin.h, kin.J_c, kin.Jcdot_v, F_d, kin.qdot_j, DAMPING)
    np.testing.assert_allclose(
        tsid_torque(*args, qddot_j0=qddot_j0), tsid_torque(*args), rtol=1e-9, atol=1e-8
    )
    left = (kin.M, kin.h, kin.J_c[:6], kin.Jcdot_v[:6], F_d[:6], kin.qdot_j, DAMPING)
    with_null = solve_tsid(*left, qddot_j0=qddot_j0)
    without = solve_tsid(*left)
    assert np.linalg.norm(with_null.qddot_j - without.qddot_j) > 1e-3
    for sol in (with_null, without):
        vdot = np.concatenate([sol.vdot_base, sol.qddot_j])
        np.testing.assert_allclose(kin.J_c[:6] @ vdot + kin.Jcdot_v[:6], 0.0, atol=1e-8)


def sole_wrenches_from_contact_results(plant, plant_ctx):
    """Sum of contact forces on each sole and their moment about the sole origin (world)."""
    results = plant.get_contact_results_output_port().Eval(plant_ctx)
    out = np.zeros(12)
    for k, name in enumerate(REEMC.sole_frames):
        frame = plant.GetFrameByName(name)
        p_WS = frame.CalcPoseInWorld(plant_ctx).translation()
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            if info.bodyB_index() == frame.body().index():
                f = info.contact_force()  # on body B
            elif info.bodyA_index() == frame.body().index():
                f = -info.contact_force()
            else:
                continue
            out[6 * k : 6 * k + 3] += f
            out[6 * k + 3 : 6 * k + 6] += np.cross(info.contact_point() - p_WS, f)
    return out


def test_exact_model_realises_desired_wrenches_on_sap_plant(model):
    """For the exact model, tau^d applied open loop to a SAP plant standing on flat ground yields
    the desired sole wrenches (forces and moments about the sole origins, within 5%)."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(
        MultibodyPlantConfig(
            time_step=PLANT_STEP_S, discrete_contact_approximation="sap", contact_model="point"
        ),
        builder,
    )
    models.add_robot(plant, "reemc_c")
    plant.RegisterCollisionGeometry(
        plant.world_body(), RigidTransform(), HalfSpace(), "ground", CoulombFriction(1.0, 1.0)
    )
    plant.Finalize()
    diagram = builder.Build()
    simulator = Simulator(diagram)
    plant_ctx = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    q0 = standing_positions(plant, plant_ctx, "reemc_c", hip_pitch_rad=-0.3, knee_rad=0.6)
    plant.SetPositions(plant_ctx, q0)
    model_ctx = model.CreateDefaultContext()
    actuation = plant.get_actuation_input_port()

    def kinematics():
        return compute_task_kinematics(model, model_ctx, plant.GetPositionsAndVelocities(plant_ctx), "reemc_c")

    # Settle into contact (~0.3 s): the static Eq. (7) split through Eq. (2) as gravity
    # compensation, plus a joint PD hold.
    F_hold = static_wrenches(kinematics())
    kp, kd = 300.0, 10.0
    for step in range(300):
        kin = kinematics()
        tau = tsid_torque(kin.M, kin.h, kin.J_c, kin.Jcdot_v, F_hold, kin.qdot_j, DAMPING)
        actuation.FixValue(plant_ctx, tau + kp * (q0[7:] - kin.q_j) - kd * kin.qdot_j)
        simulator.AdvanceTo((step + 1) * PLANT_STEP_S)
    assert np.abs(plant.GetVelocities(plant_ctx)).max() < 1e-2
    settled = sole_wrenches_from_contact_results(plant, plant_ctx)

    # A request far from the settled wrenches: shift, lean and twist.
    kin = kinematics()
    F_d = static_wrenches(kin, e_d=np.array([10.0, 30.0, -20.0, 40.0, 15.0, 5.0]))
    tau_d = tsid_torque(kin.M, kin.h, kin.J_c, kin.Jcdot_v, F_d, kin.qdot_j, DAMPING)
    actuation.FixValue(plant_ctx, tau_d)
    # SAP's contact is compliant: one 1 ms step realises ~85% of a change of the moments, the
    # third step all of it (measured); hold tau^d for 3 steps (the robot moves by micrometres).
    for step in range(3):
        simulator.AdvanceTo(simulator.get_context().get_time() + PLANT_STEP_S)
    measured = sole_wrenches_from_contact_results(plant, plant_ctx)
    for k in range(2):
        f, n = slice(6 * k, 6 * k + 3), slice(6 * k + 3, 6 * k + 6)
        # The request is a real change: the settled wrenches were well outside the tolerance.
        assert np.linalg.norm(settled[n] - F_d[n]) > 0.5 * np.linalg.norm(F_d[n])
        assert np.linalg.norm(settled[f] - F_d[f]) > 0.03 * np.linalg.norm(F_d[f])
        assert np.linalg.norm(measured[f] - F_d[f]) <= 0.05 * np.linalg.norm(F_d[f])
        assert np.linalg.norm(measured[n] - F_d[n]) <= 0.05 * np.linalg.norm(F_d[n])
        # Component-wise on the tangential forces, which are small next to the normal force.
        tangential = np.abs(F_d[f][:2]).max()
        np.testing.assert_allclose(measured[f][:2], F_d[f][:2], atol=0.05 * tangential)


def test_system_matches_function(model):
    from afc_drake.kinematics.com_kinematics import CenterOfMassKinematics

    kin, _, _ = random_kinematics(model, 2)
    F_d = static_wrenches(kin)
    config = TsidConfig(damping_nms_per_rad=2.5)
    solver = TsidTorqueSolver(kin.num_joints, config)
    ctx = solver.CreateDefaultContext()
    solver.GetInputPort("kinematics").FixValue(ctx, kin)
    solver.GetInputPort("desired_wrenches").FixValue(ctx, F_d)
    tau = solver.GetOutputPort("joint_torque").Eval(ctx)
    np.testing.assert_allclose(
        tau, tsid_torque(kin.M, kin.h, kin.J_c, kin.Jcdot_v, F_d, kin.qdot_j, 2.5), atol=1e-10
    )
    # Wires to the FK block's abstract port.
    builder = DiagramBuilder()
    fk = builder.AddSystem(CenterOfMassKinematics(model, "reemc_c"))
    ts = builder.AddSystem(TsidTorqueSolver(kin.num_joints))
    builder.Connect(fk.GetOutputPort("kinematics"), ts.GetInputPort("kinematics"))
    builder.ExportInput(fk.GetInputPort("state_estimate"), "state")
    builder.ExportInput(ts.GetInputPort("desired_wrenches"), "wrenches")
    builder.ExportOutput(ts.get_output_port(), "tau")
    builder.Build()


@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"damping_nms_per_rad": -1.0}, "damping_nms_per_rad"),
        ({"qddot_j0_rps2": [0.0]}, "qddot_j0_rps2"),
    ],
)
def test_config_validation_names_field(kwargs, field):
    with pytest.raises(ValueError, match=f"tsid.{field}"):
        TsidTorqueSolver(12, TsidConfig(**kwargs))


def test_config_loads_from_yaml():
    from pydrake.common.yaml import yaml_load_typed

    config = yaml_load_typed(schema=TsidConfig, data="{damping_nms_per_rad: 2.0}")
    assert config.damping_nms_per_rad == 2.0 and config.qddot_j0_rps2 == []


def pinv_tsid(M, h, Jc, Jcdot_v, F_d, qdot_j, D, n_base=6, qddot_j0=None):
    """Eq. (2a)/(2b) written as in docs/equations.md, with separate solves and the SVD pseudoinverse."""
    M_b, M_bj, M_j = M[:n_base, :n_base], M[:n_base, n_base:], M[n_base:, n_base:]
    h_b, h_j = h[:n_base], h[n_base:]
    J_cb, J_cj = Jc[:, :n_base], Jc[:, n_base:]
    Mb_inv_Mbj = np.linalg.solve(M_b, M_bj)
    JcS = J_cj - J_cb @ Mb_inv_Mbj
    JcS_pinv = np.linalg.pinv(JcS)
    qddot_j = JcS_pinv @ (J_cb @ np.linalg.solve(M_b, h_b - J_cb.T @ F_d) - Jcdot_v)
    if qddot_j0 is not None:
        qddot_j = qddot_j + (np.eye(M.shape[0] - n_base) - JcS_pinv @ JcS) @ qddot_j0
    tau = (-JcS.T @ F_d + (M_j - M_bj.T @ Mb_inv_Mbj) @ qddot_j
           + h_j - M_bj.T @ np.linalg.solve(M_b, h_b) - D * qdot_j)
    vdot_base = np.linalg.solve(M_b, J_cb.T @ F_d - h_b - M_bj @ qddot_j)
    return tau, qddot_j, vdot_base


def assert_same_solution(sol, expected):
    for got, want in zip((sol.tau, sol.qddot_j, sol.vdot_base), expected):
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(want).max()))


def test_structured_solve_equals_the_pseudoinverse_form(model):
    """`solve_tsid`'s solves (square J_c S_bar: inverse; wide: A^T (A A^T)^-1) equal the pinv
    form of Eq. (2) on the robot's matrices (double and single support, with and without
    qddot_j0) and on random well-conditioned ones."""
    for seed in range(3):
        kin, _, rng = random_kinematics(model, 20 + seed)
        F_d = static_wrenches(kin) + 10.0 * rng.standard_normal(12)
        qddot_j0 = rng.standard_normal(kin.num_joints)
        for rows in (slice(0, 12), slice(0, 6), slice(6, 12)):
            args = (kin.M, kin.h, kin.J_c[rows], kin.Jcdot_v[rows], F_d[rows], kin.qdot_j, DAMPING)
            for null in (None, qddot_j0):
                assert_same_solution(solve_tsid(*args, qddot_j0=null),
                                     pinv_tsid(*args, qddot_j0=null))
    rng = np.random.default_rng(3)
    nv = 18
    for k in (6, 12):
        A = rng.standard_normal((nv, nv))
        M = A @ A.T + nv * np.eye(nv)  # SPD, well conditioned
        Jc = rng.standard_normal((k, nv))
        args = (M, rng.standard_normal(nv), Jc, rng.standard_normal(k), rng.standard_normal(k),
                rng.standard_normal(nv - 6), 0.5)
        for null in (None, rng.standard_normal(nv - 6)):
            assert_same_solution(solve_tsid(*args, qddot_j0=null), pinv_tsid(*args, qddot_j0=null))


def test_known_push_on_the_pelvis_keeps_the_wrenches_and_the_soles(model):
    """With a push on the pelvis given as tau_ext, Drake's inverse dynamics, fed Eq. (2)'s
    accelerations, F^d and the push, needs exactly tau^d + D qdot_j and no base force; the soles
    do not accelerate. Without tau_ext the same push is not accounted for: a base force is left."""
    from afc_drake.estimation.momentum_observer import base_wrench_generalized_force  # noqa: PLC0415

    plant = model
    kin, ctx, rng = random_kinematics(plant, 3)
    F_d = static_wrenches(kin) + 20.0 * rng.standard_normal(12)
    push = np.array([10.0, 150.0, -5.0, 3.0, -2.0, 1.0])  # [f; n] at the pelvis origin, world
    tau_ext = base_wrench_generalized_force(push, plant.num_velocities())

    def base_force_needed(sol):
        vdot = np.concatenate([sol.vdot_base, sol.qddot_j])
        forces = MultibodyForces(plant)
        plant.CalcForceElementsContribution(ctx, forces)  # gravity
        for k, name in enumerate(REEMC.sole_frames):
            wrench = paper_to_drake_order(F_d[6 * k : 6 * k + 6])
            plant.GetFrameByName(name).body().AddInForceInWorld(
                ctx, SpatialForce(wrench[0:3], wrench[3:6]), forces
            )
        plant.GetBodyByName(REEMC.base_body).AddInForceInWorld(
            ctx, SpatialForce(push[3:6], push[0:3]), forces
        )
        tau_id = plant.CalcInverseDynamics(ctx, vdot, forces)
        return tau_id, vdot

    sol = solve_tsid(kin.M, kin.h, kin.J_c, kin.Jcdot_v, F_d, kin.qdot_j, DAMPING, tau_ext=tau_ext)
    tau_id, vdot = base_force_needed(sol)
    np.testing.assert_allclose(tau_id[:6], 0.0, atol=1e-8)
    np.testing.assert_allclose(tau_id[6:], sol.tau + DAMPING * kin.qdot_j, atol=1e-8)
    np.testing.assert_allclose(kin.J_c @ vdot + kin.Jcdot_v, 0.0, atol=1e-8)
    unaware = solve_tsid(kin.M, kin.h, kin.J_c, kin.Jcdot_v, F_d, kin.qdot_j, DAMPING)
    assert np.abs(base_force_needed(unaware)[0][:6]).max() > 10.0
