"""``afc-sweep``'s execution: one run on a Dask worker, and the sweep's loop over them.

Each run is one Dask task that receives YAML text only (the scenario file's text, the
``--scenario-text`` and the run's overrides), loads the scenario and builds its own diagram:
nothing Drake-side is pickled. Without a scheduler a ``LocalCluster`` of single-threaded worker
processes runs on 127.0.0.1. Rows are appended to the journal (``runs.jsonl``) as runs finish;
``--resume`` skips the rows done and re-runs the failed ones, after checking ``sweep.json``.
A run that raises or exceeds ``--timeout-s`` is retried ``--retries`` times, then recorded as a
failed row; with ``--timeout-s`` each run executes in a child process of the worker so that it
can be killed (Drake's ``AdvanceTo`` cannot be interrupted from Python).
"""

import hashlib
import json
import logging
import os
import socket
import subprocess
import sys
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

from afc_drake.apps.common import make_output_folder
from afc_drake.apps.compare import with_mode
from afc_drake.apps.sweep.grammar import parse_param, plan_runs
from afc_drake.apps.sweep.report import (
    JOURNAL,
    plot_sweep,
    read_journal,
    summary_markdown,
    write_table,
)
from afc_drake.robot import resources
from afc_drake.scenario import Scenario, load_scenario, robot_description

#: The table is rewritten at most this often while runs finish (the journal is always current).
TABLE_REFRESH_S = 5.0
#: The sweep's definition, which ``--resume`` checks.
DEFINITION = "sweep.json"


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


def child_main() -> int:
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
