"""Tests of the floating-base EKF (afc_drake/estimation/ekf.py) on synthetic sensor data.

The data come from known trajectories of the controller plant itself (no station): joint angles
are chosen, the base pose follows from keeping the left sole fixed on the ground (the legs move
symmetrically, so the right sole stays fixed too), and the IMU readings are the exact gyro and
specific force of the IMU frame plus seeded white noise and a constant bias.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest
from imu_truth import exact_imu
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, VectorLogSink

from afc_drake.estimation import ekf as E
from afc_drake.estimation import ekf_layout as EL
from afc_drake.estimation import ekf_math as EM
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.numerics import rotations as SO3
from afc_drake.numerics import small_linalg
from afc_drake.robot.description import describe
from afc_drake.robot.models import standing_positions

REEMC = describe("reemc_c")

RATE_HZ = 200.0
DT = 1.0 / RATE_HZ
GYRO_SIGMA = 2e-4  # rad/s per sample, the simulated gyro
ACCEL_SIGMA = 1.7e-2  # m/s^2 per sample, the simulated accelerometer
DEG = np.pi / 180.0


@pytest.fixture(scope="module")
def plant():
    return make_model_plant("reemc_c")


class Trajectory:
    """Synthetic truth: symmetric leg joint angles ``q_j(t)``, soles fixed flat at z = 0.

    ``offsets(t)`` returns the (hip pitch, knee, ankle pitch) deviations from the bent-knee stance
    (-0.3, 0.6, -0.3) rad; the base pose is ``X_WB = X_WS_left X_BS_left(q_j)^-1`` with the left
    sole frame at its pose in the initial standing configuration.
    """

    def __init__(self, plant, offsets=lambda t: (0.0, 0.0, 0.0)):
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        self.offsets = offsets
        self.base = plant.GetBodyByName(REEMC.base_body).body_frame()
        self.sole = plant.GetFrameByName(REEMC.sole_frames[0])
        self.idx = np.array([plant.GetJointByName(n).position_start() for n in REEMC.joint_names])
        q0 = standing_positions(plant, self.context, "reemc_c", hip_pitch_rad=-0.3, knee_rad=0.6)
        plant.SetPositions(self.context, q0)
        self.X_WS = self.sole.CalcPoseInWorld(self.context)
        self.q_j0 = q0[self.idx]
        self.X_BI = E.FloatingBaseEkf(plant, "reemc_c").X_BI  # what the filter uses, from the same plant

    def joints(self, t):
        dh, dk, da = self.offsets(t)
        q_j = self.q_j0.copy()
        for side in (0, 6):
            q_j[side + 2] += dh
            q_j[side + 3] += dk
            q_j[side + 4] += da
        return q_j

    def base_pose(self, t) -> RigidTransform:
        q = self.plant.GetDefaultPositions()
        q[self.idx] = self.joints(t)
        self.plant.SetPositions(self.context, q)
        X_BS = self.plant.CalcRelativeTransform(self.context, self.base, self.sole)
        return self.X_WS @ X_BS.inverse()

    def sample(self, t, h=1e-3):
        """Truth at t: (q_j, qdot_j, R_WB, p_WB, w_WB_W, v_WB, omega_I, f_I) (exact IMU)."""
        m = exact_imu(self.base_pose, t, self.X_BI, h)
        qdot_j = (self.joints(t + h) - self.joints(t - h)) / (2 * h)
        return self.joints(t), qdot_j, m.R_WB, m.p_WB, m.w_WB_W, m.v_WB, m.omega_I, m.f_I


class Harness:
    """The EKF system alone, its periodic update driven tick by tick with fixed inputs."""

    def __init__(self, plant, config=None):
        self.ekf = E.FloatingBaseEkf(plant, "reemc_c", config or E.EkfConfig())
        self.context = self.ekf.CreateDefaultContext()
        self.ports = [self.ekf.GetInputPort(n) for n in
                      ("joint_position", "joint_velocity", "imu_angular_velocity",
                       "imu_linear_acceleration")]

    def set_inputs(self, q_j, v_j, omega_I, f_I):
        for port, value in zip(self.ports, (q_j, v_j, omega_I, f_I)):
            port.FixValue(self.context, np.asarray(value, dtype=float))

    def initialize(self):
        self.ekf.ExecuteInitializationEvents(self.context)

    def tick(self):
        self.context.SetTime(self.context.get_time() + DT)
        self.context.SetDiscreteState(self.ekf.EvalUniquePeriodicDiscreteUpdate(self.context))

    def output(self, name):
        return self.ekf.GetOutputPort(name).Eval(self.context)


def run(plant, traj, duration_s, *, config=None, gyro_bias=np.zeros(3), accel_bias=np.zeros(3),
        seed=0, corrupt=None, before_first_tick=None):
    """Runs the filter on ``traj`` with noisy, biased IMU samples; returns (harness, log).

    ``corrupt(k, inputs) -> inputs`` may spoil tick k's samples. The log holds per tick the
    estimated and true base position, velocity, R_WB and the filter's biases.
    """
    rng = np.random.default_rng(seed)
    h = Harness(plant, config)
    log = {key: [] for key in ("t", "p", "p_true", "v", "v_true", "R", "R_true", "b_a", "b_g")}

    def inputs(t):
        q_j, qd_j, R, p, w, v, omega_I, f_I = traj.sample(t)
        noisy = [q_j, qd_j, omega_I + gyro_bias + GYRO_SIGMA * rng.standard_normal(3),
                 f_I + accel_bias + ACCEL_SIGMA * rng.standard_normal(3)]
        return noisy, (R, p, v)

    values, _ = inputs(0.0)
    h.set_inputs(*values)
    h.initialize()
    if before_first_tick is not None:
        before_first_tick(h)
    for k in range(1, int(round(duration_s * RATE_HZ)) + 1):
        t = k * DT
        values, (R, p, v) = inputs(t)
        if corrupt is not None:
            values = corrupt(k, values)
        h.set_inputs(*values)
        h.tick()
        x = h.output("state_estimate")
        nominal = h.ekf.nominal(h.context)
        log["t"].append(t)
        log["p"].append(x[4:7])
        log["v"].append(x[19 + 3:19 + 6])
        log["R"].append(small_linalg.quat_to_rotation(x[0:4]))
        log["p_true"].append(p)
        log["v_true"].append(v)
        log["R_true"].append(R)
        log["b_a"].append(nominal.b_a)
        log["b_g"].append(nominal.b_g)
    return h, {key: np.array(val) for key, val in log.items()}


def tilt_errors(log):
    return np.array([SO3.tilt_angle_rad(a, b) for a, b in zip(log["R"], log["R_true"])])


# ---------------------------------------------------------------------------------------------
# Pure math.
# ---------------------------------------------------------------------------------------------


def test_rotation_helpers_are_consistent():
    rng = np.random.default_rng(1)
    for _ in range(20):
        phi = rng.normal(size=3) * rng.uniform(0.0, 1.0)
        R = SO3.so3_exp(phi)
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.isclose(np.linalg.det(R), 1.0)
        assert np.allclose(SO3.so3_log(R), phi, atol=1e-10)
        assert np.allclose(small_linalg.quat_to_rotation(SO3.rotation_to_quat(R)), R, atol=1e-12)
        # Against Drake's own conversion.
        quat = RollPitchYaw(rng.normal(size=3)).ToQuaternion()
        assert np.allclose(small_linalg.quat_to_rotation(quat.wxyz()), quat.rotation(), atol=1e-12)
        # Right Jacobian: Exp(phi + d) = Exp(phi) Exp(J_r d) to first order.
        d = 1e-6 * rng.normal(size=3)
        lhs = SO3.so3_log(SO3.so3_exp(phi).T @ SO3.so3_exp(phi + d))
        assert np.allclose(lhs, SO3.so3_right_jacobian(phi) @ d, atol=1e-11)
    assert np.allclose(small_linalg.skew(np.array([1.0, 2.0, 3.0])) @ [4.0, 5.0, 6.0], np.cross([1, 2, 3], [4, 5, 6]))


def random_nominal(rng) -> EL.EkfNominal:
    return EL.EkfNominal(
        p_WI=rng.normal(size=3), v_WI=rng.normal(size=3), R_WB=SO3.so3_exp(rng.normal(size=3)),
        p_WS=(rng.normal(size=3), rng.normal(size=3)),
        R_WS=(SO3.so3_exp(rng.normal(size=3)), SO3.so3_exp(rng.normal(size=3))),
        b_a=0.1 * rng.normal(size=3), b_g=0.01 * rng.normal(size=3),
    )


def test_retract_and_difference_are_inverse():
    rng = np.random.default_rng(2)
    x = random_nominal(rng)
    dx = 0.3 * rng.normal(size=EL.ERROR_DIM)
    assert np.allclose(EM.local_difference(EM.retract(x, dx), x), dx, atol=1e-10)
    assert np.allclose(EL.unpack_nominal(EL.pack_nominal(x)).R_WS[1], x.R_WS[1], atol=1e-12)


def test_predict_jacobian_matches_finite_differences():
    rng = np.random.default_rng(3)
    R_BI = SO3.so3_exp([np.pi, 0.0, 0.0])
    omega_I, f_I, dt = rng.normal(size=3) * 2.0, rng.normal(size=3) * 5.0, 0.005
    x = random_nominal(rng)
    F = EM.predict_jacobian(x, omega_I, f_I, dt, R_BI)
    g = np.array([0.0, 0.0, -9.81])
    x1 = EM.predict(x, omega_I, f_I, dt, R_BI, g)
    eps = 1e-6
    F_num = np.zeros_like(F)
    for i in range(EL.ERROR_DIM):
        d = np.zeros(EL.ERROR_DIM)
        d[i] = eps
        plus = EM.local_difference(EM.predict(EM.retract(x, d), omega_I, f_I, dt, R_BI, g), x1)
        minus = EM.local_difference(EM.predict(EM.retract(x, -d), omega_I, f_I, dt, R_BI, g), x1)
        F_num[:, i] = (plus - minus) / (2 * eps)
    assert np.allclose(F, F_num, atol=1e-8)


def test_kinematics_jacobian_matches_finite_differences():
    rng = np.random.default_rng(4)
    x = random_nominal(rng)
    p_BI = np.array([0.02, -0.01, 0.05])  # a lever arm, to exercise it
    poses = [EM.kinematics_measurement(x, p_BI, k) for k in range(2)]
    H = EM.kinematics_jacobian(x, p_BI)
    eps = 1e-6
    for i in range(EL.ERROR_DIM):
        d = np.zeros(EL.ERROR_DIM)
        d[i] = eps
        # The residual is measurement minus prediction: its derivative is -H.
        col = (EM.kinematics_residual(EM.retract(x, d), poses, p_BI)
               - EM.kinematics_residual(EM.retract(x, -d), poses, p_BI)) / (2 * eps)
        assert np.allclose(-col, H[:, i], atol=1e-8), EL.ERROR_NAMES[i]
    # One sole out of contact: its 6 rows are dropped.
    assert EM.kinematics_jacobian(x, p_BI, (True, False)).shape == (6, EL.ERROR_DIM)


def test_prediction_of_imu_at_rest_and_in_free_fall():
    """At rest the accelerometer reads -g (in I) and nothing moves; in free fall it reads 0."""
    R_BI = SO3.so3_exp([np.pi, 0.0, 0.0])
    g = np.array([0.0, 0.0, -9.81])
    x = dataclasses.replace(random_nominal(np.random.default_rng(5)), v_WI=np.zeros(3),
                            b_a=np.zeros(3), b_g=np.zeros(3))
    f_rest = (x.R_WB @ R_BI).T @ (-g)
    at_rest = x
    falling = x
    for _ in range(200):
        at_rest = EM.predict(at_rest, np.zeros(3), f_rest, DT, R_BI, g)
        falling = EM.predict(falling, np.zeros(3), np.zeros(3), DT, R_BI, g)
    assert np.allclose(at_rest.p_WI, x.p_WI, atol=1e-12)
    assert np.allclose(falling.p_WI, x.p_WI + 0.5 * g * 1.0**2, atol=1e-9)
    assert np.allclose(falling.v_WI, g * 1.0, atol=1e-9)
    # Spinning about the IMU z axis (down) at 1 rad/s for 1 s yaws the base by -1 rad.
    spun = x
    for _ in range(200):
        spun = EM.predict(spun, np.array([0.0, 0.0, 1.0]), f_rest, DT, R_BI, g)
    assert np.allclose(x.R_WB.T @ spun.R_WB, SO3.so3_exp([0.0, 0.0, -1.0]), atol=1e-12)


def test_config_validation_names_the_field():
    with pytest.raises(ValueError, match="ekf.rate_hz"):
        E.EkfConfig(rate_hz=0.0).validate()
    with pytest.raises(ValueError, match="ekf.initial_gyro_bias_sigma_rad_per_s"):
        E.EkfConfig(initial_gyro_bias_sigma_rad_per_s=-1.0).validate()
    with pytest.raises(ValueError, match="ekf.initialization"):
        E.EkfConfig(initialization="magic").validate()
    with pytest.raises(ValueError, match="ekf.initial_base_position_m"):
        E.EkfConfig(initial_base_position_m=[0.0, 1.0]).validate()
    E.EkfConfig().validate()


# ---------------------------------------------------------------------------------------------
# The system on synthetic data.
# ---------------------------------------------------------------------------------------------


def test_imu_frame_comes_from_the_controller_plant(plant):
    R_BI, p_BI = E.FloatingBaseEkf(plant, "reemc_c").X_BI
    assert np.allclose(R_BI, np.diag([1.0, -1.0, -1.0]), atol=1e-12)  # pi about x: z down, y right
    assert np.allclose(p_BI, 0.0)


def test_initialisation_puts_the_soles_flat_at_ground_level(plant):
    traj = Trajectory(plant)
    q_j, qd_j, R, p, w, v, omega_I, f_I = traj.sample(0.0)
    h = Harness(plant)
    h.set_inputs(q_j, qd_j, omega_I, f_I)
    h.initialize()
    x = h.ekf.nominal(h.context)
    for k in range(2):
        assert abs(x.p_WS[k][2]) < 1e-12
        assert np.allclose(x.R_WS[k][:, 2], [0.0, 0.0, 1.0], atol=1e-12)
    assert np.allclose(0.5 * (x.p_WS[0] + x.p_WS[1])[:2], 0.0, atol=1e-12)
    est = h.output("state_estimate")
    assert est.shape == (plant.num_positions() + plant.num_velocities(),)
    assert np.allclose(est[4:7], p, atol=1e-9)  # the truth starts at the standing pose
    assert SO3.tilt_angle_rad(small_linalg.quat_to_rotation(est[0:4]), R) < 1e-9
    assert np.allclose(est[7:19], q_j)


def test_standing_with_biased_imu_biases_converge_and_tilt_holds(plant):
    """10 s standing, biased noisy IMU: observable bias components within 20 %, tilt < 0.2 deg.

    Observable from IMU + leg kinematics alone: all three gyro bias components (the stationary
    sole orientations pin even the yaw rate) and the accelerometer bias along gravity (IMU z
    when upright). The horizontal accelerometer bias is separated from tilt only by the
    level-ground prior on the soles (the default initialisation); it converges because of it.
    """
    gyro_bias = np.array([4e-4, -6e-4, 3e-4])
    accel_bias = np.array([0.06, -0.08, 0.1])
    h, log = run(plant, Trajectory(plant), 10.0, gyro_bias=gyro_bias, accel_bias=accel_bias)
    b_g, b_a = log["b_g"][-1], log["b_a"][-1]
    assert np.all(np.abs(b_g - gyro_bias) < 0.2 * np.abs(gyro_bias)), b_g
    assert abs(b_a[2] - accel_bias[2]) < 0.2 * abs(accel_bias[2]), b_a
    assert np.all(np.abs(b_a[:2] - accel_bias[:2]) < 0.2 * np.abs(accel_bias[:2])), b_a
    assert np.max(tilt_errors(log)) < 0.2 * DEG
    assert np.max(np.abs(log["p"] - log["p_true"])) < 5e-3
    assert np.max(np.abs(log["v"][-200:] - log["v_true"][-200:])) < 0.02
    assert h.output("rejected_sample_count")[0] == 0


def test_initial_base_error_of_5cm_and_3deg_converges(plant):
    """Base estimate disturbed by 5 cm and 3 deg tilt (soles right): the kinematics pull it back."""
    def disturb(h):
        x = h.ekf.nominal(h.context)
        bad = dataclasses.replace(x, p_WI=x.p_WI + np.array([0.03, -0.03, 0.0283]),
                                  R_WB=x.R_WB @ SO3.so3_exp(np.array([3.0, 0.0, 0.0]) * DEG))
        P = h.ekf.covariance(h.context).copy()
        P[EL.ERR_P, EL.ERR_P] = np.eye(3) * 0.05**2
        P[EL.ERR_THETA, EL.ERR_THETA] = np.eye(3) * (3 * DEG) ** 2
        h.ekf.set_filter_state(h.context, bad, P)

    _, log = run(plant, Trajectory(plant), 2.0, before_first_tick=disturb)
    err_p = np.linalg.norm(log["p"] - log["p_true"], axis=1)
    tilt = tilt_errors(log)
    assert err_p[-1] < 2e-3 and tilt[-1] < 0.2 * DEG
    assert np.max(err_p[-100:]) < 2e-3 and np.max(tilt[-100:]) < 0.2 * DEG


def test_whole_robot_tilted_3deg_gravity_restores_the_tilt(plant):
    """Base AND soles believed tilted 3 deg (initialised from a wrong given pose): only gravity
    can tell, through the accelerometer. With a calibrated accelerometer (bias prior 0.02 m/s^2,
    i.e. 0.1 deg of tilt) and loose orientation priors the tilt converges. (With an uncalibrated
    one the horizontal bias absorbs the tilt instead: they are not separable without the
    level-ground prior.)"""
    traj = Trajectory(plant)
    X_WB0 = traj.base_pose(0.0)
    rpy = RollPitchYaw(X_WB0.rotation()).vector() + np.array([0.0, 3.0 * DEG, 0.0])
    cfg = E.EkfConfig(initialization="given",
                      initial_base_position_m=list(X_WB0.translation() + [0.0, 0.0, 0.05]),
                      initial_base_rpy_rad=list(rpy), initial_orientation_sigma_rad=0.1,
                      initial_sole_orientation_sigma_rad=0.1, initial_position_sigma_m=0.1,
                      initial_sole_position_sigma_m=0.1, initial_accel_bias_sigma_m_per_s2=0.02)
    _, log = run(plant, traj, 3.0, config=cfg)
    tilt = tilt_errors(log)
    assert tilt[0] > 2.5 * DEG
    assert np.max(tilt[-100:]) < 0.2 * DEG
    # Heights relative to the feet are right from the start (5 cm absolute offset stays).
    assert abs((log["p"][-1] - log["p_true"][-1])[2] - 0.05) < 5e-3


def test_nan_and_out_of_range_inputs_are_rejected_and_the_filter_recovers(plant, caplog):
    bad_ticks = set(range(100, 120)) | set(range(300, 310)) | {400}

    def corrupt(k, values):
        q_j, qd_j, omega_I, f_I = (np.array(v, dtype=float) for v in values)
        if 100 <= k < 120:
            omega_I[1] = np.nan
            f_I[:] = np.inf
        elif 300 <= k < 310:
            q_j[4] = np.nan
        elif k == 400:
            omega_I[0] = 1e3  # beyond the gyro range
        return [q_j, qd_j, omega_I, f_I]

    with caplog.at_level("WARNING", logger="afc_drake.estimation.ekf"):
        h, log = run(plant, Trajectory(plant), 3.0, corrupt=corrupt,
                     gyro_bias=np.array([2e-4, 0.0, -2e-4]))
    assert h.output("rejected_sample_count")[0] == len(bad_ticks)
    assert np.all(np.isfinite(log["p"])) and np.all(np.isfinite(log["v"]))
    # Rate-limited warnings: counts 1, 2, 4, 8, 16 of 31.
    assert len([r for r in caplog.records if "rejected" in r.getMessage()]) == 5
    # The joint positions in the output hold the last valid encoder sample while rejected.
    assert np.all(np.isfinite(h.output("state_estimate")))
    err_p = np.linalg.norm(log["p"] - log["p_true"], axis=1)
    assert np.max(err_p) < 5e-3
    assert np.max(tilt_errors(log)) < 0.2 * DEG


def test_squat_with_rocking_pelvis_position_and_velocity_track_truth(plant):
    """A 0.5 Hz squat (knee +-0.25 rad) with a 0.4 Hz pelvis pitch rocking."""
    def offsets(t):
        s, r = np.sin(2 * np.pi * 0.5 * t), 0.1 * np.sin(2 * np.pi * 0.4 * t)
        return (-0.125 * s + r, 0.25 * s, -0.125 * s)

    traj = Trajectory(plant, offsets)
    _, log = run(plant, traj, 4.0, gyro_bias=np.array([3e-4, -3e-4, 2e-4]),
                 accel_bias=np.array([0.05, 0.05, -0.05]))
    assert np.ptp(log["p_true"][:, 2]) > 0.03  # it does move
    assert np.ptp(log["v_true"][:, 2]) > 0.1
    err_p = np.linalg.norm(log["p"] - log["p_true"], axis=1)
    err_v = np.linalg.norm(log["v"] - log["v_true"], axis=1)
    assert np.max(err_p) < 3e-3
    assert np.sqrt(np.mean(err_v[40:] ** 2)) < 0.01
    assert np.max(tilt_errors(log)) < 0.2 * DEG


def test_in_a_simulator_the_output_is_a_sample_and_hold_of_the_ticks(plant):
    traj = Trajectory(plant)
    q_j, qd_j, R, p, w, v, omega_I, f_I = traj.sample(0.0)
    builder = DiagramBuilder()
    ekf = builder.AddSystem(E.FloatingBaseEkf(plant, "reemc_c"))
    for name, value in (("joint_position", q_j), ("joint_velocity", qd_j),
                        ("imu_angular_velocity", omega_I + [0.0, 0.0, 0.01]),
                        ("imu_linear_acceleration", f_I)):
        src = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(src.get_output_port(), ekf.GetInputPort(name))
    sink = builder.AddSystem(VectorLogSink(37, publish_period=1e-3))
    builder.Connect(ekf.GetOutputPort("state_estimate"), sink.get_input_port())
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.Initialize()
    sim.AdvanceTo(0.1)
    log = sink.FindLog(sim.get_context())
    t, data = log.sample_times(), log.data()
    assert len(t) > 90  # logged at 1 kHz, five times per tick
    # A 0.01 rad/s gyro reading about IMU z (down) is first a -0.01 rad/s world yaw rate; as the
    # soles, whose orientation the kinematics say is fixed relative to the base, do not turn, the
    # filter moves it into the gyro bias and the yaw-rate estimate decays.
    yaw_rate = data[19 + 2]
    assert np.isclose(yaw_rate[0], -0.01, atol=1e-9)
    assert -0.0099 < yaw_rate[-1] < 0.0
    # Within each open interval between ticks (k dt, (k + 1) dt) the output does not change,
    # and it does change from one interval to the next (the yaw keeps turning).
    between = np.abs(t * RATE_HZ - np.round(t * RATE_HZ)) > 1e-6
    interval = np.floor(t * RATE_HZ)[between]
    values = data[:, between]
    firsts = []
    for k in np.unique(interval):
        block = values[:, interval == k]
        assert np.array_equal(block, np.repeat(block[:, :1], block.shape[1], axis=1))
        firsts.append(block[:, 0])
    assert np.all(np.abs(np.diff(np.array(firsts)[:, 3])) > 0)  # quaternion z changes each tick
    # The outputs depend on the discrete state only, not on the inputs (no feedthrough).
    for i in range(ekf.num_input_ports()):
        for j in range(ekf.num_output_ports()):
            assert not ekf.HasDirectFeedthrough(i, j)


def test_tick_compute_time_report(plant, capsys):
    """Not a test of speed (machine-dependent): prints the per-tick time."""
    traj = Trajectory(plant)
    h = Harness(plant)
    q_j, qd_j, _, _, _, _, omega_I, f_I = traj.sample(0.0)
    h.set_inputs(q_j, qd_j, omega_I, f_I)
    h.initialize()
    n = 200
    start = time.perf_counter()
    for _ in range(n):
        h.tick()
    per_tick_us = (time.perf_counter() - start) / n * 1e6
    with capsys.disabled():
        print(f"\nFloatingBaseEkf: {per_tick_us:.0f} us per tick")
    assert np.all(np.isfinite(h.output("state_estimate")))


def test_config_loads_from_yaml_with_drakes_typed_loader():
    from pydrake.common.yaml import yaml_load_typed

    cfg = yaml_load_typed(schema=E.EkfConfig, data="rate_hz: 100\ninitialization: given\n")
    assert cfg.rate_hz == 100.0 and cfg.initialization == "given"
    with pytest.raises(RuntimeError, match="bogus"):
        yaml_load_typed(schema=E.EkfConfig, data="bogus: 1\n")
