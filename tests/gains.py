"""Resolved block configs for the unit tests that build a block without a scenario: the derived
gains (afc_drake.controllers.gains) turned into numbers for REEM-C (centroidal, swing foot), or for a drive table whose
largest Coulomb level is 7.5 N m (the compensator's bounds 15 N m and 20 N m s/rad)."""

import functools

from afc_drake.balance.centroidal_config import CentroidalPdConfig, resolve_centroidal
from afc_drake.friction.compensator import CompensatorConfig, resolve_compensator
from afc_drake.kinematics.robot_facts import RobotFacts, robot_facts
from afc_drake.locomotion.swing_foot import SwingFootConfig, resolve_swing_foot

#: A drive table for the compensator alone: largest Coulomb level 7.5 N m.
FRICTION_FACTS = RobotFacts(mass_kg=1.0, coulomb_nm=(7.5,))


@functools.cache
def reemc_facts() -> RobotFacts:
    return robot_facts("reemc_c")


def centroidal(**changes) -> CentroidalPdConfig:
    """``CentroidalPdConfig(**changes)`` resolved for REEM-C."""
    return resolve_centroidal(CentroidalPdConfig(**changes), reemc_facts())


def compensator(**changes) -> CompensatorConfig:
    """``CompensatorConfig(**changes)`` resolved for `FRICTION_FACTS`."""
    return resolve_compensator(CompensatorConfig(**changes), FRICTION_FACTS)


def swing_foot(**changes) -> SwingFootConfig:
    """``SwingFootConfig(**changes)`` resolved for REEM-C."""
    return resolve_swing_foot(SwingFootConfig(**changes), reemc_facts())
