"""The walk seen from above and over time (``walking.png``), for a balance run with
``controller.walking.enabled``.

(a) From above: the planned footprints (the robot's sole rectangles at the planned placements,
dashed), where each sole actually stood after its touch-down (solid), the planned CoM and DCM
paths and the true CoM and DCM (world, m). (b) Per footstep: the distance between the planned
placement and the sole 0.1 s after touch-down (mm; a run without footsteps says so). (c) The CoM tracking error over time (true
CoM minus planned, x/y/z, mm) with the single-support phases shaded, and the times a sole was
released (C3). (d) The compensator's
Coulomb estimates theta_c of the left leg's joints over the walk (N m). A log without ground
truth (a robot's) draws the controller's state estimate in place of the true state (the title
says so).
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from afc_drake.analysis.figures import (  # noqa: E402
    joint_label,
    legend_outside,
    paper_figure,
    save_figure,
    state_rows,
)
from afc_drake.analysis.metrics import plan_omega, swing_ends, true_com_and_velocity  # noqa: E402
from afc_drake.numerics.planar import planar_rotation, yaw_of_rotation  # noqa: E402

#: The log key whose presence means the run walked.
WALKING_KEY = "controller_walking_swing_foot_index_unitless"
RELEASED_KEY = "controller_walking_released_unitless"


def _footprint(ax, rectangle, x, y, yaw, **style):
    """The sole rectangle ``(x_min, x_max, y_min, y_max)`` (sole frame) at ``(x, y, yaw)``."""
    x0, x1, y0, y1 = rectangle
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    world = corners @ planar_rotation(yaw).T + [x, y]
    ax.add_patch(Polygon(world, closed=True, fill=False, **style))


@paper_figure
def plot_walking(scenario, log, station, out: Path) -> list[Path]:
    """``walking.png`` (and .pdf) of a walking run; returns the files written."""
    plant = station.plant
    context = plant.CreateDefaultContext()
    robot = station.robot.description
    soles = [plant.GetFrameByName(name) for name in robot.sole_frames]
    t = np.asarray(log["time_s"])
    X, source = state_rows(log)
    ref = np.asarray(log["controller_com_reference_si"])
    dcm_ref = np.asarray(log["controller_walking_dcm_reference_m"])
    index = np.asarray(log[WALKING_KEY])[:, 0]
    swing = np.asarray(log["controller_walking_swing_foot_reference_si"])
    com, com_velocity = true_com_and_velocity(plant, X)
    dcm = com[:, 0:2] + com_velocity[:, 0:2] / plan_omega(log)[0]

    fig, axes = plt.subplots(4, 1, figsize=(10, 11), layout="constrained",
                             gridspec_kw={"height_ratios": [1.3, 1, 1, 1]})
    top = axes[0]
    placements, errors = [], []
    for k in swing_ends(log):
        foot = int(index[k])
        after = min(np.searchsorted(t, t[k] + 0.1), len(t) - 1)
        plant.SetPositions(context, X[after, :plant.num_positions()])
        pose = soles[foot].CalcPoseInWorld(context)
        R = pose.rotation().matrix()
        actual = pose.translation()
        color = "C0" if foot == 0 else "C3"
        _footprint(top, robot.sole_rectangles_m[foot], swing[k, 0], swing[k, 1], swing[k, 9],
                   edgecolor=color, ls="--", lw=1)
        _footprint(top, robot.sole_rectangles_m[foot], actual[0], actual[1], yaw_of_rotation(R),
                   edgecolor=color, lw=1.5)
        placements.append(foot)
        errors.append(1e3 * np.linalg.norm(actual[:2] - swing[k, 0:2]))
    plant.SetPositions(context, X[0, :plant.num_positions()])
    for foot, sole in enumerate(soles):
        pose = sole.CalcPoseInWorld(context)
        R = pose.rotation().matrix()
        _footprint(top, robot.sole_rectangles_m[foot], *pose.translation()[:2], yaw_of_rotation(R),
                   edgecolor="0.5", lw=1)
    top.plot(ref[:, 0], ref[:, 1], "k--", lw=1, label="CoM plan")
    top.plot(com[:, 0], com[:, 1], "k", lw=1.5, label="CoM")
    top.plot(dcm_ref[:, 0], dcm_ref[:, 1], "C2--", lw=1, label="DCM plan")
    top.plot(dcm[:, 0], dcm[:, 1], "C2", lw=1.2, label="DCM")
    top.plot([], [], "C0", label="left sole (dashed: plan)")
    top.plot([], [], "C3", label="right sole (dashed: plan)")
    top.set_aspect("equal")
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.set_title("(a) from above: footprints, CoM and DCM", loc="left")
    legend_outside(top)

    if errors:
        axes[1].bar(np.arange(1, len(errors) + 1), errors, color=["C0" if f == 0 else "C3" for f in placements])
        axes[1].axhline(10.0, color="k", ls=":", lw=1)
        axes[1].set_xticks(np.arange(1, len(errors) + 1))
    else:  # a push the robot stood without a step
        axes[1].text(0.5, 0.5, "no footstep in this run", ha="center", va="center", transform=axes[1].transAxes)
        axes[1].set_xticks([])
        axes[1].set_yticks([])
    axes[1].set_xlabel("footstep")
    axes[1].set_ylabel("placement error [mm]")
    axes[1].set_title("(b) each sole 0.1 s after touch-down against its plan (dotted: 1 cm)", loc="left")

    err = 1e3 * (com - ref[:, 0:3])
    for a, name in enumerate("xyz"):
        axes[2].plot(t, err[:, a], color=f"C{a}", label=name)
    single = index >= 0
    axes[2].fill_between(t, 0, 1, where=single, color="0.9", transform=axes[2].get_xaxis_transform(),
                         label="single support")
    if RELEASED_KEY in log:  # (C3): a sole released while the plan has it down
        released = np.asarray(log[RELEASED_KEY]).max(axis=1) > 0.5
        if released.any():
            axes[2].fill_between(t, 0, 1, where=released, color="C1", alpha=0.15,
                                 transform=axes[2].get_xaxis_transform(), label="a sole released (C3)")
    axes[2].set_ylabel("CoM - plan [mm]")
    axes[2].set_title("(c) CoM tracking error", loc="left")
    legend_outside(axes[2])

    theta = np.asarray(log["controller_theta_hat_si"])
    joints = list(station.joint_names)
    for k, name in enumerate(robot.legs.left):
        axes[3].plot(t, theta[:, joints.index(name)], color=f"C{k}", label=joint_label(name, robot))
    axes[3].set_ylabel("theta_c [N m]")
    axes[3].set_xlabel("time [s]")
    axes[3].set_title("(d) compensator's Coulomb estimates, left leg", loc="left")
    legend_outside(axes[3])
    axes[2].sharex(axes[3])
    what = "recovery steps" if scenario.controller.recovery_steps.enabled else "walk"
    estimate = "" if source == "truth" else "; no ground truth: the state estimate"
    fig.suptitle(f"{scenario.name}: {what} ({scenario.controller.compensator}, {scenario.controller.state_source}{estimate})")
    return save_figure(fig, Path(out) / "walking.png")
