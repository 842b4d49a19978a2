"""The 3-DoF arm study of Sec. IV-A (Fig. 4): task-space control of the end effector, Eq. (17).

Three blocks, composed by :func:`build_arm_controller` into the arm's controller diagram::

    joint_position, joint_velocity --ZOH--> ArmTaskSpaceController --task_torque--> (+) --> joint_torque
                                                 ^          |                         ^
    SineTaskReference --ee_reference-------------+          +--sliding_variable--> AdaptiveLuGreCompensator
                                                                                    (compensation_torque)

- :class:`SineTaskReference`: the end-effector reference, the initial position with ``z`` moving
  along a sine that starts at rest (:func:`sine_z_reference`).
- :class:`ArmTaskSpaceController`: Eq. (17) without its friction term,
  ``tau^task = M qddot^r + h``, ``qddot^r = J^{-1}(xddot^d - Jdot qdot + K_P (x^d - x)
  + K_D (xdot^d - J qdot))``, and the joint-space sliding variable of Eq. (13)/(17),
  ``s = J^{-1}((xdot - xdot^d) + K_D^{-1} K_P (x - x^d))`` (actual minus desired, rad/s)
  (:func:`task_space_torque`, :func:`task_sliding_variable`).
- the compensator of ``afc_drake.friction.compensator`` adds Eq. (17)'s friction term ``tau^c``.

The controller reads encoders only (``joint_position``, ``joint_velocity``): a fixed-base arm
needs no state estimator. Its model is its own ``MultibodyPlant`` (rotor inertias included, as in
the URDF), never the simulator's. The ``oracle`` mode additionally reads the plant's
``ground_truth_friction_torque`` (comparison only).
"""

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from afc_drake.robot import models
from afc_drake.yaml_schema import check_numbers

#: Layout of the 9-vector ``ee_reference``: position, velocity, acceleration (world, m, m/s, m/s^2).
REFERENCE_SIZE = 9


@dataclass
class ArmTaskConfig:
    """The arm's task (``controller.arm``): the z sine of Fig. 4 and the task-space PD of Eq. (17)."""

    #: Amplitude A of the z sine, m: z^d = z_0 + A (1 - cos(2 pi (t - start_s) / period_s)).
    z_amplitude_m: float = 0.05
    #: Period T of the z sine, s (also the window of the per-period RMSE).
    period_s: float = 2.0
    #: Time the end effector is held at its initial position before the sine starts, s.
    start_s: float = 0.0
    #: Task-space stiffness K_P of Eq. (17) (an acceleration gain, 1/s^2), all three axes.
    k_p_per_s2: float = 400.0
    #: Task-space damping K_D of Eq. (17), 1/s, all three axes.
    k_d_per_s: float = 40.0

    def validate(self, *, where: str = "controller.arm") -> None:
        """Raises ValueError naming the offending field (prefixed by ``where``)."""
        check_numbers(self, where, positive=("period_s", "k_p_per_s2", "k_d_per_s"),
                      non_negative=("z_amplitude_m", "start_s"))


# ---------------------------------------------------------------------------------------------
# Pure math.
# ---------------------------------------------------------------------------------------------


def sine_z_reference(t: float, x0: np.ndarray, config: ArmTaskConfig) -> np.ndarray:
    """End-effector reference ``[x^d (3); xdot^d (3); xddot^d (3)]`` at time ``t`` (Fig. 4).

    x and y stay at the initial position ``x0``; z follows a sine that starts at rest at ``z_0``:
    ``z^d = z_0 + A (1 - cos(w (t - t_s)))``, ``w = 2 pi / T``, for ``t >= t_s``, else ``z_0``.
    Starting at zero velocity avoids a velocity step that would not be friction's doing.
    """
    ref = np.zeros(REFERENCE_SIZE)
    ref[0:3] = x0
    local = t - config.start_s
    if local <= 0.0:
        return ref
    w = 2.0 * np.pi / config.period_s
    a = config.z_amplitude_m
    ref[2] += a * (1.0 - np.cos(w * local))
    ref[5] = a * w * np.sin(w * local)
    ref[8] = a * w**2 * np.cos(w * local)
    return ref


def task_space_torque(
    M: np.ndarray,
    h: np.ndarray,
    J: np.ndarray,
    Jdot_qdot: np.ndarray,
    x: np.ndarray,
    qdot: np.ndarray,
    reference: np.ndarray,
    *,
    k_p: float,
    k_d: float,
) -> np.ndarray:
    """Eq. (17) without its friction term: ``tau^task = M qddot^r + h``,

    ``qddot^r = J^{-1} (xddot^d - Jdot qdot + K_P (x^d - x) + K_D (xdot^d - J qdot))``.
    ``h = C(q, qdot) qdot - tau_g(q)``; ``J`` is square (3 joints, 3-D position).
    """
    x_d, xdot_d, xddot_d = reference[0:3], reference[3:6], reference[6:9]
    xddot_r = xddot_d - Jdot_qdot + k_p * (x_d - x) + k_d * (xdot_d - J @ qdot)
    qddot_r = np.linalg.solve(J, xddot_r)
    return M @ qddot_r + h


def task_sliding_variable(
    J: np.ndarray, x: np.ndarray, qdot: np.ndarray, reference: np.ndarray, *, k_p: float, k_d: float
) -> np.ndarray:
    """Joint-space sliding variable of Eq. (13)/(17), rad/s, actual minus desired:

    ``s = J^{-1} ((xdot - xdot^d) + K_D^{-1} K_P (x - x^d))``, ``xdot = J qdot``.
    ``s = 0`` is the closed loop's error dynamics ``edot + (K_P / K_D) e = 0``.
    """
    x_d, xdot_d = reference[0:3], reference[3:6]
    sigma = (J @ qdot - xdot_d) + (k_p / k_d) * (x - x_d)
    return np.linalg.solve(J, sigma)


def end_effector_kinematics(plant, plant_context, q: np.ndarray, qdot: np.ndarray, frame_name: str):
    """At ``(q, qdot)`` of the arm model: ``(x, J, Jdot qdot, M, h)`` of the origin of the
    end-effector frame ``frame_name`` (the description's ``end_effector_frame``).

    ``x`` world position (m), ``J`` its translational Jacobian wrt ``qdot`` (3 x 3), ``Jdot qdot``
    (m/s^2), ``M`` the mass matrix (rotor inertias included), ``h = C qdot - tau_g``.
    """
    plant.SetPositions(plant_context, q)
    plant.SetVelocities(plant_context, qdot)
    frame = plant.GetFrameByName(frame_name)
    world = plant.world_frame()
    kv = JacobianWrtVariable.kV
    origin = np.zeros(3)
    x = plant.CalcPointsPositions(plant_context, frame, origin, world).ravel()
    J = plant.CalcJacobianTranslationalVelocity(plant_context, kv, frame, origin, world, world)
    Jdot_qdot = plant.CalcBiasTranslationalAcceleration(plant_context, kv, frame, origin, world, world).ravel()
    M = plant.CalcMassMatrix(plant_context)
    h = plant.CalcBiasTerm(plant_context) - plant.CalcGravityGeneralizedForces(plant_context)
    return x, J, Jdot_qdot, M, h


# ---------------------------------------------------------------------------------------------
# The systems.
# ---------------------------------------------------------------------------------------------


class SineTaskReference(LeafSystem):
    """The reference block of the arm study: :func:`sine_z_reference` about ``initial_position_m``.

    Output ports (time only, no inputs):
      - ``ee_reference`` (9): ``[x^d; xdot^d; xddot^d]``, world, m, m/s, m/s^2.
      - ``ee_position_desired`` (3): ``x^d``, m.
    """

    def __init__(self, initial_position_m, config: ArmTaskConfig):
        super().__init__()
        config.validate()
        self._x0 = np.asarray(initial_position_m, dtype=float).copy()
        if self._x0.shape != (3,):
            raise ValueError(f"initial_position_m must have 3 elements, got shape {self._x0.shape}")
        self._config = config
        time = {self.time_ticket()}
        self.DeclareVectorOutputPort("ee_reference", REFERENCE_SIZE, self._calc_reference, prerequisites_of_calc=time)
        self.DeclareVectorOutputPort("ee_position_desired", 3, self._calc_position, prerequisites_of_calc=time)

    def _calc_reference(self, context, output: BasicVector) -> None:
        output.SetFromVector(sine_z_reference(context.get_time(), self._x0, self._config))

    def _calc_position(self, context, output: BasicVector) -> None:
        output.SetFromVector(sine_z_reference(context.get_time(), self._x0, self._config)[0:3])


class ArmTaskSpaceController(LeafSystem):
    """Eq. (17) task-space control of the arm's end-effector position, friction term excluded.

    Input ports:
      - ``joint_position`` (3, rad), ``joint_velocity`` (3, rad/s): the encoders.
      - ``ee_reference`` (9): ``[x^d; xdot^d; xddot^d]`` (world; m, m/s, m/s^2).
    Output ports:
      - ``task_torque`` (3, N m): ``M qddot^r + h`` (:func:`task_space_torque`).
      - ``sliding_variable`` (3, rad/s): ``s`` of Eq. (13)/(17) (:func:`task_sliding_variable`).
      - ``ee_position`` (3, m): the end-effector position from the measured joint angles.

    Stateless: sample its inputs at the controller rate upstream. The model's kinematics and
    dynamics are evaluated once per input change into a cache entry shared by the outputs.
    """

    def __init__(self, plant, joint_names, config: ArmTaskConfig, *, end_effector_frame: str):
        super().__init__()
        self._frame_name = end_effector_frame
        config.validate()
        n = len(joint_names)
        if n != 3:
            raise ValueError(f"the task-space arm controller needs 3 joints (3-D position), got {n}")
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        self._q_index = models.joint_position_indices(plant, joint_names)
        self._v_index = models.joint_velocity_indices(plant, joint_names)
        self._k_p = config.k_p_per_s2
        self._k_d = config.k_d_per_s
        self._q_port = self.DeclareVectorInputPort("joint_position", n)
        self._v_port = self.DeclareVectorInputPort("joint_velocity", n)
        self._ref_port = self.DeclareVectorInputPort("ee_reference", REFERENCE_SIZE)
        # [task_torque (3); sliding_variable (3); ee_position (3)]
        self._cache = self.DeclareCacheEntry(
            "task_space_terms",
            ValueProducer(allocate=AbstractValue.Make(BasicVector(3 * n)).Clone, calc=self._calc_terms),
            prerequisites_of_calc={
                self.input_port_ticket(self._q_port.get_index()),
                self.input_port_ticket(self._v_port.get_index()),
                self.input_port_ticket(self._ref_port.get_index()),
            },
        )
        for i, name in enumerate(("task_torque", "sliding_variable", "ee_position")):
            self.DeclareVectorOutputPort(
                name,
                n,
                lambda context, output, i=i: output.SetFromVector(
                    self._cache.Eval(context).value()[3 * i : 3 * i + 3]
                ),
                prerequisites_of_calc={self._cache.ticket()},
            )

    def _calc_terms(self, context, cache_value) -> None:
        q = np.array(self._plant.GetPositions(self._plant_context))
        v = np.array(self._plant.GetVelocities(self._plant_context))
        q[self._q_index] = self._q_port.Eval(context)
        v[self._v_index] = self._v_port.Eval(context)
        ref = self._ref_port.Eval(context)
        x, J, Jdot_v, M, h = end_effector_kinematics(self._plant, self._plant_context, q, v, self._frame_name)
        J = J[:, self._v_index]
        M, h = M[np.ix_(self._v_index, self._v_index)], h[self._v_index]
        qdot = v[self._v_index]
        tau = task_space_torque(M, h, J, Jdot_v, x, qdot, ref, k_p=self._k_p, k_d=self._k_d)
        s = task_sliding_variable(J, x, qdot, ref, k_p=self._k_p, k_d=self._k_d)
        cache_value.get_mutable_value().SetFromVector(np.concatenate([tau, s, x]))
