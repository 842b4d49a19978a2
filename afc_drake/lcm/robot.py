"""The simulated robot speaking the robot's LCM protocol (``afc-lcm-robot``).

The friction-affected station of :mod:`afc_drake.plant.station` with ``command="current"``, wrapped
the way a robot's firmware would be::

    received command bytes --> CommandReceiver --> motor_current --> station --> measurements
      (this tick's, a list)     (rules, session,       ^                          |
                                 damping mode)  <------+---- joint_velocity <------+
    measurements, robot_interface --> StatusEncoder --> robot_status (afc_robot_status_t)

Tick ``k`` (time ``k / controller.rate_hz``, the robot's interface rate): publish status ``k``
(sampled alongside the plant step at ``k``), take the commands that have arrived, hand them to
the receiver, simulate to tick ``k + 1``. The receiver takes them in half a plant step after the
tick, so that they drive the tick's plant steps after the first, as the direct simulation's
controller output does. In lock-step (``lcm.lockstep: true``) the robot first waits for the
command answering status ``k``, and a run repeats the direct run; in real time it keeps its wall
clock and takes what has arrived (the command answering status ``k - 1``, computed while it
simulated tick ``k - 1``).

The rules a command must pass (robot instance, session, staleness, echo of the status,
plausibility, sequence) and the damping mode's drive law are in :mod:`afc_drake.lcm.robot_rules`.
Every status carries the robot's name (its description's) and its instance id
(``lcm.robot_instance_id``, or one drawn at random when the robot starts).

:func:`run_robot` writes the same ``metrics.json`` as a simulation run (``metrics.compute``),
plus an ``lcm`` section with the counters and the link's timing.
"""

import copy
import json
import logging
import secrets
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from afc_drake.analysis import metrics as metrics_mod
from afc_drake.balance.com_reference import ComReference
from afc_drake.controllers.balance import initial_com_relative_to_soles
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.lcm.lcmtypes import afc_robot_status_t
from afc_drake.lcm.protocol import (
    IMU_AXES,
    SESSION_ID_LIMIT,
    answered_status,
    make_status,
    parse_command,
    tick_index,
)
from afc_drake.lcm.robot_rules import (
    RECEIVER_FIELDS,
    RECEIVER_INDEX,
    REJECTION_REASONS,
    damping_current,
    initial_receiver,
    receive_commands,
    received_total,
    simulated_utime,
)
from afc_drake.lcm.transport import make_transport
from afc_drake.plant.station import initial_positions
from afc_drake.realtime import frozen_heap, percentiles_ms
from afc_drake.scenario import robot_description
from afc_drake.simulation import add_logger, add_station_loggers, make_station, write_log

_log = logging.getLogger(__name__)

# ------------------------------------------------------------------------------------------
# Systems.


class CommandReceiver(LeafSystem):
    """The robot's drive interface: received commands -> ``motor_current`` (n, A).

    Inputs ``received_commands`` (abstract list of bytes, the commands of this tick),
    ``joint_position`` (n, rad) and ``joint_velocity`` (n, rad/s), for the damping mode's law,
    which holds the joint positions of the moment the mode began (at the start: the initial
    ones) with ``hold_stiffness_nm_per_rad`` and damps with ``damping_nms_per_rad``. Once per tick, half a plant step after
    it (periodic unrestricted update at offset ``plant_step_s / 2``: the next plant step uses it),
    :func:`receive_commands` updates the held current and counters; a forced update does the
    same at once (the robot's start: the first command drives the first plant step), and the
    periodic update of that tick then leaves it be: a tick's commands are taken in once.
    Outputs ``motor_current`` (n, A): the held current, or the damping mode's law; ``commanded_torque`` (n, N m): the held current times the nominal factors (what the
    controller asked for); ``robot_interface`` (``RECEIVER_FIELDS``).

    Rejections are counted, and each reason is logged the first time it occurs (a robot's
    control loop must not log per message); mode changes are logged each time.
    """

    def __init__(self, joint_names, torque_per_amp_nm, current_limit_a, *, period_s: float, plant_step_s: float,
                 timeout_ticks: int, damping_nms_per_rad: float, implausible_factor: float,
                 hold_stiffness_nm_per_rad: float = 0.0, takeover_ticks: int = 0, robot_instance_id: int = 1):
        super().__init__()
        self._instance = int(robot_instance_id)
        self._joints = tuple(joint_names)
        self._k = np.asarray(torque_per_amp_nm, float)
        self._i_max = np.asarray(current_limit_a, float)
        self._period, self._timeout, self._damping = float(period_s), int(timeout_ticks), float(damping_nms_per_rad)
        self._implausible = float(implausible_factor)
        self._takeover = int(takeover_ticks)
        self._stiffness = float(hold_stiffness_nm_per_rad)
        self._logged = set()
        n = len(self._joints)
        self._messages = self.DeclareAbstractInputPort("received_commands", AbstractValue.Make([]))
        self._q = self.DeclareVectorInputPort("joint_position", n)
        self._qdot = self.DeclareVectorInputPort("joint_velocity", n)
        self._held = self.DeclareDiscreteState(n)
        self._hold = self.DeclareDiscreteState(n)  # joint positions the damping mode holds
        self._book = self.DeclareDiscreteState(initial_receiver(self._timeout))
        # The tick whose commands were taken in last: the start's forced update takes tick 0's,
        # and the periodic update of the same tick must not count it again as a silent tick.
        self._taken_tick = self.DeclareDiscreteState([-1.0])
        held_ticket = self.discrete_state_ticket(self._held)
        book_ticket = self.discrete_state_ticket(self._book)
        self.DeclareVectorOutputPort("motor_current", n, self._calc_current, prerequisites_of_calc={
            held_ticket, book_ticket, self.discrete_state_ticket(self._hold), self._q.ticket(), self._qdot.ticket()})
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
        self.DeclareInitializationDiscreteUpdateEvent(self._hold_initial_pose)

    def _hold_initial_pose(self, context, discrete_state) -> None:
        discrete_state.set_value(self._hold, self._q.Eval(context))

    def _calc_current(self, context, output) -> None:
        if context.get_discrete_state(self._book).value()[RECEIVER_INDEX["damping"]]:
            error = self._q.Eval(context) - context.get_discrete_state(self._hold).value()
            output.SetFromVector(damping_current(self._qdot.Eval(context), self._damping, self._k, self._i_max,
                                                 stiffness_nm_per_rad=self._stiffness, position_error_rad=error))
        else:
            output.SetFromVector(context.get_discrete_state(self._held).value())

    def utime_of(self, sequence: int) -> int:
        return simulated_utime(sequence, self._period)

    def _tick(self, context, state) -> None:
        t = context.get_time()
        tick = tick_index(t, self._period)
        if tick == context.get_discrete_state(self._taken_tick).value()[0]:
            return  # once per tick (the robot's start ran the forced update for tick 0)
        state.get_mutable_discrete_state(self._taken_tick).SetFromVector([tick])
        book, held, events = receive_commands(
            context.get_discrete_state(self._book).value(), context.get_discrete_state(self._held).value(),
            self._messages.Eval(context), robot_instance_id=self._instance, status_sequence=tick,
            utime_of=self.utime_of,
            time_s=t, joint_names=self._joints, current_limit_a=self._i_max,
            implausible_factor=self._implausible, timeout_ticks=self._timeout, takeover_ticks=self._takeover,
        )
        for kind, text in events:
            if kind == "damping":  # hold where the robot is now
                state.get_mutable_discrete_state(self._hold).SetFromVector(self._q.Eval(context))
            if kind in ("bound", "damping", "active"):
                _log.log(logging.WARNING if kind == "damping" else logging.INFO, "robot t=%.3f s: %s", t, text)
            elif kind not in self._logged:
                self._logged.add(kind)
                what = "currents clamped" if kind == "clamped" else f"{kind} command rejected"
                _log.warning("robot t=%.3f s: %s: %s (further ones are counted, not logged)", t, what, text)
        state.get_mutable_discrete_state(self._book).SetFromVector(book)
        state.get_mutable_discrete_state(self._held).SetFromVector(held)


class StatusEncoder(LeafSystem):
    """Station measurements -> ``robot_status`` (abstract ``afc_robot_status_t``).

    Inputs ``joint_position``, ``joint_velocity``, ``motor_current`` (n) and, with ``imu``,
    ``imu_angular_velocity``, ``imu_linear_acceleration`` (3; zeros without). They are sampled
    at each tick ``t_k`` (periodic discrete update, and at initialization), as a controller
    reading the station directly samples them: the state at ``t_k``, the accelerometer's reading
    for the plant step that ended at ``t_k``, and the current set-point that drives the step from
    ``t_k`` (``docs/protocol.md``). ``robot_name`` and
    ``robot_instance_id`` are the robot's; ``utime`` is its time in microseconds, ``sequence`` its
    tick; ``bound_session_id`` and ``damping`` come from the input ``robot_interface`` (the
    receiver's state when the status is sent).
    """

    def __init__(self, joint_names, *, imu: bool, period_s: float, robot_name: str = "", robot_instance_id: int = 1):
        super().__init__()
        self._name, self._instance = str(robot_name), int(robot_instance_id)
        self._joints = tuple(joint_names)
        self._period = float(period_s)
        n = len(self._joints)
        names = ["joint_position", "joint_velocity", "motor_current"] + (
            ["imu_angular_velocity", "imu_linear_acceleration"] if imu else [])
        self._ports = [self.DeclareVectorInputPort(name, n if name.startswith(("joint", "motor")) else IMU_AXES)
                       for name in names]
        self._interface = self.DeclareVectorInputPort("robot_interface", len(RECEIVER_FIELDS))
        self._sample = self.DeclareDiscreteState(3 * n + 2 * IMU_AXES)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._take_sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._take_sample)
        self.DeclareAbstractOutputPort(
            "robot_status", lambda: AbstractValue.Make(afc_robot_status_t()), self._calc,
            prerequisites_of_calc={self.discrete_state_ticket(self._sample), self.time_ticket(),
                                   self._interface.ticket()},
        )

    def _take_sample(self, context, discrete_state) -> None:
        values = [port.Eval(context) for port in self._ports]
        discrete_state.set_value(self._sample, np.concatenate(values + [np.zeros(2 * IMU_AXES)] * (len(values) == 3)))

    def _calc(self, context, output) -> None:
        x = context.get_discrete_state(self._sample).value()
        book = self._interface.Eval(context)
        n = len(self._joints)
        k = tick_index(context.get_time(), self._period)
        output.set_value(make_status(
            self._name, self._instance, simulated_utime(k, self._period), k, self._joints, x[:n], x[n:2 * n], x[2 * n:3 * n],
            x[3 * n:3 * n + 3], x[3 * n + 3:], bound_session_id=int(book[RECEIVER_INDEX["bound_session_id"]]),
            damping=bool(book[RECEIVER_INDEX["damping"]]),
        ))


def scenario_com_reference(scenario, period_s: float):
    """The CoM reference a ``balance`` controller of ``scenario`` tracks, as its own block builds
    it (scenario only: initial pose of the model, squat profile, controller period), for the
    robot's metrics; None for other controllers."""
    if scenario.controller.kind != "balance":
        return None

    robot = robot_description(scenario)
    plant = make_model_plant(robot)
    q0 = initial_positions(plant, scenario.plant, robot.joint_names)
    return ComReference(scenario.controller.reference, initial_com_m=initial_com_relative_to_soles(plant, robot, q0),
                        sample_period_s=period_s)


# ------------------------------------------------------------------------------------------
# The robot process.


#: The physics behind the protocol (``afc-lcm-robot --engine``): Drake's station
#: (`afc_drake.plant.station`) or MuJoCo's (`afc_drake.plant.mujoco_station`, the ``mujoco`` extra).
ENGINES = ("drake", "mujoco")


class EngineUnavailable(RuntimeError):
    """The engine's Python package is not installed (the message says how to install it)."""


def make_robot_station(scenario, engine: str = "drake"):
    """The simulated robot of ``scenario`` on ``engine`` (one of `ENGINES`), commanded in motor
    current: a station with the Drake station's ports, whichever the engine."""
    if engine == "drake":
        return make_station(scenario, command="current")
    if engine == "mujoco":
        try:
            from afc_drake.plant.mujoco_station import make_mujoco_station  # noqa: PLC0415
        except ModuleNotFoundError as e:
            if e.name != "mujoco":
                raise
            raise EngineUnavailable("--engine mujoco needs the Python package 'mujoco', which is not installed "
                                    "(pip install 'afc_drake[mujoco]')") from None
        return make_mujoco_station(scenario.plant, random_seed=scenario.random_seed,
                                   tick_period_s=1.0 / scenario.controller.rate_hz, command="current")
    raise ValueError(f"engine must be one of {list(ENGINES)}, got {engine!r}")


def new_instance_id() -> int:
    """A robot instance id: random in [1, 2^53)."""
    return secrets.randbelow(SESSION_ID_LIMIT - 1) + 1


class LcmRobot:
    """The simulated robot on a :class:`~afc_drake.lcm.transport.Transport`: one ``Simulator``,
    ticked by :meth:`publish_status`, :meth:`collect_commands` and :meth:`advance` (or all of it
    by :meth:`run`). ``engine`` (`ENGINES`) is the physics of its station; the protocol, the
    drive interface and the loop are the same for every engine.

    Its instance id is ``lcm.robot_instance_id``, or a random one when that is 0.
    ``status_fault`` (tests only: a robot driver's mistakes) takes each status message before it
    is encoded and returns the one to send.
    """

    def __init__(self, scenario, transport, *, engine: str = "drake", status_fault=None):
        if scenario.lcm is None:
            raise ValueError("scenario has no 'lcm' section: the LCM robot needs one")
        self.scenario = scenario
        self.engine = engine
        self.config = scenario.lcm
        self.instance_id = self.config.robot_instance_id or new_instance_id()
        self._status_fault = status_fault
        self.transport = transport
        self.period_s = 1.0 / scenario.controller.rate_hz
        self.plant_step_s = scenario.plant.time_step_s
        self.last_tick = tick_index(scenario.duration, self.period_s)
        builder = DiagramBuilder()
        self.station = make_robot_station(scenario, engine)
        station_sys = builder.AddNamedSystem("station", self.station.diagram)
        joints = self.station.joint_names
        imu = self.station.robot.floating
        receiver = builder.AddNamedSystem("command_receiver", CommandReceiver(
            joints, self.station.torque_per_amp_nm, self.station.actuator.current_limit_a,
            period_s=self.period_s, plant_step_s=self.plant_step_s,
            timeout_ticks=self.config.command_timeout_ticks, damping_nms_per_rad=self.config.damping_nms_per_rad,
            implausible_factor=self.config.implausible_current_factor,
            hold_stiffness_nm_per_rad=self.config.hold_stiffness_nm_per_rad, takeover_ticks=self.config.takeover_ticks,
            robot_instance_id=self.instance_id,
        ))
        encoder = builder.AddNamedSystem("status_encoder", StatusEncoder(
            joints, imu=imu, period_s=self.period_s, robot_name=self.station.robot.description.name,
            robot_instance_id=self.instance_id))
        builder.Connect(receiver.GetOutputPort("motor_current"), station_sys.GetInputPort("motor_current"))
        for name in ("joint_position", "joint_velocity"):
            builder.Connect(station_sys.GetOutputPort(name), receiver.GetInputPort(name))
        builder.Connect(receiver.GetOutputPort("robot_interface"), encoder.GetInputPort("robot_interface"))
        for i in range(encoder.num_input_ports()):
            name = encoder.get_input_port(i).get_name()
            if name != "robot_interface":
                builder.Connect(station_sys.GetOutputPort(name), encoder.get_input_port(i))
        builder.ExportInput(receiver.GetInputPort("received_commands"), "received_commands")
        builder.ExportOutput(encoder.get_output_port(), "robot_status")
        self.loggers = self._add_loggers(builder, station_sys, receiver)
        self.diagram = builder.Build()
        self.diagram.set_name(f"lcm_robot_{scenario.name}")
        self.receiver = receiver
        self.simulator = Simulator(self.diagram)
        self._commands_port = self.diagram.GetInputPort("received_commands")
        self._status_port = self.diagram.GetOutputPort("robot_status")
        self._commands_port.FixValue(self.simulator.get_mutable_context(), AbstractValue.Make([]))
        self.inbox = transport.subscribe(self.config.command_channel)
        self.tick = 0
        #: Wall times (perf_counter, s): when each tick's status was first sent, and the intervals.
        self._sent = {}  # tick -> first publication, until answered or too old to be
        self._last_sent = None
        self.status_interval_s = []
        #: Status publication to the arrival of the first command answering it, per status (s).
        self.round_trip_s = []
        #: Lock-step ticks that went on without the command (after lcm.lockstep_timeout_s).
        self.lockstep_timeouts = 0
        #: Real time: ticks whose status went out more than a fifth of a period behind schedule.
        self.late_tick_count = 0
        self.simulator.Initialize()

    def _add_loggers(self, builder, station_sys, receiver) -> dict:
        """The log of a simulation run (``STATION_LOG_UNITS`` keys), with the commanded torque as
        the robot received it, the current its drives got and, for ``balance``, the scenario's
        CoM reference."""
        period = self.scenario.logging.period_s
        loggers = add_station_loggers(builder, station_sys, self.station, period)
        add_logger(builder, loggers, receiver.GetOutputPort("commanded_torque"), "commanded_torque_nm", period)
        add_logger(builder, loggers, receiver.GetOutputPort("motor_current"), "drive_current_a", period)
        add_logger(builder, loggers, receiver.GetOutputPort("robot_interface"), "robot_interface_si", period)
        reference = scenario_com_reference(self.scenario, self.period_s)
        if reference is not None:
            builder.AddNamedSystem("scenario_com_reference", reference)
            add_logger(builder, loggers, reference.get_output_port(), "controller_com_reference_si", period)
        return loggers

    def utime_of(self, sequence: int) -> int:
        return simulated_utime(sequence, self.period_s)

    # One tick, in three steps.

    def publish_status(self, *, resend: bool = False) -> None:
        """Publishes the status of the current tick (again, with ``resend``)."""
        msg = self._status_port.Eval(self.simulator.get_context())
        if self._status_fault is not None:
            msg = self._status_fault(copy.deepcopy(msg))
        self.transport.publish(self.config.status_channel, msg.encode())
        if not resend:  # round trips are timed from the tick's first status
            now = time.perf_counter()
            if self._last_sent is not None:
                self.status_interval_s.append(now - self._last_sent)
            self._last_sent = self._sent[self.tick] = now
            self._sent.pop(self.tick - self.config.command_timeout_ticks - 2, None)

    def answers_current_status(self, data: bytes) -> bool:
        """The command decodes exactly, is well formed, and answers the current status."""
        msg, problem = parse_command(data, self.station.joint_names)
        return (problem is None and msg.robot_instance_id == self.instance_id and msg.status_sequence == self.tick
                and msg.status_utime == self.utime_of(self.tick))

    def _answers_any(self, messages, sequence: int) -> bool:
        """Some of ``messages`` (bytes) for this robot claims to answer status ``sequence`` (header only)."""
        return any(answered_status(data, self.instance_id) == (sequence, self.utime_of(sequence)) for data in messages)

    def _waiting_for_answer(self) -> bool:
        return not any(self.answers_current_status(data) for data, _ in self.inbox.messages)

    def collect_commands(self, *, wait_s: float = 0.0) -> list:
        """The commands received since the last tick; waits up to ``wait_s`` (re-sending the
        status every ``lcm.resend_period_s``) for one that answers the current status."""
        self.transport.handle(0.0)
        deadline = time.perf_counter() + wait_s
        while time.perf_counter() < deadline and self._waiting_for_answer():  # no parsing without a wait
            self.transport.handle_until(min(deadline, time.perf_counter() + self.config.resend_period_s),
                                        done=lambda: not self._waiting_for_answer())
            if self._waiting_for_answer() and time.perf_counter() < deadline:
                self.publish_status(resend=True)
        if wait_s > 0 and self._waiting_for_answer():
            self.lockstep_timeouts += 1
        taken = self.inbox.take()
        self._time_round_trips(taken)
        return [data for data, _ in taken]

    def _time_round_trips(self, taken) -> None:
        for data, arrival in taken:
            answered = answered_status(data, self.instance_id)
            if answered is None:
                continue
            sequence, utime = answered
            if sequence in self._sent and utime == self.utime_of(sequence):
                self.round_trip_s.append(arrival - self._sent.pop(sequence))

    def advance(self, messages, *, poll: bool = False) -> None:
        """Hands this tick's commands to the receiver and simulates to the next tick.

        At tick 0 the receiver takes them in at once, so that the first command drives the
        first plant step (the robot waits for it, as the direct simulation's controller is
        initialized from the first measurements). With ``poll`` the plant steps are simulated
        one at a time with the transport's messages dispatched in between, so that arrivals are
        timed to within a plant step (real time).
        """
        context = self.simulator.get_mutable_context()
        if self.tick == 0 and messages:
            self._commands_port.FixValue(context, AbstractValue.Make(list(messages)))
            self.receiver.ExecuteForcedEvents(self.receiver.GetMyMutableContextFromRoot(context), publish=False)
            messages = []
        self._commands_port.FixValue(context, AbstractValue.Make(list(messages)))
        start = self.tick * self.period_s
        self.tick += 1
        if poll:
            steps = max(1, round(self.period_s / self.plant_step_s))
            for j in range(1, steps):
                self.simulator.AdvanceTo(start + j * self.period_s / steps)
                self.transport.handle(0.0)
        self.simulator.AdvanceTo(self.tick * self.period_s)
        self.simulator.AdvancePendingEvents()  # the tick's plant step; the status is sampled

    def interface(self) -> dict:
        context = self.receiver.GetMyContextFromRoot(self.simulator.get_context())
        values = self.receiver.GetOutputPort("robot_interface").Eval(context)
        return {name: (float(v) if name == "damping_entered_s" else int(v)) for name, v in zip(RECEIVER_FIELDS, values)}

    def wait_for_first_command(self) -> list:
        """Tick 0: the status re-sent every ``lcm.resend_period_s`` until a command answers it
        (up to ``lcm.startup_timeout_s``; the drives damp meanwhile, and the plant does not move)."""
        messages = self.collect_commands(wait_s=self.config.startup_timeout_s)
        if not any(self.answers_current_status(data) for data in messages):
            raise TimeoutError(
                f"no valid command answering status 0 on {self.config.command_channel} within "
                f"{self.config.startup_timeout_s} s (lcm.startup_timeout_s); is afc-lcm-controller running with "
                f"the same scenario and lcm.url ({self.config.url})?")
        self.lockstep_timeouts = 0
        self.round_trip_s.clear()  # tick 0's includes the controller's start: timing starts at tick 1
        self.status_interval_s.clear()
        self._last_sent = None
        return messages

    def run(self) -> float:
        """Runs the scenario to its duration; returns the wall time (s) from the first command."""
        self.publish_status()
        messages = self.wait_for_first_command()
        deferred = []
        wall_start = time.perf_counter()
        while True:
            self.advance(messages, poll=not self.config.lockstep)
            if not self.config.lockstep:
                scheduled = wall_start + self.tick * self.period_s
                self.transport.handle_until(scheduled)
                late = time.perf_counter() - scheduled
                if late > 0.2 * self.period_s:
                    # The simulation overran the tick: the clock moves on from now (as a robot's
                    # cycle starts at its next period), rather than sending statuses in a rush.
                    self.late_tick_count += 1
                    wall_start += late
            self.publish_status()
            if self.tick >= self.last_tick:
                break
            if self.config.lockstep:
                wait = 0.0 if self.interface()["damping"] else self.config.lockstep_timeout_s
                messages = self.collect_commands(wait_s=wait)
            else:
                messages = deferred + self.collect_commands()
                if not self._answers_any(messages, self.tick - 1) and not self.interface()["damping"]:
                    # The command of the last status is late: wait a little for it.
                    self.transport.handle_until(
                        time.perf_counter() + self.config.command_grace_fraction * self.period_s,
                        done=lambda: self._answers_any([d for d, _ in self.inbox.messages], self.tick - 1))
                    messages += self.collect_commands()
                # A fixed latency of one tick: a command answering this tick's status (it came
                # quickly) drives the next tick, as the others do.
                split = {True: [], False: []}
                for data in messages:
                    split[(answered_status(data) or (-1,))[0] == self.tick].append(data)
                messages, deferred = split[False], split[True]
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

    def link_metrics(self) -> dict:
        """The ``lcm`` section of the robot's ``metrics.json``."""
        book = self.interface()
        ticks = max(self.tick, 1)
        return {
            "url": self.config.url,
            "lockstep": self.config.lockstep,
            "engine": self.engine,
            "robot_name": self.station.robot.description.name,
            "robot_instance_id": self.instance_id,
            "ticks": self.tick,
            "fresh_command_fraction": book["accepted_count"] / ticks,
            "received_count": received_total(list(book.values())),
            "rejected": {reason: book[f"{reason}_count"] for reason in REJECTION_REASONS},
            "lockstep_timeouts": self.lockstep_timeouts,
            "late_tick_count": self.late_tick_count,
            **book,
            **percentiles_ms("round_trip", self.round_trip_s),
            **percentiles_ms("status_interval", self.status_interval_s),
        }

    def metrics(self, log: dict, wall_s: float) -> dict:
        """``metrics.compute`` of the run (controller tick times from an off-line replay of the
        scenario's controller on the logged measurements, as for a simulation run), plus ``lcm``."""
        m = metrics_mod.compute(self.scenario, log, wall_s, self.station)
        m["lcm"] = self.link_metrics()
        return m


def run_robot(scenario, out_dir, transport=None, *, engine: str = "drake") -> dict:
    """Runs the LCM robot of ``scenario`` on ``engine``; writes ``metrics.json``, ``scenario.json``,
    ``log.npz``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    robot = LcmRobot(scenario, transport if transport is not None else make_transport(scenario.lcm), engine=engine)
    with frozen_heap():
        wall = robot.run()
    log = robot.log()
    metrics = robot.metrics(log, wall)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    (out / "scenario.json").write_text(json.dumps(asdict(scenario), indent=2) + "\n")
    interface = (list(RECEIVER_FIELDS), ["s" if f.endswith("_s") else "1" for f in RECEIVER_FIELDS])
    write_log(out / "log.npz", log, robot.station, extra_layouts={"robot_interface_si": interface})
    return metrics
