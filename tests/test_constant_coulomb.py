"""The ``constant_coulomb`` compensator mode (afc_drake/friction/constant_coulomb.py).

Its compensation is the Coulomb level times the sign of the measured joint velocity (positive
along the motion: it adds the friction the joint loses), zero at rest; it adapts nothing; and,
registered once in afc_drake/friction/modes.py, it is a scenario's mode like the others: the
balance controller builds it and its exported ``compensation_torque_nm`` carries that torque,
added to the controller's own (TSID) torque in ``joint_torque``.
"""

import numpy as np
import pytest
from gains import compensator
from pydrake.systems.analysis import Simulator

from afc_drake.controllers.build import build_controller
from afc_drake.friction.constant_coulomb import ConstantCoulombCompensator
from afc_drake.friction.modes import ADAPTIVE_MODES, COMPENSATOR_MODES, compensator_mode
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.plant.station import initial_positions
from afc_drake.robot import models, resources
from afc_drake.scenario import ScenarioError, load_scenario, robot_description

JOINTS = ("a", "b", "c")
CONFIG = compensator(coulomb_nm=1.5, coulomb_nm_by_joint={"b": 2.5},
                           theta_c0_nm=7.0, viscous_nm_s_per_rad=0.9)  # neither is read by this mode


def compensation(system, qdot):
    context = system.CreateDefaultContext()
    system.GetInputPort("joint_velocity").FixValue(context, qdot)
    return {name: system.GetOutputPort(name).Eval(context) for name in ("compensation_torque", "theta_hat", "u")}


def test_the_compensation_is_the_coulomb_level_times_the_sign_of_the_joint_velocity():
    system = ConstantCoulombCompensator(JOINTS, CONFIG, 0.005)
    out = compensation(system, np.array([0.3, -2.0, 1e-6]))
    # Along the motion, whatever the speed: a, c move forward, b backward.
    np.testing.assert_array_equal(out["compensation_torque"], [1.5, -2.5, 1.5])
    np.testing.assert_array_equal(out["theta_hat"], [1.5, 2.5, 1.5, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(out["u"], np.zeros(3))


def test_a_joint_at_rest_gets_no_compensation():
    out = compensation(ConstantCoulombCompensator(JOINTS, CONFIG), np.array([0.0, 0.0, -0.4]))
    np.testing.assert_array_equal(out["compensation_torque"], [0.0, 0.0, -1.5])


def test_it_adapts_nothing_and_reads_only_the_joint_velocity():
    system = ConstantCoulombCompensator(JOINTS, CONFIG)
    assert system.num_input_ports() == 1 and system.num_discrete_state_groups() == 0
    assert system.HasDirectFeedthrough(0, system.GetOutputPort("compensation_torque").get_index())
    assert not system.HasDirectFeedthrough(0, system.GetOutputPort("theta_hat").get_index())
    assert not system.HasDirectFeedthrough(0, system.GetOutputPort("u").get_index())
    registration = compensator_mode("constant_coulomb")
    assert registration.inputs == ("joint_velocity",) and not registration.adapts
    assert "constant_coulomb" in COMPENSATOR_MODES and "constant_coulomb" not in ADAPTIVE_MODES


def test_a_negative_coulomb_level_is_refused():
    with pytest.raises(ValueError, match="coulomb_nm"):
        ConstantCoulombCompensator(JOINTS, compensator(coulomb_nm=-1.0))
    with pytest.raises(ScenarioError, match="compensator_gains.coulomb_nm"):
        load_scenario(resources.scenario_path("squat"),
                      "{controller: {compensator: constant_coulomb, compensator_gains: {coulomb_nm: -1.0}}}")


def test_the_balance_controller_builds_it_and_exports_its_torque():
    scenario = load_scenario(resources.scenario_path("squat"), (
        "{controller: {compensator: constant_coulomb, compensator_gains: {coulomb_nm: 1.2}}}"))
    robot = robot_description(scenario)
    joints = list(robot.joint_names)
    scenario.controller.compensator_gains.coulomb_nm_by_joint = {joints[0]: 3.0}
    controller = build_controller(scenario)
    context = controller.CreateDefaultContext()
    plant = make_model_plant(robot)
    q0 = initial_positions(plant, scenario.plant, robot.joint_names)[models.joint_position_indices(plant, joints)]
    qdot = np.where(np.arange(len(joints)) % 3 == 0, 0.2, np.where(np.arange(len(joints)) % 3 == 1, -0.05, 0.0))
    measured = {"joint_position": q0, "joint_velocity": qdot, "imu_angular_velocity": np.zeros(3),
                "imu_linear_acceleration": np.array([0.0, 0.0, 9.81])}
    for i in range(controller.num_input_ports()):
        port = controller.get_input_port(i)
        port.FixValue(context, measured.get(port.get_name(), np.zeros(port.size())))
    simulator = Simulator(controller, context)
    simulator.Initialize()  # the controller samples its inputs at initialization
    level = np.full(len(joints), 1.2)
    level[0] = 3.0
    expected = level * np.sign(qdot)
    compensation = controller.GetOutputPort("compensation_torque_nm").Eval(context)
    np.testing.assert_allclose(compensation, expected, rtol=0, atol=1e-12)
    assert np.count_nonzero(compensation) == np.count_nonzero(qdot) > 0
    np.testing.assert_allclose(controller.GetOutputPort("joint_torque").Eval(context),
                               controller.GetOutputPort("tsid_torque_nm").Eval(context) + expected,
                               rtol=0, atol=1e-9)
