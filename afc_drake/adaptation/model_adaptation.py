"""Online adaptation of the controller's model (the paper's future work, Sec. V).

The balance controller's model is wrong in ways that no torque sensor reveals: the lumped upper
body (the floating-base body, which carries the robot's trunk, arms and head) is heavier or
lighter than its model and its CoM sits elsewhere; each drive's torque per amp is off; the
friction is unknown. `ModelParameterEstimator` estimates all of them from what the robot measures
(the state estimate and the controller's own torque command), and the controller uses the
estimates: the upper body's mass and CoM go into its model (`CenterOfMassKinematics`), each joint's
command is divided by its estimated torque factor, and the identified friction is added as a
feed-forward, leaving the paper's compensator (Eq. (12)-(16)) only what the model still misses.

The estimator's math (the prediction error ``Y phi = z``, the Kalman filter on ``phi``, the prior,
the bounds and the ties of mirrored joints) is in `parameter_estimation`, whose docstring derives
it; this module holds the configs and the two Drake systems.
"""

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from afc_drake.adaptation.parameter_estimation import (
    NUM_BODY_PARAMETERS,
    PHI_H_B,
    PHI_MASS,
    ParameterLayout,
    base_row_regression,
    estimate_step,
    friction_feedforward_torque,
    group_offsets,
    low_pass,
    motion_step,
    prior,
    tie_matrix,
)
from afc_drake.jit import floats, kernel
from afc_drake.kinematics.com_kinematics import NUM_BASE_VELOCITIES, TaskKinematics
from afc_drake.numerics.small_linalg import quat_to_rotation_kernel
from afc_drake.yaml_schema import check_numbers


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
    #: factor (a joint the hung excitation barely moves comes out with a large error and biased).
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
    #: Standard deviation of the filtered prediction error: torque rows (N m), force rows (N).
    #: Larger than the error at the true parameters: the filtered samples are correlated over many
    #: ticks and the friction model is not LuGre, and a filter that believes each sample is
    #: independent chases both.
    torque_residual_std_nm: float = 10.0
    force_residual_std_n: float = 30.0
    #: Standard deviation of the static friction a joint at rest may hold, N m (it enters the
    #: noise of the rows that joint's torque reaches). It holds whatever the compensator pushes
    #: into it too: too small a value lets the mass estimate drift.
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
# The named data of the estimator's tick (`_estimator_tick`).
# --------------------------------------------------------------------------------------------


class StateLayout(NamedTuple):
    """Where each segment of `ModelParameterEstimator`'s discrete state starts (and ``end``), in
    this order: ``phi`` (p), ``phi_r`` (r: the tied parameters the filter estimates),
    ``applied`` (p: the estimate low-passed, what the controller uses), ``P`` (r r: the
    covariance of ``phi_r``, row-major), ``Y`` (6 p) and ``z`` (6): the low-passed regression,
    ``v_prev`` (nv), ``sliding`` (n: each joint's motion class), ``changed_at`` (1: when a joint
    last changed class, s), ``tick`` (1: the tick count), ``ready`` (1: a previous sample
    exists), ``std`` (p: the posterior standard deviation of ``phi``)."""

    phi: int
    phi_r: int
    applied: int
    P: int
    Y: int
    z: int
    v_prev: int
    sliding: int
    changed_at: int
    tick: int
    ready: int
    std: int
    end: int

    def segment(self, name: str) -> slice:
        """The slice of segment ``name``."""
        k = self._fields.index(name)
        return slice(self[k], self[k + 1])


#: The estimator's state segments, in order.
STATE_SEGMENTS = StateLayout._fields[:-1]


def state_layout(p: int, r: int, nv: int, n: int) -> StateLayout:
    """The `StateLayout` of ``p`` parameters, ``r`` tied ones, ``nv`` velocities, ``n`` joints."""
    sizes = dict(phi=p, phi_r=r, applied=p, P=r * r, Y=6 * p, z=6, v_prev=nv, sliding=n,
                 changed_at=1, tick=1, ready=1, std=p)
    offsets, start = [], 0
    for name in STATE_SEGMENTS:
        offsets.append(start)
        start += sizes[name]
    return StateLayout(*offsets, start)


class EstimatorModel(NamedTuple):
    """The estimator's constants, fixed at construction (`ModelParameterEstimator`)."""

    period_s: float  # h, s
    alpha: float  # the low-pass's pole, exp(-2 pi f_c h)
    blend: float  # the applied estimate's step toward the estimate, 1 - exp(-h / tau)
    still_below: float  # rad/s (`ModelAdaptationConfig.still_velocity_rad_per_s`)
    sliding_above: float  # rad/s (`ModelAdaptationConfig.sliding_velocity_rad_per_s`)
    update_every_ticks: float
    start_time_s: float
    hold_off_s: float
    static_friction_std_nm: float
    com_bound_m: float
    T: np.ndarray  # p x r, phi = T phi_r (`tie_matrix`)
    R: np.ndarray  # 6, the prediction error's variances (torque rows, then force rows)
    Q: np.ndarray  # r, the random walk's variance per tick
    P_max: np.ndarray  # r, each variance's cap (the prior's)
    lo: np.ndarray  # r, lower bounds of phi_r
    hi: np.ndarray  # r, upper bounds of phi_r
    com0: np.ndarray  # 3, the model's upper-body CoM (base frame, m)
    body_keep: np.ndarray  # int64, the upper-body entries of phi that phi_r keeps


class TickSample(NamedTuple):
    """One tick's inputs: the controller's model at the estimate and the measured motion."""

    M: np.ndarray  # nv x nv, the mass matrix
    h: np.ndarray  # nv, C v - tau_g
    J_c: np.ndarray  # 12 x nv, the stacked sole Jacobians
    v: np.ndarray  # nv, the estimated generalized velocity
    tau: np.ndarray  # n, the joint command (N m, nominal factors)
    qdot_j: np.ndarray  # n, the joint velocities
    quat_WB: np.ndarray  # 4, the base orientation [w, x, y, z]
    w_WB: np.ndarray  # 3, the base angular velocity (world)
    now: float  # s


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

    Discrete state: the segments of `StateLayout`, at ``period_s``.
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
        P0 = P0[np.ix_(keep, keep)]
        c = config
        alpha = float(np.exp(-2.0 * np.pi * c.filter_cutoff_hz * period_s))
        blend = 1.0 - float(np.exp(-period_s / c.apply_time_constant_s))
        self._model = EstimatorModel(
            period_s=float(period_s), alpha=alpha, blend=blend,
            still_below=float(c.still_velocity_rad_per_s), sliding_above=float(c.sliding_velocity_rad_per_s),
            update_every_ticks=float(c.update_every_ticks), start_time_s=float(c.start_time_s),
            hold_off_s=float(c.hold_off_s), static_friction_std_nm=float(c.static_friction_std_nm),
            com_bound_m=float(c.com_bound_m), T=self._T,
            R=np.concatenate([np.full(3, c.torque_residual_std_nm**2), np.full(3, c.force_residual_std_n**2)]),
            Q=Q[keep] * period_s, P_max=np.diag(P0).copy(), lo=lo[keep], hi=hi[keep],
            com0=np.asarray(com_m, dtype=float).copy(),
            body_keep=np.array([k for k in keep if k < NUM_BODY_PARAMETERS], dtype=np.int64))
        p = L.size
        self._state_layout = S = state_layout(p, len(keep), num_velocities, n)
        x0 = np.zeros(S.end)
        x0[S.segment("phi")] = x0[S.segment("applied")] = phi0
        x0[S.segment("phi_r")] = phi0[keep]
        x0[S.segment("P")] = P0.ravel()
        x0[S.segment("std")] = np.sqrt(np.diag(self._T @ P0 @ self._T.T))
        self._state_index = self.DeclareDiscreteState(x0)

        self._kinematics = self.DeclareAbstractInputPort("kinematics", AbstractValue.Make(None))
        self._state = self.DeclareVectorInputPort("state_estimate", num_positions + num_velocities)
        self._torque = self.DeclareVectorInputPort("joint_torque", n)
        xd = {self.xd_ticket()}
        self.DeclareVectorOutputPort("upper_body_parameters", NUM_BODY_PARAMETERS, self._calc_body,
                                     prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort("torque_factors", n, self._calc_factors, prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort("friction_parameters", 2 * n, self._calc_friction, prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort("parameter_std", p, self._calc_std, prerequisites_of_calc=xd)
        self.DeclareVectorOutputPort(
            "friction_feedforward", n, self._calc_feedforward,
            prerequisites_of_calc={self.xd_ticket(), self._kinematics.ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(self._h, 0.0, self._update)
        self._compile_kernel(x0)

    def _compile_kernel(self, x0: np.ndarray) -> None:
        """Compiles (or loads from the cache) the tick's kernel with a tick's argument types (the
        state as Drake gives it: read-only), now and not in the first tick."""
        n, nv = self._n, self._nv
        J_c = np.hstack([np.eye(12, NUM_BASE_VELOCITIES), np.eye(12, n)])
        state = x0.copy()
        state.flags.writeable = False
        sample = TickSample(np.eye(nv), np.zeros(nv), J_c, np.zeros(nv), np.zeros(n), np.zeros(n),
                            np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3), 0.0)
        _estimator_tick(state, self._state_layout, sample, self._model)

    @property
    def layout(self) -> ParameterLayout:
        return self._layout

    def _phi(self, context) -> np.ndarray:
        """The parameters the controller uses: the estimate, low-passed (``apply_time_constant_s``)."""
        return context.get_discrete_state(self._state_index).get_value()[self._state_layout.segment("applied")]

    def _calc_body(self, context, output: BasicVector) -> None:
        body = self._phi(context)[0:NUM_BODY_PARAMETERS].copy()
        body[PHI_H_B:PHI_H_B + 3] /= body[PHI_MASS]  # [m; h_B] -> [m; p_BoBcm] (kg, m in the base frame)
        output.SetFromVector(body)

    def _calc_factors(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._phi(context)[self._layout.kappa])

    def _calc_friction(self, context, output: BasicVector) -> None:
        phi = self._phi(context)
        output.SetFromVector(np.concatenate([phi[self._layout.theta_c], phi[self._layout.theta_s]]))

    def _calc_std(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._state_index).get_value()[self._state_layout.segment("std")])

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
        sample = TickSample(kin.M, kin.h, kin.J_c, self._state.Eval(context)[self._nq:],
                            floats(self._torque.Eval(context)), kin.qdot_j, kin.base_quaternion_wxyz,
                            kin.base_angular_velocity_rps, context.get_time())
        x = _estimator_tick(context.get_discrete_state(self._state_index).get_value(), self._state_layout,
                            sample, self._model)
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(x)


@kernel
def _estimator_tick(x0, o, s, m):
    """One tick of `ModelParameterEstimator` on its state ``x0`` (segments at the offsets ``o``, a
    `StateLayout`), with the sample ``s`` (`TickSample`) and the constants ``m``
    (`EstimatorModel`): the motion class, the regression of this sample low-passed, every
    ``update_every_ticks`` the Kalman update (unless nothing slides, a joint reverses or changed
    class less than ``hold_off_s`` ago, or before ``start_time_s``), and the applied estimate
    blended toward the estimate. A sample with a non-finite velocity or torque leaves the state
    as it is. Returns the new state."""
    x = x0.copy()
    v, tau, now = s.v, s.tau, s.now
    if not (np.isfinite(v).all() and np.isfinite(tau).all()):
        return x
    p, r, n = o.phi_r - o.phi, o.applied - o.phi_r, o.changed_at - o.sliding
    sliding, changed = motion_step(s.qdot_j, x[o.sliding:o.sliding + n].copy(), m.still_below, m.sliding_above)
    if changed:
        x[o.changed_at] = now
    x[o.sliding:o.sliding + n] = sliding
    if x[o.ready] > 0.0:
        vdot = (v - x[o.v_prev:o.v_prev + v.size]) / m.period_s
        kappa0 = o.phi + group_offsets(n)[0]
        kappa = x[kappa0:kappa0 + n].copy()
        Y, z, W = base_row_regression(s.M, s.h, s.J_c, vdot, tau, s.qdot_j, quat_to_rotation_kernel(s.quat_WB),
                                      s.w_WB, x[o.applied:o.applied + NUM_BODY_PARAMETERS].copy(), sliding, kappa)
        Y_f, z_f = low_pass(x[o.Y:o.Y + 6 * p].copy().reshape(6, p), x[o.z:o.z + 6].copy(), Y, z, m.alpha)
        x[o.Y:o.Y + 6 * p] = Y_f.ravel()
        x[o.z:o.z + 6] = z_f
        x[o.tick] += 1.0
        due = int(x[o.tick]) % int(m.update_every_ticks) == 0
        # A robot at rest cannot tell its load from its static friction: no update unless a
        # joint slides.
        if due and sliding.any() and now >= m.start_time_s and now - x[o.changed_at] >= m.hold_off_s:
            # A joint at rest holds whatever its static friction takes (anywhere within its
            # stiction): noise on the rows it reaches, W diag(sigma^2) W^T.
            phi_r_new, P_new, phi_new, std = estimate_step(
                x[o.phi_r:o.phi_r + r].copy(), x[o.P:o.P + r * r].copy().reshape(r, r), Y_f, z_f, m.T, W,
                (1.0 - sliding) * m.static_friction_std_nm ** 2, m.R, m.Q * m.update_every_ticks, m.P_max,
                m.lo, m.hi, m.com0, m.com_bound_m, m.body_keep)
            x[o.phi_r:o.phi_r + r] = phi_r_new
            x[o.P:o.P + r * r] = P_new.ravel()
            x[o.phi:o.phi + p] = phi_new
            x[o.std:o.std + p] = std
    # The controller follows the estimate (also while updates pause).
    x[o.applied:o.applied + p] += m.blend * (x[o.phi:o.phi + p] - x[o.applied:o.applied + p])
    x[o.v_prev:o.v_prev + v.size] = v
    x[o.ready] = 1.0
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
