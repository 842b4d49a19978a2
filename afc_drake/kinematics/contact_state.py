"""The contact state: which soles carry how much of the robot, and which are released.

One typed signal, `ContactState`, made by one producer per controller (the walk's
`locomotion.contact_schedule.ContactScheduler`; none while standing, where every reader takes
`DOUBLE_SUPPORT`) and read from the same port by every block that depends on contact: the CoM
kinematics (which soles are fixed in `J_s_bar` of Eq. (13), carried on as
`TaskKinematics.load_share` to the distribution, the TSID and the sliding variable), the EKF
(which soles anchor the estimate, docs/equations.md (E7)) and the swing-foot task ((S5), (S6)).
"""

from dataclasses import dataclass, field

import numpy as np

#: Soles of a biped, in the order of every per-sole signal: left, right.
NUM_SOLES = 2


@dataclass(frozen=True)
class ContactState:
    """``load_share`` (NUM_SOLES,): each sole's share of the load in [0, 1] (0 swinging, 1 in
    full contact, in between loading or unloading in double support; at least one above 0: no
    flight phases). ``released`` (NUM_SOLES,) bool: a sole the schedule has let go of while the
    plan has it down, docs/equations.md (C3). Both are read-only copies; a state that breaks
    these rules cannot be made (ValueError naming the field and the value)."""

    load_share: np.ndarray
    released: np.ndarray = field(default_factory=lambda: np.zeros(NUM_SOLES, bool))

    def __post_init__(self):
        share = np.array(self.load_share, dtype=float)
        released = np.array(self.released, dtype=bool)
        if share.shape != (NUM_SOLES,) or not ((share >= 0.0) & (share <= 1.0)).all():
            raise ValueError(f"ContactState.load_share must be {NUM_SOLES} load shares in [0, 1] "
                             f"[left, right] (0.0 swinging), got {share.tolist()}")
        if not (share > 0.0).any():
            raise ValueError(f"ContactState.load_share is {share.tolist()}: at least one sole must be in "
                             "contact (no flight phases)")
        if released.shape != (NUM_SOLES,):
            raise ValueError(f"ContactState.released must be {NUM_SOLES} flags [left, right], "
                             f"got {released.tolist()}")
        share.setflags(write=False)
        released.setflags(write=False)
        object.__setattr__(self, "load_share", share)
        object.__setattr__(self, "released", released)

    @property
    def swinging(self) -> np.ndarray:
        """(NUM_SOLES,) bool: the soles with no share of the load."""
        return self.load_share <= 0.0


#: Both soles down and loaded: what a block reads when no producer is connected (standing).
DOUBLE_SUPPORT = ContactState(np.ones(NUM_SOLES))


def read_contact_state(port, context) -> ContactState:
    """The `ContactState` on the abstract input ``port``, or `DOUBLE_SUPPORT` if unconnected."""
    return port.Eval(context) if port.HasValue(context) else DOUBLE_SUPPORT
