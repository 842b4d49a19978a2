"""The balance controller of Fig. 2 (issue 4) in closed loop with the simulated humanoid.

Fast checks of the diagram's wiring and configuration first; then the closed-loop criteria,
on the ground-truth state: the frictionless squat (three cycles, both distributions), the squat
on the nominal LuGre plant without compensation, the lateral push, and the saved replay.
"""

import base64
import re

import numpy as np
import pytest

from afc_drake.analysis import metrics as metrics_mod
from afc_drake.controllers.balance import (
    EKF_DEFAULT_RATE_HZ,
    build_balance_controller,
    ekf_config_at_rate,
    initial_com_relative_to_soles,
    reference_in_world,
)
from afc_drake.estimation.ekf import EkfConfig
from afc_drake.estimation.ekf_math import process_noise
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.plant.station import initial_positions
from afc_drake.robot.description import describe
from afc_drake.scenario import ScenarioError, load_scenario
from afc_drake.simulation import run, simulate

REEMC = describe("reemc_c")

SQUAT = "diagrams/squat.yaml"
#: One squat cycle after the 1 s start delay.
ONE_CYCLE_S = 5.0
GROUND_TRUTH = "{controller: {state_source: ground_truth}}"
FRICTIONLESS_GT = (
    "{plant: {friction_scale: 0.0}, controller: {state_source: ground_truth, centroidal: {distribution: %s}}}"
)


#: Issue 4 is the balance controller alone: no friction compensation.
NO_COMPENSATION = "{controller: {compensator: none}}"


def squat(text: str = "", duration=None):
    scenario = load_scenario(SQUAT, [NO_COMPENSATION, text])
    if duration is not None:
        scenario.duration = duration
    return scenario


def run_metrics(scenario):
    log, wall, _, station, _ = simulate(scenario, progress=False)
    return metrics_mod.compute(scenario, log, wall, station), log, station


def window_com_z_rmse(log, station, end_s: float) -> float:
    """com_z_rmse_m of ``log`` over [0, end_s) (the definition of metrics.humanoid_metrics)."""
    t = np.asarray(log["time_s"])
    keep = t < end_s
    X = np.asarray(log["ground_truth_state_si"])[keep]
    _, com_rel = metrics_mod.relative_to_soles(station.plant, "reemc_c", X)
    return metrics_mod.rmse(com_rel[:, 2] - np.asarray(log["controller_com_reference_si"])[keep, 2])


# ------------------------------------------------------------------------------------------
# Fast: wiring, configuration, pure helpers.


def test_ports_follow_the_state_source():
    def inputs(diagram):
        return sorted(diagram.get_input_port(i).get_name() 
                      for i in range(diagram.num_input_ports()))

    assert inputs(build_balance_controller(squat(GROUND_TRUTH))) == ["ground_truth_state"]
    ekf = build_balance_controller(squat())
    assert inputs(ekf) == sorted(
        ["joint_position", "joint_velocity", "imu_angular_velocity", "imu_linear_acceleration"]
    )
    outputs = [ekf.get_output_port(i) for i in range(ekf.num_output_ports())]
    sizes = {port.get_name(): port.size() for port in outputs}
    for name, size in {
        "joint_torque": 12, "com_reference": 9, "state_estimate": 37, "desired_wrenches": 12,
        "constraint_status": 3, "sliding_sigma": 6, "task_error": 6, "com_position_m": 3,
        "ekf_covariance_diagonal": 27,
    }.items():
        assert sizes[name] == size, name


@pytest.mark.parametrize(
    "text, key",
    [
        ("centroidal: {kp_com_n_per_m: -1.0}", "controller.centroidal.kp_com_n_per_m"),
        ("tsid: {damping_nms_per_rad: -1.0}", "controller.tsid.damping_nms_per_rad"),
        ("reference: {period_s: 0.0}", "controller.reference.period_s"),
        ("ekf: {kinematics_position_sigma_m: 0.0}", "controller.ekf.kinematics_position_sigma_m"),
        ("mass_error: -1.5", "controller.mass_error"),
        ("centroidal: {distribution: lsq}", "controller.centroidal.distribution"),
    ],
)
def test_invalid_balance_config_names_the_key(text, key):
    with pytest.raises(ScenarioError, match=key.replace(".", r"\.")):
        load_scenario(SQUAT, f"controller: {{{text}}}")


def test_the_old_distribution_key_names_its_new_place():
    with pytest.raises(ScenarioError, match=r"controller\.distribution.*controller\.centroidal\.distribution"):
        squat("{controller: {distribution: qp}}")
    assert squat("{controller: {centroidal: {distribution: qp}}}").controller.centroidal.distribution == "qp"


def test_ekf_noise_is_rescaled_so_the_per_tick_velocity_noise_stays_that_of_one_sample():
    """An accelerometer sample with sigma s held over one tick dt gives a velocity error s dt."""
    sigma_accel = 1.7e-2  # the default's per-sample sigma (EkfConfig docstring)
    for rate in (EKF_DEFAULT_RATE_HZ, 500.0, 100.0):
        config = ekf_config_at_rate(EkfConfig(), rate)
        assert config.rate_hz == rate
        dt = 1.0 / rate
        Q = process_noise(config, dt)
        assert Q[3, 3] == pytest.approx((sigma_accel * dt) ** 2, rel=1e-12)


def test_reference_in_world_shifts_position_only():
    ref = np.arange(9.0)
    soles = np.array([[0.1, 0.1, 0.0], [0.1, -0.1, 0.02]])
    out = reference_in_world(ref, soles)
    np.testing.assert_allclose(out[0:3], ref[0:3] + [0.1, 0.0, 0.01])
    np.testing.assert_allclose(out[3:], ref[3:])


def test_initial_reference_is_the_true_com_over_the_feet():
    """The reference starts where the robot's CoM is, in the frame metrics compares it in."""
    scenario = squat(GROUND_TRUTH, duration=0.05)
    plant = make_model_plant("reemc_c")
    q0 = initial_positions(plant, scenario.plant, REEMC.joint_names)
    com0 = initial_com_relative_to_soles(plant, "reemc_c", q0)
    assert 0.6 < com0[2] < 1.0 and np.linalg.norm(com0[:2]) < 0.05  # over the feet, standing
    m, log, station = run_metrics(scenario)
    X0 = np.asarray(log["ground_truth_state_si"])[:1]
    _, com_true = metrics_mod.relative_to_soles(station.plant, "reemc_c", X0)
    reference0 = np.asarray(log["controller_com_reference_si"])[0, :3]
    np.testing.assert_allclose(reference0, com_true[0], atol=1e-4)
    assert m["com_z_max_abs_error_m"] < 1e-4


def standing_torque(mass_error: float) -> np.ndarray:
    """The balance controller's torque at rest in the initial stance, on the ground truth."""
    scenario = squat(f"{{controller: {{state_source: ground_truth, mass_error: {mass_error}}}}}")
    controller = build_balance_controller(scenario)
    plant = make_model_plant("reemc_c")
    q0 = initial_positions(plant, scenario.plant, REEMC.joint_names)
    context = controller.CreateDefaultContext()
    state = np.concatenate([q0, np.zeros(plant.num_velocities())])
    controller.GetInputPort("ground_truth_state").FixValue(context, state)
    controller.ExecuteInitializationEvents(context)
    return controller.GetOutputPort("joint_torque").Eval(context)


def test_mass_error_scales_the_static_torque():
    """At rest on the reference, Eq. (2a) with Eq. (7) holds the weight: tau is linear in mass."""
    nominal, heavier = standing_torque(0.0), standing_torque(0.1)
    knees = [REEMC.joint_names.index(f"leg_{side}_4_joint") for side in ("left", "right")]
    assert np.all(np.abs(nominal[knees]) > 10.0)  # the bent knees carry load
    np.testing.assert_allclose(heavier, 1.1 * nominal, rtol=1e-6, atol=1e-6)


def test_replay_html_is_written_and_self_contained(tmp_path):
    from pydrake.geometry import StartMeshcat  # noqa: PLC0415

    meshcat = StartMeshcat()
    scenario = squat(GROUND_TRUTH, duration=0.2)
    run(scenario, tmp_path, meshcat=meshcat, progress=False, plots=False)
    html = (tmp_path / "replay.html").read_text()
    assert (tmp_path / "diagram.dot").read_text().startswith("digraph")
    # Self-contained: no script fetched from the (local, temporary) Meshcat server; the scene
    # comes as embedded data URIs of Meshcat commands (msgpack).
    assert f"localhost:{meshcat.port()}" not in html and 'src="http' not in html
    data_uris = re.findall(r'data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"', html)
    commands = [base64.b64decode(b) for b in data_uris]
    # It holds the recorded animation, and the animation moves the robot's pelvis.
    animations = [c for c in commands if b"set_animation" in c]
    assert len(animations) == 1 and b"base_link" in animations[0]


# ------------------------------------------------------------------------------------------
# Closed loop.


@pytest.fixture(scope="module")
def frictionless_squat():
    """Three full squat cycles, frictionless plant, ground truth, Eq. (7) distribution."""
    return run_metrics(squat(FRICTIONLESS_GT % "pseudoinverse"))


def assert_frictionless_criteria(m):
    assert not m["fell"]
    assert m["com_z_rmse_m"] <= 0.0015
    assert m["base_tilt_max_rad"] <= 0.01
    assert m["foot_slip_max_m"] <= 0.001
    assert m["min_foot_normal_force_n"] >= 200.0


@pytest.mark.closed_loop
def test_frictionless_squat_three_cycles_pseudoinverse(frictionless_squat):
    m, log, _ = frictionless_squat
    assert log["time_s"][-1] >= squat().controller.reference.end_time_s  # all three cycles ran
    assert_frictionless_criteria(m)


@pytest.mark.closed_loop
def test_frictionless_squat_qp_distribution():
    """One cycle with the contact-constrained QP (the three-cycle run is reported in the README)."""
    m, _, _ = run_metrics(squat(FRICTIONLESS_GT % "qp", duration=ONE_CYCLE_S))
    assert_frictionless_criteria(m)


@pytest.mark.closed_loop
def test_nominal_friction_without_compensation_balances_but_tracks_worse(frictionless_squat):
    m, log, station = run_metrics(squat(GROUND_TRUTH, duration=ONE_CYCLE_S))
    assert not m["fell"] and m["foot_slip_max_m"] <= 0.001 and m["min_foot_normal_force_n"] >= 200.0
    _, log0, station0 = frictionless_squat
    frictionless = window_com_z_rmse(log0, station0, ONE_CYCLE_S)
    with_friction = window_com_z_rmse(log, station, ONE_CYCLE_S)
    print(f"first-cycle com_z_rmse_m: frictionless {frictionless:.3e}, LuGre {with_friction:.3e}, "
          f"ratio {with_friction / frictionless:.1f}")
    assert with_friction >= 3.0 * frictionless


#: The push settings of the QP: a soft horizontal CoM (3 rad/s, zeta 0.9: K_PC = m w^2,
#: K_DC = 2 zeta m w for m = 86 kg; the vertical, the squat's, stays at 15 rad/s), every sole
#: corner loaded with at least 25 N (cop_region: corners) and an internal wrench that costs
#: something (regularization 0.01, not 1e-5). See scripts/push_recovery.py.
PUSH_QP_SETTINGS = (
    "{controller: {centroidal: {kp_com_horizontal_n_per_m: 774.0, kd_com_horizontal_ns_per_m: 464.4, "
    "cop_region: corners, min_corner_force_n: 25.0, regularization: 0.01}}}"
)


def push_scenario(impulse_ns: float, distribution: str, *settings: str):
    """Standing (no squat), frictionless plant, ground truth: a 0.1 s lateral (+y) push at 1 s;
    ``settings`` are YAML texts merged last, in order."""
    return load_scenario(SQUAT, [
        NO_COMPENSATION,
        "{duration: 2.5, plant: {friction_scale: 0.0, pushes: [{start_s: 1.0, duration_s: 0.1, "
        f"impulse_ns: [0.0, {impulse_ns}, 0.0]}}]}}, controller: {{state_source: ground_truth, "
        f"centroidal: {{distribution: {distribution}}}, reference: {{cycles: 0}}}}}}",
        *settings,
    ])


def assert_survived_with_the_feet_flat(m, log, station):
    """No fall, every sole corner in contact throughout and no sole moving
    (``min_active_contacts == 8``, ``foot_slip_max_m <= 0.001``), and from 2 s on the soles
    carry the weight (2 %). Returns ``(sole forces (log), t >= 2 s, weight (N))``."""
    assert not m["fell"]
    assert m["min_active_contacts"] == 8  # every sole corner in contact throughout
    assert m["foot_slip_max_m"] <= 0.001
    forces = np.asarray(log["sole_contact_forces_n"])
    after = np.asarray(log["time_s"]) >= 2.0
    weight = station.plant.CalcTotalMass(station.plant.CreateDefaultContext()) * 9.81
    np.testing.assert_allclose(forces[after][:, [2, 5]].sum(axis=1), weight, rtol=0.02)
    return forces, after, weight


@pytest.mark.closed_loop
def test_lateral_push_of_15_ns_is_survived_with_the_qp():
    """Survived with the feet flat: no fall, every sole corner on the ground the whole run and
    no sole moving (``min_active_contacts == 8``, ``foot_slip_max_m <= 0.001``), with the soft
    horizontal CoM and the corners of `PUSH_QP_SETTINGS` but the default regularization (1e-5).

    150 N for 0.1 s at the pelvis is 96 % of the force that would tip a rigid body of this
    stance about the outer edge of the loaded sole (m g 0.155 m / 0.834 m = 157 N), and keeping
    all 8 corners loaded allows less (~110-117 N m of roll moment against 126 N m). The
    controller does not estimate the push; with the stiff CoM (15 rad/s) it answers with its own
    large lateral ground force against the CoM motion and a sole rolls onto its edge. With the
    soft horizontal CoM the CoM gives way (~2 cm) and comes back, the lateral ground force stays
    inside what the loaded corners carry, and the soles stay flat.
    """
    m, log, station = run_metrics(push_scenario(15.0, "qp", PUSH_QP_SETTINGS, "{controller: {centroidal: {regularization: 1.0e-5}}}"))
    forces, after, _ = assert_survived_with_the_feet_flat(m, log, station)
    assert np.all(forces[after, 6] == 8)  # every sole corner back on the ground
    assert m["base_tilt_max_rad"] <= 0.01
    # The push did move the robot: the pelvis went sideways by more than a millimetre.
    base_y = np.asarray(log["ground_truth_state_si"])[:, 5]
    assert np.ptp(base_y) > 1e-3


@pytest.mark.closed_loop
def test_lateral_push_of_30_ns_is_survived_with_the_feet_flat():
    """Issue 18, item 3 (standing, without stepping), on the frictionless plant and the true
    state: no fall, every sole corner on the ground the whole run and no sole moving
    (``min_active_contacts == 8``, ``foot_slip_max_m <= 0.001``), with `PUSH_QP_SETTINGS`.

    300 N for 0.1 s at the pelvis would tip a rigid body of this stance about the outer edge of
    the loaded sole (m g 0.155 m / 0.834 m = 157 N); complete force control (Eq. (2)) keeps the
    sole wrenches at the QP's and lets the push accelerate the CoM instead, and the soft horizontal
    CoM lets it go (the base moves ~7 cm sideways and comes back). The QP then asks for more than
    the corners can carry for ~0.5 s: with the default regularization (1e-5) the internal wrench
    is nearly free, and the saturated solution spends the unloaded sole's friction to the last
    newton (|f_y| = mu f_z at 100 N); that sole slips on the compliant contact and the robot falls.
    With 0.01 the light sole keeps a margin (the largest pushes either way: docs/results.md,
    scripts/push_recovery.py).
    """
    m, log, station = run_metrics(push_scenario(30.0, "qp", PUSH_QP_SETTINGS))
    forces, _, weight = assert_survived_with_the_feet_flat(m, log, station)
    # The hip strategy: the QP trades the base-orientation moment for the lateral force, and the
    # base rolls by a few degrees, not more.
    assert m["base_tilt_max_rad"] <= 0.1
    # The push did move the robot: the pelvis went sideways by centimetres, and is coming back.
    base_y = np.asarray(log["ground_truth_state_si"])[:, 5]
    assert base_y.max() > 0.03 and base_y[-1] < 0.7 * base_y.max()
    # The loaded sole took the push: at the peak it carries most of the weight.
    assert forces[:, 2].max() > 0.8 * weight


@pytest.mark.closed_loop
def test_on_the_whole_stack_the_30_ns_push_is_survived_when_hosm_does_not_learn_it_as_friction():
    """The same push on the LuGre plant with hosm on the EKF. Eq. (14b) reads the push's error
    (larger than any the squat's friction leaves) as friction: theta_c climbs to its bound and the
    compensation grows past the friction (its RMS over the push above the plant's friction's).
    Whether that robot then falls is on the edge (docs/results.md), so only the
    over-compensation is asserted. With ``adaptation_error_limit_rad_per_s: 0.15`` the estimates
    adapt only while the error is one friction can leave (theta_c stays below its bound) and the
    robot stays up (a few sole corners lift for a moment and a sole lands a little off, as without
    compensation: feet flat on the whole stack needs the friction cancelled better than that; the
    oracle compensator does it)."""
    whole_stack = ("{plant: {friction_scale: 1.0}, controller: {state_source: ekf, compensator: hosm, "
                   "compensator_gains: {adaptation_error_limit_rad_per_s: %s}}}")
    limited, log, _ = run_metrics(push_scenario(30.0, "qp", PUSH_QP_SETTINGS, whole_stack % 0.15))
    free, free_log, _ = run_metrics(push_scenario(30.0, "qp", PUSH_QP_SETTINGS, whole_stack % 0.0))
    theta_c = np.asarray(log["controller_theta_hat_si"])[:, :12]
    free_theta_c = np.asarray(free_log["controller_theta_hat_si"])[:, :12]
    t = np.asarray(log["time_s"])
    during = (t > 1.0) & (t < 1.3)
    print(f"limited: fell {limited['fell']}, contacts min {limited['min_active_contacts']}, slip "
          f"{limited['foot_slip_max_m']:.4f} m, theta_c max {theta_c[during].max():.2f} N m; without the limit: "
          f"fell {free['fell']}, theta_c max {free_theta_c[during].max():.2f} N m")
    assert free_theta_c[during].max() >= 15.0 - 1e-9  # at its bound

    def rms(run, key):  # over the push
        return float(np.sqrt(np.mean(np.asarray(run[key])[during] ** 2)))

    free_ratio = rms(free_log, "controller_compensation_torque_nm") / rms(free_log, "ground_truth_friction_torque_nm")
    ratio = rms(log, "controller_compensation_torque_nm") / rms(log, "ground_truth_friction_torque_nm")
    print(f"compensation RMS / friction RMS over the push: {free_ratio:.2f} without the limit, {ratio:.2f} with it")
    assert free_ratio > 1.3 and ratio < 1.0  # without the limit it over-compensates; with it, not
    assert not limited["fell"] and limited["foot_slip_max_m"] <= 0.015
    assert theta_c[during].max() < 14.0  # below the bound the free adaptation hit, with a margin
    base_y = np.asarray(log["ground_truth_state_si"])[:, 5]
    assert base_y.max() > 0.03 and base_y[-1] < 0.7 * base_y.max()


@pytest.mark.closed_loop
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_on_the_whole_stack_the_limited_adaptation_survives_the_30_ns_push_on_other_noise_seeds(seed):
    """The limited adaptation of the test above on noise seeds 1-3 (other sensor noise and
    biases): it stands, its soles land within 15 mm of where they stood, theta_c stays below its
    bound, and the EKF (with its outlier gate, (E8)) keeps the base within 1 cm of the truth."""
    whole_stack = ("{random_seed: %d, plant: {friction_scale: 1.0}, controller: {state_source: ekf, compensator: hosm, "
                   "compensator_gains: {adaptation_error_limit_rad_per_s: 0.15}}}" % seed)
    m, log, _ = run_metrics(push_scenario(30.0, "qp", PUSH_QP_SETTINGS, whole_stack))
    t = np.asarray(log["time_s"])
    theta_c = np.asarray(log["controller_theta_hat_si"])[(t > 1.0) & (t < 1.3), :12]
    X, est = np.asarray(log["ground_truth_state_si"]), np.asarray(log["controller_state_estimate_si"])
    error = np.linalg.norm(X[:, 4:7] - est[:, 4:7], axis=1).max()
    print(f"seed {seed}: fell {m['fell']}, slip {m['foot_slip_max_m'] * 1e3:.1f} mm, theta_c max "
          f"{theta_c.max():.2f} N m, base estimate error max {error * 1e3:.1f} mm")
    assert not m["fell"] and m["foot_slip_max_m"] <= 0.015
    assert theta_c.max() < 14.0
    assert error < 0.01


@pytest.mark.parametrize("adaptation", ["", ", model_adaptation: {enabled: true}"], ids=["fixed_model", "adapted_model"])
def test_a_restarted_controller_starts_its_squat_from_its_own_model(adaptation):
    """start_from_measured_pose (a controller that joins a running robot) uses the controller's
    model with its model errors, as a fresh start does, not the error-free model; with the model
    adaptation on, the reference (anchored to the model's upper body) starts there too, the
    estimator at its prior; a walk refuses to be joined."""
    from pydrake.systems.analysis import Simulator

    from afc_drake.controllers.balance import build_balance_controller, start_from_measured_pose
    from afc_drake.plant.station import initial_positions

    scenario = squat("{controller: {state_source: ground_truth, model_error: {mass_fraction: -0.15, "
                     f"upper_body_com_offset_m: [0.03, 0.0, 0.0]}}{adaptation}}}}}")
    controller = build_balance_controller(scenario)
    plant = make_model_plant("reemc_c")
    q0 = initial_positions(plant, scenario.plant, REEMC.joint_names)
    x0 = np.concatenate([q0, np.zeros(plant.num_velocities())])
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, q0)
    joints = [plant.GetJointByName(name).get_angle(plant_context) for name in REEMC.joint_names]
    simulator = Simulator(controller)
    controller.GetInputPort("ground_truth_state").FixValue(simulator.get_mutable_context(), x0)
    simulator.Initialize()
    reference = controller.GetSubsystemByName("com_reference")
    kinematics = controller.GetSubsystemByName("com_kinematics")
    fresh = kinematics.com_relative_to_soles_at(q0)
    context = simulator.get_mutable_context()
    reference.GetMyMutableContextFromRoot(context).SetDiscreteState(np.zeros(12))
    start_from_measured_pose(controller, "reemc_c", context, joints)
    started = reference.GetMyContextFromRoot(context).get_discrete_state_vector().get_value()[0:3]
    np.testing.assert_allclose(started, fresh, atol=1e-9)
    simulator.AdvanceTo(context.get_time() + 0.01)  # the held reference: profile + start (+ anchor shift)
    held = reference.get_output_port().Eval(reference.GetMyContextFromRoot(context))[0:3]
    np.testing.assert_allclose(held, fresh, atol=1e-9)  # held still before its start delay
    error_free = initial_com_relative_to_soles(plant, "reemc_c", q0)
    assert np.linalg.norm(error_free - fresh) > 0.005  # the model errors move the CoM (m)
    walk = build_balance_controller(load_scenario("diagrams/walk.yaml", "{controller: {state_source: ground_truth}}"))
    walk_sim = Simulator(walk)
    walk.GetInputPort("ground_truth_state").FixValue(walk_sim.get_mutable_context(), x0)
    walk_sim.Initialize()
    with pytest.raises(ValueError, match="cannot join"):
        start_from_measured_pose(walk, "reemc_c", walk_sim.get_mutable_context(), joints)
