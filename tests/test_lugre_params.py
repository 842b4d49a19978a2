"""LuGre parameters and the friction system's set-up (afc_drake/plant/lugre.py).

Validation names the offending key; scaling multiplies every friction torque (and the bristle
stiffness, so the pre-sliding deflection alpha_0 / sigma_0 is kept) but not the Stribeck velocity;
the system's ports, its time step, parameter replacement and scheduled friction changes.
"""

import math

import numpy as np
import pytest

from afc_drake.plant.lugre import (
    LuGreArrays,
    LuGreJointFriction,
    LuGreParams,
    lugre_step,
    parameter_rows,
    steady_state_torque,
)

P = LuGreParams(coulomb_nm=2.0, stiction_nm=3.0, stribeck_velocity_radps=0.1, sigma0_nm_per_rad=1.0e3,
                sigma1_nms_per_rad=2.0, viscous_nms_per_rad=1.0)
Q = LuGreParams(coulomb_nm=6.0, stiction_nm=6.5, stribeck_velocity_radps=0.02, sigma0_nm_per_rad=4.0e4,
                sigma1_nms_per_rad=0.0, viscous_nms_per_rad=0.0)


@pytest.mark.parametrize("changes", [
    {},
    {"sigma1_nms_per_rad": 0.0, "viscous_nms_per_rad": 0.0},  # no damping, no viscous friction
    {"stiction_nm": 2.0},  # stiction = Coulomb: no Stribeck peak
])
def test_physical_parameters_are_accepted(changes):
    LuGreParams(**{**P.__dict__, **changes}).validate("plant.friction.knee")


@pytest.mark.parametrize("changes, message", [
    ({"sigma1_nms_per_rad": -0.1}, r"knee\.sigma1_nms_per_rad must be finite and >= 0, got -0\.1"),
    ({"viscous_nms_per_rad": float("nan")}, r"knee\.viscous_nms_per_rad must be finite and >= 0, got nan"),
    ({"sigma1_nms_per_rad": float("inf")}, r"knee\.sigma1_nms_per_rad must be finite"),
    ({"coulomb_nm": 0.0}, r"knee\.coulomb_nm must be > 0, got 0\.0"),
    ({"stribeck_velocity_radps": 0.0}, r"knee\.stribeck_velocity_radps must be > 0, got 0\.0"),
    ({"sigma0_nm_per_rad": 0.0}, r"knee\.sigma0_nm_per_rad must be > 0, got 0\.0"),
    ({"stiction_nm": 1.5}, r"knee\.stiction_nm \(1\.5\) must be >= coulomb_nm \(2\.0\)"),
])
def test_bad_parameters_raise_naming_the_key(changes, message):
    with pytest.raises(ValueError, match=message):
        LuGreParams(**{**P.__dict__, **changes}).validate("plant.friction.knee")


def test_scaled_params_scale_every_torque_and_the_stiffness_but_not_the_stribeck_velocity():
    assert P.scaled(0.5) == LuGreParams(coulomb_nm=1.0, stiction_nm=1.5, stribeck_velocity_radps=0.1,
                                        sigma0_nm_per_rad=500.0, sigma1_nms_per_rad=1.0,
                                        viscous_nms_per_rad=0.5)


def test_arrays_from_params_stack_the_joints():
    a = LuGreArrays.from_params([P, Q])
    np.testing.assert_array_equal(a.alpha0, [2.0, 6.0])
    np.testing.assert_array_equal(a.alpha1, [1.0, 0.5])  # stiction minus Coulomb
    np.testing.assert_array_equal(a.qdot_s, [0.1, 0.02])
    np.testing.assert_array_equal(a.sigma0, [1.0e3, 4.0e4])
    np.testing.assert_array_equal(a.sigma1, [2.0, 0.0])
    np.testing.assert_array_equal(a.sigma2, [1.0, 0.0])


def test_scaled_arrays():
    a = LuGreArrays.from_params([P, Q]).scaled(2.0)
    np.testing.assert_array_equal(a.alpha0, [4.0, 12.0])
    np.testing.assert_array_equal(a.alpha1, [2.0, 1.0])
    np.testing.assert_array_equal(a.qdot_s, [0.1, 0.02])  # a velocity: not scaled
    np.testing.assert_array_equal(a.sigma0, [2.0e3, 8.0e4])
    np.testing.assert_array_equal(a.sigma1, [4.0, 0.0])
    np.testing.assert_array_equal(a.sigma2, [2.0, 0.0])
    # Steady sliding friction doubles at every speed.
    base = LuGreArrays.from_params([P, Q])
    qdot = np.array([0.05, -0.3])
    np.testing.assert_allclose(steady_state_torque(a, qdot), 2.0 * steady_state_torque(base, qdot), rtol=1e-14)


def test_a_single_joint_step_takes_scalars():
    """One joint, scalar deflection and velocity: the same step as with 1-vectors."""
    p = LuGreArrays.from_params([P])
    xi, tau = lugre_step(p, 1e-4, 0.2, 1e-3)
    xi_v, tau_v = lugre_step(p, np.array([1e-4]), np.array([0.2]), 1e-3)
    assert xi.shape == tau.shape == (1,)
    np.testing.assert_array_equal(xi, xi_v)
    np.testing.assert_array_equal(tau, tau_v)


def test_the_small_step_branch_is_the_exact_solution():
    """For a h <= 1e-12 the update uses phi = 1 - a h / 2 for (1 - e^{-a h}) / (a h): to rounding,
    the exact pre-sliding solution xi(h) = qdot h (1 - e^{-a h}) / (a h) from xi = 0."""
    p = LuGreArrays.from_params([P])
    h, qdot = 1e-3, 1e-12
    g = 2.0 + 1.0 * math.exp(-((qdot / 0.1) ** 2))
    ah = 1.0e3 * qdot / g * h  # 3.3e-13
    assert ah < 1e-12
    xi, _ = lugre_step(p, np.zeros(1), np.array([qdot]), h)
    assert xi[0] == pytest.approx(qdot * h * math.expm1(-ah) / -ah, rel=1e-15, abs=0.0)  # xi ~ 1e-15 rad


H = 1e-3


def friction(params, scale_changes=()):
    system = LuGreJointFriction(params, H, scale_changes=scale_changes)
    context = system.CreateDefaultContext()
    return system, context


def test_ports_of_the_friction_system():
    system, _ = friction([P, Q])
    assert [system.get_input_port(i).get_name() for i in range(system.num_input_ports())] == ["joint_velocity"]
    assert system.get_input_port().size() == 2
    names = [system.get_output_port(i).get_name() for i in range(system.num_output_ports())]
    assert names == ["friction_torque", "bristle_deflection"]


@pytest.mark.parametrize("h", [0.0, -1e-3])
def test_a_non_positive_time_step_raises(h):
    with pytest.raises(ValueError, match=r"plant\.time_step_s must be > 0, got"):
        LuGreJointFriction([P], h)


def test_set_params_replaces_the_friction_in_the_context():
    """Sliding fast (bristle at its steady deflection), the torque is the steady-state one of the
    parameters set, here twice the nominal."""
    system, context = friction([P, Q])
    qdot = np.array([0.5, -0.4])
    system.get_input_port().FixValue(context, qdot)
    doubled = LuGreArrays.from_params([P, Q]).scaled(2.0)
    system.set_params(context, doubled)
    np.testing.assert_array_equal(system.params(context).alpha0, doubled.alpha0)
    xi_ss = np.sign(qdot) * np.array([2.0 + 1.0 * math.exp(-25.0), 6.0 + 0.5 * math.exp(-400.0)]) / [1.0e3, 4.0e4]
    system.set_deflection(context, xi_ss)  # the deflection is the same (alpha_0 / sigma_0 kept)
    np.testing.assert_allclose(system.get_output_port(0).Eval(context), steady_state_torque(doubled, qdot),
                               rtol=1e-9)


@pytest.mark.parametrize("time_s, scale", [(0.0, 1.0), (0.99, 1.0), (1.0, 2.0), (1.5, 2.0), (3.0, 0.5), (9.0, 0.5)])
def test_friction_scale_applies_from_its_time_on(time_s, scale):
    system, context = friction([P], scale_changes=[(3.0, 0.5), (1.0, 2.0)])  # any order
    assert system.scale_at(time_s) == scale
    context.SetTime(time_s)
    np.testing.assert_allclose(system.params(context).alpha0, [2.0 * scale])
    np.testing.assert_allclose(parameter_rows(system.params(context))[:, 0],
                               parameter_rows(LuGreArrays.from_params([P.scaled(scale)]))[:, 0], rtol=1e-15)


@pytest.mark.parametrize("scale_changes, recomputed", [((), False), (((1.0, 2.0),), True)])
def test_the_torque_is_recomputed_with_time_only_under_scheduled_changes(scale_changes, recomputed):
    """The step (and its torque) is computed once per (deflection, velocity, parameters); the time
    enters only when the friction is scheduled to change."""
    system, context = friction([P, Q], scale_changes)
    system.get_input_port().FixValue(context, [0.1, -0.2])
    port = system.GetOutputPort("friction_torque")
    port.Eval(context)
    context.SetTime(0.5)
    assert port.cache_entry().is_out_of_date(context) is recomputed
    port.Eval(context)
    system.get_input_port().FixValue(context, [0.1, -0.3])
    assert port.cache_entry().is_out_of_date(context)
