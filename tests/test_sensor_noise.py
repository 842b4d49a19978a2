"""Sensor imperfections the EKF and the controller live with (afc_drake/plant/sensors.py): encoder
quantisation and the per-run random bias of every sensor, alone and in the station."""

import numpy as np
import pytest

from afc_drake.plant.sensors import NoiseConfig, SampleMean, SensorNoise
from afc_drake.scenario import ScenarioError, load_scenario
from afc_drake.simulation import make_station

PERIOD_S = 1e-3


def readings(system, true_signal, times):
    """The block's output for a constant true input at each of ``times`` (one row each)."""
    context = system.CreateDefaultContext()
    system.get_input_port().FixValue(context, np.asarray(true_signal, dtype=float))
    out = []
    for t in times:
        context.SetTime(t)
        out.append(system.get_output_port().Eval(context).copy())
    return np.array(out)


def station_readings(scenario_text, port, samples=200):
    """``port`` of a humanoid station at rest (its initial state) at sample times 0..samples-1 ms,
    and the station."""
    station = make_station(load_scenario(None, scenario_text))
    context = station.diagram.CreateDefaultContext()
    station.diagram.GetInputPort("joint_torque").FixValue(context, np.zeros(12))
    out = []
    for k in range(samples):
        context.SetTime(k * PERIOD_S)
        out.append(station.diagram.GetOutputPort(port).Eval(context).copy())
    return np.array(out), station, context


# --- Quantisation ---------------------------------------------------------------------------


def test_quantised_reading_is_a_multiple_of_the_resolution_nearest_the_signal():
    """Without noise the reading is the multiple of the resolution nearest the true value (so it
    is within half a step of it), and a signal that moves less than half a step reads the same."""
    quantum = 1e-3
    system = SensorNoise(4, NoiseConfig(quantum=quantum), seed=0, stream=1, period_s=PERIOD_S)
    rng = np.random.default_rng(0)
    for signal in rng.uniform(-2.0, 2.0, (50, 4)):
        y = readings(system, signal, [0.0])[0]
        np.testing.assert_allclose(y / quantum, np.round(y / quantum), rtol=0, atol=1e-9)
        assert np.all(np.abs(y - signal) <= 0.5 * quantum + 1e-12)
    counts = np.array([123.0, -500.0, 0.0, 1000.0])
    on_a_count = readings(system, counts * quantum, [0.0])[0]
    np.testing.assert_allclose(on_a_count, counts * quantum, rtol=0, atol=1e-15)
    for nudge in (0.4, -0.4):
        np.testing.assert_array_equal(readings(system, (counts + nudge) * quantum, [0.0])[0], on_a_count)
    np.testing.assert_allclose(readings(system, (counts + 0.6) * quantum, [0.0])[0],
                               (counts + 1) * quantum, rtol=0, atol=1e-15)


def test_station_encoders_read_multiples_of_their_resolution():
    """The shipped encoders (1.2e-5 rad resolution, 2e-5 rad noise): every joint position the
    controller gets is a whole number of counts, and within noise of the true angle."""
    scenario = load_scenario(None, "plant: {robot: reemc_c}")
    quantum = scenario.plant.encoders.position.quantum
    assert quantum == pytest.approx(1.2e-5)
    q, station, context = station_readings("plant: {robot: reemc_c}", "joint_position")
    counts = q / quantum
    np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-6)
    x = station.diagram.GetOutputPort("ground_truth_state").Eval(context)
    plant = station.plant
    true_q = np.array([x[plant.GetJointByName(j).position_start()] for j in station.joint_names])
    sigma = scenario.plant.encoders.position.sigma
    assert np.all(np.abs(q - true_q) < 5 * sigma + quantum)
    assert len(np.unique(q[:, 3])) > 3  # the noise moves it by whole counts


# --- Per-run random bias ----------------------------------------------------------------------


def test_random_bias_is_constant_within_a_run_and_set_by_the_seed():
    """``bias_sigma``: one bias per element and run, drawn from the seed: the reading of a
    constant signal is signal + bias at every sample; the same seed gives the same bias, other
    seeds other biases."""
    config = NoiseConfig(bias=0.1, bias_sigma=0.05)

    def sensor(seed, stream=3):
        return SensorNoise(3, config, seed=seed, stream=stream, period_s=PERIOD_S)

    a = sensor(7)
    y = readings(a, [1.0, -2.0, 0.5], np.arange(300) * PERIOD_S)
    np.testing.assert_allclose(y - [1.0, -2.0, 0.5], np.tile(a.bias, (300, 1)), atol=1e-15)
    np.testing.assert_array_equal(sensor(7).bias, a.bias)
    assert not np.allclose(a.bias, 0.1)  # the random part is there
    others = [sensor(seed).bias for seed in (8, 9, 10)] + [sensor(7, stream=4).bias]
    for b in others:
        assert np.all(np.abs(b - a.bias) > 1e-6)
    # Read in any order, from any context: still the same bias (no state).
    np.testing.assert_allclose(readings(a, [0.0, 0.0, 0.0], [0.2, 0.0, 0.1]), np.tile(a.bias, (3, 1)), atol=1e-15)


def test_random_bias_has_the_configured_spread():
    """Over 400 runs (seeds) the biases have mean ``bias`` and standard deviation ``bias_sigma``
    (to sampling error: 1200 draws, 2 % on the spread, ~3 sigma), and they are uncorrelated
    across elements."""
    config = NoiseConfig(bias=0.1, bias_sigma=0.05)
    biases = np.array([SensorNoise(3, config, seed=s, stream=3, period_s=PERIOD_S).bias
                       for s in range(400)])
    assert biases.mean() == pytest.approx(0.1, abs=3 * 0.05 / np.sqrt(biases.size))
    assert biases.std() == pytest.approx(0.05, rel=0.07)
    correlation = np.corrcoef(biases.T)[np.triu_indices(3, 1)]
    assert np.all(np.abs(correlation) < 0.2)


def test_station_gyro_bias_is_the_runs_own_and_its_readings_carry_it():
    """The shipped gyro (bias_sigma 5e-4 rad/s, noise 2e-4 rad/s): the robot at rest reads its
    run's bias on average (200 samples: to 3 x 2e-4 / sqrt(200) = 4e-5), and another random_seed
    is another bias."""
    omega, station, _ = station_readings("plant: {robot: reemc_c}", "imu_angular_velocity")
    bias = station.sensors["imu_angular_velocity"].bias
    assert np.all(np.abs(bias) > 0.0) and np.all(np.abs(bias) < 5 * 5e-4)
    np.testing.assert_allclose(omega.mean(axis=0), bias, atol=3 * 2e-4 / np.sqrt(len(omega)))
    again = make_station(load_scenario(None, "plant: {robot: reemc_c}"))
    np.testing.assert_array_equal(again.sensors["imu_angular_velocity"].bias, bias)
    other = make_station(load_scenario(None, "random_seed: 1\nplant: {robot: reemc_c}"))
    assert np.all(np.abs(other.sensors["imu_angular_velocity"].bias - bias) > 1e-8)


# --- The accelerometer's mean over a tick -----------------------------------------------------


def tick_readings(values, sample_period_s=1e-3, output_period_s=5e-3):
    """`SampleMean` fed ``values[k]`` at sample ``k`` (a time-driven source), read where a
    controller reads it: at each output instant, before that instant's events (as a
    ``SampleHold`` of the controller sees it)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder, LeafSystem

    values = np.asarray(values, dtype=float)

    class Samples(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareVectorOutputPort("y", values.shape[1], lambda c, o: o.SetFromVector(
                values[int(round(c.get_time() / sample_period_s))]), prerequisites_of_calc={self.time_ticket()})

    builder = DiagramBuilder()
    source = builder.AddSystem(Samples())
    mean = builder.AddSystem(SampleMean(values.shape[1], sample_period_s, output_period_s))
    builder.Connect(source.get_output_port(), mean.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = mean.GetMyContextFromRoot(simulator.get_mutable_context())
    per = int(round(output_period_s / sample_period_s))
    out = []
    for k in range((len(values) - 1) // per + 1):
        simulator.AdvanceTo(k * output_period_s)
        out.append(mean.get_output_port().Eval(context).copy())
    return np.array(out)


def test_the_tick_mean_is_the_mean_of_the_tick_s_samples_and_sees_what_falls_between_ticks():
    """Read every 5 ms, the mean of the 1 ms samples after the last reading up to this one (the
    one at the reading itself without delay): a ramp reads the mean of its five samples; a
    1 ms jolt between two readings is in the next one at a fifth of its size, where the latest
    sample would miss it."""
    k = np.arange(31)
    ramp = np.column_stack([k, k**2, np.ones_like(k)]).astype(float)
    read = tick_readings(ramp)
    np.testing.assert_allclose(read[0], ramp[0])
    for i in range(1, len(read)):
        np.testing.assert_allclose(read[i], ramp[5 * i - 4:5 * i + 1].mean(axis=0), rtol=1e-12)
    jolt = np.zeros((31, 1))
    jolt[12] = 5.0
    np.testing.assert_allclose(tick_readings(jolt)[:, 0], [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    assert jolt[::5].max() == 0.0  # the latest sample at each reading never sees it


def test_the_tick_mean_needs_whole_samples_per_tick():
    with pytest.raises(ValueError, match="whole multiple"):
        SampleMean(3, 1e-3, 2.5e-3)
    with pytest.raises(ScenarioError, match="plant.imu.rate_hz"):
        load_scenario(None, "plant: {robot: reemc_c, imu: {rate_hz: 1000.0, accelerometer_mean_over_tick: true}}\n"
                            "controller: {rate_hz: 300.0}")
    station = make_station(load_scenario(None, "plant: {robot: reemc_c, imu: {accelerometer_mean_over_tick: true}}"))
    names = [s.get_name() for s in station.diagram.GetSystems()]
    assert "imu_linear_acceleration_mean" in names and "imu_angular_velocity_mean" not in names
