"""Run one scenario: station + controller + loggers, simulate, write metrics, log and plots.

:func:`run` reads top to bottom as the diagram it builds (Drake's hardware_sim style):
station, controller, wiring by port name, loggers, simulator, outputs.
"""

import json
import logging
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from afc_drake.analysis import metrics as metrics_mod
from afc_drake.analysis import plots as plots_mod
from afc_drake.analysis.logs import STATION_LOG_UNITS, log_key
from afc_drake.controllers.build import build_controller, connect_by_name
from afc_drake.plant.contact_summary import ContactSummary
from afc_drake.plant.station import make_simulated_station
from afc_drake.realtime import frozen_heap
from afc_drake.scenario import Scenario

_log = logging.getLogger(__name__)

def add_logger(builder, loggers: dict, port, key: str, period_s: float) -> None:
    """Logs vector ``port`` every ``period_s`` under ``key`` (a VectorLogSink in ``loggers``)."""
    sink = builder.AddNamedSystem(f"log_{key}", VectorLogSink(port.size(), period_s))
    builder.Connect(port, sink.get_input_port())
    loggers[key] = sink


def add_station_loggers(builder, station_sys, station, period_s: float) -> dict:
    """Loggers of a station's signals (``STATION_LOG_UNITS``; for the humanoid also the sole
    contact forces from the ground-truth contact results). Returns key -> VectorLogSink."""
    loggers = {}
    for name, unit in STATION_LOG_UNITS.items():
        if station_sys.HasOutputPort(name):
            add_logger(builder, loggers, station_sys.GetOutputPort(name), log_key(name, unit), period_s)
    if station.robot.floating:
        summary = builder.AddNamedSystem("contact_summary", ContactSummary(station.plant))
        builder.Connect(station_sys.GetOutputPort("ground_truth_contact_results"), summary.get_input_port())
        add_logger(builder, loggers, summary.get_output_port(), log_key("sole_contact_forces", "n"), period_s)
    return loggers


def build_diagram(scenario: Scenario, *, meshcat=None, with_loggers: bool = True):
    """The closed loop of ``scenario``: returns (diagram, station, controller, loggers).

    ``with_loggers=False`` leaves the loggers out (``loggers`` is then empty): the control loop
    alone, for timing it (`scripts/benchmark_controller.py`)."""
    builder = DiagramBuilder()
    station = make_simulated_station(scenario, meshcat=meshcat)
    station_sys = builder.AddNamedSystem("station", station.diagram)
    controller = builder.AddNamedSystem("controller", build_controller(scenario))
    connect_by_name(builder, station_sys, controller)

    loggers = {}
    if with_loggers:
        loggers = add_station_loggers(builder, station_sys, station, scenario.logging.period_s)
        for i in range(controller.num_output_ports()):
            port = controller.get_output_port(i)
            key = "commanded_torque_nm" if port.get_name() == "joint_torque" else f"controller_{port.get_name()}"
            add_logger(builder, loggers, port, key, scenario.logging.period_s)
    diagram = builder.Build()
    diagram.set_name(f"scenario_{scenario.name}")
    return diagram, station, controller, loggers


def simulate(scenario: Scenario, *, meshcat=None, progress: bool = True):
    """Builds and simulates ``scenario``. Returns (log dict, wall time s, diagram, station, controller).

    Stops early if the simulation throws (e.g. a fall that makes the contact solver fail); the
    log then ends there and the error is recorded under ``"error"``.
    """
    diagram, station, controller, loggers = build_diagram(scenario, meshcat=meshcat)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    error = None
    if meshcat is not None:
        meshcat.StartRecording()
    simulator.Initialize()
    wall_start = time.perf_counter()
    chunks = max(1, int(np.ceil(scenario.duration / 0.1)))
    bar = None
    if progress:
        from tqdm import tqdm  # noqa: PLC0415

        bar = tqdm(total=scenario.duration, unit="sim s", desc=scenario.name, bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s [{elapsed}<{remaining}]")
    try:
        with frozen_heap():
            for k in range(1, chunks + 1):
                t = min(scenario.duration, k * scenario.duration / chunks)
                simulator.AdvanceTo(t)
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
    return log, wall, diagram, station, controller


def run(scenario: Scenario, out_dir, *, meshcat=None, progress: bool = True, plots: bool = True) -> dict:
    """Simulates ``scenario`` and writes ``metrics.json``, ``log.npz`` and plots to ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    log, wall, diagram, station, _ = simulate(scenario, meshcat=meshcat, progress=progress)
    metrics = metrics_mod.compute(scenario, log, wall, station)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    (out / "scenario.json").write_text(json.dumps(asdict(scenario), indent=2) + "\n")
    np.savez_compressed(out / "log.npz", **{k: np.asarray(v) for k, v in log.items() if v is not None})
    (out / "diagram.dot").write_text(diagram.GetGraphvizString(max_depth=2))
    if meshcat is not None:
        (out / "replay.html").write_text(meshcat.StaticHtml())
    baseline = None
    mode = scenario.logging.baseline_compensator
    if mode and mode != scenario.controller.compensator:
        # The same scenario without (or with another) compensation, for the comparison plots.
        base = replace(scenario, controller=replace(scenario.controller, compensator=mode))
        baseline, base_wall, _, base_station, _ = simulate(base, progress=progress)
        base_metrics = metrics_mod.compute(base, baseline, base_wall, base_station)
        (out / "baseline_metrics.json").write_text(json.dumps(base_metrics, indent=2) + "\n")
    if plots:
        plots_mod.plot_run(scenario, log, station, out, baseline=baseline)
    return metrics
