"""Seeded, stateless sensor noise: white noise, constant bias, quantisation.

Every sensor of the simulated robot (encoders, gyroscope, accelerometer) is the true signal passed
through a :class:`SensorNoise` block. The noise of sample ``k`` (``k = round(t / period)``) is row
``k mod B`` of block ``k // B`` of ``B = NOISE_BLOCK`` samples, drawn at once from a generator
seeded by ``(seed, stream, block)`` (the bias from its own ``(seed, stream, -1)``): it is a pure
function of time, so the block has no state, two contexts never share a random stream, and the
same scenario always gives the same measurements. Drawing a block at a time costs one generator
seeding (~30 us) per ``B`` samples instead of one per sample.
"""


from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem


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


#: Samples per generator seeding (see the module docstring).
NOISE_BLOCK = 1000


def noise_block(seed: int, stream: int, block: int, n: int) -> np.ndarray:
    """Standard normal samples ``NOISE_BLOCK x n``: block ``block`` of noise stream ``stream``."""
    # Generator key block + 1, so that the bias draw (block -1) has its own key 0.
    return np.random.default_rng((seed, stream, block + 1)).standard_normal((NOISE_BLOCK, n))


def noise_sample(seed: int, stream: int, k: int, n: int) -> np.ndarray:
    """Standard normal vector (n) of sample ``k >= 0`` of noise stream ``stream``."""
    block, row = divmod(k, NOISE_BLOCK)
    return noise_block(seed, stream, block, n)[row]


def bias_sample(seed: int, stream: int, n: int) -> np.ndarray:
    """Standard normal vector (n) that draws the per-run bias of noise stream ``stream``."""
    return noise_block(seed, stream, -1, n)[0]


def corrupt(signal, config: NoiseConfig, bias: np.ndarray, white: np.ndarray) -> np.ndarray:
    """signal + bias + sigma * white, then quantised to ``config.quantum``."""
    y = np.asarray(signal) + bias + config.sigma * white
    if config.quantum > 0:
        y = config.quantum * np.round(y / config.quantum)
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
        self._bias = config.bias + config.bias_sigma * bias_sample(seed, stream, size)
        # Memo of `noise_block` for the latest block: a pure function of (seed, stream, block),
        # so this holds no simulation state (any context, any order, gives the same noise).
        self._memo_block, self._memo_white = None, None
        port = self.DeclareVectorInputPort("true", size)
        self.DeclareVectorOutputPort(
            "measured", size, self._calc, prerequisites_of_calc={port.ticket(), self.time_ticket()}
        )

    @property
    def bias(self) -> np.ndarray:
        """The bias of this run (true value, for tests and metrics only)."""
        return self._bias.copy()

    def _calc(self, context, output):
        signal = self.get_input_port(0).Eval(context)
        if self._config.sigma > 0:
            block, row = divmod(int(round(context.get_time() / self._period)), NOISE_BLOCK)
            if block != self._memo_block:
                self._memo_white = noise_block(self._seed, self._stream, block, self._n)
                self._memo_block = block
            white = self._memo_white[row]
        else:
            white = 0.0
        output.SetFromVector(corrupt(signal, self._config, self._bias, white))
