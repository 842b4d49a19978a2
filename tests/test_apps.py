"""The console programs as a user meets them: shipped scenarios by name, bad folders and files,
Ctrl-C, the compile notice, Meshcat's binding, the summary table.

The Ctrl-C tests send SIGINT to a real ``afc-simulate`` subprocess once it says it is simulating.
"""

import json
import logging
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from afc_drake import jit
from afc_drake.analysis.logs import load_log
from afc_drake.analysis.summary import summary_table
from afc_drake.apps import common
from afc_drake.apps import simulate as simulate_app
from afc_drake.robot import resources
from afc_drake.scenario import ScenarioError, load_scenario

REPO = Path(__file__).resolve().parent.parent


# ------------------------------------------------------------------------------------------------
# Shipped scenarios and input checks (fast: they fail before any diagram is built).


def test_shipped_scenarios_are_found_by_name_and_match_the_repository_files():
    names = resources.scenario_names()
    assert {"squat", "manipulator_3dof", "identification", "squat_lcm"} <= set(names)
    for name in names:
        assert resources.scenario_path(name).read_text() == (REPO / "diagrams" / f"{name}.yaml").read_text()
    assert resources.scenario_path("diagrams/squat.yaml") == Path("diagrams/squat.yaml")


def test_an_unknown_scenario_name_lists_the_shipped_ones():
    with pytest.raises(resources.ResourceError, match="'sqaut' is neither a file nor a shipped scenario; shipped: .*squat"):
        resources.scenario_path("sqaut")
    with pytest.raises(resources.ResourceError, match="missing.yaml does not exist"):
        resources.scenario_path("missing.yaml")


def test_list_prints_every_shipped_scenario(capsys):
    assert simulate_app.simulate_main(["--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == resources.scenario_names()
    assert all(len(line.split()) > 1 for line in lines)  # each with its description


def test_the_robot_models_ship_with_the_package():
    models_dir = resources.models_dir()
    assert (models_dir / "package.xml").is_file()
    assert (models_dir / "reemc_c" / "reemc_c.urdf").is_file()
    assert (models_dir / "arm3dof" / "robot.yaml").is_file()


@pytest.mark.parametrize("make_bad, message", [
    (lambda tmp: tmp / "a_file", "is a file, not a folder"),
    (lambda tmp: tmp / "a_file" / "below", "lies under .* which is a file, not a folder"),
])
def test_out_naming_a_file_exits_2_with_a_message(tmp_path, capsys, make_bad, message):
    (tmp_path / "a_file").write_text("x")
    with pytest.raises(SystemExit) as exit_info:
        simulate_app.simulate_main(["squat", "--out", str(make_bad(tmp_path)), "--no-meshcat"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --out: ")
    assert __import__("re").search(message, err)


def test_an_empty_scenario_file_is_an_error_not_a_default_run(tmp_path, capsys):
    empty = tmp_path / "empty.yaml"
    empty.write_text("# only a comment\n")
    with pytest.raises(ScenarioError, match="empty.yaml: the scenario file is empty"):
        load_scenario(empty)
    with pytest.raises(SystemExit) as exit_info:
        simulate_app.simulate_main([str(empty), "--out", str(tmp_path / "out")])
    assert exit_info.value.code == 2
    assert "the scenario file is empty" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_summary_table_prints_yes_no_and_scaled_units():
    metrics = {"scenario": "squat", "complete": True, "fell": False, "com_z_rmse_m": 0.000235,
               "base_tilt_max_rad": 0.0013, "ekf_position_rmse_m": None}
    table = summary_table(metrics, baseline={"fell": True, "com_z_rmse_m": 0.00729}, baseline_label="none")
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]] for line in table.splitlines()[2:]}
    assert rows["fell"] == ["", "no", "yes"]
    assert rows["CoM z RMSE"] == ["mm", "0.235", "7.29"]
    assert rows["base tilt max"] == ["mrad", "1.3", ""]
    assert "EKF position RMSE" not in rows  # null in every run: left out
    assert "False" not in table and "True" not in table


# ------------------------------------------------------------------------------------------------
# The compile notice.


def test_uncached_kernels_sees_a_kernel_before_its_first_compile(tmp_path, monkeypatch, caplog):
    module = tmp_path / "afc_test_kernel_module.py"
    module.write_text(textwrap.dedent("""
        from afc_drake.jit import kernel

        @kernel
        def twice(x):
            return 2.0 * x
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(jit, "_KERNELS", [])
    import afc_test_kernel_module  # noqa: PLC0415

    if os.environ.get("NUMBA_DISABLE_JIT") == "1":
        assert jit.uncached_kernels() == []
        return
    assert jit.uncached_kernels() == ["twice"]
    with caplog.at_level(logging.INFO, logger="afc_drake.jit"):
        jit.announce_compilation()
    assert "first run on this machine: compiling 1 of 1 kernels" in caplog.text
    assert afc_test_kernel_module.twice(1.5) == 3.0  # compiled and cached now
    assert jit.uncached_kernels() == []
    # A checkout that rewrites the module unchanged (newer time, same text): numba keeps its
    # cache, and so the notice says nothing.
    later = module.stat().st_mtime + 100.0
    os.utime(module, (later, later))
    assert jit.uncached_kernels() == []
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="afc_drake.jit"):
        jit.announce_compilation()
    assert caplog.text == ""


# ------------------------------------------------------------------------------------------------
# Meshcat and Drake's warnings.


def test_the_replay_meshcat_listens_on_localhost_only():
    psutil = pytest.importorskip("psutil")
    before = {c.laddr for c in psutil.Process().net_connections(kind="tcp") if c.status == psutil.CONN_LISTEN}
    meshcat = simulate_app.start_meshcat("localhost")
    listening = [c.laddr for c in psutil.Process().net_connections(kind="tcp")
                 if c.status == psutil.CONN_LISTEN and c.laddr not in before]
    assert "localhost" in meshcat.web_url()
    assert listening, "the Meshcat server listens on no port"
    assert all(addr.ip in ("127.0.0.1", "::1") for addr in listening), listening
    del meshcat


def test_without_meshcat_flag_the_run_uses_a_localhost_meshcat_and_with_it_the_named_host(tmp_path, monkeypatch):
    hosts = []

    class FakeMeshcat:
        def __init__(self, host):
            hosts.append(host)

        def web_url(self):
            return "http://fake:7000"

    monkeypatch.setattr(simulate_app, "start_meshcat", FakeMeshcat)
    import afc_drake.simulation  # noqa: PLC0415

    def fake_run(scenario, out, *, meshcat, progress, written):
        return {"scenario": scenario.name, "complete": True, "sim_time_s": 0.0}

    monkeypatch.setattr(afc_drake.simulation, "run", fake_run)
    assert simulate_app.simulate_main(["squat", "--out", str(tmp_path / "a"), "--no-progress"]) == 0
    assert simulate_app.simulate_main(["squat", "--out", str(tmp_path / "b"), "--meshcat",
                                       "--meshcat-host", "0.0.0.0"]) == 0
    assert simulate_app.simulate_main(["squat", "--out", str(tmp_path / "c"), "--no-meshcat"]) == 0
    assert hosts == ["localhost", "0.0.0.0"]


def test_drakes_half_space_warnings_are_filtered_and_others_are_not(caplog):
    common.configure_logging()
    drake = logging.getLogger("drake")
    with caplog.at_level(logging.WARNING, logger="drake"):
        drake.warning("Meshcat does not display HalfSpace geometry (yet).")
        drake.warning("Rigid (non-deformable) half spaces are not currently supported for deformable contact; ...")
        drake.warning("something else went wrong")
    assert [r.getMessage() for r in caplog.records] == ["something else went wrong"]


# ------------------------------------------------------------------------------------------------
# Ctrl-C on a real afc-simulate.


def _afc_simulate(args, cwd):
    return subprocess.Popen([sys.executable, "-c", "import sys; from afc_drake.apps.simulate import simulate_main; "
                             "sys.exit(simulate_main())", *args],
                            cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _interrupt_on_line(process, marker: str, occurrence: int = 1, delay_s: float = 1.0, timeout_s: float = 600.0):
    """Sends SIGINT ``delay_s`` after the ``occurrence``-th stderr line containing ``marker``."""
    deadline = time.monotonic() + timeout_s
    seen, lines = 0, []
    while time.monotonic() < deadline:
        line = process.stderr.readline()
        if not line:
            break
        lines.append(line)
        if marker in line:
            seen += 1
            if seen == occurrence:
                time.sleep(delay_s)
                process.send_signal(signal.SIGINT)
                break
    out, err = process.communicate(timeout=timeout_s)
    return process.returncode, out, "".join(lines) + err


@pytest.mark.closed_loop
def test_ctrl_c_stops_the_run_and_keeps_what_was_simulated(tmp_path):
    out = tmp_path / "squat"
    process = _afc_simulate(["squat", "--out", str(out), "--no-progress", "--no-meshcat"], cwd=tmp_path)
    code, stdout, stderr = _interrupt_on_line(process, "simulating squat")
    assert code == 130, stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr
    assert stderr.count("interrupted at t =") == 1
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["complete"] is False
    assert 0.0 < metrics["sim_time_s"] < metrics["duration_s"] == 14.0
    log = load_log(out / "log.npz")
    assert log["time_s"][-1] == pytest.approx(metrics["sim_time_s"], abs=0.01)
    assert np.isfinite(log["joint_position_rad"]).all()
    assert (out / "scenario.json").is_file() and (out / "balance.png").is_file()
    assert not (out / "fig5.png").exists() and not (out / "baseline_metrics.json").exists()


@pytest.mark.closed_loop
def test_ctrl_c_in_the_baseline_run_leaves_no_fig5_and_says_so(tmp_path):
    out = tmp_path / "squat"
    process = _afc_simulate(["squat", "--out", str(out), "--no-progress", "--no-meshcat",
                             "--scenario-text", "{duration: 1.0}"], cwd=tmp_path)
    code, stdout, stderr = _interrupt_on_line(process, "simulating squat", occurrence=2, delay_s=0.3)
    assert code == 130, stderr
    assert "Traceback" not in stderr
    assert "the baseline run (compensator none) was interrupted" in stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["complete"] is False
    assert metrics["sim_time_s"] == pytest.approx(1.0)  # the main run was whole
    assert 0.0 <= metrics["baseline_interrupted_at_s"] < 1.0
    assert not (out / "fig5.png").exists() and not (out / "baseline_metrics.json").exists()
