"""The controller diagram against a robot over LCM, closed loop (issue 7, done-when 1-3).

In one process on ``memq://`` (one shared DrakeLcm) and as two processes (``afc-lcm-robot``,
``afc-lcm-controller``) on UDP multicast with ttl=0, lock-step. Where this host's multicast does
not come back, the two processes run inside their own user and network namespace
(``unshare -rn``, loopback up, a multicast route on lo); the host's network is never touched.
"""

import dataclasses
import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm

from afc_drake.analysis import metrics as metrics_mod
from afc_drake.lcm.bridge import LcmControllerLoop, multicast_loopback_ok
from afc_drake.lcm.config import DEFAULT_LCM_URL
from afc_drake.lcm.lcmtypes import afc_robot_status_t
from afc_drake.lcm.robot import LcmRobot
from afc_drake.scenario import load_scenario
from afc_drake.simulation import simulate

pytestmark = pytest.mark.closed_loop

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


def run_in_process(scenario, *, controller_stops_at_s=None):
    """Robot and controller ticking in turn on one memq:// DrakeLcm. Returns (robot, log, metrics)."""
    lcm = DrakeLcm("memq://")
    robot = LcmRobot(scenario, lcm)
    controller = LcmControllerLoop(scenario, lcm)
    start = time.perf_counter()
    while True:
        robot.publish_status()
        if robot.tick >= robot.last_tick:
            break
        if controller_stops_at_s is None or robot.tick * robot.period_s < controller_stops_at_s:
            controller.tick()
        robot.advance(robot.collect_commands())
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
    assert lcm["malformed_count"] == lcm["duplicate_count"] == lcm["stale_count"] == lcm["damping"] == 0


def test_stopped_controller_puts_the_robot_into_damping_within_three_ticks():
    scenario = load_scenario(ROOT / "diagrams/stand_lcm.yaml", "duration: 3.0\nlcm: {url: 'memq://'}")
    robot, log, metrics = run_in_process(scenario, controller_stops_at_s=1.0)
    state = metrics["lcm"]
    last_command_tick = state["last_command_sequence"]  # answers status k, applied from k*T + dt
    assert last_command_tick == 199
    ticks_to_damping = (state["damping_entered_s"] - 0.5 * scenario.plant.time_step_s) / robot.period_s - last_command_tick
    assert state["damping"] == 1 and ticks_to_damping == pytest.approx(3)
    drop, tilt, speed = after_kill(log, 1.0)
    print(f"after the stop: base drop {drop:.4f} m, peak tilt {tilt:.4f} rad, peak sinking speed {speed:.4f} m/s")
    # Damping only: it sinks and tips slowly, it does not collapse in the 2 s.
    assert not metrics["fell"] and drop < 0.05 and tilt < 0.3 and speed < 0.2


# ------------------------------------------------------------------------------------------
# Two processes.


def namespace_prefix():
    """[] if UDP multicast comes back on this host, else an ``unshare -rn`` wrapper, else skip."""
    if multicast_loopback_ok(DrakeLcm(DEFAULT_LCM_URL)):
        return []
    if shutil.which("unshare") and shutil.which("ip"):
        probe = subprocess.run(["unshare", "-rn", "true"], capture_output=True, check=False)
        if probe.returncode == 0:
            return ["unshare", "-rn", "sh", "-c",
                    'ip link set lo up && ip route add 224.0.0.0/4 dev lo && "$0" "$@"']
    pytest.skip("no multicast route on this host and no unprivileged network namespace (unshare -rn); "
                "the two-process LCM test needs one of them")


def start_pair(tmp_path, scenario_file, text):
    """Starts robot and controller as separate processes (in one namespace when needed)."""
    out = tmp_path / "robot"
    robot = [str(BIN / "afc-lcm-robot"), str(ROOT / scenario_file), "--scenario-text", text, "--out", str(out)]
    controller = [str(BIN / "afc-lcm-controller"), str(ROOT / scenario_file), "--scenario-text", text]
    prefix = namespace_prefix()
    if prefix:  # one namespace for both: a driver script inside it starts them
        script = ('import subprocess, sys, json\n'
                  f'r = subprocess.Popen({robot!r})\n'
                  f'c = subprocess.Popen({controller!r})\n'
                  'sys.exit(max(r.wait(), c.wait()))\n')
        return [subprocess.Popen(prefix + [sys.executable, "-c", script], cwd=ROOT)], out
    return [subprocess.Popen(robot, cwd=ROOT, stdout=subprocess.DEVNULL),
            subprocess.Popen(controller, cwd=ROOT, stdout=subprocess.DEVNULL)], out


def test_two_processes_run_the_squat_lock_step(tmp_path, squat_runs):
    channels = f"lcm: {{status_channel: SQUAT_{tmp_path.name}_STATUS, command_channel: SQUAT_{tmp_path.name}_COMMAND}}"
    processes, out = start_pair(tmp_path, "diagrams/squat_lcm.yaml", channels)
    codes = [p.wait(timeout=300) for p in processes]
    assert codes == [0] * len(processes)  # both exit by themselves at the end of the duration
    metrics = json.loads((out / "metrics.json").read_text())
    lcm = metrics["lcm"]
    print("two processes:", {k: metrics[k] for k in ("com_z_rmse_m", "base_tilt_max_rad", "wall_time_s")},
          "round trip p50/p99 ms", lcm["round_trip_p50_ms"], lcm["round_trip_p99_ms"])
    assert lcm["lockstep"] and lcm["accepted_count"] == lcm["ticks"] == 2800 and lcm["damping"] == 0
    # Lock-step: the same run as in one process (measured: equal to 3e-6 relative, not to the last
    # digit; the cause of that last difference is not found yet).
    assert lcm["lockstep_timeouts"] == 0
    assert metrics["com_z_rmse_m"] == pytest.approx(squat_runs[1]["com_z_rmse_m"], rel=1e-4)
    assert not metrics["fell"]


def test_killing_the_controller_process_puts_the_robot_into_damping(tmp_path):
    channels = f"duration: 6.0\nlcm: {{status_channel: KILL_{tmp_path.name}_S, command_channel: KILL_{tmp_path.name}_C}}"
    if namespace_prefix():
        pytest.skip("the kill test signals the controller process directly; it runs on hosts with multicast")
    processes, out = start_pair(tmp_path, "diagrams/stand_lcm.yaml", channels)
    robot, controller = processes
    # Kill the controller once the robot's status says 1.5 s of simulated time have passed.
    lcm = DrakeLcm(DEFAULT_LCM_URL)
    seen = []
    lcm.Subscribe(f"KILL_{tmp_path.name}_S", lambda data: seen.append(afc_robot_status_t.decode(data).utime))
    deadline = time.monotonic() + 120
    while not (seen and seen[-1] >= 1_500_000) and time.monotonic() < deadline:
        lcm.HandleSubscriptions(10)
    assert controller.poll() is None, "the controller ended before it was killed"
    controller.send_signal(signal.SIGKILL)
    controller.wait()
    assert robot.wait(timeout=120) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    state = metrics["lcm"]
    period = 1.0 / 200.0
    kill_s = (state["last_command_sequence"] + 1) * period
    assert 0.2 < kill_s < 5.5, f"the kill landed at {kill_s} s of simulated time"
    ticks_to_damping = (state["damping_entered_s"] - 0.0005) / period - state["last_command_sequence"]
    assert state["damping"] == 1 and ticks_to_damping == pytest.approx(3)
    log = np.load(out / "log.npz")
    remaining = 6.0 - kill_s
    drop, tilt, speed = after_kill(log, kill_s, 1.0)
    print(f"killed at {kill_s:.3f} s; in the 1 s after: base drop {drop:.4f} m, peak tilt {tilt:.4f} rad, "
          f"peak sinking speed {speed:.4f} m/s; in all {remaining:.2f} s after: %s" % (after_kill(log, kill_s),))
    # Damping only: in the first second it sinks and tips slowly (left alone for longer, the
    # inverted pendulum tips over: damping slows a fall, it cannot stop it).
    assert drop < 0.03 and tilt < 0.1 and speed < 0.1
