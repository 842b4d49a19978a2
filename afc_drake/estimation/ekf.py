"""The EKF block of Fig. 2: floating-base state from the IMU and the leg encoders.

`FloatingBaseEkf` is an error-state ("multiplicative") extended Kalman filter after Bloesch et al.,
"State Estimation for Legged Robots" (RSS 2012), with the flat-foot extension of Rotella et al.,
"State Estimation for a Humanoid Robot" (IROS 2014): the state holds the base, both soles (position
AND orientation) and the IMU biases; the IMU drives the prediction and the leg forward kinematics
(sole pose relative to the base, from the encoders) is the measurement. The paper ([13] in
Sec. II-A) uses such a filter but prints no equations for it, so this docstring numbers them (E1)-(E8)
(``docs/equations.md`` restates them) and the functions cite those numbers.

Frames and symbols: W world (z up), B the base (pelvis) body, I the IMU frame (the description's
``imu_frame``, fixed to the base, any pose; ``X_BI`` comes from the controller plant),
S_L / S_R the sole frames. ``g`` is the world gravity vector (0, 0, -9.81). Gyro ``omega_I`` and
accelerometer ``f_I`` are in I; ``f_I = R_IW (a_WI - g)`` (specific force, Drake's
`Accelerometer`).

Nominal state x (`EkfNominal`, world frame unless noted):
    p_WI, v_WI   position and velocity of the IMU origin (not of the base origin: filtering the
                 IMU point makes the lever arm ``p_BI`` exact without an angular acceleration;
                 the output converts to the base origin),
    R_WB         base orientation (a rotation matrix, 9 numbers row by row in the context),
    p_WS, R_WS   each sole's position and orientation (stationary while in contact),
    b_a, b_g     accelerometer and gyro biases, in I.
Error state (27): ``[dp, dv, dtheta, dp_L, dtheta_L, dp_R, dtheta_R, db_a, db_g]``, rotations
local (right) errors: ``R = R_hat Exp(dtheta)`` (`retract`).

    (E1) IMU in the base: ``omega_B = R_BI (omega_I - b_g)``, ``f_B = R_BI (f_I - b_a)``,
         ``a_WI = R_WB f_B + g``.
    (E2) prediction over dt: ``p += v dt + a dt^2 / 2``, ``v += a dt``, ``R_WB <- R_WB Exp(omega_B
         dt)``; soles and biases constant (random walks).
    (E3) error transition ``F`` (`predict_jacobian`) and process noise ``Q`` (`process_noise`):
         white IMU noise, bias random walks, sole random walks (small in contact, large in swing).
    (E4) kinematic measurement per sole S (`kinematics_measurement`): ``p_BS = R_WB^T (p_WS -
         p_WI) + p_BI`` and ``R_BS = R_WB^T R_WS``, compared with forward kinematics of the
         encoder readings on the controller's own plant.
    (E5) residual (`kinematics_residual`): ``p_BS_meas - p_BS``, ``Log(R_BS^T R_BS_meas)``; its
         Jacobian ``H`` (`kinematics_jacobian`).
    (E6) update (`kalman_update`): ``K = P H^T (H P H^T + N)^-1``, ``x <- x [+] K r``, Joseph form
         ``P <- (I - K H) P (I - K H)^T + K N K^T`` (the small reset Jacobian of the rotation
         errors is neglected, as in Bloesch et al.).
    (E7) contact switching, per tick, from the schedule ``c_S`` (1 for a load share of at least
         ``contact_min_load_share``, 0 below it or swinging) and the
         flag ``a_S`` "sole S anchored" (kept in the state; both 1 after an initialisation in
         double support):
           * ``Q`` of (E3) is the one of ``c = (c_L, c_R)`` (the swing random walk for a sole with
             ``c_S = 0``);
           * the update (E5), (E6) uses the soles with ``c_S a_S = 1`` only (``N`` of those): a
             swinging sole's kinematics never enter it;
           * touch-down (``c_S = 1``, ``a_S = 0``, valid encoders), after the update of the
             other sole: re-anchor S at the forward kinematics from the updated base,
             ``p_WS = p_WI + R_WB (p_BS_meas - p_BI)``, ``R_WS = R_WB R_BS_meas``, and replace
             its rows and columns of P by those of this function of the base error and the
             kinematic noise n: ``dp_S = dp - R_WB [p_BS_meas - p_BI]x dtheta - R_WB n_p``,
             ``dtheta_S = R_BS_meas^T dtheta + n_theta``, i.e. with ``J`` that 6 x 6 map of
             ``(dp, dtheta)``: ``P_SS = J P_bb J^T + diag(s_p^2 I, s_theta^2 I)``, ``P_S* = J P_b*``
             (``s_p``, ``s_theta`` the kinematic sigmas of (E6)). The touch-down sample is spent
             on the re-anchor (its residual would be zero, its information counted twice): S
             enters the update from the next tick; then ``a_S = 1``;
           * lift-off (``c_S = 0``): ``a_S = 0``; nothing else changes, the sole state is left to
             its random walk until the next touch-down.
    (E8) outlier gate (``sole_outlier_gate`` g > 0): before the update, each sole to be measured
         gets its normalized innovation squared ``d_S = r_S^T (H_S P H_S^T + N_S)^-1 r_S`` (its
         6 rows of (E5)). A sole with ``d_S > g`` has moved although the schedule has it down
         (an unloaded foot lifted by a push, a slipping or rolling sole): it is left out of the
         update (of two such soles the one with the smaller ``d_S`` stays in) and taken as
         lifted, ``a_S = 0``: scheduled down, it touches down again at the next tick, re-anchored
         where its kinematics put it (E7), and is measured from the tick after. A foot that goes on
         moving fails the gate again within a few ticks, so its motion barely reaches the base.
         A sole swinging at the initialisation is initialised from the kinematics but not
         anchored (``a_S = 0``), and the level-ground prior uses the soles in contact only.

Observability (standing, both soles in contact): relative base-sole pose and base velocity
(through the stationary soles) are measured directly; the gyro bias is fully observable (the
sole orientations are stationary states, so even the yaw-rate bias shows up as relative rotation);
of the accelerometer bias only the component along gravity is observable from the IMU and the
kinematics alone, its horizontal components are indistinguishable from base tilt. What separates
them is the prior that the ground is level: the default initialisation (`initial_state_from_legs`)
puts both soles flat on z = 0 with a tight orientation covariance, so the tilt stays anchored to
the soles and the horizontal accelerometer bias converges too. Absolute x, y and yaw are not
observable (they are conventions of the initialisation: sole midpoint at ``initial_sole_midpoint
_xy_m``, base yaw ``initial_yaw_rad``). In single support the stance sole alone does the same
(relative pose, velocity, gyro bias, tilt through its orientation); the swinging sole's state is
unobserved and its covariance grows until the re-anchor of (E7).
"""

import logging
import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import LeafSystem

from afc_drake.jit import floats, kernel, warm_up
from afc_drake.numerics.small_linalg import cross3, quat_to_rotation, skew  # noqa: F401 (quat_to_rotation: re-exported)
from afc_drake.realtime import log_at_doubling
from afc_drake.robot.description import RobotDescription, describe

_log = logging.getLogger(__name__)

#: Number of soles tracked (left, right: the description's ``feet``).
NUM_SOLES = 2
#: Error-state slices (27 elements, see the module docstring).
ERR_P, ERR_V, ERR_THETA = slice(0, 3), slice(3, 6), slice(6, 9)
ERR_SOLE_P = (slice(9, 12), slice(15, 18))
ERR_SOLE_THETA = (slice(12, 15), slice(18, 21))
ERR_BA, ERR_BG = slice(21, 24), slice(24, 27)
ERROR_DIM = 27
#: Names of the 27 error-state elements (the order of `covariance_diagonal`).
ERROR_NAMES = tuple(
    f"{block}_{axis}"
    for block in ("p", "v", "theta", "p_left", "theta_left", "p_right", "theta_right", "b_a", "b_g")
    for axis in "xyz"
)
#: Length of the packed nominal state vector: p(3) v(3) R_WB(9) 2 x [p_WS(3) R_WS(9)] b_a(3) b_g(3),
#: rotation matrices row by row (no quaternion conversions per tick; products of rotations stay
#: orthonormal to rounding, which grows only as the square root of the number of ticks).
NOMINAL_DIM = 45
INITIALIZATIONS = ("leg_kinematics", "given")


# --------------------------------------------------------------------------------------------
# Rotation helpers (pure). Kernels (`afc_drake.jit`) for the filter's compiled tick, each with a
# plain-Python entry point that takes any array-like.
# --------------------------------------------------------------------------------------------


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
def _so3_exp(phi):
    a2 = phi[0] ** 2 + phi[1] ** 2 + phi[2] ** 2
    if a2 < 1e-8:  # series; the first neglected terms are O(a^4) ~ 1e-16
        return _rotation_series(phi, 1.0, 1.0 - a2 / 6.0, 0.5 - a2 / 24.0)
    a = math.sqrt(a2)
    return _rotation_series(phi, 1.0, math.sin(a) / a, (1.0 - math.cos(a)) / a2)


@kernel
def _so3_right_jacobian(phi):
    a2 = phi[0] ** 2 + phi[1] ** 2 + phi[2] ** 2
    if a2 < 1e-8:
        return _rotation_series(phi, 1.0, -(0.5 - a2 / 24.0), 1.0 / 6.0 - a2 / 120.0)
    a = math.sqrt(a2)
    return _rotation_series(phi, 1.0, -(1.0 - math.cos(a)) / a2, (a - math.sin(a)) / (a2 * a))


@kernel
def _rotation_to_quat(R):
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
def _quat_to_rotvec(q):
    """Rotation vector of the unit quaternion ``[w, x, y, z]`` (angle in [0, pi])."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    sin_half = math.sqrt(x * x + y * y + z * z)
    scale = 2.0 if sin_half < 1e-12 else 2.0 * math.atan2(sin_half, w) / sin_half
    return np.array([scale * x, scale * y, scale * z])


@kernel
def _so3_log(R):
    return _quat_to_rotvec(_rotation_to_quat(R))


def so3_exp(phi) -> np.ndarray:
    """Rotation matrix of the rotation vector ``phi`` (Rodrigues)."""
    return _so3_exp(floats(phi))


def so3_log(R) -> np.ndarray:
    """Rotation vector of the rotation matrix ``R`` (inverse of `so3_exp`, angle in [0, pi])."""
    return _so3_log(floats(R))


def so3_right_jacobian(phi) -> np.ndarray:
    """Right Jacobian ``J_r``: ``Exp(phi + d) ~= Exp(phi) Exp(J_r(phi) d)``."""
    return _so3_right_jacobian(floats(phi))


def rotation_to_quat(R) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` (w >= 0) of the rotation matrix ``R`` (Shepperd)."""
    return _rotation_to_quat(floats(R))


def tilt_angle_rad(R_WB_a: np.ndarray, R_WB_b: np.ndarray) -> float:
    """Angle (rad) between the world vertical seen from two base orientations (yaw-independent)."""
    za, zb = R_WB_a[2, :], R_WB_b[2, :]  # world z in the base frame: R_WB^T e_z
    return float(np.arctan2(np.linalg.norm(np.cross(za, zb)), za @ zb))


# --------------------------------------------------------------------------------------------
# Configuration.
# --------------------------------------------------------------------------------------------


@dataclass
class EkfConfig:
    """Tunables of `FloatingBaseEkf` (the scenario's ``controller.ekf``).

    Noise densities are of continuous white noise (per sqrt(Hz) = sqrt(s) units). The defaults
    match the simulated sensors: a 1 kHz gyro with sigma 2e-4 rad/s and a 1 kHz accelerometer with
    sigma 1.7e-2 m/s^2 per sample, sampled (not averaged) by the filter at ``rate_hz``, i.e.
    density = sigma / sqrt(rate_hz).
    """

    rate_hz: float = 200.0
    gyro_noise_density_rad_per_s_sqrt_hz: float = 2e-4 / 200.0**0.5
    accel_noise_density_m_per_s2_sqrt_hz: float = 1.7e-2 / 200.0**0.5
    gyro_bias_random_walk_rad_per_s2_sqrt_hz: float = 1e-5
    accel_bias_random_walk_m_per_s3_sqrt_hz: float = 1e-4
    #: Sole random walks while in contact (slip, compliance) and in swing (free motion).
    sole_position_noise_density_m_per_sqrt_s: float = 5e-4
    sole_orientation_noise_density_rad_per_sqrt_s: float = 1e-4
    swing_sole_position_noise_density_m_per_sqrt_s: float = 1.0
    swing_sole_orientation_noise_density_rad_per_sqrt_s: float = 1.0
    #: Standard deviation of the leg forward kinematics (encoder noise, model error) per sample.
    kinematics_position_sigma_m: float = 1e-3
    kinematics_orientation_sigma_rad: float = 1e-3
    #: Initial standard deviations (diagonal initial covariance).
    initial_position_sigma_m: float = 1e-3
    initial_velocity_sigma_m_per_s: float = 0.05
    initial_orientation_sigma_rad: float = 2e-3
    initial_sole_position_sigma_m: float = 1e-3
    initial_sole_orientation_sigma_rad: float = 1e-3
    initial_accel_bias_sigma_m_per_s2: float = 0.2
    initial_gyro_bias_sigma_rad_per_s: float = 2e-3
    initial_accel_bias_m_per_s2: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    initial_gyro_bias_rad_per_s: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    #: Samples beyond these ranges (any component) are rejected as absurd.
    gyro_range_rad_per_s: float = 35.0
    accel_range_m_per_s2: float = 160.0
    #: "leg_kinematics" (recommended): at the first valid encoder sample, both soles are assumed
    #: flat on level ground at z = 0, their midpoint at ``initial_sole_midpoint_xy_m`` and the base
    #: yaw ``initial_yaw_rad``; the base pose follows from the leg kinematics. "given": the base
    #: pose is ``initial_base_position_m`` / ``initial_base_rpy_rad`` and the soles follow from it.
    initialization: str = "leg_kinematics"
    initial_sole_midpoint_xy_m: list[float] = field(default_factory=lambda: [0.0, 0.0])
    initial_yaw_rad: float = 0.0
    initial_base_position_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.85])
    initial_base_rpy_rad: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    #: With a ``contact_schedule``: a sole anchors the filter only while its load share is at
    #: least this (0 = whenever it is in contact at all). A sole that is being unloaded rolls
    #: onto its toe before it lifts, and one that has just landed is not yet flat: on REEM-C's
    #: walk the unloading sole pitched 0.04 rad and rose 6 mm in the last 0.05 s of the
    #: transfer, and taking it for fixed cost the estimate 12 mm/s of velocity per step.
    contact_min_load_share: float = 0.25
    #: (E8) Gate on each anchored sole's normalized innovation squared (6 rows: chi-square with 6
    #: degrees of freedom for a sole that stays put; 22.5 is its 0.999 quantile): a sole above it
    #: has moved though the schedule has it down (lifted, slipping, rolling). It is left out of
    #: the update and re-anchored where its kinematics put it at the next tick. 0 disables it.
    sole_outlier_gate: float = 22.5

    def validate(self, where: str = "ekf") -> None:
        """Raises ValueError naming the first invalid field."""
        if not 0.0 <= self.contact_min_load_share < 1.0:
            raise ValueError(f"{where}.contact_min_load_share must be in [0, 1), got {self.contact_min_load_share}")
        positive = ["rate_hz", "kinematics_position_sigma_m", "kinematics_orientation_sigma_rad",
                    "gyro_range_rad_per_s", "accel_range_m_per_s2"]
        positive += [n for n in self.__dataclass_fields__ if n.startswith("initial_")
                     and "_sigma_" in n]
        for name in positive:
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{where}.{name} must be finite and > 0, got {value}")
        for name in self.__dataclass_fields__:
            if "density" in name:
                value = getattr(self, name)
                if not (np.isfinite(value) and value >= 0):
                    raise ValueError(f"{where}.{name} must be finite and >= 0, got {value}")
        for name, n in (("initial_accel_bias_m_per_s2", 3), ("initial_gyro_bias_rad_per_s", 3),
                        ("initial_sole_midpoint_xy_m", 2), ("initial_base_position_m", 3),
                        ("initial_base_rpy_rad", 3)):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (n,) or not np.all(np.isfinite(value)):
                raise ValueError(f"{where}.{name} must be {n} finite numbers, got {value}")
        if not (np.isfinite(self.sole_outlier_gate) and self.sole_outlier_gate >= 0):
            raise ValueError(f"{where}.sole_outlier_gate must be finite and >= 0 (0: off), got {self.sole_outlier_gate}")
        if self.initialization not in INITIALIZATIONS:
            raise ValueError(
                f"{where}.initialization must be one of {INITIALIZATIONS}, "
                f"got '{self.initialization}'"
            )

    def initial_covariance(self) -> np.ndarray:
        """Diagonal initial error covariance (27 x 27)."""
        sig = np.zeros(ERROR_DIM)
        sig[ERR_P] = self.initial_position_sigma_m
        sig[ERR_V] = self.initial_velocity_sigma_m_per_s
        sig[ERR_THETA] = self.initial_orientation_sigma_rad
        for k in range(NUM_SOLES):
            sig[ERR_SOLE_P[k]] = self.initial_sole_position_sigma_m
            sig[ERR_SOLE_THETA[k]] = self.initial_sole_orientation_sigma_rad
        sig[ERR_BA] = self.initial_accel_bias_sigma_m_per_s2
        sig[ERR_BG] = self.initial_gyro_bias_sigma_rad_per_s
        return np.diag(sig**2)

    def measurement_covariance(self, in_contact=(True, True)) -> np.ndarray:
        """Covariance N of the stacked kinematic residual of the soles in contact, Eq. (E6)."""
        per_sole = np.concatenate([np.full(3, self.kinematics_position_sigma_m**2),
                                   np.full(3, self.kinematics_orientation_sigma_rad**2)])
        return np.diag(np.concatenate([per_sole for c in in_contact if c] or [np.zeros(0)]))


# --------------------------------------------------------------------------------------------
# Filter math (pure).
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EkfNominal:
    """The filter's nominal state (see the module docstring); arrays are not to be mutated."""

    p_WI: np.ndarray
    v_WI: np.ndarray
    R_WB: np.ndarray
    p_WS: tuple[np.ndarray, ...]
    R_WS: tuple[np.ndarray, ...]
    b_a: np.ndarray
    b_g: np.ndarray


def pack_nominal(x: EkfNominal) -> np.ndarray:
    """`EkfNominal` -> the 45-vector kept in the context (`NOMINAL_DIM`)."""
    vec = np.empty(NOMINAL_DIM)
    vec[0:3], vec[3:6], vec[6:15] = x.p_WI, x.v_WI, x.R_WB.ravel()
    vec[15:18], vec[18:27] = x.p_WS[0], x.R_WS[0].ravel()
    vec[27:30], vec[30:39] = x.p_WS[1], x.R_WS[1].ravel()
    vec[39:42], vec[42:45] = x.b_a, x.b_g
    return vec


def unpack_nominal(vec: np.ndarray) -> EkfNominal:
    """Inverse of `pack_nominal`."""
    vec = np.array(vec, dtype=float)  # one private copy; the fields are views of it
    return EkfNominal(
        p_WI=vec[0:3],
        v_WI=vec[3:6],
        R_WB=vec[6:15].reshape(3, 3),
        p_WS=(vec[15:18], vec[27:30]),
        R_WS=(vec[18:27].reshape(3, 3), vec[30:39].reshape(3, 3)),
        b_a=vec[39:42],
        b_g=vec[42:45],
    )


def retract(x: EkfNominal, dx: np.ndarray) -> EkfNominal:
    """``x [+] dx``: vectors add, rotations compose on the right, ``R Exp(dtheta)``."""
    return unpack_nominal(_retract(pack_nominal(x), floats(dx)))


def local_difference(a: EkfNominal, b: EkfNominal) -> np.ndarray:
    """``a [-] b``: the error dx with ``b [+] dx == a`` (inverse of `retract`)."""
    dx = np.zeros(ERROR_DIM)
    dx[ERR_P] = a.p_WI - b.p_WI
    dx[ERR_V] = a.v_WI - b.v_WI
    dx[ERR_THETA] = so3_log(b.R_WB.T @ a.R_WB)
    for k in range(NUM_SOLES):
        dx[ERR_SOLE_P[k]] = a.p_WS[k] - b.p_WS[k]
        dx[ERR_SOLE_THETA[k]] = so3_log(b.R_WS[k].T @ a.R_WS[k])
    dx[ERR_BA] = a.b_a - b.b_a
    dx[ERR_BG] = a.b_g - b.b_g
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


def process_noise(config: EkfConfig, dt: float, in_contact=(True, True)) -> np.ndarray:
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


def _contact_flags(in_contact) -> np.ndarray:
    return np.array(in_contact, dtype=np.bool_).reshape(NUM_SOLES)


def kinematics_residual(x: EkfNominal, sole_poses_B, p_BI: np.ndarray,
                        in_contact=(True, True)) -> np.ndarray:
    """Stacked residual (6 per sole in contact: position, rotation vector), Eq. (E5).

    ``sole_poses_B[k] = (p_BS, R_BS)`` from the forward kinematics of the encoder readings.
    """
    p_meas = floats([p for p, _ in sole_poses_B])
    R_meas = floats([R for _, R in sole_poses_B])
    return _residual(pack_nominal(x), p_meas, R_meas, floats(p_BI), _contact_flags(in_contact))


def kinematics_jacobian(x: EkfNominal, p_BI: np.ndarray, in_contact=(True, True)) -> np.ndarray:
    """Jacobian ``H`` of `kinematics_residual`'s prediction wrt the error state, Eq. (E5).

    Position rows: ``-R_WB^T`` (dp), ``[R_WB^T (p_WS - p_WI)]x`` (dtheta), ``R_WB^T`` (dp_S).
    Rotation rows: ``-R_WS^T R_WB`` (dtheta), ``I`` (dtheta_S).
    """
    return _jacobian(pack_nominal(x), floats(p_BI), _contact_flags(in_contact))


def kalman_update(x: EkfNominal, P: np.ndarray, r: np.ndarray, H: np.ndarray,
                  N: np.ndarray) -> tuple[EkfNominal, np.ndarray]:
    """Error-state Kalman update with the Joseph-form covariance, Eq. (E6).

    ``K = P H^T S^-1`` comes from one solve with the symmetric innovation covariance S
    (``K^T = S^-1 H P``), not an explicit inverse.
    """
    x_new, P_new = _kalman_update(pack_nominal(x), floats(P), floats(r), floats(H), floats(N))
    return unpack_nominal(x_new), P_new


# --------------------------------------------------------------------------------------------
# The filter's math on the packed nominal state (`pack_nominal`), compiled: what a tick runs.
# Offsets into the 45-vector and the 27 error states as in the module docstring.
# --------------------------------------------------------------------------------------------

# Packed state: p_WI 0:3, v_WI 3:6, R_WB 6:15, the soles (below), b_a 39:42, b_g 42:45. Error
# state: dp 0:3, dv 3:6, dtheta 6:9, the soles (below), db_a 21:24, db_g 24:27 (`ERR_*`).
_X_R, _X_BA, _X_BG = 6, 39, 42
_X_SOLE = (15, 27)  # p_WS (3), then R_WS (9), per sole
_E_SOLE = (9, 15)  # dp_S (3), then dtheta_S (3), per sole


@kernel
def _rotation(xv, start):
    return xv[start:start + 9].copy().reshape(3, 3)


@kernel
def _retract(xv, dx):
    out = xv.copy()
    out[0:6] += dx[0:6]
    out[6:15] = (_rotation(xv, _X_R) @ _so3_exp(dx[6:9])).ravel()
    for k in range(2):
        x0, e0 = _X_SOLE[k], _E_SOLE[k]
        out[x0:x0 + 3] += dx[e0:e0 + 3]
        out[x0 + 3:x0 + 12] = (_rotation(xv, x0 + 3) @ _so3_exp(dx[e0 + 3:e0 + 6])).ravel()
    out[39:45] += dx[21:27]
    return out


@kernel
def _predict(xv, omega_I, f_I, dt, R_BI, gravity_W):
    """(E1)-(E3): the nominal state after ``dt`` and the error transition F."""
    omega_B = R_BI @ (omega_I - xv[_X_BG:_X_BG + 3])
    f_B = R_BI @ (f_I - xv[_X_BA:_X_BA + 3])
    phi = omega_B * dt
    dR = _so3_exp(phi)
    R_WB = _rotation(xv, _X_R)
    a_W = R_WB @ f_B + gravity_W
    out = xv.copy()
    out[0:3] = xv[0:3] + xv[3:6] * dt + 0.5 * a_W * dt * dt
    out[3:6] = xv[3:6] + a_W * dt
    out[6:15] = (R_WB @ dR).ravel()
    # dtheta' = Exp(omega_B dt)^T dtheta - J_r(omega_B dt) R_BI dt db_g;
    # dv' = dv - R_WB [f_B]x dt dtheta - R_WB R_BI dt db_a, and dp' likewise with dt^2 / 2.
    F = np.eye(27)
    dv_dtheta = (R_WB @ skew(f_B)) * -dt
    dv_dba = (R_WB @ R_BI) * -dt
    for i in range(3):
        F[i, 3 + i] = dt
    F[0:3, 6:9] = 0.5 * dt * dv_dtheta
    F[0:3, 21:24] = 0.5 * dt * dv_dba
    F[3:6, 6:9] = dv_dtheta
    F[3:6, 21:24] = dv_dba
    F[6:9, 6:9] = dR.T
    F[6:9, 24:27] = (_so3_right_jacobian(phi) @ R_BI) * -dt
    return out, F


@kernel
def _measurement(xv, p_BI, k):
    """(E4) for sole ``k``: ``p_BS = R_WB^T (p_WS - p_WI) + p_BI``, ``R_BS = R_WB^T R_WS``."""
    R_WB_T = _rotation(xv, _X_R).T.copy()
    x0 = _X_SOLE[k]
    return R_WB_T @ (xv[x0:x0 + 3] - xv[0:3]) + p_BI, R_WB_T @ _rotation(xv, x0 + 3)


@kernel
def _residual(xv, p_meas, R_meas, p_BI, in_contact):
    """(E5): 6 rows per sole in contact, ``p_meas - p_BS`` and ``Log(R_BS^T R_meas)``."""
    r = np.empty(6 * np.sum(in_contact))
    i = 0
    for k in range(2):
        if in_contact[k]:
            p_pred, R_pred = _measurement(xv, p_BI, k)
            r[i:i + 3] = p_meas[k] - p_pred
            r[i + 3:i + 6] = _so3_log(R_pred.T @ R_meas[k])
            i += 6
    return r


@kernel
def _jacobian(xv, p_BI, in_contact):
    """(E5): H of `_residual`'s prediction with respect to the error state."""
    H = np.zeros((6 * np.sum(in_contact), 27))
    R_WB = _rotation(xv, _X_R)
    R_T = R_WB.T.copy()
    r = 0
    for k in range(2):
        if in_contact[k]:
            x0, e0 = _X_SOLE[k], _E_SOLE[k]
            H[r:r + 3, 0:3] = -R_T
            H[r:r + 3, 6:9] = skew(R_T @ (xv[x0:x0 + 3] - xv[0:3]))
            H[r:r + 3, e0:e0 + 3] = R_T
            H[r + 3:r + 6, 6:9] = -(_rotation(xv, x0 + 3).T @ R_WB)
            for i in range(3):
                H[r + 3 + i, e0 + 3 + i] = 1.0
            r += 6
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
    m = 6 * np.sum(in_contact)
    if not update or m == 0:
        return xv, P, accepted
    r = _residual(xv, p_meas, R_meas, p_BI, in_contact)
    H = _jacobian(xv, p_BI, in_contact)
    if gate > 0.0:
        # Each sole's NIS from its 6 x 6 diagonal block of the stacked S = H P H^T + N.
        S = H @ P @ H.T + N[0:m, 0:m]
        nis = np.full(2, np.inf)
        block = 0
        for k in range(2):
            if in_contact[k]:
                rows = slice(6 * block, 6 * block + 6)
                nis[k] = r[rows] @ np.linalg.solve(S[rows, rows].copy(), r[rows])
                accepted[k] = nis[k] <= gate
                block += 1
        if not accepted[0] and not accepted[1]:
            best = 0 if nis[0] <= nis[1] else 1
            accepted[best] = in_contact[best]
        if np.sum(accepted) < np.sum(in_contact):  # one of two soles out: the other's rows
            keep = 0 if accepted[0] else 6
            r, H = r[keep:keep + 6].copy(), H[keep:keep + 6].copy()
            m = 6
    xv, P = _kalman_update(xv, P, r, H, N[0:m, 0:m].copy())
    return xv, P, accepted


@kernel
def _touch_down(xv, P, p_meas, R_meas, p_BI, landing, var_p, var_theta):
    """(E7): re-anchors each sole ``k`` with ``landing[k]`` at the forward kinematics ``p_meas[k]``,
    ``R_meas[k]`` from the current base, with the covariance of that function of the base error
    and the kinematic noise (variances ``var_p``, ``var_theta``). Returns new arrays."""
    out = xv.copy()
    P = P.copy()
    R_WB = _rotation(xv, _X_R)
    for k in range(2):
        if landing[k]:
            x0, e0 = _X_SOLE[k], _E_SOLE[k]
            r_B = p_meas[k] - p_BI
            out[x0:x0 + 3] = xv[0:3] + R_WB @ r_B
            out[x0 + 3:x0 + 12] = (R_WB @ R_meas[k]).ravel()
            # dp_S = dp + Jp dtheta - R_WB n_p, dtheta_S = Jt dtheta + n_theta.
            Jp = -(R_WB @ skew(r_B))
            Jt = R_meas[k].T.copy()
            P_theta = P[6:9, :].copy()
            M = np.empty((6, 27))  # J P_b*: the new sole's covariance with every error state
            M[0:3, :] = P[0:3, :] + Jp @ P_theta
            M[3:6, :] = Jt @ P_theta
            M_theta = M[:, 6:9].copy()
            P_SS = np.empty((6, 6))  # J P_bb J^T
            P_SS[:, 0:3] = M[:, 0:3] + M_theta @ Jp.T.copy()
            P_SS[:, 3:6] = M_theta @ Jt.T.copy()
            for i in range(3):
                P_SS[i, i] += var_p
                P_SS[3 + i, 3 + i] += var_theta
            P[e0:e0 + 6, :] = M
            P[:, e0:e0 + 6] = M.T
            P[e0:e0 + 6, e0:e0 + 6] = 0.5 * (P_SS + P_SS.T)
    return out, P


def reanchor_soles(x: EkfNominal, P: np.ndarray, sole_poses_B, p_BI: np.ndarray, landing,
                   config: EkfConfig) -> tuple[EkfNominal, np.ndarray]:
    """Touch-down re-anchor of the soles flagged in ``landing``, Eq. (E7).

    ``sole_poses_B[k] = (p_BS, R_BS)`` from the forward kinematics of the encoder readings; the
    base estimate in ``x`` is kept. Returns the new state and covariance.
    """
    p_meas = floats([p for p, _ in sole_poses_B])
    R_meas = floats([R for _, R in sole_poses_B])
    xv, P_new = _touch_down(pack_nominal(x), floats(P), p_meas, R_meas, floats(p_BI),
                            _contact_flags(landing), config.kinematics_position_sigma_m**2,
                            config.kinematics_orientation_sigma_rad**2)
    return unpack_nominal(xv), P_new


def initial_state_from_legs(sole_poses_B, X_BI, config: EkfConfig,
                            in_contact=(True, True)) -> EkfNominal:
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
    return _state_from_base_pose(R_WB, p_WB, sole_poses_B, p_BI, config)


def initial_state_from_base_pose(sole_poses_B, X_BI, config: EkfConfig) -> EkfNominal:
    """Initial nominal state at the configured base pose; the soles follow from the kinematics."""
    R_WB = RollPitchYaw(config.initial_base_rpy_rad).ToRotationMatrix().matrix()
    p_WB = np.asarray(config.initial_base_position_m, dtype=float)
    return _state_from_base_pose(R_WB, p_WB, sole_poses_B, X_BI[1], config)


def _state_from_base_pose(R_WB, p_WB, sole_poses_B, p_BI, config: EkfConfig) -> EkfNominal:
    return EkfNominal(
        p_WI=p_WB + R_WB @ p_BI,
        v_WI=np.zeros(3),
        R_WB=R_WB,
        p_WS=tuple(p_WB + R_WB @ p for p, _ in sole_poses_B),
        R_WS=tuple(R_WB @ R for _, R in sole_poses_B),
        b_a=np.asarray(config.initial_accel_bias_m_per_s2, dtype=float),
        b_g=np.asarray(config.initial_gyro_bias_rad_per_s, dtype=float),
    )


@kernel
def _state_estimate(xv, sample, R_BI, p_BI):
    """The ``state_estimate`` output from the packed state and the last valid samples.

    The filter tracks the IMU origin; ``p_WB = p_WI - R_WB p_BI`` and ``v_WB = v_WI - w x (R_WB
    p_BI)``, with the bias-corrected gyro ``w = R_WB R_BI (omega_I - b_g)`` (Eq. (E1)); the
    joints are the last valid encoder readings.
    """
    n = (sample.size - 6) // 2
    R_WB = _rotation(xv, _X_R)
    w_W = R_WB @ (R_BI @ (sample[2 * n:2 * n + 3] - xv[_X_BG:_X_BG + 3]))
    r_W = R_WB @ p_BI
    out = np.empty(13 + 2 * n)
    out[0:4] = _rotation_to_quat(R_WB)
    out[4:7] = xv[0:3] - r_W
    out[7:7 + n] = sample[:n]
    out[7 + n:10 + n] = w_W
    out[10 + n:13 + n] = xv[3:6] - cross3(w_W, r_W)
    out[13 + n:] = sample[n:2 * n]
    return out


def imu_sample_is_valid(omega_I, f_I, config: EkfConfig) -> bool:
    """True if both IMU vectors are finite and within the configured ranges."""
    return bool(_within(floats(omega_I), config.gyro_range_rad_per_s)
                and _within(floats(f_I), config.accel_range_m_per_s2))


@kernel
def _within(a, bound):
    """Every element finite with ``|a_i| <= bound`` (a NaN fails the comparison, an inf exceeds
    any bound)."""
    for value in a:
        if not abs(value) <= bound:
            return False
    return True


# --------------------------------------------------------------------------------------------
# The Drake system.
# --------------------------------------------------------------------------------------------


class FloatingBaseEkf(LeafSystem):
    """EKF block of Fig. 2: the controller chain's one discrete block, at ``config.rate_hz``.

    Each tick (period ``1 / rate_hz``): validate the samples, predict with the IMU over one
    period (Eq. (E1)-(E3)), update with the forward kinematics of the anchored soles in contact
    (Eq. (E4)-(E6)), re-anchor a sole that has just touched down (Eq. (E7)). The outputs are
    computed from the discrete state only (a clean sample-and-hold of the tick).

    Contact schedule: the optional ``contact_schedule`` input says which soles are in contact;
    unconnected, both are (double support), with results identical to a schedule held at [1, 1].
    The four ``Q`` and ``N`` of the contact combinations are computed at construction. The
    schedule is not a sensor but a plan (the walking reference): a value other than exactly 0.0
    or 1.0 (NaN, inf, 0.5, ...) or a schedule with both soles swinging is a bug upstream, and
    raises a ValueError naming the port, the value and the time rather than being guessed at:
    taking a swinging sole for a stance sole is the one mistake that corrupts the estimate (its
    motion is read as base motion), and a flight phase is outside what this filter models.

    Invalid samples (non-finite, or beyond the gyro / accelerometer range) are rejected for that
    tick: a bad IMU sample is replaced by the last valid one (the filter keeps predicting), bad
    encoder samples skip the kinematic update and the output holds the last valid joint state.
    Each rejected tick is counted; a warning is logged at counts 1, 2, 4, 8, ...

    Initialisation happens at the first tick with valid encoders (an initialization event, so at
    ``Simulator.Initialize()``), see `EkfConfig.initialization`.

    Input ports:
        joint_position: 12 (rad), the description's joint order (left leg, then right).
        joint_velocity: 12 (rad/s).
        imu_angular_velocity: 3 (rad/s), in the IMU frame.
        imu_linear_acceleration: 3 (m/s^2), specific force ``a - g`` in the IMU frame.
        contact_schedule (optional): 2, [left, right] load shares in [0, 1] (the walking
            controller's `contact_schedule`): a sole at ``config.contact_min_load_share`` or
            more (and above 0) anchors the filter, one below it is treated as swinging;
            unconnected = [1, 1].
    Output ports:
        state_estimate: 37, ``[quat_wxyz(4), p_WB(3), q_j(12), w_WB(3), v_WB(3), qdot_j(12)]``
            (Drake's ordering; base twist in world).
        covariance_diagonal: 27, error-state variances (`ERROR_NAMES`).
        rejected_sample_count: 1, ticks with a rejected sample so far.

    Args:
        plant: the controller's own finalized plant (from `models.add_robot`); a private context of
            it is the forward-kinematics workspace (overwritten every tick, it holds no state).
        robot: its description (or the name of one): base body, IMU and sole frames, joints.
        config: `EkfConfig`.
    """

    def __init__(self, plant: MultibodyPlant, robot: "str | RobotDescription", config: EkfConfig | None = None):
        super().__init__()
        self.set_name("floating_base_ekf")
        config = config if config is not None else EkfConfig()
        config.validate()
        if not plant.is_finalized():
            raise ValueError("FloatingBaseEkf: the controller plant must be finalized")
        self._config = config
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        robot = describe(robot)
        self._base_frame = plant.GetBodyByName(robot.base_body).body_frame()
        self._sole_frames = [plant.GetFrameByName(name) for name in robot.sole_frames]
        X_BI = plant.CalcRelativeTransform(
            self._plant_context, self._base_frame, plant.GetFrameByName(robot.imu_frame)
        )
        self._X_BI = (X_BI.rotation().matrix().copy(), X_BI.translation().copy())
        self._gravity_W = plant.gravity_field().gravity_vector().copy()
        self._q_index = np.array(
            [plant.GetJointByName(name).position_start() for name in robot.joint_names]
        )
        self._default_q = plant.GetDefaultPositions().copy()
        self._n = len(robot.joint_names)
        self._dt = 1.0 / config.rate_hz
        self._no_poses = (np.zeros((NUM_SOLES, 3)), np.tile(np.eye(3), (NUM_SOLES, 1, 1)))
        # Per contact combination, indexed by the bit mask 2 c_L + c_R (Eq. (E7)): the flags, the
        # process noise and the measurement covariance of the soles they select. Mask 0 (no sole)
        # only ever selects "no update".
        self._combos = tuple((bool(m & 2), bool(m & 1)) for m in range(4))
        self._flags = tuple(_contact_flags(c) for c in self._combos)
        self._Q = tuple(process_noise(config, self._dt, c) for c in self._combos)
        self._N = tuple(config.measurement_covariance(c) for c in self._combos)
        self._kinematics_var = (config.kinematics_position_sigma_m**2,
                                config.kinematics_orientation_sigma_rad**2)
        n = self._n

        self._q_port = self.DeclareVectorInputPort("joint_position", n)
        self._v_port = self.DeclareVectorInputPort("joint_velocity", n)
        self._gyro_port = self.DeclareVectorInputPort("imu_angular_velocity", 3)
        self._accel_port = self.DeclareVectorInputPort("imu_linear_acceleration", 3)
        self._schedule_port = self.DeclareVectorInputPort("contact_schedule", NUM_SOLES)

        # Default state: identity pose, the at-rest IMU reading, not initialised.
        x0 = _state_from_base_pose(np.eye(3), np.zeros(3), [(np.zeros(3), np.eye(3))] * NUM_SOLES,
                                   self._X_BI[1], config)
        rest_f_I = -(self._X_BI[0].T @ self._gravity_W)
        self._nominal_group = self.DeclareDiscreteState(pack_nominal(x0))
        self._cov_group = self.DeclareDiscreteState(config.initial_covariance().ravel())
        # Last valid samples: q_j (n), qdot_j (n), omega_I (3), f_I (3).
        self._sample_group = self.DeclareDiscreteState(
            np.concatenate([np.zeros(2 * n + 3), rest_f_I])
        )
        # [initialised (0/1), rejected tick count, the bit mask 2 a_L + a_R of the anchored
        # soles (Eq. (E7), set at the initialisation), the count of (E8) outliers].
        self._status_group = self.DeclareDiscreteState(np.array([0.0, 0.0, 3.0, 0.0]))

        self.DeclareInitializationDiscreteUpdateEvent(self._on_initialize)
        # Offset 0, on the same time grid as every other block of the controller (sample holds,
        # reference, compensator) and the plant: Drake computes event times as offset + k period,
        # and an offset of one period put this block's ticks one ulp off the others' at about a
        # quarter of the ticks (split steps, the chain evaluated twice, the torque a plant step
        # early). The tick at t = 0 does nothing: initialization already estimated t = 0.
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._on_periodic_tick)

        xd = {self.xd_ticket()}
        self.DeclareVectorOutputPort("state_estimate", plant.num_positions()
                                     + plant.num_velocities(), self._calc_state,
                                     prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort("covariance_diagonal", ERROR_DIM, self._calc_covariance,
                                     prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort("rejected_sample_count", 1, self._calc_rejected,
                                     prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort(
            "sole_outlier_count", 1,
            lambda context, out: out.SetFromVector(context.get_discrete_state(self._status_group).value()[3:4]),
            prerequisites_of_calc=xd)
        # The kernels of a tick, compiled now, not in the first tick. `warm_up` feeds zeros to
        # every input, an invalid schedule: it runs in double support; the touch-down kernel,
        # which no such tick reaches, is called once on scratch arrays of a tick's types.
        self._warming_up = True
        try:
            warm_up(self, 2 * self._dt)
        finally:
            self._warming_up = False
        _touch_down(pack_nominal(x0), config.initial_covariance(), *self._no_poses, self._X_BI[1],
                    self._flags[3], *self._kinematics_var)

    @property
    def config(self) -> EkfConfig:
        return self._config

    @property
    def X_BI(self) -> tuple[np.ndarray, np.ndarray]:
        """``(R_BI, p_BI)``: the IMU frame's pose on the base, from the controller plant."""
        return self._X_BI

    def sole_poses_in_base(self, q_j: np.ndarray):
        """Forward kinematics of the controller plant: ``[(p_BS, R_BS)]`` per sole, Eq. (E4)."""
        p, R = self._sole_pose_arrays(q_j)
        return [(p[k], R[k]) for k in range(NUM_SOLES)]

    def _sole_pose_arrays(self, q_j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`sole_poses_in_base` as arrays: positions (2 x 3) and rotations (2 x 3 x 3)."""
        q = self._default_q.copy()
        q[self._q_index] = q_j
        self._plant.SetPositions(self._plant_context, q)
        p, R = np.empty((NUM_SOLES, 3)), np.empty((NUM_SOLES, 3, 3))
        for k, frame in enumerate(self._sole_frames):
            X_BS = self._plant.CalcRelativeTransform(self._plant_context, self._base_frame, frame)
            p[k], R[k] = X_BS.translation(), X_BS.rotation().matrix()
        return p, R

    def nominal(self, context) -> EkfNominal:
        """The nominal state in ``context`` (for tests and logging)."""
        return unpack_nominal(context.get_discrete_state(self._nominal_group).value())

    def covariance(self, context) -> np.ndarray:
        """The error covariance (27 x 27) in ``context``."""
        return context.get_discrete_state(self._cov_group).value().reshape(ERROR_DIM, ERROR_DIM)

    def set_filter_state(self, context, x: EkfNominal, P: np.ndarray | None = None) -> None:
        """Overwrites the nominal state (and covariance) in ``context`` (tests, resets)."""
        context.SetDiscreteState(self._nominal_group, pack_nominal(x))
        if P is not None:
            context.SetDiscreteState(self._cov_group, np.asarray(P).ravel())

    def _on_initialize(self, context, discrete_state):
        # Initialise from the first samples unless the context already holds a filter state.
        if context.get_discrete_state(self._status_group).value()[0] == 0.0:
            self._on_tick(context, discrete_state)

    def _on_periodic_tick(self, context, discrete_state):
        if context.get_time() < 0.5 * self._dt:
            return  # t = 0: the initialization event has estimated this instant
        self._on_tick(context, discrete_state)

    def _contact_mask(self, context) -> int:
        """The schedule as the bit mask ``2 c_L + c_R`` (3 if unconnected); raises on a bad one."""
        if self._warming_up or not self._schedule_port.HasValue(context):
            return 3
        c = self._schedule_port.Eval(context)
        left, right = c[0], c[1]
        if not (0.0 <= left <= 1.0 and 0.0 <= right <= 1.0):
            raise ValueError(
                f"FloatingBaseEkf: input port 'contact_schedule' must hold a load share in [0, 1] "
                f"per sole [left, right] (0.0 swinging), got [{left}, {right}] at t = "
                f"{context.get_time():.4f} s")
        if left == 0.0 and right == 0.0:
            raise ValueError(
                f"FloatingBaseEkf: input port 'contact_schedule' is [0.0, 0.0] at t = "
                f"{context.get_time():.4f} s: at least one sole must be in contact (no flight "
                f"phases)")
        # A sole at a share below contact_min_load_share is not an anchor: swinging, as far as the
        # filter is concerned (but never both: the more loaded one stays).
        floor = self._config.contact_min_load_share
        anchor_left, anchor_right = left > 0.0 and left >= floor, right > 0.0 and right >= floor
        if not (anchor_left or anchor_right):
            anchor_left, anchor_right = left >= right, right > left
        return 2 * int(anchor_left) + int(anchor_right)

    def _on_tick(self, context, discrete_state):
        cfg, n = self._config, self._n
        contact = self._contact_mask(context)
        q_j = self._q_port.Eval(context)
        v_j = self._v_port.Eval(context)
        omega_I = self._gyro_port.Eval(context)
        f_I = self._accel_port.Eval(context)
        status = context.get_discrete_state(self._status_group).value().copy()
        anchored = int(status[2])
        sample = context.get_discrete_state(self._sample_group).value().copy()
        xv = context.get_discrete_state(self._nominal_group).value()  # packed (`pack_nominal`)
        P = context.get_discrete_state(self._cov_group).value().reshape(ERROR_DIM, ERROR_DIM)

        encoders_ok = bool(_within(q_j, np.inf) and _within(v_j, np.inf))  # finite
        imu_ok = imu_sample_is_valid(omega_I, f_I, cfg)
        if imu_ok:
            sample[2 * n:2 * n + 3], sample[2 * n + 3:] = omega_I, f_I
        if encoders_ok:
            sample[:n], sample[n:2 * n] = q_j, v_j
        if not (imu_ok and encoders_ok):
            status[1] += 1
            self._warn_rejected(context.get_time(), int(status[1]), imu_ok, encoders_ok)

        if status[0] == 0.0:
            if encoders_ok:
                poses = self.sole_poses_in_base(q_j)
                if cfg.initialization == "leg_kinematics":
                    x = initial_state_from_legs(poses, self._X_BI, cfg, self._combos[contact])
                else:
                    x = initial_state_from_base_pose(poses, self._X_BI, cfg)
                xv = pack_nominal(x)
                P = cfg.initial_covariance()
                status[0] = 1.0
                anchored = contact
        else:
            # (E7): measure the anchored soles in contact; re-anchor those just touched down.
            measured, landing = contact & anchored, contact & ~anchored
            p_meas, R_meas = self._sole_pose_arrays(q_j) if encoders_ok else self._no_poses
            xv, P, accepted = filter_step(
                xv, P, sample[2 * n:2 * n + 3], sample[2 * n + 3:], self._dt, self._X_BI[0],
                self._gravity_W, self._Q[contact], p_meas, R_meas, self._X_BI[1],
                self._flags[measured], self._N[3], encoders_ok and measured != 0, cfg.sole_outlier_gate)
            # (E8): a sole that failed the gate is taken as lifted: not anchored, it touches down
            # again (is re-anchored) at the next tick.
            outliers = measured & ~(2 * int(accepted[0]) + int(accepted[1]))
            if outliers:
                status[3] += 1
                self._warn_outlier(context.get_time(), int(status[3]), outliers)
                measured &= ~outliers
            if landing and encoders_ok:  # else retried at the next tick with valid encoders
                xv, P = _touch_down(xv, P, p_meas, R_meas, self._X_BI[1], self._flags[landing],
                                    *self._kinematics_var)
                measured |= landing
            anchored = measured

        discrete_state.get_mutable_vector(self._nominal_group).SetFromVector(xv)
        discrete_state.get_mutable_vector(self._cov_group).SetFromVector(P.ravel())
        discrete_state.get_mutable_vector(self._sample_group).SetFromVector(sample)
        status[2] = anchored
        discrete_state.get_mutable_vector(self._status_group).SetFromVector(status)

    @staticmethod
    def _warn_rejected(t: float, count: int, imu_ok: bool, encoders_ok: bool) -> None:
        if log_at_doubling(count):
            bad = [name for name, ok in (("IMU", imu_ok), ("encoders", encoders_ok)) if not ok]
            _log.warning("FloatingBaseEkf: rejected %s sample at t = %.3f s (%d rejected ticks)",
                         " and ".join(bad), t, count)

    @staticmethod
    def _warn_outlier(t: float, count: int, outliers: int) -> None:
        if log_at_doubling(count):
            soles = [name for name, bit in (("left", 2), ("right", 1)) if outliers & bit]
            _log.warning("FloatingBaseEkf: %s sole held out of the update at t = %.3f s: its kinematics "
                         "say it moved while in contact (%d outliers)", " and ".join(soles), t, count)

    def _calc_state(self, context, output):
        output.SetFromVector(_state_estimate(
            context.get_discrete_state(self._nominal_group).value(),
            context.get_discrete_state(self._sample_group).value(), self._X_BI[0], self._X_BI[1],
        ))

    def _calc_covariance(self, context, output):
        output.SetFromVector(np.diag(self.covariance(context)).copy())

    def _calc_rejected(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._status_group).value()[1:2])
