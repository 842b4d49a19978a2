"""Any robot through its description (afc_drake/robot/description.py, afc_drake/robot/models.py): every
shipped description builds the whole closed loop; no module outside the descriptions names a
robot's joint or frame; the in-memory model adjustments are the kinematics Drake would compute;
bad descriptions fail with the key named. TALOS (from example-robot-data) passes the checks our
REEM-C model passes, with its description alone."""

import json
import re
from pathlib import Path

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant

from afc_drake.analysis import metrics as metrics_mod
from afc_drake.plant.config import joint_friction
from afc_drake.robot import models
from afc_drake.robot.description import DescriptionError, describe, shipped_robots
from afc_drake.scenario import ScenarioError, load_scenario
from afc_drake.simulation import simulate

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = shipped_robots()
HUMANOIDS = [r for r in SHIPPED if describe(r).floating]
GRAVITY = 9.81


def test_the_shipped_robots_are_reemc_talos_icub_and_the_arm():
    assert SHIPPED == ["arm3dof", "icub", "reemc_c", "talos"]


@pytest.mark.parametrize("robot", SHIPPED)
def test_every_shipped_description_matches_its_model(robot):
    d = describe(robot)
    plant = MultibodyPlant(0.0)
    info = models.add_robot(plant, d)
    plant.Finalize()
    models.check_joint_order(plant, d)  # the controlled joints are the plant's, in order
    assert info.joint_names == d.joint_names and plant.num_actuators() == len(d.joint_names)
    assert np.all(models.effort_limits(plant, d.joint_names) > 0)
    # Every movable joint the controller does not drive is locked: nothing else moves.
    offset = 7 if d.floating else 0
    assert plant.num_positions() == offset + len(d.joint_names)
    for frame in (d.sole_frames + (d.imu_frame,) if d.floating else (d.end_effector_frame,)):
        assert plant.HasFrameNamed(frame)


# --- no robot names outside the descriptions ------------------------------------------------------


def robot_specific_names() -> set[str]:
    """Every joint, body and frame name a shipped description gives."""
    names = set()
    for robot in SHIPPED:
        d = describe(robot)
        names |= set(d.joint_names) | set(d.locked_joints_rad) | set(d.sole_frames)
        names |= {d.base_body, d.imu_frame, d.end_effector_frame}
    return {n for n in names if n}


def modules_naming(names, files) -> dict:
    pattern = re.compile(r"(?<![\w])(" + "|".join(map(re.escape, sorted(names, key=len, reverse=True))) + r")(?![\w])")
    found = {}
    for path in files:
        hits = sorted(set(pattern.findall(Path(path).read_text())))
        if hits:
            found[str(path)] = hits
    return found


def test_no_module_outside_the_descriptions_names_a_robots_joint_or_frame(tmp_path):
    names = robot_specific_names()
    assert {"leg_left_4_joint", "left_sole_link", "base_link", "imu_link", "arm_end_effector"} <= names
    code = [p for p in (ROOT / "afc_drake").rglob("*.py") if "lcmtypes" not in p.parts]
    assert modules_naming(names, code) == {}
    # The check finds a planted name (in code or a docstring).
    planted = tmp_path / "planted.py"
    planted.write_text('"""Reads the knee."""\nKNEE = "leg_left_4_joint"\n')
    assert modules_naming(names, [planted]) == {str(planted): ["leg_left_4_joint"]}


# --- the in-memory model adjustments --------------------------------------------------------------

TWO_LINKS = """<robot name="two">
  <link name="a"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="b"><inertial><origin xyz="0.1 0.2 0.3"/><mass value="2"/>
    <inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j" type="{kind}"><parent link="a"/><child link="b"/>
    <origin xyz="0.3 -0.1 0.5" rpy="0.4 -0.7 1.1"/><axis xyz="0.2 0.6 -0.77"/>
    <limit lower="-2" upper="2" effort="10" velocity="1"/></joint>
</robot>"""


@pytest.mark.parametrize("kind, value", [("revolute", 0.83), ("revolute", -1.9), ("prismatic", 0.27)])
def test_a_locked_joint_puts_its_child_where_the_joint_at_that_value_does(kind, value):
    import xml.etree.ElementTree as ET  # noqa: PLC0415

    text = TWO_LINKS.format(kind=kind)
    from pydrake.multibody.parsing import Parser  # noqa: PLC0415

    moving = MultibodyPlant(0.0)
    Parser(moving).AddModelsFromString(text, "urdf")
    moving.WeldFrames(moving.world_frame(), moving.GetFrameByName("a"))
    moving.Finalize()
    ctx = moving.CreateDefaultContext()
    moving.SetPositions(ctx, [value])
    X_expected = moving.GetFrameByName("b").CalcPoseInWorld(ctx)

    root = ET.fromstring(text)
    models._lock_joint(root.find("joint"), value)
    locked = MultibodyPlant(0.0)
    Parser(locked).AddModelsFromString(ET.tostring(root, encoding="unicode"), "urdf")
    locked.WeldFrames(locked.world_frame(), locked.GetFrameByName("a"))
    locked.Finalize()
    assert locked.num_positions() == 0
    X = locked.GetFrameByName("b").CalcPoseInWorld(locked.CreateDefaultContext())
    assert X.IsNearlyEqualTo(X_expected, 1e-12)


def test_an_unlisted_joint_is_locked_at_zero_or_its_nearest_limit():
    import xml.etree.ElementTree as ET  # noqa: PLC0415

    joint = ET.fromstring('<joint name="j" type="revolute"><limit lower="0.1" upper="2"/></joint>')
    assert models.lock_position(joint, None) == 0.1
    assert models.lock_position(joint, -0.5) == -0.5  # a requested angle is the description's
    assert models.lock_position(ET.fromstring('<joint type="continuous"/>'), None) == 0.0


def test_talos_locks_its_upper_body_in_half_sitting_and_weighs_what_its_urdf_says():
    d = describe("talos")
    plant = MultibodyPlant(0.0)
    models.add_robot(plant, d)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    assert plant.CalcTotalMass(context) == pytest.approx(93.3357, abs=1e-3)  # sum of its <inertial> masses
    q = models.standing_positions(plant, context, d)
    # half_sitting of its srdf: the base 1.01927 m above the soles.
    assert q[6] == pytest.approx(1.01927, abs=1e-4)
    # The arms hang beside the torso, held where the description says (shoulder pitch 0.25847).
    hand = plant.GetBodyByName("arm_left_7_link").EvalPoseInWorld(context).translation()
    assert 0.15 < hand[1] < 0.45 and hand[2] > q[6] - 0.2


# --- clear errors ---------------------------------------------------------------------------------


def copy_description(tmp_path, robot, edit) -> Path:
    text = (models.MODELS_DIR / robot / "robot.yaml").read_text()
    path = tmp_path / f"{robot}_edited.yaml"
    path.write_text(edit(text.replace("package://afc_drake_models/", str(models.MODELS_DIR) + "/")))
    return path


def test_a_description_given_by_path_runs_like_the_shipped_one(tmp_path):
    path = copy_description(tmp_path, "reemc_c", lambda t: t)
    scenario = load_scenario(ROOT / "diagrams/humanoid_stand_check.yaml", f"duration: 0.2\nplant: {{robot: {path}}}")
    shipped = load_scenario(ROOT / "diagrams/humanoid_stand_check.yaml", "duration: 0.2")
    a, *_ = simulate(scenario, progress=False)
    b, *_ = simulate(shipped, progress=False)
    np.testing.assert_array_equal(a["ground_truth_state_si"], b["ground_truth_state_si"])


@pytest.mark.parametrize("edit, key", [
    (lambda t: t.replace("leg_left_4_joint,", "leg_left_44_joint,", 1), "leg_left_44_joint"),
    (lambda t: t.replace("imu_frame: imu_link", "imu_frame: imu_lnk"), "imu_frame"),
    (lambda t: t.replace("hung_base_height_m: 1.2", "hung_base_height_m: 1.2\nhung_height: 1.0"), "hung_height: unknown key"),
    (lambda t: t.replace("knee, ankle_pitch", "knee, ankle_pitch, ankle_pitch", 1), "legs.roles"),
    (lambda t: t.replace("x_m: [-0.08, 0.13]", "x_m: [0.13, -0.08]", 1), "feet.left.x_m"),
    (lambda t: t.replace("torque_per_amp_nm: 9.36", "torque_per_amp_nm: -9.36", 1), "drives.leg_left_4_joint.torque_per_amp_nm"),
    (lambda t: t.replace("  leg_right_6_joint:", "  leg_right_7_joint:", 1), "drives"),
])
def test_a_bad_description_names_the_key(tmp_path, edit, key):
    path = copy_description(tmp_path, "reemc_c", edit)
    from afc_drake.simulation import make_station  # noqa: PLC0415

    # What the description alone shows fails at load (ScenarioError); what needs the model file
    # (joint and frame names) when the robot is built (DescriptionError); both name file and key.
    with pytest.raises((ScenarioError, DescriptionError), match=re.escape(key)) as error:
        make_station(load_scenario(ROOT / "diagrams/humanoid_stand_check.yaml", f"plant: {{robot: {path}}}"))
    assert str(path) in str(error.value)


def test_a_model_in_a_package_that_is_not_installed_says_which_to_install(tmp_path):
    path = copy_description(tmp_path, "talos", lambda t: t.replace("installed://example-robot-data/", "installed://no-such-robot-data/"))
    with pytest.raises(DescriptionError, match=r"needs the Python package 'no-such-robot-data'.*pip install"):
        models.add_robot(MultibodyPlant(0.0), str(path))


def test_an_unknown_robot_lists_the_shipped_ones():
    with pytest.raises(ScenarioError, match=r"plant\.robot: unknown robot 'humanoid'; shipped: arm3dof, icub, reemc_c, talos"):
        load_scenario(None, "plant: {robot: humanoid}")


# --- the whole closed loop for every shipped robot ------------------------------------------------


#: Each humanoid's own shipped squat scenario (its compensator tuning is the robot's).
OWN_SQUAT = {"reemc_c": "squat.yaml", "talos": "talos_squat.yaml", "icub": "icub_squat.yaml"}


@pytest.mark.closed_loop
@pytest.mark.parametrize("robot", SHIPPED)
def test_the_whole_closed_loop_runs_for_every_shipped_robot(robot):
    """Humanoids: the Fig. 2 balance controller on the EKF with hosm, standing 1.5 s; the soles
    carry the weight. The arm: the Fig. 4 task-space loop, 1.5 s."""
    if describe(robot).floating:
        scenario = load_scenario(ROOT / "diagrams" / OWN_SQUAT[robot],  # standing: no squat cycle
                                 f"duration: 1.5\nplant: {{robot: {robot}}}\ncontroller: {{reference: {{cycles: 0}}}}\n"
                                 "logging: {baseline_compensator: ''}")
    else:
        scenario = load_scenario(ROOT / "diagrams/manipulator_3dof.yaml", "duration: 1.5")
    log, wall, _, station, _ = simulate(scenario, progress=False)
    assert "error" not in log and log["complete"]
    m = metrics_mod.compute(scenario, log, wall, station)
    if describe(robot).floating:
        assert not m["fell"]
        forces = np.asarray(log["sole_contact_forces_n"])[-50:]
        mass = station.plant.CalcTotalMass(station.plant.CreateDefaultContext())
        np.testing.assert_allclose((forces[:, 2] + forces[:, 5]) / (mass * GRAVITY), 1.0, atol=0.03)
    else:
        assert m["z_rmse_m"] < 0.01


# --- TALOS with its description alone -------------------------------------------------------------

TALOS_SQUAT = ROOT / "diagrams/talos_squat.yaml"


def talos_run(text=""):
    scenario = load_scenario(TALOS_SQUAT, "logging: {baseline_compensator: ''}\n" + text)
    log, wall, _, station, _ = simulate(scenario, progress=False)
    return metrics_mod.compute(scenario, log, wall, station)


@pytest.mark.closed_loop
def test_frictionless_talos_on_ground_truth_tracks_the_squat():
    """Issue 16 item 2: no friction, the true state, no compensation."""
    m = talos_run("plant: {friction_scale: 0.0}\ncontroller: {state_source: ground_truth, compensator: none}")
    print({k: m[k] for k in ("com_z_rmse_m", "base_tilt_max_rad", "foot_slip_max_m", "min_active_contacts")})
    assert not m["fell"]
    assert m["com_z_rmse_m"] <= 0.5e-3
    assert m["base_tilt_max_rad"] <= 0.01
    assert m["foot_slip_max_m"] <= 1e-3
    assert m["min_active_contacts"] == 8


@pytest.fixture(scope="module")
def talos_modes():
    return {mode: talos_run(f"controller: {{compensator: {mode}}}") for mode in ("none", "hosm", "oracle")}


@pytest.mark.closed_loop
def test_talos_squat_hosm_beats_no_compensation_and_nears_the_oracle(talos_modes):
    """Issue 16 item 1 on the EKF (the README table has all five modes from afc-compare)."""
    none, hosm, oracle = (talos_modes[k] for k in ("none", "hosm", "oracle"))
    assert not any(m["fell"] for m in talos_modes.values())
    assert hosm["com_z_rmse_m"] <= 0.15 * none["com_z_rmse_m"]
    assert hosm["com_z_rmse_m"] <= 2.0 * oracle["com_z_rmse_m"]


@pytest.mark.closed_loop
def test_talos_ekf_tracks_the_true_base_through_the_squat(talos_modes):
    hosm = talos_modes["hosm"]
    assert hosm["ekf_position_rmse_m"] <= 5e-3
    assert hosm["ekf_velocity_rmse_mps"] <= 0.02
    assert hosm["ekf_tilt_rmse_rad"] <= 5e-3


@pytest.mark.closed_loop
def test_talos_stands_five_seconds_under_a_joint_pd_hold():
    """The plant check of REEM-C (test_station), on TALOS's description."""
    scenario = load_scenario(ROOT / "diagrams/humanoid_stand_check.yaml",
                             "plant: {robot: talos, initial: {hip_pitch_rad: -0.411354, knee_rad: 0.859395}}")
    log, _, _, station, _ = simulate(scenario, progress=False)
    assert "error" not in log
    t = np.asarray(log["time_s"])
    x = np.asarray(log["ground_truth_state_si"])
    assert np.max(np.abs(x[:, 6] - x[0, 6])) < 0.02
    forces = np.asarray(log["sole_contact_forces_n"])
    settled = t >= 0.1
    assert np.all(forces[settled, 6] == 8)
    weight = station.plant.CalcTotalMass(station.plant.CreateDefaultContext()) * GRAVITY
    np.testing.assert_allclose((forces[settled, 2] + forces[settled, 5]) / weight, 1.0, atol=0.02)
    assert forces[settled][:, [2, 5]].min() > 0.3 * weight


@pytest.mark.closed_loop
@pytest.mark.parametrize("robot", ["talos", "icub"])
def test_friction_identified_on_the_hung_robot(tmp_path, robot):
    """afc-identify on the hung TALOS and iCub: the Coulomb friction of every leg joint within
    25 % of the plant's (the description's drive table)."""
    from conftest import IDENTIFICATION_TEXT  # noqa: PLC0415

    from afc_drake.apps.identify import identify_main  # noqa: PLC0415

    text = IDENTIFICATION_TEXT
    assert identify_main([str(ROOT / "diagrams" / f"{robot}_identification.yaml"), "--out", str(tmp_path), "--no-progress",
                          "--scenario-text", text]) == 0
    fit = json.loads((tmp_path / "friction_fit.json").read_text())["joints"]
    scenario = load_scenario(ROOT / "diagrams" / f"{robot}_identification.yaml", text)
    joints = describe(robot).joint_names
    truth = dict(zip(joints, joint_friction(scenario.plant, joints)))
    assert sorted(fit) == sorted(joints)
    errors = {j: f["coulomb_nm"] / truth[j].coulomb_nm - 1.0 for j, f in fit.items()}
    print(errors)
    assert all(abs(e) <= 0.25 for e in errors.values()), errors


@pytest.mark.closed_loop
def test_icub_squats_with_hosm_well_below_none_and_the_oracle():
    """iCub (28 kg, 11 N m ankle rolls) squats its shipped squat on the EKF with no gain key:
    nobody falls, hosm's CoM height error at most 0.15x the uncompensated one and at most 2x the
    oracle's (issue 34)."""
    errors = {}
    for mode in ("none", "hosm", "oracle"):
        scenario = load_scenario(ROOT / "diagrams/icub_squat.yaml",
                                 f"{{controller: {{compensator: {mode}}}, logging: {{baseline_compensator: ''}}}}")
        log, wall, _, station, _ = simulate(scenario, progress=False)
        m = metrics_mod.compute(scenario, log, wall, station)
        assert not m["fell"], mode
        errors[mode] = m["com_z_rmse_m"]
    print(errors)
    assert errors["hosm"] <= 0.15 * errors["none"] and errors["hosm"] <= 2.0 * errors["oracle"]
