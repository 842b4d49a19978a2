"""``afc-sweep`` (the command line; see :mod:`afc_drake.apps.sweep` for what a sweep is)::

    afc-sweep SCENARIO.yaml [--scenario-text YAML] --param KEY=SPEC ... [--modes none,hosm]
              [--runs N] [--seed S] [--scheduler tcp://HOST:PORT | --workers K] [--out DIR]
              [--resume] [--format parquet|csv] [--timeout-s T] [--retries R]

``afc-sweep --child`` (no other argument) is one run in a child process: the task as JSON on
stdin, its metrics as JSON on stdout (``execution.child_main``).
"""

import argparse
import sys

from afc_drake.apps.common import add_scenario_arguments, configure_logging
from afc_drake.apps.compare import parse_modes
from afc_drake.apps.sweep.execution import child_main, sweep
from afc_drake.robot import resources
from afc_drake.scenario import ScenarioError


def main(argv=None) -> int:
    """afc-sweep SCENARIO.yaml --param KEY=SPEC ... (see the module docstring)."""
    argv = sys.argv[1:] if argv is None else argv
    if argv == ["--child"]:
        return child_main()
    parser = argparse.ArgumentParser(
        description="Robustness sweep of a scenario over parameters and compensator modes, on Dask.",
        epilog="SPEC: grid 0.5:2.0:7, list [a, b], fixed 4.0, random uniform(-0.1,0.1) or normal(m,s).")
    add_scenario_arguments(parser)
    parser.add_argument("--param", action="append", default=[], metavar="KEY=SPEC",
                        help="a dotted scenario key and its values; repeat for several")
    parser.add_argument("--modes", default=None, help="comma-separated compensator modes (default: the scenario's)")
    parser.add_argument("--runs", type=int, default=1, help="replicates per grid point (random draws, noise seeds)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the draws and of every run's random_seed")
    parser.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (tcp://HOST:PORT)")
    parser.add_argument("--workers", type=int, default=None, help="local cluster size (default: one per CPU)")
    parser.add_argument("--out", default=None, help="output folder (default: runs/<scenario name>_sweep)")
    parser.add_argument("--resume", action="store_true", help="continue the sweep in --out: skip the runs done")
    parser.add_argument("--format", default="parquet", choices=("parquet", "csv"), help="table format")
    parser.add_argument("--timeout-s", type=float, default=None, help="wall-clock limit of one run (s)")
    parser.add_argument("--retries", type=int, default=1, help="retries of a run that raises or times out")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-plots", action="store_true", help="table and summary only")
    args = parser.parse_args(argv)
    configure_logging()
    try:
        result = sweep(args.scenario, args.param, scenario_text=args.scenario_text,
                     modes=parse_modes(args.modes) if args.modes else None, runs=args.runs, seed=args.seed,
                     out=args.out, scheduler=args.scheduler, workers=args.workers, resume=args.resume,
                     fmt=args.format, timeout_s=args.timeout_s, retries=args.retries,
                     progress=not args.no_progress, plots=not args.no_plots)
    except (ScenarioError, ValueError, resources.ResourceError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    print((result.out / "summary.md").read_text())
    print(f"{len(result.rows)} runs ({result.failed} failed) in {result.table}", file=sys.stderr)
    return 0
