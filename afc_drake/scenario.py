"""The scenario: one typed dataclass tree that is the whole configuration of a run.

Loaded from ``diagrams/*.yaml`` with Drake's ``yaml_load_typed`` (unknown keys and wrong types
are errors that name the key), then YAML text from the command line is merged on top, as in
Drake's ``examples/hardware_sim``. :func:`validate` then checks the values (ranges, joint names,
mode names) and raises a :class:`ScenarioError` naming the offending key.
"""


import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import yaml
from pydrake.common.yaml import yaml_load_typed

from afc_drake.adaptation.model_adaptation import ModelAdaptationConfig, ModelErrorConfig
from afc_drake.arm.task_space import ArmTaskConfig
from afc_drake.balance.centroidal_config import CentroidalPdConfig
from afc_drake.balance.com_reference import ComReferenceConfig
from afc_drake.balance.tsid import TsidConfig
from afc_drake.estimation.ekf import EkfConfig
from afc_drake.estimation.momentum_observer import DisturbanceObserverConfig
from afc_drake.friction.compensator import CompensatorConfig
from afc_drake.friction.excitation import ExcitationConfig
from afc_drake.friction.modes import COMPENSATOR_MODES
from afc_drake.lcm.config import LcmConfig
from afc_drake.locomotion.recovery_steps import RecoveryStepConfig
from afc_drake.locomotion.walking_config import WalkingPlanConfig
from afc_drake.plant.config import PlantConfig
from afc_drake.plant.sensors import samples_per_output
from afc_drake.robot.description import DescriptionError, RobotDescription, describe
from afc_drake.yaml_schema import check_schema as _check_schema
from afc_drake.yaml_schema import first_non_finite


class ScenarioError(ValueError):
    """A scenario file or override is invalid; the message names the key."""


# ------------------------------------------------------------------------------------------
# The robot: its description (afc_drake.robot.description) names the model, joints, frames and drives.


def robot_description(scenario: "Scenario") -> RobotDescription:
    """The description of ``scenario.plant.robot`` (cached); ScenarioError if it cannot be loaded."""
    try:
        return describe(scenario.plant.robot)
    except DescriptionError as e:
        raise ScenarioError(str(e) if str(e).startswith("plant.robot") else f"plant.robot: {e}") from None


# ------------------------------------------------------------------------------------------
# The controller.


@dataclass
class JointPdConfig:
    """Temporary joint-space hold (plant checks only): tau = tau_ff + Kp (q0 - q) - Kd qdot."""

    kp_nm_per_rad: float = 600.0
    kd_nms_per_rad: float = 30.0


CONTROLLER_KINDS = ("joint_pd_hold", "gravity_hold", "arm_task_space", "balance", "identification")
STATE_SOURCES = ("ekf", "ground_truth")


@dataclass
class ControllerConfig:
    #: Which controller diagram faces the robot (see afc_drake.simulation).
    kind: str = "joint_pd_hold"
    #: The robot's interface rate; the controller's discrete blocks run at it.
    rate_hz: float = 200.0
    #: "ekf" (estimate from IMU and encoders) or "ground_truth" (tests and comparison only).
    state_source: str = "ekf"
    compensator: str = "none"
    joint_pd: JointPdConfig = field(default_factory=JointPdConfig)
    #: gravity_hold: constant torque added on top of gravity compensation, per joint (N m).
    extra_torque_nm: dict[str, float] = field(default_factory=dict)
    #: arm_task_space: the z sine and task-space PD of Sec. IV-A, Eq. (17).
    arm: ArmTaskConfig = field(default_factory=ArmTaskConfig)
    #: Gains, bounds and fixed feed-forward values of the friction compensator, Eq. (12)-(16).
    compensator_gains: CompensatorConfig = field(default_factory=CompensatorConfig)
    #: balance: centroidal PD gains, the contact-wrench distribution (``distribution``:
    #: ``pseudoinverse``, Eq. (7), or ``qp``) and contact limits, Eq. (6)/(7).
    centroidal: CentroidalPdConfig = field(default_factory=CentroidalPdConfig)
    #: balance: TSID damping and null-space acceleration, Eq. (2).
    tsid: TsidConfig = field(default_factory=TsidConfig)
    #: balance: estimate of the external wrench on the pelvis (generalized-momentum residual),
    #: fed to the distribution and the TSID (afc_drake.estimation.momentum_observer). Off by default.
    disturbance_observer: DisturbanceObserverConfig = field(default_factory=DisturbanceObserverConfig)
    #: balance: the CoM squat reference (Fig. 5a), relative to the sole midpoint.
    reference: ComReferenceConfig = field(default_factory=ComReferenceConfig)
    #: balance: walk instead (footsteps, DCM/CoM plan, swing-foot task; ``enabled: true``), see
    #: afc_drake.locomotion.walking_reference. Replaces ``reference``.
    walking: WalkingPlanConfig = field(default_factory=WalkingPlanConfig)
    #: balance with ``walking.enabled``: stand instead of walking the footstep plan, and step
    #: when a push moves the DCM out of the support polygon (afc_drake.locomotion.recovery_steps).
    recovery_steps: RecoveryStepConfig = field(default_factory=RecoveryStepConfig)
    #: balance with ``state_source: ekf``: the floating-base EKF. It runs at ``controller.rate_hz``;
    #: its white-noise densities are given for ``ekf.rate_hz`` and rescaled to the controller rate.
    ekf: EkfConfig = field(default_factory=EkfConfig)
    #: balance: relative error of every body mass of the controller's model (0.1 = 10 % heavier).
    mass_error: float = 0.0
    #: balance: the controller's model of the upper body (the floating-base body) wrong in a
    #: chosen way: its mass off by a fraction, its CoM moved (afc_drake.adaptation.model_adaptation).
    model_error: ModelErrorConfig = field(default_factory=ModelErrorConfig)
    #: balance: estimate the upper body, the torque factors and the friction online and use them
    #: (afc_drake.adaptation.model_adaptation). Off by default: the paper's controller.
    model_adaptation: ModelAdaptationConfig = field(default_factory=ModelAdaptationConfig)
    #: balance: a friction_fit.json of afc-identify; its fits seed the compensator (starting
    #: theta_c, and the fixed values of coulomb_viscous). Empty: the compensator_gains alone.
    friction_fit: str = ""
    #: identification: the Eq. (18) excitation of the hung humanoid, one joint at a time.
    excitation: ExcitationConfig = field(default_factory=ExcitationConfig)


@dataclass
class LoggingConfig:
    #: Sampling period of the logged signals (s).
    period_s: float = 0.005
    #: Also run the scenario with this compensator mode, for the "without compensation" curves of
    #: the plots (Fig. 5) and ``baseline_metrics.json``; empty: no baseline run.
    baseline_compensator: str = ""


@dataclass
class Scenario:
    name: str = "unnamed"
    #: Simulated time (s).
    duration: float = 5.0
    #: Seeds every noise stream of the run.
    random_seed: int = 0
    plant: PlantConfig = field(default_factory=PlantConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    logging: LoggingConfig = field(default_factory=LoggingConfig)
    #: The robot's LCM interface (afc-lcm-robot / afc-lcm-controller); None = simulation only.
    lcm: Optional[LcmConfig] = None


# ------------------------------------------------------------------------------------------
# Loading and validation.


def check_schema(data, schema, key: str = "") -> None:
    """Raises ScenarioError naming the full key of the first unknown key or mistyped value
    (`afc_drake.yaml_schema.check_schema`)."""
    _check_schema(data, schema, key, error=ScenarioError)


#: Keys that moved: old dotted key -> its new place. An old key is an error naming the new one.
MOVED_KEYS = {
    "controller.distribution": "controller.centroidal.distribution",
}


def check_moved_keys(data, source: str) -> None:
    """ScenarioError for a key of `MOVED_KEYS` in the YAML mapping ``data``, naming its new place."""
    for old, new in MOVED_KEYS.items():
        node = data
        *parents, leaf = old.split(".")
        for part in parents:
            node = node.get(part) if isinstance(node, dict) else None
        if isinstance(node, dict) and leaf in node:
            raise ScenarioError(f"{source}: {old} has moved to {new} (write {new}: {node[leaf]})")


def _load_yaml_over(scenario: Scenario, text: str, source: str) -> Scenario:
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ScenarioError(f"{source}: not valid YAML: {e}") from None
    if data is None:
        return scenario
    check_moved_keys(data, source)
    check_schema(data, Scenario)
    try:
        return yaml_load_typed(schema=Scenario, data=text, defaults=scenario)
    except Exception as e:  # not expected after check_schema; keep the message, not the trace
        raise ScenarioError(f"{source}: {e}") from None


def load_scenario(filename: "str | Path | None" = None, scenario_text: "str | list[str]" = "") -> Scenario:
    """Loads ``filename`` (if any), merges ``scenario_text`` on top, and validates.

    ``scenario_text`` is one YAML text or a list of them, merged in order (later ones win).
    """
    documents = []
    if filename is not None:
        path = Path(filename)
        if not path.is_file():
            raise ScenarioError(f"scenario file not found: {path}")
        text = path.read_text()
        if not yaml.safe_load(text):  # empty, or only comments: not a scenario, a mistake
            raise ScenarioError(f"{path}: the scenario file is empty (a scenario sets at least its "
                                "name, duration, plant and controller; see the shipped ones: afc-simulate --list)")
        documents.append((text, str(path)))
    for text in [scenario_text] if isinstance(scenario_text, str) else scenario_text:
        documents.append((text, "--scenario-text"))
    scenario = _merge(Scenario(), documents)
    # Second pass, now that plant.robot is known: the robot's values are the defaults. The
    # per-joint friction starts from its drive table, so that an override of one field
    # (plant.friction.<joint>.coulomb_nm) keeps the joint's other parameters instead of falling
    # back to LuGreParams' defaults; the squat reference starts from the robot's squat.
    robot = robot_description(scenario)
    defaults = Scenario()
    defaults.plant.friction = {j: copy.deepcopy(d.friction) for j, d in robot.drives.items()}
    if robot.floating:
        defaults.controller.reference.depth_m = robot.squat.depth_m
        defaults.controller.reference.period_s = robot.squat.period_s
    scenario = _merge(defaults, documents)
    if scenario.lcm is not None:
        scenario.lcm.name_default_channels(robot.name)
    validate(scenario)
    return scenario


def _merge(scenario: Scenario, documents) -> Scenario:
    for text, source in documents:
        if text.strip():
            scenario = _load_yaml_over(scenario, text, source)
    return scenario


def _require(cond: bool, key: str, message: str) -> None:
    if not cond:
        raise ScenarioError(f"{key}: {message}")


def _check_finite(obj, prefix: str) -> None:
    """Every float in the dataclass tree must be finite, also inside lists and mappings."""
    bad = first_non_finite(obj, prefix)
    if bad:
        _require(False, bad[0], f"must be finite, got {bad[1]}")


def validate(s: Scenario) -> None:
    """Raises ScenarioError naming the first invalid key of ``s``."""
    _check_finite(s, "")
    _require(s.duration > 0, "duration", f"must be > 0 s, got {s.duration}")
    p = s.plant
    robot = robot_description(s)
    joints = robot.joint_names
    _require(0 < p.time_step_s <= 0.01, "plant.time_step_s", f"must be in (0, 0.01] s, got {p.time_step_s}")
    _require(p.friction_scale >= 0, "plant.friction_scale", f"must be >= 0, got {p.friction_scale}")
    for j, params in p.friction.items():
        _require(j in joints, f"plant.friction.{j}", f"unknown joint; joints are {list(joints)}")
        try:
            params.validate(f"plant.friction.{j}")
        except ValueError as e:
            raise ScenarioError(str(e)) from None
    if p.friction_change is not None:
        _require(p.friction_change.time_s >= 0, "plant.friction_change.time_s", "must be >= 0")
        _require(p.friction_change.scale >= 0, "plant.friction_change.scale", "must be >= 0")
    try:
        p.actuator.validate(joints)
        p.encoders.position.validate("plant.encoders.position")
        p.encoders.velocity.validate("plant.encoders.velocity")
        p.imu.gyro.validate("plant.imu.gyro")
        p.imu.accelerometer.validate("plant.imu.accelerometer")
    except ValueError as e:
        raise ScenarioError(str(e)) from None
    _require(p.imu.rate_hz > 0, "plant.imu.rate_hz", f"must be > 0, got {p.imu.rate_hz}")
    rate_hz = s.controller.rate_hz
    if p.imu.accelerometer_mean_over_tick and rate_hz > 0 and p.imu.rate_hz > 0:
        try:
            samples_per_output(1.0 / p.imu.rate_hz, 1.0 / rate_hz)
        except ValueError:
            _require(False, "plant.imu.rate_hz",
                     f"must be a whole multiple of controller.rate_hz ({rate_hz:g} Hz) to average over a tick "
                     f"(plant.imu.accelerometer_mean_over_tick), got {p.imu.rate_hz:g}")
    for j in p.initial.joint_positions_rad:
        _require(j in joints, f"plant.initial.joint_positions_rad.{j}", f"unknown joint; joints are {list(joints)}")
    for i, push in enumerate(p.pushes):
        _require(len(push.impulse_ns) == 3, f"plant.pushes[{i}].impulse_ns", "must have 3 elements (N s)")
        _require(push.duration_s > 0, f"plant.pushes[{i}].duration_s", "must be > 0")
    c = s.controller
    _require(c.kind in CONTROLLER_KINDS, "controller.kind", f"must be one of {list(CONTROLLER_KINDS)}, got {c.kind!r}")
    _require(0 < c.rate_hz <= 1.0 / p.time_step_s + 1e-9, "controller.rate_hz",
             f"must be in (0, {1.0 / p.time_step_s:g}] Hz (the plant rate), got {c.rate_hz}")
    _require(c.state_source in STATE_SOURCES, "controller.state_source",
             f"must be one of {list(STATE_SOURCES)}, got {c.state_source!r}")
    _require(c.compensator in COMPENSATOR_MODES, "controller.compensator",
             f"must be one of {list(COMPENSATOR_MODES)}, got {c.compensator!r}")
    for j in c.extra_torque_nm:
        _require(j in joints, f"controller.extra_torque_nm.{j}", f"unknown joint; joints are {list(joints)}")
    try:
        c.arm.validate(where="controller.arm")
        c.compensator_gains.validate(joints, where="controller.compensator_gains")
    except ValueError as e:
        raise ScenarioError(str(e)) from None
    _require(not c.compensator_gains.implicit_direction or c.kind == "balance",
             "controller.compensator_gains.implicit_direction",
             f"needs each joint's mobility from the humanoid's model (controller.kind: balance), got kind {c.kind!r}")
    if c.kind == "balance":
        _validate_balance(c, joints)
    if c.friction_fit:
        _require(Path(c.friction_fit).is_file(), "controller.friction_fit", f"file not found: {c.friction_fit}")
    _require(not p.hung or robot.floating, "plant.hung", f"only a humanoid can hang, not {robot.name} ({robot.kind})")
    if c.kind == "balance":
        _require(robot.floating, "controller.kind",
                 f"balance needs a humanoid (plant.robot of kind humanoid), got {robot.name} ({robot.kind})")
    if c.kind == "arm_task_space":
        _require(not robot.floating, "controller.kind",
                 f"arm_task_space needs a fixed_base robot, got {robot.name} ({robot.kind})")
    if c.kind == "identification":
        _require(p.hung, "plant.hung", "controller.kind: identification needs the robot hung (plant.hung: true)")
        try:
            c.excitation.validate(joints, where="controller.excitation")
        except ValueError as e:
            raise ScenarioError(str(e)) from None
        needed = len(c.excitation.joint_order(joints)) * c.excitation.seconds_per_joint
        _require(s.duration >= needed - 1e-9, "duration",
                 f"must cover controller.excitation ({needed:g} s for its joints), got {s.duration:g}")
    _require(s.logging.period_s > 0, "logging.period_s", "must be > 0 s")
    _require(s.logging.baseline_compensator in ("",) + COMPENSATOR_MODES, "logging.baseline_compensator",
             f"must be empty or one of {list(COMPENSATOR_MODES)}, got {s.logging.baseline_compensator!r}")
    if s.lcm is not None:
        try:
            s.lcm.validate(where="lcm")
        except ValueError as e:
            raise ScenarioError(str(e)) from None


def _validate_balance(c: ControllerConfig, joints) -> None:
    """The balance controller's blocks' configs, with errors naming the scenario key."""
    _require(c.mass_error > -1.0, "controller.mass_error", f"must be > -1, got {c.mass_error}")
    try:
        c.model_error.validate()
        c.model_adaptation.validate()
        c.walking.validate()
        c.recovery_steps.validate()
    except ValueError as e:
        raise ScenarioError(str(e)) from None
    # The model adaptation's regression eliminates both soles' wrenches (double support only).
    _require(not (c.walking.enabled and c.model_adaptation.enabled), "controller.model_adaptation.enabled",
             "is for double support; it cannot be combined with controller.walking.enabled yet")
    _require(c.walking.enabled or not c.recovery_steps.enabled, "controller.recovery_steps.enabled",
             "steps with the walking controller: it needs controller.walking.enabled: true")
    _require(not c.model_adaptation.torque_factors_from_fit or bool(c.friction_fit),
             "controller.model_adaptation.torque_factors_from_fit",
             "needs controller.friction_fit (a friction_fit.json of afc-identify with torque factors)")
    for validate, block_prefix, key in (
        (c.centroidal.validate, "centroidal_pd.", "controller.centroidal."),
        (lambda: c.tsid.validate(len(joints)), "tsid.", "controller.tsid."),
        (c.disturbance_observer.validate, "disturbance_observer.", "controller.disturbance_observer."),
        (c.reference.validate, "com_reference.", "controller.reference."),
        (lambda: c.ekf.validate(where="controller.ekf"), "controller.ekf.", "controller.ekf."),
    ):
        try:
            validate()
        except ValueError as e:
            raise ScenarioError(str(e).replace(block_prefix, key, 1)) from None
