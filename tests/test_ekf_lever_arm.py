"""The EKF's IMU lever arm p_BI, Eq. (E4) and the state_estimate output, with a test-only mounting.

REEM-C's IMU sits on the pelvis origin (p_BI = 0), so on the shipped model every lever-arm term of
the filter multiplies zero. Here the same URDF, with the IMU joint moved 6 cm forward, 4 cm right
and 15 cm up, gives a controller plant with a lever arm; the filter reads it from the plant as on
the real one. The truth is a rigid base rotating and translating: the IMU point is
``p_WI = p_WB + R_WB p_BI``, moves with ``v_WI = v_WB + w x (R_WB p_BI)`` and accelerates with
``a_WI = a_WB + w x (w x R_WB p_BI)`` (constant w).
"""

import numpy as np
import pytest
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from test_ekf import Trajectory, run, tilt_errors

from afc_drake.estimation import ekf as E
from afc_drake.estimation import ekf_layout as EL
from afc_drake.estimation import ekf_math as EM
from afc_drake.numerics import rotations as SO3
from afc_drake.robot import models
from afc_drake.robot.description import describe

REEMC = describe("reemc_c")

#: The test-only IMU mounting on the pelvis (m, base frame).
P_BI = np.array([0.06, -0.04, 0.15])
R_BI = np.diag([1.0, -1.0, -1.0])  # REEM-C's imu_link: pi about x
G_W = np.array([0.0, 0.0, -9.81])
URDF_IMU_JOINT = '<child link="imu_link"/>\n    <origin xyz="0 0 0" rpy="3.14159265358979 0 0"/>'


def plant_with_imu_at(p_BI) -> MultibodyPlant:
    """The controller's humanoid model with its IMU frame moved to ``p_BI`` on the pelvis."""
    text = (models.MODELS_DIR / "reemc_c" / "reemc_c.urdf").read_text()
    assert text.count(URDF_IMU_JOINT) == 1
    moved = URDF_IMU_JOINT.replace('xyz="0 0 0"', 'xyz="{} {} {}"'.format(*p_BI))
    plant = MultibodyPlant(0.0)
    models.make_parser(plant).AddModelsFromString(text.replace(URDF_IMU_JOINT, moved), "urdf")
    plant.Finalize()
    return plant


@pytest.fixture(scope="module")
def offset_plant():
    return plant_with_imu_at(P_BI)


class RigidBase:
    """Ground truth: base pose, twist and the IMU point's motion; the soles somewhere below."""

    def __init__(self, seed=0):
        rng = np.random.default_rng(seed)
        self.R_WB = SO3.so3_exp(rng.uniform(-0.4, 0.4, 3))
        self.p_WB = np.array([0.1, -0.2, 0.85])
        self.w_W = np.array([0.8, -0.5, 1.2])  # rad/s, world
        self.v_WB = np.array([0.3, 0.1, -0.2])
        self.a_WB = np.array([0.5, -1.0, 2.0])
        self.p_WS = (np.array([0.02, 0.08, 0.0]), np.array([-0.01, -0.09, 0.01]))
        self.R_WS = (SO3.so3_exp([0.0, 0.0, 0.1]), SO3.so3_exp([0.02, -0.01, -0.05]))

    def at(self, t):
        """(R_WB, p_WB, v_WB, p_WI, v_WI, a_WI) at time t (constant w, constant a_WB)."""
        R = SO3.so3_exp(self.w_W * t) @ self.R_WB
        p = self.p_WB + self.v_WB * t + 0.5 * self.a_WB * t**2
        v = self.v_WB + self.a_WB * t
        r = R @ P_BI
        w = self.w_W
        return R, p, v, p + r, v + np.cross(w, r), self.a_WB + np.cross(w, np.cross(w, r))

    def imu(self, t):
        """Exact gyro and accelerometer readings (I frame) at time t."""
        R, *_, a_WI = self.at(t)
        R_WI = R @ R_BI
        return R_WI.T @ self.w_W, R_WI.T @ (a_WI - G_W)

    def nominal(self, t) -> EL.EkfNominal:
        R, _, _, p_WI, v_WI, _ = self.at(t)
        return EL.EkfNominal(p_WI=p_WI, v_WI=v_WI, R_WB=R, p_WS=self.p_WS, R_WS=self.R_WS,
                            b_a=np.zeros(3), b_g=np.zeros(3))

    def sole_poses_in_base(self, t):
        R, p, *_ = self.at(t)
        return [(R.T @ (p_S - p), R.T @ R_S) for p_S, R_S in zip(self.p_WS, self.R_WS)]


def state_estimate_of(plant, x: EL.EkfNominal, omega_I):
    """The filter's ``state_estimate`` output when its nominal state is ``x`` and the last gyro
    sample ``omega_I``: (p_WB, w_WB, v_WB)."""
    ekf = E.FloatingBaseEkf(plant, "reemc_c")
    context = ekf.CreateDefaultContext()
    q_j = models.standing_positions(plant, plant.CreateDefaultContext(), "reemc_c")[
        models.joint_position_indices(plant, REEMC.joint_names)]
    for name, value in (("joint_position", q_j), ("joint_velocity", np.zeros(12)),
                        ("imu_angular_velocity", omega_I), ("imu_linear_acceleration", -R_BI.T @ G_W)):
        ekf.GetInputPort(name).FixValue(context, np.asarray(value, dtype=float))
    ekf.ExecuteInitializationEvents(context)  # stores the samples
    ekf.set_filter_state(context, x)
    out = ekf.GetOutputPort("state_estimate").Eval(context)
    return out[4:7], out[19:22], out[22:25]


def test_the_filter_takes_the_test_mounting_from_the_plant(offset_plant):
    R, p = E.FloatingBaseEkf(offset_plant, "reemc_c").X_BI
    np.testing.assert_allclose(R, R_BI, atol=1e-12)
    np.testing.assert_allclose(p, P_BI, atol=1e-12)


def test_predicted_sole_poses_are_those_of_the_true_base(offset_plant):
    """(E4): p_BS = R_WB^T (p_WS - p_WI) + p_BI is the sole seen from the base origin, not from the
    IMU; at the true state the residual (E5) of the true kinematics is zero."""
    truth = RigidBase()
    x = truth.nominal(0.0)
    poses = truth.sole_poses_in_base(0.0)
    for k in range(2):
        p_BS, R_BS = EM.kinematics_measurement(x, P_BI, k)
        np.testing.assert_allclose(p_BS, poses[k][0], atol=1e-12)
        np.testing.assert_allclose(R_BS, poses[k][1], atol=1e-12)
    np.testing.assert_allclose(EM.kinematics_residual(x, poses, P_BI), 0.0, atol=1e-12)


def test_output_converts_the_imu_point_to_the_base_origin(offset_plant):
    """state_estimate: p_WB = p_WI - R_WB p_BI and v_WB = v_WI - w x (R_WB p_BI), with
    w = R_WB R_BI omega_I, for a base turning at 1.5 rad/s (the lever-arm velocity is 0.12 m/s)."""
    truth = RigidBase()
    R, p_WB, v_WB, *_ = truth.at(0.0)
    omega_I, _ = truth.imu(0.0)
    p, w, v = state_estimate_of(offset_plant, truth.nominal(0.0), omega_I)
    assert np.linalg.norm(np.cross(truth.w_W, R @ P_BI)) > 0.1
    np.testing.assert_allclose(w, truth.w_W, atol=1e-12)
    np.testing.assert_allclose(p, p_WB, atol=1e-12)
    np.testing.assert_allclose(v, v_WB, atol=1e-12)


def test_initial_states_put_the_imu_point_on_the_lever_arm(offset_plant):
    """Both initialisations: the IMU point is p_WB + R_WB p_BI of the base pose they choose, so
    the kinematics they start from have a zero residual and the output is that base pose."""
    truth = RigidBase()
    R, p_WB, *_ = truth.at(0.0)
    poses = truth.sole_poses_in_base(0.0)
    config = E.EkfConfig(initialization="given", initial_base_position_m=list(p_WB),
                         initial_base_rpy_rad=list(RollPitchYaw(RotationMatrix(R)).vector()))
    given = EM.initial_state_from_base_pose(poses, (R_BI, P_BI), config)
    np.testing.assert_allclose(given.p_WI, p_WB + R @ P_BI, atol=1e-12)
    for k in range(2):
        np.testing.assert_allclose(given.p_WS[k], truth.p_WS[k], atol=1e-12)
    from_legs = EM.initial_state_from_legs(poses, (R_BI, P_BI), E.EkfConfig())
    for x in (given, from_legs):
        np.testing.assert_allclose(EM.kinematics_residual(x, poses, P_BI), 0.0, atol=1e-12)
    p, _, _ = state_estimate_of(offset_plant, from_legs, np.zeros(3))
    np.testing.assert_allclose(p, from_legs.p_WI - from_legs.R_WB @ P_BI, atol=1e-12)
    # The legs' initialisation puts the sole midpoint at the origin, whatever the lever arm.
    np.testing.assert_allclose(0.5 * (from_legs.p_WS[0] + from_legs.p_WS[1]), 0.0, atol=1e-12)


def test_prediction_from_the_imu_at_its_lever_arm_follows_the_turning_base(offset_plant):
    """(E1)-(E2) with the exact readings of an IMU 17 cm off the axis of a base turning at
    1.5 rad/s (centripetal acceleration 0.3 m/s^2): 0.5 s of prediction alone, no kinematic
    update, stays on the true base pose and velocity (error of the held-sample integration only,
    O(dt)); the same readings taken as those of the base origin end 2.2 cm and 0.09 m/s off."""
    truth = RigidBase()
    dt, steps = 1.0 / 200.0, 100
    x = truth.nominal(0.0)
    for k in range(steps):
        omega_I, f_I = truth.imu(k * dt)
        x = EM.predict(x, omega_I, f_I, dt, R_BI, G_W)
    R, p_WB, v_WB, *_ = truth.at(steps * dt)
    assert SO3.tilt_angle_rad(x.R_WB, R) < 1e-9 and np.linalg.norm(SO3.so3_log(x.R_WB.T @ R)) < 1e-9
    p, _, v = state_estimate_of(offset_plant, x, truth.imu(steps * dt)[0])
    assert np.linalg.norm(p - p_WB) < 2e-3
    assert np.linalg.norm(v - v_WB) < 5e-3


def test_squat_with_rocking_pelvis_tracks_truth_with_the_imu_off_the_pelvis_origin(offset_plant):
    """The whole filter (test_ekf's rocking squat, biased noisy IMU) on the offset mounting: the
    synthetic IMU readings are those of the IMU point, and the estimate tracks the true base."""
    def offsets(t):
        s, r = np.sin(2 * np.pi * 0.5 * t), 0.1 * np.sin(2 * np.pi * 0.4 * t)
        return (-0.125 * s + r, 0.25 * s, -0.125 * s)

    traj = Trajectory(offset_plant, offsets)
    np.testing.assert_allclose(traj.X_BI[1], P_BI, atol=1e-12)
    _, log = run(offset_plant, traj, 3.0, gyro_bias=np.array([3e-4, -3e-4, 2e-4]),
                 accel_bias=np.array([0.05, 0.05, -0.05]))
    err_p = np.linalg.norm(log["p"] - log["p_true"], axis=1)
    err_v = np.linalg.norm(log["v"] - log["v_true"], axis=1)
    assert np.max(err_p) < 3e-3
    assert np.sqrt(np.mean(err_v[40:] ** 2)) < 0.01
    assert np.max(tilt_errors(log)) < 0.2 * np.pi / 180
