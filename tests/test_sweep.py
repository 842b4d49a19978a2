"""afc-sweep (issue 8): parameters, plan, results, and sweeps on Dask.

Fast: KEY=SPEC parsing with errors naming the key, the plan's seeds and draws, the summary's
statistics, the table round trip. Closed loop (marked): an 8-run sweep of the short arm study on
a 2-worker LocalCluster (rows, reproducibility, --resume), failures (a timeout and an invalid
value) recorded without stopping the sweep, and a scheduler and workers started as separate
processes on 127.0.0.1 with the worker killed mid-sweep.
"""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from afc_drake.apps.sweep.execution import sweep
from afc_drake.apps.sweep.grammar import parse_param, plan_runs
from afc_drake.apps.sweep.report import (
    JOURNAL,
    TIMING_METRICS,
    read_journal,
    read_table,
    summary_markdown,
    write_table,
)
from afc_drake.robot import resources
from afc_drake.robot.description import describe
from afc_drake.scenario import ScenarioError

ARM = resources.scenarios_dir() / "manipulator_3dof.yaml"
#: One 1-s period of the sine: a run takes a few seconds of wall time.
SHORT = "{duration: 1.0, controller: {arm: {period_s: 1.0}}}"
DASK = Path(sys.executable).with_name("dask")
#: Columns that measure the computer or the execution, not the robot.
EXECUTION_COLUMNS = set(TIMING_METRICS) | {"task_wall_s", "worker"}


def robot_columns(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in EXECUTION_COLUMNS}


# ---------------------------------------------------------------------------------------------
# KEY=SPEC.


def test_param_specs_grid_fixed_list_and_draws():
    grid = parse_param("plant.friction_scale=0.5:2.0:7")
    assert grid.kind == "grid" and grid.values == pytest.approx(np.linspace(0.5, 2.0, 7))
    assert grid.values[0] == 0.5 and grid.values[-1] == 2.0
    fixed = parse_param("duration=4.0")
    assert (fixed.kind, fixed.values, fixed.swept) == ("fixed", (4.0,), False)
    assert parse_param("controller.state_source=[ekf, ground_truth]").values == ("ekf", "ground_truth")
    u = parse_param("controller.mass_error=uniform(-0.1, 0.1)")
    n = parse_param("plant.actuator.torque_factor_error=normal(0.0,0.05)")
    assert (u.kind, u.a, u.b) == ("uniform", -0.1, 0.1) and (n.kind, n.a, n.b) == ("normal", 0.0, 0.05)
    draws = np.array([u.draw(np.random.default_rng(k)) for k in range(200)])
    assert draws.min() >= -0.1 and draws.max() <= 0.1 and draws.std() > 0.04  # uniform: std 0.058


@pytest.mark.parametrize(
    "text, names",
    [
        ("plant.frction_scale=0.5:2.0:7", "plant.frction_scale: unknown key"),
        ("plant.friction_scale=abc", "plant.friction_scale: expected a number"),
        ("plant=1.0", "plant: expected a mapping"),
        ("plant.friction_scale=0.5:2.0:x", "integer COUNT"),
        ("controller.mass_error=uniform(0.1,-0.1)", "low < high"),
        ("controller.mass_error=normal(0,0)", "std > 0"),
        ("controller.compensator=hosm", "use --modes"),
        ("random_seed=3", "use --seed"),
        ("plant.friction_scale", "KEY=SPEC"),
    ],
)
def test_bad_params_are_refused_naming_the_key(text, names):
    with pytest.raises(ScenarioError, match=names.replace("(", r"\(")):
        parse_param(text)


# ---------------------------------------------------------------------------------------------
# The plan.


def test_plan_crosses_grid_replicates_and_modes_with_common_random_numbers():
    params = [parse_param("plant.friction_scale=0.5:2.0:3"), parse_param("controller.mass_error=uniform(-0.1,0.1)"),
              parse_param("duration=2.0")]
    plan = plan_runs(params, ["none", "hosm"], runs=4, seed=7)
    assert len(plan) == 3 * 4 * 2 and len({r.run_id for r in plan}) == len(plan)
    by_case = {}
    for r in plan:
        by_case.setdefault(r.case, []).append(r)
    assert len(by_case) == 12
    for runs in by_case.values():
        # Both modes of a case meet the same robot and the same noise streams.
        assert [r.mode for r in runs] == ["none", "hosm"]
        assert runs[0].params == runs[1].params and runs[0].seed == runs[1].seed
        assert runs[0].params["duration"] == 2.0
    assert len({rs[0].seed for rs in by_case.values()}) == 12  # every case its own noise
    assert sorted({r.params["plant.friction_scale"] for r in plan}) == [0.5, 1.25, 2.0]
    # Reproducible from the seed; another seed draws differently.
    assert plan == plan_runs(params, ["none", "hosm"], runs=4, seed=7)
    other = plan_runs(params, ["none", "hosm"], runs=4, seed=8)
    assert [r.params["controller.mass_error"] for r in other] != [r.params["controller.mass_error"] for r in plan]
    # The run's YAML sets its seed and parameters.
    text = plan[0].override_text()
    assert f"random_seed: {plan[0].seed}" in text and "friction_scale: 0.5" in text
    with pytest.raises(ValueError, match="given twice"):
        plan_runs([params[0], params[0]], ["none"])


# ---------------------------------------------------------------------------------------------
# Summary and table.


def test_summary_fall_rate_median_and_p95():
    errors_mm = np.arange(1.0, 21.0)  # 1..20 mm: median 10.5, p95 19.05
    rows = [{"run_id": f"c{i}_none", "mode": "none", "status": "ok", "com_z_rmse_m": e / 1e3, "fell": i < 5,
             "plant.friction_scale": 0.5 if i % 2 else 2.0} for i, e in enumerate(errors_mm)]
    rows.append({"run_id": "c99_none", "mode": "none", "status": "failed", "task_error": "TimeoutError"})
    params = [parse_param("plant.friction_scale=[0.5, 2.0]")]
    text = summary_markdown(rows, params, ["none"], "humanoid", "test")
    assert "| none | 21 | 1 | 5/20 (25 %) | 10.5 | 19.1 |" in text
    # By value: odd i (0.5) are 2, 4, ..., 20 mm (median 11); even i are 1, ..., 19 mm (median 10),
    # with the falls at i = 0, 2, 4 (2.0) and 1, 3 (0.5).
    assert "| 0.5 | 11 (2/10) |" in text and "| 2.0 | 10 (3/10) |" in text


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_table_round_trip(tmp_path, fmt):
    rows = [{"run_id": "c00000_none", "case": 0, "mode": "none", "seed": 5, "plant.friction_scale": 0.5,
             "status": "ok", "task_error": None, "worker": "w", "task_wall_s": 1.5, "z_rmse_m": 0.01,
             "theta_final": json.dumps({"arm_joint_1": [1.0, 2.0]})},
            {"run_id": "c00001_none", "case": 1, "mode": "none", "seed": 6, "plant.friction_scale": 2.0,
             "status": "failed", "task_error": "TimeoutError: late", "worker": None, "task_wall_s": None}]
    path = write_table(rows, ["plant.friction_scale"], tmp_path, fmt)
    back = read_table(path)
    assert [r["run_id"] for r in back] == ["c00000_none", "c00001_none"]
    assert float(back[0]["z_rmse_m"]) == 0.01 and back[1]["z_rmse_m"] is None
    assert json.loads(back[0]["theta_final"]) == {"arm_joint_1": [1.0, 2.0]}
    assert back[1]["task_error"] == "TimeoutError: late"


# ---------------------------------------------------------------------------------------------
# Sweeps.

#: 2 friction values x 2 draws of the torque-constant error x 2 modes = 8 runs.
SMALL = {
    "params": ["plant.friction_scale=0.5:2.0:2", "plant.actuator.torque_factor_error=uniform(-0.1,0.1)"],
    "scenario_text": SHORT, "modes": ["none", "hosm"], "runs": 2, "seed": 3, "workers": 2,
    "progress": False, "plots": False,
}


@pytest.mark.closed_loop
def test_small_sweep_rows_reproducibility_and_resume(tmp_path):
    first = sweep(ARM, out=tmp_path / "a", **SMALL)
    rows = first.rows
    assert len(rows) == 8 and all(r["status"] == "ok" for r in rows), [r["task_error"] for r in rows]
    assert {r["mode"] for r in rows} == {"none", "hosm"} and len({r["case"] for r in rows}) == 4
    assert len({r["worker"] for r in rows}) == 2  # both workers of the LocalCluster ran some
    table = read_table(first.table)
    assert [robot_columns(r) for r in table] == [robot_columns(r) for r in rows]
    for r in rows:
        assert r["sim_time_s"] == pytest.approx(1.0) and r["error"] is None
        assert json.loads(r["theta_final"]).keys() == set(describe("arm3dof").joint_names)
        assert -0.1 <= r["plant.actuator.torque_factor_error"] <= 0.1
    # The rows are the runs they say: in every case the adaptive compensator tracks better than
    # none, and without compensation the error grows with the friction.
    by = {(r["case"], r["mode"]): r for r in rows}
    for case in range(4):
        assert by[case, "hosm"]["z_rmse_m"] < 0.2 * by[case, "none"]["z_rmse_m"]
    none = sorted((r for r in rows if r["mode"] == "none"), key=lambda r: r["plant.friction_scale"])
    assert max(r["z_rmse_m"] for r in none[:2]) < min(r["z_rmse_m"] for r in none[2:])
    summary = (tmp_path / "a" / "summary.md").read_text()
    assert "| none | 4 | 0 |" in summary and "| hosm | 4 | 0 |" in summary

    # The same sweep again: identical robot metrics, only the timing differs.
    second = sweep(ARM, out=tmp_path / "b", **SMALL)
    assert [robot_columns(r) for r in second.rows] == [robot_columns(r) for r in rows]

    # Killed while writing the 6th row (the journal is all a killed sweep leaves): --resume runs
    # the other 3 only and keeps the 5 as they were.
    journal = tmp_path / "b" / JOURNAL
    lines = journal.read_text().splitlines()
    kept = lines[:5]
    journal.write_text("\n".join(kept) + "\n" + lines[5][:20])
    (tmp_path / "b" / "runs.parquet").unlink()
    kept_rows = [json.loads(line) for line in kept]
    with pytest.raises(ValueError, match="--resume"):
        sweep(ARM, out=tmp_path / "b", **SMALL)
    resumed = sweep(ARM, out=tmp_path / "b", resume=True, **SMALL)
    assert len(resumed.rows) == 8
    after = {r["run_id"]: r for r in resumed.rows}
    for r in kept_rows:
        assert after[r["run_id"]] == r  # not re-run: same wall time and worker
    assert [robot_columns(r) for r in resumed.rows] == [robot_columns(r) for r in rows]
    assert len(read_journal(tmp_path / "b")) == 8 and len(read_table(resumed.table)) == 8
    # A different sweep in the same folder is refused.
    with pytest.raises(ValueError, match="different sweep.*params"):
        sweep(ARM, out=tmp_path / "b", resume=True, **{**SMALL, "params": SMALL["params"][:1]})


@pytest.mark.closed_loop
def test_failed_runs_are_recorded_and_the_sweep_goes_on(tmp_path):
    # A 60 s arm run cannot finish within the 1 s timeout on any machine (it runs at ~1-2x real
    # time); -1 is not a friction scale. Both are recorded, neither stops the sweep.
    result = sweep(ARM, ["duration=60.0", "plant.friction_scale=[1.0, -1.0]"], scenario_text=SHORT, modes=["none"],
                   out=tmp_path, workers=1, timeout_s=1.0, retries=0, progress=False, plots=False,
                   fmt="csv")
    timeout, invalid = result.rows
    assert timeout["status"] == invalid["status"] == "failed"
    assert timeout["task_error"].startswith("TimeoutError: run exceeded --timeout-s 1 s")
    assert "plant.friction_scale: must be >= 0" in invalid["task_error"]
    assert result.table.suffix == ".csv" and len(read_table(result.table)) == 2
    assert "| none | 2 | 2 |" in (tmp_path / "summary.md").read_text()


# ---------------------------------------------------------------------------------------------
# A cluster of separate processes on loopback.


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(condition, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


@pytest.fixture
def processes(request, tmp_path):
    """Starts processes in their own session; kills every one of them (by process group) at the end."""
    started = []

    def start(args, name):
        log = (tmp_path / f"{name}.log").open("w")
        p = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        started.append(p)
        return p

    def kill(p):
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10)

    def cleanup():
        for p in reversed(started):
            try:
                kill(p)
            except ProcessLookupError:
                pass

    request.addfinalizer(cleanup)
    start.kill = kill
    return start


def scheduler_accepts(port):
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.5):
            return True
    except OSError:
        return False


@pytest.mark.closed_loop
def test_sweep_on_separate_scheduler_survives_a_killed_worker(tmp_path, processes):
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    processes([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], "scheduler")
    wait_for(lambda: scheduler_accepts(port), 60, "the scheduler")

    def worker(name):
        return processes([str(DASK), "worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                          "--nworkers", "1", "--no-dashboard", "--name", name], name)

    first = worker("w1")
    out = tmp_path / "sweep"
    client = processes([sys.executable, "-m", "afc_drake.apps.sweep", str(ARM), "--scenario-text", SHORT,
                        "--param", "plant.friction_scale=0.5:2.0:4", "--modes", "none", "--scheduler", address,
                        "--out", str(out), "--no-progress", "--no-plots"], "afc-sweep")
    # Kill the worker (nanny and all) as soon as one run is done: it is running the next one.
    before = wait_for(lambda: read_journal(out), 120, "the first run")
    processes.kill(first)
    time.sleep(2.0)
    assert client.poll() is None  # the sweep waits for a worker; nothing is lost meanwhile
    assert read_journal(out) == before
    worker("w2")
    assert client.wait(timeout=180) == 0, (tmp_path / "afc-sweep.log").read_text()[-2000:]

    rows = read_journal(out)
    assert len(rows) == 4
    assert all(r["status"] == "ok" for r in rows.values()), [r["task_error"] for r in rows.values()]
    for run_id, row in before.items():
        assert rows[run_id] == row  # finished before the kill: kept as it was
    first_worker = {r["worker"] for r in before.values()}
    later = {r["worker"] for rid, r in rows.items() if rid not in before}
    assert len(first_worker) == 1 and later and not later & first_worker  # the rest ran on w2
    assert len(read_table(out / "runs.parquet")) == 4
