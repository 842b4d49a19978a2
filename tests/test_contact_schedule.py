"""The contact schedule's rule (C1): a swinging sole is declared landed by its estimated normal
force late in its swing, stays landed through a bounce, and the plan takes over at its touch-down."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from afc_drake.control.contact_schedule import (
    ContactDetectionConfig,
    ContactScheduler,
    ScheduleState,
    detect_touchdown,
    schedule_step,
    scheduled_shares,
)

CONFIG = ContactDetectionConfig(enabled=True, touchdown_force_n=60.0, earliest_touchdown_fraction=0.6, early_share=0.02)


def test_a_late_force_lands_the_sole_early_and_the_latch_survives_a_bounce():
    plan, landed = np.array([1.0, 0.0]), np.zeros(2, bool)
    shares, landed = detect_touchdown(plan, [np.nan, 0.9], [800.0, 10.0], landed, CONFIG)
    np.testing.assert_array_equal(shares, [1.0, 0.0])  # nothing yet
    shares, landed = detect_touchdown(plan, [np.nan, 0.92], [700.0, 120.0], landed, CONFIG)
    np.testing.assert_array_equal(shares, [1.0, 0.02])
    shares, landed = detect_touchdown(plan, [np.nan, 0.94], [700.0, 0.0], landed, CONFIG)  # the heel bounces
    np.testing.assert_array_equal(shares, [1.0, 0.02])
    shares, landed = detect_touchdown(np.array([0.9, 0.1]), [np.nan, np.nan], [600.0, 200.0], landed, CONFIG)
    np.testing.assert_array_equal(shares, [0.9, 0.1])
    assert not landed.any()


def test_an_early_force_in_the_swing_is_not_a_landing():
    shares, landed = detect_touchdown(np.array([1.0, 0.0]), [np.nan, 0.3], [800.0, 500.0], np.zeros(2, bool), CONFIG)
    np.testing.assert_array_equal(shares, [1.0, 0.0])
    assert not landed.any()


def test_the_block_latches_at_its_tick_and_passes_the_plan_through_without_delay():
    builder = DiagramBuilder()
    scheduler = builder.AddSystem(ContactScheduler(CONFIG, 0.005))
    for port, value in (("plan_contact_schedule", [1.0, 0.0]), ("swing_fraction", [np.nan, 0.8]),
                        ("estimated_contact_wrenches", [0, 0, 800, 0, 0, 0, 0, 0, 100, 0, 0, 0])):
        source = builder.AddSystem(ConstantVectorSource(np.array(value, dtype=float)))
        builder.Connect(source.get_output_port(), scheduler.GetInputPort(port))
    simulator = Simulator(builder.Build())
    context = scheduler.GetMyContextFromRoot(simulator.get_context())
    np.testing.assert_array_equal(scheduler.GetOutputPort("contact_schedule").Eval(context), [1.0, 0.0])
    simulator.AdvanceTo(0.0051)
    np.testing.assert_array_equal(scheduler.GetOutputPort("contact_schedule").Eval(context), [1.0, 0.02])
    np.testing.assert_array_equal(scheduler.GetOutputPort("early_touchdown").Eval(context), [0.0, 1.0])


@pytest.mark.parametrize("key, value", [("touchdown_force_n", 0.0), ("earliest_touchdown_fraction", 1.5),
                                        ("early_share", 0.0)])
def test_bad_settings_name_the_key(key, value):
    with pytest.raises(ValueError, match=f"controller.walking.contact_detection.{key}"):
        ContactDetectionConfig(**{key: value}).validate()


HOLD = ContactDetectionConfig(enabled=True, touchdown_force_n=100.0, earliest_touchdown_fraction=0.85,
                              baseline_time_constant_s=0.05, late_hold_s=0.06, touchdown_height_m=0.003)
DT = 0.005


def run_schedule(plans, forces, heights=None, config=HOLD):
    """`schedule_step` over ticks of ``DT``: the shares the controller uses at each."""
    state, shares = ScheduleState.initial(), []
    swing_ticks = sum(1 for plan in plans if plan[1] <= 0.0)
    for k, (plan, force) in enumerate(zip(plans, forces, strict=True)):
        fraction = [np.nan if p > 0 else k / swing_ticks for p in plan]  # the right sole swings first
        state = schedule_step(k * DT, plan, fraction, force, state, config, DT,
                              None if heights is None else heights[k])
        shares.append(scheduled_shares(plan, state, config))
    return np.array(shares)


def swing_then_contact(n_swing, n_contact, share=0.1):
    return [[1.0, 0.0]] * n_swing + [[0.9, share]] * n_contact


def test_a_sole_the_plan_puts_down_is_held_until_its_estimate_rises_over_its_swing_value():
    """(C2): the right sole's estimate sits at a steady 150 N offset through its swing (above
    the threshold: an absolute test would have landed it long ago); the plan puts it down at
    tick 40, it lands at tick 43 (the estimate jumps 300 N): held at 0 until then, the plan's
    share from then on."""
    plans = swing_then_contact(40, 20)
    forces = [[800.0, 150.0]] * 43 + [[500.0, 450.0]] * 17
    shares = run_schedule(plans, forces)
    np.testing.assert_array_equal(shares[:43, 1], 0.0)
    np.testing.assert_array_equal(shares[43:, 1], 0.1)
    np.testing.assert_array_equal(shares[:, 0], [p[0] for p in plans])


def test_a_sole_that_never_shows_a_landing_is_released_after_late_hold_s():
    plans = swing_then_contact(40, 30)
    shares = run_schedule(plans, [[800.0, 20.0]] * 70)
    held = np.flatnonzero((np.array(plans)[:, 1] > 0) & (shares[:, 1] == 0.0))
    assert held[0] == 40 and len(held) == round(HOLD.late_hold_s / DT)
    assert (shares[40 + len(held):, 1] == 0.1).all()


def test_a_sole_still_in_the_air_does_not_land_on_a_jump_of_its_estimate():
    """The height gate: the same jump 5 mm above the other sole is the leg's friction, not a
    landing (held to the end of the hold); at 1 mm it lands."""
    plans = swing_then_contact(40, 20)
    forces = [[800.0, 20.0]] * 42 + [[500.0, 400.0]] * 18
    high = run_schedule(plans, forces, [[0.0, 0.005]] * 60)
    low = run_schedule(plans, forces, [[0.0, 0.001]] * 60)
    assert (high[40:52, 1] == 0.0).all()
    assert (low[40:42, 1] == 0.0).all() and (low[42:, 1] == 0.1).all()


def test_an_early_landing_is_latched_late_in_the_swing_and_not_held_at_the_plans_touchdown():
    """(C1) with the baseline: the jump at tick 36 (90 % of the swing) lands the sole early at
    ``early_share``; at the plan's touch-down it takes the plan's share at once (no hold)."""
    plans = swing_then_contact(40, 10)
    forces = [[800.0, 30.0]] * 36 + [[600.0, 300.0]] * 14
    shares = run_schedule(plans, forces)
    np.testing.assert_array_equal(shares[:36, 1], 0.0)
    np.testing.assert_array_equal(shares[36:40, 1], HOLD.early_share)
    np.testing.assert_array_equal(shares[40:, 1], 0.1)


@pytest.mark.parametrize("key, value", [("late_hold_s", -0.01), ("baseline_time_constant_s", np.nan),
                                        ("touchdown_height_m", -0.001), ("touchdown_height_m", np.inf)])
def test_bad_hold_settings_name_the_key(key, value):
    with pytest.raises(ValueError, match=f"controller.walking.contact_detection.{key}"):
        ContactDetectionConfig(**{key: value}).validate()
