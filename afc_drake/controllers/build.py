"""Controller diagrams, one builder per ``controller.kind``, behind one seam.

Every controller is a ``Diagram`` whose input ports are named after the station outputs it reads
(``joint_position``, ``joint_velocity``, ``imu_angular_velocity``, ``imu_linear_acceleration``;
``ground_truth_state`` only with ``controller.state_source: ground_truth``;
``ground_truth_friction_torque`` only for the ``oracle`` compensator) and whose output
``joint_torque`` (n, N m) is the command. Its other outputs are logged. :func:`connect_by_name`
wires it to a simulated or an LCM station alike.

The controller's model of the robot is its own ``MultibodyPlant`` (:func:`make_model_plant`),
never the simulator's.
"""

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from afc_drake.controllers.arm import build_arm_controller
from afc_drake.controllers.balance import build_balance_controller
from afc_drake.controllers.balance import (
    start_from_measured_pose as balance_start_from_measured_pose,
)
from afc_drake.controllers.joint_hold import JointHoldController, static_holding_torque
from afc_drake.friction.excitation import ExcitationController
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.plant.station import initial_positions
from afc_drake.robot import models
from afc_drake.scenario import Scenario, robot_description
from afc_drake.systems.sample_hold import add_sampled_inputs


def joint_hold_setpoint(scenario: Scenario, plant, joints) -> tuple[np.ndarray, np.ndarray]:
    """The joint PD hold's set point on the controller's own ``plant``: the scenario's initial
    joint positions (rad) and the static torque that holds them there (N m)."""
    q0 = initial_positions(plant, scenario.plant, joints)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q0)
    robot = robot_description(scenario)
    return q0[models.joint_position_indices(plant, joints)], static_holding_torque(plant, context, robot)


def build_joint_hold(scenario: Scenario):
    """``joint_pd_hold`` / ``gravity_hold``: the temporary plant-check controllers."""
    robot = robot_description(scenario)
    plant = make_model_plant(robot)
    joints = robot.joint_names
    q0_joints, tau_hold = joint_hold_setpoint(scenario, plant, joints)
    c = scenario.controller
    gravity = c.kind == "gravity_hold"
    if gravity and robot.floating:
        raise ValueError(f"controller.kind: gravity_hold is for fixed-base robots only, not {robot.name}")
    extra = [c.extra_torque_nm.get(j, 0.0) for j in joints]
    system = JointHoldController(
        plant,
        joints,
        q0_joints=q0_joints,
        kp=0.0 if gravity else c.joint_pd.kp_nm_per_rad,
        kd=0.0 if gravity else c.joint_pd.kd_nms_per_rad,
        tau_ff=None if gravity else tau_hold,
        gravity=gravity,
        tau_extra=extra,
    )
    builder = DiagramBuilder()
    builder.AddNamedSystem("joint_hold", system)
    n = len(joints)
    held = add_sampled_inputs(builder, ["joint_position", "joint_velocity"], [n, n], 1.0 / c.rate_hz)
    builder.Connect(held["joint_position"], system.get_input_port(0))
    builder.Connect(held["joint_velocity"], system.get_input_port(1))
    builder.ExportOutput(system.get_output_port(), "joint_torque")
    diagram = builder.Build()
    diagram.set_name(f"controller_{c.kind}")
    return diagram


def build_identification_controller(scenario: Scenario):
    """``identification``: Eq. (18) excitation of the hung humanoid, one joint at a time."""
    robot = robot_description(scenario)
    plant = make_model_plant(robot, hung=True)
    joints = robot.joint_names
    c = scenario.controller
    builder = DiagramBuilder()
    system = builder.AddNamedSystem("excitation", ExcitationController(plant, joints, c.excitation))
    n = len(joints)
    held = add_sampled_inputs(builder, ["joint_position", "joint_velocity"], [n, n], 1.0 / c.rate_hz)
    builder.Connect(held["joint_position"], system.GetInputPort("joint_position"))
    builder.Connect(held["joint_velocity"], system.GetInputPort("joint_velocity"))
    builder.ExportOutput(system.GetOutputPort("joint_torque"), "joint_torque")
    builder.ExportOutput(system.GetOutputPort("joint_position_desired_rad"), "joint_position_desired_rad")
    diagram = builder.Build()
    diagram.set_name("controller_identification")
    return diagram


#: controller.kind -> function(scenario) -> controller Diagram.
CONTROLLER_BUILDERS = {
    "identification": build_identification_controller,
    "joint_pd_hold": build_joint_hold,
    "gravity_hold": build_joint_hold,
    "arm_task_space": build_arm_controller,
    "balance": build_balance_controller,
}


def build_controller(scenario: Scenario):
    return CONTROLLER_BUILDERS[scenario.controller.kind](scenario)


def start_from_measured_pose(scenario: Scenario, controller, context, joint_positions_rad) -> None:
    """A controller joining a robot that is already running (or, over LCM, one that stands off the
    scenario's initial pose: ``lcm.start_from_measured_pose``) starts its references from the
    robot's measured joint positions (``controller``: built by :func:`build_controller`;
    ``context``: the root context of the diagram that holds it, initialized). Controllers that latch their targets from the first
    measurement anyway need nothing."""
    if scenario.controller.kind == "balance":
        balance_start_from_measured_pose(controller, robot_description(scenario), context, joint_positions_rad)


def connect_by_name(builder, station, controller) -> None:
    """Wires every controller input to the station output of the same name, and the torque back.

    Raises if the controller asks for a signal the station does not have, or the station takes
    no joint torque (a ``command="current"`` station takes amperes).
    """
    for i in range(controller.num_input_ports()):
        port = controller.get_input_port(i)
        name = port.get_name()
        if not station.HasOutputPort(name):
            raise ValueError(f"controller input '{name}' has no station output of that name")
        builder.Connect(station.GetOutputPort(name), port)
    if not station.HasInputPort("joint_torque"):
        inputs = [station.get_input_port(i).get_name() for i in range(station.num_input_ports())]
        raise ValueError(f"the station has no 'joint_torque' input (N m) for the controller's torque; its inputs "
                         f"are {inputs} (a 'motor_current' station takes amperes: convert with the drive factors, "
                         f"plant.drives.torque_to_current)")
    builder.Connect(controller.GetOutputPort("joint_torque"), station.GetInputPort("joint_torque"))
