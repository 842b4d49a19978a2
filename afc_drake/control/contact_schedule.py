"""The contact schedule a walk uses: the plan's, corrected by the estimated sole wrenches.

The plan (`walking_reference.load_shares`) says when each sole swings. A real foot lands when it
touches the ground, which is not exactly then: a heel that meets the floor 20 ms early, a
floor a few millimetres high. The controller has no force sensor; what it has is the wrench the
joint torques imply at each sole, the generalized-momentum residual of the momentum observer
(`momentum_observer.observe`, ``F_hat = J_cj^-T r_j``): it stays near zero on a swinging sole
(only the leg's unmodelled friction shows) and jumps when the sole meets the ground.

Rule (C1), per sole, each tick:

- a sole the plan lets swing is declared **landed** when its estimated normal force
  ``f_z = F_hat_z`` (world) exceeds ``touchdown_force_n`` while its swing is past
  ``earliest_touchdown_fraction`` of the planned swing time (so the lift-off's own transient,
  and a heavy-footed lift, are not mistaken for a landing);
- a landed sole stays in contact (a bouncing heel does not switch it back), with load share
  ``max(plan, early_share)``: it is fixed in the TSID and Eq. (13), and carries a small share of
  the load until the plan's transfer takes it to 1;
- the latch clears when the plan itself has the sole in contact again.

The plan's lift-off is kept as planned: an unloaded sole lifts when it is told to.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from afc_drake.control.com_kinematics import NUM_SOLES


@dataclass
class ContactDetectionConfig:
    """``controller.walking.contact_detection``: (C1)."""

    #: Declare touch-downs from the estimated sole wrench (false: the plan alone). Off by default:
    #: on REEM-C's walk a sole touches 35-85 ms before the plan with 30-140 N, and the estimate
    #: of a swinging sole's normal force has a standard deviation of 65-85 N (the friction the
    #: compensation misses, which the observer blames on the soles), so any threshold low enough
    #: to see a landing fires in mid-swing.
    enabled: bool = False
    #: Estimated normal force (world z) above which a swinging sole has landed, N.
    touchdown_force_n: float = 60.0
    #: A landing is accepted after this fraction of the planned swing time.
    earliest_touchdown_fraction: float = 0.6
    #: Load share of a sole that landed before its planned touch-down.
    early_share: float = 0.02

    def validate(self, where: str = "controller.walking.contact_detection") -> None:
        if not (np.isfinite(self.touchdown_force_n) and self.touchdown_force_n > 0.0):
            raise ValueError(f"{where}.touchdown_force_n must be > 0, got {self.touchdown_force_n}")
        if not 0.0 <= self.earliest_touchdown_fraction <= 1.0:
            raise ValueError(f"{where}.earliest_touchdown_fraction must be in [0, 1], "
                             f"got {self.earliest_touchdown_fraction}")
        if not 0.0 < self.early_share <= 1.0:
            raise ValueError(f"{where}.early_share must be in (0, 1], got {self.early_share}")


def detect_touchdown(plan_share, swing_fraction, normal_force_n, landed, config: ContactDetectionConfig):
    """(C1) for one tick: ``(shares, landed)`` from the plan's shares (NUM_SOLES), each sole's
    elapsed fraction of its planned swing (NaN where it does not swing), the estimated normal
    forces (N) and the latches of the last tick."""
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


class ContactScheduler(LeafSystem):
    """The schedule the controller uses: the plan's load shares with (C1)'s early touch-downs.

    Input ports:
        plan_contact_schedule: 2, the plan's load shares [left, right].
        swing_fraction: 2, each sole's elapsed fraction of its planned swing (NaN when not swinging).
        estimated_contact_wrenches: 12, the momentum observer's ``F_hat`` (`WRENCH_ORDER` per
            sole, world, N and N m). Unconnected: the plan alone.
    Output ports:
        contact_schedule: 2, the load shares the controller uses: the plan's, with each latched
            sole at least at ``early_share`` (no delay on the plan).
        early_touchdown: 2, 1.0 for a sole latched by (C1).

    Discrete state: the latches (2), updated at ``period_s`` from the inputs of the tick.
    """

    def __init__(self, config: ContactDetectionConfig, period_s: float):
        super().__init__()
        config.validate()
        self._config = config
        self._plan = self.DeclareVectorInputPort("plan_contact_schedule", NUM_SOLES)
        self._fraction = self.DeclareVectorInputPort("swing_fraction", NUM_SOLES)
        self._wrenches = self.DeclareVectorInputPort("estimated_contact_wrenches", 6 * NUM_SOLES)
        self._state = self.DeclareDiscreteState(NUM_SOLES)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        xd = {self.xd_ticket()}
        self.DeclareVectorOutputPort("contact_schedule", NUM_SOLES, self._calc_schedule,
                                     prerequisites_of_calc={self._plan.ticket(), self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "early_touchdown", NUM_SOLES,
            lambda context, out: out.SetFromVector(context.get_discrete_state(self._state).get_value()),
            prerequisites_of_calc=xd)

    def _calc_schedule(self, context, output: BasicVector) -> None:
        shares = np.array(self._plan.Eval(context), dtype=float)
        landed = context.get_discrete_state(self._state).get_value() > 0.5
        early = landed & (shares <= 0.0)
        shares[early] = self._config.early_share
        output.SetFromVector(shares)

    def _update(self, context, discrete_state) -> None:
        if not self._config.enabled or not self._wrenches.HasValue(context):
            return
        landed = context.get_discrete_state(self._state).get_value() > 0.5
        forces = self._wrenches.Eval(context)[2::6]
        fraction = np.nan_to_num(self._fraction.Eval(context), nan=-1.0)
        _, landed = detect_touchdown(self._plan.Eval(context), fraction, forces, landed, self._config)
        discrete_state.set_value(self._state, landed.astype(float))
