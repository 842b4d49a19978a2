"""The controller diagram against a robot over LCM, closed loop.

In one process on ``memq://`` (one shared transport) and as two processes (``afc-lcm-robot``,
``afc-lcm-controller``) on UDP multicast with ttl=0, in lock-step and in real time, recorded by
LCM's own ``lcm-logger``. Where this host's multicast does not come back, the processes run
inside their own user and network namespace (``unshare -rn``, loopback up, a multicast route on
lo) with the driver that starts them (``tests/lcm_driver.py``); the host's network is never
touched.
"""

import dataclasses
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import lcm
import numpy as np
import pytest

from afc_drake.analysis import metrics as metrics_mod
from afc_drake.lcm.bridge import LcmControllerLoop
from afc_drake.lcm.config import DEFAULT_LCM_URL
from afc_drake.lcm.lcmtypes import afc_robot_command_t, afc_robot_status_t
from afc_drake.lcm.robot import LcmRobot
from afc_drake.lcm.robot_rules import RECEIVER_FIELDS
from afc_drake.lcm.transport import Transport, private_network_prefix
from afc_drake.scenario import load_scenario
from afc_drake.simulation import simulate

pytestmark = pytest.mark.closed_loop

ROOT = Path(__file__).resolve().parent.parent


def run_in_process(scenario, *, engine="drake", controller_stops_at_s=None):
    """Robot (on ``engine``) and controller ticking in turn on one memq:// transport, lock-step.
    Returns (robot, log, metrics)."""
    transport = Transport("memq://")
    robot = LcmRobot(scenario, transport, engine=engine)
    controller = LcmControllerLoop(scenario, transport)
    start = time.perf_counter()
    robot.publish_status()
    while robot.tick < robot.last_tick:
        if controller_stops_at_s is None or robot.tick * robot.period_s < controller_stops_at_s:
            controller.tick()
        robot.advance(robot.collect_commands())
        robot.publish_status()
    log = robot.log()
    return robot, log, robot.metrics(log, time.perf_counter() - start)


def after_kill(log, kill_s, window_s=np.inf):
    """Base height drop (m), peak tilt (rad), peak sinking speed (m/s) in ``window_s`` after ``kill_s``."""
    t, X = np.asarray(log["time_s"]), np.asarray(log["ground_truth_state_si"])
    after = (t >= kill_s) & (t <= kill_s + window_s)
    z = X[after, 6]
    tilt = [metrics_mod.tilt_angle(x[:4]) for x in X[after]]
    return float(z[0] - z.min()), float(max(tilt)), float(-X[after, 19 + 5].min())


def lcm_and_direct(text):
    """(direct metrics, in-process LCM metrics) of squat_lcm.yaml with ``text`` merged over it."""
    scenario = load_scenario(ROOT / "diagrams/squat_lcm.yaml", "lcm: {url: 'memq://'}\n" + text)
    direct = dataclasses.replace(scenario, lcm=None)  # = squat.yaml (test_lcm_bridge checks it)
    log, wall, _, station, _ = simulate(direct, progress=False)
    direct_metrics = metrics_mod.compute(direct, log, wall, station)
    _, _, lcm_metrics = run_in_process(scenario)
    return direct_metrics, lcm_metrics


@pytest.fixture(scope="module")
def squat_runs():
    return lcm_and_direct("")


def test_squat_through_the_lcm_station_matches_the_direct_run(squat_runs):
    """Issue 7 item 1, with the squat as shipped (EKF, hosm). It matched once the EKF ticked on
    the same time grid as the other blocks (before, its offset-by-one-period event times rounded
    off k period and the direct run's torque reached the plant a step early on some ticks)."""
    check_lcm_matches_direct(*squat_runs)


def test_squat_without_compensation_through_the_lcm_station_matches_the_direct_run():
    check_lcm_matches_direct(*lcm_and_direct("controller: {compensator: none}"))


def test_talos_squat_through_the_lcm_station_matches_the_direct_run():
    """The bridge with TALOS's description alone (its 12 leg joints in the messages, its drive
    factors): lock-step in-process equals the direct run."""
    check_lcm_matches_direct(*lcm_and_direct(
        "plant: {robot: talos, initial: {hip_pitch_rad: -0.411354, knee_rad: 0.859395}}"))


def test_the_walk_through_the_lcm_station_matches_the_direct_run():
    """Issue 18, item 5: the walk (EKF, hosm, the contact schedule inside the controller) over
    LCM in lock-step against the direct run: the same simulation up to rounding until the first
    sole unloads, after which the contact events of a walk amplify the rounding (a corner that
    lifts one step earlier; the figures: docs/results.md, "LCM"). So: equal to 1e-6 before the
    first unloading, and after it the same walk (no fall, the same tilt, the base within 1 cm)."""
    scenario = load_scenario(ROOT / "diagrams/walk.yaml", "{duration: 6.0, lcm: {url: 'memq://', lockstep: true}}")
    direct = dataclasses.replace(scenario, lcm=None)
    log, wall, _, station, _ = simulate(direct, progress=False)
    direct_metrics = metrics_mod.compute(direct, log, wall, station)
    _, lcm_log, over_lcm = run_in_process(scenario)
    t = np.asarray(log["time_s"])
    assert np.array_equal(t, np.asarray(lcm_log["time_s"]))
    x_direct, x_lcm = np.asarray(log["ground_truth_state_si"]), np.asarray(lcm_log["ground_truth_state_si"])
    before = t < 1.2
    early = np.abs(x_lcm[before] - x_direct[before]).max()
    base = np.linalg.norm(x_lcm[:, 4:7] - x_direct[:, 4:7], axis=1).max()
    travelled = np.linalg.norm(x_direct[-1, 4:6] - x_direct[0, 4:6])
    print(f"walk over LCM: states within {early:.1e} before 1.2 s; base within {base * 1e3:.2f} mm over "
          f"{travelled * 1e3:.0f} mm travelled; tilt max {direct_metrics['base_tilt_max_rad']:.5f} / "
          f"{over_lcm['base_tilt_max_rad']:.5f} rad")
    assert not direct_metrics["fell"] and not over_lcm["fell"]
    assert early <= 1e-6
    assert travelled > 0.3 and base <= 0.01
    assert over_lcm["base_tilt_max_rad"] == pytest.approx(direct_metrics["base_tilt_max_rad"], rel=0.02)
    lcm = over_lcm["lcm"]
    assert lcm["accepted_count"] == lcm["ticks"] == 1200
    assert sum(lcm["rejected"].values()) == lcm["damping"] == lcm["damping_tick_count"] == 0


#: LCM and direct runs are the same simulation (lock-step, same time grid). Measured: equal to
#: the last digit with ``compensator: none``; with hosm com_z_rmse_m 1.8e-5 relative,
#: com_z_max_abs_error_m 4e-7, base_tilt_max_rad 7e-8, min_foot_normal_force_n 1.6e-5 (why hosm
#: differs in the fifth digit is not known). The bound is ~5 x the worst of those.
LCM_VS_DIRECT_REL = 1e-4


def check_lcm_matches_direct(direct, over_lcm):
    keys = ("com_z_rmse_m", "com_z_max_abs_error_m", "base_tilt_max_rad", "min_foot_normal_force_n")
    print({k: (direct[k], over_lcm[k], abs(over_lcm[k] / direct[k] - 1.0)) for k in keys})
    assert not direct["fell"] and not over_lcm["fell"]
    for key in keys:
        assert over_lcm[key] == pytest.approx(direct[key], rel=LCM_VS_DIRECT_REL), key
    lcm = over_lcm["lcm"]
    assert lcm["accepted_count"] == lcm["ticks"] == 2800  # every tick answered, in order
    assert sum(lcm["rejected"].values()) == lcm["damping"] == lcm["damping_tick_count"] == 0
    assert lcm["received_count"] == 2800 and lcm["binding_count"] == 1


def test_stopped_controller_puts_the_robot_into_damping_within_three_ticks():
    scenario = load_scenario(ROOT / "diagrams/stand_lcm.yaml", "duration: 3.0\nlcm: {url: 'memq://'}")
    robot, log, metrics = run_in_process(scenario, controller_stops_at_s=1.0)
    state = metrics["lcm"]
    last_command_tick = state["last_status_answered"]  # answers status k, applied from k*T + dt/2
    assert last_command_tick == 199 and state["last_command_sequence"] == 200
    ticks_to_damping = (state["damping_entered_s"] - 0.5 * scenario.plant.time_step_s) / robot.period_s - last_command_tick
    assert state["damping"] == 1 and ticks_to_damping == pytest.approx(3)
    drop, tilt, speed = after_kill(log, 1.0)
    print(f"after the stop: base drop {drop:.4f} m, peak tilt {tilt:.4f} rad, peak sinking speed {speed:.4f} m/s")
    # Damping mode holds the pose the robot had (lcm.hold_stiffness_nm_per_rad).
    assert not metrics["fell"] and drop < 0.01 and tilt < 0.05 and speed < 0.05


# ------------------------------------------------------------------------------------------
# Two processes.


def namespace_prefix():
    """[] if UDP multicast comes back on this host, else an ``unshare -rn`` wrapper, else skip."""
    prefix = private_network_prefix(DEFAULT_LCM_URL)
    if prefix is None:
        pytest.skip("no multicast route on this host and no unprivileged network namespace (unshare -rn); "
                    "the two-process LCM tests need one of them")
    return prefix


def run_processes(tmp_path, scenario_file, text, controllers, *, logger=True, timeout_s=600, robot_args=()):
    """Runs the robot and ``controllers`` (tests/lcm_driver.py plan entries) on private channels,
    robot on CPU 0 and controllers on CPU 1 (where there are two); ``robot_args``: more
    command-line arguments of the robot. Returns (result, robot metrics, log path or None)."""
    name = tmp_path.name.upper().replace("-", "_")
    channels = f"lcm: {{status_channel: {name}_S, command_channel: {name}_C}}"
    two_cpus = len(os.sched_getaffinity(0)) >= 2
    plan = {"scenario": str(ROOT / scenario_file), "texts": [text, channels] if text else [channels],
            "out": str(tmp_path / "run"), "url": DEFAULT_LCM_URL, "status_channel": f"{name}_S",
            "robot_cpu": 0 if two_cpus else None, "controller_cpu": 1 if two_cpus else None,
            "logger": str(tmp_path / "run.lcmlog") if logger else None, "controllers": controllers,
            "robot_args": list(robot_args)}
    plan_path, result_path = tmp_path / "plan.json", tmp_path / "result.json"
    plan_path.write_text(json.dumps(plan))
    subprocess.run(namespace_prefix() + [sys.executable, str(ROOT / "tests" / "lcm_driver.py"), str(plan_path),
                                         str(result_path)], cwd=ROOT, check=True, timeout=timeout_s)
    result = json.loads(result_path.read_text())
    metrics_path = tmp_path / "run" / "robot" / "metrics.json"
    assert result["robot_rc"] == 0, result["robot_stderr_tail"]
    return result, json.loads(metrics_path.read_text()), (tmp_path / "run.lcmlog" if logger else None), name


def read_lcm_log(path, name):
    """(statuses, commands) of an lcm-logger log, decoded with the generated types:
    lists of (event timestamp s, message)."""
    statuses, commands = [], []
    for event in lcm.EventLog(str(path), "r"):
        if event.channel == f"{name}_S":
            statuses.append((event.timestamp * 1e-6, afc_robot_status_t.decode(event.data)))
        elif event.channel == f"{name}_C":
            commands.append((event.timestamp * 1e-6, afc_robot_command_t.decode(event.data)))
    return statuses, commands


def longest_silence_ticks(tmp_path) -> tuple[int, int]:
    """The longest run of ticks the robot went without an accepted command (after the start's
    wait for the first one), from its log, and the tick where it peaked. Printed per round so
    that a damping round says whether the start or the middle of the run went silent."""
    log = np.load(tmp_path / "run" / "robot" / "log.npz")
    without = log["robot_interface_si"][1:, RECEIVER_FIELDS.index("ticks_without_command")]
    return int(without.max()), int(np.argmax(without)) + 1


def controller_metrics(tmp_path, i=0):
    return json.loads((tmp_path / "run" / f"controller{i}" / "metrics.json").read_text())


def assert_drives_got_finite_currents_within_limits(tmp_path):
    log = np.load(tmp_path / "run" / "robot" / "log.npz")
    drive = log["drive_current_a"]
    from afc_drake.lcm.bridge import nominal_drive_factors  # noqa: PLC0415
    _, limit = nominal_drive_factors("reemc_c")
    assert np.all(np.isfinite(drive)) and np.all(np.abs(drive) <= limit * (1 + 1e-12))


def test_two_processes_run_the_squat_lock_step(tmp_path, squat_runs):
    result, metrics, log_path, name = run_processes(tmp_path, "diagrams/squat_lcm.yaml", "",
                                                    [{"start": "now"}])
    assert [c["rc"] for c in result["controllers"]] == [0]  # both exit by themselves at the end
    lcm_ = metrics["lcm"]
    print("two processes:", {k: metrics[k] for k in ("com_z_rmse_m", "base_tilt_max_rad", "wall_time_s")},
          "round trip p50/p99 ms", lcm_["round_trip_p50_ms"], lcm_["round_trip_p99_ms"])
    assert lcm_["lockstep"] and lcm_["accepted_count"] == lcm_["ticks"] == 2800 and lcm_["damping_tick_count"] == 0
    assert lcm_["lockstep_timeouts"] == 0
    # Lock-step: the same run as in one process (measured: equal to 3e-6 relative, not to the last
    # digit; the cause of that last difference is not found yet).
    assert metrics["com_z_rmse_m"] == pytest.approx(squat_runs[1]["com_z_rmse_m"], rel=1e-4)
    assert not metrics["fell"]
    # LCM's own logger saw every status answered once, by one session, echoing it exactly.
    statuses, commands = read_lcm_log(log_path, name)
    utime_of = {msg.sequence: msg.utime for _, msg in statuses}
    assert len({msg.session_id for _, msg in commands}) == 1
    # (the controller also answers the last status, 2800, which the robot does not wait for: the
    # logger may stop before that command)
    assert len(commands) in (2800, 2801)
    assert [msg.status_sequence for _, msg in commands] == list(range(len(commands)))
    assert all(msg.status_utime == utime_of[msg.status_sequence] for _, msg in commands)
    assert [msg.sequence for _, msg in commands] == list(range(1, len(commands) + 1))


#: Real-time runs of the squat: the CoM z RMSE over LCM is judged on their median. A single command
#: that comes a tick late changes the rest of the trajectory (stick-slip at the reversals), and
#: over 14 runs the RMSE spread over 0.19-0.34 mm (direct: 0.235 mm; a run whose commands all come
#: one tick after their status: 0.196 mm); every run must still be fresh, undamped and standing.
#: Three rounds were too few: on an otherwise idle machine one CI run drew 0.369, 0.340 and
#: 0.255 mm (median 0.340 > 1.3 x 0.235) and the next, same code, 0.186, 0.273 and 0.245.
REAL_TIME_ROUNDS = 5


@pytest.mark.realtime
def test_two_processes_run_the_squat_in_real_time(tmp_path, squat_runs):
    """Issue 15, item 1: real time, udpm ttl=0; the figures of both sides' metrics.json.

    What a round must never do (fall, damp, reject a command, lose a tick) is asserted per
    round; what a shared machine's other tenants move (the fraction of ticks that found a fresh
    command, the share of messages a third process, lcm-logger, caught, the tracking) is judged
    on the median of the rounds, as the benchmarks judge timing: one round with a burst of
    interference (in one CI run: 242 late ticks against 2-11 on an idle machine, fresh 0.9946)
    says something about the machine, not the bridge."""
    direct = squat_runs[0]["com_z_rmse_m"]
    rounds = [check_one_real_time_squat(tmp_path / f"round{i}", direct) for i in range(REAL_TIME_ROUNDS)]
    rmse, fresh, logged = (np.array([r[k] for r in rounds]) for k in ("rmse", "fresh", "logged"))
    print(f"real time: CoM z RMSE per round {np.round(rmse * 1e3, 3).tolist()} mm, median "
          f"{np.median(rmse) * 1e3:.3f} mm, direct {direct * 1e3:.3f} mm; fresh {np.round(fresh, 4).tolist()}; "
          f"lcm-logger caught {np.round(logged, 4).tolist()} of the commands")
    assert np.median(rmse) <= 1.3 * direct
    assert np.median(fresh) >= 0.995
    assert np.median(logged) >= 0.99


def check_one_real_time_squat(tmp_path, direct):
    tmp_path.mkdir()
    result, metrics, log_path, name = run_processes(tmp_path, "diagrams/squat_lcm.yaml", "{lcm: {lockstep: false}}",
                                                    [{"start": "now"}])
    assert [c["rc"] for c in result["controllers"]] == [0]
    lcm_, ctrl = metrics["lcm"], controller_metrics(tmp_path)
    silent, silent_tick = longest_silence_ticks(tmp_path)
    print(f"real time: CoM z RMSE {metrics['com_z_rmse_m'] * 1e3:.3f} mm (direct {direct * 1e3:.3f} mm), "
          f"fresh {lcm_['fresh_command_fraction']:.4f}, longest silence {silent} tick(s) at tick "
          f"{silent_tick}, damping ticks {lcm_['damping_tick_count']} (from {lcm_['damping_entered_s']:.3f} s), late ticks "
          f"{lcm_['late_tick_count']}, round trip p50/p99 {lcm_['round_trip_p50_ms']:.2f}/"
          f"{lcm_['round_trip_p99_ms']:.2f} ms, status interval p99 {lcm_['status_interval_p99_ms']:.2f} ms; "
          f"controller receive-to-publish p50/p99/max {ctrl['compute_p50_ms']:.2f}/{ctrl['compute_p99_ms']:.2f}/"
          f"{ctrl['compute_max_ms']:.2f} ms, deadline misses {ctrl['deadline_miss_count']}")
    assert not lcm_["lockstep"] and lcm_["ticks"] == 2800 and not metrics["fell"]
    assert lcm_["damping_tick_count"] == 0 and sum(lcm_["rejected"].values()) == 0
    for key in ("round_trip_p99_ms", "status_interval_p99_ms"):
        assert lcm_[key] is not None and np.isfinite(lcm_[key])
    for key in ("compute_p50_ms", "compute_p99_ms", "compute_max_ms", "deadline_miss_count", "status_interval_p99_ms"):
        assert ctrl[key] is not None
    # LCM's own logger: each command echoes a status the robot sent.
    statuses, commands = read_lcm_log(log_path, name)
    utime_of = {msg.sequence: msg.utime for _, msg in statuses}
    assert all(msg.status_utime == utime_of[msg.status_sequence] for _, msg in commands if msg.status_sequence in utime_of)
    # The robot received every command sent but the last ones, which answer statuses after which
    # it stopped. (lcm-logger, a third process on a busy core, may drop some: the median round
    # must see 99 %, see the caller.)
    assert 0 <= ctrl["commands_sent"] - lcm_["received_count"] <= 2
    return {"rmse": metrics["com_z_rmse_m"], "fresh": lcm_["fresh_command_fraction"],
            "logged": len(commands) / ctrl["commands_sent"]}


@pytest.mark.realtime
def test_the_controller_killed_and_restarted_in_real_time_regains_control(tmp_path):
    """Issue 15, item 2: SIGKILL mid-squat, a new controller process at once: the robot holds
    (damping mode) until the new session's first command, which it obeys at its next tick."""
    result, metrics, log_path, name = run_processes(
        tmp_path, "diagrams/squat_lcm.yaml", "{duration: 8.0, lcm: {lockstep: false}}",
        [{"start": "now", "kill_at_s": 2.5}, {"start": "after_kill"}])
    first, second = result["controllers"]
    assert first["rc"] == -9 and second["rc"] == 0, second["stderr_tail"]
    statuses, commands = read_lcm_log(log_path, name)
    sessions = list(dict.fromkeys(msg.session_id for _, msg in commands))
    assert len(sessions) == 2
    new_first_command = next(t for t, msg in commands if msg.session_id == sessions[1])
    bound = next(t for t, msg in statuses if msg.bound_session_id == sessions[1] and not msg.damping)
    lcm_ = metrics["lcm"]
    restart_s = new_first_command - max(t for t, msg in commands if msg.session_id == sessions[0])
    print(f"restart: {restart_s:.2f} s from the last command of the old session to the first of the new one; "
          f"the robot obeyed it {1e3 * (bound - new_first_command):.1f} ms later; damping ticks "
          f"{lcm_['damping_tick_count']}, base tilt max {metrics['base_tilt_max_rad']:.3f} rad")
    assert 0 <= bound - new_first_command <= 0.5
    assert lcm_["binding_count"] == 2 and lcm_["bound_session_id"] == sessions[1]
    assert lcm_["damping_episode_count"] == 1 and sum(lcm_["rejected"].values()) == 0
    assert not metrics["fell"]
    assert_drives_got_finite_currents_within_limits(tmp_path)


@pytest.mark.realtime
def test_a_second_controller_started_mid_run_is_refused_and_the_first_keeps_control(tmp_path):
    result, metrics, log_path, name = run_processes(
        tmp_path, "diagrams/squat_lcm.yaml", "{duration: 6.0, lcm: {lockstep: false}}",
        # The second one does not spin (three busy processes on two cores would starve the robot).
        [{"start": "now"}, {"start": 2.0, "texts": ["{lcm: {controller_spin_wait: false}}"]}])
    first, second = result["controllers"]
    assert first["rc"] == 0 and second["rc"] == 1 and "another controller drives it" in second["stderr_tail"]
    lcm_ = metrics["lcm"]
    statuses, commands = read_lcm_log(log_path, name)
    first_session = commands[0][1].session_id
    second_session = next(msg.session_id for _, msg in commands if msg.session_id != first_session)
    print("second controller:", {k: lcm_[k] for k in ("other_session_count", "binding_count", "damping_tick_count",
                                                       "fresh_command_fraction")})
    # The robot never obeyed the second session, rejected every one of its commands, and obeys the
    # first at the end. (Where the second's start-up starves the first for 3 ticks on two cores,
    # the robot damps for those ticks and the first binds it again: binding_count 2.)
    assert not any(msg.bound_session_id == second_session for _, msg in statuses)
    assert controller_metrics(tmp_path, 1)["commands_sent"] == lcm_["other_session_count"] + lcm_["stale_count"]
    assert lcm_["bound_session_id"] == first_session and lcm_["damping_tick_count"] <= 10
    assert not metrics["fell"]
    assert_drives_got_finite_currents_within_limits(tmp_path)


def test_killing_the_controller_process_puts_the_robot_into_damping_within_three_ticks(tmp_path):
    result, metrics, _, _ = run_processes(tmp_path, "diagrams/stand_lcm.yaml", "duration: 4.0",
                                          [{"start": "now", "kill_at_s": 1.5}], logger=False)
    state = metrics["lcm"]
    period = 1.0 / 200.0
    log = np.load(tmp_path / "run" / "robot" / "log.npz")
    # The last command answered status k and was applied from k T + dt/2: damping 3 ticks on.
    last_answered = state["last_status_answered"]
    ticks_to_damping = (state["damping_entered_s"] - 0.0005) / period - last_answered
    assert state["damping"] == 1 and ticks_to_damping == pytest.approx(3)
    kill_s = (last_answered + 1) * period
    drop, tilt, speed = after_kill(log, kill_s, 1.0)
    print(f"killed at {kill_s:.3f} s; in the 1 s after: base drop {drop:.4f} m, peak tilt {tilt:.4f} rad, "
          f"peak sinking speed {speed:.4f} m/s")
    assert drop < 0.01 and tilt < 0.05 and speed < 0.05  # the drives hold the pose
    assert_drives_got_finite_currents_within_limits(tmp_path)


def test_a_cold_start_compiles_before_it_listens_and_still_answers_tick_0(tmp_path):
    """Issue 15, item 3: an empty kernel cache (NUMBA_CACHE_DIR) for the controller; the
    lock-step robot waits for its first command, and gets it for status 0."""
    cache = tmp_path / "empty_numba_cache"
    cache.mkdir()
    result, metrics, log_path, name = run_processes(
        tmp_path, "diagrams/squat_lcm.yaml", "duration: 0.5",
        [{"start": "now", "env": {"NUMBA_CACHE_DIR": str(cache)}}], timeout_s=900)
    assert result["controllers"][0]["rc"] == 0
    assert any(cache.rglob("*.nbi")), "the controller did not compile into the empty cache"
    lcm_ = metrics["lcm"]
    assert lcm_["lockstep_timeouts"] == 0 and lcm_["accepted_count"] == lcm_["ticks"] == 100
    statuses, commands = read_lcm_log(log_path, name)
    assert commands[0][1].status_sequence == 0 and commands[0][1].sequence == 1
    assert lcm_["damping_tick_count"] == 0
