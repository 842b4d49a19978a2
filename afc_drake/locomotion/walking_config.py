"""``controller.walking``: the walk (how many footsteps, where, and when) and its swing-foot task.

The settings of the footstep plan (`footsteps`), the DCM plan (`dcm_plan`) and the block that
outputs them (`walking_reference.WalkingReference`); one dataclass that each of them reads.
"""

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from afc_drake.locomotion.contact_schedule import ContactDetectionConfig
from afc_drake.locomotion.swing_foot import SwingFootConfig

FEET = ("left", "right")


@dataclass
class WalkingPlanConfig:
    """``controller.walking``: the walk (how many footsteps, where, and when) and its swing-foot
    task. ``enabled: false`` (the default): the balance controller squats (``reference``)."""

    #: Walk instead of the squat reference.
    enabled: bool = False
    #: The swing-foot PD (`swing_foot.SwingFootTask`).
    swing_foot: SwingFootConfig = field(default_factory=SwingFootConfig)
    #: Touch-downs from the estimated sole wrench (`contact_schedule.ContactScheduler`).
    contact_detection: ContactDetectionConfig = field(default_factory=ContactDetectionConfig)
    #: The base orientation as an angular-acceleration task while walking
    #: (`task_wrench.task_space_wrench`): K_p, 1/s^2, and K_d, 1/s.
    base_kp_per_s2: float = 100.0
    base_kd_per_s: float = 20.0

    #: Number of footsteps, the last of which only closes the feet (>= 1).
    steps: int = 10
    #: Forward advance of each footstep ahead of the stance foot, m (0 = walking in place,
    #: < 0 = backwards).
    step_length_m: float = 0.15
    #: Lateral distance between the feet's centres, m; None = the initial width. (Optional, not
    #: ``float | None``: `yaml_schema.check_schema` knows typing.Union.)
    step_width_m: Optional[float] = None  # noqa: UP045
    #: Yaw change of the heading per footstep, rad (> 0 turns left).
    turn_rad: float = 0.0
    #: Single-support time of one footstep (the swing), s.
    step_duration_s: float = 0.8
    #: Double-support time between two footsteps, s.
    double_support_s: float = 0.2
    #: Apex of the swing foot above its lift-off / touch-down height, m.
    step_height_m: float = 0.05
    #: Downward speed at which the swing foot meets the ground, m/s (0 = at rest). Too fast a
    #: landing jolts the stance transfer.
    landing_speed_mps: float = 0.0
    #: Standing time before the first weight shift, s.
    start_delay_s: float = 1.0
    #: Time of the first shift of weight onto the first stance foot, s.
    initial_double_support_s: float = 1.0
    #: Time of the last shift of weight, back to the feet's midpoint, s.
    final_double_support_s: float = 1.0
    #: The foot that swings first: "left" or "right".
    first_swing_foot: str = "left"

    #: Largest |turn_rad| accepted, rad.
    MAX_TURN_RAD = math.pi / 4

    def validate(self) -> None:
        if isinstance(self.steps, bool) or not isinstance(self.steps, (int, np.integer)):
            raise ValueError(  # noqa: TRY004 (a config error, like the others)
                f"controller.walking.steps must be an integer >= 1, got {self.steps!r}"
            )
        if not self.steps >= 1:
            raise ValueError(f"controller.walking.steps must be >= 1, got {self.steps}")
        if not math.isfinite(self.step_length_m):
            raise ValueError(f"controller.walking.step_length_m must be finite, got {self.step_length_m}")
        if self.step_width_m is not None and not (
            math.isfinite(self.step_width_m) and self.step_width_m > 0.0
        ):
            raise ValueError(
                f"controller.walking.step_width_m must be > 0 (or None = the initial width), "
                f"got {self.step_width_m}"
            )
        if not abs(self.turn_rad) <= self.MAX_TURN_RAD:
            raise ValueError(
                f"controller.walking.turn_rad must be in [-pi/4, pi/4] (per step), got {self.turn_rad}"
            )
        for name in (
            "step_duration_s",
            "double_support_s",
            "initial_double_support_s",
            "final_double_support_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"controller.walking.{name} must be > 0 (and finite), got {value}")
        for name in ("step_height_m", "start_delay_s", "base_kp_per_s2", "base_kd_per_s", "landing_speed_mps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"controller.walking.{name} must be >= 0 (and finite), got {value}")
        self.swing_foot.validate("controller.walking.swing_foot")
        self.contact_detection.validate("controller.walking.contact_detection")
        if self.contact_detection.release_speed_mps > 0.0 and not self.swing_foot.stance_hold:
            raise ValueError("controller.walking.contact_detection.release_speed_mps (a released sole is held "
                             "where it stood) needs controller.walking.swing_foot.stance_hold: true")
        if self.first_swing_foot not in FEET:
            raise ValueError(
                f"controller.walking.first_swing_foot must be 'left' or 'right', got {self.first_swing_foot!r}"
            )

    @property
    def first_liftoff_time_s(self) -> float:
        """Lift-off of the first footstep, s."""
        return self.start_delay_s + self.initial_double_support_s

    @property
    def end_time_s(self) -> float:
        """End of the final double support: the CoP is at the final midpoint, s."""
        return (
            self.first_liftoff_time_s
            + self.steps * self.step_duration_s
            + (self.steps - 1) * self.double_support_s
            + self.final_double_support_s
        )
