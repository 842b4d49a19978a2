"""The EKF in the balance loop (issue 5): the squat of ``diagrams/squat.yaml`` on the estimate.

The scenario as shipped: nominal LuGre friction, no compensation, every sensor noisy (encoders,
gyro and accelerometer with white noise and per-run biases), ``state_source: ekf`` at 200 Hz.
The estimate is compared with the ground truth sample by sample (``metrics.ekf_metrics``), and
the CoM tracking with the same run on the ground-truth state.
"""

import numpy as np
import pytest

from afc_drake.analysis import metrics as metrics_mod
from afc_drake.scenario import load_scenario
from afc_drake.simulation import simulate

SQUAT = "diagrams/squat.yaml"
#: The first squat cycle (1 s start delay + one 4 s cycle).
ONE_CYCLE_S = 5.0


def run_metrics(scenario):
    log, wall, _, station, _ = simulate(scenario, progress=False)
    return metrics_mod.compute(scenario, log, wall, station), log, station


def com_z_rmse_until(log, station, end_s: float) -> float:
    """com_z_rmse_m (as in metrics.humanoid_metrics) over the samples before ``end_s``."""
    keep = np.asarray(log["time_s"]) < end_s
    X = np.asarray(log["ground_truth_state_si"])[keep]
    _, com_rel = metrics_mod.relative_to_soles(station.plant, "reemc_c", X)
    return metrics_mod.rmse(com_rel[:, 2] - np.asarray(log["controller_com_reference_si"])[keep, 2])


#: Issue 5 is the balance controller of issue 4 on the EKF: no friction compensation.
NO_COMPENSATION = "{controller: {compensator: none}}"


@pytest.fixture(scope="module")
def ekf_squat():
    scenario = load_scenario(SQUAT, NO_COMPENSATION)
    assert scenario.controller.state_source == "ekf" and scenario.plant.encoders.velocity.sigma > 0
    assert scenario.plant.imu.gyro.sigma > 0 and scenario.plant.imu.accelerometer.bias_sigma > 0
    return run_metrics(scenario)


@pytest.mark.closed_loop
def test_ekf_tracks_the_floating_base_through_the_squat(ekf_squat):
    m, log, _ = ekf_squat
    assert log["time_s"][-1] >= load_scenario(SQUAT).controller.reference.end_time_s
    assert not m["fell"]
    assert m["ekf_position_rmse_m"] <= 0.005
    assert m["ekf_velocity_rmse_mps"] <= 0.02
    assert m["ekf_tilt_rmse_rad"] <= 0.005
    # No sample was rejected: the simulated sensors stay in range.
    assert np.asarray(log["controller_ekf_rejected_sample_count"])[-1, 0] == 0


@pytest.mark.closed_loop
def test_balancing_on_the_ekf_is_as_good_as_on_the_ground_truth(ekf_squat):
    """com_z_rmse_m on the EKF within 1.5x of the same run on the ground-truth state.

    Compared over the first cycle (the ground-truth run is cut there to keep the test short; the
    loop is causal, so the EKF run's first cycle is the same experiment).
    """
    _, log, station = ekf_squat
    gt_scenario = load_scenario(SQUAT, [NO_COMPENSATION, "{controller: {state_source: ground_truth}}"])
    gt_scenario.duration = ONE_CYCLE_S
    m_gt, log_gt, station_gt = run_metrics(gt_scenario)
    assert not m_gt["fell"]
    on_ekf = com_z_rmse_until(log, station, ONE_CYCLE_S)
    on_truth = com_z_rmse_until(log_gt, station_gt, ONE_CYCLE_S)
    print(f"first-cycle com_z_rmse_m: EKF {on_ekf:.3e}, ground truth {on_truth:.3e}, "
          f"ratio {on_ekf / on_truth:.3f}")
    assert on_ekf <= 1.5 * on_truth


#: REEM-C standing on the whole stack (friction-affected plant, EKF, hosm: diagrams/push_step.yaml)
#: and pushed 40 N s to its left, with no recovery step allowed, and without the schedule's
#: release of the sole the push unloads ((C3), on in push_step.yaml: a released sole is no anchor
#: of the filter either, so with it the ungated filter stands too): the filter's gate alone.
LATERAL_PUSH = ("{plant: {pushes: [{start_s: 1.0, duration_s: 0.1, impulse_ns: [0.0, 40.0, 0.0]}]},"
                " controller: {recovery_steps: {enable_after_s: 100.0},"
                " walking: {contact_detection: {release_speed_mps: 0.0}}}}")


@pytest.mark.closed_loop
@pytest.mark.parametrize("gate", [22.5, 0.0])
def test_a_foot_that_a_push_lifts_does_not_take_the_estimate_with_it(gate):
    """The push rolls the robot onto its left sole's outer edge; the right sole, still scheduled
    down, lifts and flies centimetres (the controller's torques assume it fixed). With the (E8)
    gate (the default, 22.5) the filter stops reading it as a fixed sole: the base estimate stays
    within 1 cm of the truth and the robot stands. Without the gate the flying foot drags the
    estimate more than 3 cm off. Whether the robot then falls is on the edge (docs/results.md),
    so only the estimate's error is asserted."""
    scenario = load_scenario("diagrams/push_step.yaml", [LATERAL_PUSH, f"{{controller: {{ekf: {{sole_outlier_gate: {gate}}}}}}}"])
    m, log, _ = run_metrics(scenario)
    X, est = np.asarray(log["ground_truth_state_si"]), np.asarray(log["controller_state_estimate_si"])
    t = np.asarray(log["time_s"])
    window = (t > 1.0) & (t < 2.5)
    error = np.linalg.norm(X[window, 4:7] - est[window, 4:7], axis=1).max()
    print(f"gate {gate}: fell {m['fell']}, base estimate error up to {error * 1e3:.1f} mm over 1-2.5 s")
    outliers = np.asarray(log["controller_ekf_sole_outlier_count"])[:, 0]
    if gate > 0.0:
        assert not m["fell"] and error < 0.01
        assert outliers[np.searchsorted(t, 1.0)] == 0 and outliers[-1] > 0  # none before the push
    else:
        assert error > 0.03
        assert not np.any(outliers)
