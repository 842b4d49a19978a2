"""The squat reference (Fig. 5a): a smooth, rest-to-rest CoM trajectory of the requested depth."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from afc_drake.balance.com_reference import (
    ComReference,
    ComReferenceConfig,
    septic_blend,
    squat_offset,
)

CONFIG = ComReferenceConfig(depth_m=0.08, period_s=4.0, cycles=3, start_delay_s=0.5)


def test_blend_is_rest_to_rest():
    s0, s1 = septic_blend(0.0), septic_blend(1.0)
    np.testing.assert_allclose(s0, [0, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(s1, [1, 0, 0, 0], atol=1e-12)
    # The polynomial itself (not the clamp) has zero velocity, acceleration and jerk at the ends.
    for tau in (1e-9, 1 - 1e-9):
        np.testing.assert_allclose(septic_blend(tau)[1:], 0.0, atol=1e-6)


def test_blend_derivatives_are_derivatives():
    """s', s'', s''' agree with finite differences of s, s', s''."""
    d = 1e-6
    for tau in np.linspace(0.05, 0.95, 7):
        lo, hi = septic_blend(tau - d), septic_blend(tau + d)
        fd = (hi[:3] - lo[:3]) / (2 * d)
        np.testing.assert_allclose(fd, septic_blend(tau)[1:], rtol=1e-6, atol=1e-6)


def test_depth_reached_and_xy_held():
    half = 0.5 * CONFIG.period_s
    for k in range(CONFIG.cycles):
        bottom = squat_offset(CONFIG.start_delay_s + k * CONFIG.period_s + half, CONFIG)
        np.testing.assert_allclose(bottom[2], -CONFIG.depth_m, atol=1e-12)
    t = np.linspace(0.0, CONFIG.end_time_s + 1.0, 4001)
    profile = np.array([squat_offset(ti, CONFIG) for ti in t])
    assert profile[:, 2].min() == pytest.approx(-CONFIG.depth_m, abs=1e-9)
    assert profile[:, 2].max() <= 1e-15  # never above the start
    np.testing.assert_array_equal(profile[:, [0, 1, 3, 4, 6, 7]], 0.0)


def test_endpoints_at_rest():
    """Before the start, at each cycle's ends, at the bottom and after the end: zero v, a, jerk."""
    half = 0.5 * CONFIG.period_s
    events = [CONFIG.start_delay_s + k * half for k in range(2 * CONFIG.cycles + 1)]
    d = 1e-5
    for te in events:
        for t in (te - d, te + d):
            ref = squat_offset(t, CONFIG)
            # Rest-to-rest: v ~ t^3 and a ~ t^2 next to each event.
            assert abs(ref[5]) < 1e-12 and abs(ref[8]) < 1e-9
        jerk = (squat_offset(te + d, CONFIG)[8] - squat_offset(te - d, CONFIG)[8]) / (2 * d)
        assert abs(jerk) < 1e-4


def test_continuity_and_consistency():
    """Position, velocity and acceleration are continuous and each is the derivative of the last."""
    dt = 1e-4
    t = np.arange(0.0, CONFIG.end_time_s + 0.5, dt)
    p = np.array([squat_offset(ti, CONFIG) for ti in t])
    z, vz, az = p[:, 2], p[:, 5], p[:, 8]
    # No jumps: the largest step change is what a bounded derivative allows.
    assert np.abs(np.diff(z)).max() <= np.abs(vz).max() * dt * 1.01
    assert np.abs(np.diff(vz)).max() <= np.abs(az).max() * dt * 1.01
    np.testing.assert_allclose(np.gradient(z, dt), vz, atol=1e-6)
    np.testing.assert_allclose(np.gradient(vz, dt), az, atol=1e-4)


def test_system_adds_initial_com_latched_from_input():
    initial = np.array([0.01, -0.02, 0.83])
    builder = DiagramBuilder()
    ref = builder.AddSystem(ComReference(CONFIG))
    com = builder.AddSystem(ConstantVectorSource(initial))
    builder.Connect(com.get_output_port(), ref.GetInputPort("com_position_m"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.Initialize()
    ctx = ref.GetMyContextFromRoot(simulator.get_context())
    np.testing.assert_allclose(ref.GetOutputPort("com_reference").Eval(ctx)[0:3], initial)
    # Change the measured CoM afterwards: the reference keeps the latched initial CoM.
    com_ctx = com.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    com.get_mutable_source_value(com_ctx).SetFromVector(initial + 1.0)
    simulator.AdvanceTo(CONFIG.start_delay_s + 0.5 * CONFIG.period_s)
    out = ref.GetOutputPort("com_reference").Eval(ctx)
    np.testing.assert_allclose(out[0:3], initial + [0, 0, -CONFIG.depth_m], atol=1e-12)


def test_system_with_given_initial_com_has_no_input_and_no_feedthrough():
    ref = ComReference(CONFIG, initial_com_m=[0.0, 0.0, 0.8])
    assert ref.num_input_ports() == 0
    ctx = ref.CreateDefaultContext()
    ctx.SetTime(CONFIG.start_delay_s + 0.25 * CONFIG.period_s)
    out = ref.get_output_port().Eval(ctx)
    assert out[5] < 0.0  # going down in the first half
    assert out[2] == pytest.approx(0.8 - 0.5 * CONFIG.depth_m)  # half-way at the blend's middle


@pytest.mark.parametrize(
    "field,value",
    [("depth_m", -0.1), ("period_s", 0.0), ("cycles", -1), ("start_delay_s", -1.0)],
)
def test_config_validation_names_field(field, value):
    config = ComReferenceConfig(**{field: value})
    with pytest.raises(ValueError, match=f"com_reference.{field}"):
        ComReference(config, initial_com_m=[0, 0, 0])


def test_sampled_reference_holds_each_sample_without_delay():
    """With a sample period the output is the profile at the last sample time, held."""
    period = 0.005
    ref = ComReference(CONFIG, initial_com_m=[0.0, 0.0, 0.8], sample_period_s=period)
    simulator = Simulator(ref)
    ctx = simulator.get_mutable_context()
    simulator.Initialize()
    for t in (0.0, 0.7003, 1.2012, 1.50249):  # off the sample times (Drake applies an update
        # due at the end time of AdvanceTo only when the next step starts)
        simulator.AdvanceTo(t)
        sample_time = np.floor(t / period + 1e-9) * period
        expected = squat_offset(sample_time, CONFIG) + np.r_[0.0, 0.0, 0.8, np.zeros(6)]
        np.testing.assert_allclose(ref.get_output_port().Eval(ctx), expected, atol=1e-12)
    with pytest.raises(ValueError, match="sample_period_s"):
        ComReference(CONFIG, initial_com_m=[0, 0, 0], sample_period_s=0.0)


def test_config_loads_from_yaml():
    from pydrake.common.yaml import yaml_load_typed

    config = yaml_load_typed(schema=ComReferenceConfig, data="{depth_m: 0.05, cycles: 2}")
    assert (config.depth_m, config.cycles, config.period_s) == (0.05, 2, 4.0)


class _Anchor:
    """An anchor whose CoM is the upper body's mass on z (m per kg) and its CoM x on x."""

    built_upper_body = np.array([50.0, 0.0, 0.0, 0.0])

    def com_m(self, upper_body):
        return np.array([upper_body[1], 0.0, 1e-3 * upper_body[0]])

    def shift_m(self, upper_body):
        return self.com_m(upper_body) - self.com_m(self.built_upper_body)


def test_an_anchored_reference_moves_with_the_model_s_upper_body():
    """With an anchor, the initial CoM follows the model's CoM at the initial pose as the model
    adaptation re-estimates the upper body (the squat stays relative to where the robot stood);
    unconnected, it does not move."""
    period = 0.005
    builder = DiagramBuilder()
    ref = builder.AddSystem(ComReference(CONFIG, initial_com_m=[0.0, 0.0, 0.8], sample_period_s=period,
                                         anchor=_Anchor()))
    body = builder.AddSystem(ConstantVectorSource(_Anchor.built_upper_body))
    builder.Connect(body.get_output_port(), ref.GetInputPort("upper_body_parameters"))
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    ctx = ref.GetMyContextFromRoot(simulator.get_context())
    np.testing.assert_allclose(ref.get_output_port().Eval(ctx)[0:3], [0.0, 0.0, 0.8], atol=1e-12)
    body_ctx = body.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    body.get_mutable_source_value(body_ctx).SetFromVector([55.0, 0.01, 0.0, 0.0])
    t = CONFIG.start_delay_s + 0.5 * CONFIG.period_s
    simulator.AdvanceTo(t)
    expected = squat_offset(np.floor(t / period + 1e-9) * period, CONFIG)[0:3] + [0.01, 0.0, 0.8 + 5e-3]
    np.testing.assert_allclose(ref.get_output_port().Eval(ctx)[0:3], expected, atol=1e-12)
    # Unconnected: the plain reference.
    plain = ComReference(CONFIG, initial_com_m=[0.0, 0.0, 0.8], anchor=_Anchor())
    context = plain.CreateDefaultContext()
    context.SetTime(t)
    np.testing.assert_allclose(plain.get_output_port().Eval(context)[0:3], squat_offset(t, CONFIG)[0:3] + [0, 0, 0.8])
