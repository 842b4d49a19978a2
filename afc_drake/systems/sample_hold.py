"""The controller's sampling boundary: sample-and-hold at the controller rate.

Every controller reads the robot through these holds (or through the EKF, which samples too):
the blocks downstream are stateless, so they compute once per tick, and the plant sees the new
torque one plant step after the tick (what a real robot's compute latency would give).
"""

import numpy as np
from pydrake.systems.framework import LeafSystem


class SampleHold(LeafSystem):
    """Sample-and-hold of a vector at ``period_s``, also sampled at initialization.

    Like Drake's ``ZeroOrderHold`` (periodic, offset 0), except that it samples at
    initialization and on forced discrete updates too: its output is never the all-zero vector
    before the first periodic sample (an invalid base quaternion, or the arm's singular q = 0),
    and one replayed controller tick (``metrics.time_controller_ticks``) samples its inputs.

    Input ``sampled`` (n); output ``held`` (n), the last sample (discrete state).
    """

    def __init__(self, size: int, period_s: float):
        super().__init__()
        if not (np.isfinite(period_s) and period_s > 0.0):
            raise ValueError(f"SampleHold: period_s must be > 0, got {period_s}")
        self._input = self.DeclareVectorInputPort("sampled", size)
        self._state = self.DeclareDiscreteState(size)
        self.DeclareStateOutputPort("held", self._state)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)
        self.DeclareForcedDiscreteUpdateEvent(self._sample)

    def _sample(self, context, discrete_state) -> None:
        discrete_state.set_value(self._state, self._input.Eval(context))


def add_sampled_inputs(builder, names, sizes, period_s) -> dict:
    """Exports inputs ``names`` through `SampleHold` blocks; returns name -> the held port."""
    held = {}
    for name, size in zip(names, sizes):
        hold = builder.AddNamedSystem(f"sample_{name}", SampleHold(size, period_s))
        builder.ExportInput(hold.get_input_port(), name)
        held[name] = hold.get_output_port()
    return held
