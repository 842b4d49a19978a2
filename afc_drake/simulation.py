"""Run one scenario: station + controller + loggers, simulate, write metrics, log and plots.

:func:`run` reads top to bottom as the diagram it builds (Drake's hardware_sim style):
station, controller, wiring by port name, loggers, simulator, outputs.

Ctrl-C (SIGINT) during :func:`simulate` stops the simulation at the next plant step: the log
then ends there and says ``complete: False``, and :func:`run` writes everything from what was
simulated (``metrics.json`` with ``"complete": false``). A second Ctrl-C interrupts at once.
"""

import json
import logging
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import VectorLogSink

from afc_drake import jit
from afc_drake.analysis import metrics as metrics_mod
from afc_drake.analysis import plots as plots_mod
from afc_drake.analysis.logs import STATION_LOG_UNITS, controller_log_key, log_key, save_log
from afc_drake.controllers.build import build_controller, connect_by_name
from afc_drake.controllers.gains import derived_gains, resolve_gains, scenario_facts
from afc_drake.estimation.ekf_layout import ERROR_NAMES
from afc_drake.plant.contact_summary import ContactSummary
from afc_drake.plant.station import make_simulated_station
from afc_drake.realtime import frozen_heap
from afc_drake.scenario import Scenario

_log = logging.getLogger(__name__)


#: The controller kinds whose gains `afc_drake.controllers.gains.resolve_gains` derives.
GAIN_CONTROLLERS = ("balance", "arm_task_space")


def add_logger(builder, loggers: dict, port, key: str, period_s: float) -> None:
    """Logs vector ``port`` every ``period_s`` under ``key`` (a VectorLogSink in ``loggers``)."""
    sink = builder.AddNamedSystem(f"log_{key}", VectorLogSink(port.size(), period_s))
    builder.Connect(port, sink.get_input_port())
    loggers[key] = sink


def station_log_ports(station_sys) -> dict:
    """Log key -> output port of every signal of ``STATION_LOG_UNITS`` that the station
    (simulated or LCM) has, in that order: the log of every run and of the LCM controller."""
    return {log_key(name, unit): station_sys.GetOutputPort(name)
            for name, unit in STATION_LOG_UNITS.items() if station_sys.HasOutputPort(name)}


def controller_log_ports(controller) -> dict:
    """Log key -> output port of every output of the controller diagram (``controller_log_key``)."""
    ports = (controller.get_output_port(i) for i in range(controller.num_output_ports()))
    return {controller_log_key(port.get_name()): port for port in ports}


def add_station_loggers(builder, station_sys, station, period_s: float) -> dict:
    """Loggers of a station's signals (`station_log_ports`; for the humanoid also the sole
    contact forces from the ground-truth contact results, unless the station exports them as
    ``sole_contact_forces`` itself). Returns key -> VectorLogSink."""
    loggers = {}
    for key, port in station_log_ports(station_sys).items():
        add_logger(builder, loggers, port, key, period_s)
    if station.robot.floating and not station_sys.HasOutputPort("sole_contact_forces"):
        summary = builder.AddNamedSystem("contact_summary", ContactSummary(station.plant, station.robot.description))
        builder.Connect(station_sys.GetOutputPort("ground_truth_contact_results"), summary.get_input_port())
        add_logger(builder, loggers, summary.get_output_port(), log_key("sole_contact_forces", "n"), period_s)
    return loggers


def write_log(path, log: dict, station, **extra) -> Path:
    """``log.npz`` of a run on ``station``, with every signal's column names and units
    (`afc_drake.analysis.logs`)."""
    return save_log(path, log, joint_names=station.joint_names,
                    state_names=station.plant.GetStateNames(False), error_state_names=ERROR_NAMES, **extra)


class Interruption:
    """Ctrl-C as a request: while active, SIGINT sets :attr:`requested` (and the simulator's
    monitor stops at the next step) instead of raising inside Drake's C++ loop. A second SIGINT
    raises KeyboardInterrupt as usual. Outside the main thread it does nothing."""

    def __init__(self):
        self.requested = False

    def _handler(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    @contextmanager
    def active(self):
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        previous = signal.signal(signal.SIGINT, self._handler)
        try:
            yield self
        finally:
            signal.signal(signal.SIGINT, previous)


def make_station(scenario: Scenario, **kwargs):
    """The friction-affected plant of ``scenario`` (`make_simulated_station` of its ``plant:``,
    its noise seed and its controller's period); ``kwargs``: ``command``, ``meshcat``."""
    return make_simulated_station(scenario.plant, random_seed=scenario.random_seed,
                                  tick_period_s=1.0 / scenario.controller.rate_hz, **kwargs)


def build_diagram(scenario: Scenario, *, meshcat=None, with_loggers: bool = True):
    """The closed loop of ``scenario``: returns (diagram, station, controller, loggers).

    ``with_loggers=False`` leaves the loggers out (``loggers`` is then empty): the control loop
    alone, for timing it (`scripts/benchmark_controller.py`)."""
    jit.announce_compilation()
    builder = DiagramBuilder()
    station = make_station(scenario, meshcat=meshcat)
    station_sys = builder.AddNamedSystem("station", station.diagram)
    controller = builder.AddNamedSystem("controller", build_controller(scenario))
    connect_by_name(builder, station_sys, controller)

    loggers = {}
    if with_loggers:
        loggers = add_station_loggers(builder, station_sys, station, scenario.logging.period_s)
        for key, port in controller_log_ports(controller).items():
            add_logger(builder, loggers, port, key, scenario.logging.period_s)
    diagram = builder.Build()
    diagram.set_name(f"scenario_{scenario.name}")
    return diagram, station, controller, loggers


def simulate(scenario: Scenario, *, meshcat=None, progress: bool = True):
    """Builds and simulates ``scenario``. Returns (log dict, wall time s, diagram, station, controller).

    Stops early if the simulation throws (e.g. a fall that makes the contact solver fail); the
    log then ends there and the error is recorded under ``"error"``. Ctrl-C stops it at the next
    plant step (see the module docstring); the log then has ``"complete": False``.
    """
    diagram, station, controller, loggers = build_diagram(scenario, meshcat=meshcat)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    interruption = Interruption()
    # The monitor runs after every step: on Ctrl-C it ends AdvanceTo at once (within a plant
    # step, 1 ms of simulated time), with the context and the loggers as they are.
    simulator.set_monitor(lambda _: EventStatus.ReachedTermination(None, "Ctrl-C")
                          if interruption.requested else EventStatus.DidNothing())
    error = None
    if meshcat is not None:
        meshcat.StartRecording()
    simulator.Initialize()
    _log.info("simulating %s: %.1f s, compensator %s (Ctrl-C stops and keeps what was simulated)",
              scenario.name, scenario.duration, scenario.controller.compensator)
    wall_start = time.perf_counter()
    chunks = max(1, int(np.ceil(scenario.duration / 0.1)))
    bar = None
    if progress:
        from tqdm import tqdm  # noqa: PLC0415

        bar = tqdm(total=scenario.duration, unit="sim s", desc=scenario.name, bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s [{elapsed}<{remaining}]")
    try:
        with frozen_heap(), interruption.active():
            for k in range(1, chunks + 1):
                t = min(scenario.duration, k * scenario.duration / chunks)
                simulator.AdvanceTo(t)
                if interruption.requested:
                    break
                if bar is not None:
                    bar.update(t - bar.n)
    except RuntimeError as e:
        error = str(e)
        _log.error("simulation stopped at t=%.3f s: %s", context.get_time(), e)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - wall_start
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
    log = {"time_s": None}
    for key, sink in loggers.items():
        data = sink.FindLog(context)
        if log["time_s"] is None:
            log["time_s"] = data.sample_times().copy()
        log[key] = data.data().T.copy()
    if error is not None:
        log["error"] = error
    log["sim_end_time_s"] = context.get_time()
    log["complete"] = not interruption.requested
    return log, wall, diagram, station, controller


def run(scenario: Scenario, out_dir, *, meshcat=None, progress: bool = True, plots: bool = True,
        written: list | None = None) -> dict:
    """Simulates ``scenario`` and writes ``metrics.json``, ``scenario.json``, ``log.npz``,
    ``diagram.dot``, plots and (with ``meshcat``) ``replay.html`` to ``out_dir``.

    With ``logging.baseline_compensator`` the scenario is run a second time with that mode and
    ``baseline_metrics.json`` and ``fig5.png`` are written too. Returns the metrics; after
    Ctrl-C they say ``"complete": False`` and hold what was simulated (the baseline run is then
    skipped, or left out of the outputs if it was the one interrupted). ``written``, if given,
    gets the path of every file written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = written if written is not None else []

    def write_text(name, text):
        (out / name).write_text(text)
        if out / name not in files:
            files.append(out / name)

    log, wall, diagram, station, _ = simulate(scenario, meshcat=meshcat, progress=progress)
    metrics = metrics_mod.compute(scenario, log, wall, station)
    as_run = scenario
    if scenario.controller.kind in GAIN_CONTROLLERS:
        # The numbers the controller used for the gains it derived from the robot (and the robot
        # facts they came from); scenario.json holds them as the scenario was run.
        facts = scenario_facts(scenario)
        metrics["derived_gains"] = derived_gains(scenario, facts)
        as_run = resolve_gains(scenario, facts)
    write_text("metrics.json", json.dumps(metrics, indent=2) + "\n")
    write_text("scenario.json", json.dumps(asdict(as_run), indent=2) + "\n")
    files.append(write_log(out / "log.npz", log, station))
    write_text("diagram.dot", diagram.GetGraphvizString(max_depth=2))
    if meshcat is not None:
        write_text("replay.html", meshcat.StaticHtml())
    baseline = None
    mode = scenario.logging.baseline_compensator
    if metrics["complete"] and mode and mode != scenario.controller.compensator:
        # The same scenario without (or with another) compensation, for the comparison plots.
        base = replace(scenario, controller=replace(scenario.controller, compensator=mode))
        baseline, base_wall, _, base_station, _ = simulate(base, progress=progress)
        if baseline["complete"]:
            base_metrics = metrics_mod.compute(base, baseline, base_wall, base_station)
            write_text("baseline_metrics.json", json.dumps(base_metrics, indent=2) + "\n")
        else:
            _log.warning("the baseline run (compensator %s) was interrupted at t = %.2f s: no "
                         "baseline_metrics.json or fig5.png", mode, baseline["sim_end_time_s"])
            metrics["complete"] = False
            metrics["baseline_interrupted_at_s"] = float(baseline["sim_end_time_s"])
            write_text("metrics.json", json.dumps(metrics, indent=2) + "\n")
            baseline = None
    if plots:
        files.extend(plots_mod.plot_run(scenario, log, station, out, baseline=baseline))
    return metrics
