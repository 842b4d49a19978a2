"""Console entry points (see pyproject.toml): ``afc-simulate``."""

import argparse
import json
import logging
import shutil
import subprocess
import sys
from pathlib import Path

from afc_drake.scenario import ScenarioError, load_scenario


def _common_parser(description: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("scenario", help="scenario YAML file (diagrams/*.yaml)")
    parser.add_argument("--scenario-text", default="", help="YAML merged over the file, e.g. 'duration: 2.0'")
    parser.add_argument("--out", default=None, help="output folder (default: runs/<scenario name>)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def _load(args):
    try:
        return load_scenario(args.scenario, args.scenario_text)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)


def simulate_main(argv=None) -> int:
    """afc-simulate SCENARIO.yaml [--scenario-text YAML] [--out DIR] [--meshcat]"""
    parser = _common_parser("Simulate one scenario; writes metrics.json, log.npz and plots.")
    parser.add_argument("--meshcat", action="store_true", help="show the robot live in Meshcat and save replay.html "
                        "(always on for the humanoid)")
    parser.add_argument("--no-meshcat", action="store_true", help="no Meshcat and no replay.html, even for the humanoid")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    scenario = _load(args)
    out = Path(args.out or Path("runs") / scenario.name)
    meshcat = None
    if (args.meshcat or scenario.plant.robot == "humanoid") and not args.no_meshcat:
        from pydrake.geometry import StartMeshcat  # noqa: PLC0415

        meshcat = StartMeshcat()
    from afc_drake.simulate import run  # noqa: PLC0415

    metrics = run(scenario, out, meshcat=meshcat, progress=not args.no_progress)
    if shutil.which("dot"):
        subprocess.run(["dot", "-Tsvg", str(out / "diagram.dot"), "-o", str(out / "diagram.svg")], check=False)
    print(json.dumps(metrics, indent=2))
    print(f"wrote {out}/metrics.json, log.npz and plots", file=sys.stderr)
    return 0
