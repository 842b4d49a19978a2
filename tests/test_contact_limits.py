"""The contact limits of the QP distribution (afc_drake/balance/centroidal_pd.py) row by row.

For a sole wrench ``[f; n]`` in the sole frame (moments about the sole origin, CoP
``x_p = -n_y / f_z``, ``y_p = n_x / f_z``) each limit ``A w <= b`` has a slack ``b - A w`` that can be
written down by hand: ``f_z - f_min``; ``mu f_z -+ f_x``, ``mu f_z -+ f_y``; ``f_z`` times the CoP's
distance to each edge of the shrunk rectangle (or, ``corners``, each corner's force of the
four-spring sole minus its minimum); ``c f_z -+ n_z``. The configuration's checks of the sole
margin and of the weights are here too.
"""

import dataclasses

import numpy as np
import pytest
from gains import centroidal
from pydrake.math import RollPitchYaw

from afc_drake.balance.centroidal_config import CentroidalPdConfig
from afc_drake.balance.contact_wrenches import contact_constraint_rows, sole_constraint_rows
from afc_drake.robot.description import describe

REEMC = describe("reemc_c")

#: (x_min, x_max, y_min, y_max) of each REEM-C sole in its frame (m): the corners of its URDF's
#: contact points (tests/test_models.py checks those against the description).
RECTANGLES = {0: (-0.08, 0.13, -0.06, 0.08), 1: (-0.08, 0.13, -0.08, 0.06)}
SOLES = np.array([RECTANGLES[0], RECTANGLES[1]])
CONFIG = centroidal(distribution="qp", min_normal_force_n=15.0, friction_coefficient=0.6,
                            cop_margin_m=0.02, torsion_coefficient_m=0.05, min_corner_force_n=5.0)
#: Sole wrenches [f_x, f_y, f_z, n_x, n_y, n_z] (N, N m): inside every limit, and outside some.
WRENCHES = [
    [0.0, 0.0, 400.0, 0.0, 0.0, 0.0],
    [30.0, -50.0, 300.0, 6.0, -9.0, 4.0],
    [-250.0, 200.0, 300.0, -30.0, 40.0, -20.0],
    [5.0, 5.0, 2.0, 1.0, 1.0, 1.0],  # below the minimum normal force, CoP far outside
]


def hand_slacks(k, w, *, cop_region, use_margin):
    f_x, f_y, f_z, n_x, n_y, n_z = w
    mu, c = CONFIG.friction_coefficient, CONFIG.torsion_coefficient_m
    x_min, x_max, y_min, y_max = RECTANGLES[k]
    slacks = {0: [f_z - CONFIG.min_normal_force_n],
              1: [mu * f_z - f_x, mu * f_z + f_x, mu * f_z - f_y, mu * f_z + f_y],
              3: [c * f_z - n_z, c * f_z + n_z]}
    if cop_region == "rectangle":
        m = CONFIG.cop_margin_m if use_margin else 0.0
        # f_z (x_max - m - x_p) etc., with f_z x_p = -n_y and f_z y_p = n_x
        slacks[2] = [(x_max - m) * f_z + n_y, -n_y - (x_min + m) * f_z,
                     (y_max - m) * f_z - n_x, n_x - (y_min + m) * f_z]
    else:
        # corner forces of a rigid sole on four equal springs at (x_c +- a, y_c +- b)
        x_c, a = 0.5 * (x_min + x_max), 0.5 * (x_max - x_min)
        y_c, b = 0.5 * (y_min + y_max), 0.5 * (y_max - y_min)
        f_c = CONFIG.min_corner_force_n if use_margin else 0.0
        slacks[2] = [0.25 * (f_z + s_x * (-n_y - x_c * f_z) / a + s_y * (n_x - y_c * f_z) / b) - f_c
                     for s_x in (-1.0, 1.0) for s_y in (-1.0, 1.0)]
    return slacks


def by_group(A, b, g, w):
    slack = b - A @ np.asarray(w, float)
    return {int(group): sorted(slack[g == group].tolist()) for group in np.unique(g)}


@pytest.mark.parametrize("cop_region", ["rectangle", "corners"])
@pytest.mark.parametrize("use_margin", [True, False, None], ids=["margin", "bare", "default"])
@pytest.mark.parametrize("k", [0, 1], ids=["left", "right"])
def test_sole_rows_have_the_hand_slacks(k, use_margin, cop_region):
    config = dataclasses.replace(CONFIG, cop_region=cop_region)
    args = () if use_margin is None else (use_margin,)
    A, b, g = sole_constraint_rows(config, SOLES[k], *args)
    assert A.shape == (len(b), 6) and g.shape == b.shape
    assert [int(np.sum(g == group)) for group in range(4)] == [1, 4, 4, 2]
    for w in WRENCHES:
        expected = hand_slacks(k, w, cop_region=cop_region, use_margin=use_margin is not False)
        got = by_group(A, b, g, w)
        assert got.keys() == expected.keys()
        for group in expected:
            assert got[group] == pytest.approx(sorted(expected[group]), abs=1e-9), group


def test_no_torsion_rows_without_a_torsion_coefficient():
    _, b, g = sole_constraint_rows(dataclasses.replace(CONFIG, torsion_coefficient_m=0.0), SOLES[0])
    assert sorted(set(g.tolist())) == [0, 1, 2] and len(b) == 9


def test_the_sole_rectangles_are_the_descriptions():
    np.testing.assert_array_equal(REEMC.sole_rectangles_m, [RECTANGLES[0], RECTANGLES[1]])


@pytest.mark.parametrize("use_margin", [True, False])
def test_world_rows_are_the_sole_rows_of_the_rotated_wrench(use_margin):
    """Soles turned (yaw and a slope): the rows on the stacked world wrenches give the slacks of
    each sole's own wrench, R^T f and R^T n, and the other sole's wrench does not enter."""
    rotations = np.array([RollPitchYaw(0.1, -0.2, 0.7).ToRotationMatrix().matrix(),
                          RollPitchYaw(-0.15, 0.05, -0.4).ToRotationMatrix().matrix()])
    A, b, g = contact_constraint_rows(CONFIG, SOLES, rotations, use_margin)
    assert A.shape == (2 * 11, 12)
    for w_left, w_right in [(WRENCHES[1], WRENCHES[2]), (WRENCHES[0], WRENCHES[3])]:
        F = np.concatenate([rotations[0] @ w_left[:3], rotations[0] @ w_left[3:],
                            rotations[1] @ w_right[:3], rotations[1] @ w_right[3:]])
        slack = b - A @ F
        for k, (w, rows) in enumerate([(w_left, slice(0, 11)), (w_right, slice(11, 22))]):
            expected = hand_slacks(k, w, cop_region="rectangle", use_margin=use_margin)
            got = {int(group): sorted(slack[rows][g[rows] == group].tolist()) for group in range(4)}
            for group in expected:
                assert got[group] == pytest.approx(sorted(expected[group]), abs=1e-9)


HALF_WIDTH = 0.5 * (RECTANGLES[0][3] - RECTANGLES[0][2])  # 7 cm; half the length is 10.5 cm


@pytest.mark.parametrize("margin", [0.0, 0.03, 0.05, HALF_WIDTH - 1e-6])
def test_a_margin_under_half_the_sole_width_is_accepted(margin):
    centroidal(cop_margin_m=margin).validate_for_soles(SOLES)


@pytest.mark.parametrize("margin", [HALF_WIDTH, 0.08, 0.11])
def test_a_margin_of_half_the_sole_width_or_more_raises(margin):
    with pytest.raises(ValueError, match=r"centroidal_pd\.cop_margin_m must be < 0\.07"):
        centroidal(cop_margin_m=margin).validate_for_soles(SOLES)


def test_the_margin_is_checked_against_the_robots_own_soles():
    """A narrower foot (TALOS-like, 10 cm wide) lowers the largest margin to 5 cm."""
    narrow = np.array([[-0.1, 0.1, -0.05, 0.05]] * 2)
    centroidal(cop_margin_m=0.06).validate_for_soles(SOLES)
    with pytest.raises(ValueError, match=r"cop_margin_m must be < 0\.05"):
        centroidal(cop_margin_m=0.06).validate_for_soles(narrow)


@pytest.mark.parametrize("name", ["kp_com_horizontal_n_per_m", "kd_com_horizontal_ns_per_m"])
def test_horizontal_com_gains_are_positive_or_empty(name):
    for value in (None, 0.5, 3000.0):
        CentroidalPdConfig(**{name: value}).validate()
    for value in (0.0, -1.0):
        with pytest.raises(ValueError, match=rf"centroidal_pd\.{name} must be > 0 \(or empty\)"):
            CentroidalPdConfig(**{name: value}).validate()


@pytest.mark.parametrize("weights", [[1.0] * 5, [1.0, 1.0, 0.0, 1.0, 1.0, 1.0], [1.0] * 5 + [-2.0]])
def test_wrench_weights_must_be_six_positive_numbers(weights):
    with pytest.raises(ValueError, match=r"centroidal_pd\.wrench_weights must be 6 positive numbers, got"):
        CentroidalPdConfig(wrench_weights=weights).validate()
