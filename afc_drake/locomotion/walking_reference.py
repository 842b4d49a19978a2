"""The walking reference: footsteps, contact schedule, CoP, DCM, CoM and swing-foot trajectories.

The counterpart of `com_reference` for a biped that walks: pure kernels (numpy only) and a thin
Drake `LeafSystem`, `WalkingReference`, that precomputes the plan once and evaluates it.

Symbols (world frame, z up; xy only unless said otherwise):
    c, cdot, cddot  CoM position, velocity, acceleration, m, m/s, m/s^2,
    p               CoP (= ZMP on flat ground), m,
    xi              divergent component of motion (DCM), ``xi = c + cdot / omega``, m,
    z0              constant CoM height above the ground (the soles' mean initial height), m,
    omega           ``sqrt(g / z0)``, 1/s; g = gravity, m/s^2,
    L, w, dpsi      `step_length_m`, `step_width_m`, `turn_rad`,
    T_ss, T_ds      `step_duration_s` (single support), `double_support_s`.

Footsteps (`plan_footsteps`). A centre line of frames (q_j, psi_j) starts at the feet's initial
midpoint q_0 with the feet's mean yaw psi_0. Each of the first ``steps - 1`` footsteps advances
the frame by L along the current heading, then turns it::

    q_{j+1} = q_j + L [cos psi_j, sin psi_j],    psi_{j+1} = psi_j + dpsi,

and footstep k (k = 0 .. steps - 2) lands at frame k + 1, ``w / 2`` to its side (left foot on the
left, +y of the frame), with yaw psi_{k+1}: with dpsi = 0 it is L ahead of the stance foot (which
sits at frame k) and w beside it. The last footstep (k = steps - 1) only closes the feet: it lands
beside the stance foot, at frame ``steps - 1``, parallel to it. So a walk of ``steps`` footsteps
moves the feet's midpoint (the pelvis) by ``(steps - 1) L`` and turns it by ``(steps - 1) dpsi``:
"10 footsteps of 0.15 m" ends 1.35 m ahead (`final_midpoint`); ``steps = 1`` is one step that
re-places the first swing foot beside the other (at width w). The feet alternate, starting with
`first_swing_foot`. L = 0 walks in place; L < 0 walks backwards. Footsteps are placed on the
centre line, not relative to where the stance foot actually is: initial feet that are staggered,
or further apart than w, are squared up by their first steps.

Timing. Stand `start_delay_s`; shift the weight onto the first stance foot in
`initial_double_support_s`; then footstep k swings for T_ss (lift-off ``t_lo,k``, touch-down
``t_td,k = t_lo,k + T_ss``), followed by T_ds of double support before the next lift-off,
``t_lo,k+1 = t_td,k + T_ds``; after the last touch-down, `final_double_support_s` to shift the
weight back to the feet's midpoint. End time::

    T_end = start_delay + T_ids + steps T_ss + (steps - 1) T_ds + T_fds.

CoP (`cop_knots`, `cop_reference`): piecewise linear in time through the knots: the initial CoP
(the initial CoM's ground projection, i.e. the feet's midpoint for a robot standing centred:
a robot at rest has its CoP under its CoM) while standing; linearly to the first stance foot's
centre (its sole frame's origin) during the initial double support; held there in single support;
linearly to the next stance foot during each double support; linearly to the final midpoint in
the final double support; held afterwards.

DCM (`dcm_plan`; Takenaka et al. 2009, Englsberger et al. 2015, "Three-dimensional bipedal
walking control based on divergent component of motion", IEEE T-RO). The linear inverted
pendulum ``cddot = omega^2 (c - p)`` splits into a stable and an unstable first-order part::

    dc/dt = -omega (c - xi),        dxi/dt = omega (xi - p).

On a knot segment [t_i, t_{i+1}] with ``p(t) = P_i + pdot_i (t - t_i)`` the exact solution that
ends at xi_{i+1} is::

    xi(t) = p(t) + pdot_i / omega + exp(omega (t - t_{i+1})) alpha_i,
    alpha_i = xi_{i+1} - P_{i+1} - pdot_i / omega,

computed backwards from the terminal condition ``xi(T_end) = p(T_end)`` (the robot comes to rest
over the final midpoint); every exponent is <= 0, so the recursion is well conditioned. The CoM
then follows, forwards from the initial CoM ``c(0) = c_0``, in closed form per segment::

    c(t)     = p(t) + (alpha_i / 2) exp(omega (t - t_{i+1})) + gamma_i exp(-omega (t - t_i)),
    gamma_i  = c_i - P_i - (alpha_i / 2) exp(-omega (t_{i+1} - t_i)),
    cdot(t)  = pdot_i + omega (alpha_i / 2) exp(omega (t - t_{i+1}))
               - omega gamma_i exp(-omega (t - t_i)),
    cddot(t) = omega^2 (c - p).

After T_end, p and xi stay at the final midpoint and c converges to it as ``exp(-omega t)``.
The plan starts from ``c(0) = c_0`` with ``cdot(0) = omega (xi(0) - c_0)``, not exactly at rest:
xi(0) already leads towards the first stance foot by about ``exp(-omega start_delay)`` times the
DCM's lead at the first weight shift (``~ |pdot| / omega``). With 1 s of standing, z0 = 0.8 m
and a 0.1 m shift in 1 s that is 0.83 mm of DCM and 2.9 mm/s of CoM velocity (the tests bound
them by 1 mm and omega x 1 mm = 3.5 mm/s); each second more of standing divides them by
exp(omega) ~ 33. The CoP starts under the CoM, so the initial CoM acceleration is zero. At T_end
the CoM still lags the DCM (14 mm for the defaults) and settles in the following seconds.
The CoM height is constant (initial CoM z), with zero vertical velocity and acceleration.

Swing foot (`swing_foot_trajectory`), with ``tau = (t - t_lo) / T_ss`` in [0, 1] and the
rest-to-rest `septic_blend` s(tau): xy and yaw go ``start + (end - start) s(tau)`` (yaw along the
shorter way round), and::

    z = z_start + (z_end - z_start) s(tau) + h 64 tau^3 (1 - tau)^3,

whose bump reaches h (`step_height_m`) at mid-swing, above the mean of the two heights, with zero
velocity and acceleration at lift-off and touch-down; z never goes below the lower end.
"""

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from afc_drake.balance.com_reference import septic_blend
from afc_drake.locomotion.contact_schedule import ContactDetectionConfig
from afc_drake.locomotion.swing_foot import SwingFootConfig, pose_xyz_yaw
from afc_drake.numerics.constants import GRAVITY_MPS2
from afc_drake.numerics.planar import heading_xy, lateral_xy, mean_yaw, planar_rotation, wrap_angle

FEET = ("left", "right")

#: Layout of `WalkingPlan.sample` (and of the held state of `WalkingReference`):
#: name -> (start, size).
SAMPLE_LAYOUT = {
    "com_reference": (0, 9),
    "contact_schedule": (9, 2),
    "swing_foot_reference": (11, 12),
    "swing_foot_index": (23, 1),
    "dcm_reference": (24, 2),
    "cop_reference": (26, 2),
    "swing_fraction": (28, 2),
}
SAMPLE_SIZE = 30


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
    #: Downward speed at which the swing foot meets the ground, m/s (0 = at rest). 0.1 m/s made
    #: REEM-C fall at its second footstep (the landing jolts the stance transfer).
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


@dataclass(frozen=True)
class Footstep:
    """One planned footstep: the sole pose it lands at (world, m, rad) and its timing (s)."""

    foot: str  # "left" or "right": the foot that swings
    x_m: float
    y_m: float
    yaw_rad: float
    touchdown_time_s: float
    liftoff_time_s: float

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m])


@dataclass(frozen=True)
class SwingPhase:
    """The footstep in single support: its index, the swinging foot and ``tau`` in [0, 1)."""

    index: int
    foot: str
    phase: float


def _xy_yaw(pose) -> np.ndarray:
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (3,):
        raise ValueError(f"a sole pose must be (x_m, y_m, yaw_rad), got shape {pose.shape}")
    return pose


def plan_footsteps(config: WalkingPlanConfig, left_sole_xy_yaw, right_sole_xy_yaw) -> list:
    """The ``config.steps`` footsteps (`Footstep`, in order) from the initial sole poses
    ``(x_m, y_m, yaw_rad)`` (world); see the module docstring for the centre-line convention:
    footstep k < steps - 1 lands at ``q_{k+1} + R(psi_{k+1}) [0, +-w/2]`` with yaw psi_{k+1}, the
    last at ``q_{steps-1} + R(psi_{steps-1}) [0, +-w/2]`` (beside the stance foot).

    Raises ValueError naming ``controller.walking.step_width_m`` when it is None and the initial feet are
    not side by side with the left foot on the left (initial width <= 0).
    """
    config.validate()
    left, right = _xy_yaw(left_sole_xy_yaw), _xy_yaw(right_sole_xy_yaw)
    yaw = mean_yaw(left[2], right[2])
    centre = 0.5 * (left[:2] + right[:2])
    lateral = lateral_xy(yaw)
    width = config.step_width_m
    if width is None:
        width = float((left[:2] - right[:2]) @ lateral)
        if not width > 0.0:
            raise ValueError(
                f"controller.walking.step_width_m is None (keep the initial width) but the initial width "
                f"is {width} m: the left sole must be to the left of the right one"
            )
    first = FEET.index(config.first_swing_foot)
    footsteps = []
    liftoff = config.first_liftoff_time_s
    for k in range(config.steps):
        foot = FEET[(first + k) % 2]
        if k < config.steps - 1:  # advance along the heading, then turn
            centre = centre + config.step_length_m * heading_xy(yaw)
            yaw = yaw + config.turn_rad
        side = 0.5 * width if foot == "left" else -0.5 * width
        xy = centre + planar_rotation(yaw) @ np.array([0.0, side])
        touchdown = liftoff + config.step_duration_s
        footsteps.append(Footstep(foot, float(xy[0]), float(xy[1]), float(yaw), touchdown, liftoff))
        liftoff = touchdown + config.double_support_s
    return footsteps


def last_poses(footsteps, left_sole_xy_yaw, right_sole_xy_yaw, upto: int | None = None) -> dict:
    """Each foot's pose (x_m, y_m, yaw_rad) after the footsteps ``[0, upto)`` (all if None):
    its last footstep's, or its initial pose if it has not stepped yet."""
    poses = {"left": _xy_yaw(left_sole_xy_yaw), "right": _xy_yaw(right_sole_xy_yaw)}
    for step in footsteps[: len(footsteps) if upto is None else upto]:
        poses[step.foot] = np.array([step.x_m, step.y_m, step.yaw_rad])
    return poses


def final_midpoint(footsteps, left_sole_xy_yaw, right_sole_xy_yaw) -> np.ndarray:
    """Midpoint (xy, world, m) of the feet after the last footstep: where the pelvis ends.

    With the convention of `plan_footsteps` it is ``q_{steps-1}``: for straight walking
    ``q_0 + (steps - 1) L [cos psi_0, sin psi_0]``.
    """
    poses = last_poses(footsteps, left_sole_xy_yaw, right_sole_xy_yaw)
    return 0.5 * (poses["left"][:2] + poses["right"][:2])


def contact_schedule(t: float, footsteps) -> tuple:
    """``(left_in_contact, right_in_contact, swing)`` at time ``t``, s: a foot swings on
    ``[liftoff_time_s, touchdown_time_s)`` of its footsteps and is in contact otherwise;
    ``swing`` is the `SwingPhase` (index, foot, ``tau = (t - t_lo) / (t_td - t_lo)``) of the
    footstep in single support, or None in double support."""
    for k, step in enumerate(footsteps):
        if step.liftoff_time_s <= t < step.touchdown_time_s:
            tau = (t - step.liftoff_time_s) / (step.touchdown_time_s - step.liftoff_time_s)
            swing = SwingPhase(k, step.foot, float(tau))
            return step.foot != "left", step.foot != "right", swing
    return True, True, None


def load_shares(t: float, footsteps, config, schedule=None) -> np.ndarray:
    """Each sole's load share ``[left, right]`` at time ``t`` (the balance blocks'
    ``contact_schedule``): 0.0 while it swings, 1.0 while it stands alone or both stand still,
    and through each double support a linear hand-over that follows the CoP: the sole that has
    just landed goes 0 -> 1 while the one about to lift goes 1 -> 0 (the first shift only
    unloads the first swing foot, the last only loads the last footstep's). The shares are
    continuous, so the distributed wrenches are too (`contact_wrenches.distribute_weighted`).
    ``schedule``: `contact_schedule` at ``t`` if the caller has it already (None: computed)."""
    shares = np.ones(2)
    _, _, swing = contact_schedule(t, footsteps) if schedule is None else schedule
    if swing is not None:
        shares[FEET.index(swing.foot)] = 0.0
        return shares
    # Double support (or standing): which transfer is under way?
    start = config.start_delay_s
    if t < start or not footsteps:
        return shares
    landed = [k for k, step in enumerate(footsteps) if step.touchdown_time_s <= t]
    if not landed:  # the first shift, onto the first stance foot
        ramp = (t - start) / (footsteps[0].liftoff_time_s - start)
        shares[FEET.index(footsteps[0].foot)] = 1.0 - min(max(ramp, 0.0), 1.0)
        return shares
    k = landed[-1]
    begin = footsteps[k].touchdown_time_s
    end = footsteps[k + 1].liftoff_time_s if k + 1 < len(footsteps) else config.end_time_s
    ramp = min(max((t - begin) / (end - begin), 0.0), 1.0)
    shares[FEET.index(footsteps[k].foot)] = ramp
    if k + 1 < len(footsteps):
        shares[FEET.index(footsteps[k + 1].foot)] = 1.0 - ramp
    return shares


def cop_knots(config, footsteps, left_sole_xy_yaw, right_sole_xy_yaw, initial_cop_xy=None):
    """Knots ``(times (M+1,), points (M+1, 2))`` of the piecewise-linear CoP reference (world, s,
    m), from time 0 to ``config.end_time_s``; see the module docstring. ``initial_cop_xy``: the
    CoP while standing; None = the feet's initial midpoint."""
    left, right = _xy_yaw(left_sole_xy_yaw), _xy_yaw(right_sole_xy_yaw)
    initial = (
        0.5 * (left[:2] + right[:2])
        if initial_cop_xy is None
        else np.asarray(initial_cop_xy, dtype=float).reshape(2)
    )
    first_stance = "right" if config.first_swing_foot == "left" else "left"
    stance = (left if first_stance == "left" else right)[:2]
    times, points = [0.0], [initial]
    if config.start_delay_s > 0.0:
        times.append(config.start_delay_s)
        points.append(initial)
    for step in footsteps:
        times += [step.liftoff_time_s, step.touchdown_time_s]
        points += [stance, stance]
        stance = step.xy  # the landed foot carries the weight after the double support
    times.append(config.end_time_s)
    points.append(final_midpoint(footsteps, left, right))
    return np.array(times), np.array(points, dtype=float)


def cop_reference(t: float, times, points) -> np.ndarray:
    """The CoP (xy, m) at time ``t``: linear interpolation of the knots, held outside them."""
    points = np.asarray(points, dtype=float)
    return np.array([np.interp(t, times, points[:, 0]), np.interp(t, times, points[:, 1])])


class DcmPlan:
    """The DCM and CoM of the linear inverted pendulum over a piecewise-linear CoP (module
    docstring): ``xi`` by backward recursion from ``xi(T) = terminal_dcm_xy`` (default: the last
    CoP knot), ``c`` forwards from ``c(0) = initial_com_xy``, both exact (closed form).

    Attributes: ``times``, ``points`` (the CoP knots), ``omega``, ``dcm_knots`` (xi at the
    knots, (M+1, 2)), ``com_knots`` (c at the knots, (M+1, 2)).
    """

    def __init__(self, times, points, omega: float, initial_com_xy, terminal_dcm_xy=None):
        self.times = np.asarray(times, dtype=float)
        self.points = np.asarray(points, dtype=float)
        if self.times.ndim != 1 or self.points.shape != (self.times.size, 2):
            raise ValueError(f"CoP knots: times (n,) and points (n, 2), got {self.points.shape}")
        durations = np.diff(self.times)
        if not np.all(durations > 0.0):
            raise ValueError("CoP knot times must increase strictly")
        if not omega > 0.0:
            raise ValueError(f"omega must be > 0, got {omega}")
        self.omega = float(omega)
        w = self.omega
        self.slopes = np.diff(self.points, axis=0) / durations[:, None]  # pdot_i
        decay = np.exp(-w * durations)[:, None]  # exp(-omega (t_{i+1} - t_i))
        n = self.times.size
        self.dcm_knots = np.zeros((n, 2))
        self.dcm_knots[-1] = (
            self.points[-1] if terminal_dcm_xy is None else np.asarray(terminal_dcm_xy, float)
        )
        self.alphas = np.zeros((n - 1, 2))
        for i in range(n - 2, -1, -1):
            self.alphas[i] = self.dcm_knots[i + 1] - self.points[i + 1] - self.slopes[i] / w
            self.dcm_knots[i] = self.points[i] + self.slopes[i] / w + decay[i] * self.alphas[i]
        self.com_knots = np.zeros((n, 2))
        self.com_knots[0] = np.asarray(initial_com_xy, dtype=float).reshape(2)
        self.gammas = np.zeros((n - 1, 2))
        for i in range(n - 1):
            self.gammas[i] = self.com_knots[i] - self.points[i] - 0.5 * self.alphas[i] * decay[i]
            self.com_knots[i + 1] = (
                self.points[i + 1] + 0.5 * self.alphas[i] + self.gammas[i] * decay[i]
            )

    @property
    def end_time_s(self) -> float:
        return float(self.times[-1])

    def at(self, t: float) -> tuple:
        """``(c, cdot, cddot, xi, p)`` at time ``t`` (each xy, world; m, m/s, m/s^2, m, m).
        Before 0: the state at 0. After the last knot p is held and the pendulum goes on (xi
        stays put for the default terminal DCM; c converges to it)."""
        w = self.omega
        t = max(float(t), float(self.times[0]))
        if t >= self.times[-1]:
            s = t - self.times[-1]
            p = self.points[-1].copy()
            lead = self.dcm_knots[-1] - p  # 0 for the default terminal condition
            grow, decay = math.exp(w * s), math.exp(-w * s)
            rest = self.com_knots[-1] - p - 0.5 * lead
            xi = p + grow * lead
            c = p + 0.5 * lead * grow + rest * decay
            cd = w * (0.5 * lead * grow - rest * decay)
            return c, cd, w**2 * (c - p), xi, p
        i = int(np.searchsorted(self.times, t, side="right")) - 1
        p = self.points[i] + self.slopes[i] * (t - self.times[i])
        ahead = math.exp(w * (t - self.times[i + 1]))  # <= 1
        behind = math.exp(-w * (t - self.times[i]))  # <= 1
        xi = p + self.slopes[i] / w + ahead * self.alphas[i]
        c = p + 0.5 * self.alphas[i] * ahead + self.gammas[i] * behind
        cd = self.slopes[i] + w * (0.5 * self.alphas[i] * ahead - self.gammas[i] * behind)
        return c, cd, w**2 * (c - p), xi, p


def dcm_plan(times, points, omega: float, initial_com_xy, terminal_dcm_xy=None) -> DcmPlan:
    """The `DcmPlan` of the CoP knots ``(times, points)`` (e.g. `cop_knots`); see `DcmPlan`."""
    return DcmPlan(times, points, omega, initial_com_xy, terminal_dcm_xy)


def swing_foot_trajectory(phase_time_s, duration_s, start_xyz_yaw, end_xyz_yaw, height_m, landing_speed_mps=0.0):
    """The swing foot's sole at ``phase_time_s`` after lift-off, for a swing of ``duration_s``
    from ``start_xyz_yaw`` to ``end_xyz_yaw`` (each ``(x, y, z, yaw)``, world, m, rad) with apex
    ``height_m`` (module docstring: `septic_blend` for xy, z and yaw, plus the bump
    ``h 64 tau^3 (1 - tau)^3`` on z). Clamped to the end poses outside [0, duration_s].

    ``landing_speed_mps`` > 0: the sole meets the ground moving down at that speed, so that it
    touches down at the planned time (a sole that approaches at zero speed hovers within a
    millimetre of the floor for its last tens of milliseconds, and touches whenever the contact
    feels it): z gains ``-v T (tau^4 - tau^3)`` (>= 0; zero value, velocity and acceleration at
    lift-off, ``-v`` at touch-down).

    Returns ``(position (3), velocity (3), acceleration (3), yaw, yaw rate, yaw acceleration)``,
    m, m/s, m/s^2, rad, rad/s, rad/s^2.
    """
    start = np.asarray(start_xyz_yaw, dtype=float)
    end = np.asarray(end_xyz_yaw, dtype=float)
    tau = float(np.clip(phase_time_s / duration_s, 0.0, 1.0))
    s = septic_blend(tau)
    delta = end[:3] - start[:3]
    dyaw = wrap_angle(end[3] - start[3])
    # Bump b = 64 u^3 with u = tau (1 - tau): b' = 192 u^2 u', b'' = 384 u (u'^2 - u), u' = 1 - 2 tau.
    u, du = tau * (1.0 - tau), 1.0 - 2.0 * tau
    bump = np.array([64.0 * u**3, 192.0 * u**2 * du, 384.0 * u * (du**2 - u)]) * height_m
    position = start[:3] + delta * s[0]
    velocity = delta * s[1] / duration_s
    acceleration = delta * s[2] / duration_s**2
    position[2] += bump[0]
    velocity[2] += bump[1] / duration_s
    acceleration[2] += bump[2] / duration_s**2
    if landing_speed_mps:
        v = landing_speed_mps
        position[2] -= v * duration_s * (tau**4 - tau**3)
        velocity[2] -= v * (4.0 * tau**3 - 3.0 * tau**2)
        acceleration[2] -= v / duration_s * (12.0 * tau**2 - 6.0 * tau)
    return (
        position,
        velocity,
        acceleration,
        start[3] + dyaw * s[0],
        dyaw * s[1] / duration_s,
        dyaw * s[2] / duration_s**2,
    )


@dataclass(frozen=True)
class WalkingPlan:
    """Everything `WalkingReference` outputs, precomputed: see `plan_walk`."""

    config: WalkingPlanConfig
    footsteps: tuple
    #: Initial sole poses (x_m, y_m, z_m, yaw_rad), world.
    left_initial: np.ndarray
    right_initial: np.ndarray
    #: Height of the flat ground the footsteps land on (the soles' mean initial z), m.
    ground_height_m: float
    #: The initial CoM (3, world), m; its z is held.
    initial_com_m: np.ndarray
    #: z0, the CoM height above the ground, m, and omega = sqrt(g / z0), 1/s.
    com_height_m: float
    omega: float
    dcm: DcmPlan

    @property
    def end_time_s(self) -> float:
        return self.config.end_time_s

    def swing_endpoints(self, k: int) -> tuple:
        """``(start, end)`` sole poses (x, y, z, yaw) of footstep ``k``'s swing."""
        step = self.footsteps[k]
        start = self.left_initial if step.foot == "left" else self.right_initial
        for previous in self.footsteps[:k]:
            if previous.foot == step.foot:
                start = np.array(
                    [previous.x_m, previous.y_m, self.ground_height_m, previous.yaw_rad]
                )
        end = np.array([step.x_m, step.y_m, self.ground_height_m, step.yaw_rad])
        return start, end

    def sample(self, t: float) -> np.ndarray:
        """All outputs at time ``t``, in `SAMPLE_LAYOUT` (30 values)."""
        out = np.zeros(SAMPLE_SIZE)
        out[28:30] = np.nan
        c, cd, cdd, xi, p = self.dcm.at(t)
        out[0:9] = np.r_[c, self.initial_com_m[2], cd, 0.0, cdd, 0.0]
        schedule = contact_schedule(t, self.footsteps)
        swing = schedule[2]
        out[9:11] = load_shares(t, self.footsteps, self.config, schedule)
        if swing is not None:
            step = self.footsteps[swing.index]
            start, end = self.swing_endpoints(swing.index)
            position, velocity, acceleration, yaw, yaw_rate, yaw_acc = swing_foot_trajectory(
                t - step.liftoff_time_s,
                step.touchdown_time_s - step.liftoff_time_s,
                start,
                end,
                self.config.step_height_m,
                self.config.landing_speed_mps,
            )
            out[11:23] = np.r_[position, velocity, acceleration, yaw, yaw_rate, yaw_acc]
            out[23] = FEET.index(swing.foot)
            out[28 + FEET.index(swing.foot)] = swing.phase
        else:
            # Double support: the lighter sole's planned pose, at rest (the swing-foot task's
            # hold, (S5)): the footstep that has just landed at its placement until it carries
            # half the weight, then the next footstep's foot where it stands (its lift-off
            # pose); after the last footstep, the last placement.
            upcoming = [k for k, s in enumerate(self.footsteps) if s.liftoff_time_s > t]
            landed = [k for k, s in enumerate(self.footsteps) if s.touchdown_time_s <= t]
            k = upcoming[0] if upcoming else len(self.footsteps) - 1
            start, end = self.swing_endpoints(k)
            pose = start if upcoming else end
            if landed and out[9 + FEET.index(self.footsteps[landed[-1]].foot)] < 0.5:
                pose = self.swing_endpoints(landed[-1])[1]
            out[11:14] = pose[:3]
            out[20] = pose[3]
            out[23] = -1.0
            v, hold = self.config.landing_speed_mps, self.config.contact_detection.late_hold_s
            if landed and hold > 0.0 and v > 0.0 and self.config.contact_detection.enabled:
                # (C2): a sole that has not yet landed is held swinging for up to `late_hold_s`;
                # it keeps descending at the landing speed meanwhile, below its planned height.
                late = t - self.footsteps[landed[-1]].touchdown_time_s
                if late < hold and pose is not None and np.array_equal(pose, self.swing_endpoints(landed[-1])[1]):
                    out[13] -= v * late
                    out[16] = -v
        out[24:26] = xi
        out[26:28] = p
        return out


def sole_pose_xyz_yaw(pose, default_z: float) -> np.ndarray:
    """(x, y, z, yaw) of a sole given as (x, y, yaw) (z = ``default_z``) or a RigidTransform."""
    if isinstance(pose, RigidTransform):
        return pose_xyz_yaw(pose.translation(), pose.rotation().matrix())
    x, y, yaw = _xy_yaw(pose)
    return np.array([x, y, default_z, yaw])


def plan_walk(
    config: WalkingPlanConfig,
    left_sole_pose,
    right_sole_pose,
    initial_com_m,
    *,
    sole_height_m: float = 0.0,
    gravity_mps2: float = GRAVITY_MPS2,
) -> WalkingPlan:
    """The `WalkingPlan` from the initial soles (each ``(x_m, y_m, yaw_rad)`` at height
    ``sole_height_m``, or a world RigidTransform) and the initial CoM (3, world, m):
    z0 = CoM z - the soles' mean z; the CoP starts under the initial CoM."""
    config.validate()
    left = sole_pose_xyz_yaw(left_sole_pose, sole_height_m)
    right = sole_pose_xyz_yaw(right_sole_pose, sole_height_m)
    com = np.asarray(initial_com_m, dtype=float)
    if com.shape != (3,):
        raise ValueError(f"initial_com_m must have 3 elements, got shape {com.shape}")
    ground = 0.5 * (left[2] + right[2])
    z0 = com[2] - ground
    if not z0 > 0.0:
        raise ValueError(f"initial_com_m must be above the soles, got a height of {z0} m")
    if not gravity_mps2 > 0.0:
        raise ValueError(f"gravity_mps2 must be > 0, got {gravity_mps2}")
    omega = math.sqrt(gravity_mps2 / z0)
    left_xy_yaw, right_xy_yaw = left[[0, 1, 3]], right[[0, 1, 3]]
    footsteps = tuple(plan_footsteps(config, left_xy_yaw, right_xy_yaw))
    times, points = cop_knots(config, footsteps, left_xy_yaw, right_xy_yaw, com[:2])
    return WalkingPlan(
        config=config,
        footsteps=footsteps,
        left_initial=left,
        right_initial=right,
        ground_height_m=float(ground),
        initial_com_m=com,
        com_height_m=float(z0),
        omega=omega,
        dcm=dcm_plan(times, points, omega, com[:2]),
    )


def declare_sample_outputs(system: LeafSystem, values, prerequisites) -> None:
    """Declare the output ports of `SAMPLE_LAYOUT` on ``system``, each a slice of
    ``values(context)`` (a `SAMPLE_SIZE` vector) computed with ``prerequisites``."""
    for name, (start, size) in SAMPLE_LAYOUT.items():
        def calc(context, output: BasicVector, start=start, size=size) -> None:
            output.SetFromVector(values(context)[start : start + size])

        system.DeclareVectorOutputPort(name, size, calc, prerequisites_of_calc=prerequisites)


class WalkingReference(LeafSystem):
    """Walking reference source: `plan_walk` once, at construction, then `WalkingPlan.sample`.

    Output ports:
        com_reference: 9, CoM position, velocity, acceleration (world), m, m/s, m/s^2 (as
            `ComReference`); z is the initial CoM's, at rest.
        contact_schedule: 2, [left, right] load shares (`load_shares`): 0.0 swinging, 1.0 in
            full contact, in between a sole loading or unloading in a double support.
        swing_foot_reference: 12, the swinging sole's [position 3, velocity 3, acceleration 3,
            yaw, yaw rate, yaw acceleration] (world; m, m/s, m/s^2, rad, rad/s, rad/s^2). In
            double support: the pose of the foot that swings next (its lift-off pose), or after
            the last footstep the last footstep's pose, with zero rates.
        swing_foot_index: 1, 0 left, 1 right, -1 none (double support).
        dcm_reference: 2, the DCM (world xy), m.
        cop_reference: 2, the CoP (world xy), m.
        swing_fraction: 2, [left, right] elapsed fraction of the sole's planned swing, NaN
            while it does not swing.

    Args:
        config: the walk (None = the defaults).
        left_sole_pose, right_sole_pose: the soles' initial poses, (x_m, y_m, yaw_rad) in world
            at height ``sole_height_m``, or RigidTransforms (z and yaw taken from them).
        initial_com_m: the initial CoM (3, world).
        sample_period_s: None = the outputs follow time continuously; a period (the
            controller's) = the plan is evaluated at ``k * sample_period_s`` (and at
            initialization) and held, without delay: the outputs then depend on the discrete
            state only.
        sole_height_m: the soles' z when given as (x, y, yaw), m.
        gravity_mps2: g of omega = sqrt(g / z0), m/s^2.
    """

    def __init__(
        self,
        config: WalkingPlanConfig | None,
        left_sole_pose,
        right_sole_pose,
        initial_com_m,
        *,
        sample_period_s: float | None = None,
        sole_height_m: float = 0.0,
        gravity_mps2: float = GRAVITY_MPS2,
    ):
        super().__init__()
        self._config = config if config is not None else WalkingPlanConfig()
        if sample_period_s is not None and not (
            math.isfinite(sample_period_s) and sample_period_s > 0.0
        ):
            raise ValueError(f"sample_period_s must be > 0 or None, got {sample_period_s}")
        self._plan = plan_walk(
            self._config,
            left_sole_pose,
            right_sole_pose,
            initial_com_m,
            sole_height_m=sole_height_m,
            gravity_mps2=gravity_mps2,
        )
        if sample_period_s is None:
            self._state = None
            prerequisites = {self.time_ticket()}
        else:
            self._state = self.DeclareDiscreteState(self._plan.sample(0.0))
            self.DeclareInitializationDiscreteUpdateEvent(self._sample)
            self.DeclarePeriodicDiscreteUpdateEvent(sample_period_s, 0.0, self._sample)
            prerequisites = {self.xd_ticket()}
        declare_sample_outputs(self, self._values, prerequisites)

    @property
    def plan(self) -> WalkingPlan:
        """The precomputed plan (footsteps, CoP knots, DCM/CoM)."""
        return self._plan

    def _sample(self, context, discrete_state) -> None:
        discrete_state.set_value(self._state, self._plan.sample(context.get_time()))

    def _values(self, context) -> np.ndarray:
        if self._state is None:
            return self._plan.sample(context.get_time())
        return context.get_discrete_state(self._state).get_value()
