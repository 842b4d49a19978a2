"""The model adaptation's math: the regression of the base rows, the Kalman filter on the
parameters, their prior, bounds and ties (`model_adaptation.ModelParameterEstimator` runs it).

The prediction error (docs/equations.md, "Model adaptation"). In double support the sole wrenches
F are unknown (no force sensor). The joint rows of (1a) give them from the joint torques,
``F = J_cj^-T (M_j. vdot + h_j - tau)``, and the base rows, which hold no torque, must then balance:

    M_b. vdot + h_b - P (M_j. vdot + h_j) + P tau = 0,      P = J_cb^T J_cj^-T   (6 x n)

with ``tau = kappa * tau_cmd - (theta_c sign(qdot) + theta_s qdot)`` (the torque the drives
deliver: true-over-nominal factor times the command, less the sliding friction). The upper body's mass m and
first moment ``h_B = m p_BoBcm`` (base frame) enter the base rows only (the base body is the root
of the tree, so it is in no joint's subtree), linearly:

    [tau_Bo; f_Bo] = [-[a - g]x R h_B;  m (a - g) + ([alpha]x + [omega]x^2) R h_B]

(its rotational inertia aside). So the six equations are linear in the 4 + 3n parameters
``phi = [m; h_B; kappa; theta_c; theta_s]``: ``Y phi = z``. Both sides are low-passed with the
same filter (the acceleration is a finite difference of the estimated velocity), and a Kalman
filter on phi (a random walk: parameters that drift, like friction that heats) fuses them with a
prior (the controller's nominal model). Directions the motion does not excite keep their prior;
the estimates are clipped into physically consistent bounds after each update.

Identifiability (docs/equations.md): six equations per sample for 4 + 3n unknowns; joint-torque
errors that only squeeze the feet together (the internal wrenches) never show. A uniform torque
factor error and an upper-body mass error give nearly the same torques in statics (only the legs'
own weight tells them apart), so the squat alone identifies their ratio, not each.
"""

from dataclasses import dataclass

import numpy as np

from afc_drake.jit import floats, kernel
from afc_drake.numerics.constants import GRAVITY_MPS2
from afc_drake.numerics.small_linalg import skew

#: The parameters ``phi = [m (kg); h_B (3, kg m, base frame); kappa (n); theta_c (n, N m);
#: theta_s (n, N m s/rad)]``: the index of the upper body's mass, the start of its first moment,
#: the number of upper-body parameters (the joints' groups follow, `group_offsets`).
PHI_MASS, PHI_H_B = 0, 1
NUM_BODY_PARAMETERS = 4


@kernel
def group_offsets(n):
    """Where the joints' groups start in ``phi`` for ``n`` joints: ``(kappa, theta_c, theta_s,
    end)``."""
    return (NUM_BODY_PARAMETERS, NUM_BODY_PARAMETERS + n, NUM_BODY_PARAMETERS + 2 * n,
            NUM_BODY_PARAMETERS + 3 * n)


@kernel
def upper_body_regressor(R_WB, a_WBo, alpha_WB, w_WB):
    """The base rows (Drake's ``[torque about Bo; force]``, world) of the base body's own
    Newton-Euler wrench, as a 6 x 4 matrix on ``[m; h_B]`` (``h_B = m p_BoBcm`` in the base frame;
    rotational inertia left out): gravity and the base's acceleration, see the module docstring."""
    Y = np.zeros((6, NUM_BODY_PARAMETERS))
    a_minus_g = a_WBo.copy()
    a_minus_g[2] += GRAVITY_MPS2
    Y[0:3, PHI_H_B:PHI_H_B + 3] = -skew(a_minus_g) @ R_WB
    Y[3:6, PHI_MASS] = a_minus_g
    W = skew(w_WB)
    Y[3:6, PHI_H_B:PHI_H_B + 3] = (skew(alpha_WB) + W @ W) @ R_WB
    return Y


@kernel
def base_row_regression(M, h, J_c, vdot, tau_cmd, qdot_j, R_WB, w_WB, body_parameters, sliding, kappa_rest):
    """``(Y, z, P)`` of ``Y phi = z`` (6 rows, 4 + 3n columns) at one sample, and the map ``P``
    (6 x n) of joint torques onto the base rows; see the module docstring.

    ``M``, ``h``: the controller model's mass matrix and ``C v - tau_g`` at the estimate, its
    upper body at ``body_parameters`` (``[m; h_B]``); ``J_c``: the stacked sole Jacobians (12 x nv);
    ``vdot``: the generalized acceleration; ``tau_cmd``: the joint command (n, N m); ``qdot_j``:
    the joint velocities; ``R_WB``, ``w_WB``: the base orientation and angular velocity (world);
    ``sliding``: 1.0 for each joint that slides (its friction is ``theta_c sign(qdot) + theta_s
    qdot``), 0.0 for one at rest: its static friction, anywhere within the stiction and constant
    while it rests, is not modelled (the sample's noise), and it hides the joint's torque factor
    too (a factor error on a steady torque is one more steady torque), so that column goes as well;
    the joint's torque enters ``z`` at the factor ``kappa_rest`` (the current estimate).
    """
    nb = 6
    n = M.shape[0] - nb
    J_cb, J_cj = J_c[:, :nb].copy(), J_c[:, nb:].copy()
    # P^T = J_cj^-1 J_cb, i.e. P = J_cb^T J_cj^-T (J_cj: square, one 6 x 6 block per leg).
    P = np.linalg.solve(J_cj, J_cb).T.copy()
    joint_rows = M[nb:, :].copy() @ vdot + h[nb:]
    y0 = M[:nb, :].copy() @ vdot + h[:nb] - P @ joint_rows
    Y_body = upper_body_regressor(R_WB, vdot[3:6].copy(), vdot[0:3].copy(), w_WB)
    kappa0, theta_c0, theta_s0, size = group_offsets(n)
    Y = np.zeros((nb, size))
    Y[:, 0:NUM_BODY_PARAMETERS] = Y_body
    for i in range(n):
        Y[:, kappa0 + i] = P[:, i] * tau_cmd[i] * sliding[i]
        Y[:, theta_c0 + i] = -P[:, i] * np.sign(qdot_j[i]) * sliding[i]
        Y[:, theta_s0 + i] = -P[:, i] * qdot_j[i] * sliding[i]
    # A joint at rest delivers its command at the factor estimated so far.
    z = Y_body @ body_parameters - y0 - P @ (kappa_rest * tau_cmd * (1.0 - sliding))
    return Y, z, P


@kernel
def kalman_parameter_update(phi, P, Y, z, R, Q_diag, P_max_diag, lo, hi):
    """One Kalman update of the parameters ``phi`` (random walk ``Q``, measurement ``Y phi = z``
    with noise covariance ``R``, 6 x 6), then the bounds: ``phi`` clipped into ``[lo, hi]`` and each variance capped
    at its prior (``D P D`` with a diagonal ``D <= 1``: it stays positive semi-definite; a
    direction the motion never excites neither learns nor forgets). Returns ``(phi, P)``."""
    P = P + np.diag(Q_diag)
    PYt = P @ Y.T
    S = Y @ PYt + R
    K = np.linalg.solve(S, PYt.T).T
    phi = phi + K @ (z - Y @ phi)
    P = P - K @ S @ K.T
    P = 0.5 * (P + P.T)
    d = np.sqrt(np.minimum(1.0, P_max_diag / np.maximum(np.diag(P).copy(), 1e-300)))
    P = (P * d).T * d
    return np.minimum(np.maximum(phi, lo), hi), P


@kernel
def motion_step(qdot, sliding_before, still_below, sliding_above):
    """Each joint's motion class, 1.0 where it slides (``|qdot| >= sliding_above``), 0.0 where it
    rests (``< still_below``) and, in between, what it was; and whether any joint is reversing (a
    sliding joint slowed into the band between) or changed class (one tick). A joint at rest
    whose velocity wanders into the band without reaching ``sliding_above`` (estimate noise, or a
    friction feed-forward that rocks it) still rests: its friction is static, not a reversal's."""
    speed = np.abs(qdot)
    sliding = np.where(speed >= sliding_above, 1.0, np.where(speed < still_below, 0.0, sliding_before))
    reversing = np.any((speed >= still_below) & (speed < sliding_above) & (sliding_before > 0.5))
    return sliding, reversing or np.any(sliding != sliding_before)


@kernel
def low_pass(Y_f, z_f, Y, z, alpha):
    """One step of the first-order low-pass on both sides of the regression."""
    return alpha * Y_f + (1.0 - alpha) * Y, alpha * z_f + (1.0 - alpha) * z


def consistent_body_parameters(parameters, com_m, com_bound_m: float) -> np.ndarray:
    """``[m; h_B]`` with its CoM ``h_B / m`` clipped into the box ``com_m +- com_bound_m`` (the
    mass is bounded by the update; see `prior`)."""
    return _consistent_body_parameters(floats(parameters), floats(com_m), float(com_bound_m))


@kernel
def _consistent_body_parameters(parameters, com_m, com_bound_m):
    out = parameters.copy()
    m = parameters[PHI_MASS]
    com = np.minimum(np.maximum(parameters[PHI_H_B:PHI_H_B + 3] / m, com_m - com_bound_m), com_m + com_bound_m)
    out[PHI_H_B:PHI_H_B + 3] = m * com
    return out


@kernel
def estimate_step(phi_r, P, Y_f, z_f, T, W, still_variance, R_diag, Q, P_max, lo, hi, com0, com_bound, body_keep):
    """One update of the tied parameters ``phi_r`` (`kalman_parameter_update` on ``Y_f T``, the
    joints at rest's static friction ``W diag(still_variance) W^T`` added to the noise), then the
    upper body made consistent (`consistent_body_parameters`). Returns ``(phi_r, P, phi = T phi_r,
    the standard deviation of phi)``."""
    R = np.diag(R_diag) + (W * still_variance) @ W.T
    phi_r, P = kalman_parameter_update(phi_r, P, Y_f @ T, z_f, R, Q, P_max, lo, hi)
    phi = T @ phi_r
    phi[0:NUM_BODY_PARAMETERS] = _consistent_body_parameters(phi[0:NUM_BODY_PARAMETERS].copy(), com0, com_bound)
    for k in range(body_keep.size):
        phi_r[k] = phi[body_keep[k]]
    phi = T @ phi_r
    std = np.sqrt(np.maximum(np.sum((T @ P) * T, axis=1), 0.0))
    return phi_r, P, phi, std


def friction_feedforward_torque(theta_c, theta_s, qdot, band):
    """The identified friction, ``theta_c tanh(qdot / b) + theta_s qdot`` (N m, along the motion:
    the torque the joint loses and the command adds back)."""
    return _friction_feedforward(floats(theta_c), floats(theta_s), floats(qdot), float(band))


@kernel
def _friction_feedforward(theta_c, theta_s, qdot, band):
    return theta_c * np.tanh(qdot / band) + theta_s * qdot


@dataclass(frozen=True)
class ParameterLayout:
    """Where each group sits in ``phi`` for ``n`` joints: ``[m; h_B (3); kappa (n); theta_c (n); theta_s (n)]``."""

    n: int

    @property
    def size(self) -> int:
        return group_offsets(self.n)[3]

    @property
    def h_B(self) -> slice:
        return slice(PHI_H_B, PHI_H_B + 3)

    @property
    def kappa(self) -> slice:
        return slice(*group_offsets(self.n)[0:2])

    @property
    def theta_c(self) -> slice:
        return slice(*group_offsets(self.n)[1:3])

    @property
    def theta_s(self) -> slice:
        return slice(*group_offsets(self.n)[2:4])


def prior(config, mass_kg: float, com_m, n: int, fitted_factors=None):
    """``(phi_0, P_0, Q diagonal per s, lo, hi)`` from the config (a
    `model_adaptation.ModelAdaptationConfig`) and the model's upper body
    (``mass_kg``, ``com_m`` in the base frame). The torque factors' prior is correlated: a factor
    common to every drive (``torque_factor_prior_std``) and each joint's own spread about it
    (``torque_factor_spread_std``): a joint the motion never moves then learns its factor from the
    joints that do.

    ``fitted_factors`` (n, NaN where there is none): factors identified on the hung robot
    (``afc-identify``): those joints start there with ``fitted_torque_factor_std``; the others at
    the fitted joints' median with ``torque_factor_spread_std`` (their common factor is known)."""
    c = config
    L = ParameterLayout(n)
    com_m = np.asarray(com_m, dtype=float)
    phi = np.zeros(L.size)
    phi[PHI_MASS], phi[L.h_B] = mass_kg, mass_kg * com_m
    phi[L.kappa], phi[L.theta_c], phi[L.theta_s] = 1.0, c.coulomb_prior_nm, c.viscous_prior_nms_per_rad
    std = np.zeros(L.size)
    walk = np.zeros(L.size)
    std[PHI_MASS], walk[PHI_MASS] = c.mass_prior_std_fraction * mass_kg, c.mass_random_walk_fraction * mass_kg
    # h_B = m p: its spread from the CoM's (the mass's share is second order).
    std[L.h_B], walk[L.h_B] = mass_kg * np.asarray(c.com_prior_std_m, dtype=float), mass_kg * c.com_random_walk_m
    std[L.kappa], walk[L.kappa] = np.hypot(c.torque_factor_prior_std, c.torque_factor_spread_std), c.torque_factor_random_walk
    std[L.theta_c], walk[L.theta_c] = c.coulomb_prior_std_nm, c.coulomb_random_walk_nm
    std[L.theta_s], walk[L.theta_s] = c.viscous_prior_std_nms_per_rad, c.viscous_random_walk_nms_per_rad
    m_lo, m_hi = (1.0 - c.mass_bound_fraction) * mass_kg, (1.0 + c.mass_bound_fraction) * mass_kg
    # h_B is bounded through the CoM it implies (`consistent_body_parameters`), not here.
    lo = np.concatenate([[m_lo], np.full(3, -np.inf), np.full(n, c.torque_factor_min), np.zeros(2 * n)])
    hi = np.concatenate([[m_hi], np.full(3, np.inf), np.full(n, c.torque_factor_max),
                         np.full(n, c.coulomb_max_nm), np.full(n, c.viscous_max_nms_per_rad)])
    fitted = np.full(n, np.nan) if fitted_factors is None else np.asarray(fitted_factors, dtype=float)
    known = np.isfinite(fitted)
    if known.any():
        phi[L.kappa] = np.where(known, fitted, np.median(fitted[known]))
        std[L.kappa] = np.where(known, c.fitted_torque_factor_std, c.torque_factor_spread_std)
    P0 = np.diag(std**2)
    if not known.any():
        P0[L.kappa, L.kappa] += c.torque_factor_prior_std**2 * (np.ones((n, n)) - np.eye(n))
    return phi, P0, walk**2, lo, hi


def tie_matrix(n: int, mirror_pairs=(), fixed_com_axes=(), com_m=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """``(T, keep)``: ``phi = T phi_r`` with one reduced parameter for each mirrored pair of joints
    ``(i, j)`` (``j``'s torque factor and friction are ``i``'s), the first moment along each of
    ``fixed_com_axes`` (0, 1, 2 = x, y, z) following the mass (``h_a = m com_m[a]``: the CoM
    stays where the model has it), and ``phi_r = phi[keep]``."""
    L = ParameterLayout(n)
    follows = {j: i for i, j in mirror_pairs}
    keep = [PHI_MASS] + [PHI_H_B + a for a in range(3) if a not in fixed_com_axes]
    for group in (L.kappa, L.theta_c, L.theta_s):
        keep += [group.start + i for i in range(n) if i not in follows]
    keep = np.array(keep)
    column = {int(k): c for c, k in enumerate(keep)}
    T = np.zeros((L.size, len(keep)))
    for k in range(L.size):
        if k < NUM_BODY_PARAMETERS:
            if k in column:
                T[k, column[k]] = 1.0
            else:
                T[k, column[PHI_MASS]] = float(com_m[k - PHI_H_B])
            continue
        group_start = NUM_BODY_PARAMETERS + ((k - NUM_BODY_PARAMETERS) // n) * n
        i = k - group_start
        T[k, column[group_start + follows.get(i, i)]] = 1.0
    return T, keep

