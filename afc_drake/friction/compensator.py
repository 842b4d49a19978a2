"""Adaptive LuGre friction compensation (the "adaptive friction compensation" block of Fig. 2).

Implements, element-wise over the ``n`` actuated joints, the compensator of Sec. III-B as
restated in ``docs/equations.md``:

- Eq. (12)/(14a): ``tau^c = Y_f theta_hat``, ``Y_f = [diag(u), diag(|qdot| u)]``, i.e. per joint
  ``tau^c_i = u_i (theta_c,i + theta_s,i |qdot_i|)``;
- Eq. (14b): ``thetadot_hat = -Gamma Y_f^T s``, with a projection onto
  ``[theta_min, theta_max]`` and an optional dead zone on ``|s|``;
- Eq. (15): the sliding term ``tau^s = -K_P s`` (summed here into the compensation torque);
- Eq. (16): the direction ``u`` from Levant's super-twisting algorithm with a smooth sign
  (``hosm``), or ``u = -sign(s)`` (``first_order``, Panteley).

Sign convention (docs/equations.md, Eq. (13)): ``s`` is **actual minus desired**, in rad/s, mapped to
the joints. Then ``u ~ -sign(s)`` and ``tau^c`` push against the error, and ``u_i s_i <= 0`` so
``theta_hat`` grows while an error persists.

Friction opposes motion: the torque reaching a joint is ``tau_motor - tau^f``. A compensation
that cancels friction therefore *adds* ``+tau^f`` (the ``oracle`` and ``coulomb_viscous`` modes).

The math lives in plain functions; `AdaptiveLuGreCompensator` is a thin `LeafSystem` around them,
implementing the modes of `LUGRE_MODES`. Every mode (these and others, each in its own module) is
registered in :mod:`afc_drake.friction.modes`, which also builds the compensator into a
controller diagram (``add_compensated_torque``).
"""

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Context,
    DiscreteValues,
    LeafSystem,
    ValueProducer,
)

from afc_drake.jit import floats, kernel, warm_up
from afc_drake.kinematics.robot_facts import RobotFacts
from afc_drake.yaml_schema import check_numbers

#: The compensator modes `AdaptiveLuGreCompensator` implements (each is registered, with the
#: inputs it reads, in :mod:`afc_drake.friction.modes`, which lists every mode).
#: ``none``: no compensation; ``coulomb_viscous``: fixed, identified feed-forward
#: ``theta_c sign(qdot) + theta_s qdot``; ``first_order``: adaptive, ``u = -sign(s)``;
#: ``hosm``: adaptive, super-twisting ``u`` of Eq. (16) (the paper);
#: ``oracle``: the plant's true friction torque (comparison only, not realisable on a robot).
LUGRE_MODES = ("none", "coulomb_viscous", "first_order", "hosm", "oracle")

#: Those of them that adapt ``theta_hat`` with Eq. (14b) and use the sliding term of Eq. (15).
LUGRE_ADAPTIVE_MODES = ("first_order", "hosm")


@dataclass
class CompensatorConfig:
    """Gains and bounds of the adaptive compensator, Eq. (12)-(16) (defaults: docs/equations.md).

    Per-joint values are a scalar default plus an optional ``*_by_joint`` mapping from joint
    name to an override (loadable by ``yaml_load_typed``). The upper bounds and the adaptation
    rates are given relative to the robot's drive table and turned into numbers by
    `resolve_compensator` at build time (docs/equations.md, "Gains from the robot
    description"); an absolute key, where set, wins over its rule.
    """

    #: theta_c_max = this x the drive table's largest Coulomb level (with `bounds_per_joint`:
    #: joint i's = this x joint i's level).
    theta_c_max_over_coulomb: float = 2.0
    #: Derive each joint's bounds from its own Coulomb level instead of the table's largest
    #: (docs/equations.md (G4)): a hip or an ankle with a third of the knee's friction is then
    #: not compensated up to three times its friction when an error that is not friction (a
    #: push) persists.
    bounds_per_joint: bool = False
    #: theta_s_max = theta_c_max / this: at this joint speed the viscous bound gives the Coulomb
    #: bound's torque, rad/s (below it the viscous estimate cannot add more than theta_c_max).
    theta_s_max_speed_radps: float = 1.875
    #: gamma_c = theta_c_max / this: the integral of |s| (rad) that takes theta_c across its
    #: whole range in Eq. (14b).
    theta_c_range_angle_rad: float = 0.015
    #: gamma_s = theta_s_max / this: the integral of |s qdot| (rad^2/s) that takes theta_s
    #: across its whole range.
    theta_s_range_integral_rad2_per_s: float = 0.08
    #: Gamma for theta_c in Eq. (14b), (N m) / (rad/s) / s; empty (None): derived.
    gamma_c: Optional[float] = None
    #: Gamma for theta_s in Eq. (14b), (N m s/rad) / (rad^2/s^2) / s; empty (None): derived.
    gamma_s: Optional[float] = None
    #: Super-twisting proportional gain gamma_1 of Eq. (16) (u is dimensionless).
    gamma_1: float = 1.0
    #: Super-twisting integral gain gamma_2 of Eq. (16), 1/s; empty (None): derived
    #: (docs/equations.md (G4)), the smaller of `gamma_2_max_per_s` and the value at which one
    #: control period of u_2's ramp changes the standing robot's most mobile joint's velocity by
    #: `integral_step_band_fraction` of the smooth sign's band 1 / lambda.
    gamma_2: Optional[float] = None
    #: gamma_2's largest derived value, 1/s: u_2 crosses its range [-1, 1] in 2 / gamma_2 s, fast
    #: enough to follow a velocity reversal of the task.
    gamma_2_max_per_s: float = 5.0
    #: ``lambda theta_c,max gamma_2 h^2 b_max`` at most this (h the control period, b_max
    #: `RobotFacts.stance_mobility_max_per_kgm2`): beyond it the sampled integral chatters.
    integral_step_band_fraction: float = 0.4
    #: Steepness lambda of the smooth sign tanh(lambda s) in Eq. (16), s/rad: the sign is
    #: within 4 % of +-1 beyond |s| = 2 / lambda.
    lambda_: float = 200.0
    #: Cap s_0 of the square-root gain sqrt(min(|s|, s_0)) in Eq. (16), rad/s.
    s_0: float = 1.0
    #: Sliding-term gain K_P of Eq. (15), tau^s = -K_P s, N m s/rad (keep small or zero).
    k_p: float = 0.0
    #: Projection bounds of theta_c (N m) in Eq. (14b). The upper one empty (None): derived from
    #: the drive table (with `bounds_per_joint` per joint, and ``theta_c_max_nm`` holds the
    #: largest); set: every joint's, but for the joints ``theta_c_max_nm_by_joint`` names.
    theta_c_min_nm: float = 0.0
    theta_c_max_nm: Optional[float] = None
    theta_c_max_nm_by_joint: dict[str, float] = field(default_factory=dict)
    #: Projection bounds of theta_s (N m s/rad) in Eq. (14b), the upper one as theta_c's.
    theta_s_min: float = 0.0
    theta_s_max: Optional[float] = None
    theta_s_max_by_joint: dict[str, float] = field(default_factory=dict)
    #: Initial theta_c (N m), all joints, and per-joint overrides.
    theta_c0_nm: float = 0.0
    theta_c0_nm_by_joint: dict[str, float] = field(default_factory=dict)
    #: Initial theta_s (N m s/rad), all joints, and per-joint overrides.
    theta_s0: float = 0.0
    theta_s0_by_joint: dict[str, float] = field(default_factory=dict)
    #: No adaptation of joint i while |s_i| is below this (rad/s); 0 disables the dead zone.
    adaptation_dead_zone_rad_per_s: float = 0.0
    #: No adaptation of joint i while |s_i| is above this (rad/s); 0 = no limit (the paper's).
    #: Friction leaves an error of bounded size; a push leaves a larger one, which Eq. (14b) at its
    #: gain would read as friction, driving theta_c to its bound and the compensation beyond the
    #: friction. Adaptation resumes once the error is back within the limit.
    adaptation_error_limit_rad_per_s: float = 0.0
    #: Evaluate the direction's proportional part, Eq. (16b), at the sliding variable it leads to
    #: (implicit, backward Euler) instead of the current one: ``s+ = s + h b (theta_c + theta_s
    #: |qdot|) k u_1(s+)``, ``b`` each joint's mobility (1/(kg m^2), from the controller's model)
    #: and ``k`` = `implicit_response_factor`. Where ``h b theta`` is small (a stance leg carries
    #: the body) it is the paper's law; on a light swinging foot, where one sample of ``theta_c``
    #: reverses the joint, it stops the period-2 chatter of the explicit law. Needs the
    #: ``joint_mobility`` input (the balance controller connects it).
    implicit_direction: bool = False
    #: ``k`` above (>= 1 predicts a faster response than the joint alone: a softer correction,
    #: room for the other feedback on the same joint).
    implicit_response_factor: float = 2.0
    #: ``coulomb_viscous`` mode: fixed Coulomb torque (N m), all joints, and overrides.
    coulomb_nm: float = 0.0
    coulomb_nm_by_joint: dict[str, float] = field(default_factory=dict)
    #: ``coulomb_viscous`` mode: fixed viscous coefficient (N m s/rad), all joints, and overrides.
    viscous_nm_s_per_rad: float = 0.0
    viscous_nm_s_per_rad_by_joint: dict[str, float] = field(default_factory=dict)
    #: ``coulomb_viscous`` mode: velocity band of the smooth sign tanh(qdot / band), rad/s.
    coulomb_velocity_band_rad_per_s: float = 0.01

    def validate(self, joint_names: Sequence[str] = (), *, where: str = "compensator") -> None:
        """Raises ValueError naming the offending field (prefixed by ``where``)."""
        positive = ("gamma_1", "gamma_2_max_per_s", "integral_step_band_fraction", "lambda_", "s_0",
                    "coulomb_velocity_band_rad_per_s",
                    "implicit_response_factor", "theta_c_max_over_coulomb", "theta_s_max_speed_radps",
                    "theta_c_range_angle_rad", "theta_s_range_integral_rad2_per_s")
        non_negative = (
            "k_p",
            "theta_c_min_nm",
            "theta_s_min",
            "adaptation_dead_zone_rad_per_s",
            "adaptation_error_limit_rad_per_s",
            "coulomb_nm",
            "viscous_nm_s_per_rad",
        )
        given = [name for name in DERIVED_KEYS if getattr(self, name) is not None]
        check_numbers(self, where, positive=positive + (("gamma_2",) if self.gamma_2 is not None else ()),
                      non_negative=non_negative + tuple(n for n in ("gamma_c", "gamma_s") if n in given),
                      finite=tuple(n for n in ("theta_c_max_nm", "theta_s_max") if n in given))
        for lo, hi in (("theta_c_min_nm", "theta_c_max_nm"), ("theta_s_min", "theta_s_max")):
            if getattr(self, hi) is not None and not getattr(self, lo) <= getattr(self, hi):
                raise ValueError(
                    f"{where}.{hi} must be >= {where}.{lo} ({getattr(self, lo)}), "
                    f"got {getattr(self, hi)}"
                )
        bounds = {
            "theta_c_max_nm": (self.theta_c_min_nm, np.inf),
            "theta_s_max": (self.theta_s_min, np.inf),
            "theta_c0_nm": (self.theta_c_min_nm, np.inf if self.theta_c_max_nm is None else self.theta_c_max_nm),
            "theta_s0": (self.theta_s_min, np.inf if self.theta_s_max is None else self.theta_s_max),
            "coulomb_nm": (0.0, np.inf),
            "viscous_nm_s_per_rad": (0.0, np.inf),
        }
        for name, (lo, hi) in bounds.items():
            overrides = getattr(self, f"{name}_by_joint")
            values = {} if getattr(self, name) is None else {name: getattr(self, name)}
            values.update({f"{name}_by_joint[{j}]": v for j, v in overrides.items()})
            for label, value in values.items():
                if not lo <= value <= hi:
                    raise ValueError(f"{where}.{label} must be in [{lo}, {hi}], got {value}")
            if joint_names:
                unknown = sorted(set(overrides) - set(joint_names))
                if unknown:
                    raise ValueError(
                        f"{where}.{name}_by_joint names unknown joints {unknown}; "
                        f"known: {list(joint_names)}"
                    )

    def require_resolved(self, where: str = "compensator") -> None:
        """Raises ValueError unless every derived key holds a number (`resolve_compensator`)."""
        missing = [name for name in DERIVED_KEYS if getattr(self, name) is None]
        if missing:
            raise ValueError(f"{where}: {missing} are empty; resolve the config for the robot first "
                             "(afc_drake.friction.compensator.resolve_compensator)")


#: The keys `resolve_compensator` derives from the robot when they are empty.
DERIVED_KEYS = ("theta_c_max_nm", "theta_s_max", "gamma_c", "gamma_s", "gamma_2", "theta_c_max_nm_by_joint",
                "theta_s_max_by_joint")


def resolve_compensator(config: CompensatorConfig, facts: RobotFacts, period_s: float = 0.005) -> CompensatorConfig:
    """``config`` with every empty derived key set from the robot's drive table (``facts``,
    docs/equations.md, "Gains from the robot description"); the keys already set are kept.

    With ``F_c`` the table's largest Coulomb level: ``theta_c_max = k_c F_c``, ``theta_s_max =
    k_c F_c / v_s``, ``gamma_c = k_c F_c / A_c`` and ``gamma_s = k_c F_c / (v_s A_s)``; with
    ``bounds_per_joint`` each joint's bounds from its own level ``F_c,i`` (``theta_c_max,i = k_c
    F_c,i``, ``theta_s_max,i = k_c F_c,i / v_s``, in the ``*_by_joint`` dicts; the scalar keys
    hold the largest). The rates scale with the table's friction as the bounds do; a bound the
    scenario gives does not change them, and is every joint's (but for its ``*_by_joint`` entries).
    ``gamma_2 = min(gamma_2_max, f / (lambda theta_c,max h^2 b_max))`` with ``h = period_s`` (the
    controller's period, s), ``b_max`` the standing robot's largest joint mobility and ``f`` =
    `integral_step_band_fraction` (no mobility known: ``gamma_2_max``).
    """
    k_c, v_s = config.theta_c_max_over_coulomb, config.theta_s_max_speed_radps
    theta_c = k_c * facts.max_coulomb_nm
    theta_s = theta_c / v_s
    derived = {
        "theta_c_max_nm": theta_c,
        "theta_s_max": theta_s,
        "gamma_c": theta_c / config.theta_c_range_angle_rad,
        "gamma_s": theta_s / config.theta_s_range_integral_rad2_per_s,
    }
    per_joint = {"theta_c_max_nm": {j: k_c * f for j, f in zip(facts.joint_names, facts.coulomb_nm)},
                 "theta_s_max": {j: k_c * f / v_s for j, f in zip(facts.joint_names, facts.coulomb_nm)}}
    for key, table in per_joint.items():
        if config.bounds_per_joint and getattr(config, key) is None:
            derived[f"{key}_by_joint"] = {**table, **getattr(config, f"{key}_by_joint")}
    theta_c_max = theta_c if config.theta_c_max_nm is None else config.theta_c_max_nm
    step = config.lambda_ * theta_c_max * period_s**2 * facts.stance_mobility_max_per_kgm2
    derived["gamma_2"] = (config.gamma_2_max_per_s if step <= 0.0
                          else min(config.gamma_2_max_per_s, config.integral_step_band_fraction / step))
    resolved = replace(config, **{k: v for k, v in derived.items()
                                  if k.endswith("_by_joint") or getattr(config, k) is None})
    resolved.validate(facts.joint_names)
    return resolved


def per_joint_values(
    default: float, overrides: Mapping[str, float], joint_names: Sequence[str]
) -> np.ndarray:
    """A per-joint vector: ``default`` everywhere, ``overrides[name]`` where given."""
    return np.array([float(overrides.get(name, default)) for name in joint_names])


# ---------------------------------------------------------------------------------------------
# Pure math.
# ---------------------------------------------------------------------------------------------


def smooth_sign(x: np.ndarray, steepness: float) -> np.ndarray:
    """The smooth sign ``tanh(steepness x)`` of Eq. (16) (steepness = lambda)."""
    return np.tanh(steepness * floats(x))


def first_order_direction(s: np.ndarray) -> np.ndarray:
    """First-order sliding-mode direction ``u = -sign(s)`` (Panteley; Eq. (12))."""
    return -np.sign(np.asarray(s, dtype=float))


@kernel
def super_twisting_direction(s, u_2, gamma_1, s_0, lambda_):
    """Eq. (16): ``u = u_1 + u_2``, ``u_1 = -gamma_1 sqrt(min(|s|, s_0)) tanh(lambda s)``
    (``s``, ``u_2`` float arrays)."""
    return -gamma_1 * np.sqrt(np.minimum(np.abs(s), s_0)) * np.tanh(lambda_ * s) + u_2


@kernel
def implicit_sliding_prediction(s, g, gamma_1, s_0, lambda_):
    """The sliding variable ``s+`` that the proportional part of Eq. (16b) leads to in one
    sample, solved implicitly: ``s+ = s + g u_1(s+)``, ``u_1(x) = -gamma_1 sqrt(min(|x|, s_0))
    tanh(lambda x)``, with ``g`` (rad/s per unit of ``u``, >= 0) the change one sample of full
    direction makes. ``x - s - g u_1(x)`` increases with ``x``, so the root is unique, between 0
    and ``s``; bisection to 1e-12 of ``|s|``. ``g = 0``: ``s`` (the explicit law). The implicit
    discretization of sliding modes: Acary and Brogliato, Systems & Control Letters 59 (2010);
    for super-twisting, Brogliato, Polyakov and Efimov, IEEE TAC 65 (2020)."""
    out = np.empty_like(s)
    for i in range(s.size):
        lo, hi = 0.0, abs(s[i])
        if g[i] > 0.0 and hi > 0.0:
            for _ in range(42):
                x = 0.5 * (lo + hi)
                if x + g[i] * gamma_1 * np.sqrt(min(x, s_0)) * np.tanh(lambda_ * x) > abs(s[i]):
                    hi = x
                else:
                    lo = x
        out[i] = np.sign(s[i]) * hi
    return out


def super_twisting_step(
    s: np.ndarray,
    u_2: np.ndarray,
    period_s: float,
    *,
    gamma_1: float,
    gamma_2: float,
    s_0: float,
    lambda_: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One controller period of Eq. (16); returns ``(u, u_2_next)``.

    ``u`` is the direction at the current sample; ``u_2`` is integrated with forward Euler:
    ``du_2/dt = -u`` where ``|u| > 1``, ``-gamma_2 tanh(lambda s)`` otherwise.
    """
    return _super_twisting_step(floats(s), floats(u_2), period_s, gamma_1, gamma_2, s_0, lambda_)


@kernel
def _super_twisting_step(s, u_2, period_s, gamma_1, gamma_2, s_0, lambda_):
    u = super_twisting_direction(s, u_2, gamma_1, s_0, lambda_)
    u_2_dot = np.where(np.abs(u) > 1.0, -u, -gamma_2 * np.tanh(lambda_ * s))
    return u, u_2 + period_s * u_2_dot


def friction_regressor(u: np.ndarray, qdot: np.ndarray) -> np.ndarray:
    """Eq. (12): ``Y_f = [diag(u), diag(|qdot| u)]`` (n x 2n)."""
    u = np.asarray(u, dtype=float)
    return np.hstack([np.diag(u), np.diag(np.abs(qdot) * u)])


def friction_bound_torque(u: np.ndarray, qdot: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Eq. (12)/(14a): ``tau^c = Y_f theta``, per joint ``u_i (theta_c,i + theta_s,i |qdot_i|)``.

    ``theta = [theta_c (n); theta_s (n)]``. Element-wise, without forming ``Y_f``.
    """
    return _friction_bound_torque(floats(u), floats(qdot), floats(theta))


@kernel
def _friction_bound_torque(u, qdot, theta):
    n = u.size
    return u * (theta[:n] + theta[n:] * np.abs(qdot))


def projected_adaptation_step(
    theta: np.ndarray,
    u: np.ndarray,
    qdot: np.ndarray,
    s: np.ndarray,
    period_s: float,
    *,
    gain: np.ndarray,
    theta_min: np.ndarray,
    theta_max: np.ndarray,
    dead_zone: float = 0.0,
    error_limit: float = 0.0,
) -> np.ndarray:
    """One period of Eq. (14b), ``thetadot_hat = -Gamma Y_f^T s``, projected onto the bounds.

    ``Y_f^T s = [u_i s_i; |qdot_i| u_i s_i]``; ``gain``, ``theta_min``, ``theta_max`` are
    2n-vectors ordered like ``theta`` (the diagonal of Gamma first). Joints with
    ``|s_i| < dead_zone`` do not adapt, nor (``error_limit`` > 0) those with ``|s_i| >
    error_limit``. Forward Euler, then clipping onto the box (the projection of a box
    constraint).
    """
    return _projected_adaptation_step(floats(theta), floats(u), floats(qdot), floats(s),
                                      period_s, floats(gain), floats(theta_min),
                                      floats(theta_max), dead_zone, error_limit)


@kernel
def _projected_adaptation_step(theta, u, qdot, s, period_s, gain, theta_min, theta_max,
                               dead_zone, error_limit):
    magnitude = np.abs(s)
    frozen = (magnitude < dead_zone) | ((error_limit > 0.0) & (magnitude > error_limit))
    u_s = u * np.where(frozen, 0.0, s)
    y_f_transpose_s = np.concatenate((u_s, np.abs(qdot) * u_s))
    theta_next = theta - period_s * gain * y_f_transpose_s
    return np.minimum(np.maximum(theta_next, theta_min), theta_max)


def coulomb_viscous_torque(
    qdot: np.ndarray, coulomb_nm: np.ndarray, viscous: np.ndarray, velocity_band: float
) -> np.ndarray:
    """Fixed feed-forward ``theta_c sign(qdot) + theta_s qdot`` (the identified friction).

    Uses the smooth sign ``tanh(qdot / velocity_band)`` so that the torque does not chatter
    at rest. Positive along the motion: it adds the friction that the joint loses.
    """
    qdot = np.asarray(qdot, dtype=float)
    return coulomb_nm * smooth_sign(qdot, 1.0 / velocity_band) + viscous * qdot


# ---------------------------------------------------------------------------------------------
# The system.
# ---------------------------------------------------------------------------------------------


class AdaptiveLuGreCompensator(LeafSystem):
    """Adaptive friction compensator, Eq. (12)-(16), one of ``LUGRE_MODES``.

    Input ports:
      - ``sliding_variable`` (n, rad/s): ``s`` of Eq. (13), actual minus desired, per joint.
      - ``joint_velocity`` (n, rad/s): measured ``qdot``.
      - ``joint_mobility`` (n, 1/(kg m^2)): each joint's velocity change per unit torque
        impulse (`task_sliding.joint_mobility`); read only with ``implicit_direction``.
      - ``true_friction_torque`` (n, N m): the plant's ground-truth LuGre torque ``tau^f``.
        Read only in ``oracle`` mode; connect it only for that comparison mode (a robot has
        no such signal). Other modes neither read it nor feed it through.

    Output ports:
      - ``compensation_torque`` (n, N m): ``tau^c + tau^s`` (adaptive modes), the fixed
        feed-forward (``coulomb_viscous``), ``+tau^f`` (``oracle``), zero (``none``).
      - ``theta_hat`` (2n): ``[theta_c (n, N m); theta_s (n, N m s/rad)]`` (constant at the
        initial value in the non-adaptive modes).
      - ``u`` (n): the direction of Eq. (16) (``hosm``) or ``-sign(s)`` (``first_order``);
        zero in the other modes.

    Discrete state ``[theta_hat (2n); u_2 (n)]``, updated every ``period_s`` in the adaptive
    modes. The outputs are computed from the current state and the current inputs (direct
    feedthrough of ``s`` and ``qdot`` only), so the compensator adds no sample of delay.
    """

    def __init__(
        self,
        joint_names: Sequence[str],
        mode: str,
        config: CompensatorConfig | None = None,
        period_s: float = 0.005,
    ):
        super().__init__()
        config = CompensatorConfig() if config is None else config
        config.require_resolved()
        joint_names = tuple(joint_names)
        if not joint_names or len(set(joint_names)) != len(joint_names):
            raise ValueError(f"joint_names must be non-empty and unique, got {joint_names}")
        if mode not in LUGRE_MODES:
            raise ValueError(f"compensator mode must be one of {LUGRE_MODES}, got {mode!r}")
        if not (np.isfinite(period_s) and period_s > 0):
            raise ValueError(f"compensator period_s must be > 0, got {period_s}")
        config.validate(joint_names)

        n = len(joint_names)
        self._n = n
        self._mode = mode
        self._joint_names = joint_names
        self._period_s = float(period_s)
        self._config = config
        ones = np.ones(n)
        self._gain = np.concatenate([config.gamma_c * ones, config.gamma_s * ones])
        self._theta_min = np.concatenate(
            [config.theta_c_min_nm * ones, config.theta_s_min * ones]
        )
        self._theta_max = np.concatenate([
            per_joint_values(config.theta_c_max_nm, config.theta_c_max_nm_by_joint, joint_names),
            per_joint_values(config.theta_s_max, config.theta_s_max_by_joint, joint_names),
        ])
        self._coulomb_nm = per_joint_values(
            config.coulomb_nm, config.coulomb_nm_by_joint, joint_names
        )
        self._viscous = per_joint_values(
            config.viscous_nm_s_per_rad, config.viscous_nm_s_per_rad_by_joint, joint_names
        )
        theta_0 = np.concatenate(
            [
                per_joint_values(config.theta_c0_nm, config.theta_c0_nm_by_joint, joint_names),
                per_joint_values(config.theta_s0, config.theta_s0_by_joint, joint_names),
            ]
        )

        above = np.flatnonzero(theta_0 > self._theta_max)
        if above.size:
            k = int(above[0])
            name, bound = ("theta_c0_nm", "theta_c_max_nm") if k < n else ("theta_s0", "theta_s_max")
            raise ValueError(f"compensator.{name} of joint {joint_names[k % n]} ({theta_0[k]}) is above its "
                             f"{bound} ({self._theta_max[k]}, from the drive table or {bound}_by_joint)")

        self._s_port = self.DeclareVectorInputPort("sliding_variable", n)
        self._qdot_port = self.DeclareVectorInputPort("joint_velocity", n)
        self._tau_f_port = self.DeclareVectorInputPort("true_friction_torque", n)
        self._mobility_port = self.DeclareVectorInputPort("joint_mobility", n)
        self._state_index = self.DeclareDiscreteState(np.concatenate([theta_0, np.zeros(n)]))

        xd = self.xd_ticket()
        s = self.input_port_ticket(self._s_port.get_index())
        qdot = self.input_port_ticket(self._qdot_port.get_index())
        tau_f = self.input_port_ticket(self._tau_f_port.get_index())
        implicit = set()
        self._implicit = None
        if config.implicit_direction and mode == "hosm":
            # s+ once per tick: the torque, u and the update all read it.
            implicit = {self.input_port_ticket(self._mobility_port.get_index()), qdot, s, xd}
            self._implicit = self.DeclareCacheEntry(
                "implicit_sliding_variable",
                ValueProducer(allocate=AbstractValue.Make(np.zeros(n)).Clone, calc=self._calc_implicit),
                prerequisites_of_calc=implicit,
            ).cache_index()
            implicit = {self.cache_entry_ticket(self._implicit)}
        torque_prerequisites = {
            "none": {self.nothing_ticket()},
            "coulomb_viscous": {qdot},
            "first_order": {xd, s, qdot},
            "hosm": {xd, s, qdot} | implicit,
            "oracle": {tau_f},
        }[mode]
        u_prerequisites = {
            "first_order": {s},
            "hosm": {xd, s} | implicit,
        }.get(mode, {self.nothing_ticket()})
        self.DeclareVectorOutputPort(
            "compensation_torque", n, self._calc_torque, prerequisites_of_calc=torque_prerequisites
        )
        self.DeclareVectorOutputPort(
            "theta_hat", 2 * n, self._calc_theta_hat, prerequisites_of_calc={xd}
        )
        self.DeclareVectorOutputPort("u", n, self._calc_u, prerequisites_of_calc=u_prerequisites)
        if mode in LUGRE_ADAPTIVE_MODES:
            self.DeclarePeriodicDiscreteUpdateEvent(self._period_s, 0.0, self._update)
        warm_up(self, self._period_s)  # the kernels of a tick, compiled now, not in the first tick

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self._joint_names

    @property
    def mode(self) -> str:
        return self._mode

    def _state(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        x = context.get_discrete_state(self._state_index).get_value()
        return x[: 2 * self._n], x[2 * self._n :]

    def _direction_input(self, context: Context) -> np.ndarray:
        """The ``s`` that ``hosm``'s direction is evaluated at: ``s`` itself, or with
        ``implicit_direction`` the ``s+`` of `implicit_sliding_prediction` (cached per tick)."""
        if self._implicit is None:
            return self._s_port.Eval(context)
        return self.get_cache_entry(self._implicit).Eval(context)

    def _calc_implicit(self, context: Context, value: AbstractValue) -> None:
        if not self._mobility_port.HasValue(context):
            raise RuntimeError("compensator_gains.implicit_direction needs the compensator's joint_mobility "
                               "input connected (the balance controller does; no other controller has it)")
        c, n = self._config, self._n
        theta = self._state(context)[0]
        g = (self._period_s * c.implicit_response_factor * np.maximum(self._mobility_port.Eval(context), 0.0)
             * (theta[:n] + theta[n:] * np.abs(self._qdot_port.Eval(context))))
        value.set_value(implicit_sliding_prediction(floats(self._s_port.Eval(context)), floats(g),
                                                    c.gamma_1, c.s_0, c.lambda_))

    def _direction(self, s: np.ndarray, u_2: np.ndarray) -> np.ndarray:
        """``u`` at the current sample: Eq. (16) for ``hosm``, ``-sign(s)`` for ``first_order``."""
        if self._mode == "hosm":
            c = self._config
            return super_twisting_direction(s, u_2, c.gamma_1, c.s_0, c.lambda_)
        return first_order_direction(s)

    def _calc_torque(self, context: Context, output: BasicVector) -> None:
        mode = self._mode
        if mode == "none":
            output.SetFromVector(np.zeros(self._n))
        elif mode == "coulomb_viscous":
            qdot = self._qdot_port.Eval(context)
            output.SetFromVector(
                coulomb_viscous_torque(
                    qdot,
                    self._coulomb_nm,
                    self._viscous,
                    self._config.coulomb_velocity_band_rad_per_s,
                )
            )
        elif mode == "oracle":
            # Friction reaches the joint as -tau^f; cancelling it adds +tau^f.
            output.SetFromVector(self._tau_f_port.Eval(context))
        else:
            s = self._s_port.Eval(context)
            qdot = self._qdot_port.Eval(context)
            theta, u_2 = self._state(context)
            tau_c = _friction_bound_torque(self._direction(self._direction_input(context), u_2), qdot, theta)
            tau_s = -self._config.k_p * s  # Eq. (15)
            output.SetFromVector(tau_c + tau_s)

    def _calc_theta_hat(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._state(context)[0])

    def _calc_u(self, context: Context, output: BasicVector) -> None:
        if self._mode not in LUGRE_ADAPTIVE_MODES:
            output.SetFromVector(np.zeros(self._n))
            return
        output.SetFromVector(self._direction(self._direction_input(context), self._state(context)[1]))

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        """Eq. (14b) and, for ``hosm``, the ``u_2`` integration of Eq. (16), one period."""
        c = self._config
        h = self._period_s
        s = self._s_port.Eval(context)
        qdot = self._qdot_port.Eval(context)
        theta, u_2 = self._state(context)
        if self._mode == "hosm":
            u, u_2 = _super_twisting_step(self._direction_input(context), u_2, h, c.gamma_1, c.gamma_2, c.s_0, c.lambda_)
        else:
            u = first_order_direction(s)
        theta = _projected_adaptation_step(theta, u, qdot, s, h, self._gain, self._theta_min,
                                           self._theta_max, c.adaptation_dead_zone_rad_per_s,
                                           c.adaptation_error_limit_rad_per_s)
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(
            np.concatenate([theta, u_2])
        )


class TorqueSum(LeafSystem):
    """``joint_torque = torque + compensation_torque`` (inputs of those names, n each, N m), Eq. (15).

    Drake's ``Adder`` would do the sum, but its output depends on time (like every Drake
    primitive whose output is declared with the default prerequisites), so it is recomputed at
    every plant step and with it everything downstream that reads it: the drives' Python model.
    This sum depends on its inputs only, so the command changes at the controller's ticks.
    """

    def __init__(self, size: int):
        super().__init__()
        a = self.DeclareVectorInputPort("torque", size)
        b = self.DeclareVectorInputPort("compensation_torque", size)
        self.DeclareVectorOutputPort(
            "joint_torque", size,
            lambda context, out: out.SetFromVector(a.Eval(context) + b.Eval(context)),
            prerequisites_of_calc={a.ticket(), b.ticket()},
        )
