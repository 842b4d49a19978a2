"""The pelvis-wrench observer (generalized-momentum residual of Eq. (1a)): exactness, filter,
and the push of issue 4 estimated in closed loop from the controller's own signals."""

import numpy as np
import pytest
from stances import bent_knee_stance

from afc_drake.estimation.momentum_observer import (
    DisturbanceObserverConfig,
    ObserverSample,
    base_wrench_generalized_force,
    first_order_filter,
    momentum_residual,
    observe,
    split_base_wrench,
    wrench_about_com,
)
from afc_drake.kinematics.com_kinematics import compute_task_kinematics
from afc_drake.kinematics.model_plant import make_model_plant

DT_S = 0.005


@pytest.fixture(scope="module")
def plant():
    return make_model_plant("reemc_c")


def stance(plant, seed):
    rng = np.random.default_rng(seed)
    q, v, ctx = bent_knee_stance(plant, rng, joint_sigma_rad=0.05, velocity_sigma=0.3)
    return compute_task_kinematics(plant, ctx, np.concatenate([q, v]), "reemc_c"), q, v, rng


def forward_velocity(kin, v, tau_j, F, tau_ext, dt_s):
    """One step of (1a) with M and h held: v+ = v + dt M^-1 (S^T tau + J_c^T F + tau_ext - h)."""
    rhs = kin.J_c.T @ F + tau_ext - kin.h
    rhs[6:] += tau_j
    return v + dt_s * np.linalg.solve(kin.M, rhs)


def test_residual_separates_sole_wrenches_from_the_pelvis_wrench(plant):
    """Under the dynamics (1a) with sole wrenches F and a wrench w on the pelvis, the residual is
    J_c^T F + tau_ext and `split_base_wrench` returns F and w exactly."""
    kin, _, v, rng = stance(plant, 0)
    tau_j = 30.0 * rng.standard_normal(12)
    F = np.tile([0.0, 0.0, 420.0, 0.0, 0.0, 0.0], 2) + 20.0 * rng.standard_normal(12)
    w = np.array([5.0, 150.0, -3.0, 2.0, -1.0, 4.0])  # [f; n], N and N m
    tau_ext = base_wrench_generalized_force(w, plant.num_velocities())
    v_next = forward_velocity(kin, v, tau_j, F, tau_ext, DT_S)
    r = momentum_residual(kin.M, kin.M, kin.h, kin.h, v, v_next, tau_j, DT_S)
    np.testing.assert_allclose(r, kin.J_c.T @ F + tau_ext, rtol=1e-9, atol=1e-6)
    F_hat, w_hat = split_base_wrench(r, kin.J_c)
    np.testing.assert_allclose(F_hat, F, atol=1e-6)
    np.testing.assert_allclose(w_hat, w, atol=1e-6)


def test_estimate_converges_to_a_constant_push_with_the_time_constant(plant):
    """A constant pelvis force from rest: after one time constant the estimate has 1 - 1/e of
    it (first-order observer, gain 1/T), after five it is within 1 %."""
    kin, q, v, rng = stance(plant, 1)
    T = 0.02
    tau_j = 30.0 * rng.standard_normal(12)
    F = np.tile([0.0, 0.0, 420.0, 0.0, 0.0, 0.0], 2)
    w = np.array([0.0, 150.0, 0.0, 0.0, 0.0, 0.0])
    tau_ext = base_wrench_generalized_force(w, plant.num_velocities())
    previous = ObserverSample(M=kin.M, h=kin.h, v=v, tau_j=tau_j, base_wrench=np.zeros(6))
    history = []
    for _ in range(int(round(5 * T / DT_S))):
        v = forward_velocity(kin, previous.v, tau_j, F, tau_ext, DT_S)
        estimate = observe(previous, kin, v, q[4:7], DT_S, T)
        history.append(estimate.base_wrench[1])
        previous = ObserverSample(M=kin.M, h=kin.h, v=v, tau_j=tau_j, base_wrench=estimate.base_wrench)
    steps_per_T = int(round(T / DT_S))
    assert history[steps_per_T - 1] == pytest.approx(150.0 * (1.0 - np.exp(-1.0)), rel=1e-6)
    assert history[-1] == pytest.approx(150.0, rel=0.01)
    np.testing.assert_allclose(estimate.contact_wrenches, F, atol=1e-6)


def test_first_sample_estimates_nothing(plant):
    kin, q, v, _ = stance(plant, 2)
    estimate = observe(None, kin, v, q[4:7], DT_S, 0.01)
    assert not estimate.base_wrench.any() and not estimate.generalized_force.any()


def test_a_residual_that_is_not_finite_gives_a_zero_estimate_not_nan(plant):
    """After a fall the state estimate can run wild: a velocity of 1e308 (the residual
    overflows) or inf gives the zero estimate, flagged, never inf or NaN for the distribution and
    the TSID; a sane sample right after it is estimated again."""
    kin, q, v, rng = stance(plant, 3)
    previous = ObserverSample(M=kin.M, h=kin.h, v=v, tau_j=np.zeros(12), base_wrench=np.full(6, 50.0))
    for wild in (1e308, np.inf, np.nan):
        bad = v.copy()
        bad[7] = wild
        estimate = observe(previous, kin, bad, q[4:7], DT_S, 0.01)
        assert not estimate.finite
        for field in (estimate.base_wrench, estimate.com_wrench, estimate.generalized_force, estimate.contact_wrenches):
            np.testing.assert_array_equal(field, 0.0)
    sane = observe(previous, kin, v, q[4:7], DT_S, 0.01)
    assert sane.finite and np.all(np.isfinite(sane.base_wrench)) and sane.base_wrench.any()


def test_wrench_about_the_com_adds_the_moment_of_the_force():
    w = np.array([0.0, 150.0, 0.0, 0.0, 0.0, 1.0])
    base, com = np.array([0.0, 0.0, 0.9]), np.array([0.0, 0.0, 0.8])
    out = wrench_about_com(w, base, com)
    np.testing.assert_allclose(out[0:3], w[0:3])
    np.testing.assert_allclose(out[3:6], w[3:6] + np.cross(base - com, w[0:3]))  # -15 N m about x


def test_filter_is_exact_for_a_held_input():
    x = first_order_filter(np.zeros(2), np.array([1.0, -2.0]), 0.01, 0.01)
    np.testing.assert_allclose(x, (1.0 - np.exp(-1.0)) * np.array([1.0, -2.0]))


def test_config_validation_names_field():
    with pytest.raises(ValueError, match="disturbance_observer.time_constant_s"):
        DisturbanceObserverConfig(time_constant_s=0.0).validate()


def estimated_push(friction_scale: float, compensator: str):
    """``(t, w, log)``: the pelvis-wrench estimate (6, `[f; n]`) of an 80 N lateral push (+y,
    0.1 s at 1 s) on the standing robot, the QP keeping every sole corner loaded, the true state."""
    from afc_drake.scenario import load_scenario  # noqa: PLC0415
    from afc_drake.simulation import simulate  # noqa: PLC0415

    scenario = load_scenario(
        "diagrams/squat.yaml",
        f"{{duration: 1.3, plant: {{friction_scale: {friction_scale}, pushes: [{{start_s: 1.0, duration_s: 0.1, "
        "impulse_ns: [0.0, 8.0, 0.0]}]}, controller: {state_source: ground_truth, "
        f"compensator: {compensator}, reference: {{cycles: 0}}, "
        "centroidal: {distribution: qp, cop_region: corners, min_corner_force_n: 25.0}, "
        "disturbance_observer: {enabled: true, time_constant_s: 0.002}}}",
    )
    log, *_ = simulate(scenario, progress=False)
    return np.asarray(log["time_s"]), np.asarray(log["controller_estimated_pelvis_wrench_si"]), log


@pytest.mark.closed_loop
def test_closed_loop_estimate_of_a_lateral_push():
    """A lateral push on the pelvis (80 N along +y for 0.1 s, standing, the QP keeping every sole
    corner loaded), estimated from the controller's state input and its own torque command only:
    within 1 % from the third tick of the push to its end, below 2 N while the robot stands
    unpushed. The soles stay flat throughout (the split assumes both are fixed)."""
    t, w, log = estimated_push(0.0, "none")
    assert np.all(np.asarray(log["sole_contact_forces_n"])[t > 0.0, 6] == 8)
    during = (t >= 1.015) & (t < 1.1)
    np.testing.assert_allclose(w[during, 1], 80.0, rtol=0.01)
    assert np.abs(w[t < 1.0]).max() < 2.0


@pytest.mark.closed_loop
def test_on_the_lugre_plant_the_observer_counts_the_compensation_as_the_friction():
    """The same push on the plant with LuGre joint friction, compensated by the oracle: the
    observer reads the torque before the compensation, which stands for the friction the joints
    lose, so the estimate stays within 5 % during the push and below 10 N before it. (Fed the
    whole command it would blame the joints' friction on the pelvis.)"""
    t, w, _ = estimated_push(1.0, "oracle")
    during = (t >= 1.015) & (t < 1.1)
    np.testing.assert_allclose(w[during, 1], 80.0, rtol=0.05)
    assert np.abs(w[(t >= 0.025) & (t < 1.0)]).max() < 10.0  # after the first ticks' settling
