"""The contact schedule's rule (C1): a swinging sole is declared landed by its estimated normal
force late in its swing, stays landed through a bounce, and the plan takes over at its touch-down."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from afc_drake.locomotion.contact_schedule import (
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
                                 release_min_s=0.05, release_after_s=1.0)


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
        ContactScheduler(ContactDetectionConfig(release_speed_mps=0.03), 0.005)
    from pathlib import Path

    from afc_drake.scenario import ScenarioError, load_scenario
    diagrams = Path(__file__).resolve().parents[1] / "diagrams"
    with pytest.raises(ScenarioError, match="release_speed_mps .* needs controller.walking.swing_foot.stance_hold"):
        load_scenario(diagrams / "walk.yaml", ["{controller: {walking: {contact_detection: {release_speed_mps: 0.03}}}}"])
