"""The contact schedule's rule (C1): a swinging sole is declared landed by its estimated normal
force late in its swing, stays landed through a bounce, and the plan takes over at its touch-down."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from afc_drake.control.contact_schedule import (
    ContactDetectionConfig,
    ContactScheduler,
    detect_touchdown,
)

CONFIG = ContactDetectionConfig(enabled=True, touchdown_force_n=60.0, earliest_touchdown_fraction=0.6, early_share=0.02)


def test_a_late_force_lands_the_sole_early_and_the_latch_survives_a_bounce():
    plan, landed = np.array([1.0, 0.0]), np.zeros(2, bool)
    shares, landed = detect_touchdown(plan, [np.nan, 0.9], [800.0, 10.0], landed, CONFIG)
    np.testing.assert_array_equal(shares, [1.0, 0.0])  # nothing yet
    shares, landed = detect_touchdown(plan, [np.nan, 0.92], [700.0, 120.0], landed, CONFIG)
    np.testing.assert_array_equal(shares, [1.0, 0.02])
    shares, landed = detect_touchdown(plan, [np.nan, 0.94], [700.0, 0.0], landed, CONFIG)  # the heel bounces
    np.testing.assert_array_equal(shares, [1.0, 0.02])
    shares, landed = detect_touchdown(np.array([0.9, 0.1]), [np.nan, np.nan], [600.0, 200.0], landed, CONFIG)
    np.testing.assert_array_equal(shares, [0.9, 0.1])
    assert not landed.any()


def test_an_early_force_in_the_swing_is_not_a_landing():
    shares, landed = detect_touchdown(np.array([1.0, 0.0]), [np.nan, 0.3], [800.0, 500.0], np.zeros(2, bool), CONFIG)
    np.testing.assert_array_equal(shares, [1.0, 0.0])
    assert not landed.any()


def test_the_block_latches_at_its_tick_and_passes_the_plan_through_without_delay():
    builder = DiagramBuilder()
    scheduler = builder.AddSystem(ContactScheduler(CONFIG, 0.005))
    for port, value in (("plan_contact_schedule", [1.0, 0.0]), ("swing_fraction", [np.nan, 0.8]),
                        ("estimated_contact_wrenches", [0, 0, 800, 0, 0, 0, 0, 0, 100, 0, 0, 0])):
        source = builder.AddSystem(ConstantVectorSource(np.array(value, dtype=float)))
        builder.Connect(source.get_output_port(), scheduler.GetInputPort(port))
    simulator = Simulator(builder.Build())
    context = scheduler.GetMyContextFromRoot(simulator.get_context())
    np.testing.assert_array_equal(scheduler.GetOutputPort("contact_schedule").Eval(context), [1.0, 0.0])
    simulator.AdvanceTo(0.0051)
    np.testing.assert_array_equal(scheduler.GetOutputPort("contact_schedule").Eval(context), [1.0, 0.02])
    np.testing.assert_array_equal(scheduler.GetOutputPort("early_touchdown").Eval(context), [0.0, 1.0])


@pytest.mark.parametrize("key, value", [("touchdown_force_n", 0.0), ("earliest_touchdown_fraction", 1.5),
                                        ("early_share", 0.0)])
def test_bad_settings_name_the_key(key, value):
    with pytest.raises(ValueError, match=f"controller.walking.contact_detection.{key}"):
        ContactDetectionConfig(**{key: value}).validate()
