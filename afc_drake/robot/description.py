"""The robot description: everything the project knows about one robot, in one YAML file.

A description (``models/<robot>/robot.yaml`` for the shipped robots, or any file a scenario names
with ``plant.robot: path/to/robot.yaml``) is loaded into the typed :class:`RobotDescription`, as
the scenario is. It names the model file, the floating-base body, the leg joints in the
controller's order, the sole frames and their contact rectangles, the IMU frame, the pose of
every joint outside the controller (locked there, see ``afc_drake.robot.models``), the drive table, the
standing posture and the squat the robot can do. No other module names a joint or a frame of a
particular robot; they all read it from here. ``docs/adding_a_robot.md`` explains every key.
"""

import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed

from afc_drake.robot import resources
from afc_drake.robot.friction import LuGreParams
from afc_drake.yaml_schema import SchemaError, check_schema, first_non_finite

KINDS = ("humanoid", "fixed_base")
SOLE_CONTACTS = ("corners", "model")
#: Roles a leg joint may have; ``hip_pitch``, ``knee`` and ``ankle_pitch`` are required (the
#: standing posture bends them), the others name plot labels only.
LEG_ROLES = ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")
REQUIRED_LEG_ROLES = ("hip_pitch", "knee", "ankle_pitch")
SIDES = ("left", "right")


class DescriptionError(ValueError):
    """A robot description that cannot be used; the message names the file and the key."""


@dataclass
class DriveDescription:
    """One joint's drive: the simulated robot's truth, and what its driver converts with."""

    #: Joint-side N m per motor A (nominal; the controller and the LCM bridge use it).
    torque_per_amp_nm: float = 10.0
    #: Motor turns per joint turn. With ``rotor_inertia_kgm2`` it gives the reflected inertia
    #: ``rotor_inertia_kgm2 * gear_ratio**2`` on the joint, in the plant and the controller's
    #: models alike. Empty: the model file's ``drake:gear_ratio``, else 1.
    gear_ratio: Optional[float] = None
    #: Motor rotor inertia, kg m^2 (motor side). Empty: the model file's ``drake:rotor_inertia``,
    #: else 0 (none modelled).
    rotor_inertia_kgm2: Optional[float] = None
    #: N m; empty = the model file's effort limit of the joint.
    effort_limit_nm: Optional[float] = None
    #: The plant's LuGre parameters, Eq. (8).
    friction: LuGreParams = field(default_factory=LuGreParams)


@dataclass
class LegsDescription:
    #: The role of each leg joint, in the order of ``left`` and ``right`` (the same for both).
    roles: list[str] = field(default_factory=lambda: list(LEG_ROLES))
    #: Leg joints from the pelvis down, in the controller's order (left leg first in the vector).
    left: list[str] = field(default_factory=list)
    right: list[str] = field(default_factory=list)


@dataclass
class SoleDescription:
    #: A body or frame of the model. With no offset, its origin is on the sole surface, z along
    #: the sole's normal (the sole frame itself); with an offset, the sole frame is added to the
    #: plant (in memory, the model file untouched) at that offset from it.
    frame: str = ""
    #: The sole frame's position in ``frame``, m (e.g. ``[0, 0, -0.05]``: 5 cm below an ankle link).
    offset_xyz_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    #: The sole frame's orientation in ``frame`` (roll, pitch, yaw), rad.
    offset_rpy_rad: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    #: The added sole frame's name (only with an offset); empty: ``<side>_sole``.
    name: str = ""
    #: The contact rectangle in that frame: x from, to and y from, to, m.
    x_m: list[float] = field(default_factory=lambda: [-0.1, 0.1])
    y_m: list[float] = field(default_factory=lambda: [-0.05, 0.05])


@dataclass
class FeetDescription:
    left: SoleDescription = field(default_factory=SoleDescription)
    right: SoleDescription = field(default_factory=SoleDescription)
    #: "corners": the model file's collision geometry is dropped and our code adds a point
    #: contact at each corner of both rectangles, with the properties below (never an edit of
    #: the model file). "model": the model file's own collision geometry touches the ground.
    contact: str = "corners"
    contact_stiffness_n_per_m: float = 1.0e6
    contact_dissipation_s_per_m: float = 20.0
    contact_relaxation_time_s: float = 0.002
    friction_coefficient: float = 1.0


#: The bend of `PostureDescription` when it gives no key at all (hip pitch, knee), rad.
DEFAULT_BEND_RAD = (-0.3, 0.6)


@dataclass
class PostureDescription:
    """The standing posture (`afc_drake.robot.standing`), in one of three forms:

    - a bend, ``hip_pitch_rad`` and ``knee_rad``: both legs alike, the ankle pitch
      ``-(hip + knee)`` keeping the sole level (for pitch axes that point the same way); none of
      the keys at all: the bend `DEFAULT_BEND_RAD`;
    - ``joint_positions_rad``: the angle of each controlled joint (those not listed at 0);
    - ``com_height_m``: solved by inverse kinematics: soles flat and level on the ground, side by
      side, the CoM over the centre of the soles at this height above them, the base at its
      default orientation (the one the balance controller holds); ``joint_positions_rad``, if
      given too, is where the solver starts (it picks the knees' bending direction).

    The base keeps its default orientation in every form.

    The pose is checked when a plant builds it (soles level at z = 0, CoM inside the soles)."""

    hip_pitch_rad: Optional[float] = None
    knee_rad: Optional[float] = None
    joint_positions_rad: dict[str, float] = field(default_factory=dict)
    com_height_m: Optional[float] = None

    @property
    def bend(self) -> bool:
        return self.com_height_m is None and not self.joint_positions_rad

    @property
    def bend_rad(self) -> tuple[float, float]:
        """(hip pitch, knee) of the bend form, rad."""
        hip = DEFAULT_BEND_RAD[0] if self.hip_pitch_rad is None else self.hip_pitch_rad
        return hip, DEFAULT_BEND_RAD[1] if self.knee_rad is None else self.knee_rad

    @property
    def key(self) -> str:
        """The key that sets the posture (for error messages)."""
        if self.com_height_m is not None:
            return "standing.com_height_m"
        return "standing.joint_positions_rad" if self.joint_positions_rad else "standing.hip_pitch_rad/knee_rad"


@dataclass
class SquatDescription:
    """The squat the robot can do (the default of ``controller.reference``)."""

    depth_m: float = 0.08
    period_s: float = 4.0


@dataclass
class RobotDescription:
    #: The robot's name (shown in logs and plots).
    name: str = ""
    #: "humanoid" (floating base on two feet) or "fixed_base" (a manipulator welded to the world).
    kind: str = "humanoid"
    #: The model file (URDF or SDFormat): ``package://afc_drake_models/...``, a path (relative to
    #: this description's folder), or ``installed://<distribution>/<file>``: a file of an
    #: installed Python distribution, as ``importlib.metadata`` lists it.
    model: str = ""
    #: humanoid: the floating base (pelvis); fixed_base: the body welded to the world.
    base_body: str = ""
    #: fixed_base: the base's position in the world, m.
    base_position_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    #: fixed_base: the controlled joints, in the controller's order.
    joints: list[str] = field(default_factory=list)
    #: fixed_base: the frame whose position the task-space controller tracks.
    end_effector_frame: str = ""
    legs: LegsDescription = field(default_factory=LegsDescription)
    feet: FeetDescription = field(default_factory=FeetDescription)
    #: humanoid: the frame of the pelvis IMU (fixed to the base body).
    imu_frame: str = ""
    #: Every movable joint of the model that the controller does not drive is locked (made a
    #: fixed joint) at this angle, rad (m for a prismatic joint); joints not listed at 0, or at
    #: the limit nearest 0 when 0 is outside their range.
    locked_joints_rad: dict[str, float] = field(default_factory=dict)
    #: The drive of every controlled joint.
    drives: dict[str, DriveDescription] = field(default_factory=dict)
    standing: PostureDescription = field(default_factory=PostureDescription)
    squat: SquatDescription = field(default_factory=SquatDescription)
    #: humanoid: height of the base body when the robot hangs (friction identification), m.
    hung_base_height_m: float = 1.2

    # ----------------------------------------------------------------------------------------
    # Derived, read-only views.

    @property
    def floating(self) -> bool:
        return self.kind == "humanoid"

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The controlled joints in the order of every joint vector (left leg, then right)."""
        if self.floating:
            return tuple(self.legs.left) + tuple(self.legs.right)
        return tuple(self.joints)

    def sole_offset(self, side: str) -> bool:
        """Whether the sole frame of ``side`` is added at an offset from ``feet.<side>.frame``."""
        sole = getattr(self.feet, side)
        return bool(sole.name) or any(v != 0.0 for v in list(sole.offset_xyz_m) + list(sole.offset_rpy_rad))

    @property
    def sole_frames(self) -> tuple[str, str]:
        """The names of the (left, right) sole frames every block uses: ``feet.<side>.frame``
        itself, or the frame `afc_drake.robot.models.add_robot` adds at its offset."""
        return tuple((getattr(self.feet, side).name or f"{side}_sole") if self.sole_offset(side)
                     else getattr(self.feet, side).frame for side in SIDES)

    def leg_joint(self, side: str, role: str) -> str:
        """The joint of ``role`` (``hip_pitch``, ``knee``, ...) in the leg of ``side``."""
        return getattr(self.legs, side)[self.legs.roles.index(role)]

    def joint_role(self, joint: str) -> Optional[str]:
        """The role of a leg joint as a label, e.g. "hip pitch"; None for other joints."""
        for side in SIDES:
            legs = getattr(self.legs, side)
            if joint in legs:
                return self.legs.roles[legs.index(joint)].replace("_", " ")
        return None

    def sole_rectangle_m(self, side: str) -> np.ndarray:
        """(x_min, x_max, y_min, y_max) of the sole of ``side`` in its sole frame, m."""
        sole = getattr(self.feet, side)
        return np.array([min(sole.x_m), max(sole.x_m), min(sole.y_m), max(sole.y_m)], dtype=float)

    @property
    def sole_rectangles_m(self) -> np.ndarray:
        """(2, 4): the rectangles of (left, right)."""
        return np.array([self.sole_rectangle_m(side) for side in SIDES])

    def sole_corners(self, side: str) -> np.ndarray:
        """The 4 sole corners (4 x 3, m) in the sole frame of ``side`` (`rectangle_corners`)."""
        return rectangle_corners(self.sole_rectangle_m(side))

    def torque_per_amp_nm(self) -> np.ndarray:
        return np.array([self.drives[j].torque_per_amp_nm for j in self.joint_names])

    # Where the description was read from (set when loaded; not a YAML key).
    source: str = field(default="", repr=False)


def rectangle_corners(rectangle_m) -> np.ndarray:
    """The 4 corners (4 x 3, m, z = 0) of a sole rectangle (x_min, x_max, y_min, y_max) in its sole
    frame, ordered (x_min, y_min), (x_min, y_max), (x_max, y_min), (x_max, y_max)."""
    x0, x1, y0, y1 = np.asarray(rectangle_m, dtype=float)
    return np.array([[x, y, 0.0] for x in (x0, x1) for y in (y0, y1)])


# --------------------------------------------------------------------------------------------
# Loading.


def shipped_robots() -> list[str]:
    """Names of the shipped descriptions (``models/<name>/robot.yaml``), sorted."""
    return sorted(p.parent.name for p in resources.models_dir().glob("*/robot.yaml"))


def description_path(robot: str) -> Path:
    """The description file of ``robot``: a shipped name (``reemc_c``) or a path to a YAML file."""
    text = str(robot)
    if text.endswith((".yaml", ".yml")) or "/" in text:
        path = Path(text).expanduser()
        if not path.is_file():
            raise DescriptionError(f"plant.robot: robot description {text} does not exist")
        return path.resolve()
    path = resources.models_dir() / text / "robot.yaml"
    if not path.is_file():
        raise DescriptionError(f"plant.robot: unknown robot '{text}'; shipped: {', '.join(shipped_robots())}, "
                               "or the path of a robot.yaml (docs/adding_a_robot.md)")
    return path


def describe(robot: "str | RobotDescription") -> RobotDescription:
    """``robot`` itself if it is a description, else the description it names (a shipped name or
    a path), loaded and checked once (cached)."""
    if isinstance(robot, RobotDescription):
        return robot
    return _load(str(description_path(robot)))


@functools.lru_cache(maxsize=None)
def _load(path: str) -> RobotDescription:
    text = Path(path).read_text()
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise DescriptionError(f"{path}: not valid YAML: {e}") from None
    if not isinstance(data, dict):
        raise DescriptionError(f"{path}: a robot description is a mapping of keys (docs/adding_a_robot.md)")
    try:
        check_schema(data, RobotDescription)
    except SchemaError as e:
        raise DescriptionError(f"{path}: {e}") from None
    if "source" in data:
        raise DescriptionError(f"{path}: source: unknown key")
    description = yaml_load_typed(schema=RobotDescription, data=text)
    description.source = path
    validate_description(description)
    return description


def _require(cond: bool, description: RobotDescription, key: str, message: str) -> None:
    if not cond:
        raise DescriptionError(f"{description.source or description.name}: {key}: {message}")


def validate_description(d: RobotDescription) -> None:
    """Checks what can be checked without the model file (`afc_drake.robot.models` checks the names
    against the model when it loads it). Raises DescriptionError naming the key."""
    bad = first_non_finite(d)
    _require(bad is None, d, bad[0] if bad else "", f"must be finite, got {bad[1] if bad else ''}")
    _require(bool(d.name), d, "name", "must be set")
    _require(d.kind in KINDS, d, "kind", f"must be one of {list(KINDS)}, got {d.kind!r}")
    _require(bool(d.model), d, "model", "must name the model file")
    _require(bool(d.base_body), d, "base_body", "must name the base body")
    if d.floating:
        roles = d.legs.roles
        _require(len(set(roles)) == len(roles) and set(roles) <= set(LEG_ROLES), d, "legs.roles",
                 f"must be distinct roles out of {list(LEG_ROLES)}, got {roles}")
        for role in REQUIRED_LEG_ROLES:
            _require(role in roles, d, "legs.roles", f"must include {role!r}")
        for side in SIDES:
            legs = getattr(d.legs, side)
            _require(len(legs) == len(roles), d, f"legs.{side}",
                     f"must list {len(roles)} joints (one per role of legs.roles), got {len(legs)}")
        names = d.joint_names
        _require(len(set(names)) == len(names), d, "legs", f"a joint is listed twice: {list(names)}")
        for side in SIDES:
            sole = getattr(d.feet, side)
            _require(bool(sole.frame), d, f"feet.{side}.frame", "must name the sole frame")
            for key in ("offset_xyz_m", "offset_rpy_rad"):
                _require(len(getattr(sole, key)) == 3, d, f"feet.{side}.{key}",
                         f"must have 3 elements, got {getattr(sole, key)}")
            for key, pair in (("x_m", sole.x_m), ("y_m", sole.y_m)):
                _require(len(pair) == 2 and pair[0] < pair[1], d, f"feet.{side}.{key}",
                         f"must be [from, to] with from < to, m; got {pair}")
        _require(d.sole_frames[0] != d.sole_frames[1], d, "feet.right.name",
                 f"the two sole frames must differ, both are '{d.sole_frames[0]}'")
        _require(d.feet.contact in SOLE_CONTACTS, d, "feet.contact",
                 f"must be one of {list(SOLE_CONTACTS)}, got {d.feet.contact!r}")
        for key in ("contact_stiffness_n_per_m", "contact_relaxation_time_s", "friction_coefficient"):
            _require(getattr(d.feet, key) > 0, d, f"feet.{key}", f"must be > 0, got {getattr(d.feet, key)}")
        _require(d.feet.contact_dissipation_s_per_m >= 0, d, "feet.contact_dissipation_s_per_m", "must be >= 0")
        _require(bool(d.imu_frame), d, "imu_frame", "must name the IMU frame")
        _require(d.hung_base_height_m > 0, d, "hung_base_height_m", "must be > 0 m")
        st = d.standing
        _require(st.bend or (st.hip_pitch_rad is None and st.knee_rad is None), d, "standing",
                 "give either hip_pitch_rad/knee_rad, or joint_positions_rad and/or com_height_m")
        _require(st.com_height_m is None or st.com_height_m > 0, d, "standing.com_height_m", "must be > 0 m")
        unknown = sorted(set(st.joint_positions_rad) - set(d.joint_names))
        _require(not unknown, d, "standing.joint_positions_rad",
                 f"joint(s) {unknown} are not controlled joints (legs.left, legs.right)")
        _require(d.squat.depth_m >= 0 and d.squat.period_s > 0, d, "squat",
                 f"depth_m must be >= 0 and period_s > 0, got {d.squat}")
    else:
        _require(bool(d.joints), d, "joints", "a fixed_base robot lists its controlled joints")
        _require(len(set(d.joints)) == len(d.joints), d, "joints", f"a joint is listed twice: {d.joints}")
        _require(len(d.base_position_m) == 3, d, "base_position_m", "must have 3 elements (m)")
        _require(bool(d.end_effector_frame), d, "end_effector_frame", "must name the end-effector frame")
    missing = [j for j in d.joint_names if j not in d.drives]
    _require(not missing, d, "drives", f"no drive for the controlled joint(s) {missing}")
    extra = sorted(set(d.drives) - set(d.joint_names))
    _require(not extra, d, "drives", f"drive(s) for joint(s) the controller does not drive: {extra}")
    for j, drive in d.drives.items():
        _require(drive.torque_per_amp_nm > 0, d, f"drives.{j}.torque_per_amp_nm", "must be > 0")
        _require(drive.gear_ratio is None or drive.gear_ratio > 0, d, f"drives.{j}.gear_ratio", "must be > 0")
        _require(drive.rotor_inertia_kgm2 is None or drive.rotor_inertia_kgm2 >= 0, d,
                 f"drives.{j}.rotor_inertia_kgm2", "must be >= 0")
        _require(drive.effort_limit_nm is None or drive.effort_limit_nm > 0, d, f"drives.{j}.effort_limit_nm",
                 "must be > 0 (or empty: the model file's)")
        try:
            drive.friction.validate(f"drives.{j}.friction")
        except ValueError as e:
            raise DescriptionError(f"{d.source or d.name}: {e}") from None
    clash = sorted(set(d.locked_joints_rad) & set(d.joint_names))
    _require(not clash, d, "locked_joints_rad", f"controlled joint(s) cannot be locked: {clash}")
