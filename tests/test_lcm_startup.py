"""The controller's start-up checks through the real systems: a simulated robot whose driver makes
one mistake in its statuses (the IMU in the pelvis's axes, two joints swapped, a joint beyond its
limit, a robot that moves), and one that stands off the scenario's initial pose. The controller
refuses before its first command, in one line naming what and where, and commands nothing; or,
for the pose, starts its CoM reference from the measured pose and squats.

The faults are the robot driver's (``LcmRobot(status_fault=...)`` rewrites each status before it
is encoded), never the controller's code; all on one memq:// transport."""

import re

import numpy as np
import pytest

from afc_drake.lcm.bridge import LcmControllerLoop
from afc_drake.lcm.robot import LcmRobot
from afc_drake.lcm.startup_checks import StartupRefused
from afc_drake.lcm.transport import Transport
from afc_drake.scenario import load_scenario

STAND = "diagrams/stand_lcm.yaml"
SQUAT = "diagrams/squat_lcm.yaml"
RX_PI = np.diag([1.0, -1.0, -1.0])  # REEM-C's IMU frame on its pelvis: turned by pi about x
PER_JOINT = ("joint_names", "joint_position_rad", "joint_velocity_rad_per_s", "motor_current_a")


def imu_in_pelvis_axes(msg):
    """The driver's mistake of the issue: the IMU reported in the pelvis's axes, not its own."""
    for name in ("imu_angular_velocity_rad_per_s", "imu_linear_acceleration_m_per_s2"):
        setattr(msg, name, list(RX_PI @ np.asarray(getattr(msg, name))))
    return msg


def swapped(i, j):
    def fault(msg):
        for name in PER_JOINT:
            values = list(getattr(msg, name))
            values[i], values[j] = values[j], values[i]
            setattr(msg, name, values)
        return msg
    return fault


def offset(field, joint, amount):
    def fault(msg):
        values = list(getattr(msg, field))
        values[joint] += amount
        setattr(msg, field, values)
        return msg
    return fault


def first_tick(scenario, status_fault=None, controller_scenario=None, engine="drake"):
    """The robot's status 0 and the controller's first tick on it; returns (robot, controller)."""
    transport = Transport("memq://")
    robot = LcmRobot(scenario, transport, status_fault=status_fault, engine=engine)
    controller = LcmControllerLoop(controller_scenario or scenario, transport, session_id=3)
    robot.publish_status()
    return robot, controller


@pytest.mark.parametrize("fault, what", [
    (imu_in_pelvis_axes, "imu_linear_acceleration_m_per_s2: the accelerometer's mean over the first 1 status(es) "
                         "is [+0.01, +0.05, +9.80] m/s^2 in the IMU frame, 3.14 rad from [+0.00, +0.00, -9.81] "
                         "m/s^2, the specific force at rest (gravity's reaction, up) in the description's IMU frame "
                         "'imu_link'"),
    (swapped(3, 4), "joint_names: the status lists the robot's joints in another order: leg_left_4_joint at "
                    "position 4 (expected 3), leg_left_5_joint at position 3 (expected 4)"),
    (offset("joint_position_rad", 9, 2.5), "joint_position_rad: leg_right_4_joint is at 3.100 rad, outside its "
                                           "limits [0.000, 2.618] rad"),
    (offset("joint_velocity_rad_per_s", 0, 1.0), "joint_velocity_rad_per_s: leg_left_1_joint moves at 1.00"),
])
def test_a_robot_drivers_mistake_is_refused_before_the_first_command(fault, what):
    scenario = load_scenario(STAND, "lcm: {url: 'memq://'}")
    robot, controller = first_tick(scenario, fault)
    with pytest.raises(StartupRefused) as refused:
        controller.tick()
    message = str(refused.value)
    print(message)
    assert message.startswith("start-up check: " + what) and "\n" not in message
    assert controller.sent == 0 and robot.collect_commands() == []  # nothing commanded


def test_a_robot_off_the_initial_pose_is_refused_without_start_from_measured_pose():
    robot_side = load_scenario(SQUAT, "{lcm: {url: 'memq://'}, plant: {initial: {hip_pitch_rad: -0.35, knee_rad: 0.7}}}")
    strict = load_scenario(SQUAT, "lcm: {url: 'memq://', start_from_measured_pose: false}")
    robot, controller = first_tick(robot_side, controller_scenario=strict)
    with pytest.raises(StartupRefused, match=r"joint_position_rad: leg_left_4_joint is at 0\.700 rad, \+0\.100 rad "
                                             r"from the scenario's initial pose \(plant\.initial: 0\.600 rad\).*"
                                             r"lcm\.start_from_measured_pose is false"):
        controller.tick()
    assert controller.sent == 0 and robot.collect_commands() == []


@pytest.mark.closed_loop
@pytest.mark.parametrize("engine", ["drake", "mujoco"])
def test_a_robot_off_the_initial_pose_squats_from_its_measured_pose(engine):
    """Issue 35's start pose: the robot stands 0.1 rad deeper at the knees than the controller's
    scenario says. The controller's CoM reference starts from the CoM of the measured pose (by
    default over LCM) and the robot stands and squats; the robot's metrics judge the CoM against
    the reference of its own scenario, which starts from where it stands."""
    if engine == "mujoco":
        pytest.importorskip("mujoco")
    text = "{duration: 2.0, lcm: {url: 'memq://'}}"
    robot_side = load_scenario(SQUAT, [text, "plant: {initial: {hip_pitch_rad: -0.35, knee_rad: 0.7}}"])
    robot, controller = first_tick(robot_side, controller_scenario=load_scenario(SQUAT, text), engine=engine)
    assert controller.tick() and controller.sent == 1
    com_reference = controller.controller.GetSubsystemByName("com_reference")
    start = com_reference.GetMyContextFromRoot(controller.simulator.get_context()).get_discrete_state(0).value()[:3]
    model = controller.controller.GetSubsystemByName("com_kinematics")
    measured = model.com_relative_to_soles_at_joints(controller._measured(controller.simulator.get_context(),
                                                                          "joint_position"))
    print("CoM reference starts at", start, "measured", measured, "scenario's",
          model.com_relative_to_soles_at(controller._startup.model._q_full))
    assert np.allclose(start, measured, atol=1e-9)
    while robot.tick < robot.last_tick:
        robot.advance(robot.collect_commands())
        robot.publish_status()
        controller.tick()
    metrics = robot.metrics(robot.log(), 1.0)
    print({k: metrics[k] for k in ("com_z_rmse_m", "com_z_max_abs_error_m", "base_tilt_max_rad")})
    assert not metrics["fell"] and metrics["lcm"]["damping_tick_count"] == 0
    assert metrics["com_z_max_abs_error_m"] < 0.003


@pytest.mark.parametrize("fault, what", [
    (imu_in_pelvis_axes, r"imu_linear_acceleration_m_per_s2: the accelerometer's mean over the first 1 status\(es\) "
                         r"is \[.*\] m/s\^2 in the IMU frame, 3\.1\d rad from \[\+0\.00, \+0\.00, -9\.81\]"),
    (swapped(3, 4), r"joint_names: the status lists the robot's joints in another order: leg_left_4_joint at "
                    r"position 4 \(expected 3\), leg_left_5_joint at position 3 \(expected 4\)"),
])
def test_a_mujoco_robot_drivers_mistake_is_refused_before_the_first_command(fault, what):
    """The same refusals against the MuJoCo robot (``afc-lcm-robot --engine mujoco``): its IMU
    reported in the pelvis's axes, two joints swapped."""
    pytest.importorskip("mujoco")
    scenario = load_scenario(STAND, "lcm: {url: 'memq://'}")
    robot, controller = first_tick(scenario, fault, engine="mujoco")
    with pytest.raises(StartupRefused) as refused:
        controller.tick()
    message = str(refused.value)
    print(message)
    assert re.match("start-up check: " + what, message) and "\n" not in message
    assert controller.sent == 0 and robot.collect_commands() == []
