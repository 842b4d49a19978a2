"""Friction identification, Sec. IV-B, Eq. (18): excitation, torque read-back, fits.

The humanoid hangs (base welded). One joint at a time follows

    q_d(t) = q_c + a(t) sin(2 pi t / T),   a(t) growing linearly,                  Eq. (18)

under a model-based tracking law (the other joints held). The robot has no torque sensor: the
joint torque is read back from the measured motor current through the *nominal* torque-per-amp
factor, ``tau = k_nom i`` (so a factor error shows up in the result, as on the robot). The friction
torque is what the model does not explain: ``tau_f = tau - (M qddot + h)`` (joint row), with
``qddot`` from differentiating the measured velocity.

Fits (Fig. 5d): Coulomb + viscous ``c sign(v) + b v`` (the paper's red line), and the static LuGre
map ``sign(v) (alpha_0 + alpha_1 exp(-(v/v_s)^2)) + sigma_2 v`` (linear least squares for each
Stribeck velocity on a grid). The compensator's starting ``theta_c`` is the fitted stiction torque
``alpha_0 + alpha_1`` (docs/equations.md (10-11)); ``theta_s`` needs the bristle damping, which a static
map cannot show, so it starts at zero.

Of the two fits the Coulomb + viscous one is the robust one (two well-separated regressors); the
static LuGre fit trades Coulomb against stiction when there is little data at creep speeds.
"""

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from pydrake.systems.framework import LeafSystem

from afc_drake.robot import models


@dataclass
class ExcitationConfig:
    """The Eq. (18) excitation (``controller.kind: identification``)."""

    #: Joints to identify, one after the other (empty: every joint of the robot).
    joints: list[str] = field(default_factory=list)
    #: Time per joint (s); the scenario's duration must cover all joints.
    seconds_per_joint: float = 8.0
    #: Period T of the sine (s).
    period_s: float = 2.0
    #: Amplitude a(t), growing linearly from start to end over each joint's window (rad). The end
    #: amplitude is capped at 80 % of half the joint's range.
    amplitude_start_rad: float = 0.01
    amplitude_end_rad: float = 0.4
    #: Tracking gains of the model-based law (1/s^2, 1/s).
    kp_per_s2: float = 400.0
    kd_per_s: float = 40.0
    #: Samples with |qdot| below this are left out of the fits (rad/s): the sign is undefined there.
    min_speed_radps: float = 0.01
    #: Samples closer than this to a velocity reversal are left out (s): there the bristles are
    #: in pre-sliding (a spring, Eq. (8b)), not on the static map being fitted.
    reversal_exclusion_s: float = 0.05

    def validate(self, joint_names, where: str = "controller.excitation") -> None:
        unknown = sorted(set(self.joints) - set(joint_names))
        if unknown:
            raise ValueError(f"{where}.joints: unknown joint(s) {unknown}; joints are {list(joint_names)}")
        for name in ("seconds_per_joint", "period_s", "kp_per_s2", "kd_per_s", "amplitude_end_rad"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{where}.{name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.amplitude_start_rad <= self.amplitude_end_rad:
            raise ValueError(f"{where}.amplitude_start_rad must be in [0, amplitude_end_rad]")
        for name in ("min_speed_radps", "reversal_exclusion_s"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{where}.{name} must be >= 0, got {getattr(self, name)}")
        if not self.reversal_exclusion_s < self.period_s / 2:
            raise ValueError(f"{where}.reversal_exclusion_s must be below half the period ({self.period_s / 2} s): "
                             f"reversals come every half period, nothing would be left to fit")

    def joint_order(self, joint_names) -> list[str]:
        return list(self.joints) if self.joints else list(joint_names)


# --------------------------------------------------------------------------------------------
# Eq. (18) and the tracking law.


def excitation(t: float, centre: float, a0: float, a1: float, window_s: float, period_s: float):
    """q, qdot, qddot of Eq. (18) at time ``t`` into a joint's window."""
    w = 2 * np.pi / period_s
    a = a0 + (a1 - a0) * t / window_s
    da = (a1 - a0) / window_s
    s, c = np.sin(w * t), np.cos(w * t)
    return a * s, da * s + a * w * c, 2 * da * w * c - a * w * w * s


@dataclass(frozen=True)
class JointWindow:
    joint: str
    index: int  # in the robot's joint order
    start_s: float
    centre_rad: float
    amplitude_end_rad: float


def plan_windows(plant, joint_names, config: ExcitationConfig) -> list[JointWindow]:
    """One window per identified joint, centred in the joint's range, amplitude within it."""
    windows = []
    for k, name in enumerate(config.joint_order(joint_names)):
        joint = plant.GetJointByName(name)
        lo, hi = joint.position_lower_limits()[0], joint.position_upper_limits()[0]
        windows.append(
            JointWindow(name, list(joint_names).index(name), k * config.seconds_per_joint, 0.5 * (lo + hi),
                        min(config.amplitude_end_rad, 0.8 * 0.5 * (hi - lo)))
        )
    return windows


class ExcitationController(LeafSystem):
    """Model-based tracking of the Eq. (18) excitation, one joint at a time.

    ``tau = M (qddot_d + K_d (qdot_d - qdot) + K_p (q_d - q)) + C v - tau_g`` on the controller's
    own model of the hung robot. Inputs ``joint_position``, ``joint_velocity``; outputs
    ``joint_torque`` and ``joint_position_desired_rad`` (for the plots).
    """

    def __init__(self, plant, joint_names, config: ExcitationConfig):
        super().__init__()
        self._plant = plant
        self._scratch = plant.CreateDefaultContext()
        self._config = config
        self._windows = plan_windows(plant, joint_names, config)
        self._centres = np.array([
            0.5 * (plant.GetJointByName(j).position_lower_limits()[0] + plant.GetJointByName(j).position_upper_limits()[0])
            for j in joint_names
        ])
        self._q_index = models.joint_position_indices(plant, joint_names)
        self._v_index = models.joint_velocity_indices(plant, joint_names)
        n = len(joint_names)
        q = self.DeclareVectorInputPort("joint_position", n)
        v = self.DeclareVectorInputPort("joint_velocity", n)
        self.DeclareVectorOutputPort("joint_torque", n, self._calc_torque,
                                     prerequisites_of_calc={q.ticket(), v.ticket(), self.time_ticket()})
        self.DeclareVectorOutputPort("joint_position_desired_rad", n,
                                     lambda c, o: o.SetFromVector(self.desired(c.get_time())[0]),
                                     prerequisites_of_calc={self.time_ticket()})

    def desired(self, t: float):
        q, v, a = self._centres.copy(), np.zeros(len(self._centres)), np.zeros(len(self._centres))
        for w in self._windows:
            if w.start_s <= t < w.start_s + self._config.seconds_per_joint:
                qi, vi, ai = excitation(t - w.start_s, 0.0, self._config.amplitude_start_rad,
                                        w.amplitude_end_rad, self._config.seconds_per_joint, self._config.period_s)
                q[w.index] += qi
                v[w.index], a[w.index] = vi, ai
        return q, v, a

    def _calc_torque(self, context, output):
        q = self.get_input_port(0).Eval(context)
        v = self.get_input_port(1).Eval(context)
        q_d, v_d, a_d = self.desired(context.get_time())
        a = a_d + self._config.kd_per_s * (v_d - v) + self._config.kp_per_s2 * (q_d - q)
        tau = joint_inverse_dynamics(self._plant, self._scratch, self._q_index, self._v_index, q, v, a)
        output.SetFromVector(tau)


# --------------------------------------------------------------------------------------------
# Read-back and fits.


def joint_inverse_dynamics(plant, context, q_index, v_index, q_j, v_j, a_j) -> np.ndarray:
    """Joint rows of ``M qddot + C v - tau_g`` (N m) of the hung robot at one sample.

    ``context`` is a scratch context of ``plant``; ``q_index``, ``v_index`` place the joints."""
    q_full = plant.GetPositions(context)
    q_full[q_index] = q_j
    v_full = np.zeros(plant.num_velocities())
    v_full[v_index] = v_j
    a_full = np.zeros(plant.num_velocities())
    a_full[v_index] = a_j
    plant.SetPositions(context, q_full)
    plant.SetVelocities(context, v_full)
    tau = plant.CalcMassMatrix(context) @ a_full + plant.CalcBiasTerm(context) - plant.CalcGravityGeneralizedForces(context)
    return tau[v_index]


def model_torque(plant, q_j, v_j, a_j, joint_names) -> np.ndarray:
    """`joint_inverse_dynamics` for samples (T x n) of the hung robot (N m)."""
    context = plant.CreateDefaultContext()
    q_index = models.joint_position_indices(plant, joint_names)
    v_index = models.joint_velocity_indices(plant, joint_names)
    return np.array([
        joint_inverse_dynamics(plant, context, q_index, v_index, q, v, a) for q, v, a in zip(q_j, v_j, a_j)
    ]).reshape(np.shape(q_j))


def differentiate(t, x, smooth_samples: int = 5):
    """Central differences of ``x`` (T x n) after a centred moving average of ``smooth_samples``."""
    kernel = np.ones(smooth_samples) / smooth_samples
    pad = smooth_samples // 2
    xs = np.vstack([np.convolve(np.pad(col, pad, mode="edge"), kernel, mode="valid") for col in np.asarray(x).T]).T
    return xs, np.gradient(xs, np.asarray(t), axis=0)


def time_since_reversal(t, v) -> np.ndarray:
    """For each sample, the time (s) since the velocity last changed sign (inf before the first)."""
    t = np.asarray(t)
    sign = np.sign(v)
    out = np.full(len(t), np.inf)
    last = None
    for k in range(1, len(t)):
        if sign[k] != sign[k - 1]:
            last = t[k]
        if last is not None:
            out[k] = t[k] - last
    return out


def fit_coulomb_viscous(v, tau):
    """Least squares ``tau = c sign(v) + b v``; returns (c N m, b N m s/rad)."""
    A = np.column_stack([np.sign(v), v])
    (c, b), *_ = np.linalg.lstsq(A, tau, rcond=None)
    return float(c), float(b)


def fit_torque_factor(v, tau_read, tau_model) -> tuple[float, float]:
    """Least squares ``tau_model = kappa tau_read - c sign(v) - b v`` (the joint row of the hung
    robot: what the drive delivers, ``kappa`` times the torque read back at the nominal factor,
    less friction, moves the links as the model says). The gravity load changes as the joint
    swings, which the friction does not: that tells ``kappa`` from ``c``. Returns ``(kappa, its
    standard error)``."""
    v, tau_read, tau_model = (np.asarray(a, dtype=float) for a in (v, tau_read, tau_model))
    A = np.column_stack([tau_read, -np.sign(v), -v])
    x, *_ = np.linalg.lstsq(A, tau_model, rcond=None)
    dof = max(len(v) - 3, 1)
    sigma2 = float(np.sum((A @ x - tau_model) ** 2)) / dof
    cov = sigma2 * np.linalg.pinv(A.T @ A)
    return float(x[0]), float(np.sqrt(max(cov[0, 0], 0.0)))


def fit_static_lugre(v, tau, stribeck_grid=None):
    """Least squares static LuGre map; returns (alpha_0, alpha_1, v_s, sigma_2).

    For each Stribeck velocity of the grid the map is linear in (alpha_0, alpha_1, sigma_2);
    the grid point with the smallest residual wins. Stiction is at least Coulomb
    (``alpha_1 >= 0``): where the unconstrained optimum has ``alpha_1 < 0`` the Stribeck term is
    dropped (``alpha_1 = 0``), which is the constrained optimum of that linear problem.
    """
    grid = np.geomspace(0.005, 0.5, 41) if stribeck_grid is None else stribeck_grid
    best = None
    for vs in grid:
        A = np.column_stack([np.sign(v), np.sign(v) * np.exp(-np.square(v / vs)), v])
        x, *_ = np.linalg.lstsq(A, tau, rcond=None)
        if x[1] < 0:
            x2, *_ = np.linalg.lstsq(A[:, [0, 2]], tau, rcond=None)
            x = np.array([x2[0], 0.0, x2[1]])
        residual = float(np.sum(np.square(A @ x - tau)))
        if best is None or residual < best[0]:
            best = (residual, float(x[0]), float(x[1]), float(vs), float(x[2]))
    return best[1:]


@dataclass
class JointFit:
    joint: str
    coulomb_nm: float  # Coulomb + viscous fit (the paper's red line)
    viscous_nms_per_rad: float
    lugre_coulomb_nm: float  # static LuGre fit
    lugre_stiction_nm: float
    lugre_stribeck_velocity_radps: float
    lugre_viscous_nms_per_rad: float
    theta_c0_nm: float  # compensator start, docs/equations.md (10-11)
    theta_s0: float
    samples: int
    #: The drive's true-over-nominal torque per amp (`fit_torque_factor`), 1 = as the drive table
    #: says; and its standard error.
    torque_factor: float = 1.0
    torque_factor_std: float = float("nan")



def identify(log, plant, joint_names, config: ExcitationConfig, torque_per_amp_nm) -> tuple[list[JointFit], dict]:
    """Fits per identified joint from a run's log. Returns (fits, data for the torque-velocity map)."""
    t = np.asarray(log["time_s"])
    q = np.asarray(log["joint_position_rad"])
    v_meas = np.asarray(log["joint_velocity_radps"])
    tau_read = np.asarray(log["motor_current_a"]) * np.asarray(torque_per_amp_nm)
    v, a = differentiate(t, v_meas)
    tau_model = model_torque(plant, q, v, a, joint_names)
    tau_f = tau_read - tau_model
    fits, maps = [], {}
    for w in plan_windows(plant, joint_names, config):
        settle = 0.5  # s after the window opens: the switch from the previous joint
        mask = (t >= w.start_s + settle) & (t < w.start_s + config.seconds_per_joint)
        ti, vi, fi = t[mask], v[mask, w.index], tau_f[mask, w.index]
        moving = (np.abs(vi) > config.min_speed_radps) & (
            time_since_reversal(ti, vi) >= config.reversal_exclusion_s
        )
        c, b = fit_coulomb_viscous(vi[moving], fi[moving])
        a0, a1, vs, s2 = fit_static_lugre(vi[moving], fi[moving])
        kappa, kappa_std = fit_torque_factor(vi[moving], tau_read[mask, w.index][moving], tau_model[mask, w.index][moving])
        # Starting theta_c: the stiction torque, at least the Coulomb level of the robust C+V fit.
        fits.append(JointFit(w.joint, c, b, a0, a0 + a1, vs, s2, theta_c0_nm=max(a0 + a1, c, 0.0), theta_s0=0.0,
                             samples=int(moving.sum()), torque_factor=kappa, torque_factor_std=kappa_std))
        maps[w.joint] = (vi, fi)
    return fits, maps


def write_fit(fits: list[JointFit], path: Path) -> None:
    path.write_text(json.dumps({"joints": {f.joint: asdict(f) for f in fits}}, indent=2) + "\n")


def load_fit(path) -> dict:
    """``{joint: JointFit fields}`` from a ``friction_fit.json``."""
    return json.loads(Path(path).read_text())["joints"]
