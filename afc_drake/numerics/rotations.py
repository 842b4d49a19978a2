"""SO(3) math for the filters: exponential and logarithm maps, the right Jacobian, quaternions.

Each kernel (`afc_drake.jit`, named ``*_kernel``) takes float64 arrays and serves other kernels;
each has a plain-Python entry point that takes any array-like. Quaternions are ``[w, x, y, z]``.
The quaternion -> rotation map and ``[w]x`` are `small_linalg.quat_to_rotation` and
`small_linalg.skew` (one definition each).
"""

import math

import numpy as np

from afc_drake.jit import floats, kernel


@kernel
def _rotation_series(phi, c0, c1, c2):
    """``c0 I + c1 [phi]x + c2 [phi]x^2`` in scalar math (``[phi]x^2 = phi phi^T - |phi|^2 I``)."""
    x, y, z = phi[0], phi[1], phi[2]
    return np.array(
        [
            [c0 - c2 * (y * y + z * z), -c1 * z + c2 * x * y, c1 * y + c2 * x * z],
            [c1 * z + c2 * x * y, c0 - c2 * (x * x + z * z), -c1 * x + c2 * y * z],
            [-c1 * y + c2 * x * z, c1 * x + c2 * y * z, c0 - c2 * (x * x + y * y)],
        ]
    )


@kernel
def so3_exp_kernel(phi):
    """`so3_exp` of a float64 3-vector, for other kernels."""
    a2 = phi[0] ** 2 + phi[1] ** 2 + phi[2] ** 2
    if a2 < 1e-8:  # series; the first neglected terms are O(a^4) ~ 1e-16
        return _rotation_series(phi, 1.0, 1.0 - a2 / 6.0, 0.5 - a2 / 24.0)
    a = math.sqrt(a2)
    return _rotation_series(phi, 1.0, math.sin(a) / a, (1.0 - math.cos(a)) / a2)


@kernel
def so3_right_jacobian_kernel(phi):
    """`so3_right_jacobian` of a float64 3-vector, for other kernels."""
    a2 = phi[0] ** 2 + phi[1] ** 2 + phi[2] ** 2
    if a2 < 1e-8:
        return _rotation_series(phi, 1.0, -(0.5 - a2 / 24.0), 1.0 / 6.0 - a2 / 120.0)
    a = math.sqrt(a2)
    return _rotation_series(phi, 1.0, -(1.0 - math.cos(a)) / a2, (a - math.sin(a)) / (a2 * a))


@kernel
def rotation_to_quat_kernel(R):
    """`rotation_to_quat` of a float64 3 x 3 matrix, for other kernels."""
    r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
    r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
    r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
    trace = r00 + r11 + r22
    if trace > max(r00, r11, r22):
        s = 2.0 * math.sqrt(1.0 + trace)
        qw, qx, qy, qz = 0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s
    elif r00 >= r11 and r00 >= r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        qw, qx, qy, qz = (r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s
    elif r11 >= r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        qw, qx, qy, qz = (r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
        qw, qx, qy, qz = (r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s
    scale = (1.0 if qw >= 0.0 else -1.0) / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    return np.array([qw * scale, qx * scale, qy * scale, qz * scale])


@kernel
def quat_to_rotvec_kernel(q):
    """Rotation vector of the unit quaternion ``[w, x, y, z]`` (angle in [0, pi])."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    sin_half = math.sqrt(x * x + y * y + z * z)
    scale = 2.0 if sin_half < 1e-12 else 2.0 * math.atan2(sin_half, w) / sin_half
    return np.array([scale * x, scale * y, scale * z])


@kernel
def so3_log_kernel(R):
    """`so3_log` of a float64 3 x 3 matrix, for other kernels."""
    return quat_to_rotvec_kernel(rotation_to_quat_kernel(R))


def so3_exp(phi) -> np.ndarray:
    """Rotation matrix of the rotation vector ``phi`` (Rodrigues)."""
    return so3_exp_kernel(floats(phi))


def so3_log(R) -> np.ndarray:
    """Rotation vector of the rotation matrix ``R`` (inverse of `so3_exp`, angle in [0, pi])."""
    return so3_log_kernel(floats(R))


def so3_right_jacobian(phi) -> np.ndarray:
    """Right Jacobian ``J_r``: ``Exp(phi + d) ~= Exp(phi) Exp(J_r(phi) d)``."""
    return so3_right_jacobian_kernel(floats(phi))


def rotation_to_quat(R) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` (w >= 0) of the rotation matrix ``R`` (Shepperd)."""
    return rotation_to_quat_kernel(floats(R))


def tilt_angle_rad(R_WB_a: np.ndarray, R_WB_b: np.ndarray) -> float:
    """Angle (rad) between the world vertical seen from two base orientations (yaw-independent)."""
    za, zb = R_WB_a[2, :], R_WB_b[2, :]  # world z in the base frame: R_WB^T e_z
    return float(np.arctan2(np.linalg.norm(np.cross(za, zb)), za @ zb))
