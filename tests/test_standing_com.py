"""The humanoid's centre of mass standing, against a computation that does not use Drake.

The URDF (models/reemc_c/reemc_c.urdf) is read as XML: every link's mass and inertial origin,
every joint's origin (and, for a revolute joint, its rotation about its axis), composed from the
pelvis down at the given joint angles. The mass-weighted mean of the inertial origins, relative to
the midpoint of the sole frames, is the standing CoM; Drake's must be the same, and the model's
is 0.863 m above the soles with straight legs (the REEM-C facts' 0.839 m for the 68.6 kg
description, raised by the 17.4 kg added low in the torso: tests/test_models.py).
"""

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant

from afc_drake.robot import models
from afc_drake.robot.description import describe

REEMC = describe("reemc_c")

#: CoM height above the soles with straight legs (m), from the URDF (computed below; 0.86340).
STRAIGHT_LEG_COM_HEIGHT_M = 0.8634


def transform(origin) -> np.ndarray:
    """4 x 4 homogeneous transform of a URDF ``<origin xyz rpy>`` (identity if absent)."""
    T = np.eye(4)
    if origin is not None:
        T[:3, :3] = RollPitchYaw([float(v) for v in origin.get("rpy", "0 0 0").split()]).ToRotationMatrix().matrix()
        T[:3, 3] = [float(v) for v in origin.get("xyz", "0 0 0").split()]
    return T


def urdf_com_above_sole_midpoint(angles: dict) -> tuple[np.ndarray, float]:
    """(CoM minus sole midpoint in the pelvis frame (m), total mass (kg)) from the URDF's XML, with
    the revolute joints at ``angles`` (rad; others 0)."""
    root = ET.parse(models.MODELS_DIR / "reemc_c" / "reemc_c.urdf").getroot()
    parent_of = {}
    for joint in root.findall("joint"):
        T = transform(joint.find("origin"))
        if joint.get("type") == "revolute":
            axis = np.array([float(v) for v in joint.find("axis").get("xyz").split()])
            R = np.eye(4)
            R[:3, :3] = AngleAxis(angles.get(joint.get("name"), 0.0), axis / np.linalg.norm(axis)).rotation()
            T = T @ R
        else:
            assert joint.get("type") == "fixed"
        parent_of[joint.find("child").get("link")] = (joint.find("parent").get("link"), T)

    def pose(link):  # X_BL, B the pelvis (the root link)
        if link not in parent_of:
            return np.eye(4)
        parent, T = parent_of[link]
        return pose(parent) @ T

    mass, moment = 0.0, np.zeros(3)
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is not None:
            m = float(inertial.find("mass").get("value"))
            mass += m
            moment += m * (pose(link.get("name")) @ transform(inertial.find("origin")))[:3, 3]
    soles = [pose(name)[:3, 3] for name in REEMC.sole_frames]
    return moment / mass - 0.5 * (soles[0] + soles[1]), mass


@pytest.fixture(scope="module")
def plant():
    plant = MultibodyPlant(0.0)
    models.add_robot(plant, "reemc_c")
    plant.Finalize()
    return plant


@pytest.mark.parametrize("hip, knee", [(0.0, 0.0), (-0.3, 0.6), (-0.5, 1.0)])
def test_drakes_standing_com_is_the_urdfs(plant, hip, knee):
    """`standing_positions` (soles level, their midpoint at the origin, pelvis upright): Drake's
    CoM in world is the URDF's CoM relative to the sole midpoint, to rounding."""
    context = plant.CreateDefaultContext()
    models.standing_positions(plant, context, "reemc_c", hip_pitch_rad=hip, knee_rad=knee)
    angles = {f"leg_{side}_{k}_joint": value for side in ("left", "right")
              for k, value in ((3, hip), (4, knee), (5, -(hip + knee)))}
    expected, mass = urdf_com_above_sole_midpoint(angles)
    assert plant.CalcTotalMass(context) == pytest.approx(mass, rel=1e-12)
    np.testing.assert_allclose(plant.CalcCenterOfMassPositionInWorld(context), expected, atol=1e-9)


def test_standing_com_height_with_straight_legs(plant):
    """0.863 m above the soles (within 2 mm: the REEM-C description's 0.839 m would fail), over
    the feet."""
    context = plant.CreateDefaultContext()
    models.standing_positions(plant, context, "reemc_c", hip_pitch_rad=0.0, knee_rad=0.0)
    com = plant.CalcCenterOfMassPositionInWorld(context)
    assert urdf_com_above_sole_midpoint({})[0][2] == pytest.approx(STRAIGHT_LEG_COM_HEIGHT_M, abs=1e-4)
    assert com[2] == pytest.approx(STRAIGHT_LEG_COM_HEIGHT_M, abs=0.002)
    assert abs(com[0]) < 0.02 and abs(com[1]) < 0.01  # above the feet
