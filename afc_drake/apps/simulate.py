"""``afc-simulate``: run one scenario and write its metrics, log and plots.

    afc-simulate SCENARIO [--scenario-text YAML ...] [--out DIR] [--meshcat [--meshcat-host HOST]]
    afc-simulate --list

SCENARIO is a YAML file or the name of a shipped scenario (``afc-simulate squat``). Prints a
table of the key figures and, last, the files it wrote. Exit codes: see `afc_drake.apps.common`.
"""

import json
import shutil
import subprocess
import sys
from pathlib import Path

from afc_drake.apps.common import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    _common_parser,
    _load,
    configure_logging,
    describe_written,
    interrupted,
    output_folder,
)
from afc_drake.robot import resources
from afc_drake.scenario import robot_description


def list_scenarios() -> str:
    """One line per shipped scenario: its name and the first line of its comment header."""
    lines = []
    for name in resources.scenario_names():
        header = []
        for line in (resources.scenarios_dir() / f"{name}.yaml").read_text().splitlines():
            if not line.startswith("#"):
                break
            header.append(line.lstrip("# ").strip())
        sentence = " ".join(header)
        if len(sentence) > 100:
            sentence = sentence[:97].rsplit(" ", 1)[0] + " ..."
        lines.append(f"{name:22s} {sentence}")
    return "\n".join(lines)


def start_meshcat(host: str):
    """A Meshcat server on ``host`` (``localhost`` by default: not reachable from the network)."""
    from pydrake.geometry import Meshcat, MeshcatParams  # noqa: PLC0415

    return Meshcat(MeshcatParams(host=host))


def simulate_main(argv=None) -> int:
    """afc-simulate SCENARIO [--scenario-text YAML] [--out DIR] [--meshcat]"""
    try:
        return _simulate_main(argv)
    except KeyboardInterrupt:  # before or after the simulation loop, which handles its own
        return interrupted("afc-simulate")


def _simulate_main(argv) -> int:
    if argv is None:
        argv = sys.argv[1:]
    if "--list" in argv:
        print(list_scenarios())
        return EXIT_OK
    parser = _common_parser("Simulate one scenario; writes metrics.json, log.npz, plots and (humanoid) "
                            "replay.html. --list lists the shipped scenarios.")
    parser.add_argument("--list", action="store_true", help="list the shipped scenarios and exit")
    parser.add_argument("--meshcat", action="store_true", help="show the robot live in Meshcat while it runs")
    parser.add_argument("--meshcat-host", default="localhost",
                        help="interface the live Meshcat listens on (default localhost; '*' = every interface)")
    parser.add_argument("--no-meshcat", action="store_true", help="no replay.html (the humanoid writes one by default)")
    args = parser.parse_args(argv)
    configure_logging(quiet_meshcat=not args.meshcat)
    scenario = _load(args)
    out = output_folder(args.out or Path("runs") / scenario.name)
    meshcat = None
    if args.meshcat or (robot_description(scenario).floating and not args.no_meshcat):
        # replay.html is recorded through a Meshcat instance; without --meshcat nobody is meant to
        # connect, so it listens on localhost only and is closed when the run is written.
        meshcat = start_meshcat(args.meshcat_host if args.meshcat else "localhost")
        if args.meshcat:
            print(f"afc-simulate: Meshcat at {meshcat.web_url()}", file=sys.stderr, flush=True)
    from afc_drake.simulation import run  # noqa: PLC0415  (pydrake's diagram code: after --help

    written = []
    metrics = run(scenario, out, meshcat=meshcat, progress=not args.no_progress, written=written)
    del meshcat  # closes the server
    if shutil.which("dot"):
        svg = out / "diagram.svg"
        if subprocess.run(["dot", "-Tsvg", str(out / "diagram.dot"), "-o", str(svg)], check=False).returncode == 0:
            written.append(svg)
    from afc_drake.analysis.summary import summary_table  # noqa: PLC0415

    baseline_path = out / "baseline_metrics.json"
    baseline = json.loads(baseline_path.read_text()) if baseline_path in written else None
    print(summary_table(metrics, baseline=baseline,
                        baseline_label=f"baseline ({scenario.logging.baseline_compensator})"))
    print(describe_written(out, written), file=sys.stderr)
    if not metrics["complete"]:
        print(f"afc-simulate: interrupted at t = {metrics['sim_time_s']:.2f} s of {scenario.duration:.2f} s; "
              "the outputs cover what was simulated (metrics.json: \"complete\": false)", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_FAILED if metrics.get("error") else EXIT_OK
