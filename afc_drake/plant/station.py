"""The friction-affected plant of Fig. 2: the "real robot" of every simulation.

:func:`make_simulated_station` builds one ``Diagram``:

    joint_torque --> ActuatorModel --> MultibodyPlant (discrete, SAP) --> encoders + IMU --> measurements
                                          ^                |
                     LuGreJointFriction --+-- joint qdot <-+

It takes the controller's ``joint_torque`` (or ``motor_current`` for the LCM robot) and exports
**measurements only**: ``joint_position``, ``joint_velocity``, ``motor_current`` and, for the
humanoid, ``imu_angular_velocity``, ``imu_linear_acceleration``. Ground truth leaves on ports whose
names start with ``ground_truth_``; they are for logging, metrics and the ``oracle`` comparison,
and a controller reaches them only through the ``controller.state_source: ground_truth`` switch.
The LCM hardware station exports the same measurement port names.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import AddContactMaterial, Box, HalfSpace, ProximityProperties
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    ExternallyAppliedSpatialForce,
    MultibodyPlantConfig,
)
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import MatrixGain
from pydrake.systems.sensors import Accelerometer, Gyroscope

from afc_drake.numerics.constants import GRAVITY_MPS2
from afc_drake.plant.config import PlantConfig, PushConfig, joint_friction
from afc_drake.plant.drives import ActuatorModel
from afc_drake.plant.lugre import LuGreJointFriction
from afc_drake.plant.sensors import SampleMean, SensorNoise
from afc_drake.robot import models
from afc_drake.robot.description import describe

# Noise streams: one per sensor, so that changing one sensor's noise leaves the others alone.
_STREAM_ENCODER_Q, _STREAM_ENCODER_V, _STREAM_GYRO, _STREAM_ACCEL = 1, 2, 3, 4
#: The noise stream of each measurement port (a station of another engine draws the same noise).
NOISE_STREAMS = {"joint_position": _STREAM_ENCODER_Q, "joint_velocity": _STREAM_ENCODER_V,
                 "imu_angular_velocity": _STREAM_GYRO, "imu_linear_acceleration": _STREAM_ACCEL}


@dataclass
class Station:
    """The built station and what a caller needs to know about it."""

    diagram: object
    plant: object
    scene_graph: object
    robot: models.RobotInfo
    joint_names: tuple
    lugre: LuGreJointFriction
    actuator: ActuatorModel
    #: Nominal joint-side N m per A of each drive (what a robot's driver would use).
    torque_per_amp_nm: np.ndarray
    effort_limit_nm: np.ndarray
    #: Noise blocks, for tests that compare estimates with the true biases.
    sensors: dict


def add_ground(plant, *, mu: float = 1.0, stiffness_n_per_m: float = 1.0e7) -> None:
    """A flat ground half-space at z = 0 with contact properties for point contact and SAP."""
    props = ProximityProperties()
    AddContactMaterial(
        dissipation=20.0,
        point_stiffness=stiffness_n_per_m,
        friction=CoulombFriction(mu, mu),
        properties=props,
    )
    props.AddProperty("material", "relaxation_time", 0.002)
    plant.RegisterCollisionGeometry(
        plant.world_body(), RigidTransform(), HalfSpace(), "ground_collision", props
    )
    # Drawn as a 6 m x 6 m slab (visualizers cannot draw an infinite half space).
    plant.RegisterVisualGeometry(
        plant.world_body(), RigidTransform([0, 0, -0.005]), Box(6.0, 6.0, 0.01), "ground_visual",
        np.array([0.85, 0.85, 0.8, 1.0]),
    )


def joint_selector(plant, joint_names, *, velocities: bool) -> np.ndarray:
    """Matrix (n x (nq + nv)) picking joint positions or velocities out of the plant state."""
    nq = plant.num_positions()
    index = (
        models.joint_velocity_indices(plant, joint_names) + nq
        if velocities
        else models.joint_position_indices(plant, joint_names)
    )
    S = np.zeros((len(joint_names), nq + plant.num_velocities()))
    S[np.arange(len(joint_names)), index] = 1.0
    return S


def add_encoders(builder, state_port, plant, joint_names, config: PlantConfig, seed: int) -> dict:
    """The joint encoders of a station: ``joint_position`` / ``joint_velocity`` selected from the
    plant's ``state_port`` (``plant`` gives the layout) and noised at the plant step
    (``config.encoders``, `NOISE_STREAMS`); exports both and returns name -> `SensorNoise`."""
    sensors = {}
    for name, velocities, noise in (("joint_position", False, config.encoders.position),
                                    ("joint_velocity", True, config.encoders.velocity)):
        select = builder.AddNamedSystem(f"{name}_selector",
                                        MatrixGain(joint_selector(plant, joint_names, velocities=velocities)))
        sensor = builder.AddSystem(SensorNoise(len(joint_names), noise, seed=seed, stream=NOISE_STREAMS[name],
                                               period_s=config.time_step_s, name=f"{name}_encoder"))
        builder.Connect(state_port, select.get_input_port())
        builder.Connect(select.get_output_port(), sensor.get_input_port())
        builder.ExportOutput(sensor.get_output_port(), name)
        sensors[name] = sensor
    return sensors


def add_imu_noise(builder, readings: dict, config: PlantConfig, seed: int, tick_period_s: float) -> dict:
    """The IMU's noise of a station on ``readings`` (``imu_angular_velocity``,
    ``imu_linear_acceleration`` -> the ideal sensor's output port), sampled at ``config.imu.rate_hz``;
    with ``accelerometer_mean_over_tick`` the accelerometer is read as the mean of the tick's
    samples. Exports both and returns name -> `SensorNoise`."""
    sensors = {}
    imu_dt = 1.0 / config.imu.rate_hz
    noises = {"imu_angular_velocity": config.imu.gyro, "imu_linear_acceleration": config.imu.accelerometer}
    for name, source in readings.items():
        sensor = builder.AddSystem(SensorNoise(3, noises[name], seed=seed, stream=NOISE_STREAMS[name],
                                               period_s=imu_dt, name=name))
        builder.Connect(source, sensor.get_input_port())
        reading = sensor.get_output_port()
        if config.imu.accelerometer_mean_over_tick and name == "imu_linear_acceleration":
            mean = builder.AddSystem(SampleMean(3, imu_dt, tick_period_s, name=f"{name}_mean"))
            builder.Connect(reading, mean.get_input_port())
            reading = mean.get_output_port()
        builder.ExportOutput(reading, name)
        sensors[name] = sensor
    return sensors


def initial_positions(plant, config: PlantConfig, joint_names) -> np.ndarray:
    """Generalized positions of the initial pose ``config.initial`` (``config``: ``plant:``)."""
    context = plant.CreateDefaultContext()
    init = config.initial
    robot = describe(config.robot)
    standing = robot.floating and not config.hung
    if standing:
        q = models.standing_positions(
            plant, context, robot, hip_pitch_rad=init.hip_pitch_rad, knee_rad=init.knee_rad
        )
    elif config.hung:  # hanging: every joint mid-range, where the excitation is centred
        q = plant.GetDefaultPositions().copy()
        for name in joint_names:
            joint = plant.GetJointByName(name)
            q[joint.position_start()] = 0.5 * (joint.position_lower_limits()[0] + joint.position_upper_limits()[0])
    else:
        q = plant.GetDefaultPositions().copy()
    for name, value in init.joint_positions_rad.items():
        q[plant.GetJointByName(name).position_start()] = value
    if standing and init.joint_positions_rad:
        # Re-level: keep the soles on the ground after the overrides.
        plant.SetPositions(context, q)
        soles = [plant.GetFrameByName(f).CalcPoseInWorld(context).translation() for f in robot.sole_frames]
        q[4:7] -= [0.0, 0.0, min(s[2] for s in soles)]
    return q


class PushDisturbance(LeafSystem):
    """Constant world-frame forces on the pelvis during the scenario's push windows."""

    def __init__(self, plant, base_body: str, pushes: list[PushConfig]):
        super().__init__()
        self._body_index = plant.GetBodyByName(base_body).index()
        self._pushes = [(p.start_s, p.start_s + p.duration_s, np.asarray(p.impulse_ns) / p.duration_s) for p in pushes]
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc,
            prerequisites_of_calc={self.time_ticket()},
        )

    def force_at(self, time_s: float) -> np.ndarray:
        f = np.zeros(3)
        for start, end, force in self._pushes:
            if start <= time_s < end:
                f += force
        return f

    def _calc(self, context, output):
        push = ExternallyAppliedSpatialForce()
        push.body_index = self._body_index
        push.p_BoBq_B = np.zeros(3)
        push.F_Bq_W = SpatialForce(np.zeros(3), self.force_at(context.get_time()))
        output.set_value([push])


#: Contact force arrows in Meshcat: 1 m of arrow per this many newtons (Drake's default, 10 N/m,
#: draws a standing humanoid's ~100 N per sole corner as 10 m arrows through the robot).
CONTACT_ARROW_N_PER_M = 1000.0


def add_visualization(builder, plant, meshcat) -> None:
    """The robot (illustration geometry) and its contact forces in ``meshcat``."""
    from pydrake.multibody.meshcat import ContactVisualizer, ContactVisualizerParams  # noqa: PLC0415
    from pydrake.visualization import ApplyVisualizationConfig, VisualizationConfig  # noqa: PLC0415

    ApplyVisualizationConfig(
        VisualizationConfig(publish_proximity=False, publish_inertia=False, publish_contacts=False),
        builder, meshcat=meshcat,
    )
    ContactVisualizer.AddToBuilder(
        builder, plant, meshcat,
        ContactVisualizerParams(newtons_per_meter=CONTACT_ARROW_N_PER_M, newton_meters_per_meter=CONTACT_ARROW_N_PER_M / 10),
    )


def make_simulated_station(
    config: PlantConfig, *, random_seed: int = 0, tick_period_s: float = 0.005,
    command: str = "torque", meshcat=None,
) -> Station:
    """Builds the friction-affected plant of ``config`` (a scenario's ``plant:``; see the module
    docstring).

    ``random_seed`` seeds the sensors' noise; ``tick_period_s`` is the controller's period, s (the
    accelerometer's mean over a tick, ``imu.accelerometer_mean_over_tick``). ``command`` is
    "torque" (port ``joint_torque``, N m) or "current" (port ``motor_current``, A; the LCM robot).
    ``meshcat``: a ``Meshcat`` instance to draw the robot in, or None.
    """
    p = config
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=p.time_step_s, discrete_contact_approximation="sap"), builder
    )
    description = describe(p.robot)
    robot = models.add_robot(plant, description, hung=p.hung)
    if description.floating:
        add_ground(plant)
    plant.Finalize()
    joints = robot.joint_names
    models.check_joint_order(plant, description)
    plant.SetDefaultPositions(initial_positions(plant, p, joints))

    # Drives.
    k_nom = description.torque_per_amp_nm()
    effort = models.effort_limits(plant, joints)
    actuator = builder.AddNamedSystem("actuator", ActuatorModel(joints, k_nom, effort, p.actuator, command=command))
    builder.Connect(actuator.get_output_port(0), plant.get_actuation_input_port())
    builder.ExportInput(actuator.get_input_port(0), actuator.get_input_port(0).get_name())

    # LuGre friction: joint velocities in, minus the friction torque into the joint rows.
    state = plant.get_state_output_port()
    changes = [(p.friction_change.time_s, p.friction_change.scale)] if p.friction_change else []
    lugre = builder.AddNamedSystem(
        "lugre_friction", LuGreJointFriction(joint_friction(p, joints), p.time_step_s, scale_changes=changes)
    )
    qdot_true = builder.AddNamedSystem("friction_velocity_selector", MatrixGain(joint_selector(plant, joints, velocities=True)))
    builder.Connect(state, qdot_true.get_input_port())
    builder.Connect(qdot_true.get_output_port(), lugre.get_input_port())
    S_T = np.zeros((plant.num_velocities(), len(joints)))
    S_T[models.joint_velocity_indices(plant, joints), np.arange(len(joints))] = -1.0
    friction_force = builder.AddNamedSystem("friction_to_generalized_force", MatrixGain(S_T))
    builder.Connect(lugre.GetOutputPort("friction_torque"), friction_force.get_input_port())
    builder.Connect(friction_force.get_output_port(), plant.get_applied_generalized_force_input_port())

    if p.pushes:
        push = builder.AddNamedSystem("push_disturbance", PushDisturbance(plant, description.base_body, p.pushes))
        builder.Connect(push.get_output_port(), plant.get_applied_spatial_force_input_port())

    # Encoders.
    sensors = add_encoders(builder, state, plant, joints, p, random_seed)

    # IMU on the pelvis (humanoid only).
    if description.floating:
        imu_frame = plant.GetFrameByName(description.imu_frame)
        body = imu_frame.body()
        X_BS = imu_frame.GetFixedPoseInBodyFrame()
        gyro = builder.AddNamedSystem("gyroscope", Gyroscope(body, X_BS))
        accel = builder.AddNamedSystem("accelerometer", Accelerometer(body, X_BS, [0.0, 0.0, -GRAVITY_MPS2]))
        builder.Connect(plant.get_body_poses_output_port(), gyro.get_input_port(0))
        builder.Connect(plant.get_body_spatial_velocities_output_port(), gyro.get_input_port(1))
        builder.Connect(plant.get_body_poses_output_port(), accel.GetInputPort("body_poses"))
        builder.Connect(plant.get_body_spatial_velocities_output_port(), accel.GetInputPort("body_spatial_velocities"))
        builder.Connect(plant.get_body_spatial_accelerations_output_port(), accel.GetInputPort("body_spatial_accelerations"))
        sensors.update(add_imu_noise(builder, {"imu_angular_velocity": gyro.get_output_port(0),
                                               "imu_linear_acceleration": accel.get_output_port(0)},
                                     p, random_seed, tick_period_s))

    builder.ExportOutput(actuator.GetOutputPort("motor_current"), "motor_current")

    # Ground truth: logging, metrics and the oracle only.
    builder.ExportOutput(state, "ground_truth_state")
    builder.ExportOutput(lugre.GetOutputPort("friction_torque"), "ground_truth_friction_torque")
    builder.ExportOutput(lugre.GetOutputPort("bristle_deflection"), "ground_truth_bristle_deflection")
    builder.ExportOutput(actuator.GetOutputPort("applied_torque"), "ground_truth_applied_torque")
    builder.ExportOutput(plant.get_contact_results_output_port(), "ground_truth_contact_results")
    builder.ExportOutput(plant.get_body_poses_output_port(), "ground_truth_body_poses")

    if meshcat is not None:
        add_visualization(builder, plant, meshcat)

    diagram = builder.Build()
    diagram.set_name("simulated_station")
    return Station(
        diagram=diagram,
        plant=plant,
        scene_graph=scene_graph,
        robot=robot,
        joint_names=joints,
        lugre=lugre,
        actuator=actuator,
        torque_per_amp_nm=k_nom,
        effort_limit_nm=effort,
        sensors=sensors,
    )
