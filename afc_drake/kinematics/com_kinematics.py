"""The FK (CoM) block of Fig. 2: the controller model's kinematics and dynamics at the estimate.

`CenterOfMassKinematics` evaluates, once per change of its `state_estimate` input, everything the
balance controller needs from the rigid-body model (Sec. II): the centre of mass (CoM) and its
Jacobian, the base orientation, the stacked sole Jacobians `J_c` of Eq. (1), `Jdot_c v`, the mass
matrix `M`, `h = C v - tau_g` and the double-support joint-space task Jacobian `J_s_bar` of
Eq. (13). It carries them on one abstract output port as a frozen `TaskKinematics`.

The block works on the controller's OWN `MultibodyPlant` (built by the caller with
`afc_drake.robot.models.add_robot` and finalized), never on the simulator's: model errors, such as the
mass error of `upper_body.scale_body_masses`, live in this block's private plant context.

Wrench and twist order (one place, used by every balance block): the stacked sole vector is
``[f_left (3); n_left (3); f_right (3); n_right (3)]``, world frame, each moment about its sole
frame's origin: the paper's ``F = [force; torque]``. `J_c` stacks the matching twists
``[v_left; w_left; v_right; w_right]`` (sole-origin translational velocity first, then angular
velocity, world frame), so `J_c^T F` is the generalized force of the sole wrenches. Drake's
`SpatialForce`/`SpatialVelocity` are ``[rotational; translational]``: `drake_to_paper_order` and
`paper_to_drake_order` convert at that boundary.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem

from afc_drake.jit import floats, kernel
from afc_drake.kinematics.contact_state import DOUBLE_SUPPORT, NUM_SOLES, read_contact_state
from afc_drake.kinematics.upper_body import (
    UpperBodyAnchor,
    UpperBodyChange,
    body_mass_and_com,
    central_unit_inertia,
    change_upper_body,
    scale_body_masses,
    set_body_mass_and_com,
)
from afc_drake.numerics.constants import GRAVITY_W
from afc_drake.numerics.small_linalg import quat_to_rotation_kernel
from afc_drake.robot import models
from afc_drake.robot.description import RobotDescription, describe

#: Order of the 6 rows of one sole's wrench (and twist) everywhere in the balance controller.
WRENCH_ORDER = ("fx", "fy", "fz", "nx", "ny", "nz")
#: Number of stacked sole wrenches (double support: left, right; the description's ``feet``).
#: Rows of the base (floating joint) in v: Drake's `[w (3); v (3)]`, world frame.
NUM_BASE_VELOCITIES = 6


def drake_to_paper_order(spatial6: np.ndarray) -> np.ndarray:
    """Reorders Drake's ``[rotational; translational]`` rows to ``[translational; rotational]``.

    Works on a 6-vector or on the 6 rows of a 6 x k matrix (a spatial Jacobian).
    """
    spatial6 = np.asarray(spatial6)
    return np.concatenate([spatial6[3:6], spatial6[0:3]], axis=0)


def paper_to_drake_order(spatial6: np.ndarray) -> np.ndarray:
    """Inverse of `drake_to_paper_order`: ``[force; torque]`` to Drake's ``[torque; force]``."""
    spatial6 = np.asarray(spatial6)
    return np.concatenate([spatial6[3:6], spatial6[0:3]], axis=0)


@kernel
def fixed_sole_task_jacobian(J_s, J_c, load_share, n_base=6):
    """Joint-space task Jacobian with the soles in contact fixed, Eq. (13).

    With the soles in contact fixed (their rows of `J_c v = 0`) the base velocity is `v_b =
    -J_cb^# J_cj qdot_j`, so the task velocity `J_s v` becomes `J_s_bar qdot_j`, `J_s_bar =
    J_s,j - J_s,b J_cb^# J_cj`. A swinging sole's rows are left out: its joints move the task
    (the CoM) without moving the base.

    Args:
        J_s: task Jacobian (k x nv), here the stacked CoM and base angular-velocity Jacobians.
        J_c: stacked sole Jacobians (6 NUM_SOLES x nv).
        load_share: NUM_SOLES load shares; a sole above 0 is in contact (at least one).
        n_base: number of base velocities (the first columns of v).

    The base block of the soles in contact (6 per sole x n_base) has full column rank (each
    sole's rows are ``[[-[p_S - p_B]x, I], [I, 0]]`` in the base twist), so its pseudoinverse is
    the least-squares solution ``J_cb^# = (J_cb^T J_cb)^{-1} J_cb^T``: one small SPD solve.
    """
    J_sb, J_sj = J_s[:, :n_base].copy(), J_s[:, n_base:].copy()
    J_cb, J_cj = J_c[:, :n_base].copy(), J_c[:, n_base:].copy()
    for k in range(load_share.size):
        if load_share[k] <= 0.0:
            J_cb[6 * k:6 * k + 6] = 0.0
            J_cj[6 * k:6 * k + 6] = 0.0
    J_cb_T = J_cb.T.copy()
    return J_sj - J_sb @ np.linalg.solve(J_cb_T @ J_cb, J_cb_T @ J_cj)


#: Both soles in contact (double support): the default of every contact-dependent block.


def double_support_task_jacobian(J_s, J_c, n_base=6):
    """`fixed_sole_task_jacobian` with both soles in contact (the paper's Eq. (13))."""
    return fixed_sole_task_jacobian(J_s, J_c, DOUBLE_SUPPORT.load_share, n_base)


@dataclass(frozen=True)
class TaskKinematics:
    """The controller model evaluated at one state estimate (world frame, SI units).

    Orders: see the module docstring (`WRENCH_ORDER`); v is Drake's `[w_base; v_base; qdot_j]`.
    """

    mass_kg: float
    com_position_m: np.ndarray  # (3,)
    com_velocity_mps: np.ndarray  # (3,)
    base_quaternion_wxyz: np.ndarray  # (4,) R_WB as a unit quaternion [w, x, y, z]
    base_angular_velocity_rps: np.ndarray  # (3,) w_WB in world
    J_com: np.ndarray  # (3, nv) CoM velocity Jacobian wrt v
    J_base_angular: np.ndarray  # (3, nv) base angular-velocity Jacobian wrt v
    J_c: np.ndarray  # (12, nv) stacked sole Jacobians, rows [v_S; w_S] per sole
    Jcdot_v: np.ndarray  # (12,) stacked Jdot_c v, same rows
    sole_positions_m: np.ndarray  # (2, 3) p_WS of each sole frame origin
    sole_rotations: np.ndarray  # (2, 3, 3) R_WS of each sole frame
    M: np.ndarray  # (nv, nv) mass matrix
    h: np.ndarray  # (nv,) C(q, v) v - tau_g(q)
    J_s_bar: np.ndarray  # (6, n) joint-space task Jacobian with the soles in contact fixed, Eq. (13)
    q_j: np.ndarray  # (n,) joint positions
    qdot_j: np.ndarray  # (n,) joint velocities
    #: (3,) ``Jdot_com v``, the CoM acceleration at zero vdot (world, m/s^2).
    com_bias_acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))
    #: (12,) each sole's twist ``J_c v``, rows as `J_c` (m/s, rad/s).
    sole_twists: np.ndarray = field(default_factory=lambda: np.zeros(6 * NUM_SOLES))
    #: (12, n) each swinging sole's joint-space Jacobian with the soles in contact fixed (Eq. (13)
    #: for the swing-foot task, `fixed_sole_task_jacobian` of its rows); zero rows for soles in contact.
    J_swing_bar: np.ndarray | None = None
    load_share: np.ndarray = field(default_factory=lambda: np.ones(NUM_SOLES))  # (2,) each sole's load share, 0 swinging .. 1 full contact

    @property
    def num_joints(self) -> int:
        return self.qdot_j.shape[0]


def com_relative_to_soles(plant, plant_context, sole_frames, q) -> tuple[np.ndarray, list]:
    """``(CoM minus the midpoint of the sole frames' origins, world axes, m; the sole frames'
    poses)`` of ``plant`` at positions ``q`` (set in ``plant_context``)."""
    plant.SetPositions(plant_context, q)
    soles = [frame.CalcPoseInWorld(plant_context) for frame in sole_frames]
    midpoint = np.mean([X.translation() for X in soles], axis=0)
    return plant.CalcCenterOfMassPositionInWorld(plant_context) - midpoint, soles


@dataclass(frozen=True)
class ModelHandles:
    """The frames of ``plant`` that `compute_task_kinematics` reads, looked up once."""

    base_frame: object
    sole_frames: tuple
    world_frame: object
    #: The plant's gravity (world, m/s^2).
    gravity_W: np.ndarray = field(default_factory=GRAVITY_W.copy)

    @staticmethod
    def of(plant: MultibodyPlant, robot: "str | RobotDescription") -> "ModelHandles":
        """The base and sole frames of ``robot`` (a description, or its name) in ``plant``."""
        d = describe(robot)
        return ModelHandles(
            base_frame=plant.GetBodyByName(d.base_body).body_frame(),
            sole_frames=tuple(plant.GetFrameByName(name) for name in d.sole_frames),
            world_frame=plant.world_frame(),
            gravity_W=np.array(plant.gravity_field().gravity_vector(), dtype=float),
        )


_ORIGIN = np.zeros(3)
_ORIGIN.flags.writeable = False


def compute_task_kinematics(
    plant: MultibodyPlant, plant_context, x: np.ndarray, handles: "ModelHandles | RobotDescription | str",
    load_share: np.ndarray = DOUBLE_SUPPORT.load_share, upper_body: "UpperBodyChange | None" = None,
) -> TaskKinematics:
    """Evaluates the `TaskKinematics` of ``plant`` at the state ``x = [q; v]`` (Drake ordering),
    with the soles whose ``load_share`` (NUM_SOLES, in [0, 1]) is above 0 fixed in `J_s_bar`.

    ``upper_body``: the model's base body is evaluated as `UpperBodyChange.new` instead of the
    one ``plant_context`` holds (`UpperBodyChange.built`; `change_upper_body`), without touching
    the context: resetting a body's inertia invalidates the context's caches, which are costly to
    recompute every tick.

    The base quaternion in ``x`` is normalised first (an estimator's quaternion need not be).
    ``handles``: `ModelHandles.of(plant, robot)` (a system keeps its own, to skip the frame
    look-ups), or the robot's description (or its name) to look them up from.
    """
    nq, nv = plant.num_positions(), plant.num_velocities()
    x = np.asarray(x, dtype=float)
    if x.shape != (nq + nv,):
        raise ValueError(f"state_estimate must have {nq + nv} elements, got shape {x.shape}")
    if not np.isfinite(x).all():
        bad = np.flatnonzero(~np.isfinite(x))
        raise ValueError(f"state_estimate must be finite: entries {bad[:6].tolist()} (of {nq} positions, "
                         f"then {nv} velocities) are not")
    q = x[:nq].copy()
    qw, qx, qy, qz = q[0:4].tolist()
    quat_norm = (qw * qw + qx * qx + qy * qy + qz * qz) ** 0.5
    if not quat_norm > 0.0:
        raise ValueError("state_estimate: base quaternion must be finite and non-zero")
    q[0:4] /= quat_norm
    load_share = np.array(load_share, dtype=float)
    if load_share.shape != (NUM_SOLES,) or not ((load_share >= 0.0) & (load_share <= 1.0)).all() \
            or not (load_share > 0.0).any():
        raise ValueError(f"load_share must be {NUM_SOLES} load shares in [0, 1], at least one sole in "
                         f"contact, got {load_share}")
    v = x[nq:]
    plant.SetPositions(plant_context, q)
    plant.SetVelocities(plant_context, v)
    if not isinstance(handles, ModelHandles):
        handles = ModelHandles.of(plant, handles)

    world = handles.world_frame
    kV = JacobianWrtVariable.kV
    # The floating base's v is [w_WB; v_WB] in world: its angular-velocity Jacobian is [I 0] and
    # its orientation the (normalised) quaternion of q, written with w >= 0 like Drake's
    # RotationMatrix::ToQuaternion.
    J_base_angular = np.zeros((3, nv))
    J_base_angular[0, 0] = J_base_angular[1, 1] = J_base_angular[2, 2] = 1.0
    base_quaternion = q[0:4].copy() if q[0] >= 0.0 else -q[0:4]

    J_c = np.empty((6 * NUM_SOLES, nv))
    Jcdot_v = np.empty(6 * NUM_SOLES)
    sole_p = np.empty((NUM_SOLES, 3))
    sole_R = np.empty((NUM_SOLES, 3, 3))
    for k, frame in enumerate(handles.sole_frames):
        r = 6 * k
        J = plant.CalcJacobianSpatialVelocity(plant_context, kV, frame, _ORIGIN, world, world)
        # Drake's [w; v] rows -> the paper's [v; w] (`drake_to_paper_order`).
        J_c[r : r + 3] = J[3:6]
        J_c[r + 3 : r + 6] = J[0:3]
        bias = plant.CalcBiasSpatialAcceleration(plant_context, kV, frame, _ORIGIN, world, world)
        Jcdot_v[r : r + 3] = bias.translational()
        Jcdot_v[r + 3 : r + 6] = bias.rotational()
        X_WS = frame.CalcPoseInWorld(plant_context)
        sole_p[k] = X_WS.translation()
        sole_R[k] = X_WS.rotation().matrix()

    J_com = plant.CalcJacobianCenterOfMassTranslationalVelocity(plant_context, kV, world, world)
    M = plant.CalcMassMatrix(plant_context)
    h = plant.CalcBiasTerm(plant_context) - plant.CalcGravityGeneralizedForces(plant_context)
    mass_kg = plant.CalcTotalMass(plant_context)
    com_position = plant.CalcCenterOfMassPositionInWorld(plant_context)
    com_bias = plant.CalcBiasCenterOfMassTranslationalAcceleration(plant_context, kV, world, world)
    if upper_body is not None:
        # The floating base's q is [quaternion; p_WBo].
        M, h, mass_kg, com_position, J_com, com_bias = change_upper_body(
            M, h, float(mass_kg), com_position, J_com, com_bias, q[4:7].copy(), quat_to_rotation_kernel(q[0:4].copy()),
            v[0:3].copy(), handles.gravity_W, upper_body.built, upper_body.new, upper_body.unit_inertia)
    J_swing_bar = np.zeros((6 * NUM_SOLES, nv - NUM_BASE_VELOCITIES))
    for k in range(NUM_SOLES):
        if load_share[k] <= 0.0:
            rows = slice(6 * k, 6 * k + 6)
            J_swing_bar[rows] = fixed_sole_task_jacobian(np.ascontiguousarray(J_c[rows]), J_c, load_share,
                                                         NUM_BASE_VELOCITIES)
    J_s = np.empty((6, nv))
    J_s[0:3], J_s[3:6] = J_com, J_base_angular
    n_base = NUM_BASE_VELOCITIES
    return TaskKinematics(
        mass_kg=float(mass_kg),
        com_position_m=com_position,
        com_velocity_mps=J_com @ v,
        base_quaternion_wxyz=base_quaternion,
        base_angular_velocity_rps=v[0:3].copy(),
        J_com=J_com,
        J_base_angular=J_base_angular,
        J_c=J_c,
        Jcdot_v=Jcdot_v,
        sole_positions_m=sole_p,
        sole_rotations=sole_R,
        M=np.ascontiguousarray(M),  # C order, as the kernels
        h=h,
        J_s_bar=fixed_sole_task_jacobian(J_s, J_c, load_share, n_base),
        q_j=q[7:],
        qdot_j=x[nq + n_base :].copy(),
        com_bias_acceleration=com_bias,
        sole_twists=J_c @ v,
        J_swing_bar=J_swing_bar,
        load_share=load_share,
    )


class CenterOfMassKinematics(LeafSystem):
    """FK (CoM) block of Fig. 2 on the controller's own model.

    Input ports:
        state_estimate: nq + nv, ``[q; v]`` in Drake ordering (base quaternion first).
        upper_body_parameters (optional): 4, the base body's mass (kg) and CoM (m, base frame),
            from the model adaptation (`model_adaptation.ModelParameterEstimator`). Unconnected:
            the model's own (with ``model_error``).
        contact_state (optional): abstract `ContactState`, each sole's load share. `J_s_bar` of
            Eq. (13) fixes the soles with a share above 0; the distribution weights the soles with
            it (`TaskKinematics.load_share`). Unconnected: `DOUBLE_SUPPORT`.
    Output ports:
        kinematics: abstract `TaskKinematics`, computed once per input change.
        com_position_m: 3, CoM position in world (for logging).
        com_velocity_mps: 3, CoM velocity in world (for logging).

    Args:
        plant: the controller's model (finalized; a floating humanoid from `models.add_robot`).
        robot: its description (or the name of one): the base body and sole frames.
        mass_error: relative error of every body mass of the model (0 = exact model).
        upper_body_mass_fraction, upper_body_com_offset_m: the base body's mass off by this
            fraction (after ``mass_error``) and its CoM moved by this (base frame, m): the model
            errors of ``controller.model_error``.
    """

    def __init__(self, plant: MultibodyPlant, robot: "str | RobotDescription", *, mass_error: float = 0.0,
                 upper_body_mass_fraction: float = 0.0, upper_body_com_offset_m=(0.0, 0.0, 0.0)):
        super().__init__()
        if not plant.is_finalized():
            raise ValueError("CenterOfMassKinematics: the controller plant must be finalized")
        robot = describe(robot)
        bodies = models.base_bodies(plant, robot)
        base = bodies[0]
        if not base.is_floating_base_body() or base.floating_velocities_start_in_v() != 0:
            raise ValueError(
                f"CenterOfMassKinematics: '{robot.base_body}' must be a floating base whose "
                "velocities are the first 6 of v"
            )
        if not mass_error > -1.0:
            raise ValueError(f"mass_error must be > -1, got {mass_error}")
        self._plant = plant
        # Scratch workspace of the model (Drake's own MultibodyPositionToGeometryPose keeps one
        # too): overwritten from the input on every evaluation, it holds no state. The model
        # parameters it carries (the scaled masses) are fixed at construction.
        self._plant_context = plant.CreateDefaultContext()
        scale_body_masses(plant, self._plant_context, 1.0 + mass_error)
        if not upper_body_mass_fraction > -1.0:
            raise ValueError(f"upper_body_mass_fraction must be > -1, got {upper_body_mass_fraction}")
        #: The base body's rotational inertia about its CoM per kg (its shape, kept as its mass changes).
        unit_inertia = central_unit_inertia(bodies, self._plant_context)
        self._unit_inertia = np.ascontiguousarray(unit_inertia.CopyToFullMatrix3())
        m, com = body_mass_and_com(bodies, self._plant_context)
        #: The upper body as the model is built (and stays, without adaptation): [m; p_BoBcm].
        #: The scratch context keeps it; an estimated upper body (the ``upper_body_parameters``
        #: input) is applied to the evaluated terms (`change_upper_body`), not to the context.
        self._upper_body = np.concatenate([[m * (1.0 + upper_body_mass_fraction)],
                                           com + np.asarray(upper_body_com_offset_m, dtype=float)])
        self._upper_body.flags.writeable = False
        set_body_mass_and_com(bodies, self._plant_context, self._upper_body[0], self._upper_body[1:4], unit_inertia)
        self._handles = ModelHandles.of(plant, robot)
        self._joint_names = tuple(robot.joint_names)

        nx = plant.num_positions() + plant.num_velocities()
        self._state_port = self.DeclareVectorInputPort("state_estimate", nx)
        self._body_port = self.DeclareVectorInputPort("upper_body_parameters", 4)
        self._contact_port = self.DeclareAbstractInputPort("contact_state", AbstractValue.Make(DOUBLE_SUPPORT))
        on_input = {self.input_port_ticket(self._state_port.get_index()), self._body_port.ticket(),
                    self._contact_port.ticket()}
        x0 = np.concatenate([plant.GetDefaultPositions(), np.zeros(plant.num_velocities())])
        model_value = AbstractValue.Make(
            compute_task_kinematics(plant, self._plant_context, x0, self._handles)
        )
        self._kinematics_port = self.DeclareAbstractOutputPort(
            "kinematics", model_value.Clone, self._calc_kinematics, prerequisites_of_calc=on_input
        )
        # The logging outputs read the (cached) kinematics port, so they too depend on the input.
        on_kinematics = on_input
        self.DeclareVectorOutputPort(
            "com_position_m", 3, self._calc_com_position, prerequisites_of_calc=on_kinematics
        )
        self.DeclareVectorOutputPort(
            "com_velocity_mps", 3, self._calc_com_velocity, prerequisites_of_calc=on_kinematics
        )

    def plant(self) -> MultibodyPlant:
        return self._plant

    def upper_body(self) -> tuple[float, np.ndarray]:
        """The model's base body as built (with the model errors): ``(mass kg, CoM m, base frame)``."""
        return float(self._upper_body[0]), self._upper_body[1:4].copy()

    def com_relative_to_soles_at(self, q: np.ndarray) -> np.ndarray:
        """The model's CoM minus the midpoint of its sole frames (world axes, m) at positions
        ``q``, with the model as built (its model errors, no estimate)."""
        return com_relative_to_soles(self._plant, self._plant_context, self._handles.sole_frames, q)[0]

    def com_relative_to_soles_at_joints(self, joint_positions_rad) -> np.ndarray:
        """The model's CoM minus the midpoint of its sole frames, in the left sole's axes (the
        world's when the feet stand flat on level ground, whatever the base pose), with the
        robot's joints at ``joint_positions_rad`` (the description's order) and the model as
        built (its model errors, no estimate)."""
        joint_positions_rad = np.asarray(joint_positions_rad, dtype=float)
        if joint_positions_rad.shape != (len(self._joint_names),) or not np.isfinite(joint_positions_rad).all():
            raise ValueError(f"joint positions must be {len(self._joint_names)} finite angles (rad), "
                             f"got {joint_positions_rad}")
        self._plant.SetPositions(self._plant_context, self._plant.GetDefaultPositions())
        for name, angle in zip(self._joint_names, joint_positions_rad):
            self._plant.GetJointByName(name).set_angle(self._plant_context, float(angle))
        q = self._plant.GetPositions(self._plant_context)
        relative, soles = com_relative_to_soles(self._plant, self._plant_context, self._handles.sole_frames, q)
        return soles[0].rotation().matrix().T @ relative

    def upper_body_anchor_at(self, q: np.ndarray) -> UpperBodyAnchor:
        """The model's CoM relative to its soles at positions ``q`` as a function of its upper body
        (`UpperBodyAnchor`), from the model as built."""
        relative, soles = com_relative_to_soles(self._plant, self._plant_context, self._handles.sole_frames, q)
        midpoint = np.mean([X.translation() for X in soles], axis=0)
        X_WB = self._handles.base_frame.CalcPoseInWorld(self._plant_context)
        m, p = self._upper_body[0], self._upper_body[1:4]
        base_position = X_WB.translation() - midpoint
        total = self._plant.CalcTotalMass(self._plant_context)
        return UpperBodyAnchor(
            rest_mass_kg=float(total - m),
            rest_first_moment_kgm=floats(total * relative - m * (base_position + X_WB.rotation().matrix() @ p)),
            base_position_m=floats(base_position), base_rotation=floats(X_WB.rotation().matrix()),
            built_upper_body=self._upper_body.copy())

    def com_and_soles_at(self, q: np.ndarray) -> tuple[np.ndarray, list]:
        """``(the model's CoM (world, m), its sole frames' poses)`` at positions ``q``, with the
        model as built (its model errors, no estimate)."""
        relative, soles = com_relative_to_soles(self._plant, self._plant_context, self._handles.sole_frames, q)
        return relative + np.mean([X.translation() for X in soles], axis=0), soles

    def _calc_kinematics(self, context, output: AbstractValue) -> None:
        x = self._state_port.Eval(context)
        upper_body = None
        if self._body_port.HasValue(context):
            body = self._body_port.Eval(context)
            if not (body.shape == (4,) and np.isfinite(body).all() and body[0] > 0.0):
                raise ValueError(f"upper_body_parameters must be a mass > 0 (kg) and a finite CoM (m), got {body}")
            upper_body = UpperBodyChange(self._upper_body, floats(body), self._unit_inertia)
        load_share = read_contact_state(self._contact_port, context).load_share
        output.set_value(compute_task_kinematics(self._plant, self._plant_context, x, self._handles, load_share,
                                                 upper_body))

    def _calc_com_position(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._kinematics_port.Eval(context).com_position_m)

    def _calc_com_velocity(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._kinematics_port.Eval(context).com_velocity_mps)
