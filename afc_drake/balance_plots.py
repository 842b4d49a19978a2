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

from afc_drake.metrics import relative_to_soles  # noqa: E402


def base_roll_rad(X) -> np.ndarray:
    """Roll angle (rad) of the base orientation in each ``[q; v]`` row (quaternion first)."""
    X = np.asarray(X)
    return np.array(
        [RollPitchYaw(Quaternion(x[:4] / np.linalg.norm(x[:4]))).roll_angle() for x in X]
    )


def plot_balance(scenario, log, station, out: Path) -> None:
    """Fig. 5a/b/c of the run in ``log``; writes ``out/balance.png`` and the plant-check plot."""
    from afc_drake.plots import _save, plot_plant_check  # noqa: PLC0415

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
