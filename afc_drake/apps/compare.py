"""``afc-compare``: one scenario run once per friction-compensator mode, side by side.

    afc-compare SCENARIO.yaml --modes none,coulomb_viscous,first_order,hosm,oracle
                [--scenario-text YAML] [--out DIR]

Each mode is the same scenario with only ``controller.compensator`` changed, run with
:func:`afc_drake.simulation.run` into ``DIR/<mode>/`` (its own metrics.json, log.npz, plots).
Then ``DIR/comparison.json`` (mode -> metrics), ``DIR/comparison.md`` (a table of the headline
metrics) and overlay plots of the modes (``DIR/comparison_*.png``).
"""

import argparse
import copy
import json
import sys
from pathlib import Path

import numpy as np

from afc_drake.control.compensator import COMPENSATOR_MODES
from afc_drake.scenario import Scenario, ScenarioError, load_scenario, validate

#: Columns of comparison.md: (metrics key, header, scale of the shown number). Only columns with
#: a value in at least one mode are shown. ``z_rmse_per_period_m`` expands to its first and last.
TABLE_COLUMNS = (
    ("fell", "fell", None),
    ("z_rmse_m", "z RMSE [mm]", 1e3),
    ("z_rmse_first_period_m", "z RMSE 1st period [mm]", 1e3),
    ("z_rmse_last_period_m", "z RMSE last period [mm]", 1e3),
    ("com_z_rmse_m", "CoM z RMSE [mm]", 1e3),
    ("com_rmse_m", "CoM RMSE [mm]", 1e3),
    ("torque_total_variation_nm_per_s", "torque TV [N m/s]", 1.0),
    ("wall_time_s", "wall time [s]", 1.0),
)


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
    """A copy of ``scenario`` with ``controller.compensator = mode`` (validated)."""
    variant = copy.deepcopy(scenario)
    variant.controller.compensator = mode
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


def comparison_table(results: dict) -> str:
    """A Markdown table: one row per mode, the `TABLE_COLUMNS` present in any mode."""
    rows = {mode: table_row_values(m) for mode, m in results.items()}
    columns = [c for c in TABLE_COLUMNS if any(r.get(c[0]) is not None for r in rows.values())]

    def cell(value, scale):
        if value is None:
            return "-"
        if isinstance(value, bool) or scale is None:
            return str(value)
        return f"{value * scale:.4g}"

    lines = ["| mode | " + " | ".join(c[1] for c in columns) + " |"]
    lines.append("|---|" + "---:|" * len(columns))
    for mode, r in rows.items():
        lines.append(f"| {mode} | " + " | ".join(cell(r.get(key), scale) for key, _, scale in columns) + " |")
    return "\n".join(lines) + "\n"


def plot_overlays(scenario: Scenario, logs: dict, out: Path) -> list[Path]:
    """Overlay plots of the modes; returns the files written.

    Arm (``controller_ee_position_m`` logged): z tracking error of every mode and the adapted
    ``theta_c`` of the adaptive modes. Every run: the norm of the commanded torque.
    """
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    written = []
    arm = {m: log for m, log in logs.items() if "controller_ee_position_m" in log}
    if arm:
        fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
        for mode, log in arm.items():
            t = np.asarray(log["time_s"])
            err = np.asarray(log["controller_ee_position_m"])[:, 2] - np.asarray(log["controller_ee_position_desired_m"])[:, 2]
            axes[0].plot(t, 1e3 * err, lw=0.8, label=mode)
            if "controller_theta_hat" in log and mode in ("first_order", "hosm"):
                theta = np.asarray(log["controller_theta_hat"])
                n = theta.shape[1] // 2
                for i in range(n):
                    axes[1].plot(t, theta[:, i], lw=0.8, label=f"{mode} theta_c joint {i + 1}")
        axes[0].set_ylabel("z - z_d [mm]")
        axes[0].legend(fontsize=8, ncol=len(arm))
        axes[1].set_ylabel("theta_c [N m]")
        axes[1].legend(fontsize=7, ncol=2)
        axes[1].set_xlabel("time [s]")
        fig.suptitle(f"{scenario.name}: compensator modes")
        fig.tight_layout()
        path = out / "comparison_z_error.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(path)

    fig, ax = plt.subplots(figsize=(9, 3))
    for mode, log in logs.items():
        ax.plot(log["time_s"], np.linalg.norm(np.asarray(log["commanded_torque_nm"]), axis=1), lw=0.6, label=mode)
    ax.set_ylabel("|tau command| [N m]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize=8, ncol=len(logs))
    fig.tight_layout()
    path = out / "comparison_torque.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    written.append(path)
    return written


def compare(scenario: Scenario, modes, out_dir, *, progress: bool = True, plots: bool = True) -> dict:
    """Runs ``scenario`` once per mode into ``out_dir/<mode>``; writes the comparison files.

    Returns mode -> metrics (the content of comparison.json).
    """
    from afc_drake.simulation import run  # noqa: PLC0415

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results, logs = {}, {}
    for mode in modes:
        variant = with_mode(scenario, mode)
        variant.name = f"{scenario.name}_{mode}"
        results[mode] = run(variant, out / mode, progress=progress, plots=plots)
        if plots:
            with np.load(out / mode / "log.npz") as data:
                logs[mode] = {k: data[k] for k in data.files}
    (out / "comparison.json").write_text(json.dumps(results, indent=2) + "\n")
    table = comparison_table(results)
    (out / "comparison.md").write_text(f"# {scenario.name}: compensator modes\n\n{table}")
    if plots:
        plot_overlays(scenario, logs, out)
    return results


def main(argv=None) -> int:
    """afc-compare SCENARIO.yaml --modes none,coulomb_viscous,first_order,hosm,oracle [--scenario-text YAML] [--out DIR]"""
    parser = argparse.ArgumentParser(description="Run one scenario once per compensator mode and compare.")
    parser.add_argument("scenario", help="scenario YAML file (diagrams/*.yaml)")
    parser.add_argument("--modes", default=",".join(COMPENSATOR_MODES), help="comma-separated compensator modes")
    parser.add_argument("--scenario-text", default="", help="YAML merged over the file, e.g. 'duration: 2.0'")
    parser.add_argument("--out", default=None, help="output folder (default: runs/<scenario name>_comparison)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--no-plots", action="store_true", help="metrics and tables only")
    args = parser.parse_args(argv)
    from afc_drake.apps.common import configure_logging  # noqa: PLC0415

    configure_logging()
    try:
        modes = parse_modes(args.modes)
        scenario = load_scenario(args.scenario, args.scenario_text)
    except (ScenarioError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = Path(args.out or Path("runs") / f"{scenario.name}_comparison")
    compare(scenario, modes, out, progress=not args.no_progress, plots=not args.no_plots)
    print((out / "comparison.md").read_text())
    print(f"wrote {out}/comparison.json, comparison.md and overlay plots", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
