"""Friction identification, Sec. IV-B, offline: torque read-back, fits, ``friction_fit.json``.

The hung robot's joints follow the Eq. (18) excitation of :mod:`afc_drake.friction.excitation`,
one at a time; this module reads the run's log. The robot has no torque sensor: the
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
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from afc_drake.friction.excitation import ExcitationConfig, joint_inverse_dynamics, plan_windows
from afc_drake.robot import models

# --------------------------------------------------------------------------------------------
# Read-back and fits.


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
