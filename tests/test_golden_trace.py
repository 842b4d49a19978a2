"""The controller computes, from the same measurements, the same joint torques as the code did
when ``tests/data/golden_trace.npz`` was recorded (``tests/golden_trace.py``): a change meant to
keep the behaviour (a move, a split, a renamed port) must keep every torque at every tick."""

import numpy as np
import pytest
from golden_trace import CASES, load_trace, replay, scenario_of

#: N m, at every tick and joint: far below the drives' resolution, far above float rounding.
TOLERANCE_NM = 1e-9


@pytest.mark.parametrize("name", sorted(CASES))
def test_replayed_torques_match_the_stored_trace(name):
    times, inputs, stored = load_trace(name)
    # The trace is not empty and moves: a stored zero would let a dead controller pass.
    assert stored.shape[0] > 300 and np.ptp(stored, axis=0).max() > 1.0
    torques = replay(scenario_of(name), times, inputs)
    assert torques.shape == stored.shape
    error = np.abs(torques - stored)
    tick, joint = np.unravel_index(np.argmax(error), error.shape)
    assert error.max() <= TOLERANCE_NM, (
        f"{name}: tick {tick + 1}, joint {joint}: {torques[tick, joint]!r} N m against the "
        f"stored {stored[tick, joint]!r} N m")
