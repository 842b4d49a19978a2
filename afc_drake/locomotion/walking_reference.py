"""The walking reference: footsteps, contact schedule, CoP, DCM, CoM and swing-foot trajectories.

The counterpart of `com_reference` for a biped that walks: a thin Drake `LeafSystem`,
`WalkingReference`, that precomputes the plan once (`plan_walk`: `WalkingPlan`) and evaluates
it. The plan's parts are pure kernels (numpy only) beside it: the footsteps, their schedule and
the swing-foot trajectory in `footsteps`, the CoP, DCM and CoM in `dcm_plan`; its settings are
`walking_config.WalkingPlanConfig` (``controller.walking``).
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from afc_drake.locomotion.dcm_plan import DcmPlan, cop_knots, dcm_plan
from afc_drake.locomotion.footsteps import (
    contact_schedule,
    load_shares,
    plan_footsteps,
    sole_pose_xyz_yaw,
    swing_foot_trajectory,
)
from afc_drake.locomotion.walking_config import FEET, WalkingPlanConfig
from afc_drake.numerics.constants import GRAVITY_MPS2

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
