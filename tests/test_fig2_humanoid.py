"""The whole Fig. 2 diagram on the humanoid (issue 6): compensation on the task-space error.

EKF state, 200 Hz, nominal LuGre friction (diagrams/squat.yaml). Each test asserts what the
paper claims: the adaptive compensator removes most of the friction-induced CoM error, close to
what a perfect (oracle) compensation achieves, and keeps doing so under model errors.
"""

import json

import numpy as np
import pytest

from afc_drake.controllers.balance import build_balance_controller, compensator_gains
from afc_drake.controllers.gains import resolve_gains
from afc_drake.scenario import ScenarioError, load_scenario
from afc_drake.simulation import run

SQUAT = "diagrams/squat.yaml"
NO_BASELINE = "{logging: {baseline_compensator: ''}}"


def squat_metrics(tmp_path, mode: str, *texts: str) -> dict:
    scenario = load_scenario(SQUAT, [NO_BASELINE, f"{{controller: {{compensator: {mode}}}}}", *texts])
    return run(scenario, tmp_path / mode, progress=False, plots=False)


def test_controller_ports_per_compensator_mode():
    def inputs(mode):
        d = build_balance_controller(load_scenario(SQUAT, f"{{controller: {{compensator: {mode}}}}}"))
        return {d.get_input_port(i).get_name() for i in range(d.num_input_ports())}

    measurements = {"joint_position", "joint_velocity", "imu_angular_velocity", "imu_linear_acceleration"}
    assert inputs("hosm") == measurements  # no ground truth reaches the controller
    assert inputs("oracle") == measurements | {"ground_truth_friction_torque"}


def test_friction_fit_seeds_theta_and_the_baseline(tmp_path):
    fit = {"joints": {"leg_left_4_joint": {"theta_c0_nm": 9.0, "theta_s0": 0.0, "coulomb_nm": 7.0,
                                           "viscous_nms_per_rad": 4.5}}}
    path = tmp_path / "friction_fit.json"
    path.write_text(json.dumps(fit))
    gains = compensator_gains(load_scenario(SQUAT, f"{{controller: {{friction_fit: {path}}}}}"))
    assert gains.theta_c0_nm_by_joint["leg_left_4_joint"] == 9.0
    assert gains.coulomb_nm_by_joint["leg_left_4_joint"] == 7.0
    with pytest.raises(ScenarioError, match=r"controller\.friction_fit"):
        load_scenario(SQUAT, "{controller: {friction_fit: /nonexistent/fit.json}}")


@pytest.fixture(scope="module")
def mode_metrics(tmp_path_factory):
    out = tmp_path_factory.mktemp("modes")
    return {mode: squat_metrics(out, mode) for mode in ("none", "hosm", "oracle")}


@pytest.mark.closed_loop
def test_hosm_closes_most_of_the_friction_gap(mode_metrics):
    """Issue 6 item 1: com_z_rmse_m(hosm) <= 0.25 none and <= 2 oracle; nobody falls."""
    none, hosm, oracle = (mode_metrics[m] for m in ("none", "hosm", "oracle"))
    for name, m in mode_metrics.items():
        assert not m["fell"], name
    print({k: v["com_z_rmse_m"] for k, v in mode_metrics.items()})
    assert hosm["com_z_rmse_m"] <= 0.25 * none["com_z_rmse_m"]
    assert hosm["com_z_rmse_m"] <= 2.0 * oracle["com_z_rmse_m"]
    # The adapted parameters stay inside their projection bounds.
    gains = resolve_gains(load_scenario(SQUAT)).controller.compensator_gains  # the bounds the run used
    theta = np.array(list(hosm["theta_final"].values()))
    assert np.all(theta[:, 0] >= gains.theta_c_min_nm) and np.all(theta[:, 0] <= gains.theta_c_max_nm)
    assert np.all(theta[:, 1] >= gains.theta_s_min) and np.all(theta[:, 1] <= gains.theta_s_max)


@pytest.mark.closed_loop
def test_starting_from_the_identified_theta(identified_friction, tmp_path):
    """Issue 6 item 3: from afc-identify's theta the parameters stay bounded, and hosm's torque
    varies less than the first-order (sign) law's.

    first_order is Panteley's u = -sign(s): the law that chatters, which the paper's
    super-twisting replaces. It may fall; whether or not it does, hosm must stand and beat it
    clearly on both tracking and chattering (the figures: docs/results.md)."""
    out, _ = identified_friction
    fit = f"{{controller: {{friction_fit: {out / 'friction_fit.json'}}}}}"
    hosm = squat_metrics(tmp_path, "hosm", fit)
    first = squat_metrics(tmp_path, "first_order", fit)
    assert not hosm["fell"]
    gains = resolve_gains(load_scenario(SQUAT)).controller.compensator_gains  # the bounds the run used
    theta = np.array(list(hosm["theta_final"].values()))
    assert np.all((theta[:, 0] >= gains.theta_c_min_nm) & (theta[:, 0] <= gains.theta_c_max_nm))
    assert np.all((theta[:, 1] >= gains.theta_s_min) & (theta[:, 1] <= gains.theta_s_max))
    print("torque TV hosm", hosm["torque_total_variation_nm_per_s"], "first_order",
          first["torque_total_variation_nm_per_s"], "com_z_rmse_m hosm", hosm["com_z_rmse_m"],
          "first_order", first["com_z_rmse_m"], "first_order fell", first["fell"])
    assert hosm["com_z_rmse_m"] < 1e-3
    assert hosm["com_z_rmse_m"] < 0.2 * first["com_z_rmse_m"]
    assert hosm["torque_total_variation_nm_per_s"] < 0.1 * first["torque_total_variation_nm_per_s"]


ROBUSTNESS = {
    "friction_2x": "{plant: {friction_scale: 2.0}}",
    "torque_factor_plus_20pct": "{plant: {actuator: {torque_factor_error: 0.2}}}",
    "torque_factor_minus_20pct": "{plant: {actuator: {torque_factor_error: -0.2}}}",
    "model_mass_plus_10pct": "{controller: {mass_error: 0.1}}",
}
#: Two squat cycles (1 s hold + 2 x 4 s) keep the robustness runs short.
TWO_CYCLES = "{duration: 9.0}"


@pytest.mark.closed_loop
@pytest.mark.parametrize("condition", sorted(ROBUSTNESS))
def test_hosm_stays_standing_and_beats_none_under_model_errors(condition, tmp_path):
    """Issue 6 item 4: friction 2x, current-to-torque factors +-20 %, model mass +10 %."""
    none = squat_metrics(tmp_path, "none", TWO_CYCLES, ROBUSTNESS[condition])
    hosm = squat_metrics(tmp_path, "hosm", TWO_CYCLES, ROBUSTNESS[condition])
    print(condition, "none", none["com_z_rmse_m"], "hosm", hosm["com_z_rmse_m"])
    assert not hosm["fell"]
    assert hosm["com_z_rmse_m"] < none["com_z_rmse_m"]
