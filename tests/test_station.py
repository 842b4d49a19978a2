"""The friction-affected plant (station): drives, sensors, ports, and closed-loop plant checks."""

import numpy as np
import pytest

from afc_drake.plant.drives import ActuatorConfig, ActuatorModel
from afc_drake.plant.sensors import NoiseConfig, SensorNoise
from afc_drake.scenario import load_scenario
from afc_drake.simulation import make_station, simulate

WEIGHT_N = 86.0 * 9.81


def test_station_exports_measurements_and_named_ground_truth_only():
    station = make_station(load_scenario(None, "plant: {robot: reemc_c}"))
    d = station.diagram
    inputs = [d.get_input_port(i).get_name() for i in range(d.num_input_ports())]
    outputs = [d.get_output_port(i).get_name() for i in range(d.num_output_ports())]
    assert inputs == ["joint_torque"]
    measurements = [o for o in outputs if not o.startswith("ground_truth_")]
    assert measurements == [
        "joint_position", "joint_velocity", "imu_angular_velocity", "imu_linear_acceleration", "motor_current",
    ]
    assert d.GetOutputPort("joint_position").size() == 12


def test_imu_at_rest_reads_gravity_in_its_z_down_frame():
    scenario = load_scenario(None, "plant: {imu: {gyro: {sigma: 0.0, bias_sigma: 0.0}, accelerometer: {sigma: 0.0, bias_sigma: 0.0}}}")
    station = make_station(scenario)
    context = station.diagram.CreateDefaultContext()
    station.diagram.GetInputPort("joint_torque").FixValue(context, np.zeros(12))
    accel = station.diagram.GetOutputPort("imu_linear_acceleration").Eval(context)
    gyro = station.diagram.GetOutputPort("imu_angular_velocity").Eval(context)
    # Specific force at rest is +g up; the IMU's z axis points down (REEM-C's imu_link).
    np.testing.assert_allclose(accel, [0.0, 0.0, -9.81], atol=1e-9)
    np.testing.assert_allclose(gyro, np.zeros(3), atol=1e-12)


def test_sensor_noise_is_seeded_biased_and_independent_of_context():
    config = NoiseConfig(sigma=0.01, bias=0.5, bias_sigma=0.0, quantum=0.0)
    a = SensorNoise(3, config, seed=7, stream=1, period_s=1e-3)
    b = SensorNoise(3, config, seed=7, stream=1, period_s=1e-3)
    c = SensorNoise(3, config, seed=8, stream=1, period_s=1e-3)
    samples = {}
    for name, system in (("a", a), ("b", b), ("c", c)):
        context = system.CreateDefaultContext()
        system.get_input_port().FixValue(context, np.zeros(3))
        out = []
        for k in range(2000):
            context.SetTime(k * 1e-3)
            out.append(system.get_output_port().Eval(context).copy())
        samples[name] = np.array(out)
    np.testing.assert_array_equal(samples["a"], samples["b"])  # same seed: same data
    # A pure function of time: read backwards, the same data.
    context = a.CreateDefaultContext()
    a.get_input_port().FixValue(context, np.zeros(3))
    for k in (1999, 1000, 999, 0):
        context.SetTime(k * 1e-3)
        np.testing.assert_array_equal(a.get_output_port().Eval(context), samples["a"][k])
    # Consecutive samples are uncorrelated.
    white = samples["a"] - samples["a"].mean(axis=0)
    lag1 = np.mean(white[1:] * white[:-1]) / np.mean(white * white)
    assert abs(lag1) < 0.05
    assert not np.allclose(samples["a"], samples["c"])
    assert samples["a"].mean() == pytest.approx(0.5, abs=0.002)
    assert samples["a"].std() == pytest.approx(0.01, rel=0.05)


def test_drives_saturate_at_effort_limits_and_apply_the_factor_error():
    k_nom = np.array([10.0, 10.0])
    drive = ActuatorModel(["a", "b"], k_nom, [50.0, 50.0], ActuatorConfig(torque_factor_error=0.2))
    context = drive.CreateDefaultContext()
    drive.get_input_port().FixValue(context, [30.0, -400.0])
    current = drive.GetOutputPort("motor_current").Eval(context)
    applied = drive.GetOutputPort("applied_torque").Eval(context)
    np.testing.assert_allclose(current, [3.0, -5.0])  # 400 N m asks 40 A: capped at 50/10 A
    np.testing.assert_allclose(applied, [36.0, -60.0])  # the true factor is 20 % larger


def test_drives_switch_off_a_motor_on_non_finite_command(caplog):
    drive = ActuatorModel(["a", "b"], [10.0, 10.0], [50.0, 50.0], ActuatorConfig())
    context = drive.CreateDefaultContext()
    drive.get_input_port().FixValue(context, [np.nan, 20.0])
    np.testing.assert_allclose(drive.GetOutputPort("applied_torque").Eval(context), [0.0, 20.0])
    assert "non-finite command" in caplog.text


def arm_hold(extra_nm: float, duration: float = 0.6):
    scenario = load_scenario(
        None,
        f"""
        duration: {duration}
        plant:
          robot: arm3dof
          initial: {{joint_positions_rad: {{arm_joint_1: 0.0, arm_joint_2: -0.6, arm_joint_3: 1.2}}}}
        controller:
          kind: gravity_hold
          rate_hz: 1000.0
          extra_torque_nm: {{arm_joint_3: {extra_nm}}}
        """,
    )
    log, *_ = simulate(scenario, progress=False)
    q = np.asarray(log["ground_truth_state_si"])[:, :3]
    return q - q[0]


def test_arm_under_gravity_compensation_stays_put_below_stiction():
    """Elbow stiction is 2.6 N m (models/arm3dof/drives.yaml): 1.2 N m extra does not move it."""
    dq = arm_hold(1.2)
    assert np.max(np.abs(dq)) < 2e-3  # pre-sliding only (rad)


def test_arm_under_gravity_compensation_moves_above_stiction():
    dq = arm_hold(4.0)
    assert dq[-1, 2] > 0.1  # the elbow slides (rad)
    assert np.max(np.abs(dq[:, :2])) < 0.05  # the other joints, held by their stiction, barely move


@pytest.mark.closed_loop
def test_humanoid_stands_five_seconds_under_a_joint_pd_hold():
    scenario = load_scenario("diagrams/humanoid_stand_check.yaml")
    log, *_ = simulate(scenario, progress=False)
    assert "error" not in log
    t = np.asarray(log["time_s"])
    assert t[-1] == pytest.approx(5.0)
    x = np.asarray(log["ground_truth_state_si"])
    assert np.max(np.abs(x[:, 6] - x[0, 6])) < 0.02  # pelvis height held within 2 cm
    forces = np.asarray(log["sole_contact_forces_n"])
    settled = t >= 0.1  # after touch-down of the 8 contact points
    assert np.all(forces[settled, 6] == 8)  # all 8 contacts active throughout
    total = forces[settled, 2] + forces[settled, 5]
    np.testing.assert_allclose(total / WEIGHT_N, 1.0, atol=0.02)
    # Each foot carries a share, neither lifts off.
    assert forces[settled][:, [2, 5]].min() > 0.3 * WEIGHT_N


def test_same_scenario_same_measurements():
    scenario = load_scenario(None, "duration: 0.2\nplant: {robot: reemc_c}")
    log1, *_ = simulate(scenario, progress=False)
    log2, *_ = simulate(scenario, progress=False)
    for key in ("joint_position_rad", "imu_linear_acceleration_mps2", "ground_truth_state_si"):
        np.testing.assert_array_equal(log1[key], log2[key])


def test_a_controller_is_not_wired_into_a_station_that_takes_amperes():
    """connect_by_name refuses a ``command="current"`` station (A) for the controller's N m."""
    from pydrake.systems.framework import DiagramBuilder  # noqa: PLC0415

    from afc_drake.controllers.build import build_controller, connect_by_name  # noqa: PLC0415

    scenario = load_scenario("diagrams/stand_lcm.yaml")
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(scenario, command="current").diagram)
    controller = builder.AddSystem(build_controller(scenario))
    with pytest.raises(ValueError, match="no 'joint_torque' input.*motor_current"):
        connect_by_name(builder, station, controller)
