"""A temporary joint-space hold controller, for plant checks only (not part of Fig. 2).

    tau = tau_ff + K_p (q_0 - q) - K_d qdot            (joint_pd_hold)
    tau = -tau_g,j(q) + tau_extra                       (gravity_hold, fixed-base robots)

``tau_ff`` is the static torque that holds the initial pose: for the humanoid, the joint rows of
``0 = tau_g + S^T tau + J_c^T F`` with the weight shared evenly by the two soles. The model is the
controller's own plant, never the simulator's.
"""

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import LeafSystem

from afc_drake.robot import models
from afc_drake.robot.description import RobotDescription, describe


def static_holding_torque(plant, context, robot: "str | RobotDescription") -> np.ndarray:
    """Torques (N m) of the robot's joints that hold the pose in ``context`` at rest.

    Fixed base (also a hung humanoid): ``-tau_g`` of the joints. Floating base on both soles: the
    joint rows of ``-(tau_g + J_c^T F)`` with each sole carrying half the weight as a vertical force.
    """
    robot = describe(robot)
    v_index = models.joint_velocity_indices(plant, robot.joint_names)
    tau_g = plant.CalcGravityGeneralizedForces(context)
    if robot.floating and plant.GetBodyByName(robot.base_body).is_floating_base_body():
        weight = plant.CalcTotalMass(context) * -plant.gravity_field().gravity_vector()[2]
        for frame_name in robot.sole_frames:
            frame = plant.GetFrameByName(frame_name)
            J = plant.CalcJacobianTranslationalVelocity(
                context, JacobianWrtVariable.kV, frame, np.zeros(3), plant.world_frame(), plant.world_frame()
            )
            tau_g = tau_g + J.T @ np.array([0.0, 0.0, weight / 2])
    return -tau_g[v_index]


class JointHoldController(LeafSystem):
    """Joint PD about ``q0`` plus a feed-forward, or gravity compensation plus a constant.

    Inputs ``joint_position`` (n, rad), ``joint_velocity`` (n, rad/s); output ``joint_torque``
    (n, N m). Stateless: sample its inputs at the controller rate upstream.
    """

    def __init__(self, plant, joint_names, *, q0_joints, kp, kd, tau_ff=None, gravity=False, tau_extra=None):
        super().__init__()
        n = len(joint_names)
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        self._q_index = models.joint_position_indices(plant, joint_names)
        self._v_index = models.joint_velocity_indices(plant, joint_names)
        self._q0 = np.asarray(q0_joints, float)
        self._kp, self._kd = float(kp), float(kd)
        self._tau_ff = np.zeros(n) if tau_ff is None else np.asarray(tau_ff, float)
        self._gravity = gravity
        self._tau_extra = np.zeros(n) if tau_extra is None else np.asarray(tau_extra, float)
        q = self.DeclareVectorInputPort("joint_position", n)
        v = self.DeclareVectorInputPort("joint_velocity", n)
        self.DeclareVectorOutputPort(
            "joint_torque", n, self._calc, prerequisites_of_calc={q.ticket(), v.ticket()}
        )

    def _calc(self, context, output):
        q = self.get_input_port(0).Eval(context)
        v = self.get_input_port(1).Eval(context)
        tau = self._tau_ff + self._kp * (self._q0 - q) - self._kd * v + self._tau_extra
        if self._gravity:
            q_full = self._plant.GetPositions(self._context)
            q_full[self._q_index] = q
            self._plant.SetPositions(self._context, q_full)
            tau = tau - self._plant.CalcGravityGeneralizedForces(self._context)[self._v_index]
        output.SetFromVector(tau)
