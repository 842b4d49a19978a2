"""The LCM controller's own log (issue 35, done-when 4): ``afc-lcm-controller --out`` writes a
``log.npz`` with the simulation's names for the signals both have, one row per command, and
the figures a log without ground truth can have; the currents it logs are those the robot
applied, tick by tick."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from test_lcm_closed_loop import run_processes

from afc_drake.analysis.logs import load_log
from afc_drake.lcm.bridge import PHASES, LcmControllerLoop, nominal_drive_factors
from afc_drake.lcm.controller_log import EXTRA_LAYOUTS, write_controller_run
from afc_drake.lcm.robot import LcmRobot
from afc_drake.lcm.robot_rules import RECEIVER_INDEX
from afc_drake.lcm.transport import Transport
from afc_drake.scenario import load_scenario
from afc_drake.simulation import simulate, write_log

ROOT = Path(__file__).resolve().parent.parent

#: Signals of the controller's log that a simulation's log does not have (the LCM link's).
LCM_ONLY = {"command_current_a", "status_sequence_count", "status_utime_us", *EXTRA_LAYOUTS}


def simulated_log(tmp_path, scenario):
    """A short direct run of ``scenario`` (without its lcm section), written and loaded."""
    direct = dataclasses.replace(scenario, lcm=None, duration=0.05)
    log, _, _, station, _ = simulate(direct, progress=False)
    return load_log(write_log(tmp_path / "simulated.npz", log, station))


def check_names_are_the_simulations(log, simulated):
    """Every signal of the simulation that is not ground truth is in the controller's log under
    the same key, with the same columns and units; the controller's log has nothing else but
    the LCM link's signals, and no ground truth."""
    signals = {k for k in simulated if simulated[k].ndim == 2}
    measured = {k for k in signals if not k.startswith("ground_truth_") and k != "sole_contact_forces_n"}
    ours = {k for k in log if log[k].ndim == 2}
    assert measured <= ours, measured - ours
    assert ours - measured == LCM_ONLY
    assert not any(k.startswith("ground_truth_") for k in log)
    for key in measured | {"time_s"}:
        assert log.columns(key) == simulated.columns(key) and log.units(key) == simulated.units(key), key


def check_logged_currents_are_what_the_robot_applied(log, robot_log, rows):
    """Matched by the status each command answers: the robot's held current is the logged
    command current bit for bit, its torque ``k_nom i`` too, for every tick after the first."""
    k_nom, limit = nominal_drive_factors("reemc_c")
    sequence = log["status_sequence_count"][:, 0]
    assert np.array_equal(sequence, np.arange(rows))  # one row per status, lock-step
    assert np.array_equal(log["command_sequence_count"][:, 0], np.arange(1, rows + 1))
    assert np.all(np.diff(log["status_utime_us"][:, 0]) > 0)
    assert np.allclose(log["time_s"], 0.005 * sequence, rtol=0, atol=1e-12)
    row_of = {int(s): i for i, s in enumerate(sequence)}
    interface = robot_log["robot_interface_si"]
    answered = interface[:, RECEIVER_INDEX["last_status_answered"]]
    driven = (answered >= 0) & (interface[:, RECEIVER_INDEX["damping"]] == 0)
    assert driven.sum() == len(robot_log["time_s"]) - 1  # every tick but the start's wait
    for r in np.flatnonzero(driven):
        i = row_of[int(answered[r])]
        current = log["command_current_a"][i]
        assert np.array_equal(robot_log["drive_current_a"][r], current), f"robot row {r}, status {answered[r]:.0f}"
        assert np.array_equal(robot_log["commanded_torque_nm"][r], k_nom * current)
        assert interface[r, RECEIVER_INDEX["last_command_sequence"]] == log["command_sequence_count"][i, 0]
        # the current is the controller's torque (logged in the same row) over the nominal factors
        free = np.abs(current) < limit
        np.testing.assert_allclose(current[free] * k_nom[free], log["commanded_torque_nm"][i][free], rtol=1e-12)


@pytest.mark.closed_loop
def test_afc_lcm_controller_out_logs_what_the_robot_received(tmp_path):
    """Two processes in lock-step (``afc-lcm-robot``, ``afc-lcm-controller --out``), 1 s."""
    result, metrics, _, _ = run_processes(tmp_path, "diagrams/squat_lcm.yaml", "duration: 1.0",
                                          [{"start": "now"}], logger=False)
    assert [c["rc"] for c in result["controllers"]] == [0]
    out = tmp_path / "run" / "controller0"
    log, robot_log = load_log(out / "log.npz"), load_log(tmp_path / "run" / "robot" / "log.npz")
    # The controller answers every status up to the last one (200), which the robot does not wait for.
    check_logged_currents_are_what_the_robot_applied(log, robot_log, 201)
    assert metrics["lcm"]["accepted_count"] == 200 and not metrics["fell"]
    assert log["complete"] == np.bool_(True) and "error" not in log
    scenario = load_scenario(ROOT / "diagrams/squat_lcm.yaml")
    check_names_are_the_simulations(log, simulated_log(tmp_path, scenario))
    for name in ("balance", "plant_check", "compensator"):
        assert (out / f"{name}.png").stat().st_size > 0 and (out / f"{name}.pdf").is_file(), name
    assert (out / "metrics.json").is_file() and (out / "scenario.json").is_file()


def run_in_process(scenario):
    """Robot and controller on one memq:// transport, lock-step, to the scenario's end."""
    transport = Transport("memq://")
    robot = LcmRobot(scenario, transport)
    controller = LcmControllerLoop(scenario, transport)
    robot.publish_status()
    while robot.tick < robot.last_tick:
        controller.tick()
        robot.advance(robot.collect_commands())
        robot.publish_status()
    return robot, controller


@pytest.mark.closed_loop
def test_the_controllers_log_is_the_direct_runs_one_row_earlier(tmp_path):
    """In one process (memq://), 1 s: the logged currents are the robot's, and the controller's
    rows are the direct simulation's one row later (there the row at t holds the tick before t,
    what drove the plant up to t; here the tick at t), to the rounding of the LCM run."""
    scenario = load_scenario(ROOT / "diagrams/squat_lcm.yaml", ["lcm: {url: 'memq://'}", "duration: 1.0"])
    robot, controller = run_in_process(scenario)
    files = write_controller_run(controller, tmp_path, plots=False)
    assert files == [tmp_path / "log.npz"]
    log = load_log(files[0])
    check_logged_currents_are_what_the_robot_applied(log, robot.log(), 200)
    # The wall times: from the first status's arrival; their differences are metrics.json's phases.
    wall = log["tick_wall_time_s"]
    assert wall[0, 0] == 0.0 and np.all(np.diff(wall, axis=1) >= 0) and np.all(np.diff(wall[:, 0]) > 0)
    metrics = controller.link_metrics()
    for i, phase in enumerate(PHASES):
        assert 1e3 * np.median(wall[:, i + 1] - wall[:, i]) == pytest.approx(metrics[f"{phase}_p50_ms"], rel=1e-6)
    direct, _, _, _, _ = simulate(dataclasses.replace(scenario, lcm=None), progress=False)
    rows = len(log["time_s"])
    np.testing.assert_array_equal(log["controller_com_reference_si"], direct["controller_com_reference_si"][1:rows + 1])
    for key, atol in (("commanded_torque_nm", 1e-6), ("controller_theta_hat_si", 1e-6),
                      ("controller_state_estimate_si", 1e-8)):
        np.testing.assert_allclose(log[key], direct[key][1:rows + 1], rtol=0, atol=atol, err_msg=key)


@pytest.mark.parametrize("flags, files", [
    ([], {"metrics.json", "scenario.json", "log.npz", "balance.png", "plant_check.png", "compensator.png"}),
    (["--no-plots"], {"metrics.json", "scenario.json", "log.npz"}),
    (["--no-log"], {"metrics.json", "scenario.json"}),
])
def test_ctrl_c_writes_the_log_of_the_ticks_run_so_far(tmp_path, monkeypatch, flags, files):
    """``afc-lcm-controller --out`` stopped by Ctrl-C after 40 ticks against the simulated robot
    (one memq:// transport, in this process): exit 130, and the log holds those 40 ticks and
    says it is not complete."""
    from afc_drake.apps import lcm_controller

    transport = Transport("memq://")
    monkeypatch.setattr(lcm_controller, "make_transport", lambda config, spin: transport)

    def run_then_interrupt(loop):
        robot = LcmRobot(loop.scenario, transport)
        robot.publish_status()
        for _ in range(40):
            loop.tick()
            robot.advance(robot.collect_commands())
            robot.publish_status()
        raise KeyboardInterrupt

    monkeypatch.setattr(LcmControllerLoop, "run", run_then_interrupt)
    out = tmp_path / "out"
    code = lcm_controller.controller_main(["squat_lcm", "--scenario-text", "lcm: {url: 'memq://'}",
                                           "--out", str(out), *flags])
    assert code == 130
    written = {p.name for p in out.iterdir()}
    assert {name for name in written if not name.endswith(".pdf")} == files
    if "log.npz" in files:
        log = load_log(out / "log.npz")
        assert log["complete"] == np.bool_(False)
        assert np.array_equal(log["status_sequence_count"][:, 0], np.arange(40))
        assert log["commanded_torque_nm"].shape == (40, 12)


def test_a_controller_that_never_heard_the_robot_writes_an_empty_log(tmp_path):
    scenario = load_scenario(ROOT / "diagrams/stand_lcm.yaml", "lcm: {url: 'memq://'}")
    loop = LcmControllerLoop(scenario, Transport("memq://"))
    (path,) = write_controller_run(loop, tmp_path, complete=False, error="no status")
    log = load_log(path)
    assert log["time_s"].shape == (0,) and log["joint_position_rad"].shape == (0, 12)
    assert log.columns("joint_position_rad")[0] == "leg_left_1_joint" and str(log["error"]) == "no status"


def without_ground_truth(log: dict) -> dict:
    return {k: v for k, v in log.items() if not k.startswith("ground_truth_") and k != "sole_contact_forces_n"}


@pytest.mark.parametrize("name, text, figures", [
    ("squat", "controller: {model_adaptation: {enabled: true}}",
     {"balance", "plant_check", "compensator", "model_adaptation"}),
    ("walk", "", {"balance", "plant_check", "compensator", "walking"}),
    ("manipulator_3dof", "", {"arm_task", "plant_check"}),
])
def test_every_figure_of_a_run_is_drawn_from_a_log_without_ground_truth(tmp_path, name, text, figures):
    """A simulated log stripped of its ground truth (what a robot's log has) still gets every
    figure of its kind, and a balance log the compensator's panels of Fig. 5."""
    from afc_drake.analysis.plots import plot_run, robot_model

    scenario = load_scenario(ROOT / f"diagrams/{name}.yaml",
                             ["{duration: 0.1, logging: {baseline_compensator: ''}}", text or "{}"])
    log, _, _, station, _ = simulate(scenario, progress=False)
    model = robot_model(station.robot.description)
    assert model.plant.GetStateNames(False) == station.plant.GetStateNames(False)
    written = plot_run(scenario, without_ground_truth(log), model, tmp_path)
    assert {p.stem for p in written} == figures and all(p.stat().st_size > 0 for p in written)
