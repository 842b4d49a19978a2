"""Loading robots whose URDFs are laid out as the field's are (issue 34, items 2-5): a massless
root link welded to the pelvis is one rigid base whichever of the two the description names; a
wrong base names the model's floating base; a sole frame given as a body plus an offset is added
to every plant and carries the contact points; the standing pose as per-joint angles or solved by
inverse kinematics (level soles at z = 0, CoM over their centre), checked; iCub, the third shipped
robot, loads with its URDF's mass, joint order, a standing pose on its soles and static torques
within its effort limits. The test URDFs are built here, in tmp_path, from our REEM-C model."""

import re

import numpy as np
import pytest
import yaml
from pydrake.math import RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from afc_drake.controllers.joint_hold import static_holding_torque
from afc_drake.kinematics.com_kinematics import CenterOfMassKinematics
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.kinematics.upper_body import body_mass_and_com, set_body_mass_and_com
from afc_drake.robot import models, resources, standing
from afc_drake.robot.description import DescriptionError, describe, shipped_robots

REEMC_URDF = models.MODELS_DIR / "reemc_c" / "reemc_c.urdf"
PELVIS_MASS_KG = 63.4903  # reemc_c.urdf's base_link <inertial>
ROOT_OFFSET = "0.01 -0.02 0.05"  # the massless root's pose of the pelvis (any)


def write_description(tmp_path, edit=None, *, robot="reemc_c", urdf=None, name="edited") -> str:
    """A copy of ``robot``'s description in tmp_path (its model by absolute path, or ``urdf``),
    with ``edit(data)`` applied to its YAML mapping."""
    data = yaml.safe_load((models.MODELS_DIR / robot / "robot.yaml").read_text())
    data["model"] = str(urdf or models.model_path(describe(robot)))
    if edit is not None:
        edit(data)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def massless_root_urdf(tmp_path) -> str:
    """REEM-C's model with its pelvis renamed ``pelvis`` and a massless ``base_link`` as the root,
    welded to it (the layout of many published URDFs)."""
    text = re.sub(r'"base_link"', '"pelvis"', REEMC_URDF.read_text())
    root = (f'<link name="base_link"/>\n  <joint name="root_to_pelvis" type="fixed"><parent link="base_link"/>'
            f'<child link="pelvis"/><origin xyz="{ROOT_OFFSET}" rpy="0 0 0"/></joint>\n  ')
    text = text.replace('<link name="pelvis">', root + '<link name="pelvis">', 1)
    path = tmp_path / "massless_root.urdf"
    path.write_text(text)
    return str(path)


def finalized(description) -> MultibodyPlant:
    plant = MultibodyPlant(0.0)
    models.add_robot(plant, description)
    plant.Finalize()
    models.check_joint_order(plant, description)
    return plant


# --- item 2: bases as URDFs have them -------------------------------------------------------------


@pytest.mark.parametrize("base_body", ["pelvis", "base_link"])
def test_a_massless_root_welded_to_the_pelvis_is_one_rigid_base(tmp_path, base_body):
    urdf = massless_root_urdf(tmp_path)
    path = write_description(tmp_path, lambda d: d.update(base_body=base_body), urdf=urdf)
    d = describe(path)
    plant = finalized(d)
    assert plant.GetBodyByName(base_body).is_floating_base_body()
    bodies = models.base_bodies(plant, d)
    assert bodies[0].name() == base_body and {b.name() for b in bodies} >= {"pelvis", "base_link"}
    context = plant.CreateDefaultContext()
    mass, com = body_mass_and_com(bodies, context)
    assert mass == pytest.approx(PELVIS_MASS_KG, abs=1e-9)  # pelvis + the massless root
    # The composite's CoM is the pelvis's, in the named body's frame.
    pelvis = plant.GetBodyByName("pelvis")
    p_W = pelvis.EvalPoseInWorld(context).multiply(pelvis.CalcSpatialInertiaInBodyFrame(context).get_com())
    np.testing.assert_allclose(bodies[0].EvalPoseInWorld(context).multiply(com), p_W, atol=1e-12)
    # The balance controller's model reads the composite (a massless base_link raised before).
    model = make_model_plant(d)
    kinematics = CenterOfMassKinematics(model, d)
    assert kinematics.upper_body()[0] == pytest.approx(PELVIS_MASS_KG, abs=1e-9)
    # Changing the composite's mass and CoM changes the composite.
    set_body_mass_and_com(bodies, context, 50.0, com + [0.01, 0.0, 0.0])
    mass, moved = body_mass_and_com(bodies, context)
    assert mass == pytest.approx(50.0) and np.allclose(moved, com + [0.01, 0.0, 0.0], atol=1e-12)
    # The robot stands on it as on the original model: the same standing CoM.
    context = plant.CreateDefaultContext()
    q = models.standing_positions(plant, context, d)
    reference = finalized(describe("reemc_c"))
    rc = reference.CreateDefaultContext()
    models.standing_positions(reference, rc, "reemc_c")
    plant.SetPositions(context, q)
    np.testing.assert_allclose(plant.CalcCenterOfMassPositionInWorld(context),
                               reference.CalcCenterOfMassPositionInWorld(rc), atol=1e-9)


def test_a_base_body_that_is_not_the_floating_base_names_the_floating_base(tmp_path):
    urdf = massless_root_urdf(tmp_path)
    path = write_description(tmp_path, lambda d: d.update(base_body="leg_left_3_link"), urdf=urdf)
    with pytest.raises(DescriptionError, match=r"base_body: 'leg_left_3_link' is not the model's floating base"
                                               r".*the floating base is 'base_link'.*leg_left_1_joint"):
        models.add_robot(MultibodyPlant(0.0), describe(path))
    path = write_description(tmp_path, lambda d: d.update(base_body="no_such_link"), urdf=urdf, name="missing")
    with pytest.raises(DescriptionError, match="base_body: the model has no link 'no_such_link'"):
        models.add_robot(MultibodyPlant(0.0), describe(path))


def test_the_shipped_robots_bases_are_their_base_bodies_alone():
    """REEM-C and TALOS: nothing is welded to the base in their files (TALOS's upper body hangs
    from locked joints, which stay out of the base), so their base mass is the base body's."""
    for robot in ("reemc_c", "talos"):
        d = describe(robot)
        plant = finalized(d)
        assert models.base_bodies(plant, d)[0].name() == d.base_body
        context = plant.CreateDefaultContext()
        M = plant.GetBodyByName(d.base_body).CalcSpatialInertiaInBodyFrame(context)
        mass, com = body_mass_and_com(models.base_bodies(plant, d), context)
        assert mass == M.get_mass() and np.array_equal(com, M.get_com())


# --- item 3: sole frames anywhere -----------------------------------------------------------------


def ankle_soles(d):
    """REEM-C's soles described from the ankle links: the sole frame 0.117 m below them."""
    d["feet"]["contact"] = "corners"
    d["feet"]["left"].update(frame="leg_left_6_link", offset_xyz_m=[0.0, 0.0, -0.117])
    d["feet"]["right"].update(frame="leg_right_6_link", offset_xyz_m=[0.0, 0.0, -0.117])


def test_a_sole_frame_given_as_a_body_and_an_offset_carries_the_contact_points(tmp_path):
    d = describe(write_description(tmp_path, ankle_soles))
    assert d.sole_frames == ("left_sole", "right_sole")
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    models.add_robot(plant, d)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    q = models.standing_positions(plant, context, d)
    # The added frame is where the model's own sole frame is, and the contact points are at
    # its rectangle's corners (their spheres' bottoms on the sole plane).
    inspector = scene_graph.model_inspector()
    for side, frame, model_sole in zip(("left", "right"), d.sole_frames, ("left_sole_link", "right_sole_link")):
        X_WS = plant.GetFrameByName(frame).CalcPoseInWorld(context)
        assert X_WS.IsNearlyEqualTo(plant.GetFrameByName(model_sole).CalcPoseInWorld(context), 1e-12)
        body = plant.GetFrameByName(frame).body()
        X_WB = body.EvalPoseInWorld(context)
        points = sorted(tuple(np.round(X_WB.multiply(inspector.GetPoseInFrame(g).translation()), 12))
                        for g in plant.GetCollisionGeometriesForBody(body) if side in inspector.GetName(g))
        expected = sorted(tuple(np.round(X_WS.multiply(c + [0, 0, models.CONTACT_SPHERE_RADIUS_M]), 12))
                          for c in d.sole_corners(side))
        np.testing.assert_allclose(points, expected, atol=1e-12)
    assert q[6] > 0.5
    # Every plant built from the description has the frame: the controller's, the hung one.
    for model in (make_model_plant(d), make_model_plant(d, hung=True)):
        assert all(model.HasFrameNamed(f) for f in d.sole_frames)


def test_a_sole_offset_with_a_rotation_and_a_name(tmp_path):
    def edit(d):
        ankle_soles(d)
        d["feet"]["left"].update(offset_rpy_rad=[0.0, 0.0, 0.3], name="lsole")
    d = describe(write_description(tmp_path, edit))
    plant = finalized(d)
    context = plant.CreateDefaultContext()
    X = plant.GetFrameByName("lsole").CalcPose(context, plant.GetFrameByName("left_sole_link"))
    assert X.translation() == pytest.approx([0, 0, 0], abs=1e-12)
    assert X.rotation().ToRollPitchYaw().yaw_angle() == pytest.approx(0.3)


@pytest.mark.parametrize("edit, message", [
    (lambda d: (ankle_soles(d), d["feet"]["left"].update(frame="no_ankle")), "feet.left.frame: the model has no body or frame 'no_ankle'"),
    (lambda d: d["feet"]["right"].update(frame="no_sole"), "feet.right.frame: the model has no frame 'no_sole'"),
    (lambda d: (ankle_soles(d), d["feet"]["left"].update(name="leg_left_5_link")), "feet.left.name: the model already has a frame"),
    (lambda d: d["feet"]["left"].update(offset_xyz_m=[0.0, 0.0]), "feet.left.offset_xyz_m: must have 3 elements"),
])
def test_a_bad_sole_frame_is_named(tmp_path, edit, message):
    with pytest.raises(DescriptionError, match=re.escape(message)):
        finalized(describe(write_description(tmp_path, edit)))


# --- item 4: the standing posture -----------------------------------------------------------------


def standing_of(plant, d):
    context = plant.CreateDefaultContext()
    q = models.standing_positions(plant, context, d)
    soles = [plant.GetFrameByName(f).CalcPoseInWorld(context) for f in d.sole_frames]
    centre = np.mean([X.multiply(c) for X, side in zip(soles, ("left", "right"))
                      for c in [[np.mean(d.sole_rectangle_m(side)[:2]), np.mean(d.sole_rectangle_m(side)[2:]), 0.0]]],
                     axis=0)
    return q, soles, plant.CalcCenterOfMassPositionInWorld(context), centre


def test_the_standing_ik_puts_the_soles_level_on_the_ground_and_the_com_over_their_centre(tmp_path):
    reemc = describe("reemc_c")
    plant = finalized(reemc)
    q_bend, _, com_bend, _ = standing_of(plant, reemc)
    height = float(com_bend[2])
    d = describe(write_description(tmp_path, lambda data: data.update(standing={"com_height_m": height})))
    q, soles, com, centre = standing_of(plant, d)
    for X in soles:
        assert X.translation()[2] == pytest.approx(0.0, abs=1e-9)
        assert X.rotation().IsNearlyIdentity(1e-9)
    np.testing.assert_allclose(com[:2], centre[:2], atol=1e-3)
    assert com[2] == pytest.approx(height, abs=1e-9)
    # Compared to today's bend at the same height: the same stance width, the knees bent about as
    # much, the base level; the hips and ankles move the CoM over the soles' centre.
    knees = [plant.GetJointByName(reemc.leg_joint(s, "knee")).position_start() for s in ("left", "right")]
    assert q[knees] == pytest.approx(q_bend[knees], abs=0.1)
    assert abs(com_bend[0] - centre[0]) > 1e-3  # today's pose does not centre it
    assert q[:4] == pytest.approx([1, 0, 0, 0], abs=1e-9)


def test_per_joint_standing_angles_give_todays_bend(tmp_path):
    reemc = describe("reemc_c")
    angles = {}
    for side in ("left", "right"):
        angles.update({reemc.leg_joint(side, "hip_pitch"): -0.3, reemc.leg_joint(side, "knee"): 0.6,
                       reemc.leg_joint(side, "ankle_pitch"): -0.3})
    d = describe(write_description(tmp_path, lambda data: data.update(standing={"joint_positions_rad": angles})))
    plant = finalized(reemc)
    np.testing.assert_allclose(standing_of(plant, d)[0], standing_of(plant, reemc)[0], atol=1e-12)


@pytest.mark.parametrize("posture, message", [
    ({"com_height_m": 2.0}, "standing.com_height_m: no standing pose with level soles puts the CoM 2.0 m"),
    ({"com_height_m": 0.3}, "standing.com_height_m: the standing pose needs"),
    ({"joint_positions_rad": {"leg_left_4_joint": 0.6}}, "standing.joint_positions_rad: the left sole"),
    ({"hip_pitch_rad": -0.3, "com_height_m": 0.8}, "standing: give either hip_pitch_rad/knee_rad"),
    ({"joint_positions_rad": {"torso_joint": 0.1}}, "standing.joint_positions_rad: joint(s) ['torso_joint']"),
])
def test_an_unreachable_or_unbalanced_standing_pose_is_named(tmp_path, posture, message):
    path = write_description(tmp_path, lambda data: data.update(standing=posture))
    with pytest.raises(DescriptionError, match=re.escape(message)):
        d = describe(path)
        plant = finalized(d)
        models.standing_positions(plant, plant.CreateDefaultContext(), d)


def test_a_standing_pose_with_the_com_outside_the_soles_is_named(tmp_path):
    def edit(data):
        data["feet"]["left"]["x_m"] = [0.2, 0.3]
        data["feet"]["right"]["x_m"] = [0.2, 0.3]
    d = describe(write_description(tmp_path, edit))
    plant = finalized(d)
    with pytest.raises(DescriptionError, match="standing.hip_pitch_rad/knee_rad: .* outside the soles' support polygon"):
        models.standing_positions(plant, plant.CreateDefaultContext(), d)
    assert standing.support_margin_m(np.array([[0, 0], [1, 0], [1, 1], [0, 1]]), [0.5, 0.25]) == pytest.approx(0.25)


def test_a_bend_override_of_a_solved_standing_is_refused():
    d = describe("icub")
    plant = finalized(d)
    with pytest.raises(DescriptionError, match="plant.initial.hip_pitch_rad/knee_rad"):
        models.standing_positions(plant, plant.CreateDefaultContext(), d, hip_pitch_rad=-0.3, knee_rad=0.6)


# --- item 5: iCub ---------------------------------------------------------------------------------


def test_icub_loads_with_its_urdfs_mass_and_joint_order():
    d = describe("icub")
    plant = finalized(d)  # the joint-order check
    assert plant.CalcTotalMass(plant.CreateDefaultContext()) == pytest.approx(28.3469, abs=1e-3)
    assert d.joint_names[:6] == ("l_hip_pitch", "l_hip_roll", "l_hip_yaw", "l_knee", "l_ankle_pitch", "l_ankle_roll")
    assert plant.num_positions() == 7 + 12
    # Its root link is a massless base_link welded to root_link: one base, the pelvis's mass.
    bodies = models.base_bodies(plant, d)
    assert [b.name() for b in bodies] == ["root_link", "base_link"]
    assert body_mass_and_com(bodies, plant.CreateDefaultContext())[0] == pytest.approx(4.72)
    np.testing.assert_array_equal(models.effort_limits(plant, d.joint_names[:6]), [84, 84, 40, 30, 24, 11])


def test_icub_stands_on_its_soles_within_its_effort_limits():
    d = describe("icub")
    plant = finalized(d)
    q, soles, com, centre = standing_of(plant, d)
    for X in soles:
        assert X.translation()[2] == pytest.approx(0.0, abs=1e-9)
        # Flat, turned half a turn (to its URDF's 3.14159 rad): iCub's pelvis frame points backwards
        # (x back, z up), and the base keeps the orientation the controller holds.
        R = X.rotation().matrix()
        assert R[2, 2] == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(R, RotationMatrix.MakeZRotation(np.pi).matrix(), atol=1e-5)
    assert q[:4] == pytest.approx([1, 0, 0, 0], abs=1e-12)
    np.testing.assert_allclose(com, centre + [0, 0, d.standing.com_height_m], atol=1e-6)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    corners = standing.sole_corners_in_world(plant, context, d)
    assert standing.support_margin_m(corners[:, :2], com[:2]) > 0.02
    # Its knees bend to negative angles (DH-style frames), within their range.
    knee = plant.GetJointByName("l_knee")
    assert knee.position_lower_limits()[0] < q[knee.position_start()] < -0.3
    tau = static_holding_torque(plant, context, d)
    assert np.all(np.abs(tau) < 0.8 * models.effort_limits(plant, d.joint_names))
    # The bottom of its squat too (the CoM its squat depth lower).
    low = describe(write_description_with(d, com_height_m=d.standing.com_height_m - d.squat.depth_m))
    q_low = models.standing_positions(plant, context, low)
    assert np.all(np.abs(static_holding_torque(plant, context, low)) < models.effort_limits(plant, d.joint_names))
    assert q_low[knee.position_start()] < q[knee.position_start()]


def write_description_with(d, **posture):
    import dataclasses  # noqa: PLC0415

    return dataclasses.replace(d, standing=dataclasses.replace(d.standing, **posture))


def test_icub_ships_with_its_scenarios():
    assert "icub" in shipped_robots()
    assert {"icub_squat", "icub_walk"} <= set(resources.scenario_names())
