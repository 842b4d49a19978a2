"""``afc-sweep``'s results: the journal and the table of runs, ``summary.md`` and the plots.

The table's columns: ``run_id``, ``case``, ``mode``, ``seed``, one column per ``--param``,
``status``, ``task_error``, ``worker``, ``task_wall_s``, then every ``metrics.json`` key (list and
dict values as JSON strings). ``summary.md``: per mode the runs, failures, fall rate (humanoid)
and the median and 95th percentile of the main error metric; per grid parameter the median per
value. Plots: ``sweep_error_vs_<key>.png`` per swept parameter and ``sweep_map_<key1>__<key2>.png``
for the first two.
"""

import json
import math
import os
from pathlib import Path
from typing import Optional

import numpy as np

from afc_drake.apps.sweep.grammar import ParamSpec

#: Main error metric of a robot, by its description's kind (summary, plots).
ERROR_METRIC = {"humanoid": "com_z_rmse_m", "fixed_base": "z_rmse_m"}
#: Metrics that measure the computer, not the robot: they differ between repetitions.
TIMING_METRICS = ("wall_time_s", "realtime_factor", "controller_tick_p50_ms", "controller_tick_p99_ms")
#: Columns of a row before the metrics (the parameters come after ``seed``).
PLAN_COLUMNS = ("run_id", "case", "mode", "seed")
RESULT_COLUMNS = ("status", "task_error", "worker", "task_wall_s")
#: One JSON row per finished run, appended as each run finishes.
JOURNAL = "runs.jsonl"


# ------------------------------------------------------------------------------------------
# Results: journal, table.


def read_journal(out) -> dict:
    """run_id -> row of ``out/runs.jsonl`` (a later row of a run replaces an earlier one)."""
    path = Path(out) / JOURNAL
    rows = {}
    if path.is_file():
        for line in path.read_text().splitlines():
            if line.strip():
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:  # a line cut by an interruption
                    continue
                rows[row["run_id"]] = row
    return rows


def table_columns(rows, param_keys) -> list[str]:
    columns = list(PLAN_COLUMNS) + list(param_keys) + list(RESULT_COLUMNS)
    for row in rows:
        columns += [k for k in row if k not in columns]
    return columns


def write_table(rows, param_keys, out, fmt: str) -> Path:
    """Writes ``out/runs.parquet`` or ``out/runs.csv`` (atomically); returns the path."""
    columns = table_columns(rows, param_keys)
    path = Path(out) / f"runs.{fmt}"
    tmp = path.with_name(f".{path.name}.tmp")
    if fmt == "parquet":
        import pyarrow as pa  # noqa: PLC0415
        import pyarrow.parquet as pq  # noqa: PLC0415

        arrays = {}
        for c in columns:
            values = [r.get(c) for r in rows]
            try:
                arrays[c] = pa.array(values)
            except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError):  # mixed types: keep them as text
                arrays[c] = pa.array([None if v is None else json.dumps(v) for v in values])
        pq.write_table(pa.table(arrays), tmp)
    elif fmt == "csv":
        import csv  # noqa: PLC0415

        with tmp.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=columns)
            writer.writeheader()
            for r in rows:
                writer.writerow({c: "" if r.get(c) is None else r.get(c) for c in columns})
    else:
        raise ValueError(f"--format must be parquet or csv, got {fmt!r}")
    os.replace(tmp, path)
    return path


def read_table(path) -> list[dict]:
    """Rows of a runs.parquet or runs.csv (CSV cells are strings; empty = None)."""
    path = Path(path)
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq  # noqa: PLC0415

        return pq.read_table(path).to_pylist()
    import csv  # noqa: PLC0415

    with path.open(newline="") as f:
        return [{k: (v if v != "" else None) for k, v in r.items()} for r in csv.DictReader(f)]


# ------------------------------------------------------------------------------------------
# Summary and plots.


def _error_values(rows, metric):
    values = [float(r[metric]) for r in rows if r.get(metric) is not None]
    return np.array([v for v in values if np.isfinite(v)])


def _fell(row) -> Optional[bool]:
    value = row.get("fell")
    if value is None:
        return None
    return value if isinstance(value, bool) else str(value).lower() == "true"


def summary_markdown(rows, params, modes, robot: str, title: str) -> str:
    """``summary.md`` (``robot``: the description's kind, "humanoid" or "fixed_base"): per mode runs, failures, fall rate, error median and p95; per grid parameter
    the median error per value and mode."""
    metric = ERROR_METRIC.get(robot, "z_rmse_m")
    ok = [r for r in rows if r.get("status") == "ok"]
    has_fall = any(_fell(r) is not None for r in ok)
    lines = [f"# {title}", ""]
    swept = [p for p in params if p.swept]
    lines += [f"Swept: {', '.join(f'`{p.key}` ({_describe(p)})' for p in swept) or 'nothing'}; "
              f"fixed: {', '.join(f'`{p.key}` = {p.values[0]}' for p in params if not p.swept) or 'none'}. "
              f"Error metric `{metric}` (median and 95th percentile over the runs that finished).", ""]
    header = ("| mode | runs | failed |" + (" fall rate |" if has_fall else "")
              + f" {metric} median [mm] | {metric} p95 [mm] |")
    lines += [header, "|---|---:|---:|" + ("---:|" if has_fall else "") + "---:|---:|"]
    for mode in modes:
        mine = [r for r in rows if r.get("mode") == mode]
        done = [r for r in mine if r.get("status") == "ok"]
        errors = _error_values(done, metric)
        cells = [mode, str(len(mine)), str(len(mine) - len(done))]
        if has_fall:
            falls = [_fell(r) for r in done if _fell(r) is not None]
            rate = f"{sum(falls)}/{len(falls)} ({100 * sum(falls) / len(falls):.0f} %)" if falls else "-"
            cells.append(rate)
        cells += [f"{1e3 * np.median(errors):.3g}" if errors.size else "-",
                  f"{1e3 * np.percentile(errors, 95):.3g}" if errors.size else "-"]
        lines.append("| " + " | ".join(cells) + " |")
    for p in params:
        if p.kind != "grid":
            continue
        lines += ["", f"`{metric}` median [mm] by `{p.key}`" + (" (falls / runs)" if has_fall else ""), ""]
        lines += [f"| {p.key} | " + " | ".join(modes) + " |", "|---:|" + "---:|" * len(modes)]
        for value in p.values:
            cells = [str(value)]
            for mode in modes:
                done = [r for r in ok if r.get("mode") == mode and _same(r.get(p.key), value)]
                errors = _error_values(done, metric)
                cell = f"{1e3 * np.median(errors):.3g}" if errors.size else "-"
                if has_fall:
                    falls = [_fell(r) for r in done if _fell(r) is not None]
                    cell += f" ({sum(falls)}/{len(falls)})"
                cells.append(cell)
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _describe(p: ParamSpec) -> str:
    if p.kind == "grid":
        return f"{len(p.values)} values {p.values[0]}..{p.values[-1]}"
    return f"{p.kind}({p.a:g}, {p.b:g})"


def _same(a, b) -> bool:
    try:
        return math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=1e-15)
    except (TypeError, ValueError):
        return str(a) == str(b)


def _numeric(p: ParamSpec) -> bool:
    values = p.values if p.kind == "grid" else (0.0,)
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def plot_sweep(rows, params, modes, robot: str, out) -> list[Path]:
    """Error versus each swept numeric parameter (per mode), and the error map / fall regions of
    the first two. Returns the files written."""
    from afc_drake.analysis.figures import legend_outside, save_figure  # noqa: PLC0415, I001  (sets Agg first)

    import matplotlib  # noqa: PLC0415
    import matplotlib.pyplot as plt  # noqa: PLC0415

    metric = ERROR_METRIC.get(robot, "z_rmse_m")
    ok = [r for r in rows if r.get("status") == "ok" and r.get(metric) is not None]
    swept = [p for p in params if p.swept and _numeric(p)]
    written = []
    colors = {m: f"C{i}" for i, m in enumerate(modes)}
    for p in swept:
        fig, ax = plt.subplots(figsize=(7, 4))
        for mode in modes:
            mine = [r for r in ok if r["mode"] == mode]
            x = np.array([float(r[p.key]) for r in mine])
            y = 1e3 * np.array([float(r[metric]) for r in mine])
            fell = np.array([bool(_fell(r)) for r in mine], bool)
            ax.scatter(x[~fell], y[~fell], s=14, color=colors[mode], alpha=0.7, label=mode)
            if fell.any():
                ax.scatter(x[fell], y[fell], s=30, marker="x", color=colors[mode], label=f"{mode} (fell)")
            if p.kind == "grid" and len(x):
                med = [np.median(y[np.isclose(x, v)]) if np.isclose(x, v).any() else np.nan for v in p.values]
                ax.plot(p.values, med, color=colors[mode], lw=1.2)
        ax.set_xlabel(p.key)
        ax.set_ylabel(f"{metric} [mm]")
        legend_outside(ax)
        ax.grid(alpha=0.3)
        written.extend(save_figure(fig, Path(out) / f"sweep_error_vs_{p.key.replace('.', '_')}.png"))
    if len(swept) >= 2:
        px, py = swept[:2]
        fig, axes = plt.subplots(1, len(modes), figsize=(4.5 * len(modes) + 1, 4), squeeze=False,
                                 sharey=True, layout="constrained")
        errors = _error_values(ok, metric) * 1e3
        low, high = (errors.min(), errors.max()) if errors.size else (0.0, 1.0)
        # Modes often differ by orders of magnitude: a log colour scale keeps each readable.
        norm = (matplotlib.colors.LogNorm(low, high) if low > 0 and high > 10 * low
                else matplotlib.colors.Normalize(low, high))
        for ax, mode in zip(axes[0], modes):
            mine = [r for r in rows if r.get("mode") == mode]
            done = [r for r in ok if r["mode"] == mode]
            x = [float(r[px.key]) for r in done]
            y = [float(r[py.key]) for r in done]
            c = [1e3 * float(r[metric]) for r in done]
            sc = ax.scatter(x, y, c=c, norm=norm, s=60, cmap="viridis")
            fallen = [r for r in done if _fell(r)]
            if fallen:
                ax.scatter([float(r[px.key]) for r in fallen], [float(r[py.key]) for r in fallen],
                           marker="x", s=90, color="red", label="fell")
            failed = [r for r in mine if r.get("status") != "ok"]
            if failed:
                ax.scatter([float(r[px.key]) for r in failed], [float(r[py.key]) for r in failed],
                           marker="s", s=40, facecolors="none", edgecolors="grey", label="failed run")
            if fallen or failed:
                ax.legend(loc="best", framealpha=0.8)
            ax.set_title(mode)
            ax.set_xlabel(px.key)
        axes[0][0].set_ylabel(py.key)
        fig.colorbar(sc, ax=axes[0].tolist(), label=f"{metric} [mm]")
        written.extend(save_figure(fig, Path(out) / f"sweep_map_{px.key.replace('.', '_')}__{py.key.replace('.', '_')}.png"))
    return written
