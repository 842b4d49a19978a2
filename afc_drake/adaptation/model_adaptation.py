"""Online adaptation of the controller's model (the paper's future work, Sec. V).

The balance controller's model is wrong in ways that no torque sensor reveals: the lumped upper
body (the floating-base body, which carries the robot's trunk, arms and head) is heavier or
lighter than its model and its CoM sits elsewhere; each drive's torque per amp is off; the
friction is unknown. `ModelParameterEstimator` estimates all of them from what the robot measures
(the state estimate and the controller's own torque command), and the controller uses the
estimates: the upper body's mass and CoM go into its model (`CenterOfMassKinematics`), each joint's
command is divided by its estimated torque factor, and the identified friction is added as a
feed-forward, leaving the paper's compensator (Eq. (12)-(16)) only what the model still misses.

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

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from afc_drake.jit import floats, kernel
from afc_drake.kinematics.com_kinematics import NUM_BASE_VELOCITIES, TaskKinematics
from afc_drake.numerics.constants import GRAVITY_MPS2, GRAVITY_W
from afc_drake.numerics.small_linalg import quat_to_rotation_kernel, skew
from afc_drake.yaml_schema import check_numbers

#: Gravity in world, m/s^2.
GRAVITY = GRAVITY_W
#: Number of upper-body parameters: mass (kg), first moment h_B (kg m, base frame).
NUM_BODY_PARAMETERS = 4


@dataclass
class ModelErrorConfig:
    """``controller.model_error``: how the controller's model of the upper body is wrong.

    (The controller's ``mass_error`` scales every body; the plant's torque-factor errors are in
    ``plant.actuator``.)
    """

    #: The upper body's (the floating-base body's) mass in the model is off by this fraction.
    mass_fraction: float = 0.0
    #: The upper body's CoM in the model is moved by this (base frame, m).
    upper_body_com_offset_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def validate(self, where: str = "controller.model_error") -> None:
        if not (np.isfinite(self.mass_fraction) and self.mass_fraction > -1.0):
            raise ValueError(f"{where}.mass_fraction must be finite and > -1, got {self.mass_fraction}")
        offset = np.asarray(self.upper_body_com_offset_m, dtype=float)
        if offset.shape != (3,) or not np.isfinite(offset).all():
            raise ValueError(f"{where}.upper_body_com_offset_m must be 3 finite numbers (m), "
                             f"got {self.upper_body_com_offset_m}")


@dataclass
class ModelAdaptationConfig:
    """``controller.model_adaptation``: the estimator of `ModelParameterEstimator` (off by default)."""

    #: Estimate the model online and use it in the controller.
    enabled: bool = False
    #: Updates start this long after the start (the state estimate settles), s.
    start_time_s: float = 0.5
    #: Cut-off of the first-order low-pass applied to both sides of the regression, Hz.
    filter_cutoff_hz: float = 2.0
    #: Width b of the smooth sign tanh(qdot / b) of the friction feed-forward, rad/s.
    coulomb_velocity_band_rad_per_s: float = 0.02
    #: A joint slides above this speed (its friction is Coulomb and viscous) and is at rest below
    #: ``still_velocity_rad_per_s`` (its friction static, unknown); a sliding joint slowed in between
    #: reverses, and its friction is neither: no update while any joint is there, nor for
    #: ``hold_off_s`` after any joint changed between the two (rad/s, rad/s, s). A joint at rest
    #: in between still rests.
    sliding_velocity_rad_per_s: float = 0.05
    still_velocity_rad_per_s: float = 0.02
    hold_off_s: float = 0.5
    #: Start the torque factors from those ``afc-identify`` found on the hung robot (the
    #: ``torque_factor`` of ``controller.friction_fit``): the squat alone cannot tell a common
    #: factor from the upper body's mass; the hung robot's joint rows can (no upper body in them).
    #: A joint whose fitted factor has a standard error above ``fit_max_std`` keeps no fitted
    #: factor (on REEM-C's excitation: the hip yaw and ankle roll, 0.006-0.008, which came out
    #: 35-40 % low; the others 0.001-0.0034, within 5 %).
    torque_factors_from_fit: bool = False
    fitted_torque_factor_std: float = 0.03
    fit_max_std: float = 0.004
    #: Prior standard deviations (the prior means are the controller's model: its upper body,
    #: factors 1, friction ``*_prior_nm*``). 0 keeps that parameter at its prior (not estimated).
    mass_prior_std_fraction: float = 0.15
    #: Per axis (base frame). The height's default is 0: while the base does not tilt the CoM
    #: height has no moment arm about gravity and the motion cannot tell it (it stays the model's).
    com_prior_std_m: list[float] = field(default_factory=lambda: [0.05, 0.05, 0.0])
    torque_factor_prior_std: float = 0.15
    torque_factor_spread_std: float = 0.05
    coulomb_prior_nm: float = 0.0
    coulomb_prior_std_nm: float = 10.0
    viscous_prior_nms_per_rad: float = 0.0
    viscous_prior_std_nms_per_rad: float = 10.0
    #: Random-walk densities (how fast each parameter may drift), per sqrt(s).
    mass_random_walk_fraction: float = 0.0
    com_random_walk_m: float = 0.0
    torque_factor_random_walk: float = 0.0
    coulomb_random_walk_nm: float = 4.0
    viscous_random_walk_nms_per_rad: float = 4.0
    #: Standard deviation of the filtered prediction error: torque rows (N m), force rows (N). Five
    #: times what it is at the true parameters (0.03-2 N m, 0.2-6 N away from reversals on the
    #: squat): the filtered samples are correlated over ~16 ticks and the friction model is not
    #: LuGre, and a filter that believes each sample is independent chases both.
    torque_residual_std_nm: float = 10.0
    force_residual_std_n: float = 30.0
    #: Standard deviation of the static friction a joint at rest may hold, N m (it enters the
    #: noise of the rows that joint's torque reaches). It holds whatever the compensator pushes
    #: into it too: on the squat, 5 N m let the estimate drift 10 % in mass, 15 N m 3 %.
    static_friction_std_nm: float = 15.0
    #: The Kalman update runs every this many controller ticks (the filtered samples in between
    #: are nearly the same sample; the low-pass runs every tick).
    update_every_ticks: int = 5
    #: Physical bounds: the mass within this fraction of the model's, the CoM within this distance
    #: of it (per axis, m), factors in [min, max], friction non-negative and below the max.
    mass_bound_fraction: float = 0.5
    com_bound_m: float = 0.1
    torque_factor_min: float = 0.5
    torque_factor_max: float = 1.5
    coulomb_max_nm: float = 30.0
    viscous_max_nms_per_rad: float = 30.0
    #: The controller uses the estimates (its model's upper body, the command divided by the
    #: factors, the friction feed-forward). False: estimate and log only, the paper's controller
    #: unchanged (identification on a running robot).
    apply_to_controller: bool = True
    #: One torque factor and one friction pair for each pair of mirrored leg joints (left and
    #: right of the same role: the same drive), not one per joint. Halves the unknowns the squat
    #: must tell apart; a robot whose two legs differ sets it false.
    mirror_legs: bool = True
    #: Add the identified friction theta_c tanh(qdot / b) + theta_s qdot to the command.
    friction_feedforward: bool = True
    #: The controller uses the estimates through a first-order low-pass of this time constant (s):
    #: an estimate that jumps (the first samples, a transient) must not jump the command.
    apply_time_constant_s: float = 0.5

    def validate(self, where: str = "controller.model_adaptation") -> None:
        positive = ("filter_cutoff_hz", "coulomb_velocity_band_rad_per_s", "torque_residual_std_nm", "force_residual_std_n",
                    "apply_time_constant_s", "sliding_velocity_rad_per_s", "still_velocity_rad_per_s",
                    "mass_bound_fraction", "com_bound_m", "torque_factor_min", "coulomb_max_nm",
                    "viscous_max_nms_per_rad")
        non_negative = ("start_time_s", "hold_off_s", "static_friction_std_nm", "mass_prior_std_fraction",
                        "torque_factor_prior_std", "torque_factor_spread_std", "coulomb_prior_std_nm",
                        "viscous_prior_std_nms_per_rad", "fitted_torque_factor_std", "fit_max_std", "coulomb_prior_nm", "viscous_prior_nms_per_rad",
                        "mass_random_walk_fraction", "com_random_walk_m", "torque_factor_random_walk",
                        "coulomb_random_walk_nm", "viscous_random_walk_nms_per_rad")
        check_numbers(self, where, positive=positive, non_negative=non_negative, finite=("torque_factor_max",))
        com_std = np.asarray(self.com_prior_std_m, dtype=float)
        if com_std.shape != (3,) or not (np.isfinite(com_std).all() and (com_std >= 0).all()):
            raise ValueError(f"{where}.com_prior_std_m must be 3 finite numbers >= 0 (m), got {self.com_prior_std_m}")
        if not (isinstance(self.update_every_ticks, int) and self.update_every_ticks >= 1):
            raise ValueError(f"{where}.update_every_ticks must be an integer >= 1, got {self.update_every_ticks}")
        if not self.still_velocity_rad_per_s < self.sliding_velocity_rad_per_s:
            raise ValueError(f"{where}.still_velocity_rad_per_s must be < sliding_velocity_rad_per_s, got "
                             f"{self.still_velocity_rad_per_s}, {self.sliding_velocity_rad_per_s}")
        if not self.mass_bound_fraction < 1.0:
            raise ValueError(f"{where}.mass_bound_fraction must be < 1, got {self.mass_bound_fraction}")
        if not self.torque_factor_min < 1.0 < self.torque_factor_max:
            raise ValueError(f"{where}: torque_factor_min < 1 < torque_factor_max must hold, got "
                             f"{self.torque_factor_min}, {self.torque_factor_max}")
        if not self.coulomb_prior_nm <= self.coulomb_max_nm:
            raise ValueError(f"{where}.coulomb_prior_nm must be <= coulomb_max_nm, got {self.coulomb_prior_nm}")
        if not self.viscous_prior_nms_per_rad <= self.viscous_max_nms_per_rad:
            raise ValueError(f"{where}.viscous_prior_nms_per_rad must be <= viscous_max_nms_per_rad, "
                             f"got {self.viscous_prior_nms_per_rad}")


# --------------------------------------------------------------------------------------------
# Pure math.
# --------------------------------------------------------------------------------------------


@kernel
def upper_body_regressor(R_WB, a_WBo, alpha_WB, w_WB):
    """The base rows (Drake's ``[torque about Bo; force]``, world) of the base body's own
    Newton-Euler wrench, as a 6 x 4 matrix on ``[m; h_B]`` (``h_B = m p_BoBcm`` in the base frame;
    rotational inertia left out): gravity and the base's acceleration, see the module docstring."""
    Y = np.zeros((6, 4))
    a_minus_g = a_WBo.copy()
    a_minus_g[2] += GRAVITY_MPS2
    Y[0:3, 1:4] = -skew(a_minus_g) @ R_WB
    Y[3:6, 0] = a_minus_g
    W = skew(w_WB)
    Y[3:6, 1:4] = (skew(alpha_WB) + W @ W) @ R_WB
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
    Y = np.zeros((nb, 4 + 3 * n))
    Y[:, 0:4] = Y_body
    for i in range(n):
        Y[:, 4 + i] = P[:, i] * tau_cmd[i] * sliding[i]
        Y[:, 4 + n + i] = -P[:, i] * np.sign(qdot_j[i]) * sliding[i]
        Y[:, 4 + 2 * n + i] = -P[:, i] * qdot_j[i] * sliding[i]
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
def _motion_step(qdot, sliding_before, still_below, sliding_above):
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
def _low_pass(Y_f, z_f, Y, z, alpha):
    """One step of the first-order low-pass on both sides of the regression."""
    return alpha * Y_f + (1.0 - alpha) * Y, alpha * z_f + (1.0 - alpha) * z


def consistent_body_parameters(parameters, com_m, com_bound_m: float) -> np.ndarray:
    """``[m; h_B]`` with its CoM ``h_B / m`` clipped into the box ``com_m +- com_bound_m`` (the
    mass is bounded by the update; see `prior`)."""
    return _consistent_body_parameters(floats(parameters), floats(com_m), float(com_bound_m))


@kernel
def _consistent_body_parameters(parameters, com_m, com_bound_m):
    out = parameters.copy()
    com = np.minimum(np.maximum(parameters[1:4] / parameters[0], com_m - com_bound_m), com_m + com_bound_m)
    out[1:4] = parameters[0] * com
    return out


@kernel
def _estimate_step(phi_r, P, Y_f, z_f, T, W, still_variance, R_diag, Q, P_max, lo, hi, com0, com_bound, body_keep):
    """One update of the tied parameters ``phi_r`` (`kalman_parameter_update` on ``Y_f T``, the
    joints at rest's static friction ``W diag(still_variance) W^T`` added to the noise), then the
    upper body made consistent (`consistent_body_parameters`). Returns ``(phi_r, P, phi = T phi_r,
    the standard deviation of phi)``."""
    R = np.diag(R_diag) + (W * still_variance) @ W.T
    phi_r, P = kalman_parameter_update(phi_r, P, Y_f @ T, z_f, R, Q, P_max, lo, hi)
    phi = T @ phi_r
    phi[0:4] = _consistent_body_parameters(phi[0:4].copy(), com0, com_bound)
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
        return NUM_BODY_PARAMETERS + 3 * self.n

    @property
    def kappa(self) -> slice:
        return slice(4, 4 + self.n)

    @property
    def theta_c(self) -> slice:
        return slice(4 + self.n, 4 + 2 * self.n)

    @property
    def theta_s(self) -> slice:
        return slice(4 + 2 * self.n, 4 + 3 * self.n)


def prior(config: ModelAdaptationConfig, mass_kg: float, com_m, n: int, fitted_factors=None):
    """``(phi_0, P_0, Q diagonal per s, lo, hi)`` from the config and the model's upper body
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
    phi[0], phi[1:4] = mass_kg, mass_kg * com_m
    phi[L.kappa], phi[L.theta_c], phi[L.theta_s] = 1.0, c.coulomb_prior_nm, c.viscous_prior_nms_per_rad
    std = np.zeros(L.size)
    walk = np.zeros(L.size)
    std[0], walk[0] = c.mass_prior_std_fraction * mass_kg, c.mass_random_walk_fraction * mass_kg
    # h_B = m p: its spread from the CoM's (the mass's share is second order).
    std[1:4], walk[1:4] = mass_kg * np.asarray(c.com_prior_std_m, dtype=float), mass_kg * c.com_random_walk_m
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
    keep = [0] + [1 + a for a in range(3) if a not in fixed_com_axes]
    for group in (L.kappa, L.theta_c, L.theta_s):
        keep += [group.start + i for i in range(n) if i not in follows]
    keep = np.array(keep)
    column = {int(k): c for c, k in enumerate(keep)}
    T = np.zeros((L.size, len(keep)))
    for k in range(L.size):
        if k < 4:
            if k in column:
                T[k, column[k]] = 1.0
            else:
                T[k, column[0]] = float(com_m[k - 1])
            continue
        group_start = 4 + ((k - 4) // n) * n
        i = k - group_start
        T[k, column[group_start + follows.get(i, i)]] = 1.0
    return T, keep


# --------------------------------------------------------------------------------------------
# The systems.
# --------------------------------------------------------------------------------------------


class ModelParameterEstimator(LeafSystem):
    """Online estimate of the controller model's upper body, torque factors and friction.

    Input ports:
        kinematics: abstract `TaskKinematics` (the controller's model at the estimate).
        state_estimate: nq + nv, ``[q; v]`` (Drake ordering).
        joint_torque: n, the command sent to the drives (N m, nominal factors).
    Output ports (from the state, so the model can use them in the same tick without a loop):
        upper_body_parameters: 4, ``[m (kg); p_BoBcm (3, m, base frame)]``.
        torque_factors: n, kappa_hat (true over nominal torque per amp).
        friction_parameters: 2n, ``[theta_c (N m); theta_s (N m s/rad)]``.
        parameter_std: 4 + 3n, the posterior standard deviation of ``phi`` (its units).
        (The first three give the estimate low-passed with ``apply_time_constant_s``: what the
        controller uses.)
        friction_feedforward: n, `friction_feedforward_torque` at the model's joint velocities
            (zero unless ``friction_feedforward``).

    Discrete state ``[phi; phi_r (the tied parameters the filter estimates); phi_applied; P (of
    phi_r, row-major); Y_f; z_f; v_prev; sliding; changed_at;
    initialized]`` at ``period_s``.
    """

    def __init__(self, num_positions: int, num_velocities: int, mass_kg: float, com_m,
                 config: ModelAdaptationConfig, period_s: float, mirror_pairs=(), fitted_factors=None):
        super().__init__()
        config.validate()
        n = num_velocities - NUM_BASE_VELOCITIES
        self._n, self._nq, self._nv = n, num_positions, num_velocities
        self._config, self._h = config, float(period_s)
        self._layout = L = ParameterLayout(n)
        phi0, P0, Q, lo, hi = prior(config, mass_kg, com_m, n, fitted_factors)
        fixed = [a for a in range(3) if config.com_prior_std_m[a] == 0.0]
        self._T, keep = tie_matrix(n, mirror_pairs if config.mirror_legs else (), fixed, com_m)
        self._body_keep = np.array([k for k in keep if k < 4], dtype=np.int64)
        self._lo, self._hi, self._Q = lo[keep], hi[keep], Q[keep] * period_s
        P0 = P0[np.ix_(keep, keep)]
        self._P_max = np.diag(P0).copy()
        self._com0 = np.asarray(com_m, dtype=float).copy()
        r = len(keep)
        self._R = np.concatenate([np.full(3, config.torque_residual_std_nm**2),
                                  np.full(3, config.force_residual_std_n**2)])
        self._alpha = float(np.exp(-2.0 * np.pi * config.filter_cutoff_hz * period_s))
        p = L.size
        sizes = dict(phi=p, phi_r=r, applied=p, P=r * r, Y=6 * p, z=6, v_prev=num_velocities, sliding=n,
                     changed_at=1, tick=1, ready=1, std=p)
        self._slices, start = {}, 0
        for name in STATE_SEGMENTS:
            self._slices[name] = slice(start, start + sizes[name])
            start += sizes[name]
        #: Where each segment starts (and the end): `_estimator_tick`'s ``o``.
        self._offsets = np.array([self._slices[name].start for name in STATE_SEGMENTS] + [start], dtype=np.int64)
        x0 = np.zeros(start)
        x0[self._slices["phi"]] = x0[self._slices["applied"]] = phi0
        self._blend = 1.0 - float(np.exp(-period_s / config.apply_time_constant_s))
        x0[self._slices["phi_r"]] = phi0[keep]
        x0[self._slices["P"]] = P0.ravel()
        x0[self._slices["std"]] = np.sqrt(np.diag(self._T @ P0 @ self._T.T))
        self._state_index = self.DeclareDiscreteState(x0)

        self._kinematics = self.DeclareAbstractInputPort("kinematics", AbstractValue.Make(None))
        self._state = self.DeclareVectorInputPort("state_estimate", num_positions + num_velocities)
        self._torque = self.DeclareVectorInputPort("joint_torque", n)
        xd = {self.xd_ticket()}
        self.DeclareVectorOutputPort("upper_body_parameters", 4, self._calc_body, prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort("torque_factors", n, self._calc_factors, prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort("friction_parameters", 2 * n, self._calc_friction, prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort("parameter_std", p, self._calc_std, prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort(
            "friction_feedforward", n, self._calc_feedforward,
            prerequisites_of_calc={self.xd_ticket(), self._kinematics.ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(self._h, 0.0, self._update)
        c = config
        self._tick_scalars = np.array([period_s, self._alpha, self._blend, c.still_velocity_rad_per_s,
                                       c.sliding_velocity_rad_per_s, c.update_every_ticks, c.start_time_s,
                                       c.hold_off_s, c.static_friction_std_nm, c.com_bound_m])
        self._compile_kernel(x0)

    def _compile_kernel(self, x0: np.ndarray) -> None:
        """Compiles (or loads from the cache) the tick's kernel with a tick's argument types (the
        state as Drake gives it: read-only), now and not in the first tick."""
        n, nv = self._n, self._nv
        J_c = np.hstack([np.eye(12, NUM_BASE_VELOCITIES), np.eye(12, n)])
        state = x0.copy()
        state.flags.writeable = False
        _estimator_tick(state, self._offsets, np.eye(nv), np.zeros(nv), J_c, np.zeros(nv), np.zeros(n), np.zeros(n),
                        np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3), 0.0, self._tick_scalars, self._T, self._R,
                        self._Q, self._P_max, self._lo, self._hi, self._com0, self._body_keep)

    @property
    def layout(self) -> ParameterLayout:
        return self._layout

    def _phi(self, context) -> np.ndarray:
        """The parameters the controller uses: the estimate, low-passed (``apply_time_constant_s``)."""
        return context.get_discrete_state(self._state_index).get_value()[self._slices["applied"]]

    def _calc_body(self, context, output: BasicVector) -> None:
        body = self._phi(context)[0:4].copy()
        body[1:4] /= body[0]  # [m; h_B] -> [m; p_BoBcm] (kg, m in the base frame)
        output.SetFromVector(body)

    def _calc_factors(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._phi(context)[self._layout.kappa])

    def _calc_friction(self, context, output: BasicVector) -> None:
        phi = self._phi(context)
        output.SetFromVector(np.concatenate([phi[self._layout.theta_c], phi[self._layout.theta_s]]))

    def _calc_std(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._state_index).get_value()[self._slices["std"]])

    def _calc_feedforward(self, context, output: BasicVector) -> None:
        if not self._config.friction_feedforward:
            output.SetFromVector(np.zeros(self._n))
            return
        kin: TaskKinematics = self._kinematics.Eval(context)
        phi = self._phi(context)
        output.SetFromVector(friction_feedforward_torque(
            phi[self._layout.theta_c], phi[self._layout.theta_s], kin.qdot_j,
            self._config.coulomb_velocity_band_rad_per_s))

    def _update(self, context, discrete_state) -> None:
        kin: TaskKinematics = self._kinematics.Eval(context)
        x = _estimator_tick(
            context.get_discrete_state(self._state_index).get_value(), self._offsets, kin.M, kin.h, kin.J_c,
            self._state.Eval(context)[self._nq:], floats(self._torque.Eval(context)), kin.qdot_j,
            kin.base_quaternion_wxyz, kin.base_angular_velocity_rps, context.get_time(), self._tick_scalars,
            self._T, self._R, self._Q, self._P_max, self._lo, self._hi, self._com0, self._body_keep)
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(x)


#: The estimator's state segments, in order (`ModelParameterEstimator`; offsets in `_estimator_tick`).
STATE_SEGMENTS = ("phi", "phi_r", "applied", "P", "Y", "z", "v_prev", "sliding", "changed_at", "tick", "ready", "std")


@kernel
def _estimator_tick(x0, o, M, h, J_c, v, tau, qdot_j, quat_WB, w_WB, now, c, T, R, Q, P_max, lo, hi, com0, body_keep):
    """One tick of `ModelParameterEstimator` on its state ``x0`` (segment ``k`` of
    `STATE_SEGMENTS` at ``o[k]:o[k + 1]``): the motion class, the regression of this sample
    low-passed, every ``update_every_ticks`` the Kalman update (unless nothing slides, a joint
    reverses or changed class less than ``hold_off_s`` ago, or before ``start_time_s``), and the
    applied estimate blended toward the estimate. ``c``: ``[h (s), alpha (low-pass), blend,
    still_below, sliding_above (rad/s), update_every_ticks, start_time_s, hold_off_s,
    static_friction_std_nm, com_bound_m]``. A sample with a non-finite velocity or torque leaves
    the state as it is. Returns the new state."""
    x = x0.copy()
    if not (np.isfinite(v).all() and np.isfinite(tau).all()):
        return x
    phi, phi_r, applied, Pk, Yk, zk, vprev, sl, chg, tick, ready = (
        o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7], o[8], o[9], o[10])
    p, r, n = o[1] - o[0], o[2] - o[1], o[8] - o[7]
    sliding, changed = _motion_step(qdot_j, x[sl:sl + n].copy(), c[3], c[4])
    if changed:
        x[chg] = now
    x[sl:sl + n] = sliding
    if x[ready] > 0.0:
        vdot = (v - x[vprev:vprev + v.size]) / c[0]
        kappa = x[phi + 4:phi + 4 + n].copy()
        Y, z, W = base_row_regression(M, h, J_c, vdot, tau, qdot_j, quat_to_rotation_kernel(quat_WB), w_WB,
                                      x[applied:applied + 4].copy(), sliding, kappa)
        Y_f, z_f = _low_pass(x[Yk:Yk + 6 * p].copy().reshape(6, p), x[zk:zk + 6].copy(), Y, z, c[1])
        x[Yk:Yk + 6 * p] = Y_f.ravel()
        x[zk:zk + 6] = z_f
        x[tick] += 1.0
        due = int(x[tick]) % int(c[5]) == 0
        # A robot at rest cannot tell its load from its static friction: no update unless a
        # joint slides.
        if due and sliding.any() and now >= c[6] and now - x[chg] >= c[7]:
            # A joint at rest holds whatever its static friction takes (anywhere within its
            # stiction): noise on the rows it reaches, W diag(sigma^2) W^T.
            phi_r_new, P_new, phi_new, std = _estimate_step(
                x[phi_r:phi_r + r].copy(), x[Pk:Pk + r * r].copy().reshape(r, r), Y_f, z_f, T, W,
                (1.0 - sliding) * c[8] ** 2, R, Q * c[5], P_max, lo, hi, com0, c[9], body_keep)
            x[phi_r:phi_r + r] = phi_r_new
            x[Pk:Pk + r * r] = P_new.ravel()
            x[phi:phi + p] = phi_new
            x[o[11]:o[11] + p] = std
    # The controller follows the estimate (also while updates pause).
    x[applied:applied + p] += c[2] * (x[phi:phi + p] - x[applied:applied + p])
    x[vprev:vprev + v.size] = v
    x[ready] = 1.0
    return x


class ModelCorrectedCommand(LeafSystem):
    """``joint_torque = (torque + friction_feedforward) / torque_factors`` (n each, N m).

    The command a drive with torque factor kappa_hat (true over nominal) needs to deliver the
    controller's torque plus the identified friction.
    """

    def __init__(self, size: int):
        super().__init__()
        tau = self.DeclareVectorInputPort("torque", size)
        ff = self.DeclareVectorInputPort("friction_feedforward", size)
        kappa = self.DeclareVectorInputPort("torque_factors", size)
        self.DeclareVectorOutputPort(
            "joint_torque", size,
            lambda context, out: out.SetFromVector((tau.Eval(context) + ff.Eval(context)) / kappa.Eval(context)),
            prerequisites_of_calc={tau.ticket(), ff.ticket(), kappa.ticket()},
        )
