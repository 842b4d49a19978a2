"""Fig. 5d: the identified torque-velocity map with its fits."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from afc_drake.analysis.figures import paper_figure, save_figure  # noqa: E402


@paper_figure
def plot_torque_velocity_maps(maps: dict, fits, out: Path, truth: dict | None = None) -> list[Path]:
    """One panel per joint: samples (grey), Coulomb + viscous fit (red), static LuGre fit (blue),
    and, in simulation, the plant's true static map (dashed).

    Writes ``torque_velocity_map.png`` (and .pdf); returns the files written (PNG first).
    """
    n = len(fits)
    cols = min(3, n)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 3.0 * rows + 0.4), squeeze=False,
                             layout="constrained")
    for ax, fit in zip(axes.ravel(), fits):
        v, tau = maps[fit.joint]
        ax.plot(v, tau, ".", color="0.6", ms=1.5, label="read back - model")
        grid = np.linspace(v.min(), v.max(), 400)
        ax.plot(grid, fit.coulomb_nm * np.sign(grid) + fit.viscous_nms_per_rad * grid, "r", lw=1.5, label="Coulomb + viscous")
        lugre = np.sign(grid) * (fit.lugre_coulomb_nm + (fit.lugre_stiction_nm - fit.lugre_coulomb_nm)
                                 * np.exp(-np.square(grid / fit.lugre_stribeck_velocity_radps))) + fit.lugre_viscous_nms_per_rad * grid
        ax.plot(grid, lugre, "b", lw=1.0, label="static LuGre")
        if truth and fit.joint in truth:
            ax.plot(grid, truth[fit.joint](grid), "k--", lw=0.8, label="plant (truth)")
        ax.set_title(fit.joint)
        ax.set_xlabel("joint velocity [rad/s]")
        ax.set_ylabel("friction torque [N m]")
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    # One legend for all panels, above the figure's panels (outside every axes).
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside upper center", ncol=len(labels), frameon=False, markerscale=4)
    return save_figure(fig, Path(out) / "torque_velocity_map.png")
