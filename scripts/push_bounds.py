"""Idealised bounds on the pelvis pushes a humanoid can catch: standing, side step, cross-over step.

Before tuning a controller for a push target, this says whether any controller could meet it on
the robot's model, with the simplest physics that bounds it: the linear inverted pendulum (LIPM)
at the standing CoM height z0 (omega = sqrt(g / z0)), mass m, a push of impulse J over tau
seconds (force F = J / tau on the CoM). Lateral pushes go to the right (-y): the right sole is the
loaded one, and its outer edge the furthest the CoP can go. Every bound is optimistic (the CoP
jumps to the edge when the push starts and stays there; no tilt of the base, no friction, no
torque limit), so a controller that misses one of these misses physics, not tuning:

1. Standing, no step, (B1) of docs/equations.md: the largest impulse after which the DCM
   xi = c + cdot / omega is still inside the edge the CoP stands at from the push's start
   (`standing_bound_ns`).
2. Side step with the loaded foot. It can lift only once the CoP is under the other foot (its
   inner edge, the nearest point to the DCM); the DCM runs away from that point meanwhile, and
   the new sole's outer edge must reach xi at its touch-down T.
3. Cross-over step with the unloaded foot. The CoP stays at the loaded sole's outer edge; the
   crossing sole lands in front of or behind the stance sole (the legs must pass each other) and
   far enough outboard that the DCM at its touch-down T is inside the convex hull of the two
   soles (with the crossing sole behind, that hull's outer edge runs diagonally from its front
   corner to the stance sole's, so the step must go further out than the DCM itself).

Whether the crossing sole can get there is kinematics (joint limits, the legs not through each
other) and speed (joint velocity limits), by inverse kinematics on the robot's model: the stance
sole flat where it stands, the crossing sole flat on the floor (any heading), the base within
``--max-base-rotation`` of upright, the CoM over the stance sole's outer half, no lower than 0.8 z0,
and capsules of ``--leg-radius`` about every thigh and shank and a box of each sole's rectangle
kept ``--clearance`` apart (the model files have no collision geometry of the legs; these are
ours and the radius is a guess: REEM-C's thighs are about 0.1 m across). The least time to the
landing pose is the slowest joint's quintic rest-to-rest move, ``1.875 |dq| / v_max`` (a lower
bound: the swing path around the stance leg is longer), after ``--lift-delay`` from the push's
start. Torque limits are not checked, and they bind (docs/results.md: the cross-over prototype on
the full stack).

Usage: ``python scripts/push_bounds.py [--robot reemc_c] [--impulse 60] [--duration 0.1]
[--leg-radius 0.05]``; prints the bounds and the cross-over table (m, s, N s).
"""

import argparse
import math

import numpy as np
from pydrake.geometry import (
    Box,
    Capsule,
    CollisionFilterDeclaration,
    GeometrySet,
    ProximityProperties,
    Role,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import ComPositionConstraint, InverseKinematics
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.solvers import Solve
from pydrake.systems.framework import DiagramBuilder

from afc_drake.locomotion.footsteps import sole_pose_xyz_yaw
from afc_drake.locomotion.recovery_steps import sole_corners_xy
from afc_drake.numerics.planar import convex_hull, distance_beyond_edges, planar_rotation
from afc_drake.robot.description import describe
from afc_drake.robot.models import add_robot, standing_positions

GRAVITY = 9.81


# ------------------------------------------------------------------------------------------
# The LIPM, along one horizontal axis (the push's), CoM relative to its start.


def standing_bound_ns(edge_m: float, mass_kg: float, omega: float, duration_s: float) -> float:
    """(B1): the largest impulse (N s) after which the DCM is still inside an edge ``edge_m`` from
    the CoM, the CoP at that edge from the push's start."""
    grow = math.exp(omega * duration_s)
    return edge_m * mass_kg * omega ** 2 * duration_s * grow / (grow - 1.0)


def dcm_after(t_s: float, cop_m: float, force_n: float, duration_s: float, mass_kg: float, omega: float) -> float:
    """The DCM at ``t_s`` (m; the CoM at 0 and at rest at t = 0), the CoP at ``cop_m`` throughout
    and ``force_n`` on the CoM over [0, ``duration_s``]: xi' = omega (xi - p) + f / (m omega)."""
    rest = cop_m - force_n / (mass_kg * omega ** 2)  # the DCM's equilibrium while pushed
    xi = rest + (0.0 - rest) * math.exp(omega * min(t_s, duration_s))
    return cop_m + (xi - cop_m) * math.exp(omega * max(t_s - duration_s, 0.0))


def least_outboard_m(dcm_xy, stance_xyz_yaw, stance_rectangle, crossing_rectangle, ahead_m: float,
                     most_m: float = 1.0, resolution_m: float = 0.001) -> float:
    """The least distance (m) a crossing sole ``ahead_m`` in front of a right stance sole must land
    to its right (stance frame) for ``dcm_xy`` to be inside the convex hull of the two soles; NaN
    if not within ``most_m``."""
    stance = np.asarray(stance_xyz_yaw, float)
    stance_corners = sole_corners_xy(stance, stance_rectangle)
    rotation = planar_rotation(stance[3])
    for outboard in np.arange(-0.5, most_m + 1e-12, resolution_m):
        crossing = np.r_[stance[:2] + rotation @ [ahead_m, -outboard], stance[2], stance[3]]
        hull = convex_hull(np.vstack([stance_corners, sole_corners_xy(crossing, crossing_rectangle)]))
        if distance_beyond_edges(dcm_xy, hull) <= 0.0:
            return float(outboard)
    return math.nan


# ------------------------------------------------------------------------------------------
# The robot: a plant with our leg capsules, for IK.


class Legs:
    """The robot standing (``q0``), with capsules about its thighs and shanks and boxes on its soles."""

    def __init__(self, robot: str, leg_radius_m: float):
        self.d = describe(robot)
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        add_robot(plant, self.d)
        ours = {"left": [], "right": []}
        for side in ours:
            chain = [plant.GetJointByName(self.d.leg_joint(side, r)) for r in ("hip_pitch", "knee", "ankle_pitch")]
            for upper, lower in zip(chain, chain[1:]):
                end = lower.frame_on_parent().GetFixedPoseInBodyFrame().translation()
                length = float(np.linalg.norm(end))
                axis = end / length
                R = RotationMatrix.MakeFromOneVector(axis, 2)
                ours[side].append(plant.RegisterCollisionGeometry(
                    lower.parent_body(), RigidTransform(R, 0.5 * end),
                    Capsule(leg_radius_m, max(length - 2 * leg_radius_m, 1e-3)), f"{side}_leg_{upper.name()}",
                    ProximityProperties()))
            sole = plant.GetFrameByName(self.d.sole_frames[0 if side == "left" else 1])
            x0, x1, y0, y1 = self.d.sole_rectangle_m(side)
            height = 0.06
            X_BS = sole.GetFixedPoseInBodyFrame()
            ours[side].append(plant.RegisterCollisionGeometry(
                sole.body(), X_BS @ RigidTransform([0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * height]),
                Box(x1 - x0, y1 - y0, height), f"{side}_sole_box", ProximityProperties()))
        plant.Finalize()
        self.diagram = builder.Build()
        self.root = self.diagram.CreateDefaultContext()
        self.plant = plant
        self.context = plant.GetMyMutableContextFromRoot(self.root)
        inspector = scene_graph.model_inspector()
        mine = [g for side in ours.values() for g in side]
        others = [g for g in inspector.GetAllGeometryIds(Role.kProximity) if g not in mine]
        manager = scene_graph.collision_filter_manager(scene_graph.GetMyMutableContextFromRoot(self.root))
        for side in ours.values():
            manager.Apply(CollisionFilterDeclaration().ExcludeWithin(GeometrySet(side)))
        if others:
            manager.Apply(CollisionFilterDeclaration().ExcludeWithin(GeometrySet(others))
                          .ExcludeBetween(GeometrySet(others), GeometrySet(mine)))
        self.q0 = standing_positions(plant, self.context, self.d)
        plant.SetPositions(self.context, self.q0)
        self.mass_kg = plant.CalcTotalMass(self.context)
        self.com0 = plant.CalcCenterOfMassPositionInWorld(self.context)
        self.base_rotation = plant.EvalBodyPoseInWorld(self.context, plant.GetBodyByName(self.d.base_body)).rotation()
        self.soles = [plant.GetFrameByName(f) for f in self.d.sole_frames]
        self.sole_pose = [f.CalcPoseInWorld(self.context) for f in self.soles]
        self.joints = [plant.GetJointByName(n) for n in self.d.joint_names]
        self.v_max = np.array([j.velocity_upper_limits()[0] for j in self.joints])

    def landing_pose(self, x_m: float, outboard_m: float, *, clearance_m: float, max_base_rotation_rad: float):
        """Generalized positions with the left sole (crossing) flat on the floor ``x_m`` ahead of
        and ``outboard_m`` to the right of the right sole (stance, where it stands), or None."""
        plant, W = self.plant, self.plant.world_frame()
        left, right = self.soles
        stance = self.sole_pose[1]
        target = stance.translation() + stance.rotation() @ np.array([x_m, -outboard_m, 0.0])
        x0, x1, y0, y1 = self.d.sole_rectangle_m("right")
        ik = InverseKinematics(plant, self.context, with_joint_limits=True)
        ik.AddPositionConstraint(right, np.zeros(3), W, stance.translation(), stance.translation())
        ik.AddOrientationConstraint(right, RotationMatrix(), W, stance.rotation(), 0.0)
        ik.AddPositionConstraint(left, np.zeros(3), W, target, target)
        ik.AddAngleBetweenVectorsConstraint(left, [0, 0, 1], W, stance.rotation().col(2), 0.0, 0.0)
        base = plant.GetBodyByName(self.d.base_body).body_frame()
        ik.AddOrientationConstraint(base, RotationMatrix(), W, self.base_rotation, max_base_rotation_rad)
        prog = ik.get_mutable_prog()
        com = prog.NewContinuousVariables(3, "com")
        prog.AddConstraint(ComPositionConstraint(plant, None, W, self.context), np.r_[ik.q(), com])
        p = stance.translation()
        prog.AddBoundingBoxConstraint([p[0] + x0, p[1] + y0, 0.8 * self.com0[2]],
                                      [p[0] + x1, p[1] + 0.5 * (y0 + y1), 1.2 * self.com0[2]], com)
        if clearance_m is not None:
            ik.AddMinimumDistanceLowerBoundConstraint(clearance_m, 0.05)
        prog.AddQuadraticErrorCost(0.01 * np.eye(len(self.q0)), self.q0, ik.q())
        rng = np.random.default_rng(0)
        start = self.q0.copy()
        for attempt in range(6):
            guess = start if attempt == 0 else start + np.r_[np.zeros(7), rng.normal(0.0, 0.3, len(start) - 7)]
            result = Solve(prog, np.r_[guess, self.com0])
            if result.is_success():
                return result.GetSolution(ik.q())
        return None

    def leg_distance_m(self, q) -> float:
        """The least distance between the two legs' capsules and sole boxes at ``q``, m (< 0: through
        each other)."""
        self.plant.SetPositions(self.context, q)
        query = self.plant.get_geometry_query_input_port().Eval(self.context)
        return min(pair.distance for pair in query.ComputeSignedDistancePairwiseClosestPoints(1.0))

    def quintic_time_s(self, q) -> tuple[float, str]:
        """The slowest joint's least rest-to-rest quintic time from standing to ``q``, s."""
        times = [1.875 * abs(q[j.position_start()] - self.q0[j.position_start()]) / v
                 for j, v in zip(self.joints, self.v_max)]
        k = int(np.argmax(times))
        return times[k], self.joints[k].name()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="reemc_c")
    parser.add_argument("--impulse", type=float, default=60.0, help="lateral impulse for the step tables, N s")
    parser.add_argument("--duration", type=float, default=0.1, help="push duration, s")
    parser.add_argument("--leg-radius", type=float, default=0.05, help="capsule radius of thighs and shanks, m")
    parser.add_argument("--clearance", type=float, default=0.005, help="least distance between the legs, m")
    parser.add_argument("--max-base-rotation", type=float, default=0.15, help="base's rotation from upright, rad")
    parser.add_argument("--lift-delay", type=float, default=0.05, help="push start to the crossing foot's lift, s")
    args = parser.parse_args()

    legs = Legs(args.robot, args.leg_radius)
    d, m, com = legs.d, legs.mass_kg, legs.com0
    z0 = com[2] - 0.5 * (legs.sole_pose[0].translation()[2] + legs.sole_pose[1].translation()[2])
    omega = math.sqrt(GRAVITY / z0)
    left, right = (p.translation() for p in legs.sole_pose)
    lx0, lx1, ly0, ly1 = d.sole_rectangle_m("left")
    rx0, rx1, ry0, ry1 = d.sole_rectangle_m("right")
    outer_right = right[1] + ry0 - com[1]  # < 0, m from the CoM
    toe = max(left[0] + lx1, right[0] + rx1) - com[0]
    print(f"{d.name}: m = {m:.1f} kg, z0 = {z0:.3f} m, omega = {omega:.2f} 1/s, push {args.duration} s")
    print(f"(B1) standing, CoP at the edge: lateral {standing_bound_ns(-outer_right, m, omega, args.duration):.1f} N s "
          f"(edge {-outer_right:.3f} m), forward {standing_bound_ns(toe, m, omega, args.duration):.1f} N s "
          f"(toe {toe:.3f} m)")

    force = -args.impulse / args.duration
    times = [0.25, 0.3, 0.35, 0.4, 0.45, 0.5]
    inner_left = left[1] + ly0 - com[1]
    print(f"\n{args.impulse:g} N s to the right. (2) side step with the loaded (right) foot, CoP at the left "
          "sole's inner edge: the right sole's centre must land this far right of the left sole's:")
    print("  " + ", ".join(f"T {t:.2f} s: {left[1] - (com[1] + dcm_after(t, inner_left, force, args.duration, m, omega) - ry0):.2f} m"
                           for t in times))
    offsets = [-0.35, -0.3, -0.25, -0.2, 0.2, 0.25, 0.3, 0.35]
    stance_pose = sole_pose_xyz_yaw(legs.sole_pose[1], 0.0)
    dcm = {t: np.array([com[0], com[1] + dcm_after(t, outer_right, force, args.duration, m, omega)]) for t in times}
    need = {(x, t): least_outboard_m(dcm[t], stance_pose, d.sole_rectangle_m("right"), d.sole_rectangle_m("left"), x)
            for x in offsets for t in times}
    print("(3) cross-over with the unloaded (left) foot, CoP at the right sole's outer edge: the DCM at the touch-down "
          "T, and how far right of the right sole's centre the left sole's must land for the DCM to be inside the "
          "two soles' hull, per how far ahead it lands:")
    for t in times:
        print(f"  T {t:.2f} s: DCM y {dcm[t][1]:+.3f} m; " + ", ".join(f"{x:+.2f} ahead: {need[x, t]:+.3f} m" for x in offsets))

    print(f"\nReach of the crossing (left) sole, right of the right sole (legs {args.leg_radius} m capsules, "
          f"{args.clearance} m apart, base within {args.max_base_rotation} rad of upright):")
    for x in offsets:
        feasible = [o for o in np.arange(-0.1, 0.401, 0.025)
                    if legs.landing_pose(x, o, clearance_m=args.clearance,
                                         max_base_rotation_rad=args.max_base_rotation) is not None]
        print(f"  sole {x:+.2f} m ahead: " + (f"{min(feasible):+.3f} to {max(feasible):+.3f} m right (scanned -0.1 to "
                                             "+0.4 m by 0.025)" if feasible else "nowhere"), flush=True)

    print(f"\nCross-over landings for {args.impulse:g} N s: the least quintic time to the landing pose from standing "
          f"(+ {args.lift_delay} s lift delay) against the touch-down T it is for:")
    for t in times:
        row = []
        for x in offsets:
            q = None if math.isnan(need[x, t]) else legs.landing_pose(
                x, need[x, t], clearance_m=args.clearance, max_base_rotation_rad=args.max_base_rotation)
            if q is None:
                row.append(f"{x:+.2f}: out of reach")
                continue
            slowest, joint = legs.quintic_time_s(q)
            verdict = "ok" if args.lift_delay + slowest <= t else "too slow"
            row.append(f"{x:+.2f}: {args.lift_delay + slowest:.2f} s {verdict} ({joint.replace('_joint', '')})")
        print(f"  T {t:.2f} s | " + " | ".join(row), flush=True)


if __name__ == "__main__":
    main()
