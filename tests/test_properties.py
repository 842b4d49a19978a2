"""Properties of the controller's and the plant's math, over many inputs (Hypothesis).

Seeds are fixed (``derandomize=True``): CI runs the same examples every time. Each property holds
for every input in its range, not only for the hand-picked cases of the unit tests:

- the contact-wrench distribution delivers the requested wrench about the CoM, Eq. (7): the
  pseudoinverse always, the QP wherever the request is feasible for the contact limits;
- LuGre friction, Eq. (8), takes energy out of a joint that slides steadily, and the bristle
  deflection never leaves the bound Eq. (10)-(11) relies on;
- the EKF's ``retract`` (x [+] dx) and ``local_difference`` (a [-] b) are inverse;
- the compensator's projection, Eq. (14b), never leaves its box.
"""

import functools
import tempfile
from pathlib import Path

import numpy as np
from gains import centroidal
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from hypothesis.configuration import set_hypothesis_home_dir
from hypothesis.extra.numpy import arrays

from afc_drake.balance.contact_wrenches import (
    constraint_margins,
    distribute_pseudoinverse,
    wrench_map,
)
from afc_drake.balance.wrench_qp import ContactWrenchQp
from afc_drake.estimation import ekf_layout as EL
from afc_drake.estimation import ekf_math as EM
from afc_drake.friction.compensator import friction_regressor, projected_adaptation_step
from afc_drake.numerics import rotations as SO3
from afc_drake.plant.lugre import LuGreArrays, LuGreParams, lugre_step, steady_state_torque
from afc_drake.robot.description import describe

REEMC = describe("reemc_c")

# Hypothesis's caches (it keeps the constants of the source it has seen) go to the temp
# folder, not into the working tree.
set_hypothesis_home_dir(Path(tempfile.gettempdir()) / "afc_drake_hypothesis")
#: Fixed examples for CI; no deadline (the first example compiles numba kernels); no example
#: database (nothing is written into the tree).
FIXED = settings(derandomize=True, max_examples=50, deadline=None, database=None)
H = 1e-3  # the plant step, s


def floats(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def vectors(n, lo, hi):
    return arrays(np.float64, n, elements=floats(lo, hi))


# --- Eq. (7): the distribution delivers the wrench ----------------------------------------------


@FIXED
@given(soles=arrays(np.float64, (2, 3), elements=floats(-0.5, 0.5)), com=vectors(3, -1.0, 1.0),
       wrench=vectors(6, -2000.0, 2000.0))
def test_pseudoinverse_wrenches_sum_to_the_requested_wrench(soles, com, wrench):
    """X F = w for any two distinct sole points, any CoM, any wrench (X has full row rank)."""
    assume(np.linalg.norm(soles[0] - soles[1]) > 0.05)
    X = wrench_map(soles, com)
    F = distribute_pseudoinverse(X, wrench)
    np.testing.assert_allclose(X @ F, wrench, rtol=0, atol=1e-9 * (1.0 + np.abs(wrench).max()))
    # Force rows: the sole forces add up to the requested force.
    np.testing.assert_allclose(F[0:3] + F[6:9], wrench[0:3], rtol=0, atol=1e-9 * (1.0 + np.abs(wrench).max()))


@functools.cache
def contact_qp() -> ContactWrenchQp:
    return ContactWrenchQp(centroidal(distribution="qp"), REEMC.sole_rectangles_m)


def rotation(rpy):
    return SO3.so3_exp(np.asarray(rpy))


@st.composite
def feasible_requests(draw):
    """A double-support stance (soles ~0.2 m apart, small tilt and yaw, CoM above them) and a
    wrench about the CoM made of sole wrenches that satisfy every contact limit of the QP with
    room to spare (so the request is feasible)."""
    config = centroidal(distribution="qp")
    positions, rotations, F = np.zeros((2, 3)), np.zeros((2, 3, 3)), np.zeros(12)
    for k, y in enumerate((0.1, -0.1)):
        positions[k] = [draw(floats(-0.05, 0.05)), y + draw(floats(-0.03, 0.03)), draw(floats(0.0, 0.03))]
        rotations[k] = rotation([draw(floats(-0.05, 0.05)), draw(floats(-0.05, 0.05)), draw(floats(-0.3, 0.3))])
        f_z = draw(floats(100.0, 600.0))
        mu = 0.8 * config.friction_coefficient
        f_S = np.array([draw(floats(-mu, mu)) * f_z, draw(floats(-mu, mu)) * f_z, f_z])
        x_min, x_max, y_min, y_max = REEMC.sole_rectangles_m[k] + (config.cop_margin_m + 0.01) * np.array([1, -1, 1, -1])
        x_p, y_p = draw(floats(x_min, x_max)), draw(floats(y_min, y_max))
        n_S = np.array([y_p * f_z, -x_p * f_z, 0.0])  # CoP (x_p, y_p) = (-n_y / f_z, n_x / f_z)
        F[6 * k:6 * k + 3], F[6 * k + 3:6 * k + 6] = rotations[k] @ f_S, rotations[k] @ n_S
    com = np.array([draw(floats(-0.05, 0.05)), draw(floats(-0.05, 0.05)), draw(floats(0.6, 0.9))])
    X = wrench_map(positions, com)
    return config, X, rotations, X @ F, F


#: A request CI drew once (a 14 deg yawed right sole, 518 N): with the QP written in the delivered
#: wrench w, the interior-point solver stopped at a relative duality gap of 1e-9 of the ~3e5
#: optimum and delivered it 0.01 N off, though its least-norm split is feasible with room.
_YAWED_SOLE = (
    centroidal(distribution="qp"),
    np.array([[1, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0],
              [0, 0, 1, 0, 0, 0, 0, 0, 1, 0, 0, 0], [0, 0.75, 0.1, 1, 0, 0, 0, 0.75, -0.1, 1, 0, 0],
              [-0.75, 0, -0.03125, 0, 1, 0, -0.75, 0, 0, 0, 1, 0],
              [-0.1, 0.03125, 0, 0, 0, 1, 0.1, 0, 0, 0, 0, 1]], dtype=float),
    np.array([np.eye(3), [[0.96891242, -0.24740396, 0], [0.24740396, 0.96891242, 0], [0, 0, 1]]]),
    np.array([156.75, 0.0, 518.0, 31.8, -176.34375, -15.675]),
    np.array([156.75, 0, 418, 0, -45.71875, 0, 0, 0, 100, 0, 0, 0], dtype=float),
)


@FIXED
@given(request=feasible_requests())
@example(request=_YAWED_SOLE)
def test_qp_delivers_a_feasible_request_within_the_contact_limits(request):
    """Where some sole wrenches F_0 inside the limits deliver the request w, the QP's deliver it
    too and respect every limit. The QP trades the delivered wrench against the internal one
    (rho ||z||^2, `ContactWrenchQp`), and F_0 = X^# w + N z_0 is feasible with cost rho |z_0|^2,
    so its optimum has |X F - w|^2 <= rho |z_0|^2 (W = I): that bound is asserted. Where the least-norm split X^# w is itself inside the limits, the QP
    returns it (z = 0) and delivers w to the solver's tolerance."""
    config, X, rotations, wrench, F_0 = request
    F, ok = contact_qp().solve(X, wrench, rotations)
    assert ok
    scale = np.abs(wrench).max()
    assert np.all(constraint_margins(config, REEMC.sole_rectangles_m, rotations, F) > -1e-6 * scale)
    least_norm = distribute_pseudoinverse(X, wrench)
    z_0 = np.linalg.norm(F_0 - least_norm)  # the internal wrench of F_0 (X^# X projects out N)
    assert np.linalg.norm(X @ F - wrench) <= np.sqrt(config.regularization) * z_0 + 1e-6 * scale
    if np.all(constraint_margins(config, REEMC.sole_rectangles_m, rotations, least_norm) > 0.0):
        np.testing.assert_allclose(X @ F, wrench, rtol=0, atol=1e-6 * scale)


# --- Eq. (8): LuGre friction ----------------------------------------------------------------------


@st.composite
def lugre_params(draw):
    coulomb = draw(floats(0.1, 20.0))
    return LuGreParams(
        coulomb_nm=coulomb, stiction_nm=coulomb * draw(floats(1.0, 2.0)),
        stribeck_velocity_radps=draw(floats(0.005, 0.5)), sigma0_nm_per_rad=draw(floats(1e2, 1e6)),
        sigma1_nms_per_rad=draw(floats(0.0, 50.0)), viscous_nms_per_rad=draw(floats(0.0, 20.0)))


def signed_speeds():
    return st.tuples(floats(1e-4, 10.0), st.sampled_from([-1.0, 1.0])).map(lambda p: p[0] * p[1])


@FIXED
@given(params=lugre_params(), qdot=signed_speeds(), start=floats(-1.0, 1.0))
def test_friction_power_is_never_positive_in_steady_sliding(params, qdot, start):
    """A joint sliding at a constant qdot, from any bristle deflection within the bound: once the
    bristles have settled (one exact step of 40 time constants), the friction torque the joint
    receives, -tau_f, does negative work: -tau_f qdot < 0, and tau_f is the Stribeck map."""
    p = LuGreArrays.from_params([params])
    v = np.array([qdot])
    xi = np.array([start * params.stiction_nm / params.sigma0_nm_per_rad])
    g = steady_state_torque(p, v)[0] - params.viscous_nms_per_rad * qdot  # sign(v) g(v)
    settle = 40.0 * abs(g) / (params.sigma0_nm_per_rad * abs(qdot))
    xi, _ = lugre_step(p, xi, v, settle)
    for _ in range(3):  # steady sliding at the plant step
        xi, tau = lugre_step(p, xi, v, H)
        assert -tau[0] * qdot < 0.0
        assert tau[0] == np.float64(steady_state_torque(p, v)[0]) or \
            abs(tau[0] / steady_state_torque(p, v)[0] - 1.0) < 1e-9


@FIXED
@given(params=lugre_params(), start=floats(-1.0, 1.0),
       qdots=st.lists(st.one_of(st.just(0.0), signed_speeds()), min_size=1, max_size=30),
       step=st.sampled_from([1e-4, 1e-3, 1e-2]))
def test_bristle_deflection_never_exceeds_the_stiction_deflection(params, start, qdots, step):
    """From within |xi| <= (alpha_0 + alpha_1) / sigma_0, any sequence of held velocities keeps
    it there (the bound behind Eq. (10)-(11)): the exact step is a blend of xi and the
    steady-state deflection sign(qdot) g(qdot) / sigma_0."""
    p = LuGreArrays.from_params([params])
    bound = params.stiction_nm / params.sigma0_nm_per_rad
    xi = np.array([start * bound])
    for qdot in qdots:
        xi, tau = lugre_step(p, xi, np.array([qdot]), step)
        assert np.isfinite(tau[0])
        assert abs(xi[0]) <= bound * (1.0 + 1e-12)


# --- EKF: retract and local_difference ----------------------------------------------------------


@st.composite
def nominals(draw):
    def rot():
        return SO3.so3_exp(draw(vectors(3, -0.55, 0.55)))  # |phi| < 1 rad

    return EL.EkfNominal(
        p_WI=draw(vectors(3, -5.0, 5.0)), v_WI=draw(vectors(3, -3.0, 3.0)), R_WB=rot(),
        p_WS=(draw(vectors(3, -5.0, 5.0)), draw(vectors(3, -5.0, 5.0))), R_WS=(rot(), rot()),
        b_a=draw(vectors(3, -0.5, 0.5)), b_g=draw(vectors(3, -0.05, 0.05)))


def assert_same_nominal(a: EL.EkfNominal, b: EL.EkfNominal, atol=1e-10):
    for name in ("p_WI", "v_WI", "R_WB", "b_a", "b_g"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=atol, err_msg=name)
    for k in range(2):
        np.testing.assert_allclose(a.p_WS[k], b.p_WS[k], rtol=0, atol=atol)
        np.testing.assert_allclose(a.R_WS[k], b.R_WS[k], rtol=0, atol=atol)


@FIXED
@given(x=nominals(), dx=vectors(EL.ERROR_DIM, -1.5, 1.5))
def test_local_difference_undoes_retract(x, dx):
    """(x [+] dx) [-] x = dx, rotation errors up to |dtheta| = 2.6 rad (below pi, where Log is
    unique); the retracted rotations stay rotations."""
    y = EM.retract(x, dx)
    np.testing.assert_allclose(EM.local_difference(y, x), dx, rtol=0, atol=1e-9)
    for R in (y.R_WB, *y.R_WS):
        np.testing.assert_allclose(R.T @ R, np.eye(3), rtol=0, atol=1e-12)
        assert abs(np.linalg.det(R) - 1.0) < 1e-12


@FIXED
@given(a=nominals(), b=nominals())
def test_retract_undoes_local_difference(a, b):
    """b [+] (a [-] b) = a for any two states (relative rotations below 2 rad)."""
    assert_same_nominal(EM.retract(b, EM.local_difference(a, b)), a)


# --- Eq. (14b): the projection ------------------------------------------------------------------


@st.composite
def adaptation_cases(draw):
    n = draw(st.integers(1, 6))
    low = draw(vectors(2 * n, 0.0, 10.0))
    high = low + draw(vectors(2 * n, 0.0, 20.0))
    return {
        "theta": draw(vectors(2 * n, -50.0, 50.0)),  # even outside the box (e.g. bounds changed)
        "u": draw(vectors(n, -2.0, 2.0)),
        "qdot": draw(vectors(n, -5.0, 5.0)),
        "s": draw(vectors(n, -2.0, 2.0)),
        "period_s": draw(st.sampled_from([1e-3, 5e-3, 0.02])),
        "gain": draw(vectors(2 * n, 0.0, 5000.0)),
        "theta_min": low,
        "theta_max": high,
        "dead_zone": draw(st.sampled_from([0.0, 0.01, 0.5])),
    }


@FIXED
@given(case=adaptation_cases())
def test_projection_never_leaves_the_box(case):
    """Whatever theta, u, s, qdot, gains and period: theta+ is in [theta_min, theta_max]; it is
    the plain Euler step of Eq. (14b) wherever that step lands inside the box."""
    theta = projected_adaptation_step(**{k: v for k, v in case.items() if k != "dead_zone"},
                                      dead_zone=case["dead_zone"])
    assert np.all(case["theta_min"] <= theta) and np.all(theta <= case["theta_max"])
    s = np.where(np.abs(case["s"]) < case["dead_zone"], 0.0, case["s"])
    euler = case["theta"] - case["period_s"] * case["gain"] * (friction_regressor(case["u"], case["qdot"]).T @ s)
    inside = (case["theta_min"] <= euler) & (euler <= case["theta_max"])
    np.testing.assert_allclose(theta[inside], euler[inside], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(theta[euler < case["theta_min"]], case["theta_min"][euler < case["theta_min"]])
    np.testing.assert_array_equal(theta[euler > case["theta_max"]], case["theta_max"][euler > case["theta_max"]])
