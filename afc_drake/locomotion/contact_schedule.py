"""The contact schedule a walk uses: the plan's, corrected by the estimated sole wrenches.

The plan (`footsteps.load_shares`) says when each sole swings; a real foot lands when it touches
the ground. The controller has no force sensor: it reads each sole's normal force ``f_z`` (world,
N) from the momentum observer's estimate of the sole wrenches (`momentum_observer.observe`), as
its rise ``f_z - b`` over a low-pass ``b`` of its own swing values when
``baseline_time_constant_s`` > 0. Rules, defined in docs/equations.md ("Touch-downs from the
estimated sole wrench"):

    (C1)  early touch-down: a swinging sole past ``earliest_touchdown_fraction`` of its swing whose
          force exceeds ``touchdown_force_n`` is **landed** (share ``max(plan, early_share)``)
          until the plan has it in contact again;
    (C2)  late touch-down (``late_hold_s`` > 0): a sole the plan puts down is **held** swinging
          (share 0) until its force shows the landing, for at most ``late_hold_s``;
    (C3)  released sole (``release_speed_mps`` > 0): in double support a sole that moves while
          the plan has it down is **released** (share 0), held towards where it stood
          (`swing_foot` (S6)), until it is slow and back on the ground.

The plan's lift-off is kept as planned.
"""

from dataclasses import dataclass, replace
from typing import Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from afc_drake.kinematics.contact_state import DOUBLE_SUPPORT, NUM_SOLES, ContactState
from afc_drake.robot.description import rectangle_corners


@dataclass
class ContactDetectionConfig:
    """``controller.walking.contact_detection``: the thresholds of (C1)-(C3) (docs/equations.md)."""

    #: Declare touch-downs from the estimated sole wrench (false: the plan alone). Off by default
    #: (diagrams/walk.yaml turns it on, with a landing speed): a sole that approaches at rest
    #: touches with less force than the spread of the estimate of a swinging sole's normal force
    #: (the friction the compensation misses, which the observer blames on the soles), so a
    #: threshold low enough to see such a landing fires in mid-swing.
    enabled: bool = False
    #: Estimated normal force (world z) above which a swinging sole has landed, as a fraction of
    #: the robot's weight (docs/equations.md (G6)): the estimate's spread on a swinging sole
    #: (the swinging leg's model errors, which the observer blames on the soles) scales with it.
    touchdown_force_fraction_of_weight: float = 0.083
    #: The same threshold in N; empty (None): derived from the fraction by
    #: `resolve_contact_detection`, set: it wins over the fraction.
    touchdown_force_n: Optional[float] = None
    #: A landing is accepted after this fraction of the planned swing time.
    earliest_touchdown_fraction: float = 0.6
    #: Load share of a sole that landed before its planned touch-down.
    early_share: float = 0.02
    #: (C2) Hold a sole the plan puts down swinging until the estimate shows its landing, for at
    #: most this long after the planned touch-down, s (0: the plan's touch-down).
    late_hold_s: float = 0.0
    #: Compare the estimate's rise over a low-pass of its swing values with this time constant,
    #: s (0: the estimate itself).
    baseline_time_constant_s: float = 0.0
    #: Accept a landing only while the sole is at most this high above the other sole (the
    #: controller model's kinematics at the estimate: the legs' joint angles, whatever the base's
    #: drift), m (0: no such gate).
    touchdown_height_m: float = 0.0
    #: (C3) In double support, release a sole whose horizontal speed exceeds this, m/s (0: never).
    release_speed_mps: float = 0.0
    #: (C3) A released sole is back once it is below this speed, m/s ...
    reland_speed_mps: float = 0.01
    #: ... at most this high above the other sole, m ...
    reland_height_m: float = 0.003
    #: ... and it has been released this long, s.
    release_min_s: float = 0.05
    #: (C3) only once the plan has had both soles at their full share this long, s: not in a
    #: weight transfer, nor in the settling after a step.
    release_after_s: float = 1.0

    def validate(self, where: str = "controller.walking.contact_detection") -> None:
        if self.touchdown_force_n is not None and not (np.isfinite(self.touchdown_force_n) and self.touchdown_force_n > 0.0):
            raise ValueError(f"{where}.touchdown_force_n must be > 0 (N; empty: derived from the weight), "
                             f"got {self.touchdown_force_n}")
        if not (np.isfinite(self.touchdown_force_fraction_of_weight) and 0.0 < self.touchdown_force_fraction_of_weight < 1.0):
            raise ValueError(f"{where}.touchdown_force_fraction_of_weight must be in (0, 1), "
                             f"got {self.touchdown_force_fraction_of_weight}")
        if not (np.isfinite(self.touchdown_height_m) and self.touchdown_height_m >= 0.0):
            raise ValueError(f"{where}.touchdown_height_m must be >= 0 (m; 0: no gate), got {self.touchdown_height_m}")
        for name in ("late_hold_s", "baseline_time_constant_s", "release_speed_mps", "reland_speed_mps",
                     "reland_height_m", "release_min_s", "release_after_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"{where}.{name} must be >= 0 (and finite), got {value}")
        if not 0.0 <= self.earliest_touchdown_fraction <= 1.0:
            raise ValueError(f"{where}.earliest_touchdown_fraction must be in [0, 1], "
                             f"got {self.earliest_touchdown_fraction}")
        if self.release_speed_mps > 0.0 and not self.reland_speed_mps < self.release_speed_mps:
            raise ValueError(f"{where}.reland_speed_mps ({self.reland_speed_mps}) must be < release_speed_mps "
                             f"({self.release_speed_mps})")
        if not 0.0 < self.early_share <= 1.0:
            raise ValueError(f"{where}.early_share must be in (0, 1], got {self.early_share}")


#: The keys `resolve_contact_detection` derives from the robot when they are empty.
CONTACT_DETECTION_KEYS = ("touchdown_force_n",)


def resolve_contact_detection(config: ContactDetectionConfig, weight_n: float) -> ContactDetectionConfig:
    """``config`` with an empty ``touchdown_force_n`` set to ``touchdown_force_fraction_of_weight``
    times the robot's weight ``weight_n`` (N), docs/equations.md (G6); a threshold already set is
    kept."""
    if config.touchdown_force_n is not None:
        return config
    return replace(config, touchdown_force_n=config.touchdown_force_fraction_of_weight * float(weight_n))


def detect_touchdown(plan_share, swing_fraction, normal_force_n, landed, config: ContactDetectionConfig):
    """(C1) for one tick: ``(shares, landed)`` from the plan's shares (NUM_SOLES), each sole's
    elapsed fraction of its planned swing (NaN where it does not swing), the estimated normal
    forces (N; their rise over the swing baseline when there is one) and the latches of the last
    tick."""
    shares = np.array(plan_share, dtype=float)
    landed = np.array(landed, dtype=bool)
    for k in range(NUM_SOLES):
        if shares[k] > 0.0:
            landed[k] = False  # the plan has it in contact: nothing to correct
            continue
        if not landed[k] and swing_fraction[k] >= config.earliest_touchdown_fraction \
                and normal_force_n[k] > config.touchdown_force_n:
            landed[k] = True
        if landed[k]:
            shares[k] = config.early_share
    return shares, landed


@dataclass
class ScheduleState:
    """What `schedule_step` carries from tick to tick, per sole (NUM_SOLES each)."""

    #: (C1) landed before the plan's touch-down.
    landed: np.ndarray
    #: (C2) the time of the planned touch-down while the sole is held swinging, else NaN (s).
    held_since_s: np.ndarray
    #: The low-pass of the estimated normal force over the swing (N).
    baseline_n: np.ndarray
    #: The plan's shares of the last tick.
    plan_before: np.ndarray
    #: (C3) the time the sole was released while it is, else NaN (s).
    released_since_s: np.ndarray
    #: (C3) the time the plan brought the sole to its full share while it has it, else NaN (s;
    #: -inf: from the start).
    full_since_s: np.ndarray

    @staticmethod
    def initial() -> "ScheduleState":
        return ScheduleState(np.zeros(NUM_SOLES, bool), np.full(NUM_SOLES, np.nan), np.zeros(NUM_SOLES),
                             np.ones(NUM_SOLES), np.full(NUM_SOLES, np.nan), np.full(NUM_SOLES, -np.inf))

    def to_vector(self) -> np.ndarray:
        return np.concatenate([self.landed.astype(float), self.held_since_s, self.baseline_n, self.plan_before,
                               self.released_since_s, self.full_since_s])

    @staticmethod
    def from_vector(x) -> "ScheduleState":
        x = np.asarray(x, dtype=float)
        n = NUM_SOLES
        return ScheduleState(x[0:n] > 0.5, x[n:2 * n].copy(), x[2 * n:3 * n].copy(), x[3 * n:4 * n].copy(),
                             x[4 * n:5 * n].copy(), x[5 * n:6 * n].copy())

    @property
    def released(self) -> np.ndarray:
        """(C3): which soles are released (bool, NUM_SOLES)."""
        return np.isfinite(self.released_since_s)


def lowest_corner_heights(sole_positions_m, sole_rotations, sole_corners_m) -> np.ndarray:
    """Each sole's lowest corner (world z) above the other sole's, m (NUM_SOLES): the soles'
    poses ((NUM_SOLES, 3), (NUM_SOLES, 3, 3)) and their corners in the sole frames ((NUM_SOLES,
    4, 3), `description.rectangle_corners`)."""
    low = np.array([np.min(np.asarray(sole_corners_m[k]) @ np.asarray(sole_rotations[k])[2]) + sole_positions_m[k][2]
                    for k in range(NUM_SOLES)])
    return low - low[::-1]


def full_share_since(t_s: float, plan_share, full_since_s) -> np.ndarray:
    """Each sole's time of coming to its full plan share (1) while it has it, else NaN (s)."""
    full = np.asarray(plan_share, dtype=float) >= 1.0
    since = np.asarray(full_since_s, dtype=float)
    return np.where(full, np.where(np.isnan(since), t_s, since), np.nan)


def release_step(t_s: float, plan_share, released_since_s, sole_speed_mps, corner_height_m,
                 config: ContactDetectionConfig, full_since_s) -> np.ndarray:
    """(C3) at the tick ``t_s``: each sole's release time (NaN: not released) from the plan's
    shares, the last tick's release times, each sole's horizontal speed (m/s), its lowest
    corner's height above the other's (m, `lowest_corner_heights`), and when the plan brought
    each sole to its full share (`full_share_since`)."""
    released = np.array(released_since_s, dtype=float)
    plan = np.asarray(plan_share, dtype=float)
    speed, height = np.asarray(sole_speed_mps, dtype=float), np.asarray(corner_height_m, dtype=float)
    if config.release_speed_mps <= 0.0 or not np.all(plan > 0.0):
        return np.full(NUM_SOLES, np.nan)  # off, or the plan lifts a sole itself
    since = np.asarray(full_since_s, dtype=float)
    settled = not np.any(np.isnan(since)) and t_s - np.max(since) >= config.release_after_s - 1e-9
    for k in range(NUM_SOLES):
        if np.isfinite(released[k]):
            if (t_s - released[k] >= config.release_min_s - 1e-9 and speed[k] < config.reland_speed_mps
                    and height[k] <= config.reland_height_m):
                released[k] = np.nan  # back on the ground
        elif settled and not np.any(np.isfinite(released)) and speed[k] > config.release_speed_mps \
                and speed[k] >= np.max(speed):
            released[k] = t_s  # the faster sole, while the other stays
    return released


def schedule_step(t_s: float, plan_share, swing_fraction, normal_force_n, state: ScheduleState,
                  config: ContactDetectionConfig, period_s: float, sole_height_m=None,
                  sole_speed_mps=None, corner_height_m=None) -> ScheduleState:
    """(C1), (C2) and (C3) at the tick ``t_s``: the next `ScheduleState` from the plan's shares,
    the swing fractions (NaN where the plan does not swing), the estimated normal forces (N; None:
    no estimate, (C3) only), for ``touchdown_height_m`` each sole's height above the other (m),
    and for (C3) each sole's horizontal speed (m/s) and `lowest_corner_heights` (m)."""
    plan = np.asarray(plan_share, dtype=float)
    released = state.released_since_s
    full_since = full_share_since(t_s, plan, state.full_since_s)
    if sole_speed_mps is not None and corner_height_m is not None:
        released = release_step(t_s, plan, released, sole_speed_mps, corner_height_m, config, full_since)
    if normal_force_n is None:
        return ScheduleState(state.landed, state.held_since_s, state.baseline_n, plan.copy(), released, full_since)
    force = np.asarray(normal_force_n, dtype=float)
    tau = config.baseline_time_constant_s
    rise = force - state.baseline_n if tau > 0.0 else force
    if sole_height_m is not None and config.touchdown_height_m > 0.0:
        # A sole still high in the air has not landed, whatever the estimate says.
        rise = np.where(np.asarray(sole_height_m, dtype=float) <= config.touchdown_height_m, rise, -np.inf)
    _, landed = detect_touchdown(plan, swing_fraction, rise, state.landed, config)
    held = state.held_since_s.copy()
    for k in range(NUM_SOLES):
        if plan[k] <= 0.0 or config.late_hold_s <= 0.0:
            held[k] = np.nan
            continue
        touchdown = state.plan_before[k] <= 0.0  # the plan puts the sole down at this tick
        if touchdown and not state.landed[k]:
            held[k] = t_s
        if np.isfinite(held[k]) and (rise[k] > config.touchdown_force_n or t_s - held[k] >= config.late_hold_s - 1e-9):
            held[k] = np.nan  # landed (or waited long enough): the plan's share from now on
    baseline = state.baseline_n.copy()
    if tau > 0.0:
        swinging = (plan <= 0.0) | np.isfinite(held)
        blend = 1.0 - np.exp(-period_s / tau)
        baseline = np.where(swinging, baseline + blend * (force - baseline), force)
    return ScheduleState(landed, held, baseline, plan.copy(), released, full_since)


def scheduled_shares(plan_share, state: ScheduleState, config: ContactDetectionConfig) -> np.ndarray:
    """The shares the controller uses: the plan's, a (C1) early landing at ``early_share``, a
    (C2) held sole and a (C3) released one at 0."""
    shares = np.array(plan_share, dtype=float)
    early = state.landed & (shares <= 0.0)
    shares[early] = config.early_share
    shares[np.isfinite(state.held_since_s) & (shares > 0.0)] = 0.0
    if np.all(shares > 0.0):  # (C3) in double support only: a plan that lifts a sole ends a release
        shares[state.released] = 0.0
    return shares


class ContactScheduler(LeafSystem):
    """The schedule the controller uses: the plan's load shares with (C1)'s early touch-downs
    and (C2)'s late ones.

    Input ports:
        plan_contact_schedule: 2, the plan's load shares [left, right].
        swing_fraction: 2, each sole's elapsed fraction of its planned swing (NaN when not swinging).
        estimated_contact_wrenches: 12, the momentum observer's ``F_hat`` (`WRENCH_ORDER` per
            sole, world, N and N m). Unconnected: the plan alone.
        kinematics (optional): abstract `TaskKinematics`, for ``touchdown_height_m`` (read in the
            update only: the schedule does not feed through from it).
    Output ports:
        contact_state: abstract `ContactState`, what every block reads: the load shares of
            ``contact_schedule`` and the soles ``released``.
        contact_schedule: 2, the load shares the controller uses: the plan's, with each latched
            sole at least at ``early_share`` and each held one at 0 (no delay on the plan).
        early_touchdown: 2, 1.0 for a sole latched by (C1).
        late_touchdown: 2, 1.0 for a sole held swinging by (C2).
        released: 2, 1.0 for a sole released by (C3).

    Discrete state: `ScheduleState` (12), updated at ``period_s`` from the inputs of the tick.
    (C3) needs ``sole_rectangles_m`` (NUM_SOLES x 4: x_min, x_max, y_min, y_max in each sole frame).
    """

    def __init__(self, config: ContactDetectionConfig, period_s: float, sole_rectangles_m=None):
        super().__init__()
        config.validate()
        if config.touchdown_force_n is None:
            raise ValueError("ContactScheduler: contact_detection.touchdown_force_n is empty; derive it from the "
                             "robot's weight first (resolve_contact_detection)")
        self._config, self._period = config, float(period_s)
        if config.release_speed_mps > 0.0:
            if sole_rectangles_m is None or np.shape(sole_rectangles_m) != (NUM_SOLES, 4):
                raise ValueError("ContactScheduler: release_speed_mps (C3) needs the sole rectangles "
                                 f"({NUM_SOLES} x 4), got {sole_rectangles_m!r}")
            self._corners = np.array([rectangle_corners(r) for r in sole_rectangles_m])
        self._plan = self.DeclareVectorInputPort("plan_contact_schedule", NUM_SOLES)
        self._fraction = self.DeclareVectorInputPort("swing_fraction", NUM_SOLES)
        self._wrenches = self.DeclareVectorInputPort("estimated_contact_wrenches", 6 * NUM_SOLES)
        self._kinematics = self.DeclareAbstractInputPort("kinematics", AbstractValue.Make(None))
        self._state = self.DeclareDiscreteState(ScheduleState.initial().to_vector())
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        xd = {self.xd_ticket()}
        self.DeclareAbstractOutputPort("contact_state", lambda: AbstractValue.Make(DOUBLE_SUPPORT),
                                       self._calc_contact_state,
                                       prerequisites_of_calc={self._plan.ticket(), self.xd_ticket()})
        self.DeclareVectorOutputPort("contact_schedule", NUM_SOLES, self._calc_schedule,
                                     prerequisites_of_calc={self._plan.ticket(), self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "early_touchdown", NUM_SOLES,
            lambda context, out: out.SetFromVector(self._schedule_state(context).landed.astype(float)),
            prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort(
            "late_touchdown", NUM_SOLES,
            lambda context, out: out.SetFromVector(np.isfinite(self._schedule_state(context).held_since_s).astype(float)),
            prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort(
            "released", NUM_SOLES,
            lambda context, out: out.SetFromVector(self._schedule_state(context).released.astype(float)),
            prerequisites_of_calc=xd)

    def _schedule_state(self, context) -> ScheduleState:
        return ScheduleState.from_vector(context.get_discrete_state(self._state).get_value())

    def _calc_contact_state(self, context, output) -> None:
        state = self._schedule_state(context)
        output.set_value(ContactState(scheduled_shares(self._plan.Eval(context), state, self._config), state.released))

    def _calc_schedule(self, context, output: BasicVector) -> None:
        output.SetFromVector(scheduled_shares(self._plan.Eval(context), self._schedule_state(context), self._config))

    def _update(self, context, discrete_state) -> None:
        detect = self._config.enabled and self._wrenches.HasValue(context)
        release = self._config.release_speed_mps > 0.0
        if not (detect or release):
            return
        if release and not self._kinematics.HasValue(context):
            raise RuntimeError("ContactScheduler: release_speed_mps (C3) needs the kinematics input connected")
        forces = self._wrenches.Eval(context)[2::6] if detect else None
        fraction = np.nan_to_num(self._fraction.Eval(context), nan=-1.0)
        height = speed = corners = None
        if self._kinematics.HasValue(context):
            kin = self._kinematics.Eval(context)
            z = kin.sole_positions_m[:, 2]
            height = z - z[::-1]  # each sole above the other
            if release:
                v = np.asarray(kin.sole_twists, dtype=float).reshape(NUM_SOLES, 6)
                speed = np.hypot(v[:, 0], v[:, 1])
                corners = lowest_corner_heights(kin.sole_positions_m, kin.sole_rotations, self._corners)
        state = schedule_step(context.get_time(), self._plan.Eval(context), fraction, forces,
                              self._schedule_state(context), self._config, self._period, height, speed, corners)
        discrete_state.set_value(self._state, state.to_vector())
