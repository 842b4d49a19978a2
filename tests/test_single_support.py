"""The balance blocks through a contact switch (walking): one sole in contact, the other swinging.

Physical facts: the TSID's torque, with the stance sole's wrench as the only contact force, makes
Drake's dynamics accelerate the swinging sole exactly as asked while the stance sole stays fixed;
the load-weighted distribution delivers the requested wrench about the CoM at every load share
and hands the load over continuously; the stance task Jacobian of Eq. (13) predicts the CoM
velocity of a motion that keeps only the stance sole fixed; the swing PD drives a sole error to
zero.
"""

import gains
import numpy as np
import pytest
from gains import centroidal
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.tree import MultibodyForces
from stances import bent_knee_stance

from afc_drake.balance.contact_wrenches import (
    distribute_pseudoinverse,
    distribute_weighted,
    gravity_wrench,
    wrench_map,
)
from afc_drake.balance.tsid import solve_tsid, swing_sole_rows
from afc_drake.balance.wrench_qp import ContactWrenchQp
from afc_drake.kinematics.com_kinematics import compute_task_kinematics, paper_to_drake_order
from afc_drake.kinematics.contact_state import ContactState
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.locomotion.swing_foot import (
    SwingFootConfig,
    SwingFootTask,
    pose_xyz_yaw,
    swing_foot_task,
    swing_sole_acceleration,
)
from afc_drake.numerics.planar import yaw_rotation
from afc_drake.robot.description import describe

REEMC = describe("reemc_c")
DAMPING = 1.0


@pytest.fixture(scope="module")
def model():
    return make_model_plant("reemc_c")


def kinematics(plant, seed, load_share):
    rng = np.random.default_rng(seed)
    q, v, ctx = bent_knee_stance(plant, rng, joint_sigma_rad=0.05, velocity_sigma=1.0)
    return compute_task_kinematics(plant, ctx, np.concatenate([q, v]), "reemc_c", load_share), ctx, rng


@pytest.mark.parametrize("swinging", [0, 1])
def test_the_torque_moves_the_swinging_sole_as_asked_and_keeps_the_stance_sole_fixed(model, swinging):
    """Drake's inverse dynamics at Eq. (2)'s accelerations, with only the stance sole's wrench
    applied, needs no base force and exactly the TSID torque (+ damping); the swinging sole's
    acceleration is the requested one, the stance sole's zero."""
    load_share = np.ones(2)
    load_share[swinging] = 0.0
    kin, ctx, rng = kinematics(model, 3 + swinging, load_share)
    X = wrench_map(kin.sole_positions_m, kin.com_position_m)
    F_request = distribute_weighted(X, -gravity_wrench(kin.mass_kg), load_share) + 5.0 * rng.standard_normal(12)
    a_swing = np.concatenate([rng.uniform(-3.0, 3.0, 3), rng.uniform(-5.0, 5.0, 3)])
    task = np.zeros(12)
    task[6 * swinging:6 * swinging + 6] = a_swing
    F_d, Jcdot_v = swing_sole_rows(F_request, kin.Jcdot_v, task, load_share)
    assert np.all(F_d[6 * swinging:6 * swinging + 6] == 0.0)
    sol = solve_tsid(kin.M, kin.h, kin.J_c, Jcdot_v, F_d, kin.qdot_j, DAMPING)
    vdot = np.concatenate([sol.vdot_base, sol.qddot_j])

    forces = MultibodyForces(model)
    model.CalcForceElementsContribution(ctx, forces)  # gravity
    stance = 1 - swinging
    frame = model.GetFrameByName(REEMC.sole_frames[stance])
    wrench = paper_to_drake_order(F_d[6 * stance:6 * stance + 6])
    frame.body().AddInForceInWorld(ctx, SpatialForce(wrench[0:3], wrench[3:6]), forces)
    tau_id = model.CalcInverseDynamics(ctx, vdot, forces)
    np.testing.assert_allclose(tau_id[:6], 0.0, atol=1e-7)
    np.testing.assert_allclose(tau_id[6:], sol.tau + DAMPING * kin.qdot_j, atol=1e-7)
    sole_acc = kin.J_c @ vdot + kin.Jcdot_v
    np.testing.assert_allclose(sole_acc[6 * stance:6 * stance + 6], 0.0, atol=1e-8)
    np.testing.assert_allclose(sole_acc[6 * swinging:6 * swinging + 6], a_swing, atol=1e-8)


def test_a_sole_in_contact_ignores_its_task_acceleration(model):
    kin, _, _ = kinematics(model, 5, np.ones(2))
    F = np.arange(12.0)
    F_d, Jcdot_v = swing_sole_rows(F, kin.Jcdot_v, np.full(12, 7.0), np.array([1.0, 0.3]))
    np.testing.assert_array_equal(F_d, F)
    np.testing.assert_array_equal(Jcdot_v, kin.Jcdot_v)


def test_the_weighted_split_delivers_the_wrench_at_every_share_and_hands_the_load_over_continuously(model):
    kin, _, rng = kinematics(model, 6, np.ones(2))
    X = wrench_map(kin.sole_positions_m, kin.com_position_m)
    target = -gravity_wrench(kin.mass_kg) + np.concatenate([rng.normal(0, 20, 3), rng.normal(0, 5, 3)])
    np.testing.assert_allclose(distribute_weighted(X, target, np.ones(2)), distribute_pseudoinverse(X, target),
                               rtol=1e-12, atol=1e-9)
    shares = np.linspace(0.0, 1.0, 201)
    splits = np.array([distribute_weighted(X, target, np.array([1.0, s])) for s in shares])
    for F in splits:
        np.testing.assert_allclose(X @ F, target, atol=1e-8)
    np.testing.assert_array_equal(splits[0, 6:12], 0.0)  # share 0: the right sole carries nothing
    # Continuous: no jump between neighbouring shares larger than a smooth change would make.
    steps = np.abs(np.diff(splits, axis=0)).max(axis=1)
    assert steps.max() < 10.0 * np.median(steps) and steps.max() < 20.0  # N per 0.5 % of share
    # The right sole's normal force grows with its share, from 0 to the double-support split.
    fz = splits[:, 8]
    assert fz[0] == 0.0 and np.all(np.diff(fz) > -1e-9) and fz[-1] == pytest.approx(distribute_pseudoinverse(X, target)[8])


@pytest.mark.parametrize("solver", ["clarabel", "osqp"])
def test_the_qp_gives_a_swinging_sole_nothing_and_keeps_the_stance_sole_inside_its_limits(model, solver):
    kin, _, _ = kinematics(model, 7, np.array([1.0, 0.0]))
    config = centroidal(distribution="qp", qp_solver=solver)
    qp = ContactWrenchQp(config, REEMC.sole_rectangles_m)
    X = wrench_map(kin.sole_positions_m, kin.com_position_m)
    # Standing on the left sole: the weight through the left sole's centre is feasible.
    target = -gravity_wrench(kin.mass_kg)
    r = kin.sole_positions_m[0] - kin.com_position_m
    target[3:6] = np.cross(r, -gravity_wrench(kin.mass_kg)[0:3])  # moment about the CoM of the weight at the sole
    F, ok = qp.solve(X, target, kin.sole_rotations, np.array([1.0, 0.0]))
    assert ok
    np.testing.assert_allclose(F[6:12], 0.0, atol=1e-9)
    np.testing.assert_allclose(X @ F, target, atol=1e-3 if solver == "osqp" else 1e-6)
    # A share in between: the wrench is still delivered, the unloading sole's minimum force scaled down.
    F_half, ok = qp.solve(X, -gravity_wrench(kin.mass_kg), kin.sole_rotations, np.array([1.0, 0.05]))
    assert ok and F_half[8] >= 0.05 * config.min_normal_force_n - 1e-6


def test_the_stance_task_jacobian_predicts_the_com_velocity_with_one_sole_fixed(model):
    """A joint motion with the left sole fixed (base velocity from the left sole's rows alone)
    moves the CoM and the base as J_s_bar qdot_j predicts, whatever the right leg does; the
    double-support Jacobian does not."""
    plant = model
    kin, ctx, rng = kinematics(plant, 8, np.array([1.0, 0.0]))
    qdot_j = rng.standard_normal(kin.num_joints)
    J_cb, J_cj = kin.J_c[0:6, :6], kin.J_c[0:6, 6:]
    v = np.concatenate([-np.linalg.solve(J_cb, J_cj @ qdot_j), qdot_j])
    np.testing.assert_allclose(kin.J_c[0:6] @ v, 0.0, atol=1e-10)  # the left sole is fixed
    J_s = np.vstack([kin.J_com, kin.J_base_angular])
    np.testing.assert_allclose(kin.J_s_bar @ qdot_j, J_s @ v, atol=1e-10)
    both, _, _ = kinematics(plant, 8, np.ones(2))
    assert np.abs(both.J_s_bar @ qdot_j - J_s @ v).max() > 1e-3


def test_contact_schedules_that_leave_the_robot_without_support_are_refused(model):
    with pytest.raises(ValueError, match="load_share"):
        kinematics(model, 9, np.zeros(2))
    with pytest.raises(ValueError, match="load_share"):
        kinematics(model, 9, np.array([1.0, 1.5]))


def test_the_swing_pd_drives_a_sole_to_its_reference():
    """(S1)/(S2) on a free sole (a double integrator in position and in rotation): from 5 cm and
    0.2 rad off, the error falls below 0.1 mm and 1 mrad within 0.3 s, and a sole exactly on its
    reference gets the reference's own acceleration."""
    config = gains.swing_foot()
    reference = np.zeros(12)
    reference[0:3] = [0.3, -0.1, 0.05]
    reference[9] = 0.4
    p, v = reference[0:3] + [0.05, -0.03, 0.02], np.zeros(3)
    R, w = yaw_rotation(0.2), np.zeros(3)
    dt = 1e-4
    from afc_drake.numerics.rotations import so3_exp, so3_log
    for _ in range(int(0.3 / dt)):
        acc = swing_sole_acceleration(reference, p, R, np.concatenate([v, w]), config)
        v = v + dt * acc[0:3]
        p = p + dt * v
        w = w + dt * acc[3:6]
        R = so3_exp(dt * w) @ R
    assert np.linalg.norm(p - reference[0:3]) < 1e-4
    assert np.linalg.norm(so3_log(yaw_rotation(0.4) @ R.T)) < 1e-3
    on_reference = reference.copy()
    on_reference[6:9] = [1.0, 2.0, 3.0]
    on_reference[11] = 0.5
    acc = swing_sole_acceleration(on_reference, on_reference[0:3], yaw_rotation(0.4), np.zeros(6), config)
    np.testing.assert_allclose(acc, [1.0, 2.0, 3.0, 0.0, 0.0, 0.5], atol=1e-12)


def test_the_stacked_sliding_variable_recovers_the_joint_velocity_error_in_single_support(model):
    """Eq. (13) with the swing-foot rows (S4): a joint-velocity error with the stance sole fixed
    shows in the CoM/base rows and in the swinging sole's twist; the stacked rows (12 x 12 in
    single support) give it back per joint, where the CoM and base rows alone cannot (rank 6)."""
    from afc_drake.friction.task_sliding import stacked_sliding_variable
    kin, _, rng = kinematics(model, 12, np.array([1.0, 0.0]))
    dq = rng.standard_normal(kin.num_joints)
    sigma = kin.J_s_bar @ dq
    sole_sigma = np.zeros(12)
    sole_sigma[6:12] = kin.J_swing_bar[6:12] @ dq
    np.testing.assert_allclose(stacked_sliding_variable(kin.J_s_bar, sigma, kin.J_swing_bar, sole_sigma,
                                                        kin.load_share), dq, atol=1e-9)
    # The swinging sole's rows are its twist when only the joints move, the stance sole fixed.
    J_cb, J_cj = kin.J_c[0:6, :6], kin.J_c[0:6, 6:]
    v = np.concatenate([-np.linalg.solve(J_cb, J_cj @ dq), dq])
    np.testing.assert_allclose(kin.J_swing_bar[6:12] @ dq, kin.J_c[6:12] @ v, atol=1e-10)
    np.testing.assert_array_equal(kin.J_swing_bar[0:6], 0.0)
    from afc_drake.numerics.small_linalg import min_norm_solution
    assert np.abs(min_norm_solution(kin.J_s_bar, sigma, None) - dq).max() > 0.1


def test_the_double_support_hold_pulls_only_the_lighter_sole_towards_its_plan(model):
    """(S5): in double support the lighter sole, below ``hold_below_share``, gets the impedance
    (S3) towards its planned pose at rest: a sole 3 mm up and 13 mm inwards of its placement
    is pulled down and outwards through its own leg's joints only (the other leg's torque is
    zero); on its placement it gets nothing, nor once both soles carry the threshold, nor with
    the hold off."""
    config = gains.swing_foot()

    def standing(shares):
        q, v, ctx = bent_knee_stance(model, np.random.default_rng(0), joint_sigma_rad=0.0, velocity_sigma=0.0)
        return compute_task_kinematics(model, ctx, np.concatenate([q, v]), "reemc_c", np.array(shares))

    kin, light = standing([1.0, 0.2]), 1
    J = kin.J_c[6 * light:6 * light + 6, 6:]
    on_plan = np.zeros(12)
    on_plan[0:3] = kin.sole_positions_m[light]
    np.testing.assert_allclose(swing_foot_task(kin, on_plan, config).joint_torque, 0.0, atol=1e-9)
    reference = on_plan.copy()
    reference[0:3] += [0.0, -0.013, -0.003]  # the right sole's placement: outwards and on the ground
    tau = swing_foot_task(kin, reference, config).joint_torque
    other_leg = np.flatnonzero(np.all(J == 0.0, axis=0))
    assert len(other_leg) >= 6 and np.all(tau[other_leg] == 0.0)
    # The force on the sole these torques stand for (least squares on its leg's Jacobian): the
    # impedance's, towards the plan.
    force = np.linalg.lstsq(J.T, tau, rcond=None)[0][0:3]
    np.testing.assert_allclose(force, config.stiffness_n_per_m * np.array([0.0, -0.013, -0.003]), atol=1e-6)
    # Off: both at or above the threshold, or the hold disabled.
    np.testing.assert_array_equal(swing_foot_task(standing([1.0, 0.5]), reference, config).joint_torque, 0.0)
    off = gains.swing_foot(hold_below_share=0.0)
    np.testing.assert_array_equal(swing_foot_task(kin, reference, off).joint_torque, 0.0)


def test_the_stance_hold_pulls_a_sole_back_where_it_stood_while_both_carry_their_share(model):
    """(S6): with both soles at their full share, a sole 2 cm inwards of and 0.2 rad turned from
    where it stood is pulled back through its own leg's joints (the force and moment those
    torques stand for are the impedance's); a sole where it stood gets nothing; in a weight
    transfer (S6) is off (S5 holds the lighter sole towards its plan instead)."""
    config = gains.swing_foot(stance_hold=True)

    def standing(shares):
        q, v, ctx = bent_knee_stance(model, np.random.default_rng(0), joint_sigma_rad=0.0, velocity_sigma=0.0)
        return compute_task_kinematics(model, ctx, np.concatenate([q, v]), "reemc_c", np.array(shares))

    kin = standing([1.0, 1.0])
    stood = np.array([pose_xyz_yaw(p, R) for p, R in zip(kin.sole_positions_m, kin.sole_rotations)])
    nowhere = np.zeros(12)  # the walking reference's swing sample: unused by (S6)
    np.testing.assert_allclose(swing_foot_task(kin, nowhere, config, stood).joint_torque, 0.0, atol=1e-9)
    moved = stood.copy()
    moved[1, 1] -= 0.02  # it stood 2 cm further right, turned 0.2 rad
    moved[1, 3] += 0.2
    tau = swing_foot_task(kin, nowhere, config, moved).joint_torque
    J = kin.J_c[6:12, 6:]
    other_leg = np.flatnonzero(np.all(J == 0.0, axis=0))
    assert len(other_leg) >= 6 and np.abs(tau[other_leg]).max() < 1e-9  # the left stands where it stood
    wrench = np.linalg.lstsq(J.T, tau, rcond=None)[0]
    np.testing.assert_allclose(wrench[0:3], [0.0, -0.02 * config.stiffness_n_per_m, 0.0], atol=1e-6)
    np.testing.assert_allclose(wrench[3:6], [0.0, 0.0, 0.2 * config.rotational_stiffness_nm_per_rad], atol=1e-6)
    # In a transfer: (S5) only (no plan here: the lighter sole's reference is where it stands).
    transfer = standing([1.0, 0.7])
    np.testing.assert_array_equal(swing_foot_task(transfer, nowhere, config, moved).joint_torque,
                                  swing_foot_task(transfer, nowhere, config).joint_torque)
    # Not captured yet (NaN): nothing.
    np.testing.assert_array_equal(swing_foot_task(kin, nowhere, config, np.full((2, 4), np.nan)).joint_torque, 0.0)


def test_a_released_sole_swings_back_where_it_stood_and_the_other_keeps_its_hold(model):
    """(C3) in the swing-foot task: the schedule released the right sole (share 0) while both
    stood. Its (S1)/(S2) rows and its (S3) torque go towards where it stood (2 cm outwards and
    3 mm down of where it hovers), not towards the walking reference's sample; the left sole,
    turned 0.1 rad from where it stood, keeps (S6)'s hold; without the release flag the right
    sole follows the sample, and the left gets no hold (not both at full share)."""
    config = gains.swing_foot(stance_hold=True)
    q, v, ctx = bent_knee_stance(model, np.random.default_rng(0), joint_sigma_rad=0.0, velocity_sigma=0.0)
    kin = compute_task_kinematics(model, ctx, np.concatenate([q, v]), "reemc_c", np.array([1.0, 0.0]))
    stood = np.array([pose_xyz_yaw(p, R) for p, R in zip(kin.sole_positions_m, kin.sole_rotations)])
    stood[1, 1] -= 0.02
    stood[1, 2] -= 0.003
    stood[0, 3] += 0.1
    sample = np.zeros(12)
    sample[0:3] = kin.sole_positions_m[1] + [0.3, 0.0, 0.1]  # a swing sample far from both
    released = swing_foot_task(kin, sample, config, stood, released=[0.0, 1.0])
    a = released.acceleration[6:9]
    np.testing.assert_allclose(a, config.kp_position_per_s2 * np.array([0.0, -0.02, -0.003]), atol=1e-9)
    np.testing.assert_array_equal(released.acceleration[0:6], 0.0)  # the left stays in contact
    J_left, J_right = kin.J_c[0:6, 6:], kin.J_c[6:12, 6:]
    left_leg = np.flatnonzero(np.any(J_left != 0.0, axis=0))
    right_leg = np.flatnonzero(np.any(J_right != 0.0, axis=0))
    wrench_left = np.linalg.lstsq(J_left[:, left_leg].T, released.joint_torque[left_leg], rcond=None)[0]
    np.testing.assert_allclose(wrench_left[3:6], [0.0, 0.0, 0.1 * config.rotational_stiffness_nm_per_rad], atol=1e-6)
    wrench_right = np.linalg.lstsq(J_right[:, right_leg].T, released.joint_torque[right_leg], rcond=None)[0]
    np.testing.assert_allclose(wrench_right[0:3], config.stiffness_n_per_m * np.array([0.0, -0.02, -0.003]),
                               atol=1e-6)
    assert np.linalg.norm(released.sigma[6:9]) > 0.0
    # Not released: a sole the plan swings follows the sample, and (S6) is off.
    swinging = swing_foot_task(kin, sample, config, stood)
    assert swinging.acceleration[6:9] @ np.array([1.0, 0.0, 0.3]) > 100.0
    np.testing.assert_allclose(swinging.joint_torque[left_leg], 0.0, atol=1e-9)


def test_the_stance_hold_captures_where_the_soles_stand_when_both_come_to_full_share(model):
    """The block's state: the soles' poses at the first tick, kept while both carry their full
    share, and captured again at the tick they both come back to it (after a step)."""
    from pydrake.common.value import AbstractValue
    from pydrake.systems.analysis import Simulator

    def block_at(shares_per_tick, released_per_tick=None):
        q, v, ctx = bent_knee_stance(model, np.random.default_rng(0), joint_sigma_rad=0.0, velocity_sigma=0.0)
        task = SwingFootTask(12, gains.swing_foot(stance_hold=True), period_s=0.005)
        simulator = Simulator(task)
        context = simulator.get_mutable_context()
        task.GetInputPort("swing_foot_reference").FixValue(context, np.zeros(12))
        port = task.GetInputPort("kinematics")
        poses = []
        for tick, shares in enumerate(shares_per_tick):
            kin = compute_task_kinematics(model, ctx, np.concatenate([q, v]), "reemc_c", np.array(shares))
            port.FixValue(context, AbstractValue.Make(kin))
            if released_per_tick is not None:
                task.GetInputPort("contact_state").FixValue(
                    context, ContactState(np.array(shares), np.array(released_per_tick[tick], bool)))
            simulator.AdvanceTo(0.005 * tick + 1e-4)  # the tick at 0.005 tick
            poses.append(task.stance_poses(context).copy())
            q = q.copy()
            q[model.GetJointByName("leg_right_1_joint").position_start()] += 0.1  # the right leg turns
        return poses

    poses = block_at([[1.0, 1.0], [1.0, 1.0], [1.0, 0.0], [1.0, 1.0]])
    np.testing.assert_array_equal(poses[1], poses[0])  # held while both are at full share
    np.testing.assert_array_equal(poses[2], poses[0])  # a step: not captured
    assert poses[3][1, 3] == pytest.approx(poses[0][1, 3] + 0.3, abs=0.02)  # captured again, turned
    np.testing.assert_allclose(poses[3][0], poses[0][0], atol=1e-12)
    # A sole the schedule released (C3) is still standing: no capture when it is back.
    poses = block_at([[1.0, 1.0], [1.0, 0.0], [1.0, 1.0]], [[0, 0], [0, 1], [0, 0]])
    np.testing.assert_array_equal(poses[2], poses[0])
    with pytest.raises(ValueError, match="stance_hold needs the controller's period_s"):
        SwingFootTask(12, gains.swing_foot(stance_hold=True))


def test_the_hold_share_must_be_a_share():
    for bad, message in ((1.5, "in \\[0, 1\\]"), (-0.1, ">= 0"), (float("nan"), "finite")):
        with pytest.raises(ValueError, match=f"walking.swing_foot.hold_below_share must be {message}"):
            SwingFootConfig(hold_below_share=bad).validate()
