"""The 3-DoF arm's controller diagram (Sec. IV-A, Fig. 4): task-space law of Eq. (17) plus the
adaptive compensator. The blocks are in ``afc_drake.arm.task_space``."""

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from afc_drake.arm.task_space import (
    ArmTaskSpaceController,
    SineTaskReference,
    end_effector_kinematics,
)
from afc_drake.controllers.gains import resolve_gains
from afc_drake.friction.modes import add_compensated_torque
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.plant.station import initial_positions
from afc_drake.scenario import robot_description
from afc_drake.systems.sample_hold import add_sampled_inputs


def build_arm_controller(scenario):
    """``arm_task_space``: the arm controller of Sec. IV-A as one Diagram (see module docstring).

    Inputs ``joint_position``, ``joint_velocity`` (and ``ground_truth_friction_torque`` in the
    ``oracle`` mode), all sampled by `SampleHold` blocks at ``controller.rate_hz``. Outputs
    ``joint_torque`` (3, N m) and, for logging, ``ee_position_m``, ``ee_position_desired_m``,
    ``sliding_variable_radps``, ``theta_hat``, ``u``, ``compensation_torque_nm``.
    """
    robot = robot_description(scenario)
    if robot.floating:
        raise ValueError(f"controller.kind: arm_task_space needs a fixed_base robot, got {robot.name}")
    c = resolve_gains(scenario).controller
    period_s = 1.0 / c.rate_hz
    joints = robot.joint_names
    n = len(joints)
    plant = make_model_plant(robot)
    q0 = initial_positions(plant, scenario.plant, joints)
    x0, *_ = end_effector_kinematics(plant, plant.CreateDefaultContext(), q0, np.zeros(plant.num_velocities()),
                                     robot.end_effector_frame)

    builder = DiagramBuilder()
    held = add_sampled_inputs(builder, ["joint_position", "joint_velocity"], [n, n], period_s)
    reference = builder.AddNamedSystem("sine_reference", SineTaskReference(x0, c.arm))
    task = builder.AddNamedSystem("task_space_controller", ArmTaskSpaceController(
        plant, joints, c.arm, end_effector_frame=robot.end_effector_frame))
    builder.Connect(held["joint_position"], task.GetInputPort("joint_position"))
    builder.Connect(held["joint_velocity"], task.GetInputPort("joint_velocity"))
    builder.Connect(reference.GetOutputPort("ee_reference"), task.GetInputPort("ee_reference"))
    add_compensated_torque(
        builder, joint_names=joints, mode=c.compensator, config=c.compensator_gains, period_s=period_s,
        sliding_variable=task.GetOutputPort("sliding_variable"), joint_velocity=held["joint_velocity"],
        torque=task.GetOutputPort("task_torque"),
    )
    builder.ExportOutput(task.GetOutputPort("ee_position"), "ee_position_m")
    builder.ExportOutput(reference.GetOutputPort("ee_position_desired"), "ee_position_desired_m")
    diagram = builder.Build()
    diagram.set_name(f"controller_{c.kind}")
    return diagram
