"""The controller's start-up checks over LCM: before its first command, are the statuses those of
the robot the scenario describes, standing still where it should?

The checks are plain functions (NumPy) that return None or one line naming what is wrong and
where; :class:`StartupModel` holds the facts of the robot's model they compare with (joint limits,
the IMU frame on the base, the soles, the scenario's initial pose), and
:class:`~afc_drake.lcm.bridge.LcmControllerLoop` runs them over the statuses it has before its
first command, raising :class:`StartupRefused` with the first problem (``afc-lcm-controller``
exits with status 2). In order (``docs/protocol.md``, "Start-up checks"):

1. the joint names and their order are the description's (:func:`joint_order_problem`);
2. every joint position is within the model's limits (:func:`joint_limit_problem`);
3. every joint velocity is below ``lcm.startup_joint_velocity_rad_per_s`` (:func:`joint_velocity_problem`);
4. humanoid: the accelerometer's mean is the specific force of a robot at rest, ``+g`` up, in the
   description's IMU frame, within ``lcm.startup_gravity_angle_rad`` and
   ``lcm.startup_gravity_magnitude_fraction`` (:func:`gravity_problem`; the direction expected
   is that of a robot whose soles are level, :func:`expected_specific_force_direction`);
5. balance controller: the measured pose against the scenario's initial pose
   (:func:`largest_pose_offset`, :func:`start_pose_problem`).
"""

from typing import Optional

import numpy as np

from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.lcm.lcmtypes import afc_robot_status_t
from afc_drake.lcm.protocol import status_identity, strict_decode
from afc_drake.numerics.constants import GRAVITY_MPS2
from afc_drake.plant.station import initial_positions
from afc_drake.robot.description import describe

#: The measurement ports of the LCM station the checks read, per status.
STARTUP_SIGNALS = ("joint_position", "joint_velocity", "imu_linear_acceleration")

#: A joint position beyond its limit by no more than this (rad) is within it (encoder noise at a
#: joint that rests on its stop).
JOINT_LIMIT_TOLERANCE_RAD = 0.01


class ControllerRefused(RuntimeError):
    """The controller does not drive this robot: another controller session drives it
    (``afc-lcm-controller`` exits 1), or a start-up check failed (:class:`StartupRefused`)."""


class StartupRefused(ControllerRefused):
    """A start-up check failed before the first command (``afc-lcm-controller`` exits 2)."""


def _vector(v) -> str:
    return "[" + ", ".join(f"{x:+.2f}" for x in np.round(np.asarray(v, float), 2) + 0.0) + "]"  # no -0.00


def joint_order_problem(reported, expected) -> Optional[str]:
    """Why the status's ``joint_names`` (``reported``) are not the description's ``expected``
    ones in its order, or None."""
    reported, expected = tuple(reported), tuple(expected)
    if reported == expected:
        return None
    if sorted(reported) == sorted(expected):
        moved = [f"{name} at position {reported.index(name)} (expected {i})"
                 for i, name in enumerate(expected) if reported[i] != name]
        return (f"joint_names: the status lists the robot's joints in another order: {', '.join(moved)}; "
                f"a driver sends every per-joint array in the description's order")
    unknown = [name for name in reported if name not in expected]
    missing = [name for name in expected if name not in reported]
    return (f"joint_names: the status names {len(reported)} joints, the description {len(expected)}; "
            f"not the robot's: {unknown or 'none'}; missing: {missing or 'none'}")


def joint_limit_problem(joint_names, positions_rad, lower_rad, upper_rad,
                        tolerance_rad: float = JOINT_LIMIT_TOLERANCE_RAD) -> Optional[str]:
    """The joint of the statuses' positions (``positions_rad``: one row per status) furthest
    outside the model's limits (by more than ``tolerance_rad``), or None."""
    q = np.atleast_2d(np.asarray(positions_rad, float))
    beyond = np.maximum(np.asarray(lower_rad) - q, q - np.asarray(upper_rad))
    row, j = np.unravel_index(np.argmax(beyond), beyond.shape)
    if beyond[row, j] <= tolerance_rad:
        return None
    return (f"joint_position_rad: {joint_names[j]} is at {q[row, j]:.3f} rad, outside its limits "
            f"[{lower_rad[j]:.3f}, {upper_rad[j]:.3f}] rad (the model's): the encoder's zero, sign or unit, "
            f"or the joint order")


def joint_velocity_problem(joint_names, velocities_rad_per_s, limit_rad_per_s: float) -> Optional[str]:
    """The joint of the statuses' velocities (one row per status) that moves fastest, if faster
    than ``limit_rad_per_s``, or None."""
    v = np.abs(np.atleast_2d(np.asarray(velocities_rad_per_s, float)))
    row, j = np.unravel_index(np.argmax(v), v.shape)
    if v[row, j] <= limit_rad_per_s:
        return None
    return (f"joint_velocity_rad_per_s: {joint_names[j]} moves at {v[row, j]:.3f} rad/s before the first "
            f"command, more than lcm.startup_joint_velocity_rad_per_s ({limit_rad_per_s:g}): the robot must "
            f"stand still at the start (or its velocities are not in rad/s)")


def expected_specific_force_direction(R_BI, R_BS_list) -> np.ndarray:
    """The unit direction, in the IMU frame I, of the specific force a robot at rest measures
    (gravity's reaction, up) when its soles S are level: the soles' z axes seen from the IMU,
    ``R_BI^T R_BS e_z``, averaged over the soles. ``R_BI``: the IMU frame in the base frame B;
    ``R_BS_list``: each sole frame in B (the model's kinematics at the measured joints)."""
    R_BI = np.asarray(R_BI, float)
    up = sum(R_BI.T @ np.asarray(R_BS, float)[:, 2] for R_BS in R_BS_list)
    return up / np.linalg.norm(up)


def gravity_problem(accel_mean_m_per_s2, expected_direction, imu_frame: str, statuses: int, *,
                    max_angle_rad: float, magnitude_fraction: float, g: float = GRAVITY_MPS2) -> Optional[str]:
    """Why the accelerometer's mean over the first ``statuses`` statuses is not the specific
    force at rest in the IMU frame ``imu_frame`` (direction ``expected_direction``, magnitude
    ``g``), or None: its angle to the expected direction above ``max_angle_rad``, or its
    magnitude off ``g`` by more than ``magnitude_fraction`` of it."""
    f = np.asarray(accel_mean_m_per_s2, float)
    expected = np.asarray(expected_direction, float)
    magnitude = float(np.linalg.norm(f))
    measured = (f"imu_linear_acceleration_m_per_s2: the accelerometer's mean over the first {statuses} "
                f"status(es) is {_vector(f)} m/s^2 in the IMU frame")
    wanted = (f"{_vector(g * expected)} m/s^2, the specific force at rest (gravity's reaction, up) in the "
              f"description's IMU frame {imu_frame!r}")
    if abs(magnitude - g) > magnitude_fraction * g:
        return (f"{measured}, magnitude {magnitude:.2f} m/s^2, expected {wanted}, magnitude g within "
                f"{magnitude_fraction:.0%} (lcm.startup_gravity_magnitude_fraction): the unit (m/s^2, not g), "
                f"a robot not at rest, or no IMU data")
    angle = float(np.arccos(np.clip(f @ expected / magnitude, -1.0, 1.0)))
    if angle > max_angle_rad:
        return (f"{measured}, {angle:.2f} rad from {wanted} (limit lcm.startup_gravity_angle_rad = "
                f"{max_angle_rad:g}): a wrong sign or axis; report the IMU in the axes of {imu_frame!r} "
                f"(docs/protocol.md, \"The IMU frame\")")
    return None


def largest_pose_offset(measured_rad, expected_rad):
    """``(joint index, offset rad)`` of the joint whose measured position is furthest from the
    expected one (``offset = measured - expected``)."""
    offset = np.asarray(measured_rad, float) - np.asarray(expected_rad, float)
    j = int(np.argmax(np.abs(offset)))
    return j, float(offset[j])


def start_pose_problem(joint_names, measured_rad, expected_rad, tolerance_rad: float, why: str) -> Optional[str]:
    """Why a controller that cannot start from the measured pose (``why``) does not start: the
    joint furthest from the scenario's initial pose, if beyond ``tolerance_rad``; or None."""
    j, offset = largest_pose_offset(measured_rad, expected_rad)
    if abs(offset) <= tolerance_rad:
        return None
    return (f"joint_position_rad: {joint_names[j]} is at {measured_rad[j]:.3f} rad, {offset:+.3f} rad from the "
            f"scenario's initial pose (plant.initial: {expected_rad[j]:.3f} rad), beyond "
            f"lcm.start_pose_tolerance_rad ({tolerance_rad:g}), and {why}: put the robot in the initial pose, "
            f"or set plant.initial to where it stands")


class StartupModel:
    """The facts of ``scenario``'s robot model that the checks compare with: its joint names and
    limits, the scenario's initial joint positions, and (humanoid) the IMU and sole frames."""

    def __init__(self, scenario):
        robot = describe(scenario.plant.robot)
        self.robot = robot
        self.joint_names = robot.joint_names
        plant = make_model_plant(robot)
        self._plant, self._context = plant, plant.CreateDefaultContext()
        joints = [plant.GetJointByName(name) for name in robot.joint_names]
        self._index = np.array([joint.position_start() for joint in joints])
        self.lower_rad = np.array([joint.position_lower_limits()[0] for joint in joints])
        self.upper_rad = np.array([joint.position_upper_limits()[0] for joint in joints])
        self._q_full = initial_positions(plant, scenario.plant, robot.joint_names)
        self.initial_rad = self._q_full[self._index].copy()
        self.imu_frame = robot.imu_frame if robot.floating else ""

    def expected_specific_force_direction(self, joint_positions_rad) -> np.ndarray:
        """:func:`expected_specific_force_direction` at the measured joint positions."""
        plant, context = self._plant, self._context
        q = self._q_full.copy()
        q[self._index] = joint_positions_rad
        plant.SetPositions(context, q)
        base = plant.GetBodyByName(self.robot.base_body).body_frame()

        def rotation(frame_name):
            return plant.CalcRelativeTransform(context, base, plant.GetFrameByName(frame_name)).rotation().matrix()

        return expected_specific_force_direction(rotation(self.imu_frame),
                                                 [rotation(name) for name in self.robot.sole_frames])

    def problem(self, config, positions_rad, velocities_rad_per_s, accel_m_per_s2) -> Optional[str]:
        """The first problem of checks 2-4 over the statuses (one row each), or None. ``config``:
        the scenario's ``lcm`` section (the thresholds)."""
        q = np.atleast_2d(positions_rad)
        problem = (joint_limit_problem(self.joint_names, q, self.lower_rad, self.upper_rad)
                   or joint_velocity_problem(self.joint_names, velocities_rad_per_s,
                                             config.startup_joint_velocity_rad_per_s))
        if problem is None and self.imu_frame:
            problem = gravity_problem(
                np.mean(np.atleast_2d(accel_m_per_s2), axis=0), self.expected_specific_force_direction(q[-1]),
                self.imu_frame, len(q), max_angle_rad=config.startup_gravity_angle_rad,
                magnitude_fraction=config.startup_gravity_magnitude_fraction)
        return problem


class StartupWindow:
    """The statuses a controller has before its first command, and the checks on them.

    :meth:`check_joint_names` on each batch received; :meth:`add` for each status accepted;
    :meth:`ready` says when to check: once ``lcm.startup_statuses`` statuses are in while the
    robot ticks on its own in damping mode, at once when it waits for an answer (status 0, a
    status re-sent, a robot not in damping mode); :meth:`check` raises :class:`StartupRefused`
    with the first problem; :meth:`measured_pose_start` says whether a balance controller's CoM
    reference starts from the measured pose.
    """

    def __init__(self, scenario):
        self.scenario = scenario
        self.config = scenario.lcm
        self.model = StartupModel(scenario)
        self.samples = []  # [q, qdot, accel] per status

    def check_joint_names(self, batch, bound_instance: int = 0) -> None:
        """A status of this controller's robot (its name, and the instance bound or else
        ``lcm.robot_instance_id`` if set) that names other joints than the description's, or
        in another order, refuses the start."""
        wanted = bound_instance or self.config.robot_instance_id
        for data, _ in batch:
            identity = status_identity(data)
            if identity is None or identity[0] != self.model.robot.name or (wanted and identity[1] != wanted):
                continue
            msg, _ = strict_decode(afc_robot_status_t, data)
            problem = None if msg is None else joint_order_problem(msg.joint_names, self.model.joint_names)
            if problem is not None:
                raise StartupRefused(f"start-up check: {problem}")

    def add(self, q, qdot, accel) -> None:
        self.samples.append(np.concatenate([q, qdot, accel]))

    def ready(self, *, fresh: bool, sequence: int, damping: bool) -> bool:
        """Whether to check and start now (``fresh``: this tick accepted a status; else the robot
        re-sent the last one; ``sequence``, ``damping``: of the last accepted status)."""
        waits = not fresh or sequence == 0 or not damping
        return bool(self.samples) and (waits or len(self.samples) >= self.config.startup_statuses)

    def check(self) -> None:
        """Checks 2-4 over the statuses gathered (:class:`StartupRefused`)."""
        n = len(self.model.joint_names)
        x = np.array(self.samples)
        problem = self.model.problem(self.config, x[:, :n], x[:, n:2 * n], x[:, 2 * n:])
        if problem is not None:
            raise StartupRefused(f"start-up check: {problem}")

    def measured_pose_start(self, q, sequence: int) -> Optional[str]:
        """Check 5, for a balance controller at the measured joint positions ``q``: a note to log
        if its CoM reference is to start from the measured pose (joining a robot that runs, or
        a pose off the scenario's by more than ``lcm.start_pose_tolerance_rad`` with
        ``lcm.start_from_measured_pose``); None for the scenario's pose; StartupRefused for a
        pose off it that the controller cannot start from (a walk, or the key false)."""
        c, model = self.scenario.controller, self.model
        if c.kind != "balance":
            return None
        if sequence > 0:
            return f"joined the robot at its status {sequence}: references start from its measured pose"
        joint, offset = largest_pose_offset(q, model.initial_rad)
        if abs(offset) <= self.config.start_pose_tolerance_rad:
            return None
        if c.walking.enabled or not self.config.start_from_measured_pose:
            why = "a walk starts from the scenario's pose" if c.walking.enabled else "lcm.start_from_measured_pose is false"
            raise StartupRefused("start-up check: " + start_pose_problem(
                model.joint_names, q, model.initial_rad, self.config.start_pose_tolerance_rad, why))
        return (f"the robot stands {offset:+.3f} rad off the scenario's initial pose at {model.joint_names[joint]}: "
                f"the CoM reference starts from its measured pose (lcm.start_from_measured_pose)")
