"""Seeded, stateless sensor noise: white noise, constant bias, quantisation.

Every sensor of the simulated robot (encoders, gyroscope, accelerometer) is the true signal passed
through a :class:`SensorNoise` block. The noise of sample ``k`` (``k = round(t / period)``; ``k = -1`` draws the bias) is
drawn from a generator seeded by ``(seed, stream, k)``: it is a pure function of time, so the
block has no state, two contexts never share a random stream, and the same scenario always gives
the same measurements.
"""


from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from afc_drake.jit import kernel, warm_up


@dataclass
class NoiseConfig:
    """Noise of one vector sensor; scalars apply to every element."""

    #: Standard deviation of the white noise per sample (sensor units).
    sigma: float = 0.0
    #: Constant bias (sensor units); ``bias_sigma`` draws an extra per-element bias once per run.
    bias: float = 0.0
    bias_sigma: float = 0.0
    #: Quantisation step (sensor units), 0 = none.
    quantum: float = 0.0

    def validate(self, where: str) -> None:
        for name in ("sigma", "bias_sigma", "quantum"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{where}.{name} must be finite and >= 0, got {value}")
        if not np.isfinite(self.bias):
            raise ValueError(f"{where}.bias must be finite, got {self.bias}")


def noise_sample(seed: int, stream: int, k: int, n: int) -> np.ndarray:
    """Standard normal vector (n) of sample ``k`` of noise stream ``stream``."""
    # Sample index k + 1 so that the bias draw can use k = -1 -> 0.
    return np.random.default_rng((seed, stream, k + 1)).standard_normal(n)


@kernel
def corrupt(signal, bias, sigma, white, quantum):
    """signal + bias + sigma * white, then quantised to ``quantum`` (0 = none); float arrays."""
    y = signal + bias + sigma * white
    if quantum > 0:
        y = quantum * np.round(y / quantum)  # half to even, as NumPy's
    return y


class SensorNoise(LeafSystem):
    """Adds seeded noise and a bias to a vector signal (input ``true``, output ``measured``).

    ``stream`` tells independent sensors apart under one scenario seed.
    """

    def __init__(self, size: int, config: NoiseConfig, *, seed: int, stream: int, period_s: float,
                 name: str = "sensor_noise"):
        super().__init__()
        self.set_name(name)
        config.validate(name)
        self._config = config
        self._seed, self._stream, self._period = int(seed), int(stream), float(period_s)
        self._n = size
        self._bias = config.bias + config.bias_sigma * noise_sample(seed, stream, -1, size)
        # Memo of `noise_sample` for the latest sample index: a pure function of (seed, stream,
        # k), so this holds no simulation state (any context, any order, gives the same noise);
        # it saves re-seeding a generator (costly) when a sample is read twice at one time, e.g.
        # by the controller's update and by a logger after the plant step.
        self._memo_k, self._memo_white = None, None
        self._no_white = np.zeros(size)
        port = self.DeclareVectorInputPort("true", size)
        self.DeclareVectorOutputPort(
            "measured", size, self._calc, prerequisites_of_calc={port.ticket(), self.time_ticket()}
        )
        warm_up(self, 0.0)  # the kernel of a sample, compiled now, not in the first sample

    @property
    def bias(self) -> np.ndarray:
        """The bias of this run (true value, for tests and metrics only)."""
        return self._bias.copy()

    def _calc(self, context, output):
        signal = self.get_input_port(0).Eval(context)
        if self._config.sigma > 0:
            k = int(round(context.get_time() / self._period))
            if k != self._memo_k:
                self._memo_white = noise_sample(self._seed, self._stream, k, self._n)
                self._memo_k = k
            white = self._memo_white
        else:
            white = self._no_white
        c = self._config
        output.SetFromVector(corrupt(signal, self._bias, c.sigma, white, c.quantum))


def samples_per_output(sample_period_s: float, output_period_s: float) -> int:
    """How many samples of ``sample_period_s`` one output period of `SampleMean` holds; a
    ValueError unless it is a whole number (at least 1)."""
    ratio = output_period_s / sample_period_s
    if not (np.isfinite(ratio) and ratio >= 1.0 - 1e-9 and abs(ratio - round(ratio)) < 1e-6):
        raise ValueError(f"the output period ({output_period_s:g} s) must be a whole multiple of the "
                         f"sample period ({sample_period_s:g} s)")
    return int(round(ratio))


class SampleMean(LeafSystem):
    """The mean of a sensor's samples over each output period: what an IMU read at a lower rate
    than it samples delivers (its decimation filter; integrated as delta-velocity and
    delta-angle it is the same mean).

    Input ``sampled`` (n), sampled every ``sample_period_s``; output ``mean`` (n): at a time ``t``
    the mean of the samples after the last output instant (a multiple of ``output_period_s``) up
    to and including the one at ``t``, with that one taken from the input directly (no delay).
    Read at the multiples of ``output_period_s`` (a controller's ticks) it is the mean of the
    ``output_period_s / sample_period_s`` samples of the tick. A point sample instead aliases
    what is faster than the reader: a foot's impact lasts a few ms, shorter than a controller's
    tick, and the tick's latest sample taken as its acceleration biases the estimated velocity.

    Discrete state ``[sum (n); count]``, updated every ``sample_period_s``.
    """

    def __init__(self, size: int, sample_period_s: float, output_period_s: float, name: str = "sample_mean"):
        super().__init__()
        self.set_name(name)
        try:
            per_output = samples_per_output(sample_period_s, output_period_s)
        except ValueError as e:
            raise ValueError(f"{name}: {e}") from None
        self._n, self._per_output = size, per_output
        self._sample_period = float(sample_period_s)
        self._input = self.DeclareVectorInputPort("sampled", size)
        self._state = self.DeclareDiscreteState(size + 1)
        self.DeclareVectorOutputPort("mean", size, self._calc,
                                     prerequisites_of_calc={self._input.ticket(), self.xd_ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(sample_period_s, 0.0, self._accumulate)

    def _calc(self, context, output) -> None:
        x = context.get_discrete_state(self._state).get_value()
        output.SetFromVector((x[:self._n] + self._input.Eval(context)) / (x[self._n] + 1.0))

    def _accumulate(self, context, discrete_state) -> None:
        k = int(round(context.get_time() / self._sample_period))
        x = discrete_state.get_mutable_vector(self._state)
        if k % self._per_output == 0:
            # This sample closes an output period (its mean was read at this instant): restart.
            x.SetFromVector(np.zeros(self._n + 1))
        else:
            v = context.get_discrete_state(self._state).get_value()
            x.SetFromVector(np.concatenate([v[:self._n] + self._input.Eval(context), [v[self._n] + 1.0]]))
