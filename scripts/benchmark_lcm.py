"""Benchmark of the LCM link in real time: the robot and the controller as two processes.

Runs ``afc-lcm-robot`` and ``afc-lcm-controller`` on a scenario with ``lcm.lockstep: false``
(default ``squat_lcm``), each pinned to its own core (``--cpu 0`` / ``--cpu 1`` where there are
two), on private channels of ``udpm://...?ttl=0``; inside a private network namespace where this
host's multicast does not come back. Repeats it ``--rounds`` times and reports, per round and as
the median, what the two ``metrics.json`` say: the robot's fresh-command fraction, damping ticks,
late ticks, round trip and status interval p99, CoM z RMSE; the controller's receive-compute-
publish p50/p99/max and deadline misses. Also the direct simulation's CoM z RMSE (once), so that
the ratio over LCM can be read.

The machine's load average is printed before and after: on a shared machine the timing is only
as good as the share of the two cores the processes got (the controller's time grows when the
robot's simulation keeps the other core busy).

Usage: ``python scripts/benchmark_lcm.py [SCENARIO] [--rounds 3] [--out runs/benchmark_lcm]``.
"""

import argparse
import dataclasses
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from afc_drake.analysis import metrics as metrics_mod
from afc_drake.lcm.config import DEFAULT_LCM_URL
from afc_drake.lcm.transport import private_network_prefix
from afc_drake.robot.resources import scenario_path
from afc_drake.scenario import load_scenario
from afc_drake.simulation import simulate

BIN = Path(sys.executable).parent
ROBOT_KEYS = ("fresh_command_fraction", "damping_tick_count", "late_tick_count", "round_trip_p50_ms",
              "round_trip_p99_ms", "status_interval_p99_ms")
CONTROLLER_KEYS = ("compute_p50_ms", "compute_p99_ms", "compute_max_ms", "deadline_miss_count")


def one_round(scenario: str, out: Path, prefix: list, index: int) -> dict:
    channels = f"{{lcm: {{lockstep: false, status_channel: BENCH_{os.getpid()}_{index}_S, " \
               f"command_channel: BENCH_{os.getpid()}_{index}_C}}}}"
    cpus = len(os.sched_getaffinity(0)) >= 2
    robot = [str(BIN / "afc-lcm-robot"), scenario, "--scenario-text", channels, "--out", str(out / "robot")]
    controller = [str(BIN / "afc-lcm-controller"), scenario, "--scenario-text", channels, "--out",
                  str(out / "controller")]
    if cpus:
        robot += ["--cpu", "0"]
        controller += ["--cpu", "1"]
    script = ("import subprocess, sys\n"
              f"r = subprocess.Popen({robot!r}, stdout=subprocess.DEVNULL)\n"
              f"c = subprocess.Popen({controller!r}, stdout=subprocess.DEVNULL)\n"
              "sys.exit(max(r.wait(), c.wait()))\n")
    subprocess.run(prefix + [sys.executable, "-c", script], check=True)
    robot_metrics = json.loads((out / "robot" / "metrics.json").read_text())
    controller_metrics = json.loads((out / "controller" / "metrics.json").read_text())
    row = {key: robot_metrics["lcm"][key] for key in ROBOT_KEYS}
    row.update({key: controller_metrics[key] for key in CONTROLLER_KEYS})
    row["com_z_rmse_m"] = robot_metrics["com_z_rmse_m"]
    row["fell"] = robot_metrics["fell"]
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario", nargs="?", default="squat_lcm")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", default="runs/benchmark_lcm")
    args = parser.parse_args(argv)
    prefix = private_network_prefix(DEFAULT_LCM_URL)
    if prefix is None:
        print("error: no multicast route on this host and no unprivileged network namespace (unshare -rn)",
              file=sys.stderr)
        return 1
    out = Path(args.out)
    print(f"load average before {os.getloadavg()} ({os.cpu_count()} cores); "
          f"{'in a private network namespace' if prefix else 'on this host'}", flush=True)
    scenario = load_scenario(scenario_path(args.scenario))
    direct = dataclasses.replace(scenario, lcm=None)  # the same scenario, simulated directly
    log, wall, _, station, _ = simulate(direct, progress=False)
    direct_rmse = metrics_mod.compute(direct, log, wall, station)["com_z_rmse_m"]
    rows = []
    for i in range(args.rounds):
        row = one_round(str(scenario_path(args.scenario)), out / f"round{i}", prefix, i)
        rows.append(row)
        print(f"round {i + 1}: " + ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                                            for k, v in row.items()), flush=True)
    median = {key: statistics.median(row[key] for row in rows) for key in rows[0] if key != "fell"}
    median["com_z_rmse_over_direct"] = median["com_z_rmse_m"] / direct_rmse
    print(f"median of {args.rounds} rounds: " + ", ".join(f"{k} {v:.4g}" for k, v in median.items()))
    print(f"direct afc-simulate CoM z RMSE {direct_rmse * 1e3:.3f} mm; falls {sum(r['fell'] for r in rows)}")
    print(f"load average after {os.getloadavg()}")
    out.mkdir(parents=True, exist_ok=True)
    (out / "benchmark_lcm.json").write_text(json.dumps(
        {"rounds": rows, "median": median, "direct_com_z_rmse_m": direct_rmse}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
