"""The swing-foot task of the walking controller: a PD on the swinging sole's pose.

While a sole swings (its load share `TaskKinematics.in_contact` is 0) the TSID (Eq. (2b)) makes
it move with the spatial acceleration this block asks for, with no wrench on it
(`tsid.swing_sole_rows`). The request is a PD on the sole's pose about the planned trajectory
(`walking_reference.swing_foot_trajectory`), world frame, sole origin:

    a^d     = a_ref + K_p (p_ref - p_WS) + K_d (v_ref - v_WS)                      (S1)
    alpha^d = alpha_ref + K_R Log(R_ref R_WS^T) + K_w (w_ref - w_WS)                (S2)

with ``R_ref = R_z(yaw_ref)`` (the sole kept flat, turned to the planned heading), ``w_ref =
[0, 0, yaw rate]``, ``alpha_ref = [0, 0, yaw acceleration]``, and ``Log`` the rotation vector
(world). Soles in contact get zero: their rows of Eq. (2b) keep them fixed.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from afc_drake.control.com_kinematics import NUM_SOLES, TaskKinematics
from afc_drake.control.ekf import so3_log

#: Size of a swing-foot reference: position (3), velocity (3), acceleration (3) of the sole
#: origin (world, m, m/s, m/s^2), yaw, yaw rate, yaw acceleration (rad, rad/s, rad/s^2).
SWING_REFERENCE_SIZE = 12


@dataclass
class SwingFootConfig:
    """``walking.swing_foot``: the gains of (S1)/(S2)."""

    #: Position gain K_p, 1/s^2.
    kp_position_per_s2: float = 900.0
    #: Velocity gain K_d, 1/s.
    kd_velocity_per_s: float = 60.0
    #: Orientation gain K_R, 1/s^2.
    kp_orientation_per_s2: float = 900.0
    #: Angular-velocity gain K_w, 1/s.
    kd_angular_velocity_per_s: float = 60.0

    def validate(self, where: str = "walking.swing_foot") -> None:
        for name in ("kp_position_per_s2", "kd_velocity_per_s", "kp_orientation_per_s2", "kd_angular_velocity_per_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"{where}.{name} must be finite and >= 0, got {value}")


def yaw_rotation(yaw_rad: float) -> np.ndarray:
    """``R_z(yaw)``: a flat sole turned to ``yaw_rad``."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def swing_sole_acceleration(reference, p_WS, R_WS, twist_WS, config: SwingFootConfig) -> np.ndarray:
    """``[a^d; alpha^d]`` (6, world, sole origin) of (S1)/(S2) for one swinging sole.

    ``reference``: `SWING_REFERENCE_SIZE` (see there); ``p_WS``, ``R_WS``: the sole's pose;
    ``twist_WS``: its ``[v; w]`` (world).
    """
    reference = np.asarray(reference, dtype=float)
    p_ref, v_ref, a_ref = reference[0:3], reference[3:6], reference[6:9]
    yaw, yaw_rate, yaw_acc = reference[9], reference[10], reference[11]
    a = a_ref + config.kp_position_per_s2 * (p_ref - p_WS) + config.kd_velocity_per_s * (v_ref - twist_WS[0:3])
    rotation_error = so3_log(yaw_rotation(yaw) @ np.asarray(R_WS).T)
    w_ref = np.array([0.0, 0.0, yaw_rate])
    alpha = (np.array([0.0, 0.0, yaw_acc]) + config.kp_orientation_per_s2 * rotation_error
             + config.kd_angular_velocity_per_s * (w_ref - twist_WS[3:6]))
    return np.concatenate([a, alpha])


class SwingFootTask(LeafSystem):
    """Swing-foot task: the TSID's ``sole_task_acceleration`` from (S1)/(S2).

    Input ports:
        kinematics: abstract `TaskKinematics` (its `in_contact` says which sole swings).
        swing_foot_reference: `SWING_REFERENCE_SIZE`, the swinging sole's planned trajectory.
    Output ports:
        sole_task_acceleration: 12, ``[a^d; alpha^d]`` per sole (`WRENCH_ORDER` rows), zero for
            the soles in contact.
    """

    def __init__(self, config: SwingFootConfig | None = None):
        super().__init__()
        self._config = config if config is not None else SwingFootConfig()
        self._config.validate()
        self._kinematics = self.DeclareAbstractInputPort("kinematics", AbstractValue.Make(None))
        self._reference = self.DeclareVectorInputPort("swing_foot_reference", SWING_REFERENCE_SIZE)
        self.DeclareVectorOutputPort(
            "sole_task_acceleration", 6 * NUM_SOLES, self._calc,
            prerequisites_of_calc={self._kinematics.ticket(), self._reference.ticket()})

    def _calc(self, context, output: BasicVector) -> None:
        kin: TaskKinematics = self._kinematics.Eval(context)
        out = np.zeros(6 * NUM_SOLES)
        for k in range(NUM_SOLES):
            if kin.in_contact[k] <= 0.0:
                out[6 * k:6 * k + 6] = swing_sole_acceleration(
                    self._reference.Eval(context), kin.sole_positions_m[k], kin.sole_rotations[k],
                    kin.sole_twists[6 * k:6 * k + 6], self._config)
        output.SetFromVector(out)
