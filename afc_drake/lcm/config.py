"""The scenario's ``lcm:`` section: where and how the controller and the robot talk.

The protocol itself (messages, rules) is in ``docs/protocol.md``."""

import math
from dataclasses import dataclass

DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"


@dataclass
class LcmConfig:
    """The robot's LCM interface (scenario key ``lcm``); both processes read the same values."""

    #: LCM URL; ``memq://`` for one process with one shared DrakeLcm (tests).
    url: str = DEFAULT_LCM_URL
    #: Robot -> controller, ``afc_robot_status_t``, one per robot tick.
    status_channel: str = "AFC_ROBOT_STATUS"
    #: Controller -> robot, ``afc_robot_command_t``, one per status answered.
    command_channel: str = "AFC_ROBOT_COMMAND"
    #: True: the simulated robot advances one tick per command (deterministic); the controller
    #: ticks once per status in both modes. False: the robot runs on its wall clock.
    lockstep: bool = False
    #: Controller side: no new valid status for more than this many ticks -> zero current.
    stale_status_ticks: int = 3
    #: Robot side: no valid command for this many ticks -> damping-only mode. A command that
    #: answers a status older than this many ticks is rejected as stale.
    command_timeout_ticks: int = 3
    #: Robot side, damping-only mode: joint torque -damping * qdot, N m s/rad. 400 lets the
    #: humanoid sink and tip slowly (~3 cm, 0.26 rad in 2 s from the bent-knee stance); 30 lets
    #: it collapse in 1 s. Too high for light links (the law is explicit at the plant step).
    damping_nms_per_rad: float = 400.0
    #: Lock-step robot: wall time it waits for the command of a tick before going on without.
    lockstep_timeout_s: float = 0.5
    #: Lock-step robot: while waiting, the current status is re-sent at this wall period (s).
    resend_period_s: float = 0.05
    #: Both sides: wall time to wait for the other side's first message, and the controller's
    #: wait for a status before it gives up.
    startup_timeout_s: float = 60.0

    def validate(self, where: str = "lcm") -> None:
        if not self.url.startswith(("udpm://", "memq://")):
            raise ValueError(f"{where}.url must be a udpm:// or memq:// LCM URL, got {self.url!r}")
        for name in ("status_channel", "command_channel"):
            if not getattr(self, name):
                raise ValueError(f"{where}.{name} must be a non-empty channel name")
        if self.status_channel == self.command_channel:
            raise ValueError(f"{where}.command_channel must differ from {where}.status_channel")
        for name in ("stale_status_ticks", "command_timeout_ticks"):
            if getattr(self, name) < 1:
                raise ValueError(f"{where}.{name} must be >= 1 tick, got {getattr(self, name)}")
        for name in ("damping_nms_per_rad",):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{where}.{name} must be finite and >= 0, got {value}")
        for name in ("lockstep_timeout_s", "resend_period_s", "startup_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{where}.{name} must be finite and > 0 s, got {value}")
