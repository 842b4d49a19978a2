"""The exact IMU of a floating base that moves along a known pose trajectory, for the EKF tests."""

from dataclasses import dataclass

import numpy as np

from afc_drake.numerics import rotations as SO3

#: Gravity, world frame, m/s^2.
G_W = np.array([0.0, 0.0, -9.81])


@dataclass
class BaseMotion:
    """The base at t and what an ideal IMU at ``X_BI`` on it measures (central differences)."""

    R_WB: np.ndarray  # base rotation
    p_WB: np.ndarray  # base position, m
    w_WB_W: np.ndarray  # base angular velocity, world frame, rad/s
    v_WB: np.ndarray  # base linear velocity, world frame, m/s
    omega_I: np.ndarray  # gyro: angular velocity in the IMU frame, rad/s
    f_I: np.ndarray  # accelerometer: specific force in the IMU frame, m/s^2


def exact_imu(base_pose, t, X_BI, h=1e-3) -> BaseMotion:
    """``base_pose(t) -> RigidTransform`` (X_WB) differentiated at t with step ``h`` s:
    the IMU's acceleration from the second difference of its position, the angular velocity from
    the rotation between t - h and t + h."""
    R_BI, p_BI = X_BI
    X = [base_pose(t + k * h) for k in (-1, 0, 1)]
    R = [x.rotation().matrix() for x in X]
    p_I = [x.translation() + r @ p_BI for x, r in zip(X, R)]
    a_WI = (p_I[2] - 2 * p_I[1] + p_I[0]) / h**2
    w_B = SO3.so3_log(R[0].T @ R[2]) / (2 * h)
    return BaseMotion(R_WB=R[1], p_WB=X[1].translation(), w_WB_W=R[1] @ w_B,
                      v_WB=(X[2].translation() - X[0].translation()) / (2 * h),
                      omega_I=R_BI.T @ w_B, f_I=(R[1] @ R_BI).T @ (a_WI - G_W))
