"""``afc-compare``: one scenario run once per friction-compensator mode, side by side.

    afc-compare SCENARIO --modes none,coulomb_viscous,first_order,hosm,oracle
                [--scenario-text YAML ...] [--out DIR] [--no-plots] [--no-progress]

SCENARIO is a YAML file or the name of a shipped scenario (``afc-compare squat --modes none,hosm``).
Each mode is the same scenario with only ``controller.compensator`` changed, run once with
:func:`afc_drake.simulation.run` into ``DIR/<mode>/`` (its own metrics.json, log.npz, plots; the
per-run baseline of ``logging.baseline_compensator`` is switched off: the modes are each
other's baseline). Then ``DIR/comparison.json`` (mode -> metrics), ``DIR/comparison.md`` (a
table of the headline metrics) and overlay plots of the modes made from the mode runs
(``DIR/comparison_*.png`` and ``.pdf``). The last line printed lists the files written.

Ctrl-C stops after the mode being simulated: comparison.json and comparison.md are written for
the modes done (the interrupted one marked), and the exit code is 130.
"""

import argparse
import copy
import json
import sys
from pathlib import Path

import numpy as np

from afc_drake.apps.common import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    _load,
    add_scenario_arguments,
    configure_logging,
    describe_written,
    fail,
    interrupted,
    output_folder,
)
from afc_drake.friction.modes import ADAPTIVE_MODES, COMPENSATOR_MODES, PAPER_MODES
from afc_drake.scenario import Scenario, ScenarioError, robot_description, validate

#: Columns of comparison.md: (metrics key, header, scale of the shown number). Only columns with
#: a value in at least one mode are shown. ``z_rmse_per_period_m`` expands to its first and last.
TABLE_COLUMNS = (
    ("fell", "fell", None),
    ("z_rmse_m", "z RMSE [mm]", 1e3),
    ("z_rmse_first_period_m", "z RMSE 1st period [mm]", 1e3),
    ("z_rmse_last_period_m", "z RMSE last period [mm]", 1e3),
    ("com_z_rmse_m", "CoM z RMSE [mm]", 1e3),
    ("com_z_displacement_rmse_m", "CoM z displacement RMSE [mm]", 1e3),
    ("com_rmse_m", "CoM RMSE [mm]", 1e3),
    ("dcm_rmse_m", "DCM RMSE [mm]", 1e3),
    ("com_rmse_feet_m", "CoM RMSE over the feet [mm]", 1e3),
    ("dcm_rmse_feet_m", "DCM RMSE over the feet [mm]", 1e3),
    ("foot_placement_error_max_m", "placement max [mm]", 1e3),
    ("steps_taken", "steps", None),
    ("torque_total_variation_nm_per_s", "torque TV [N m/s]", 1.0),
    ("wall_time_s", "wall time [s]", 1.0),
)

#: Colour and line style of each mode in the overlay plots (the same mode always looks the same).
MODE_STYLES = {
    "none": {"color": "C0", "ls": "-"},
    "coulomb_viscous": {"color": "C1", "ls": "--"},
    "first_order": {"color": "C2", "ls": "-."},
    "hosm": {"color": "C3", "ls": "-"},
    "oracle": {"color": "C4", "ls": (0, (5, 1.5))},
}
#: Line style of the theta_c curves of each adaptive mode (colour = joint).
THETA_STYLES = {"hosm": "-", "first_order": "--"}


def mode_style(mode: str) -> dict:
    """The overlay style of ``mode``: `MODE_STYLES`'s, or for a mode without one a colour of its
    own (after those of `MODE_STYLES`, by its place in the registry) and a dotted line."""
    if mode in MODE_STYLES:
        return MODE_STYLES[mode]
    return {"color": f"C{(len(MODE_STYLES) + COMPENSATOR_MODES.index(mode)) % 10}", "ls": ":"}

#: Window of the running RMS of the arm's z error in the overlay (s).
RMS_WINDOW_S = 0.1


def parse_modes(text: str) -> list[str]:
    """``"none,hosm"`` -> ``["none", "hosm"]``; raises ValueError naming an unknown mode."""
    modes = [m.strip() for m in text.split(",") if m.strip()]
    if not modes:
        raise ValueError("--modes: give at least one mode")
    unknown = [m for m in modes if m not in COMPENSATOR_MODES]
    if unknown:
        raise ValueError(f"--modes: unknown mode(s) {unknown}; modes are {list(COMPENSATOR_MODES)}")
    if len(set(modes)) != len(modes):
        raise ValueError(f"--modes: a mode is repeated in {modes}")
    return modes


def with_mode(scenario: Scenario, mode: str) -> Scenario:
    """A copy of ``scenario`` with ``controller.compensator = mode`` and no per-run baseline
    (``logging.baseline_compensator = ""``: the other modes are the comparison), validated."""
    variant = copy.deepcopy(scenario)
    variant.controller.compensator = mode
    variant.logging.baseline_compensator = ""
    validate(variant)
    return variant


def table_row_values(metrics: dict) -> dict:
    """The metrics of one mode with the per-period RMSE split into first and last period."""
    values = dict(metrics)
    per_period = metrics.get("z_rmse_per_period_m")
    if per_period:
        values["z_rmse_first_period_m"] = per_period[0]
        values["z_rmse_last_period_m"] = per_period[-1]
    return values


def _row_name(mode: str, metrics: dict) -> str:
    if metrics.get("complete") is False:
        return f"{mode} (interrupted at {metrics.get('sim_time_s', float('nan')):.2f} s)"
    return mode


def comparison_table(results: dict) -> str:
    """A Markdown table: one row per mode, the `TABLE_COLUMNS` present in any mode. Booleans
    read ``yes``/``no``; a mode whose run was interrupted is marked in its row name."""
    rows = {mode: table_row_values(m) for mode, m in results.items()}
    columns = [c for c in TABLE_COLUMNS if any(r.get(c[0]) is not None for r in rows.values())]

    def cell(value, scale):
        if value is None:
            return "-"
        if isinstance(value, bool):
            return "yes" if value else "no"
        if scale is None:
            return str(value)
        return f"{value * scale:.4g}"

    lines = ["| mode | " + " | ".join(c[1] for c in columns) + " |"]
    lines.append("|---|" + "---:|" * len(columns))
    for mode, r in rows.items():
        lines.append(f"| {_row_name(mode, r)} | "
                     + " | ".join(cell(r.get(key), scale) for key, _, scale in columns) + " |")
    return "\n".join(lines) + "\n"


def kinematic_plant(scenario: Scenario):
    """A continuous MultibodyPlant of the scenario's robot (the same joints and ``[q; v]``
    order as the station's) for forward kinematics of logged states. Returns (plant, joint
    names, floating: the robot has a free base)."""
    from pydrake.multibody.plant import MultibodyPlant  # noqa: PLC0415

    from afc_drake.robot import models  # noqa: PLC0415

    plant = MultibodyPlant(0.0)
    info = models.add_robot(plant, robot_description(scenario), hung=scenario.plant.hung)
    plant.Finalize()
    return plant, info.joint_names, info.floating


def running_rms(t, x, window_s: float) -> np.ndarray:
    """RMS of ``x`` over the trailing ``window_s`` at each sample of ``t`` (uniform sampling)."""
    t, x = np.asarray(t), np.asarray(x, float)
    if len(t) < 2:
        return np.abs(x)
    k = max(1, int(round(window_s / float(np.median(np.diff(t))))))
    c = np.concatenate([[0.0], np.cumsum(np.square(x))])
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(idx - k, 0)
    return np.sqrt((c[idx] - c[lo]) / (idx - lo))


def plot_overlays(scenario: Scenario, logs: dict, out: Path) -> list[Path]:
    """Overlay plots of the modes, from their own runs; returns the files written (PNG and PDF
    of each, `figures.save_figure`).

    Arm (``controller_ee_position_desired_m`` logged), ``comparison_z_error``: the true
    end-effector z error of every mode (forward kinematics of ``ground_truth_state_si``, as the
    z RMSE of the table), signed and as a running RMS on a log scale (the modes differ by
    orders of magnitude), and the adapted ``theta_c`` of the adaptive modes.
    Humanoid, ``comparison_com_error``: the CoM z error (true CoM relative to the soles minus
    ``controller_com_reference_si``, as in Fig. 5c) of every mode. Every run,
    ``comparison_torque``: the norm of the commanded torque.
    """
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    from afc_drake.analysis import figures  # noqa: PLC0415

    out = Path(out)
    written = []
    if not logs:
        return written
    plant, joint_names, floating = kinematic_plant(scenario)
    with figures.paper_style():
        arm = {m: log for m, log in logs.items() if "controller_ee_position_desired_m" in log}
        if arm:
            from afc_drake.analysis.metrics import true_end_effector_positions  # noqa: PLC0415

            adaptive = {m: log for m, log in arm.items() if m in ADAPTIVE_MODES and "controller_theta_hat_si" in log}
            rows = 3 if adaptive else 2  # no theta_c panel without an adaptive mode
            fig, axes = plt.subplots(rows, 1, figsize=(8, 2.5 * rows), sharex=True, layout="constrained")
            for mode, log in arm.items():
                t = np.asarray(log["time_s"])
                err = (true_end_effector_positions(plant, robot_description(scenario), log)[:, 2]
                       - np.asarray(log["controller_ee_position_desired_m"])[:, 2])
                axes[0].plot(t, 1e3 * err, lw=0.8, label=mode, **mode_style(mode))
                axes[1].plot(t, 1e3 * running_rms(t, err, RMS_WINDOW_S), lw=1.0, label=mode, **mode_style(mode))
            axes[0].set_ylabel("z - z_d [mm]")
            axes[0].axhline(0.0, color="k", lw=0.5)
            figures.legend_outside(axes[0], title="mode")
            axes[1].set_yscale("log")
            axes[1].set_ylabel(f"|z - z_d|, RMS over\n{RMS_WINDOW_S:g} s [mm] (log)")
            if adaptive:
                for mode, log in adaptive.items():
                    theta = np.asarray(log["controller_theta_hat_si"])
                    names = list(joint_names)[: theta.shape[1] // 2]
                    for i, name in enumerate(names):
                        axes[2].plot(log["time_s"], theta[:, i], color=f"C{i}", ls=THETA_STYLES.get(mode, ":"),
                                     lw=0.9, label=f"{mode}: {name}")
                axes[2].set_ylabel("theta_c [N m]")
                figures.legend_outside(axes[2], title="theta_c")
            axes[-1].set_xlabel("time [s]")
            fig.suptitle(f"{scenario.name}: compensator modes (true end-effector z)")
            written += figures.save_figure(fig, out / "comparison_z_error.png")

        humanoid = {m: log for m, log in logs.items()
                    if floating and "controller_com_reference_si" in log and "ground_truth_state_si" in log}
        if humanoid:
            from afc_drake.analysis.balance_plots import com_z_error  # noqa: PLC0415

            fig, ax = plt.subplots(figsize=(8, 3.2), layout="constrained")
            for mode, log in humanoid.items():
                t, _, e_z = com_z_error(plant, robot_description(scenario), log)
                ax.plot(t, 1e3 * e_z, lw=0.9, label=mode, **mode_style(mode))
            ax.axhline(0.0, color="k", lw=0.5)
            ax.set_ylabel("CoM z error e_z [mm]")
            ax.set_xlabel("time [s]")
            ax.set_title(f"{scenario.name}: CoM height error (truth, sole frame) per mode", loc="left")
            figures.legend_outside(ax, title="mode")
            written += figures.save_figure(fig, out / "comparison_com_error.png")

        fig, ax = plt.subplots(figsize=(8, 3.2), layout="constrained")
        for mode, log in logs.items():
            ax.plot(log["time_s"], np.linalg.norm(np.asarray(log["commanded_torque_nm"]), axis=1), lw=0.7,
                    label=mode, **mode_style(mode))
        ax.set_ylabel("|tau command| [N m]")
        ax.set_xlabel("time [s]")
        ax.set_title(f"{scenario.name}: norm of the commanded joint torque per mode", loc="left")
        figures.legend_outside(ax, title="mode")
        written += figures.save_figure(fig, out / "comparison_torque.png")
    return written


def compare(scenario: Scenario, modes, out_dir, *, progress: bool = True, plots: bool = True,
            written: list | None = None) -> dict:
    """Runs ``scenario`` once per mode into ``out_dir/<mode>`` (no per-run baseline); writes
    comparison.json, comparison.md and (``plots``) the overlay plots made from those runs.

    Returns mode -> metrics (the content of comparison.json). If a run comes back interrupted
    (``"complete": False``, Ctrl-C) or Ctrl-C arrives outside its simulation loop, no further mode
    is run and no overlay is drawn; the comparison covers the modes done, the interrupted one
    marked (its metrics hold what was simulated; one interrupted before it had any is left out).
    Check ``any(m.get("complete") is False ...)`` or ``len(result) < len(modes)``.
    ``written``, if given, gets the path of every file written.
    """
    from afc_drake.simulation import run  # noqa: PLC0415

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = written if written is not None else []
    results = {}
    for mode in modes:
        variant = with_mode(scenario, mode)
        variant.name = f"{scenario.name}_{mode}"
        try:
            metrics = run(variant, out / mode, progress=progress, plots=plots, written=files)
        except KeyboardInterrupt:
            break
        results[mode] = metrics
        if metrics.get("complete") is False:
            break
    complete = len(results) == len(modes) and all(m.get("complete") is not False for m in results.values())
    (out / "comparison.json").write_text(json.dumps(results, indent=2) + "\n")
    files.append(out / "comparison.json")
    table = comparison_table(results)
    note = ""
    if not complete:
        stopped = [m for m, r in results.items() if r.get("complete") is False]
        not_run = list(modes)[len(results):]  # the modes run are the first len(results)
        note = ("\nInterrupted (Ctrl-C)"
                + (f" in mode {stopped[0]} at {results[stopped[0]].get('sim_time_s', float('nan')):.2f} s"
                   if stopped else "")
                + (f"; not run: {', '.join(not_run)}" if not_run else "") + ".\n")
    (out / "comparison.md").write_text(f"# {scenario.name}: compensator modes\n\n{table}{note}")
    files.append(out / "comparison.md")
    if plots and complete:
        logs = {}
        for mode in results:
            with np.load(out / mode / "log.npz") as data:
                logs[mode] = {k: data[k] for k in data.files}
        files.extend(plot_overlays(scenario, logs, out))
    return results


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="afc-compare",
        description="Run one scenario once per compensator mode and compare (comparison.json, "
                    "comparison.md, overlay plots).")
    add_scenario_arguments(parser)
    parser.add_argument("--modes", default=",".join(PAPER_MODES),
                        help="comma-separated compensator modes, of: " + ", ".join(COMPENSATOR_MODES)
                        + " (default: the paper's, " + ",".join(PAPER_MODES) + ")")
    parser.add_argument("--out", default=None, help="output folder (default: runs/<scenario name>_comparison)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--no-plots", action="store_true", help="metrics and tables only")
    return parser


def main(argv=None) -> int:
    """afc-compare SCENARIO --modes none,coulomb_viscous,first_order,hosm,oracle [--scenario-text YAML ...] [--out DIR]"""
    try:
        return _main(argv)
    except KeyboardInterrupt:  # before the first run or while writing the comparison
        return interrupted("afc-compare")


def _main(argv) -> int:
    args = build_parser().parse_args(argv)
    configure_logging()
    try:
        modes = parse_modes(args.modes)
    except ValueError as e:
        fail(str(e))
    scenario = _load(args)
    try:
        for mode in modes:
            with_mode(scenario, mode)
    except ScenarioError as e:
        fail(str(e))
    out = output_folder(args.out or Path("runs") / f"{scenario.name}_comparison")
    written = []
    results = compare(scenario, modes, out, progress=not args.no_progress, plots=not args.no_plots,
                      written=written)
    print((out / "comparison.md").read_text())
    print(describe_written(out, written), file=sys.stderr)
    stopped = [m for m, r in results.items() if r.get("complete") is False]
    if stopped or len(results) < len(modes):
        where = (f"in mode {stopped[0]} at t = {results[stopped[0]].get('sim_time_s', float('nan')):.2f} s"
                 if stopped else f"before mode {modes[len(results)]}")
        print(f"afc-compare: interrupted {where}; comparison.json and comparison.md cover the "
              f"{len(results)} of {len(modes)} modes run", file=sys.stderr)
        return EXIT_INTERRUPTED
    failed = [m for m, r in results.items() if r.get("error")]
    if failed:  # as afc-simulate: a simulation that stopped on an error fails the program
        print(f"afc-compare: the simulation of mode(s) {', '.join(failed)} stopped on an error "
              f"({results[failed[0]]['error']}); see comparison.md", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
