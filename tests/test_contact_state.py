"""The contact state (afc_drake.kinematics.contact_state): one signal, and only physical ones.

A contact state says how the robot's weight is shared between its soles. Shares outside [0, 1]
and a robot with no sole on the ground (a flight phase, which no block models) cannot be made,
so no block that reads one has to guess; the walk's scheduler hands the same shares and
releases on its contact state as on the vector outputs it logs."""

import numpy as np
import pytest

from afc_drake.kinematics.contact_state import DOUBLE_SUPPORT, NUM_SOLES, ContactState
from afc_drake.locomotion.contact_schedule import ContactDetectionConfig, ContactScheduler


@pytest.mark.parametrize("value, text", [
    ((1.5, 1.0), "1.5"), ((np.nan, 1.0), "nan"), ((1.0, np.inf), "inf"), ((1.0, -1.0), "-1.0"),
    ((2.0, 0.0), "2.0"), ((0.0, 0.0), "at least one sole"), ((1.0,), "[1.0]"),
])
def test_a_contact_state_off_the_ground_or_outside_0_1_cannot_be_made(value, text):
    with pytest.raises(ValueError, match=r"ContactState\.load_share") as raised:
        ContactState(np.array(value))
    assert text in str(raised.value)


def test_released_must_name_each_sole():
    with pytest.raises(ValueError, match=r"ContactState\.released"):
        ContactState(np.ones(NUM_SOLES), np.zeros(3, bool))


def test_a_contact_state_is_read_only_and_says_which_sole_swings():
    state = ContactState(np.array([1.0, 0.0]), np.array([False, True]))
    np.testing.assert_array_equal(state.swinging, [False, True])
    with pytest.raises(ValueError):
        state.load_share[0] = 0.5
    assert not DOUBLE_SUPPORT.swinging.any() and not DOUBLE_SUPPORT.released.any()


def test_the_scheduler_hands_the_shares_and_releases_it_logs():
    scheduler = ContactScheduler(ContactDetectionConfig(enabled=True, touchdown_force_n=60.0), 0.005)
    context = scheduler.CreateDefaultContext()
    scheduler.GetInputPort("plan_contact_schedule").FixValue(context, [0.3, 0.7])
    scheduler.GetInputPort("swing_fraction").FixValue(context, [np.nan, np.nan])
    state = scheduler.GetOutputPort("contact_state").Eval(context)
    np.testing.assert_array_equal(state.load_share, scheduler.GetOutputPort("contact_schedule").Eval(context))
    np.testing.assert_array_equal(state.released, scheduler.GetOutputPort("released").Eval(context) > 0.5)
    np.testing.assert_array_equal(state.load_share, [0.3, 0.7])


def test_flags_given_as_0_and_1_pick_the_released_sole_and_cannot_be_changed():
    """The scheduler logs its releases as 0.0/1.0 (and a caller may pass ints): the state keeps
    them as flags, so that they select the released sole rather than index by value, and like
    the shares they are a read-only copy (a reader cannot release a sole behind the producer)."""
    given = np.array([0, 1])
    state = ContactState((1, 1), given)
    assert state.load_share.dtype == float and state.released.dtype == bool
    np.testing.assert_array_equal(np.array(["left", "right"])[state.released], ["right"])
    np.testing.assert_array_equal(np.array(["left", "right"])[ContactState((1.0, 1.0), [1.0, 0.0]).released],
                                  ["left"])
    with pytest.raises(ValueError):
        state.released[0] = True
    given[0] = 1  # a copy: the caller's array does not reach the state
    np.testing.assert_array_equal(state.released, [False, True])


def test_no_sole_in_contact_is_refused_as_a_flight_phase():
    with pytest.raises(ValueError, match=r"at least one sole must be in contact \(no flight phases\)"):
        ContactState(np.zeros(NUM_SOLES))
