"""Fig. 5 of the paper for a balance run: CoM height, base roll and the CoM height error.

`plot_balance` (registered as ``plots.PLOTTERS["balance"]``) writes ``balance.png``:
(a) CoM z relative to the sole midpoint, desired vs actual (ground truth; also the controller's
estimate), (b) base roll, (c) ``e_z`` = actual minus desired CoM z. It also writes the
plant-check plot of the joints and sole forces. A log without ground truth (a robot's: the LCM
controller's) gets the same panels from the controller's state estimate.
`plot_compensator` writes Fig. 5d-f alone (``compensator.png``), the panels a robot's log can
draw. Every figure is also written as a PDF (`afc_drake.analysis.figures.save_figure`).
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from pydrake.common.eigen_geometry import Quaternion  # noqa: E402
from pydrake.math import RollPitchYaw  # noqa: E402

from afc_drake.analysis.figures import (  # noqa: E402
    has_ground_truth,
    joint_label,
    legend_above,
    legend_outside,
    no_adaptation_panel,
    paper_figure,
    plot_plant_check,
    save_figure,
    state_rows,
    wrap,
)
from afc_drake.analysis.metrics import relative_to_soles  # noqa: E402
from afc_drake.friction.modes import ADAPTIVE_MODES  # noqa: E402
from afc_drake.robot.description import RobotDescription  # noqa: E402


def base_roll_rad(X) -> np.ndarray:
    """Roll angle (rad) of the base orientation in each ``[q; v]`` row (quaternion first)."""
    X = np.asarray(X)
    return np.array(
        [RollPitchYaw(Quaternion(x[:4] / np.linalg.norm(x[:4]))).roll_angle() for x in X]
    )


def com_z_error(plant, robot, log) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t, com_z, e_z)`` of a balance run: the CoM height relative to the sole midpoint
    (`metrics.relative_to_soles` of `state_rows`: the truth, or on a robot the estimate) and its
    error against the controller's reference ``controller_com_reference_si`` (m)."""
    t = np.asarray(log["time_s"])
    _, com = relative_to_soles(plant, robot, state_rows(log)[0])
    z_d = np.asarray(log["controller_com_reference_si"])[:, 2]
    return t, com[:, 2], com[:, 2] - z_d


@paper_figure
def plot_balance(scenario, log, station, out: Path) -> list[Path]:
    """Fig. 5a/b/c of the run in ``log``; writes ``out/balance.png`` (.pdf) and the plant-check
    plot; returns the files written. Without ground truth every panel is the controller's state
    estimate (the title says so)."""

    out = Path(out)
    t, com_z, e_z = com_z_error(station.plant, station.robot.description, log)
    X, source = state_rows(log)
    z_d = np.asarray(log["controller_com_reference_si"])[:, 2]
    c = scenario.controller
    fig, axes = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True, layout="constrained")
    axes[0].plot(t, z_d, "k--", label="desired")
    if source == "truth":
        axes[0].plot(t, com_z, color="C0", label="actual (truth)")
        if "controller_state_estimate_si" in log and c.state_source == "ekf":
            _, com_est = relative_to_soles(station.plant, station.robot.description, log["controller_state_estimate_si"])
            axes[0].plot(t, com_est[:, 2], color="C1", ls=":", label="EKF estimate")
    else:
        axes[0].plot(t, com_z, color="C1", label="EKF estimate")
    axes[0].set_ylabel("CoM z, sole frame [m]")
    legend_outside(axes[0])
    what = (f"friction x{scenario.plant.friction_scale:g}" if source == "truth"
            else "no ground truth: the controller's estimate")
    fig.suptitle(f"{scenario.name}: {c.state_source}, {c.centroidal.distribution}, compensator {c.compensator}, {what}")
    axes[1].plot(t, 1e3 * base_roll_rad(X), color="C0" if source == "truth" else "C1")
    axes[1].set_ylabel(f"base roll{'' if source == 'truth' else ' (estimate)'} [mrad]")
    axes[2].plot(t, 1e3 * e_z, color="C0" if source == "truth" else "C1")
    axes[2].axhline(0.0, color="k", lw=0.5)
    axes[2].set_ylabel(f"e_z{'' if source == 'truth' else ' (estimate)'} [mm]")
    axes[-1].set_xlabel("time [s]")
    written = save_figure(fig, out / "balance.png")
    return written + plot_plant_check(log, station, out)


#: The role of the joint of Fig. 5d-f (the left leg's): the paper shows "the third leg joint".
FIG5_ROLE = "hip_pitch"


def fig5_joint(robot: RobotDescription) -> str:
    """The joint Fig. 5d-f shows: the left hip pitch of ``robot``."""
    return robot.leg_joint("left", FIG5_ROLE)

#: What the dashed lines of Fig. 5e/f are, and why theta_hat does not sit on them.
THETA_NOTE = ("theta_hat is adapted (Eq. 14b: it grows while the sliding error s persists), "
              "not identified: it settles where tau^c removes the error, not on the bound.")
THETA_C_NOTE = ("tau^c = u (theta_c + theta_s |qdot|): where |u| < 1 (hosm) theta_c can exceed "
                "the stiction torque.")
THETA_S_DISSIPATION_NOTE = ("The velocity-proportional friction ((sigma_1 + sigma_2) qdot, Eq. 9) is not "
                            "compensated: like the joint damping D of Eq. (2a) it only dissipates, so "
                            "theta_s stays small.")
THETA_S_NOTE = "Dashed: the worst-case bound of Eq. (10-11), not a target. " + THETA_S_DISSIPATION_NOTE


def _theta_panel(ax, t, theta, name: str, bound, bound_label: str, unit: str, note: str) -> None:
    """theta_hat of one joint against its bound of Eq. (10-11). The bound is drawn when it is
    on the scale of theta_hat, else named in the legend as off scale (above the axis); a
    ``bound`` of None (no simulation truth) draws theta_hat alone."""
    ax.plot(t, theta, color="C0", label=name)
    top = max(float(np.max(theta)), 1e-12)
    if bound is None:
        pass
    elif bound <= 3.0 * top:
        ax.axhline(bound, color="k", ls="--", lw=0.8, label=f"bound {bound_label} = {bound:.3g} {unit}")
    else:
        ax.plot([], [], color="k", ls="--", lw=0.8,
                label=wrap(f"bound {bound_label} = {bound:.3g} {unit}: off scale, "
                           f"{bound / top:.0f}x the largest theta_hat"))
    legend_outside(ax, title=wrap(note), alignment="left")


def compensator_panels(ax_tv, ax_tc, ax_ts, scenario, log, station) -> None:
    """Fig. 5d-f of the run in ``log`` on the three axes given: (d) friction torque against
    velocity of `fig5_joint`, (e) theta_c and (f) theta_s of that joint. The simulation's truth
    (the plant's LuGre torque, the bounds of Eq. (10-11) from the plant's friction, the plant's
    alpha_0 and sigma_2 against the model adaptation's identified friction) is drawn only where
    the log has ground truth (`figures.has_ground_truth`); a robot's log shows the controller's
    signals alone. For a non-adaptive compensator (e) and (f) say so instead of showing a
    constant."""
    from afc_drake.plant.config import joint_friction  # noqa: PLC0415

    joints = list(station.joint_names)
    robot = station.robot.description
    j = joints.index(fig5_joint(robot))
    n = len(joints)
    mode = scenario.controller.compensator
    truth_known = has_ground_truth(log)
    t = np.asarray(log["time_s"])
    joint = joint_label(fig5_joint(robot), robot)
    qdot = np.asarray(log["joint_velocity_radps"])[:, j]
    if "ground_truth_friction_torque_nm" in log:
        ax_tv.plot(qdot, np.asarray(log["ground_truth_friction_torque_nm"])[:, j], ".", ms=2, color="0.6",
                   label="plant LuGre torque (truth)")
    if "controller_compensation_torque_nm" in log:
        ax_tv.plot(qdot, np.asarray(log["controller_compensation_torque_nm"])[:, j], ".", ms=2, color="C0",
                   label=f"compensation torque ({mode})")
    ax_tv.set_title(f"(d) friction torque vs velocity, {joint}", loc="left")
    ax_tv.set_xlabel("joint velocity [rad/s]")
    ax_tv.set_ylabel("torque [N m]")
    legend_outside(ax_tv, markerscale=4)

    truth = joint_friction(scenario.plant, joints)[j] if truth_known else None
    ax_tc.set_title(f"(e) theta_c, {joint}", loc="left")
    ax_ts.set_title(f"(f) theta_s, {joint}", loc="left")
    if mode in ADAPTIVE_MODES and "controller_theta_hat_si" in log:
        theta = np.asarray(log["controller_theta_hat_si"])
        s_note = THETA_S_NOTE if truth_known else THETA_S_DISSIPATION_NOTE
        c_bound = None if truth is None else truth.stiction_nm
        s_bound = None if truth is None else truth.sigma1_nms_per_rad * truth.stiction_nm / truth.coulomb_nm
        _theta_panel(ax_tc, t, theta[:, j], f"theta_c ({mode})", c_bound, "alpha_0 + alpha_1", "N m",
                     f"{THETA_NOTE}\n{THETA_C_NOTE}")
        _theta_panel(ax_ts, t, theta[:, n + j], f"theta_s ({mode})", s_bound, "sigma_1 alpha_01 / alpha_0",
                     "N m s/rad", s_note)
        if "controller_model_friction_parameters_si" in log:
            # The model adaptation's identified friction: a physical estimate, against the plant's.
            identified = np.asarray(log["controller_model_friction_parameters_si"])
            ax_tc.plot(t, identified[:, j], color="C2", label="identified (model adaptation)")
            ax_ts.plot(t, identified[:, n + j], color="C2", label="identified (model adaptation)")
            if truth is not None:
                ax_tc.axhline(truth.coulomb_nm, color="C2", ls=":", lw=1, label=f"plant alpha_0 = {truth.coulomb_nm:.3g} N m")
                ax_ts.axhline(truth.viscous_nms_per_rad, color="C2", ls=":", lw=1,
                              label=f"plant sigma_2 = {truth.viscous_nms_per_rad:.3g} N m s/rad")
            legend_outside(ax_tc, title=wrap(f"{THETA_NOTE}\n{THETA_C_NOTE}"), alignment="left")
            legend_outside(ax_ts, title=wrap(s_note), alignment="left")
        ax_tc.set_ylabel("theta_c [N m]")
        ax_ts.set_ylabel("theta_s [N m s/rad]")
        ax_ts.set_xlabel("time [s]")
    else:
        no_adaptation_panel(ax_tc, mode)
        no_adaptation_panel(ax_ts, mode)


@paper_figure
def plot_fig5(scenario, log, station, out: Path, baseline) -> list[Path]:
    """The six panels of the paper's Fig. 5 from a compensated run and its uncompensated baseline.

    (a) CoM z (sole frame), desired and actual with and without compensation; (b) base roll;
    (c) e_z; (d) friction torque against velocity of `fig5_joint`: the plant's true LuGre torque
    (simulation truth) and the compensator's torque; (e), (f) theta_c and theta_s of that joint,
    with the bounds of Eq. (10-11) (docs/equations.md) (simulation truth): ``theta_c = alpha_0 + alpha_1``
    (the stiction torque), ``theta_s = sigma_1 alpha_01 / alpha_0``. They are bounds on the
    bristle disturbance of Eq. (9), not values theta_hat converges to (see `THETA_NOTE`).
    For a non-adaptive compensator (e) and (f) say so instead of showing a constant
    (`compensator_panels`). Writes ``fig5.png`` (and .pdf); returns the files written (PNG first).
    """
    out = Path(out)
    robot = station.robot.description
    mode = scenario.controller.compensator
    runs = {f"with compensation ({mode})": log,
            f"without ({scenario.logging.baseline_compensator})": baseline}
    fig, axes = plt.subplots(3, 2, figsize=(13, 8.5), layout="constrained")
    (ax_z, ax_tv), (ax_roll, ax_tc), (ax_e, ax_ts) = axes
    t = np.asarray(log["time_s"])
    ax_z.plot(t, np.asarray(log["controller_com_reference_si"])[:, 2], "k--", label="desired")
    for (label, run), (color, ls) in zip(runs.items(), (("C0", "-"), ("C3", "-."))):
        tr, com_z, e_z = com_z_error(station.plant, robot, run)
        X = np.asarray(run["ground_truth_state_si"])
        ax_z.plot(tr, com_z, color=color, ls=ls, label=label)
        ax_roll.plot(tr, 1e3 * base_roll_rad(X), color=color, ls=ls, label=label)
        ax_e.plot(tr, 1e3 * e_z, color=color, ls=ls, label=label)
    ax_z.set_ylabel("CoM z, sole frame [m]")
    ax_z.set_title("(a) CoM height", loc="left")
    legend_above(ax_z, bbox_to_anchor=(0.25, 1.01))
    ax_roll.set_ylabel("base roll [mrad]")
    ax_roll.set_title("(b) base roll (colours as in (a))", loc="left")
    ax_e.set_ylabel("e_z [mm]")
    ax_e.set_title("(c) CoM height error e_z = actual - desired", loc="left")
    ax_e.axhline(0.0, color="k", lw=0.5)
    ax_e.set_xlabel("time [s]")
    compensator_panels(ax_tv, ax_tc, ax_ts, scenario, log, station)
    fig.suptitle(f"{scenario.name}: Fig. 5 ({scenario.controller.state_source} state, "
                 f"friction x{scenario.plant.friction_scale:g})")
    return save_figure(fig, out / "fig5.png")


@paper_figure
def plot_compensator(scenario, log, station, out: Path) -> list[Path]:
    """Fig. 5d-f alone (`compensator_panels`), one above the other: the figure of the
    compensator a run without a baseline run, or a robot's log without ground truth, can draw.
    Writes ``compensator.png`` (and .pdf); returns the files written (PNG first)."""
    fig, (ax_tv, ax_tc, ax_ts) = plt.subplots(3, 1, figsize=(8, 8.5), layout="constrained")
    compensator_panels(ax_tv, ax_tc, ax_ts, scenario, log, station)
    source = "" if has_ground_truth(log) else ", no ground truth"
    fig.suptitle(f"{scenario.name}: compensator {scenario.controller.compensator} "
                 f"({scenario.controller.state_source} state{source})")
    return save_figure(fig, Path(out) / "compensator.png")
