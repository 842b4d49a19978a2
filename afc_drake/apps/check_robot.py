"""``afc-check-robot``: the bring-up check of a robot description, the first thing to run.

    afc-check-robot DESC.yaml [--scenario-text YAML ...] [--static-only]

DESC.yaml is a robot description (docs/adding_a_robot.md) or the name of a shipped robot. The
check builds the robot as every scenario would (the balance controller's scenario
``diagrams/squat.yaml`` with ``plant.robot: DESC``, and ``--scenario-text`` merged over it) and
runs, in order:

1. ``load``: the model loads, its joints are the description's, its floating base is the
   description's base body; prints the mass.
2. ``sole frames``: each sole frame is on its foot: rigidly attached to the body the leg's last
   joint moves (a frame elsewhere on the leg puts the contact points in the wrong place).
   ``standing pose``: the soles flat on the ground (z = 0, level) at the initial pose.
3. ``support``: the CoM over the support polygon (the convex hull of both soles' rectangles),
   with its distance to the nearest edge.
4. ``standing torques``: the torques that hold the pose at rest (the weight shared by the soles,
   Eq. (7)) as fractions of the effort limits; more than `MAX_STANDING_TORQUE_FRACTION` leaves too
   little for balance.
5. ``gains``: the gains the controller derives from the description (or the scenario sets);
   ``loop margins``: each feedback loop the controller closes, sampled at ``controller.rate_hz``
   with the torque applied one plant step after the tick (`sampled_pd_spectral_radius`): the CoM
   (mass and ``controller.centroidal`` gains), the base orientation (the smallest principal
   centroidal inertia and its gains), the swing-foot task (acceleration-level gains), its
   impedance (S3) on the sole's apparent rotational inertia (docs/equations.md (G5)) and the
   plant-check joint hold (``controller.joint_pd``, on the lightest joint's inertia with both soles
   fixed). A spectral radius of 1 or more is
   a loop the rate cannot close.
6. ``frictionless stand``: 2 s on a frictionless plant, on ground truth, without compensation.
7. ``full-stack stand``: 2 s with the description's friction, the EKF and hosm.

Each line says PASS or FAIL with the figure and, on a failure, the reason and what to change; a
check that cannot run because an earlier one failed says SKIP. Exit status 0 only if every check
passed (``--static-only``: checks 1-5, the simulations skipped), 1 if one failed, 2 for a
description or scenario that cannot be read.
"""

import argparse
import sys
from dataclasses import dataclass

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, JacobianWrtVariable

from afc_drake.apps.common import EXIT_FAILED, EXIT_OK, EXIT_USAGE, configure_logging, fail
from afc_drake.balance.contact_wrenches import distribute_pseudoinverse, wrench_map
from afc_drake.controllers.gains import resolve_gains
from afc_drake.friction.task_sliding import joint_mobility
from afc_drake.kinematics.com_kinematics import compute_task_kinematics
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.kinematics.robot_facts import robot_facts
from afc_drake.plant.station import initial_positions
from afc_drake.robot import models, resources
from afc_drake.robot.description import DescriptionError, describe
from afc_drake.robot.standing import sole_corners_in_world, support_margin_m
from afc_drake.scenario import ScenarioError, load_scenario

#: A pose that needs more than this fraction of a joint's effort limit just to stand leaves too
#: little for balance and compensation.
MAX_STANDING_TORQUE_FRACTION = 0.8
#: Soles flat: each sole frame's origin within this of the ground, m, and its normal within
#: `SOLE_TILT_MAX_RAD` of the vertical.
SOLE_HEIGHT_TOLERANCE_M = 1e-3
SOLE_TILT_MAX_RAD = np.radians(1.0)
#: The simulated stands, s.
STAND_DURATION_S = 2.0


@dataclass
class Check:
    """One line of the report: ``status`` PASS, FAIL or SKIP."""

    name: str
    status: str
    detail: str

    def line(self) -> str:
        return f"{self.status:4s}  {self.name:18s} {self.detail}"


def sampled_pd_spectral_radius(kp: float, kd: float, inertia: float, period_s: float, delay_s: float = 0.0) -> float:
    """Spectral radius of the sampled loop ``I x'' = u``, ``u_k = -kp x_k - kd v_k`` computed at
    each tick of period ``period_s`` and applied ``delay_s`` after it, held until the next one
    applies (zero-order hold; ``delay_s`` in [0, period_s)). The loop is stable if it is below 1.

    State ``[x_k; v_k; u_{k-1}]``: over ``[0, delay_s)`` the previous command acts, over
    ``[delay_s, period_s)`` the new one."""
    if not (inertia > 0.0 and period_s > 0.0 and 0.0 <= delay_s < period_s):
        raise ValueError(f"inertia and period must be > 0 and the delay in [0, period), got "
                         f"{inertia}, {period_s}, {delay_s}")

    def hold(tau):  # [x; v] after tau under a constant u: x += v tau + u tau^2 / 2I, v += u tau / I
        return np.array([[1.0, tau], [0.0, 1.0]]), np.array([tau**2 / (2 * inertia), tau / inertia])

    A1, b1 = hold(delay_s)
    A2, b2 = hold(period_s - delay_s)
    k = np.array([-kp, -kd])
    # x_{k+1} = A2 (A1 x + b1 u_prev) + b2 u_k, u_k = k . x_k
    step = np.zeros((3, 3))
    step[0:2, 0:2] = A2 @ A1 + np.outer(b2, k)
    step[0:2, 2] = A2 @ b1
    step[2, 0:2] = k
    return float(np.max(np.abs(np.linalg.eigvals(step))))


def foot_body(plant, robot, side: str):
    """The body the last joint of the leg of ``side`` moves."""
    return plant.GetJointByName(getattr(robot.legs, side)[-1]).child_body()


def welded_root(plant, body):
    """The body that ``body`` is welded to through weld joints only, upwards (itself if none)."""
    welds = {plant.get_joint(i).child_body().index(): plant.get_joint(i).parent_body()
             for i in plant.GetJointIndices() if plant.get_joint(i).num_velocities() == 0}
    while body.index() in welds:
        body = welds[body.index()]
    return body


def sole_frames_on_feet(plant, robot) -> Check:
    """Check 2a: each sole frame rigidly attached to its foot (`foot_body`)."""
    wrong = []
    for side, name in zip(("left", "right"), robot.sole_frames):
        foot = foot_body(plant, robot, side)
        frame_body = plant.GetFrameByName(name).body()
        if welded_root(plant, frame_body).index() != welded_root(plant, foot).index():
            wrong.append(f"feet.{side}.frame '{name}' is on body '{frame_body.name()}', not on the foot "
                         f"'{foot.name()}' (moved by {getattr(robot.legs, side)[-1]})")
    if wrong:
        return Check("sole frames", "FAIL", "; ".join(wrong) + ": name a frame of the foot whose origin is on the "
                     "sole, z along its normal")
    return Check("sole frames", "PASS", f"{robot.sole_frames[0]}, {robot.sole_frames[1]} on the feet")


def static_checks(scenario) -> tuple[list[Check], bool]:
    """Checks 1-5 (2 in two parts); returns them and whether the simulations may run."""
    checks = []
    robot = describe(scenario.plant.robot)
    try:
        # The model as loaded, before the controller's checks: which body floats.
        bare = MultibodyPlant(0.0)
        models.add_robot(bare, robot)
        bare.Finalize()
        floating = [bare.get_body(BodyIndex(i)) for i in range(1, bare.num_bodies())
                    if bare.get_body(BodyIndex(i)).is_floating_base_body()]
        if robot.floating and not any(welded_root(bare, bare.GetBodyByName(robot.base_body)).index() == body.index()
                                      for body in floating):
            names = ", ".join(f"'{body.name()}'" for body in floating) or "none"
            return [Check("load", "FAIL", f"base_body '{robot.base_body}' is not the model's floating base (the "
                          f"model's floating base is {names}), nor welded to it: set base_body to it")], False
        plant = make_model_plant(robot)
    except (DescriptionError, ValueError, RuntimeError) as e:
        return [Check("load", "FAIL", f"{e}; fix the description (docs/adding_a_robot.md)")], False
    context = plant.CreateDefaultContext()
    mass = plant.CalcTotalMass(context)
    if not robot.floating:
        return [Check("load", "FAIL", f"{robot.name} is a {robot.kind} robot: the check is for humanoids")], False
    checks.append(Check("load", "PASS", f"{robot.name}: {mass:.2f} kg, {len(robot.joint_names)} leg joints, "
                        f"floating base {robot.base_body}"))

    checks.append(sole_frames_on_feet(plant, robot))
    try:
        q0 = initial_positions(plant, scenario.plant, robot.joint_names)
    except DescriptionError as e:  # the loader's own check of the pose (afc_drake.robot.standing)
        checks.append(Check("standing pose", "FAIL", f"{e}; check feet.<side>.frame and standing:"))
        return checks, False
    plant.SetPositions(context, q0)
    soles = [plant.GetFrameByName(f).CalcPoseInWorld(context) for f in robot.sole_frames]
    heights = [X.translation()[2] for X in soles]
    tilts = [float(np.arccos(np.clip(X.rotation().matrix()[2, 2], -1.0, 1.0))) for X in soles]
    flat = max(map(abs, heights)) <= SOLE_HEIGHT_TOLERANCE_M and max(tilts) <= SOLE_TILT_MAX_RAD
    detail = (f"sole heights {heights[0] * 1e3:+.2f} / {heights[1] * 1e3:+.2f} mm, tilts "
              f"{np.degrees(tilts[0]):.2f} / {np.degrees(tilts[1]):.2f} deg")
    checks.append(Check("standing pose", "PASS" if flat else "FAIL", detail if flat else
                        f"{detail}: the soles are not flat on the ground; check feet.<side>.frame (its z "
                        "must be the sole's normal, its origin on the sole) and the standing posture"))

    com = plant.CalcCenterOfMassPositionInWorld(context)
    inside = support_margin_m(sole_corners_in_world(plant, context, robot)[:, 0:2], com[0:2])
    checks.append(Check("support", "PASS" if inside > 0.0 else "FAIL",
                        f"CoM {inside * 1e3:.1f} mm inside the support polygon, {com[2]:.3f} m high" if inside > 0.0
                        else f"CoM {-inside * 1e3:.1f} mm outside the support polygon: change the standing posture "
                             "(the description's standing:, or plant.initial) or the sole rectangles (feet.<side>.x_m, y_m)"))

    # Holding torques: 0 = -tau_g + S^T tau + J_c^T F at rest, F of Eq. (7) for the weight.
    tau_g = plant.CalcGravityGeneralizedForces(context)
    J_c = np.vstack([np.vstack([
        plant.CalcJacobianTranslationalVelocity(context, JacobianWrtVariable.kV, plant.GetFrameByName(f),
                                                np.zeros(3), plant.world_frame(), plant.world_frame()),
        plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, plant.GetFrameByName(f),
                                          np.zeros(3), plant.world_frame(), plant.world_frame())[0:3]])
        for f in robot.sole_frames])
    X = wrench_map(np.array([s.translation() for s in soles]), com)
    weight = mass * -plant.gravity_field().gravity_vector()[2]
    F = distribute_pseudoinverse(X, np.array([0.0, 0.0, weight, 0.0, 0.0, 0.0]))
    v_index = models.joint_velocity_indices(plant, robot.joint_names)
    tau = (-tau_g - J_c.T @ F)[v_index]
    limits = models.effort_limits(plant, robot.joint_names)
    fraction = np.abs(tau) / limits
    worst = int(np.argmax(fraction))
    ok = fraction[worst] <= MAX_STANDING_TORQUE_FRACTION
    detail = f"largest {fraction[worst]:.2f} of the limit ({robot.joint_names[worst]}: {tau[worst]:+.1f} of {limits[worst]:.1f} N m)"
    checks.append(Check("standing torques", "PASS" if ok else "FAIL", detail if ok else
                        f"{detail}: more than {MAX_STANDING_TORQUE_FRACTION:.0%}; bend the legs less (standing:) "
                        "or check drives.<joint>.effort_limit_nm"))

    facts = robot_facts(robot)  # the model loads: its facts give the gains and the loops' inertias
    scenario = resolve_gains(scenario, facts)
    checks.append(gains_used(scenario))
    checks.append(loop_margins(scenario, plant, context, facts))
    return checks, all(c.status == "PASS" for c in checks)


def gains_used(scenario) -> Check:
    """The gains the controller derives from the description (docs/equations.md, (G1)-(G5)),
    or takes from the scenario where it sets them."""
    g, k = scenario.controller.centroidal, scenario.controller.compensator_gains
    return Check("gains", "PASS", f"CoM {g.kp_com_n_per_m:.0f} N/m, {g.kd_com_ns_per_m:.0f} N s/m; orientation "
                 f"{g.kp_orientation_nm_per_rad:.0f} N m/rad, {g.kd_orientation_nms_per_rad:.0f} N m s/rad; "
                 f"theta_c max {k.theta_c_max_nm:.1f} N m, theta_s max {k.theta_s_max:.1f} N m s/rad, "
                 f"gamma_c {k.gamma_c:.0f}, gamma_s {k.gamma_s:.0f}")


def loop_margins(scenario, plant, context, facts) -> Check:
    """Check 5: the sampled loops' spectral radii at ``controller.rate_hz``."""
    c = scenario.controller
    period, delay = 1.0 / c.rate_hz, scenario.plant.time_step_s
    # The orientation gains act about every axis: the smallest principal centroidal moment (yaw's,
    # on a humanoid) closes the fastest loop.
    smallest = float(np.min(np.linalg.eigvalsh(np.asarray(facts.centroidal_inertia_kgm2))))
    # A joint of a standing robot moves the body through its soles: its inertia is the inverse
    # of its mobility with both soles fixed (`task_sliding.joint_mobility`); the lightest decides.
    kin = compute_task_kinematics(plant, context, np.concatenate([plant.GetPositions(context),
                                                                  np.zeros(plant.num_velocities())]),
                                  describe(scenario.plant.robot))
    joint_inertia = float(1.0 / np.max(joint_mobility(kin.M, kin.J_c, kin.load_share)))
    g, sw = c.centroidal, c.walking.swing_foot
    loops = [
        ("CoM", g.kp_com_n_per_m, g.kd_com_ns_per_m, facts.mass_kg),
        ("orientation", g.kp_orientation_nm_per_rad, g.kd_orientation_nms_per_rad, smallest),
        ("swing foot", sw.kp_position_per_s2, sw.kd_velocity_per_s, 1.0),
        ("swing impedance", sw.rotational_stiffness_nm_per_rad, sw.rotational_damping_nms_per_rad,
         facts.swing_sole_inertia_kgm2),
        ("joint hold", c.joint_pd.kp_nm_per_rad, c.joint_pd.kd_nms_per_rad, joint_inertia),
    ]
    radii = {name: sampled_pd_spectral_radius(kp, kd, inertia_, period, delay) for name, kp, kd, inertia_ in loops}
    text = ", ".join(f"{name} {r:.3f}" for name, r in radii.items())
    unstable = [name for name, r in radii.items() if r >= 1.0]
    if not unstable:
        return Check("loop margins", "PASS", f"spectral radii at {c.rate_hz:g} Hz (< 1 stable): {text}")
    return Check("loop margins", "FAIL", f"spectral radii at {c.rate_hz:g} Hz: {text}; {', '.join(unstable)} "
                 "cannot be closed at this rate: lower its gains (controller.centroidal, "
                 "controller.walking.swing_foot, controller.joint_pd) or raise controller.rate_hz")


def stand(scenario_file, description: str, texts: list[str], name: str, overrides: str) -> Check:
    """A 2 s stand of the scenario with ``overrides``; PASS if the robot does not fall."""
    from afc_drake.analysis import metrics  # noqa: PLC0415
    from afc_drake.simulation import simulate  # noqa: PLC0415

    scenario = load_scenario(scenario_file, [f"{{duration: {STAND_DURATION_S}, plant: {{robot: '{description}'}}}}",
                                             *texts, overrides])
    log, wall, _, station, _ = simulate(scenario, progress=False)
    m = metrics.compute(scenario, log, wall, station)
    if "error" in log:
        return Check(name, "FAIL", f"the simulation stopped: {log['error']}")
    if m["fell"]:
        return Check(name, "FAIL", f"fell (pelvis tilt up to {m['base_tilt_max_rad']:.2f} rad): check the "
                     "loop margins above, the standing torques and the IMU frame (imu_frame)")
    return Check(name, "PASS", f"stood {STAND_DURATION_S:g} s, pelvis tilt at most {m['base_tilt_max_rad']:.3f} rad, "
                 f"feet slipped {m['foot_slip_max_m'] * 1e3:.1f} mm")


def run_checks(description: str, texts: list[str], *, static_only: bool = False) -> list[Check]:
    scenario_file = resources.scenario_path("squat")
    standing = "{controller: {reference: {cycles: 0}}}"
    scenario = load_scenario(scenario_file, [f"{{plant: {{robot: '{description}'}}}}", *texts, standing])
    checks, fit = static_checks(scenario)
    sims = (("frictionless stand", "{plant: {friction_scale: 0.0}, controller: {state_source: ground_truth, "
             "compensator: none, reference: {cycles: 0}}}"),
            ("full-stack stand", standing))
    for name, overrides in sims:
        if static_only:
            checks.append(Check(name, "SKIP", "--static-only"))
        elif not fit:
            checks.append(Check(name, "SKIP", "an earlier check failed"))
        else:
            checks.append(stand(scenario_file, description, texts, name, overrides))
    return checks


def check_main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="afc-check-robot", description=__doc__.splitlines()[0])
    parser.add_argument("description", help="a robot.yaml, or the name of a shipped robot")
    parser.add_argument("--scenario-text", action="append", default=[],
                        help="YAML merged over the check's scenario (repeatable), e.g. controller gains")
    parser.add_argument("--static-only", action="store_true", help="checks 1-5 only, no simulation")
    args = parser.parse_args(argv)
    configure_logging()
    try:
        describe(args.description)
        checks = run_checks(args.description, args.scenario_text, static_only=args.static_only)
    except (DescriptionError, ScenarioError) as e:
        fail(str(e), EXIT_USAGE)
    for check in checks:
        print(check.line())
    failed = [c.name for c in checks if c.status == "FAIL"]
    passed = sum(c.status == "PASS" for c in checks)
    skipped = sum(c.status == "SKIP" for c in checks)
    print(f"FAILED: {', '.join(failed)}" if failed else
          f"{passed} of {len(checks)} checks passed" + (f", {skipped} skipped" if skipped else ""))
    return EXIT_FAILED if failed else EXIT_OK


if __name__ == "__main__":
    sys.exit(check_main())
