"""Stored controller traces: measurements in, joint torques out, tick by tick.

A trace holds, for a few shipped scenarios, the station measurements of a closed-loop run and the
``joint_torque`` the controller computed from them at every tick when the trace was recorded.
`replay` feeds the stored measurements into a freshly built controller Diagram (advanced by its
own ``Simulator``, as the closed loop advances it) and returns the torques it computes now, so a
refactoring that claims to keep the behaviour can be checked against the torques of the code
before it (``tests/test_golden_trace.py``).

Recording (only when a change is *meant* to change the controller's numbers; say so in the commit)::

    python tests/golden_trace.py --write
"""

import argparse
import sys
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator

from afc_drake.analysis.logs import STATION_LOG_UNITS, log_key
from afc_drake.controllers.build import build_controller
from afc_drake.scenario import load_scenario
from afc_drake.simulation import simulate

TRACE_PATH = Path(__file__).resolve().parent / "data" / "golden_trace.npz"

#: name -> (shipped scenario, YAML merged over it). Short runs that still reach each block: the
#: squat's first descent, the walk's first footsteps (swing, touch-down by force, hosm), the
#: recovery step after the push.
CASES = {
    "squat": ("squat", "{duration: 3.0}"),
    "walk": ("walk", "{duration: 4.5}"),
    "push_step": ("push_step", "{duration: 2.0}"),
}


def scenario_of(name: str):
    file, text = CASES[name]
    return load_scenario(Path(__file__).resolve().parents[1] / "diagrams" / f"{file}.yaml", text)


def input_names(controller) -> list[str]:
    return [controller.get_input_port(i).get_name() for i in range(controller.num_input_ports())]


def replay(scenario, times_s: np.ndarray, inputs: dict) -> np.ndarray:
    """``joint_torque`` (ticks x joints, N m) of a fresh controller of ``scenario`` fed ``inputs``
    (port name -> samples x width, sampled at ``times_s``) at each tick ``k = 1, 2, ...``."""
    controller = build_controller(scenario)
    period = 1.0 / scenario.controller.rate_hz
    ports = [(controller.GetInputPort(name), np.asarray(inputs[name])) for name in input_names(controller)]
    simulator = Simulator(controller)
    context = simulator.get_mutable_context()

    def fix(t_s):
        k = int(np.searchsorted(times_s, t_s - 1e-9))
        for port, data in ports:
            port.FixValue(context, data[k])

    fix(0.0)
    simulator.Initialize()
    torque = controller.GetOutputPort("joint_torque")
    num_ticks = int(times_s[-1] / period) - 1
    out = []
    for k in range(1, num_ticks + 1):
        t_k = k * period
        fix(t_k)
        simulator.AdvanceTo(t_k + 0.5 * period)  # the tick's discrete events at t_k
        out.append(np.array(torque.Eval(context), copy=True))
    return np.asarray(out)


def record(name: str) -> dict:
    """A closed-loop run of case ``name`` and its replayed torques, as arrays to store."""
    scenario = scenario_of(name)
    log, *_, controller = simulate(scenario, progress=False)
    assert "error" not in log, log.get("error")
    times = np.asarray(log["time_s"])
    inputs = {port: np.asarray(log[log_key(port, STATION_LOG_UNITS.get(port, ""))])
              for port in input_names(controller)}
    torques = replay(scenario, times, inputs)
    arrays = {f"{name}/time_s": times, f"{name}/joint_torque_nm": torques}
    arrays.update({f"{name}/input/{port}": data for port, data in inputs.items()})
    return arrays


def load_trace(name: str) -> tuple[np.ndarray, dict, np.ndarray]:
    """(times s, inputs by port name, stored torques N m) of case ``name``."""
    with np.load(TRACE_PATH) as data:
        prefix = f"{name}/input/"
        inputs = {key[len(prefix):]: data[key] for key in data.files if key.startswith(prefix)}
        return data[f"{name}/time_s"], inputs, data[f"{name}/joint_torque_nm"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help=f"record every case into {TRACE_PATH}")
    if not parser.parse_args().write:
        parser.print_help()
        return 2
    arrays = {}
    for name in CASES:
        arrays.update(record(name))
        print(f"{name}: {arrays[f'{name}/joint_torque_nm'].shape[0]} ticks")
    TRACE_PATH.parent.mkdir(exist_ok=True)
    np.savez_compressed(TRACE_PATH, **arrays)
    print(f"wrote {TRACE_PATH} ({TRACE_PATH.stat().st_size / 1e3:.0f} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
