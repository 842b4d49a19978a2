"""Linear algebra on the controller's small matrices (6 to 27 rows), at a fraction of the cost.

The per-tick math runs in compiled kernels (`afc_drake.jit`), which call LAPACK directly:
`min_norm_solution_kernel`, `skew`, `cross3` and `quat_to_rotation_kernel` serve them. `solve` is for the math that stays in Python
(the disturbance observer): for matrices this small ``numpy.linalg.solve`` spends most of its
time in its Python wrapper (argument checks, an error-state context, the gufunc dispatch), and
Eigen's LU inverse through ``pydrake.math.inv`` and the product with the right-hand side cost
less. The inverse is the LU solve of the identity, so for the
well-conditioned matrices met here the result agrees with ``solve`` to rounding
(tests/test_small_linalg.py).
"""

import numpy as np
from pydrake.math import inv as _eigen_inverse

from afc_drake.jit import floats, kernel


@kernel
def skew(w):
    """The cross-product matrix ``[w]x`` of a 3-vector array (``skew(w) @ u == cross(w, u)``)."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


@kernel
def cross3(a, b):
    """``a x b`` of two 3-vectors, for kernels (``np.cross`` is not written out for them)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def quat_to_rotation(q) -> np.ndarray:
    """Rotation matrix of the quaternion ``q = [w, x, y, z]`` (normalised first)."""
    return quat_to_rotation_kernel(floats(q))


@kernel
def quat_to_rotation_kernel(q):
    """`quat_to_rotation` of a float64 array, for other kernels."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    s = 2.0 / (w * w + x * x + y * y + z * z)
    return np.array(
        [
            [1 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)],
            [s * (x * y + w * z), 1 - s * (x * x + z * z), s * (y * z - w * x)],
            [s * (x * z - w * y), s * (y * z + w * x), 1 - s * (x * x + y * y)],
        ]
    )


def solve(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A^-1 B`` for a small square ``A`` (``B`` a vector or a matrix).

    Raises ``numpy.linalg.LinAlgError`` if ``A`` is singular to working precision (the inverse
    is not finite), as ``numpy.linalg.solve`` does for an exact zero pivot.
    """
    A_inv = _eigen_inverse(np.asarray(A, dtype=float))
    if not np.isfinite(A_inv).all():
        raise np.linalg.LinAlgError("small_linalg.solve: singular matrix")
    return A_inv @ B


def constrained_inverse_inertia(M_inv: np.ndarray, J: np.ndarray) -> np.ndarray:
    """``M^-1 - M^-1 J^T (J M^-1 J^T)^-1 J M^-1``: the velocity change per unit generalized
    impulse of a system with inverse mass matrix ``M_inv`` whose constraint rows ``J`` (J v = 0,
    e.g. the soles in contact) are held. Written with ``JM = J M^-1`` (``M^-1`` is symmetric)."""
    JM = J @ M_inv
    return M_inv - JM.T @ np.linalg.solve(JM @ J.T, JM)


def min_norm_solution(A: np.ndarray, b: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
    """``A^# b + (I - A^# A) x0`` (``x0`` None = 0) for a full-rank ``A`` (k x n), by solves.

    Square: ``A^-1 b``, the null space is empty. Wide (k < n): ``A^# = A^T (A A^T)^-1``.
    Tall, or rank-deficient (a singular ``A`` or ``A A^T``): the SVD pseudoinverse.
    """
    A, b = floats(A), floats(b)
    return min_norm_solution_kernel(A, b, np.zeros(A.shape[1]) if x0 is None else floats(x0))


@kernel
def min_norm_solution_kernel(A, b, x0):
    """`min_norm_solution` with ``x0`` given (zeros for none), for other kernels."""
    k, n = A.shape
    try:
        if k == n:
            return np.linalg.solve(A, b)
        if k < n:
            # A^# b + x0 - A^# A x0 = x0 + A^T (A A^T)^-1 (b - A x0)
            return x0 + A.T @ np.linalg.solve(A @ A.T, b - A @ x0)
    except Exception:  # singular: numba raises numpy.linalg.LinAlgError
        pass
    A_pinv = np.linalg.pinv(A)
    return A_pinv @ b + x0 - A_pinv @ (A @ x0)
