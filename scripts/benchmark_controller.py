"""Benchmark of the balance controller: per-tick wall time and the closed-loop real-time factor.

1. Closed loop: simulates the scenario (default ``diagrams/squat.yaml``: the three-cycle squat on
   the EKF) without Meshcat and reports ``sim time / wall time``, as ``afc-simulate`` runs it
   (with its loggers: every station signal and every controller output at 200 Hz) and as the
   control loop alone (station and controller, no loggers; CPU time). With ``--baseline`` it
   also runs the same station under the plant-check joint PD hold for a short time (the cost of
   the plant, LuGre, sensors and loggers alone).
2. Controller tick (wall clock, and the thread's CPU time): the logged station measurements of that run are replayed, tick by tick, into
   a fresh copy of the controller Diagram advanced by its own ``Simulator`` (the same events as in
   the loop: the EKF update, the reference sample), and then ``joint_torque`` is evaluated (CoM
   kinematics, centroidal PD, TSID). Reported: p50 / p99 / max of the whole tick, of the
   discrete update alone (EKF, or the ground-truth hold) and of the output chain alone.

3. With ``--versus YAML``: the same replay into two controllers (the scenario's, and the
   scenario with YAML merged over it), one tick of each in turn, and the ratio of their tick CPU
   percentiles: what the difference costs, independent of the machine's speed at the hour.
   (Their own figures are above the plain replay's: the two controllers take turns in the
   caches. Read the ratio.)

The machine's load average is printed before and after: on a shared machine, the numbers are
only as good as the share of a core the benchmark got.

Usage: ``python scripts/benchmark_controller.py [SCENARIO.yaml] [--scenario-text YAML]
[--ticks 600] [--rounds 3] [--baseline] [--bare-plant] [--versus YAML]``; writes ``runs/benchmark_controller.json`` (``--out``).
"""

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
from benchmark_plant import bare_plant, timed_run  # scripts/, beside this file
from pydrake.systems.analysis import Simulator

from afc_drake.analysis.logs import STATION_LOG_UNITS, log_key
from afc_drake.apps.common import _load
from afc_drake.controllers.build import build_controller
from afc_drake.realtime import frozen_heap
from afc_drake.scenario import load_scenario
from afc_drake.simulation import build_diagram, simulate

ROOT = Path(__file__).resolve().parents[1]


def percentiles_ms(seconds) -> dict:
    ms = 1e3 * np.asarray(seconds)
    return {
        "p50_ms": float(np.percentile(ms, 50)),
        "p99_ms": float(np.percentile(ms, 99)),
        "max_ms": float(ms.max()),
        "n": int(ms.size),
    }


class _Replay:
    """A fresh copy of the scenario's controller, fed ``log``'s station measurements tick by tick
    and advanced by its own ``Simulator``; `tick` times one tick."""

    def __init__(self, scenario, log):
        controller = build_controller(scenario)
        self.period = 1.0 / scenario.controller.rate_hz
        self._times = np.asarray(log["time_s"])
        self._inputs = []
        for i in range(controller.num_input_ports()):
            port = controller.get_input_port(i)
            data = np.asarray(log[log_key(port.get_name(), STATION_LOG_UNITS.get(port.get_name(), ""))])
            self._inputs.append((port, data))
        self._simulator = Simulator(controller)
        self._context = self._simulator.get_mutable_context()
        self._fix(0.0)
        self._simulator.Initialize()
        self._torque = controller.GetOutputPort("joint_torque")
        self._torque.Eval(self._context)
        #: Ticks the log covers.
        self.num_ticks = int(self._times[-1] / self.period) - 1

    def _fix(self, t_s: float) -> None:
        """The latest logged sample at ``t_s`` on every input."""
        k = int(np.searchsorted(self._times, t_s - 1e-9))
        for port, data in self._inputs:
            port.FixValue(self._context, data[k])

    def tick(self, k: int) -> tuple:
        """Tick ``k``: (start, start CPU, after the update, end, end CPU), in seconds."""
        t_k = k * self.period
        self._fix(t_k)
        start, start_cpu = time.perf_counter(), time.thread_time()
        self._simulator.AdvanceTo(t_k + 0.5 * self.period)  # handles the events at t_k
        mid = time.perf_counter()
        self._torque.Eval(self._context)
        return start, start_cpu, mid, time.perf_counter(), time.thread_time()


def _tick_figures(ticks) -> dict:
    update, chain, whole, whole_cpu = [], [], [], []
    for start, start_cpu, mid, end, end_cpu in ticks:
        whole_cpu.append(end_cpu - start_cpu)
        update.append(mid - start)
        chain.append(end - mid)
        whole.append(end - start)
    return {
        "whole_tick": percentiles_ms(whole),
        "discrete_update": percentiles_ms(update),
        "output_chain": percentiles_ms(chain),
        # CPU time of this thread: what the tick costs without the other processes' share of
        # the cores (the wall-clock figures above include it on a loaded machine).
        "whole_tick_cpu": percentiles_ms(whole_cpu),
    }


def time_ticks(scenario, log, max_ticks: int) -> dict:
    """Replays ``log``'s measurements into a fresh controller, one tick at a time (see above)."""
    replay = _Replay(scenario, log)
    with frozen_heap():  # as the loops the controller runs in do (simulate, the LCM bridge)
        ticks = [replay.tick(k) for k in range(1, min(max_ticks, replay.num_ticks) + 1)]
    return _tick_figures(ticks)


def time_ticks_versus(scenario, other, log, max_ticks: int) -> dict:
    """`time_ticks` of two controllers (``scenario``'s and ``other``'s) on the same measurements,
    their ticks interleaved (one of each, in turn), so that both meet the same machine: the
    ratio of their figures is what the difference between them costs, whatever the machine's
    speed at the hour (a shared machine's speed drifts; tick by tick both drift alike)."""
    first, second = _Replay(scenario, log), _Replay(other, log)
    a, b = [], []
    with frozen_heap():
        for k in range(1, min(max_ticks, first.num_ticks, second.num_ticks) + 1):
            a.append(first.tick(k))
            b.append(second.tick(k))
    result = {"this": _tick_figures(a), "versus": _tick_figures(b)}
    result["ratio"] = {key: result["this"]["whole_tick_cpu"][key] / result["versus"]["whole_tick_cpu"][key]
                       for key in ("p50_ms", "p99_ms", "max_ms")}
    return result


def loop_without_loggers_rtf(scenario, sim_time: float) -> float:
    """CPU-time real-time factor of the control loop alone (station and controller, no loggers),
    with the heap frozen as `simulate` runs it."""
    diagram, *_ = build_diagram(scenario, with_loggers=False)
    with frozen_heap():
        return timed_run(diagram, sim_time)[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="squat",
                        help="a scenario file, or the name of a shipped one (default: squat)")
    parser.add_argument("--scenario-text", action="append", default=[],
                        help="YAML merged over the file (repeatable; later ones win)")
    parser.add_argument("--ticks", type=int, default=600, help="controller ticks to replay")
    parser.add_argument("--rounds", type=int, default=3,
                        help="rounds of (closed loop, loop without loggers, tick replay); the "
                             "figures are reported per round, as the median and the best round")
    parser.add_argument("--baseline", action="store_true",
                        help="also time the station under the joint PD hold (2 s)")
    parser.add_argument("--bare-plant", action="store_true",
                        help="also time the scenario's robot as a bare Drake plant (Drake's joint PD, no Python "
                             "block) in each round, beside the closed loop, and report closed loop / bare plant")
    parser.add_argument("--versus", metavar="YAML", action="append", default=[],
                        help="also replay, in each round, the controller of the scenario with this YAML "
                             "merged over it, its ticks interleaved with the first's on the same "
                             "measurements, and report the ratio of their tick CPU times (repeatable: "
                             "merged in order). Example: --scenario-text \"{controller: {model_adaptation: "
                             "{enabled: true}}}\" --versus \"{controller: {model_adaptation: {enabled: false}}}\"")
    parser.add_argument("--out", default="runs/benchmark_controller.json")
    args = parser.parse_args()
    scenario = _load(args)
    other = _load(argparse.Namespace(scenario=args.scenario, scenario_text=args.scenario_text + args.versus)) \
        if args.versus else None
    c = scenario.controller
    result = {
        "scenario": scenario.name,
        "state_source": c.state_source,
        "distribution": c.centroidal.distribution,
        "rate_hz": c.rate_hz,
        "cpu_count": os.cpu_count(),
        "load_average_before": os.getloadavg(),
        "rounds": [],
    }
    for k in range(1, args.rounds + 1):
        log, wall, *_ = simulate(scenario, progress=False)
        sim_time = float(log["sim_end_time_s"])
        round_result = {
            "closed_loop": {"sim_time_s": sim_time, "wall_time_s": wall,
                            "realtime_factor": sim_time / wall, "error": log.get("error")},
            "closed_loop_without_loggers_realtime_factor_cpu": loop_without_loggers_rtf(scenario, sim_time),
            "tick": time_ticks(scenario, log, args.ticks),
        }
        if other is not None:
            round_result["versus"] = time_ticks_versus(scenario, other, log, args.ticks)
        if args.bare_plant:
            bare = load_scenario(ROOT / "diagrams" / "humanoid_stand_check.yaml",
                                 f"{{duration: 4.0, plant: {{robot: {scenario.plant.robot}}}}}")
            bare.plant.initial = scenario.plant.initial
            diagram, fix = bare_plant(bare)
            bare_rtf, _ = timed_run(diagram, 4.0, fix)
            round_result["bare_plant_realtime_factor"] = bare_rtf
            round_result["closed_loop_over_bare_plant"] = (sim_time / wall) / bare_rtf
        result["rounds"].append(round_result)
        tick = round_result["tick"]["whole_tick_cpu"]
        print(f"round {k}: closed loop {sim_time:.1f} s simulated, {sim_time / wall:.2f}x real time "
              f"(without loggers, CPU time: "
              f"{round_result['closed_loop_without_loggers_realtime_factor_cpu']:.2f}x); "
              f"tick CPU p50 {tick['p50_ms']:.3f} ms, p99 {tick['p99_ms']:.3f} ms", flush=True)
        if other is not None:
            versus = round_result["versus"]
            print(f"round {k}: interleaved with --versus: tick CPU p50 {versus['this']['whole_tick_cpu']['p50_ms']:.3f} "
                  f"against {versus['versus']['whole_tick_cpu']['p50_ms']:.3f} ms, p99 "
                  f"{versus['this']['whole_tick_cpu']['p99_ms']:.3f} against "
                  f"{versus['versus']['whole_tick_cpu']['p99_ms']:.3f} ms; ratio p50 {versus['ratio']['p50_ms']:.3f}, "
                  f"p99 {versus['ratio']['p99_ms']:.3f}", flush=True)
        if args.bare_plant:
            print(f"round {k}: bare Drake plant of {scenario.plant.robot} {round_result['bare_plant_realtime_factor']:.2f}x "
                  f"real time; closed loop / bare plant {round_result['closed_loop_over_bare_plant']:.2f}", flush=True)
    if args.baseline:
        base = load_scenario(ROOT / "diagrams" / "humanoid_stand_check.yaml", "{duration: 2.0}")
        base_log, base_wall, *_ = simulate(base, progress=False)
        base_rtf = float(base_log["sim_end_time_s"]) / base_wall
        result["station_with_joint_pd_realtime_factor"] = base_rtf
        print(f"station + joint PD hold: {base_rtf:.2f}x real time", flush=True)
    rounds = result["rounds"]
    result["median"] = {
        "closed_loop_realtime_factor": float(np.median([r["closed_loop"]["realtime_factor"] for r in rounds])),
        "closed_loop_without_loggers_realtime_factor_cpu": float(
            np.median([r["closed_loop_without_loggers_realtime_factor_cpu"] for r in rounds])),
        "tick": {name: {key: float(np.median([r["tick"][name][key] for r in rounds]))
                        for key in ("p50_ms", "p99_ms", "max_ms")}
                 for name in rounds[0]["tick"]},
    }
    # The best round of each figure: what the code costs when no burst of interference from the
    # shared machine's other tenants (a few consecutive ticks slower, with Python's collector off
    # too) fell into the round; the median shows what such bursts do.
    result["best"] = {
        "closed_loop_realtime_factor": max(r["closed_loop"]["realtime_factor"] for r in rounds),
        "closed_loop_without_loggers_realtime_factor_cpu": max(
            r["closed_loop_without_loggers_realtime_factor_cpu"] for r in rounds),
        "tick": {name: {key: min(r["tick"][name][key] for r in rounds)
                        for key in ("p50_ms", "p99_ms", "max_ms")}
                 for name in rounds[0]["tick"]},
    }
    if args.bare_plant:
        result["median"]["closed_loop_over_bare_plant"] = float(np.median([r["closed_loop_over_bare_plant"] for r in rounds]))
        print(f"median closed loop / bare plant: {result['median']['closed_loop_over_bare_plant']:.2f}")
    if other is not None:
        result["median"]["versus_ratio"] = {key: float(np.median([r["versus"]["ratio"][key] for r in rounds]))
                                            for key in ("p50_ms", "p99_ms", "max_ms")}
        ratio = result["median"]["versus_ratio"]
        print(f"median of {len(rounds)} rounds, this controller over --versus's (interleaved ticks): "
              f"p50 {ratio['p50_ms']:.3f}, p99 {ratio['p99_ms']:.3f}")
    result["load_average_after"] = os.getloadavg()
    median = result["median"]
    print(f"median of {len(rounds)} rounds: closed loop {median['closed_loop_realtime_factor']:.2f}x "
          f"real time, without loggers {median['closed_loop_without_loggers_realtime_factor_cpu']:.2f}x")
    for name, stats in median["tick"].items():
        print(f"{name:16s} p50 {stats['p50_ms']:.3f} ms  p99 {stats['p99_ms']:.3f} ms  "
              f"max {stats['max_ms']:.3f} ms  (n = {args.ticks} per round)")
    best = result["best"]
    print(f"best round: closed loop {best['closed_loop_realtime_factor']:.2f}x, without loggers "
          f"{best['closed_loop_without_loggers_realtime_factor_cpu']:.2f}x; tick CPU p50 "
          f"{best['tick']['whole_tick_cpu']['p50_ms']:.3f} ms, p99 "
          f"{best['tick']['whole_tick_cpu']['p99_ms']:.3f} ms")
    print(f"load average before {result['load_average_before']}, "
          f"after {result['load_average_after']} ({result['cpu_count']} cores)")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
