"""Gains from the robot description (docs/equations.md, "Gains from the robot description"):
each rule gives the loop the robot-independent behaviour it names, for any robot, and a light
robot stands with no gain key."""

import dataclasses
import re

import numpy as np
import pytest
import yaml

from afc_drake.balance.centroidal_config import CentroidalPdConfig, resolve_centroidal
from afc_drake.balance.centroidal_pd import orientation_error
from afc_drake.controllers.gains import derived_gains, resolve_gains
from afc_drake.friction.compensator import CompensatorConfig, resolve_compensator
from afc_drake.kinematics.robot_facts import RobotFacts, robot_facts
from afc_drake.locomotion.contact_schedule import (
    ContactDetectionConfig,
    ContactScheduler,
    resolve_contact_detection,
)
from afc_drake.numerics.constants import GRAVITY_MPS2
from afc_drake.robot.models import MODELS_DIR
from afc_drake.scenario import load_scenario

SQUAT = "diagrams/squat.yaml"


def facts(mass_kg=86.0, inertia=(11.0, 10.0, 1.6), coulomb=(2.5, 7.5)) -> RobotFacts:
    return RobotFacts(mass_kg=mass_kg, centroidal_inertia_kgm2=tuple(
        tuple(inertia[i] if i == j else 0.0 for j in range(3)) for i in range(3)),
        joint_names=tuple(f"j{i}" for i in range(len(coulomb))), coulomb_nm=tuple(coulomb))


def second_order(kp: float, kd: float, inertia: float) -> tuple[float, float]:
    """(natural frequency, damping ratio) of ``inertia x'' = -kp x - kd x'`` from its poles."""
    poles = np.linalg.eigvals([[0.0, 1.0], [-kp / inertia, -kd / inertia]])
    w = float(np.abs(poles[0]))
    return w, float(-poles[0].real / w)


@pytest.mark.parametrize("mass_kg", [20.0, 33.0, 86.0, 150.0])
def test_the_com_loop_has_the_requested_frequency_and_damping_for_any_mass(mass_kg):
    """``m a = -K_PC e - K_DC v`` (Eq. (6)'s linear rows: Pdot = m a) closes at w, zeta."""
    config = resolve_centroidal(CentroidalPdConfig(com_frequency_radps=12.0, com_damping_ratio=0.7,
                                                   com_horizontal_frequency_radps=3.0), facts(mass_kg))
    np.testing.assert_allclose(second_order(config.kp_com_n_per_m, config.kd_com_ns_per_m, mass_kg), (12.0, 0.7))
    np.testing.assert_allclose(
        second_order(config.kp_com_horizontal_n_per_m, config.kd_com_horizontal_ns_per_m, mass_kg), (3.0, 0.7))


@pytest.mark.parametrize("inertia", [(11.0, 10.0, 1.6), (2.0, 3.0, 0.5), (40.0, 35.0, 8.0)])
def test_the_orientation_loop_has_the_requested_frequency_on_the_tipping_axis(inertia):
    """The torque of Eq. (6)'s angular rows for a small tilt about each horizontal axis,
    ``-2 K_PO eta eps - K_DO omega``, on the robot's centroidal inertia about that axis: the
    softer (larger) axis closes at most at the requested frequency, the tipping axis exactly."""
    config = resolve_centroidal(CentroidalPdConfig(orientation_frequency_radps=8.0, orientation_damping_ratio=0.9),
                                facts(inertia=inertia))
    kp, kd = config.kp_orientation_nm_per_rad, config.kd_orientation_nms_per_rad
    closed = []
    for axis in (0, 1):
        angle = 1e-6
        q = np.zeros(4)
        q[0], q[1 + axis] = np.cos(angle / 2), np.sin(angle / 2)
        eta, eps = orientation_error(q, np.array([1.0, 0.0, 0.0, 0.0]))
        stiffness = -(-2.0 * kp * eta * eps[axis]) / angle
        closed.append(second_order(stiffness, kd, inertia[axis]))
    tipping = int(np.argmin(inertia[:2]))
    np.testing.assert_allclose(closed[tipping], (8.0, 0.9), rtol=1e-6)
    assert closed[1 - tipping][0] <= 8.0 * (1 + 1e-9)


@pytest.mark.parametrize("scale", [0.25, 1.0, 3.0])
def test_the_compensator_bounds_and_rates_scale_with_the_friction_table(scale):
    base = resolve_compensator(CompensatorConfig(), facts(coulomb=(2.5, 7.5)))
    # REEM-C's table (largest Coulomb level 7.5 N m) gives the squat's and the walk's tuned values.
    assert (base.theta_c_max_nm, base.theta_s_max, base.gamma_c, base.gamma_s) == pytest.approx((15.0, 8.0, 1000.0, 100.0))
    assert base.theta_c_max_nm_by_joint == {} and base.theta_s_max_by_joint == {}
    # bounds_per_joint: each joint's bounds from its own level (j0's is a third of j1's).
    own = resolve_compensator(CompensatorConfig(bounds_per_joint=True), facts(coulomb=(2.5, 7.5)))
    assert own.theta_c_max_nm_by_joint == pytest.approx({"j0": 5.0, "j1": 15.0})
    assert own.theta_s_max_by_joint == pytest.approx({"j0": 8.0 / 3.0, "j1": 8.0})
    assert (own.theta_c_max_nm, own.gamma_c) == pytest.approx((15.0, 1000.0))
    scaled = resolve_compensator(CompensatorConfig(), facts(coulomb=(2.5 * scale, 7.5 * scale)))
    for name in ("theta_c_max_nm", "theta_s_max", "gamma_c", "gamma_s"):
        assert getattr(scaled, name) == pytest.approx(scale * getattr(base, name))


def test_a_given_bound_wins_and_leaves_the_rates_to_the_table():
    config = resolve_compensator(CompensatorConfig(theta_c_max_nm=5.0, gamma_s=30.0), facts())
    assert (config.theta_c_max_nm, config.theta_s_max, config.gamma_c, config.gamma_s) == pytest.approx((5.0, 8.0, 1000.0, 30.0))
    # A given bound is every joint's; a joint's own entry wins over it.
    assert config.theta_c_max_nm_by_joint == {}
    one = resolve_compensator(CompensatorConfig(theta_c_max_nm=5.0, theta_c_max_nm_by_joint={"j1": 9.0}), facts())
    assert one.theta_c_max_nm_by_joint == {"j1": 9.0}
    derived = resolve_compensator(CompensatorConfig(bounds_per_joint=True, theta_c_max_nm_by_joint={"j1": 9.0}), facts())
    assert derived.theta_c_max_nm_by_joint == pytest.approx({"j0": 5.0, "j1": 9.0})


def test_the_block_applies_each_joints_bound_and_refuses_a_start_above_it():
    from afc_drake.friction.compensator import AdaptiveLuGreCompensator

    config = resolve_compensator(CompensatorConfig(bounds_per_joint=True, theta_c0_nm=4.0), facts())
    system = AdaptiveLuGreCompensator(("j0", "j1"), "hosm", config, 0.005)
    context = system.CreateDefaultContext()
    # A large error of the sign friction leaves: theta grows to each joint's own bound.
    system.GetInputPort("sliding_variable").FixValue(context, [0.5, 0.5])
    system.GetInputPort("joint_velocity").FixValue(context, [1.0, 1.0])
    for _ in range(400):
        context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context).value())
    theta = system.GetOutputPort("theta_hat").Eval(context)
    np.testing.assert_allclose(theta, [5.0, 15.0, 8.0 / 3.0, 8.0])
    with pytest.raises(ValueError, match="theta_c0_nm of joint j0 .* above its theta_c_max_nm"):
        AdaptiveLuGreCompensator(("j0", "j1"), "hosm", resolve_compensator(
            CompensatorConfig(bounds_per_joint=True, theta_c0_nm=6.0), facts()), 0.005)


@pytest.mark.parametrize("mobility", [0.5, 1.0, 7.0, 30.0])
def test_the_integral_gain_keeps_one_period_of_its_ramp_within_the_sign_band(mobility):
    """(G4): one control period of u_2's ramp at gamma_2 changes the most mobile stance joint's
    velocity by lambda theta_c gamma_2 h^2 b of the smooth sign's band; gamma_2 is the largest
    value (at most 5 1/s) that keeps it at 0.4."""
    robot = dataclasses.replace(facts(), stance_mobility_max_per_kgm2=mobility)
    for period in (0.005, 0.001):
        config = resolve_compensator(CompensatorConfig(), robot, period)
        step = config.lambda_ * config.theta_c_max_nm * config.gamma_2 * period**2 * mobility
        assert config.gamma_2 <= 5.0 and step <= 0.4 * (1 + 1e-12)
        assert config.gamma_2 == 5.0 or step == pytest.approx(0.4)
    # REEM-C's table and a stance mobility of 1 at 200 Hz: the cap, 5 1/s; seven times as mobile: 2.86.
    assert resolve_compensator(CompensatorConfig(), dataclasses.replace(facts(), stance_mobility_max_per_kgm2=1.0)).gamma_2 == 5.0
    seven = dataclasses.replace(facts(), stance_mobility_max_per_kgm2=7.0)
    assert resolve_compensator(CompensatorConfig(), seven).gamma_2 == pytest.approx(0.4 / (200 * 15 * 0.005**2 * 7.0))
    # A given gamma_2 wins; no mobility known: the cap.
    assert resolve_compensator(CompensatorConfig(gamma_2=2.0), robot).gamma_2 == 2.0
    assert resolve_compensator(CompensatorConfig(), facts()).gamma_2 == 5.0


@pytest.mark.parametrize("mass_kg", [33.0, 86.0])
def test_the_qp_minimum_forces_are_fractions_of_the_weight(mass_kg):
    config = resolve_centroidal(CentroidalPdConfig(min_normal_force_fraction_of_weight=0.02,
                                                   min_corner_force_fraction_of_weight=0.03), facts(mass_kg))
    assert config.min_normal_force_n == pytest.approx(0.02 * mass_kg * GRAVITY_MPS2)
    assert config.min_corner_force_n == pytest.approx(0.03 * mass_kg * GRAVITY_MPS2)


@pytest.mark.parametrize("mass_kg", [28.0, 86.0])
def test_the_touchdown_threshold_is_a_fraction_of_the_weight_unless_given(mass_kg):
    weight = mass_kg * GRAVITY_MPS2
    derived = resolve_contact_detection(ContactDetectionConfig(touchdown_force_fraction_of_weight=0.1), weight)
    assert derived.touchdown_force_n == pytest.approx(0.1 * weight)
    given = resolve_contact_detection(ContactDetectionConfig(touchdown_force_n=55.0), weight)
    assert given.touchdown_force_n == 55.0
    with pytest.raises(ValueError, match="touchdown_force_n is empty"):
        ContactScheduler(ContactDetectionConfig(enabled=True), 0.005)
    with pytest.raises(ValueError, match="touchdown_force_fraction_of_weight"):
        ContactDetectionConfig(touchdown_force_fraction_of_weight=0.0).validate()


def test_absolute_keys_win_and_the_horizontal_follows_a_given_vertical():
    config = resolve_centroidal(CentroidalPdConfig(kp_com_n_per_m=5000.0, kd_orientation_nms_per_rad=77.0,
                                                   min_normal_force_n=4.0), facts())
    assert (config.kp_com_n_per_m, config.kp_com_horizontal_n_per_m) == (5000.0, 5000.0)
    assert (config.kd_orientation_nms_per_rad, config.min_normal_force_n) == (77.0, 4.0)
    assert config.kp_orientation_nm_per_rad == pytest.approx(10.0 * 10.0**2)


def test_reemc_gets_its_tuned_numbers_and_the_run_lists_them():
    """REEM-C's model (86 kg) gives the squat's CoM gains and compensator bounds; the derived
    numbers and the keys the scenario set are listed for metrics.json."""
    reemc = robot_facts("reemc_c")
    assert reemc.mass_kg == pytest.approx(86.0)
    scenario = load_scenario(SQUAT)
    c = resolve_gains(scenario, reemc).controller
    assert c.centroidal.kp_com_n_per_m == pytest.approx(19350.0)
    assert c.centroidal.kd_com_ns_per_m == pytest.approx(2322.0)
    assert c.compensator_gains.theta_c_max_nm == 15.0 and c.compensator_gains.gamma_c == 1000.0
    # The walk's touch-down threshold, 8.3 % of REEM-C's weight.
    walk = resolve_gains(load_scenario("diagrams/walk.yaml"), reemc).controller.walking.contact_detection
    assert walk.touchdown_force_n == pytest.approx(70.0, abs=0.05)
    listed = derived_gains(load_scenario(SQUAT, "{controller: {centroidal: {kp_orientation_nm_per_rad: 900.0}}}"),
                           reemc)
    assert listed["centroidal"]["kp_orientation_nm_per_rad"] == 900.0
    assert listed["given"] == ["controller.centroidal.kp_orientation_nm_per_rad"]
    assert listed["robot"]["mass_kg"] == pytest.approx(86.0)


#: The light robot: REEM-C's model with every body 0.38 x as heavy (33 kg), every drive's effort
#: limit 0.43 x (ankle pitch 35 N m) and a quarter of its friction.
MASS_SCALE, EFFORT_SCALE, FRICTION_SCALE = 0.38, 0.43, 0.25


def scale_attribute(text: str, tag: str, names, factor: float) -> str:
    def scaled(match):
        element = match.group(0)
        for name in names:
            element = re.sub(rf'({name}=")([-0-9.eE+]+)(")',
                             lambda m: f"{m.group(1)}{float(m.group(2)) * factor!r}{m.group(3)}", element)
        return element
    return re.sub(rf"<{tag}\b[^>]*>", scaled, text)


def light_robot(folder) -> str:
    """Writes the light robot's URDF and description into ``folder``; returns the description."""
    urdf = (MODELS_DIR / "reemc_c" / "reemc_c.urdf").read_text()
    urdf = scale_attribute(urdf, "mass", ["value"], MASS_SCALE)
    urdf = scale_attribute(urdf, "inertia", ["ixx", "ixy", "ixz", "iyy", "iyz", "izz"], MASS_SCALE)
    urdf = scale_attribute(urdf, "limit", ["effort"], EFFORT_SCALE)
    (folder / "light.urdf").write_text(urdf)
    description = yaml.safe_load((MODELS_DIR / "reemc_c" / "robot.yaml").read_text())
    description.update(name="light", model="light.urdf")
    for drive in description["drives"].values():
        for key in ("coulomb_nm", "stiction_nm", "viscous_nms_per_rad", "sigma1_nms_per_rad"):
            drive["friction"][key] *= FRICTION_SCALE
    path = folder / "robot.yaml"
    path.write_text(yaml.safe_dump(description))
    return str(path)


def test_the_light_robots_gains_are_its_own(tmp_path):
    light = robot_facts(light_robot(tmp_path))
    assert light.mass_kg == pytest.approx(MASS_SCALE * 86.0)
    assert max(light.effort_limit_nm) == pytest.approx(EFFORT_SCALE * 138.3)
    c = resolve_gains(load_scenario(SQUAT, f"{{plant: {{robot: {light_robot(tmp_path)}}}}}"), light).controller
    assert c.centroidal.kp_com_n_per_m == pytest.approx(MASS_SCALE * 19350.0)
    assert c.compensator_gains.theta_c_max_nm == pytest.approx(FRICTION_SCALE * 15.0)


@pytest.mark.closed_loop
def test_a_light_robot_stands_frictionless_on_ground_truth_with_no_gain_keys(tmp_path):
    """2 s of standing on the frictionless plant and the true state, every gain derived."""
    from afc_drake.analysis import metrics as metrics_mod  # noqa: PLC0415
    from afc_drake.simulation import simulate  # noqa: PLC0415

    scenario = load_scenario(SQUAT, (
        f"{{duration: 2.0, plant: {{robot: {light_robot(tmp_path)}, friction_scale: 0.0}}, controller: "
        "{state_source: ground_truth, compensator: none, reference: {cycles: 0}}}"))
    log, wall, _, station, _ = simulate(scenario, progress=False)
    m = metrics_mod.compute(scenario, log, wall, station)
    assert m["complete"] and not m["fell"]
    assert m["base_tilt_max_rad"] <= 0.01 and m["foot_slip_max_m"] <= 0.001


def test_a_run_writes_the_numbers_it_used(tmp_path):
    """metrics.json lists the derived gains under derived_gains; scenario.json holds them."""
    import json  # noqa: PLC0415

    from afc_drake.simulation import run  # noqa: PLC0415

    scenario = load_scenario(SQUAT, "{duration: 0.02, logging: {baseline_compensator: ''}}")
    run(scenario, tmp_path, progress=False, plots=False)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    as_run = json.loads((tmp_path / "scenario.json").read_text())
    derived = metrics["derived_gains"]
    assert derived["centroidal"]["kp_com_n_per_m"] == pytest.approx(19350.0)
    assert derived["compensator_gains"]["theta_c_max_nm"] == 15.0 and derived["given"] == []
    assert as_run["controller"]["centroidal"]["kp_orientation_nm_per_rad"] == derived["centroidal"][
        "kp_orientation_nm_per_rad"]


def test_the_swing_impedance_closes_at_the_asked_frequency_on_the_foot_of_any_robot():
    """(G5): K = Lambda w^2 and D = 2 zeta Lambda w on the sole's apparent mass and inertia, so
    the impedance's natural frequency and damping ratio are the asked ones whatever the foot,
    and REEM-C keeps its former gains within 10 %."""
    from afc_drake.locomotion.swing_foot import SwingFootConfig, resolve_swing_foot  # noqa: PLC0415

    config = SwingFootConfig(impedance_frequency_radps=20.0, impedance_damping_ratio=0.3)
    for mass, inertia in ((5.0, 0.2), (0.5, 0.003)):
        got = resolve_swing_foot(config, RobotFacts(mass_kg=30.0, swing_sole_mass_kg=mass, swing_sole_inertia_kgm2=inertia))
        for k, d, m in ((got.stiffness_n_per_m, got.damping_ns_per_m, mass),
                        (got.rotational_stiffness_nm_per_rad, got.rotational_damping_nms_per_rad, inertia)):
            assert np.sqrt(k / m) == pytest.approx(20.0) and d / (2.0 * np.sqrt(k * m)) == pytest.approx(0.3)
    reemc = resolve_swing_foot(SwingFootConfig(), robot_facts("reemc_c"))
    for key, before in (("stiffness_n_per_m", 3000.0), ("damping_ns_per_m", 60.0),
                        ("rotational_stiffness_nm_per_rad", 100.0), ("rotational_damping_nms_per_rad", 2.0)):
        assert getattr(reemc, key) == pytest.approx(before, rel=0.10)
    kept = resolve_swing_foot(SwingFootConfig(stiffness_n_per_m=123.0), robot_facts("reemc_c"))
    assert kept.stiffness_n_per_m == 123.0
