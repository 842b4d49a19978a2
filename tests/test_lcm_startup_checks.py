"""The controller's start-up checks (afc_drake/lcm/startup_checks.py) as plain functions, the
IMU frame they expect against the simulated robot's accelerometer, and the LCM programs'
refusals of what a robot over LCM cannot give (exit status 2, the key named).

The refusals through the real systems (a robot reporting its IMU in the wrong frame, two joints
swapped, a joint beyond its limit, an off start pose) are in test_lcm_startup.py."""

import numpy as np
import pytest

from afc_drake.lcm.startup_checks import (
    StartupModel,
    expected_specific_force_direction,
    gravity_problem,
    joint_limit_problem,
    joint_order_problem,
    joint_velocity_problem,
    largest_pose_offset,
    start_pose_problem,
)
from afc_drake.numerics.constants import GRAVITY_MPS2
from afc_drake.scenario import ScenarioError, load_scenario
from afc_drake.simulation import make_station

NAMES = ("a_joint", "b_joint", "c_joint")
RX_PI = np.diag([1.0, -1.0, -1.0])  # turned by pi about x (REEM-C's IMU frame on its pelvis)


def test_joint_order_names_the_swapped_joints_and_the_unknown_ones():
    assert joint_order_problem(NAMES, NAMES) is None
    swapped = joint_order_problem(("b_joint", "a_joint", "c_joint"), NAMES)
    assert "another order" in swapped and "a_joint at position 1 (expected 0)" in swapped
    assert "b_joint at position 0 (expected 1)" in swapped and "c_joint" not in swapped
    other = joint_order_problem(("a_joint", "x_joint"), NAMES)
    assert "names 2 joints, the description 3" in other and "['x_joint']" in other
    assert "['b_joint', 'c_joint']" in other


def test_joint_limits_name_the_joint_furthest_outside():
    lower, upper = np.array([-1.0, 0.0, -2.0]), np.array([1.0, 2.5, 2.0])
    q = np.array([[0.0, 1.0, 0.0], [0.5, 2.9, -2.1]])  # b 0.4 beyond, c 0.1 beyond
    problem = joint_limit_problem(NAMES, q, lower, upper)
    assert problem.startswith("joint_position_rad: b_joint is at 2.900 rad") and "[0.000, 2.500]" in problem
    assert joint_limit_problem(NAMES, [0.0, -0.005, 0.0], lower, upper) is None  # encoder noise at the stop
    assert joint_limit_problem(NAMES, [0.0, -0.02, 0.0], lower, upper) is not None


def test_joint_velocities_must_be_quiet():
    assert joint_velocity_problem(NAMES, [[0.01, -0.4, 0.0]], 0.5) is None
    problem = joint_velocity_problem(NAMES, [[0.01, -0.4, 0.0], [0.0, 0.0, -0.6]], 0.5)
    assert problem.startswith("joint_velocity_rad_per_s: c_joint moves at 0.600 rad/s")


def test_the_specific_force_expected_at_rest_is_up_in_the_imu_frame():
    up = expected_specific_force_direction(np.eye(3), [np.eye(3), np.eye(3)])
    assert np.allclose(up, [0, 0, 1])
    assert np.allclose(expected_specific_force_direction(RX_PI, [np.eye(3)]), [0, 0, -1])
    # A pelvis pitched forward by 0.2 rad over level soles (the soles pitched back in its frame):
    # gravity's reaction tilts towards the pelvis's -x.
    c, s = np.cos(0.2), np.sin(0.2)
    R_BS = np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])
    assert np.allclose(expected_specific_force_direction(np.eye(3), [R_BS, R_BS]), [-s, 0, c])


def test_the_accelerometer_against_gravity():
    def check(f, expected=(0, 0, -1)):
        return gravity_problem(f, np.array(expected, float), "imu_link", 20, max_angle_rad=0.35,
                               magnitude_fraction=0.25)

    assert check([0.1, -0.2, -9.7]) is None
    wrong_frame = check([0.0, 0.0, 9.81])  # in the pelvis's axes instead of the IMU's
    assert wrong_frame.startswith("imu_linear_acceleration_m_per_s2: the accelerometer's mean over the first 20")
    assert "[+0.00, +0.00, +9.81] m/s^2 in the IMU frame, 3.14 rad from [+0.00, +0.00, -9.81] m/s^2" in wrong_frame
    assert "in the description's IMU frame 'imu_link'" in wrong_frame
    assert "wrong sign or axis" in check([9.81, 0.0, 0.0])  # another axis: pi/2
    assert "magnitude 1.00 m/s^2" in check([0.0, 0.0, -1.0])  # in g, not m/s^2
    assert "magnitude 0.00" in check([0.0, 0.0, 0.0])  # no IMU data
    assert check(-GRAVITY_MPS2 * np.array([np.sin(0.3), 0, np.cos(0.3)])) is None  # within 0.35 rad
    assert check(-GRAVITY_MPS2 * np.array([np.sin(0.4), 0, np.cos(0.4)])) is not None


def test_the_start_pose_names_the_joint_furthest_from_the_scenarios():
    q0 = np.array([0.0, 0.6, -0.3])
    assert largest_pose_offset([0.0, 0.7, -0.35], q0) == (1, pytest.approx(0.1))
    assert start_pose_problem(NAMES, np.array([0.0, 0.605, -0.3]), q0, 0.01, "why") is None
    problem = start_pose_problem(NAMES, np.array([0.0, 0.7, -0.3]), q0, 0.01, "a walk starts from the scenario's pose")
    assert problem.startswith("joint_position_rad: b_joint is at 0.700 rad, +0.100 rad from the scenario's initial "
                              "pose (plant.initial: 0.600 rad)") and "a walk starts" in problem


@pytest.mark.parametrize("robot", ["reemc_c", "talos", "icub"])
def test_the_imu_frame_the_checks_expect_is_where_the_simulated_accelerometer_reads_gravity(robot):
    """The model's IMU frame and level soles give the direction the simulated robot's
    accelerometer reads at rest, at its initial pose (t = 0: gravity's reaction alone)."""
    scenario = load_scenario("diagrams/squat.yaml", [
        f"plant: {{robot: {robot}, imu: {{accelerometer: {{sigma: 0.0, bias_sigma: 0.0}}}}}}"])
    station = make_station(scenario)
    context = station.diagram.CreateDefaultContext()
    station.diagram.GetInputPort("joint_torque").FixValue(context, np.zeros(len(station.joint_names)))
    f = station.diagram.GetOutputPort("imu_linear_acceleration").Eval(context)
    q = station.diagram.GetOutputPort("joint_position").Eval(context)
    model = StartupModel(scenario)
    expected = model.expected_specific_force_direction(q)
    print(robot, np.round(f, 4), np.round(expected, 4))
    assert np.linalg.norm(f) == pytest.approx(GRAVITY_MPS2, rel=1e-3)
    assert np.arccos(np.clip(f @ expected / np.linalg.norm(f), -1, 1)) < 0.01
    assert np.allclose(model.initial_rad, q, atol=1e-3)


def test_the_start_up_keys_are_checked():
    for key in ("startup_gravity_angle_rad", "startup_gravity_magnitude_fraction", "startup_joint_velocity_rad_per_s",
                "start_pose_tolerance_rad"):
        with pytest.raises(ScenarioError, match=f"lcm.{key}"):
            load_scenario("diagrams/stand_lcm.yaml", f"lcm: {{{key}: 0.0}}")
    with pytest.raises(ScenarioError, match="lcm.startup_statuses"):
        load_scenario("diagrams/stand_lcm.yaml", "lcm: {startup_statuses: 0}")


@pytest.mark.parametrize("text, key", [
    ("{controller: {compensator: oracle}}", "controller.compensator"),
    ("{controller: {state_source: ground_truth}}", "controller.state_source"),
])
@pytest.mark.parametrize("program", ["controller", "robot"])
def test_the_lcm_programs_refuse_what_needs_the_plants_ground_truth_at_load(text, key, program, capsys):
    from afc_drake.apps.lcm_controller import controller_main  # noqa: PLC0415
    from afc_drake.apps.lcm_robot import robot_main  # noqa: PLC0415

    main = controller_main if program == "controller" else robot_main
    assert main(["squat_lcm", "--scenario-text", text]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {key}:") and "over LCM" in err and "Traceback" not in err


def test_a_start_up_refusal_exits_2_and_the_help_says_so(tmp_path, monkeypatch, capsys):
    from afc_drake.apps import lcm_controller  # noqa: PLC0415
    from afc_drake.lcm.startup_checks import ControllerRefused, StartupRefused  # noqa: PLC0415

    def refuse(self):
        raise StartupRefused("start-up check: joint_names: the status lists ...")

    monkeypatch.setattr(lcm_controller.LcmControllerLoop, "run", refuse)
    argv = ["stand_lcm", "--scenario-text", "{lcm: {url: 'memq://'}}", "--out", str(tmp_path), "--instance-id", "9"]
    assert lcm_controller.controller_main(argv) == 2
    assert "refused to start: start-up check: joint_names" in capsys.readouterr().err

    def other_session(self):  # not a start-up check: the run failed (exit 1), as before
        raise ControllerRefused("another controller drives it")

    monkeypatch.setattr(lcm_controller.LcmControllerLoop, "run", other_session)
    assert lcm_controller.controller_main(argv) == 1
    with pytest.raises(SystemExit):
        lcm_controller.controller_main(["--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert "2 for a bad scenario or option, and when a start-up check refuses the robot" in help_text
    assert "--instance-id N" in help_text
