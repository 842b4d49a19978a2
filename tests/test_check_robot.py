"""afc-check-robot (afc_drake.apps.check_robot): the shipped robots pass; a description with a
sole frame off the foot, a base body that is not the floating base, a pose with the CoM outside
the soles, or gains the rate cannot close fails, naming the check and the cause."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from afc_drake.apps.check_robot import check_main, sampled_pd_spectral_radius

REEMC_YAML = Path("models/reemc_c/robot.yaml")


def described(tmp_path, change) -> str:
    """REEM-C's description with ``change(dict)`` applied, written to ``tmp_path``."""
    data = yaml.safe_load(REEMC_YAML.read_text())
    change(data)
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def report(capsys, *args) -> tuple[int, dict]:
    """Exit status and {check name: line} of one afc-check-robot run."""
    code = check_main(list(args))
    lines = capsys.readouterr().out.splitlines()
    return code, {line[6:24].strip(): line for line in lines if line[:4] in ("PASS", "FAIL", "SKIP")}


@pytest.mark.parametrize("robot", ["reemc_c", "talos"])
def test_the_shipped_robots_pass_the_static_checks(capsys, robot):
    code, checks = report(capsys, robot, "--static-only")
    assert code == 0, checks
    assert [name for name, line in checks.items() if line.startswith("PASS")] == [
        "load", "sole frames", "standing pose", "support", "standing torques", "gains", "loop margins"]


def test_a_sole_frame_off_the_foot_fails_naming_the_frame_and_the_foot(tmp_path, capsys):
    path = described(tmp_path, lambda d: d["feet"]["left"].update(frame="leg_left_3_link"))
    code, checks = report(capsys, path, "--static-only")
    assert code == 1
    assert checks["sole frames"].startswith("FAIL") and "leg_left_3_link" in checks["sole frames"]
    assert "leg_left_6_link" in checks["sole frames"]
    assert checks["frictionless stand"].startswith("SKIP")


def test_a_base_body_that_does_not_float_fails_naming_the_floating_one(tmp_path, capsys):
    path = described(tmp_path, lambda d: d.update(base_body="leg_left_1_link"))
    code, checks = report(capsys, path, "--static-only")
    assert code == 1
    assert checks["load"].startswith("FAIL") and "floating base is 'base_link'" in checks["load"]


def test_a_pose_with_the_com_outside_the_soles_fails(capsys):
    code, checks = report(capsys, "reemc_c", "--static-only", "--scenario-text",
                          "{plant: {initial: {hip_pitch_rad: -1.2, knee_rad: 0.3}}}")
    assert code == 1 and checks["support"].startswith("FAIL") and "outside the support polygon" in checks["support"]


def test_gains_the_rate_cannot_close_fail_naming_the_loop(capsys):
    code, checks = report(capsys, "reemc_c", "--static-only", "--scenario-text",
                          "{controller: {centroidal: {kd_orientation_nms_per_rad: 2000.0}}}")
    assert code == 1
    line = checks["loop margins"]
    assert line.startswith("FAIL") and "orientation cannot be closed" in line and "CoM" not in line.split(";")[1]


def test_an_unreadable_description_is_a_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exited:
        check_main([str(tmp_path / "missing.yaml")])
    assert exited.value.code == 2
    assert "missing.yaml" in capsys.readouterr().err


# The sampled loop (check 5) against what can be derived by hand.

def test_pure_damping_is_stable_below_two_and_unstable_above():
    # kp = 0, no delay: v_{k+1} = (1 - kd T / I) v_k and x integrates (eigenvalue 1).
    for ratio in (0.5, 1.5, 2.5, 3.0):
        radius = sampled_pd_spectral_radius(0.0, ratio * 4.0 / 0.01, 4.0, 0.01)
        assert radius == pytest.approx(max(1.0, abs(1.0 - ratio)), rel=1e-9)


def test_a_fast_sampled_loop_decays_as_the_continuous_one():
    # I x'' = -kp x - kd x' at 1 kHz: each tick shrinks the state by exp(-kd T / 2 I) (underdamped).
    inertia, kp, kd, period = 2.0, 800.0, 8.0, 1e-4
    assert sampled_pd_spectral_radius(kp, kd, inertia, period) == pytest.approx(np.exp(-kd * period / (2 * inertia)), rel=1e-4)


def test_a_delay_costs_margin():
    without = sampled_pd_spectral_radius(1000.0, 200.0, 3.0, 0.005)
    assert sampled_pd_spectral_radius(1000.0, 200.0, 3.0, 0.005, delay_s=0.001) > without
    with pytest.raises(ValueError):
        sampled_pd_spectral_radius(1.0, 1.0, 1.0, 0.005, delay_s=0.005)


@pytest.mark.closed_loop
def test_reemc_passes_every_check_including_the_two_stands(capsys):
    code, checks = report(capsys, "reemc_c")
    assert code == 0, checks
    assert checks["frictionless stand"].startswith("PASS") and checks["full-stack stand"].startswith("PASS")
