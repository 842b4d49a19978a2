"""The physical facts of a robot that its default gains are derived from (docs/equations.md,
"Gains from the robot description").

:func:`robot_facts` reads them once from the description and the controller's own model plant
(`model_plant.make_model_plant`): the total mass, the centroidal rotational inertia at the
description's standing pose (the composite rigid body about the CoM, joints locked), each
controlled joint's inertia (the mass-matrix diagonal at that pose plus the rotor's reflected
``rotor * N^2``) and the largest joint mobility with both soles fixed, effort limits and the
drive table's friction levels. Each block config's
``resolve`` function (`balance.centroidal_config.resolve_centroidal`,
`friction.compensator.resolve_compensator`) turns its robot-independent keys into numbers with
them.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.tree import BodyIndex

from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.numerics.constants import GRAVITY_MPS2
from afc_drake.numerics.small_linalg import constrained_inverse_inertia
from afc_drake.robot import models
from afc_drake.robot.description import RobotDescription, describe


@dataclass(frozen=True)
class RobotFacts:
    """What the gain rules read about one robot (SI units; joint vectors in the description's
    joint order)."""

    #: Total mass of the model, kg.
    mass_kg: float
    #: Centroidal rotational inertia at the standing pose (world axes, about the CoM), kg m^2,
    #: 3 x 3 as nested tuples; zeros for a fixed-base robot.
    centroidal_inertia_kgm2: tuple = ((0.0,) * 3,) * 3
    #: The controlled joints.
    joint_names: tuple = ()
    #: Each joint's inertia at the standing pose: mass-matrix diagonal plus rotor * N^2, kg m^2.
    joint_inertia_kgm2: tuple = ()
    #: Effort limits, N m.
    effort_limit_nm: tuple = ()
    #: The drive table's LuGre Coulomb levels, N m, and viscous coefficients, N m s/rad.
    coulomb_nm: tuple = ()
    viscous_nms_per_rad: tuple = ()
    #: A swinging sole's apparent mass (kg) and rotational inertia (kg m^2) at the standing pose,
    #: the other sole fixed: the smallest eigenvalue of the translational and of the rotational
    #: block of the sole's operational-space inertia ``(J_S P J_S^T)^-1`` (`swing_sole_inertia`),
    #: the lighter sole and direction; zero for a fixed-base robot.
    swing_sole_mass_kg: float = 0.0
    swing_sole_inertia_kgm2: float = 0.0
    #: The largest joint mobility at the standing pose with both soles fixed (a fixed-base robot:
    #: the largest diagonal entry of M^-1 over its joints), 1/(kg m^2): the velocity change per
    #: N m s of torque impulse on the most mobile joint of the standing robot
    #: (`stance_mobility`); zero: unknown.
    stance_mobility_max_per_kgm2: float = 0.0

    @property
    def weight_n(self) -> float:
        """m g, N."""
        return self.mass_kg * GRAVITY_MPS2

    @property
    def tipping_inertia_kgm2(self) -> float:
        """The smaller of the centroidal inertia's roll and pitch moments (world x, y), kg m^2:
        the axes the robot tips about; a scalar orientation gain sized on it gives no horizontal
        axis a higher closed-loop frequency than the one asked for."""
        inertia = np.asarray(self.centroidal_inertia_kgm2)
        return float(min(inertia[0, 0], inertia[1, 1]))

    @property
    def max_coulomb_nm(self) -> float:
        """The largest Coulomb level of the drive table, N m (0 without joints)."""
        return float(max(self.coulomb_nm, default=0.0))

    def as_dict(self) -> dict:
        """The facts as plain numbers (for ``metrics.json``)."""
        return {
            "mass_kg": self.mass_kg,
            "weight_n": self.weight_n,
            "centroidal_inertia_kgm2": [list(row) for row in self.centroidal_inertia_kgm2],
            "tipping_inertia_kgm2": self.tipping_inertia_kgm2,
            "joint_inertia_kgm2": dict(zip(self.joint_names, self.joint_inertia_kgm2)),
            "effort_limit_nm": dict(zip(self.joint_names, self.effort_limit_nm)),
            "max_coulomb_nm": self.max_coulomb_nm,
            "swing_sole_mass_kg": self.swing_sole_mass_kg,
            "swing_sole_inertia_kgm2": self.swing_sole_inertia_kgm2,
            "stance_mobility_max_per_kgm2": self.stance_mobility_max_per_kgm2,
        }


def _sole_jacobians(plant, context, sole_frames) -> list:
    """Each sole frame's spatial velocity Jacobian (6 x nv, world, w.r.t. v) at ``context``."""
    from pydrake.multibody.tree import JacobianWrtVariable  # noqa: PLC0415

    return [plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, plant.GetFrameByName(f), np.zeros(3),
                                              plant.world_frame(), plant.world_frame()) for f in sole_frames]


def swing_sole_inertia(plant, context, sole_frames) -> tuple[float, float]:
    """``(apparent mass kg, apparent rotational inertia kg m^2)`` of a swinging sole at the pose
    in ``context``, with the other sole fixed: for each sole S, ``Lambda = (J_S P J_S^T)^-1``
    with ``P = M^-1 - M^-1 J_o^T (J_o M^-1 J_o^T)^-1 J_o M^-1`` (J_o the fixed sole's spatial
    Jacobian); the smallest eigenvalue of Lambda's translational and rotational blocks, the
    smaller over both soles: the lightest direction a swing-foot impedance acts on."""
    M_inv = np.linalg.inv(plant.CalcMassMatrix(context))
    J = _sole_jacobians(plant, context, sole_frames)
    masses, inertias = [], []
    for swing, fixed in ((J[0], J[1]), (J[1], J[0])):
        P = constrained_inverse_inertia(M_inv, fixed)
        Lam = np.linalg.inv(swing @ P @ swing.T)  # rows [w; v], Drake's spatial order
        inertias.append(float(np.linalg.eigvalsh(0.5 * (Lam[:3, :3] + Lam[:3, :3].T))[0]))
        masses.append(float(np.linalg.eigvalsh(0.5 * (Lam[3:, 3:] + Lam[3:, 3:].T))[0]))
    return min(masses), min(inertias)


def stance_mobility(plant, context, sole_frames, joint_velocity_indices) -> np.ndarray:
    """Each joint's mobility (1/(kg m^2)) at the pose in ``context`` with the soles of
    ``sole_frames`` fixed: the joint rows of ``diag(M^-1 - M^-1 J^T (J M^-1 J^T)^-1 J M^-1)``, J
    the soles' stacked spatial Jacobians (no soles: ``diag(M^-1)``)."""
    M_inv = np.linalg.inv(plant.CalcMassMatrix(context))
    mobility = M_inv
    if sole_frames:
        mobility = constrained_inverse_inertia(M_inv, np.vstack(_sole_jacobians(plant, context, sole_frames)))
    return np.diag(mobility)[list(joint_velocity_indices)].copy()


def robot_facts(robot: "str | RobotDescription") -> RobotFacts:
    """The `RobotFacts` of ``robot`` (a description, or its name or path), from the controller's
    nominal model plant at the description's standing pose (a fixed-base robot: its default
    pose)."""
    d = describe(robot)
    plant = make_model_plant(d)
    context = plant.CreateDefaultContext()
    if d.floating:
        plant.SetPositions(context, models.standing_positions(plant, context, d))
    bodies = [BodyIndex(i) for i in range(1, plant.num_bodies())]
    mass = float(plant.CalcTotalMass(context))
    inertia = np.zeros((3, 3))
    if d.floating:
        com = plant.CalcCenterOfMassPositionInWorld(context)
        spatial = plant.CalcSpatialInertia(context, plant.world_frame(), bodies)
        inertia = spatial.Shift(com).CalcRotationalInertia().CopyToFullMatrix3()
    sole_mass, sole_inertia = swing_sole_inertia(plant, context, d.sole_frames) if d.floating else (0.0, 0.0)
    # The mass matrix includes the actuators' reflected rotor inertia (rotor * N^2).
    diagonal = np.diag(plant.CalcMassMatrix(context))
    velocity = models.joint_velocity_indices(plant, d.joint_names)
    mobility = stance_mobility(plant, context, d.sole_frames if d.floating else (), velocity)
    return RobotFacts(
        mass_kg=mass,
        centroidal_inertia_kgm2=tuple(tuple(float(x) for x in row) for row in inertia),
        joint_names=tuple(d.joint_names),
        joint_inertia_kgm2=tuple(float(diagonal[i]) for i in velocity),
        effort_limit_nm=tuple(float(x) for x in models.effort_limits(plant, d.joint_names)),
        coulomb_nm=tuple(float(d.drives[j].friction.coulomb_nm) for j in d.joint_names),
        viscous_nms_per_rad=tuple(float(d.drives[j].friction.viscous_nms_per_rad) for j in d.joint_names),
        swing_sole_mass_kg=sole_mass,
        swing_sole_inertia_kgm2=sole_inertia,
        stance_mobility_max_per_kgm2=float(np.max(mobility)),
    )
