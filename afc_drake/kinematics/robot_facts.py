"""The physical facts of a robot that its default gains are derived from (docs/equations.md,
"Gains from the robot description").

:func:`robot_facts` reads them once from the description and the controller's own model plant
(`model_plant.make_model_plant`): the total mass, the centroidal rotational inertia at the
description's standing pose (the composite rigid body about the CoM, joints locked), each
controlled joint's inertia (the mass-matrix diagonal at that pose plus the rotor's reflected
``rotor * N^2``), effort limits and the drive table's friction levels. Each block config's
``resolve`` function (`balance.centroidal_config.resolve_centroidal`,
`friction.compensator.resolve_compensator`) turns its robot-independent keys into numbers with
them.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.tree import BodyIndex

from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.numerics.constants import GRAVITY_MPS2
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
        }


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
    # The mass matrix includes the actuators' reflected rotor inertia (rotor * N^2).
    diagonal = np.diag(plant.CalcMassMatrix(context))
    velocity = models.joint_velocity_indices(plant, d.joint_names)
    return RobotFacts(
        mass_kg=mass,
        centroidal_inertia_kgm2=tuple(tuple(float(x) for x in row) for row in inertia),
        joint_names=tuple(d.joint_names),
        joint_inertia_kgm2=tuple(float(diagonal[i]) for i in velocity),
        effort_limit_nm=tuple(float(x) for x in models.effort_limits(plant, d.joint_names)),
        coulomb_nm=tuple(float(d.drives[j].friction.coulomb_nm) for j in d.joint_names),
        viscous_nms_per_rad=tuple(float(d.drives[j].friction.viscous_nms_per_rad) for j in d.joint_names),
    )
