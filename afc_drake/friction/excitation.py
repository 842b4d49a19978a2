"""The online part of friction identification, Sec. IV-B, Eq. (18): the excitation controller.

The humanoid hangs (base welded). One joint at a time follows

    q_d(t) = q_c + a(t) sin(2 pi t / T),   a(t) growing linearly,                  Eq. (18)

under a model-based tracking law (the other joints held), `ExcitationController`, a LeafSystem
(``controller.kind: identification``). The offline fits of the run's log are in
:mod:`afc_drake.friction.identification`.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import LeafSystem

from afc_drake.robot import models


@dataclass
class ExcitationConfig:
    """The Eq. (18) excitation (``controller.kind: identification``)."""

    #: Joints to identify, one after the other (empty: every joint of the robot).
    joints: list[str] = field(default_factory=list)
    #: Time per joint (s); the scenario's duration must cover all joints.
    seconds_per_joint: float = 8.0
    #: Period T of the sine (s).
    period_s: float = 2.0
    #: Amplitude a(t), growing linearly from start to end over each joint's window (rad). The end
    #: amplitude is capped at 80 % of half the joint's range.
    amplitude_start_rad: float = 0.01
    amplitude_end_rad: float = 0.4
    #: Tracking gains of the model-based law (1/s^2, 1/s).
    kp_per_s2: float = 400.0
    kd_per_s: float = 40.0
    #: Samples with |qdot| below this are left out of the fits (rad/s): the sign is undefined there.
    min_speed_radps: float = 0.01
    #: Samples closer than this to a velocity reversal are left out (s): there the bristles are
    #: in pre-sliding (a spring, Eq. (8b)), not on the static map being fitted.
    reversal_exclusion_s: float = 0.05

    def validate(self, joint_names, where: str = "controller.excitation") -> None:
        unknown = sorted(set(self.joints) - set(joint_names))
        if unknown:
            raise ValueError(f"{where}.joints: unknown joint(s) {unknown}; joints are {list(joint_names)}")
        for name in ("seconds_per_joint", "period_s", "kp_per_s2", "kd_per_s", "amplitude_end_rad"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{where}.{name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.amplitude_start_rad <= self.amplitude_end_rad:
            raise ValueError(f"{where}.amplitude_start_rad must be in [0, amplitude_end_rad]")
        for name in ("min_speed_radps", "reversal_exclusion_s"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{where}.{name} must be >= 0, got {getattr(self, name)}")
        if not self.reversal_exclusion_s < self.period_s / 2:
            raise ValueError(f"{where}.reversal_exclusion_s must be below half the period ({self.period_s / 2} s): "
                             f"reversals come every half period, nothing would be left to fit")

    def joint_order(self, joint_names) -> list[str]:
        return list(self.joints) if self.joints else list(joint_names)


# --------------------------------------------------------------------------------------------
# Eq. (18) and the tracking law.


def excitation(t: float, centre: float, a0: float, a1: float, window_s: float, period_s: float):
    """q, qdot, qddot of Eq. (18) at time ``t`` into a joint's window."""
    w = 2 * np.pi / period_s
    a = a0 + (a1 - a0) * t / window_s
    da = (a1 - a0) / window_s
    s, c = np.sin(w * t), np.cos(w * t)
    return a * s, da * s + a * w * c, 2 * da * w * c - a * w * w * s


@dataclass(frozen=True)
class JointWindow:
    joint: str
    index: int  # in the robot's joint order
    start_s: float
    centre_rad: float
    amplitude_end_rad: float


def plan_windows(plant, joint_names, config: ExcitationConfig) -> list[JointWindow]:
    """One window per identified joint, centred in the joint's range, amplitude within it."""
    windows = []
    for k, name in enumerate(config.joint_order(joint_names)):
        joint = plant.GetJointByName(name)
        lo, hi = joint.position_lower_limits()[0], joint.position_upper_limits()[0]
        windows.append(
            JointWindow(name, list(joint_names).index(name), k * config.seconds_per_joint, 0.5 * (lo + hi),
                        min(config.amplitude_end_rad, 0.8 * 0.5 * (hi - lo)))
        )
    return windows


class ExcitationController(LeafSystem):
    """Model-based tracking of the Eq. (18) excitation, one joint at a time.

    ``tau = M (qddot_d + K_d (qdot_d - qdot) + K_p (q_d - q)) + C v - tau_g`` on the controller's
    own model of the hung robot. Inputs ``joint_position``, ``joint_velocity``; outputs
    ``joint_torque`` and ``joint_position_desired_rad`` (for the plots).
    """

    def __init__(self, plant, joint_names, config: ExcitationConfig):
        super().__init__()
        self._plant = plant
        self._scratch = plant.CreateDefaultContext()
        self._config = config
        self._windows = plan_windows(plant, joint_names, config)
        self._centres = np.array([
            0.5 * (plant.GetJointByName(j).position_lower_limits()[0] + plant.GetJointByName(j).position_upper_limits()[0])
            for j in joint_names
        ])
        self._q_index = models.joint_position_indices(plant, joint_names)
        self._v_index = models.joint_velocity_indices(plant, joint_names)
        n = len(joint_names)
        q = self.DeclareVectorInputPort("joint_position", n)
        v = self.DeclareVectorInputPort("joint_velocity", n)
        self.DeclareVectorOutputPort("joint_torque", n, self._calc_torque,
                                     prerequisites_of_calc={q.ticket(), v.ticket(), self.time_ticket()})
        self.DeclareVectorOutputPort("joint_position_desired_rad", n,
                                     lambda c, o: o.SetFromVector(self.desired(c.get_time())[0]),
                                     prerequisites_of_calc={self.time_ticket()})

    def desired(self, t: float):
        q, v, a = self._centres.copy(), np.zeros(len(self._centres)), np.zeros(len(self._centres))
        for w in self._windows:
            if w.start_s <= t < w.start_s + self._config.seconds_per_joint:
                qi, vi, ai = excitation(t - w.start_s, 0.0, self._config.amplitude_start_rad,
                                        w.amplitude_end_rad, self._config.seconds_per_joint, self._config.period_s)
                q[w.index] += qi
                v[w.index], a[w.index] = vi, ai
        return q, v, a

    def _calc_torque(self, context, output):
        q = self.get_input_port(0).Eval(context)
        v = self.get_input_port(1).Eval(context)
        q_d, v_d, a_d = self.desired(context.get_time())
        a = a_d + self._config.kd_per_s * (v_d - v) + self._config.kp_per_s2 * (q_d - q)
        tau = joint_inverse_dynamics(self._plant, self._scratch, self._q_index, self._v_index, q, v, a)
        output.SetFromVector(tau)


# --------------------------------------------------------------------------------------------
# The model's joint torque.


def joint_inverse_dynamics(plant, context, q_index, v_index, q_j, v_j, a_j) -> np.ndarray:
    """Joint rows of ``M qddot + C v - tau_g`` (N m) of the hung robot at one sample.

    ``context`` is a scratch context of ``plant``; ``q_index``, ``v_index`` place the joints."""
    q_full = plant.GetPositions(context)
    q_full[q_index] = q_j
    v_full = np.zeros(plant.num_velocities())
    v_full[v_index] = v_j
    a_full = np.zeros(plant.num_velocities())
    a_full[v_index] = a_j
    plant.SetPositions(context, q_full)
    plant.SetVelocities(context, v_full)
    tau = plant.CalcMassMatrix(context) @ a_full + plant.CalcBiasTerm(context) - plant.CalcGravityGeneralizedForces(context)
    return tau[v_index]
