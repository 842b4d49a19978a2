"""The walking reference: footsteps, contact schedule, CoP, DCM / CoM of the LIPM, swing foot."""

import itertools
import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from afc_drake.locomotion.dcm_plan import cop_knots, cop_reference, dcm_plan
from afc_drake.locomotion.footsteps import (
    contact_schedule,
    final_midpoint,
    load_shares,
    plan_footsteps,
    swing_foot_trajectory,
)
from afc_drake.locomotion.walking_config import FEET, WalkingPlanConfig
from afc_drake.locomotion.walking_reference import SAMPLE_LAYOUT, WalkingReference, plan_walk
from afc_drake.numerics.planar import wrap_angle

LEFT, RIGHT = (0.0, 0.1, 0.0), (0.0, -0.1, 0.0)
COM = np.array([0.0, 0.0, 0.8])
# 10 footsteps of 0.15 m, 0.8 s + 0.2 s, 1 s standing; the swing at rest at both ends (the
# landing speed has its own test).
CONFIG = WalkingPlanConfig(landing_speed_mps=0.0)
G = 9.81


@pytest.fixture(scope="module")
def plan():
    return plan_walk(CONFIG, LEFT, RIGHT, COM, gravity_mps2=G)


def knot_free_times(plan, n, seed=0, margin=1e-3):
    """``n`` random times in [0, T_end + 1] at least ``margin`` from every CoP knot."""
    rng = np.random.default_rng(seed)
    t = rng.uniform(0.0, plan.end_time_s + 1.0, 4 * n)
    far = np.min(np.abs(t[:, None] - plan.dcm.times[None, :]), axis=1) > margin
    return t[far][:n]


# --- config ---------------------------------------------------------------------------------


def test_config_end_time():
    # 1 s standing + 1 s shift + 10 x 0.8 s swings + 9 x 0.2 s double supports + 1 s final shift.
    assert CONFIG.end_time_s == pytest.approx(1.0 + 1.0 + 8.0 + 1.8 + 1.0)
    assert WalkingPlanConfig(steps=1).end_time_s == pytest.approx(3.8)


@pytest.mark.parametrize(
    "field,value,allowed",
    [
        ("steps", 0, ">= 1"),
        ("steps", 2.5, "integer"),
        ("step_length_m", math.inf, "finite"),
        ("step_width_m", -0.1, "> 0"),
        ("step_width_m", 0.0, "> 0"),
        ("turn_rad", 1.0, "pi/4"),
        ("turn_rad", math.nan, "pi/4"),
        ("step_duration_s", 0.0, "> 0"),
        ("double_support_s", -0.1, "> 0"),
        ("initial_double_support_s", 0.0, "> 0"),
        ("final_double_support_s", math.nan, "> 0"),
        ("step_height_m", -0.01, ">= 0"),
        ("start_delay_s", -1.0, ">= 0"),
        ("first_swing_foot", "middle", "'left' or 'right'"),
    ],
)
def test_config_validation_names_key(field, value, allowed):
    config = WalkingPlanConfig(**{field: value})
    with pytest.raises(ValueError, match=f"walking.{field}") as error:
        WalkingReference(config, LEFT, RIGHT, COM)
    assert allowed in str(error.value)


def test_initial_width_must_be_positive_when_kept():
    with pytest.raises(ValueError, match="walking.step_width_m"):
        plan_footsteps(WalkingPlanConfig(), RIGHT, LEFT)  # feet swapped: width -0.2
    plan_footsteps(WalkingPlanConfig(step_width_m=0.2), RIGHT, LEFT)  # an explicit width is fine


def test_bad_poses_and_com_are_rejected():
    with pytest.raises(ValueError, match="initial_com_m"):
        WalkingReference(CONFIG, LEFT, RIGHT, [0.0, 0.0])
    with pytest.raises(ValueError, match="initial_com_m"):
        WalkingReference(CONFIG, LEFT, RIGHT, [0.0, 0.0, -0.1])  # below the soles
    with pytest.raises(ValueError, match="sole pose"):
        WalkingReference(CONFIG, (0.0, 0.1), RIGHT, COM)
    with pytest.raises(ValueError, match="sample_period_s"):
        WalkingReference(CONFIG, LEFT, RIGHT, COM, sample_period_s=0.0)


def test_config_loads_from_yaml():
    from pydrake.common.yaml import yaml_load_typed

    config = yaml_load_typed(
        schema=WalkingPlanConfig, data="{steps: 4, step_width_m: 0.25, first_swing_foot: right}"
    )
    assert (config.steps, config.step_width_m, config.first_swing_foot) == (4, 0.25, "right")
    assert yaml_load_typed(schema=WalkingPlanConfig, data="{steps: 3}").step_width_m is None


# --- footsteps ------------------------------------------------------------------------------


@pytest.mark.parametrize("first", ["left", "right"])
def test_straight_footsteps(first):
    config = WalkingPlanConfig(first_swing_foot=first)
    steps = plan_footsteps(config, LEFT, RIGHT)
    n, length = config.steps, config.step_length_m
    assert len(steps) == n
    other = "right" if first == "left" else "left"
    assert [s.foot for s in steps] == [first, other] * (n // 2)
    for k, s in enumerate(steps):
        # Footstep k lands (k + 1) L ahead (the last only closes: beside the one before it).
        assert s.x_m == pytest.approx(min(k + 1, n - 1) * length, abs=1e-12)
        assert s.y_m == pytest.approx(0.1 if s.foot == "left" else -0.1, abs=1e-12)
        assert s.yaw_rad == 0.0
        if 0 < k < n - 1:  # L ahead of the stance foot, w to its side
            assert s.x_m - steps[k - 1].x_m == pytest.approx(length)
            assert abs(s.y_m - steps[k - 1].y_m) == pytest.approx(0.2)
        # Timing: lift-off after 1 s standing + 1 s shift, then every swing + double support.
        assert s.liftoff_time_s == pytest.approx(2.0 + k * 1.0)
        assert s.touchdown_time_s == pytest.approx(2.8 + k * 1.0)
    assert steps[-1].x_m == pytest.approx(steps[-2].x_m)  # side by side at the end
    # The pelvis ends (steps - 1) L ahead: 1.35 m for 10 footsteps of 0.15 m.
    np.testing.assert_allclose(final_midpoint(steps, LEFT, RIGHT), [1.35, 0.0], atol=1e-12)


def test_step_width_and_single_step():
    steps = plan_footsteps(WalkingPlanConfig(steps=4, step_width_m=0.3), LEFT, RIGHT)
    assert [abs(s.y_m) for s in steps] == pytest.approx([0.15] * 4)
    # One footstep: it only closes, i.e. re-places the first swing foot beside the other.
    (only,) = plan_footsteps(WalkingPlanConfig(steps=1, first_swing_foot="right"), LEFT, RIGHT)
    assert (only.foot, only.x_m, only.y_m) == ("right", 0.0, -0.1)
    np.testing.assert_allclose(final_midpoint([only], LEFT, RIGHT), [0.0, 0.0], atol=1e-15)


def test_walking_in_place_returns_to_the_same_spots():
    yaw, mid = 0.5, np.array([0.35, 0.335])
    side = 0.12 * np.array([-math.sin(yaw), math.cos(yaw)])
    left, right = (*(mid + side), yaw), (*(mid - side), yaw)
    steps = plan_footsteps(WalkingPlanConfig(steps=7, step_length_m=0.0), left, right)
    for s in steps:
        expected = left if s.foot == "left" else right
        np.testing.assert_allclose([s.x_m, s.y_m, s.yaw_rad], expected, atol=1e-12)
    np.testing.assert_allclose(final_midpoint(steps, left, right), mid, atol=1e-12)
    # Staggered feet (left 4 cm ahead): the steps put them side by side about their midpoint.
    steps = plan_footsteps(WalkingPlanConfig(steps=2, step_length_m=0.0), (0.04, 0.1, 0), RIGHT)
    np.testing.assert_allclose([steps[0].xy, steps[1].xy], [[0.02, 0.1], [0.02, -0.1]])


def test_turning_accumulates_heading():
    turn, n = 0.1, 7
    steps = plan_footsteps(WalkingPlanConfig(steps=n, turn_rad=turn), LEFT, RIGHT)
    yaws = [s.yaw_rad for s in steps]
    assert yaws == pytest.approx([min(k + 1, n - 1) * turn for k in range(n)])
    # The final feet are parallel and side by side across the final heading.
    last, before = steps[-1], steps[-2]
    assert last.yaw_rad == pytest.approx(before.yaw_rad) == pytest.approx((n - 1) * turn)
    gap = last.xy - before.xy
    heading = np.array([math.cos(last.yaw_rad), math.sin(last.yaw_rad)])
    assert gap @ heading == pytest.approx(0.0, abs=1e-12)
    assert np.linalg.norm(gap) == pytest.approx(0.2)
    # Each footstep advances the centre line by L along the heading before it, then turns it:
    # footstep k lands at q_{k+1} + R(psi_{k+1}) [0, +-w/2], q_{k+1} = q_k + L [cos, sin](psi_k).
    centre = np.zeros(2)
    for k, s in enumerate(steps[:-1]):
        centre = centre + 0.15 * np.array([math.cos(k * turn), math.sin(k * turn)])
        side = 0.1 if s.foot == "left" else -0.1
        lateral = side * np.array([-math.sin(s.yaw_rad), math.cos(s.yaw_rad)])
        np.testing.assert_allclose(s.xy, centre + lateral, atol=1e-12)
    # Eight footsteps of pi/4 (plus the closing one) walk a regular octagon: back to the start,
    # one full turn more.
    circle = plan_footsteps(WalkingPlanConfig(steps=9, turn_rad=math.pi / 4), LEFT, RIGHT)
    np.testing.assert_allclose(final_midpoint(circle, LEFT, RIGHT), [0.0, 0.0], atol=1e-12)
    assert circle[-1].yaw_rad == pytest.approx(2 * math.pi)
    # Turning in place: the feet rotate about their midpoint.
    spin = plan_footsteps(WalkingPlanConfig(steps=5, step_length_m=0.0, turn_rad=0.2), LEFT, RIGHT)
    for s in spin:
        side = 0.1 if s.foot == "left" else -0.1
        np.testing.assert_allclose(
            s.xy, side * np.array([-math.sin(s.yaw_rad), math.cos(s.yaw_rad)]), atol=1e-12
        )


def test_initial_heading_is_the_feet_mean_yaw():
    # Toes out by 0.1 rad each: the heading is straight ahead (x).
    steps = plan_footsteps(WalkingPlanConfig(steps=3), (0.0, 0.1, 0.1), (0.0, -0.1, -0.1))
    np.testing.assert_allclose([s.yaw_rad for s in steps], 0.0, atol=1e-15)
    np.testing.assert_allclose(steps[0].xy, [0.15, 0.1], atol=1e-15)
    # Facing -x, the yaws either side of +-pi: the mean is pi (not 0), so the walk goes to -x.
    steps = plan_footsteps(WalkingPlanConfig(steps=3), (0.0, -0.1, 3.1), (0.0, 0.1, -3.1))
    assert abs(wrap_angle(steps[0].yaw_rad - math.pi)) < 1e-12
    np.testing.assert_allclose(steps[1].xy, [-0.3, 0.1], atol=1e-12)


def test_footsteps_follow_the_initial_frame():
    """The plan in a translated and rotated world is the transformed plan (frames: the centre
    line starts at the feet's midpoint with their mean yaw)."""
    config = WalkingPlanConfig(steps=6, turn_rad=0.15, step_length_m=0.2)
    phi, shift = 0.9, np.array([1.5, -0.7])
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])

    def moved(pose):
        return (*(rot @ pose[:2] + shift), pose[2] + phi)

    base = plan_footsteps(config, LEFT, RIGHT)
    steps = plan_footsteps(config, moved(LEFT), moved(RIGHT))
    for a, b in zip(base, steps):
        np.testing.assert_allclose(b.xy, rot @ a.xy + shift, atol=1e-12)
        assert b.yaw_rad == pytest.approx(a.yaw_rad + phi)
    np.testing.assert_allclose(
        final_midpoint(steps, moved(LEFT), moved(RIGHT)),
        rot @ final_midpoint(base, LEFT, RIGHT) + shift,
        atol=1e-12,
    )


# --- contact schedule and CoP ---------------------------------------------------------------


def test_contact_schedule_switches_at_liftoff_and_touchdown(plan):
    steps, eps = plan.footsteps, 1e-9
    for k, s in enumerate(steps):
        swinging = (True, False) if s.foot == "right" else (False, True)
        assert contact_schedule(s.liftoff_time_s - eps, steps)[:2] == (True, True)
        left, right, swing = contact_schedule(s.liftoff_time_s + eps, steps)
        assert (left, right) == swinging and swing.index == k and swing.foot == s.foot
        assert swing.phase == pytest.approx(0.0, abs=1e-8)
        left, right, swing = contact_schedule(s.touchdown_time_s - eps, steps)
        assert (left, right) == swinging and swing.phase == pytest.approx(1.0, abs=1e-8)
        assert contact_schedule(s.touchdown_time_s + eps, steps) == (True, True, None)
        # At the instants themselves: swinging from lift-off on, in contact from touch-down on.
        left, right, swing = contact_schedule(s.liftoff_time_s, steps)
        assert (left, right) == swinging and swing.phase == 0.0
        assert contact_schedule(s.touchdown_time_s, steps) == (True, True, None)
    for t in np.linspace(-1.0, plan.end_time_s + 1.0, 2001):
        left, right, swing = contact_schedule(t, steps)
        single = any(s.liftoff_time_s <= t < s.touchdown_time_s for s in steps)
        assert left + right == (1 if single else 2)
        if single:
            s = steps[swing.index]
            assert swing.phase == pytest.approx((t - s.liftoff_time_s) / CONFIG.step_duration_s)
            assert 0.0 <= swing.phase < 1.0


def test_cop_at_stance_foot_in_single_support_and_continuous(plan):
    times, points = plan.dcm.times, plan.dcm.points
    steps = plan.footsteps
    np.testing.assert_allclose(cop_reference(0.5, times, points), [0.0, 0.0])  # standing
    np.testing.assert_allclose(cop_reference(-1.0, times, points), [0.0, 0.0])
    for k, s in enumerate(steps):
        stance = np.array(RIGHT[:2] if k == 0 else steps[k - 1].xy)
        assert contact_schedule(s.liftoff_time_s, steps)[0 if s.foot == "right" else 1]
        for t in np.linspace(s.liftoff_time_s, s.touchdown_time_s, 9):
            np.testing.assert_allclose(cop_reference(t, times, points), stance, atol=1e-12)
    final = final_midpoint(steps, LEFT, RIGHT)
    for t in (plan.end_time_s, plan.end_time_s + 3.0):
        np.testing.assert_allclose(cop_reference(t, times, points), final, atol=1e-12)
    # Continuous: no step larger than the fastest shift allows (0.25 m in 0.2 s).
    dt = 1e-3
    path = np.array([cop_reference(t, times, points) for t in np.arange(0.0, 14.0, dt)])
    max_speed = math.hypot(0.15, 0.2) / CONFIG.double_support_s
    assert np.linalg.norm(np.diff(path, axis=0), axis=1).max() <= max_speed * dt * (1 + 1e-9)
    # Half-way through a double support, half-way between the two stance feet.
    mid = 0.5 * (steps[2].touchdown_time_s + steps[3].liftoff_time_s)
    np.testing.assert_allclose(
        cop_reference(mid, times, points), 0.5 * (steps[1].xy + steps[2].xy), atol=1e-12
    )


def test_cop_knots_default_start_is_feet_midpoint():
    left, right = (0.2, 0.3, 0.0), (0.2, 0.1, 0.0)
    steps = plan_footsteps(CONFIG, left, right)
    times, points = cop_knots(CONFIG, steps, left, right)
    np.testing.assert_allclose(points[0], [0.2, 0.2])
    assert times[0] == 0.0 and times[-1] == pytest.approx(CONFIG.end_time_s)
    # No standing time: no zero-length segment.
    config = WalkingPlanConfig(start_delay_s=0.0)
    times, _ = cop_knots(config, plan_footsteps(config, left, right), left, right)
    assert np.all(np.diff(times) > 0.0)


@pytest.mark.parametrize("first", FEET)
def test_cop_knots_stand_under_the_com_then_on_the_foot_that_does_not_swing(first):
    """Called directly (the module's `plan` fixture reaches `cop_knots` once, for its first test
    only): while standing the CoP is under the given CoM, off the feet's midpoint; in the first
    single support it is on the stance foot, the one that is not `first_swing_foot`."""
    config = WalkingPlanConfig(first_swing_foot=first)
    steps = plan_footsteps(config, LEFT, RIGHT)
    times, points = cop_knots(config, steps, LEFT, RIGHT, initial_cop_xy=(0.03, -0.02))
    np.testing.assert_allclose(cop_reference(0.5 * config.start_delay_s, times, points), [0.03, -0.02])
    stance = RIGHT if first == "left" else LEFT
    assert steps[0].foot == first
    for t in np.linspace(steps[0].liftoff_time_s, steps[0].touchdown_time_s, 5):
        np.testing.assert_allclose(cop_reference(t, times, points), stance[:2], atol=1e-12)


@pytest.mark.parametrize("times, points, omega, text", [
    ([0.0, 1.0], [[0.0, 0.0]], 3.0, r"CoP knots: times \(n,\) and points \(n, 2\), got \(1, 2\)"),
    ([0.0, 1.0, 1.0], [[0.0, 0.0]] * 3, 3.0, "CoP knot times must increase strictly"),
    ([0.0, 1.0], [[0.0, 0.0]] * 2, 0.0, "omega must be > 0, got 0.0"),
])
def test_a_dcm_plan_needs_knots_in_time_order_and_a_positive_omega(times, points, omega, text):
    with pytest.raises(ValueError, match=text):
        dcm_plan(times, points, omega, [0.0, 0.0])


def test_a_pendulum_of_slow_omega_is_a_valid_plan():
    """omega = sqrt(g / z0) is below 1/s for z0 > g (about 10 m): still a pendulum, still planned."""
    w, T = 0.5, 2.0
    dcm = dcm_plan([0.0, T], [[0.0, 0.0], [0.0, 0.0]], w, [0.1, 0.0], terminal_dcm_xy=[0.2, 0.0])
    np.testing.assert_allclose(dcm.at(T)[3], [0.2, 0.0], atol=1e-14)


def test_after_the_last_knot_the_pendulum_goes_on_from_a_terminal_dcm_off_the_cop():
    """With xi(T) off the held CoP the DCM diverges, dxi/dt = omega (xi - p), and the CoM follows
    it, dc/dt = -omega (c - xi), continuously through T."""
    w, T, d = 3.0, 1.0, 1e-6
    p, xi_T = np.array([0.1, 0.0]), np.array([0.12, -0.01])
    dcm = dcm_plan([0.0, T], [p, p], w, [0.0, 0.05], terminal_dcm_xy=xi_T)
    np.testing.assert_allclose(dcm.at(T + 1e-12)[0], dcm.at(T - 1e-12)[0], atol=1e-10)
    for t in (T + 0.1, T + 0.5, T + 1.2):
        c, cd, cdd, xi, pt = dcm.at(t)
        c_lo, _, _, xi_lo, _ = dcm.at(t - d)
        c_hi, _, _, xi_hi, _ = dcm.at(t + d)
        np.testing.assert_allclose(pt, p, atol=0)
        np.testing.assert_allclose((xi_hi - xi_lo) / (2 * d), w * (xi - p), rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose((c_hi - c_lo) / (2 * d), cd, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(cd, -w * (c - xi), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(cdd, w**2 * (c - p), rtol=1e-12)


# --- DCM and CoM ----------------------------------------------------------------------------


def test_dcm_and_com_satisfy_their_odes(plan):
    w, d = plan.omega, 1e-6
    assert w == pytest.approx(math.sqrt(G / 0.8))
    for t in knot_free_times(plan, 300):
        c, cd, cdd, xi, p = plan.dcm.at(t)
        c_lo, cd_lo, _, xi_lo, _ = plan.dcm.at(t - d)
        c_hi, cd_hi, _, xi_hi, _ = plan.dcm.at(t + d)
        np.testing.assert_allclose((xi_hi - xi_lo) / (2 * d), w * (xi - p), atol=1e-8)
        np.testing.assert_allclose((c_hi - c_lo) / (2 * d), cd, atol=1e-8)
        np.testing.assert_allclose((cd_hi - cd_lo) / (2 * d), cdd, atol=1e-7)
        np.testing.assert_allclose(cd, -w * (c - xi), atol=1e-12)
        np.testing.assert_allclose(cdd, w**2 * (c - p), atol=1e-12)
        np.testing.assert_allclose(xi, c + cd / w, atol=1e-12)


def test_dcm_and_com_are_continuous_at_the_knots(plan):
    eps = 1e-10
    for t in plan.dcm.times:
        lo, hi = plan.dcm.at(t - eps), plan.dcm.at(t + eps)
        for name, a, b in zip(("c", "cdot", "cddot", "xi", "p"), lo, hi):
            # c, cdot, xi and p are continuous; cddot = omega^2 (c - p) too (p is continuous).
            np.testing.assert_allclose(a, b, atol=1e-8, err_msg=f"{name} jumps at t = {t}")


def test_dcm_ends_at_final_cop_and_the_walk_starts_at_rest(plan):
    final = final_midpoint(plan.footsteps, LEFT, RIGHT)
    c, _, _, xi, p = plan.dcm.at(plan.end_time_s)
    np.testing.assert_allclose(xi, final, atol=1e-15)
    np.testing.assert_allclose(p, final, atol=1e-15)
    # At T_end the CoM still lags the DCM (14 mm, sideways, from the last stance foot); then the
    # DCM stays put and the CoM converges to it as exp(-omega t): < 20 um 2 s later.
    lag = np.linalg.norm(c - final)
    assert 5e-3 < lag < 2e-2
    c2, cd2, _, xi2, _ = plan.dcm.at(plan.end_time_s + 2.0)
    np.testing.assert_allclose(xi2, final, atol=1e-15)
    assert np.linalg.norm(c2 - final) == pytest.approx(math.exp(-2.0 * plan.omega) * lag)
    assert np.linalg.norm(c2 - final) < 2e-5
    np.testing.assert_allclose(cd2, -plan.omega * (c2 - final), atol=1e-15)
    # The start: the recursion's xi(0) is < 1 mm from the CoM at rest thanks to the 1 s standing,
    # so the planned initial CoM velocity omega (xi(0) - c(0)) is < 3.5 mm/s; the CoP starts
    # under the CoM (zero acceleration).
    c0, cd0, cdd0, xi0, _ = plan.dcm.at(0.0)
    np.testing.assert_allclose(c0, COM[:2], atol=1e-15)
    mismatch = np.linalg.norm(xi0 - c0)
    assert 1e-4 < mismatch < 1e-3  # 0.83 mm: small, but not zero (the DCM leads by e^-omega T)
    assert np.linalg.norm(cd0) < plan.omega * 1e-3
    np.testing.assert_allclose(cdd0, 0.0, atol=1e-15)
    # It shrinks like exp(-omega start_delay): 2 s of standing -> ~ e^-3.5 times less.
    longer = plan_walk(WalkingPlanConfig(start_delay_s=2.0), LEFT, RIGHT, COM, gravity_mps2=G)
    _, _, _, xi0_long, _ = longer.dcm.at(0.0)
    assert np.linalg.norm(xi0_long - c0) == pytest.approx(math.exp(-plan.omega) * mismatch)


def test_dcm_plan_matches_the_analytic_single_segment():
    """Constant p on [0, T]: xi = p + exp(omega (t - T)) (xi_T - p), and
    c = p + (c0 - p) cosh(omega t) + (xi0 - c0) sinh(omega t)."""
    w, T = 3.0, 1.5
    p, xi_T, c0 = np.array([0.1, -0.2]), np.array([0.3, 0.05]), np.array([0.0, 0.02])
    dcm = dcm_plan([0.0, T], [p, p], w, c0, terminal_dcm_xy=xi_T)
    xi0 = p + math.exp(-w * T) * (xi_T - p)
    for t in np.linspace(0.0, T, 11):
        c, cd, _, xi, pt = dcm.at(t)
        np.testing.assert_allclose(xi, p + math.exp(w * (t - T)) * (xi_T - p), atol=1e-14)
        ch, sh = math.cosh(w * t), math.sinh(w * t)
        np.testing.assert_allclose(c, p + (c0 - p) * ch + (xi0 - c0) * sh, atol=1e-13)
        np.testing.assert_allclose(cd, w * ((c0 - p) * sh + (xi0 - c0) * ch), atol=1e-12)
        np.testing.assert_allclose(pt, p, atol=0)
    # A ramp p = a + b t ending at rest on the ramp's end: xi = p + b/omega + e^{omega(t-T)}(-b/omega).
    a, b = np.array([0.0, 0.0]), np.array([0.2, -0.1])
    ramp = dcm_plan([0.0, T], [a, a + b * T], w, [0.0, 0.0])
    for t in np.linspace(0.0, T, 7):
        expected = a + b * t + b / w - math.exp(w * (t - T)) * b / w
        np.testing.assert_allclose(ramp.at(t)[3], expected, atol=1e-14)


def rk4(f, y, t0, t1, n):
    h = (t1 - t0) / n
    t = t0
    for _ in range(n):
        k1 = f(t, y)
        k2 = f(t + h / 2, y + h / 2 * k1)
        k3 = f(t + h / 2, y + h / 2 * k2)
        k4 = f(t + h, y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += h
    return y


def test_lipm_integrated_by_rk4_matches_the_plan(plan):
    """Brute force: a fine RK4 of the LIPM cddot = omega^2 (c - p(t)) from the plan's state at
    the start of each phase (standing + first shift, each step + its double support, the final
    shift + 1 s) ends at the plan's state. (Not the whole 12.8 s in one go: the LIPM is
    unstable, exp(omega 12.8 s) ~ 1e19 would amplify round-off to metres.)"""
    w, times, points = plan.omega, plan.dcm.times, plan.dcm.points

    def p_of(t):
        return np.array([np.interp(t, times, points[:, 0]), np.interp(t, times, points[:, 1])])

    def lipm(t, y):
        return np.r_[y[2:], w**2 * (y[:2] - p_of(t))]

    edges = [0.0] + [s.liftoff_time_s for s in plan.footsteps[1:]] + [plan.end_time_s + 1.0]
    for t0, t1 in itertools.pairwise(edges):
        c0, cd0, *_ = plan.dcm.at(t0)
        end = rk4(lipm, np.r_[c0, cd0], t0, t1, round((t1 - t0) / 2e-3))
        c1, cd1, *_ = plan.dcm.at(t1)
        np.testing.assert_allclose(end[:2], c1, atol=1e-9, err_msg=f"[{t0}, {t1}]")
        np.testing.assert_allclose(end[2:], cd1, atol=1e-8, err_msg=f"[{t0}, {t1}]")


def test_dcm_backwards_and_com_forwards_by_rk4_match_the_plan(plan):
    """The stable directions over the whole walk: xi backwards from xi(T) = p(T), then c forwards
    from c(0) = the initial CoM, driven by that xi (RK4 on a 1 ms grid, knots on the grid)."""
    w, times, points = plan.omega, plan.dcm.times, plan.dcm.points
    h, n = 1e-3, round(plan.end_time_s / 1e-3)
    grid = np.arange(n + 1) * h

    def p_of(t):
        return np.array([np.interp(t, times, points[:, 0]), np.interp(t, times, points[:, 1])])

    xi = np.zeros((n + 1, 2))
    xi[n] = p_of(grid[n])
    for j in range(n, 0, -1):  # backwards: step -h
        xi[j - 1] = rk4(lambda t, y: w * (y - p_of(t)), xi[j], grid[j], grid[j - 1], 1)
    com = np.zeros((n // 2 + 1, 2))
    com[0] = COM[:2]
    for j in range(n // 2):  # forwards with step 2h: xi known at t, t + h, t + 2h
        y, x0, x1, x2 = com[j], xi[2 * j], xi[2 * j + 1], xi[2 * j + 2]
        k1 = w * (x0 - y)
        k2 = w * (x1 - (y + h * k1))
        k3 = w * (x1 - (y + h * k2))
        k4 = w * (x2 - (y + 2 * h * k3))
        com[j + 1] = y + 2 * h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    for j in range(0, n + 1, 100):
        np.testing.assert_allclose(xi[j], plan.dcm.at(grid[j])[3], atol=1e-9)
    for j in range(0, n // 2 + 1, 50):
        np.testing.assert_allclose(com[j], plan.dcm.at(grid[2 * j])[0], atol=1e-9)


# --- swing foot -----------------------------------------------------------------------------


def test_swing_trajectory_rest_to_rest_with_apex():
    start, end, T, h = (0.0, 0.1, 0.02, 0.1), (0.3, 0.12, 0.0, 0.4), 0.8, 0.05
    pos, vel, acc, yaw, yaw_rate, yaw_acc = swing_foot_trajectory(0.0, T, start, end, h)
    np.testing.assert_allclose(np.r_[pos, yaw], start, atol=1e-15)
    pos, vel, acc, yaw, yaw_rate, yaw_acc = swing_foot_trajectory(T, T, start, end, h)
    np.testing.assert_allclose(np.r_[pos, yaw], end, atol=1e-15)
    for t in (1e-7, T - 1e-7):  # the polynomials, not a clamp, are at rest at the ends
        _, vel, acc, _, yaw_rate, yaw_acc = swing_foot_trajectory(t, T, start, end, h)
        np.testing.assert_allclose(np.r_[vel, yaw_rate], 0.0, atol=1e-9)
        np.testing.assert_allclose(np.r_[acc, yaw_acc], 0.0, atol=1e-5)
    pos, vel, *_ = swing_foot_trajectory(0.5 * T, T, start, end, h)
    assert pos[2] == pytest.approx(0.01 + h)  # apex: h above the ends' mean, at mid swing
    assert vel[2] == pytest.approx(
        -0.02 * (35 * 4 * 0.5**3 - 84 * 5 * 0.5**4 + 70 * 6 * 0.5**5 - 20 * 7 * 0.5**6) / T
    )  # only the blend moves z
    t = np.linspace(0.0, T, 2001)
    z = np.array([swing_foot_trajectory(ti, T, start, end, h)[0][2] for ti in t])
    assert z.min() >= 0.0 - 1e-15 and z.max() == pytest.approx(0.01 + h, abs=1e-3)
    lifted = swing_foot_trajectory(0.5 * T, T, (0, 0, 0, 0), (0.3, 0, 0, 0), h)[0][2]
    assert lifted == pytest.approx(h)


def test_swing_trajectory_derivatives_are_derivatives():
    start, end, T, h, d = (0.0, 0.1, 0.0, 0.1), (0.3, -0.1, 0.03, -0.4), 0.7, 0.06, 1e-6
    for t in np.linspace(0.03, T - 0.03, 9):
        lo = swing_foot_trajectory(t - d, T, start, end, h)
        hi = swing_foot_trajectory(t + d, T, start, end, h)
        now = swing_foot_trajectory(t, T, start, end, h)
        for k in (0, 1):  # position -> velocity -> acceleration
            np.testing.assert_allclose((hi[k] - lo[k]) / (2 * d), now[k + 1], atol=1e-6)
        assert (hi[3] - lo[3]) / (2 * d) == pytest.approx(now[4], abs=1e-6)
        assert (hi[4] - lo[4]) / (2 * d) == pytest.approx(now[5], abs=1e-5)


def test_swing_yaw_goes_the_short_way_round():
    start, end = (0, 0, 0, 3.0), (0, 0, 0, -3.0)  # 0.28 rad through pi, not 6 rad back
    yaw_end = swing_foot_trajectory(1.0, 1.0, start, end, 0.0)[3]
    assert yaw_end == pytest.approx(2 * math.pi - 3.0)
    yaws = [swing_foot_trajectory(t, 1.0, start, end, 0.0)[3] for t in np.linspace(0, 1, 11)]
    assert np.all(np.diff(yaws) >= 0.0)


# --- the LeafSystem -------------------------------------------------------------------------


def kernels(plan, t):
    """The reference from the kernels themselves, port by port."""
    c, cd, cdd, xi, p = plan.dcm.at(t)
    left, right, swing = contact_schedule(t, plan.footsteps)
    out = {
        "com_reference": np.r_[c, COM[2], cd, 0.0, cdd, 0.0],
        "contact_schedule": load_shares(t, plan.footsteps, plan.config),
        "swing_fraction": np.array([swing.phase if swing is not None and swing.foot == foot else np.nan
                                    for foot in FEET]),
        "dcm_reference": xi,
        "cop_reference": p,
    }
    if swing is not None:
        s = plan.footsteps[swing.index]
        start, end = plan.swing_endpoints(swing.index)
        traj = swing_foot_trajectory(
            t - s.liftoff_time_s, CONFIG.step_duration_s, start, end, CONFIG.step_height_m
        )
        out["swing_foot_reference"] = np.r_[traj[0], traj[1], traj[2], traj[3:]]
        out["swing_foot_index"] = [0.0 if s.foot == "left" else 1.0]
    return out


def test_system_ports_follow_the_kernels_continuously():
    ref = WalkingReference(CONFIG, LEFT, RIGHT, COM, gravity_mps2=G)
    assert ref.num_input_ports() == 0
    sizes = {name: ref.GetOutputPort(name).size() for name in SAMPLE_LAYOUT}
    assert sizes == {
        "com_reference": 9,
        "contact_schedule": 2,
        "swing_foot_reference": 12,
        "swing_foot_index": 1,
        "dcm_reference": 2,
        "cop_reference": 2,
        "swing_fraction": 2,
    }
    builder = DiagramBuilder()
    builder.AddSystem(ref)
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    for t in (0.0, 1.5, 2.4, 3.3, 3.9, 7.77, 12.5, 14.0):
        simulator.AdvanceTo(t)
        ctx = ref.GetMyContextFromRoot(simulator.get_context())
        for name, expected in kernels(ref.plan, t).items():
            np.testing.assert_allclose(
                ref.GetOutputPort(name).Eval(ctx), expected, atol=1e-12, err_msg=f"{name} at {t}"
            )


def test_system_swing_output_in_double_support():
    ref = WalkingReference(CONFIG, LEFT, RIGHT, COM)
    ctx = ref.CreateDefaultContext()
    steps = ref.plan.footsteps

    def swing_at(t):
        ctx.SetTime(t)
        return ref.GetOutputPort("swing_foot_reference").Eval(ctx), ref.GetOutputPort(
            "swing_foot_index"
        ).Eval(ctx)[0]

    # Before the first step: the first swing foot (left) where it stands, at rest.
    out, index = swing_at(0.5)
    assert index == -1.0
    np.testing.assert_allclose(out, np.r_[0.0, 0.1, 0.0, np.zeros(6), 0.0, 0.0, 0.0])
    # Between footsteps 0 and 1: the right foot (next) at its initial pose.
    out, index = swing_at(0.5 * (steps[0].touchdown_time_s + steps[1].liftoff_time_s))
    assert index == -1.0
    np.testing.assert_allclose(out, np.r_[0.0, -0.1, 0.0, np.zeros(9)])
    # During footstep 1: the right foot moves from there to footstep 1, lifted.
    out, index = swing_at(0.5 * (steps[1].liftoff_time_s + steps[1].touchdown_time_s))
    assert index == 1.0
    assert out[0] == pytest.approx(0.15) and out[2] == pytest.approx(CONFIG.step_height_m)
    assert out[3] > 0.0  # moving forwards
    # After the last footstep: its pose, at rest.
    out, index = swing_at(CONFIG.end_time_s - 0.1)
    assert index == -1.0
    np.testing.assert_allclose(
        out, np.r_[steps[-1].x_m, steps[-1].y_m, 0.0, np.zeros(9)], atol=1e-15
    )


def test_held_system_equals_the_kernels_at_the_last_sample():
    period = 0.005
    ref = WalkingReference(CONFIG, LEFT, RIGHT, COM, sample_period_s=period, gravity_mps2=G)
    simulator = Simulator(ref)
    ctx = simulator.get_mutable_context()
    simulator.Initialize()
    for t in (0.0, 2.3013, 2.8021, 3.50249, 11.9031):  # off the sample times
        simulator.AdvanceTo(t)
        sample_time = np.floor(t / period + 1e-9) * period
        for name, expected in kernels(ref.plan, sample_time).items():
            np.testing.assert_allclose(
                ref.GetOutputPort(name).Eval(ctx), expected, atol=1e-12, err_msg=f"{name} at {t}"
            )
        # Held: not the value at the context's own time.
        if t > 0.0:
            assert not np.allclose(
                ref.GetOutputPort("com_reference").Eval(ctx),
                kernels(ref.plan, t)["com_reference"],
                atol=1e-9,
            )


def test_system_takes_rigid_transforms_and_the_height_above_the_soles():
    z = 0.03
    left = RigidTransform(RotationMatrix.MakeZRotation(0.2), [0.0, 0.1, z])
    right = RigidTransform(RotationMatrix.MakeZRotation(0.2), [0.02, -0.1, z])
    ref = WalkingReference(
        WalkingPlanConfig(steps=3), left, right, [0.01, 0.0, 0.83], gravity_mps2=G
    )
    plan = ref.plan
    assert plan.com_height_m == pytest.approx(0.8) and plan.omega == pytest.approx(
        math.sqrt(G / 0.8)
    )
    assert plan.footsteps[0].yaw_rad == pytest.approx(0.2)
    ctx = ref.CreateDefaultContext()
    ctx.SetTime(0.0)
    com = ref.GetOutputPort("com_reference").Eval(ctx)
    np.testing.assert_allclose(com[0:3], [0.01, 0.0, 0.83])
    # The CoP starts under the CoM (it is at rest), not at the feet's midpoint (0.01, 0).
    np.testing.assert_allclose(ref.GetOutputPort("cop_reference").Eval(ctx), [0.01, 0.0])
    ctx.SetTime(plan.footsteps[0].liftoff_time_s + 0.5 * CONFIG.step_duration_s)
    swing = ref.GetOutputPort("swing_foot_reference").Eval(ctx)
    assert swing[2] == pytest.approx(z + CONFIG.step_height_m)
    assert swing[9] == pytest.approx(0.2)


def test_load_shares_hand_the_weight_over_continuously_and_match_the_contacts(plan):
    """0 exactly while a foot swings, 1 on the stance foot, both 1 before the walk and after it;
    continuous in time (a linear hand-over through every double support), and the share of the
    foot that lands grows while the other's falls, in step with the CoP moving between them."""
    config, steps = plan.config, plan.footsteps
    times = np.arange(0.0, config.end_time_s + 0.5, 1e-3)
    shares = np.array([load_shares(t, steps, config) for t in times])
    assert np.all((shares >= 0.0) & (shares <= 1.0))
    np.testing.assert_array_equal(shares[times < config.start_delay_s], 1.0)
    np.testing.assert_array_equal(shares[times > config.end_time_s], 1.0)
    for t, share in zip(times, shares):
        left, right, swing = contact_schedule(t, steps)
        assert (left or share[0] == 0.0) and (right or share[1] == 0.0)  # a swinging foot carries nothing
        if swing is not None:
            assert share[FEET.index(swing.foot)] == 0.0 and share[1 - FEET.index(swing.foot)] == 1.0
    # Continuous: the steepest ramp is 1 / (the shortest double support) per second.
    shortest = min(config.double_support_s, config.initial_double_support_s, config.final_double_support_s)
    assert np.abs(np.diff(shares, axis=0)).max() <= 1e-3 / shortest + 1e-9
    # Mid-way through the double support after footstep 0: half each.
    mid = 0.5 * (steps[0].touchdown_time_s + steps[1].liftoff_time_s)
    np.testing.assert_allclose(load_shares(mid, steps, config), [0.5, 0.5])
    # The landed foot (footstep 0's) loads while the next swing foot unloads.
    before, after = (load_shares(mid + d, steps, config) for d in (-0.05, 0.05))
    landed = FEET.index(steps[0].foot)
    assert after[landed] > before[landed] and after[1 - landed] < before[1 - landed]


def test_the_swing_foot_meets_the_ground_at_the_landing_speed_and_stays_above_it():
    """With a landing speed v the sole reaches its touch-down pose at the planned time moving
    down at v (value and the other derivatives as at rest), leaves at rest, and never dips
    below the ground on the way (finite differences agree with the returned derivatives)."""
    T, h, v = 0.8, 0.05, 0.1
    start, end = (0.0, 0.1, 0.0, 0.0), (0.3, 0.1, 0.0, 0.0)
    pos, vel, acc, *_ = swing_foot_trajectory(T, T, start, end, h, v)
    np.testing.assert_allclose(pos, [0.3, 0.1, 0.0], atol=1e-15)
    np.testing.assert_allclose(vel, [0.0, 0.0, -v], atol=1e-12)
    pos, vel, acc, *_ = swing_foot_trajectory(0.0, T, start, end, h, v)
    np.testing.assert_allclose(np.r_[pos, vel, acc], np.r_[start[:3], np.zeros(6)], atol=1e-15)
    t = np.linspace(0.0, T, 801)
    z = np.array([swing_foot_trajectory(ti, T, start, end, h, v)[0][2] for ti in t])
    assert np.all(z[1:-1] > 0.0)
    d = 1e-6
    for ti in (0.1, 0.4, 0.7, 0.79):
        lo, hi = (swing_foot_trajectory(ti + s, T, start, end, h, v) for s in (-d, d))
        now = swing_foot_trajectory(ti, T, start, end, h, v)
        np.testing.assert_allclose((hi[0] - lo[0]) / (2 * d), now[1], atol=1e-6)
        np.testing.assert_allclose((hi[1] - lo[1]) / (2 * d), now[2], atol=1e-4)


def test_the_double_support_reference_is_the_lighter_soles_planned_pose(plan):
    """In double support the swing-foot reference names the sole the task may hold (S5): the
    footstep that has just landed, at its placement and at rest, while it carries less than half
    the weight; then the next footstep's foot where it stands (its lift-off pose)."""
    ref = WalkingReference(CONFIG, LEFT, RIGHT, COM, gravity_mps2=G)
    steps = ref.plan.footsteps
    for k in (0, 4):
        landed, following = steps[k], steps[k + 1]
        ds = following.liftoff_time_s - landed.touchdown_time_s
        for fraction, expected in ((0.1, ref.plan.swing_endpoints(k)[1]), (0.4, ref.plan.swing_endpoints(k)[1]),
                                   (0.6, ref.plan.swing_endpoints(k + 1)[0]), (0.9, ref.plan.swing_endpoints(k + 1)[0])):
            out = ref.plan.sample(landed.touchdown_time_s + fraction * ds)
            share = out[9 + FEET.index(landed.foot)]
            assert (share < 0.5) == (fraction < 0.5)
            np.testing.assert_allclose(out[11:14], expected[:3], atol=1e-12)
            assert out[20] == pytest.approx(expected[3])
            np.testing.assert_array_equal(out[14:20], 0.0)  # at rest
            assert out[23] == -1.0  # double support


def test_a_sole_held_past_its_touchdown_keeps_descending_at_the_landing_speed():
    """(C2): with a landing speed and a hold, the double-support reference of the sole that has
    just been put down keeps going down at that speed below its placement for ``late_hold_s``
    (a sole that tracked high lands moving, and its landing shows), then rests at the placement;
    without the hold it rests there from the touch-down."""
    from afc_drake.locomotion.contact_schedule import ContactDetectionConfig

    hold = ContactDetectionConfig(enabled=True, late_hold_s=0.06, touchdown_force_n=70.0)
    held = plan_walk(WalkingPlanConfig(landing_speed_mps=0.15, contact_detection=hold), LEFT, RIGHT, COM, gravity_mps2=G)
    plain = plan_walk(WalkingPlanConfig(landing_speed_mps=0.15), LEFT, RIGHT, COM, gravity_mps2=G)
    step = held.footsteps[2]
    placement_z = held.swing_endpoints(2)[1][2]
    start, _ = SAMPLE_LAYOUT["swing_foot_reference"]
    for late, z, vz in ((0.02, placement_z - 0.15 * 0.02, -0.15), (0.05, placement_z - 0.15 * 0.05, -0.15),
                        (0.07, placement_z, 0.0)):
        out = held.sample(step.touchdown_time_s + late)
        assert out[start + 2] == pytest.approx(z, abs=1e-12) and out[start + 5] == pytest.approx(vz, abs=1e-12)
        np.testing.assert_allclose(out[start:start + 2], [step.x_m, step.y_m], atol=1e-12)
        rest = plain.sample(step.touchdown_time_s + late)
        assert rest[start + 2] == pytest.approx(placement_z, abs=1e-12) and rest[start + 5] == 0.0
    # Just before the touch-down both are the swing itself, moving down at the landing speed.
    before = held.sample(step.touchdown_time_s - 1e-6)
    assert before[start + 5] == pytest.approx(-0.15, abs=1e-3)
