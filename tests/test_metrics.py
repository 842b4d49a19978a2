"""``metrics.json`` (afc_drake/analysis/metrics.py) on small synthetic logs with known answers.

The closed-loop tests read these figures; here every one is checked against a value worked out by
hand: RMS errors of chosen error signals, the humanoid standing (``standing_positions``: soles
level, their midpoint at the origin) and moved or turned as a whole, the 3-DoF arm's
end effector from its link lengths (models/arm3dof/arm3dof.urdf), forces that sum to a chosen
fraction of the weight.
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.math import RollPitchYaw, RotationMatrix
from test_standing_com import urdf_com_above_sole_midpoint

from afc_drake.analysis import metrics
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.robot.description import describe
from afc_drake.robot.models import standing_positions

REEMC = describe("reemc_c")
ARM = describe("arm3dof")

HIP, KNEE = -0.3, 0.6  # the squat's starting stance
ANGLES = {f"leg_{side}_{k}_joint": value for side in ("left", "right")
          for k, value in ((3, HIP), (4, KNEE), (5, -(HIP + KNEE)))}
#: The whole robot stands here (m), away from the world origin, so that "minus the sole midpoint"
#: is not "minus zero".
SHIFT = np.array([0.4, -0.3, 0.0])

# ---------------------------------------------------------------------------------------------
# Scalar helpers


@pytest.mark.parametrize("x, expected", [
    ([3.0, 4.0], math.sqrt(12.5)),
    ([1, 2, 2], math.sqrt(3.0)),  # integers
    ([[1.0, -1.0], [1.0, -1.0]], 1.0),  # every entry of a 2-D array
    ([-2.0], 2.0),
    ([4_000_000_000], 4e9),  # an integer whose square does not fit in int64: computed as float
])
def test_rmse(x, expected):
    assert metrics.rmse(x) == pytest.approx(expected, rel=1e-12)


def test_rmse_of_no_samples_is_nan():
    assert math.isnan(metrics.rmse([]))


#: 1.5 s at 100 Hz (t = k / 100, exact at the period boundaries); the error is 1 on [0, 0.5),
#: 2 on [0.5, 1), 3 on [1, 1.5) and 4 at t = 1.5 s (the start of a period that is not complete).
T_PERIODS = np.arange(151) / 100.0
ERR_PERIODS = 1.0 + np.arange(151) // 50


@pytest.mark.parametrize("start_s, expected", [
    (None, [1.0, 2.0, 3.0]),  # default start 0: three full periods; t = 1.5 s is left out
    (0.0, [1.0, 2.0, 3.0]),
    # [0.25, 0.75): 25 samples of 1 and 25 of 2; [0.75, 1.25): 25 of 2 and 25 of 3; [1.25, 1.75)
    # is not complete.
    (0.25, [math.sqrt(2.5), math.sqrt(6.5)]),
    (0.5, [2.0, 3.0]),
    (1.2, []),  # no full period after the start
])
def test_rmse_per_period(start_s, expected):
    args = () if start_s is None else (start_s,)
    out = metrics.rmse_per_period(T_PERIODS, list(ERR_PERIODS), 0.5, *args)
    assert out == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("t, tau, expected", [
    # |steps| summed over both joints: (1 + 1) + (1 + 2) + (3 + 0) = 8 N m over 2 s
    ([0.0, 0.5, 1.0, 2.0], [[0.0, 0.0], [1.0, -1.0], [0.0, 1.0], [3.0, 1.0]], 4.0),
    ([0.0, 0.5], [[0.0], [2.0]], 4.0),  # two samples: one step of 2 N m in 0.5 s
    ([1.0, 1.5, 3.0], [[5.0, 0.0, 1.0], [5.0, 0.0, 1.0], [5.0, 0.0, 1.0]], 0.0),  # constant
    ([1.0, 2.0, 3.0], [[0.0], [3.0], [0.0]], 3.0),  # up and back down: 6 N m over 2 s
])
def test_torque_total_variation(t, tau, expected):
    assert metrics.torque_total_variation(t, tau) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("t", [[], [0.5]])
def test_torque_total_variation_of_fewer_than_two_samples_is_nan(t):
    assert math.isnan(metrics.torque_total_variation(t, np.zeros((len(t), 2))))


def _quat(roll=0.0, pitch=0.0, yaw=0.0, scale=1.0):
    return scale * RollPitchYaw(roll, pitch, yaw).ToQuaternion().wxyz()


@pytest.mark.parametrize("quat, expected", [
    (_quat(), 0.0),
    (_quat(roll=0.3), 0.3),
    (_quat(pitch=-0.45), 0.45),
    (_quat(yaw=1.2), 0.0),  # heading is not tilt
    (_quat(roll=0.3, scale=2.5), 0.3),  # not normalised
    (_quat(pitch=0.2, scale=0.1), 0.2),
    ([0.0, 1.0, 0.0, 0.0], math.pi),  # upside down
    ([0.0, 0.0, 3.0, 0.0], math.pi),
    # upside down, where the rotation's z-z entry rounds to -1.0000000000000004: still pi, not NaN
    ([0.0, -0.6520162635843662, -0.7582049802141122, 0.0], math.pi),
])
def test_tilt_angle(quat, expected):
    assert metrics.tilt_angle(quat) == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("rows", [1, 3])
def test_theta_final_is_the_last_estimate_per_joint(rows):
    """θ̂ is logged as ``[σ0 (n), σ1 (n)]``; the last row gives each joint its ``[σ0, σ1]``."""
    theta = np.arange(rows * 6, dtype=float).reshape(rows, 6) + 0.5
    out = metrics.theta_final({"controller_theta_hat_si": theta}, ["a", "b", "c"])
    last = theta[-1]
    assert out == {"a": [last[0], last[3]], "b": [last[1], last[4]], "c": [last[2], last[5]]}


@pytest.mark.parametrize("log", [{}, {"controller_theta_hat_si": np.zeros((0, 4))}], ids=["absent", "empty"])
def test_theta_final_without_estimates_is_none(log):
    assert metrics.theta_final(log, ["a", "b"]) is None


def test_finite_or_none_replaces_every_non_finite_float():
    value = {"a": float("nan"), "b": [1.0, float("inf"), {"c": -float("inf"), "d": 2.5}],
             "e": (np.float64("nan"), 3.0), "f": None, "g": 7, "h": "text", "i": True}
    assert metrics.finite_or_none(value) == {
        "a": None, "b": [1.0, None, {"c": None, "d": 2.5}], "e": [None, 3.0], "f": None, "g": 7,
        "h": "text", "i": True}
    assert metrics.finite_or_none(float("nan")) is None
    assert metrics.finite_or_none(0.25) == 0.25


# ---------------------------------------------------------------------------------------------
# The humanoid


@pytest.fixture(scope="module")
def plant():
    return make_model_plant("reemc_c")


@pytest.fixture(scope="module")
def stance(plant):
    """(q0, CoM minus sole midpoint (m), mass (kg)): the squat's starting stance, the CoM and the
    mass from the URDF's XML (tests/test_standing_com.py), not from Drake."""
    q0 = standing_positions(plant, plant.CreateDefaultContext(), "reemc_c", hip_pitch_rad=HIP, knee_rad=KNEE)
    com, mass = urdf_com_above_sole_midpoint(ANGLES)
    return q0, com, mass


def state(plant, q0, *, shift=(0.0, 0.0, 0.0), rotation=None, quat_scale=1.0, v=None):
    """A ``[q; v]`` row: the stance ``q0`` moved by ``shift`` and turned as a whole about the pelvis
    origin by ``rotation`` (a RotationMatrix; q0's pelvis is upright), its quaternion scaled by
    ``quat_scale`` (not normalised)."""
    q = q0.copy()
    q[4:7] += shift
    if rotation is not None:
        q[0:4] = rotation.ToQuaternion().wxyz()
    q[0:4] *= quat_scale
    return np.concatenate([q, np.zeros(plant.num_velocities()) if v is None else v])


def test_relative_to_soles_of_a_known_stance(plant, stance):
    """Pelvis and CoM relative to the sole midpoint: the stance's own (its midpoint is the origin)
    wherever the robot stands; turned about the pelvis by R (pitch and yaw, or roll), both turn
    by R."""
    q0, com, _ = stance
    base = q0[4:7]
    yaw, roll = RotationMatrix(RollPitchYaw(0.0, 0.25, 0.6)), RotationMatrix(RollPitchYaw(0.2, 0.0, 0.0))
    X = np.array([
        state(plant, q0),
        state(plant, q0, shift=SHIFT),
        state(plant, q0, shift=[-1.0, 2.0, 0.3], quat_scale=3.0),
        state(plant, q0, shift=SHIFT, rotation=yaw),
        state(plant, q0, rotation=roll, quat_scale=0.5),
    ])
    base_rel, com_rel = metrics.relative_to_soles(plant, "reemc_c", X)
    assert base_rel.shape == com_rel.shape == (5, 3)
    for k in range(3):
        np.testing.assert_allclose(base_rel[k], base, atol=1e-9)
        np.testing.assert_allclose(com_rel[k], com, atol=1e-9)
    np.testing.assert_allclose(base_rel[3], yaw.matrix() @ base, atol=1e-9)
    np.testing.assert_allclose(com_rel[3], yaw.matrix() @ com, atol=1e-9)
    np.testing.assert_allclose(base_rel[4], roll.matrix() @ base, atol=1e-9)
    np.testing.assert_allclose(com_rel[4], roll.matrix() @ com, atol=1e-9)


def test_ekf_metrics_of_known_estimate_errors(plant, stance):
    """Three samples: (0) the estimate has drifted 0.3 m in absolute position (unobservable; no
    position error) and its base velocity is off by (0.03, 0.04, 0) m/s, its angular velocity by
    1 rad/s (not a velocity error); (1) it is yawed by 0.5 rad about the pelvis (the pelvis relative
    to the soles turns: |Rz b - b|, no tilt); (2) rolled by 0.1 rad (|Rx b - b|, 0.1 rad of tilt)
    and its vertical velocity is off by 0.12 m/s."""
    q0, _, _ = stance
    nv = plant.num_velocities()
    b = q0[4:7]
    Rz, Rx = RotationMatrix(RollPitchYaw(0.0, 0.0, 0.5)), RotationMatrix(RollPitchYaw(0.1, 0.0, 0.0))
    v0 = np.zeros(nv)
    v0[0:6] = [1.0, 1.0, 1.0, 0.03, 0.04, 0.0]
    v0[6:] = 0.7  # joint velocities are not a base velocity error
    v2 = np.zeros(nv)
    v2[5] = 0.12
    v_true = np.zeros(nv)
    v_true[3:6] = [0.2, -0.1, 0.3]  # the robot moves: the error is the difference
    X_true = np.array([state(plant, q0, shift=SHIFT, v=v_true)] * 3)
    X_est = np.array([
        state(plant, q0, shift=SHIFT + [0.1, 0.2, 0.2], v=v_true + v0),
        state(plant, q0, shift=SHIFT, rotation=Rz, quat_scale=2.0, v=v_true),
        state(plant, q0, shift=SHIFT, rotation=Rx, v=v_true + v2),
    ])
    e_pos = [0.0, np.linalg.norm(Rz.matrix() @ b - b), np.linalg.norm(Rx.matrix() @ b - b)]
    m = metrics.ekf_metrics(plant, "reemc_c", X_true, X_est)
    assert set(m) == {"ekf_position_rmse_m", "ekf_velocity_rmse_mps", "ekf_tilt_rmse_rad"}
    assert m["ekf_position_rmse_m"] == pytest.approx(math.sqrt(sum(e * e for e in e_pos) / 3), rel=1e-9)
    assert m["ekf_velocity_rmse_mps"] == pytest.approx(math.sqrt((0.05**2 + 0.12**2) / 3), rel=1e-9)
    assert m["ekf_tilt_rmse_rad"] == pytest.approx(math.sqrt(0.1**2 / 3), rel=1e-9)
    # The truth against itself: no error at all.
    m = metrics.ekf_metrics(plant, "reemc_c", X_true, X_true)
    assert m == pytest.approx({k: 0.0 for k in m}, abs=1e-9)


HUMANOID_KEYS = {
    "fell", "com_z_rmse_m", "com_rmse_m", "com_z_max_abs_error_m", "base_tilt_max_rad",
    "min_foot_normal_force_n", "foot_slip_max_m", "ekf_position_rmse_m", "ekf_velocity_rmse_mps",
    "ekf_tilt_rmse_rad", "theta_final", "torque_total_variation_nm_per_s",
    "mean_normal_force_over_weight", "min_active_contacts",  # extras for the plant checks
}
N = 101  # 0 to 1 s at 100 Hz
T = np.arange(N) / 100.0  # T[10] is exactly 0.1 s, the settling time
#: The chosen CoM error (m): x 2 cm; z +-1 cm alternating, -3 cm at 0.5 s.
COM_ERR = np.zeros((N, 3))
COM_ERR[:, 0] = 0.02
COM_ERR[:, 2] = np.where(np.arange(N) % 2 == 0, 0.01, -0.01)
COM_ERR[50, 2] = -0.03


def humanoid_log(plant, stance, *, times=T, drift=(0.03, 0.04, 0.02), drop=None, **extra):
    """The stance at SHIFT, drifting by ``drift`` (m) over the second (both feet slide 5 cm in x, y
    and rise 2 cm); the pelvis z follows ``drop`` (m below the start at each sample) if given.

    Forces: after 0.1 s the soles carry 0.6 and 0.5 of the weight (1.1 in all) with horizontal
    forces of 20 N and 5 N; at exactly 0.1 s the right sole carries only 50 N (the left the rest);
    before 0.1 s (touch-down) nothing. 8 active contacts, 6 at 0.4 s, 2 at 0.05 s. The CoM
    reference is the truth minus COM_ERR (its velocity columns are junk); joint 0's torque command
    alternates 0, 1 N m (100 N m/s of variation); θ̂'s last row is 0..23."""
    q0, com, mass = stance
    n = len(times)
    weight = mass * 9.81
    X = np.array([state(plant, q0, shift=SHIFT + np.multiply(drift, t)) for t in times])
    if drop is not None:
        X[:, 6] = X[0, 6] - np.asarray(drop)
    forces = np.zeros((n, 7))
    for k, t in enumerate(times):
        if t >= 0.1:
            forces[k] = [-20.0, 5.0, 0.6 * weight, 20.0, 5.0, 0.5 * weight, 8.0]
        else:
            forces[k, 6] = 8.0
    forces[times == 0.1, 2] = 1.1 * weight - 50.0
    forces[times == 0.1, 5] = 50.0
    forces[times == 0.4, 6] = 6.0
    forces[times == 0.05, 6] = 2.0
    reference = np.hstack([com - COM_ERR[:n], np.full((n, 3), 9.9)])
    tau = np.zeros((n, len(REEMC.joint_names)))
    tau[:, 0] = np.arange(n) % 2
    theta = np.zeros((n, 24))
    theta[-1] = np.arange(24)
    log = {"time_s": times, "ground_truth_state_si": X, "sole_contact_forces_n": forces,
           "commanded_torque_nm": tau, "controller_com_reference_si": reference,
           "controller_theta_hat_si": theta}
    log.update(extra)
    return log


@pytest.fixture(scope="module")
def station(plant):
    """What the metrics read of a station: its plant, joint names and robot."""
    return SimpleNamespace(plant=plant, joint_names=REEMC.joint_names, robot=SimpleNamespace(floating=True, description=REEMC))


def humanoid(station, log, state_source=None):
    controller = SimpleNamespace() if state_source is None else SimpleNamespace(state_source=state_source)
    return metrics.humanoid_metrics(SimpleNamespace(controller=controller), log, station)


def test_humanoid_metrics_of_a_known_log(station, stance):
    m = humanoid(station, humanoid_log(station.plant, stance))
    assert set(m) == HUMANOID_KEYS
    assert m["fell"] is False
    assert m["base_tilt_max_rad"] == pytest.approx(0.0, abs=1e-9)
    assert m["foot_slip_max_m"] == pytest.approx(0.05, abs=1e-9)  # sqrt(0.03² + 0.04²); z is not slip
    assert m["min_foot_normal_force_n"] == pytest.approx(50.0)  # at 0.1 s, the first settled sample
    assert m["mean_normal_force_over_weight"] == pytest.approx(1.1, rel=1e-9)
    assert m["min_active_contacts"] == 6 and isinstance(m["min_active_contacts"], int)
    e = COM_ERR
    assert m["com_z_rmse_m"] == pytest.approx(math.sqrt(np.mean(e[:, 2] ** 2)), rel=1e-6)
    assert m["com_rmse_m"] == pytest.approx(math.sqrt(np.mean(e[:, 0] ** 2 + e[:, 2] ** 2)), rel=1e-6)
    assert m["com_z_max_abs_error_m"] == pytest.approx(0.03, rel=1e-6)
    assert m["torque_total_variation_nm_per_s"] == pytest.approx(100.0)
    assert m["theta_final"] == {j: [float(i), float(12 + i)] for i, j in enumerate(REEMC.joint_names)}
    for key in ("ekf_position_rmse_m", "ekf_velocity_rmse_mps", "ekf_tilt_rmse_rad"):
        assert m[key] is None  # no estimate in the log


def test_humanoid_metrics_without_reference_or_estimate(station, stance):
    log = humanoid_log(station.plant, stance)
    del log["controller_com_reference_si"], log["controller_theta_hat_si"]
    m = humanoid(station, log)
    assert set(m) == HUMANOID_KEYS
    assert m["com_z_rmse_m"] is None and m["com_rmse_m"] is None and m["com_z_max_abs_error_m"] is None
    assert m["theta_final"] is None


@pytest.mark.parametrize("state_source, expected", [
    ("ekf", True), ("ground_truth", False), (None, False),  # None: no state_source at all
])
def test_ekf_figures_only_for_an_ekf_run(station, stance, state_source, expected):
    """The estimate is the truth with the base velocity off by (0, 0.03, 0.04) m/s throughout."""
    log = humanoid_log(station.plant, stance)
    estimate = np.array(log["ground_truth_state_si"])
    nq = station.plant.num_positions()
    estimate[:, nq + 3 : nq + 6] += [0.0, 0.03, 0.04]
    log["controller_state_estimate_si"] = estimate
    m = humanoid(station, log, state_source)
    assert set(m) == HUMANOID_KEYS
    if expected:
        assert m["ekf_velocity_rmse_mps"] == pytest.approx(0.05, rel=1e-9)
        assert m["ekf_position_rmse_m"] == pytest.approx(0.0, abs=1e-9)
        assert m["ekf_tilt_rmse_rad"] == pytest.approx(0.0, abs=1e-9)
    else:
        assert m["ekf_velocity_rmse_mps"] is None and m["ekf_position_rmse_m"] is None
        assert m["ekf_tilt_rmse_rad"] is None


def test_no_settled_samples_give_no_force_figures(station, stance):
    """A log that ends before the 0.1 s settling time: no minimum force, mean or contact count."""
    log = humanoid_log(station.plant, stance, times=np.arange(10) / 100.0)
    m = humanoid(station, log)
    assert m["min_foot_normal_force_n"] is None
    assert m["mean_normal_force_over_weight"] is None
    assert m["min_active_contacts"] is None
    assert m["fell"] is False


@pytest.mark.parametrize("drop, fell", [
    (np.full(N, metrics.FALL_DROP_M) * (np.arange(N) > 0), False),  # exactly the limit: not "more than"
    (np.minimum(np.arange(N) * 0.15, 0.3), True),  # falls at once: 0.15 m down at the 2nd sample
])
def test_the_drop_is_measured_from_the_first_sample(station, stance, drop, fell):
    log = humanoid_log(station.plant, stance, drift=(0.0, 0.0, 0.0), drop=drop)
    assert humanoid(station, log)["fell"] is fell


# ---------------------------------------------------------------------------------------------
# The arm: joint 1 (z axis) 0.1 m above the base, joint 2 (y axis) 0.1 m above joint 1, a 0.35 m
# link to joint 3 (y axis), 0.3 m on to the end effector.


def arm_end_effector(q):
    q1, q2, q3 = q
    reach = 0.35 * math.cos(q2) + 0.3 * math.cos(q2 + q3)
    return np.array([reach * math.cos(q1), reach * math.sin(q1),
                     0.2 - 0.35 * math.sin(q2) - 0.3 * math.sin(q2 + q3)])


@pytest.fixture(scope="module")
def arm_station():
    return SimpleNamespace(plant=make_model_plant("arm3dof"), joint_names=ARM.joint_names,
                           robot=SimpleNamespace(floating=False, description=ARM))


ARM_Q = np.array([[0.0, 0.0, 0.0], [0.5, 0.3, -0.6], [-1.0, -0.4, 1.2], [2.0, 1.0, 0.5]])


def test_true_end_effector_positions(arm_station):
    X = np.hstack([ARM_Q, np.full((len(ARM_Q), 3), 0.3)])
    out = metrics.true_end_effector_positions(arm_station.plant, ARM, {"ground_truth_state_si": X})
    assert out.shape == (4, 3)
    np.testing.assert_allclose(out, [arm_end_effector(q) for q in ARM_Q], atol=1e-12)


ARM_T = np.arange(151) / 100.0  # 1.5 s


def arm_log(desired=True):
    """The arm sweeps its shoulder; the desired end-effector z is the true one minus ERR_PERIODS
    (cm): 1 cm on [0, 0.5), 2 on [0.5, 1), 3 on [1, 1.5), 4 at 1.5 s."""
    n = len(ARM_T)
    q = np.column_stack([np.linspace(0, 1, n), np.linspace(0.0, 0.5, n), np.linspace(0.2, -0.2, n)])
    X = np.hstack([q, np.zeros((n, 3))])
    tau = np.zeros((n, 3))
    tau[:, 2] = 2.0 * (np.arange(n) % 2)  # 2 N m steps, n - 1 of them in (n - 1) / 100 s
    log = {"time_s": ARM_T, "ground_truth_state_si": X, "commanded_torque_nm": tau,
           "controller_theta_hat_si": np.tile(np.arange(6.0), (n, 1))}
    if desired:
        ee = np.array([arm_end_effector(row) for row in q])
        ee[:, 2] -= 0.01 * ERR_PERIODS
        ee[:, :2] += 5.0  # the x, y of the reference are not judged
        log["controller_ee_position_desired_m"] = ee
    return log


ARM_KEYS = {"z_rmse_m", "z_rmse_per_period_m", "theta_final", "torque_total_variation_nm_per_s"}


@pytest.mark.parametrize("arm, per_period", [
    (SimpleNamespace(period_s=0.5, start_s=0.25), [0.01 * math.sqrt(2.5), 0.01 * math.sqrt(6.5)]),
    (SimpleNamespace(period_s=0.5), [0.01, 0.02, 0.03]),  # no start_s: from 0
    (None, None),  # a controller without an arm trajectory: no per-period figure
])
def test_arm_metrics_of_a_known_log(arm_station, arm, per_period):
    controller = SimpleNamespace() if arm is None else SimpleNamespace(arm=arm)
    m = metrics.arm_metrics(SimpleNamespace(controller=controller), arm_log(), arm_station)
    assert set(m) == ARM_KEYS
    # 50 samples of 1 cm, 50 of 2, 50 of 3, one of 4
    assert m["z_rmse_m"] == pytest.approx(0.01 * math.sqrt((50 * (1 + 4 + 9) + 16) / 151), rel=1e-9)
    if per_period is None:
        assert m["z_rmse_per_period_m"] is None
    else:
        assert m["z_rmse_per_period_m"] == pytest.approx(per_period, rel=1e-9)
    assert m["theta_final"] == {"arm_joint_1": [0.0, 3.0], "arm_joint_2": [1.0, 4.0], "arm_joint_3": [2.0, 5.0]}
    assert m["torque_total_variation_nm_per_s"] == pytest.approx(200.0)


def test_arm_metrics_without_a_desired_position(arm_station):
    log = arm_log(desired=False)
    scenario = SimpleNamespace(controller=SimpleNamespace(arm=SimpleNamespace(period_s=0.5)))
    m = metrics.arm_metrics(scenario, log, arm_station)
    assert set(m) == ARM_KEYS
    assert m["z_rmse_m"] is None and m["z_rmse_per_period_m"] is None
    assert m["torque_total_variation_nm_per_s"] == pytest.approx(200.0)


# ---------------------------------------------------------------------------------------------
# compute: the keys of every run, then the robot's


RUN_KEYS = {"scenario", "complete", "duration_s", "sim_time_s", "wall_time_s", "realtime_factor",
            "controller_tick_p50_ms", "controller_tick_p99_ms", "error"}


@pytest.fixture
def ticks(monkeypatch):
    """Replaces the replay of the controller by fixed tick times (s) and records its arguments."""
    calls = []
    fake = SimpleNamespace(ticks=[0.001, 0.004, 0.002, 0.003], calls=calls)

    def time_controller_ticks(scenario, log):
        calls.append((scenario, log))
        return list(fake.ticks)

    monkeypatch.setattr(metrics, "time_controller_ticks", time_controller_ticks)
    return fake


def test_compute_for_the_arm(arm_station, ticks):
    scenario = SimpleNamespace(name="arm_run", duration=2.0,
                               controller=SimpleNamespace(arm=SimpleNamespace(period_s=0.5)))
    log = arm_log()
    log["sim_end_time_s"] = np.float64(1.5)
    m = metrics.compute(scenario, log, 0.5, arm_station)
    assert ticks.calls == [(scenario, log)]
    assert set(m) == RUN_KEYS | ARM_KEYS
    assert m["scenario"] == "arm_run"
    assert m["complete"] is True  # no "complete" in the log: it ran to the end
    assert m["duration_s"] == 2.0 and m["sim_time_s"] == 1.5 and m["wall_time_s"] == 0.5
    assert m["realtime_factor"] == pytest.approx(3.0)
    assert m["controller_tick_p50_ms"] == pytest.approx(2.5, rel=1e-12)  # of 1, 2, 3, 4 ms
    assert m["controller_tick_p99_ms"] == pytest.approx(3.97, rel=1e-12)
    assert m["error"] is None
    assert m["z_rmse_per_period_m"] == pytest.approx([0.01, 0.02, 0.03], rel=1e-9)
    assert m["torque_total_variation_nm_per_s"] == pytest.approx(200.0)


def test_compute_for_the_humanoid(station, stance, ticks):
    """A run stopped by Ctrl-C after an error, timed at 0 s of wall time: no real-time factor; no
    tick was replayed: no tick figures."""
    ticks.ticks = []
    scenario = SimpleNamespace(name="squat", duration=3, controller=SimpleNamespace(state_source="ekf"))
    log = humanoid_log(station.plant, stance, complete=False, error="RuntimeError: boom",
                       sim_end_time_s=1.0)
    log["controller_state_estimate_si"] = log["ground_truth_state_si"]  # a perfect estimate
    m = metrics.compute(scenario, log, 0.0, station)
    assert set(m) == RUN_KEYS | HUMANOID_KEYS
    assert m["scenario"] == "squat" and m["complete"] is False and m["error"] == "RuntimeError: boom"
    assert m["duration_s"] == 3.0 and isinstance(m["duration_s"], float)
    assert m["realtime_factor"] is None
    assert m["controller_tick_p50_ms"] is None and m["controller_tick_p99_ms"] is None
    assert m["fell"] is True  # the run stopped on an error
    assert m["foot_slip_max_m"] == pytest.approx(0.05, abs=1e-9)
    assert m["com_z_max_abs_error_m"] == pytest.approx(0.03, rel=1e-6)
    assert m["ekf_velocity_rmse_mps"] == 0.0 and m["ekf_tilt_rmse_rad"] == pytest.approx(0.0, abs=1e-12)


def test_the_squat_displacement_error_ignores_where_the_robot_stood_and_counts_what_moved_it():
    """A true CoM that follows the profile from wherever it stands has no displacement error (its
    CoM z RMSE against an anchor 2 cm off is those 2 cm); a drift of 3 mm over the run is 3 mm at
    the end, whatever the start; the profile is read at the tick each sample holds."""
    from afc_drake.balance.com_reference import ComReferenceConfig, squat_offset

    reference = ComReferenceConfig(depth_m=0.08, period_s=4.0, cycles=1, start_delay_s=0.5)
    tick = 0.005
    t = np.arange(0.0, 4.5, 0.001)
    held = np.floor(t / tick + 1e-9) * tick
    profile = np.array([squat_offset(tk, reference)[0:3] for tk in held])
    stood = np.array([0.01, -0.02, 0.78])
    follows = stood + profile
    np.testing.assert_allclose(metrics.squat_displacement_error(t, follows, reference, tick), 0.0, atol=1e-15)
    drift = np.outer(t / t[-1], [0.0, 0.0, -0.003])
    error = metrics.squat_displacement_error(t, follows + drift, reference, tick)
    np.testing.assert_allclose(error, drift, atol=1e-15)
    # Read at the continuous time instead of the held tick, the profile would not cancel.
    unheld = stood + np.array([squat_offset(tk, reference)[0:3] for tk in t])
    assert np.abs(metrics.squat_displacement_error(t, unheld, reference, tick)).max() > 1e-5


def test_the_upper_body_share_of_the_displacement_is_the_model_s_com_against_drake(plant, stance):
    """`upper_body_displacement_error` against Drake with the base body really given the model's
    mass and CoM: the true CoM's displacement less the model's, on a motion that lowers the pelvis
    and bends the knees (the squat), the model's upper body changing along it. A model whose upper
    body is the plant's has none; a light one, whose CoM moves less than the robot's, gives a
    negative share that grows with the depth."""
    from afc_drake.kinematics.upper_body import body_mass_and_com, set_body_mass_and_com

    q0 = stance[0]
    base = plant.GetBodyByName(REEMC.base_body)
    mass, com = body_mass_and_com(base, plant.CreateDefaultContext())
    knees = [plant.GetJointByName(REEMC.leg_joint(side, "knee")).position_start() for side in ("left", "right")]
    hips = [plant.GetJointByName(REEMC.leg_joint(side, "hip_pitch")).position_start() for side in ("left", "right")]
    depth = np.linspace(0.0, 1.0, 6)
    X = []
    for s in depth:
        q = q0.copy()
        q[4:7] += [0.01 * s, 0.0, -0.08 * s]
        q[knees] += 0.4 * s
        q[hips] -= 0.2 * s
        X.append(np.concatenate([q, np.zeros(plant.num_velocities())]))
    X = np.array(X)
    light = np.column_stack([mass * (0.85 + 0.05 * depth), np.tile(com + [0.03, -0.01, 0.02], (len(depth), 1))])

    def drake_share(upper_body):
        truth, model = plant.CreateDefaultContext(), plant.CreateDefaultContext()
        out = []
        for x, (m, *c) in zip(X, upper_body):
            set_body_mass_and_com(base, model, m, np.array(c))
            z = []
            for ctx in (truth, model):
                plant.SetPositions(ctx, X[0, :plant.num_positions()])
                z0 = plant.CalcCenterOfMassPositionInWorld(ctx)[2]
                plant.SetPositions(ctx, x[:plant.num_positions()])
                z.append(plant.CalcCenterOfMassPositionInWorld(ctx)[2] - z0)
            out.append(z[0] - z[1])
        return np.array(out)

    context = plant.CreateDefaultContext()
    com_z = []
    for x in X:
        plant.SetPositions(context, x[:plant.num_positions()])
        com_z.append(plant.CalcCenterOfMassPositionInWorld(context)[2])
    total = plant.CalcTotalMass(context)

    def share_of(upper_body):
        return metrics.upper_body_displacement_error(com_z, X, upper_body, mass, com, total)

    share = share_of(light)
    np.testing.assert_allclose(share, drake_share(light), atol=1e-12)
    assert share[0] == 0.0 and np.all(np.diff(share) < 0.0) and share[-1] < -5e-4
    right = np.tile(np.concatenate([[mass], com]), (len(depth), 1))
    np.testing.assert_allclose(share_of(right), 0.0, atol=1e-12)
