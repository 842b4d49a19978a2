"""The robot description in MuJoCo: the second physics engine behind the robot's LCM protocol.

:func:`build_mujoco_robot` turns a robot description (`afc_drake.robot.description`) into an
``MjModel`` through MuJoCo's own URDF import, from the same adjusted model text Drake parses
(`afc_drake.robot.models.model_text`: locked joints, the base body made the root, the joints'
URDF friction dropped), and adds what a URDF cannot say, each from the description or from the
Drake model of the same file (`afc_drake.robot.models.add_robot`), so that the two engines simulate
one robot:

- **base**: a free joint on the base body (humanoid); welded at ``hung_base_height_m`` when it
  hangs, at ``base_position_m`` for a fixed-base robot;
- **contact**: the model file's visual and collision geometry (meshes) are dropped; each sole is
  a box of the description's rectangle (``feet.<side>.x_m, y_m``) whose bottom face is the sole
  plane of the sole frame, 1 cm thick; the ground is the plane z = 0. Only the soles touch the
  ground, and nothing else touches anything. MuJoCo's box-plane collision puts a contact at each
  box corner below the plane: the four corners of Drake's point contacts;
- **joint friction** as MuJoCo models it: ``frictionloss`` (a dry-friction constraint) at the
  drive table's Coulomb level ``alpha_0`` and ``damping`` (viscous) at its ``sigma_2``, each times
  ``plant.friction_scale`` (``plant.friction`` overrides the table), plus the model file's own
  joint damping as Drake reads it. There is no LuGre: no stiction above the Coulomb level, no
  Stribeck curve, no pre-sliding bristles;
- **armature**: each joint's reflected rotor inertia ``rotor_inertia * gear_ratio^2`` (the
  description's drive, else the model file's ``drake:`` transmission values), as Drake's;
- **IMU**: a site at the description's ``imu_frame`` carrying MuJoCo's gyro and accelerometer
  (specific force, ``a - g``, in the IMU frame);
- **inertia**: a link inertia with eigenvalues below `MIN_INERTIA_KGM2` (point masses, which
  Drake accepts and MuJoCo refuses) is raised to it, and the triangle inequality is restored
  (``balanceinertia``).

Contact and solver settings (`CONTACT_TIME_CONSTANT_S` and the other constants below) are chosen
for the 1 kHz plant step; the reasons are at each constant.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from afc_drake.plant.config import PlantConfig, joint_friction
from afc_drake.robot import models
from afc_drake.robot.description import SIDES, DescriptionError, RobotDescription, describe

#: The contact's time constant, s (MuJoCo ``solref[0]``), and damping ratio (``solref[1]``): a
#: stiff, critically damped sole (no bounce, as a rubber sole on a floor). 5 ms is five plant
#: steps of 1 ms: MuJoCo's soft constraints need a time constant of at least two steps to stay
#: stable, and a stiffer one would only approach that limit. Standing, the soles sink a few
#: hundredths of a millimetre into the ground (MuJoCo's default impedance, ``solimp``), on Drake's
#: point contacts (1e6 N/m per corner) about a tenth; Drake's SAP relaxation time is 2 ms. With a
#: longer plant step the time constant is two steps (`time_constant_s`).
CONTACT_TIME_CONSTANT_S = 0.005
CONTACT_DAMPING_RATIO = 1.0
#: The same time constant for the joints' dry-friction constraint (``frictionloss``, MuJoCo's
#: ``solreffriction``): how quickly a joint that sticks is brought to rest. Under a torque below
#: the Coulomb level a sticking joint creeps at a speed proportional to it: MuJoCo's default
#: (20 ms) creeps four times faster.
FRICTION_TIME_CONSTANT_S = 0.005
#: Elliptic friction cones (Coulomb's cone at the description's coefficient, where MuJoCo's
#: default pyramid approximates it) with friction constraints ten times harder than the normal
#: one (``impratio``, as MuJoCo advises for elliptic cones): MuJoCo's soft friction lets a loaded
#: sole creep sideways, which a sole on a floor does not do, and the harder friction
#: constraints keep that creep small.
FRICTION_CONE = "elliptic"
IMPRATIO = 10.0
#: Sole box thickness, m (its bottom face is the sole plane; the thickness matters only on an
#: edge).
SOLE_THICKNESS_M = 0.01
#: Smallest principal inertia of a link, kg m^2 (MuJoCo refuses point masses; 1e-8 kg m^2 is
#: far below any link's own inertia about its joint).
MIN_INERTIA_KGM2 = 1.0e-8
#: Settling (`settle`): the base's damping, per second of its mass (translation) and of its mass
#: times `SETTLE_RADIUS_M` squared (rotation); at most `SETTLE_MAX_S`, done once the base's
#: speed (m/s and rad/s together) is below `SETTLED_SPEED`.
SETTLE_DAMPING_PER_S = 20.0
SETTLE_RADIUS_M = 0.1
SETTLE_MAX_S = 1.0
SETTLED_SPEED = 1.0e-6


@dataclass
class MujocoRobot:
    """A compiled MuJoCo model of a robot description and where its parts are."""

    model: object  # mujoco.MjModel
    spec: object  # the mujoco.MjSpec it was compiled from
    description: RobotDescription
    joint_names: tuple
    #: Index into ``qpos`` / ``qvel`` of each controlled joint, in the description's order.
    qpos_index: np.ndarray
    dof_index: np.ndarray
    #: Whether the base has a free joint (``qpos[0:7]`` = position, quaternion wxyz;
    #: ``qvel[0:6]`` = linear velocity in world, angular velocity in the base frame).
    floating: bool
    base_body: int
    #: Sole box geoms and their bodies (left, right); empty without feet.
    sole_geoms: tuple
    #: ``sensordata`` slices of the gyro and the accelerometer (None without an IMU).
    gyro: slice | None
    accelerometer: slice | None
    #: The joints' friction as built (before a scenario's friction change), per controlled joint.
    frictionloss_nm: np.ndarray
    damping_nms_per_rad: np.ndarray
    armature_kgm2: np.ndarray


def time_constant_s(wanted_s: float, time_step_s: float) -> float:
    """A soft constraint's time constant for a plant step: ``wanted_s``, at least two steps
    (MuJoCo's constraints are unstable below)."""
    return max(float(wanted_s), 2.0 * float(time_step_s))


def _regularize_inertias(root: ET.Element) -> None:
    """Raises each ``<inertia>``'s principal values to `MIN_INERTIA_KGM2` (same axes)."""
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    for inertia in root.iter("inertia"):
        v = {k: float(inertia.get(k, "0")) for k in keys}
        matrix = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                           [v["ixz"], v["iyz"], v["izz"]]])
        w, axes = np.linalg.eigh(matrix)
        if w.min() >= MIN_INERTIA_KGM2:
            continue
        fixed = axes @ np.diag(np.maximum(w, MIN_INERTIA_KGM2)) @ axes.T
        for k, (i, j) in zip(keys, ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
            inertia.set(k, repr(float(fixed[i, j])))


def mujoco_urdf_text(description: RobotDescription) -> str:
    """The URDF text MuJoCo compiles: Drake's adjusted model text without visual and collision
    geometry and materials, with regularized inertias and MuJoCo's compiler settings (no
    fusing of welded links: the sole and IMU frames stay bodies of their own)."""
    text, _ = models.model_text(description)
    root = ET.fromstring(text)
    for element in list(root.iter()):
        for tag in ("visual", "collision", "material"):
            for child in element.findall(tag):
                element.remove(child)
    _regularize_inertias(root)
    extension = ET.SubElement(root, "mujoco")
    ET.SubElement(extension, "compiler", {"fusestatic": "false", "balanceinertia": "true",
                                          "discardvisual": "true", "autolimits": "true",
                                          "inertiafromgeom": "false"})
    return ET.tostring(root, encoding="unicode")


def _body(spec, name: str, key: str, description: RobotDescription):
    body = spec.body(name)
    if body is None:
        raise DescriptionError(f"{description.source or description.name}: {key}: MuJoCo's import of the model has "
                               f"no link '{name}' (only URDF links can carry a MuJoCo site)")
    return body


def _quat_wxyz(rotation) -> np.ndarray:
    return np.asarray(rotation.ToQuaternion().wxyz(), dtype=float)


def _add_soles(spec, d: RobotDescription, mu: float, time_step_s: float) -> None:
    solref = [time_constant_s(CONTACT_TIME_CONSTANT_S, time_step_s), CONTACT_DAMPING_RATIO]
    for side in SIDES:
        sole = getattr(d.feet, side)
        body = _body(spec, sole.frame, f"feet.{side}.frame", d)
        X_BS = RigidTransform(RollPitchYaw(sole.offset_rpy_rad), np.asarray(sole.offset_xyz_m, dtype=float))
        x0, x1, y0, y1 = d.sole_rectangle_m(side)
        centre = X_BS.multiply(np.array([0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * SOLE_THICKNESS_M]))
        body.add_site(name=f"{side}_sole_site", pos=X_BS.translation(), quat=_quat_wxyz(X_BS.rotation()))
        body.add_geom(name=f"{side}_sole_box", type=mujoco.mjtGeom.mjGEOM_BOX,
                      size=[0.5 * (x1 - x0), 0.5 * (y1 - y0), 0.5 * SOLE_THICKNESS_M], pos=centre,
                      quat=_quat_wxyz(X_BS.rotation()), contype=0, conaffinity=1, condim=3,
                      friction=[mu, 0.0, 0.0], solref=solref, density=0.0)
    spec.worldbody.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 1.0], contype=1,
                            conaffinity=1, condim=3, friction=[mu, 0.0, 0.0], solref=solref)


def build_mujoco_robot(config: PlantConfig, drake_plant) -> MujocoRobot:
    """The MuJoCo model of ``config.robot`` (a scenario's ``plant:``), as the module docstring
    says; ``drake_plant``: the Drake model of the same description (`models.add_robot`, finalized,
    ``hung`` as in ``config``), which gives the joints' reflected inertia and model damping."""
    d = describe(config.robot)
    spec = mujoco.MjSpec.from_string(mujoco_urdf_text(d))
    spec.option.timestep = config.time_step_s
    spec.option.cone = getattr(mujoco.mjtCone, f"mjCONE_{FRICTION_CONE.upper()}")
    spec.option.impratio = IMPRATIO
    base = _body(spec, d.base_body, "base_body", d)
    floating = d.floating and not config.hung
    if floating:
        base.add_freejoint(name="floating_base")
    elif d.floating:
        base.pos = [0.0, 0.0, d.hung_base_height_m]
    else:
        base.pos = np.asarray(d.base_position_m, dtype=float)
    if d.floating:
        _add_soles(spec, d, d.feet.friction_coefficient, config.time_step_s)
        imu = _body(spec, d.imu_frame, "imu_frame", d)
        imu.add_site(name="imu_site")
        spec.add_sensor(name="imu_gyro", type=mujoco.mjtSensor.mjSENS_GYRO, objtype=mujoco.mjtObj.mjOBJ_SITE,
                        objname="imu_site")
        spec.add_sensor(name="imu_accelerometer", type=mujoco.mjtSensor.mjSENS_ACCELEROMETER,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname="imu_site")
    try:
        model = spec.compile()
    except ValueError as e:
        raise DescriptionError(f"{d.source or d.name}: MuJoCo cannot compile the model: {e}") from None
    joints = d.joint_names
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in joints]
    missing = [name for name, i in zip(joints, ids) if i < 0]
    if missing:
        raise DescriptionError(f"{d.source or d.name}: MuJoCo's import of the model has no joint(s) {missing}")
    dofs = np.array([model.jnt_dofadr[i] for i in ids])
    friction = joint_friction(config, joints)
    frictionloss = np.array([p.coulomb_nm for p in friction])
    damping = np.array([p.viscous_nms_per_rad for p in friction])
    damping += [drake_plant.GetJointByName(name).default_damping() for name in joints]
    reflected = {drake_plant.get_joint_actuator(a).joint().name(): drake_plant.get_joint_actuator(a).default_reflected_inertia()
                 for a in drake_plant.GetJointActuatorIndices()}
    armature = np.array([reflected[name] for name in joints])
    model.dof_damping[:] = 0.0
    model.dof_frictionloss[:] = 0.0
    model.dof_armature[:] = 0.0
    model.dof_damping[dofs] = damping
    model.dof_frictionloss[dofs] = frictionloss
    model.dof_armature[dofs] = armature
    model.dof_solref[dofs] = [time_constant_s(FRICTION_TIME_CONSTANT_S, config.time_step_s), 1.0]

    def sensor(name):
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
        return slice(model.sensor_adr[i], model.sensor_adr[i] + model.sensor_dim[i]) if i >= 0 else None

    soles = tuple(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{side}_sole_box") for side in SIDES) \
        if d.floating else ()
    return MujocoRobot(
        model=model, spec=spec, description=d, joint_names=joints,
        qpos_index=np.array([model.jnt_qposadr[i] for i in ids]), dof_index=dofs, floating=floating,
        base_body=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, d.base_body), sole_geoms=soles,
        gyro=sensor("imu_gyro"), accelerometer=sensor("imu_accelerometer"),
        frictionloss_nm=frictionloss, damping_nms_per_rad=damping, armature_kgm2=armature)


# --------------------------------------------------------------------------------------------
# States: MuJoCo's and Drake's.


def mujoco_positions(robot: MujocoRobot, q_drake) -> np.ndarray:
    """MuJoCo's ``qpos`` of Drake's generalized positions (floating: quaternion wxyz, position,
    joints; else the joints), joints in the description's order."""
    q_drake = np.asarray(q_drake, dtype=float)
    qpos = robot.model.qpos0.copy()
    if robot.floating:
        qpos[0:3] = q_drake[4:7]
        qpos[3:7] = q_drake[0:4] / np.linalg.norm(q_drake[0:4])
        qpos[robot.qpos_index] = q_drake[7:]
    else:
        qpos[robot.qpos_index] = q_drake
    return qpos


def drake_state(robot: MujocoRobot, qpos, qvel) -> np.ndarray:
    """Drake's state ``[q; v]`` of MuJoCo's ``qpos``, ``qvel`` (floating: ``v`` = angular
    velocity in world, linear velocity in world, joint velocities)."""
    qpos, qvel = np.asarray(qpos), np.asarray(qvel)
    joints_q, joints_v = qpos[robot.qpos_index], qvel[robot.dof_index]
    if not robot.floating:
        return np.concatenate([joints_q, joints_v])
    quat = qpos[3:7]
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, quat)
    omega_world = R.reshape(3, 3) @ qvel[3:6]
    return np.concatenate([quat, qpos[0:3], joints_q, omega_world, qvel[0:3], joints_v])


def sole_forces(model, data, sole_geoms) -> np.ndarray:
    """``[f_left (3), f_right (3), n]``: the contact force on each sole geom of ``sole_geoms``
    (left, right; world axes, N, the ground's on the sole) and the number of their contacts, of
    the constraint forces in ``data`` (after ``mj_step2`` or ``mj_forward``)."""
    out = np.zeros(7)
    n = data.ncon
    if n == 0:
        return out
    contacts = data.contact
    geoms = contacts.geom[:n]
    # Contact frame: its rows are the axes, the normal first (from geom1 to geom2); the force is
    # geom1's on geom2.
    frames = contacts.frame[:n].reshape(n, 3, 3)
    if model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC:  # the rows are the frame's components
        local = data.efc_force[contacts.efc_address[:n, None] + np.arange(3)]
    else:
        local, force = np.zeros((n, 3)), np.zeros(6)
        for i in range(n):
            mujoco.mj_contactForce(model, data, i, force)
            local[i] = force[:3]
    world = np.einsum("kji,kj->ki", frames, local)
    for side, geom in enumerate(sole_geoms):
        sign = (geoms[:, 1] == geom).astype(float) - (geoms[:, 0] == geom)
        out[3 * side:3 * side + 3] = sign @ world
        out[6] += np.count_nonzero(sign)
    return out


def _welded_copy(robot: MujocoRobot, joint_positions) -> object:
    """A copy of the robot's model without its controlled joints: each child body turned about
    its joint's axis by the joint's position and welded there (one rigid body, and the base's
    free joint)."""
    spec = robot.spec.copy()
    for name, angle in zip(robot.joint_names, joint_positions):
        joint = spec.joint(name)
        body = joint.parent
        turn = np.empty(4)
        mujoco.mju_axisAngle2Quat(turn, np.asarray(joint.axis, dtype=float), float(angle))
        pivot = np.asarray(joint.pos, dtype=float)
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, np.asarray(body.quat, dtype=float))
        turned = np.empty(3)
        mujoco.mju_rotVecQuat(turned, pivot, turn)
        body.pos = np.asarray(body.pos, dtype=float) + R.reshape(3, 3) @ (pivot - turned)
        quat = np.empty(4)
        mujoco.mju_mulQuat(quat, np.asarray(body.quat, dtype=float), turn)
        body.quat = quat
        if hasattr(joint, "delete"):  # MuJoCo 3
            joint.delete()
        else:
            spec.delete(joint)
    return spec.compile()


def settle(robot: MujocoRobot, q_drake) -> tuple[np.ndarray, dict]:
    """MuJoCo's ``qpos`` of Drake's positions ``q_drake`` settled on the ground: the robot as one
    rigid body (`_welded_copy`: its joints welded where ``q_drake`` has them) let down onto its
    soles, no drive torque, until its base is still (`SETTLED_SPEED`, at most `SETTLE_MAX_S`);
    the base's motion damped meanwhile (`SETTLE_DAMPING_PER_S`) so that it does not rock on the
    soft contact. Returns (``qpos``, what it did: ``settle_time_s``, ``settle_drop_m`` (how far
    the base came down), ``settle_residual_speed``; standing still: ``accelerometer_at_rest_mps2``,
    the IMU's specific force, and ``sole_forces_at_rest_n``, `sole_forces`). A robot without a
    free base is returned as it is."""
    qpos = mujoco_positions(robot, q_drake)
    if not robot.floating:
        return qpos, {"settle_time_s": 0.0, "settle_drop_m": 0.0, "settle_residual_speed": 0.0}
    model = _welded_copy(robot, qpos[robot.qpos_index])
    mass = mujoco.mj_getTotalmass(model)
    model.dof_damping[0:3] = SETTLE_DAMPING_PER_S * mass
    model.dof_damping[3:6] = SETTLE_DAMPING_PER_S * mass * SETTLE_RADIUS_M**2
    data = mujoco.MjData(model)
    data.qpos[0:7] = qpos[0:7]
    speed, steps = np.inf, 0
    while steps * model.opt.timestep < SETTLE_MAX_S and not (steps > 10 and speed < SETTLED_SPEED):
        mujoco.mj_step(model, data)
        steps += 1
        speed = float(np.linalg.norm(data.qvel))
    settled = qpos.copy()
    settled[0:7] = data.qpos[0:7]
    mujoco.mj_forward(model, data)
    soles = tuple(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{side}_sole_box") for side in SIDES)
    return settled, {"settle_time_s": steps * model.opt.timestep, "settle_drop_m": float(qpos[2] - settled[2]),
                     "settle_residual_speed": speed,
                     "accelerometer_at_rest_mps2": data.sensordata[robot.accelerometer].tolist(),
                     "sole_forces_at_rest_n": sole_forces(model, data, soles).tolist()}
