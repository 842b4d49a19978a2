"""afc-compare without simulating: `afc_drake.simulation.run` is replaced by a fake that writes a
synthetic log, so what is checked is compare's own work (one run per mode and no baseline,
the table, the overlays, the command line, Ctrl-C)."""

import json
from types import SimpleNamespace

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import pytest
from PIL import Image
from pydrake.multibody.plant import MultibodyPlant

from afc_drake import simulation
from afc_drake.analysis.metrics import relative_to_soles, true_end_effector_positions
from afc_drake.apps import compare as compare_mod
from afc_drake.apps.common import EXIT_FAILED, EXIT_INTERRUPTED
from afc_drake.friction.compensator import LUGRE_MODES as COMPENSATOR_MODES
from afc_drake.robot import models, resources
from afc_drake.scenario import load_scenario

T = np.linspace(0.0, 2.0, 401)
#: Synthetic z error amplitude of each mode (m): none's 17 mm against the oracle's 0.03 mm.
ARM_ERROR_M = {"none": 17e-3, "coulomb_viscous": 5e-3, "first_order": 1e-4, "hosm": 3e-5, "oracle": 3e-5}


def arm_log(mode):
    plant = MultibodyPlant(0.0)
    models.add_robot(plant, "arm3dof")
    plant.Finalize()
    q = np.column_stack([0 * T, -0.6 + 0.2 * np.sin(np.pi * T), 1.2 + 0 * T])
    X = np.hstack([q, np.zeros_like(q)])
    true_z = true_end_effector_positions(plant, "arm3dof", {"ground_truth_state_si": X})[:, 2]
    z_d = true_z - ARM_ERROR_M[mode] * np.sin(2 * np.pi * T)
    theta = np.zeros((len(T), 6))
    if mode in ("first_order", "hosm"):
        theta[:, :3] = np.array([0.0, 3.5, 2.8]) * (1 - np.exp(-5 * T))[:, None]
    return {
        "time_s": T,
        "ground_truth_state_si": X,
        "controller_ee_position_m": np.column_stack([0 * T, 0 * T, true_z]),
        "controller_ee_position_desired_m": np.column_stack([0 * T, 0 * T, z_d]),
        "controller_theta_hat_si": theta,
        "commanded_torque_nm": np.ones((len(T), 3)) * (1 + list(ARM_ERROR_M).index(mode)),
    }


class FakeRun:
    """Stands in for `simulation.run`: records each call, writes metrics.json and log.npz."""

    def __init__(self, interrupt_in=None, raise_in=None, error_in=None):
        self.calls = []
        self.interrupt_in, self.raise_in, self.error_in = interrupt_in, raise_in, error_in

    def __call__(self, scenario, out_dir, *, meshcat=None, progress=True, plots=True, written=None):
        mode = scenario.controller.compensator
        self.calls.append(SimpleNamespace(mode=mode, baseline=scenario.logging.baseline_compensator,
                                          duration=scenario.duration, seed=scenario.random_seed,
                                          name=scenario.name, plots=plots))
        if mode == self.raise_in:
            raise KeyboardInterrupt
        out_dir.mkdir(parents=True, exist_ok=True)
        complete = mode != self.interrupt_in
        metrics = {"scenario": scenario.name, "sim_time_s": 2.0 if complete else 0.75,
                   "wall_time_s": 1.0, "complete": complete, "fell": mode == "none",
                   "z_rmse_m": ARM_ERROR_M[mode] / np.sqrt(2), "z_rmse_per_period_m": [0.02, 0.01],
                   "error": "RuntimeError: the solver diverged" if mode == self.error_in else None}
        (out_dir / "metrics.json").write_text(json.dumps(metrics))
        np.savez(out_dir / "log.npz", **arm_log(mode))
        if written is not None:
            written += [out_dir / "metrics.json", out_dir / "log.npz"]
        return metrics


@pytest.fixture
def fake_run(monkeypatch):
    def install(**kwargs):
        fake = FakeRun(**kwargs)
        monkeypatch.setattr(simulation, "run", fake)
        return fake

    return install


def squat():
    scenario = load_scenario(resources.scenario_path("squat"))
    assert scenario.logging.baseline_compensator == "none"  # the squat asks for a baseline run
    return scenario


def test_one_run_per_mode_and_no_baseline_run(tmp_path, fake_run):
    fake = fake_run()
    results = compare_mod.compare(squat(), list(COMPENSATOR_MODES), tmp_path, progress=False, plots=False)
    assert [c.mode for c in fake.calls] == list(COMPENSATOR_MODES)  # 5 runs for 5 modes, not 9
    assert {c.baseline for c in fake.calls} == {""}
    assert list(json.loads((tmp_path / "comparison.json").read_text())) == list(COMPENSATOR_MODES)
    assert list(results) == list(COMPENSATOR_MODES)


def test_table_says_yes_and_no_not_python_booleans():
    table = compare_mod.comparison_table({"none": {"fell": True, "com_z_rmse_m": 0.0071},
                                          "hosm": {"fell": False, "com_z_rmse_m": 0.0002}})
    assert "False" not in table and "True" not in table
    assert "| none | yes | 7.1 |" in table and "| hosm | no | 0.2 |" in table


def test_arm_overlay_shows_the_oracle_next_to_none_on_a_log_scale(tmp_path, fake_run, monkeypatch):
    fake_run()
    closed = []
    original = plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: (closed.append(fig), original(fig)))
    scenario = load_scenario(resources.scenario_path("manipulator_3dof"))
    compare_mod.compare(scenario, ["none", "hosm", "oracle"], tmp_path, progress=False, plots=True)
    for name in ("comparison_z_error", "comparison_torque"):
        assert (tmp_path / f"{name}.pdf").read_bytes().startswith(b"%PDF")
        with Image.open(tmp_path / f"{name}.png") as image:
            assert round(min(image.info["dpi"])) >= 200
    z_fig = next(f for f in closed if isinstance(f, matplotlib.figure.Figure) and len(f.axes) == 3)
    error_axes = z_fig.axes[1]
    assert error_axes.get_yscale() == "log"
    low, high = error_axes.get_ylim()
    curves = {line.get_label(): line.get_ydata() for line in error_axes.get_lines()}
    assert set(curves) == {"none", "hosm", "oracle"}
    # none's ~12 mm running RMS and the oracle's ~0.02 mm both lie inside the axis.
    assert low < np.median(curves["oracle"]) < 0.05 and high > np.median(curves["none"]) > 5


def test_humanoid_com_error_overlay(tmp_path, monkeypatch):
    """comparison_com_error: e_z of each mode as balance_plots computes it (Fig. 5c)."""
    plant = MultibodyPlant(0.0)
    models.add_robot(plant, "reemc_c")
    plant.Finalize()
    context = plant.CreateDefaultContext()
    models.standing_positions(plant, context, "reemc_c", hip_pitch_rad=-0.3, knee_rad=0.6)
    x0 = np.concatenate([plant.GetPositions(context), np.zeros(plant.num_velocities())])
    t = np.linspace(0, 1, 21)
    X = np.tile(x0, (len(t), 1))
    _, com = relative_to_soles(plant, "reemc_c", X)
    logs = {}
    for mode, offset in (("none", 8e-3), ("hosm", 2e-4)):
        reference = np.zeros((len(t), 9))
        reference[:, :3] = com
        reference[:, 2] -= offset
        logs[mode] = {"time_s": t, "ground_truth_state_si": X, "controller_com_reference_si": reference,
                      "commanded_torque_nm": np.ones((len(t), 12))}
    closed = []
    original = plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: (closed.append(fig), original(fig)))
    written = compare_mod.plot_overlays(squat(), logs, tmp_path)
    assert {p.name for p in written} == {"comparison_com_error.png", "comparison_com_error.pdf",
                                         "comparison_torque.png", "comparison_torque.pdf"}
    fig = next(f for f in closed if isinstance(f, matplotlib.figure.Figure) and "CoM" in f.axes[0].get_ylabel())
    lines = {line.get_label(): line.get_ydata() for line in fig.axes[0].get_lines() if not line.get_label().startswith("_")}
    np.testing.assert_allclose(lines["none"], 8.0, atol=1e-9)
    np.testing.assert_allclose(lines["hosm"], 0.2, atol=1e-9)


def test_cli_shipped_name_repeated_scenario_text_and_the_files_line(tmp_path, fake_run, capsys):
    fake = fake_run()
    out = tmp_path / "cmp"
    code = compare_mod.main(["manipulator_3dof", "--modes", "none,hosm", "--out", str(out), "--no-plots",
                             "--no-progress", "--scenario-text", "{duration: 3.0, random_seed: 7}",
                             "--scenario-text", "{duration: 2.0}"])
    assert code == 0
    assert [(c.mode, c.duration, c.seed, c.plots) for c in fake.calls] == [("none", 2.0, 7, False), ("hosm", 2.0, 7, False)]
    captured = capsys.readouterr()
    assert "| none | yes |" in captured.out and "False" not in captured.out
    last = captured.err.strip().splitlines()[-1]
    assert "overlay" not in last
    assert last == (f"wrote in {out}/: comparison.json, comparison.md; "
                    "hosm/: log.npz, metrics.json; none/: log.npz, metrics.json")
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()) == [
        "comparison.json", "comparison.md", "hosm/log.npz", "hosm/metrics.json", "none/log.npz", "none/metrics.json"]


def test_modes_help_lists_the_modes():
    text = compare_mod.build_parser().format_help()
    for mode in COMPENSATOR_MODES:
        assert mode in text


def test_out_naming_a_file_exits_2_with_a_message(tmp_path, fake_run, capsys):
    fake = fake_run()
    afile = tmp_path / "a_file"
    afile.write_text("x")
    with pytest.raises(SystemExit) as exit_info:
        compare_mod.main(["manipulator_3dof", "--modes", "none", "--out", str(afile)])
    assert exit_info.value.code == 2
    assert "--out" in capsys.readouterr().err and not fake.calls


def test_unknown_mode_exits_2(fake_run, capsys):
    with pytest.raises(SystemExit) as exit_info:
        compare_mod.main(["manipulator_3dof", "--modes", "none,magic"])
    assert exit_info.value.code == 2 and "magic" in capsys.readouterr().err


def test_ctrl_c_stops_after_the_interrupted_mode_and_writes_what_was_done(tmp_path, fake_run, capsys):
    fake = fake_run(interrupt_in="hosm")
    code = compare_mod.main(["manipulator_3dof", "--modes", "none,hosm,oracle", "--out", str(tmp_path),
                             "--no-progress"])
    assert code == EXIT_INTERRUPTED == 130
    assert [c.mode for c in fake.calls] == ["none", "hosm"]  # oracle never started
    results = json.loads((tmp_path / "comparison.json").read_text())
    assert list(results) == ["none", "hosm"] and results["hosm"]["complete"] is False
    table = (tmp_path / "comparison.md").read_text()
    assert "| hosm (interrupted at 0.75 s) |" in table
    assert "Interrupted (Ctrl-C) in mode hosm at 0.75 s; not run: oracle." in table
    assert not list(tmp_path.glob("comparison_*.png"))  # no overlays of a partial comparison
    err = capsys.readouterr().err.strip().splitlines()
    assert sum("interrupted" in line for line in err) == 1
    assert err[-1].startswith("afc-compare: interrupted in mode hosm at t = 0.75 s")


def test_a_mode_whose_simulation_stopped_on_an_error_fails_the_program(tmp_path, fake_run, capsys):
    fake = fake_run(error_in="hosm")
    code = compare_mod.main(["manipulator_3dof", "--modes", "none,hosm,oracle", "--out", str(tmp_path),
                             "--no-progress", "--no-plots"])
    assert code == EXIT_FAILED == 1 and [c.mode for c in fake.calls] == ["none", "hosm", "oracle"]
    assert "mode(s) hosm stopped on an error (RuntimeError: the solver diverged)" in capsys.readouterr().err


def test_ctrl_c_outside_the_simulation_loop(tmp_path, fake_run, capsys):
    fake = fake_run(raise_in="hosm")
    code = compare_mod.main(["manipulator_3dof", "--modes", "none,hosm,oracle", "--out", str(tmp_path),
                             "--no-progress", "--no-plots"])
    assert code == EXIT_INTERRUPTED
    assert [c.mode for c in fake.calls] == ["none", "hosm"]
    assert list(json.loads((tmp_path / "comparison.json").read_text())) == ["none"]
    assert "Interrupted (Ctrl-C); not run: hosm, oracle." in (tmp_path / "comparison.md").read_text()
    assert capsys.readouterr().err.strip().splitlines()[-1].startswith("afc-compare: interrupted before mode hosm")
