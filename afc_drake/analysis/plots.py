"""Plots of a run (PNG and PDF, `figures.save_figure`), paper style where the paper has a figure for it.

Every plot draws from a simulation's log and from a robot's (the LCM controller's, which has no
``ground_truth_*`` signal): without ground truth the truth curves are left out and the
controller's estimates drawn instead (`figures.has_ground_truth`). :func:`robot_model` is the
``station`` argument of the plots for a log that comes with no simulated station.
"""

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from pydrake.multibody.plant import MultibodyPlant  # noqa: E402

from afc_drake.analysis.balance_plots import plot_balance, plot_compensator, plot_fig5  # noqa: E402
from afc_drake.analysis.figures import (  # noqa: E402
    has_ground_truth,
    joint_styles,
    legend_outside,
    paper_figure,
    plot_plant_check,
    save_figure,
)
from afc_drake.analysis.model_plots import BODY_KEY, plot_model_adaptation  # noqa: E402
from afc_drake.analysis.walking_plots import WALKING_KEY, plot_walking  # noqa: E402
from afc_drake.friction.modes import ADAPTIVE_MODES  # noqa: E402
from afc_drake.robot import models  # noqa: E402


@dataclass
class RobotModel:
    """What the plots and the log layout read of a station (``plant``, ``robot``,
    ``joint_names``), from the robot's model alone: for a log without a simulated station."""

    plant: object
    robot: models.RobotInfo
    joint_names: tuple


def robot_model(robot) -> RobotModel:
    """The :class:`RobotModel` of ``robot`` (a description or its name): its model file in a
    plant of its own, nominal masses (no ground, no friction)."""
    plant = MultibodyPlant(0.0)
    info = models.add_robot(plant, robot)
    plant.Finalize()
    return RobotModel(plant, info, info.joint_names)


@paper_figure
def plot_arm_task(scenario, log, station, out: Path) -> list[Path]:
    """Fig. 4: end-effector z desired vs actual, and the adapted theta_c, theta_s per joint
    (left out for a non-adaptive compensator; the title says so).

    Writes ``arm_task.png`` (.pdf) and the plant-check plot of the joints; returns the files.
    """
    t = np.asarray(log["time_s"])
    z = np.asarray(log["controller_ee_position_m"])[:, 2]
    z_d = np.asarray(log["controller_ee_position_desired_m"])[:, 2]
    mode = scenario.controller.compensator
    names = list(station.joint_names)
    n = len(names)
    adaptive = mode in ADAPTIVE_MODES and "controller_theta_hat_si" in log
    rows = 4 if adaptive else 2
    fig, axes = plt.subplots(rows, 1, figsize=(8, 2.0 * rows), sharex=True, layout="constrained")
    axes[0].plot(t, z_d, "k--", label="desired")
    axes[0].plot(t, z, color="C0", label="actual (encoders)")
    axes[0].set_ylabel("end effector z [m]")
    legend_outside(axes[0])
    axes[1].plot(t, 1e3 * (z - z_d), color="C0")
    axes[1].set_ylabel("z - z_d [mm]")
    if adaptive:
        fig.suptitle(f"{scenario.name}: compensator {mode}")
        theta = np.asarray(log["controller_theta_hat_si"])
        for i, (name, style) in enumerate(zip(names, joint_styles(names, station.robot.description))):
            axes[2].plot(t, theta[:, i], label=name, **style)
            axes[3].plot(t, theta[:, n + i], label=name, **style)
        axes[2].set_ylabel("theta_c [N m]")
        axes[3].set_ylabel("theta_s [N m s/rad]")
        legend_outside(axes[2], title="joints")
    else:
        fig.suptitle(f"{scenario.name}: compensator {mode} (no adaptation in this mode: no theta_hat panels)")
    axes[-1].set_xlabel("time [s]")
    written = save_figure(fig, Path(out) / "arm_task.png")
    return written + plot_plant_check(log, station, out)


#: controller.kind -> plotting function(scenario, log, station, out) returning the files it
#: wrote; kinds without one get the plant-check plot.
PLOTTERS = {"arm_task_space": plot_arm_task}

PLOTTERS["balance"] = plot_balance


def plot_run(scenario, log, station, out, *, baseline=None) -> list[Path]:
    """The plots of ``controller.kind``; with a ``baseline`` run (``logging.baseline_compensator``)
    a balance run also gets the six panels of Fig. 5 (``fig5.png``); a run with model adaptation
    ``model_adaptation.png``, a walk ``walking.png``. A balance log without ground truth (a
    robot's) also gets Fig. 5d-f alone (``compensator.png``). Returns the files written
    (each figure as PNG and PDF)."""
    out = Path(out)
    plotter = PLOTTERS.get(scenario.controller.kind)
    written = list(plotter(scenario, log, station, out) if plotter else plot_plant_check(log, station, out))
    if scenario.controller.kind == "balance" and not has_ground_truth(log):
        written += plot_compensator(scenario, log, station, out)
    if BODY_KEY in log:
        written += plot_model_adaptation(scenario, log, station, out)
    if WALKING_KEY in log:
        written += plot_walking(scenario, log, station, out)
    if baseline is not None and scenario.controller.kind == "balance":
        written += plot_fig5(scenario, log, station, out, baseline)
    return written
