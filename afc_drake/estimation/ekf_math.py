"""The EKF's math, Eq. (E1)-(E8) of docs/equations.md: plain functions and the kernels a tick
runs.

The kernels (`afc_drake.jit`) work on the packed nominal state and the error state of
`ekf_layout` and index them only by its offsets (``X_*``, ``E_*``); the plain functions take and
return `EkfNominal` and any array-like. ``config`` arguments are an `ekf.EkfConfig`.
"""

import numpy as np
from pydrake.math import RollPitchYaw

from afc_drake.estimation.ekf_layout import (
    BLOCKS,
    E_BA,
    E_BG,
    E_P,
    E_SOLE_P,
    E_SOLE_THETA,
    E_THETA,
    E_V,
    ERR_BA,
    ERR_BG,
    ERR_P,
    ERR_SOLE_P,
    ERR_SOLE_THETA,
    ERR_THETA,
    ERR_V,
    ERROR_DIM,
    IMU_SAMPLE_DIM,
    MEAS_DIM,
    MEAS_P,
    MEAS_THETA,
    NUM_SOLES,
    ROTATION,
    ROTATION_BLOCKS,
    SOLE_ERROR_DIM,
    VECTOR_BLOCKS,
    X_BA,
    X_BG,
    X_P,
    X_R,
    X_SOLE_P,
    X_SOLE_R,
    X_V,
    EkfNominal,
    pack_nominal,
    sample_offsets,
    unpack_nominal,
)
from afc_drake.jit import floats, kernel
from afc_drake.numerics.rotations import (
    rotation_to_quat_kernel,
    so3_exp,
    so3_exp_kernel,
    so3_log,
    so3_log_kernel,
    so3_right_jacobian_kernel,
)
from afc_drake.numerics.small_linalg import cross3, skew

# --------------------------------------------------------------------------------------------
# Plain functions (on `EkfNominal`).
# --------------------------------------------------------------------------------------------


def retract(x: EkfNominal, dx: np.ndarray) -> EkfNominal:
    """``x [+] dx``: vectors add, rotations compose on the right, ``R Exp(dtheta)``."""
    return unpack_nominal(_retract(pack_nominal(x), floats(dx)))


def local_difference(a: EkfNominal, b: EkfNominal) -> np.ndarray:
    """``a [-] b``: the error dx with ``b [+] dx == a`` (inverse of `retract`)."""
    dx = np.zeros(ERROR_DIM)
    for block in BLOCKS:
        va, vb = getattr(a, block.nominal), getattr(b, block.nominal)
        if block.sole is not None:
            va, vb = va[block.sole], vb[block.sole]
        dx[block.e_slice] = so3_log(vb.T @ va) if block.kind == ROTATION else va - vb
    return dx


def predict_with_jacobian(x: EkfNominal, omega_I, f_I, dt: float, R_BI: np.ndarray,
                          gravity_W: np.ndarray) -> tuple[EkfNominal, np.ndarray]:
    """`predict` and `predict_jacobian` at ``x`` in one pass (the bias-corrected IMU sample and
    ``Exp(omega_B dt)`` are shared), Eq. (E1)-(E3)."""
    x_next, F = _predict(pack_nominal(x), floats(omega_I), floats(f_I), float(dt), floats(R_BI),
                         floats(gravity_W))
    return unpack_nominal(x_next), F


def predict(x: EkfNominal, omega_I, f_I, dt: float, R_BI: np.ndarray,
            gravity_W: np.ndarray) -> EkfNominal:
    """Propagates the nominal state by ``dt`` with one IMU sample, Eq. (E1), (E2)."""
    return predict_with_jacobian(x, omega_I, f_I, dt, R_BI, gravity_W)[0]


def predict_jacobian(x: EkfNominal, omega_I, f_I, dt: float, R_BI: np.ndarray) -> np.ndarray:
    """Error-state transition ``F`` (27 x 27) of `predict` at ``x``, Eq. (E3).

    ``dtheta' = Exp(omega_B dt)^T dtheta - J_r(omega_B dt) R_BI dt db_g``,
    ``dv' = dv - R_WB [f_B]x dt dtheta - R_WB R_BI dt db_a`` and ``dp'`` likewise with ``dt^2/2``.
    """
    return predict_with_jacobian(x, omega_I, f_I, dt, R_BI, np.zeros(3))[1]


def process_noise(config, dt: float, in_contact=(True, True)) -> np.ndarray:
    """Discrete process noise ``Q`` (27 x 27) over ``dt``, Eq. (E3).

    The accelerometer's white noise integrates into velocity (``s^2 dt``) and position
    (``s^2 dt^3 / 3``, cross term ``s^2 dt^2 / 2``); its isotropy makes ``Q`` independent of the
    orientation. A sole not in contact gets the (large) swing noise instead of the contact noise.
    """
    Q = np.zeros((ERROR_DIM, ERROR_DIM))
    i3 = np.eye(3)
    sa2 = config.accel_noise_density_m_per_s2_sqrt_hz**2
    Q[ERR_P, ERR_P] = sa2 * dt**3 / 3.0 * i3
    Q[ERR_P, ERR_V] = Q[ERR_V, ERR_P] = sa2 * dt**2 / 2.0 * i3
    Q[ERR_V, ERR_V] = sa2 * dt * i3
    Q[ERR_THETA, ERR_THETA] = config.gyro_noise_density_rad_per_s_sqrt_hz**2 * dt * i3
    for k in range(NUM_SOLES):
        if in_contact[k]:
            sp = config.sole_position_noise_density_m_per_sqrt_s
            so = config.sole_orientation_noise_density_rad_per_sqrt_s
        else:
            sp = config.swing_sole_position_noise_density_m_per_sqrt_s
            so = config.swing_sole_orientation_noise_density_rad_per_sqrt_s
        Q[ERR_SOLE_P[k], ERR_SOLE_P[k]] = sp**2 * dt * i3
        Q[ERR_SOLE_THETA[k], ERR_SOLE_THETA[k]] = so**2 * dt * i3
    Q[ERR_BA, ERR_BA] = config.accel_bias_random_walk_m_per_s3_sqrt_hz**2 * dt * i3
    Q[ERR_BG, ERR_BG] = config.gyro_bias_random_walk_rad_per_s2_sqrt_hz**2 * dt * i3
    return Q


def kinematics_measurement(x: EkfNominal, p_BI: np.ndarray, k: int):
    """Predicted pose of sole ``k`` in the base frame ``(p_BS, R_BS)``, Eq. (E4)."""
    return _measurement(pack_nominal(x), floats(p_BI), int(k))


def contact_flags(in_contact) -> np.ndarray:
    """One bool per sole, as the kernels take them."""
    return np.array(in_contact, dtype=np.bool_).reshape(NUM_SOLES)


def kinematics_residual(x: EkfNominal, sole_poses_B, p_BI: np.ndarray,
                        in_contact=(True, True)) -> np.ndarray:
    """Stacked residual (6 per sole in contact: position, rotation vector), Eq. (E5).

    ``sole_poses_B[k] = (p_BS, R_BS)`` from the forward kinematics of the encoder readings.
    """
    p_meas = floats([p for p, _ in sole_poses_B])
    R_meas = floats([R for _, R in sole_poses_B])
    return _residual(pack_nominal(x), p_meas, R_meas, floats(p_BI), contact_flags(in_contact))


def kinematics_jacobian(x: EkfNominal, p_BI: np.ndarray, in_contact=(True, True)) -> np.ndarray:
    """Jacobian ``H`` of `kinematics_residual`'s prediction wrt the error state, Eq. (E5).

    Position rows: ``-R_WB^T`` (dp), ``[R_WB^T (p_WS - p_WI)]x`` (dtheta), ``R_WB^T`` (dp_S).
    Rotation rows: ``-R_WS^T R_WB`` (dtheta), ``I`` (dtheta_S).
    """
    return _jacobian(pack_nominal(x), floats(p_BI), contact_flags(in_contact))


def kalman_update(x: EkfNominal, P: np.ndarray, r: np.ndarray, H: np.ndarray,
                  N: np.ndarray) -> tuple[EkfNominal, np.ndarray]:
    """Error-state Kalman update with the Joseph-form covariance, Eq. (E6).

    ``K = P H^T S^-1`` comes from one solve with the symmetric innovation covariance S
    (``K^T = S^-1 H P``), not an explicit inverse.
    """
    x_new, P_new = _kalman_update(pack_nominal(x), floats(P), floats(r), floats(H), floats(N))
    return unpack_nominal(x_new), P_new


def reanchor_soles(x: EkfNominal, P: np.ndarray, sole_poses_B, p_BI: np.ndarray, landing,
                   config) -> tuple[EkfNominal, np.ndarray]:
    """Touch-down re-anchor of the soles flagged in ``landing``, Eq. (E7).

    ``sole_poses_B[k] = (p_BS, R_BS)`` from the forward kinematics of the encoder readings; the
    base estimate in ``x`` is kept. Returns the new state and covariance.
    """
    p_meas = floats([p for p, _ in sole_poses_B])
    R_meas = floats([R for _, R in sole_poses_B])
    xv, P_new = touch_down(pack_nominal(x), floats(P), p_meas, R_meas, floats(p_BI),
                           contact_flags(landing), config.kinematics_position_sigma_m**2,
                           config.kinematics_orientation_sigma_rad**2)
    return unpack_nominal(xv), P_new


def initial_state_from_legs(sole_poses_B, X_BI, config, in_contact=(True, True)) -> EkfNominal:
    """Initial nominal state with the soles in contact flat on level ground at z = 0.

    The base tilt makes the mean normal of the soles in contact (from the leg kinematics)
    vertical; the base yaw is ``config.initial_yaw_rad``; the base position puts their midpoint
    (the one sole's origin in single support) at ``(initial_sole_midpoint_xy_m, 0)``. A swinging
    sole is where the kinematics put it. Velocity zero, biases from the config.
    """
    R_BI, p_BI = X_BI
    ground = [pose for pose, c in zip(sole_poses_B, in_contact) if c]
    if not ground:
        raise ValueError("initial_state_from_legs: at least one sole must be in contact")
    n_B = sum(R_BS[:, 2] for _, R_BS in ground)
    n_B = n_B / np.linalg.norm(n_B)
    # Minimal rotation R0 with R0 n_B = e_z, then a yaw about world z to the configured heading.
    axis = np.cross(n_B, [0.0, 0.0, 1.0])
    angle = np.arctan2(np.linalg.norm(axis), n_B[2])
    R0 = so3_exp(axis / np.linalg.norm(axis) * angle) if np.linalg.norm(axis) > 1e-12 else np.eye(3)
    yaw0 = np.arctan2(R0[1, 0], R0[0, 0])
    R_WB = so3_exp(np.array([0.0, 0.0, config.initial_yaw_rad - yaw0])) @ R0
    mid_B = sum(p for p, _ in ground) / len(ground)
    xy = config.initial_sole_midpoint_xy_m
    p_WB = np.array([xy[0], xy[1], 0.0]) - R_WB @ mid_B
    return state_from_base_pose(R_WB, p_WB, sole_poses_B, p_BI, config)


def initial_state_from_base_pose(sole_poses_B, X_BI, config) -> EkfNominal:
    """Initial nominal state at the configured base pose; the soles follow from the kinematics."""
    R_WB = RollPitchYaw(config.initial_base_rpy_rad).ToRotationMatrix().matrix()
    p_WB = np.asarray(config.initial_base_position_m, dtype=float)
    return state_from_base_pose(R_WB, p_WB, sole_poses_B, X_BI[1], config)


def state_from_base_pose(R_WB, p_WB, sole_poses_B, p_BI, config) -> EkfNominal:
    """The nominal state of the base pose ``(R_WB, p_WB)``, the soles at ``sole_poses_B`` (base
    frame), at rest, the biases from the config."""
    return EkfNominal(
        p_WI=p_WB + R_WB @ p_BI,
        v_WI=np.zeros(3),
        R_WB=R_WB,
        p_WS=tuple(p_WB + R_WB @ p for p, _ in sole_poses_B),
        R_WS=tuple(R_WB @ R for _, R in sole_poses_B),
        b_a=np.asarray(config.initial_accel_bias_m_per_s2, dtype=float),
        b_g=np.asarray(config.initial_gyro_bias_rad_per_s, dtype=float),
    )


def imu_sample_is_valid(omega_I, f_I, config) -> bool:
    """True if both IMU vectors are finite and within the configured ranges."""
    return bool(within(floats(omega_I), config.gyro_range_rad_per_s)
                and within(floats(f_I), config.accel_range_m_per_s2))


# --------------------------------------------------------------------------------------------
# The kernels, on the packed nominal state (`pack_nominal`): what a tick runs.
# --------------------------------------------------------------------------------------------


@kernel
def within(a, bound):
    """Every element finite with ``|a_i| <= bound`` (a NaN fails the comparison, an inf exceeds
    any bound)."""
    for value in a:
        if not abs(value) <= bound:
            return False
    return True


@kernel
def _rotation(xv, start):
    return xv[start:start + 9].copy().reshape(3, 3)


@kernel
def _retract(xv, dx):
    out = xv.copy()
    for x0, e0 in VECTOR_BLOCKS:
        out[x0:x0 + 3] += dx[e0:e0 + 3]
    for x0, e0 in ROTATION_BLOCKS:
        out[x0:x0 + 9] = (_rotation(xv, x0) @ so3_exp_kernel(dx[e0:e0 + 3])).ravel()
    return out


@kernel
def _predict(xv, omega_I, f_I, dt, R_BI, gravity_W):
    """(E1)-(E3): the nominal state after ``dt`` and the error transition F."""
    omega_B = R_BI @ (omega_I - xv[X_BG:X_BG + 3])
    f_B = R_BI @ (f_I - xv[X_BA:X_BA + 3])
    phi = omega_B * dt
    dR = so3_exp_kernel(phi)
    R_WB = _rotation(xv, X_R)
    a_W = R_WB @ f_B + gravity_W
    out = xv.copy()
    out[X_P:X_P + 3] = xv[X_P:X_P + 3] + xv[X_V:X_V + 3] * dt + 0.5 * a_W * dt * dt
    out[X_V:X_V + 3] = xv[X_V:X_V + 3] + a_W * dt
    out[X_R:X_R + 9] = (R_WB @ dR).ravel()
    # dtheta' = Exp(omega_B dt)^T dtheta - J_r(omega_B dt) R_BI dt db_g;
    # dv' = dv - R_WB [f_B]x dt dtheta - R_WB R_BI dt db_a, and dp' likewise with dt^2 / 2.
    F = np.eye(ERROR_DIM)
    dv_dtheta = (R_WB @ skew(f_B)) * -dt
    dv_dba = (R_WB @ R_BI) * -dt
    for i in range(3):
        F[E_P + i, E_V + i] = dt
    F[E_P:E_P + 3, E_THETA:E_THETA + 3] = 0.5 * dt * dv_dtheta
    F[E_P:E_P + 3, E_BA:E_BA + 3] = 0.5 * dt * dv_dba
    F[E_V:E_V + 3, E_THETA:E_THETA + 3] = dv_dtheta
    F[E_V:E_V + 3, E_BA:E_BA + 3] = dv_dba
    F[E_THETA:E_THETA + 3, E_THETA:E_THETA + 3] = dR.T
    F[E_THETA:E_THETA + 3, E_BG:E_BG + 3] = (so3_right_jacobian_kernel(phi) @ R_BI) * -dt
    return out, F


@kernel
def _measurement(xv, p_BI, k):
    """(E4) for sole ``k``: ``p_BS = R_WB^T (p_WS - p_WI) + p_BI``, ``R_BS = R_WB^T R_WS``."""
    R_WB_T = _rotation(xv, X_R).T.copy()
    return (R_WB_T @ (xv[X_SOLE_P[k]:X_SOLE_P[k] + 3] - xv[X_P:X_P + 3]) + p_BI,
            R_WB_T @ _rotation(xv, X_SOLE_R[k]))


@kernel
def _residual(xv, p_meas, R_meas, p_BI, in_contact):
    """(E5): 6 rows per sole in contact, ``p_meas - p_BS`` and ``Log(R_BS^T R_meas)``."""
    r = np.empty(MEAS_DIM * np.sum(in_contact))
    i = 0
    for k in range(NUM_SOLES):
        if in_contact[k]:
            p_pred, R_pred = _measurement(xv, p_BI, k)
            r[i + MEAS_P:i + MEAS_P + 3] = p_meas[k] - p_pred
            r[i + MEAS_THETA:i + MEAS_THETA + 3] = so3_log_kernel(R_pred.T @ R_meas[k])
            i += MEAS_DIM
    return r


@kernel
def _jacobian(xv, p_BI, in_contact):
    """(E5): H of `_residual`'s prediction with respect to the error state."""
    H = np.zeros((MEAS_DIM * np.sum(in_contact), ERROR_DIM))
    R_WB = _rotation(xv, X_R)
    R_T = R_WB.T.copy()
    r = 0
    for k in range(NUM_SOLES):
        if in_contact[k]:
            rp, rt, ep, et = r + MEAS_P, r + MEAS_THETA, E_SOLE_P[k], E_SOLE_THETA[k]
            H[rp:rp + 3, E_P:E_P + 3] = -R_T
            p_IS_W = xv[X_SOLE_P[k]:X_SOLE_P[k] + 3] - xv[X_P:X_P + 3]
            H[rp:rp + 3, E_THETA:E_THETA + 3] = skew(R_T @ p_IS_W)
            H[rp:rp + 3, ep:ep + 3] = R_T
            H[rt:rt + 3, E_THETA:E_THETA + 3] = -(_rotation(xv, X_SOLE_R[k]).T @ R_WB)
            for i in range(3):
                H[rt + i, et + i] = 1.0
            r += MEAS_DIM
    return H


@kernel
def _kalman_update(xv, P, r, H, N):
    """(E6): gain by one solve with S, Joseph-form covariance, then the retraction."""
    PHt = P @ H.T
    S = H @ PHt + N
    K = np.linalg.solve(S, PHt.T).T.copy()
    IKH = np.eye(P.shape[0]) - K @ H
    P_new = IKH @ P @ IKH.T + K @ N @ K.T
    return _retract(xv, K @ r), 0.5 * (P_new + P_new.T)


@kernel
def filter_step(xv, P, omega_I, f_I, dt, R_BI, gravity_W, Q, p_meas, R_meas, p_BI, in_contact, N,
                update, gate):
    """One tick on the packed state: predict (E1)-(E3), then, if ``update``, the kinematic
    update (E4)-(E6) with the measured sole poses ``p_meas`` (2 x 3), ``R_meas`` (2 x 3 x 3).
    With ``gate`` > 0, (E8) first: a sole in contact whose normalized innovation squared
    exceeds ``gate`` is left out (the one with the smaller of two is kept if both exceed it).
    Returns the new packed state and covariance, and the flags of the soles measured."""
    xv, F = _predict(xv, omega_I, f_I, dt, R_BI, gravity_W)
    P = F @ P @ F.T + Q
    accepted = in_contact.copy()
    m = MEAS_DIM * np.sum(in_contact)
    if not update or m == 0:
        return xv, P, accepted
    r = _residual(xv, p_meas, R_meas, p_BI, in_contact)
    H = _jacobian(xv, p_BI, in_contact)
    if gate > 0.0:
        # Each sole's NIS from its 6 x 6 diagonal block of the stacked S = H P H^T + N.
        S = H @ P @ H.T + N[0:m, 0:m]
        nis = np.full(NUM_SOLES, np.inf)
        block = 0
        for k in range(NUM_SOLES):
            if in_contact[k]:
                rows = slice(MEAS_DIM * block, MEAS_DIM * block + MEAS_DIM)
                nis[k] = r[rows] @ np.linalg.solve(S[rows, rows].copy(), r[rows])
                accepted[k] = nis[k] <= gate
                block += 1
        if not accepted[0] and not accepted[1]:
            best = 0 if nis[0] <= nis[1] else 1
            accepted[best] = in_contact[best]
        if np.sum(accepted) < np.sum(in_contact):  # one of two soles out: the other's rows
            keep = 0 if accepted[0] else MEAS_DIM
            r, H = r[keep:keep + MEAS_DIM].copy(), H[keep:keep + MEAS_DIM].copy()
            m = MEAS_DIM
    xv, P = _kalman_update(xv, P, r, H, N[0:m, 0:m].copy())
    return xv, P, accepted


@kernel
def touch_down(xv, P, p_meas, R_meas, p_BI, landing, var_p, var_theta):
    """(E7): re-anchors each sole ``k`` with ``landing[k]`` at the forward kinematics ``p_meas[k]``,
    ``R_meas[k]`` from the current base, with the covariance of that function of the base error
    and the kinematic noise (variances ``var_p``, ``var_theta``). Returns new arrays."""
    out = xv.copy()
    P = P.copy()
    R_WB = _rotation(xv, X_R)
    for k in range(NUM_SOLES):
        if landing[k]:
            e0 = E_SOLE_P[k]  # the sole's dp_S, dtheta_S (`SOLE_ERROR_DIM`)
            r_B = p_meas[k] - p_BI
            out[X_SOLE_P[k]:X_SOLE_P[k] + 3] = xv[X_P:X_P + 3] + R_WB @ r_B
            out[X_SOLE_R[k]:X_SOLE_R[k] + 9] = (R_WB @ R_meas[k]).ravel()
            # dp_S = dp + Jp dtheta - R_WB n_p, dtheta_S = Jt dtheta + n_theta.
            Jp = -(R_WB @ skew(r_B))
            Jt = R_meas[k].T.copy()
            P_theta = P[E_THETA:E_THETA + 3, :].copy()
            # J P_b*: the new sole's covariance with every error state.
            M = np.empty((SOLE_ERROR_DIM, ERROR_DIM))
            M[0:3, :] = P[E_P:E_P + 3, :] + Jp @ P_theta
            M[3:6, :] = Jt @ P_theta
            M_theta = M[:, E_THETA:E_THETA + 3].copy()
            P_SS = np.empty((SOLE_ERROR_DIM, SOLE_ERROR_DIM))  # J P_bb J^T
            P_SS[:, 0:3] = M[:, E_P:E_P + 3] + M_theta @ Jp.T.copy()
            P_SS[:, 3:6] = M_theta @ Jt.T.copy()
            for i in range(3):
                P_SS[i, i] += var_p
                P_SS[3 + i, 3 + i] += var_theta
            P[e0:e0 + SOLE_ERROR_DIM, :] = M
            P[:, e0:e0 + SOLE_ERROR_DIM] = M.T
            P[e0:e0 + SOLE_ERROR_DIM, e0:e0 + SOLE_ERROR_DIM] = 0.5 * (P_SS + P_SS.T)
    return out, P


@kernel
def state_estimate(xv, sample, R_BI, p_BI):
    """The ``state_estimate`` output from the packed state and the last valid samples.

    The filter tracks the IMU origin; ``p_WB = p_WI - R_WB p_BI`` and ``v_WB = v_WI - w x (R_WB
    p_BI)``, with the bias-corrected gyro ``w = R_WB R_BI (omega_I - b_g)`` (Eq. (E1)); the
    joints are the last valid encoder readings. Drake's ordering: ``[quat_wxyz (4), p_WB (3),
    q_j (n), w_WB (3), v_WB (3), qdot_j (n)]``.
    """
    n = (sample.size - IMU_SAMPLE_DIM) // 2
    s_q, s_v, s_gyro, _, _ = sample_offsets(n)
    R_WB = _rotation(xv, X_R)
    w_W = R_WB @ (R_BI @ (sample[s_gyro:s_gyro + 3] - xv[X_BG:X_BG + 3]))
    r_W = R_WB @ p_BI
    out = np.empty(13 + 2 * n)
    out[0:4] = rotation_to_quat_kernel(R_WB)
    out[4:7] = xv[X_P:X_P + 3] - r_W
    out[7:7 + n] = sample[s_q:s_q + n]
    out[7 + n:10 + n] = w_W
    out[10 + n:13 + n] = xv[X_V:X_V + 3] - cross3(w_W, r_W)
    out[13 + n:] = sample[s_v:s_v + n]
    return out
