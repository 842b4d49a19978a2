"""The LCM controller's own log: what it received, computed and sent, one row per command.

On a robot there is no ground truth; this log is the record of a run. It has the layout of a
simulation's ``log.npz`` (`afc_drake.analysis.logs`, read by name with ``load_log``) and the
same key for every signal both have: the measurement ports of the station
(`simulation.station_log_ports`: ``joint_position_rad``, ``joint_velocity_radps``,
``motor_current_a``, the IMU's) and every output of the controller diagram
(`simulation.controller_log_ports`: ``commanded_torque_nm``, ``controller_*``), plus the LCM
station's ``command_current_a``, ``status_sequence_count``, ``status_utime_us`` and the
loop's ``command_sequence_count`` and ``tick_wall_time_s``. It has no ``ground_truth_*`` key
and no ``sole_contact_forces_n``.

Row ``i`` is the ``i``-th command sent: the measurements of the status it answers, the
controller's signals of the tick that computed it (after that tick's discrete updates), the
currents it carried, and ``time_s`` = the controller's time of that tick (status sequence minus
the first status's, times the controller period). A simulation's log row at ``t`` holds the
controller outputs of the tick before ``t`` (what drove the plant up to ``t``): in lock-step the
``controller_*`` rows here are those of the direct run one row later.

:class:`TickRecorder` records into arrays allocated before the run (grown only if a run sends
more commands than its duration has ticks), after the command has been published, so that
recording is not part of the receive-to-publish time.
"""

from pathlib import Path

import numpy as np

from afc_drake.analysis.plots import plot_run, robot_model
from afc_drake.scenario import robot_description
from afc_drake.simulation import controller_log_ports, station_log_ports, write_log

#: Columns of ``tick_wall_time_s``: wall time (s, ``time.perf_counter``, from the arrival of the
#: first status the controller used) at the status's arrival, the start of the tick, after the
#: decoder, after the controller's discrete updates, after its torque, and at the command's
#: publication. Consecutive differences are the phases of ``metrics.json`` (``bridge.PHASES``).
WALL_TIME_COLUMNS = ("status_arrival", "tick_start", "decoded", "updated", "computed", "published")

#: The LCM station's ports logged beside the measurements (their keys: `STATION_LOG_UNITS`).
LINK_PORTS = ("command_current", "status_sequence", "status_utime")

#: Layouts of the signals that are not ports (``save_log``'s ``extra_layouts``).
EXTRA_LAYOUTS = {
    "tick_wall_time_s": (list(WALL_TIME_COLUMNS), ["s"] * len(WALL_TIME_COLUMNS)),
    "command_sequence_count": (["command_sequence"], ["1"]),
}


def loop_log_ports(station_sys, controller) -> dict:
    """Log key -> output port of everything the controller's log records: the station's
    measurement and link ports (`station_log_ports`) and the controller's outputs."""
    ports = station_log_ports(station_sys)
    missing = [name for name in LINK_PORTS if not station_sys.HasOutputPort(name)]
    if missing:
        raise ValueError(f"the LCM station has no port {missing}")
    return {**ports, **controller_log_ports(controller)}


class TickRecorder:
    """One row per :meth:`record`: every port of ``ports`` (key -> output port of a subsystem
    of the diagram whose root context is ``root_context``), the time, the wall times and the
    command's sequence, into arrays of ``rows`` rows allocated here."""

    def __init__(self, root_context, ports: dict, rows: int):
        self._items = []
        for key, port in ports.items():
            context = port.get_system().GetMyContextFromRoot(root_context)
            self._items.append((key, port, context))
        self._widths = {key: port.size() for key, port, _ in self._items}
        self._widths.update({"tick_wall_time_s": len(WALL_TIME_COLUMNS), "command_sequence_count": 1})
        self.rows = 0
        self._allocate(max(int(rows), 1))

    def _allocate(self, capacity: int) -> None:
        old = getattr(self, "_arrays", None)
        self._arrays = {"time_s": np.empty(capacity)}
        self._arrays.update({key: np.empty((capacity, width)) for key, width in self._widths.items()})
        if old is not None:
            for key, array in old.items():
                self._arrays[key][: self.rows] = array[: self.rows]
        self._rows = [(port, context, self._arrays[key]) for key, port, context in self._items]
        self._time = self._arrays["time_s"]
        self._wall = self._arrays["tick_wall_time_s"]
        self._sequence = self._arrays["command_sequence_count"]
        self.capacity = capacity

    def record(self, time_s: float, wall_times_s, command_sequence: int) -> None:
        """Appends a row; a row is counted only once all of it is written."""
        if self.rows == self.capacity:
            self._allocate(2 * self.capacity)
        r = self.rows
        self._time[r] = time_s
        for port, context, array in self._rows:
            array[r] = port.Eval(context)
        self._wall[r] = wall_times_s
        self._sequence[r, 0] = command_sequence
        self.rows = r + 1

    def log(self) -> dict:
        """The rows recorded so far: key -> array (``time_s`` 1-D, the others ``(rows, columns)``)."""
        return {key: array[: self.rows].copy() for key, array in self._arrays.items()}


def write_controller_log(path, log: dict, robot) -> Path:
    """``log.npz`` of the controller's ``log`` for ``robot`` (joint names, a plant of the robot
    for the state's names: ``analysis.plots.robot_model``)."""
    return write_log(path, log, robot, extra_layouts=EXTRA_LAYOUTS)


def write_controller_run(loop, out, *, plots: bool = True, complete: bool = True, error: str | None = None) -> list[Path]:
    """Writes ``out/log.npz`` of the controller loop ``loop`` (an ``LcmControllerLoop``: what it
    has recorded, with ``complete`` and, if given, ``error``) and, with ``plots``, the figures a
    log without ground truth can have (`analysis.plots.plot_run`; none with fewer than two
    rows). Returns the files written; none when the loop did not log."""
    log = loop.log()
    if log is None:
        return []
    log["complete"] = bool(complete)
    if error:
        log["error"] = str(error)
    robot = robot_model(robot_description(loop.scenario))
    out = Path(out)
    files = [write_controller_log(out / "log.npz", log, robot)]
    if plots and len(log["time_s"]) >= 2:
        files += plot_run(loop.scenario, log, robot, out)
    return files
