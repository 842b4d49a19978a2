"""The contact schedule's rule (C1): a swinging sole is declared landed by its estimated normal
force late in its swing, stays landed through a bounce, and the plan takes over at its touch-down."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, PortDataType
from pydrake.systems.primitives import ConstantVectorSource

from afc_drake.locomotion.contact_schedule import (
    ContactDetectionConfig,
    ContactScheduler,
    ScheduleState,
    detect_touchdown,
    release_step,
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


# The threshold of (C1) and (C2), at both sides of it and at half of it: a sole whose estimated
# normal force rises by less than ``touchdown_force_n`` above its swing baseline has not landed
# (the leg's friction moves the estimate by tens of N in mid-swing); by more, it has.
#: (the threshold itself, "exceeds", only against the estimate: the baseline is within 0.02 N
#: of a steady offset, not at it.)
THRESHOLD_FRACTIONS = [(0.5, False), (0.98, False), (1.02, True), (1.5, True)]


@pytest.mark.parametrize("fraction, lands", [*THRESHOLD_FRACTIONS, (1.0, False)])
def test_a_sole_lands_only_on_a_force_above_the_touchdown_threshold(fraction, lands):
    force = fraction * CONFIG.touchdown_force_n
    shares, landed = detect_touchdown(np.array([1.0, 0.0]), [np.nan, 0.9], [800.0, force], np.zeros(2, bool), CONFIG)
    assert landed[1] == lands
    np.testing.assert_array_equal(shares, [1.0, CONFIG.early_share if lands else 0.0])


def swing_offset_then_rise(rise_n, n_swing, n_contact, rise_at, offset_n=150.0):
    """The right sole's estimate: a steady ``offset_n`` through the swing (the leg's friction, which
    the baseline learns), ``offset_n + rise_n`` from tick ``rise_at`` on."""
    return [[800.0, offset_n]] * rise_at + [[500.0, offset_n + rise_n]] * (n_swing + n_contact - rise_at)


@pytest.mark.parametrize("fraction, lands", THRESHOLD_FRACTIONS)
def test_an_early_landing_needs_a_rise_above_the_threshold_over_the_swing_baseline(fraction, lands):
    """(C1) with the baseline: after 90 ticks of a steady 150 N (the baseline has it to 0.02 N),
    the estimate rises by ``fraction`` of the threshold at 90 % of the swing. Above the threshold
    the sole is landed early at ``early_share``; below it, it swings on to the plan's touch-down."""
    plans = swing_then_contact(100, 5)
    forces = swing_offset_then_rise(fraction * HOLD.touchdown_force_n, 100, 5, rise_at=90)
    shares = run_schedule(plans, forces)
    np.testing.assert_array_equal(shares[:90, 1], 0.0)
    np.testing.assert_array_equal(shares[90:100, 1], HOLD.early_share if lands else 0.0)


@pytest.mark.parametrize("fraction, lands", THRESHOLD_FRACTIONS)
def test_a_held_sole_lands_on_a_rise_above_the_threshold_and_not_below(fraction, lands):
    """(C2): the plan puts the sole down at tick 100; its estimate rises by ``fraction`` of the
    threshold at tick 102. Above the threshold the hold ends there (the plan's share); below it,
    the sole is held to the end of ``late_hold_s``."""
    plans = swing_then_contact(100, 20)
    forces = swing_offset_then_rise(fraction * HOLD.touchdown_force_n, 100, 20, rise_at=102)
    shares = run_schedule(plans, forces)
    end_of_hold = 100 + (2 if lands else round(HOLD.late_hold_s / DT))
    np.testing.assert_array_equal(shares[:end_of_hold, 1], 0.0)
    np.testing.assert_array_equal(shares[end_of_hold:, 1], 0.1)


RELEASE = ContactDetectionConfig(release_speed_mps=0.03, reland_speed_mps=0.01, reland_height_m=0.003,
                                 release_min_s=0.05, release_after_s=1.0, touchdown_force_n=60.0)


def run_release(plans, speeds, heights, config=RELEASE, t0=2.0):
    """(C3) through `schedule_step` (no force estimate) over ticks of ``DT`` from ``t0``: the
    shares the controller uses at each."""
    state, shares = ScheduleState.initial(), []
    for k, (plan, speed, height) in enumerate(zip(plans, speeds, heights, strict=True)):
        state = schedule_step(t0 + k * DT, plan, [np.nan, np.nan], None, state, config, DT,
                              sole_speed_mps=speed, corner_height_m=height)
        shares.append(scheduled_shares(plan, state, config))
    return np.array(shares)


def test_a_sole_that_slides_in_double_support_is_released_until_it_is_still_and_down():
    """(C3): the right sole, scheduled down, slides at 0.1 m/s from tick 5 (the left still): it
    is released at once (share 0), stays released while it moves or hovers 5 mm up, and is back
    at the tick it is both still and within 3 mm of the left sole's lowest corner. The left is
    never released meanwhile, though it slides too at tick 12 (one sole at a time)."""
    n = 40
    plans = [[1.0, 1.0]] * n
    speeds = [[0.0, 0.0]] * 5 + [[0.0, 0.1]] * 5 + [[0.05, 0.0]] * 5 + [[0.0, 0.0]] * 25
    heights = [[0.0, 0.0]] * 5 + [[-0.005, 0.005]] * 20 + [[-0.001, 0.001]] * 15
    shares = run_release(plans, speeds, heights)
    np.testing.assert_array_equal(shares[:5], 1.0)
    np.testing.assert_array_equal(shares[5:25, 1], 0.0)  # moving, then hovering
    np.testing.assert_array_equal(shares[25:, 1], 1.0)  # still and down (and past release_min_s)
    np.testing.assert_array_equal(shares[:, 0], 1.0)
    # The faster of two moving soles is the one released.
    both = run_release([[1.0, 1.0]] * 3, [[0.1, 0.2]] * 3, [[0.0, 0.0]] * 3)
    np.testing.assert_array_equal(both[-1], [1.0, 0.0])


def test_a_release_lasts_release_min_s_and_a_sole_below_the_speed_is_never_released():
    shares = run_release([[1.0, 1.0]] * 20, [[0.0, 0.1]] + [[0.0, 0.0]] * 19, [[0.0, 0.0]] * 20)
    released = np.flatnonzero(shares[:, 1] == 0.0)
    assert released[0] == 0 and len(released) == round(RELEASE.release_min_s / DT)
    slow = run_release([[1.0, 1.0]] * 10, [[0.0, 0.029]] * 10, [[0.0, 0.0]] * 10)
    np.testing.assert_array_equal(slow, 1.0)


def test_no_release_in_a_transfer_nor_in_the_settling_after_it_and_the_plan_ends_one():
    """(C3) only once the plan has had both soles at full share for ``release_after_s``: the
    plan brings the right sole back to 1 at tick 2; a slide at tick 100 (0.49 s later) is not
    released, one at tick 202 (1.0 s) is. A plan that lifts a sole ends a release: the shares
    are the plan's (never both soles at 0)."""
    plans = [[1.0, 0.5]] * 2 + [[1.0, 1.0]] * 210
    speeds = [[0.0, 0.0]] * 100 + [[0.0, 0.1]] * 5 + [[0.0, 0.0]] * 97 + [[0.0, 0.1]] * 10
    shares = run_release(plans, speeds, [[0.0, 0.0]] * 212)
    np.testing.assert_array_equal(shares[:202, 1], [p[1] for p in plans[:202]])
    assert shares[202, 1] == 0.0
    lifts = run_release([[1.0, 1.0]] * 3 + [[0.0, 1.0]] * 3, [[0.0, 0.1]] * 6, [[0.0, 0.0]] * 6)
    assert lifts[2, 1] == 0.0
    np.testing.assert_array_equal(lifts[3:], [[0.0, 1.0]] * 3)
    # The block's output is the plan of this tick with the state of the last: the plan lifting
    # the left while the right is still released gives the plan's shares.
    state = ScheduleState.initial()
    state.released_since_s[1] = 2.0
    np.testing.assert_array_equal(scheduled_shares([0.0, 1.0], state, RELEASE), [0.0, 1.0])
    np.testing.assert_array_equal(scheduled_shares([1.0, 1.0], state, RELEASE), [1.0, 0.0])


def test_the_lowest_corner_heights_see_a_sole_rolled_on_its_edge_as_down():
    """A sole rolled 0.1 rad about its outer edge has its origin 8 mm up, but its outer edge on
    the floor; the other sole 4 mm above the floor is 4 mm above it."""
    from afc_drake.locomotion.contact_schedule import lowest_corner_heights
    from afc_drake.robot.description import rectangle_corners
    rect = np.array([[-0.08, 0.13, -0.06, 0.08], [-0.08, 0.13, -0.08, 0.06]])
    roll = 0.1
    R_left = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(roll), -np.sin(roll)], [0.0, np.sin(roll), np.cos(roll)]])
    R_left = R_left.T  # rolled about +x by -0.1 rad: its outer (+y) edge down
    edge_z = 0.08 * R_left[2, 1]
    positions = np.array([[0.0, 0.075, -edge_z], [0.0, -0.075, 0.004]])
    assert positions[0, 2] > 0.0079
    heights = lowest_corner_heights(positions, np.array([R_left, np.eye(3)]), [rectangle_corners(r) for r in rect])
    np.testing.assert_allclose(heights, [-0.004, 0.004], atol=1e-12)


@pytest.mark.parametrize("key, value, message", [
    ("release_speed_mps", -0.1, "release_speed_mps"), ("release_after_s", np.nan, "release_after_s"),
    ("reland_speed_mps", 0.05, "reland_speed_mps .* must be < release_speed_mps")])
def test_bad_release_settings_name_the_key(key, value, message):
    settings = {"release_speed_mps": 0.03, key: value}
    with pytest.raises(ValueError, match=f"controller.walking.contact_detection.{message}"):
        ContactDetectionConfig(**settings).validate()


def test_the_release_needs_the_sole_rectangles_and_the_stance_hold():
    with pytest.raises(ValueError, match="release_speed_mps .* needs the sole rectangles"):
        ContactScheduler(ContactDetectionConfig(release_speed_mps=0.03, touchdown_force_n=60.0), 0.005)
    from pathlib import Path

    from afc_drake.scenario import ScenarioError, load_scenario
    diagrams = Path(__file__).resolve().parents[1] / "diagrams"
    with pytest.raises(ScenarioError, match="release_speed_mps .* needs controller.walking.swing_foot.stance_hold"):
        load_scenario(diagrams / "walk.yaml", ["{controller: {walking: {contact_detection: {release_speed_mps: 0.03}}}}"])


def test_a_landing_is_seen_when_the_load_builds_up_over_several_ticks():
    """A foot loads over 10-20 ms, not in one tick: the estimate climbing 75 N a tick (under the
    100 N threshold each tick) from its 150 N swing value to 450 N still lands the sole, as the
    baseline is a low-pass (time constant 50 ms), not the last tick's value."""
    plans = swing_then_contact(100, 5)
    forces = [[800.0, 150.0]] * 90 + [[700.0, 150.0 + 75.0 * k] for k in range(1, 5)] + [[500.0, 450.0]] * 11
    shares = run_schedule(plans, forces)
    np.testing.assert_array_equal(shares[:91, 1], 0.0)
    np.testing.assert_array_equal(shares[92:100, 1], HOLD.early_share)


def test_the_swing_baseline_is_a_first_order_low_pass_reset_in_contact():
    """After one time constant of a steady estimate the baseline has 1 - 1/e of it; in contact it
    is the estimate itself."""
    state, ticks = ScheduleState.initial(), round(HOLD.baseline_time_constant_s / DT)
    for k in range(200 * ticks):
        state = schedule_step(k * DT, [1.0, 0.0], [np.nan, 0.0], [300.0, 100.0], state, HOLD, DT)
        if k + 1 == ticks:
            np.testing.assert_allclose(state.baseline_n, [300.0, 100.0 * (1.0 - math.exp(-1.0))], rtol=1e-12)
    np.testing.assert_allclose(state.baseline_n, [300.0, 100.0], rtol=1e-12)


def test_a_held_sole_on_a_rise_exactly_at_the_threshold_is_still_held():
    """(C2) "exceeds": against the estimate itself (no baseline), a rise to exactly
    ``touchdown_force_n`` does not end the hold."""
    config = ContactDetectionConfig(enabled=True, touchdown_force_n=100.0, earliest_touchdown_fraction=0.85,
                                    late_hold_s=0.06)
    plans = swing_then_contact(40, 20)
    shares = run_schedule(plans, [[800.0, 20.0]] * 42 + [[700.0, 100.0]] * 18, config=config)
    np.testing.assert_array_equal(shares[40:52, 1], 0.0)
    np.testing.assert_array_equal(shares[52:, 1], 0.1)
    shares = run_schedule(plans, [[800.0, 20.0]] * 42 + [[700.0, 100.5]] * 18, config=config)
    np.testing.assert_array_equal(shares[40:42, 1], 0.0)
    np.testing.assert_array_equal(shares[42:, 1], 0.1)


def test_a_hold_never_lasts_longer_than_late_hold_s_whatever_the_other_sole_does():
    """The plan puts the right sole down at tick 40 and lifts the left at tick 44, in the hold;
    the right never shows its landing: it takes the plan's share ``late_hold_s`` after its
    planned touch-down, though the left swings."""
    plans = [[1.0, 0.0]] * 40 + [[1.0, 1.0]] * 4 + [[0.0, 1.0]] * 20
    shares = run_schedule(plans, [[400.0, 20.0]] * 64)
    hold = round(HOLD.late_hold_s / DT)
    np.testing.assert_array_equal(shares[40:40 + hold, 1], 0.0)
    np.testing.assert_array_equal(shares[40 + hold:, 1], 1.0)


def test_the_height_gate_lets_a_sole_land_at_its_height_and_is_off_at_zero():
    """``touchdown_height_m``: "at most this high" lands at exactly 3 mm; with 0 (no gate) a
    sole 5 mm up lands on the jump of its estimate."""
    plans = swing_then_contact(40, 20)
    forces = [[800.0, 20.0]] * 42 + [[500.0, 400.0]] * 18
    at_gate = run_schedule(plans, forces, [[0.0, HOLD.touchdown_height_m]] * 60)
    assert (at_gate[42:, 1] == 0.1).all()
    no_gate = dataclasses.replace(HOLD, touchdown_height_m=0.0)
    high = run_schedule(plans, forces, [[0.0, 0.005]] * 60, config=no_gate)
    assert (high[40:42, 1] == 0.0).all() and (high[42:, 1] == 0.1).all()


def test_the_plan_of_this_tick_wins_over_the_latch_of_the_last():
    """At the plan's touch-down tick a sole latched early takes the plan's share at once, and a
    plan given in integers (a full sole, a swinging one) gets the early share all the same."""
    state = ScheduleState.initial()
    state.landed[1] = True
    np.testing.assert_array_equal(scheduled_shares([0.9, 0.1], state, CONFIG), [0.9, 0.1])
    np.testing.assert_array_equal(scheduled_shares([1, 0], state, CONFIG), [1.0, CONFIG.early_share])
    shares, _ = detect_touchdown([1, 0], [np.nan, 0.9], [800.0, 100.0], [False, False], CONFIG)
    np.testing.assert_array_equal(shares, [1.0, CONFIG.early_share])


def test_the_schedule_state_survives_its_vector():
    state = ScheduleState(np.array([False, True]), np.array([np.nan, 1.5]), np.array([20.0, 30.0]),
                          np.array([1.0, 0.0]), np.array([2.0, np.nan]), np.array([-np.inf, 0.5]))
    back = ScheduleState.from_vector(state.to_vector())
    for name in ("landed", "held_since_s", "baseline_n", "plan_before", "released_since_s", "full_since_s"):
        np.testing.assert_array_equal(getattr(back, name), getattr(state, name))
    assert back.to_vector().shape == (12,)


@pytest.mark.parametrize("settings", [{"earliest_touchdown_fraction": 0.0}, {"earliest_touchdown_fraction": 1.0},
                                      {"early_share": 1.0}, {"touchdown_force_n": 0.5}])
def test_settings_at_the_ends_of_their_ranges_are_accepted(settings):
    ContactDetectionConfig(**settings).validate()


@pytest.mark.parametrize("key, value", [("early_share", 1.5), ("earliest_touchdown_fraction", -0.1)])
def test_settings_beyond_the_ends_of_their_ranges_name_the_key(key, value):
    with pytest.raises(ValueError, match=f"controller.walking.contact_detection.{key}"):
        ContactDetectionConfig(**{key: value}).validate()


def test_a_reland_speed_equal_to_the_release_speed_is_refused():
    with pytest.raises(ValueError, match="reland_speed_mps .* must be < release_speed_mps"):
        ContactDetectionConfig(release_speed_mps=0.03, reland_speed_mps=0.03).validate()


def test_the_release_thresholds_at_their_edges():
    """(C3) "exceeds" ``release_speed_mps``, "below" ``reland_speed_mps``, "at most"
    ``reland_height_m``, after ``release_min_s`` (its end included), and the plan lifting a
    sole ends every release."""
    full = [-np.inf, -np.inf]

    def step(released, speed, height, t=2.0, plan=(1.0, 1.0)):
        return release_step(t, plan, released, speed, height, RELEASE, full)

    np.testing.assert_array_equal(step([np.nan, np.nan], [0.0, 0.03], [0.0, 0.0]), [np.nan, np.nan])
    np.testing.assert_array_equal(step([np.nan, np.nan], [0.0, 0.031], [0.0, 0.0]), [np.nan, 2.0])
    back = step([np.nan, 2.0 - RELEASE.release_min_s], [0.0, 0.009], [0.0, RELEASE.reland_height_m])
    np.testing.assert_array_equal(back, [np.nan, np.nan])
    still_moving = step([np.nan, 1.9], [0.0, RELEASE.reland_speed_mps], [0.0, 0.0])
    np.testing.assert_array_equal(still_moving, [np.nan, 1.9])
    np.testing.assert_array_equal(step([np.nan, 1.9], [0.0, 0.0], [0.0, 0.0], plan=(0.0, 1.0)), [np.nan, np.nan])
    # Settled exactly release_after_s after both came to full share.
    settled = release_step(3.0, [1.0, 1.0], [np.nan, np.nan], [0.0, 0.1], [0.0, 0.0], RELEASE, [1.0, 2.0])
    np.testing.assert_array_equal(settled, [np.nan, 3.0])
    early = release_step(2.99, [1.0, 1.0], [np.nan, np.nan], [0.0, 0.1], [0.0, 0.0], RELEASE, [1.0, 2.0])
    np.testing.assert_array_equal(early, [np.nan, np.nan])


class Kinematics:
    """What `ContactScheduler` reads of `TaskKinematics`: the soles' poses and twists."""

    def __init__(self, z=(0.0, 0.0), speed=(0.0, 0.0)):
        self.sole_positions_m = np.array([[0.0, 0.1, z[0]], [0.0, -0.1, z[1]]])
        self.sole_rotations = np.array([np.eye(3), np.eye(3)])
        self.sole_twists = np.zeros(12)
        self.sole_twists[[0, 6]] = speed


def block(config, plan, fraction, wrenches=None, kinematics=None, rectangles=None):
    """A `ContactScheduler` with its inputs fixed, in a simulator; returns both."""
    scheduler = ContactScheduler(config, DT, rectangles)
    simulator = Simulator(scheduler)
    context = simulator.get_mutable_context()
    scheduler.GetInputPort("plan_contact_schedule").FixValue(context, np.asarray(plan, float))
    scheduler.GetInputPort("swing_fraction").FixValue(context, np.asarray(fraction, float))
    if wrenches is not None:
        scheduler.GetInputPort("estimated_contact_wrenches").FixValue(context, np.asarray(wrenches, float))
    if kinematics is not None:
        scheduler.GetInputPort("kinematics").FixValue(context, AbstractValue.Make(kinematics))
    return scheduler, simulator


def tick(scheduler, simulator, until_s=None):
    """Runs the block's ticks up to ``until_s`` (None: the next one); its outputs then."""
    context = simulator.get_context()
    simulator.AdvanceTo(context.get_time() + 0.5 * DT if until_s is None else until_s)
    return {name: scheduler.GetOutputPort(name).Eval(context)
            for name in ("contact_schedule", "early_touchdown", "late_touchdown", "released")}


def normal_forces(left_n, right_n):
    wrenches = np.zeros(12)
    wrenches[[2, 8]] = left_n, right_n
    return wrenches


def test_the_block_lands_a_sole_near_the_ground_and_not_one_high_in_the_air():
    """The height gate in the block: each sole's height above the other from the kinematics input
    (on a floor 5 cm up, the right sole 5 mm above the left does not land on the jump of its
    estimate; 1 mm above it, it does)."""
    for z, lands in ((0.005, False), (0.001, True)):
        scheduler, simulator = block(HOLD, [1.0, 0.0], [np.nan, 0.9], normal_forces(800.0, 400.0),
                                     Kinematics((0.05, 0.05 + z)))
        out = tick(scheduler, simulator)
        np.testing.assert_array_equal(out["early_touchdown"], [0.0, float(lands)])
        np.testing.assert_array_equal(out["contact_schedule"], [1.0, HOLD.early_share if lands else 0.0])
        np.testing.assert_array_equal(out["late_touchdown"], 0.0)


def test_the_block_holds_a_sole_the_plan_puts_down_and_reports_it():
    """(C2) in the block: a sole the plan puts down without a landing in its estimate shows in
    ``late_touchdown`` (and at share 0); a swinging sole is not "held"."""
    config = dataclasses.replace(HOLD, touchdown_height_m=0.0)
    scheduler, simulator = block(config, [1.0, 0.0], [np.nan, 0.5], normal_forces(800.0, 20.0))
    out = tick(scheduler, simulator)
    np.testing.assert_array_equal(out["late_touchdown"], 0.0)
    context = simulator.get_mutable_context()
    scheduler.GetInputPort("plan_contact_schedule").FixValue(context, np.array([0.9, 0.1]))
    scheduler.GetInputPort("swing_fraction").FixValue(context, np.array([np.nan, np.nan]))
    out = tick(scheduler, simulator, DT + 0.5 * DT)
    np.testing.assert_array_equal(out["late_touchdown"], [0.0, 1.0])
    np.testing.assert_array_equal(out["contact_schedule"], [0.9, 0.0])


def test_the_block_without_detection_or_without_a_swing_fraction_keeps_the_plan():
    """``enabled: false``: the plan alone, whatever the estimate; a sole whose swing fraction is
    unknown (NaN) is not landed."""
    off = dataclasses.replace(CONFIG, enabled=False)
    scheduler, simulator = block(off, [1.0, 0.0], [np.nan, 0.9], normal_forces(800.0, 500.0))
    np.testing.assert_array_equal(tick(scheduler, simulator)["contact_schedule"], [1.0, 0.0])
    scheduler, simulator = block(CONFIG, [1.0, 0.0], [np.nan, np.nan], normal_forces(800.0, 500.0))
    np.testing.assert_array_equal(tick(scheduler, simulator)["contact_schedule"], [1.0, 0.0])


RECTANGLES = np.array([[-0.08, 0.13, -0.06, 0.08], [-0.08, 0.13, -0.08, 0.06]])


def test_the_block_releases_a_sole_that_slides_and_needs_its_kinematics():
    """(C3) in the block: the right sole's origin moving 0.1 m/s (horizontal, from the kinematics'
    sole twists) while the left stands is released (``released``, share 0); once still and down
    after ``release_min_s`` it is back."""
    def released(later):
        """Slides at the tick at 0, then stands as ``later`` from the next tick on; the outputs
        at the first tick and ``release_min_s`` after it."""
        scheduler, simulator = block(RELEASE, [1.0, 1.0], [np.nan, np.nan], kinematics=Kinematics(speed=(0.0, 0.1)),
                                     rectangles=RECTANGLES)
        first = tick(scheduler, simulator)
        scheduler.GetInputPort("kinematics").FixValue(simulator.get_mutable_context(), AbstractValue.Make(later))
        return first, tick(scheduler, simulator, RELEASE.release_min_s + 0.5 * DT)

    first, back = released(Kinematics())
    np.testing.assert_array_equal(first["released"], [0.0, 1.0])
    np.testing.assert_array_equal(first["contact_schedule"], [1.0, 0.0])
    np.testing.assert_array_equal(back["released"], 0.0)
    np.testing.assert_array_equal(back["contact_schedule"], [1.0, 1.0])
    _, lifted = released(Kinematics(z=(0.0, 0.005)))  # its lowest corner 5 mm above the other's
    np.testing.assert_array_equal(lifted["released"], [0.0, 1.0])
    scheduler, simulator = block(RELEASE, [1.0, 1.0], [np.nan, np.nan], rectangles=RECTANGLES)
    with pytest.raises(RuntimeError, match="release_speed_mps .* needs the kinematics input connected"):
        tick(scheduler, simulator)
    for rectangles in (None, RECTANGLES[:, :3]):
        with pytest.raises(ValueError, match=r"needs the sole rectangles \(2 x 4\)"):
            ContactScheduler(RELEASE, DT, rectangles)


def test_the_block_has_the_documented_ports():
    scheduler = ContactScheduler(CONFIG, DT)
    inputs = {scheduler.get_input_port(k).get_name() for k in range(scheduler.num_input_ports())}
    assert inputs == {"plan_contact_schedule", "swing_fraction", "estimated_contact_wrenches", "kinematics"}
    outputs = {scheduler.get_output_port(k).get_name(): scheduler.get_output_port(k).size()
               for k in range(scheduler.num_output_ports())
               if scheduler.get_output_port(k).get_data_type() == PortDataType.kVectorValued}
    assert outputs == {"contact_schedule": 2, "early_touchdown": 2, "late_touchdown": 2, "released": 2}
    # ... and the one signal the other blocks read (afc_drake.kinematics.contact_state).
    assert scheduler.GetOutputPort("contact_state").get_data_type() == PortDataType.kAbstractValued
