"""Fig. 5 of the paper for a balance run: CoM height, base roll and the CoM height error.

`plot_balance` (registered as ``plots.PLOTTERS["balance"]``) writes ``balance.png``:
(a) CoM z relative to the sole midpoint, desired vs actual (ground truth; also the controller's
estimate), (b) base roll, (c) ``e_z`` = actual minus desired CoM z. It also writes the
plant-check plot of the joints and sole forces.
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from pydrake.common.eigen_geometry import Quaternion  # noqa: E402
from pydrake.math import RollPitchYaw  # noqa: E402

from afc_drake.analysis.figures import _save, plot_plant_check  # noqa: E402
from afc_drake.analysis.metrics import relative_to_soles  # noqa: E402


def base_roll_rad(X) -> np.ndarray:
    """Roll angle (rad) of the base orientation in each ``[q; v]`` row (quaternion first)."""
    X = np.asarray(X)
    return np.array(
        [RollPitchYaw(Quaternion(x[:4] / np.linalg.norm(x[:4]))).roll_angle() for x in X]
    )


def plot_balance(scenario, log, station, out: Path) -> None:
    """Fig. 5a/b/c of the run in ``log``; writes ``out/balance.png`` and the plant-check plot."""

    out = Path(out)
    t = np.asarray(log["time_s"])
    X = np.asarray(log["ground_truth_state"])
    _, com_true = relative_to_soles(station.plant, X)
    z_d = np.asarray(log["controller_com_reference"])[:, 2]
    e_z = com_true[:, 2] - z_d
    c = scenario.controller
    fig, axes = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True)
    axes[0].plot(t, z_d, "k--", lw=1.0, label="desired")
    axes[0].plot(t, com_true[:, 2], lw=1.0, label="actual")
    if "controller_state_estimate" in log and c.state_source == "ekf":
        _, com_est = relative_to_soles(station.plant, log["controller_state_estimate"])
        axes[0].plot(t, com_est[:, 2], lw=0.8, alpha=0.7, label="EKF estimate")
    axes[0].set_ylabel("CoM z (sole frame) [m]")
    axes[0].legend(loc="lower right", fontsize=8)
    axes[0].set_title(
        f"{scenario.name}: {c.state_source}, {c.distribution}, compensator {c.compensator}, "
        f"friction x{scenario.plant.friction_scale:g}"
    )
    axes[1].plot(t, np.degrees(base_roll_rad(X)), lw=1.0)
    axes[1].set_ylabel("base roll [deg]")
    axes[2].plot(t, 1e3 * e_z, lw=1.0)
    axes[2].axhline(0.0, color="k", lw=0.5)
    axes[2].set_ylabel("e_z [mm]")
    axes[-1].set_xlabel("time [s]")
    _save(fig, out / "balance.png")
    plot_plant_check(log, station, out)


#: The joint of Fig. 5d-f: the paper shows "the third leg joint" (hip pitch).
FIG5_JOINT = "leg_left_3_joint"


def plot_fig5(scenario, log, station, out: Path, baseline) -> Path:
    """The six panels of the paper's Fig. 5 from a compensated run and its uncompensated baseline.

    (a) CoM z (sole frame), desired and actual with and without compensation; (b) base roll;
    (c) e_z; (d) friction torque against velocity of ``FIG5_JOINT``: the plant's true LuGre torque
    (simulation truth) and the compensator's torque; (e), (f) theta_c and theta_s of that joint,
    with the true bounds of equations.md (10-11) for reference (simulation truth).
    """
    from afc_drake.scenario import joint_friction  # noqa: PLC0415

    out = Path(out)
    joints = list(station.joint_names)
    j = joints.index(FIG5_JOINT)
    n = len(joints)
    runs = {f"with compensation ({scenario.controller.compensator})": log,
            f"without ({scenario.logging.baseline_compensator})": baseline}
    fig, axes = plt.subplots(3, 2, figsize=(13, 9))
    (ax_z, ax_tv), (ax_roll, ax_tc), (ax_e, ax_ts) = axes
    t = np.asarray(log["time_s"])
    ax_z.plot(t, np.asarray(log["controller_com_reference"])[:, 2], "k--", lw=1.0, label="desired")
    for (label, run), color in zip(runs.items(), ("C0", "C3")):
        tr = np.asarray(run["time_s"])
        X = np.asarray(run["ground_truth_state"])
        _, com = relative_to_soles(station.plant, X)
        e_z = com[:, 2] - np.asarray(run["controller_com_reference"])[:, 2]
        ax_z.plot(tr, com[:, 2], color=color, lw=1.0, label=label)
        ax_roll.plot(tr, np.degrees(base_roll_rad(X)), color=color, lw=1.0, label=label)
        ax_e.plot(tr, 1e3 * e_z, color=color, lw=1.0, label=label)
    ax_z.set_ylabel("(a) CoM z, sole frame [m]")
    ax_z.legend(fontsize=7, loc="lower right")
    ax_roll.set_ylabel("(b) base roll [deg]")
    ax_e.set_ylabel("(c) e_z [mm]")
    ax_e.axhline(0.0, color="k", lw=0.5)
    ax_e.set_xlabel("time [s]")
    qdot = np.asarray(log["joint_velocity_radps"])[:, j]
    ax_tv.plot(qdot, np.asarray(log["ground_truth_friction_torque_nm"])[:, j], ".", ms=2, color="0.6",
               label="plant LuGre torque (truth)")
    if "controller_compensation_torque_nm" in log:
        ax_tv.plot(qdot, np.asarray(log["controller_compensation_torque_nm"])[:, j], ".", ms=2, color="C0",
                   label="compensation torque")
    ax_tv.set_xlabel(f"(d) {FIG5_JOINT} velocity [rad/s]")
    ax_tv.set_ylabel("torque [N m]")
    ax_tv.legend(fontsize=7)
    truth = joint_friction(scenario, joints)[j]
    if "controller_theta_hat" in log:
        theta = np.asarray(log["controller_theta_hat"])
        ax_tc.plot(t, theta[:, j], color="C0")
        ax_ts.plot(t, theta[:, n + j], color="C0")
    ax_tc.axhline(truth.stiction_nm, color="k", ls="--", lw=0.8, label="true alpha_0 + alpha_1")
    ax_ts.axhline(truth.sigma1_nms_per_rad * truth.stiction_nm / truth.coulomb_nm, color="k", ls="--", lw=0.8,
                  label="true sigma_1 alpha_01 / alpha_0")
    ax_tc.set_ylabel("(e) theta_c [N m]")
    ax_ts.set_ylabel("(f) theta_s [N m s/rad]")
    ax_ts.set_xlabel("time [s]")
    for ax in (ax_tc, ax_ts):
        ax.legend(fontsize=7)
    fig.suptitle(f"{scenario.name}: Fig. 5 ({scenario.controller.state_source} state, friction x{scenario.plant.friction_scale:g})")
    path = out / "fig5.png"
    _save(fig, path)
    return path
