"""The robot models: what the URDF says matches REEM-C's public figures."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant

from afc_drake.robot import models
from afc_drake.robot.description import describe

REEMC = describe("reemc_c")

REPO = Path(__file__).resolve().parent.parent

# REEM-C's published leg effort limits (N m), joints 1..6.
EFFORT_NM = [42.7, 64.0, 55.7, 138.3, 80.9, 64.0]


@pytest.fixture(scope="module")
def humanoid():
    plant = MultibodyPlant(0.0)
    info = models.add_robot(plant, "reemc_c")
    plant.Finalize()
    return plant, info


def test_generated_urdf_is_current():
    result = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "generate_models.py"), "--check"],
        capture_output=True, text=True,
    )
    assert result.returncode == 0, result.stderr


def test_twelve_actuated_joints_with_reemc_names(humanoid):
    plant, _ = humanoid
    actuated = [plant.get_joint_actuator(a).joint().name() for a in plant.GetJointActuatorIndices()]
    assert actuated == list(REEMC.joint_names)
    assert actuated[0] == "leg_left_1_joint" and actuated[-1] == "leg_right_6_joint"
    assert plant.num_positions() == 7 + 12 and plant.num_velocities() == 6 + 12


def test_total_mass_is_86_kg(humanoid):
    plant, _ = humanoid
    assert plant.CalcTotalMass(plant.CreateDefaultContext()) == pytest.approx(86.0, abs=0.5)


def test_effort_limits_match_facts(humanoid):
    plant, _ = humanoid
    limits = models.effort_limits(plant, REEMC.joint_names)
    np.testing.assert_allclose(limits, EFFORT_NM * 2)


def test_standing_com_height_with_straight_legs(humanoid):
    """Facts: 0.839 m above the sole for the 68.6 kg description. Our extra 17.4 kg sits in the
    pelvis/lower torso (box centred 0.10 m above the pelvis origin), which raises the CoM to
    about 0.863 m; the issue allows 5 cm."""
    plant, _ = humanoid
    context = plant.CreateDefaultContext()
    models.standing_positions(plant, context, "reemc_c", hip_pitch_rad=0.0, knee_rad=0.0)
    com = plant.CalcCenterOfMassPositionInWorld(context)
    assert com[2] == pytest.approx(0.839, abs=0.05)
    assert abs(com[0]) < 0.02 and abs(com[1]) < 0.01  # above the feet


def test_eight_sole_contact_points_in_sole_plane():
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig  # noqa: PLC0415
    from pydrake.systems.framework import DiagramBuilder  # noqa: PLC0415

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), builder)
    models.add_robot(plant, "reemc_c")
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    points = 0
    for side, frame_name in zip(("left", "right"), REEMC.sole_frames):
        body = plant.GetFrameByName(frame_name).body()
        X_BF = plant.GetFrameByName(frame_name).GetFixedPoseInBodyFrame()
        corners = []
        for gid in plant.GetCollisionGeometriesForBody(body):
            shape = inspector.GetShape(gid)
            r = shape.radius()
            X_FG = X_BF.inverse() @ inspector.GetPoseInFrame(gid)
            lowest = X_FG.translation() - [0, 0, r]
            assert lowest[2] == pytest.approx(0.0, abs=1e-9), "contact point not in the sole plane"
            corners.append(lowest)
            points += 1
        corners = np.array(sorted(map(tuple, corners)))
        np.testing.assert_allclose(corners, np.array(sorted(map(tuple, REEMC.sole_corners(side)))), atol=1e-9)
        size = corners.max(axis=0) - corners.min(axis=0)
        np.testing.assert_allclose(size[:2], [0.21, 0.14], atol=1e-9)
    assert points == 8


def test_joint_axes_and_sign_conventions(humanoid):
    """Facts sec. 2: hip pitch < 0 swings the leg forward, knee > 0 bends it, ankle pitch < 0
    lifts the toes, hip roll > 0 moves the foot toward +y."""
    plant, _ = humanoid
    context = plant.CreateDefaultContext()
    sole = plant.GetFrameByName("left_sole_link")

    def sole_pose(**angles):
        q = plant.GetDefaultPositions().copy()
        for name, value in angles.items():
            q[plant.GetJointByName(name).position_start()] = value
        plant.SetPositions(context, q)
        return sole.CalcPoseInWorld(context)

    p0 = sole_pose().translation()
    assert sole_pose(leg_left_3_joint=-0.3).translation()[0] > p0[0] + 0.1
    assert sole_pose(leg_left_2_joint=0.2).translation()[1] > p0[1] + 0.1
    bent = sole_pose(leg_left_3_joint=-0.3, leg_left_4_joint=0.6, leg_left_5_joint=-0.3)
    assert bent.translation()[2] > p0[2] + 0.02 and abs(bent.translation()[0] - p0[0]) < 1e-9
    toes = sole_pose(leg_left_5_joint=-0.2).rotation().matrix() @ [1, 0, 0]
    assert toes[2] > 0.19
    assert p0[2] == pytest.approx(-0.86053, abs=1e-6)


def test_second_parser_agrees_on_mass_and_com(humanoid):
    """Pinocchio (a peer tool) reads the same file to the same mass and CoM."""
    pin = pytest.importorskip("pinocchio")
    plant, _ = humanoid
    model = pin.buildModelFromUrdf(str(models.MODELS_DIR / "reemc_c" / "reemc_c.urdf"), pin.JointModelFreeFlyer())
    data = model.createData()
    q = pin.neutral(model)
    com_pin = pin.centerOfMass(model, data, q)
    assert pin.computeTotalMass(model) == pytest.approx(86.0, abs=1e-6)
    context = plant.CreateDefaultContext()
    np.testing.assert_allclose(com_pin, plant.CalcCenterOfMassPositionInWorld(context), atol=1e-9)
    joint_names = [n for n in model.names if n.startswith("leg_")]
    assert joint_names == list(REEMC.joint_names)


def test_arm_has_three_revolute_joints_and_reaches():
    plant = MultibodyPlant(0.0)
    models.add_robot(plant, "arm3dof")
    plant.Finalize()
    assert plant.num_positions() == 3 and plant.num_actuators() == 3
    context = plant.CreateDefaultContext()
    ee = plant.GetFrameByName(describe("arm3dof").end_effector_frame)
    assert ee.CalcPoseInWorld(context).translation() == pytest.approx([0.65, 0.0, 0.2])
    assert plant.CalcTotalMass(context) == pytest.approx(4.7)


URDFS = {
    "reemc_c": models.MODELS_DIR / "reemc_c" / "reemc_c.urdf",
    "arm3dof": models.MODELS_DIR / "arm3dof" / "arm3dof.urdf",
}


def _visuals_by_link(urdf_path):
    """link name -> list of the rgba of its visuals, resolving named materials as URDF does."""
    import xml.etree.ElementTree as ET  # noqa: PLC0415

    robot = ET.parse(urdf_path).getroot()
    named = {m.get("name"): m.find("color").get("rgba") for m in robot.findall("material")}
    out = {}
    for link in robot.findall("link"):
        colours = []
        for visual in link.findall("visual"):
            material = visual.find("material")
            assert material is not None and material.get("name"), f"{link.get('name')}: unnamed material"
            colour = material.find("color")
            colours.append(colour.get("rgba") if colour is not None else named[material.get("name")])
        if colours:
            out[link.get("name")] = colours
    return out


@pytest.mark.parametrize("robot", sorted(URDFS))
def test_urdf_materials_are_named_and_urdfdom_keeps_every_visual(robot, capfd):
    """urdfdom (Pinocchio, ROS) rejects a <material> without a name and drops that link's
    visual. Every material is named (defined once at the robot's top), Pinocchio builds one
    visual geometry per <visual> of every link with the material's colour, and says nothing."""
    pin = pytest.importorskip("pinocchio")
    path = URDFS[robot]
    expected = _visuals_by_link(path)
    capfd.readouterr()
    model, _, visual = pin.buildModelsFromUrdf(str(path), str(models.MODELS_DIR))
    err = capfd.readouterr().err
    assert "material" not in err.lower() and "error" not in err.lower(), err
    got = {}
    for g in visual.geometryObjects:
        got.setdefault(model.frames[g.parentFrame].name, []).append(g.meshColor)
    assert sorted(got) == sorted(expected)
    for link, colours in expected.items():
        assert len(got[link]) == len(colours), link
        for rgba, colour in zip(colours, got[link]):
            np.testing.assert_allclose(colour, [float(x) for x in rgba.split()], atol=1e-6)


def test_drake_parses_the_models_silently_with_the_material_colours(capfd):
    """Drake reads the named materials (colours as defined at the robot's top), no warning."""
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig  # noqa: PLC0415
    from pydrake.systems.framework import DiagramBuilder  # noqa: PLC0415

    capfd.readouterr()
    for robot in ("reemc_c", "arm3dof"):
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), builder)
        models.add_robot(plant, robot)
        plant.Finalize()
        inspector = scene_graph.model_inspector()
        expected = _visuals_by_link(URDFS[robot])
        for link, colours in expected.items():
            ids = plant.GetVisualGeometriesForBody(plant.GetBodyByName(link))
            illustrated = [g for g in ids if inspector.GetIllustrationProperties(g) is not None]
            assert len(illustrated) == len(colours), link
            for gid, rgba in zip(illustrated, colours):
                diffuse = inspector.GetIllustrationProperties(gid).GetProperty("phong", "diffuse")
                np.testing.assert_allclose(diffuse.rgba, [float(x) for x in rgba.split()], atol=1e-6)
    captured = capfd.readouterr()
    assert "warn" not in (captured.err + captured.out).lower(), captured.err
