"""Eq. (13) in double support: the task error mapped to the joints, with the right sign."""

import numpy as np
import pytest

from afc_drake.friction.task_sliding import (
    TaskSlidingVariable,
    joint_mobility,
    joint_sliding_variable,
)
from afc_drake.kinematics.com_kinematics import compute_task_kinematics
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.robot import models
from afc_drake.robot.description import describe

REEMC = describe("reemc_c")


@pytest.fixture(scope="module")
def kinematics():
    plant = make_model_plant("reemc_c")
    context = plant.CreateDefaultContext()
    q = models.standing_positions(plant, context, "reemc_c", hip_pitch_rad=-0.3, knee_rad=0.6)
    x = np.concatenate([q, np.zeros(plant.num_velocities())])
    return compute_task_kinematics(plant, context, x, "reemc_c")


def test_joint_sliding_variable_reproduces_the_task_error(kinematics):
    """J_s_bar s = sigma: moving the joints along s produces exactly the task-velocity error."""
    sigma = np.array([0.01, -0.02, 0.03, 0.05, -0.01, 0.02])
    s = joint_sliding_variable(kinematics.J_s_bar, sigma)
    np.testing.assert_allclose(kinematics.J_s_bar @ s, sigma, atol=1e-10)


def test_com_too_low_gives_knee_flexion_sign(kinematics):
    """CoM below its reference (sigma_z < 0, actual minus desired): s at the knees is along
    further flexion (knee > 0 bends), so the compensator's u ~ -sign(s) extends them."""
    s = joint_sliding_variable(kinematics.J_s_bar, np.array([0, 0, -0.01, 0, 0, 0]))
    knees = [REEMC.joint_names.index(j) for j in ("leg_left_4_joint", "leg_right_4_joint")]
    assert np.all(s[knees] > 0)
    # Symmetric stance, symmetric error: both legs do the same.
    assert s[knees[0]] == pytest.approx(s[knees[1]], rel=1e-6)


def test_null_space_term_does_not_change_the_task(kinematics):
    qdot_d = np.linspace(-0.1, 0.1, 12)
    s0 = joint_sliding_variable(kinematics.J_s_bar, np.zeros(6))
    s1 = joint_sliding_variable(kinematics.J_s_bar, np.zeros(6), qdot_d)
    np.testing.assert_allclose(s0, 0.0)
    np.testing.assert_allclose(kinematics.J_s_bar @ s1, 0.0, atol=1e-10)


def test_system_wraps_the_function(kinematics):
    from pydrake.common.value import AbstractValue  # noqa: PLC0415

    system = TaskSlidingVariable(12)
    context = system.CreateDefaultContext()
    system.GetInputPort("kinematics").FixValue(context, AbstractValue.Make(kinematics))
    sigma = np.array([0.0, 0.01, -0.01, 0.0, 0.02, 0.0])
    system.GetInputPort("sliding_sigma").FixValue(context, sigma)
    np.testing.assert_allclose(
        system.GetOutputPort("sliding_variable").Eval(context), joint_sliding_variable(kinematics.J_s_bar, sigma)
    )


def constrained_joint_acceleration(kin, tau_j, load_share):
    """vdot of ``M vdot + J^T f = S^T tau`` with the soles in contact held (``J vdot = 0``),
    from the full KKT system (zero velocity)."""
    rows = [r for k in range(2) if load_share[k] > 0.0 for r in range(6 * k, 6 * k + 6)]
    J = kin.J_c[rows]
    nv, m = kin.M.shape[0], len(rows)
    kkt = np.block([[kin.M, J.T], [J, np.zeros((m, m))]])
    rhs = np.concatenate([np.concatenate([np.zeros(6), tau_j]), np.zeros(m)])
    return np.linalg.solve(kkt, rhs)[6:nv]


@pytest.mark.parametrize("load_share", [(1.0, 1.0), (0.0, 1.0), (1.0, 0.0)])
def test_joint_mobility_is_the_held_robots_response_to_a_unit_torque(load_share):
    """b_i: the acceleration of joint i per N m at joint i alone, the soles in contact held; a
    swinging foot's ankle moves ~10x more per N m than the same ankle standing."""
    plant = make_model_plant("reemc_c")
    context = plant.CreateDefaultContext()
    q = models.standing_positions(plant, context, "reemc_c", hip_pitch_rad=-0.3, knee_rad=0.6)
    x = np.concatenate([q, np.zeros(plant.num_velocities())])
    kin = compute_task_kinematics(plant, context, x, "reemc_c", np.array(load_share))
    b = joint_mobility(kin.M, kin.J_c, kin.load_share)
    n = b.size
    expected = [constrained_joint_acceleration(kin, np.eye(n)[i], load_share)[i] for i in range(n)]
    np.testing.assert_allclose(b, expected, rtol=1e-9)
    assert (b > 0.0).all()
    ankle_pitch = [REEMC.joint_names.index(REEMC.leg_joint(side, "ankle_pitch")) for side in ("left", "right")]
    swinging = [k for k in range(2) if load_share[k] == 0.0]
    for k in swinging:
        assert b[ankle_pitch[k]] > 10.0 * b[ankle_pitch[1 - k]]
