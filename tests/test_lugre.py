"""LuGre friction, Eq. (8): physics of the model and of its discrete update."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from afc_drake.plant.lugre import (
    LuGreArrays,
    LuGreJointFriction,
    LuGreParams,
    lugre_step,
    steady_state_torque,
    stribeck_curve,
)

H = 1e-3
KNEE = LuGreParams(coulomb_nm=7.5, stiction_nm=9.5, stribeck_velocity_radps=0.05,
                   sigma0_nm_per_rad=1e4, sigma1_nms_per_rad=5.0, viscous_nms_per_rad=5.0)


def arrays(*params):
    return LuGreArrays.from_params(list(params))


@pytest.mark.parametrize("qdot", [-1.0, -0.2, -0.05, -0.01, 0.003, 0.02, 0.05, 0.1, 0.5, 2.0])
def test_steady_state_torque_matches_stribeck_map(qdot):
    """At constant velocity the torque tends to sign(v) g(v) + sigma_2 v (within 1 %)."""
    p = arrays(KNEE)
    xi = np.zeros(1)
    for _ in range(20000):  # 20 s at 1 ms: far longer than the bristle time constant
        xi, tau = lugre_step(p, xi, np.array([qdot]), H)
    expected = np.sign(qdot) * stribeck_curve(p, np.array([qdot])) + p.sigma2 * qdot
    assert tau[0] == pytest.approx(expected[0], rel=0.01)
    assert steady_state_torque(p, np.array([qdot]))[0] == pytest.approx(expected[0])


def simulate_inertia(p, inertia, applied, seconds, h=H):
    """1-DoF joint: J qddot = applied(t) - tau_f, semi-implicit Euler with the LuGre step."""
    q = qdot = 0.0
    xi = np.zeros(1)
    qs, vs, taus = [], [], []
    for k in range(int(seconds / h)):
        xi, tau = lugre_step(p, xi, np.array([qdot]), h)
        qdot += h * (applied(k * h) - tau[0]) / inertia
        q += h * qdot
        qs.append(q), vs.append(qdot), taus.append(tau[0])
    return np.array(qs), np.array(vs), np.array(taus), xi[0]


def test_presliding_is_a_spring_below_stiction():
    """A torque below stiction, applied slowly, is carried by the bristle spring and nothing slides.

    Quasi-statically (8b) gives d xi / d q = 1 - sigma_0 xi / g with g ~ the stiction torque at
    creep speed, so holding a torque tau = sigma_0 xi needs the displacement
    q = -(g / sigma_0) ln(1 - tau / g): a (softening) spring of initial stiffness sigma_0,
    bounded for every tau below stiction.
    """
    p = arrays(KNEE)
    g = KNEE.stiction_nm
    finals = []
    for fraction in (0.3, 0.6, 0.9):
        torque = fraction * KNEE.coulomb_nm
        ramp_s = 2.0
        q, v, tau, xi = simulate_inertia(p, 0.3, lambda t: torque * min(t / ramp_s, 1.0), 3.0)
        expected_q = -(g / KNEE.sigma0_nm_per_rad) * np.log(1.0 - torque / g)
        assert q[-1] == pytest.approx(expected_q, rel=0.05)
        assert np.max(np.abs(q)) < 2.0 * g / KNEE.sigma0_nm_per_rad  # ~ pre-sliding deflection
        assert abs(v[-1]) < 1e-6  # at rest: nothing slides
        assert tau[-1] == pytest.approx(torque, rel=1e-3)  # the friction carries the whole torque
        assert xi == pytest.approx(torque / KNEE.sigma0_nm_per_rad, rel=1e-3)
        finals.append(q[-1])
    assert finals[0] < finals[1] < finals[2]


def test_step_torque_below_coulomb_comes_to_rest():
    """Applied as a step, the lightly damped bristles overshoot and slip a little, then stick."""
    p = arrays(KNEE)
    q, v, tau, _ = simulate_inertia(p, 0.3, lambda t: 0.9 * KNEE.coulomb_nm, 3.0)
    assert abs(v[-1]) < 1e-6 and abs(q[-1]) < 0.01
    assert tau[-1] == pytest.approx(0.9 * KNEE.coulomb_nm, rel=1e-3)


def test_slides_above_stiction():
    p = arrays(KNEE)
    q, v, _, _ = simulate_inertia(p, 0.3, lambda t: 1.2 * KNEE.stiction_nm, 1.0)
    assert q[-1] > 0.1 and v[-1] > 0.1


@pytest.mark.parametrize("amplitude_rad", [1e-4, 0.05, 0.5])
def test_friction_is_dissipative_over_a_cycle(amplitude_rad):
    """Prescribed q = A sin(w t): the work of friction on the joint, -int tau_f qdot dt, is < 0."""
    p = arrays(KNEE)
    w = 2 * np.pi
    xi = np.zeros(1)
    work_by_friction = 0.0
    steps = int(3 * 2 * np.pi / w / H)
    for k in range(steps):
        qdot = amplitude_rad * w * np.cos(w * k * H)
        xi, tau = lugre_step(p, xi, np.array([qdot]), H)
        if k * H >= 2 * np.pi / w:  # skip the first cycle (transient from xi = 0)
            work_by_friction -= tau[0] * qdot * H
    assert work_by_friction < 0
    # Sliding cycles dissipate at least the Coulomb work 4 alpha_0 A per cycle (x 2 cycles).
    if amplitude_rad >= 0.05:
        assert -work_by_friction > 0.9 * 2 * 4 * KNEE.coulomb_nm * amplitude_rad


def reference_solution(p, qdot_fn, seconds, h_fine=1e-5):
    """Fine-step reference of (8b): the same exact-exponential step at 10 us (100x finer)."""
    xi = np.zeros(1)
    n_fine = int(round(H / h_fine))
    xi_coarse = []
    for k in range(int(round(seconds / H))):
        for j in range(n_fine):
            xi, _ = lugre_step(p, xi, np.array([qdot_fn(k * H + (j + 0.5) * h_fine)]), h_fine)
        xi_coarse.append(xi[0])
    return np.array(xi_coarse)


@pytest.mark.parametrize("sigma0", [1e3, 1e4, 1e5])
def test_discrete_update_finite_and_accurate_at_1ms(sigma0):
    """The 1 ms update stays finite and tracks a 1 us reference for bristle stiffness up to 1e5."""
    params = LuGreParams(coulomb_nm=5.0, stiction_nm=6.5, stribeck_velocity_radps=0.05,
                         sigma0_nm_per_rad=sigma0, sigma1_nms_per_rad=5.0, viscous_nms_per_rad=3.0)
    p = arrays(params)
    qdot_fn = lambda t: 0.3 * np.sin(2 * np.pi * t / 0.5)  # crosses zero twice in 0.5 s  # noqa: E731
    seconds = 0.6
    xi_ref = reference_solution(p, qdot_fn, seconds)
    xi = np.zeros(1)
    xi_1ms = []
    for k in range(int(round(seconds / H))):
        xi, tau = lugre_step(p, xi, np.array([qdot_fn((k + 0.5) * H)]), H)
        assert np.all(np.isfinite(xi)) and np.all(np.isfinite(tau))
        xi_1ms.append(xi[0])
    # Deflection torque sigma_0 xi within 2 % of the stiction torque of the reference, everywhere.
    err_nm = sigma0 * np.abs(np.array(xi_1ms) - xi_ref)
    assert err_nm.max() < 0.02 * params.stiction_nm


def test_system_matches_pure_function_and_keeps_state_in_context():
    system = LuGreJointFriction([KNEE, KNEE], H)
    c1, c2 = system.CreateDefaultContext(), system.CreateDefaultContext()
    system.get_input_port().FixValue(c1, [0.4, -0.4])
    system.get_input_port().FixValue(c2, [0.0, 0.0])
    Simulator(system, c1).AdvanceTo(0.5)
    Simulator(system, c2).AdvanceTo(0.5)
    expected = steady_state_torque(arrays(KNEE, KNEE), np.array([0.4, -0.4]))
    np.testing.assert_allclose(system.GetOutputPort("friction_torque").Eval(c1), expected, rtol=1e-3)
    np.testing.assert_allclose(system.GetOutputPort("friction_torque").Eval(c2), [0.0, 0.0], atol=1e-12)
    assert not system.HasDirectFeedthrough(0, 1)  # deflection output depends on state only


def test_scale_change_multiplies_friction_from_its_time():
    system = LuGreJointFriction([KNEE], H, scale_changes=[(0.5, 2.0)])
    context = system.CreateDefaultContext()
    system.get_input_port().FixValue(context, [0.5])
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.45)
    before = system.GetOutputPort("friction_torque").Eval(context)[0]
    simulator.AdvanceTo(1.0)
    after = system.GetOutputPort("friction_torque").Eval(context)[0]
    assert before == pytest.approx(steady_state_torque(arrays(KNEE), np.array([0.5]))[0], rel=1e-3)
    assert after == pytest.approx(2 * before, rel=1e-3)


def test_invalid_parameters_name_the_field():
    with pytest.raises(ValueError, match=r"joint\.coulomb_nm"):
        LuGreParams(coulomb_nm=-1.0).validate("joint")
    with pytest.raises(ValueError, match=r"joint\.stiction_nm"):
        LuGreParams(coulomb_nm=5.0, stiction_nm=4.0).validate("joint")


def test_step_limits_and_the_systems_cache():
    """A frictionless joint gives no torque and a pure spring ``xi + qdot h``; ``qdot = 0`` keeps
    the deflection; the system's cache holds `lugre_step`'s numbers, with and without a friction
    scale change."""
    rng = np.random.default_rng(5)
    params = [KNEE, LuGreParams(), KNEE.scaled(0.0), KNEE.scaled(2.0)] * 3
    p = arrays(*params)
    frictionless = np.arange(len(params)) % 4 == 2
    for scale_velocity in (1e-4, 1e-2, 1.0):
        qdot = scale_velocity * rng.standard_normal(len(params))
        qdot[::5] = 0.0
        xi = 1e-4 * rng.standard_normal(len(params))
        xi_next, tau = lugre_step(p, xi, qdot, H)
        assert np.all(np.isfinite(xi_next)) and np.all(np.isfinite(tau))
        assert np.all(tau[frictionless] == 0.0)
        np.testing.assert_allclose(xi_next[frictionless], (xi + qdot * H)[frictionless], rtol=1e-12)
        np.testing.assert_array_equal(xi_next[qdot == 0.0], xi[qdot == 0.0])

    qdot = 0.05 * rng.standard_normal(len(params))
    for scale_changes, t in (((), 0.0), (((0.5, 3.0),), 0.7)):
        system = LuGreJointFriction(params, H, scale_changes=list(scale_changes))
        context = system.CreateDefaultContext()
        context.SetTime(t)
        system.get_input_port().FixValue(context, qdot)
        xi = 1e-5 * rng.standard_normal(len(params))
        system.set_deflection(context, xi)
        expected = lugre_step(system.params(context), xi, qdot, H)[1]
        np.testing.assert_allclose(system.GetOutputPort("friction_torque").Eval(context), expected,
                                   rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(system.GetOutputPort("bristle_deflection").Eval(context), xi, rtol=0, atol=0)
