"""Tests of the adaptive LuGre friction compensator, Eq. (12)-(16) (issue 3, part 1).

No robot plant: the pure functions, the `LeafSystem` stepped by hand, and a 1-DoF inertia with
Coulomb friction integrated in numpy.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from gains import FRICTION_FACTS, compensator
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from afc_drake.friction.compensator import LUGRE_MODES as COMPENSATOR_MODES
from afc_drake.friction.compensator import (
    AdaptiveLuGreCompensator,
    CompensatorConfig,
    coulomb_viscous_torque,
    first_order_direction,
    friction_bound_torque,
    friction_regressor,
    implicit_sliding_prediction,
    projected_adaptation_step,
    resolve_compensator,
    super_twisting_direction,
    super_twisting_step,
)

PERIOD_S = 0.005  # the robot's 200 Hz interface rate
JOINTS = ("j1", "j2")


class Harness:
    """One compensator and one context, stepped like the simulator does at each tick."""

    def __init__(self, mode, config=None, joints=JOINTS, system=None):
        self.system = system or AdaptiveLuGreCompensator(joints, mode, compensator() if config is None else config, PERIOD_S)
        self.context = self.system.CreateDefaultContext()
        self.n = len(self.system.joint_names)
        self.set_inputs(np.zeros(self.n), np.zeros(self.n))

    def set_inputs(self, s, qdot, tau_f=None):
        sys, ctx = self.system, self.context
        sys.GetInputPort("sliding_variable").FixValue(ctx, np.asarray(s, dtype=float))
        sys.GetInputPort("joint_velocity").FixValue(ctx, np.asarray(qdot, dtype=float))
        if tau_f is not None:
            sys.GetInputPort("true_friction_torque").FixValue(ctx, np.asarray(tau_f, dtype=float))

    def tick(self, s, qdot):
        """Sets the inputs, applies the periodic update, returns the outputs after it."""
        self.set_inputs(s, qdot)
        if self.system.mode in ("first_order", "hosm"):
            updated = self.system.EvalUniquePeriodicDiscreteUpdate(self.context)
            self.context.SetDiscreteState(updated.value())
        return self.outputs()

    def outputs(self):
        return {
            name: self.system.GetOutputPort(name).Eval(self.context).copy()
            for name in ("compensation_torque", "theta_hat", "u")
        }


# --- Pure functions -------------------------------------------------------------------------


def test_regressor_product_equals_elementwise_torque():
    rng = np.random.default_rng(3)
    u, qdot = rng.uniform(-1, 1, 4), rng.uniform(-2, 2, 4)
    theta = rng.uniform(0, 10, 8)
    np.testing.assert_allclose(
        friction_regressor(u, qdot) @ theta, friction_bound_torque(u, qdot, theta), rtol=1e-14
    )


def test_adaptation_gradient_is_minus_gamma_regressor_transpose_s():
    rng = np.random.default_rng(4)
    u, qdot, s = rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3), rng.uniform(-0.1, 0.1, 3)
    gain = np.array([1000.0] * 3 + [100.0] * 3)
    theta = np.full(6, 5.0)
    step = projected_adaptation_step(
        theta, u, qdot, s, 1e-4, gain=gain, theta_min=np.zeros(6), theta_max=np.full(6, 1e3)
    )
    expected = theta - 1e-4 * gain * (friction_regressor(u, qdot).T @ s)
    np.testing.assert_allclose(step, expected, rtol=1e-14)


def test_dead_zone_freezes_adaptation_of_small_errors_only():
    s = np.array([0.001, 0.1])
    theta = projected_adaptation_step(
        np.zeros(4),
        first_order_direction(s),
        np.ones(2),
        s,
        PERIOD_S,
        gain=np.full(4, 100.0),
        theta_min=np.zeros(4),
        theta_max=np.full(4, 50.0),
        dead_zone=0.01,
    )
    assert theta[0] == 0.0 and theta[2] == 0.0
    assert theta[1] > 0.0 and theta[3] > 0.0


def test_coulomb_viscous_feedforward_adds_friction_along_motion():
    qdot = np.array([-1.0, -1e-4, 0.0, 1e-4, 1.0])
    tau = coulomb_viscous_torque(qdot, 4.0, 2.0, 0.01)
    # Full Coulomb + viscous torque along the motion away from rest, no torque at rest.
    np.testing.assert_allclose(tau[[0, 4]], [-6.0, 6.0], rtol=1e-6)
    assert tau[2] == 0.0
    # Inside the velocity band the torque is small (no chattering at rest) but signed.
    assert 0 < tau[3] < 0.05 * 4.0 and tau[1] == -tau[3]


# --- Adaptation: theta grows while an error persists, stops at the bound ----------------------


@pytest.mark.parametrize("mode", ["first_order", "hosm"])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_theta_grows_while_error_held_and_stops_at_projection_bound(mode, sign):
    config = compensator()
    harness = Harness(mode, config)
    s, qdot = sign * np.array([0.2, 0.1]), np.array([0.5, -0.6])
    history = np.array([harness.tick(s, qdot)["theta_hat"] for _ in range(int(4.0 / PERIOD_S))])
    # Never decreases while the error is held, and it does start growing at once.
    assert np.all(np.diff(history, axis=0) >= 0.0)
    assert np.all(history[5] > 0.0)
    bounds = np.array([config.theta_c_max_nm] * 2 + [config.theta_s_max] * 2)
    # It reaches the projection bound and stays exactly there.
    np.testing.assert_array_equal(history[-1], bounds)
    assert np.all(history <= bounds)


@pytest.mark.parametrize("theta_min", [0.0, 0.5])
def test_projection_holds_theta_exactly_at_its_lower_bound(theta_min):
    """Where u_i s_i > 0 Eq. (14b) lowers theta; the Euler step would take joint 0's theta_c and
    theta_s below the bound (checked), so the projection returns the bound itself, not a value
    near it. Joint 1 (u s < 0) grows and keeps its plain Euler step."""
    u, qdot, s = np.array([1.0, -1.0]), np.array([0.8, 0.3]), np.array([0.2, 0.1])
    gain = np.array([1000.0, 1000.0, 100.0, 100.0])
    theta = theta_min + np.array([0.05, 1.0, 0.01, 1.0])
    low, high = np.full(4, theta_min), np.full(4, theta_min + 50.0)
    euler = theta - PERIOD_S * gain * (friction_regressor(u, qdot).T @ s)
    assert euler[0] < theta_min and euler[2] < theta_min  # the update pushes below the bound
    step = projected_adaptation_step(theta, u, qdot, s, PERIOD_S, gain=gain, theta_min=low, theta_max=high)
    assert step[0] == theta_min and step[2] == theta_min
    np.testing.assert_allclose(step[[1, 3]], euler[[1, 3]], rtol=1e-14)


def test_super_twisting_overshoot_lowers_theta_to_its_bound_and_no_further():
    """hosm: with the integral term u_2 still at +1 from a past error, u and a small positive s
    share a sign (u s > 0), so Eq. (14b) lowers theta every tick; theta_c and theta_s come down
    to their lower bounds (0.2 N m, 0.1 N m s/rad here) and stay exactly there."""
    # gamma_2 and lambda small enough that u_2 stays positive over the 300 ticks.
    config = compensator(theta_c_min_nm=0.2, theta_s_min=0.1, theta_c0_nm=0.3, theta_s0=0.15, gamma_2=2.0, lambda_=100.0)
    harness = Harness("hosm", config, joints=("j1",))
    harness.context.SetDiscreteState(np.array([0.3, 0.15, 1.0]))  # [theta_c, theta_s, u_2]
    s, qdot = np.array([1e-3]), np.array([0.5])
    history, signs = [], []
    for _ in range(300):
        signs.append(harness.outputs()["u"][0] * s[0] > 0.0)
        history.append(harness.tick(s, qdot)["theta_hat"])
    history = np.array(history)
    assert all(signs)  # the update pushed down on every tick
    assert np.all(np.diff(history, axis=0) <= 0.0)
    np.testing.assert_array_equal(history[-1], [0.2, 0.1])
    assert np.all(history >= [0.2, 0.1])


def test_theta_does_not_adapt_without_error_or_in_fixed_modes():
    harness = Harness("hosm")
    for _ in range(100):
        out = harness.tick(np.zeros(2), np.array([1.0, -1.0]))
    np.testing.assert_array_equal(out["theta_hat"], np.zeros(4))
    config = compensator(theta_c0_nm=3.0, theta_s0_by_joint={"j2": 1.5})
    for mode in ("none", "coulomb_viscous", "oracle"):
        fixed = Harness(mode, config)
        fixed.set_inputs(np.full(2, 0.3), np.ones(2), tau_f=np.ones(2))
        np.testing.assert_array_equal(fixed.outputs()["theta_hat"], [3.0, 3.0, 0.0, 1.5])


# --- Direction u: bounded, continuous under hosm, switching under first_order -----------------


def slow_zero_crossing(duration_s=4.0, amplitude=0.05):
    """s falling slowly and linearly from +amplitude to -amplitude (one joint)."""
    return np.linspace(amplitude, -amplitude, int(duration_s / PERIOD_S))


def test_hosm_u_is_continuous_across_zero_while_first_order_switches_abruptly():
    jumps = {}
    for mode in ("first_order", "hosm"):
        harness = Harness(mode, joints=("j",))
        u = np.array([harness.tick([s], [0.2])["u"][0] for s in slow_zero_crossing()])
        assert u[0] < 0 and u[-1] > 0  # u ~ -sign(s) at both ends
        jumps[mode] = np.max(np.abs(np.diff(u)))
    assert jumps["first_order"] >= 1.0  # sign flips from -1 through 0 to +1
    assert jumps["hosm"] < 0.1, jumps


@pytest.mark.parametrize(
    "level, converges", [(1e-4, False), (0.01, True), (0.3, True), (5.0, True)]
)
def test_hosm_u_stays_within_unit_band(level, converges):
    """Held errors of any size (and a sudden reversal) keep |u| near 1: u is a direction."""
    config = compensator()
    harness = Harness("hosm", config, joints=("j",))
    s_profile = np.concatenate([np.full(600, level), np.full(600, -level)])
    u = np.array([harness.tick([s], [0.0])["u"][0] for s in s_profile])
    # One Euler step of u_2 may overshoot the |u| = 1 switching surface.
    overshoot = PERIOD_S * max(config.gamma_2, 1.0 + config.gamma_1 * np.sqrt(config.s_0))
    assert np.max(np.abs(u)) <= 1.0 + overshoot
    # Held for 3 s, u converges to -sign(s), magnitude ~1, once tanh(lambda s) is not tiny
    # (at |s| = 1e-4 it is 0.01: u_2 creeps at 0.02 1/s, far from converged).
    assert np.sign(u[599]) == -1.0 and np.sign(u[-1]) == 1.0
    if converges:
        assert u[599] == pytest.approx(-1.0, abs=0.05) and u[-1] == pytest.approx(1.0, abs=0.05)


def test_super_twisting_integral_term_recovers_from_saturation():
    u, u_2 = super_twisting_step(
        np.array([0.0]), np.array([3.0]), PERIOD_S, gamma_1=1.0, gamma_2=2.0, s_0=1.0, lambda_=100.0
    )
    assert u[0] == 3.0 and u_2[0] == pytest.approx(3.0 - PERIOD_S * 3.0)


# --- Sign: the compensation torque pushes against the error ---------------------------------


@pytest.mark.parametrize("mode", ["first_order", "hosm"])
def test_compensation_torque_opposes_the_error(mode):
    # s = actual minus desired: joint 1 too fast (s > 0), joint 2 too slow (s < 0).
    config = compensator(theta_c0_nm=2.0, theta_s0=1.0)
    harness = Harness(mode, config)
    s, qdot = np.array([0.1, -0.1]), np.array([0.4, 0.4])
    for _ in range(100):  # 0.5 s: long enough for the super-twisting u to reach |u| = 1
        tau = harness.tick(s, qdot)["compensation_torque"]
    assert tau[0] < 0 < tau[1]
    # Magnitude: the full adapted friction bound theta_c + theta_s |qdot|, u saturated at 1.
    theta = harness.outputs()["theta_hat"]
    np.testing.assert_allclose(np.abs(tau), theta[:2] + theta[2:] * 0.4, rtol=0.05)


def test_sliding_term_restores():
    harness = Harness("hosm", compensator(k_p=10.0, gamma_c=0.0, gamma_s=0.0))
    harness.set_inputs(np.array([0.1, -0.2]), np.zeros(2))
    # theta_hat = 0, so only tau^s = -K_P s remains (Eq. (15)).
    np.testing.assert_allclose(harness.outputs()["compensation_torque"], [-1.0, 2.0])


def test_oracle_adds_the_true_friction_torque():
    """The joint receives tau_motor + tau_comp - tau_f: the oracle cancels friction exactly."""
    harness = Harness("oracle")
    tau_f = np.array([3.0, -7.5])
    harness.set_inputs(np.array([0.1, 0.1]), np.array([1.0, -1.0]), tau_f=tau_f)
    tau_motor = np.array([0.4, 0.2])
    net = tau_motor + harness.outputs()["compensation_torque"] - tau_f
    np.testing.assert_allclose(net, tau_motor)


def test_none_compensates_nothing():
    harness = Harness("none")
    harness.set_inputs(np.full(2, 0.5), np.full(2, 1.0))
    np.testing.assert_array_equal(harness.outputs()["compensation_torque"], np.zeros(2))


# --- State lives in the context ------------------------------------------------------------


def test_two_contexts_of_one_system_evolve_independently():
    system = AdaptiveLuGreCompensator(JOINTS, "hosm", compensator(), PERIOD_S)
    a, b = Harness("hosm", system=system), Harness("hosm", system=system)
    for _ in range(50):
        a.tick(np.array([0.1, -0.05]), np.array([0.5, 0.5]))
    out_b = b.outputs()
    np.testing.assert_array_equal(out_b["theta_hat"], np.zeros(4))
    np.testing.assert_array_equal(out_b["u"], np.zeros(2))
    assert np.all(a.outputs()["theta_hat"] > 0)
    # b then evolves on its own, with the other sign of error, unaffected by a.
    for _ in range(10):
        b.tick(np.array([-0.1, 0.05]), np.array([0.5, 0.5]))
    assert b.outputs()["u"][0] > 0 > a.outputs()["u"][0]


# --- Drake wiring ---------------------------------------------------------------------------


@pytest.mark.parametrize("mode", COMPENSATOR_MODES)
def test_feedthrough_is_declared_narrowly(mode):
    system = AdaptiveLuGreCompensator(JOINTS, mode, compensator(), PERIOD_S)
    port = {
        name: system.GetInputPort(name).get_index()
        for name in ("sliding_variable", "joint_velocity", "true_friction_torque")
    }
    torque = system.GetOutputPort("compensation_torque").get_index()
    theta = system.GetOutputPort("theta_hat").get_index()
    for index in port.values():
        assert not system.HasDirectFeedthrough(index, theta)
    assert system.HasDirectFeedthrough(port["true_friction_torque"], torque) == (mode == "oracle")
    assert system.HasDirectFeedthrough(port["sliding_variable"], torque) == (
        mode in ("first_order", "hosm")
    )


def test_periodic_update_runs_at_the_period_in_a_simulator():
    """Held error, first-order law: theta_c grows at exactly Gamma_c |s| (Eq. (14b))."""
    builder = DiagramBuilder()
    config = compensator(theta_c_max_nm=1e3)
    comp = builder.AddSystem(AdaptiveLuGreCompensator(("j",), "first_order", config, PERIOD_S))
    s_abs = 0.01
    builder.Connect(
        builder.AddSystem(ConstantVectorSource([s_abs])).get_output_port(),
        comp.GetInputPort("sliding_variable"),
    )
    builder.Connect(
        builder.AddSystem(ConstantVectorSource([0.0])).get_output_port(),
        comp.GetInputPort("joint_velocity"),
    )
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(1.0)
    theta_c = comp.GetOutputPort("theta_hat").Eval(
        comp.GetMyContextFromRoot(simulator.get_context())
    )[0]
    per_update = PERIOD_S * config.gamma_c * s_abs
    updates = theta_c / per_update
    assert updates == pytest.approx(round(updates), abs=1e-9)
    assert 1.0 / PERIOD_S <= round(updates) <= 1.0 / PERIOD_S + 1


# --- Configuration ---------------------------------------------------------------------------


def test_config_loads_from_yaml_with_per_joint_overrides():
    config = yaml_load_typed(
        schema=CompensatorConfig,
        data="gamma_c: 500.0\ntheta_c0_nm: 1.0\ntheta_c0_nm_by_joint: {j2: 4.0}\n",
    )
    harness = Harness("hosm", resolve_compensator(config, FRICTION_FACTS))
    np.testing.assert_array_equal(harness.outputs()["theta_hat"][:2], [1.0, 4.0])
    assert config.gamma_c == 500.0 and config.gamma_s is None


@pytest.mark.parametrize(
    "changes, field_name",
    [
        ({"gamma_1": -1.0}, "gamma_1"),
        ({"gamma_2": 0.0}, "gamma_2"),
        ({"lambda_": 0.0}, "lambda_"),
        ({"s_0": -0.1}, "s_0"),
        ({"gamma_c": -5.0}, "gamma_c"),
        ({"k_p": float("nan")}, "k_p"),
        ({"theta_c_max_nm": -1.0}, "theta_c_max_nm"),
        ({"theta_s_min": 5.0, "theta_s_max": 1.0}, "theta_s_max"),
        ({"theta_c0_nm": 20.0}, "theta_c0_nm"),
        ({"theta_s0_by_joint": {"j1": 30.0}}, "theta_s0_by_joint[j1]"),
        ({"coulomb_nm_by_joint": {"knee": 3.0}}, "coulomb_nm_by_joint"),
        ({"coulomb_velocity_band_rad_per_s": 0.0}, "coulomb_velocity_band_rad_per_s"),
        ({"adaptation_dead_zone_rad_per_s": -0.1}, "adaptation_dead_zone_rad_per_s"),
    ],
)
def test_bad_config_raises_naming_the_field(changes, field_name):
    config = dataclasses.replace(compensator(), **changes)
    with pytest.raises(ValueError, match=rf"compensator\.{field_name}".replace("[", r"\[")):
        AdaptiveLuGreCompensator(JOINTS, "hosm", config, PERIOD_S)


def test_bad_mode_or_period_raises():
    with pytest.raises(ValueError, match="mode"):
        AdaptiveLuGreCompensator(JOINTS, "hsom", compensator(), PERIOD_S)
    with pytest.raises(ValueError, match="period_s"):
        AdaptiveLuGreCompensator(JOINTS, "hosm", compensator(), 0.0)
    with pytest.raises(ValueError, match="joint_names"):
        AdaptiveLuGreCompensator(("a", "a"), "hosm", compensator(), PERIOD_S)


# --- Closed loop: 1-DoF inertia with Coulomb friction, PD tracking a slow sine ---------------

INERTIA_KG_M2 = 0.5
COULOMB_NM = 5.0
KP_NM_PER_RAD, KD_NM_S_PER_RAD = 100.0, 20.0
AMPLITUDE_RAD, REF_PERIOD_S = 0.3, 2.0
PLANT_DT_S = 0.001


def track_sine(mode, config=None, duration_s=8.0):
    """Tracking error (rad) per controller tick of a PD plus the compensator on one joint.

    ``J qddot = tau_pd + tau_comp - tau_f``; the Coulomb friction (sticking included) is
    integrated implicitly: the joint stays at rest while the net torque is below COULOMB_NM.
    """
    harness = Harness(mode, config, joints=("j",))
    w = 2 * np.pi / REF_PERIOD_S
    q = v = 0.0
    errors = []
    substeps = round(PERIOD_S / PLANT_DT_S)
    for k in range(int(duration_s / PERIOD_S)):
        t = k * PERIOD_S
        q_d, v_d = AMPLITUDE_RAD * np.sin(w * t), AMPLITUDE_RAD * w * np.cos(w * t)
        a_d = -AMPLITUDE_RAD * w * w * np.sin(w * t)
        s = (v - v_d) + KP_NM_PER_RAD / KD_NM_S_PER_RAD * (q - q_d)  # actual minus desired
        tau_comp = harness.tick([s], [v])["compensation_torque"][0]
        tau = INERTIA_KG_M2 * a_d - KP_NM_PER_RAD * (q - q_d) - KD_NM_S_PER_RAD * (v - v_d)
        tau += tau_comp
        for _ in range(substeps):
            v_free = v + PLANT_DT_S / INERTIA_KG_M2 * tau
            stick = PLANT_DT_S / INERTIA_KG_M2 * COULOMB_NM
            v = 0.0 if abs(v_free) <= stick else v_free - np.sign(v_free) * stick
            q += PLANT_DT_S * v
        errors.append(q - q_d)
    return np.array(errors), harness.outputs()["theta_hat"]


def rms_over(errors, start_s, stop_s):
    return float(np.sqrt(np.mean(errors[int(start_s / PERIOD_S) : int(stop_s / PERIOD_S)] ** 2)))


def test_hosm_tracks_much_better_than_no_compensation_late_in_the_run():
    errors_none, _ = track_sine("none")
    errors_hosm, theta = track_sine("hosm")
    late_none, late_hosm = rms_over(errors_none, 6.0, 8.0), rms_over(errors_hosm, 6.0, 8.0)
    assert late_hosm < 0.25 * late_none, (late_hosm, late_none)
    assert theta[0] >= COULOMB_NM  # the adapted bound covers the friction it compensates


def test_tracking_error_shrinks_as_theta_adapts():
    """With a slower Gamma_c the adaptation is visible: late error well below early error."""
    errors_none, _ = track_sine("none")
    errors_hosm, theta = track_sine("hosm", compensator(gamma_c=100.0))
    assert rms_over(errors_hosm, 6.0, 8.0) < 0.5 * rms_over(errors_hosm, 0.0, 2.0)
    # Without compensation there is nothing to learn: the error does not shrink.
    assert rms_over(errors_none, 6.0, 8.0) > 0.9 * rms_over(errors_none, 0.0, 2.0)
    assert theta[0] > 0.5 * COULOMB_NM


# --- The implicit direction (compensator_gains.implicit_direction) --------------------------

def test_implicit_prediction_solves_its_equation_and_is_the_explicit_law_without_mobility():
    rng = np.random.default_rng(5)
    s = rng.normal(0.0, 1.0, 200) * 10.0 ** rng.uniform(-4, 0.5, 200)
    g = 10.0 ** rng.uniform(-3, 1, 200)
    gamma_1, s_0, lambda_ = 1.0, 1.0, 200.0
    s_plus = implicit_sliding_prediction(s, g, gamma_1, s_0, lambda_)
    u_1 = super_twisting_direction(s_plus, np.zeros_like(s), gamma_1, s_0, lambda_)
    np.testing.assert_allclose(s_plus, s + g * u_1, atol=1e-9)  # s+ = s + g u_1(s+)
    assert (np.sign(s_plus) == np.sign(s)).all() and (np.abs(s_plus) <= np.abs(s)).all()
    np.testing.assert_array_equal(implicit_sliding_prediction(s, np.zeros_like(s), gamma_1, s_0, lambda_), s)


def implicit_config(**changes):
    settings = dict(gamma_c=1000.0, gamma_2=5.0, lambda_=200.0, implicit_direction=True, implicit_response_factor=1.0)
    return compensator(**(settings | changes))


def test_on_a_heavy_joint_the_implicit_direction_is_the_papers():
    """A joint that one sample of theta_c hardly moves (a stance leg: the body) gets Eq. (16)."""
    explicit = Harness("hosm", dataclasses.replace(implicit_config(), implicit_direction=False))
    implicit = Harness("hosm", implicit_config())
    implicit.system.GetInputPort("joint_mobility").FixValue(implicit.context, np.full(2, 1e-9))
    for s in ([0.05, -0.2], [0.01, 0.3], [-0.02, 0.0]):
        a, b = explicit.tick(s, [0.1, -0.1]), implicit.tick(s, [0.1, -0.1])
        np.testing.assert_allclose(b["compensation_torque"], a["compensation_torque"], atol=1e-5)


def test_the_implicit_direction_needs_the_joint_mobility():
    harness = Harness("hosm", implicit_config())
    with pytest.raises(RuntimeError, match="joint_mobility"):
        harness.outputs()
    with pytest.raises(ValueError, match=r"compensator\.implicit_response_factor"):
        AdaptiveLuGreCompensator(JOINTS, "hosm", implicit_config(implicit_response_factor=0.0), PERIOD_S)


FOOT_INERTIA_KG_M2, FOOT_COULOMB_NM = 0.02, 2.0  # an ankle with a foot, swinging


def track_on_a_light_joint(mode, config=None):
    """``(late tracking RMS (rad), torque total variation (N m/s), largest |torque| (N m))`` of a
    PD that a 5 ms sample allows on a swinging foot (K_d dt / I = 0.5) plus the compensator,
    tracking a 0.3 rad, 2 s sine for 4 s against Coulomb friction (integrated as in
    `track_sine`)."""
    harness = Harness(mode, config, joints=("j",))
    if config is not None and config.implicit_direction:
        harness.system.GetInputPort("joint_mobility").FixValue(harness.context, [1.0 / FOOT_INERTIA_KG_M2])
    kp, kd, dt = 20.0, 2.0, 0.0002
    w = 2 * np.pi / REF_PERIOD_S
    q = v = 0.0
    errors, torques = [], []
    for k in range(int(4.0 / PERIOD_S)):
        t = k * PERIOD_S
        q_d, v_d, a_d = AMPLITUDE_RAD * np.sin(w * t), AMPLITUDE_RAD * w * np.cos(w * t), -AMPLITUDE_RAD * w * w * np.sin(w * t)
        s = (v - v_d) + kp / kd * (q - q_d)
        tau = FOOT_INERTIA_KG_M2 * a_d - kp * (q - q_d) - kd * (v - v_d) + harness.tick([s], [v])["compensation_torque"][0]
        for _ in range(round(PERIOD_S / dt)):
            v_free = v + dt / FOOT_INERTIA_KG_M2 * tau
            stick = dt / FOOT_INERTIA_KG_M2 * FOOT_COULOMB_NM
            v = 0.0 if abs(v_free) <= stick else v_free - np.sign(v_free) * stick
            q += dt * v
        errors.append(q - q_d)
        torques.append(tau)
    late = np.array(errors[len(errors) // 2:])
    return float(np.sqrt(np.mean(late**2))), float(np.abs(np.diff(torques)).sum() / 4.0), float(np.max(np.abs(torques)))


def test_on_a_light_joint_the_explicit_law_chatters_and_the_implicit_one_compensates():
    """One sample of theta_c (up to 15 N m) reverses a foot's ankle (I = 0.02 kg m^2): Eq. (16)
    explicit at 200 Hz chatters from bound to bound (with theta_s it diverges; here theta_s is
    held at 0 to keep it finite). Evaluated at the s it leads to, the direction compensates the
    friction without the chatter."""
    none_rms, _, _ = track_on_a_light_joint("none")
    explicit = dataclasses.replace(implicit_config(theta_s_max=0.0), implicit_direction=False)
    explicit_rms, explicit_tv, explicit_peak = track_on_a_light_joint("hosm", explicit)
    implicit_rms, implicit_tv, implicit_peak = track_on_a_light_joint("hosm", implicit_config(theta_s_max=0.0))
    print(f"late RMS: none {none_rms:.4f}, explicit {explicit_rms:.4f}, implicit {implicit_rms:.4f} rad; "
          f"torque TV explicit {explicit_tv:.0f}, implicit {implicit_tv:.1f} N m/s; peaks {explicit_peak:.1f} / "
          f"{implicit_peak:.1f} N m")
    assert explicit_peak > compensator().theta_c_max_nm and implicit_peak < 0.3 * explicit_peak
    assert implicit_tv < 0.01 * explicit_tv
    assert implicit_rms < 0.2 * explicit_rms and implicit_rms < 0.1 * none_rms
    _, _, with_viscous_peak = track_on_a_light_joint("hosm", implicit_config())
    assert with_viscous_peak < 10.0  # the implicit law stays bounded with theta_s adapting too
