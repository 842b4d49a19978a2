"""The FK (CoM) block: the controller model's kinematics, checked against motion and dynamics."""

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource
from stances import bent_knee_stance

from afc_drake.kinematics import com_kinematics as ck
from afc_drake.kinematics import upper_body as ub
from afc_drake.kinematics.com_kinematics import (
    CenterOfMassKinematics,
    compute_task_kinematics,
    double_support_task_jacobian,
)
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.kinematics.upper_body import scale_body_masses
from afc_drake.robot import models
from afc_drake.robot.description import describe

REEMC = describe("reemc_c")

HUMANOID_MASS_KG = 86.0


@pytest.fixture(scope="module")
def plant():
    return make_model_plant("reemc_c")


def random_state(plant, seed):
    """A bent-knee stance with a random base pose, joint offsets and velocities."""
    q, v, _ = bent_knee_stance(plant, np.random.default_rng(seed), joint_sigma_rad=0.1, velocity_sigma=1.0,
                               base_sigma=(0.1, 0.05))
    return q, v


def advance(plant, q, v, dt):
    """Positions after moving with constant generalized velocity v for dt (first order)."""
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    q_next = q + dt * plant.MapVelocityToQDot(ctx, v)
    q_next[0:4] /= np.linalg.norm(q_next[0:4])
    return q_next


def kin_at(plant, q, v):
    return compute_task_kinematics(plant, plant.CreateDefaultContext(), np.concatenate([q, v]), "reemc_c")


def test_mass_and_sizes(plant):
    q, v = random_state(plant, 0)
    kin = kin_at(plant, q, v)
    nv, n = plant.num_velocities(), plant.num_velocities() - 6
    assert kin.mass_kg == pytest.approx(HUMANOID_MASS_KG, rel=1e-3)
    assert kin.J_c.shape == (12, nv) and kin.Jcdot_v.shape == (12,)
    assert kin.M.shape == (nv, nv) and kin.h.shape == (nv,)
    assert kin.J_s_bar.shape == (6, n) and kin.qdot_j.shape == (n,)
    np.testing.assert_allclose(np.linalg.norm(kin.base_quaternion_wxyz), 1.0)


def test_velocities_are_derivatives_of_positions(plant):
    """J_com v, the base angular velocity and J_c v match finite differences along v."""
    q, v = random_state(plant, 1)
    dt = 1e-6
    k0 = kin_at(plant, q, v)
    k1 = kin_at(plant, advance(plant, q, v, dt), v)
    fd_com = (k1.com_position_m - k0.com_position_m) / dt
    np.testing.assert_allclose(k0.J_com @ v, fd_com, atol=1e-4)
    np.testing.assert_allclose(k0.com_velocity_mps, fd_com, atol=1e-4)
    for k in range(len(REEMC.sole_frames)):
        fd_p = (k1.sole_positions_m[k] - k0.sole_positions_m[k]) / dt
        # Angular velocity from the rotation change: skew(w) ~ (R1 - R0) R0^T / dt.
        dR = (k1.sole_rotations[k] - k0.sole_rotations[k]) @ k0.sole_rotations[k].T / dt
        fd_w = np.array([dR[2, 1], dR[0, 2], dR[1, 0]])
        twist = k0.J_c[6 * k : 6 * k + 6] @ v
        np.testing.assert_allclose(twist[0:3], fd_p, atol=1e-4)  # translational first
        np.testing.assert_allclose(twist[3:6], fd_w, atol=1e-4)  # then angular
    np.testing.assert_allclose(k0.J_base_angular @ v, k0.base_angular_velocity_rps)
    np.testing.assert_allclose(k0.base_angular_velocity_rps, v[0:3])  # Drake: w_WB in world


def test_jcdot_v_is_the_rate_of_the_contact_velocity(plant):
    """Jdot_c v = d/dt (J_c v) when vdot = 0."""
    q, v = random_state(plant, 2)
    dt = 1e-6
    k0 = kin_at(plant, q, v)
    k1 = kin_at(plant, advance(plant, q, v, dt), v)
    np.testing.assert_allclose(k0.Jcdot_v, (k1.J_c @ v - k0.J_c @ v) / dt, atol=1e-3)


def test_free_fall_from_h(plant):
    """At rest, with no contact and no actuation, M vdot + h = 0 makes the CoM fall at g."""
    q, _ = random_state(plant, 3)
    kin = kin_at(plant, q, np.zeros(plant.num_velocities()))
    vdot = np.linalg.solve(kin.M, -kin.h)
    np.testing.assert_allclose(kin.J_com @ vdot, [0.0, 0.0, -9.81], atol=1e-9)
    np.testing.assert_allclose(kin.M, kin.M.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(kin.M) > 0.0)


def test_double_support_task_jacobian_with_soles_fixed(plant):
    """For any motion that keeps both soles fixed (J_c v = 0), J_s_bar qdot_j = J_s v, Eq. (13)."""
    q, _ = random_state(plant, 4)
    kin = kin_at(plant, q, np.zeros(plant.num_velocities()))
    _, s, Vt = np.linalg.svd(kin.J_c)
    null = Vt[np.sum(s > 1e-9) :]  # basis of the null space of J_c
    assert null.shape[0] == plant.num_velocities() - 12  # 6 dof left with both soles fixed
    J_s = np.vstack([kin.J_com, kin.J_base_angular])
    rng = np.random.default_rng(4)
    for _ in range(3):
        v = null.T @ rng.standard_normal(null.shape[0])
        np.testing.assert_allclose(kin.J_s_bar @ v[6:], J_s @ v, atol=1e-10)
    # The pure function on a non-square case (single support) keeps the same meaning.
    J_left = kin.J_c[:6]
    J_bar = double_support_task_jacobian(J_s, J_left)
    _, s, Vt = np.linalg.svd(J_left)
    v = Vt[np.sum(s > 1e-9) :].T @ rng.standard_normal(plant.num_velocities() - 6)
    np.testing.assert_allclose(J_bar @ v[6:], J_s @ v, atol=1e-10)


def test_mass_error_scales_the_controller_model_only(plant):
    ctx = plant.CreateDefaultContext()
    com_before = plant.CalcCenterOfMassPositionInWorld(ctx)
    scale_body_masses(plant, ctx, 1.1)
    assert plant.CalcTotalMass(ctx) == pytest.approx(1.1 * HUMANOID_MASS_KG, rel=1e-3)
    # Uniform scaling moves no CoM.
    np.testing.assert_allclose(plant.CalcCenterOfMassPositionInWorld(ctx), com_before, atol=1e-12)
    untouched = plant.CalcTotalMass(plant.CreateDefaultContext())
    assert untouched == pytest.approx(HUMANOID_MASS_KG, rel=1e-3)

    block = CenterOfMassKinematics(plant, "reemc_c", mass_error=-0.2)
    bctx = block.CreateDefaultContext()
    q, v = random_state(plant, 5)
    block.GetInputPort("state_estimate").FixValue(bctx, np.concatenate([q, v]))
    kin = block.GetOutputPort("kinematics").Eval(bctx)
    assert kin.mass_kg == pytest.approx(0.8 * HUMANOID_MASS_KG, rel=1e-3)
    exact = kin_at(plant, q, v)
    # The body inertias scale with the mass; the actuators' reflected (rotor) inertia does not.
    rotor = np.zeros(plant.num_velocities())
    for a in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(a)
        rotor[actuator.joint().velocity_start()] = actuator.default_reflected_inertia()
    assert rotor.max() > 0.0
    np.testing.assert_allclose(kin.M - np.diag(rotor), 0.8 * (exact.M - np.diag(rotor)), atol=1e-9)
    with pytest.raises(ValueError, match="mass_error"):
        CenterOfMassKinematics(plant, "reemc_c", mass_error=-1.0)


def test_block_ports_and_single_evaluation(plant, monkeypatch):
    q, v = random_state(plant, 6)
    x = np.concatenate([q, v])
    builder = DiagramBuilder()
    block = builder.AddSystem(CenterOfMassKinematics(plant, "reemc_c"))
    src = builder.AddSystem(ConstantVectorSource(x))
    builder.Connect(src.get_output_port(), block.GetInputPort("state_estimate"))
    diagram = builder.Build()
    ctx = block.GetMyContextFromRoot(diagram.CreateDefaultContext())

    calls = []
    original = ck.compute_task_kinematics
    monkeypatch.setattr(ck, "compute_task_kinematics", lambda *a: calls.append(1) or original(*a))
    kin = block.GetOutputPort("kinematics").Eval(ctx)
    com = block.GetOutputPort("com_position_m").Eval(ctx)
    vel = block.GetOutputPort("com_velocity_mps").Eval(ctx)
    block.GetOutputPort("kinematics").Eval(ctx)
    assert len(calls) == 1  # computed once for this input
    np.testing.assert_allclose(com, kin.com_position_m)
    np.testing.assert_allclose(vel, kin.com_velocity_mps)
    np.testing.assert_allclose(kin.M, kin_at(plant, q, v).M)
    # A state estimate with an unnormalised quaternion means the same pose.
    x2 = x.copy()
    x2[0:4] *= 2.0
    kin2 = compute_task_kinematics(plant, plant.CreateDefaultContext(), x2, "reemc_c")
    np.testing.assert_allclose(kin2.com_position_m, kin.com_position_m, atol=1e-12)


def test_rejects_bad_inputs(plant):
    unfinalized = MultibodyPlant(0.0)
    models.add_robot(unfinalized, "reemc_c")
    with pytest.raises(ValueError, match="finalized"):
        CenterOfMassKinematics(unfinalized, "reemc_c")
    with pytest.raises(ValueError, match="state_estimate"):
        compute_task_kinematics(plant, plant.CreateDefaultContext(), np.zeros(5), "reemc_c")
    with pytest.raises(ValueError, match="quaternion"):
        compute_task_kinematics(
            plant,
            plant.CreateDefaultContext(),
            np.zeros(plant.num_positions() + plant.num_velocities()),
            "reemc_c",
        )
    wild = np.zeros(plant.num_positions() + plant.num_velocities())
    wild[0], wild[-1] = 1.0, np.nan  # a velocity gone non-finite: named by its index
    with pytest.raises(ValueError, match=rf"state_estimate must be finite: entries \[{len(wild) - 1}\]"):
        compute_task_kinematics(plant, plant.CreateDefaultContext(), wild, "reemc_c")


def pinv_task_jacobian(J_s, J_c, n_base=6):
    """Eq. (13) written with the SVD pseudoinverse (the definition)."""
    return J_s[:, n_base:] - J_s[:, :n_base] @ np.linalg.pinv(J_c[:, :n_base]) @ J_c[:, n_base:]


def test_structured_task_jacobian_equals_the_pseudoinverse_form(plant):
    """The normal-equation solve of `double_support_task_jacobian` is the pinv of Eq. (13), on
    the robot's own Jacobians (double and single support) and on random full-rank ones."""
    for seed in range(3):
        q, v = random_state(plant, 10 + seed)
        kin = kin_at(plant, q, v)
        J_s = np.vstack([kin.J_com, kin.J_base_angular])
        for J_c in (kin.J_c, kin.J_c[:6], kin.J_c[6:]):
            expected = pinv_task_jacobian(J_s, J_c)
            np.testing.assert_allclose(
                double_support_task_jacobian(J_s, J_c), expected, rtol=1e-10, atol=1e-12
            )
    rng = np.random.default_rng(7)
    for rows in (6, 12, 18):
        J_c = rng.standard_normal((rows, 18))
        J_s = rng.standard_normal((6, 18))
        assert np.linalg.cond(J_c[:, :6]) < 1e3  # well conditioned
        np.testing.assert_allclose(
            double_support_task_jacobian(J_s, J_c), pinv_task_jacobian(J_s, J_c),
            rtol=1e-10, atol=1e-12,
        )


def test_base_rows_equal_drakes_base_jacobian_and_pose(plant):
    """The base angular-velocity Jacobian [I 0] and the quaternion read from q (w >= 0) are
    Drake's own base-frame Jacobian and pose, also for a quaternion given with w < 0."""
    from pydrake.multibody.tree import JacobianWrtVariable

    for seed, flip in ((20, 1.0), (21, -1.0)):
        q, v = random_state(plant, seed)
        q[0:4] *= flip
        kin = kin_at(plant, q, v)
        ctx = plant.CreateDefaultContext()
        plant.SetPositions(ctx, q)
        base = plant.GetBodyByName(REEMC.base_body)
        world = plant.world_frame()
        J = plant.CalcJacobianSpatialVelocity(
            ctx, JacobianWrtVariable.kV, base.body_frame(), np.zeros(3), world, world
        )
        np.testing.assert_array_equal(kin.J_base_angular, J[0:3])
        np.testing.assert_allclose(kin.base_angular_velocity_rps, J[0:3] @ v, atol=1e-15)
        wxyz = base.EvalPoseInWorld(ctx).rotation().ToQuaternion().wxyz()
        np.testing.assert_allclose(kin.base_quaternion_wxyz, wxyz, atol=1e-14)
        assert kin.base_quaternion_wxyz[0] >= 0.0


def test_upper_body_anchor_is_drakes_com_with_the_upper_body_changed(plant):
    """`UpperBodyAnchor.com_m` at a pose equals Drake's CoM (relative to the soles) of the model
    whose base body has that mass and CoM: the other bodies' share is the pose's, not a guess."""
    q, _ = random_state(plant, 3)
    fk = CenterOfMassKinematics(plant, REEMC, upper_body_mass_fraction=-0.15, upper_body_com_offset_m=[0.03, 0, 0])
    anchor = fk.upper_body_anchor_at(q)
    m, p = fk.upper_body()
    np.testing.assert_allclose(anchor.com_m(np.r_[m, p]), fk.com_relative_to_soles_at(q), atol=1e-12)
    np.testing.assert_allclose(anchor.shift_m(np.r_[m, p]), 0.0, atol=1e-15)
    other = np.r_[1.2 * m, p + [-0.02, 0.01, 0.05]]
    context = plant.CreateDefaultContext()
    base = plant.GetBodyByName(REEMC.base_body)
    ub.set_body_mass_and_com(base, context, other[0], other[1:4])
    expected = ck.com_relative_to_soles(plant, context, [plant.GetFrameByName(f) for f in REEMC.sole_frames], q)[0]
    np.testing.assert_allclose(anchor.com_m(other), expected, atol=1e-12)
    # A heavier upper body than the one built lifts the CoM at a standing pose (it sits above the legs).
    assert np.linalg.norm(anchor.shift_m(other)) > 1e-3


@pytest.mark.parametrize("seed", [1, 4])
def test_a_changed_upper_body_gives_drakes_model_with_that_body(plant, seed):
    """The kinematics with an estimated upper body (`UpperBodyChange`, applied to the evaluated
    terms in closed form) equal Drake's on a context whose base body has that mass, CoM and
    (mass-scaled) inertia: M, h (gyroscopic and gravity terms: the base tilted and spinning),
    the total mass, the CoM, its Jacobian and bias acceleration, and Eq. (13)'s `J_s_bar`."""
    q, v = random_state(plant, seed)
    v[0:3] = [0.7, -1.1, 0.4]  # a spinning base: w x I w and w x (w x c) are not small
    x = np.concatenate([q, v])
    built_context = plant.CreateDefaultContext()
    base = plant.GetBodyByName(REEMC.base_body)
    built = np.r_[ub.body_mass_and_com(base, built_context)]
    unit = ub.central_unit_inertia(base, built_context)
    new = np.r_[1.3 * built[0], built[1:4] + [0.04, -0.02, 0.06]]
    truth_context = plant.CreateDefaultContext()
    ub.set_body_mass_and_com(base, truth_context, new[0], new[1:4])
    expected = ck.compute_task_kinematics(plant, truth_context, x, REEMC)
    got = ck.compute_task_kinematics(plant, built_context, x, REEMC, upper_body=ub.UpperBodyChange(
        built, new, unit.CopyToFullMatrix3()))
    for name in ("M", "h", "com_position_m", "com_velocity_mps", "J_com", "com_bias_acceleration", "J_s_bar"):
        np.testing.assert_allclose(getattr(got, name), getattr(expected, name), rtol=1e-10, atol=1e-10,
                                   err_msg=name)
    assert got.mass_kg == pytest.approx(expected.mass_kg, rel=1e-14)
    # The change is not negligible (the comparison above would pass trivially otherwise).
    unchanged = ck.compute_task_kinematics(plant, built_context, x, REEMC)
    assert np.abs(unchanged.h[0:6] - expected.h[0:6]).max() > 10.0
    assert np.linalg.norm(unchanged.com_position_m - expected.com_position_m) > 5e-3


def test_the_block_evaluates_the_estimated_upper_body_without_changing_its_model(plant):
    """`CenterOfMassKinematics` with its ``upper_body_parameters`` input: the estimated body's
    kinematics (as Drake gives them), and its model as built for everything else (the anchor,
    the CoM at a pose); a non-finite or non-positive body is refused by name."""
    fk = CenterOfMassKinematics(plant, REEMC)
    context = fk.CreateDefaultContext()
    q, v = random_state(plant, 2)
    fk.get_input_port(0).FixValue(context, np.concatenate([q, v]))
    m, p = fk.upper_body()
    before = fk.com_relative_to_soles_at(q)
    new = np.r_[0.8 * m, p + [0.02, 0.0, 0.0]]
    fk.GetInputPort("upper_body_parameters").FixValue(context, new)
    got = fk.GetOutputPort("kinematics").Eval(context)
    truth_context = plant.CreateDefaultContext()
    ub.set_body_mass_and_com(plant.GetBodyByName(REEMC.base_body), truth_context, new[0], new[1:4])
    expected = ck.compute_task_kinematics(plant, truth_context, np.concatenate([q, v]), REEMC)
    np.testing.assert_allclose(got.M, expected.M, atol=1e-10)
    np.testing.assert_allclose(got.com_position_m, expected.com_position_m, atol=1e-12)
    np.testing.assert_allclose(fk.com_relative_to_soles_at(q), before, atol=1e-15)
    for bad in ([0.0, 0.0, 0.0, 0.0], [m, np.nan, 0.0, 0.0]):
        fk.GetInputPort("upper_body_parameters").FixValue(context, np.array(bad))
        with pytest.raises(ValueError, match="upper_body_parameters"):
            fk.GetOutputPort("kinematics").Eval(context)
