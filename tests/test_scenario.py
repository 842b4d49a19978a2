"""Scenario files: every shipped file loads; bad input fails naming the key."""

import subprocess
import sys
from pathlib import Path

import pytest

from afc_drake.scenario import CONTROLLER_KINDS, ScenarioError, load_scenario

REPO = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("path", sorted((REPO / "diagrams").glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_scenarios_load(path):
    scenario = load_scenario(path)
    assert scenario.duration > 0


@pytest.mark.parametrize(
    "text, key",
    [
        ("durration: 3.0", "durration"),  # unknown key
        ("plant: {frictionscale: 1.0}", "plant.frictionscale"),  # unknown nested key
        ("duration: three", "duration"),  # wrong type
        ("plant: {friction_scale: [1, 2]}", "plant.friction_scale"),  # wrong type
        ("random_seed: 0.5", "random_seed"),
        ("plant: {friction: {leg_left_4_joint: {coulomb_nm: -2.0, stiction_nm: 3.0}}}",
         "plant.friction.leg_left_4_joint.coulomb_nm"),  # negative friction parameter
        ("plant: {friction: {leg_left_4_joint: {sigma0_nm_per_rad: -1.0}}}",
         "plant.friction.leg_left_4_joint.sigma0_nm_per_rad"),
        ("plant: {friction: {knee: {coulomb_nm: 2.0}}}", "plant.friction.knee"),  # unknown joint
        ("plant: {friction_scale: -1.0}", "plant.friction_scale"),
        ("controller: {compensator: hosmm}", "controller.compensator"),
        ("controller: {state_source: truth}", "controller.state_source"),
        ("controller: {rate_hz: 5000.0}", "controller.rate_hz"),
        ("plant: {actuator: {torque_factor_error_per_joint: {leg_left_9_joint: 0.1}}}",
         "plant.actuator.torque_factor_error_per_joint"),
        ("plant: {imu: {accelerometer: {sigma: -0.1}}}", "plant.imu.accelerometer.sigma"),
        # non-finite numbers inside lists and mappings
        ("plant: {pushes: [{start_s: 1.0, impulse_ns: [0.0, .nan, 0.0]}]}", "plant.pushes[0].impulse_ns[1]"),
        ("plant: {initial: {joint_positions_rad: {leg_left_4_joint: .inf}}}",
         "plant.initial.joint_positions_rad.leg_left_4_joint"),
        ("controller: {extra_torque_nm: {leg_left_4_joint: -.inf}}", "controller.extra_torque_nm.leg_left_4_joint"),
        ("{plant: {hung: true}, controller: {kind: identification, excitation: {min_speed_radps: -0.1}}}",
         "controller.excitation.min_speed_radps"),
        ("{plant: {hung: true}, controller: {kind: identification, excitation: {reversal_exclusion_s: 1.5}}}",
         "controller.excitation.reversal_exclusion_s"),
        ("{plant: {hung: true}, controller: {kind: identification, compensator_gains: {implicit_direction: true}}}",
         "controller.compensator_gains.implicit_direction"),
        ("controller: {compensator_gains: {implicit_response_factor: 0.0}}",
         "controller.compensator_gains.implicit_response_factor"),
    ],
)
def test_bad_scenario_names_the_key(text, key):
    with pytest.raises(ScenarioError) as error:
        load_scenario(None, text)
    assert str(error.value).startswith(key), str(error.value)


def test_scenario_text_merges_over_the_file():
    scenario = load_scenario(REPO / "diagrams" / "humanoid_stand_check.yaml", "duration: 1.5\nplant: {friction_scale: 0.0}")
    assert scenario.duration == 1.5 and scenario.plant.friction_scale == 0.0
    assert scenario.controller.kind == "joint_pd_hold" and scenario.plant.robot == "reemc_c"  # kept from the file


def test_every_controller_kind_has_a_builder():
    from afc_drake.controllers.build import CONTROLLER_BUILDERS  # noqa: PLC0415

    assert set(CONTROLLER_KINDS) == set(CONTROLLER_BUILDERS)


def test_cli_reports_a_bad_key_without_a_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("duration: 1.0\nplant: {friction: {leg_left_1_joint: {coulomb_nm: -3.0}}}\n")
    result = subprocess.run(
        [sys.executable, "-c", "from afc_drake.apps.simulate import simulate_main; simulate_main()", str(bad), "--out", str(tmp_path)],
        capture_output=True, text=True,
    )
    assert result.returncode == 2
    assert "plant.friction.leg_left_1_joint.coulomb_nm" in result.stderr
    assert "Traceback" not in result.stderr


def test_a_friction_override_keeps_the_joints_other_parameters():
    scenario = load_scenario(None, "plant: {friction: {leg_left_4_joint: {coulomb_nm: 3.0}}}")
    knee = scenario.plant.friction["leg_left_4_joint"]
    assert knee.coulomb_nm == 3.0
    assert knee.stiction_nm == 9.5 and knee.viscous_nms_per_rad == 5.0  # models/reemc_c/drives.yaml
    assert scenario.plant.friction["leg_left_1_joint"].coulomb_nm == 6.0
    arm = load_scenario(None, "plant: {robot: arm3dof, friction: {arm_joint_1: {viscous_nms_per_rad: 0.5}}}")
    assert arm.plant.friction["arm_joint_1"].coulomb_nm == 2.5 and "leg_left_4_joint" not in arm.plant.friction
