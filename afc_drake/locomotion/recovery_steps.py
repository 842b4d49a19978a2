"""Recovery steps: stand, and step where the capture point says when a push would topple the robot.

The counterpart of `walking_reference` for a robot that is not told to walk: a thin Drake
`LeafSystem`, `RecoveryStepReference`, with the walk's outputs, and pure kernels beside it
(numpy only). Symbols as in `dcm_plan` (world frame, xy unless said otherwise; xi the
DCM ``c + cdot / omega``, p the CoP, omega ``sqrt(g / z0)``). Rules, defined in
docs/equations.md ("Recovery steps"):

    (R1)  trigger: a step starts when the estimated DCM comes within ``trigger_margin_m`` of the
          support polygon's edge, ``max_e n_e . (xi - a_e) > -trigger_margin_m``
          (`numerics.planar.distance_beyond_edges`);
    (R2)  which foot: the one on the side the DCM has gone to swings; the other stands with its
          CoP at the point of its sole nearest xi (`nearest_point_in_sole`);
    (R3)  the plan: CoP knots from the trigger to the new feet's midpoint, the DCM and CoM in
          `dcm_plan`'s closed form, the CoM lowered by ``crouch_m`` for the swing;
    (R4)  the capture step: the plan's ``xi(t0) = b + A f`` is affine in the footstep f, and
          ``f = A^-1 (xi - b)`` starts it at the measured DCM;
    (R5)  timing: the longest of ``swing_durations_s`` whose footstep is in reach (`in_reach`),
          else the shortest, clamped, and with ``stand_while_inside`` not while the DCM is still
          inside the polygon;
    (R6)  step adjustment: (R4) re-solved at every tick of the swing from the measured state.

After the touch-down (R1) is checked again on the new feet, up to ``max_steps``; when a plan is
over the robot stands where it ended, over its new feet (crouched, unless ``rise``).
"""

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from pydrake.systems.framework import LeafSystem

from afc_drake.balance.com_reference import septic_blend
from afc_drake.locomotion.dcm_plan import DcmPlan
from afc_drake.locomotion.footsteps import Footstep, sole_pose_xyz_yaw
from afc_drake.locomotion.walking_config import FEET, WalkingPlanConfig
from afc_drake.locomotion.walking_reference import SAMPLE_SIZE, WalkingPlan, declare_sample_outputs
from afc_drake.numerics.constants import GRAVITY_MPS2
from afc_drake.numerics.planar import (
    convex_hull,
    distance_beyond_edges,
    lateral_xy,
    mean_yaw,
    planar_rotation,
)
from afc_drake.yaml_schema import check_numbers


@dataclass
class RecoveryStepConfig:
    """``controller.recovery_steps``: with ``enabled: true`` (and
    ``controller.walking.enabled``) the robot does not walk the footstep plan of
    ``controller.walking``: it stands, and steps when a push moves its DCM out of the support
    polygon ((R1)-(R6) of docs/equations.md). The swing-foot task, touch-down detection, step
    height and landing speed are ``controller.walking``'s."""

    enabled: bool = False
    #: (R1): a step starts when the DCM is within this distance of the polygon's edge (or beyond
    #: it), m.
    trigger_margin_m: float = 0.02
    #: No step before this time (the estimator's first settling), s.
    enable_after_s: float = 0.5
    #: (R3): time from the trigger to the swing foot's lift-off, s.
    weight_shift_s: float = 0.05
    #: (R5): candidate swing durations, s.
    swing_durations_s: list[float] = field(default_factory=lambda: [0.4, 0.5])
    #: (R3): time from the touch-down to the CoP at the new foot (and its load share at 1), s.
    landing_shift_s: float = 0.1
    #: (R3): time from there to the CoP at the new feet's midpoint, s.
    final_double_support_s: float = 1.0
    #: (R2): the stance CoP's distance inside its sole's toe and heel, and inside its sides, m
    #: (the nearer the side, the less the DCM runs sideways in the swing, and the narrower the
    #: step).
    cop_margin_m: float = 0.05
    cop_lateral_margin_m: float = 0.05
    #: (R5): reach of a footstep from the stance foot (stance sole frame), m.
    max_forward_m: float = 0.35
    max_backward_m: float = 0.25
    min_width_m: float = 0.15
    max_width_m: float = 0.4
    #: Largest horizontal distance of a footstep from the planned CoM at its touch-down, m (a
    #: leg's reach: REEM-C's legs are nearly straight at its standing height).
    max_reach_m: float = 0.28
    #: The CoM goes down by this much over the swing, m: it lengthens the reach of the stepping
    #: leg.
    crouch_m: float = 0.06
    #: Rise back to the standing height once the CoP is at the new feet's midpoint (false: stay
    #: down; a wide stance may not reach the standing height with bent knees).
    rise: bool = False
    #: (R6): re-solve the footstep from the measured DCM at every tick of the swing, up to
    #: ``freeze_before_touchdown_s`` before its touch-down.
    step_adjustment: bool = True
    freeze_before_touchdown_s: float = 0.1
    #: Least double support after a touch-down before another step may start, s.
    min_double_support_s: float = 0.1
    #: Most recovery steps in a run.
    max_steps: int = 4
    #: (R5): no step whose footstep is out of reach while the DCM is still inside the support
    #: polygon.
    stand_while_inside: bool = True

    def validate(self, where: str = "controller.recovery_steps") -> None:
        check_numbers(self, where,
                      non_negative=("trigger_margin_m", "enable_after_s", "cop_margin_m", "cop_lateral_margin_m",
                                    "max_backward_m", "min_double_support_s", "crouch_m", "freeze_before_touchdown_s"),
                      positive=("weight_shift_s", "landing_shift_s", "final_double_support_s", "max_forward_m",
                                "min_width_m", "max_width_m", "max_reach_m"))
        durations = np.asarray(self.swing_durations_s, dtype=float)
        if durations.ndim != 1 or durations.size == 0 or not np.all(np.isfinite(durations) & (durations > 0.0)):
            raise ValueError(f"{where}.swing_durations_s must be a non-empty list of durations > 0 s, "
                             f"got {self.swing_durations_s!r}")
        if not self.min_width_m < self.max_width_m:
            raise ValueError(f"{where}.min_width_m ({self.min_width_m}) must be < max_width_m ({self.max_width_m})")
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int) or self.max_steps < 1:
            raise ValueError(f"{where}.max_steps must be an integer >= 1, got {self.max_steps!r}")


# ------------------------------------------------------------------------------------------
# Geometry.


def sole_corners_xy(pose_xyz_yaw, rectangle) -> np.ndarray:
    """The 4 corners (4, 2) in world of a sole at ``(x, y, z, yaw)`` with the rectangle
    ``(x_min, x_max, y_min, y_max)`` of its sole frame."""
    x0, x1, y0, y1 = rectangle
    local = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    return np.asarray(pose_xyz_yaw, float)[:2] + local @ planar_rotation(pose_xyz_yaw[3]).T


def nearest_point_in_sole(point, pose_xyz_yaw, rectangle, margin_m: float, lateral_margin_m=None) -> np.ndarray:
    """The point of the sole's rectangle, shrunk by ``margin_m`` at its toe and heel and by
    ``lateral_margin_m`` (None: ``margin_m``) at its sides, nearest ``point`` (xy, world, m)."""
    x0, x1, y0, y1 = rectangle
    my = margin_m if lateral_margin_m is None else lateral_margin_m
    lo = np.array([min(x0 + margin_m, 0.5 * (x0 + x1)), min(y0 + my, 0.5 * (y0 + y1))])
    hi = np.array([max(x1 - margin_m, 0.5 * (x0 + x1)), max(y1 - my, 0.5 * (y0 + y1))])
    rotation = planar_rotation(pose_xyz_yaw[3])
    origin = np.asarray(pose_xyz_yaw, float)[:2]
    local = np.clip(rotation.T @ (np.asarray(point, float) - origin), lo, hi)
    return origin + rotation @ local


# ------------------------------------------------------------------------------------------
# The plan.


@dataclass(frozen=True)
class RecoveryStart:
    """What a recovery plan is built from: a tick and the measured state then, and, for a plan
    re-solved during its swing (R6), what the trigger's plan fixed."""

    time_s: float
    com_xy: np.ndarray  # the measured CoM, m
    dcm_xy: np.ndarray  # the measured DCM, m
    feet: dict  # foot -> (x, y, z, yaw), the soles where they stood at the trigger
    trigger_s: float = math.nan  # the trigger's tick, s (NaN: time_s is the trigger)
    foot: float = math.nan  # the swing foot's index in FEET (NaN: chosen by (R2))
    swing_s: float = math.nan  # the swing's duration, s (NaN: chosen by (R5))
    stance_cop_xy: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))  # p_s, m

    @property
    def trigger_time_s(self) -> float:
        return self.time_s if math.isnan(self.trigger_s) else self.trigger_s

    def to_vector(self) -> np.ndarray:
        return np.r_[self.time_s, self.com_xy, self.dcm_xy, self.feet["left"], self.feet["right"],
                     self.trigger_s, self.foot, self.swing_s, self.stance_cop_xy]

    @classmethod
    def from_vector(cls, v) -> "RecoveryStart":
        v = np.asarray(v, dtype=float)
        return cls(float(v[0]), v[1:3].copy(), v[3:5].copy(), {"left": v[5:9].copy(), "right": v[9:13].copy()},
                   float(v[13]), float(v[14]), float(v[15]), v[16:18].copy())


START_SIZE = 18


def swing_foot(dcm_xy, feet) -> str:
    """(R2): the foot on the side the DCM has gone to from the feet's midpoint."""
    left, right = np.asarray(feet["left"], float), np.asarray(feet["right"], float)
    yaw = mean_yaw(left[3], right[3])
    lateral = lateral_xy(yaw)
    return "left" if (np.asarray(dcm_xy) - 0.5 * (left[:2] + right[:2])) @ lateral >= 0.0 else "right"


def _dcm_plan(start: RecoveryStart, p0, stance_cop, footstep_xy, stance_xy, swing_s, config, omega) -> DcmPlan:
    """(R3)'s DCM plan from ``start.time_s`` (the knots before it dropped: a plan re-solved in
    the swing (R6) starts with the stance CoP)."""
    t_lo = start.trigger_time_s + config.weight_shift_s
    t_td = t_lo + swing_s
    t_on = t_td + config.landing_shift_s
    end = 0.5 * (np.asarray(footstep_xy) + np.asarray(stance_xy))
    knots = [(start.time_s, p0)] + [
        (t, p) for t, p in ((t_lo, stance_cop), (t_td, stance_cop), (t_on, footstep_xy),
                            (t_on + config.final_double_support_s, end))
        if t > start.time_s + 1e-9]
    return DcmPlan([k[0] for k in knots], [k[1] for k in knots], omega, start.com_xy)


def in_reach(footstep_xy, stance_pose, side: float, config: RecoveryStepConfig, com_xy=None) -> np.ndarray:
    """The footstep clamped into the reach of (R5): into the disk of ``max_reach_m`` about
    ``com_xy`` (the planned CoM at the touch-down; None: no disk), then into the box about the
    stance sole (``side`` = +1 for a left footstep, -1 for a right one), which wins."""
    step = np.asarray(footstep_xy, float)
    if com_xy is not None:
        away = step - np.asarray(com_xy, float)
        distance = float(np.linalg.norm(away))
        if distance > config.max_reach_m:
            step = np.asarray(com_xy, float) + away * (config.max_reach_m / distance)
    rotation = planar_rotation(stance_pose[3])
    local = rotation.T @ (step - stance_pose[:2])
    local[0] = np.clip(local[0], -config.max_backward_m, config.max_forward_m)
    local[1] = side * np.clip(side * local[1], config.min_width_m, config.max_width_m)
    return stance_pose[:2] + rotation @ local


@dataclass(frozen=True)
class RecoveryPlan(WalkingPlan):
    """A `WalkingPlan` whose CoM goes down by ``crouch_m`` from the trigger to the touch-down,
    stays down until the CoP is at the new feet's midpoint, and rises back over the same time
    again (``crouch_times_s``: the trigger, the touch-down, the rise's start and its end, s),
    each a rest-to-rest `septic_blend`."""

    crouch_m: float = 0.0
    crouch_times_s: tuple = (0.0, 1.0, 2.0, 3.0)
    rise: bool = True
    #: What the plan was built from, with the foot, swing and stance CoP it chose.
    start: Optional[RecoveryStart] = None  # noqa: UP045
    #: (R5): the footstep (R4) solved for lies within reach (false: it was clamped into it).
    reachable: bool = True

    def sample(self, t: float) -> np.ndarray:
        out = super().sample(t)
        start, bottom, rise, end = self.crouch_times_s
        if self.crouch_m and t >= bottom and not self.rise:  # stays down
            out[2] = self.initial_com_m[2] - self.crouch_m
            out[5] = out[8] = 0.0
            return out
        if self.crouch_m and start <= t < end:
            down = t < bottom
            a, b = (start, bottom) if down else (rise, end)
            s = septic_blend(min(max((t - a) / (b - a), 0.0), 1.0))
            sign = -1.0 if down else 1.0
            z = self.initial_com_m[2] - self.crouch_m * (s[0] if down else 1.0 - s[0])
            out[2] = z
            out[5] = sign * self.crouch_m * s[1] / (b - a)
            out[8] = sign * self.crouch_m * s[2] / (b - a) ** 2
        return out


def plan_recovery(start: RecoveryStart, walking: WalkingPlanConfig, config: RecoveryStepConfig,
                  rectangles: dict, com_height_m: float, ground_height_m: float, com_z_m: float,
                  omega: float) -> WalkingPlan:
    """The `WalkingPlan` of one recovery step from ``start`` ((R2)-(R5)); ``rectangles``: foot
    -> its sole rectangle ``(x_min, x_max, y_min, y_max)``."""
    replan = not math.isnan(start.foot)
    foot = FEET[int(start.foot)] if replan else swing_foot(start.dcm_xy, start.feet)
    stance = "right" if foot == "left" else "left"
    stance_pose = np.asarray(start.feet[stance], float)
    side = 1.0 if foot == "left" else -1.0
    if replan and start.time_s > start.trigger_time_s:  # (R6): in the swing, on the stance CoP
        p0 = p_s = np.asarray(start.stance_cop_xy, float)
    else:
        p0 = min((nearest_point_in_sole(start.dcm_xy, start.feet[f], rectangles[f], config.cop_margin_m)
                  for f in FEET), key=lambda p: float(np.linalg.norm(p - start.dcm_xy)))
        p_s = nearest_point_in_sole(start.dcm_xy, stance_pose, rectangles[stance], config.cop_margin_m,
                                    config.cop_lateral_margin_m)
    chosen = None
    for swing_s in [start.swing_s] if replan else sorted(config.swing_durations_s, reverse=True):
        # (R4): xi_plan(t0) = b + A f, A from unit footsteps (f enters linearly).
        b = _dcm_plan(start, p0, p_s, np.zeros(2), stance_pose[:2], swing_s, config, omega).dcm_knots[0]
        A = np.column_stack([
            _dcm_plan(start, p0, p_s, e, stance_pose[:2], swing_s, config, omega).dcm_knots[0] - b
            for e in np.eye(2)])
        footstep = np.linalg.solve(A, start.dcm_xy - b)
        touchdown = start.trigger_time_s + config.weight_shift_s + swing_s
        dcm = _dcm_plan(start, p0, p_s, footstep, stance_pose[:2], swing_s, config, omega)
        reached = in_reach(footstep, stance_pose, side, config, dcm.at(touchdown)[0])
        in_reach_as_solved = np.allclose(reached, footstep, atol=1e-9)
        chosen = (swing_s, reached, dcm if in_reach_as_solved else None)
        if in_reach_as_solved:
            break
    swing_s, footstep, dcm = chosen
    reachable = dcm is not None
    if dcm is None:  # clamped: the plan of the footstep it can reach
        dcm = _dcm_plan(start, p0, p_s, footstep, stance_pose[:2], swing_s, config, omega)
    trigger = start.trigger_time_s
    lift_off = trigger + config.weight_shift_s
    step_config = dataclasses.replace(
        walking, steps=1, start_delay_s=trigger, initial_double_support_s=config.weight_shift_s,
        step_duration_s=swing_s, final_double_support_s=config.landing_shift_s)
    step = Footstep(foot, float(footstep[0]), float(footstep[1]), float(stance_pose[3]), lift_off + swing_s, lift_off)
    return RecoveryPlan(
        crouch_m=float(config.crouch_m),
        rise=bool(config.rise),
        crouch_times_s=(trigger, lift_off + swing_s, lift_off + swing_s + config.landing_shift_s
                        + config.final_double_support_s,
                        lift_off + swing_s + config.landing_shift_s + 2.0 * config.final_double_support_s),
        config=step_config,
        footsteps=(step,),
        left_initial=np.asarray(start.feet["left"], float),
        right_initial=np.asarray(start.feet["right"], float),
        ground_height_m=float(ground_height_m),
        initial_com_m=np.array([start.com_xy[0], start.com_xy[1], com_z_m]),
        start=RecoveryStart(start.time_s, start.com_xy, start.dcm_xy, start.feet, trigger, float(FEET.index(foot)),
                            float(swing_s), np.asarray(p_s, float)),
        com_height_m=float(com_height_m),
        omega=float(omega),
        dcm=dcm,
        reachable=reachable,
    )


def standing_sample(com_m, left_pose) -> np.ndarray:
    """The reference of a robot standing still (`walking_reference.SAMPLE_LAYOUT`): the CoM at
    ``com_m`` at rest, both soles loaded, the DCM and CoP under the CoM."""
    out = np.zeros(SAMPLE_SIZE)
    out[0:3] = com_m
    out[9:11] = 1.0
    out[11:14] = np.asarray(left_pose, float)[:3]
    out[20] = left_pose[3]
    out[23] = -1.0
    out[24:26] = com_m[:2]
    out[26:28] = com_m[:2]
    out[28:30] = np.nan
    return out


class RecoveryStepReference(LeafSystem):
    """Standing reference that steps when pushed ((R1)-(R6)); its outputs are those of
    `walking_reference.WalkingReference` (same names, sizes and units).

    Input ports:
        com_position_m: 3, the estimated CoM (world), m.
        com_velocity_mps: 3, its velocity (world), m/s.
    Output ports: as `WalkingReference`, plus
        recovery_step_count: 1, the recovery steps started so far.

    Discrete state (updated at ``sample_period_s``): the held sample (30), the step count, and
    the `RecoveryStart` of the last plan (`START_SIZE`; NaN time before the first). The plan is rebuilt
    from that start when needed (a cache keyed by its values: it depends on them only).

    Args:
        walking: ``controller.walking`` (swing height, landing speed, contact detection).
        config: ``controller.recovery_steps``.
        left_sole_pose, right_sole_pose: initial soles (world RigidTransforms or (x, y, yaw) at
            ``sole_height_m``).
        initial_com_m: the initial CoM (3, world), m: the standing reference and z0.
        sole_rectangles_m: (2, 4), the (left, right) sole rectangles (x_min, x_max, y_min, y_max).
    """

    def __init__(self, walking: WalkingPlanConfig, config: RecoveryStepConfig, left_sole_pose, right_sole_pose,
                 initial_com_m, sole_rectangles_m, *, sample_period_s: float, sole_height_m: float = 0.0,
                 gravity_mps2: float = GRAVITY_MPS2):
        super().__init__()
        config.validate()
        self._walking, self._config = walking, config
        feet = {"left": sole_pose_xyz_yaw(left_sole_pose, sole_height_m),
                "right": sole_pose_xyz_yaw(right_sole_pose, sole_height_m)}
        self._rectangles = {f: np.asarray(r, float) for f, r in zip(FEET, np.asarray(sole_rectangles_m, float))}
        self._com0 = np.asarray(initial_com_m, dtype=float).reshape(3)
        self._ground = 0.5 * (feet["left"][2] + feet["right"][2])
        self._z0 = float(self._com0[2] - self._ground)
        if not self._z0 > 0.0:
            raise ValueError(f"initial_com_m must be above the soles, got a height of {self._z0} m")
        self._omega = math.sqrt(gravity_mps2 / self._z0)
        self._initial_feet = feet
        self._plans: dict = {}
        self._com = self.DeclareVectorInputPort("com_position_m", 3)
        self._com_velocity = self.DeclareVectorInputPort("com_velocity_mps", 3)
        nothing = RecoveryStart(math.nan, np.zeros(2), np.zeros(2), feet).to_vector()
        initial = np.r_[standing_sample(self._com0, feet["left"]), 0.0, nothing]
        self._state = self.DeclareDiscreteState(initial)
        self.DeclarePeriodicDiscreteUpdateEvent(sample_period_s, 0.0, self._update)
        declare_sample_outputs(self, lambda context: context.get_discrete_state(self._state).get_value(),
                               {self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "recovery_step_count", 1,
            lambda context, out: out.SetFromVector(context.get_discrete_state(self._state).get_value()[[SAMPLE_SIZE]]),
            prerequisites_of_calc={self.xd_ticket()})

    @property
    def omega(self) -> float:
        return self._omega

    def plan_from(self, start: RecoveryStart) -> WalkingPlan:
        """The recovery plan of ``start`` (cached)."""
        key = tuple(start.to_vector())
        if key not in self._plans:
            if len(self._plans) > 64:  # (R6) re-solves at every tick of a swing
                self._plans.clear()
            self._plans[key] = plan_recovery(start, self._walking, self._config, self._rectangles, self._z0,
                                             self._ground, self._com0[2], self._omega)
        return self._plans[key]

    def _update(self, context, discrete_state) -> None:
        state = context.get_discrete_state(self._state).get_value()
        count = int(state[SAMPLE_SIZE])
        start = RecoveryStart.from_vector(state[SAMPLE_SIZE + 1:])
        plan = None if math.isnan(start.time_s) else self.plan_from(start)
        t = context.get_time()
        if plan is None:
            feet = self._initial_feet
        else:
            step = plan.footsteps[0]
            feet = dict(start.feet)
            feet[step.foot] = np.array([step.x_m, step.y_m, plan.ground_height_m, step.yaw_rad])
        ready = plan is None or t >= plan.footsteps[0].touchdown_time_s + self._config.min_double_support_s
        swinging = plan is not None and self._config.step_adjustment and (
            plan.footsteps[0].liftoff_time_s <= t
            < plan.footsteps[0].touchdown_time_s - self._config.freeze_before_touchdown_s)
        com = self._com.Eval(context)
        velocity = self._com_velocity.Eval(context)
        measured = bool(np.all(np.isfinite(com)) and np.all(np.isfinite(velocity)))
        dcm = com[:2] + velocity[:2] / self._omega if measured else None
        if measured and swinging:
            # (R6): the same step, its footstep re-solved from the DCM of this tick.
            start = dataclasses.replace(plan.start, time_s=t, com_xy=com[:2].copy(), dcm_xy=dcm)
            plan = self.plan_from(start)
            start = plan.start
        elif measured and ready and count < self._config.max_steps and t >= self._config.enable_after_s:
            hull = convex_hull(np.vstack([sole_corners_xy(feet[f], self._rectangles[f]) for f in FEET]))
            beyond = distance_beyond_edges(dcm, hull)
            if beyond > -self._config.trigger_margin_m:
                candidate = self.plan_from(RecoveryStart(t, com[:2].copy(), dcm, feet))
                if candidate.reachable or beyond > 0.0 or not self._config.stand_while_inside:
                    plan, start = candidate, candidate.start
                    count += 1
        sample = standing_sample(self._com0, feet["left"]) if plan is None else plan.sample(t)
        discrete_state.set_value(self._state, np.r_[sample, count, start.to_vector()])
