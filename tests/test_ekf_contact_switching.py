"""The EKF's contact switching, Eq. (E7): the ``contact_state`` input of `FloatingBaseEkf`.

The truth is one walking step of the controller plant itself, kinematically exact: the left sole
stays fixed on the ground; the left leg's joints move (a sideways weight shift onto the left
foot, a forward shift, a small pelvis rocking) and the base pose follows from them (``X_WB =
X_WL X_BL(q)^-1``); the right sole lifts off at ``T_LIFT``, rises 4 cm, moves 0.15 m forward and
lands flat on the ground at ``T_LAND``; the right leg's joints follow by inverse kinematics
(Newton on the controller plant's sole Jacobian). The IMU readings are the exact gyro and
specific force of the IMU frame from the base trajectory (central differences, h = 1 ms) plus
the simulated sensors' white noise (seeded); the encoders are exact.

Errors are measured where the filter can know them: the base and the right sole relative to the
stance (left) sole, and the tilt (absolute x, y and yaw are conventions of the initialisation).
"""

import numpy as np
import pytest
from imu_truth import exact_imu
from pydrake.math import RigidTransform
from pydrake.multibody.tree import JacobianWrtVariable
from test_ekf import ACCEL_SIGMA, DT, GYRO_SIGMA, Harness

from afc_drake.estimation import ekf as E
from afc_drake.estimation import ekf_layout as EL
from afc_drake.estimation import ekf_math as EM
from afc_drake.kinematics.contact_state import ContactState
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.numerics import rotations as SO3
from afc_drake.numerics import small_linalg
from afc_drake.robot.description import describe
from afc_drake.robot.models import standing_positions

REEMC = describe("reemc_c")
#: The filter without the (E8) outlier gate, whose default is on.
UNGATED = dict(sole_outlier_gate=0.0)


#: The step (s, m): the right sole swings on (T_LIFT, T_LAND] (the walking reference's convention).
T_LIFT, T_LAND, T_END = 0.6, 1.4, 2.2
STEP_LENGTH_M, STEP_HEIGHT_M = 0.15, 0.04
SINGLE_SUPPORT = (1.0, 0.0)
DOUBLE_SUPPORT = (1.0, 1.0)


def min_jerk(tau):
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def scheduled(t):
    """The schedule of the step: [left, right], right swinging on (T_LIFT, T_LAND]."""
    return SINGLE_SUPPORT if T_LIFT < t <= T_LAND + 1e-9 else DOUBLE_SUPPORT


class StepTrajectory:
    """Synthetic truth of one step (see the module docstring)."""

    def __init__(self, plant):
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        self.base = plant.GetBodyByName(REEMC.base_body).body_frame()
        self.soles = [plant.GetFrameByName(name) for name in REEMC.sole_frames]
        self.q_index = np.array(
            [plant.GetJointByName(n).position_start() for n in REEMC.joint_names])
        self.v_index = np.array(
            [plant.GetJointByName(n).velocity_start() for n in REEMC.joint_names])
        self.q0 = standing_positions(plant, self.context, "reemc_c", hip_pitch_rad=-0.3,
                                     knee_rad=0.6)
        plant.SetPositions(self.context, self.q0)
        self.X_WL = self.soles[0].CalcPoseInWorld(self.context)
        self.X_WR0 = self.soles[1].CalcPoseInWorld(self.context)
        self.q_j0 = self.q0[self.q_index]
        self.X_BI = E.FloatingBaseEkf(plant, "reemc_c").X_BI
        self._right_guess = self.q_j0[6:].copy()

    def left_leg(self, t):
        """Left (stance) leg joints: hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll.

        Ankle roll +a with hip roll -a shifts the pelvis 0.57 a sideways, level; ankle pitch -b
        with hip pitch +b shifts it 0.57 b forward, level; the rocking tilts it (about 15 and 10
        mrad).
        """
        a = 0.07 * (min_jerk(t / T_LIFT) - min_jerk((t - T_LAND) / 0.6))  # onto the left foot
        b = 0.13 * min_jerk((t - 0.3) / 1.6)  # forward, 7.4 cm
        pitch = 0.015 * np.sin(2 * np.pi * 0.8 * t)
        roll = 0.01 * np.sin(2 * np.pi * 0.6 * t)
        q = self.q_j0[:6].copy()
        q[1] += -a + roll
        q[2] += b + pitch
        q[4] += -b
        q[5] += a
        return q

    def base_pose(self, t) -> RigidTransform:
        q = self.q0.copy()
        q[self.q_index[:6]] = self.left_leg(t)
        self.plant.SetPositions(self.context, q)
        return self.X_WL @ self.plant.CalcRelativeTransform(
            self.context, self.base, self.soles[0]).inverse()

    def right_sole_pose(self, t) -> RigidTransform:
        tau = (t - T_LIFT) / (T_LAND - T_LIFT)
        lift = 64.0 * tau**3 * (1.0 - tau) ** 3 if 0.0 < tau < 1.0 else 0.0
        offset = np.array([STEP_LENGTH_M * min_jerk(tau), 0.0, STEP_HEIGHT_M * lift])
        return RigidTransform(self.X_WR0.rotation(), self.X_WR0.translation() + offset)

    def joints(self, t):
        """All 12 leg joints at t: the right leg by Newton's method on its sole pose in B."""
        X_BR = self.base_pose(t).inverse() @ self.right_sole_pose(t)
        q = self.q0.copy()
        q[self.q_index[:6]] = self.left_leg(t)
        q_r = self._right_guess.copy()
        cols = self.v_index[6:]
        for _ in range(20):
            q[self.q_index[6:]] = q_r
            self.plant.SetPositions(self.context, q)
            X = self.plant.CalcRelativeTransform(self.context, self.base, self.soles[1])
            err = np.concatenate([
                SO3.so3_log(X_BR.rotation().matrix() @ X.rotation().matrix().T),
                X_BR.translation() - X.translation()])
            if np.linalg.norm(err) < 1e-13:
                break
            J = self.plant.CalcJacobianSpatialVelocity(
                self.context, JacobianWrtVariable.kV, self.soles[1], np.zeros(3), self.base,
                self.base)
            q_r = q_r + np.linalg.solve(J[:, cols], err)
        else:
            raise AssertionError(f"right-leg IK did not converge at t = {t}: {err}")
        self._right_guess = q_r
        return np.concatenate([self.left_leg(t), q_r])

    def sample(self, t, h=1e-3):
        """Truth at t: encoders, exact IMU, base pose and both sole poses (world)."""
        m = exact_imu(self.base_pose, t, self.X_BI, h)
        q_minus, q_plus = self.joints(t - h), self.joints(t + h)
        return dict(q_j=self.joints(t), qdot_j=(q_plus - q_minus) / (2 * h), omega_I=m.omega_I,
                    f_I=m.f_I, R_WB=m.R_WB, p_WB=m.p_WB,
                    p_WL=self.X_WL.translation(), p_WR=self.right_sole_pose(t).translation())


@pytest.fixture(scope="module")
def plant():
    return make_model_plant("reemc_c")


@pytest.fixture(scope="module")
def truth(plant):
    """The step sampled at the filter's ticks, t = 0 .. T_END."""
    traj = StepTrajectory(plant)
    return [traj.sample(k * DT) for k in range(int(round(T_END / DT)) + 1)]


def run(plant, truth, schedule=scheduled, *, config=None, seed=0, start=0):
    """Runs the filter over ``truth[start:]`` with ``schedule(t)``'s load shares on the ``contact_state``
    port (None: left unconnected). Returns a log of per-tick arrays."""
    rng = np.random.default_rng(seed)
    h = Harness(plant, config)
    port = h.ekf.GetInputPort("contact_state")
    keys = ("t", "p_WB", "R_WB", "p_WL", "p_WR", "sigma_p_WR", "x", "P", "outliers")
    log = {key: [] for key in keys + ("true_p_WB", "true_R_WB", "true_p_WL", "true_p_WR")}
    for k in range(start, len(truth)):
        s, t = truth[k], k * DT
        h.set_inputs(s["q_j"], s["qdot_j"],
                     s["omega_I"] + GYRO_SIGMA * rng.standard_normal(3),
                     s["f_I"] + ACCEL_SIGMA * rng.standard_normal(3))
        if schedule is not None:
            port.FixValue(h.context, ContactState(np.array(schedule(t), dtype=float)))
        if k == start:
            h.context.SetTime(t)
            h.initialize()
        else:
            h.tick()
        x = h.ekf.nominal(h.context)
        est = h.output("state_estimate")
        log["t"].append(t)
        log["p_WB"].append(est[4:7])
        log["R_WB"].append(small_linalg.quat_to_rotation(est[0:4]))
        log["p_WL"].append(x.p_WS[0])
        log["p_WR"].append(x.p_WS[1])
        log["sigma_p_WR"].append(np.sqrt(h.output("covariance_diagonal")[EL.ERR_SOLE_P[1]]))
        log["x"].append(EL.pack_nominal(x))
        log["P"].append(h.ekf.covariance(h.context).copy())
        log["outliers"].append(h.output("sole_outlier_count")[0])
        log["p_BI"] = h.ekf.X_BI[1]
        for key in ("p_WB", "R_WB", "p_WL", "p_WR"):
            log["true_" + key].append(s[key])
    return {key: np.asarray(value) for key, value in log.items()}


def errors(log):
    """Per tick: base position relative to the stance sole (m), tilt (rad), right sole relative
    to the stance sole (m), each as the norm of estimate minus truth."""
    base = (log["p_WB"] - log["p_WL"]) - (log["true_p_WB"] - log["true_p_WL"])
    right = (log["p_WR"] - log["p_WL"]) - (log["true_p_WR"] - log["true_p_WL"])
    tilt = np.array([SO3.tilt_angle_rad(a, b) for a, b in zip(log["R_WB"], log["true_R_WB"])])
    return np.linalg.norm(base, axis=1), tilt, np.linalg.norm(right, axis=1)


def after_landing(log, settle_s=0.0):
    return log["t"] > T_LAND + DT + settle_s - 1e-9


# ---------------------------------------------------------------------------------------------


def test_the_truth_is_a_step(truth):
    """The synthetic motion does what the tests claim: a 0.15 m step with 4 cm of lift on a
    base that shifts and rocks, the left sole fixed."""
    p_WR = np.array([s["p_WR"] for s in truth])
    p_WB = np.array([s["p_WB"] for s in truth])
    assert np.isclose(p_WR[-1, 0] - p_WR[0, 0], STEP_LENGTH_M)
    assert np.isclose(np.max(p_WR[:, 2] - p_WR[0, 2]), STEP_HEIGHT_M)
    assert np.ptp(p_WB[:, 0]) > 0.06 and np.ptp(p_WB[:, 1]) > 0.03
    tilt = [SO3.tilt_angle_rad(s["R_WB"], truth[0]["R_WB"]) for s in truth]
    assert np.max(tilt) > 0.01


def test_switching_tracks_a_step_and_double_support_does_not(plant, truth, capsys):
    """With the schedule: base relative to the stance sole within 2 cm, tilt
    within 5 mrad, the landed sole within 3 mm of its true foothold. The same motion with the
    schedule held at double support and no (E8) gate: the 15 cm of the swinging foot are read as
    a stationary sole, and the base estimate is off by centimetres."""
    log = run(plant, truth)
    switching, landed = errors(log), after_landing(log)
    held = errors(run(plant, truth, lambda t: DOUBLE_SUPPORT, config=E.EkfConfig(**UNGATED)))
    with capsys.disabled():
        print(f"\nstep, switching: base {1e3 * switching[0].max():.2f} mm, tilt "
              f"{1e3 * switching[1].max():.2f} mrad, landed sole "
              f"{1e3 * switching[2][landed].max():.2f} mm (max after touch-down)"
              f"\nstep, double support held: base {1e3 * held[0].max():.1f} mm, tilt "
              f"{1e3 * held[1].max():.2f} mrad, right sole {1e3 * held[2][landed].max():.1f} mm")
    assert switching[0].max() < 0.02
    assert switching[1].max() < 5e-3
    assert switching[2][landed].max() < 3e-3
    assert held[0].max() > 0.015 and held[0].max() > 20.0 * switching[0].max()
    assert held[1].max() > 3.0 * switching[1].max()
    assert held[2][landed].max() > 0.01


def test_the_filter_knows_it_does_not_know_where_the_swinging_sole_is(plant, truth):
    """The swinging sole is unmeasured: its nominal stays about where it lifted off while the
    foot moves 15 cm, so its reported standard deviation must cover that error (within 3
    sigma). After touch-down it is where the kinematics say, to a reported sigma of a few mm
    (the base's uncertainty plus the 1 mm kinematic noise of the re-anchor), again consistent."""
    log = run(plant, truth)
    _, _, err = errors(log)
    sigma = np.linalg.norm(log["sigma_p_WR"], axis=1)
    swing = (log["t"] > T_LIFT + 1e-9) & (log["t"] <= T_LAND + 1e-9)
    landed = after_landing(log)
    assert err[swing].max() > 0.1  # the sole's nominal does not follow the foot
    assert np.all(err[swing] <= 3.0 * sigma[swing])
    assert np.all(sigma[landed] < 3e-3) and np.all(err[landed] <= 3.0 * sigma[landed])
    assert sigma[swing].max() > 0.5  # the swing random walk, 1 m / sqrt(s) over 0.8 s
    # At the touch-down tick the foot's pose relative to the base is known from one kinematic
    # sample: its covariance (what the filter predicts for the sole's measurement) is that
    # sample's N, exactly; one tick later, with a second, independent sample, it is smaller.
    k = np.flatnonzero(landed)[0]
    right = (False, True)
    N = E.EkfConfig().measurement_covariance(right)
    relative = [EM.kinematics_jacobian(EL.unpack_nominal(log["x"][i]), log["p_BI"], right)
                for i in (k, k + 1)]
    assert np.allclose(relative[0] @ log["P"][k] @ relative[0].T, N, rtol=1e-6, atol=1e-13)
    assert np.all(np.diag(relative[1] @ log["P"][k + 1] @ relative[1].T) < 0.75 * np.diag(N))


CAUTIOUS = dict(swing_sole_position_noise_density_m_per_sqrt_s=0.02,
                swing_sole_orientation_noise_density_rad_per_sqrt_s=0.02)


def test_the_swing_tuning_does_not_matter_to_the_base(plant, truth):
    """With a cautious swing random walk (0.02 m / sqrt(s): the sole believed within 2 cm of its
    lift-off pose after the swing, where it is 15 cm away) the step is tracked as well as with
    the default, to the last bit: a swinging sole's measurement never enters the update, and the
    touch-down re-anchors the sole from the kinematics instead of presenting the 15 cm as a
    residual. Only the swinging sole's own state and covariance depend on the swing tuning."""
    default = run(plant, truth)
    cautious = run(plant, truth, config=E.EkfConfig(**CAUTIOUS))
    base, tilt, right = errors(cautious)
    landed = after_landing(cautious)
    assert base.max() < 0.02 and tilt.max() < 5e-3 and right[landed].max() < 3e-3
    swing = (default["t"] > T_LIFT + 1e-9) & (default["t"] <= T_LAND + 1e-9)
    base_states = np.r_[0:15, 15:27, 39:45]  # base, left sole, biases
    assert np.allclose(cautious["x"][:, base_states], default["x"][:, base_states],
                       rtol=0.0, atol=1e-12)
    assert np.allclose(cautious["x"][~swing], default["x"][~swing], rtol=0.0, atol=1e-12)
    assert np.allclose(cautious["P"][~swing], default["P"][~swing], rtol=0.0, atol=1e-15)


def test_unconnected_schedule_is_double_support_bit_for_bit(plant, truth):
    """Over the same motion, an unconnected port and a schedule held at [1, 1] give the same
    state and covariance at every tick, exactly."""
    unconnected = run(plant, truth, None)
    held = run(plant, truth, lambda t: DOUBLE_SUPPORT)
    assert np.array_equal(unconnected["x"], held["x"])
    assert np.array_equal(unconnected["P"], held["P"])


def test_a_load_share_counts_as_contact_from_the_configured_floor(plant, truth):
    """The walking controller's schedule is a load share: a sole at the floor
    (``contact_min_load_share``, 0.25) or above anchors the filter like one at 1; below it, like
    a swinging one."""
    full = run(plant, truth, lambda t: DOUBLE_SUPPORT)
    shares = run(plant, truth, lambda t: (0.4, 0.7))
    assert np.array_equal(full["x"], shares["x"]) and np.array_equal(full["P"], shares["P"])
    swing = run(plant, truth, lambda t: (1.0, 0.0))
    light = run(plant, truth, lambda t: (1.0, 0.1))
    assert np.array_equal(swing["x"], light["x"]) and np.array_equal(swing["P"], light["P"])


def test_starting_in_single_support_puts_the_stance_sole_on_the_ground(plant, truth):
    """Initialised mid-swing (right foot 4 cm up): the level-ground prior uses the stance sole
    only (it is at z = 0, the base at its true height above it), the swinging sole is not
    anchored until it lands, and the step is tracked as from standing."""
    start = int(round(0.5 * (T_LIFT + T_LAND) / DT))
    log = run(plant, truth, start=start)
    assert abs(log["p_WL"][0][2]) < 1e-12
    true_height = log["true_p_WB"][0][2] - log["true_p_WL"][0][2]
    assert abs(log["p_WB"][0][2] - true_height) < 1e-9
    base, tilt, right = errors(log)
    landed = after_landing(log)
    assert base.max() < 0.02 and tilt.max() < 5e-3 and right[landed].max() < 3e-3


def test_reanchor_covariance_is_the_kinematics_of_the_base_error(plant):
    """Eq. (E7): the re-anchored sole's error is ``J (dp, dtheta) + noise``; the covariance rows
    the re-anchor writes are those of this map, checked by finite differences of the re-anchor
    itself (base error in, sole error out), and its residual is zero."""
    rng = np.random.default_rng(7)
    x = EL.EkfNominal(p_WI=np.array([0.1, -0.05, 0.85]), v_WI=np.zeros(3),
                     R_WB=SO3.so3_exp([0.05, -0.1, 0.3]),
                     p_WS=(np.array([0.0, 0.1, 0.0]), np.array([0.3, -0.1, 0.2])),
                     R_WS=(np.eye(3), SO3.so3_exp([0.4, 0.0, 0.0])), b_a=np.zeros(3),
                     b_g=np.zeros(3))
    p_BI = np.array([0.06, -0.04, 0.15])
    poses = [(np.array([0.02, 0.09, -0.8]), SO3.so3_exp([0.01, 0.02, 0.0])),
             (np.array([0.15, -0.08, -0.7]), SO3.so3_exp([0.05, -0.1, 0.2]))]
    landing = (False, True)
    config = E.EkfConfig()
    A = rng.normal(size=(EL.ERROR_DIM, EL.ERROR_DIM))
    P = A @ A.T * 1e-4
    x1, P1 = EM.reanchor_soles(x, P, poses, p_BI, landing, config)
    assert np.allclose(EM.kinematics_residual(x1, poses, p_BI, landing), 0.0, atol=1e-12)
    assert np.allclose(x1.p_WS[0], x.p_WS[0]) and np.allclose(P1[:9, :9], P[:9, :9])
    S, base = np.r_[15:21], np.r_[0:3, 6:9]
    J = np.zeros((6, 6))
    eps = 1e-6
    for i, j in enumerate(base):
        d = np.zeros(EL.ERROR_DIM)
        d[j] = eps
        plus = EM.reanchor_soles(EM.retract(x, d), P, poses, p_BI, landing, config)[0]
        minus = EM.reanchor_soles(EM.retract(x, -d), P, poses, p_BI, landing, config)[0]
        J[:, i] = (EM.local_difference(plus, x1) - EM.local_difference(minus, x1))[S] / (2 * eps)
    others = np.r_[0:15, 21:27]
    assert np.allclose(P1[S][:, others], J @ P[base][:, others], atol=1e-10)
    noise = np.diag([config.kinematics_position_sigma_m**2] * 3
                    + [config.kinematics_orientation_sigma_rad**2] * 3)
    assert np.allclose(P1[S][:, S], J @ P[base][:, base] @ J.T + noise, atol=1e-10)
    assert np.allclose(P1, P1.T) and np.all(np.linalg.eigvalsh(P1) > -1e-12)


GATED = dict(sole_outlier_gate=22.5)  # the default


def test_the_outlier_gate_keeps_a_sole_that_moves_while_scheduled_down_out_of_the_base(plant, truth, caplog):
    """(E8): the schedule says both soles are down throughout, but the right foot makes its
    step (an unloaded foot that a push lifts and moves). Ungated, the 15 cm of the foot are read
    as a stationary sole and the base is off by centimetres (the test above). With the gate the
    right sole fails it soon after its lift-off and again whenever its motion builds up, is
    re-anchored each time instead of read as fixed, and the base stays within 5 mm of the truth; after the landing the right sole is
    measured again, where it landed (within 3 mm)."""
    held = errors(run(plant, truth, lambda t: DOUBLE_SUPPORT, config=E.EkfConfig(**UNGATED)))
    with caplog.at_level("WARNING", logger="afc_drake.estimation.ekf"):
        log = run(plant, truth, lambda t: DOUBLE_SUPPORT, config=E.EkfConfig(**GATED))
    base, tilt, right = errors(log)
    settled = log["t"] > T_LAND + 0.2
    assert held[0].max() > 0.015
    assert base.max() < 5e-3 and base.max() < 0.2 * held[0].max()
    assert tilt.max() < 5e-3
    assert right[settled].max() < 3e-3
    print(f"\nfoot moving while scheduled down: base {1e3 * held[0].max():.1f} mm ungated, "
          f"{1e3 * base.max():.2f} mm gated; tilt {1e3 * tilt.max():.2f} mrad")
    messages = [r.getMessage() for r in caplog.records if "held out" in r.getMessage()]
    assert messages and all("right sole" in m for m in messages)
    # The warning is rate-limited (counts 1, 2, 4, ...); the output port counts every outlier.
    assert log["outliers"][-1] >= 2 ** (len(messages) - 1) and np.all(np.diff(log["outliers"]) >= 0)
    first = float(messages[0].split("t = ")[1].split(" s")[0])
    assert T_LIFT < first < T_LIFT + 0.15


def test_the_outlier_gate_never_fires_on_a_sole_that_stays_put(plant, truth, caplog):
    """With the right schedule the soles in contact do stay put (up to the simulated sensor
    noise), so the gate at the 0.999 quantile of its chi-square never fires, and the filter is
    the ungated one to the last bit."""
    with caplog.at_level("WARNING", logger="afc_drake.estimation.ekf"):
        gated = run(plant, truth, config=E.EkfConfig(**GATED))
    plain = run(plant, truth, config=E.EkfConfig(**UNGATED))
    assert not [r for r in caplog.records if "held out" in r.getMessage()]
    assert not np.any(gated["outliers"])
    assert np.array_equal(gated["x"], plain["x"]) and np.array_equal(gated["P"], plain["P"])


@pytest.mark.parametrize("value", [-1.0, np.nan, np.inf])
def test_the_outlier_gate_is_checked_by_name(value):
    with pytest.raises(ValueError, match="ekf.sole_outlier_gate"):
        E.EkfConfig(sole_outlier_gate=value).validate()
