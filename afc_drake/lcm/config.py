"""The scenario's ``lcm:`` section: where and how the controller and the robot talk.

The protocol itself (messages, rules, timing) is in ``docs/protocol.md``."""

import math
from dataclasses import dataclass
from urllib.parse import parse_qs, urlsplit

DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"
#: The default channels are these prefixes followed by the robot's name (``_<name>``).
STATUS_CHANNEL_PREFIX = "AFC_ROBOT_STATUS"
COMMAND_CHANNEL_PREFIX = "AFC_ROBOT_COMMAND"
#: Robot instance ids are in [1, INSTANCE_ID_LIMIT) (exact as float64, like session ids).
INSTANCE_ID_LIMIT = 2**53


def url_ttl(url: str):
    """The ``ttl`` of a ``udpm://`` URL (an int), None if it names none, or a string saying why
    it is not an integer."""
    values = parse_qs(urlsplit(url).query).get("ttl")
    if not values:
        return None
    try:
        return int(values[-1])
    except ValueError:
        return f"ttl={values[-1]!r} is not an integer"


@dataclass
class LcmConfig:
    """The robot's LCM interface (scenario key ``lcm``); both processes read the same values."""

    #: LCM URL; ``memq://`` for one process with one shared transport (tests).
    url: str = DEFAULT_LCM_URL
    #: A ``udpm://`` URL must carry ``ttl=0`` (packets stay on this host) unless this is true.
    allow_network: bool = False
    #: Robot -> controller, ``afc_robot_status_t``, one per robot tick. Empty: the default,
    #: ``AFC_ROBOT_STATUS_<robot name>`` (:meth:`name_default_channels`, at loading).
    status_channel: str = ""
    #: Controller -> robot, ``afc_robot_command_t``, at most one per status answered. Empty: the
    #: default, ``AFC_ROBOT_COMMAND_<robot name>``.
    command_channel: str = ""
    #: The robot instance id, in [1, 2^53). The robot puts it in every status (0: it draws a
    #: random one at start); the controller binds only to that instance (0: to the first robot
    #: of its robot's name whose status it accepts).
    robot_instance_id: int = 0
    #: True: the simulated robot waits for the command answering each status before it simulates
    #: the tick (deterministic, the run of ``afc-simulate``). False: the robot runs on its wall
    #: clock and simulates each tick with the newest command received by then. The controller
    #: ticks once per new status in both modes.
    lockstep: bool = False
    #: Messages each side's LCM subscription holds between two ticks (bursts beyond it are lost
    #: inside LCM; the sequence gaps count them).
    queue_capacity: int = 256
    #: The controller polls LCM without sleeping while it waits for a status: its core stays
    #: awake and it answers sooner. It keeps one core busy: pin the
    #: controller and the robot to different cores (``--cpu``). False: it waits in ``select``.
    controller_spin_wait: bool = True
    #: Controller side: no new valid status for more than this many ticks -> zero current.
    stale_status_ticks: int = 3
    #: Robot side: no valid command for this many ticks -> damping-only mode, and the session it
    #: obeyed is released. A command must answer one of the last this-many statuses.
    command_timeout_ticks: int = 3
    #: Robot side: after releasing a silent session the robot keeps itself for that session this
    #: many more ticks (it may come back at once; another may not): a controller that stalls
    #: for a moment is not replaced by a second one started by mistake. A restarted controller
    #: (a new session) takes over after them.
    takeover_ticks: int = 40
    #: Robot side: a command with a current beyond this factor times the drive's limit is
    #: rejected as implausible; within it, currents are clamped to the limit.
    implausible_current_factor: float = 1.5
    #: Robot side, damping-only mode: joint torque -damping * qdot, N m s/rad: enough that the
    #: humanoid sinks and tips slowly instead of collapsing. Too high for light links (the law is
    #: explicit at the plant step).
    damping_nms_per_rad: float = 400.0
    #: Robot side, damping mode: stiffness (N m/rad) holding the joint positions of the moment
    #: the mode began, as the drives' own position loop would: stiff enough to keep the humanoid,
    #: stopped mid-squat, standing through a controller restart.
    hold_stiffness_nm_per_rad: float = 3000.0
    #: Real-time robot: if the command answering the last status has not arrived when a tick
    #: starts, it waits up to this fraction of a tick for it (the simulated robot needs the rest
    #: of the tick to simulate it) before it goes on with the command it holds.
    command_grace_fraction: float = 0.5
    #: Lock-step robot: wall time it waits for the command of a tick (after the first) before it
    #: goes on without.
    lockstep_timeout_s: float = 0.5
    #: Robot, while it waits for a command: the current status is re-sent at this wall period (s).
    resend_period_s: float = 0.05
    #: Robot: wall time it waits, at tick 0, for the first valid command (the controller compiles
    #: its kernels before it listens, which takes long on a cold cache); the controller: wall time it
    #: waits for the first status.
    startup_timeout_s: float = 600.0
    #: Controller: its budget from receiving a status to publishing the command, as a fraction of
    #: the tick (ticks over it are counted as deadline misses).
    deadline_fraction: float = 0.5
    #: Controller, before its first command: the start-up checks use up to this many statuses
    #: (fewer when the robot waits for an answer: at status 0 it has one; docs/protocol.md).
    startup_statuses: int = 20
    #: Start-up check: the largest angle (rad) between the accelerometer's mean and the specific
    #: force the description's IMU frame expects at rest (gravity's reaction, up).
    startup_gravity_angle_rad: float = 0.35
    #: Start-up check: the largest relative difference between that mean's magnitude and g.
    startup_gravity_magnitude_fraction: float = 0.25
    #: Start-up check: the largest |joint velocity| (rad/s) a robot at rest may report.
    startup_joint_velocity_rad_per_s: float = 0.5
    #: Controller: a robot whose measured joint positions differ from the scenario's initial pose
    #: (``plant.initial``) by more than ``start_pose_tolerance_rad`` on some joint: the balance
    #: controller's CoM reference starts from the measured pose (true), or the controller refuses
    #: to start (false; also a walk, which cannot start elsewhere). Within it, the scenario's pose
    #: (a lock-step run then repeats the direct simulation).
    start_from_measured_pose: bool = True
    #: See ``start_from_measured_pose`` (rad).
    start_pose_tolerance_rad: float = 0.01

    def name_default_channels(self, robot_name: str) -> None:
        """Sets the channels left empty to their defaults for ``robot_name``."""
        if not self.status_channel:
            self.status_channel = f"{STATUS_CHANNEL_PREFIX}_{robot_name}"
        if not self.command_channel:
            self.command_channel = f"{COMMAND_CHANNEL_PREFIX}_{robot_name}"

    def validate(self, where: str = "lcm") -> None:
        if not self.url.startswith(("udpm://", "memq://")):
            raise ValueError(f"{where}.url must be a udpm:// or memq:// LCM URL, got {self.url!r}")
        if self.url.startswith("udpm://") and not self.allow_network:
            ttl = url_ttl(self.url)
            if ttl != 0:
                said = "names no ttl" if ttl is None else (ttl if isinstance(ttl, str) else f"has ttl={ttl}")
                raise ValueError(
                    f"{where}.url {self.url!r} {said}: a udpm:// URL must end in '?ttl=0' (packets stay on "
                    f"this host), or set {where}.allow_network: true to send robot commands over the network")
        if self.status_channel and self.status_channel == self.command_channel:
            raise ValueError(f"{where}.command_channel must differ from {where}.status_channel")
        if not 0 <= self.robot_instance_id < INSTANCE_ID_LIMIT:
            raise ValueError(f"{where}.robot_instance_id must be in [1, 2^53), or 0 for a random one, "
                             f"got {self.robot_instance_id}")
        for name in ("stale_status_ticks", "command_timeout_ticks", "queue_capacity", "startup_statuses"):
            if getattr(self, name) < 1:
                raise ValueError(f"{where}.{name} must be >= 1, got {getattr(self, name)}")
        if self.takeover_ticks < 0:
            raise ValueError(f"{where}.takeover_ticks must be >= 0, got {self.takeover_ticks}")
        for name in ("damping_nms_per_rad", "hold_stiffness_nm_per_rad"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{where}.{name} must be finite and >= 0, got {value}")
        value = self.implausible_current_factor
        if not (math.isfinite(value) and value >= 1.0):
            raise ValueError(f"{where}.implausible_current_factor must be finite and >= 1, got {value}")
        value = self.deadline_fraction
        if not (math.isfinite(value) and 0 < value <= 1):
            raise ValueError(f"{where}.deadline_fraction must be in (0, 1], got {value}")
        value = self.command_grace_fraction
        if not (math.isfinite(value) and 0 <= value < 1):
            raise ValueError(f"{where}.command_grace_fraction must be in [0, 1), got {value}")
        for name in ("startup_gravity_angle_rad", "startup_gravity_magnitude_fraction",
                     "startup_joint_velocity_rad_per_s", "start_pose_tolerance_rad"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{where}.{name} must be finite and > 0, got {value}")
        for name in ("lockstep_timeout_s", "resend_period_s", "startup_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{where}.{name} must be finite and > 0 s, got {value}")
