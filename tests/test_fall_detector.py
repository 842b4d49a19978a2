"""The fall detector of ``metrics.json`` (``fell``, afc_drake/analysis/metrics.py) on synthetic logs.

Every closed-loop test leans on ``fell``: "nobody falls", "hosm stays standing". These logs are
built by hand from the controller's humanoid model, so the truth is known: a robot that stands,
crouches or sways within the limits has not fallen; one whose pelvis drops more than
``FALL_DROP_M`` or tilts more than ``FALL_TILT_RAD`` has, and so has a run that stopped on an error.
"""

from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.math import RollPitchYaw

from afc_drake.analysis import metrics
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.robot.description import describe
from afc_drake.robot.models import standing_positions

REEMC = describe("reemc_c")

T = np.arange(201) * 0.01  # 0 to 2 s at 100 Hz
WEIGHT_N = 86.0 * 9.81


@pytest.fixture(scope="module")
def station():
    """What `humanoid_metrics` reads of a station: its plant and joint names."""
    return SimpleNamespace(plant=make_model_plant("reemc_c"), joint_names=REEMC.joint_names,
                           robot=SimpleNamespace(floating=True, description=REEMC))


def synthetic_log(plant, drop_m=0.0, tilt_rad=0.0, **extra):
    """A standing robot whose pelvis goes down by ``drop_m`` and tilts (about world x) by
    ``tilt_rad``, both ramping linearly over the second second; each sole carries half the weight
    on its 4 contact points. ``drop_m`` and ``tilt_rad`` are the final values."""
    q0 = standing_positions(plant, plant.CreateDefaultContext(), "reemc_c", hip_pitch_rad=-0.3, knee_rad=0.6)
    nv = plant.num_velocities()
    X = np.tile(np.concatenate([q0, np.zeros(nv)]), (len(T), 1))
    ramp = np.clip(T - 1.0, 0.0, 1.0)
    for k, r in enumerate(ramp):
        X[k, 0:4] = RollPitchYaw(r * tilt_rad, 0.0, 0.0).ToQuaternion().wxyz()
        X[k, 6] -= r * drop_m
    forces = np.tile([0.0, 0.0, WEIGHT_N / 2, 0.0, 0.0, WEIGHT_N / 2, 8.0], (len(T), 1))
    return {"time_s": T, "ground_truth_state_si": X, "sole_contact_forces_n": forces,
            "commanded_torque_nm": np.zeros((len(T), len(REEMC.joint_names))), **extra}


def fell(station, **log_changes) -> bool:
    scenario = SimpleNamespace(controller=SimpleNamespace())
    m = metrics.humanoid_metrics(scenario, synthetic_log(station.plant, **log_changes), station)
    assert isinstance(m["fell"], bool)
    return m["fell"]


def test_thresholds_are_the_documented_ones():
    assert metrics.FALL_DROP_M == 0.25 and metrics.FALL_TILT_RAD == 0.5


@pytest.mark.parametrize("change", [
    {},  # standing still
    {"drop_m": 0.2},  # a deep crouch, 5 cm short of the drop limit
    {"tilt_rad": 0.45},  # a sway, 0.05 rad short of the tilt limit
    {"drop_m": 0.2, "tilt_rad": -0.45},
], ids=["standing", "crouch", "sway", "crouch_and_sway"])
def test_a_robot_within_the_limits_has_not_fallen(station, change):
    assert fell(station, **change) is False


@pytest.mark.parametrize("change", [
    {"drop_m": 0.4},  # the pelvis comes down 40 cm
    {"drop_m": 0.3},  # just past the drop limit
    {"tilt_rad": 0.6},  # tips over to one side without going lower
    {"tilt_rad": -0.8},
    {"drop_m": 0.6, "tilt_rad": 1.4},  # lying on the floor
    {"error": "RuntimeError: the simulation diverged"},  # a run that stopped on an error
], ids=["drop", "just_past_drop", "tilt", "tilt_other_way", "on_the_floor", "error"])
def test_a_robot_that_falls_is_detected(station, change):
    assert fell(station, **change) is True


def test_the_metrics_see_the_drop_and_the_tilt_they_judge(station):
    """The metrics' own figures of the synthetic fall: peak tilt 0.6 rad, the pelvis 40 cm lower."""
    scenario = SimpleNamespace(controller=SimpleNamespace())
    log = synthetic_log(station.plant, drop_m=0.4, tilt_rad=0.6)
    m = metrics.humanoid_metrics(scenario, log, station)
    assert m["base_tilt_max_rad"] == pytest.approx(0.6, abs=1e-9)
    z = log["ground_truth_state_si"][:, 6]
    assert z[0] - z[-1] == pytest.approx(0.4)
    assert m["fell"] is True
