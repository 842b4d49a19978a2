"""The controller's tick time, measured by replaying a run's logged measurements into a fresh
controller diagram (the controller alone, without the plant)."""

import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem

from afc_drake.analysis.logs import STATION_LOG_UNITS, log_key
from afc_drake.controllers.build import build_controller
from afc_drake.realtime import frozen_heap


class LogPlayback(LeafSystem):
    """Plays logged signals back: one vector output per signal, the last sample at or before t."""

    def __init__(self, times, signals: dict):
        super().__init__()
        self._times = np.asarray(times)
        for name, data in signals.items():
            data = np.asarray(data)
            self.DeclareVectorOutputPort(
                name, data.shape[1],
                lambda context, output, data=data: output.SetFromVector(data[self._index(context.get_time())]),
                prerequisites_of_calc={self.time_ticket()},
            )

    def _index(self, t: float) -> int:
        return int(np.clip(np.searchsorted(self._times, t + 1e-9, side="right") - 1, 0, len(self._times) - 1))


def time_controller_ticks(scenario, log, max_ticks: int = 200) -> list[float]:
    """Wall time (s) of each controller tick, replayed on the run's logged measurements.

    A fresh controller diagram (``build_controller(scenario)``) is driven by :class:`LogPlayback`
    in its own Simulator for up to ``max_ticks`` controller periods; one tick is everything the
    simulator does from one controller event to the next (the discrete updates of the EKF, the
    holds, the compensator) plus the evaluation of ``joint_torque``. Replaying outside the closed
    loop times the controller alone, not the plant. The first tick (initialization) is dropped.
    """
    controller = build_controller(scenario)
    signals = {}
    for i in range(controller.num_input_ports()):
        name = controller.get_input_port(i).get_name()
        key = log_key(name, STATION_LOG_UNITS.get(name, ""))
        if key not in log:
            return []
        signals[name] = log[key]
    times = np.asarray(log["time_s"])
    builder = DiagramBuilder()
    playback = builder.AddSystem(LogPlayback(times, signals))
    controller = builder.AddSystem(controller)
    for name in signals:
        builder.Connect(playback.GetOutputPort(name), controller.GetInputPort(name))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    controller_context = controller.GetMyContextFromRoot(context)
    output = controller.GetOutputPort("joint_torque")
    stamps = []

    def monitor(root_context):
        output.Eval(controller_context)
        stamps.append(time.perf_counter())
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    simulator.Initialize()
    period = 1.0 / scenario.controller.rate_hz
    with frozen_heap():  # as in the loop it replays (simulate, the LCM bridge)
        simulator.AdvanceTo(min(times[-1], (max_ticks + 1) * period))
    return list(np.diff(stamps)[1:])
