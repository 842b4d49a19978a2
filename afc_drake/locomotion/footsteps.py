"""The footstep plan of a walk: where and when each foot lands, the schedule, and the swing.

Pure kernels (numpy only), world frame, z up, xy unless said otherwise. Symbols:
    L, w, dpsi      `step_length_m`, `step_width_m`, `turn_rad` (`WalkingPlanConfig`),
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

Swing foot, (W4) of docs/equations.md (`swing_foot_trajectory`), with ``tau = (t - t_lo) / T_ss`` in [0, 1] and the
rest-to-rest `septic_blend` s(tau): xy and yaw go ``start + (end - start) s(tau)`` (yaw along the
shorter way round), and::

    z = z_start + (z_end - z_start) s(tau) + h 64 tau^3 (1 - tau)^3,

whose bump reaches h (`step_height_m`) at mid-swing, above the mean of the two heights, with zero
velocity and acceleration at lift-off and touch-down; z never goes below the lower end.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform

from afc_drake.balance.com_reference import septic_blend
from afc_drake.locomotion.swing_foot import pose_xyz_yaw
from afc_drake.locomotion.walking_config import FEET, WalkingPlanConfig
from afc_drake.numerics.planar import heading_xy, lateral_xy, mean_yaw, planar_rotation, wrap_angle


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


def sole_xy_yaw(pose) -> np.ndarray:
    """A sole pose ``(x_m, y_m, yaw_rad)`` as a float array (3,); ValueError for another shape."""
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
    left, right = sole_xy_yaw(left_sole_xy_yaw), sole_xy_yaw(right_sole_xy_yaw)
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
    poses = {"left": sole_xy_yaw(left_sole_xy_yaw), "right": sole_xy_yaw(right_sole_xy_yaw)}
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
    """Each sole's load share ``[left, right]`` at time ``t``, (W5) of docs/equations.md (the
    balance blocks' ``contact_schedule``): 0.0 while it swings, 1.0 while it stands alone or both stand still,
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


def sole_pose_xyz_yaw(pose, default_z: float) -> np.ndarray:
    """(x, y, z, yaw) of a sole given as (x, y, yaw) (z = ``default_z``) or a RigidTransform."""
    if isinstance(pose, RigidTransform):
        return pose_xyz_yaw(pose.translation(), pose.rotation().matrix())
    x, y, yaw = sole_xy_yaw(pose)
    return np.array([x, y, default_z, yaw])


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
