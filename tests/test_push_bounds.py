"""scripts/push_bounds.py: the LIPM bounds against a direct integration, the cross-over IK's poses."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "push_bounds.py"
spec = importlib.util.spec_from_file_location("push_bounds", SCRIPT)
push_bounds = importlib.util.module_from_spec(spec)
spec.loader.exec_module(push_bounds)

M, OMEGA, TAU = 86.0, 3.42, 0.1


def integrated_dcm(t_end, cop, force, duration):
    """c'' = omega^2 (c - p) + f / m from rest at 0, by small explicit steps; xi = c + c' / omega."""
    c, v, dt = 0.0, 0.0, 1e-5
    for k in range(int(round(t_end / dt))):
        a = OMEGA**2 * (c - cop) + (force / M if k * dt < duration else 0.0)
        c, v = c + v * dt + 0.5 * a * dt * dt, v + a * dt
    return c + v / OMEGA


@pytest.mark.parametrize("t_end", [0.05, 0.1, 0.3])
def test_dcm_after_push_is_the_pendulum_integrated(t_end):
    force, cop = -600.0, -0.155
    closed = push_bounds.dcm_after(t_end, cop, force, TAU, M, OMEGA)
    assert closed == pytest.approx(integrated_dcm(t_end, cop, force, TAU), abs=2e-4)
    assert closed < 0.0  # pushed to -y, the DCM goes to -y


def test_standing_bound_puts_the_dcm_on_the_edge_at_the_push_end():
    edge = 0.154
    J = push_bounds.standing_bound_ns(edge, M, OMEGA, TAU)
    on_edge = push_bounds.dcm_after(TAU, -edge, -J / TAU, TAU, M, OMEGA)
    assert on_edge == pytest.approx(-edge, abs=1e-9)
    # a harder push leaves the DCM beyond the edge: it runs away from the CoP afterwards
    harder = -1.01 * J / TAU
    assert push_bounds.dcm_after(TAU, -edge, harder, TAU, M, OMEGA) < -edge
    assert push_bounds.dcm_after(0.5, -edge, harder, TAU, M, OMEGA) < push_bounds.dcm_after(TAU, -edge, harder, TAU, M, OMEGA)
    # an impulse (tau -> 0) is caught up to d m omega, the capture point's standing bound
    assert push_bounds.standing_bound_ns(edge, M, OMEGA, 1e-6) == pytest.approx(edge * M * OMEGA, rel=1e-5)
    assert J > edge * M * OMEGA  # a 0.1 s push is pushed against for its 0.1 s


def test_least_outboard_puts_the_dcm_on_the_hull_edge():
    """A crossing sole 0.25 m behind a stance sole at the origin, the DCM 5 cm outboard of the
    stance sole's edge: the hull's outer edge runs from the crossing sole's front-outer corner
    (-0.12, -o - 0.06) to the stance sole's (0.13, -0.08), and passes the DCM (0, -0.13) for
    o = (0.13 - 0.0312 - 0.0384) / 0.52 = 0.1162 m."""
    right, left = (-0.08, 0.13, -0.08, 0.06), (-0.08, 0.13, -0.06, 0.08)
    o = push_bounds.least_outboard_m([0.0, -0.13], [0.0, 0.0, 0.0, 0.0], right, left, -0.25)
    assert o == pytest.approx(0.1162, abs=1.5e-3)
    # further behind, the diagonal is flatter: the step must go further out
    assert push_bounds.least_outboard_m([0.0, -0.13], [0.0, 0.0, 0.0, 0.0], right, left, -0.35) > o + 0.02
    # turned with the stance sole, the same answer
    yaw = 0.7
    R = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    turned = push_bounds.least_outboard_m(R @ [0.0, -0.13], [0.0, 0.0, 0.0, yaw], right, left, -0.25)
    assert turned == pytest.approx(o, abs=1.5e-3)
    # a DCM inside the stance sole needs no step: the scan's first placement already holds it
    assert push_bounds.least_outboard_m([0.0, -0.05], [0.0, 0.0, 0.0, 0.0], right, left, -0.25) == pytest.approx(-0.5)


@pytest.fixture(scope="module")
def legs():
    return push_bounds.Legs("reemc_c", 0.05)


def test_cross_over_landing_pose_is_within_limits_and_keeps_the_legs_apart(legs):
    q = legs.landing_pose(-0.3, 0.1, clearance_m=0.005, max_base_rotation_rad=0.15)
    assert q is not None
    plant, ctx = legs.plant, legs.context
    plant.SetPositions(ctx, q)
    left, right = (f.CalcPoseInWorld(ctx) for f in legs.soles)
    stance = legs.sole_pose[1]
    np.testing.assert_allclose(right.translation(), stance.translation(), atol=1e-5)
    np.testing.assert_allclose(left.translation(), stance.translation() + [-0.3, -0.1, 0.0], atol=1e-5)
    assert left.rotation().col(2) @ [0, 0, 1] == pytest.approx(1.0, abs=1e-6)  # flat
    for joint in legs.joints:
        value = q[joint.position_start()]
        assert joint.position_lower_limits()[0] - 1e-6 <= value <= joint.position_upper_limits()[0] + 1e-6, joint.name()
    assert legs.leg_distance_m(q) >= 0.005 - 1e-4
    # standing, the nearest are the soles' inner edges, 0.015 m either side of the midline
    assert legs.leg_distance_m(legs.q0) == pytest.approx(0.03, abs=1e-4)
    plant.SetPositions(ctx, q)
    com = plant.CalcCenterOfMassPositionInWorld(ctx)  # over the stance sole's outer half
    assert stance.translation()[1] - 0.08 - 1e-6 <= com[1] <= stance.translation()[1] - 0.01 + 1e-6


def test_soles_on_top_of_each_other_are_out_of_reach(legs):
    assert legs.landing_pose(0.0, 0.0, clearance_m=0.005, max_base_rotation_rad=0.15) is None
    time, joint = legs.quintic_time_s(legs.q0)
    assert time == 0.0 and joint
    assert math.isfinite(legs.v_max.sum()) and np.all(legs.v_max > 0.0)
