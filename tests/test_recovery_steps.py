"""The recovery-step planner (afc_drake.locomotion.recovery_steps): geometry, the capture step (R4),
the trigger (R1) in a Drake system, and the scenario keys."""

import math
import re
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from afc_drake.locomotion.recovery_steps import (
    RecoveryStart,
    RecoveryStepConfig,
    RecoveryStepReference,
    in_reach,
    nearest_point_in_sole,
    plan_recovery,
    sole_corners_xy,
    swing_foot,
)
from afc_drake.locomotion.walking_config import WalkingPlanConfig
from afc_drake.locomotion.walking_reference import SAMPLE_LAYOUT
from afc_drake.numerics.planar import convex_hull, distance_beyond_edges
from afc_drake.scenario import ScenarioError, load_scenario

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
RECT = np.array([-0.08, 0.13, -0.07, 0.07])  # x_min, x_max, y_min, y_max
RECTS = {"left": RECT, "right": RECT}
FEET = {"left": np.array([0.0, 0.1, 0.0, 0.0]), "right": np.array([0.0, -0.1, 0.0, 0.0])}
Z0 = 0.8
OMEGA = math.sqrt(9.81 / Z0)


def test_hull_and_distance_beyond_its_edges():
    corners = np.vstack([sole_corners_xy(FEET[f], RECT) for f in FEET])
    hull = convex_hull(corners)
    assert len(hull) == 4  # two side-by-side rectangles: one rectangle
    assert distance_beyond_edges([0.0, 0.0], hull) == pytest.approx(-0.08)  # 8 cm to the heel
    assert distance_beyond_edges([0.2, 0.0], hull) == pytest.approx(0.07)
    assert distance_beyond_edges([0.0, -0.25], hull) == pytest.approx(0.08)
    turned = sole_corners_xy([1.0, 2.0, 0.0, math.pi / 2], RECT)
    assert np.allclose(turned[1], [1.07, 2.13])  # (toe, right edge): the toe points along +y


def test_nearest_point_in_the_shrunk_sole():
    point = nearest_point_in_sole([0.5, 0.5], FEET["left"], RECT, 0.02)
    assert np.allclose(point, [0.11, 0.15])
    inside = nearest_point_in_sole([0.01, 0.1], FEET["left"], RECT, 0.02)
    assert np.allclose(inside, [0.01, 0.1])


def test_the_foot_that_swings_is_on_the_side_the_dcm_went():
    assert swing_foot([0.1, 0.05], FEET) == "left"
    assert swing_foot([0.1, -0.05], FEET) == "right"
    # Facing -x: the left foot is on -y.
    turned = {"left": np.array([0.0, -0.1, 0.0, math.pi]), "right": np.array([0.0, 0.1, 0.0, math.pi])}
    assert swing_foot([0.0, -0.2], turned) == "left"


def _plan(dcm, com=(0.0, 0.0), **overrides):
    config = RecoveryStepConfig(enabled=True, **overrides)
    start = RecoveryStart(2.0, np.asarray(com, float), np.asarray(dcm, float), FEET)
    return plan_recovery(start, WalkingPlanConfig(enabled=True), config, RECTS, Z0, 0.0, Z0, OMEGA), config


@pytest.mark.parametrize("dcm", [(0.16, 0.0), (0.05, 0.2), (0.14, -0.17), (-0.11, 0.02)])
def test_the_capture_step_starts_the_plan_at_the_measured_dcm_and_ends_at_rest(dcm):
    plan, config = _plan(dcm, max_forward_m=5.0, max_backward_m=5.0, max_width_m=5.0, max_reach_m=5.0)
    c, cd, cdd, xi, p = plan.dcm.at(2.0)
    assert np.allclose(xi, dcm, atol=1e-9)  # (R4): the plan starts where the robot is
    assert np.allclose(c, [0.0, 0.0])
    assert np.allclose(cd, OMEGA * (np.asarray(dcm) - c), atol=1e-9)  # the measured CoM velocity
    step = plan.footsteps[0]
    assert step.foot == swing_foot(dcm, FEET)
    assert step.liftoff_time_s == pytest.approx(2.0 + config.weight_shift_s)
    # The longest swing, as the footstep is in reach for every candidate here.
    assert step.touchdown_time_s - step.liftoff_time_s == pytest.approx(max(config.swing_durations_s))
    # Ends at rest over the new feet's midpoint.
    stance = FEET["right" if step.foot == "left" else "left"][:2]
    end = 0.5 * (stance + step.xy)
    c, cd, _, xi, p = plan.dcm.at(30.0)
    assert np.allclose(xi, end) and np.allclose(p, end)
    assert np.allclose(c, end, atol=1e-6) and np.allclose(cd, 0.0, atol=1e-5)
    # The footstep goes the way the DCM went.
    assert (step.xy - FEET[step.foot][:2]) @ (np.asarray(dcm) - [0.0, 0.0]) > 0.0


def test_a_harder_push_gets_a_quicker_and_longer_step():
    reach = dict(swing_durations_s=[0.3, 0.4, 0.5], max_reach_m=5.0, max_width_m=5.0, cop_margin_m=0.02,
                 max_forward_m=0.4)
    plans = [_plan((dcm, 0.0), **reach)[0].footsteps[0] for dcm in (0.13, 0.14, 0.16)]
    assert [step.touchdown_time_s - step.liftoff_time_s for step in plans] == pytest.approx([0.5, 0.4, 0.3])
    assert plans[2].x_m > plans[1].x_m > plans[0].x_m


def test_a_step_out_of_reach_is_clamped_to_it():
    plan, config = _plan((0.5, 0.0))
    step = plan.footsteps[0]
    stance = FEET["left" if step.foot == "right" else "right"]
    assert step.x_m - stance[0] == pytest.approx(config.max_forward_m)
    # The disk is about the CoM the measured DCM predicts at the touch-down: the unclamped plan's.
    free = dict(max_forward_m=5.0, max_width_m=5.0, swing_durations_s=[0.4])
    unclamped, _ = _plan((0.2, 0.0), max_reach_m=5.0, **free)
    near, _ = _plan((0.2, 0.0), max_reach_m=0.1, **free)
    touchdown_com = unclamped.dcm.at(unclamped.footsteps[0].touchdown_time_s)[0]
    assert np.linalg.norm(unclamped.footsteps[0].xy - touchdown_com) > 0.1
    assert np.linalg.norm(near.footsteps[0].xy - touchdown_com) == pytest.approx(0.1)
    assert step.touchdown_time_s - step.liftoff_time_s == pytest.approx(min(config.swing_durations_s))
    clamped = in_reach([0.0, -0.01], FEET["left"], -1.0, config)
    assert clamped[1] == pytest.approx(0.1 - config.min_width_m)  # never across the stance foot


def test_the_com_crouches_over_the_swing_and_rises_again():
    plan, config = _plan((0.16, 0.0), crouch_m=0.05, rise=True)
    step = plan.footsteps[0]
    start, size = SAMPLE_LAYOUT["com_reference"]
    z = [plan.sample(t)[start + 2] for t in (1.9, 2.0, step.touchdown_time_s, 30.0)]
    assert z == pytest.approx([Z0, Z0, Z0 - 0.05, Z0])
    stays, _ = _plan((0.16, 0.0), crouch_m=0.05)  # rise: false, the default
    assert stays.sample(30.0)[start + 2] == pytest.approx(Z0 - 0.05)
    assert np.allclose(stays.sample(30.0)[start + 5:start + 9:3], 0.0)
    times = np.linspace(2.0, step.touchdown_time_s + 1.5, 3001)
    samples = np.array([plan.sample(t)[start:start + size] for t in times])
    dt = times[1] - times[0]
    assert np.allclose(np.gradient(samples[:, 2], dt), samples[:, 5], atol=2e-3)
    assert np.allclose(np.gradient(samples[:, 5], dt), samples[:, 8], atol=0.05)


def _reference(com_m, velocity_mps, **overrides):
    config = RecoveryStepConfig(enabled=True, enable_after_s=0.0, **overrides)
    builder = DiagramBuilder()
    reference = builder.AddSystem(RecoveryStepReference(
        WalkingPlanConfig(enabled=True), config, FEET["left"][[0, 1, 3]], FEET["right"][[0, 1, 3]],
        [0.0, 0.0, Z0], [RECT, RECT], sample_period_s=0.005))
    for name, value in (("com_position_m", com_m), ("com_velocity_mps", velocity_mps)):
        source = builder.AddSystem(ConstantVectorSource(np.asarray(value, float)))
        builder.Connect(source.get_output_port(), reference.GetInputPort(name))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    return diagram, reference, context


def _advance(diagram, context, t):
    from pydrake.systems.analysis import Simulator

    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(t)
    return simulator.get_context()


def test_standing_with_the_dcm_inside_does_not_step():
    diagram, reference, context = _reference([0.0, 0.0, Z0], [0.2, 0.0, 0.0])  # xi = 5.6 cm ahead
    context = _advance(diagram, context, 0.5)
    sub = reference.GetMyContextFromRoot(context)
    assert reference.GetOutputPort("recovery_step_count").Eval(sub)[0] == 0
    assert np.allclose(reference.GetOutputPort("contact_schedule").Eval(sub), [1.0, 1.0])
    assert reference.GetOutputPort("swing_foot_index").Eval(sub)[0] == -1


def test_a_dcm_beyond_the_toes_starts_a_step_at_once():
    velocity = 0.5  # xi = 0.143 m ahead: past the toes (0.13 m)
    reach = dict(max_steps=1, max_forward_m=5.0, max_width_m=5.0, max_reach_m=5.0)
    diagram, reference, context = _reference([0.0, 0.0, Z0], [velocity, 0.0, 0.0], **reach)
    context = _advance(diagram, context, 0.2)
    sub = reference.GetMyContextFromRoot(context)
    assert reference.GetOutputPort("recovery_step_count").Eval(sub)[0] == 1
    assert reference.GetOutputPort("swing_foot_index").Eval(sub)[0] in (0.0, 1.0)  # swinging
    # (R6): in the swing the plan is re-solved from the DCM of each tick (constant here).
    assert np.allclose(reference.GetOutputPort("dcm_reference").Eval(sub), [velocity / reference.omega, 0.0])
    diagram, reference, context = _reference([0.0, 0.0, Z0], [velocity, 0.0, 0.0], step_adjustment=False, **reach)
    sub = reference.GetMyContextFromRoot(_advance(diagram, context, 0.2))
    dcm = reference.GetOutputPort("dcm_reference").Eval(sub)
    assert dcm[0] > velocity / reference.omega + 0.01  # the trigger's plan: diverging ahead of it
    # The trigger's tick: the plan's CoM velocity there is the measured one.
    diagram, reference, context = _reference([0.0, 0.0, Z0], [velocity, 0.0, 0.0], **reach)
    context = _advance(diagram, context, 0.0)
    sub = reference.GetMyContextFromRoot(context)
    com = reference.GetOutputPort("com_reference").Eval(sub)
    assert np.allclose(com[3:5], [velocity, 0.0], atol=1e-9)


def test_a_step_out_of_reach_waits_while_the_dcm_is_inside_and_is_taken_once_it_is_out():
    """(R5) ``stand_while_inside``: a DCM 1 cm inside the left sole's outer edge (0.17 m) is
    within the trigger margin, but its step, with the loaded left foot over the right's CoP,
    would have to land 1 m out: no step while the DCM is inside; 1 cm beyond the edge, the
    clamped step is taken; with the option off, the clamped step at once."""
    inside, outside = 0.16 * OMEGA, 0.18 * OMEGA  # xi = v / omega, the CoM at the midpoint
    far = dict(max_forward_m=5.0, max_backward_m=5.0, max_width_m=5.0, max_reach_m=5.0)
    assert not _plan((0.0, 0.16))[0].reachable and _plan((0.16, 0.0), **far)[0].reachable

    def steps(velocity, **overrides):
        diagram, reference, context = _reference([0.0, 0.0, Z0], [0.0, velocity, 0.0], **overrides)
        sub = reference.GetMyContextFromRoot(_advance(diagram, context, 0.1))
        return reference.GetOutputPort("recovery_step_count").Eval(sub)[0]

    assert steps(inside) == 0
    assert steps(outside) == 1
    assert steps(inside, stand_while_inside=False) == 1


def test_non_finite_com_estimates_never_start_a_step():
    diagram, reference, context = _reference([0.0, 0.0, Z0], [np.nan, 0.0, 0.0])
    context = _advance(diagram, context, 0.2)
    sub = reference.GetMyContextFromRoot(context)
    assert reference.GetOutputPort("recovery_step_count").Eval(sub)[0] == 0


@pytest.mark.parametrize("key, value, message", [
    ("swing_durations_s", "[]", "swing_durations_s"),
    ("swing_durations_s", "[0.3, -0.1]", "swing_durations_s"),
    ("max_reach_m", "0.0", "max_reach_m"),
    ("min_width_m", "0.5", "min_width_m"),
    ("max_steps", "0", "max_steps"),
])
def test_bad_keys_name_themselves(key, value, message):
    with pytest.raises(ScenarioError, match=f"controller.recovery_steps.{message}"):
        load_scenario(DIAGRAMS / "walk.yaml", [f"{{controller: {{recovery_steps: {{enabled: true, {key}: {value}}}}}}}"])


def test_recovery_steps_need_the_walking_controller():
    with pytest.raises(ScenarioError, match="controller.recovery_steps.enabled.*controller.walking.enabled"):
        load_scenario(DIAGRAMS / "squat.yaml", ["{controller: {recovery_steps: {enabled: true}}}"])


#: The standing-push settings (tests/test_balance_closed_loop.py's push test) on the walking
#: controller, with recovery steps; the push is `impulse_ns` on the pelvis at 1 s for 0.1 s.
PUSH = ("{{duration: 2.0, plant: {{friction_scale: 0.0, pushes: [{{start_s: 1.0, duration_s: 0.1, "
        "impulse_ns: {impulse}}}]}}, controller: {{state_source: ground_truth, compensator: none, "
        "centroidal: {{cop_region: corners, min_corner_force_n: 25, kp_com_horizontal_n_per_m: 774, "
        "kd_com_horizontal_ns_per_m: 464.4, regularization: 0.01}}, recovery_steps: {{enabled: true}}}}}}")


@pytest.mark.closed_loop
def test_a_forward_push_gets_one_capture_step_that_lands_where_it_was_planned():
    """On the frictionless plant with REEM-C's own drives the step lands where planned; the
    robot then falls in the transfer onto the new foot, after this test's window (its hip
    pitch cannot carry it there: docs/equations.md, "Recovery steps")."""
    from afc_drake.simulation import simulate

    scenario = load_scenario(DIAGRAMS / "walk.yaml", [PUSH.format(impulse="[40.0, 0.0, 0.0]")])
    log, _, _, station, _ = simulate(scenario, progress=False)
    t = np.asarray(log["time_s"])
    count = np.asarray(log["controller_recovery_step_count"])[:, 0]
    index = np.asarray(log["controller_walking_swing_foot_index_unitless"])[:, 0]
    reference = np.asarray(log["controller_walking_swing_foot_reference_si"])
    forces = np.asarray(log["sole_contact_forces_n"])
    first = int(np.argmax(count >= 1))
    assert 1.0 < t[first] <= 1.15  # during the push: the DCM left the polygon
    end = int(np.flatnonzero((index[:-1] >= 0) & (index[1:] < 0))[0])  # the swing's last sample
    assert count[end] == 1
    foot = int(index[end])
    placement = reference[end, 0:2]
    assert placement[0] > 0.2  # forward, the way of the push
    plant = station.plant
    context = plant.CreateDefaultContext()
    sole = plant.GetFrameByName(station.robot.description.sole_frames[foot])
    after = int(np.searchsorted(t, t[end] + 0.02))
    plant.SetPositions(context, np.asarray(log["ground_truth_state_si"])[after, :plant.num_positions()])
    landed = sole.CalcPoseInWorld(context).translation()
    assert np.linalg.norm(landed[0:2] - placement) < 0.005
    assert abs(landed[2]) < 0.002
    # Both soles carry weight after the touch-down.
    window = (t > t[end]) & (t < t[end] + 0.1)
    assert np.max(np.minimum(forces[window, 2], forces[window, 5])) > 150.0


def assert_standing_over_new_feet(log, station, over_midpoint: bool) -> None:
    """At the end of the run: at rest, well inside the support polygon of the soles where they
    stand, one of them moved forward; ``over_midpoint``: also over their midpoint (the plan's
    own end; with the plant's friction uncompensated the soft horizontal CoM, 774 N/m, stops
    short of it)."""
    plant = station.plant
    context = plant.CreateDefaultContext()
    X = np.asarray(log["ground_truth_state_si"])[-1]
    plant.SetPositions(context, X[:plant.num_positions()])
    plant.SetVelocities(context, X[plant.num_positions():])
    com = plant.CalcCenterOfMassPositionInWorld(context)
    velocity = plant.CalcCenterOfMassTranslationalVelocityInWorld(context)
    poses = [plant.GetFrameByName(f).CalcPoseInWorld(context) for f in station.robot.description.sole_frames]
    soles = [pose.translation() for pose in poses]
    feet = [np.r_[pose.translation(), math.atan2(pose.rotation().matrix()[1, 0], pose.rotation().matrix()[0, 0])]
            for pose in poses]
    hull = convex_hull(np.vstack([sole_corners_xy(f, r) for f, r in zip(feet, station.robot.description.sole_rectangles_m)]))
    midpoint = 0.5 * (soles[0][:2] + soles[1][:2])
    print(f"CoM {distance_beyond_edges(com[:2], hull) * 1e3:.1f} mm beyond the edges, "
          f"{np.linalg.norm(com[:2] - midpoint) * 1e3:.1f} mm from the midpoint, {np.linalg.norm(velocity[:2]) * 1e3:.1f} mm/s")
    assert np.linalg.norm(velocity[:2]) < 0.02  # at rest
    assert distance_beyond_edges(com[:2], hull) < -0.05
    if over_midpoint:
        assert np.linalg.norm(com[:2] - midpoint) < 0.01
    assert soles[0][0] > 0.2 or soles[1][0] > 0.2  # one foot went forward


def _strong_reemc(tmp_path, factor: float) -> Path:
    """REEM-C with every effort limit times ``factor``: a description file beside the test, the
    shipped one with ``effort_limit_nm`` added to each drive."""
    from afc_drake.kinematics.model_plant import make_model_plant
    from afc_drake.robot.description import describe, description_path
    from afc_drake.robot.models import effort_limits

    robot = describe("reemc_c")
    limits = dict(zip(robot.joint_names, effort_limits(make_model_plant(robot), robot.joint_names)))
    text = description_path("reemc_c").read_text().replace("name: reemc_c", "name: reemc_c_stronger_drives")
    text = re.sub(r"\n  (\w+_joint):([^\n]*)\n    torque_per_amp_nm: ([0-9.]+)\n",
                  lambda m: f"\n  {m[1]}:{m[2]}\n    torque_per_amp_nm: {m[3]}\n"
                            f"    effort_limit_nm: {factor * limits[m[1]]:.3f}\n", text)
    assert text.count("\n    effort_limit_nm: ") == len(robot.joint_names)
    path = tmp_path / "robot.yaml"
    path.write_text(text)
    return path


@pytest.mark.closed_loop
@pytest.mark.parametrize("state, friction", [("ground_truth", 0.0), ("ekf", 1.0)])
def test_with_drives_half_as_strong_again_one_capture_step_stops_a_forward_push(tmp_path, state, friction):
    """The planner's closed loop with every effort limit x 1.5 (REEM-C's own are too weak:
    docs/equations.md, "Recovery steps"): the 40 N s forward push of the test above, stopped by
    one step; the robot ends at rest over its new feet. Also on the EKF with the plant's
    friction (no compensation): the step is decided from the estimated DCM."""
    from afc_drake.analysis import metrics as metrics_mod
    from afc_drake.simulation import simulate

    scenario = load_scenario(DIAGRAMS / "walk.yaml", [
        PUSH.format(impulse="[40.0, 0.0, 0.0]"),
        f"{{duration: 4.0, plant: {{friction_scale: {friction}, robot: {_strong_reemc(tmp_path, 1.5)}}}, "
        f"controller: {{state_source: {state}}}}}"])
    log, wall, _, station, _ = simulate(scenario, progress=False)
    m = metrics_mod.compute(scenario, log, wall, station)
    count = np.asarray(log["controller_recovery_step_count"])[:, 0]
    assert not m["fell"]
    assert count[-1] == 1 and m["steps_taken"] == 1
    assert m["foot_placement_error_max_m"] < 0.005
    assert_standing_over_new_feet(log, station, over_midpoint=friction == 0.0)


def test_reemc_description_with_stronger_drives_scales_every_limit(tmp_path):
    from afc_drake.kinematics.model_plant import make_model_plant
    from afc_drake.robot.description import describe
    from afc_drake.robot.models import effort_limits

    base, strong = describe("reemc_c"), describe(str(_strong_reemc(tmp_path, 1.5)))
    assert np.allclose(effort_limits(make_model_plant(strong), strong.joint_names),
                       1.5 * effort_limits(make_model_plant(base), base.joint_names), atol=1e-3)


@pytest.mark.closed_loop
def test_reemc_on_the_ekf_with_hosm_steps_out_of_a_47_5_ns_forward_push_that_topples_it_standing():
    """Issue 18, item 3 (forward): diagrams/push_step.yaml, REEM-C's own drives on the
    friction-affected plant, the EKF, hosm. One recovery step and it stands again; with the
    step never allowed, the same push topples it."""
    from afc_drake.analysis import metrics as metrics_mod
    from afc_drake.simulation import simulate

    runs = {}
    for name, text in (("step", ""), ("no step", "{controller: {recovery_steps: {enable_after_s: 100.0}}}")):
        scenario = load_scenario(DIAGRAMS / "push_step.yaml", [text])
        log, wall, _, station, _ = simulate(scenario, progress=False)
        runs[name] = (metrics_mod.compute(scenario, log, wall, station), log, station)
    m, log, station = runs["step"]
    assert not m["fell"]
    assert np.asarray(log["controller_recovery_step_count"])[-1, 0] == 1 and m["steps_taken"] == 1
    assert m["foot_placement_error_max_m"] < 0.005
    assert m["ekf_base_position_error_max_m"] < 0.02
    assert_standing_over_new_feet(log, station, over_midpoint=False)
    assert runs["no step"][0]["fell"]


def _right_sole_turn_rad(log, station, until_s: float) -> float:
    """The largest yaw of the right sole from where it stood at the start, up to ``until_s``."""
    plant = station.plant
    context = plant.CreateDefaultContext()
    frame = plant.GetFrameByName(station.robot.description.sole_frames[1])
    X = np.asarray(log["ground_truth_state_si"])
    t = np.asarray(log["time_s"])
    yaws = []
    for k in range(0, int(np.searchsorted(t, until_s)), 4):
        plant.SetPositions(context, X[k, :plant.num_positions()])
        R = frame.CalcPoseInWorld(context).rotation().matrix()
        yaws.append(math.atan2(R[1, 0], R[0, 0]))
    return float(np.max(np.abs(np.unwrap(np.asarray(yaws)) - yaws[0])))


@pytest.mark.closed_loop
@pytest.mark.parametrize("seed", [1, 2])
def test_the_stance_hold_keeps_a_sole_that_a_lateral_push_lifts_from_flying_off(seed):
    """push_step's stack, 40 N s to the left, no step allowed. The push rolls REEM-C onto its
    left sole's outer edge and the unloaded right sole lifts while the schedule has it down;
    the stance torques of a fixed sole then fling it about its normal. With (S6),
    push_step.yaml's ``stance_hold``, the sole is held where it stood: it turns less, and the
    robot stands. (Whether the robot without the hold falls is on the
    edge: docs/results.md.) Run with equal wrench weights, the setting the hold was chosen with:
    with push_step's angular rows at 5x and without (C3) the hold alone no longer decides it."""
    from afc_drake.analysis import metrics as metrics_mod
    from afc_drake.simulation import simulate

    push = ("{random_seed: %d, plant: {pushes: [{start_s: 1.0, duration_s: 0.1, impulse_ns: [0.0, 40.0, 0.0]}]},"
            " controller: {recovery_steps: {enable_after_s: 100.0}, walking: {swing_foot: {stance_hold: %s},"
            " contact_detection: {release_speed_mps: 0.0}},"  # (S6) alone: no (C3)
            " centroidal: {wrench_weights: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]}}}")
    runs = {}
    for hold in ("true", "false"):
        scenario = load_scenario(DIAGRAMS / "push_step.yaml", [push % (seed, hold)])
        log, wall, _, station, _ = simulate(scenario, progress=False)
        runs[hold] = (metrics_mod.compute(scenario, log, wall, station), _right_sole_turn_rad(log, station, 2.0))
    print({hold: (m["fell"], round(turn, 3)) for hold, (m, turn) in runs.items()})
    held, free = runs["true"], runs["false"]
    assert not held[0]["fell"]
    assert free[1] > 0.5 and held[1] < 0.75 * free[1]


@pytest.mark.closed_loop
@pytest.mark.parametrize("impulse_ns, seed", [(45.0, 0), (-45.0, 2), (45.0, 5), (-45.0, 4)])
def test_releasing_the_sole_a_sideways_push_unloads_lets_reemc_stand_it(impulse_ns, seed):
    """Issue 18, item 3 (lateral): push_step.yaml as shipped (steps allowed), pushed to the side.
    The push puts REEM-C on one sole; the other hovers a millimetre up and the stance torques
    slide and turn it. With (C3) (``release_speed_mps``) that sole is released, swings back where
    it stood and is taken back once it is still and down: the robot stands without a step (the
    DCM stays inside the polygon), both soles loaded again at the end, the EKF within 1 cm.
    Without (C3) the same push topples it (the runs over more seeds: docs/results.md)."""
    from afc_drake.analysis import metrics as metrics_mod
    from afc_drake.simulation import simulate

    push = ("{random_seed: %d, plant: {pushes: [{start_s: 1.0, duration_s: 0.1, impulse_ns: [0.0, %s, 0.0]}]},"
            " controller: {walking: {contact_detection: {release_speed_mps: %s}}}}")
    runs = {}
    for speed in (0.03, 0.0):
        scenario = load_scenario(DIAGRAMS / "push_step.yaml", [push % (seed, impulse_ns, speed)])
        log, wall, _, station, _ = simulate(scenario, progress=False)
        runs[speed] = (metrics_mod.compute(scenario, log, wall, station), log)
    m, log = runs[0.03]
    released = np.asarray(log["controller_walking_released_unitless"])
    x = np.asarray(log["ground_truth_state_si"])
    forces = np.asarray(log["sole_contact_forces_n"])
    print({"fell": (m["fell"], runs[0.0][0]["fell"]), "released ticks": int(released.sum()),
           "end forces": forces[-1, [2, 5]].round(0), "base moved": np.linalg.norm(x[-1, 4:6] - x[0, 4:6]).round(3)})
    assert not m["fell"] and m["steps_taken"] == 0
    pushed_off = 1 if impulse_ns > 0 else 0  # the sole away from the push is the one released
    assert released[:, pushed_off].sum() > 0 and released[:, 1 - pushed_off].sum() == 0
    assert not released[-1].any() and np.all(forces[-1, [2, 5]] > 100.0)
    assert np.linalg.norm(x[-1, 4:6] - x[0, 4:6]) < 0.03 and m["base_tilt_max_rad"] < 0.1
    assert m["ekf_base_position_error_max_m"] < 0.01
    assert runs[0.0][0]["fell"]


@pytest.mark.closed_loop
@pytest.mark.parametrize("seed", [0, 9])
def test_no_step_out_of_reach_while_the_dcm_is_inside_lets_reemc_stand_a_sideways_push(seed):
    """Issue 18, item 3 (lateral), (R5) ``stand_while_inside`` in closed loop: push_step.yaml as
    shipped, 45 N s to the right. The DCM comes within the trigger margin of the right sole's
    outer edge, and the step (R2) asks for is with the loaded right foot, out of reach. As
    shipped no step is taken and REEM-C stands on that sole (the left one released by (C3));
    with the option off it takes the clamped step, whose weight shift onto the left foot throws
    the DCM out, and it falls (on which seeds: docs/results.md)."""
    from afc_drake.analysis import metrics as metrics_mod
    from afc_drake.simulation import simulate

    push = ("{random_seed: %d, plant: {pushes: [{start_s: 1.0, duration_s: 0.1, impulse_ns: [0.0, -45.0, 0.0]}]},"
            " controller: {recovery_steps: {stand_while_inside: %s}}}")
    runs = {}
    for wait in ("true", "false"):
        scenario = load_scenario(DIAGRAMS / "push_step.yaml", [push % (seed, wait)])
        log, wall, _, station, _ = simulate(scenario, progress=False)
        runs[wait] = (metrics_mod.compute(scenario, log, wall, station), log)
    (m, log), (m_off, log_off) = runs["true"], runs["false"]
    steps = (np.asarray(log["controller_recovery_step_count"]).max(),
             np.asarray(log_off["controller_recovery_step_count"]).max())
    print({"fell": (m["fell"], m_off["fell"]), "steps started": steps, "tilt max": m["base_tilt_max_rad"]})
    assert not m["fell"] and steps[0] == 0
    assert m["base_tilt_max_rad"] < 0.1 and m["ekf_base_position_error_max_m"] < 0.01
    assert m_off["fell"] and steps[1] >= 1



# ------------------------------------------------------------------------------------------
# Geometry and the plan, at their edges (fast; mutation testing found these unchecked).

ASYMMETRIC = np.array([-0.08, 0.13, -0.06, 0.08])  # its centre line 1 cm left of the origin


@pytest.mark.parametrize("point", [(0.5, 0.5), (-0.5, -0.5)])
def test_a_margin_wider_than_the_sole_leaves_its_centre(point):
    """Shrunk by more than half its length and width, the sole is its centre point, on either side."""
    centre = nearest_point_in_sole(point, FEET["left"], ASYMMETRIC, 0.2)
    np.testing.assert_allclose(centre, [0.025, 0.11], atol=1e-12)


def test_the_nearest_point_keeps_its_own_margins_at_the_sides_and_at_toe_and_heel():
    toe_side = nearest_point_in_sole([0.5, 0.5], FEET["left"], ASYMMETRIC, 0.02, lateral_margin_m=0.05)
    np.testing.assert_allclose(toe_side, [0.11, 0.1 + 0.03], atol=1e-12)
    heel_side = nearest_point_in_sole([-0.5, -0.5], FEET["left"], ASYMMETRIC, 0.02, lateral_margin_m=0.05)
    np.testing.assert_allclose(heel_side, [-0.06, 0.1 - 0.01], atol=1e-12)
    # A sole turned to face +y: its toe (x_max) points along +y, its left side (y_max) along -x.
    turned = nearest_point_in_sole([1.0, 3.0], [1.0, 2.0, 0.0, math.pi / 2], ASYMMETRIC, 0.02)
    np.testing.assert_allclose(turned, [1.0, 2.11], atol=1e-12)
    turned = nearest_point_in_sole([-3.0, 2.0], [1.0, 2.0, 0.0, math.pi / 2], ASYMMETRIC, 0.02)
    np.testing.assert_allclose(turned, [1.0 - 0.06, 2.0], atol=1e-12)


def test_the_hull_of_two_offset_turned_soles_is_scipys():
    from scipy.spatial import ConvexHull

    feet = [np.array([0.02, 0.11, 0.0, 0.3]), np.array([0.15, -0.09, 0.0, -0.2])]
    points = np.vstack([sole_corners_xy(f, ASYMMETRIC) for f in feet] + [[[0.05, 0.0], [0.06, 0.01]]])
    hull = convex_hull(points)
    expected = points[ConvexHull(points).vertices]
    assert len(hull) == len(expected)
    assert {tuple(np.round(p, 12)) for p in hull} == {tuple(np.round(p, 12)) for p in expected}
    edges = np.roll(hull, -1, axis=0) - hull
    assert np.all(edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
                  > 0.0)  # counter-clockwise, no collinear vertex
    # A point beyond the right sole's toe corner: its distance beyond the nearest edge, positive.
    assert distance_beyond_edges(hull.mean(axis=0), hull) < 0.0
    assert 0.0 < distance_beyond_edges(hull[np.argmax(hull[:, 0])] + [0.05, 0.0], hull) <= 0.05


def test_the_swing_foot_is_chosen_about_the_feet_midpoint_and_heading():
    feet = {"left": np.array([1.0, 2.1, 0.0, 0.0]), "right": np.array([1.0, 1.9, 0.0, 0.0])}
    assert swing_foot([1.0, 2.05], feet) == "left" and swing_foot([1.0, 1.95], feet) == "right"
    facing_y = {"left": np.array([-0.1, 0.0, 0.0, math.pi / 2]), "right": np.array([0.1, 0.0, 0.0, math.pi / 2])}
    assert swing_foot([-0.05, 0.1], facing_y) == "left" and swing_foot([0.05, 0.1], facing_y) == "right"


def test_a_footstep_is_clamped_behind_wide_and_to_the_reach_about_the_com():
    config = RecoveryStepConfig(max_backward_m=0.2, max_width_m=0.3, max_reach_m=0.28)
    behind = in_reach([-0.5, -0.15], FEET["left"], -1.0, config)
    np.testing.assert_allclose(behind, [-0.2, -0.15], atol=1e-12)
    wide = in_reach([0.0, -0.5], FEET["left"], -1.0, config)
    np.testing.assert_allclose(wide, [0.0, 0.1 - 0.3], atol=1e-12)
    # 0.3 m from a CoM at (0.1, -0.05) along -y: pulled back to 0.28 m from it, then inside the box.
    wider = RecoveryStepConfig(max_backward_m=0.2, max_width_m=0.5, max_reach_m=0.28)
    reached = in_reach([0.1, -0.35], FEET["left"], -1.0, wider, com_xy=[0.1, -0.05])
    np.testing.assert_allclose(reached, [0.1, -0.05 - 0.28], atol=1e-12)


def test_the_start_survives_its_vector():
    start = RecoveryStart(2.0, np.array([0.01, 0.02]), np.array([0.1, -0.1]), FEET, trigger_s=1.9, foot=1.0,
                          swing_s=0.4, stance_cop_xy=np.array([0.05, 0.06]))
    back = RecoveryStart.from_vector(start.to_vector())
    assert (back.time_s, back.trigger_s, back.foot, back.swing_s) == (2.0, 1.9, 1.0, 0.4)
    for name in ("com_xy", "dcm_xy", "stance_cop_xy"):
        np.testing.assert_array_equal(getattr(back, name), getattr(start, name))
    for foot in ("left", "right"):
        np.testing.assert_array_equal(back.feet[foot], FEET[foot])


def test_a_standing_sample_is_at_rest_over_the_com_with_both_soles_loaded():
    from afc_drake.locomotion.recovery_steps import standing_sample

    com, left = np.array([0.01, 0.02, 0.8]), np.array([0.0, 0.1, 0.003, 0.2])
    out = standing_sample(com, left)

    def part(name):
        start, size = SAMPLE_LAYOUT[name]
        return out[start:start + size]

    np.testing.assert_array_equal(part("com_reference"), np.r_[com, np.zeros(6)])
    np.testing.assert_array_equal(part("contact_schedule"), [1.0, 1.0])
    swing = part("swing_foot_reference")
    np.testing.assert_array_equal(swing[0:3], left[:3])
    assert swing[9] == left[3] and not np.any(np.r_[swing[3:9], swing[10:]])
    assert part("swing_foot_index")[0] == -1.0
    np.testing.assert_array_equal(part("dcm_reference"), com[:2])
    np.testing.assert_array_equal(part("cop_reference"), com[:2])
    assert np.isnan(part("swing_fraction")).all() and out.size == 30


def test_the_crouch_changes_only_the_com_height():
    """With a crouch the CoM's height (and its rates) go down and up; everything else is the plan
    without one: the CoM's horizontal motion, the load shares, the swing foot."""
    plain, _ = _plan((0.1, -0.12), crouch_m=0.0)
    step = plain.footsteps[0]
    times = np.r_[np.linspace(1.9, step.touchdown_time_s + 3.0, 400), step.touchdown_time_s]
    for rise, height_rows in ((True, [2, 5, 8]), (False, [2, 5, 8])):
        crouched, _ = _plan((0.1, -0.12), crouch_m=0.05, rise=rise)
        for t in times:
            a, b = plain.sample(t), crouched.sample(t)
            other = np.setdiff1d(np.arange(a.size), height_rows)
            np.testing.assert_array_equal(np.nan_to_num(a[other], nan=-9.0), np.nan_to_num(b[other], nan=-9.0))
        assert crouched.sample(step.touchdown_time_s)[2] == pytest.approx(Z0 - 0.05)
        assert crouched.sample(step.touchdown_time_s)[5] == pytest.approx(0.0, abs=1e-12)


def test_the_rise_starts_once_the_cop_is_at_the_new_feet_midpoint():
    plan, config = _plan((0.1, -0.12), crouch_m=0.05, rise=True)
    step = plan.footsteps[0]
    stance = FEET["left"][:2]
    end = 0.5 * (stance + step.xy)
    _, bottom, rise, up = plan.crouch_times_s
    assert bottom == pytest.approx(step.touchdown_time_s)
    assert np.allclose(plan.dcm.at(rise)[4], end) and not np.allclose(plan.dcm.at(rise - 0.05)[4], end)
    assert up - rise == pytest.approx(config.final_double_support_s)
    start, _ = SAMPLE_LAYOUT["com_reference"]
    assert plan.sample(rise - 1e-6)[start + 2] == pytest.approx(Z0 - 0.05)
    assert plan.sample(up)[start + 2] == pytest.approx(Z0)
    assert plan.sample(0.5 * (rise + up))[start + 2] == pytest.approx(Z0 - 0.025)


def test_the_steps_schedule_lift_off_swing_and_landing():
    """Both soles carry the robot until the weight shift ends; the swing foot (the right here)
    leaves from where it stood and lands on the footstep; the stance foot carries it meanwhile."""
    plan, config = _plan((0.1, -0.12))
    step = plan.footsteps[0]
    assert step.foot == "right"
    shares, swing = SAMPLE_LAYOUT["contact_schedule"][0], SAMPLE_LAYOUT["swing_foot_reference"][0]
    assert step.liftoff_time_s == pytest.approx(2.0 + config.weight_shift_s)
    assert np.all(plan.sample(2.0 + 0.5 * config.weight_shift_s)[shares:shares + 2] > 0.0)
    in_swing = plan.sample(0.5 * (step.liftoff_time_s + step.touchdown_time_s))
    np.testing.assert_array_equal(in_swing[shares:shares + 2], [1.0, 0.0])
    assert in_swing[SAMPLE_LAYOUT["swing_foot_index"][0]] == 1.0
    np.testing.assert_allclose(plan.sample(step.liftoff_time_s + 1e-9)[swing:swing + 2], FEET["right"][:2], atol=1e-6)
    np.testing.assert_allclose(plan.sample(step.touchdown_time_s)[swing:swing + 3], [*step.xy, 0.0], atol=1e-9)
    landed = plan.sample(step.touchdown_time_s + config.landing_shift_s + 0.01)[shares:shares + 2]
    assert landed[1] == pytest.approx(1.0)


def test_a_plan_re_solved_in_the_swing_keeps_its_foot_swing_and_stance_cop():
    """(R6): re-solved 0.1 s into the swing from a DCM that has gone to the other side, the plan
    keeps the trigger's swing foot, touch-down time and stance CoP, and starts on that CoP (its
    footstep clamped into reach)."""
    import dataclasses

    plan, config = _plan((0.1, -0.12))
    trigger = plan.start
    start = dataclasses.replace(trigger, time_s=trigger.trigger_time_s + config.weight_shift_s + 0.1,
                                dcm_xy=np.array([0.12, 0.15]))
    again = plan_recovery(start, WalkingPlanConfig(enabled=True), config, RECTS, Z0, 0.0, Z0, OMEGA)
    assert again.footsteps[0].foot == plan.footsteps[0].foot
    assert again.footsteps[0].touchdown_time_s == pytest.approx(plan.footsteps[0].touchdown_time_s)
    np.testing.assert_array_equal(again.start.stance_cop_xy, trigger.stance_cop_xy)
    np.testing.assert_allclose(again.dcm.at(start.time_s)[4], trigger.stance_cop_xy, atol=1e-12)


@pytest.mark.parametrize("settings, message", [
    ({"min_width_m": 0.3, "max_width_m": 0.3}, "min_width_m"),
    ({"swing_durations_s": [0.4, 0.0]}, "swing_durations_s"),
    ({"max_steps": True}, "max_steps"),
    ({"max_steps": 2.0}, "max_steps"),
    ({"trigger_margin_m": -0.01}, "trigger_margin_m"),
    ({"crouch_m": -0.01}, "crouch_m"),
])
def test_settings_at_and_past_their_bounds_name_the_key(settings, message):
    with pytest.raises(ValueError, match=f"controller.recovery_steps.{message}"):
        RecoveryStepConfig(**settings).validate()
