"""small_linalg: the controller's small solves agree with NumPy's and fail where NumPy's fail."""

import numpy as np
import pytest

from afc_drake.numerics import small_linalg


@pytest.mark.parametrize("n, k", [(6, 1), (6, 18), (12, 27), (27, 27)])
def test_solve_agrees_with_numpy(n, k):
    rng = np.random.default_rng(n + k)
    A = rng.standard_normal((n, n))
    spd = A @ A.T + n * np.eye(n)  # the Kalman innovation / M_b kind
    B = rng.standard_normal((n, k)) if k > 1 else rng.standard_normal(n)
    for M in (spd, A + n * np.eye(n)):  # SPD and a general, non-symmetric matrix
        expected = np.linalg.solve(M, B)
        got = small_linalg.solve(M, B)
        assert got.shape == expected.shape
        np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-12 * np.abs(expected).max())


def test_solve_raises_on_a_singular_matrix():
    singular = np.array([[1.0, 2.0], [2.0, 4.0]])
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        small_linalg.solve(singular, np.ones(2))


def test_min_norm_solution_is_the_pseudoinverse_solution():
    rng = np.random.default_rng(3)
    wide = rng.standard_normal((6, 12))  # J_s_bar of Eq. (13)
    b, x0 = rng.standard_normal(6), rng.standard_normal(12)
    pinv = np.linalg.pinv(wide)
    np.testing.assert_allclose(small_linalg.min_norm_solution(wide, b), pinv @ b, atol=1e-12)
    np.testing.assert_allclose(small_linalg.min_norm_solution(wide, b, x0),
                               pinv @ b + (np.eye(12) - pinv @ wide) @ x0, atol=1e-12)
    square = rng.standard_normal((12, 12)) + 12 * np.eye(12)
    np.testing.assert_allclose(small_linalg.min_norm_solution(square, x0), np.linalg.solve(square, x0),
                               atol=1e-12)
    # Rank deficient (two equal rows): A A^T is singular, the SVD pseudoinverse takes over.
    deficient = wide.copy()
    deficient[1] = deficient[0]
    b[1] = b[0]
    x = small_linalg.min_norm_solution(deficient, b)
    np.testing.assert_allclose(x, np.linalg.pinv(deficient) @ b, atol=1e-10)
    np.testing.assert_allclose(deficient @ x, b, atol=1e-10)
