"""The reference block of Fig. 2: a squat trajectory of the centre of mass (Fig. 5a).

Each squat cycle lowers the CoM by `depth_m` and raises it back, each half a 7th-order polynomial
blend with zero velocity, acceleration and jerk at both ends; x and y are held. The reference is
the initial CoM plus this offset, i.e. it is relative to where the robot stands on its feet.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem


@dataclass
class ComReferenceConfig:
    """The squat profile."""

    #: How far the CoM goes down in each cycle, m.
    depth_m: float = 0.08
    #: Duration of one down-and-up cycle, s.
    period_s: float = 4.0
    #: Number of cycles.
    cycles: int = 3
    #: Time the CoM is held at its initial position before the first cycle, s.
    start_delay_s: float = 1.0

    def validate(self) -> None:
        if not self.depth_m >= 0.0:
            raise ValueError(f"com_reference.depth_m must be >= 0, got {self.depth_m}")
        if not self.period_s > 0.0:
            raise ValueError(f"com_reference.period_s must be > 0, got {self.period_s}")
        if not self.cycles >= 0:
            raise ValueError(f"com_reference.cycles must be >= 0, got {self.cycles}")
        if not self.start_delay_s >= 0.0:
            raise ValueError(f"com_reference.start_delay_s must be >= 0, got {self.start_delay_s}")

    @property
    def end_time_s(self) -> float:
        """Time at which the last cycle ends."""
        return self.start_delay_s + self.cycles * self.period_s


def septic_blend(tau: float) -> np.ndarray:
    """The rest-to-rest 7th-order blend s(tau) on [0, 1] and its first three derivatives.

    ``s = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7``: s(0) = 0, s(1) = 1, and s', s'', s'''
    vanish at both ends. Returns ``[s, s', s'', s''']`` (derivatives wrt tau), clamped outside.
    """
    if tau <= 0.0:
        return np.zeros(4)
    if tau >= 1.0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    t = tau
    return np.array(
        [
            35 * t**4 - 84 * t**5 + 70 * t**6 - 20 * t**7,
            140 * t**3 - 420 * t**4 + 420 * t**5 - 140 * t**6,
            420 * t**2 - 1680 * t**3 + 2100 * t**4 - 840 * t**5,
            840 * t - 5040 * t**2 + 8400 * t**3 - 4200 * t**4,
        ]
    )


def squat_offset(t: float, config: ComReferenceConfig) -> np.ndarray:
    """CoM offset from its initial position at time ``t``: [position (3), velocity (3),
    acceleration (3)], world frame, m, m/s, m/s^2. Only z moves: down by `depth_m` in the first
    half of each cycle, back up in the second half.
    """
    out = np.zeros(9)
    local = t - config.start_delay_s
    if local <= 0.0 or local >= config.cycles * config.period_s:
        return out
    half = 0.5 * config.period_s
    phase = local % config.period_s
    going_down = phase < half
    tau = (phase if going_down else phase - half) / half
    s = septic_blend(tau)
    # Down: z = -d s(tau); up: z = -d (1 - s(tau)).
    sign = -1.0 if going_down else 1.0
    out[2] = -config.depth_m * (s[0] if going_down else 1.0 - s[0])
    out[5] = sign * config.depth_m * s[1] / half
    out[8] = sign * config.depth_m * s[2] / half**2
    return out


class ComReference(LeafSystem):
    """CoM trajectory source (Fig. 2, "reference"): initial CoM + `squat_offset`.

    Output ports:
        com_reference: 9, CoM position, velocity, acceleration (world), m, m/s, m/s^2.
    Input ports:
        com_position_m (only when no ``initial_com_m`` is given): 3, the measured CoM; latched
            once, at initialization, as the initial CoM.
        upper_body_parameters (only with an ``anchor``): 4, the model's upper body ``[m; p]``
            (kg; m, base frame) from the model adaptation: the initial CoM moves by the change of
            the model's CoM at the anchor's pose (`UpperBodyAnchor.shift_m`), so that re-estimating
            the model does not move the robot. Unconnected: no shift.

    Args:
        config: the squat profile.
        initial_com_m: the initial CoM (3, world); None = latch it from `com_position_m`.
        anchor: the model's CoM at the initial pose as a function of its upper body
            (`upper_body.UpperBodyAnchor`); None = the initial CoM is fixed.
        sample_period_s: None = the output follows time continuously (it then changes at every
            plant step and makes every downstream block recompute at the plant rate); a period
            (the controller's, e.g. 1 / 200 Hz) = the reference is evaluated at each sample time
            ``k * sample_period_s`` and held until the next, without delay.

    The initial CoM (and the held sample) are discrete state, so the output depends on time and
    state only (no direct feedthrough), except for ``upper_body_parameters`` when the output
    follows time continuously.
    """

    def __init__(
        self,
        config: ComReferenceConfig | None = None,
        initial_com_m=None,
        *,
        sample_period_s: float | None = None,
        anchor=None,
    ):
        super().__init__()
        self._config = config if config is not None else ComReferenceConfig()
        self._config.validate()
        if initial_com_m is not None:
            initial = np.asarray(initial_com_m, dtype=float)
            if initial.shape != (3,):
                raise ValueError(f"initial_com_m must have 3 elements, got shape {initial.shape}")
            self._com_port = None
        else:
            initial = np.zeros(3)
            self._com_port = self.DeclareVectorInputPort("com_position_m", 3)
        self._anchor = anchor
        self._body_port = None if anchor is None else self.DeclareVectorInputPort("upper_body_parameters", 4)
        if sample_period_s is not None and not sample_period_s > 0.0:
            raise ValueError(f"sample_period_s must be > 0 or None, got {sample_period_s}")
        # State: [initial CoM (3); held reference sample (9)].
        self._state = self.DeclareDiscreteState(
            np.concatenate([initial, squat_offset(0.0, self._config) + np.pad(initial, (0, 6))])
        )
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        if sample_period_s is None:
            calc, prerequisites = self._calc_continuous, {self.time_ticket(), self.xd_ticket()}
            if self._body_port is not None:
                prerequisites.add(self._body_port.ticket())
        else:
            self.DeclarePeriodicDiscreteUpdateEvent(sample_period_s, 0.0, self._sample)
            calc, prerequisites = self._calc_held, {self.xd_ticket()}
        self.DeclareVectorOutputPort("com_reference", 9, calc, prerequisites_of_calc=prerequisites)

    def _reference(self, t: float, initial: np.ndarray, context=None) -> np.ndarray:
        ref = squat_offset(t, self._config)
        ref[0:3] += initial
        if context is not None and self._body_port is not None and self._body_port.HasValue(context):
            ref[0:3] += self._anchor.shift_m(self._body_port.Eval(context))
        return ref

    def _initialize(self, context, discrete_state) -> None:
        x = context.get_discrete_state(self._state).get_value()
        initial = self._com_port.Eval(context) if self._com_port is not None else x[0:3]
        discrete_state.set_value(
            self._state, np.concatenate([initial, self._reference(context.get_time(), initial, context)])
        )

    def restart_from(self, context, initial_com_m) -> None:
        """Sets the initial CoM to ``initial_com_m`` (3, m) in ``context`` (this system's): the
        profile then starts from there at the context's time (a controller that joins a robot
        already running starts from where the robot is)."""
        initial = np.asarray(initial_com_m, dtype=float)
        context.SetDiscreteState(np.concatenate([initial, self._reference(context.get_time(), initial)]))

    def _sample(self, context, discrete_state) -> None:
        initial = context.get_discrete_state(self._state).get_value()[0:3]
        discrete_state.set_value(
            self._state, np.concatenate([initial, self._reference(context.get_time(), initial, context)])
        )

    def _calc_continuous(self, context, output: BasicVector) -> None:
        initial = context.get_discrete_state(self._state).get_value()[0:3]
        output.SetFromVector(self._reference(context.get_time(), initial, context))

    def _calc_held(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._state).get_value()[3:12])
