"""A disturbance observer for the balance controller: the external wrench on the pelvis.

The TSID of Eq. (2) is pure force control: it computes the joint torque that makes the contact
wrenches equal `F^d` *if the soles and gravity are the only external forces*, and the centroidal
PD distributes `e^d - F_g` (Eq. (5)/(7)) on the same assumption. A push on the pelvis breaks
both: the controller notices it only through the CoM error it causes, and meanwhile the real
sole wrenches are `F^d` plus whatever reaction the push gets through the legs, so a lightly
loaded sole can lift although `F^d` respects every contact limit.

This block estimates that push from what the controller already has, its state estimate and its
own torque command (no force sensor, no knowledge of the push), with the generalized-momentum
residual of De Luca and Mattone (ICRA 2003, "Actuator failure detection and isolation using
generalized momenta"; the discrete form below is theirs on a zero-order-hold grid). Over one
controller period `dt` the floating-base dynamics (1a), with an unknown generalized force
`tau_ext` besides the sole wrenches, give

    r = M_bar (v_k - v_{k-1}) / dt + h_bar - S^T tau_{k-1} = J_c^T F + tau_ext,

with `M_bar`, `h_bar` the averages at the two samples (this is exactly the change of the
generalized momentum `M v` less `Mdot v`, midpoint rule) and `tau_{k-1}` the joint torque held
over the period: the command less its friction compensation, which stands for the friction the
joints lose (the balance controller connects its TSID torque). The residual has 6 + n rows and
the unknowns `F` (12) and `tau_ext`; the observer assumes the disturbance is a wrench on the base body (the pelvis and trunk, which is
where a humanoid gets pushed), so `tau_ext = [n_B; f_B; 0]` (Drake's base velocity order,
moment about the base origin) and the joint rows hold the soles alone:

    F_hat = J_cj^{-T} r_j        (the sole wrenches the joints feel; `J_cj` is 12 x 12),
    [n_B; f_B] = r_b - J_cb^T F_hat,

which `split_base_wrench` computes. The raw base wrench is then low-passed with time constant
`T` (`first_order_filter`, exact for a held input), the classical observer gain `K_O = 1 / T`.
The estimate is handed to the centroidal PD, as the wrench about the CoM
`W_ext = [f_B; n_B + (p_B - r_C) x f_B]` that the distribution must not deliver again
(`X F^d = e^d - F_g - W_ext`), and to the TSID, as the known generalized force of Eq. (1a)
(`h - tau_ext` in Eq. (2)), so that the sole wrenches that result are `F^d` again.

Limits, by construction: whatever the joint rows do not explain by the soles is blamed on them,
so unmodelled joint torques (friction the compensation misses, drive gain errors, a wrong mass)
bias `F_hat` and, through `J_cb^T F_hat`, the base wrench. It is off by default
(``controller.disturbance_observer.enabled``) and meant for the push of issue 4.
"""

import dataclasses
import logging
import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from afc_drake.kinematics.com_kinematics import NUM_BASE_VELOCITIES, TaskKinematics
from afc_drake.numerics import small_linalg
from afc_drake.numerics.small_linalg import skew
from afc_drake.realtime import log_at_doubling
from afc_drake.systems.ports import declare_field_outputs

#: A wrench in the paper's order (`WRENCH_ORDER`): force, then moment.
WRENCH_FORCE, WRENCH_MOMENT = slice(0, 3), slice(3, 6)
#: The base's rows of Drake's generalized velocity (and of its residual): angular, then linear.
BASE_ANGULAR, BASE_LINEAR = slice(0, 3), slice(3, 6)
#: The base position in Drake's floating-base q: ``[quat_wxyz (4), p_WB (3), ...]``.
Q_BASE_POSITION = slice(4, 7)

_log = logging.getLogger(__name__)


@dataclass
class DisturbanceObserverConfig:
    """``controller.disturbance_observer``: the pelvis-wrench observer of the balance controller."""

    #: Estimate the external wrench on the pelvis and feed it to the centroidal PD and the TSID.
    enabled: bool = False
    #: Time constant T of the first-order estimate (observer gain 1 / T), s.
    time_constant_s: float = 0.01
    #: Hand the estimate to the centroidal PD's distribution (``X F = e^d - F_g - W_ext``).
    to_distribution: bool = True
    #: Hand the estimate to the TSID (``h - tau_ext`` in Eq. (2)).
    to_tsid: bool = True

    def validate(self) -> None:
        if not self.time_constant_s > 0.0:
            raise ValueError(
                f"disturbance_observer.time_constant_s must be > 0, got {self.time_constant_s}"
            )


# --------------------------------------------------------------------------------------------
# Pure functions.
# --------------------------------------------------------------------------------------------


def momentum_residual(
    M_prev: np.ndarray,
    M: np.ndarray,
    h_prev: np.ndarray,
    h: np.ndarray,
    v_prev: np.ndarray,
    v: np.ndarray,
    tau_j: np.ndarray,
    dt_s: float,
    n_base: int = NUM_BASE_VELOCITIES,
) -> np.ndarray:
    """Generalized external force over one period, ``J_c^T F + tau_ext`` of Eq. (1a) (nv).

    ``r = (M_prev + M) / 2 (v - v_prev) / dt + (h_prev + h) / 2 - S^T tau_j``, with ``tau_j``
    the joint torque held over the period (N m) and `h = C v - tau_g` as in `TaskKinematics`.
    """
    r = 0.5 * (M_prev + M) @ ((np.asarray(v) - v_prev) / dt_s) + 0.5 * (h_prev + h)
    r[n_base:] -= tau_j
    return r


def split_base_wrench(
    residual: np.ndarray, J_c: np.ndarray, n_base: int = NUM_BASE_VELOCITIES
) -> tuple[np.ndarray, np.ndarray]:
    """``(F_hat, w_B)``: the residual explained by sole wrenches plus a wrench on the base.

    ``F_hat`` (12, `WRENCH_ORDER` per sole, world) solves the joint rows ``J_cj^T F = r_j``
    (least squares if `J_cj` is singular); ``w_B = [f_B; n_B]`` (6, paper order, world, moment
    about the base origin) is what is left of the base rows, ``r_b - J_cb^T F_hat``, reordered from
    Drake's ``[n; f]`` base velocity rows.
    """
    J_cb, J_cj = J_c[:, :n_base], J_c[:, n_base:]
    r_b, r_j = residual[:n_base], residual[n_base:]
    try:
        F_hat = small_linalg.solve(J_cj.T, r_j)
    except np.linalg.LinAlgError:
        F_hat = np.linalg.lstsq(J_cj.T, r_j, rcond=None)[0]
    rest = r_b - J_cb.T @ F_hat  # [n_B; f_B] (Drake order of the base velocity)
    return F_hat, np.concatenate([rest[BASE_LINEAR], rest[BASE_ANGULAR]])


def base_wrench_generalized_force(w_B: np.ndarray, nv: int) -> np.ndarray:
    """The generalized force (nv) of a world-frame wrench ``[f; n]`` on the base at its origin:
    ``[n; f; 0]`` (the base's v is ``[w_WB; v_WBo]``, world; no joint feels it directly)."""
    tau = np.zeros(nv)
    tau[BASE_ANGULAR] = w_B[WRENCH_MOMENT]
    tau[BASE_LINEAR] = w_B[WRENCH_FORCE]
    return tau


def wrench_about_com(w_B: np.ndarray, base_position_m: np.ndarray, com_position_m: np.ndarray) -> np.ndarray:
    """A wrench ``[f; n]`` at the base origin expressed about the CoM, as in Eq. (4):
    ``[f; n + (p_B - r_C) x f]``."""
    out = np.array(w_B, dtype=float, copy=True)
    out[WRENCH_MOMENT] += skew(np.asarray(base_position_m) - com_position_m) @ out[WRENCH_FORCE]
    return out


def first_order_filter(previous: np.ndarray, sample: np.ndarray, dt_s: float, time_constant_s: float) -> np.ndarray:
    """``T xdot = u - x`` over one step with ``u`` held: ``x + (1 - e^{-dt/T}) (u - x)``."""
    alpha = -math.expm1(-dt_s / time_constant_s)
    return previous + alpha * (np.asarray(sample) - previous)


@dataclass(frozen=True)
class ObserverSample:
    """What the observer keeps of the last tick: the model at the sample and the estimate."""

    M: np.ndarray
    h: np.ndarray
    v: np.ndarray
    tau_j: np.ndarray  # the command that the drives hold until the next tick, N m
    base_wrench: np.ndarray  # (6,) filtered [f_B; n_B], world, N and N m
    #: Ticks whose residual was not finite so far (`observe`).
    rejected: int = 0


@dataclass(frozen=True)
class ObserverEstimate:
    """One tick's estimate."""

    base_wrench: np.ndarray  # (6,) [f_B; n_B] at the base origin, world
    com_wrench: np.ndarray  # (6,) the same about the CoM, Eq. (4)
    generalized_force: np.ndarray  # (nv,) [n_B; f_B; 0]
    contact_wrenches: np.ndarray  # (12,) F_hat, the sole wrenches the joint torques imply
    #: False: the residual was not finite (a state estimate gone wild, after a fall): the
    #: estimate is zero, and the filter starts again from zero.
    finite: bool = True


def observe(
    previous: ObserverSample | None,
    kin: TaskKinematics,
    v: np.ndarray,
    base_position_m: np.ndarray,
    dt_s: float,
    time_constant_s: float,
) -> ObserverEstimate:
    """The estimate at the current sample (``kin``, ``v``), given the last tick's ``previous``.

    With no previous tick (the first sample) the estimate is zero and ``F_hat`` the static one
    (the residual of the current sample alone with ``v - v_prev = 0`` is not available: no
    command yet), so the first tick changes nothing. A residual that is not finite (a state
    estimate that has gone wild, as after a fall) gives the same zero estimate, with
    ``finite=False``, instead of handing inf and NaN to the distribution and the TSID.
    """
    nv = kin.M.shape[0]
    zero = ObserverEstimate(np.zeros(6), np.zeros(6), np.zeros(nv), np.zeros(kin.J_c.shape[0]))
    if previous is None:
        return zero
    with np.errstate(over="ignore", invalid="ignore"):
        r = momentum_residual(previous.M, kin.M, previous.h, kin.h, previous.v, v, previous.tau_j, dt_s)
        if not np.all(np.isfinite(r)):
            return dataclasses.replace(zero, finite=False)
        F_hat, w_raw = split_base_wrench(r, kin.J_c)
        w = first_order_filter(previous.base_wrench, w_raw, dt_s, time_constant_s)
    if not (np.all(np.isfinite(F_hat)) and np.all(np.isfinite(w))):
        return dataclasses.replace(zero, finite=False)
    return ObserverEstimate(
        base_wrench=w,
        com_wrench=wrench_about_com(w, base_position_m, kin.com_position_m),
        generalized_force=base_wrench_generalized_force(w, nv),
        contact_wrenches=F_hat,
    )


# --------------------------------------------------------------------------------------------
# The system.
# --------------------------------------------------------------------------------------------


class PelvisWrenchObserver(LeafSystem):
    """The disturbance observer (module docstring) at the controller's tick.

    Input ports:
        kinematics: abstract `TaskKinematics` at the current sample.
        state_estimate: nq + nv, ``[q; v]`` the kinematics were computed at (Drake ordering).
        joint_torque: n, the controller's joint torque before the friction compensation (the
            balance controller's TSID torque; the compensation stands for the joints' friction)
            (read at each tick only, for the next one:
            no direct feedthrough, so the loop through the TSID is not algebraic).
    Output ports (from the current sample and the last tick's state):
        com_wrench: 6, estimated external wrench about the CoM, ``[f; n]``, world, N and N m.
        generalized_force: nv, its generalized force ``[n_B; f_B; 0]`` for the TSID.
        base_wrench: 6, ``[f_B; n_B]`` at the base origin, world.
        contact_wrenches: 12, `F_hat`, the sole wrenches the joint torques imply.

    The state is the last tick's `ObserverSample` (abstract; None before the first tick). The
    periodic update at each tick stores the sample its inputs hold just before the tick (the
    previous sample, which the state-source hold replaces at the same instant) with the command
    computed from it, so the outputs after the tick combine the new sample with the old one.
    """

    def __init__(self, num_positions: int, num_velocities: int, num_joints: int, period_s: float,
                 config: DisturbanceObserverConfig | None = None):
        super().__init__()
        self._config = config if config is not None else DisturbanceObserverConfig()
        self._config.validate()
        if not period_s > 0.0:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        self._period = period_s
        self._nq, self._nv = num_positions, num_velocities
        self._kinematics = self.DeclareAbstractInputPort("kinematics", AbstractValue.Make(None))
        self._state_port = self.DeclareVectorInputPort("state_estimate", num_positions + num_velocities)
        self._torque = self.DeclareVectorInputPort("joint_torque", num_joints)
        self._sample = self.DeclareAbstractState(AbstractValue.Make(None))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._update)
        self._cache = self.DeclareCacheEntry(
            "estimate",
            ValueProducer(allocate=AbstractValue.Make(None).Clone, calc=self._calc_estimate),
            prerequisites_of_calc={
                self.input_port_ticket(self._kinematics.get_index()),
                self.input_port_ticket(self._state_port.get_index()),
                self.abstract_state_ticket(self._sample),
            },
        )
        declare_field_outputs(self, self._cache, (
            ("com_wrench", 6, "com_wrench"),
            ("generalized_force", num_velocities, "generalized_force"),
            ("base_wrench", 6, "base_wrench"),
            ("contact_wrenches", 12, "contact_wrenches"),
        ))

    def _calc_estimate(self, context, value: AbstractValue) -> None:
        kin: TaskKinematics = self._kinematics.Eval(context)
        x = self._state_port.Eval(context)
        estimate = observe(
            context.get_abstract_state(self._sample).get_value(),
            kin,
            x[self._nq:],
            x[Q_BASE_POSITION],
            self._period,
            self._config.time_constant_s,
        )
        value.set_value(estimate)

    def _update(self, context, state) -> None:
        kin: TaskKinematics = self._kinematics.Eval(context)
        estimate: ObserverEstimate = self._cache.Eval(context)
        previous = context.get_abstract_state(self._sample).get_value()
        rejected = 0 if previous is None else previous.rejected
        if not estimate.finite:
            rejected += 1
            if log_at_doubling(rejected):
                _log.warning("PelvisWrenchObserver: residual not finite at t = %.3f s (the state estimate has "
                             "gone wild, as after a fall): estimate held at zero (%d ticks)",
                             context.get_time(), rejected)
        sample = ObserverSample(
            M=kin.M, h=kin.h, v=self._state_port.Eval(context)[self._nq:].copy(),
            tau_j=self._torque.Eval(context).copy(), base_wrench=estimate.base_wrench, rejected=rejected,
        )
        state.get_mutable_abstract_state(self._sample).set_value(sample)
