"""What every figure shares: the paper style, saving, and the plant-check plot every run can draw.

Every figure of the package is written by :func:`save_figure`: a PNG at `PNG_DPI` and a vector
copy (PDF) beside it. The plotting functions draw inside :func:`paper_style` (fonts of at least
`MIN_FONT_PT`), and their legends sit outside the axes (:func:`legend_outside`,
:func:`legend_above`), never over the data.
"""

import functools
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from afc_drake.numerics.constants import GRAVITY_MPS2
from afc_drake.robot.description import RobotDescription  # noqa: E402

#: Resolution of the PNG copy of every figure (dots per inch).
PNG_DPI = 200
#: The vector copy written beside every PNG.
VECTOR_SUFFIX = ".pdf"
#: No text of a figure is smaller than this (points).
MIN_FONT_PT = 8.0

#: Matplotlib settings of the figures: sizes for a paper (>= 8 pt), fonts embedded as TrueType
#: in the PDF (editable text).
PAPER_STYLE = {
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "legend.fontsize": 8,
    "legend.title_fontsize": 8,
    "figure.titlesize": 10,
    "legend.framealpha": 0.9,
    "lines.linewidth": 1.0,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "pdf.fonttype": 42,
    "ps.fonttype": 42,
}


#: Shown in a panel of the adaptive gains when the run's compensator does not adapt them.
NO_ADAPTATION = "no adaptation in this mode ({mode}):\ntheta_hat is not adapted"


def paper_style():
    """A context in which figures get the `PAPER_STYLE` (fonts >= `MIN_FONT_PT`)."""
    return plt.rc_context(PAPER_STYLE)


def paper_figure(function):
    """Decorator: ``function`` draws (and saves) its figures inside :func:`paper_style`."""

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        with paper_style():
            return function(*args, **kwargs)

    return wrapper


def save_figure(fig, path_png) -> list[Path]:
    """Writes ``fig`` as a PNG at `PNG_DPI` (``path_png``, suffix forced to .png) and as a PDF
    beside it, closes it, and returns the two paths written (PNG first).

    A figure without a layout engine gets ``tight_layout``; the bounding box is tight, so
    legends placed outside the axes are kept whole.
    """
    png = Path(path_png).with_suffix(".png")
    vector = png.with_suffix(VECTOR_SUFFIX)
    if fig.get_layout_engine() is None:
        fig.tight_layout()
    try:
        fig.savefig(png, dpi=PNG_DPI, bbox_inches="tight", pad_inches=0.05)
        fig.savefig(vector, bbox_inches="tight", pad_inches=0.05)
    finally:
        plt.close(fig)
    return [png, vector]


def legend_outside(ax, handles=None, labels=None, **kwargs):
    """A legend to the right of ``ax``, outside it (top aligned). Returns the legend."""
    args = () if handles is None else (handles, labels) if labels is not None else (handles,)
    kwargs.setdefault("loc", "upper left")
    kwargs.setdefault("bbox_to_anchor", (1.01, 1.0))
    kwargs.setdefault("borderaxespad", 0.0)
    return ax.legend(*args, **kwargs)


def legend_above(ax, handles=None, labels=None, **kwargs):
    """A legend in one row above ``ax``, outside it. Returns the legend."""
    args = () if handles is None else (handles, labels) if labels is not None else (handles,)
    n = len(labels if labels is not None else handles if handles is not None else ax.get_legend_handles_labels()[1])
    kwargs.setdefault("loc", "lower left")
    kwargs.setdefault("bbox_to_anchor", (0.0, 1.01))
    kwargs.setdefault("borderaxespad", 0.0)
    kwargs.setdefault("ncol", max(1, n))
    kwargs.setdefault("frameon", False)
    return ax.legend(*args, **kwargs)


def wrap(text: str, width: int = 38) -> str:
    """``text`` wrapped to lines of ``width`` characters (paragraphs split at newlines)."""
    return "\n".join(textwrap.fill(p, width) for p in text.split("\n"))


def no_adaptation_panel(ax, mode: str) -> None:
    """Marks ``ax`` as a theta_hat panel with nothing to show (a non-adaptive ``mode``)."""
    ax.text(0.5, 0.5, NO_ADAPTATION.format(mode=mode), transform=ax.transAxes, ha="center",
            va="center", fontsize=9, color="0.3")
    # tick_params, not set_xticks: the ticks of axes sharing x with this one stay.
    ax.tick_params(left=False, bottom=False, labelleft=False, labelbottom=False)
    ax.grid(False)


def joint_label(name: str, robot: RobotDescription | None = None) -> str:
    """A leg joint of ``robot`` with its role: ``<name> (hip pitch)``; other names unchanged."""
    role = robot.joint_role(name) if robot is not None else None
    return f"{name} ({role})" if role else name


def joint_styles(names, robot: RobotDescription | None = None) -> list[dict]:
    """A distinct colour and line style per joint, as ``plot`` keyword arguments.

    Leg joints of ``robot``: colour by role (the same joint of both legs shares a colour), solid
    for the left leg, dashed for the right. Other joints: a colour each, solid.
    """
    styles = []
    others = 0
    legs = {side: list(getattr(robot.legs, side)) for side in ("left", "right")} if robot is not None and robot.floating else {}
    for name in names:
        side = next((s for s, joints in legs.items() if name in joints), None)
        if side is not None:
            k = legs[side].index(name)
            styles.append({"color": f"C{k % 10}", "ls": "-" if side == "left" else "--"})
        else:
            styles.append({"color": f"C{others % 10}", "ls": ("-", "--", ":", "-.")[(others // 10) % 4]})
            others += 1
    return styles


#: The log key whose presence means the run has ground truth (a simulation; not a robot's log).
TRUTH_KEY = "ground_truth_state_si"


def has_ground_truth(log) -> bool:
    """The log holds the simulation's truth (`TRUTH_KEY`); a robot's log (the LCM controller's)
    does not, and its figures draw the controller's estimates instead."""
    return TRUTH_KEY in log


def state_rows(log) -> tuple[np.ndarray, str]:
    """The ``[q; v]`` rows a figure draws and what they are: the truth where the log has it
    (``"truth"``, a simulation), else the controller's estimate ``controller_state_estimate_si``
    (``"estimate"``, a robot's log)."""
    if has_ground_truth(log):
        return np.asarray(log[TRUTH_KEY]), "truth"
    return np.asarray(log["controller_state_estimate_si"]), "estimate"


@paper_figure
def plot_plant_check(log, station, out: Path) -> list[Path]:
    """Joint angles, commanded and friction torques; for the humanoid also the sole forces.

    Without ground truth (a robot's log) the friction torque panel is left out and the sole
    panel shows the controller's desired normal forces ``F^d`` where the log has them.
    Writes ``plant_check.png`` (and .pdf); returns the files written.
    """
    t = np.asarray(log["time_s"])
    names = list(station.joint_names)
    robot = station.robot.description
    styles = joint_styles(names, robot)
    panels = [("joint_position_rad", "joint angle [rad]"), ("commanded_torque_nm", "command [N m]"),
              ("ground_truth_friction_torque_nm", "LuGre torque [N m]")]
    panels = [(key, label) for key, label in panels if key in log]
    soles = ("sole_contact_forces_n", "") if "sole_contact_forces_n" in log else (
        ("controller_desired_wrenches_si", "desired F^d, ") if "controller_desired_wrenches_si" in log else None)
    rows = len(panels) + (1 if station.robot.floating and soles else 0)
    fig, axes = plt.subplots(rows, 1, figsize=(8, 2.2 * rows), sharex=True, layout="constrained", squeeze=False)
    axes = axes[:, 0]
    for ax, (key, label) in zip(axes, panels):
        data = np.asarray(log[key])
        for i, style in enumerate(styles):
            ax.plot(t, data[:, i], lw=0.9, **style)
        ax.set_ylabel(label)
    handles = axes[0].get_lines()
    legend_outside(axes[0], handles, [joint_label(n, robot) for n in names], title="joints",
                   handlelength=2.5)
    if station.robot.floating and soles:
        key, what = soles
        f = np.asarray(log[key])
        z = (2, 5) if key == "sole_contact_forces_n" else (2, 8)  # fz of each sole
        ax = axes[len(panels)]
        ax.plot(t, f[:, z[0]], color="C0", label=f"{what}left sole")
        ax.plot(t, f[:, z[1]], color="C1", ls="--", label=f"{what}right sole")
        ax.plot(t, f[:, z[0]] + f[:, z[1]], "k:", label="sum")
        ax.axhline(station.plant.CalcTotalMass(station.plant.CreateDefaultContext()) * GRAVITY_MPS2,
                   color="r", lw=0.8, label="m g")
        ax.set_ylabel("normal force [N]")
        legend_outside(ax)
    axes[-1].set_xlabel("time [s]")
    return save_figure(fig, Path(out) / "plant_check.png")
