"""``afc-sweep``: robustness sweeps (grids and Monte Carlo) over scenario keys, run on Dask.

    afc-sweep SCENARIO.yaml [--scenario-text YAML] --param KEY=SPEC ... [--modes none,hosm]
              [--runs N] [--seed S] [--scheduler tcp://HOST:PORT | --workers K] [--out DIR]
              [--resume] [--format parquet|csv] [--timeout-s T] [--retries R]

``KEY`` is any dotted scenario key (``plant.friction_scale``, ``plant.actuator.torque_factor_error``,
``controller.mass_error``, ``duration``), checked against the schema before anything runs.
``SPEC`` is a grid ``0.5:2.0:7`` (7 values, ends included), a list ``[ekf, ground_truth]``, a
fixed value ``4.0``, or a draw ``uniform(-0.1,0.1)`` / ``normal(mean,std)``.

The runs are the grid points (cartesian product of the grid and list parameters) times ``--runs``
replicates (a *case* each) times the ``--modes`` (``controller.compensator``). A case's random
draws and its ``random_seed`` (every noise stream of the run) come from
``SeedSequence([--seed, case index])``: the same in every mode (the modes meet the same robot and
noise) and in every repetition of the sweep.

Each run is one Dask task that receives YAML text only (the scenario file's text, the
``--scenario-text`` and the run's overrides), loads the scenario with
:mod:`afc_drake.scenario` and builds its own diagram: nothing Drake-side is pickled, so any
worker with ``afc_drake`` installed can run it. Without ``--scheduler`` a ``LocalCluster`` of
``--workers`` single-threaded worker processes (default: one per CPU) runs on 127.0.0.1.

Output, in ``DIR`` (default ``runs/<scenario name>_sweep``):

- ``runs.jsonl``: one JSON row per finished run, appended (and flushed) as each run finishes, so
  an interrupted sweep keeps what it finished; ``--resume`` skips the rows done (``status: ok``)
  and re-runs the failed ones. ``sweep.json`` records the sweep's definition, which ``--resume``
  checks.
- ``runs.parquet`` (or ``runs.csv``): the same rows as a table, rewritten every few seconds and at
  the end. Columns: ``run_id``, ``case``, ``mode``, ``seed``, one column per ``--param`` (named by
  its key), ``status`` (``ok``/``failed``), ``task_error`` (why a run failed: exception, timeout,
  worker lost), ``worker``, ``task_wall_s`` (the whole task: load, build, simulate, metrics), then
  every ``metrics.json`` key (``error`` there is a simulation that stopped early, e.g. a fall that
  broke the contact solver); list and dict values (``theta_final``) are JSON strings.
- ``summary.md``: per mode the runs, failures, fall rate (humanoid) and the median and 95th
  percentile of the main error metric (``com_z_rmse_m`` humanoid, ``z_rmse_m`` arm); per grid
  parameter the median per value.
- ``sweep_error_vs_<key>.png`` per swept parameter, and ``sweep_map_<key1>__<key2>.png`` (error
  map and fall regions) for the first two swept parameters.

Failures: a run that raises or exceeds ``--timeout-s`` is retried ``--retries`` times (Dask's
``retries=``, for transient failures) and then recorded as a failed row; the sweep goes on. A
worker that dies mid-run has its tasks rescheduled on the other workers by the scheduler (up to
``distributed.scheduler.allowed-failures`` deaths per task, then the run is recorded as failed with
``KilledWorker``). With ``--timeout-s`` each run executes in a child process of the worker so that
it can be killed (Drake's ``AdvanceTo`` cannot be interrupted from Python).
"""

import argparse
import hashlib
import itertools
import json
import logging
import math
import os
import re
import socket
import subprocess
import sys
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np
import yaml

from afc_drake.apps.common import add_scenario_arguments, configure_logging, make_output_folder
from afc_drake.apps.compare import parse_modes, with_mode
from afc_drake.robot import resources
from afc_drake.scenario import (
    Scenario,
    ScenarioError,
    check_schema,
    load_scenario,
    robot_description,
)

_log = logging.getLogger(__name__)

#: Main error metric of a robot, by its description's kind (summary, plots).
ERROR_METRIC = {"humanoid": "com_z_rmse_m", "fixed_base": "z_rmse_m"}
#: Metrics that measure the computer, not the robot: they differ between repetitions.
TIMING_METRICS = ("wall_time_s", "realtime_factor", "controller_tick_p50_ms", "controller_tick_p99_ms")
#: Columns of a row before the metrics (the parameters come after ``seed``).
PLAN_COLUMNS = ("run_id", "case", "mode", "seed")
RESULT_COLUMNS = ("status", "task_error", "worker", "task_wall_s")
#: Keys the sweep sets itself (--modes, --seed).
RESERVED_KEYS = {"controller.compensator": "--modes", "random_seed": "--seed"}
#: The table is rewritten at most this often while runs finish (the journal is always current).
TABLE_REFRESH_S = 5.0
JOURNAL = "runs.jsonl"
DEFINITION = "sweep.json"


# ------------------------------------------------------------------------------------------
# Parameters: KEY=SPEC.


@dataclass(frozen=True)
class ParamSpec:
    """One ``--param KEY=SPEC``: ``kind`` is ``grid`` (``values``), ``fixed`` (``values[0]``),
    ``uniform`` (low ``a``, high ``b``) or ``normal`` (mean ``a``, standard deviation ``b``)."""

    key: str
    kind: str
    values: tuple = ()
    a: float = 0.0
    b: float = 0.0

    @property
    def swept(self) -> bool:
        return self.kind != "fixed"

    @property
    def random(self) -> bool:
        return self.kind in ("uniform", "normal")

    def draw(self, rng: np.random.Generator) -> float:
        if self.kind == "uniform":
            return float(rng.uniform(self.a, self.b))
        return float(rng.normal(self.a, self.b))

    def example(self):
        """A value of the parameter's type (for the schema check)."""
        return self.values[0] if self.values else self.a


_DRAW = re.compile(r"^(uniform|normal)\(\s*([^,()]+?)\s*,\s*([^,()]+?)\s*\)$")
_GRID = re.compile(r"^([^:]+):([^:]+):([^:]+)$")


def _number(text: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{where}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{where}: {text!r} is not finite")
    return value


def nested(key: str, value) -> dict:
    """``("plant.friction_scale", 0.5)`` -> ``{"plant": {"friction_scale": 0.5}}``."""
    for part in reversed(key.split(".")):
        value = {part: value}
    return value


def check_key(key: str, value) -> None:
    """Raises ScenarioError naming ``key`` if it is not a scenario key or ``value`` has the wrong type."""
    if not key or any(not part for part in key.split(".")):
        raise ScenarioError(f"--param {key!r}: expected a dotted scenario key such as plant.friction_scale")
    if key in RESERVED_KEYS:
        raise ScenarioError(f"--param {key}: set by the sweep; use {RESERVED_KEYS[key]}")
    try:
        check_schema(nested(key, value), Scenario)
    except ScenarioError as e:
        raise ScenarioError(f"--param {e}") from None  # the message starts with the key


def parse_param(text: str) -> ParamSpec:
    """Parses ``KEY=SPEC`` and checks the key against the scenario schema (ScenarioError naming it)."""
    key, sep, spec = text.partition("=")
    key, spec = key.strip(), spec.strip()
    if not sep or not spec:
        raise ScenarioError(f"--param {text!r}: expected KEY=SPEC, e.g. plant.friction_scale=0.5:2.0:7")
    where = f"--param {key}"
    if m := _DRAW.match(spec):
        kind, a, b = m.group(1), _number(m.group(2), where), _number(m.group(3), where)
        if kind == "uniform" and not a < b:
            raise ScenarioError(f"{where}: uniform(low, high) needs low < high, got {spec}")
        if kind == "normal" and not b > 0:
            raise ScenarioError(f"{where}: normal(mean, std) needs std > 0, got {spec}")
        param = ParamSpec(key, kind, a=a, b=b)
    elif ":" in spec and not _GRID.match(spec):
        raise ScenarioError(f"{where}: {spec!r} is not a SPEC; a grid is START:STOP:COUNT "
                            f"(e.g. {key}=0.5:2.0:7), a list [a, b], a value, uniform(lo,hi) or normal(mean,std)")
    elif m := _GRID.match(spec):
        start, stop = _number(m.group(1), where), _number(m.group(2), where)
        try:
            count = int(m.group(3))
        except ValueError:
            raise ScenarioError(
                f"{where}: grid START:STOP:COUNT needs an integer COUNT, got {m.group(3)!r}") from None
        if count < 1:
            raise ScenarioError(f"{where}: grid COUNT must be >= 1, got {count}")
        param = ParamSpec(key, "grid", tuple(float(v) for v in np.linspace(start, stop, count)))
    else:
        try:
            value = yaml.safe_load(spec)
        except yaml.YAMLError as e:
            raise ScenarioError(f"{where}: {spec!r} is not a value: {e}") from None
        if isinstance(value, list):
            if not value:
                raise ScenarioError(f"{where}: the list of values is empty")
            param = ParamSpec(key, "grid", tuple(value))
        else:
            param = ParamSpec(key, "fixed", (value,))
    for value in param.values or (param.example(),):
        check_key(key, value)
    return param


# ------------------------------------------------------------------------------------------
# The plan: cases x modes.


@dataclass(frozen=True)
class PlannedRun:
    run_id: str
    case: int
    mode: str
    #: The run's ``random_seed``.
    seed: int
    #: Parameter key -> value (every --param, fixed ones included).
    params: dict

    def row(self) -> dict:
        return {"run_id": self.run_id, "case": self.case, "mode": self.mode, "seed": self.seed, **self.params}

    def override_text(self) -> str:
        """The run's YAML over the scenario: its parameters and its seed."""
        data: dict = {"random_seed": self.seed}
        for key, value in self.params.items():
            _merge(data, nested(key, value))
        return yaml.safe_dump(data, sort_keys=False)


def _merge(into: dict, other: dict) -> None:
    for k, v in other.items():
        if isinstance(v, dict) and isinstance(into.get(k), dict):
            _merge(into[k], v)
        else:
            into[k] = v


def case_seeds(seed: int, case: int) -> tuple[int, np.random.Generator]:
    """The case's ``random_seed`` and the generator of its parameter draws."""
    sequence = np.random.SeedSequence([seed, case])
    return int(sequence.generate_state(1)[0] & 0x7FFFFFFF), np.random.default_rng(sequence)


def plan_runs(params, modes, runs: int = 1, seed: int = 0) -> list[PlannedRun]:
    """Every run of the sweep, in order: grid points x ``runs`` replicates (cases) x modes."""
    if runs < 1:
        raise ValueError(f"--runs must be >= 1, got {runs}")
    keys = [p.key for p in params]
    if len(set(keys)) != len(keys):
        raise ValueError(f"--param: a key is given twice in {keys}")
    grids = [p for p in params if p.kind == "grid"]
    plan = []
    case = 0
    for point in itertools.product(*(p.values for p in grids)):
        grid_values = dict(zip((p.key for p in grids), point))
        for _ in range(runs):
            run_seed, rng = case_seeds(seed, case)
            values = {}
            for p in params:  # draws in --param order: reproducible from the command line
                if p.random:
                    values[p.key] = p.draw(rng)
                elif p.kind == "grid":
                    values[p.key] = grid_values[p.key]
                else:
                    values[p.key] = p.values[0]
            for mode in modes:
                plan.append(PlannedRun(f"c{case:05d}_{mode}", case, mode, run_seed, values))
            case += 1
    return plan


# ------------------------------------------------------------------------------------------
# One run (executed on a worker).


def scenario_for(task: dict) -> Scenario:
    """The run's scenario from the YAML texts of ``task`` (file, --scenario-text, overrides), in
    that order, then its compensator mode."""
    texts = task["scenario_text"]
    texts = [texts] if isinstance(texts, str) else list(texts)
    scenario = load_scenario(None, [task["file_text"], *texts, task["override_text"]])
    scenario = with_mode(scenario, task["mode"])
    scenario.name = f"{scenario.name}_{task['run_id']}"
    return scenario


def flatten_metrics(metrics: dict) -> dict:
    """Metrics as table cells: lists and dicts (``theta_final``) become JSON strings."""
    return {k: json.dumps(v, sort_keys=True) if isinstance(v, (dict, list)) else v
            for k, v in metrics.items()}


def run_metrics(task: dict) -> dict:
    """Builds and simulates the run's diagram in this process; returns its metrics."""
    from afc_drake.analysis import metrics as metrics_mod  # noqa: PLC0415
    from afc_drake.simulation import simulate  # noqa: PLC0415

    scenario = scenario_for(task)
    log, wall, _, station, _ = simulate(scenario, progress=False)
    return metrics_mod.compute(scenario, log, wall, station)


def _run_in_child(task: dict, timeout_s: float) -> dict:
    """``run_metrics`` in a child process, killed after ``timeout_s``."""
    try:
        done = subprocess.run(
            [sys.executable, "-m", "afc_drake.apps.sweep", "--child"],
            input=json.dumps(task), capture_output=True, text=True, timeout=timeout_s, check=False,
        )
    except subprocess.TimeoutExpired:
        raise TimeoutError(f"run exceeded --timeout-s {timeout_s:g} s and was killed") from None
    if done.returncode != 0:
        tail = done.stderr.strip().splitlines()[-1:] or [f"exit code {done.returncode}"]
        raise RuntimeError(f"run process failed: {tail[0]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _child_main() -> int:
    task = json.loads(sys.stdin.read())
    try:
        metrics = run_metrics(task)
    except Exception as e:  # the parent reports the last stderr line
        print(f"{type(e).__name__}: {e}", file=sys.stderr)
        return 1
    print(json.dumps(metrics))
    return 0


def worker_name() -> str:
    try:
        from distributed import get_worker  # noqa: PLC0415

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"


class RunFailed(RuntimeError):
    """A run raised or timed out; ``args = (message, worker, task_wall_s)``."""


def run_task(task: dict) -> dict:
    """The Dask task of one run: ``{run_id, status, task_error, worker, task_wall_s, **metrics}``.

    Raises RunFailed (so that Dask's ``retries=`` applies) if the run raises or times out.
    """
    start = time.perf_counter()
    try:
        timeout_s = task.get("timeout_s")
        if timeout_s:
            scenario_for(task)  # an invalid value fails here, before a child process starts
            metrics = _run_in_child(task, timeout_s)
        else:
            metrics = run_metrics(task)
    except Exception as e:
        raise RunFailed(f"{type(e).__name__}: {e}", worker_name(), time.perf_counter() - start) from None
    return {"run_id": task["run_id"], "status": "ok", "task_error": None, "worker": worker_name(),
            "task_wall_s": time.perf_counter() - start, **flatten_metrics(metrics)}


def failed_result(run_id: str, error: BaseException) -> dict:
    if isinstance(error, RunFailed) and len(error.args) == 3:
        message, worker, wall = error.args
    else:  # e.g. KilledWorker: the scheduler gave up on it
        message, worker, wall = f"{type(error).__name__}: {error}", None, None
    return {"run_id": run_id, "status": "failed", "task_error": message, "worker": worker,
            "task_wall_s": wall}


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


# ------------------------------------------------------------------------------------------
# The sweep.


def definition(scenario_file, file_text, scenario_text, param_texts, modes, runs, seed) -> dict:
    """What makes two sweeps the same (``sweep.json``; checked by --resume)."""
    return {
        "scenario": str(scenario_file),
        "scenario_sha256": hashlib.sha256(file_text.encode()).hexdigest(),
        "scenario_text": scenario_text,
        "params": list(param_texts),
        "modes": list(modes),
        "runs": runs,
        "seed": seed,
    }


def local_cluster(workers: Optional[int]):
    from distributed import LocalCluster  # noqa: PLC0415

    n = workers or len(os.sched_getaffinity(0))
    if n < 1:
        raise ValueError(f"--workers must be >= 1, got {n}")
    # One thread per worker: a simulation holds the GIL; processes give the parallelism.
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None, silence_logs=logging.WARNING)
    # Its scheduler, in this process, resets the "distributed" logger to INFO: every worker's
    # start and stop would be printed.
    logging.getLogger("distributed").setLevel(logging.WARNING)
    return cluster


def sweep(scenario_file, params, *, scenario_text: "str | list[str]" = "", modes=None, runs: int = 1, seed: int = 0,
          out=None, scheduler: Optional[str] = None, workers: Optional[int] = None, resume: bool = False,
          fmt: str = "parquet", timeout_s: Optional[float] = None, retries: int = 1,
          progress: bool = True, plots: bool = True) -> "SweepResult":
    """Runs the sweep; returns its rows (plan order) and folder. ``params``: ``KEY=SPEC`` strings.

    Raises ScenarioError / ValueError (naming the key or option) before anything runs.
    """
    from distributed import Client, as_completed  # noqa: PLC0415

    if fmt not in ("parquet", "csv"):
        raise ValueError(f"--format must be parquet or csv, got {fmt!r}")
    if timeout_s is not None and not timeout_s > 0:
        raise ValueError(f"--timeout-s must be > 0, got {timeout_s}")
    if retries < 0:
        raise ValueError(f"--retries must be >= 0, got {retries}")
    if scheduler and workers:
        raise ValueError("--workers sizes the local cluster; it cannot be combined with --scheduler")
    scenario_file = resources.scenario_path(scenario_file)  # a file, or a shipped scenario's name
    base = load_scenario(scenario_file, scenario_text)
    specs = [parse_param(p) for p in params]
    modes = list(modes or [base.controller.compensator])
    plan = plan_runs(specs, modes, runs, seed)
    file_text = Path(scenario_file).read_text()
    out = make_output_folder(out or Path("runs") / f"{base.name}_sweep")
    tasks = {r.run_id: {"run_id": r.run_id, "scenario_file": str(scenario_file), "file_text": file_text,
                        "scenario_text": scenario_text, "override_text": r.override_text(),
                        "mode": r.mode, "timeout_s": timeout_s} for r in plan}
    scenario_for(tasks[plan[0].run_id])  # a wrong value or combination fails here, not on a worker

    out.mkdir(parents=True, exist_ok=True)
    this = definition(scenario_file, file_text, scenario_text, params, modes, runs, seed)
    def_path = out / DEFINITION
    journal = read_journal(out)
    if resume and def_path.is_file():
        before = json.loads(def_path.read_text())
        differ = [k for k in this if before.get(k) != this[k]]
        if differ:
            raise ValueError(f"--resume: {out} holds a different sweep ({', '.join(differ)} differ); "
                             f"use the same arguments or another --out")
    elif journal and not resume:
        raise ValueError(f"{out} already holds {len(journal)} runs; "
                         f"add --resume to continue it or use another --out")
    def_path.write_text(json.dumps(this, indent=2) + "\n")

    planned = {r.run_id: r for r in plan}
    rows = {rid: row for rid, row in journal.items() if rid in planned and row.get("status") == "ok"}
    todo = [r for r in plan if r.run_id not in rows]
    param_keys = [p.key for p in specs]
    robot = robot_description(base).kind

    def table():
        return [rows[r.run_id] for r in plan if r.run_id in rows]

    failed = 0
    interrupted = False
    if todo:
        cluster = None if scheduler else local_cluster(workers)
        client = Client(scheduler or cluster, set_as_default=False)
        token = uuid.uuid4().hex[:8]
        bar = None
        if progress:
            from tqdm import tqdm  # noqa: PLC0415

            bar = tqdm(total=len(plan), initial=len(plan) - len(todo), unit="run", desc=base.name)
            bar.set_postfix(failed=0)
        try:
            futures = {client.submit(run_task, tasks[r.run_id], key=f"afc-sweep-{r.run_id}-{token}",
                                     pure=False, retries=retries): r for r in todo}
            last_table = time.monotonic()
            with (out / JOURNAL).open("a+") as f:
                if f.tell() > 0:  # a line cut by an interruption must not swallow the next row
                    f.seek(f.tell() - 1)
                    if f.read(1) != "\n":
                        f.write("\n")
                for future in as_completed(futures, loop=client.loop):
                    run = futures[future]
                    try:
                        result = future.result()
                    except Exception as e:
                        result = failed_result(run.run_id, e)
                    row = {**run.row(), **result}
                    f.write(json.dumps(row) + "\n")
                    f.flush()
                    os.fsync(f.fileno())
                    rows[run.run_id] = row
                    failed += row["status"] != "ok"
                    future.release()
                    if bar is not None:
                        bar.update(1)
                        bar.set_postfix(failed=failed)
                    if time.monotonic() - last_table > TABLE_REFRESH_S:
                        write_table(table(), param_keys, out, fmt)
                        last_table = time.monotonic()
        except KeyboardInterrupt:
            interrupted = True
        finally:
            if bar is not None:
                bar.close()
            client.close()
            if cluster is not None:
                cluster.close()
    result_rows = table()
    write_table(result_rows, param_keys, out, fmt)
    if interrupted:
        print(f"interrupted: {len(result_rows)} of {len(plan)} runs kept in {out}; "
              f"run the same command with --resume to finish", file=sys.stderr)
        raise KeyboardInterrupt
    title = f"{base.name}: sweep of {len(plan)} runs"
    (out / "summary.md").write_text(summary_markdown(result_rows, specs, modes, robot, title))
    if plots:
        plot_sweep(result_rows, specs, modes, robot, out)
    return SweepResult(result_rows, out, out / f"runs.{fmt}")


@dataclass
class SweepResult:
    rows: list
    out: Path
    table: Path

    @property
    def failed(self) -> int:
        return sum(r["status"] != "ok" for r in self.rows)


def main(argv=None) -> int:
    """afc-sweep SCENARIO.yaml --param KEY=SPEC ... (see the module docstring)."""
    argv = sys.argv[1:] if argv is None else argv
    if argv == ["--child"]:
        return _child_main()
    parser = argparse.ArgumentParser(
        description="Robustness sweep of a scenario over parameters and compensator modes, on Dask.",
        epilog="SPEC: grid 0.5:2.0:7, list [a, b], fixed 4.0, random uniform(-0.1,0.1) or normal(m,s).")
    add_scenario_arguments(parser)
    parser.add_argument("--param", action="append", default=[], metavar="KEY=SPEC",
                        help="a dotted scenario key and its values; repeat for several")
    parser.add_argument("--modes", default=None, help="comma-separated compensator modes (default: the scenario's)")
    parser.add_argument("--runs", type=int, default=1, help="replicates per grid point (random draws, noise seeds)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the draws and of every run's random_seed")
    parser.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (tcp://HOST:PORT)")
    parser.add_argument("--workers", type=int, default=None, help="local cluster size (default: one per CPU)")
    parser.add_argument("--out", default=None, help="output folder (default: runs/<scenario name>_sweep)")
    parser.add_argument("--resume", action="store_true", help="continue the sweep in --out: skip the runs done")
    parser.add_argument("--format", default="parquet", choices=("parquet", "csv"), help="table format")
    parser.add_argument("--timeout-s", type=float, default=None, help="wall-clock limit of one run (s)")
    parser.add_argument("--retries", type=int, default=1, help="retries of a run that raises or times out")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-plots", action="store_true", help="table and summary only")
    args = parser.parse_args(argv)
    configure_logging()
    try:
        result = sweep(args.scenario, args.param, scenario_text=args.scenario_text,
                     modes=parse_modes(args.modes) if args.modes else None, runs=args.runs, seed=args.seed,
                     out=args.out, scheduler=args.scheduler, workers=args.workers, resume=args.resume,
                     fmt=args.format, timeout_s=args.timeout_s, retries=args.retries,
                     progress=not args.no_progress, plots=not args.no_plots)
    except (ScenarioError, ValueError, resources.ResourceError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    print((result.out / "summary.md").read_text())
    print(f"{len(result.rows)} runs ({result.failed} failed) in {result.table}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
