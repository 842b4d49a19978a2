"""The 3-DoF arm study of Sec. IV-A (Fig. 4), issue 3 items 2-4.

Fast: the sine reference, Eq. (17)'s task-space torque and sliding variable on the arm model, the
measurement hold, the controller diagram's ports, scenario validation. Closed loop (marked): the
shipped ``diagrams/manipulator_3dof.yaml`` once per compensator mode through ``afc-compare``'s
``compare``, and with the plant's friction doubled mid-run.
"""

import json

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from afc_drake.apps.compare import comparison_table, parse_modes
from afc_drake.arm.task_space import (
    ArmTaskConfig,
    ArmTaskSpaceController,
    SineTaskReference,
    end_effector_kinematics,
    sine_z_reference,
    task_sliding_variable,
    task_space_torque,
)
from afc_drake.controllers.arm import build_arm_controller
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.robot import resources
from afc_drake.robot.description import describe
from afc_drake.scenario import ScenarioError, load_scenario
from afc_drake.systems.sample_hold import SampleHold

ARM = describe("arm3dof")

SCENARIO = resources.scenarios_dir() / "manipulator_3dof.yaml"
Q0 = np.array([0.0, -0.6, 1.2])  # the scenario's initial pose
GAINS = dict(k_p=400.0, k_d=40.0)


@pytest.fixture(scope="module")
def arm():
    plant = make_model_plant("arm3dof")
    return plant, plant.CreateDefaultContext()


# ---------------------------------------------------------------------------------------------
# Reference.


def test_sine_reference_starts_at_rest_and_its_derivatives_are_consistent():
    config = ArmTaskConfig(z_amplitude_m=0.05, period_s=2.0, start_s=0.5)
    x0 = np.array([0.5, 0.1, 0.2])
    # Held, then starts at rest at x0: no velocity step at the start.
    for t in (0.0, 0.5):
        np.testing.assert_allclose(sine_z_reference(t, x0, config), np.concatenate([x0, np.zeros(6)]))
    ts = np.linspace(0.5, 4.5, 4001)
    ref = np.array([sine_z_reference(t, x0, config) for t in ts])
    dt = ts[1] - ts[0]
    np.testing.assert_allclose(np.gradient(ref[:, 2], dt)[1:-1], ref[1:-1, 5], atol=2e-4)
    np.testing.assert_allclose(np.gradient(ref[:, 5], dt)[1:-1], ref[1:-1, 8], atol=2e-3)
    # x, y held; z spans 2 A; one period later it repeats.
    np.testing.assert_allclose(ref[:, :2], np.tile(x0[:2], (len(ts), 1)))
    assert ref[:, 2].max() - ref[:, 2].min() == pytest.approx(0.1, rel=1e-6)
    np.testing.assert_allclose(sine_z_reference(1.3, x0, config), sine_z_reference(3.3, x0, config), atol=1e-12)


def test_reference_system_outputs_match_the_function():
    config = ArmTaskConfig()
    x0 = np.array([0.5, 0.0, 0.23])
    system = SineTaskReference(x0, config)
    context = system.CreateDefaultContext()
    context.SetTime(0.7)
    np.testing.assert_allclose(system.GetOutputPort("ee_reference").Eval(context), sine_z_reference(0.7, x0, config))
    np.testing.assert_allclose(system.GetOutputPort("ee_position_desired").Eval(context), sine_z_reference(0.7, x0, config)[:3])


# ---------------------------------------------------------------------------------------------
# Eq. (17) on the arm model.


def test_task_space_torque_imposes_the_commanded_task_acceleration(arm):
    """With an exact model, ``tau = M qddot^r + h`` gives ``xddot = xddot^d + K_P e + K_D edot``."""
    plant, context = arm
    rng = np.random.default_rng(0)
    q = Q0 + rng.normal(0, 0.05, 3)
    qdot = rng.normal(0, 0.3, 3)
    x, J, Jdot_qdot, M, h = end_effector_kinematics(plant, context, q, qdot, ARM.end_effector_frame)
    ref = np.concatenate([x + [0.01, -0.02, 0.03], [0.1, 0.0, -0.2], [0.5, 0.3, -1.0]])
    tau = task_space_torque(M, h, J, Jdot_qdot, x, qdot, ref, **GAINS)
    # Forward dynamics of the frictionless arm: M qddot + h = tau.
    qddot = np.linalg.solve(M, tau - h)
    xddot = J @ qddot + Jdot_qdot
    expected = ref[6:9] + GAINS["k_p"] * (ref[0:3] - x) + GAINS["k_d"] * (ref[3:6] - J @ qdot)
    np.testing.assert_allclose(xddot, expected, rtol=1e-9, atol=1e-9)


def test_task_space_torque_at_rest_on_target_holds_against_gravity(arm):
    plant, context = arm
    x, J, Jdot_qdot, M, h = end_effector_kinematics(plant, context, Q0, np.zeros(3), ARM.end_effector_frame)
    ref = np.concatenate([x, np.zeros(6)])
    tau = task_space_torque(M, h, J, Jdot_qdot, x, np.zeros(3), ref, **GAINS)
    np.testing.assert_allclose(tau, -plant.CalcGravityGeneralizedForces(context), atol=1e-9)
    assert abs(tau[1]) > 1.0  # the shoulder pitch carries the arm's weight


def test_sliding_variable_is_actual_minus_desired_and_zero_on_the_error_manifold(arm):
    plant, context = arm
    x, J, _, _, _ = end_effector_kinematics(plant, context, Q0, np.zeros(3), ARM.end_effector_frame)
    # End effector 1 mm above its target at rest: J s points up (actual minus desired).
    ref = np.concatenate([x - [0.0, 0.0, 1e-3], np.zeros(6)])
    s = task_sliding_variable(J, x, np.zeros(3), ref, **GAINS)
    np.testing.assert_allclose(J @ s, [0.0, 0.0, 10.0 * 1e-3], atol=1e-12)
    # Moving down at K_P / K_D times the error: on the manifold edot = -(K_P/K_D) e, s = 0.
    qdot = np.linalg.solve(J, [0.0, 0.0, -10.0 * 1e-3])
    np.testing.assert_allclose(task_sliding_variable(J, x, qdot, ref, **GAINS), 0.0, atol=1e-12)


def test_task_space_controller_system_matches_the_functions(arm):
    plant, context = arm
    system = ArmTaskSpaceController(plant, ARM.joint_names, ArmTaskConfig(), end_effector_frame=ARM.end_effector_frame)
    ctx = system.CreateDefaultContext()
    qdot = np.array([0.1, -0.2, 0.3])
    x, J, Jdot_qdot, M, h = end_effector_kinematics(plant, context, Q0, qdot, ARM.end_effector_frame)
    ref = np.concatenate([x + [0.0, 0.0, 0.01], np.zeros(3), [0.0, 0.0, 0.5]])
    system.GetInputPort("joint_position").FixValue(ctx, Q0)
    system.GetInputPort("joint_velocity").FixValue(ctx, qdot)
    system.GetInputPort("ee_reference").FixValue(ctx, ref)
    np.testing.assert_allclose(system.GetOutputPort("ee_position").Eval(ctx), x)
    np.testing.assert_allclose(
        system.GetOutputPort("task_torque").Eval(ctx), task_space_torque(M, h, J, Jdot_qdot, x, qdot, ref, **GAINS)
    )
    np.testing.assert_allclose(system.GetOutputPort("sliding_variable").Eval(ctx), task_sliding_variable(J, x, qdot, ref, **GAINS))


def test_sample_hold_samples_at_initialization_and_then_holds():
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.primitives import ConstantVectorSource

    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource([1.0, -0.6, 1.2]))
    hold = builder.AddSystem(SampleHold(3, 0.001))
    builder.Connect(source.get_output_port(), hold.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.Initialize()
    held = hold.get_output_port().Eval(hold.GetMyContextFromRoot(simulator.get_context()))
    np.testing.assert_allclose(held, [1.0, -0.6, 1.2])  # a ZeroOrderHold would output zeros here


# ---------------------------------------------------------------------------------------------
# Scenario and diagram.


def test_scenario_loads_and_names_bad_arm_and_gain_keys():
    scenario = load_scenario(SCENARIO)
    assert scenario.controller.kind == "arm_task_space"
    with pytest.raises(ScenarioError, match=r"controller\.arm\.period_s"):
        load_scenario(SCENARIO, "{controller: {arm: {period_s: 0.0}}}")
    with pytest.raises(ScenarioError, match=r"controller\.compensator_gains\.gamma_2"):
        load_scenario(SCENARIO, "{controller: {compensator_gains: {gamma_2: -1.0}}}")
    with pytest.raises(ScenarioError, match=r"controller\.arm\.z_amplitude"):
        load_scenario(SCENARIO, "{controller: {arm: {z_amplitude: 0.1}}}")


@pytest.mark.parametrize("mode", ["hosm", "oracle"])
def test_controller_reads_encoders_only_except_the_oracle(mode):
    scenario = load_scenario(SCENARIO, f"{{controller: {{compensator: {mode}}}}}")
    controller = build_arm_controller(scenario)
    inputs = {controller.get_input_port(i).get_name() for i in range(controller.num_input_ports())}
    expected = {"joint_position", "joint_velocity"}
    assert inputs == (expected | {"ground_truth_friction_torque"} if mode == "oracle" else expected)
    outputs = {controller.get_output_port(i).get_name() for i in range(controller.num_output_ports())}
    assert outputs == {
        "joint_torque", "ee_position_m", "ee_position_desired_m", "sliding_variable_radps",
        "theta_hat", "u", "compensation_torque_nm",
    }


def test_compare_modes_parsing_and_table():
    assert parse_modes("none, hosm") == ["none", "hosm"]
    with pytest.raises(ValueError, match="unknown mode"):
        parse_modes("none,magic")
    table = comparison_table({"none": {"z_rmse_m": 0.0133, "z_rmse_per_period_m": [0.0137, 0.0132]}})
    assert "| none | 13.3 | 13.7 | 13.2 |" in table


# ---------------------------------------------------------------------------------------------
# Closed loop: the study itself.


@pytest.fixture(scope="module")
def comparison(tmp_path_factory):
    """``afc-compare diagrams/manipulator_3dof.yaml --modes none,...,oracle`` (5 x 16 s simulated)."""
    from afc_drake.apps.compare import compare

    out = tmp_path_factory.mktemp("arm_compare")
    modes = ["none", "coulomb_viscous", "first_order", "hosm", "oracle"]
    compare(load_scenario(SCENARIO), modes, out, progress=False, plots=False)
    results = json.loads((out / "comparison.json").read_text())
    assert list(results) == modes and (out / "comparison.md").is_file()
    return results


@pytest.mark.closed_loop
def test_friction_matters_without_compensation(comparison):
    """Item 2 premise: uncompensated friction leaves a clearly visible z error (Fig. 4)."""
    none = comparison["none"]
    assert none["error"] is None
    assert none["z_rmse_m"] > 5e-3  # 10 % of the 0.05 m amplitude
    assert comparison["oracle"]["z_rmse_m"] < 0.05 * none["z_rmse_m"]


@pytest.mark.closed_loop
def test_hosm_error_falls_as_theta_adapts_then_settles(comparison):
    """Item 2: last period's RMSE <= 0.3 x the first period's and <= 0.3 x the ``none`` run's."""
    hosm, none = comparison["hosm"], comparison["none"]
    per_period = hosm["z_rmse_per_period_m"]
    assert len(per_period) >= 5
    assert per_period[-1] <= 0.3 * per_period[0]
    assert per_period[-1] <= 0.3 * none["z_rmse_per_period_m"][-1]
    # Settled: the later periods stay within 1.5x of each other.
    tail = per_period[2:]
    assert max(tail) <= 1.5 * min(tail)
    # theta_c adapted towards the joints' friction (true stiction 3.8 / 2.6 N m at the pitch joints).
    for joint in ("arm_joint_2", "arm_joint_3"):
        assert 1.0 < hosm["theta_final"][joint][0] < 15.0


@pytest.mark.closed_loop
def test_hosm_against_the_other_modes(comparison):
    """Item 3: hosm beats none and coulomb_viscous, is within 2x of oracle, smoother than first_order."""
    z = {mode: m["z_rmse_m"] for mode, m in comparison.items()}
    assert z["hosm"] < z["none"]
    assert z["hosm"] < z["coulomb_viscous"]
    assert z["hosm"] <= 2.0 * z["oracle"]
    tv = {mode: m["torque_total_variation_nm_per_s"] for mode, m in comparison.items()}
    assert tv["hosm"] < tv["first_order"]


@pytest.mark.closed_loop
def test_hosm_recovers_after_the_friction_doubles(tmp_path):
    """Item 4: friction x2 at a period boundary; within three periods the error is back to
    within 1.5x its level in the period before the change."""
    from afc_drake.analysis import metrics
    from afc_drake.simulation import simulate

    change_s = 6.0  # after three periods, settled; three periods after it (12 s, not the file's 16 s)
    scenario = load_scenario(
        SCENARIO, f"{{duration: 12.0, plant: {{friction_change: {{time_s: {change_s}, scale: 2.0}}}}}}"
    )
    arm_config = scenario.controller.arm
    assert scenario.duration >= change_s + 3 * arm_config.period_s
    log, _, _, station, _ = simulate(scenario, progress=False)
    assert "error" not in log
    t = np.asarray(log["time_s"])
    per_period = metrics.arm_metrics(scenario, log, station)["z_rmse_per_period_m"]
    k = int(round((change_s - arm_config.start_s) / arm_config.period_s))  # first period after
    before = per_period[k - 1]

    # The plant's friction did double, and it visibly disturbed the tracking.
    tau_f = np.abs(np.asarray(log["ground_truth_friction_torque_nm"]))[:, 1:]
    window = arm_config.period_s
    before_f = tau_f[(t >= change_s - window) & (t < change_s)].mean()
    after_f = tau_f[(t >= change_s + 2 * window) & (t < change_s + 3 * window)].mean()
    assert after_f == pytest.approx(2.0 * before_f, rel=0.2)
    assert per_period[k] > 1.5 * before

    # Recovered within three periods, by re-adapting theta_c.
    assert per_period[k + 2] <= 1.5 * before
    theta = np.asarray(log["controller_theta_hat_si"])
    theta_at_change = theta[np.searchsorted(t, change_s)]
    for i in (1, 2):  # the pitch joints carry the motion
        assert theta[-1, i] > 1.5 * theta_at_change[i]


@pytest.mark.closed_loop
@pytest.mark.parametrize("seed", [1, 3])
def test_hosm_claims_hold_on_other_noise_seeds(seed):
    """Items 2 and 3 on other noise realisations than the scenario's seed 0: the claims are
    properties of the compensator, not of one draw of the sensor noise (why these seeds:
    docs/results.md, "Figures behind the tests")."""
    from afc_drake.analysis import metrics
    from afc_drake.simulation import simulate

    results = {}
    for mode in ("hosm", "oracle"):
        scenario = load_scenario(SCENARIO, f"{{random_seed: {seed}, controller: {{compensator: {mode}}}}}")
        log, wall, _, station, _ = simulate(scenario, progress=False)
        results[mode] = metrics.compute(scenario, log, wall, station)
        assert results[mode]["error"] is None
    hosm = results["hosm"]
    assert hosm["z_rmse_m"] <= 2.0 * results["oracle"]["z_rmse_m"]
    assert hosm["z_rmse_per_period_m"][-1] <= 0.3 * hosm["z_rmse_per_period_m"][0]
    for joint in ("arm_joint_2", "arm_joint_3"):
        assert 1.0 < hosm["theta_final"][joint][0] < 15.0
