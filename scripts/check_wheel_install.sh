#!/usr/bin/env bash
# The package as a user installs it, not as the repository holds it: build a wheel, install it in
# a fresh virtual environment, and run the main job from an empty folder outside the clone.
# Fails if the wheel lacks the models or scenarios, or if afc-simulate misses an output the
# README lists. Usage: scripts/check_wheel_install.sh [WORK_DIR]   (CI runs it from .ci/run)
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
WORK="${1:-$(mktemp -d)}"
mkdir -p "$WORK"
echo "check_wheel_install: building the wheel in $WORK/dist"
python3 -m pip wheel --quiet --no-deps "$ROOT" -w "$WORK/dist"
python3 -m venv "$WORK/venv"
"$WORK/venv/bin/python" -m pip install --quiet --upgrade pip
"$WORK/venv/bin/python" -m pip install --quiet "$WORK"/dist/afc_drake-*.whl
mkdir -p "$WORK/empty"
cd "$WORK/empty"
# Nothing of the clone may be found from here: the package must carry what it needs.
"$WORK/venv/bin/python" - "$ROOT" <<'PY'
import sys
from pathlib import Path
import afc_drake
from afc_drake.robot import resources
root = Path(sys.argv[1]).resolve()
for path in (Path(afc_drake.__file__), resources.models_dir(), resources.scenarios_dir()):
    assert root not in path.resolve().parents, f"{path} comes from the clone, not the wheel"
print("check_wheel_install: afc_drake, its models and scenarios come from", Path(afc_drake.__file__).parent)
PY
"$WORK/venv/bin/afc-simulate" --list
"$WORK/venv/bin/afc-simulate" squat --out runs/squat --no-progress
# The outputs README.md lists for the squat.
missing=0
for f in metrics.json baseline_metrics.json log.npz scenario.json diagram.dot replay.html \
         fig5.png fig5.pdf balance.png balance.pdf plant_check.png plant_check.pdf; do
    if [ ! -s "runs/squat/$f" ]; then echo "check_wheel_install: missing runs/squat/$f"; missing=1; fi
done
"$WORK/venv/bin/python" -c "
import json; m = json.load(open('runs/squat/metrics.json'))
assert m['complete'] and not m['fell'], m
print('check_wheel_install: squat from the wheel: CoM z RMSE %.3f mm, fell: %s' % (m['com_z_rmse_m'] * 1e3, m['fell']))"
exit "$missing"
