"""The model adaptation's estimates against the simulation truth, over time (``model_adaptation.png``).

Written for a balance run with ``controller.model_adaptation.enabled``: (a) the upper body's mass,
(b) its CoM (base frame, x and y), (c) the torque factors of the left leg's joints, (d) the Coulomb
level theta_c and (e) the viscous slope theta_s of the left leg's joints that slide, (f) the CoM
height error two ways: the true CoM's displacement from where it stood against the squat's (what
the squat asks) and the true CoM against the model's reference (which also holds the model's CoM
error). Dashed: the plant's truth (`metrics.model_truth`: its upper body, true-over-nominal factors, the LuGre
Coulomb torque alpha_0 and viscous sigma_2, with ``plant.friction_change`` after its time).
A log without ground truth (a robot's) gets the estimates alone, and (f) from the controller's
state estimate.
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from afc_drake.analysis.figures import (  # noqa: E402
    has_ground_truth,
    joint_label,
    legend_outside,
    paper_figure,
    save_figure,
    state_rows,
)
from afc_drake.analysis.metrics import model_truth, relative_to_soles, squat_displacement_error  # noqa: E402

#: The log key whose presence means the run adapted its model.
BODY_KEY = "controller_model_upper_body_parameters_si"


def truth_over_time(scenario, station, t) -> dict:
    """`model_truth` at the start and, where ``plant.friction_change`` is set, after it: each
    entry as an array over ``t``."""
    before = model_truth(scenario, station, 0.0)
    change = scenario.plant.friction_change
    after = model_truth(scenario, station, change.time_s) if change is not None else before
    late = (np.asarray(t) >= change.time_s)[:, None] if change is not None else np.zeros((len(t), 1), bool)
    return {key: np.where(late, np.atleast_1d(after[key]), np.atleast_1d(before[key]))
            for key in ("mass_kg", "com_m", "torque_factors", "coulomb_nm", "viscous_nms_per_rad")}


@paper_figure
def plot_model_adaptation(scenario, log, station, out: Path) -> list[Path]:
    """``model_adaptation.png`` (and .pdf) of a run with model adaptation; returns the files."""
    t = np.asarray(log["time_s"])
    body = np.asarray(log[BODY_KEY])
    kappa = np.asarray(log["controller_model_torque_factors_unitless"])
    friction = np.asarray(log["controller_model_friction_parameters_si"])
    truth = truth_over_time(scenario, station, t) if has_ground_truth(log) else None
    robot = station.robot.description
    joints = list(station.joint_names)
    n = len(joints)
    left = [joints.index(j) for j in robot.legs.left]
    moving = [i for i in left if np.mean(np.abs(np.asarray(log["joint_velocity_radps"])[:, i]) > 0.05) > 0.1]

    fig, axes = plt.subplots(6, 1, figsize=(10, 14), sharex=True, layout="constrained")
    axes[0].plot(t, body[:, 0], color="C0", label="estimate")
    if truth is not None:
        axes[0].plot(t, truth["mass_kg"][:, 0], "k--", lw=1, label="truth")
    axes[0].set_ylabel("upper body mass [kg]")
    axes[0].set_title("(a) upper body (floating-base body) mass", loc="left")
    legend_outside(axes[0])
    for a, name in ((0, "x"), (1, "y")):
        axes[1].plot(t, 1e3 * body[:, 1 + a], color=f"C{a}", label=f"{name} estimate")
        if truth is not None:
            axes[1].plot(t, 1e3 * truth["com_m"][:, a], color=f"C{a}", ls="--", lw=1, label=f"{name} truth")
    axes[1].set_ylabel("CoM, base frame [mm]")
    axes[1].set_title("(b) upper body CoM", loc="left")
    legend_outside(axes[1])
    def per_joint(ax, estimate, true_key, indices, offset=0):
        for k, i in enumerate(indices):
            ax.plot(t, estimate[:, offset + i], color=f"C{k}", label=joint_label(joints[i], robot))
            if truth is not None:
                ax.plot(t, truth[true_key][:, i], color=f"C{k}", ls="--", lw=1)

    per_joint(axes[2], kappa, "torque_factors", left)
    axes[2].set_ylabel("torque factor (true / nominal)")
    axes[2].set_title("(c) torque factors, left leg (dashed: truth)", loc="left")
    legend_outside(axes[2])
    per_joint(axes[3], friction, "coulomb_nm", moving)
    per_joint(axes[4], friction, "viscous_nms_per_rad", moving, offset=n)
    axes[3].set_ylabel("theta_c [N m]")
    axes[3].set_title("(d) Coulomb level, sliding joints of the left leg (dashed: plant alpha_0)", loc="left")
    axes[4].set_ylabel("theta_s [N m s/rad]")
    axes[4].set_title("(e) viscous slope (dashed: plant sigma_2)", loc="left")
    if moving:
        legend_outside(axes[3])
        legend_outside(axes[4])
    X, source = state_rows(log)
    com_rel = relative_to_soles(station.plant, robot, X)[1]
    moved = squat_displacement_error(t, com_rel, scenario.controller.reference, 1.0 / scenario.controller.rate_hz)
    axes[5].plot(t, 1e3 * moved[:, 2], color="C0", label="displacement from where it stood")
    axes[5].plot(t, 1e3 * (com_rel[:, 2] - np.asarray(log["controller_com_reference_si"])[:, 2]), color="C1",
                 label="against the model's reference")
    axes[5].axhline(0.0, color="k", lw=0.5)
    axes[5].set_ylabel("CoM z error [mm]")
    axes[5].set_title("(f) CoM height error", loc="left")
    legend_outside(axes[5])
    axes[-1].set_xlabel("time [s]")
    what = "" if source == "truth" else "; no ground truth: (f) from the state estimate"
    fig.suptitle(f"{scenario.name}: model adaptation (estimates as the controller uses them{what})")
    return save_figure(fig, Path(out) / "model_adaptation.png")
