"""Pieces of the centroidal PD (afc_drake/balance/centroidal_pd.py) against independent answers:
the Hamilton product and the orientation error against Drake's quaternions, centres of pressure
of hand-made wrenches, the QP's fallback, and the block's construction checks."""

import numpy as np
import pytest
from gains import centroidal
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RollPitchYaw, RotationMatrix
from test_centroidal_pd import standing_state

from afc_drake.balance.centroidal_pd import CentroidalPd, orientation_error, quaternion_multiply
from afc_drake.balance.contact_wrenches import (
    centers_of_pressure,
    distribute_pseudoinverse,
    gravity_wrench,
    wrench_map,
)
from afc_drake.balance.wrench_qp import ContactWrenchQp
from afc_drake.kinematics.com_kinematics import compute_task_kinematics
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.robot.description import describe

REEMC = describe("reemc_c")

RNG = np.random.default_rng(3)
QUATERNIONS = [q / np.linalg.norm(q) for q in RNG.standard_normal((6, 4))]


@pytest.mark.parametrize("k", range(5))
def test_hamilton_product_is_drakes(k):
    a, b = QUATERNIONS[k], QUATERNIONS[k + 1]
    expected = Quaternion(a).multiply(Quaternion(b)).wxyz()
    np.testing.assert_allclose(quaternion_multiply(a, b), expected, atol=1e-15)


def drake_error(q, q_d):
    """(eta, eps) of Q Q_d^{-1} by Drake, the sign with eta >= 0."""
    Q = Quaternion(q / np.linalg.norm(q))
    Q_d = Quaternion(q_d / np.linalg.norm(q_d))
    e = Q.multiply(Q_d.inverse()).wxyz()
    e = -e if e[0] < 0 else e
    return e[0], e[1:]


CASES = [
    (QUATERNIONS[0], QUATERNIONS[1]),
    (3.0 * QUATERNIONS[2], 0.5 * QUATERNIONS[3]),  # not normalised
    (-QUATERNIONS[4], QUATERNIONS[5]),  # the other sign of the same orientation
    (RollPitchYaw(-0.3, 0.1, 0.2).ToQuaternion().wxyz(), np.array([1.0, 0.0, 0.0, 0.0])),  # eps_x < 0
    (RollPitchYaw(2.5, 0.0, 0.0).ToQuaternion().wxyz(), RollPitchYaw(-2.5, 0.0, 0.0).ToQuaternion().wxyz()),
]


@pytest.mark.parametrize("q, q_d", CASES)
def test_orientation_error_is_drakes_the_short_way_round(q, q_d):
    eta, eps = orientation_error(np.asarray(q, float), np.asarray(q_d, float))
    eta_d, eps_d = drake_error(np.asarray(q, float), np.asarray(q_d, float))
    assert eta >= 0.0
    assert eta == pytest.approx(eta_d, abs=1e-14)
    np.testing.assert_allclose(eps, eps_d, atol=1e-14)


def test_rolled_5_rad_apart_is_1_3_rad_the_short_way():
    """+2.5 and -2.5 rad of roll differ by 5 rad one way, 2 pi - 5 = 1.28 rad the other: the error
    is the short one, about -x."""
    q = RollPitchYaw(2.5, 0.0, 0.0).ToQuaternion().wxyz()
    q_d = RollPitchYaw(-2.5, 0.0, 0.0).ToQuaternion().wxyz()
    eta, eps = orientation_error(q, q_d)
    angle = 2.0 * np.arctan2(np.linalg.norm(eps), eta)
    assert angle == pytest.approx(2.0 * np.pi - 5.0, abs=1e-12)
    assert eps[0] < 0.0 and abs(eps[1]) < 1e-15 and abs(eps[2]) < 1e-15


def wrenches(rotations, local):
    """Stacked world wrenches of the sole-frame wrenches ``local`` ([f; n] per sole)."""
    return np.concatenate([np.concatenate([R @ w[:3], R @ w[3:]]) for R, w in zip(rotations, local)])


@pytest.mark.parametrize("rotations", [
    [np.eye(3), np.eye(3)],
    [RotationMatrix(RollPitchYaw(0.1, -0.2, 1.5)).matrix(), RotationMatrix(RollPitchYaw(0.0, 0.3, -0.7)).matrix()],
])
def test_centers_of_pressure(rotations):
    """CoP = (-n_y / f_z, n_x / f_z) in the sole frame; NaN where the sole carries no load."""
    rotations = np.array(rotations)
    cases = [
        ([[5.0, 0.0, 400.0, 8.0, -12.0, 1.0], [0.0, 0.0, 0.5, 0.01, 0.02, 0.0]], [[0.03, 0.02], [-0.04, 0.02]]),
        ([[0.0, 0.0, 0.0, 3.0, 4.0, 0.0], [1.0, 2.0, -10.0, 1.0, 1.0, 0.0]], [[np.nan, np.nan], [np.nan, np.nan]]),
    ]
    for local, expected in cases:
        cops = centers_of_pressure(rotations, wrenches(rotations, np.array(local)))
        assert cops.dtype == float
        np.testing.assert_allclose(cops, expected, atol=1e-12)


def test_a_failed_solve_falls_back_to_the_pseudoinverse_and_says_so():
    """On a solver failure (simulated: the QP itself is always feasible) the result is Eq. (7)'s
    pseudoinverse split, and ``False``."""

    class FailingSolver:
        def Solve(self, *args):  # Drake's name
            return type("Result", (), {"is_success": lambda self: False})()

    X = wrench_map(np.array([[0.0, 0.1, 0.0], [0.0, -0.1, 0.0]]), np.array([0.0, 0.0, 0.8]))
    request = np.array([10.0, -5.0, 800.0, 1.0, 2.0, 0.5])
    qp = ContactWrenchQp(centroidal(distribution="qp"), REEMC.sole_rectangles_m)
    qp._solver = FailingSolver()
    F, ok = qp.solve(X, request, np.tile(np.eye(3), (2, 1, 1)))
    assert ok is False
    np.testing.assert_allclose(F, distribute_pseudoinverse(X, request), rtol=1e-15)
    np.testing.assert_allclose(X @ F, request, rtol=1e-12)


def test_default_configuration_and_ports():
    system = CentroidalPd(centroidal(), sole_rectangles_m=REEMC.sole_rectangles_m)
    inputs = [system.get_input_port(i).get_name() for i in range(system.num_input_ports())]
    assert inputs == ["kinematics", "com_reference", "orientation_reference", "external_wrench", "sole_task_acceleration"]
    outputs = {system.get_output_port(i).get_name(): system.get_output_port(i).size()
               for i in range(system.num_output_ports())}
    assert outputs == {"desired_wrenches": 12, "task_error": 6, "sliding_sigma": 6, "constraint_status": 3}


@pytest.mark.parametrize("hold", [(1.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0, 0.0)])
def test_the_held_orientation_must_be_a_non_zero_quaternion(hold):
    with pytest.raises(ValueError, match=r"^hold_orientation_wxyz must be a non-zero quaternion \[w, x, y, z\]$"):
        CentroidalPd(centroidal(), hold_orientation_wxyz=hold, sole_rectangles_m=REEMC.sole_rectangles_m)


def test_a_non_unit_held_orientation_is_accepted():
    CentroidalPd(centroidal(), hold_orientation_wxyz=(0.0, 0.0, 0.0, 2.0), sole_rectangles_m=REEMC.sole_rectangles_m)


@pytest.fixture(scope="module")
def standing():
    plant = make_model_plant("reemc_c")
    return compute_task_kinematics(plant, plant.CreateDefaultContext(), standing_state(plant), "reemc_c")


@pytest.mark.parametrize("distribution", ["pseudoinverse", "qp"])
def test_the_soles_deliver_the_request_less_the_known_external_wrench(standing, distribution):
    """Holding the stance (e^d = 0) with a known external wrench W about the CoM: X F = -F_g - W,
    Eq. (5) with the extra term; with ``pseudoinverse`` F is exactly Eq. (7)'s split."""
    system = CentroidalPd(centroidal(distribution=distribution), sole_rectangles_m=REEMC.sole_rectangles_m)
    assert system.GetInputPort("external_wrench").size() == 6
    context = system.CreateDefaultContext()
    system.GetInputPort("kinematics").FixValue(context, AbstractValue.Make(standing))
    system.GetInputPort("com_reference").FixValue(context, np.concatenate([standing.com_position_m, np.zeros(6)]))
    external = np.array([30.0, -20.0, 100.0, 4.0, -3.0, 2.0])
    system.GetInputPort("external_wrench").FixValue(context, external)
    F = system.GetOutputPort("desired_wrenches").Eval(context)
    X = wrench_map(standing.sole_positions_m, standing.com_position_m)
    target = -gravity_wrench(standing.mass_kg) - external
    weight = standing.mass_kg * 9.81
    np.testing.assert_allclose(X @ F, target, rtol=0, atol=1e-7 * weight)
    if distribution == "pseudoinverse":
        np.testing.assert_allclose(F, distribute_pseudoinverse(X, target), rtol=1e-12, atol=1e-9)
    # Computed once per change of the inputs, not again when only the time moves on.
    context.SetTime(0.5)
    assert not system.GetOutputPort("desired_wrenches").cache_entry().is_out_of_date(context)
