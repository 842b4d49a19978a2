"""The compensator's edges (afc_drake/friction/compensator.py): the boundaries its documentation
draws (``|u| > 1``, ``|s| < dead zone``, bounds that may be equal), its default period, and what
its ``u`` output depends on."""

import dataclasses

import numpy as np
import pytest
from gains import compensator

from afc_drake.friction.compensator import LUGRE_ADAPTIVE_MODES as ADAPTIVE_MODES
from afc_drake.friction.compensator import LUGRE_MODES as COMPENSATOR_MODES
from afc_drake.friction.compensator import (
    AdaptiveLuGreCompensator,
    projected_adaptation_step,
    super_twisting_step,
)

JOINTS = ("j1", "j2")


def test_the_default_period_is_the_robots_200_hz():
    system = AdaptiveLuGreCompensator(JOINTS, "hosm", compensator())
    assert system.GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == 0.005


@pytest.mark.parametrize("mode", COMPENSATOR_MODES)
def test_u_reads_the_sliding_variable_only_in_the_adaptive_modes(mode):
    """``u`` is the direction of Eq. (16) or -sign(s): it depends on s (and the state), never on
    the joint velocity or the true friction; zero in the other modes."""
    system = AdaptiveLuGreCompensator(JOINTS, mode, compensator(), 0.005)
    u = system.GetOutputPort("u").get_index()
    feeds = {name: system.HasDirectFeedthrough(system.GetInputPort(name).get_index(), u)
             for name in ("sliding_variable", "joint_velocity", "true_friction_torque")}
    assert feeds == {"sliding_variable": mode in ADAPTIVE_MODES, "joint_velocity": False,
                     "true_friction_torque": False}


def test_super_twisting_integrates_the_smooth_sign_when_u_is_exactly_one():
    """``du_2/dt = -u`` only where ``|u| > 1``; at ``u = 1`` (s = 0, u_2 = 1) the smooth-sign term
    applies, which is zero at s = 0: u_2 stays."""
    u, u_2 = super_twisting_step(np.zeros(2), np.array([1.0, -1.0]), 0.005, gamma_1=1.0, gamma_2=2.0,
                                 s_0=1.0, lambda_=100.0)
    np.testing.assert_array_equal(u, [1.0, -1.0])
    np.testing.assert_array_equal(u_2, [1.0, -1.0])


def test_an_error_exactly_at_the_dead_zone_adapts():
    """Joints with ``|s| < dead_zone`` do not adapt; one with ``|s|`` equal to it does."""
    s = np.array([0.01, -0.01, 0.005])
    u = -np.sign(s)
    theta = projected_adaptation_step(np.ones(6), u, np.zeros(3), s, 0.005, gain=np.full(6, 100.0),
                                      theta_min=np.zeros(6), theta_max=np.full(6, 10.0), dead_zone=0.01)
    np.testing.assert_allclose(theta[:3], [1.0 + 0.005 * 100.0 * 0.01] * 2 + [1.0], rtol=1e-15)
    np.testing.assert_array_equal(theta[3:], np.ones(3))  # |qdot| = 0: theta_s does not move


def test_errors_above_the_limit_do_not_adapt_and_a_zero_limit_is_no_limit():
    """``error_limit``: joints with ``|s|`` above it keep their theta (an error friction cannot
    leave, a push), those at or below it adapt by Eq. (14b); 0 leaves every joint adapting."""
    s = np.array([0.3, -0.3, 0.15, 0.05])
    u, qdot = -np.sign(s), np.full(4, 0.5)
    step = dict(period_s=0.005, gain=np.full(8, 100.0), theta_min=np.zeros(8), theta_max=np.full(8, 10.0))
    limited = projected_adaptation_step(np.ones(8), u, qdot, s, error_limit=0.15, **step)
    free = projected_adaptation_step(np.ones(8), u, qdot, s, **step)
    grown = 1.0 + 0.005 * 100.0 * np.abs(s)
    np.testing.assert_allclose(limited[:4], [1.0, 1.0, grown[2], grown[3]], rtol=1e-15)
    np.testing.assert_allclose(limited[4:], [1.0, 1.0, 1.0 + 0.5 * (grown[2] - 1.0), 1.0 + 0.5 * (grown[3] - 1.0)],
                               rtol=1e-15)
    np.testing.assert_allclose(free[:4], grown, rtol=1e-15)


@pytest.mark.parametrize("changes", [
    {"theta_c_min_nm": 4.0, "theta_c_max_nm": 4.0, "theta_c0_nm": 4.0},  # theta_c held fixed
    {"theta_s_min": 2.0, "theta_s_max": 2.0, "theta_s0": 2.0},
    {"theta_c0_nm": 15.0, "theta_s0": 8.0},  # starting on the upper bounds
    {"theta_c0_nm_by_joint": {"j2": 15.0}, "theta_s0_by_joint": {"j1": 0.0}},
])
def test_bounds_and_initial_values_on_the_edge_are_accepted(changes):
    config = dataclasses.replace(compensator(), **changes)
    system = AdaptiveLuGreCompensator(JOINTS, "hosm", config, 0.005)
    context = system.CreateDefaultContext()
    theta = system.GetOutputPort("theta_hat").Eval(context)
    expected_c = [changes.get("theta_c0_nm_by_joint", {}).get(j, changes.get("theta_c0_nm", 0.0)) for j in JOINTS]
    expected_s = [changes.get("theta_s0_by_joint", {}).get(j, changes.get("theta_s0", 0.0)) for j in JOINTS]
    np.testing.assert_array_equal(theta, expected_c + expected_s)
