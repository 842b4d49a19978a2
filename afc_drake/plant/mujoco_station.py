"""The simulated robot on MuJoCo: the station of :mod:`afc_drake.plant.station` with MuJoCo's
physics in place of Drake's ``MultibodyPlant`` and LuGre friction.

:func:`make_mujoco_station` builds one ``Diagram`` with the ports of the Drake station (the LCM
robot runs either, ``afc-lcm-robot --engine``)::

    motor_current --> ActuatorModel --> MujocoPlant (MuJoCo, 1 step per plant step) --> encoders + IMU --> measurements

The drives (`afc_drake.plant.drives.ActuatorModel`: current limits, the true torque factors), the
sensors' noise (`afc_drake.plant.sensors.SensorNoise`: the same seeds and streams, so the same
noise as the Drake station's) and the accelerometer's mean over a tick are the Drake station's
blocks; only the mechanics are MuJoCo's (`afc_drake.plant.mujoco_model`: free base, sole boxes on
a ground plane, MuJoCo's joint friction, armature, IMU site). Ground truth leaves on the same
``ground_truth_`` ports, the state in Drake's layout (``ground_truth_state``: the Drake model of
the same description, ``Station.plant``, computes the CoM and the soles of it), plus
``sole_contact_forces``, which the Drake station's loggers compute from its contact results.
Not modelled: LuGre (stiction, Stribeck, bristles; MuJoCo's Coulomb and viscous friction
instead), Drake's contact (MuJoCo's soft constraints instead) and the friction's
``bristle_deflection`` (no port).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from afc_drake.plant.config import PlantConfig
from afc_drake.plant.drives import ActuatorModel
from afc_drake.plant.mujoco_model import (
    MujocoRobot,
    build_mujoco_robot,
    drake_state,
    settle,
    sole_forces,
)
from afc_drake.plant.station import Station, add_encoders, add_imu_noise, initial_positions
from afc_drake.robot import models
from afc_drake.robot.description import describe

_FRICTION_DOF = mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF


@dataclass
class MujocoStation(Station):
    """A :class:`~afc_drake.plant.station.Station` whose ``plant`` is the Drake model of the
    robot (kinematics of the logged state only: ``metrics``, ``write_log``) and whose mechanics
    are ``mujoco``'s; ``lugre`` and ``scene_graph`` are None."""

    mujoco: MujocoRobot = None
    #: The `MujocoPlant` block of ``diagram``.
    mujoco_plant: "MujocoPlant" = None
    #: What `afc_drake.plant.mujoco_model.settle` did to the start pose.
    settling: dict = None

    def mujoco_state(self, context) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo's ``(qpos, qvel)`` in ``context`` (of ``diagram``)."""
        return self.mujoco_plant.mujoco_state(self.mujoco_plant.GetMyContextFromRoot(context))


class MujocoPlant(LeafSystem):
    """MuJoCo's simulation of ``robot`` as a discrete system: one ``mj_step`` per ``time_step``.

    Input ``joint_torque`` (n, N m): the drives' torque on each controlled joint (description
    order), held over the step (MuJoCo's ``qfrc_applied``). The push disturbances of
    ``pushes`` (`afc_drake.plant.config.PushConfig`, world force at the base body's origin) and
    the friction change (``friction_change``: frictionloss and damping times its scale from its
    time on) act as in the Drake station.

    The discrete update at ``t_n`` takes the state ``x_n`` to ``x_{n+1}`` with the torque of
    ``t_n``: MuJoCo's ``mj_step2`` (forces, constraints, integration) on the positions and
    velocities its ``mj_step1`` computed at ``x_n``, then ``mj_step1`` at ``x_{n+1}`` for the
    gyro there. Outputs, functions of the discrete state:

    - ``ground_truth_state`` (nq + nv): ``[q; v]`` in Drake's layout (`drake_state`);
    - ``imu_angular_velocity`` (3, rad/s, IMU frame): MuJoCo's gyro at the state;
    - ``imu_linear_acceleration`` (3, m/s^2, IMU frame): MuJoCo's accelerometer, specific force
      ``a - g``, of the step that ended at the state (the acceleration that took the previous
      state here, as Drake's discrete plant reports its accelerations);
    - ``sole_contact_forces`` (7): the contact force on each sole (world, N; left, right) and the
      number of sole contacts, of that step;
    - ``friction_torque`` (n, N m): the joints' friction of that step (frictionloss constraint
      force and viscous damping), as the torque opposing the motion (the generalized force is
      its negative, as for ``LuGreJointFriction``).

    Discrete state: ``[qpos; qvel; qacc_warmstart; gyro; accelerometer; sole forces; friction]``;
    initially ``qpos`` at rest, and the accelerometer and sole forces of ``at_rest`` (what
    `afc_drake.plant.mujoco_model.settle` measured standing still, zeros without)
    (MuJoCo's warm start included, so that a step depends on the context alone). An ``MjData``
    is kept as a cache of the last step; a context whose state differs from it is loaded into
    it first.
    """

    def __init__(self, robot: MujocoRobot, qpos, *, at_rest: dict, pushes=(), friction_change=None):
        super().__init__()
        self._robot = robot
        self._model = robot.model
        self._data = mujoco.MjData(self._model)
        self._cached = False
        m = self._model
        n = len(robot.joint_names)
        self._sizes = (m.nq, m.nv, m.nv, 3, 3, 7, n)
        self._offsets = np.cumsum((0,) + self._sizes)
        self._pushes = [(p.start_s, p.start_s + p.duration_s, np.asarray(p.impulse_ns) / p.duration_s) for p in pushes]
        self._change = friction_change
        self._scale = 1.0
        initial = np.zeros(self._offsets[-1])
        initial[:m.nq] = qpos
        # The sampled outputs before the first step: the robot at rest where it settled.
        initial[self._offsets[4]:self._offsets[5]] = at_rest.get("accelerometer_at_rest_mps2", np.zeros(3))
        initial[self._offsets[5]:self._offsets[6]] = at_rest.get("sole_forces_at_rest_n", np.zeros(7))
        self._state = self.DeclareDiscreteState(initial)
        self._torque = self.DeclareVectorInputPort("joint_torque", n)
        self.DeclarePeriodicDiscreteUpdateEvent(m.opt.timestep, 0.0, self._step)
        ticket = {self.discrete_state_ticket(self._state)}
        nx = 2 * n + (13 if robot.floating else 0)
        self.DeclareVectorOutputPort("ground_truth_state", nx, self._calc_state, prerequisites_of_calc=ticket)
        for name, k in (("imu_angular_velocity", 3), ("imu_linear_acceleration", 4), ("sole_contact_forces", 5),
                        ("friction_torque", 6)):
            self.DeclareVectorOutputPort(
                name, self._sizes[k],
                lambda c, o, k=k: o.SetFromVector(self._part(c, k)), prerequisites_of_calc=ticket)

    def _part(self, context, k: int) -> np.ndarray:
        return context.get_discrete_state(self._state).value()[self._offsets[k]:self._offsets[k + 1]]

    def mujoco_state(self, context) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo's ``(qpos, qvel)`` in this block's ``context``."""
        return self._part(context, 0).copy(), self._part(context, 1).copy()

    def _calc_state(self, context, output) -> None:
        output.SetFromVector(drake_state(self._robot, self._part(context, 0), self._part(context, 1)))

    def push_force(self, time_s: float) -> np.ndarray:
        f = np.zeros(3)
        for start, end, force in self._pushes:
            if start <= time_s < end:
                f += force
        return f

    def _set_friction_scale(self, time_s: float) -> None:
        scale = self._change.scale if self._change is not None and time_s >= self._change.time_s else 1.0
        if scale != self._scale:
            dofs = self._robot.dof_index
            self._model.dof_frictionloss[dofs] = scale * self._robot.frictionloss_nm
            self._model.dof_damping[dofs] = scale * self._robot.damping_nms_per_rad
            self._scale = scale

    def _load(self, context) -> None:
        m, d = self._model, self._data
        qpos, qvel, warm = (self._part(context, k) for k in range(3))
        if self._cached and np.array_equal(d.qpos, qpos) and np.array_equal(d.qvel, qvel) \
                and np.array_equal(d.qacc_warmstart, warm):
            return
        d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = qpos, qvel, warm
        mujoco.mj_step1(m, d)

    def _friction(self) -> np.ndarray:
        d, dofs = self._data, self._robot.dof_index
        loss = np.zeros(self._model.nv)
        rows = d.efc_type[:d.nefc] == _FRICTION_DOF  # one row per dof with frictionloss
        loss[d.efc_id[:d.nefc][rows]] = d.efc_force[:d.nefc][rows]
        return -(d.qfrc_damper[dofs] + loss[dofs])

    def _step(self, context, discrete_state) -> None:
        m, d, robot = self._model, self._data, self._robot
        self._load(context)
        t = context.get_time()
        self._set_friction_scale(t)
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[robot.dof_index] = self._torque.Eval(context)
        if self._pushes:
            force = self.push_force(t)
            if force.any():
                mujoco.mj_applyFT(m, d, force, np.zeros(3), d.xpos[robot.base_body], robot.base_body, d.qfrc_applied)
        mujoco.mj_step2(m, d)
        accel = d.sensordata[robot.accelerometer] if robot.accelerometer is not None else np.zeros(3)
        forces, friction = sole_forces(m, d, robot.sole_geoms), self._friction()
        mujoco.mj_step1(m, d)
        self._cached = True
        gyro = d.sensordata[robot.gyro] if robot.gyro is not None else np.zeros(3)
        discrete_state.set_value(self._state, np.concatenate(
            [d.qpos, d.qvel, d.qacc_warmstart, gyro, accel, forces, friction]))


def make_mujoco_station(config: PlantConfig, *, random_seed: int = 0, tick_period_s: float = 0.005,
                        command: str = "torque") -> MujocoStation:
    """The MuJoCo robot of ``config`` (a scenario's ``plant:``; see the module docstring), with
    the ports of `afc_drake.plant.station.make_simulated_station` (same arguments), started from
    the description's standing pose (``plant.initial``) settled on the ground
    (`afc_drake.plant.mujoco_model.settle`)."""
    p = config
    d = describe(p.robot)
    kinematics = MultibodyPlant(0.0)
    robot = models.add_robot(kinematics, d, hung=p.hung)
    kinematics.Finalize()
    models.check_joint_order(kinematics, d)
    joints = robot.joint_names
    mj = build_mujoco_robot(p, kinematics)
    qpos, settling = settle(mj, initial_positions(kinematics, p, joints))

    builder = DiagramBuilder()
    k_nom = d.torque_per_amp_nm()
    effort = models.effort_limits(kinematics, joints)
    actuator = builder.AddNamedSystem("actuator", ActuatorModel(joints, k_nom, effort, p.actuator, command=command))
    plant = builder.AddNamedSystem("mujoco_plant", MujocoPlant(
        mj, qpos, at_rest=settling, pushes=p.pushes,
        friction_change=p.friction_change))
    builder.Connect(actuator.GetOutputPort("applied_torque"), plant.GetInputPort("joint_torque"))
    builder.ExportInput(actuator.get_input_port(0), actuator.get_input_port(0).get_name())

    state = plant.GetOutputPort("ground_truth_state")
    sensors = add_encoders(builder, state, kinematics, joints, p, random_seed)
    if d.floating:
        sensors.update(add_imu_noise(builder, {name: plant.GetOutputPort(name) for name in
                                               ("imu_angular_velocity", "imu_linear_acceleration")},
                                     p, random_seed, tick_period_s))

    builder.ExportOutput(actuator.GetOutputPort("motor_current"), "motor_current")
    builder.ExportOutput(state, "ground_truth_state")
    builder.ExportOutput(plant.GetOutputPort("friction_torque"), "ground_truth_friction_torque")
    builder.ExportOutput(actuator.GetOutputPort("applied_torque"), "ground_truth_applied_torque")
    if d.floating:
        builder.ExportOutput(plant.GetOutputPort("sole_contact_forces"), "sole_contact_forces")
    diagram = builder.Build()
    diagram.set_name("mujoco_station")
    return MujocoStation(diagram=diagram, plant=kinematics, scene_graph=None, robot=robot, joint_names=joints,
                         lugre=None, actuator=actuator, torque_per_amp_nm=k_nom, effort_limit_nm=effort,
                         sensors=sensors, mujoco=mj, mujoco_plant=plant, settling=settling)
