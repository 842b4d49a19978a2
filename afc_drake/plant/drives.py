"""The drives: commanded torque -> motor current -> joint torque, with the conversion error.

The robot has no joint-torque sensors: a "torque command" is a current command computed with the
*nominal* joint-side torque-per-amp factor ``k_nom`` of each drive; the joint then receives the
*true* factor ``k_true = k_nom (1 + error)`` times the current. Currents saturate at the effort
limit (``i_max = effort_limit / k_nom``). The measured motor current is what a robot reports
and what friction identification (Eq. (18)) reads back through ``k_nom``.
"""


import logging
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import LeafSystem

_log = logging.getLogger(__name__)


@dataclass
class ActuatorConfig:
    """Drive model of the simulated robot (`plant.actuator`)."""

    #: Relative error of every joint's true torque-per-amp factor (0.2 = 20 % more torque than
    #: the controller believes).
    torque_factor_error: float = 0.0
    #: Per-joint relative errors, overriding ``torque_factor_error`` for the joints named.
    torque_factor_error_per_joint: dict[str, float] = field(default_factory=dict)

    def validate(self, joint_names) -> None:
        unknown = sorted(set(self.torque_factor_error_per_joint) - set(joint_names))
        if unknown:
            raise ValueError(
                f"plant.actuator.torque_factor_error_per_joint: unknown joint(s) {unknown}; "
                f"joints are {list(joint_names)}"
            )
        for name, err in [("torque_factor_error", self.torque_factor_error)] + [
            (f"torque_factor_error_per_joint.{j}", e)
            for j, e in self.torque_factor_error_per_joint.items()
        ]:
            if not np.isfinite(err) or err <= -1.0:
                raise ValueError(f"plant.actuator.{name} must be finite and > -1, got {err}")

    def factor_errors(self, joint_names) -> np.ndarray:
        return np.array(
            [self.torque_factor_error_per_joint.get(j, self.torque_factor_error) for j in joint_names]
        )


def torque_to_current(tau_cmd, torque_per_amp_nm, current_limit_a):
    """Current command (A) for a torque command (N m) with the nominal factors, saturated."""
    return np.clip(np.asarray(tau_cmd) / torque_per_amp_nm, -current_limit_a, current_limit_a)


def current_to_torque(current_a, torque_per_amp_nm):
    """Joint torque (N m) produced, or read back, for a motor current (A)."""
    return np.asarray(current_a) * torque_per_amp_nm


class ActuatorModel(LeafSystem):
    """Drives of the simulated robot.

    Input ``joint_torque`` (n, N m) or, with ``command="current"``, ``motor_current`` (n, A):
    what the controller (or the LCM bridge) commands. Non-finite entries are replaced by zero
    current (the drive switches that motor off), with a warning naming the time and the number
    of joints.

    Outputs ``applied_torque`` (n, N m, into the plant's actuation input) and
    ``motor_current`` (n, A, the current the drives report).
    """

    def __init__(
        self,
        joint_names,
        torque_per_amp_nm,
        effort_limit_nm,
        config: ActuatorConfig,
        *,
        command: str = "torque",
    ):
        super().__init__()
        config.validate(joint_names)
        n = len(joint_names)
        self._k_nom = np.asarray(torque_per_amp_nm, float)
        self._k_true = self._k_nom * (1.0 + config.factor_errors(joint_names))
        self._i_max = np.asarray(effort_limit_nm, float) / self._k_nom
        if command not in ("torque", "current"):
            raise ValueError(f"ActuatorModel: command must be 'torque' or 'current', got {command!r}")
        self._command_is_torque = command == "torque"
        self._input = self.DeclareVectorInputPort("joint_torque" if self._command_is_torque else "motor_current", n)
        ticket = {self._input.ticket()}
        self.DeclareVectorOutputPort(
            "applied_torque", n,
            lambda c, o: o.SetFromVector(current_to_torque(self._current(c), self._k_true)),
            prerequisites_of_calc=ticket,
        )
        self.DeclareVectorOutputPort(
            "motor_current", n, lambda c, o: o.SetFromVector(self._current(c)),
            prerequisites_of_calc=ticket,
        )

    @property
    def nominal_torque_per_amp_nm(self) -> np.ndarray:
        return self._k_nom.copy()

    @property
    def current_limit_a(self) -> np.ndarray:
        return self._i_max.copy()

    def _current(self, context) -> np.ndarray:
        u = np.array(self._input.Eval(context), float)
        bad = ~np.isfinite(u)
        if bad.any():
            _log.warning("ActuatorModel: non-finite command at t=%.3f s for %d joint(s); motor off",
                         context.get_time(), int(bad.sum()))
            u[bad] = 0.0
        if self._command_is_torque:
            return torque_to_current(u, self._k_nom, self._i_max)
        return np.clip(u, -self._i_max, self._i_max)
