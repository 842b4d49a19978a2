"""The EKF block of Fig. 2: floating-base state from the IMU and the leg encoders.

`FloatingBaseEkf` is an error-state ("multiplicative") extended Kalman filter after Bloesch et al.,
"State Estimation for Legged Robots" (RSS 2012), with the flat-foot extension of Rotella et al.,
"State Estimation for a Humanoid Robot" (IROS 2014): the state holds the base, both soles (position
AND orientation) and the IMU biases; the IMU drives the prediction and the leg forward kinematics
(sole pose relative to the base, from the encoders) is the measurement. The paper ([13] in
Sec. II-A) prints no equations for it; ``docs/equations.md`` ("Floating-base EKF") defines and
numbers them (E1)-(E8), with the frames, the states, the observability and the reasons, and the
code cites those numbers:

    (E1)        the IMU sample in the base frame, bias-corrected;
    (E2), (E3)  the prediction over one period and its error transition ``F`` and noise ``Q``;
    (E4)-(E6)   each anchored sole's kinematic measurement, residual, Jacobian ``H`` and the
                Joseph-form Kalman update;
    (E7)        contact switching: which soles are measured, the touch-down re-anchor;
    (E8)        the outlier gate on each sole's normalized innovation squared.

Nominal state (`EkfNominal`): the IMU origin's position and velocity ``p_WI``, ``v_WI`` (world),
the base orientation ``R_WB``, each sole's ``p_WS``, ``R_WS``, and the biases ``b_a``, ``b_g``
(in the IMU frame); error state (27) ``[dp, dv, dtheta, dp_L, dtheta_L, dp_R, dtheta_R, db_a,
db_g]``. Both packed vectors are defined once, in `ekf_layout`; the math of (E1)-(E8) is in
`ekf_math`; this module holds the config and the Drake system.
"""

import logging
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import LeafSystem

from afc_drake.estimation.ekf_layout import (
    ALL_SOLES,
    ERR_BA,
    ERR_BG,
    ERR_P,
    ERR_SOLE_P,
    ERR_SOLE_THETA,
    ERR_THETA,
    ERR_V,
    ERROR_DIM,
    NUM_MASKS,
    NUM_SOLES,
    SOLE_BIT,
    SOLE_NAMES,
    STATUS_ANCHORED,
    STATUS_DIM,
    STATUS_INITIALISED,
    STATUS_OUTLIERS,
    STATUS_REJECTED,
    EkfNominal,
    pack_nominal,
    sample_offsets,
    sole_flags,
    sole_mask,
    unpack_nominal,
)
from afc_drake.estimation.ekf_math import (
    contact_flags,
    filter_step,
    imu_sample_is_valid,
    initial_state_from_base_pose,
    initial_state_from_legs,
    process_noise,
    state_estimate,
    state_from_base_pose,
    touch_down,
    within,
)
from afc_drake.jit import warm_up
from afc_drake.kinematics.contact_state import DOUBLE_SUPPORT
from afc_drake.realtime import log_at_doubling
from afc_drake.robot.description import RobotDescription, describe

_log = logging.getLogger(__name__)

INITIALIZATIONS = ("leg_kinematics", "given")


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
    #: With a ``contact_state``: a sole anchors the filter only while its load share is at
    #: least this (0 = whenever it is in contact at all). A sole that is being unloaded rolls
    #: onto its toe before it lifts, and one that has just landed is not yet flat: taking it for
    #: fixed corrupts the velocity estimate at every step.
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
# The Drake system.
# --------------------------------------------------------------------------------------------


class FloatingBaseEkf(LeafSystem):
    """EKF block of Fig. 2: the controller chain's one discrete block, at ``config.rate_hz``.

    Each tick (period ``1 / rate_hz``): validate the samples, predict with the IMU over one
    period (Eq. (E1)-(E3)), update with the forward kinematics of the anchored soles in contact
    (Eq. (E4)-(E6)), re-anchor a sole that has just touched down (Eq. (E7)). The outputs are
    computed from the discrete state only (a clean sample-and-hold of the tick).

    Contact state: the optional ``contact_state`` input (`ContactState`) says which soles are in
    contact; unconnected, both are (`DOUBLE_SUPPORT`), with results identical to a state held at
    [1, 1]. The four ``Q`` and ``N`` of the contact combinations are computed at construction.
    The contact state is not a sensor but a plan (the walking reference's, corrected by the
    contact schedule), and a `ContactState` cannot hold a load share outside [0, 1] or both soles
    swinging: taking a swinging sole for a stance sole is the one mistake that corrupts the
    estimate (its motion is read as base motion), and a flight phase is outside what this filter
    models.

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
        contact_state (optional): abstract `ContactState` (the walking controller's contact
            schedule): a sole whose load share is ``config.contact_min_load_share`` or more (and
            above 0) anchors the filter, one below it is treated as swinging; unconnected:
            `DOUBLE_SUPPORT`.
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
        # Per contact combination, indexed by the mask of its soles (`sole_mask`, Eq. (E7)): the
        # flags, the process noise and the measurement covariance of the soles they select. Mask 0
        # (no sole) only ever selects "no update".
        self._combos = tuple(sole_flags(m) for m in range(NUM_MASKS))
        self._flags = tuple(contact_flags(c) for c in self._combos)
        self._Q = tuple(process_noise(config, self._dt, c) for c in self._combos)
        self._N = tuple(config.measurement_covariance(c) for c in self._combos)
        self._kinematics_var = (config.kinematics_position_sigma_m**2,
                                config.kinematics_orientation_sigma_rad**2)
        n = self._n

        self._q_port = self.DeclareVectorInputPort("joint_position", n)
        self._v_port = self.DeclareVectorInputPort("joint_velocity", n)
        self._gyro_port = self.DeclareVectorInputPort("imu_angular_velocity", 3)
        self._accel_port = self.DeclareVectorInputPort("imu_linear_acceleration", 3)
        self._contact_port = self.DeclareAbstractInputPort("contact_state", AbstractValue.Make(DOUBLE_SUPPORT))

        # Default state: identity pose, the at-rest IMU reading, not initialised.
        x0 = state_from_base_pose(np.eye(3), np.zeros(3), [(np.zeros(3), np.eye(3))] * NUM_SOLES,
                                   self._X_BI[1], config)
        rest_f_I = -(self._X_BI[0].T @ self._gravity_W)
        self._nominal_group = self.DeclareDiscreteState(pack_nominal(x0))
        self._cov_group = self.DeclareDiscreteState(config.initial_covariance().ravel())
        # Last valid samples (`sample_offsets`): q_j (n), qdot_j (n), omega_I (3), f_I (3).
        self._samples = sample_offsets(n)
        sample0 = np.zeros(self._samples[-1])
        sample0[self._samples[3]:] = rest_f_I
        self._sample_group = self.DeclareDiscreteState(sample0)
        # Status (``STATUS_*`` of `ekf_layout`); the anchored soles' mask (Eq. (E7)) is set at the
        # initialisation.
        status0 = np.zeros(STATUS_DIM)
        status0[STATUS_ANCHORED] = ALL_SOLES
        self._status_group = self.DeclareDiscreteState(status0)

        self.DeclareInitializationDiscreteUpdateEvent(self._on_initialize)
        # Offset 0, on the same time grid as every other block of the controller (sample holds,
        # reference, compensator) and the plant: Drake computes event times as offset + k period,
        # and an offset of one period can put this block's ticks one ulp off the others' (split
        # steps, the chain evaluated twice, the torque a plant step early). The tick at t = 0
        # does nothing: initialization already estimated t = 0.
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
            lambda context, out: out.SetFromVector(
                context.get_discrete_state(self._status_group).value()[STATUS_OUTLIERS:STATUS_OUTLIERS + 1]),
            prerequisites_of_calc=xd)
        # The kernels of a tick, compiled now, not in the first tick. `warm_up` feeds zeros to
        # every input, an invalid schedule: it runs in double support; the touch-down kernel,
        # which no such tick reaches, is called once on scratch arrays of a tick's types.
        self._warming_up = True
        try:
            warm_up(self, 2 * self._dt)
        finally:
            self._warming_up = False
        touch_down(pack_nominal(x0), config.initial_covariance(), *self._no_poses, self._X_BI[1],
                   self._flags[ALL_SOLES], *self._kinematics_var)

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
        if context.get_discrete_state(self._status_group).value()[STATUS_INITIALISED] == 0.0:
            self._on_tick(context, discrete_state)

    def _on_periodic_tick(self, context, discrete_state):
        if context.get_time() < 0.5 * self._dt:
            return  # t = 0: the initialization event has estimated this instant
        self._on_tick(context, discrete_state)

    def _contact_mask(self, context) -> int:
        """The contact state as a mask of the soles that anchor the estimate (`sole_mask`; all
        if unconnected)."""
        if self._warming_up or not self._contact_port.HasValue(context):
            return ALL_SOLES
        left, right = self._contact_port.Eval(context).load_share
        # A sole at a share below contact_min_load_share is not an anchor: swinging, as far as the
        # filter is concerned (but never both: the more loaded one stays).
        floor = self._config.contact_min_load_share
        anchor_left, anchor_right = left > 0.0 and left >= floor, right > 0.0 and right >= floor
        if not (anchor_left or anchor_right):
            anchor_left, anchor_right = left >= right, right > left
        return sole_mask((anchor_left, anchor_right))

    def _on_tick(self, context, discrete_state):
        cfg, n = self._config, self._n
        contact = self._contact_mask(context)
        q_j = self._q_port.Eval(context)
        v_j = self._v_port.Eval(context)
        omega_I = self._gyro_port.Eval(context)
        f_I = self._accel_port.Eval(context)
        status = context.get_discrete_state(self._status_group).value().copy()
        anchored = int(status[STATUS_ANCHORED])
        sample = context.get_discrete_state(self._sample_group).value().copy()
        xv = context.get_discrete_state(self._nominal_group).value()  # packed (`pack_nominal`)
        P = context.get_discrete_state(self._cov_group).value().reshape(ERROR_DIM, ERROR_DIM)

        s_q, s_v, s_gyro, s_accel, s_end = self._samples
        encoders_ok = bool(within(q_j, np.inf) and within(v_j, np.inf))  # finite
        imu_ok = imu_sample_is_valid(omega_I, f_I, cfg)
        if imu_ok:
            sample[s_gyro:s_accel], sample[s_accel:s_end] = omega_I, f_I
        if encoders_ok:
            sample[s_q:s_q + n], sample[s_v:s_v + n] = q_j, v_j
        if not (imu_ok and encoders_ok):
            status[STATUS_REJECTED] += 1
            self._warn_rejected(context.get_time(), int(status[STATUS_REJECTED]), imu_ok, encoders_ok)

        if status[STATUS_INITIALISED] == 0.0:
            if encoders_ok:
                poses = self.sole_poses_in_base(q_j)
                if cfg.initialization == "leg_kinematics":
                    x = initial_state_from_legs(poses, self._X_BI, cfg, self._combos[contact])
                else:
                    x = initial_state_from_base_pose(poses, self._X_BI, cfg)
                xv = pack_nominal(x)
                P = cfg.initial_covariance()
                status[STATUS_INITIALISED] = 1.0
                anchored = contact
        else:
            # (E7): measure the anchored soles in contact; re-anchor those just touched down.
            measured, landing = contact & anchored, contact & ~anchored
            p_meas, R_meas = self._sole_pose_arrays(q_j) if encoders_ok else self._no_poses
            xv, P, accepted = filter_step(
                xv, P, sample[s_gyro:s_accel], sample[s_accel:s_end], self._dt, self._X_BI[0],
                self._gravity_W, self._Q[contact], p_meas, R_meas, self._X_BI[1],
                self._flags[measured], self._N[ALL_SOLES], encoders_ok and measured != 0,
                cfg.sole_outlier_gate)
            # (E8): a sole that failed the gate is taken as lifted: not anchored, it touches down
            # again (is re-anchored) at the next tick.
            outliers = measured & ~sole_mask(accepted)
            if outliers:
                status[STATUS_OUTLIERS] += 1
                self._warn_outlier(context.get_time(), int(status[STATUS_OUTLIERS]), outliers)
                measured &= ~outliers
            if landing and encoders_ok:  # else retried at the next tick with valid encoders
                xv, P = touch_down(xv, P, p_meas, R_meas, self._X_BI[1], self._flags[landing],
                                   *self._kinematics_var)
                measured |= landing
            anchored = measured

        discrete_state.get_mutable_vector(self._nominal_group).SetFromVector(xv)
        discrete_state.get_mutable_vector(self._cov_group).SetFromVector(P.ravel())
        discrete_state.get_mutable_vector(self._sample_group).SetFromVector(sample)
        status[STATUS_ANCHORED] = anchored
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
            soles = [name for name, bit in zip(SOLE_NAMES, SOLE_BIT) if outliers & bit]
            _log.warning("FloatingBaseEkf: %s sole held out of the update at t = %.3f s: its kinematics "
                         "say it moved while in contact (%d outliers)", " and ".join(soles), t, count)

    def _calc_state(self, context, output):
        output.SetFromVector(state_estimate(
            context.get_discrete_state(self._nominal_group).value(),
            context.get_discrete_state(self._sample_group).value(), self._X_BI[0], self._X_BI[1],
        ))

    def _calc_covariance(self, context, output):
        output.SetFromVector(np.diag(self.covariance(context)).copy())

    def _calc_rejected(self, context, output):
        output.SetFromVector(
            context.get_discrete_state(self._status_group).value()[STATUS_REJECTED:STATUS_REJECTED + 1])
