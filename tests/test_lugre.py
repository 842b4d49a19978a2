"""LuGre friction, Eq. (8): physics of the model and of its discrete update."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from scipy.integrate import solve_ivp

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
#: models/reemc_c/drives.yaml's hip yaw: more viscous than bristle damping.
HIP_YAW = LuGreParams(coulomb_nm=6.0, stiction_nm=7.5, stribeck_velocity_radps=0.05,
                      sigma0_nm_per_rad=1e4, sigma1_nms_per_rad=5.0, viscous_nms_per_rad=8.0)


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


def continuous_reference(params: LuGreParams, qdot_fn, seconds):
    """An independent integration of Eq. (8) with SciPy: (8b) by Radau (implicit, for the stiff
    bristle) at tight tolerance with the velocity varying continuously, and (8a) evaluated on its
    dense output. Returns ``(xi(t), tau_f(t))`` as functions of time."""
    a0, a1 = params.coulomb_nm, params.stiction_nm - params.coulomb_nm
    qs, s0 = params.stribeck_velocity_radps, params.sigma0_nm_per_rad
    s1, s2 = params.sigma1_nms_per_rad, params.viscous_nms_per_rad

    def rate(v):  # sigma_0 k(qdot), Eq. (8c)
        return s0 * np.abs(v) / (a0 + a1 * np.exp(-np.square(v / qs)))

    solution = solve_ivp(lambda t, x: qdot_fn(t) - rate(qdot_fn(t)) * x, (0.0, seconds), [0.0],
                         method="Radau", jac=lambda t, x: [[-rate(qdot_fn(t))]],
                         rtol=1e-10, atol=1e-13, dense_output=True)
    assert solution.success

    def xi(t):
        return solution.sol(t)[0]

    def tau(t):
        v = qdot_fn(t)
        xi_dot = v - rate(v) * xi(t)  # Eq. (8b)
        return s0 * xi(t) + s1 * xi_dot + s2 * v  # Eq. (8a)

    return xi, tau


@pytest.mark.parametrize("sigma0", [1e3, 1e4, 1e5])
def test_discrete_update_at_the_plant_step_tracks_an_independent_integration_of_eq8(sigma0):
    """The plant's 1 ms step (velocity held at the step's midpoint) against SciPy's Radau solution
    of Eq. (8) with the velocity varying continuously, bristle stiffness up to 1e5.

    Bounds: the deflection torque sigma_0 xi at the step ends within 0.02 N m, the step's torque
    against the continuous torque at the step's end within 0.1 N m (1.5 % of stiction), the
    friction impulse since t = 0 within 0.01 N m s: a few times what the step measured
    (docs/results.md), and below what leaving out the bristle damping sigma_1 xidot or the
    Stribeck exponent's square would cost.
    """
    params = LuGreParams(coulomb_nm=5.0, stiction_nm=6.5, stribeck_velocity_radps=0.05,
                         sigma0_nm_per_rad=sigma0, sigma1_nms_per_rad=5.0, viscous_nms_per_rad=3.0)
    qdot_fn = lambda t: 0.3 * np.sin(2 * np.pi * t / 0.5)  # crosses zero twice in 0.5 s  # noqa: E731
    seconds = 0.6
    xi_ref, tau_ref = continuous_reference(params, qdot_fn, seconds)
    p = arrays(params)
    steps = round(seconds / H)
    xi = np.zeros(1)
    xi_1ms, tau_1ms = np.empty(steps), np.empty(steps)
    for k in range(steps):
        xi, tau = lugre_step(p, xi, np.array([qdot_fn((k + 0.5) * H)]), H)
        assert np.all(np.isfinite(xi)) and np.all(np.isfinite(tau))
        xi_1ms[k], tau_1ms[k] = xi[0], tau[0]
    ends = (np.arange(steps) + 1) * H
    assert np.max(sigma0 * np.abs(xi_1ms - xi_ref(ends))) < 0.02
    assert np.max(np.abs(tau_1ms - tau_ref(ends))) < 0.1
    # The impulse of friction (what it takes out of the joint's momentum), by Gauss-Legendre
    # quadrature of the continuous torque over each step.
    nodes, weights = np.polynomial.legendre.leggauss(5)
    t_nodes = (ends[:, None] - H) + 0.5 * H * (nodes + 1.0)
    impulse_ref = np.cumsum(0.5 * H * (tau_ref(t_nodes.ravel()).reshape(steps, -1) @ weights))
    assert np.max(np.abs(np.cumsum(tau_1ms * H) - impulse_ref)) < 0.01


@pytest.mark.parametrize("params", [KNEE, HIP_YAW], ids=["knee", "hip_yaw"])
def test_presliding_dissipation_per_cycle_is_bristle_damping_plus_viscous(params):
    """A small sinusoid q = A sin(w t), deep in pre-sliding (A = 1e-7 rad against the pre-sliding
    deflection alpha_0 / sigma_0 = 6e-4 rad), is a spring sigma_0 with the damping
    sigma_1 + sigma_2 (Eq. (8) with xi = q): the work friction takes per cycle is
    pi (sigma_1 + sigma_2) w A^2. Without sigma_1 it is sigma_2 / (sigma_1 + sigma_2) of that.

    Prescribed motion at a 10 us step: pairing the torque of a step with the motion over it is
    ambiguous by O(sigma_0 h) (at the plant's 1 ms, sigma_0 h / 2 = 5 N m s/rad is as large as
    sigma_1); at 10 us it is 0.5 %.
    """
    h, amplitude, w = 1e-5, 1e-7, 2 * np.pi * 50.0
    steps_per_cycle = round(2 * np.pi / w / h)
    p = arrays(params)
    xi = np.zeros(1)
    work = 0.0
    for k in range(2 * steps_per_cycle):
        qdot = amplitude * w * np.cos(w * (k + 0.5) * h)
        dq = amplitude * (np.sin(w * (k + 1) * h) - np.sin(w * k * h))
        xi, tau = lugre_step(p, xi, np.array([qdot]), h)
        if k >= steps_per_cycle:  # the second cycle (the first starts from xi = 0)
            work += tau[0] * dq
    damping = params.sigma1_nms_per_rad + params.viscous_nms_per_rad
    assert work / (np.pi * damping * w * amplitude**2) == pytest.approx(1.0, rel=0.02)


@pytest.mark.parametrize("inertia", [0.3, 1.0])
def test_free_presliding_oscillation_decays_with_bristle_damping_plus_viscous(inertia):
    """At the plant step, arranged as in the station (the friction of a step from the velocity at
    its start, semi-implicit Euler): a joint released from a small bristle deflection rings on the
    bristle spring, and its energy J v^2 / 2 + sigma_0 xi^2 / 2 decays as
    exp(-(sigma_1 + sigma_2) t / J)."""
    p = arrays(KNEE)
    v, xi = 0.0, np.array([1e-6])
    energy = []
    steps = int(0.5 / H)
    for _ in range(steps):
        xi, tau = lugre_step(p, xi, np.array([v]), H)
        v -= H * tau[0] / inertia
        energy.append(0.5 * inertia * v**2 + 0.5 * KNEE.sigma0_nm_per_rad * xi[0] ** 2)
    assert np.max(np.abs(xi)) <= 1e-6  # stays in pre-sliding
    decay_rate = -np.polyfit(np.arange(1, steps + 1) * H, np.log(energy), 1)[0]
    damping = KNEE.sigma1_nms_per_rad + KNEE.viscous_nms_per_rad
    assert decay_rate * inertia == pytest.approx(damping, rel=0.04)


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
