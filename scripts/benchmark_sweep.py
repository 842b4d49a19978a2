"""Sweep throughput (runs per minute) of afc-sweep with 1 and 2 local Dask workers.

    python scripts/benchmark_sweep.py [--runs 6] [--duration 2.0] [--workers 1,2] [--json FILE]

The same sweep (the arm scenario, ``--runs`` friction values, mode hosm) on a LocalCluster of
each size. The cluster is started before the clock starts: the time is the sweep's (submission,
each worker's first import of Drake, the runs, the table). The load average of the machine is
printed with the figures: on a shared machine the ratio says as much about the neighbours as
about Dask.
"""

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "diagrams" / "manipulator_3dof.yaml"


def measure(workers: int, runs: int, duration_s: float) -> dict:
    from afc_drake.apps.sweep.execution import local_cluster, sweep  # noqa: PLC0415

    cluster = local_cluster(workers)
    try:
        with tempfile.TemporaryDirectory() as out:
            load_before = os.getloadavg()
            start = time.perf_counter()
            result = sweep(SCENARIO, [f"plant.friction_scale=0.5:2.0:{runs}"],
                           scenario_text=f"duration: {duration_s}", modes=["hosm"], out=out,
                           scheduler=cluster.scheduler_address, progress=False, plots=False)
            elapsed = time.perf_counter() - start
            load_after = os.getloadavg()
    finally:
        cluster.close()
    ok = [r for r in result.rows if r["status"] == "ok"]
    return {
        "workers": workers,
        "runs": len(result.rows),
        "failed": len(result.rows) - len(ok),
        "elapsed_s": elapsed,
        "runs_per_minute": 60.0 * len(result.rows) / elapsed,
        "mean_task_wall_s": sum(r["task_wall_s"] for r in ok) / max(1, len(ok)),
        "load_average_1min_before": load_before[0],
        "load_average_1min_after": load_after[0],
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=6, help="runs per sweep")
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run")
    parser.add_argument("--workers", default="1,2", help="comma-separated cluster sizes")
    parser.add_argument("--json", default=None, help="also write the figures to this file")
    args = parser.parse_args(argv)
    sizes = [int(k) for k in args.workers.split(",")]
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} (1 min); "
          f"{args.runs} arm runs of {args.duration:g} s simulated per sweep", flush=True)
    results = []
    for k in sizes:
        r = measure(k, args.runs, args.duration)
        results.append(r)
        print(f"{k} worker(s): {r['runs']} runs ({r['failed']} failed) in {r['elapsed_s']:.1f} s = "
              f"{r['runs_per_minute']:.1f} runs/min (mean run {r['mean_task_wall_s']:.1f} s; "
              f"load {r['load_average_1min_before']:.2f} -> {r['load_average_1min_after']:.2f})", flush=True)
    if len(results) >= 2:
        ratio = results[-1]["runs_per_minute"] / results[0]["runs_per_minute"]
        print(f"throughput ratio {sizes[-1]} / {sizes[0]} workers: {ratio:.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
