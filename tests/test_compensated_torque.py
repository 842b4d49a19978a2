"""The compensator in a controller diagram (``add_compensated_torque``, ``TorqueSum``), Eq. (15).

``tau = torque + tau^c + tau^s``: the diagram's ``joint_torque`` is the controller's own torque plus
the compensation of the chosen mode, worked out here by hand from Eq. (12)-(16) on fixed inputs;
the exported ports are the ones docs/architecture.md lists, with their sizes.
"""

import math

import numpy as np
import pytest
from gains import compensator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from afc_drake.friction.compensator import LUGRE_MODES as COMPENSATOR_MODES
from afc_drake.friction.compensator import TorqueSum
from afc_drake.friction.modes import add_compensated_torque

PERIOD_S = 0.004  # not the default 0.005: the period must be passed on
JOINTS = ("a", "b", "c")
S = np.array([0.1, -0.2, 0.0])  # sliding variable, rad/s
QDOT = np.array([0.5, -1.0, 0.02])  # joint velocity, rad/s
TORQUE = np.array([10.0, -3.0, 0.5])  # the controller's own torque, N m
CONFIG = compensator(
    theta_c0_nm=2.0, theta_c0_nm_by_joint={"c": 4.0}, theta_s0=3.0, k_p=0.5, gamma_1=0.8, lambda_=50.0,
    s_0=0.05, coulomb_nm=1.5, coulomb_nm_by_joint={"b": 2.5}, viscous_nm_s_per_rad=0.4,
    coulomb_velocity_band_rad_per_s=0.04)
THETA_0 = np.array([2.0, 2.0, 4.0, 3.0, 3.0, 3.0])  # [theta_c; theta_s]
TRUE_FRICTION = np.array([1.0, -2.0, 0.25])
EXPORTED = ["joint_torque", "compensation_torque_nm", "theta_hat", "u", "sliding_variable_radps"]


def build(mode, config=CONFIG):
    builder = DiagramBuilder()
    sources = {name: builder.AddNamedSystem(name, ConstantVectorSource(value)).get_output_port()
               for name, value in (("s", S), ("qdot", QDOT), ("torque", TORQUE))}
    add_compensated_torque(builder, joint_names=JOINTS, mode=mode, config=config, period_s=PERIOD_S,
                           sliding_variable=sources["s"], joint_velocity=sources["qdot"],
                           torque=sources["torque"])
    return builder.Build()


def hand_u(mode):
    """The direction u of Eq. (16) (u_2 = 0 at the start) or -sign(s); zero otherwise."""
    if mode == "first_order":
        return -np.sign(S)
    if mode == "hosm":
        c = CONFIG
        return np.array([-c.gamma_1 * math.sqrt(min(abs(s), c.s_0)) * math.tanh(c.lambda_ * s) for s in S])
    return np.zeros(3)


def hand_compensation(mode):
    if mode == "none":
        return np.zeros(3)
    if mode == "coulomb_viscous":
        coulomb = np.array([1.5, 2.5, 1.5])
        return np.array([c * math.tanh(v / 0.04) + 0.4 * v for c, v in zip(coulomb, QDOT)])
    if mode == "oracle":
        return TRUE_FRICTION
    # Eq. (12), (15): tau^c = u (theta_c + theta_s |qdot|), tau^s = -K_P s
    u = hand_u(mode)
    return u * (THETA_0[:3] + THETA_0[3:] * np.abs(QDOT)) - 0.5 * S


@pytest.mark.parametrize("mode", COMPENSATOR_MODES)
def test_the_diagram_adds_the_compensation_of_its_mode(mode):
    diagram = build(mode)
    outputs = [diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())]
    assert outputs == EXPORTED
    assert [diagram.GetOutputPort(name).size() for name in EXPORTED] == [3, 3, 6, 3, 3]
    inputs = [diagram.get_input_port(i).get_name() for i in range(diagram.num_input_ports())]
    # Only the comparison mode reads the plant's true friction.
    assert inputs == (["ground_truth_friction_torque"] if mode == "oracle" else [])
    assert diagram.HasSubsystemNamed("friction_compensator") and diagram.HasSubsystemNamed("torque_sum")
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    if mode == "oracle":
        diagram.GetInputPort("ground_truth_friction_torque").FixValue(context, TRUE_FRICTION)
    simulator.Initialize()  # samples the true friction (the hold samples at initialization)

    def out(name):
        return diagram.GetOutputPort(name).Eval(context)

    compensation = hand_compensation(mode)
    np.testing.assert_allclose(out("compensation_torque_nm"), compensation, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out("joint_torque"), TORQUE + compensation, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out("theta_hat"), THETA_0, rtol=0, atol=0)
    np.testing.assert_allclose(out("u"), hand_u(mode), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(out("sliding_variable_radps"), S)


def test_the_oracle_samples_the_true_friction_at_the_controller_period():
    diagram = build("oracle")
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    port = diagram.GetInputPort("ground_truth_friction_torque")
    port.FixValue(context, TRUE_FRICTION)
    simulator.AdvanceTo(0.5 * PERIOD_S)  # sampled at 0
    port.FixValue(context, 2.0 * TRUE_FRICTION)
    simulator.AdvanceTo(0.9 * PERIOD_S)  # held until the next sample
    np.testing.assert_allclose(diagram.GetOutputPort("joint_torque").Eval(context), TORQUE + TRUE_FRICTION)
    simulator.AdvanceTo(1.1 * PERIOD_S)  # sampled at h
    np.testing.assert_allclose(diagram.GetOutputPort("joint_torque").Eval(context), TORQUE + 2.0 * TRUE_FRICTION)


def test_the_adaptive_mode_updates_theta_at_the_controller_period():
    """First order, held inputs: each update moves theta by -h Gamma Y^T s, Eq. (14b):
    theta_c by -h gamma_c u_i s_i = +h gamma_c |s_i|, theta_s by |qdot_i| times that (gamma_s)."""
    config = compensator(theta_c0_nm=2.0, theta_s0=3.0, gamma_c=10.0, gamma_s=4.0)
    diagram = build("first_order", config)
    simulator = Simulator(diagram)
    simulator.Initialize()
    simulator.AdvanceTo(2.5 * PERIOD_S)  # updates at 0, h and 2h
    theta = diagram.GetOutputPort("theta_hat").Eval(simulator.get_context())
    expected_c = 2.0 + 3 * PERIOD_S * 10.0 * np.abs(S)
    expected_s = 3.0 + 3 * PERIOD_S * 4.0 * np.abs(S) * np.abs(QDOT)
    np.testing.assert_allclose(theta, np.concatenate([expected_c, expected_s]), rtol=1e-12)


@pytest.mark.parametrize("size", [1, 4])
def test_torque_sum_adds_its_two_inputs(size):
    system = TorqueSum(size)
    assert [system.get_input_port(i).get_name() for i in range(system.num_input_ports())] == [
        "torque", "compensation_torque"]
    assert [system.get_input_port(i).size() for i in range(2)] == [size, size]
    assert system.num_output_ports() == 1
    assert system.get_output_port().get_name() == "joint_torque"
    assert system.get_output_port().size() == size
    context = system.CreateDefaultContext()
    a, b = np.arange(size) + 1.5, -3.0 * np.arange(size) + 0.25
    system.GetInputPort("torque").FixValue(context, a)
    system.GetInputPort("compensation_torque").FixValue(context, b)
    np.testing.assert_array_equal(system.get_output_port().Eval(context), a + b)
    for i in range(2):
        assert system.HasDirectFeedthrough(i, 0)


def test_torque_sum_depends_on_its_inputs_only():
    """The sum is not recomputed when only the time changes (so neither is anything downstream of
    it, the drives' Python model), only when an input does."""
    system = TorqueSum(2)
    context = system.CreateDefaultContext()
    system.GetInputPort("torque").FixValue(context, [1.0, 2.0])
    system.GetInputPort("compensation_torque").FixValue(context, [0.5, 0.5])
    entry = system.get_output_port().cache_entry()
    system.get_output_port().Eval(context)
    context.SetTime(0.25)
    assert not entry.is_out_of_date(context)
    system.GetInputPort("compensation_torque").FixValue(context, [0.5, 1.5])
    assert entry.is_out_of_date(context)
    np.testing.assert_array_equal(system.get_output_port().Eval(context), [1.5, 3.5])
