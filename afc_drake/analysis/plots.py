"""Plots of a run (PNG), paper style where the paper has a figure for it."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from afc_drake.analysis.balance_plots import plot_balance, plot_fig5  # noqa: E402
from afc_drake.analysis.figures import _save, plot_plant_check  # noqa: E402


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
        plot_fig5(scenario, log, station, out, baseline)
