"""The humanoid's standing pose, from its description's ``standing`` (`PostureDescription`).

Three forms give the generalized positions ``q`` of the robot standing on flat ground, the soles
at z = 0 and their frames' midpoint at the world origin (x, y):

- a bend (`bend_positions`): hip pitch, knee and ankle pitch of both legs set (the ankle
  ``-(hip + knee)`` by default, the level sole of parallel pitch axes), the base at its default
  orientation, lifted onto the soles;
- per-joint angles (`joint_positions`): the base at its default orientation, lifted onto the soles;
- inverse kinematics (`solve_standing`): both soles flat and level, turned as with straight legs
  (`sole_heading`), side by side at the stance width of the start pose, the CoM over the centre
  of the two sole rectangles at ``com_height_m`` above them, the base at its default orientation
  (the one the balance controller holds): 18 equations in the 6 base and 12 leg velocities,
  solved by damped Gauss-Newton on the model's Jacobians.

`check_standing` verifies a pose: soles level on the ground, CoM inside their support polygon.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable

from afc_drake.numerics.planar import convex_hull, distance_beyond_edges
from afc_drake.robot.description import SIDES, DescriptionError, RobotDescription

#: A sole counts as level within this tilt, rad, and on the ground within this height, m.
LEVEL_TOLERANCE_RAD = 1e-3
GROUND_TOLERANCE_M = 1e-4
#: The IK stops when every residual (rad, m) is below this.
IK_TOLERANCE = 1e-10
IK_MAX_ITERATIONS = 100
#: Where the IK's knees start, rad: bent this much toward the larger side of their range (which
#: picks the bending direction) unless ``standing.joint_positions_rad`` gives them.
KNEE_START_RAD = 0.5


def _where(d: RobotDescription) -> str:
    return d.source or d.name


def _set_joints(plant: MultibodyPlant, q: np.ndarray, angles: dict) -> None:
    for name, value in angles.items():
        q[plant.GetJointByName(name).position_start()] = value


def _place_on_soles(plant: MultibodyPlant, context, d: RobotDescription, q: np.ndarray, R_WB) -> np.ndarray:
    """``q`` with the base at ``R_WB`` (None: as in ``q``) and moved so that the soles' lowest
    origin is at z = 0 and their midpoint at x = y = 0."""
    base = plant.GetBodyByName(d.base_body)
    plant.SetPositions(context, q)
    if R_WB is not None:
        plant.SetFreeBodyPose(context, base, RigidTransform(R_WB, np.zeros(3)))
    soles = [plant.GetFrameByName(f).CalcPoseInWorld(context).translation() for f in d.sole_frames]
    shift = 0.5 * (soles[0] + soles[1])
    shift[2] = min(s[2] for s in soles)
    X_WB = plant.EvalBodyPoseInWorld(context, base)
    plant.SetFreeBodyPose(context, base, RigidTransform(X_WB.rotation(), X_WB.translation() - shift))
    return plant.GetPositions(context).copy()


def bend_positions(plant: MultibodyPlant, context, d: RobotDescription, hip: float, knee: float,
                   ankle: float | None = None) -> np.ndarray:
    """The bend form (module docstring): ``ankle`` None is ``-(hip + knee)``."""
    ankle = -(hip + knee) if ankle is None else ankle
    q = plant.GetDefaultPositions().copy()
    for side in SIDES:
        for role, value in (("hip_pitch", hip), ("knee", knee), ("ankle_pitch", ankle)):
            q[plant.GetJointByName(d.leg_joint(side, role)).position_start()] = value
    plant.SetPositions(context, q)
    soles = [plant.GetFrameByName(f).CalcPoseInWorld(context).translation() for f in d.sole_frames]
    mid = 0.5 * (soles[0] + soles[1])
    base = plant.GetBodyByName(d.base_body)
    X_WB = plant.EvalBodyPoseInWorld(context, base)
    p = X_WB.translation() - mid
    plant.SetFreeBodyPose(context, base, RigidTransform(X_WB.rotation(), p))
    return plant.GetPositions(context).copy()


def sole_heading(plant: MultibodyPlant, context, d: RobotDescription) -> RotationMatrix:
    """The soles' level orientation in the world with the base at its default orientation (the
    one the balance controller holds): the yaw about z of the left sole in the base frame when
    every controlled joint is at 0 (a URDF's straight-legged pose)."""
    q = plant.GetDefaultPositions().copy()
    _set_joints(plant, q, {name: 0.0 for name in d.joint_names})
    plant.SetPositions(context, q)
    base = plant.GetBodyByName(d.base_body)
    R_BS = plant.GetFrameByName(d.sole_frames[0]).CalcPose(context, base.body_frame()).rotation().matrix()
    return RotationMatrix.MakeZRotation(float(np.arctan2(R_BS[1, 0], R_BS[0, 0])))


def joint_positions(plant: MultibodyPlant, context, d: RobotDescription, angles: dict) -> np.ndarray:
    """The per-joint form (module docstring): ``angles`` by joint name, others at 0."""
    q = plant.GetDefaultPositions().copy()
    _set_joints(plant, q, {name: 0.0 for name in d.joint_names})
    _set_joints(plant, q, angles)
    return _place_on_soles(plant, context, d, q, None)


def _start_angles(plant: MultibodyPlant, d: RobotDescription) -> dict:
    angles = {name: 0.0 for name in d.joint_names}
    for side in SIDES:
        knee = plant.GetJointByName(d.leg_joint(side, "knee"))
        lower, upper = knee.position_lower_limits()[0], knee.position_upper_limits()[0]
        toward = 1.0 if abs(upper) >= abs(lower) else -1.0
        angles[knee.name()] = float(np.clip(toward * KNEE_START_RAD, lower, upper))
    angles.update(d.standing.joint_positions_rad)
    return angles


def _rotation_error(R, R_target) -> np.ndarray:
    """Angle times axis (world) of ``R R_target^T``: its rate is the frame's angular velocity."""
    aa = AngleAxis((R @ R_target.inverse()).matrix())
    return aa.angle() * aa.axis()


def solve_standing(plant: MultibodyPlant, context, d: RobotDescription) -> np.ndarray:
    """The inverse-kinematics form (module docstring) at ``standing.com_height_m``. Raises
    DescriptionError naming the key when it does not converge or leaves a joint's range."""
    key, height = d.standing.key, d.standing.com_height_m
    R_WS = sole_heading(plant, context, d)
    q = joint_positions(plant, context, d, _start_angles(plant, d))
    plant.SetPositions(context, q)
    R_WB = plant.EvalBodyPoseInWorld(context, plant.GetBodyByName(d.base_body)).rotation()
    soles = [plant.GetFrameByName(f) for f in d.sole_frames]
    # Side by side at the start pose's stance width, across the soles' heading.
    lateral = R_WS.matrix()[:, 1]
    y = [float(lateral @ frame.CalcPoseInWorld(context).translation()) for frame in soles]
    half_width = 0.5 * (y[0] - y[1])
    sole_targets = [half_width * lateral, -half_width * lateral]
    centres = [p + R_WS.multiply([0.5 * (r[0] + r[1]), 0.5 * (r[2] + r[3]), 0.0])
               for p, r in zip(sole_targets, d.sole_rectangles_m)]
    com_target = 0.5 * (centres[0] + centres[1]) + [0.0, 0.0, height]
    base = plant.GetBodyByName(d.base_body)
    world = plant.world_frame()
    start = base.floating_positions_start()
    residual = np.inf
    for _ in range(IK_MAX_ITERATIONS):
        plant.SetPositions(context, q)
        r, J = [], []
        for frame, target in zip(soles, sole_targets):
            X = frame.CalcPoseInWorld(context)
            r += [_rotation_error(X.rotation(), R_WS), X.translation() - target]
            J.append(plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, frame, np.zeros(3), world, world))
        r.append(plant.CalcCenterOfMassPositionInWorld(context) - com_target)
        J.append(plant.CalcJacobianCenterOfMassTranslationalVelocity(context, JacobianWrtVariable.kV, world, world))
        r.append(_rotation_error(plant.EvalBodyPoseInWorld(context, base).rotation(), R_WB))
        J.append(plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, base.body_frame(), np.zeros(3),
                                                   world, world)[0:3])
        r, J = np.concatenate(r), np.vstack(J)
        residual = float(np.max(np.abs(r)))
        if residual < IK_TOLERANCE:
            break
        dv = -np.linalg.solve(J.T @ J + 1e-9 * np.eye(J.shape[1]), J.T @ r)
        q = q + plant.MapVelocityToQDot(context, dv)
        q[start:start + 4] /= np.linalg.norm(q[start:start + 4])
    if not residual < 1e-8:
        plant.SetPositions(context, q)
        reached = plant.CalcCenterOfMassPositionInWorld(context)[2]
        raise DescriptionError(f"{_where(d)}: {key}: no standing pose with level soles puts the CoM "
                               f"{height} m above them (the solver stopped at {reached:.4f} m); the legs "
                               "cannot reach it (lower it, or start elsewhere: standing.joint_positions_rad)")
    for name in d.joint_names:
        joint = plant.GetJointByName(name)
        value = q[joint.position_start()]
        lower, upper = joint.position_lower_limits()[0], joint.position_upper_limits()[0]
        if not lower - 1e-9 <= value <= upper + 1e-9:
            raise DescriptionError(f"{_where(d)}: {key}: the standing pose needs {name} at {value:.4f} rad, outside "
                                   f"its range [{lower}, {upper}]; change the height or the start "
                                   "(standing.joint_positions_rad)")
    plant.SetPositions(context, q)
    return q


def support_margin_m(points_xy: np.ndarray, point_xy) -> float:
    """Signed distance of ``point_xy`` inside the convex hull of ``points_xy`` (< 0: outside), m."""
    return -distance_beyond_edges(point_xy, convex_hull(points_xy))


def sole_corners_in_world(plant: MultibodyPlant, context, d: RobotDescription) -> np.ndarray:
    """(8, 3): the corners of both sole rectangles in the world, at the pose in ``context``."""
    return np.vstack([plant.GetFrameByName(f).CalcPoseInWorld(context).multiply(d.sole_corners(side).T).T
                      for side, f in zip(SIDES, d.sole_frames)])


def check_standing(plant: MultibodyPlant, d: RobotDescription, q: np.ndarray, key: str | None = None) -> None:
    """Raises DescriptionError naming ``key`` (default: the key of the description's posture)
    unless at ``q`` both soles are level at z = 0 and the CoM is inside their support polygon."""
    key = key or d.standing.key
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    for side, f in zip(SIDES, d.sole_frames):
        X = plant.GetFrameByName(f).CalcPoseInWorld(context)
        tilt = float(np.arccos(np.clip(X.rotation().matrix()[2, 2], -1.0, 1.0)))
        if tilt > LEVEL_TOLERANCE_RAD:
            raise DescriptionError(f"{_where(d)}: {key}: the {side} sole ({f}) is tilted {tilt:.4f} rad in the "
                                   "standing pose; the soles must be flat on the ground")
        if abs(X.translation()[2]) > GROUND_TOLERANCE_M:
            raise DescriptionError(f"{_where(d)}: {key}: the {side} sole ({f}) is {X.translation()[2]:.4f} m above "
                                   "the ground in the standing pose; both soles must be on it")
    com = plant.CalcCenterOfMassPositionInWorld(context)
    margin = support_margin_m(sole_corners_in_world(plant, context, d)[:, :2], com[:2])
    if not margin > 0.0:
        raise DescriptionError(f"{_where(d)}: {key}: the standing pose puts the CoM at x, y = {com[0]:.4f}, "
                               f"{com[1]:.4f} m, {-margin:.4f} m outside the soles' support polygon")
