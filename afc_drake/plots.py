"""Plots of a run (PNG), paper style where the paper has a figure for it."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from afc_drake.balance_plots import plot_balance  # noqa: E402


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_plant_check(log, station, out: Path) -> None:
    """Joint angles, commanded and friction torques; for the humanoid also height and sole forces."""
    t = np.asarray(log["time_s"])
    names = station.joint_names
    rows = 4 if station.robot.floating else 3
    fig, axes = plt.subplots(rows, 1, figsize=(9, 2.4 * rows), sharex=True)
    axes[0].plot(t, log["joint_position_rad"])
    axes[0].set_ylabel("joint angle [rad]")
    axes[1].plot(t, log["commanded_torque_nm"])
    axes[1].set_ylabel("command [N m]")
    axes[2].plot(t, log["ground_truth_friction_torque_nm"])
    axes[2].set_ylabel("LuGre torque [N m]")
    if station.robot.floating:
        f = np.asarray(log["sole_contact_forces_n"])
        axes[3].plot(t, f[:, 2], label="left sole")
        axes[3].plot(t, f[:, 5], label="right sole")
        axes[3].plot(t, f[:, 2] + f[:, 5], "k--", label="sum")
        axes[3].axhline(station.plant.CalcTotalMass(station.plant.CreateDefaultContext()) * 9.81, color="r", lw=0.8, label="m g")
        axes[3].set_ylabel("normal force [N]")
        axes[3].legend(loc="lower right", fontsize=8)
    axes[0].legend(names, fontsize=6, ncol=4, loc="upper right")
    axes[-1].set_xlabel("time [s]")
    _save(fig, out / "plant_check.png")


def plot_arm_task(scenario, log, station, out: Path) -> None:
    """Fig. 4: end-effector z desired vs actual, and the adapted theta_c, theta_s per joint.

    Writes ``arm_task.png`` (and the plant-check plot of the joints).
    """
    t = np.asarray(log["time_s"])
    z = np.asarray(log["controller_ee_position_m"])[:, 2]
    z_d = np.asarray(log["controller_ee_position_desired_m"])[:, 2]
    theta = np.asarray(log["controller_theta_hat"])
    n = len(station.joint_names)
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    axes[0].plot(t, z_d, "k--", lw=1.0, label="desired")
    axes[0].plot(t, z, lw=1.0, label="actual")
    axes[0].set_ylabel("end effector z [m]")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].set_title(f"{scenario.name}: compensator {scenario.controller.compensator}")
    axes[1].plot(t, 1e3 * (z - z_d), lw=0.8)
    axes[1].set_ylabel("z - z_d [mm]")
    for i, name in enumerate(station.joint_names):
        axes[2].plot(t, theta[:, i], lw=1.0, label=name)
        axes[3].plot(t, theta[:, n + i], lw=1.0, label=name)
    axes[2].set_ylabel("theta_c [N m]")
    axes[3].set_ylabel("theta_s [N m s/rad]")
    axes[2].legend(loc="lower right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    _save(fig, out / "arm_task.png")
    plot_plant_check(log, station, out)


#: controller.kind -> plotting function(scenario, log, station, out); kinds without one get
#: the plant-check plot.
PLOTTERS = {"arm_task_space": plot_arm_task}

PLOTTERS["balance"] = plot_balance


def plot_run(scenario, log, station, out, *, baseline=None) -> None:
    """The plots of ``controller.kind``; with a ``baseline`` run (``logging.baseline_compensator``)
    a balance run also gets the six panels of Fig. 5 (``fig5.png``)."""
    out = Path(out)
    PLOTTERS.get(scenario.controller.kind, lambda s, l, st, o: plot_plant_check(l, st, o))(
        scenario, log, station, out
    )
    if baseline is not None and scenario.controller.kind == "balance":
        from afc_drake.balance_plots import plot_fig5  # noqa: PLC0415

        plot_fig5(scenario, log, station, out, baseline)
