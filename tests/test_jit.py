"""The compiled kernels (afc_drake/jit.py) are compiled while a diagram is built, never in a tick.

numba compiles a kernel again for every new combination of argument types (a read-only array, a
Fortran-ordered matrix, an int where a float was). Inside the control loop that is a stall of
seconds on the first run of a machine; on a robot, missed ticks. Each block therefore runs its
kernels once at construction with a tick's argument types (`jit.warm_up`). This checks it for the
squat's closed loop, in a fresh interpreter (in this one, earlier tests have already compiled
whatever the loop needs): no kernel gains a compiled version once the simulation runs.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT") == "1",
                                reason="NUMBA_DISABLE_JIT=1: nothing is compiled")

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys
import numba
from pydrake.systems.analysis import Simulator
from afc_drake.balance import centroidal_pd, contact_wrenches, task_wrench
from afc_drake.kinematics import com_kinematics, upper_body
from afc_drake.friction import compensator
from afc_drake.estimation import ekf_math
from afc_drake.plant import lugre
from afc_drake.plant import sensors as sensor_noise
from afc_drake.numerics import rotations, small_linalg
from afc_drake.balance import tsid
from afc_drake.scenario import load_scenario
from afc_drake.simulation import build_diagram

modules = (centroidal_pd, com_kinematics, compensator, contact_wrenches, ekf_math, lugre, rotations, sensor_noise,
           small_linalg, task_wrench, tsid, upper_body)

def versions():
    return {f"{m.__name__}.{name}": len(obj.signatures) for m in modules
            for name, obj in vars(m).items() if isinstance(obj, numba.core.dispatcher.Dispatcher)}

scenario = load_scenario(sys.argv[1], "{duration: 0.1}")
diagram, *_ = build_diagram(scenario)
built = versions()
simulator = Simulator(diagram)
simulator.Initialize()
simulator.AdvanceTo(scenario.duration)
print(json.dumps({"built": built, "ran": versions()}))
"""


def test_no_kernel_is_compiled_inside_the_control_loop():
    result = subprocess.run(
        [sys.executable, "-c", CHILD, str(ROOT / "diagrams" / "squat.yaml")],
        capture_output=True, text=True, timeout=600, cwd=ROOT,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    counts = json.loads(result.stdout.strip().splitlines()[-1])
    used = {name for name, n in counts["built"].items() if n > 0}
    # The blocks of the squat's loop: the EKF's tick, the PD, the TSID, the LuGre step, the noise.
    assert {"afc_drake.estimation.ekf_math.filter_step", "afc_drake.balance.tsid.solve_tsid_kernel",
            "afc_drake.balance.centroidal_pd.task_error", "afc_drake.plant.lugre.lugre_step_rows",
            "afc_drake.plant.sensors.corrupt"} <= used
    grown = {name: (counts["built"][name], n) for name, n in counts["ran"].items()
             if n != counts["built"][name]}
    assert grown == {}, f"compiled inside the loop (versions at build, after the run): {grown}"
