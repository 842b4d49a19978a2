"""The drives (afc_drake/plant/drives.py): commanded torque -> current -> joint torque.

A torque command is turned into a current with the nominal torque-per-amp factor k_nom and
saturated at i_max = effort_limit / k_nom; the joint receives k_true = k_nom (1 + error) times that
current. With ``command="current"`` the current is commanded directly (the LCM bridge).
"""

import numpy as np
import pytest

from afc_drake.plant.drives import (
    ActuatorConfig,
    ActuatorModel,
    current_to_torque,
    torque_to_current,
)

JOINTS = ["a", "b", "c"]
K_NOM = np.array([10.0, 20.0, 5.0])  # N m / A
EFFORT = np.array([50.0, 100.0, 10.0])  # N m: i_max = 5, 5, 2 A


def drive(config=None, command="torque"):
    return ActuatorModel(JOINTS, K_NOM, EFFORT, config or ActuatorConfig(), command=command)


def outputs(system, command):
    context = system.CreateDefaultContext()
    system.get_input_port().FixValue(context, np.asarray(command, float))
    return (system.GetOutputPort("motor_current").Eval(context).copy(),
            system.GetOutputPort("applied_torque").Eval(context).copy())


@pytest.mark.parametrize("tau, expected_a", [
    ([30.0, -40.0, 5.0], [3.0, -2.0, 1.0]),  # within the limits: tau / k_nom
    ([400.0, 300.0, 100.0], [5.0, 5.0, 2.0]),  # capped at +i_max
    ([-400.0, -300.0, -100.0], [-5.0, -5.0, -2.0]),  # and at -i_max
    ([50.0, -100.0, 10.0], [5.0, -5.0, 2.0]),  # exactly the effort limit
])
def test_torque_to_current_saturates_symmetrically(tau, expected_a):
    np.testing.assert_allclose(torque_to_current(tau, K_NOM, EFFORT / K_NOM), expected_a, rtol=1e-15)


def test_current_to_torque():
    np.testing.assert_allclose(current_to_torque([1.0, -2.0, 0.5], K_NOM), [10.0, -40.0, 2.5])


@pytest.mark.parametrize("config, k_true", [
    (ActuatorConfig(), K_NOM),
    (ActuatorConfig(torque_factor_error=0.2), 1.2 * K_NOM),
    (ActuatorConfig(torque_factor_error=-0.5), 0.5 * K_NOM),
    # A per-joint value overrides the common one for its joint only.
    (ActuatorConfig(torque_factor_error=0.2, torque_factor_error_per_joint={"b": -0.1}),
     K_NOM * [1.2, 0.9, 1.2]),
])
def test_the_joint_receives_the_true_factor_times_the_current(config, k_true):
    current, applied = outputs(drive(config), [30.0, -400.0, 5.0])
    np.testing.assert_allclose(current, [3.0, -5.0, 1.0], rtol=1e-15)  # nominal factors, capped
    np.testing.assert_allclose(applied, k_true * current, rtol=1e-15)


def test_factor_errors_per_joint():
    config = ActuatorConfig(torque_factor_error=0.2, torque_factor_error_per_joint={"c": 0.05})
    np.testing.assert_array_equal(config.factor_errors(JOINTS), [0.2, 0.2, 0.05])


def test_current_command_is_saturated_and_applied_with_the_true_factor():
    system = drive(ActuatorConfig(torque_factor_error=0.1), command="current")
    assert system.get_input_port().get_name() == "motor_current"
    assert system.get_input_port().size() == 3
    current, applied = outputs(system, [3.0, -7.0, 6.0])
    np.testing.assert_allclose(current, [3.0, -5.0, 2.0], rtol=1e-15)  # i_max = 5, 5, 2 A
    np.testing.assert_allclose(applied, 1.1 * K_NOM * current, rtol=1e-15)


@pytest.mark.parametrize("command", ["torque", "current"])
def test_ports_and_properties(command):
    system = drive(command=command)
    assert system.num_input_ports() == 1
    assert system.get_input_port().get_name() == ("joint_torque" if command == "torque" else "motor_current")
    outputs_ = [system.get_output_port(i).get_name() for i in range(system.num_output_ports())]
    assert outputs_ == ["applied_torque", "motor_current"]
    assert all(system.get_output_port(i).size() == 3 for i in range(2))
    np.testing.assert_array_equal(system.nominal_torque_per_amp_nm, K_NOM)
    np.testing.assert_array_equal(system.current_limit_a, [5.0, 5.0, 2.0])
    # Both outputs follow the command and only it: not the time, not any state.
    for i in range(2):
        assert system.HasDirectFeedthrough(0, i)


@pytest.mark.parametrize("command", ["torque", "current"])
def test_a_non_finite_command_switches_that_motor_off(command):
    current, applied = outputs(drive(ActuatorConfig(torque_factor_error=0.2), command=command),
                               [np.nan, np.inf, -1.0])
    expected = [0.0, 0.0, -0.2] if command == "torque" else [0.0, 0.0, -1.0]
    np.testing.assert_allclose(current, expected, rtol=1e-15)
    np.testing.assert_allclose(applied, 1.2 * K_NOM * np.asarray(expected), rtol=1e-15)


def test_unknown_command_kind_raises():
    with pytest.raises(ValueError, match="command must be 'torque' or 'current', got 'amps'"):
        drive(command="amps")


def test_unknown_joint_raises_naming_it_and_the_joints():
    config = ActuatorConfig(torque_factor_error_per_joint={"knee": 0.1, "a": 0.0})
    with pytest.raises(ValueError, match=r"torque_factor_error_per_joint: unknown joint\(s\) \['knee'\]; "
                                         r"joints are \['a', 'b', 'c'\]"):
        config.validate(JOINTS)
    with pytest.raises(ValueError, match="knee"):
        drive(config)


@pytest.mark.parametrize("config, key", [
    (ActuatorConfig(torque_factor_error=-1.0), "torque_factor_error"),  # no torque at all
    (ActuatorConfig(torque_factor_error=-1.5), "torque_factor_error"),  # reversed torque
    (ActuatorConfig(torque_factor_error=float("nan")), "torque_factor_error"),
    (ActuatorConfig(torque_factor_error=float("inf")), "torque_factor_error"),
    (ActuatorConfig(torque_factor_error_per_joint={"b": -1.0}), r"torque_factor_error_per_joint\.b"),
    (ActuatorConfig(torque_factor_error_per_joint={"c": float("nan")}), r"torque_factor_error_per_joint\.c"),
])
def test_a_bad_factor_error_raises_naming_the_key(config, key):
    with pytest.raises(ValueError, match=rf"plant\.actuator\.{key} must be finite and > -1, got"):
        config.validate(JOINTS)


@pytest.mark.parametrize("error", [-0.999, 0.0, 3.0])
def test_factor_errors_above_minus_one_are_accepted(error):
    ActuatorConfig(torque_factor_error=error, torque_factor_error_per_joint={"a": error}).validate(JOINTS)


@pytest.mark.parametrize("command", ["torque", "current"])
def test_the_outputs_are_recomputed_only_when_the_command_changes(command):
    """Not at every plant step (time): the drives' outputs depend on the command alone."""
    system = drive(command=command)
    context = system.CreateDefaultContext()
    system.get_input_port().FixValue(context, [1.0, 2.0, 3.0])
    for i in range(2):
        system.get_output_port(i).Eval(context)
    context.SetTime(0.5)
    assert not any(system.get_output_port(i).cache_entry().is_out_of_date(context) for i in range(2))
    system.get_input_port().FixValue(context, [1.0, 2.0, 4.0])
    assert all(system.get_output_port(i).cache_entry().is_out_of_date(context) for i in range(2))
