"""The swing-foot task's laws, one sole at a time (afc_drake.locomotion.swing_foot): the PD
(S1)/(S2), the impedance (S3) and the sliding variable (S4) against errors worked out by hand,
and the settings' checks. The whole-body behaviour (TSID, both soles) is tests/test_single_support.py's."""

import dataclasses
import math

import gains
import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import PortDataType

from afc_drake.kinematics.contact_state import ContactState
from afc_drake.locomotion.swing_foot import (
    SWING_REFERENCE_SIZE,
    SwingFootConfig,
    SwingFootTask,
    pose_xyz_yaw,
    sole_errors,
    stance_reference,
    swing_sole_acceleration,
    swing_sole_sigma,
    swing_sole_wrench,
    yaw_rotation,
)

#: Gains all different, so that a term multiplied by the wrong gain shows.
GAINS = gains.swing_foot(kp_position_per_s2=400.0, kd_velocity_per_s=40.0, kp_orientation_per_s2=900.0,
                        kd_angular_velocity_per_s=60.0, stiffness_n_per_m=3000.0, damping_ns_per_m=70.0,
                        rotational_stiffness_nm_per_rad=100.0, rotational_damping_nms_per_rad=2.0)


def reference(position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0), acceleration=(0.0, 0.0, 0.0),
              yaw=0.0, yaw_rate=0.0, yaw_acceleration=0.0) -> np.ndarray:
    out = np.zeros(SWING_REFERENCE_SIZE)
    out[0:3], out[3:6], out[6:9] = position, velocity, acceleration
    out[9:12] = yaw, yaw_rate, yaw_acceleration
    return out


def laws(ref, p, R, twist, config=GAINS):
    return (swing_sole_acceleration(ref, p, R, twist, config), swing_sole_sigma(ref, p, R, twist, config),
            swing_sole_wrench(ref, p, R, twist, config))


def test_a_sole_on_its_reference_gets_the_feed_forward_only():
    """On the planned trajectory (pose and twist) there is no error: the request is the planned
    acceleration (its yaw acceleration about world z), the impedance and the sliding variable are zero."""
    ref = reference(position=(0.1, 0.2, 0.05), velocity=(0.3, -0.1, 0.2), acceleration=(1.0, -2.0, 3.0),
                    yaw=0.4, yaw_rate=0.5, yaw_acceleration=-0.7)
    twist = np.array([0.3, -0.1, 0.2, 0.0, 0.0, 0.5])
    a, sigma, wrench = laws(ref, ref[0:3], yaw_rotation(0.4), twist)
    np.testing.assert_allclose(a, [1.0, -2.0, 3.0, 0.0, 0.0, -0.7], atol=1e-12)
    np.testing.assert_allclose(sigma, 0.0, atol=1e-12)
    np.testing.assert_allclose(wrench, 0.0, atol=1e-12)


def test_a_sole_below_its_reference_is_pulled_up():
    """1 cm below the reference, at rest: (S1) asks K_p * 0.01 upwards, (S3) pushes K_f * 0.01 N
    upwards, and (S4), actual minus desired, is K_p/K_d * -0.01."""
    a, sigma, wrench = laws(reference(position=(0.0, 0.0, 0.05)), [0.0, 0.0, 0.04], np.eye(3), np.zeros(6))
    np.testing.assert_allclose(a, [0.0, 0.0, 400.0 * 0.01, 0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(wrench, [0.0, 0.0, 3000.0 * 0.01, 0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(sigma, [0.0, 0.0, -400.0 / 40.0 * 0.01, 0.0, 0.0, 0.0], atol=1e-12)


def test_a_sole_moving_too_fast_is_braked():
    """At the reference's pose, moving 0.2 m/s along x and turning 0.5 rad/s about z faster than
    planned: the damping terms oppose both, and (S4) is the excess velocity itself."""
    ref = reference(velocity=(0.1, 0.0, 0.0), yaw_rate=0.5)
    twist = np.array([0.3, 0.0, 0.0, 0.0, 0.0, 1.0])
    a, sigma, wrench = laws(ref, np.zeros(3), np.eye(3), twist)
    np.testing.assert_allclose(a, [-40.0 * 0.2, 0.0, 0.0, 0.0, 0.0, -60.0 * 0.5], atol=1e-12)
    np.testing.assert_allclose(wrench, [-70.0 * 0.2, 0.0, 0.0, 0.0, 0.0, -2.0 * 0.5], atol=1e-12)
    np.testing.assert_allclose(sigma, [0.2, 0.0, 0.0, 0.0, 0.0, 0.5], atol=1e-12)


@pytest.mark.parametrize("yaw_error", [0.3, -0.2])
def test_a_sole_turned_short_of_its_heading_is_turned_on(yaw_error):
    """The sole at yaw 0.1 rad, the plan at 0.1 + ``yaw_error``: (S2) and (S3) turn it about world
    +z by K_R and K_n times the error, (S4) is minus K_R/K_w times it."""
    a, sigma, wrench = laws(reference(yaw=0.1 + yaw_error), np.zeros(3), yaw_rotation(0.1), np.zeros(6))
    np.testing.assert_allclose(a, [0.0, 0.0, 0.0, 0.0, 0.0, 900.0 * yaw_error], atol=1e-9)
    np.testing.assert_allclose(wrench, [0.0, 0.0, 0.0, 0.0, 0.0, 100.0 * yaw_error], atol=1e-9)
    np.testing.assert_allclose(sigma, [0.0, 0.0, 0.0, 0.0, 0.0, -900.0 / 60.0 * yaw_error], atol=1e-9)


def test_a_tilted_sole_is_levelled():
    """The plan keeps the sole flat: a sole rolled 0.1 rad about world x is rolled back
    (-0.1 rad about x), whatever the planned heading's zero."""
    roll = 0.1
    R = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(roll), -math.sin(roll)], [0.0, math.sin(roll), math.cos(roll)]])
    pose, twist = sole_errors(reference(), np.zeros(3), R, np.zeros(6))
    np.testing.assert_allclose(pose, [0.0, 0.0, 0.0, -roll, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(twist, 0.0)
    a, _, _ = laws(reference(), np.zeros(3), R, np.zeros(6))
    np.testing.assert_allclose(a[3:], [-900.0 * roll, 0.0, 0.0], atol=1e-9)


def test_the_yaw_rotation_turns_x_towards_y_and_back_to_its_pose():
    np.testing.assert_allclose(yaw_rotation(math.pi / 2) @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(yaw_rotation(0.7) @ [0.0, 0.0, 1.0], [0.0, 0.0, 1.0])
    pose = pose_xyz_yaw(np.array([0.1, -0.2, 0.03]), yaw_rotation(-2.5))
    np.testing.assert_allclose(pose, [0.1, -0.2, 0.03, -2.5], atol=1e-12)
    # (S6): where it stood, flat at its heading, at rest.
    np.testing.assert_array_equal(stance_reference(pose), reference(position=pose[:3], yaw=pose[3]))


@pytest.mark.parametrize("key", ["kp_position_per_s2", "kd_velocity_per_s", "kp_orientation_per_s2",
                                 "kd_angular_velocity_per_s", "stiffness_n_per_m", "damping_ns_per_m",
                                 "rotational_stiffness_nm_per_rad", "rotational_damping_nms_per_rad",
                                 "hold_below_share"])
def test_a_negative_gain_names_its_key(key):
    with pytest.raises(ValueError, match=f"walking.swing_foot.{key} must be >= 0"):
        SwingFootConfig(**{key: -1.0}).validate()


def test_the_hold_share_is_a_load_share_its_ends_included():
    for share in (0.0, 1.0):
        SwingFootConfig(hold_below_share=share).validate()
    with pytest.raises(ValueError, match=r"walking.swing_foot.hold_below_share must be in \[0, 1\]"):
        SwingFootConfig(hold_below_share=1.01).validate()


def test_the_block_has_the_documented_ports_and_needs_a_period_for_the_stance_hold():
    task = SwingFootTask(12, gains.swing_foot())
    sizes = {task.get_output_port(k).get_name(): task.get_output_port(k).size()
             for k in range(task.num_output_ports())}
    assert sizes == {"sole_task_acceleration": 12, "swing_joint_torque": 12, "sole_sliding_sigma": 12}
    assert task.GetInputPort("swing_foot_reference").size() == SWING_REFERENCE_SIZE
    assert task.GetInputPort("contact_state").get_data_type() == PortDataType.kAbstractValued
    assert task.stance_poses(task.CreateDefaultContext()) is None
    for period in (None, 0.0):
        with pytest.raises(ValueError, match="stance_hold needs the controller's period_s"):
            SwingFootTask(12, gains.swing_foot(stance_hold=True), period)
    held = SwingFootTask(12, gains.swing_foot(stance_hold=True), 0.005)
    assert np.isnan(held.stance_poses(held.CreateDefaultContext())).all()
    assert held.stance_poses(held.CreateDefaultContext()).shape == (2, 4)


class Kinematics:
    """What `SwingFootTask` reads of `TaskKinematics`: load shares, sole poses and twists, and a
    contact Jacobian whose joint columns map each sole's wrench rows onto joints 0-5 (left) and
    6-11 (right)."""

    num_joints = 12

    def __init__(self, load_share, right_z=0.0):
        self.load_share = np.asarray(load_share, float)
        self.sole_positions_m = np.array([[0.0, 0.1, 0.0], [0.0, -0.1, right_z]])
        self.sole_rotations = np.array([np.eye(3), np.eye(3)])
        self.sole_twists = np.zeros(12)
        self.J_c = np.hstack([np.zeros((12, 6)), np.eye(12)])


def run_block(kinematics, ref, config=GAINS, period_s=None, released=None, ticks=0):
    task = SwingFootTask(12, config, period_s)
    simulator = Simulator(task)
    context = simulator.get_mutable_context()
    task.GetInputPort("kinematics").FixValue(context, AbstractValue.Make(kinematics))
    task.GetInputPort("swing_foot_reference").FixValue(context, ref)
    if released is not None:
        task.GetInputPort("contact_state").FixValue(context, ContactState(np.asarray(kinematics.load_share), np.asarray(released, bool)))
    if ticks:
        simulator.AdvanceTo((ticks - 0.5) * period_s)
    return task, context, {name: task.GetOutputPort(name).Eval(context)
                           for name in ("sole_task_acceleration", "swing_joint_torque", "sole_sliding_sigma")}


def test_the_block_pulls_the_swinging_sole_to_its_reference_and_leaves_the_stance_sole():
    """The right sole swings 1 cm below its reference: its rows of the acceleration and the
    sliding variable are (S1) and (S4), its joints get (S3)'s force; the left sole's rows and
    joints get nothing."""
    ref = reference(position=(0.0, -0.1, 0.01))
    _, _, out = run_block(Kinematics([1.0, 0.0]), ref)
    np.testing.assert_allclose(out["sole_task_acceleration"], np.r_[np.zeros(6), 0, 0, 400.0 * 0.01, 0, 0, 0],
                               atol=1e-12)
    np.testing.assert_allclose(out["sole_sliding_sigma"], np.r_[np.zeros(6), 0, 0, -10.0 * 0.01, 0, 0, 0],
                               atol=1e-12)
    np.testing.assert_allclose(out["swing_joint_torque"], np.r_[np.zeros(6), 0, 0, 3000.0 * 0.01, 0, 0, 0],
                               atol=1e-12)


def test_the_stance_hold_captures_where_the_soles_stood_at_the_first_tick():
    """(S6) in the block: at the first tick with both soles at full share the block keeps their
    poses; the right sole 2 mm up later is pulled back down by K_f * 2 mm, and a sole the
    schedule releases (C3) swings back there instead."""
    config = dataclasses.replace(GAINS, stance_hold=True)
    task, context, _ = run_block(Kinematics([1.0, 1.0]), reference(), config, 0.005, ticks=1)
    np.testing.assert_allclose(task.stance_poses(context), [[0.0, 0.1, 0.0, 0.0], [0.0, -0.1, 0.0, 0.0]])
    task.GetInputPort("kinematics").FixValue(context, AbstractValue.Make(Kinematics([1.0, 1.0], right_z=0.002)))
    torque = task.GetOutputPort("swing_joint_torque").Eval(context)
    np.testing.assert_allclose(torque, np.r_[np.zeros(6), 0, 0, -3000.0 * 0.002, 0, 0, 0], atol=1e-12)
    task.GetInputPort("contact_state").FixValue(context, ContactState(np.ones(2), np.array([False, True])))
    task.GetInputPort("kinematics").FixValue(context, AbstractValue.Make(Kinematics([1.0, 0.0], right_z=0.002)))
    acceleration = task.GetOutputPort("sole_task_acceleration").Eval(context)
    np.testing.assert_allclose(acceleration, np.r_[np.zeros(6), 0, 0, -400.0 * 0.002, 0, 0, 0], atol=1e-12)
