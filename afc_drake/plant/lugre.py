"""LuGre joint friction, Eq. (8), as a discrete Drake system.

Per joint, with bristle deflection ``xi`` (rad):

    tau_f  = sigma_0 xi + sigma_1 xidot + sigma_2 qdot                       Eq. (8a)
    xidot  = qdot - sigma_0 k(qdot) xi                                       Eq. (8b)
    k      = |qdot| / (alpha_0 + alpha_1 exp(-(qdot / qdot_s)^2))            Eq. (8c)

``tau_f`` opposes motion: the torque that reaches the joint is ``tau_motor - tau_f``.

The bristle state is stiff (rate ``sigma_0 k`` up to ~1e5 1/s), so it is advanced with the exact
solution of (8b) over one plant step with ``qdot`` held (docs/equations.md, "Numerics"), and (8a) uses
the step's mean ``xidot``. MultibodyPlant has no joint dry friction of its own; the torque of this
system goes into the plant's ``applied_generalized_force``.
"""


import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, NumericParameterIndex, ValueProducer

from afc_drake.jit import floats, kernel, warm_up
from afc_drake.robot.friction import LuGreParams


@dataclass(frozen=True)
class LuGreArrays:
    """Per-joint LuGre parameters stacked into arrays (n,) for vectorised evaluation."""

    alpha0: np.ndarray
    alpha1: np.ndarray
    qdot_s: np.ndarray
    sigma0: np.ndarray
    sigma1: np.ndarray
    sigma2: np.ndarray

    @staticmethod
    def from_params(params: list[LuGreParams]) -> "LuGreArrays":
        a0 = np.array([p.coulomb_nm for p in params], float)
        return LuGreArrays(
            alpha0=a0,
            alpha1=np.array([p.stiction_nm for p in params], float) - a0,
            qdot_s=np.array([p.stribeck_velocity_radps for p in params], float),
            sigma0=np.array([p.sigma0_nm_per_rad for p in params], float),
            sigma1=np.array([p.sigma1_nms_per_rad for p in params], float),
            sigma2=np.array([p.viscous_nms_per_rad for p in params], float),
        )

    def scaled(self, scale: float) -> "LuGreArrays":
        return LuGreArrays(
            self.alpha0 * scale,
            self.alpha1 * scale,
            self.qdot_s,
            self.sigma0 * scale,
            self.sigma1 * scale,
            self.sigma2 * scale,
        )


def stribeck_curve(p: LuGreArrays, qdot: np.ndarray) -> np.ndarray:
    """g(qdot) = alpha_0 + alpha_1 exp(-(qdot/qdot_s)^2), N m (the denominator of Eq. (8c))."""
    return p.alpha0 + p.alpha1 * np.exp(-np.square(qdot / p.qdot_s))


def steady_state_torque(p: LuGreArrays, qdot: np.ndarray) -> np.ndarray:
    """Friction torque at constant velocity: sign(qdot) g(qdot) + sigma_2 qdot (Eq. (8) with xidot = 0)."""
    qdot = np.asarray(qdot, float)
    return np.sign(qdot) * stribeck_curve(p, qdot) + p.sigma2 * qdot


def lugre_step(p: LuGreArrays, xi: np.ndarray, qdot: np.ndarray, h: float):
    """Advances the bristle state over one step ``h`` with ``qdot`` held; Eq. (8a)-(8c).

    Returns ``(xi_next, tau_f)`` where ``tau_f`` is the step's friction torque computed with
    the end-of-step deflection and the step's mean bristle rate ``(xi_next - xi) / h``.

    (8b) is linear in ``xi`` for fixed ``qdot``: ``xidot = qdot - a xi``, ``a = sigma_0 k``, so
    ``xi(h) = xi_ss + (xi - xi_ss) exp(-a h)`` with ``xi_ss = qdot / a = sign(qdot) g / sigma_0``.
    For ``a h -> 0`` (``qdot -> 0``) the update tends to ``xi + qdot h`` (pure pre-sliding spring);
    the ``expm1`` form below is exact and smooth through that limit.
    """
    rows = parameter_rows(p)
    step = lugre_step_rows(rows, floats(xi).reshape(-1), floats(qdot).reshape(-1), float(h))
    n = rows.shape[1]
    return step[:n], step[n:]


def parameter_rows(p: LuGreArrays) -> np.ndarray:
    """``[alpha0, alpha1, qdot_s, sigma0, sigma1, sigma2]`` stacked (6 x n), as `lugre_step_rows`
    takes them and the system keeps them (its numeric parameter, row by row)."""
    return np.stack([p.alpha0, p.alpha1, p.qdot_s, p.sigma0, p.sigma1, p.sigma2])


@kernel
def lugre_step_rows(rows, xi, qdot, h):
    """`lugre_step` on the parameter rows ``[alpha0, alpha1, qdot_s, sigma0, sigma1, sigma2]``
    (6 x n): ``[xi_next (n); tau_f (n)]`` as one array (what the system computes per step)."""
    n = xi.size
    out = np.empty(2 * n)
    for i in range(n):
        a0, a1, qs, s0, s1, s2 = rows[0, i], rows[1, i], rows[2, i], rows[3, i], rows[4, i], rows[5, i]
        q, x = qdot[i], xi[i]
        r = q / qs
        g = a0 + a1 * math.exp(-(r * r))  # stribeck_curve
        # g = 0 only for a frictionless joint (all parameters 0), where sigma_0 = 0 makes a = 0.
        ah = s0 * abs(q) / (g if g > 0.0 else 1.0) * h  # a h, a = sigma_0 k >= 0
        # xi(h) = xi e^{-ah} + qdot (1 - e^{-ah}) / a ;  (1 - e^{-ah}) / a = h * phi(ah)
        phi = math.expm1(-ah) / -ah if ah > 1e-12 else 1.0 - 0.5 * ah
        x_next = x * math.exp(-ah) + q * h * phi
        out[i] = x_next
        out[n + i] = s0 * x_next + s1 * ((x_next - x) / h) + s2 * q  # mean xidot over the step
    return out


class LuGreJointFriction(LeafSystem):
    """Friction-affected joints: Eq. (8) per joint, advanced at the plant step.

    Input ``joint_velocity`` (n, rad/s). Outputs ``friction_torque`` (n, N m; the torque that
    *opposes* the motion) and ``bristle_deflection`` (n, rad; the LuGre state ``xi``).

    The discrete state is ``xi``. The torque output is the one of the coming step, computed
    from ``xi`` and the velocity now (:func:`lugre_step`, in a cache entry: once per step); the
    periodic update advances ``xi`` with the same step, so the torque the plant applies over a
    step is exactly the one that is consistent with the bristle motion over that step (no step
    of lag). The update is an *unrestricted* one, like the plant's own (sampled output ports):
    Drake handles unrestricted updates before discrete ones at the same time, so both are
    computed from the same pre-step context, and every discrete update at that time (the
    controller's sample holds, the ``oracle`` compensator's) already sees the new ``xi`` with the
    new velocity, i.e. the torque of the step to come. (Holding the torque in state and
    updating it just after each plant step saves one Python call per step, a few per cent of
    the station's time, but then a controller sampling at a plant step reads the torque of the
    step just taken: the ``oracle`` lags by a step.) The plant's sampled state output does not
    depend on its force inputs, so there is no algebraic loop.

    The parameters are a numeric parameter of the context (``[alpha0, alpha1, qdot_s,
    sigma0, sigma1, sigma2]``, each n), so a run can change them (heating, wear) with
    :meth:`set_params` without touching Python attributes.
    """

    def __init__(self, params: list[LuGreParams], time_step_s: float, *,
                 scale_changes: list[tuple[float, float]] = ()):
        """``scale_changes``: ``(time_s, scale)`` pairs; from ``time_s`` on, every friction
        torque is the nominal one times ``scale`` (friction that changes with heating or wear)."""
        super().__init__()
        if time_step_s <= 0:
            raise ValueError(f"plant.time_step_s must be > 0, got {time_step_s}")
        self._n = n = len(params)
        self._h = time_step_s
        self._scale_changes = sorted((float(t), float(s)) for t, s in scale_changes)
        arrays = LuGreArrays.from_params(params)
        self._param_index = self.DeclareNumericParameter(BasicVector(parameter_rows(arrays).ravel()))
        self._velocity = self.DeclareVectorInputPort("joint_velocity", n)
        self._xi = self.DeclareDiscreteState(n)
        self.DeclarePeriodicUnrestrictedUpdateEvent(time_step_s, 0.0, self._update)
        # The rows (alpha0, alpha1, qdot_s, sigma0, sigma1, sigma2) in force (6 x n), recomputed
        # only when the parameters (or, with scale changes, the time) change.
        parameters = {self.numeric_parameter_ticket(NumericParameterIndex(self._param_index))}
        self._rows = self.DeclareCacheEntry(
            "parameter_rows",
            ValueProducer(allocate=AbstractValue.Make(np.zeros((6, n))).Clone, calc=self._calc_rows),
            prerequisites_of_calc=parameters | ({self.time_ticket()} if self._scale_changes else set()),
        )
        # [xi_next (n); tau_f (n)] of the coming step, computed once per (xi, qdot, params).
        self._step_cache = self.DeclareCacheEntry(
            "lugre_step",
            ValueProducer(allocate=AbstractValue.Make(np.zeros(2 * n)).Clone, calc=self._calc_step),
            prerequisites_of_calc={self.xd_ticket(), self._velocity.ticket(), self._rows.ticket()},
        )
        self.DeclareVectorOutputPort(
            "friction_torque",
            n,
            lambda context, out: out.SetFromVector(self._step_cache.Eval(context)[n:]),
            prerequisites_of_calc={self._step_cache.ticket()},
        )
        self.DeclareStateOutputPort("bristle_deflection", self._xi)
        warm_up(self, time_step_s)  # the kernel of a step, compiled now, not in the first step

    def scale_at(self, time_s: float) -> float:
        """The friction scale in force at ``time_s`` (1 before the first change)."""
        scale = 1.0
        for t, s in self._scale_changes:
            if time_s >= t:
                scale = s
        return scale

    def params(self, context) -> LuGreArrays:
        """The parameters in force in ``context`` (its numeric parameter, times the scale)."""
        v = context.get_numeric_parameter(self._param_index).get_value().reshape(6, self._n)
        p = LuGreArrays(*v)
        scale = self.scale_at(context.get_time())
        return p if scale == 1.0 else p.scaled(scale)

    def set_params(self, context, params: LuGreArrays) -> None:
        """Replaces the parameters held in ``context`` (e.g. friction doubling mid-run)."""
        context.get_mutable_numeric_parameter(self._param_index).set_value(parameter_rows(params).ravel())

    def set_deflection(self, context, xi) -> None:
        """Sets the bristle deflection ``xi`` (rad) in ``context``."""
        context.get_mutable_discrete_state(self._xi).SetFromVector(np.asarray(xi, float))

    def _calc_rows(self, context, cache_value):
        cache_value.set_value(parameter_rows(self.params(context)))

    def _calc_step(self, context, cache_value):
        # Few calls into Drake: each one is dear in the plant's loop.
        cache_value.set_value(lugre_step_rows(
            self._rows.Eval(context),
            context.get_discrete_state(self._xi).get_value(),
            self._velocity.Eval(context),
            self._h,
        ))

    def _update(self, context, state):
        xi_next = self._step_cache.Eval(context)[: self._n]
        state.get_mutable_discrete_state().set_value(self._xi, xi_next)
