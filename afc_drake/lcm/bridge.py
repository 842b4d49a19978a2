"""The LCM hardware station: the controller's side of the robot's LCM protocol.

:func:`make_lcm_station` builds a ``Diagram`` with the same port names as the simulated station
(:mod:`afc_drake.plant.station`), so the *unchanged* controller diagram of ``controllers.build_controller``
runs against a robot reached over LCM (Drake's ``examples/hardware_sim`` / the manipulation
course's ``MakeHardwareStation`` pattern)::

    LcmSubscriberSystem --> StatusDecoder --> joint_position, joint_velocity, motor_current,
      (afc_robot_status_t     (validation,      imu_angular_velocity, imu_linear_acceleration
       bytes)                  staleness)  --> link_ok, status_sequence, bridge_counters
    joint_torque --> CommandEncoder --> LcmPublisherSystem (afc_robot_command_t)
                    (nominal N m/A, current limits, zero current when the link is not ok)

Safety (issue 7): a status that is undecodable, names other joints, has other array lengths or
non-finite values is rejected and counted, never used; a status whose sequence number does not
increase is rejected and counted; when no new valid status has arrived for more than
``lcm.stale_status_ticks`` controller ticks the encoder commands zero current, and says so
(a warning when it happens, another when the link recovers).

:class:`LcmControllerLoop` runs the station and controller as the process next to the robot
(``afc-lcm-controller``): it ticks once per received status (lock-step, also what a real
robot needs) or on its own clock (real time), and publishes one command per tick.
"""

import logging
import subprocess
import sys
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.lcm import DrakeLcm
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem, TriggerType
from pydrake.systems.lcm import LcmPublisherSystem, LcmSubscriberSystem

from afc_drake import models, resources
from afc_drake.controllers.build import build_controller, connect_by_name
from afc_drake.lcm.config import LcmConfig
from afc_drake.lcm.lcmtypes import afc_robot_command_t, afc_robot_status_t
from afc_drake.plant.drives import torque_to_current
from afc_drake.scenario import ScenarioError, load_drive_table, load_scenario

_log = logging.getLogger(__name__)

#: The controller loop advances this far past each tick (s): far below any event spacing.
TICK_EPSILON_S = 1e-7
IMU_AXES = 3


# ------------------------------------------------------------------------------------------
# Pure functions: the protocol.


class RawLcmMessage:
    """An LCM message kept as its bytes: the value type of the status subscriber.

    ``LcmSubscriberSystem`` with a generated type decodes inside the simulator, so one
    malformed packet would throw out of ``AdvanceTo``; with this type the subscriber only
    stores bytes and :class:`StatusDecoder` decodes, rejects and counts.
    """

    __slots__ = ("data",)

    def __init__(self, data: bytes = b""):
        self.data = bytes(data)

    @classmethod
    def decode(cls, data):
        return cls(data)

    def encode(self) -> bytes:
        return self.data


def decode_or_none(lcm_type, data: bytes):
    """``lcm_type.decode(data)``, or None if the bytes are not such a message."""
    try:
        return lcm_type.decode(data)
    except Exception:  # noqa: BLE001  (LCM raises ValueError, struct.error, ...)
        return None


def joint_message_problem(msg, joint_names, arrays) -> Optional[str]:
    """Why ``msg`` cannot be used (wrong joint names, wrong lengths, non-finite), or None.

    ``arrays``: (field name, expected length or None for ``num_joints``) of the float arrays.
    """
    n = len(joint_names)
    if msg.num_joints != n:
        return f"num_joints is {msg.num_joints}, expected {n}"
    if tuple(msg.joint_names) != tuple(joint_names):
        wrong = [f"{a!r}!={b!r}" for a, b in zip(msg.joint_names, joint_names) if a != b]
        return f"joint_names differ from the robot's: {', '.join(wrong[:3])}"
    for name, size in arrays:
        values = np.asarray(getattr(msg, name), float)
        if len(values) != (n if size is None else size):
            return f"{name} has {len(values)} values, expected {n if size is None else size}"
        if not np.all(np.isfinite(values)):
            return f"{name} has non-finite values"
    return None


def decode_joint_message(lcm_type, data: bytes, joint_names, arrays):
    """``(msg, problem)``: the decoded ``lcm_type`` message and why it cannot be used (not such a
    message, or `joint_message_problem`), or None if it can."""
    msg = decode_or_none(lcm_type, data)
    if msg is None:
        return None, f"not an {lcm_type.__name__}"
    return msg, joint_message_problem(msg, joint_names, arrays)


STATUS_ARRAYS = (
    ("joint_position_rad", None),
    ("joint_velocity_rad_per_s", None),
    ("motor_current_a", None),
    ("imu_angular_velocity_rad_per_s", IMU_AXES),
    ("imu_linear_acceleration_m_per_s2", IMU_AXES),
)
COMMAND_ARRAYS = (("motor_current_a", None),)


def status_measurements(msg) -> np.ndarray:
    """[q (n), qdot (n), i (n), gyro (3), accel (3)] of a status, SI units."""
    return np.concatenate([np.asarray(getattr(msg, name), float) for name, _ in STATUS_ARRAYS])


def make_status(utime: int, sequence: int, joint_names, q, v, current, gyro, accel) -> afc_robot_status_t:
    msg = afc_robot_status_t()
    msg.utime, msg.sequence = int(utime), int(sequence)
    msg.num_joints = len(joint_names)
    msg.joint_names = list(joint_names)
    msg.joint_position_rad = [float(x) for x in q]
    msg.joint_velocity_rad_per_s = [float(x) for x in v]
    msg.motor_current_a = [float(x) for x in current]
    msg.imu_angular_velocity_rad_per_s = [float(x) for x in gyro]
    msg.imu_linear_acceleration_m_per_s2 = [float(x) for x in accel]
    return msg


def make_command(utime: int, sequence: int, status_sequence: int, joint_names, current) -> afc_robot_command_t:
    msg = afc_robot_command_t()
    msg.utime, msg.sequence, msg.status_sequence = int(utime), int(sequence), int(status_sequence)
    msg.num_joints = len(joint_names)
    msg.joint_names = list(joint_names)
    msg.motor_current_a = [float(x) for x in current]
    return msg


def tick_index(time_s: float, period_s: float) -> int:
    """Tick number of a time on the grid ``k * period_s``."""
    return int(round(time_s / period_s))


#: Named entries of StatusDecoder's bookkeeping (state) and ``bridge_counters`` output.
LINK_FIELDS = (
    "last_sequence",  # sequence of the last accepted status, -1 before the first
    "ticks_since_fresh",  # controller ticks since a new valid status was accepted
    "accepted_count",
    "malformed_count",  # undecodable, wrong names, wrong lengths, non-finite
    "out_of_sequence_count",  # sequence not greater than the last accepted (duplicates, replays)
    "missed_count",  # statuses skipped (sequence jumps)
    "stale_tick_count",  # ticks at which zero current was commanded because of staleness
    "link_ok",  # 1 while the last accepted status is at most stale_status_ticks old
)
_L = {name: i for i, name in enumerate(LINK_FIELDS)}


def initial_link(stale_limit_ticks: int) -> np.ndarray:
    book = np.zeros(len(LINK_FIELDS))
    book[_L["last_sequence"]] = -1
    book[_L["ticks_since_fresh"]] = stale_limit_ticks + 1
    return book


def link_step(book, data: bytes, is_new: bool, joint_names, stale_limit_ticks: int):
    """One controller tick of the status link.

    ``book``: the bookkeeping vector (``LINK_FIELDS``); ``data``: the status bytes held at the
    tick; ``is_new``: they differ from the bytes of the previous tick (an identical re-send is
    indistinguishable from no message and is not used twice).
    Returns (new book, measurements of an accepted status or None, event text or None).
    """
    book = np.array(book, float)
    measurements, event = None, None
    fresh = False
    if is_new and data:
        msg, problem = decode_joint_message(afc_robot_status_t, data, joint_names, STATUS_ARRAYS)
        if problem is not None:
            book[_L["malformed_count"]] += 1
            event = f"rejected status: {problem}"
        elif msg.sequence <= book[_L["last_sequence"]]:
            book[_L["out_of_sequence_count"]] += 1
            event = f"rejected status {msg.sequence}: not after the last accepted {int(book[_L['last_sequence']])}"
        else:
            if book[_L["last_sequence"]] >= 0:
                book[_L["missed_count"]] += msg.sequence - book[_L["last_sequence"]] - 1
            book[_L["last_sequence"]] = msg.sequence
            book[_L["accepted_count"]] += 1
            measurements = status_measurements(msg)
            fresh = True
    book[_L["ticks_since_fresh"]] = 0 if fresh else book[_L["ticks_since_fresh"]] + 1
    ok = book[_L["ticks_since_fresh"]] <= stale_limit_ticks
    if book[_L["link_ok"]] and not ok:
        event = (f"no new valid status for {int(book[_L['ticks_since_fresh']])} ticks "
                 f"(limit {stale_limit_ticks}): commanding zero current")
    elif ok and not book[_L["link_ok"]] and book[_L["accepted_count"]] > 1:
        event = "status link recovered: commanding the controller's torque again"
    if not ok and book[_L["accepted_count"]] > 0:
        book[_L["stale_tick_count"]] += 1
    book[_L["link_ok"]] = 1.0 if ok else 0.0
    return book, measurements, event


def command_currents(tau_nm, link_ok: bool, torque_per_amp_nm, current_limit_a) -> np.ndarray:
    """Motor currents (A) for the controller's torque: nominal factors and limits; zero current
    when the link is not ok; a non-finite torque gives zero current on that joint."""
    tau = np.asarray(tau_nm, float)
    if not link_ok:
        return np.zeros_like(tau)
    current = torque_to_current(np.where(np.isfinite(tau), tau, 0.0), torque_per_amp_nm, current_limit_a)
    return np.where(np.isfinite(tau), current, 0.0)


# ------------------------------------------------------------------------------------------
# Systems.


class StatusDecoder(LeafSystem):
    """Robot status bytes -> the measurement ports of the simulated station, with safety.

    Input ``robot_status`` (abstract ``RawLcmMessage``, from an ``LcmSubscriberSystem``).
    Once per controller tick (a periodic *unrestricted* update, offset 0, so that it runs before
    the controller's discrete updates of the same tick: no extra sample of delay), and on a
    forced update (the controller loop's first tick, before initialization), it runs
    :func:`link_step` and holds the last accepted measurements.
    Outputs (state): ``joint_position`` (n, rad), ``joint_velocity`` (n, rad/s),
    ``motor_current`` (n, A), and with ``imu``: ``imu_angular_velocity`` (3, rad/s),
    ``imu_linear_acceleration`` (3, m/s^2); ``link_ok`` (1), ``status_sequence`` (1, the last
    accepted), ``bridge_counters`` (``LINK_FIELDS``).
    """

    def __init__(self, joint_names, *, imu: bool, period_s: float, stale_limit_ticks: int):
        super().__init__()
        self._joints = tuple(joint_names)
        self._limit = int(stale_limit_ticks)
        n = len(self._joints)
        self._input = self.DeclareAbstractInputPort("robot_status", AbstractValue.Make(RawLcmMessage()))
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
        for name, index in (("link_ok", _L["link_ok"]), ("status_sequence", _L["last_sequence"])):
            self.DeclareVectorOutputPort(
                name, 1, lambda c, o, i=index: o.SetFromVector([c.get_discrete_state(self._book).value()[i]]),
                prerequisites_of_calc=book_ticket,
            )
        self.DeclareStateOutputPort("bridge_counters", self._book)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._tick)
        self.DeclareForcedUnrestrictedUpdateEvent(self._tick)

    def _tick(self, context, state) -> None:
        data = self._input.Eval(context).data
        last = context.get_abstract_state(self._bytes).get_value()
        book, measurements, event = link_step(
            context.get_discrete_state(self._book).value(), data, data != last, self._joints, self._limit
        )
        if event is not None:
            _log.warning("StatusDecoder t=%.3f s: %s", context.get_time(), event)
        state.get_mutable_abstract_state(self._bytes).set_value(data)
        state.get_mutable_discrete_state(self._book).SetFromVector(book)
        if measurements is not None:
            state.get_mutable_discrete_state(self._meas).SetFromVector(measurements)


class CommandEncoder(LeafSystem):
    """``joint_torque`` (n, N m) -> ``robot_command`` (abstract ``afc_robot_command_t``).

    Currents by :func:`command_currents` (nominal torque-per-amp factors, current limits, zero
    current while ``link_ok`` is 0). The command's ``sequence`` is the controller tick, its
    ``status_sequence`` the input ``status_sequence`` (the status the torque was computed from).
    """

    def __init__(self, joint_names, torque_per_amp_nm, current_limit_a, *, period_s: float):
        super().__init__()
        self._joints = tuple(joint_names)
        self._k = np.asarray(torque_per_amp_nm, float)
        self._i_max = np.asarray(current_limit_a, float)
        self._period = float(period_s)
        n = len(self._joints)
        tau = self.DeclareVectorInputPort("joint_torque", n)
        ok = self.DeclareVectorInputPort("link_ok", 1)
        seq = self.DeclareVectorInputPort("status_sequence", 1)
        self.DeclareAbstractOutputPort(
            "robot_command", lambda: AbstractValue.Make(afc_robot_command_t()), self._calc,
            prerequisites_of_calc={tau.ticket(), ok.ticket(), seq.ticket(), self.time_ticket()},
        )

    def _calc(self, context, output) -> None:
        k = tick_index(context.get_time(), self._period)
        current = command_currents(
            self.get_input_port(0).Eval(context), self.get_input_port(1).Eval(context)[0] > 0.5, self._k, self._i_max
        )
        output.set_value(make_command(
            round(k * self._period * 1e6), k, int(self.get_input_port(2).Eval(context)[0]),
            self._joints, current,
        ))


# ------------------------------------------------------------------------------------------
# The hardware station and the controller process.


def nominal_drive_factors(robot: str, joint_names):
    """(torque_per_amp_nm, current_limit_a) of the robot's drive table and model effort limits:
    the conversion factors the simulated station uses too."""

    table = load_drive_table(robot)
    k_nom = np.array([table.joints[j].torque_per_amp_nm for j in joint_names])
    plant = MultibodyPlant(0.0)
    models.add_robot(plant, robot)
    plant.Finalize()
    return k_nom, models.effort_limits(plant, joint_names) / k_nom


def robot_joint_names(robot: str) -> tuple:
    return {"humanoid": models.HUMANOID_JOINTS, "arm3dof": models.ARM_JOINTS}[robot]


@dataclass
class LcmStation:
    """The built LCM hardware station (same measurement port names as the simulated one)."""

    diagram: object
    joint_names: tuple
    torque_per_amp_nm: np.ndarray
    current_limit_a: np.ndarray
    subscriber: object
    decoder: StatusDecoder
    publisher: object


def make_lcm_station(scenario, lcm) -> LcmStation:
    """The controller's side of the LCM link of ``scenario`` (``scenario.lcm``) on ``lcm``.

    Input ``joint_torque`` (n, N m); outputs the measurement ports of the simulated station
    plus ``link_ok``, ``status_sequence``, ``bridge_counters``. The command publisher is
    triggered by ``ForcedPublish`` (the controller loop calls it once per tick, after the
    tick's updates): publishing at the end of the tick's step would send the previous tick's
    torque.
    """
    config = scenario.lcm
    joints = robot_joint_names(scenario.plant.robot)
    k_nom, i_max = nominal_drive_factors(scenario.plant.robot, joints)
    period = 1.0 / scenario.controller.rate_hz
    builder = DiagramBuilder()
    subscriber = builder.AddNamedSystem(
        "status_subscriber", LcmSubscriberSystem.Make(config.status_channel, RawLcmMessage, lcm)
    )
    decoder = builder.AddNamedSystem("status_decoder", StatusDecoder(
        joints, imu=scenario.plant.robot == "humanoid", period_s=period, stale_limit_ticks=config.stale_status_ticks,
    ))
    encoder = builder.AddNamedSystem("command_encoder", CommandEncoder(joints, k_nom, i_max, period_s=period))
    publisher = builder.AddNamedSystem("command_publisher", LcmPublisherSystem.Make(
        config.command_channel, afc_robot_command_t, lcm, publish_triggers={TriggerType.kForced},
    ))
    builder.Connect(subscriber.get_output_port(), decoder.get_input_port())
    builder.Connect(decoder.GetOutputPort("link_ok"), encoder.GetInputPort("link_ok"))
    builder.Connect(decoder.GetOutputPort("status_sequence"), encoder.GetInputPort("status_sequence"))
    builder.Connect(encoder.get_output_port(), publisher.get_input_port())
    builder.ExportInput(encoder.GetInputPort("joint_torque"), "joint_torque")
    for i in range(decoder.num_output_ports()):
        builder.ExportOutput(decoder.get_output_port(i), decoder.get_output_port(i).get_name())
    diagram = builder.Build()
    diagram.set_name("lcm_station")
    return LcmStation(diagram, joints, k_nom, i_max, subscriber, decoder, publisher)


def status_sequence_of(data: bytes) -> Optional[int]:
    msg = decode_or_none(afc_robot_status_t, data)
    return None if msg is None else int(msg.sequence)


def multicast_loopback_ok(lcm, timeout_s: float = 0.5) -> bool:
    """True if a message published on ``lcm`` comes back to this process within ``timeout_s``.

    Where a host has no multicast route, ``udpm://`` publishes into nothing after one warning;
    this probe detects it.
    """
    channel = f"AFC_LCM_PROBE_{id(lcm)}_{time.monotonic_ns()}"
    got = []
    lcm.Subscribe(channel, got.append)
    lcm.Publish(channel, b"probe")
    deadline = time.monotonic() + timeout_s
    while not got and time.monotonic() < deadline:
        lcm.HandleSubscriptions(10)
    return bool(got)


def make_lcm(config: LcmConfig) -> DrakeLcm:
    """A DrakeLcm on ``config.url``; warns (and says how to fix it) when multicast does not
    come back to this host."""
    lcm = DrakeLcm(config.url)
    if config.url.startswith("udpm://") and not multicast_loopback_ok(lcm):
        route = subprocess.run(["ip", "route", "get", "239.255.76.67"], capture_output=True, text=True, check=False)
        _log.warning(
            "LCM %s: a probe message did not come back within 0.5 s; this host probably has no "
            "multicast route (`ip route get 239.255.76.67`: %s). Messages go nowhere. On a robot "
            "computer add one, e.g. `sudo ip route add 224.0.0.0/4 dev lo` for loopback.",
            config.url, (route.stdout or route.stderr).strip() or "no answer",
        )
    return lcm


class LcmControllerLoop:
    """The controller process: the LCM station and the scenario's controller, ticked by status.

    One tick at controller time ``k / rate_hz``: advance the diagram just past it (the subscriber
    takes the newest status in; the tick's updates run, ``StatusDecoder`` first, then the
    controller's discrete blocks), and publish the command. ``tick()`` does one; :meth:`run` waits for each
    new status (lock-step and, for a real robot, the normal mode) or ticks on the wall clock.
    """

    def __init__(self, scenario, lcm):

        if scenario.lcm is None:
            raise ValueError("scenario has no 'lcm' section: the LCM controller needs one")
        self.scenario = scenario
        self.lcm = lcm
        self.period_s = 1.0 / scenario.controller.rate_hz
        builder = DiagramBuilder()
        self.station = make_lcm_station(scenario, lcm)
        station_sys = builder.AddNamedSystem("lcm_station", self.station.diagram)
        self.controller = builder.AddNamedSystem("controller", build_controller(scenario))
        connect_by_name(builder, station_sys, self.controller)
        self.diagram = builder.Build()
        self.diagram.set_name(f"lcm_controller_{scenario.name}")
        self._station_sys = station_sys
        self.simulator = Simulator(self.diagram)
        self._arrivals = []
        lcm.Subscribe(scenario.lcm.status_channel, self._arrivals.append)
        self.ticks = 0
        self.tick_wall_s = []

    def counters(self) -> dict:
        context = self._station_sys.GetMyContextFromRoot(self.simulator.get_context())
        values = self._station_sys.GetOutputPort("bridge_counters").Eval(context)
        return {name: int(v) for name, v in zip(LINK_FIELDS, values)}

    def _publisher_context(self):
        return self.station.publisher.GetMyContextFromRoot(self.simulator.get_context())

    def tick(self) -> None:
        start = time.perf_counter()
        self.lcm.HandleSubscriptions(0)
        if self.ticks == 0:
            # Before the controller's initialization events (EKF, sample holds) read the
            # measurements: the subscriber stores the first status, the decoder takes it in.
            context = self.simulator.get_mutable_context()
            for system in (self.station.subscriber, self.station.decoder):
                system.ExecuteForcedEvents(system.GetMyMutableContextFromRoot(context), publish=False)
            self.simulator.Initialize()
        # Just past the tick, so that all of its events run, also those whose time
        # (offset + k * period) rounds one ulp after k * period (the EKF's, offset = period).
        self.simulator.AdvanceTo(self.ticks * self.period_s + TICK_EPSILON_S)
        self.station.publisher.ForcedPublish(self._publisher_context())
        self.ticks += 1
        self.tick_wall_s.append(time.perf_counter() - start)

    def _wait_for_new_status(self, last_data: bytes, timeout_s: float) -> Optional[bytes]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.lcm.HandleSubscriptions(5)
            if self._arrivals and self._arrivals[-1] != last_data:
                data = self._arrivals[-1]
                self._arrivals.clear()
                return data
            self._arrivals.clear()
        return None

    def run(self) -> dict:
        """Ticks until the status of the scenario's duration has been answered; returns counters."""
        config = self.scenario.lcm
        last_tick = tick_index(self.scenario.duration, self.period_s)
        last_data = b""
        wall_start = None
        while True:
            if config.lockstep:
                data = self._wait_for_new_status(last_data, config.startup_timeout_s)
                if data is None:
                    raise TimeoutError(
                        f"no new status on {config.status_channel} for {config.startup_timeout_s} s "
                        f"(lcm.startup_timeout_s); last tick {self.ticks}"
                    )
                last_data = data
            else:
                if wall_start is None:
                    if self._wait_for_new_status(b"", config.startup_timeout_s) is None:
                        raise TimeoutError(f"no status on {config.status_channel} within {config.startup_timeout_s} s")
                    wall_start = time.monotonic()
                delay = wall_start + self.ticks * self.period_s - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            self.tick()
            answered = self.counters()["last_sequence"]
            if answered >= last_tick or self.ticks > last_tick + config.stale_status_ticks + 1:
                break
        return self.counters()


def load_lcm_scenario(path, scenario_text):
    """The scenario of ``path`` (a file or a shipped scenario's name) for an LCM program, or None
    after printing why it is invalid."""
    try:
        scenario = load_scenario(resources.scenario_path(path), scenario_text)
        if scenario.lcm is None:
            raise ScenarioError("lcm: the scenario has no 'lcm' section (use squat_lcm or stand_lcm, "
                                "or add one)")
    except (ScenarioError, resources.ResourceError) as e:
        print(f"error: {e}", file=sys.stderr)
        return None
    return scenario
