"""The LCM hardware station: the controller's side of the robot's LCM protocol.

:func:`make_lcm_station` builds a ``Diagram`` with the same port names as the simulated station
(:mod:`afc_drake.plant.station`), so the *unchanged* controller diagram of ``controllers.build_controller``
runs against a robot reached over LCM (Drake's ``examples/hardware_sim`` / the manipulation
course's ``MakeHardwareStation`` pattern)::

    received_statuses --> StatusDecoder --> joint_position, joint_velocity, motor_current,
      (this tick's bytes)   (rules,          imu_angular_velocity, imu_linear_acceleration
                             staleness)  --> link_ok, status_sequence, status_utime, bridge_counters
    joint_torque --> CommandEncoder --> command_current
                    (nominal N m/A, current limits, zero current when the link is not ok)

Identity: the decoder binds to the first valid status of the scenario's robot (its name), or of
the instance ``lcm.robot_instance_id`` names, and counts every status of another robot or
instance as foreign, never used.

Safety: a status that does not decode exactly, names other joints, has other array lengths or
non-finite values is rejected and counted, never used; so is one whose sequence does not
increase; of several new statuses of one tick the newest is used and the others are counted as
superseded. When no new valid status has arrived for more than ``lcm.stale_status_ticks``
controller ticks the encoder commands zero current, and says so (a warning when it happens,
another when the link recovers).

:class:`LcmControllerLoop` runs the station and controller as the process next to the robot
(``afc-lcm-controller``): one controller session (a random id in every command), the start-up
checks of :mod:`afc_drake.lcm.startup_checks` before the first command, one tick per status
received, one command per tick that took in a new status, published straight away.
"""

import logging
import math
import secrets
import sys
import time
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from afc_drake.controllers.build import build_controller, connect_by_name, start_from_measured_pose
from afc_drake.friction.modes import TRUE_FRICTION, compensator_mode
from afc_drake.lcm.controller_log import TickRecorder, loop_log_ports
from afc_drake.lcm.protocol import (
    IMU_AXES,
    SESSION_ID_LIMIT,
    encode_command,
    parse_status,
    session_id_problem,
    status_identity,
)
from afc_drake.lcm.startup_checks import STARTUP_SIGNALS, ControllerRefused, StartupWindow
from afc_drake.plant.drives import torque_to_current
from afc_drake.realtime import percentiles_ms
from afc_drake.robot import models, resources
from afc_drake.robot.description import describe
from afc_drake.scenario import ScenarioError, load_scenario, robot_description

_log = logging.getLogger(__name__)

#: The controller loop advances this far past each tick (s): far below any event spacing.
TICK_EPSILON_S = 1e-7


# ------------------------------------------------------------------------------------------
# Pure functions: the controller's rules.


#: Named entries of StatusDecoder's bookkeeping (state) and ``bridge_counters`` output.
LINK_FIELDS = (
    "last_sequence",  # sequence of the last accepted status, -1 before the first
    "last_utime",  # its utime (us), -1 before the first
    "ticks_since_fresh",  # controller ticks since a new valid status was accepted
    "accepted_count",  # statuses used (at most one a tick)
    "superseded_count",  # valid, but a newer one of the same tick was used
    "resent_count",  # the last accepted status again, byte for byte (the robot re-sends while it waits)
    "malformed_count",  # does not decode exactly, wrong names, wrong lengths, non-finite
    "out_of_sequence_count",  # sequence not greater than the last accepted (duplicates, replays)
    "sequence_jump_count",  # sequence ahead of the last by more than the wall time since allows
    "missed_count",  # statuses never received (gaps in the sequence)
    "stale_tick_count",  # ticks at which zero current was commanded because of staleness
    "link_ok",  # 1 while the last accepted status is at most stale_status_ticks old
    "bound_session_id",  # the session the robot obeys, from the last accepted status
    "robot_damping",  # the robot's damping flag, from the last accepted status
    "last_arrival_s",  # arrival (perf_counter) of the last accepted status, -1 before the first
    "robot_instance_id",  # the robot instance bound (of the first accepted status), 0 before
    "foreign_count",  # statuses of another robot (name) or instance: ignored
)
_L = {name: i for i, name in enumerate(LINK_FIELDS)}


def initial_link(stale_limit_ticks: int) -> np.ndarray:
    book = np.zeros(len(LINK_FIELDS))
    book[_L["last_sequence"]] = book[_L["last_utime"]] = book[_L["last_arrival_s"]] = -1
    book[_L["ticks_since_fresh"]] = stale_limit_ticks + 1
    return book


def allowed_jump(arrival_s: float, last_arrival_s: float, period_s: float, stale_limit_ticks: int) -> float:
    """The largest sequence advance a status arriving at ``arrival_s`` may make over the last
    accepted one (arrived at ``last_arrival_s``): the ticks the robot can have run in the wall
    time between, plus ``stale_limit_ticks + 1`` for jitter; unbounded for the first status."""
    if last_arrival_s < 0:
        return np.inf
    return math.ceil(max(arrival_s - last_arrival_s, 0.0) / period_s) + stale_limit_ticks + 1


def link_step(book, messages, last_bytes: bytes, joint_names, stale_limit_ticks: int, period_s: float,
              robot_name: str, robot_instance_id: int = 0):
    """One controller tick of the status link.

    ``book``: the bookkeeping vector (``LINK_FIELDS``); ``messages``: the ``(bytes, arrival_s)``
    of the statuses received for this tick, in arrival order; ``last_bytes``: those of the last
    accepted status. A status of another ``robot_name``, or of another instance than the one
    bound (``robot_instance_id``, or else the first accepted), is foreign: counted, not used.
    Returns (new book, measurements of the status used or None, its bytes or ``last_bytes``,
    list of event texts).
    """
    book = np.array(book, float)
    events = []
    used, used_bytes, used_arrival = None, last_bytes, None
    superseded = 0
    foreign_before = book[_L["foreign_count"]]
    for data, arrival in messages:
        if data == used_bytes:  # the last accepted status, or the one used so far, again
            book[_L["resent_count"]] += 1
            continue
        identity = status_identity(data)
        if identity is not None:
            bound = used.robot_instance_id if used is not None else (book[_L["robot_instance_id"]] or robot_instance_id)
            if identity[0] != robot_name or (bound and identity[1] != bound):
                book[_L["foreign_count"]] += 1
                if foreign_before == 0 and book[_L["foreign_count"]] == 1:
                    events.append(f"ignoring the statuses of robot {identity[0]!r} instance {identity[1]} (this "
                                  f"controller is for {robot_name!r} instance {int(bound) or 'any'}); further "
                                  f"ones are counted in foreign_count")
                continue
        msg, problem = parse_status(data, robot_name, joint_names)
        if problem is not None:
            book[_L["malformed_count"]] += 1
            events.append(f"rejected status: {problem}")
            continue
        newest = book[_L["last_sequence"]] if used is None else used.sequence
        if msg.sequence <= newest:
            book[_L["out_of_sequence_count"]] += 1
            events.append(f"rejected status {msg.sequence}: not after {int(newest)}")
            continue
        limit = allowed_jump(arrival, book[_L["last_arrival_s"]], period_s, stale_limit_ticks)
        if msg.sequence - book[_L["last_sequence"]] > limit:
            book[_L["sequence_jump_count"]] += 1
            events.append(f"rejected status {msg.sequence}: {msg.sequence - book[_L['last_sequence']]:.0f} "
                          f"after the last accepted, more than the {limit:.0f} the wall time allows")
            continue
        superseded += used is not None
        used, used_bytes, used_arrival = msg, data, arrival
    if used is not None:
        book[_L["superseded_count"]] += superseded
        if book[_L["last_sequence"]] >= 0:  # received but superseded is not missed
            book[_L["missed_count"]] += used.sequence - book[_L["last_sequence"]] - 1 - superseded
        book[_L["last_sequence"]] = used.sequence
        book[_L["last_utime"]] = used.utime
        book[_L["bound_session_id"]] = used.bound_session_id
        book[_L["robot_damping"]] = 1.0 if used.damping else 0.0
        book[_L["last_arrival_s"]] = used_arrival
        book[_L["robot_instance_id"]] = used.robot_instance_id
        book[_L["accepted_count"]] += 1
    book[_L["ticks_since_fresh"]] = 0 if used is not None else book[_L["ticks_since_fresh"]] + 1
    ok = book[_L["ticks_since_fresh"]] <= stale_limit_ticks
    if book[_L["link_ok"]] and not ok:
        events.append(f"no new valid status for {int(book[_L['ticks_since_fresh']])} ticks "
                      f"(limit {stale_limit_ticks}): commanding zero current")
    elif ok and not book[_L["link_ok"]] and book[_L["accepted_count"]] > 1:
        events.append("status link recovered: commanding the controller's torque again")
    if not ok and book[_L["accepted_count"]] > 0:
        book[_L["stale_tick_count"]] += 1
    book[_L["link_ok"]] = 1.0 if ok else 0.0
    return book, (None if used is None else used.measurements), used_bytes, events


def command_currents(tau_nm, link_ok: bool, torque_per_amp_nm, current_limit_a) -> np.ndarray:
    """Motor currents (A) for the controller's torque: nominal factors and limits; zero current
    when the link is not ok; a non-finite torque gives zero current on that joint."""
    tau = np.asarray(tau_nm, float)
    if not link_ok:
        return np.zeros_like(tau)
    current = torque_to_current(np.where(np.isfinite(tau), tau, 0.0), torque_per_amp_nm, current_limit_a)
    return np.where(np.isfinite(tau), current, 0.0)


def new_session_id() -> int:
    """A controller session id: random in [1, 2^53)."""
    return secrets.randbelow(SESSION_ID_LIMIT - 1) + 1


# ------------------------------------------------------------------------------------------
# Systems.


class StatusDecoder(LeafSystem):
    """Robot status bytes -> the measurement ports of the simulated station, with safety.

    Input ``received_statuses`` (abstract list of ``(bytes, arrival_s)``: the statuses received
    for this tick, with their arrival wall times, ``time.perf_counter``).
    The controller loop runs its forced unrestricted update once per tick, before it advances
    the controller through the tick (so the controller's updates of that tick see it): it runs
    :func:`link_step` and holds the measurements of the status used.
    Outputs (state): ``joint_position`` (n, rad), ``joint_velocity`` (n, rad/s),
    ``motor_current`` (n, A), and with ``imu``: ``imu_angular_velocity`` (3, rad/s),
    ``imu_linear_acceleration`` (3, m/s^2); ``link_ok`` (1), ``status_sequence`` and
    ``status_utime`` (1 each, of the last accepted status), ``bridge_counters`` (``LINK_FIELDS``).
    ``robot_name``, ``robot_instance_id``: whose statuses it takes (:func:`link_step`).
    """

    def __init__(self, joint_names, *, imu: bool, stale_limit_ticks: int, period_s: float, robot_name: str = "",
                 robot_instance_id: int = 0):
        super().__init__()
        self._name, self._instance = str(robot_name), int(robot_instance_id)
        self._joints = tuple(joint_names)
        self._limit = int(stale_limit_ticks)
        self._period = float(period_s)
        n = len(self._joints)
        self._input = self.DeclareAbstractInputPort("received_statuses", AbstractValue.Make([]))
        self._bytes = self.DeclareAbstractState(AbstractValue.Make(b""))
        self._meas = self.DeclareDiscreteState(3 * n + 2 * IMU_AXES)
        self._book = self.DeclareDiscreteState(initial_link(self._limit))
        slices = [("joint_position", 0, n), ("joint_velocity", n, 2 * n), ("motor_current", 2 * n, 3 * n)]
        if imu:
            slices += [("imu_angular_velocity", 3 * n, 3 * n + 3), ("imu_linear_acceleration", 3 * n + 3, 3 * n + 6)]
        for name, a, b in slices:
            self.DeclareVectorOutputPort(
                name, b - a, lambda c, o, a=a, b=b: o.SetFromVector(c.get_discrete_state(self._meas).value()[a:b]),
                prerequisites_of_calc={self.discrete_state_ticket(self._meas)},
            )
        book_ticket = {self.discrete_state_ticket(self._book)}
        for name in ("link_ok", "status_sequence", "status_utime"):
            index = _L[{"status_sequence": "last_sequence", "status_utime": "last_utime"}.get(name, name)]
            self.DeclareVectorOutputPort(
                name, 1, lambda c, o, i=index: o.SetFromVector([c.get_discrete_state(self._book).value()[i]]),
                prerequisites_of_calc=book_ticket,
            )
        self.DeclareStateOutputPort("bridge_counters", self._book)
        self.DeclareForcedUnrestrictedUpdateEvent(self._tick)

    def _tick(self, context, state) -> None:
        book, measurements, used_bytes, events = link_step(
            context.get_discrete_state(self._book).value(), self._input.Eval(context),
            context.get_abstract_state(self._bytes).get_value(), self._joints, self._limit, self._period,
            self._name, self._instance,
        )
        for event in events:  # transitions, and rejections (which a healthy link does not have)
            _log.warning("StatusDecoder t=%.3f s: %s", context.get_time(), event)
        state.get_mutable_abstract_state(self._bytes).set_value(used_bytes)
        state.get_mutable_discrete_state(self._book).SetFromVector(book)
        if measurements is not None:
            state.get_mutable_discrete_state(self._meas).SetFromVector(measurements)


class CommandEncoder(LeafSystem):
    """``joint_torque`` (n, N m), ``link_ok`` (1) -> ``command_current`` (n, A), by
    :func:`command_currents` (nominal torque-per-amp factors, current limits, zero current while
    ``link_ok`` is 0)."""

    def __init__(self, torque_per_amp_nm, current_limit_a):
        super().__init__()
        self._k = np.asarray(torque_per_amp_nm, float)
        self._i_max = np.asarray(current_limit_a, float)
        n = len(self._k)
        self._tau = self.DeclareVectorInputPort("joint_torque", n)
        self._ok = self.DeclareVectorInputPort("link_ok", 1)
        self.DeclareVectorOutputPort("command_current", n, self._calc,
                                     prerequisites_of_calc={self._tau.ticket(), self._ok.ticket()})

    def _calc(self, context, output) -> None:
        output.SetFromVector(command_currents(self._tau.Eval(context), self._ok.Eval(context)[0] > 0.5,
                                              self._k, self._i_max))


# ------------------------------------------------------------------------------------------
# The hardware station and the controller process.


def nominal_drive_factors(robot):
    """(torque_per_amp_nm, current_limit_a) of the robot's drive table and model effort limits
    (``robot``: a description or its name): the conversion factors the simulated station uses too."""
    robot = describe(robot)
    k_nom = robot.torque_per_amp_nm()
    plant = MultibodyPlant(0.0)
    models.add_robot(plant, robot)
    plant.Finalize()
    return k_nom, models.effort_limits(plant, robot.joint_names) / k_nom


@dataclass
class LcmStation:
    """The built LCM hardware station (same measurement port names as the simulated one)."""

    diagram: object
    joint_names: tuple
    torque_per_amp_nm: np.ndarray
    current_limit_a: np.ndarray
    decoder: StatusDecoder


def make_lcm_station(scenario) -> LcmStation:
    """The controller's side of the LCM link of ``scenario`` (``scenario.lcm``).

    Inputs ``joint_torque`` (n, N m) and ``received_statuses`` (abstract list of
    ``(bytes, arrival_s)``, set by the controller loop each tick); outputs the measurement ports of the simulated station plus
    ``link_ok``, ``status_sequence``, ``status_utime``, ``bridge_counters`` and
    ``command_current`` (n, A: what the loop sends).
    """
    config = scenario.lcm
    robot = robot_description(scenario)
    joints = robot.joint_names
    k_nom, i_max = nominal_drive_factors(robot)
    builder = DiagramBuilder()
    decoder = builder.AddNamedSystem("status_decoder", StatusDecoder(
        joints, imu=robot.floating, stale_limit_ticks=config.stale_status_ticks,
        period_s=1.0 / scenario.controller.rate_hz, robot_name=robot.name, robot_instance_id=config.robot_instance_id,
    ))
    encoder = builder.AddNamedSystem("command_encoder", CommandEncoder(k_nom, i_max))
    builder.Connect(decoder.GetOutputPort("link_ok"), encoder.GetInputPort("link_ok"))
    builder.ExportInput(encoder.GetInputPort("joint_torque"), "joint_torque")
    builder.ExportInput(decoder.GetInputPort("received_statuses"), "received_statuses")
    for i in range(decoder.num_output_ports()):
        builder.ExportOutput(decoder.get_output_port(i), decoder.get_output_port(i).get_name())
    builder.ExportOutput(encoder.GetOutputPort("command_current"), "command_current")
    diagram = builder.Build()
    diagram.set_name("lcm_station")
    return LcmStation(diagram, joints, k_nom, i_max, decoder)


#: The phases of the controller's receive-to-publish time, in order: from the status's arrival
#: to the start of the tick, the decoder, the controller's discrete updates, its torque
#: (output chain), building and publishing the command.
PHASES = ("wake", "decode", "update", "output", "publish")


class LinkLost(RuntimeError):
    """Statuses keep arriving that the link cannot use (a restarted robot counts from 0 again)."""


#: Consecutive statuses rejected for their sequence, none used, after which the controller gives up.
OUT_OF_SEQUENCE_LIMIT = 50


class LcmControllerLoop:
    """The controller process: the LCM station and the scenario's controller, ticked by status.

    Built (and its kernels compiled) before it subscribes, so a cold start never keeps a robot
    waiting with a status it cannot answer. One :meth:`tick` per batch of statuses received:
    the decoder takes them in; the controller's clock goes to the used status's tick, counted
    from the status of its first command (a restarted controller starts its scenario from its
    own start); the controller's discrete updates run; the command is published at once.
    :meth:`run` waits for each status (lock-step and real time alike).

    Before its first command the loop gathers statuses for the start-up checks
    (:mod:`afc_drake.lcm.startup_checks`): up to ``lcm.startup_statuses`` while the robot ticks
    on its own in damping mode, or only those it has when the robot waits for an answer (status
    0, a re-sent status, or a robot that obeys a session). A failed check raises
    :class:`StartupRefused` and nothing is commanded. Then the pose: a balance controller's CoM
    reference starts from the measured pose when it joins a running robot, or when the robot
    stands off the scenario's initial pose by more than ``lcm.start_pose_tolerance_rad`` and
    ``lcm.start_from_measured_pose`` is true (otherwise it refuses).

    With ``log`` (the default) each tick that sent a command is recorded after the command's
    publication (`afc_drake.lcm.controller_log`); :meth:`log` returns what was recorded.
    """

    def __init__(self, scenario, transport, *, session_id=None, log: bool = True):
        if scenario.lcm is None:
            raise ValueError("scenario has no 'lcm' section: the LCM controller needs one")
        self.scenario = scenario
        self.config = scenario.lcm
        self.transport = transport
        self.period_s = 1.0 / scenario.controller.rate_hz
        self.session_id = new_session_id() if session_id is None else int(session_id)
        problem = session_id_problem(self.session_id)
        if problem is not None:
            raise ValueError(problem)
        builder = DiagramBuilder()
        self.station = make_lcm_station(scenario)
        station_sys = builder.AddNamedSystem("lcm_station", self.station.diagram)
        self.controller = builder.AddNamedSystem("controller", build_controller(scenario))
        connect_by_name(builder, station_sys, self.controller)
        builder.ExportInput(station_sys.GetInputPort("received_statuses"), "received_statuses")
        self.diagram = builder.Build()
        self.diagram.set_name(f"lcm_controller_{scenario.name}")
        self._station_sys = station_sys
        self.simulator = Simulator(self.diagram)
        self._statuses_port = self.diagram.GetInputPort("received_statuses")
        self._statuses_port.FixValue(self.simulator.get_mutable_context(), AbstractValue.Make([]))
        self.recorder = TickRecorder(self.simulator.get_context(), loop_log_ports(station_sys, self.controller),
                                     rows=round(scenario.duration * scenario.controller.rate_hz) + 1) if log else None
        self._wall_origin = None
        self._outputs = {name: station_sys.GetOutputPort(name)
                         for name in ("bridge_counters", "command_current")}
        self.inbox = transport.subscribe(self.config.status_channel)  # announced: built and compiled
        self.ticks = 0
        self.sent = 0
        self._first_sequence = None
        self._refused_ticks = 0
        self._startup = StartupWindow(scenario)
        #: Per tick that sent a command: wall time from the arrival of the status used to the
        #: command's publication (s); and the intervals between the arrivals of used statuses.
        self.compute_s = []
        #: The same time in phases (s): ``PHASES``.
        self.phase_s = []
        self.status_interval_s = []
        self._last_arrival = None

    def counters(self) -> dict:
        context = self._station_sys.GetMyContextFromRoot(self.simulator.get_context())
        values = self._outputs["bridge_counters"].Eval(context)
        return {name: int(v) for name, v in zip(LINK_FIELDS, values)}

    def tick(self, batch=None) -> bool:
        """One controller tick on ``batch`` (``(bytes, arrival_s)`` pairs; default: what has
        arrived). Returns True if it used a new status and published a command."""
        if batch is None:
            self.transport.handle(0.0)
            batch = self.inbox.take()
        started = time.perf_counter()
        context = self.simulator.get_mutable_context()
        if self._first_sequence is None:
            self._startup.check_joint_names(batch, int(self._book(context)[_L["robot_instance_id"]]))
        self._statuses_port.FixValue(context, AbstractValue.Make(list(batch)))
        decoder = self.station.decoder
        before = self._book(context)[[_L["accepted_count"], _L["resent_count"]]]
        decoder.ExecuteForcedEvents(decoder.GetMyMutableContextFromRoot(context), publish=False)
        book = self._book(context)
        fresh = book[_L["accepted_count"]] > before[0]
        if self._first_sequence is None and not (fresh or book[_L["resent_count"]] > before[1]):
            return False
        if not fresh and self._first_sequence is not None:
            # Nothing new to compute from: the controller's clock waits for the robot's (the
            # decoder has counted the tick without a fresh status). Advancing it here would run
            # the next tick's updates on the old measurements, and the status that then arrives
            # would not be used.
            return False
        sequence = int(book[_L["last_sequence"]])
        if self._first_sequence is None:
            if fresh:
                self._startup.add(*(self._measured(context, name) if self._station_sys.HasOutputPort(name)
                                    else np.zeros(IMU_AXES) for name in STARTUP_SIGNALS))  # no IMU: zeros
            if not self._startup.ready(fresh=fresh, sequence=sequence, damping=book[_L["robot_damping"]] > 0):
                return False
            self._start(context, sequence)
        decoded = time.perf_counter()
        # A jump of several statuses runs the ticks in between on the held measurements.
        self.simulator.AdvanceTo((sequence - self._first_sequence) * self.period_s + TICK_EPSILON_S)
        self.ticks += 1
        updated = time.perf_counter()
        current = self._outputs["command_current"].Eval(self._station_sys.GetMyContextFromRoot(context))
        computed = time.perf_counter()
        self.sent += 1
        self.transport.publish(self.config.command_channel, encode_command(
            int(book[_L["robot_instance_id"]]), self.session_id, self.sent, sequence, int(book[_L["last_utime"]]),
            self.station.joint_names, current, utime=time.monotonic_ns() // 1000))
        arrival = batch[-1][1]
        now = time.perf_counter()
        self.compute_s.append(now - arrival)
        self.phase_s.append((started - arrival, decoded - started, updated - decoded, computed - updated, now - computed))
        if self._last_arrival is not None:
            self.status_interval_s.append(arrival - self._last_arrival)
        self._last_arrival = arrival
        if self.recorder is not None:
            origin = self._wall_origin = arrival if self._wall_origin is None else self._wall_origin
            self.recorder.record((sequence - self._first_sequence) * self.period_s,
                                 (arrival - origin, started - origin, decoded - origin, updated - origin,
                                  computed - origin, now - origin), self.sent)
        self._check_not_refused(book)
        return True

    def log(self) -> dict | None:
        """The controller's log so far (`afc_drake.lcm.controller_log`), None without ``log``."""
        return None if self.recorder is None else self.recorder.log()

    def _book(self, context):
        return self._outputs["bridge_counters"].Eval(self._station_sys.GetMyContextFromRoot(context))

    def _measured(self, context, name):
        return self._station_sys.GetOutputPort(name).Eval(self._station_sys.GetMyContextFromRoot(context))

    def _start(self, context, sequence: int) -> None:
        """The start-up checks (:class:`StartupRefused`), the controller's initialization (it
        reads the status of its first command) and its start pose."""
        self._startup.check()
        self._first_sequence = sequence
        self.simulator.Initialize()  # the controller's initialization reads the status used
        q = self._measured(context, "joint_position")
        note = self._startup.measured_pose_start(q, sequence)
        if note is not None:
            start_from_measured_pose(self.scenario, self.controller, context, q)
            _log.warning(note) if sequence == 0 else _log.info(note)

    def _check_not_refused(self, book) -> None:
        """Raises :class:`ControllerRefused` once the robot has obeyed another live session for
        longer than it takes to bind a free robot (``lcm.command_timeout_ticks`` + 2 statuses)."""
        bound = int(book[_L["bound_session_id"]])
        if bound in (0, self.session_id) or book[_L["robot_damping"]]:
            self._refused_ticks = 0
            return
        self._refused_ticks += 1
        if self._refused_ticks > self.config.command_timeout_ticks + 2:
            raise ControllerRefused(
                f"the robot obeys controller session {bound}, not this one ({self.session_id}): another "
                f"controller drives it. This controller stops rather than fight it; stop the other one first "
                f"(the robot takes a new controller once the one it obeys is silent for "
                f"{self.config.command_timeout_ticks} ticks).")

    def run(self) -> dict:
        """Ticks until the status of the scenario's duration has been answered; returns counters.

        Waits up to ``lcm.startup_timeout_s`` for the first status; afterwards one tick per
        status, or per period when none comes (the link goes stale), and a TimeoutError after
        ``lcm.startup_timeout_s`` without a valid status."""
        last_tick = round(self.scenario.duration * self.scenario.controller.rate_hz)
        silent_since = time.perf_counter()
        streak, rejected = 0, 0
        while True:
            started = self._first_sequence is not None
            wait = self.period_s if started else self.config.startup_timeout_s
            self.transport.handle_until(time.perf_counter() + wait, done=lambda: len(self.inbox) > 0)
            batch = self.inbox.take()
            if not batch and not started:
                raise TimeoutError(f"no status on {self.config.status_channel} within {self.config.startup_timeout_s} s "
                                   f"(lcm.startup_timeout_s); is the robot running on {self.config.url}?")
            if not batch and time.perf_counter() - silent_since > self.config.startup_timeout_s:
                raise TimeoutError(f"no status on {self.config.status_channel} for {self.config.startup_timeout_s} s "
                                   f"(lcm.startup_timeout_s); last tick {self.ticks}")
            if self.tick(batch):
                silent_since = time.perf_counter()
                streak = 0
            counters = self.counters()
            now_rejected = counters["out_of_sequence_count"] + counters["sequence_jump_count"]
            streak += now_rejected - rejected
            rejected = now_rejected
            if streak > OUT_OF_SEQUENCE_LIMIT:
                raise LinkLost(
                    f"{streak} statuses in a row were out of sequence (last accepted {counters['last_sequence']}); "
                    f"a robot that restarted counts from 0 again: restart the controller too")
            if counters["last_sequence"] >= last_tick:
                break
        return self.counters()

    def link_metrics(self) -> dict:
        """The controller's ``metrics.json``: its session, the link counters and the timing."""
        deadline_s = self.config.deadline_fraction * self.period_s
        compute = np.asarray(self.compute_s)
        return {
            "url": self.config.url,
            "lockstep": self.config.lockstep,
            "robot_name": self._startup.model.robot.name,
            "session_id": self.session_id,
            "ticks": self.ticks,
            "commands_sent": self.sent,
            **self.counters(),
            **percentiles_ms("compute", self.compute_s),
            **{key: value for i, phase in enumerate(PHASES)
               for key, value in percentiles_ms(phase, [p[i] for p in self.phase_s]).items()},
            "deadline_ms": deadline_s * 1e3,
            "deadline_miss_count": int(np.sum(compute > deadline_s)),
            **percentiles_ms("status_interval", self.status_interval_s),
        }


def lcm_scenario_problem(scenario) -> None:
    """ScenarioError naming the key if ``scenario``'s controller needs a signal a robot over LCM
    does not send (the plant's ground truth)."""
    c = scenario.controller
    if TRUE_FRICTION in compensator_mode(c.compensator).inputs:
        raise ScenarioError(f"controller.compensator: {c.compensator!r} reads the plant's true friction torque, "
                            f"which a robot over LCM does not report; use hosm, first_order, coulomb_viscous or none")
    if c.kind == "balance" and c.state_source == "ground_truth":
        raise ScenarioError("controller.state_source: 'ground_truth' reads the plant's true state, which a robot "
                            "over LCM does not report; use ekf")


def load_lcm_scenario(path, scenario_text):
    """The scenario of ``path`` (a file or a shipped scenario's name) for an LCM program, or None
    after printing why it is invalid."""
    try:
        scenario = load_scenario(resources.scenario_path(path), scenario_text)
        if scenario.lcm is None:
            raise ScenarioError("lcm: the scenario has no 'lcm' section (use squat_lcm or stand_lcm, "
                                "or add one)")
        lcm_scenario_problem(scenario)
    except (ScenarioError, resources.ResourceError) as e:
        print(f"error: {e}", file=sys.stderr)
        return None
    return scenario
