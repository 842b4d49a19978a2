"""The simulated robot's configuration (the scenario's ``plant:`` section): the plant takes this,
not the whole scenario."""

from dataclasses import dataclass, field
from typing import Optional

from afc_drake.plant.drives import ActuatorConfig
from afc_drake.plant.sensors import NoiseConfig
from afc_drake.robot.description import describe
from afc_drake.robot.friction import LuGreParams


@dataclass
class EncoderConfig:
    """Joint encoders: position and velocity measurement noise (rad, rad/s)."""

    position: NoiseConfig = field(default_factory=lambda: NoiseConfig(sigma=2e-5, quantum=1.2e-5))
    velocity: NoiseConfig = field(default_factory=lambda: NoiseConfig(sigma=2e-3))


@dataclass
class ImuConfig:
    """The pelvis IMU (gyroscope rad/s, accelerometer m/s^2, both in the IMU frame)."""

    rate_hz: float = 1000.0
    #: Each accelerometer reading is the mean of its samples since the controller's last tick
    #: (an IMU's decimation filter, or its delta-velocity over the tick), not its latest sample
    #: (`afc_drake.plant.sensors.SampleMean`). The latest sample aliases what is faster than the
    #: controller: a sole landing jolts the pelvis for a few ms, shorter than a tick, and the
    #: tick's latest sample taken for its acceleration biases the EKF's vertical velocity. The gyro
    #: stays the latest sample (its mean lags the controller's angular-velocity feedback by half a
    #: tick). Needs ``rate_hz`` a whole multiple of ``controller.rate_hz``.
    accelerometer_mean_over_tick: bool = False
    gyro: NoiseConfig = field(default_factory=lambda: NoiseConfig(sigma=2e-4, bias_sigma=5e-4))
    accelerometer: NoiseConfig = field(
        default_factory=lambda: NoiseConfig(sigma=1.7e-2, bias_sigma=0.05)
    )


@dataclass
class InitialConfig:
    """Initial pose. Humanoid: standing, feet flat, legs bent as given; arm: joint angles."""

    #: Empty: the robot's standing posture (its description's ``standing``).
    hip_pitch_rad: Optional[float] = None
    knee_rad: Optional[float] = None
    #: Joint angles by name, overriding the stance above (the arm uses only these).
    joint_positions_rad: dict[str, float] = field(default_factory=dict)


@dataclass
class FrictionChange:
    """At ``time_s`` every LuGre torque of the plant is multiplied by ``scale`` (heating, wear)."""

    time_s: float = 0.0
    scale: float = 2.0


@dataclass
class PushConfig:
    """A constant force on the pelvis for ``duration_s``, of total impulse ``impulse_ns`` (world)."""

    start_s: float = 1.0
    duration_s: float = 0.1
    impulse_ns: list[float] = field(default_factory=lambda: [0.0, 15.0, 0.0])


@dataclass
class PlantConfig:
    #: The robot: a shipped description (``reemc_c``: REEM-C-class, 12 leg joints; ``talos``:
    #: PAL's TALOS from example-robot-data; ``arm3dof``: the Sec. IV-A test arm) or the path of a
    #: robot.yaml (docs/adding_a_robot.md).
    robot: str = "reemc_c"
    #: The humanoid hangs with its pelvis welded to the world (friction identification).
    hung: bool = False
    time_step_s: float = 0.001
    #: Multiplies every friction torque of the plant: 0 = frictionless, 1 = nominal LuGre.
    friction_scale: float = 1.0
    #: Per-joint LuGre parameters replacing those of the robot description's drives.
    friction: dict[str, LuGreParams] = field(default_factory=dict)
    friction_change: Optional[FrictionChange] = None
    actuator: ActuatorConfig = field(default_factory=ActuatorConfig)
    encoders: EncoderConfig = field(default_factory=EncoderConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    initial: InitialConfig = field(default_factory=InitialConfig)
    pushes: list[PushConfig] = field(default_factory=list)


def joint_friction(config: PlantConfig, joint_names) -> list[LuGreParams]:
    """The plant's LuGre parameters per joint (drive table, overrides, friction_scale)."""
    drives = describe(config.robot).drives
    params = []
    for j in joint_names:
        p = config.friction.get(j, drives[j].friction)
        params.append(p.scaled(config.friction_scale))
    return params
