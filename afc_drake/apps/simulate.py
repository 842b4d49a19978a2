"""``afc-simulate``: run one scenario and write its metrics, log and plots."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

from afc_drake.apps.common import _common_parser, _load, configure_logging


def simulate_main(argv=None) -> int:
    """afc-simulate SCENARIO.yaml [--scenario-text YAML] [--out DIR] [--meshcat]"""
    parser = _common_parser("Simulate one scenario; writes metrics.json, log.npz and plots.")
    parser.add_argument("--meshcat", action="store_true", help="show the robot live in Meshcat and save replay.html "
                        "(always on for the humanoid)")
    parser.add_argument("--no-meshcat", action="store_true", help="no Meshcat and no replay.html, even for the humanoid")
    args = parser.parse_args(argv)
    configure_logging()
    scenario = _load(args)
    out = Path(args.out or Path("runs") / scenario.name)
    meshcat = None
    if (args.meshcat or scenario.plant.robot == "humanoid") and not args.no_meshcat:
        from pydrake.geometry import StartMeshcat  # noqa: PLC0415

        meshcat = StartMeshcat()
    from afc_drake.simulation import run  # noqa: PLC0415

    metrics = run(scenario, out, meshcat=meshcat, progress=not args.no_progress)
    if shutil.which("dot"):
        subprocess.run(["dot", "-Tsvg", str(out / "diagram.dot"), "-o", str(out / "diagram.svg")], check=False)
    print(json.dumps(metrics, indent=2))
    print(f"wrote {out}/metrics.json, log.npz and plots", file=sys.stderr)
    return 0
