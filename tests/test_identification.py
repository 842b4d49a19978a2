"""Friction identification (Sec. IV-B, Eq. (18)): fits recover the simulated plant's friction."""

import json

import numpy as np
import pytest

from afc_drake.control.identification import (
    excitation,
    fit_coulomb_viscous,
    fit_static_lugre,
    time_since_reversal,
)
from afc_drake.models import HUMANOID_JOINTS
from afc_drake.plant.lugre import LuGreArrays, LuGreParams, steady_state_torque
from afc_drake.scenario import ScenarioError, load_scenario


def test_excitation_derivatives_are_consistent():
    t = np.linspace(0, 8, 8001)
    q, v, a = excitation(t, 0.0, 0.01, 0.4, 8.0, 2.0)
    np.testing.assert_allclose(np.gradient(q, t)[5:-5], v[5:-5], atol=2e-4)
    np.testing.assert_allclose(np.gradient(v, t)[5:-5], a[5:-5], atol=2e-3)
    # The last crest is at t = 7.5 s, where a(t) = 0.01 + 0.39 * 7.5 / 8.
    assert abs(q[-1]) < 1e-9 and np.max(np.abs(q)) == pytest.approx(0.01 + 0.39 * 7.5 / 8, abs=1e-3)


def test_fits_recover_a_static_map_exactly():
    p = LuGreParams(coulomb_nm=4.0, stiction_nm=5.2, stribeck_velocity_radps=0.04, viscous_nms_per_rad=3.0)
    v = np.concatenate([np.linspace(-1.2, -0.005, 400), np.linspace(0.005, 1.2, 400)])
    tau = steady_state_torque(LuGreArrays.from_params([p]), v)
    a0, a1, vs, s2 = fit_static_lugre(v, tau, stribeck_grid=np.array([0.02, 0.04, 0.08]))
    assert (a0, a0 + a1, vs, s2) == pytest.approx((4.0, 5.2, 0.04, 3.0), rel=1e-6)
    c, b = fit_coulomb_viscous(v[np.abs(v) > 0.2], tau[np.abs(v) > 0.2])
    assert c == pytest.approx(4.0, rel=0.01) and b == pytest.approx(3.0, rel=0.01)


def test_time_since_reversal():
    t = np.arange(6) * 0.1
    out = time_since_reversal(t, np.array([1, 1, -1, -1, -1, 1.0]))
    assert np.isinf(out[:2]).all()
    np.testing.assert_allclose(out[2:], [0.0, 0.1, 0.2, 0.0])


def test_identification_needs_the_robot_hung():
    with pytest.raises(ScenarioError, match="plant.hung"):
        load_scenario("diagrams/identification.yaml", "plant: {hung: false}")
    with pytest.raises(ScenarioError, match="controller.excitation.joints"):
        load_scenario("diagrams/identification.yaml", "controller: {excitation: {joints: [knee]}}")


@pytest.mark.closed_loop
def test_identified_coulomb_within_25_percent_of_the_plant(identified_friction):
    """All 12 leg joints, 6 s each, torque read back from the motor currents (conftest)."""
    out, report = identified_friction
    assert sorted(report) == sorted(HUMANOID_JOINTS)
    for joint, r in report.items():
        assert abs(r["coulomb_rel_error_cv"]) < 0.25, (joint, r)
        assert r["viscous_fit_nms_per_rad"] == pytest.approx(r["viscous_true_nms_per_rad"], rel=0.5), joint
    fit = json.loads((out / "friction_fit.json").read_text())["joints"]
    for joint, f in fit.items():
        assert f["theta_c0_nm"] >= f["coulomb_nm"] > 0
    assert (out / "torque_velocity_map.png").stat().st_size > 10_000
