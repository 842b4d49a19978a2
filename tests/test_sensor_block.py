"""The sensor noise block (afc_drake/plant/sensors.py): ports, validation, and the independence of
its draws (every element of a sample, every sample, and the run's bias draw)."""

import numpy as np
import pytest

from afc_drake.plant.sensors import NoiseConfig, SensorNoise

PERIOD_S = 1e-3


def block(config, size=4, **kwargs):
    return SensorNoise(size, config, seed=11, stream=3, period_s=PERIOD_S, **kwargs)


def readings(system, signal, samples):
    context = system.CreateDefaultContext()
    system.get_input_port().FixValue(context, signal)
    out = []
    for k in range(samples):
        context.SetTime(k * PERIOD_S)
        out.append(system.get_output_port().Eval(context).copy())
    return np.array(out)


def test_ports_and_name():
    system = block(NoiseConfig())
    assert system.get_name() == "sensor_noise"
    assert block(NoiseConfig(), name="gyro").get_name() == "gyro"
    assert [system.get_input_port(i).get_name() for i in range(system.num_input_ports())] == ["true"]
    assert [system.get_output_port(i).get_name() for i in range(system.num_output_ports())] == ["measured"]
    assert system.get_input_port().size() == system.get_output_port().size() == 4


def test_without_noise_the_reading_is_the_signal_plus_the_bias():
    signal = np.array([0.5, -2.0, 3.25, 0.0])
    out = readings(block(NoiseConfig(bias=0.125)), signal, 3)
    np.testing.assert_array_equal(out, np.tile(signal + 0.125, (3, 1)))


def test_every_element_and_sample_draws_its_own_noise():
    """White noise of sigma 1 on a zero signal: the 4 elements of a sample differ, and so do the
    samples; none of them is the run's bias draw (bias_sigma 1, drawn once, k = -1)."""
    system = block(NoiseConfig(sigma=1.0, bias_sigma=1.0))
    bias = system.bias
    white = readings(system, np.zeros(4), 50) - bias
    for row in white:
        assert len(set(row.tolist())) == 4
    assert len({tuple(row) for row in white}) == 50
    for row in white:
        assert not np.allclose(row, bias)  # the bias is not the draw of any sample
    assert np.all(np.abs(white) < 6.0)


@pytest.mark.parametrize("changes, message", [
    ({"sigma": -0.1}, r"sensor_noise\.sigma must be finite and >= 0, got -0\.1"),
    ({"sigma": float("nan")}, r"sensor_noise\.sigma must be finite and >= 0, got nan"),
    ({"bias_sigma": float("inf")}, r"sensor_noise\.bias_sigma must be finite and >= 0"),
    ({"quantum": -1.0}, r"sensor_noise\.quantum must be finite and >= 0"),
    ({"bias": float("nan")}, r"sensor_noise\.bias must be finite, got nan"),
])
def test_bad_noise_raises_naming_the_sensor_and_key(changes, message):
    with pytest.raises(ValueError, match=message):
        block(NoiseConfig(**changes))


def test_the_error_names_the_block():
    with pytest.raises(ValueError, match=r"imu_accelerometer\.sigma must be"):
        block(NoiseConfig(sigma=-1.0), name="imu_accelerometer")
