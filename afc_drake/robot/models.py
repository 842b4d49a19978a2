"""Loading a robot, as its description says, into a `MultibodyPlant`.

Every part of the project that needs a robot, the simulated station and each controller's internal
model alike, goes through :func:`add_robot`, so there is one place that turns a description
(`afc_drake.robot.description`) into Drake multibody elements. The model file itself is never edited:
its text is read and adjusted in memory (:func:`model_text`) before Drake parses it:

- ``package://`` URIs whose package Drake's map does not know are resolved against the model
  file's own folders (a ROS-style layout: ``package://<pkg>/<path>`` is ``<folder named pkg>/<path>``
  above the file; ``package:///<pkg>/...`` with an empty package name too);
- every movable joint the controller does not drive becomes a fixed joint at the description's
  angle (``locked_joints_rad``): its child rigidly follows its parent, so its mass is lumped into
  the base (see ``docs/adding_a_robot.md`` for why locking, not a joint PD);
  mimic, transmission and gazebo elements that refer to locked joints go with them;
- the joints' ``friction`` attributes are dropped (our LuGre model is the friction);
- with ``feet.contact: corners``, all collision geometry is dropped and point contacts are added
  at the sole rectangles' corners (:func:`add_sole_contact_points`);
- a material name defined twice with different colours is renamed in the later definition.

Actuators are added here, one per controlled joint in the controller's order (the model file's
transmissions are dropped), with the effort limit of the drive table or of the model's joint.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np
from pydrake.geometry import AddContactMaterial, ProximityProperties, Sphere
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame

from afc_drake.robot import resources, standing
from afc_drake.robot.description import DescriptionError, RobotDescription, describe

#: The installed robot models (the repository's ``models/``; see `afc_drake.robot.resources`).
MODELS_DIR = resources.models_dir()
PACKAGE_NAME = "afc_drake_models"
#: Radius of each added sole contact sphere, m (its bottom touches the sole plane).
CONTACT_SPHERE_RADIUS_M = 0.001
#: Drake's URDF extensions (``drake:proximity_properties``, ``drake:rotor_inertia``, ...): written
#: back with their own prefix, which Drake's parser reads literally.
DRAKE_XML_NAMESPACE = "http://drake.mit.edu"
ET.register_namespace("drake", DRAKE_XML_NAMESPACE)


@dataclass(frozen=True)
class RobotInfo:
    """What the rest of the project needs to know about a loaded robot."""

    name: str
    model_instance: object
    joint_names: tuple[str, ...]
    floating: bool
    description: RobotDescription


def make_parser(plant: MultibodyPlant) -> Parser:
    """A `Parser` whose package map resolves ``package://afc_drake_models/...``."""
    parser = Parser(plant)
    package_map = parser.package_map()
    if not package_map.Contains(PACKAGE_NAME):
        package_map.AddPackageXml(str(MODELS_DIR / "package.xml"))
    return parser


# --------------------------------------------------------------------------------------------
# The model file.


def model_path(description: RobotDescription) -> Path:
    """The model file of ``description`` on disk (see `RobotDescription.model`)."""
    url = description.model
    where = f"{description.source or description.name}: model"
    if url.startswith("package://"):
        package, _, rest = url[len("package://"):].partition("/")
        if package != PACKAGE_NAME:
            raise DescriptionError(f"{where}: unknown package '{package}' in {url} (known: {PACKAGE_NAME}; "
                                   "or use a path or installed://<distribution>/<file>)")
        path = MODELS_DIR / rest
    elif url.startswith("installed://"):
        dist_name, _, rest = url[len("installed://"):].partition("/")
        try:
            dist = metadata.distribution(dist_name)
        except metadata.PackageNotFoundError:
            raise DescriptionError(
                f"{where}: {url} needs the Python package '{dist_name}', which is not installed "
                f"(pip install '{dist_name}', or pip install 'afc_drake[robots]')") from None
        path = Path(str(dist.locate_file(rest)))
    else:
        path = Path(url).expanduser()
        if not path.is_absolute():
            base = Path(description.source).parent if description.source else Path.cwd()
            path = base / path
    if not path.is_file():
        raise DescriptionError(f"{where}: the model file {path} does not exist")
    return path


def _resolve_package_uri(uri: str, model_file: Path, known: set[str]) -> str:
    """``package://<pkg>/<rest>`` (or ``package:///<pkg>/<rest>``) as an absolute path, found as a
    folder named ``<pkg>`` above ``model_file``; unchanged if Drake's map knows the package or no
    such folder exists (Drake then reports it)."""
    body = uri[len("package://"):]
    if body.startswith("/"):
        body = body[1:]
    package, _, rest = body.partition("/")
    if package in known:
        return uri
    for folder in model_file.parents:
        if folder.name == package and (folder / rest).exists():
            return (folder / rest).as_uri()
    return uri


def _axis_rotation(axis, angle: float) -> RotationMatrix:
    axis = np.asarray(axis, dtype=float)
    axis /= np.linalg.norm(axis)
    from pydrake.common.eigen_geometry import AngleAxis  # noqa: PLC0415

    return RotationMatrix(AngleAxis(angle, axis))


def _floats(text: str | None, default) -> np.ndarray:
    return np.array([float(v) for v in text.split()]) if text else np.array(default, dtype=float)


def _lock_joint(joint: ET.Element, value: float) -> None:
    """Turns a revolute/continuous/prismatic URDF ``joint`` into a fixed one at ``value``."""
    origin = joint.find("origin")
    xyz = _floats(origin.get("xyz") if origin is not None else None, [0, 0, 0])
    rpy = _floats(origin.get("rpy") if origin is not None else None, [0, 0, 0])
    axis_el = joint.find("axis")
    axis = _floats(axis_el.get("xyz") if axis_el is not None else None, [1, 0, 0])
    X_PJ = RigidTransform(RollPitchYaw(rpy), xyz)
    if joint.get("type") == "prismatic":
        X_JC = RigidTransform(value * axis / np.linalg.norm(axis))
    else:
        X_JC = RigidTransform(_axis_rotation(axis, value), np.zeros(3))
    X_PC = X_PJ @ X_JC
    joint.set("type", "fixed")
    for tag in ("axis", "limit", "mimic", "dynamics", "safety_controller", "calibration"):
        for child in joint.findall(tag):
            joint.remove(child)
    if origin is None:
        origin = ET.SubElement(joint, "origin")
    origin.set("xyz", " ".join(repr(float(v)) for v in X_PC.translation()))
    origin.set("rpy", " ".join(repr(float(v)) for v in RollPitchYaw(X_PC.rotation()).vector()))


def lock_position(joint: ET.Element, requested: float | None) -> float:
    """The angle a locked joint is held at: ``requested``, else 0 clipped into its limits."""
    if requested is not None:
        return float(requested)
    limit = joint.find("limit")
    if limit is None or joint.get("type") == "continuous":
        return 0.0
    lower, upper = float(limit.get("lower", "-inf")), float(limit.get("upper", "inf"))
    return min(max(0.0, lower), upper)


def _reroot(root: ET.Element, base_body: str, where: str, file_name: str) -> None:
    """Makes the link ``base_body`` the root of the URDF tree ``root`` (so that Drake's floating
    joint, which it gives the root link, moves it): every joint on the path from ``base_body`` up
    to the model's root link is reversed (parent and child swapped, its origin inverted). Each must
    be fixed (in the file, or a joint we lock): a welded subtree is one rigid body, whichever of
    its links is named. Raises DescriptionError naming the model's floating base otherwise."""
    links = {link.get("name") for link in root.findall("link")}
    if base_body not in links:
        raise DescriptionError(f"{where}: base_body: the model has no link '{base_body}'")
    parent_joint = {j.find("child").get("link"): j for j in root.findall("joint") if j.find("child") is not None}
    path, link = [], base_body
    while link in parent_joint and len(path) <= len(parent_joint):
        path.append(parent_joint[link])
        link = path[-1].find("parent").get("link")
    movable = [j.get("name") for j in path if j.get("type") != "fixed"]
    if movable:
        raise DescriptionError(
            f"{where}: base_body: '{base_body}' is not the model's floating base nor welded to it: the "
            f"floating base is '{link}' (the root link of {file_name}), and '{base_body}' hangs from it "
            f"through the movable joint(s) {movable}; name '{link}' or a link welded to it")
    for joint in path:
        origin = joint.find("origin")
        xyz = _floats(origin.get("xyz") if origin is not None else None, [0, 0, 0])
        rpy = _floats(origin.get("rpy") if origin is not None else None, [0, 0, 0])
        X_CP = RigidTransform(RollPitchYaw(rpy), xyz).inverse()
        parent, child = joint.find("parent"), joint.find("child")
        p_name, c_name = parent.get("link"), child.get("link")
        parent.set("link", c_name)
        child.set("link", p_name)
        if origin is None:
            origin = ET.SubElement(joint, "origin")
        origin.set("xyz", " ".join(repr(float(v)) for v in X_CP.translation()))
        origin.set("rpy", " ".join(repr(float(v)) for v in RollPitchYaw(X_CP.rotation()).vector()))


@functools.lru_cache(maxsize=None)
def _fixed_joints_of_file(path: str) -> frozenset:
    return frozenset(j.get("name") for j in ET.parse(path).getroot().findall("joint") if j.get("type") == "fixed")


def base_bodies(plant: MultibodyPlant, robot: "str | RobotDescription") -> tuple:
    """The rigid base of ``robot`` in ``plant``: the base body (the floating one; `add_robot` makes
    the description's ``base_body`` the root) first, then every body the model file welds to it
    (its fixed joints, transitively; not the joints we lock, whose children are the upper body
    lumped on the base). Wherever a block needs the base's mass, CoM or inertia it takes these
    bodies' composite (`afc_drake.kinematics.upper_body.body_mass_and_com`)."""
    d = describe(robot)
    fixed = _fixed_joints_of_file(str(model_path(d)))
    base = plant.GetBodyByName(d.base_body)
    found = [base]
    seen = {base.index()}
    welds = [plant.get_joint(i) for i in plant.GetJointIndices() if plant.get_joint(i).name() in fixed
             and plant.get_joint(i).type_name() == "weld"]
    grown = True
    while grown:
        grown = False
        for joint in welds:
            ends = (joint.parent_body(), joint.child_body())
            for a, b in (ends, ends[::-1]):
                if a.index() in seen and b.index() not in seen and b.index() != plant.world_body().index():
                    found.append(b)
                    seen.add(b.index())
                    grown = True
    return tuple(found)


@dataclass(frozen=True)
class ModelJointFacts:
    """What the model file says of a controlled joint's drive (None where it says nothing)."""

    effort_limit_nm: float | None
    rotor_inertia_kgm2: float | None
    gear_ratio: float | None


def _drake_value(element: ET.Element, name: str) -> float | None:
    for child in element.iter():
        if child.tag in (f"{{{DRAKE_XML_NAMESPACE}}}{name}", f"drake:{name}") and child.get("value") is not None:
            return float(child.get("value"))
    return None


def model_text(description: RobotDescription) -> tuple[str, dict[str, ModelJointFacts]]:
    """The model file's text adjusted as the module docstring says, and what it says of each
    controlled joint's drive: ``<limit effort>`` and its transmission's ``drake:rotor_inertia``
    and ``drake:gear_ratio``."""
    d = description
    path = model_path(d)
    where = f"{d.source or d.name}"
    try:
        root = ET.fromstring(path.read_text())
    except ET.ParseError as e:
        raise DescriptionError(f"{where}: model file {path}: {e}") from None
    if root.tag != "robot":
        raise DescriptionError(f"{where}: model file {path}: only URDF models are supported, found <{root.tag}>")
    joints = {j.get("name"): j for j in root.findall("joint")}
    controlled = set(d.joint_names)
    missing = [j for j in d.joint_names if j not in joints]
    if missing:
        movable = [n for n, j in joints.items() if j.get("type") != "fixed"]
        raise DescriptionError(f"{where}: joint(s) {missing} are not in {path.name}; its movable joints: {movable}")
    unknown_locked = sorted(set(d.locked_joints_rad) - set(joints))
    if unknown_locked:
        raise DescriptionError(f"{where}: locked_joints_rad: joint(s) {unknown_locked} are not in {path.name}")
    efforts = {}
    for name, joint in joints.items():
        limit = joint.find("limit")
        if limit is not None and limit.get("effort") is not None:
            efforts[name] = float(limit.get("effort"))
        dynamics = joint.find("dynamics")
        if dynamics is not None and "friction" in dynamics.attrib:
            del dynamics.attrib["friction"]
        if name not in controlled and joint.get("type") in ("revolute", "continuous", "prismatic"):
            _lock_joint(joint, lock_position(joint, d.locked_joints_rad.get(name)))
        elif name in controlled and joint.get("type") not in ("revolute", "continuous", "prismatic"):
            raise DescriptionError(f"{where}: controlled joint {name} is {joint.get('type')!r} in {path.name}")
    rotor = {}
    for transmission in root.findall("transmission"):
        joint = transmission.find("joint")
        if joint is not None and joint.get("name") in controlled:
            rotor[joint.get("name")] = (_drake_value(transmission, "rotor_inertia"), _drake_value(transmission, "gear_ratio"))
    facts = {name: ModelJointFacts(efforts.get(name), *rotor.get(name, (None, None))) for name in d.joint_names}
    _reroot(root, d.base_body, where, path.name)
    # Transmissions: actuators are ours (add_robot). Gazebo extensions: not Drake's.
    for tag in ("transmission", "gazebo"):
        for element in root.findall(tag):
            root.remove(element)
    if d.floating and d.feet.contact == "corners":
        for link in root.findall("link"):
            for collision in link.findall("collision"):
                link.remove(collision)
    # Materials: the first colour of a name wins the name; a different later one is renamed.
    colours: dict[str, tuple] = {}
    for parent in root.iter():
        for k, material in enumerate(parent.findall("material")):
            name, colour = material.get("name"), material.find("color")
            if name is None or colour is None:
                continue
            rgba = tuple(_floats(colour.get("rgba"), [0, 0, 0, 1]))
            if colours.setdefault(name, rgba) != rgba:
                material.set("name", f"{name}__{len(colours)}_{k}")
                colours[material.get("name")] = rgba
    known = {PACKAGE_NAME}
    for element in root.iter():
        filename = element.get("filename")
        if filename is not None and filename.startswith("package://"):
            element.set("filename", _resolve_package_uri(filename, path, known))
        elif filename is not None and element.tag == "mesh" and "://" not in filename:
            # A path: Drake parses our adjusted text as a string, which takes URIs only.
            element.set("filename", (path.parent / filename).resolve().as_uri())
    return ET.tostring(root, encoding="unicode"), facts


# --------------------------------------------------------------------------------------------
# Into a plant.


def add_sole_contact_points(plant: MultibodyPlant, description: RobotDescription) -> None:
    """A point contact (a small sphere, its bottom on the sole plane) at each corner of both sole
    rectangles, with the description's contact properties (Drake-only, never in the model file)."""
    feet = description.feet
    props = ProximityProperties()
    AddContactMaterial(dissipation=feet.contact_dissipation_s_per_m, point_stiffness=feet.contact_stiffness_n_per_m,
                       friction=CoulombFriction(feet.friction_coefficient, feet.friction_coefficient),
                       properties=props)
    props.AddProperty("material", "relaxation_time", feet.contact_relaxation_time_s)
    for side, frame_name in zip(("left", "right"), description.sole_frames):
        frame = plant.GetFrameByName(frame_name)
        X_BF = frame.GetFixedPoseInBodyFrame()
        for k, corner in enumerate(description.sole_corners(side)):
            p_FC = corner + [0.0, 0.0, CONTACT_SPHERE_RADIUS_M]
            plant.RegisterCollisionGeometry(frame.body(), X_BF @ RigidTransform(p_FC), Sphere(CONTACT_SPHERE_RADIUS_M),
                                            f"{side}_sole_contact_{k}", props)


def add_sole_frames(plant: MultibodyPlant, d: RobotDescription, instance) -> None:
    """Adds each sole frame given as a body or frame plus an offset (``feet.<side>``) to ``plant``."""
    where = d.source or d.name
    for side, name in zip(("left", "right"), d.sole_frames):
        if not d.sole_offset(side):
            continue
        sole = getattr(d.feet, side)
        if not plant.HasFrameNamed(sole.frame, instance):
            raise DescriptionError(f"{where}: feet.{side}.frame: the model has no body or frame '{sole.frame}'")
        if plant.HasFrameNamed(name, instance):
            raise DescriptionError(f"{where}: feet.{side}.name: the model already has a frame '{name}'; "
                                   "name the added sole frame otherwise")
        X_PF = RigidTransform(RollPitchYaw(sole.offset_rpy_rad), np.asarray(sole.offset_xyz_m, dtype=float))
        plant.AddFrame(FixedOffsetFrame(name, plant.GetFrameByName(sole.frame, instance), X_PF))


def _check_frames(plant: MultibodyPlant, d: RobotDescription) -> None:
    where = d.source or d.name
    for key, name in [("base_body", d.base_body)]:
        if not plant.HasBodyNamed(name):
            raise DescriptionError(f"{where}: {key}: the model has no body '{name}'")
    frames = [("imu_frame", d.imu_frame), ("feet.left.frame", d.sole_frames[0]),
              ("feet.right.frame", d.sole_frames[1])] if d.floating else [("end_effector_frame", d.end_effector_frame)]
    for key, name in frames:
        if not plant.HasFrameNamed(name):
            raise DescriptionError(f"{where}: {key}: the model has no frame '{name}'")


def _first(*values):
    return next(v for v in values if v is not None)


def add_robot(plant: MultibodyPlant, robot: "str | RobotDescription", *, hung: bool = False) -> RobotInfo:
    """Adds the robot ``robot`` (a description, or the name or path of one) to ``plant``.

    ``hung``: a humanoid's base is welded to the world at ``hung_base_height_m`` (the robot
    hanging from its crane, as for friction identification); it then has no floating base.
    """
    d = describe(robot)
    if hung and not d.floating:
        raise ValueError(f"plant.hung: only a floating-base robot can hang, not '{d.name}'")
    text, facts = model_text(d)
    parser = make_parser(plant)
    parser.SetAutoRenaming(True)
    (instance,) = parser.AddModelsFromString(text, "urdf")
    for name in d.joint_names:
        joint = plant.GetJointByName(name, instance)
        drive = d.drives[name]
        model = facts[name]
        effort = drive.effort_limit_nm if drive.effort_limit_nm is not None else model.effort_limit_nm
        if effort is None or not effort > 0:
            raise DescriptionError(f"{d.source or d.name}: drives.{name}.effort_limit_nm: the model file gives "
                                   "the joint no effort limit; set one in the description")
        actuator = plant.AddJointActuator(f"{name}_actuator", joint, effort)
        rotor_inertia = _first(drive.rotor_inertia_kgm2, model.rotor_inertia_kgm2, 0.0)
        if rotor_inertia > 0:
            actuator.set_default_rotor_inertia(rotor_inertia)
            actuator.set_default_gear_ratio(_first(drive.gear_ratio, model.gear_ratio, 1.0))
    if d.floating:
        add_sole_frames(plant, d, instance)
    _check_frames(plant, d)
    base = plant.GetFrameByName(d.base_body, instance)
    if not d.floating:
        plant.WeldFrames(plant.world_frame(), base, RigidTransform(d.base_position_m))
    elif hung:
        plant.WeldFrames(plant.world_frame(), base, RigidTransform([0.0, 0.0, d.hung_base_height_m]))
    if d.floating and d.feet.contact == "corners" and plant.geometry_source_is_registered():
        add_sole_contact_points(plant, d)
    return RobotInfo(d.name, instance, d.joint_names, floating=d.floating and not hung, description=d)


def joint_position_indices(plant: MultibodyPlant, joint_names) -> np.ndarray:
    """Indices into q of the (one-dof) joints ``joint_names``, in that order."""
    return np.array([plant.GetJointByName(n).position_start() for n in joint_names])


def joint_velocity_indices(plant: MultibodyPlant, joint_names) -> np.ndarray:
    """Indices into v of the (one-dof) joints ``joint_names``, in that order."""
    return np.array([plant.GetJointByName(n).velocity_start() for n in joint_names])


def check_actuation_order(plant: MultibodyPlant, joint_names) -> None:
    """Raises unless the plant's actuation vector is ordered as ``joint_names``."""
    actuated = [plant.get_joint_actuator(a).joint().name() for a in plant.GetJointActuatorIndices()]
    if tuple(actuated) != tuple(joint_names):
        raise RuntimeError(f"actuation order {actuated} differs from {list(joint_names)}")


def check_joint_order(plant: MultibodyPlant, robot: "str | RobotDescription") -> None:
    """Raises DescriptionError unless the robot's controlled joints are the plant's joints in the
    description's order, right after the floating base (every joint vector of the project,
    the plant's actuation vector included, is in that order)."""
    d = describe(robot)
    offset = 7 if plant.GetBodyByName(d.base_body).is_floating_base_body() else 0
    starts = [plant.GetJointByName(n).position_start() for n in d.joint_names]
    if starts != list(range(offset, offset + len(starts))) or plant.num_positions() != offset + len(starts):
        order = sorted(((plant.get_joint(i).position_start(), plant.get_joint(i).name())
                        for i in plant.GetJointIndices() if plant.get_joint(i).num_positions() == 1))
        raise DescriptionError(f"{d.source or d.name}: legs/joints: list the controlled joints in the model's "
                               f"order (every other joint locked); the model's order is {[n for _, n in order]}")
    check_actuation_order(plant, d.joint_names)


def effort_limits(plant: MultibodyPlant, joint_names) -> np.ndarray:
    """Effort limits (N m) of the actuators of ``joint_names``."""
    by_joint = {plant.get_joint_actuator(a).joint().name(): plant.get_joint_actuator(a).effort_limit()
                for a in plant.GetJointActuatorIndices()}
    return np.array([by_joint[n] for n in joint_names])


def standing_positions(
    plant: MultibodyPlant,
    context,
    robot: "str | RobotDescription",
    *,
    hip_pitch_rad: float | None = None,
    knee_rad: float | None = None,
    ankle_pitch_rad: float | None = None,
) -> np.ndarray:
    """Generalized positions of the humanoid standing level on flat ground (soles at z = 0, their
    midpoint at the world origin), as the description's ``standing`` gives it
    (`afc_drake.robot.standing`), and checked there (`standing.check_standing`).

    ``hip_pitch_rad``, ``knee_rad``, ``ankle_pitch_rad``: a bend instead (hip, knee, ankle pitch
    of both legs; the ankle defaults to ``-(hip + knee)``, for pitch axes that point the same way),
    unchecked; only for a description whose standing is a bend. The pose is left in ``context``.
    """
    d = describe(robot)
    st = d.standing
    overrides = (hip_pitch_rad, knee_rad, ankle_pitch_rad) != (None, None, None)
    if overrides and not st.bend:
        raise DescriptionError(f"{d.source or d.name}: plant.initial.hip_pitch_rad/knee_rad: the standing pose of "
                               f"'{d.name}' is given by {st.key}, not as a bend; use plant.initial.joint_positions_rad")
    if st.bend:
        hip, knee = st.bend_rad
        q = standing.bend_positions(plant, context, d, hip if hip_pitch_rad is None else hip_pitch_rad,
                                    knee if knee_rad is None else knee_rad, ankle_pitch_rad)
    elif st.com_height_m is None:
        q = standing.joint_positions(plant, context, d, st.joint_positions_rad)
    else:
        q = standing.solve_standing(plant, context, d)
    if not overrides:
        standing.check_standing(plant, d, q)
    plant.SetPositions(context, q)
    return q
