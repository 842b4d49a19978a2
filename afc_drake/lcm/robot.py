"""The simulated robot speaking the robot's LCM protocol (``afc-lcm-robot``).

The friction-affected station of :mod:`afc_drake.plant.station` with ``command="current"``, wrapped
the way a robot's firmware would be::

    received command bytes --> CommandReceiver --> motor_current --> station --> measurements
      (this tick's, a list)     (validation,           ^                          |
                                 damping mode)  <------+---- joint_velocity <------+
    measurements --> StatusEncoder --> LcmPublisherSystem (afc_robot_status_t, once per tick)

Tick ``k`` (time ``k / controller.rate_hz``, the robot's interface rate): publish status ``k``
(sampled alongside the plant step at ``k``), collect the commands that arrived (lock-step: wait until the one answering ``k`` is in, or
``lcm.lockstep_timeout_s``), hand them to the receiver, simulate to tick ``k + 1``. The receiver
takes them in one plant step after the tick, as the direct simulation's controller output is
(so a lock-step run reproduces the direct run).

Safety: a command that is undecodable, names other joints, has other lengths or non-finite
currents is rejected and counted (``malformed``); one whose sequence does not increase is a
duplicate; one answering a status older than ``lcm.command_timeout_ticks`` is stale; currents
beyond the drive limits are clamped and counted. With no valid command for
``lcm.command_timeout_ticks`` ticks (also before the first one) the drives go damping-only:
``i = -damping * qdot / k_nom``, until a valid command for the current status arrives.

:func:`run_robot` writes the same ``metrics.json`` as a simulation run (``metrics.compute``),
plus an ``lcm`` section with the counters.
"""

import json
import logging
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem, TriggerType
from pydrake.systems.lcm import LcmPublisherSystem

from afc_drake.analysis import metrics as metrics_mod
from afc_drake.control.com_reference import ComReference
from afc_drake.controllers.balance import initial_com_relative_to_soles
from afc_drake.controllers.model import make_model_plant
from afc_drake.lcm.bridge import (
    COMMAND_ARRAYS,
    IMU_AXES,
    decode_joint_message,
    decode_or_none,
    make_lcm,
    make_status,
    robot_joint_names,
    tick_index,
)
from afc_drake.lcm.lcmtypes import afc_robot_command_t, afc_robot_status_t
from afc_drake.plant.station import initial_positions, make_simulated_station
from afc_drake.realtime import frozen_heap
from afc_drake.simulation import add_logger, add_station_loggers, write_log

_log = logging.getLogger(__name__)

# ------------------------------------------------------------------------------------------
# Pure functions.

#: Named entries of CommandReceiver's bookkeeping (state) and ``robot_interface`` output.
RECEIVER_FIELDS = (
    "last_command_sequence",  # -1 before the first accepted command
    "ticks_without_command",  # ticks since the last accepted command
    "damping",  # 1 in damping-only mode
    "accepted_count",
    "malformed_count",  # undecodable, wrong names, wrong lengths, non-finite
    "duplicate_count",  # sequence not greater than the last accepted one
    "stale_count",  # answers a status older than command_timeout_ticks (or a future one)
    "clamped_count",  # joint currents clamped to the drive limit
    "damping_tick_count",  # ticks spent in damping-only mode
    "damping_entered_s",  # time the last damping-only period began, -1 if none yet
)
_R = {name: i for i, name in enumerate(RECEIVER_FIELDS)}


def initial_receiver() -> np.ndarray:
    book = np.zeros(len(RECEIVER_FIELDS))
    book[_R["last_command_sequence"]] = -1
    book[_R["damping"]] = 1.0  # no command yet: the drives only damp
    book[_R["damping_entered_s"]] = 0.0
    return book


def damping_current(qdot, damping_nms_per_rad: float, torque_per_amp_nm, current_limit_a) -> np.ndarray:
    """Damping-only drive law: the current of joint torque ``-damping * qdot``, limited."""
    return np.clip(-damping_nms_per_rad * np.asarray(qdot) / torque_per_amp_nm, -current_limit_a, current_limit_a)


def receive_commands(book, held_current, messages, *, status_sequence: int, time_s: float, joint_names,
                     current_limit_a, timeout_ticks: int):
    """One robot tick of the command link.

    ``messages``: the command bytes received this tick, in arrival order. Each is validated
    (see the module docstring); the newest accepted one sets the held current (clamped).
    Returns (new book, new held current, list of event texts).
    """
    book = np.array(book, float)
    held = np.array(held_current, float)
    events = []
    accepted = False
    for data in messages:
        msg, problem = decode_joint_message(afc_robot_command_t, data, joint_names, COMMAND_ARRAYS)
        if problem is not None:
            book[_R["malformed_count"]] += 1
            events.append(f"rejected command: {problem}")
            continue
        if msg.sequence <= book[_R["last_command_sequence"]]:
            book[_R["duplicate_count"]] += 1
            events.append(f"rejected command {msg.sequence}: duplicate (last accepted "
                          f"{int(book[_R['last_command_sequence']])})")
            continue
        age = status_sequence - msg.status_sequence
        if not 0 <= age <= timeout_ticks:
            book[_R["stale_count"]] += 1
            events.append(f"rejected command {msg.sequence}: answers status {msg.status_sequence}, "
                          f"robot is at {status_sequence}")
            continue
        current = np.asarray(msg.motor_current_a, float)
        clamped = np.abs(current) > current_limit_a
        if clamped.any():
            book[_R["clamped_count"]] += int(clamped.sum())
            events.append(f"command {msg.sequence}: {int(clamped.sum())} current(s) clamped to the drive limit")
        held = np.clip(current, -current_limit_a, current_limit_a)
        book[_R["last_command_sequence"]] = msg.sequence
        book[_R["accepted_count"]] += 1
        accepted = True
    book[_R["ticks_without_command"]] = 0 if accepted else book[_R["ticks_without_command"]] + 1
    damping = book[_R["ticks_without_command"]] >= timeout_ticks
    if damping and not book[_R["damping"]]:
        book[_R["damping_entered_s"]] = time_s
        events.append(f"no valid command for {int(book[_R['ticks_without_command']])} ticks: damping only")
    elif not damping and book[_R["damping"]]:
        events.append("valid command: leaving damping-only mode")  # logged at INFO
    book[_R["damping"]] = 1.0 if damping else 0.0
    if damping:
        book[_R["damping_tick_count"]] += 1
    return book, held, events


# ------------------------------------------------------------------------------------------
# Systems.


class CommandReceiver(LeafSystem):
    """The robot's drive interface: received commands -> ``motor_current`` (n, A).

    Inputs ``received_commands`` (abstract list of bytes, the commands of this tick) and
    ``joint_velocity`` (n, rad/s, for the damping law). Once per tick, half a plant step after
    it (periodic unrestricted update at offset ``plant_step_s / 2``: the next plant step uses it),
    :func:`receive_commands` updates the held current and counters; a forced update does the
    same at once (the robot's start: the first command drives the first plant step).
    Outputs ``motor_current`` (n, A): the held current, or the damping law in damping-only
    mode; ``commanded_torque`` (n, N m): the held current times the nominal factors (what the
    controller asked for); ``robot_interface`` (``RECEIVER_FIELDS``).
    """

    def __init__(self, joint_names, torque_per_amp_nm, current_limit_a, *, period_s: float, plant_step_s: float,
                 timeout_ticks: int, damping_nms_per_rad: float):
        super().__init__()
        self._joints = tuple(joint_names)
        self._k = np.asarray(torque_per_amp_nm, float)
        self._i_max = np.asarray(current_limit_a, float)
        self._period, self._timeout, self._damping = float(period_s), int(timeout_ticks), float(damping_nms_per_rad)
        n = len(self._joints)
        self._messages = self.DeclareAbstractInputPort("received_commands", AbstractValue.Make([]))
        self._qdot = self.DeclareVectorInputPort("joint_velocity", n)
        self._held = self.DeclareDiscreteState(n)
        self._book = self.DeclareDiscreteState(initial_receiver())
        held_ticket = self.discrete_state_ticket(self._held)
        book_ticket = self.discrete_state_ticket(self._book)
        self.DeclareVectorOutputPort("motor_current", n, self._calc_current,
                                     prerequisites_of_calc={held_ticket, book_ticket, self._qdot.ticket()})
        self.DeclareVectorOutputPort(
            "commanded_torque", n,
            lambda c, o: o.SetFromVector(self._k * c.get_discrete_state(self._held).value()),
            prerequisites_of_calc={held_ticket},
        )
        self.DeclareStateOutputPort("robot_interface", self._book)
        # Half a plant step after the tick: before the next plant step whatever the rounding of
        # the two event clocks (at the same time, unrestricted updates would run first too).
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.5 * plant_step_s, self._tick)
        self.DeclareForcedUnrestrictedUpdateEvent(self._tick)

    def _calc_current(self, context, output) -> None:
        if context.get_discrete_state(self._book).value()[_R["damping"]]:
            output.SetFromVector(damping_current(self._qdot.Eval(context), self._damping, self._k, self._i_max))
        else:
            output.SetFromVector(context.get_discrete_state(self._held).value())

    def _tick(self, context, state) -> None:
        t = context.get_time()
        book, held, events = receive_commands(
            context.get_discrete_state(self._book).value(), context.get_discrete_state(self._held).value(),
            self._messages.Eval(context), status_sequence=tick_index(t, self._period), time_s=t,
            joint_names=self._joints, current_limit_a=self._i_max, timeout_ticks=self._timeout,
        )
        for event in events:
            level = logging.INFO if event.startswith("valid command") else logging.WARNING
            _log.log(level, "CommandReceiver t=%.3f s: %s", t, event)
        state.get_mutable_discrete_state(self._book).SetFromVector(book)
        state.get_mutable_discrete_state(self._held).SetFromVector(held)


class StatusEncoder(LeafSystem):
    """Station measurements -> ``robot_status`` (abstract ``afc_robot_status_t``).

    Inputs ``joint_position``, ``joint_velocity``, ``motor_current`` (n) and, with ``imu``,
    ``imu_angular_velocity``, ``imu_linear_acceleration`` (3; zeros without). They are sampled
    at each tick (periodic discrete update, and at initialization), alongside the tick's plant
    step, as a controller reading the station directly samples them. ``utime`` is the robot's
    time in microseconds, ``sequence`` its tick.
    """

    def __init__(self, joint_names, *, imu: bool, period_s: float):
        super().__init__()
        self._joints = tuple(joint_names)
        self._period = float(period_s)
        n = len(self._joints)
        names = ["joint_position", "joint_velocity", "motor_current"] + (
            ["imu_angular_velocity", "imu_linear_acceleration"] if imu else [])
        self._ports = [self.DeclareVectorInputPort(name, n if name.startswith(("joint", "motor")) else IMU_AXES)
                       for name in names]
        self._sample = self.DeclareDiscreteState(3 * n + 2 * IMU_AXES)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._take_sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._take_sample)
        self.DeclareAbstractOutputPort(
            "robot_status", lambda: AbstractValue.Make(afc_robot_status_t()), self._calc,
            prerequisites_of_calc={self.discrete_state_ticket(self._sample), self.time_ticket()},
        )

    def _take_sample(self, context, discrete_state) -> None:
        values = [port.Eval(context) for port in self._ports]
        discrete_state.set_value(self._sample, np.concatenate(values + [np.zeros(2 * IMU_AXES)] * (len(values) == 3)))

    def _calc(self, context, output) -> None:
        x = context.get_discrete_state(self._sample).value()
        n = len(self._joints)
        t = context.get_time()
        output.set_value(make_status(round(t * 1e6), tick_index(t, self._period), self._joints,
                                     x[:n], x[n:2 * n], x[2 * n:3 * n], x[3 * n:3 * n + 3], x[3 * n + 3:]))


def scenario_com_reference(scenario, period_s: float):
    """The CoM reference a ``balance`` controller of ``scenario`` tracks, as its own block builds
    it (scenario only: initial pose of the model, squat profile, controller period), for the
    robot's metrics; None for other controllers."""
    if scenario.controller.kind != "balance":
        return None

    plant = make_model_plant(scenario.plant.robot)
    q0 = initial_positions(plant, scenario, robot_joint_names(scenario.plant.robot))
    return ComReference(scenario.controller.reference, initial_com_m=initial_com_relative_to_soles(plant, q0),
                        sample_period_s=period_s)


# ------------------------------------------------------------------------------------------
# The robot process.


class LcmRobot:
    """The simulated robot on ``lcm``: one ``Simulator``, ticked by :meth:`publish_status`,
    :meth:`collect_commands` and :meth:`advance` (or all of it by :meth:`run`)."""

    def __init__(self, scenario, lcm):
        if scenario.lcm is None:
            raise ValueError("scenario has no 'lcm' section: the LCM robot needs one")
        self.scenario = scenario
        self.config = scenario.lcm
        self.lcm = lcm
        self.period_s = 1.0 / scenario.controller.rate_hz
        self.last_tick = tick_index(scenario.duration, self.period_s)
        builder = DiagramBuilder()
        self.station = make_simulated_station(scenario, command="current")
        station_sys = builder.AddNamedSystem("station", self.station.diagram)
        joints = self.station.joint_names
        imu = self.station.robot.floating
        receiver = builder.AddNamedSystem("command_receiver", CommandReceiver(
            joints, self.station.torque_per_amp_nm, self.station.actuator.current_limit_a,
            period_s=self.period_s, plant_step_s=scenario.plant.time_step_s,
            timeout_ticks=self.config.command_timeout_ticks, damping_nms_per_rad=self.config.damping_nms_per_rad,
        ))
        encoder = builder.AddNamedSystem("status_encoder", StatusEncoder(joints, imu=imu, period_s=self.period_s))
        self.publisher = builder.AddNamedSystem("status_publisher", LcmPublisherSystem.Make(
            self.config.status_channel, afc_robot_status_t, lcm, publish_triggers={TriggerType.kForced},
        ))
        builder.Connect(receiver.GetOutputPort("motor_current"), station_sys.GetInputPort("motor_current"))
        builder.Connect(station_sys.GetOutputPort("joint_velocity"), receiver.GetInputPort("joint_velocity"))
        for i in range(encoder.num_input_ports()):
            name = encoder.get_input_port(i).get_name()
            builder.Connect(station_sys.GetOutputPort(name), encoder.get_input_port(i))
        builder.Connect(encoder.get_output_port(), self.publisher.get_input_port())
        builder.ExportInput(receiver.GetInputPort("received_commands"), "received_commands")
        self.loggers = self._add_loggers(builder, station_sys, receiver)
        self.diagram = builder.Build()
        self.diagram.set_name(f"lcm_robot_{scenario.name}")
        self.receiver = receiver
        self.simulator = Simulator(self.diagram)
        self._commands_port = self.diagram.GetInputPort("received_commands")
        self._commands_port.FixValue(self.simulator.get_mutable_context(), AbstractValue.Make([]))
        self._inbox = []
        lcm.Subscribe(self.config.command_channel, self._receive)
        self.tick = 0
        self.round_trip_s = []
        #: Lock-step ticks that went on without the command (after lcm.lockstep_timeout_s).
        self.lockstep_timeouts = 0
        self._status_wall = None
        self.simulator.Initialize()

    def _add_loggers(self, builder, station_sys, receiver) -> dict:
        """The log of a simulation run (simulate.STATION_LOG_UNITS keys), with the commanded
        torque as the robot received it and, for ``balance``, the scenario's CoM reference."""
        period = self.scenario.logging.period_s
        loggers = add_station_loggers(builder, station_sys, self.station, period)
        add_logger(builder, loggers, receiver.GetOutputPort("commanded_torque"), "commanded_torque_nm", period)
        add_logger(builder, loggers, receiver.GetOutputPort("robot_interface"), "robot_interface_si", period)
        reference = scenario_com_reference(self.scenario, self.period_s)
        if reference is not None:
            builder.AddNamedSystem("scenario_com_reference", reference)
            add_logger(builder, loggers, reference.get_output_port(), "controller_com_reference_si", period)
        return loggers

    # One tick, in three steps.

    def publish_status(self, *, resend: bool = False) -> None:
        """Publishes the status of the current tick (again, with ``resend``)."""
        if not resend:  # round trips are timed from the start of the tick's status
            self._status_wall = time.perf_counter()
        self.publisher.ForcedPublish(self.publisher.GetMyContextFromRoot(self.simulator.get_context()))

    def _receive(self, data: bytes) -> None:
        self._inbox.append((data, time.perf_counter()))

    def _answer_time(self):
        """Wall time the first command answering the current status arrived, or None."""
        for data, wall in self._inbox:
            msg = decode_or_none(afc_robot_command_t, data)
            if msg is not None and msg.status_sequence >= self.tick:
                return wall
        return None

    def collect_commands(self, *, wait_s: float = 0.0) -> list:
        """The commands received since the last tick; waits up to ``wait_s`` (re-sending the
        status every ``lcm.resend_period_s``) for one that answers the current status."""
        self.lcm.HandleSubscriptions(0)
        deadline = time.monotonic() + wait_s
        next_resend = time.monotonic() + self.config.resend_period_s
        while self._answer_time() is None and time.monotonic() < deadline:
            self.lcm.HandleSubscriptions(2)
            if time.monotonic() >= next_resend:
                self.publish_status(resend=True)
                next_resend += self.config.resend_period_s
        answered = self._answer_time()
        if answered is None and wait_s > 0:
            self.lockstep_timeouts += 1
        if answered is not None and self._status_wall is not None:
            self.round_trip_s.append(answered - self._status_wall)
        messages, self._inbox[:] = [data for data, _ in self._inbox], []
        return messages

    def advance(self, messages) -> None:
        """Hands this tick's commands to the receiver and simulates to the next tick.

        At tick 0 the receiver takes them in at once, so that the first command drives the
        first plant step (the robot waits for it, as the direct simulation's controller is
        initialized from the first measurements).
        """
        context = self.simulator.get_mutable_context()
        if self.tick == 0 and messages:
            self._commands_port.FixValue(context, AbstractValue.Make(list(messages)))
            self.receiver.ExecuteForcedEvents(self.receiver.GetMyMutableContextFromRoot(context), publish=False)
            messages = []
        self._commands_port.FixValue(context, AbstractValue.Make(list(messages)))
        self.tick += 1
        self.simulator.AdvanceTo(self.tick * self.period_s)
        self.simulator.AdvancePendingEvents()  # the tick's plant step; the status is sampled

    def interface(self) -> dict:
        context = self.receiver.GetMyContextFromRoot(self.simulator.get_context())
        values = self.receiver.GetOutputPort("robot_interface").Eval(context)
        return {name: (float(v) if name == "damping_entered_s" else int(v)) for name, v in zip(RECEIVER_FIELDS, values)}

    def run(self) -> float:
        """Runs the scenario to its duration; returns the wall time (s)."""
        wall_start = time.perf_counter()
        first = True
        while True:
            self.publish_status()
            if self.tick >= self.last_tick:
                break
            if self.config.lockstep:
                damping = self.interface()["damping"] and not first
                wait = self.config.startup_timeout_s if first else (0.0 if damping else self.config.lockstep_timeout_s)
            else:
                wait = 0.0
            messages = self.collect_commands(wait_s=wait)
            first = first and not messages
            if not self.config.lockstep:
                delay = wall_start + (self.tick + 1) * self.period_s - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            self.advance(messages)
        return time.perf_counter() - wall_start

    def log(self) -> dict:
        context = self.simulator.get_context()
        log = {"time_s": None}
        for key, sink in self.loggers.items():
            data = sink.FindLog(context)
            if log["time_s"] is None:
                log["time_s"] = data.sample_times().copy()
            log[key] = data.data().T.copy()
        log["sim_end_time_s"] = context.get_time()
        return log

    def metrics(self, log: dict, wall_s: float) -> dict:
        """``metrics.compute`` of the run (controller tick times from an off-line replay of the
        scenario's controller on the logged measurements, as for a simulation run), plus ``lcm``."""
        m = metrics_mod.compute(self.scenario, log, wall_s, self.station)
        rt = np.asarray(self.round_trip_s) * 1e3
        m["lcm"] = {
            "url": self.config.url,
            "lockstep": self.config.lockstep,
            "ticks": self.tick,
            "lockstep_timeouts": self.lockstep_timeouts,
            **self.interface(),
            "round_trip_p50_ms": float(np.percentile(rt, 50)) if rt.size else None,
            "round_trip_p99_ms": float(np.percentile(rt, 99)) if rt.size else None,
        }
        return m


def run_robot(scenario, out_dir, lcm=None) -> dict:
    """Runs the LCM robot of ``scenario``; writes ``metrics.json``, ``scenario.json``, ``log.npz``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    robot = LcmRobot(scenario, lcm if lcm is not None else make_lcm(scenario.lcm))
    with frozen_heap():
        wall = robot.run()
    log = robot.log()
    metrics = robot.metrics(log, wall)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    (out / "scenario.json").write_text(json.dumps(asdict(scenario), indent=2) + "\n")
    interface = (list(RECEIVER_FIELDS), ["s" if f.endswith("_s") else "1" for f in RECEIVER_FIELDS])
    write_log(out / "log.npz", log, robot.station, extra_layouts={"robot_interface_si": interface})
    return metrics
