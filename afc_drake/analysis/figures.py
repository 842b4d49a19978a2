"""What every figure shares: saving, and the plant-check plot every run can draw."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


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
