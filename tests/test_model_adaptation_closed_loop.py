"""The model adaptation in the closed loop of the squat (EKF, hosm), against the simulation truth.

- With the controller's upper body 15 % light and its CoM 3 cm forward, and every drive 20 % weak,
  the squat finds the CoM and the weight-over-factor ratio and, by its third cycle, tracks the
  squat within 1.5x the right model (the CoM's displacement from where it stood);
  the hung robot's identification separates the factors, and the squat seeded with them the mass.
- With the model right and only the friction adapted, the identified friction is the plant's
  (Coulomb level, viscous slope) and the tracking is today's.
- Friction that heats up (x1.5 at 7 s) is followed.

Each test prints the figures it asserts (``pytest -s``).
"""

import json

import numpy as np
import pytest

from afc_drake.analysis.metrics import compute, model_adaptation_metrics, model_truth
from afc_drake.robot.resources import scenario_path
from afc_drake.scenario import load_scenario
from afc_drake.simulation import simulate

pytestmark = pytest.mark.closed_loop

MODEL_ERROR = ("controller: {model_error: {mass_fraction: -0.15, upper_body_com_offset_m: [0.03, 0.0, 0.0]}%s}, "
               "plant: {actuator: {torque_factor_error: -0.2}}")
#: Friction only: the upper body and the factors kept at the model's (prior standard deviation 0).
FRICTION_ONLY = ("model_adaptation: {enabled: true, mass_prior_std_fraction: 0.0, com_prior_std_m: [0.0, 0.0, 0.0], "
                 "torque_factor_prior_std: 0.0, torque_factor_spread_std: 0.0}")
#: The joints the squat moves (the description's roles).
PITCH_ROLES = ("hip_pitch", "knee", "ankle_pitch")
#: The end of the squat's second cycle (start delay 1 s, 4 s a cycle), s.
END_OF_SECOND_CYCLE_S = 9.0


def _run(text: str):
    scenario = load_scenario(scenario_path("squat"), [f"{{logging: {{baseline_compensator: ''}}, {text}}}"])
    log, wall, _, station, _ = simulate(scenario, progress=False)
    return scenario, log, station, compute(scenario, log, wall, station)


@pytest.fixture(scope="module")
def wrong_model():
    return _run(MODEL_ERROR % ", model_adaptation: {enabled: true}")


@pytest.fixture(scope="module")
def wrong_model_unadapted():
    return _run(MODEL_ERROR % "")


@pytest.fixture(scope="module")
def friction_only():
    return _run(f"controller: {{{FRICTION_ONLY}}}")


@pytest.fixture(scope="module")
def paper():
    return _run("controller: {}")


def _pitch_joints(station):
    robot = station.robot.description
    return [station.joint_names.index(robot.leg_joint(side, role)) for side in ("left", "right") for role in PITCH_ROLES]


def test_the_squat_finds_the_upper_body_s_cog_and_the_weight_over_factor_ratio(wrong_model):
    """By the end of the second cycle: the upper body's CoM (x, y) within 1 cm (from 3 cm off), and
    the ratio the squat identifies, the robot's weight over the loaded joints' torque factor,
    within 3 %. The split of that ratio into the upper body's mass and a common factor is not
    identified by the squat (docs/equations.md): it is asserted with the hung robot's fit below."""
    scenario, log, station, _ = wrong_model
    m = model_adaptation_metrics(scenario, log, station, at_time_s=END_OF_SECOND_CYCLE_S)
    print({k: m[k] for k in ("model_upper_body_mass_error_fraction", "model_upper_body_com_error_m",
                             "model_torque_factor_error_max", "model_torque_factor_loaded_joints",
                             "model_mass_over_factor_error_fraction")})
    assert np.abs(m["model_upper_body_com_error_m"][0:2]).max() <= 0.01
    assert m["model_torque_factor_loaded_joints"], "no joint carries 10 N m on average: nothing scored"
    assert abs(m["model_mass_over_factor_error_fraction"]) <= 0.03
    # The estimates moved from the model (-15 %, factors 1) towards the truth, both of them.
    assert m["model_upper_body_mass_error_fraction"] > -0.10
    assert max(m["model_torque_factor_final"][j] for j in m["model_torque_factor_loaded_joints"]) < 0.9


def test_the_hung_robot_separates_the_factors_and_then_the_squat_the_mass(tmp_path, paper):
    """The motion that separates them: on the hung robot (``afc-identify``) the joint rows hold no
    upper body, so each drive's factor shows against its own links' weight; the squat, seeded with
    those factors (``torque_factors_from_fit``), then finds the upper body's mass (the figures:
    docs/results.md, "Model adaptation")."""
    from afc_drake.apps.identify import identify_main as identify  # noqa: PLC0415

    assert identify(["identification", "--scenario-text", "{plant: {actuator: {torque_factor_error: -0.2}}}",
                     "--out", str(tmp_path)]) == 0
    report = json.loads((tmp_path / "identification_report.json").read_text())["joints"]
    fit = json.loads((tmp_path / "friction_fit.json").read_text())["joints"]
    determined = [j for j, f in fit.items() if f["torque_factor_std"] <= 0.004]
    print({j: round(report[j]["torque_factor_fit"], 3) for j in report}, "determined:", determined)
    assert len(determined) >= 8  # hip roll, hip pitch, knee, ankle pitch of both legs
    for j in determined:
        assert abs(report[j]["torque_factor_fit"] / report[j]["torque_factor_true"] - 1.0) <= 0.06
    scenario, log, station, metrics = _run(MODEL_ERROR % (
        f", friction_fit: {tmp_path / 'friction_fit.json'}, "
        "model_adaptation: {enabled: true, torque_factors_from_fit: true}"))
    m = model_adaptation_metrics(scenario, log, station, at_time_s=END_OF_SECOND_CYCLE_S)
    print({k: m[k] for k in ("model_upper_body_mass_error_fraction", "model_upper_body_com_error_m",
                             "model_torque_factor_error_max", "model_mass_over_factor_error_fraction")},
          "CoM z RMSE per cycle", np.round(1e3 * np.asarray(metrics["com_z_rmse_per_cycle_m"]), 3), "mm;",
          "displacement per cycle", np.round(1e3 * np.asarray(metrics["com_z_displacement_rmse_per_cycle_m"]), 3), "mm;",
          "of it the upper body's share", np.round(1e3 * np.asarray(metrics["com_z_displacement_from_upper_body_rmse_per_cycle_m"]), 3),
          "and tracking", np.round(1e3 * np.asarray(metrics["com_z_displacement_tracking_rmse_per_cycle_m"]), 3), "mm")
    assert abs(m["model_upper_body_mass_error_fraction"]) <= 0.03
    assert np.abs(m["model_upper_body_com_error_m"][0:2]).max() <= 0.01
    assert m["model_torque_factor_error_max"] <= 0.05
    assert abs(m["model_mass_over_factor_error_fraction"]) <= 0.03
    # With the split known, the last cycle tracks the squat as the right model does.
    assert metrics["com_z_displacement_rmse_per_cycle_m"][-1] <= 1.5 * paper[3]["com_z_displacement_rmse_m"]


def test_what_the_wrong_model_squat_still_misses_is_its_upper_body_not_its_tracking(wrong_model, paper):
    """The displacement error of the adapted wrong-model squat, split (``metrics``): the share
    its upper body leaves (the true CoM's displacement less the model's for the same motion: a
    light upper body puts less of the mass where the squat moves most) and its tracking of its own
    CoM. The tracking is within 1.5x the right model's displacement error from the first cycle on:
    the weak drives and the light body's missing weight are learned within the first cycle. The
    upper body's share is the bulk of the first cycle (the mass is still the model's through the
    first descent) and shrinks as the mass is learned, to what the unidentified split of weight
    over factor leaves (docs/equations.md, "The first cycle")."""
    adapted, right = wrong_model[3], paper[3]
    share = np.asarray(adapted["com_z_displacement_from_upper_body_rmse_per_cycle_m"])
    tracking = np.asarray(adapted["com_z_displacement_tracking_rmse_per_cycle_m"])
    print("displacement per cycle", np.round(1e3 * np.asarray(adapted["com_z_displacement_rmse_per_cycle_m"]), 3),
          "mm: upper body's share", np.round(1e3 * share, 3), "tracking", np.round(1e3 * tracking, 3),
          "(whole run", round(1e3 * adapted["com_z_displacement_tracking_rmse_m"], 3), "); the right model's",
          round(1e3 * right["com_z_displacement_rmse_m"], 3), "mm")
    assert np.all(tracking <= 1.5 * right["com_z_displacement_rmse_m"])
    assert adapted["com_z_displacement_tracking_rmse_m"] <= 1.5 * right["com_z_displacement_rmse_m"]
    assert share[0] > 2.0 * tracking[0]
    assert share[1] < 0.6 * share[0]


def test_the_adaptation_removes_the_com_error_of_a_wrong_model(wrong_model, wrong_model_unadapted, paper):
    """The light upper body puts the model's CoM ~18 mm below the robot's, and the weak drives
    leave the model's weight 30 % short.

    What the squat asks, the CoM's displacement from where the robot stood
    (``com_z_displacement_rmse_m``): with adaptation at most a quarter of the error without it,
    and by the third cycle within 1.5x the right model's whole run. The reference follows the
    model's CoM at the initial pose as the upper body is re-estimated (`UpperBodyAnchor`): without
    that, learning the mass would lower the robot by as much as the model's CoM moves.

    Against the model's own CoM (``com_z_rmse_m``) the error stays without adaptation and is at
    least halved with it: what is left is the upper body's mass error, which the squat cannot take
    below the split it cannot identify (docs/equations.md). The figures: docs/results.md."""
    adapted, unadapted, right = wrong_model[3], wrong_model_unadapted[3], paper[3]
    moved = np.asarray(adapted["com_z_displacement_rmse_per_cycle_m"])
    per_cycle = np.asarray(adapted["com_z_rmse_per_cycle_m"])
    print("displacement per cycle, adapted", np.round(1e3 * moved, 3), "unadapted",
          np.round(1e3 * np.asarray(unadapted["com_z_displacement_rmse_per_cycle_m"]), 3), "mm; whole run",
          round(1e3 * adapted["com_z_displacement_rmse_m"], 3), "against", round(1e3 * unadapted["com_z_displacement_rmse_m"], 3),
          "and the right model's", round(1e3 * right["com_z_displacement_rmse_m"], 3), "mm;",
          "against the model's CoM per cycle, adapted", np.round(1e3 * per_cycle, 3),
          "unadapted", np.round(1e3 * np.asarray(unadapted["com_z_rmse_per_cycle_m"]), 3), "mm")
    assert not adapted["fell"] and not unadapted["fell"]
    assert moved[-1] <= 1.5 * right["com_z_displacement_rmse_m"]
    assert adapted["com_z_displacement_rmse_m"] <= 0.25 * unadapted["com_z_displacement_rmse_m"]
    assert per_cycle[-1] <= 0.5 * unadapted["com_z_rmse_per_cycle_m"][-1]
    assert per_cycle[-1] < per_cycle[0]


def test_the_identified_friction_is_the_plants_and_the_tracking_todays(friction_only, paper):
    """theta_c of every sliding pitch joint within 25 % of the plant's stiction alpha_0 + alpha_1
    and within 15 % of its Coulomb alpha_0 (what a sliding joint shows: the Stribeck hump has
    decayed above 0.05 rad/s); theta_s within 40 % of the viscous sigma_2; CoM z RMSE at most
    1.1x the paper's controller's."""
    scenario, log, station, metrics = friction_only
    truth = model_truth(scenario, station, float(log["time_s"][-1]))
    friction = np.asarray(log["controller_model_friction_parameters_si"])[-1]
    n = len(station.joint_names)
    joints = _pitch_joints(station)
    theta_c, theta_s = friction[joints], friction[[n + i for i in joints]]
    print("theta_c / stiction", np.round(theta_c / truth["stiction_nm"][joints], 3),
          "/ coulomb", np.round(theta_c / truth["coulomb_nm"][joints], 3),
          "theta_s / viscous", np.round(theta_s / truth["viscous_nms_per_rad"][joints], 3),
          "CoM z RMSE", round(1e3 * metrics["com_z_rmse_m"], 4), "mm against", round(1e3 * paper[3]["com_z_rmse_m"], 4),
          "; displacement", round(1e3 * metrics["com_z_displacement_rmse_m"], 4), "mm")
    assert np.all(np.abs(theta_c / truth["stiction_nm"][joints] - 1.0) <= 0.25)
    assert np.all(np.abs(theta_c / truth["coulomb_nm"][joints] - 1.0) <= 0.15)
    assert np.all(np.abs(theta_s / truth["viscous_nms_per_rad"][joints] - 1.0) <= 0.40)
    assert metrics["com_z_rmse_m"] <= 1.1 * paper[3]["com_z_rmse_m"]


def test_the_identified_friction_follows_friction_that_heats_up():
    """Friction x1.5 at 7 s: by the end (two squat cycles later) every sliding pitch joint's
    theta_c is within 25 % of the new Coulomb level, and the robot keeps squatting."""
    scenario, log, station, metrics = _run("plant: {friction_change: {time_s: 7.0, scale: 1.5}}, "
                                           "controller: {model_adaptation: {enabled: true}}")
    truth = model_truth(scenario, station, float(log["time_s"][-1]))
    joints = _pitch_joints(station)
    theta_c = np.asarray(log["controller_model_friction_parameters_si"])[-1][joints]
    before = np.asarray(log["controller_model_friction_parameters_si"])[np.searchsorted(log["time_s"], 6.9)][joints]
    print("theta_c before", np.round(before, 2), "after", np.round(theta_c, 2), "new coulomb",
          np.round(truth["coulomb_nm"][joints], 2), "CoM z RMSE per cycle",
          np.round(1e3 * np.asarray(metrics["com_z_rmse_per_cycle_m"]), 3), "mm; displacement per cycle",
          np.round(1e3 * np.asarray(metrics["com_z_displacement_rmse_per_cycle_m"]), 3), "mm")
    assert not metrics["fell"]
    assert np.all(np.abs(theta_c / truth["coulomb_nm"][joints] - 1.0) <= 0.25)
    assert np.all(theta_c > 1.2 * before)  # it followed, rather than starting there
