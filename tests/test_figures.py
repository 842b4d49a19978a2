"""The figures: PNG >= 200 dpi with a PDF beside it, legends outside the data, fonts >= 8 pt,
Fig. 5 (e)/(f) named and explained, no flat theta panels in non-adaptive modes, and 12
joints the plant check tells apart. Synthetic logs (no simulation)."""

from types import SimpleNamespace

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.text import Text
from PIL import Image
from pydrake.multibody.plant import MultibodyPlant

from afc_drake.analysis import balance_plots, figures, identification_plots, plots
from afc_drake.robot import models, resources
from afc_drake.robot.description import describe
from afc_drake.scenario import load_scenario

REEMC = describe("reemc_c")
ARM = describe("arm3dof")

T = np.linspace(0.0, 2.0, 101)


@pytest.fixture
def drawn(monkeypatch):
    """The figures the plotting code closes (after saving them), in order, still drawable."""
    closed = []
    original = plt.close

    def record(fig=None):
        if isinstance(fig, matplotlib.figure.Figure):
            closed.append(fig)
        original(fig)

    monkeypatch.setattr(plt, "close", record)
    return closed


def check_saved(paths):
    """Every PNG has a PDF beside it; the PNG says >= 200 dpi; the PDF is a PDF."""
    pngs = [p for p in paths if p.suffix == ".png"]
    assert pngs and len(paths) == 2 * len(pngs)
    for png in pngs:
        assert png.is_file() and png.with_suffix(".pdf") in paths
        with Image.open(png) as image:
            assert image.format == "PNG"
            dpi = image.info["dpi"]  # from the pHYs chunk, pixels per metre: 200 dpi reads 199.9996
            assert round(min(dpi)) == figures.PNG_DPI >= 200
        assert png.with_suffix(".pdf").read_bytes().startswith(b"%PDF")


def agg_renderer(fig):
    """A renderer of ``fig`` after drawing it (pyplot.close left it a bare canvas)."""
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


def check_layout(fig):
    """No visible text under 8 pt; no axes legend overlaps any axes with data in it."""
    renderer = agg_renderer(fig)
    small = [(t.get_text(), t.get_fontsize()) for t in fig.findobj(Text)
             if t.get_visible() and t.get_text().strip() and t.get_fontsize() < figures.MIN_FONT_PT]
    assert not small, small
    data_axes = [ax for ax in fig.axes if ax.lines or ax.collections]
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is None:
            continue
        box = legend.get_window_extent(renderer)
        for other in data_axes:
            assert not box.overlaps(other.get_window_extent(renderer)), (
                f"legend of {ax.get_title() or ax.get_ylabel()!r} over the axes "
                f"{other.get_title() or other.get_ylabel()!r}")


def test_save_figure_writes_png_at_200_dpi_and_a_pdf(tmp_path):
    fig, ax = plt.subplots(figsize=(4.0, 3.0))
    ax.plot([0, 1], [0, 1])
    written = figures.save_figure(fig, tmp_path / "x.png")
    assert written == [tmp_path / "x.png", tmp_path / "x.pdf"]
    check_saved(written)
    with Image.open(written[0]) as image:  # tight bounding box: close to 4 x 3 in at 200 dpi
        width, height = image.size
    assert 0.8 * 800 < width <= 800 + 40 and 0.8 * 600 < height <= 600 + 40
    assert not plt.fignum_exists(fig.number)


@pytest.fixture(scope="module")
def humanoid():
    plant = MultibodyPlant(0.0)
    info = models.add_robot(plant, "reemc_c")
    plant.Finalize()
    context = plant.CreateDefaultContext()
    models.standing_positions(plant, context, "reemc_c", hip_pitch_rad=-0.3, knee_rad=0.6)
    q0 = plant.GetPositions(context)
    return SimpleNamespace(plant=plant, joint_names=info.joint_names,
                           robot=SimpleNamespace(floating=True, description=describe("reemc_c"))), q0


def humanoid_log(station, q0, *, theta_s=0.09, seed=0):
    plant = station.plant
    rng = np.random.default_rng(seed)
    n = len(station.joint_names)
    X = np.tile(np.concatenate([q0, np.zeros(plant.num_velocities())]), (len(T), 1))
    X[:, 6] -= 0.04 * (1 - np.cos(np.pi * T)) / 2  # the pelvis goes down (a squat, rigidly)
    from afc_drake.analysis.metrics import relative_to_soles

    _, com = relative_to_soles(plant, "reemc_c", X)
    reference = np.zeros((len(T), 9))
    reference[:, :3] = com + 1e-3 * np.sin(3 * T)[:, None]
    joint_v = 0.3 * np.sin(np.pi * T)[:, None] * np.ones(n)
    theta = np.zeros((len(T), 2 * n))
    theta[:, :n] = 12.0 * (1 - np.exp(-T))[:, None]
    theta[:, n:] = theta_s * (1 - np.exp(-T))[:, None]
    forces = np.zeros((len(T), 7))
    forces[:, 2] = forces[:, 5] = 420.0
    forces[:, 6] = 8
    return {
        "time_s": T,
        "ground_truth_state_si": X,
        "controller_com_reference_si": reference,
        "joint_position_rad": rng.normal(size=(len(T), n)),
        "joint_velocity_radps": joint_v,
        "commanded_torque_nm": rng.normal(size=(len(T), n)),
        "ground_truth_friction_torque_nm": 6 * np.tanh(joint_v / 0.02),
        "controller_compensation_torque_nm": 6 * np.tanh(joint_v / 0.03),
        "controller_theta_hat_si": theta,
        "sole_contact_forces_n": forces,
    }


def squat(**controller):
    scenario = load_scenario(resources.scenario_path("squat"))
    for key, value in controller.items():
        setattr(scenario.controller, key, value)
    return scenario


def test_plant_check_tells_the_twelve_joints_apart(tmp_path, humanoid, drawn):
    station, q0 = humanoid
    written = figures.plot_plant_check(humanoid_log(station, q0), station, tmp_path)
    check_saved(written)
    (fig,) = drawn
    check_layout(fig)
    lines = fig.axes[0].get_lines()
    assert len(lines) == 12
    styles = {(matplotlib.colors.to_hex(line.get_color()), str(line.get_linestyle())) for line in lines}
    assert len(styles) == 12, "two joints share colour and line style"
    left = [line for line in lines[:6]]
    right = [line for line in lines[6:]]
    assert {line.get_linestyle() for line in left} == {"-"} and {line.get_linestyle() for line in right} == {"--"}
    assert [line.get_color() for line in left] == [line.get_color() for line in right]
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert [label.split()[0] for label in labels] == list(REEMC.joint_names)
    assert "leg_left_3_joint (hip pitch)" in labels


def test_fig5_names_its_joint_and_explains_the_theta_s_bound(tmp_path, humanoid, drawn):
    station, q0 = humanoid
    log = humanoid_log(station, q0)
    baseline = humanoid_log(station, q0, seed=1)
    written = balance_plots.plot_fig5(squat(), log, station, tmp_path, baseline)
    assert written[0] == tmp_path / "fig5.png"
    check_saved(written)
    (fig,) = drawn
    check_layout(fig)
    (_, ax_tv), (_, ax_tc), (_, ax_ts) = np.reshape(fig.axes, (3, 2))
    for ax in (ax_tv, ax_tc, ax_ts):  # the single-joint panels name their joint
        assert balance_plots.fig5_joint(describe("reemc_c")) in ax.get_title(loc="left") + ax.get_ylabel()
    # (f): theta_s ~0.09 against its Eq. (10-11) bound sigma_1 alpha_01 / alpha_0 = 5 * 7 / 5.5.
    bound = 5.0 * 7.0 / 5.5
    assert ax_ts.get_ylim()[1] < bound  # not drawn: it would flatten theta_s to a line at zero
    legend = ax_ts.get_legend()
    texts = " ".join(t.get_text() for t in legend.get_texts()) + " " + legend.get_title().get_text()
    texts = " ".join(texts.split())
    assert f"{bound:.3g}" in texts and "off scale" in texts
    assert "not a target" in texts and "damping D" in texts
    # (e): the stiction bound is on the scale of theta_c and drawn, dashed, labelled.
    dashed = [line for line in ax_tc.get_lines() if line.get_linestyle() == "--"]
    assert len(dashed) == 1 and dashed[0].get_ydata()[0] == pytest.approx(7.0)
    assert "not identified" in " ".join(ax_tc.get_legend().get_title().get_text().split())


@pytest.mark.parametrize("mode", ["none", "coulomb_viscous", "oracle"])
def test_fig5_non_adaptive_modes_say_so_instead_of_flat_theta(tmp_path, humanoid, drawn, mode):
    station, q0 = humanoid
    log = humanoid_log(station, q0, theta_s=0.0)
    log["controller_theta_hat_si"][:] = 0.0
    balance_plots.plot_fig5(squat(compensator=mode), log, station, tmp_path, humanoid_log(station, q0))
    (fig,) = drawn
    (_, _), (_, ax_tc), (_, ax_ts) = np.reshape(fig.axes, (3, 2))
    for ax in (ax_tc, ax_ts):
        assert not ax.get_lines()
        assert any("no adaptation in this mode" in t.get_text() and mode in t.get_text() for t in ax.texts)


def test_balance_plot_legends_outside_and_pdf(tmp_path, humanoid, drawn):
    station, q0 = humanoid
    written = balance_plots.plot_balance(squat(state_source="ground_truth"), humanoid_log(station, q0),
                                         station, tmp_path)
    assert {p.name for p in written} == {"balance.png", "balance.pdf", "plant_check.png", "plant_check.pdf"}
    check_saved(written)
    for fig in drawn:
        check_layout(fig)


def arm_station():
    return SimpleNamespace(plant=None, joint_names=ARM.joint_names, robot=SimpleNamespace(floating=False, description=ARM))


@pytest.mark.parametrize("mode,rows", [("hosm", 4), ("none", 2), ("oracle", 2)])
def test_arm_task_theta_panels_only_when_adapting(tmp_path, drawn, mode, rows):
    scenario = load_scenario(resources.scenario_path("manipulator_3dof"))
    scenario.controller.compensator = mode
    station = arm_station()
    n = len(station.joint_names)
    z_d = 0.23 + 0.05 * (1 - np.cos(np.pi * T))
    log = {
        "time_s": T,
        "controller_ee_position_m": np.column_stack([0 * T, 0 * T, z_d + 1e-4 * np.sin(5 * T)]),
        "controller_ee_position_desired_m": np.column_stack([0 * T, 0 * T, z_d]),
        "controller_theta_hat_si": np.tile(np.linspace(0, 1, 2 * n), (len(T), 1)),
        "joint_position_rad": np.tile(np.arange(n), (len(T), 1)) * 0.1,
        "commanded_torque_nm": np.ones((len(T), n)),
        "ground_truth_friction_torque_nm": np.ones((len(T), n)),
    }
    written = plots.plot_arm_task(scenario, log, station, tmp_path)
    check_saved(written)
    arm_fig, check_fig = drawn
    assert len(arm_fig.axes) == rows
    if rows == 2:
        assert "no adaptation in this mode" in arm_fig._suptitle.get_text()
    for fig in drawn:
        check_layout(fig)


def test_torque_velocity_map_pdf_and_legend_outside(tmp_path, drawn):
    v = np.linspace(-0.5, 0.5, 200)
    fits = [SimpleNamespace(joint=f"leg_left_{k}_joint", coulomb_nm=3.0, viscous_nms_per_rad=2.0,
                            lugre_coulomb_nm=3.0, lugre_stiction_nm=4.0, lugre_stribeck_velocity_radps=0.05,
                            lugre_viscous_nms_per_rad=2.0) for k in range(1, 5)]
    maps = {f.joint: (v, 3 * np.sign(v) + 2 * v) for f in fits}
    truth = {f.joint: (lambda x: 3 * np.sign(x) + 2 * x) for f in fits}
    written = identification_plots.plot_torque_velocity_maps(maps, fits, tmp_path, truth)
    assert written[0] == tmp_path / "torque_velocity_map.png"
    check_saved(written)
    (fig,) = drawn
    check_layout(fig)
    renderer = agg_renderer(fig)
    (legend,) = fig.legends
    box = legend.get_window_extent(renderer)
    assert not any(box.overlaps(ax.get_window_extent(renderer)) for ax in fig.axes if ax.lines)


def test_model_adaptation_figure_shows_both_com_errors(tmp_path, humanoid, drawn):
    """``model_adaptation.png``: six panels, the last with the CoM height error two ways, in mm:
    the true CoM's displacement from where it stood against the squat profile (here the robot
    stays put, its CoM over the soles, while the profile goes 8 cm down in 2 s: the error ends at
    +80 mm) and the true CoM against the model's reference (here 1 mm sin(3t) below it)."""
    from afc_drake.analysis import model_plots
    from afc_drake.analysis.metrics import relative_to_soles

    station, q0 = humanoid
    log = humanoid_log(station, q0)
    n = len(station.joint_names)
    log[model_plots.BODY_KEY] = np.tile([40.0, 0.0, 0.0, 0.1], (len(T), 1))
    log["controller_model_torque_factors_unitless"] = np.ones((len(T), n))
    log["controller_model_friction_parameters_si"] = np.ones((len(T), 2 * n))
    scenario = squat()
    scenario.controller.reference.start_delay_s = 0.0  # the log (2 s) is the first half cycle
    written = model_plots.plot_model_adaptation(scenario, log, station, tmp_path)
    assert {p.name for p in written} == {"model_adaptation.png", "model_adaptation.pdf"}
    check_saved(written)
    (fig,) = drawn
    check_layout(fig)
    panel = fig.axes[5]
    assert panel.get_ylabel() == "CoM z error [mm]"
    moved, against = (line.get_ydata() for line in panel.get_lines()[:2])
    com = relative_to_soles(station.plant, "reemc_c", log["ground_truth_state_si"])[1]
    np.testing.assert_allclose(com - com[0], 0.0, atol=1e-12)  # a rigid descent: the soles go down too
    assert moved[-1] == pytest.approx(1e3 * scenario.controller.reference.depth_m, abs=1e-6)
    assert moved[len(T) // 2] == pytest.approx(0.5 * moved[-1], rel=1e-3)  # the blend's middle
    np.testing.assert_allclose(against, -np.sin(3 * T), atol=1e-9)


def robot_log(station, q0):
    """A balance log as the LCM controller writes it: no ground truth; the controller's state
    estimate and desired wrenches instead."""
    log = humanoid_log(station, q0)
    log["controller_state_estimate_si"] = log["ground_truth_state_si"]
    wrenches = np.zeros((len(T), 12))
    wrenches[:, 2] = wrenches[:, 8] = 410.0
    log["controller_desired_wrenches_si"] = wrenches
    return {k: v for k, v in log.items() if not k.startswith("ground_truth_") and k != "sole_contact_forces_n"}


def test_a_log_without_ground_truth_gets_its_figures_without_truth_curves(tmp_path, humanoid, drawn):
    """A robot's balance log (the LCM controller's): balance.png from the EKF estimate, the
    plant check without the LuGre panel and with the desired sole forces, and Fig. 5d-f alone
    (compensator.png) without the plant's friction or the bounds derived from it."""
    station, q0 = humanoid
    written = plots.plot_run(squat(), robot_log(station, q0), station, tmp_path)
    assert {p.name for p in written} == {f"{name}.{ext}" for name in ("balance", "plant_check", "compensator")
                                         for ext in ("png", "pdf")}
    check_saved(written)
    balance, check, compensator = drawn
    for fig in drawn:
        check_layout(fig)
        labels = [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]
        assert not any("truth" in label or "plant" in label for label in labels), labels
    for fig in (balance, compensator):
        assert "no ground truth" in fig._suptitle.get_text()
    assert [line.get_label() for line in balance.axes[0].get_lines()] == ["desired", "EKF estimate"]
    assert [ax.get_ylabel() for ax in check.axes] == ["joint angle [rad]", "command [N m]", "normal force [N]"]
    assert "desired F^d, left sole" in [line.get_label() for line in check.axes[2].get_lines()]
    ax_tv, ax_tc, ax_ts = compensator.axes
    assert [line.get_label() for line in ax_tv.get_lines()] == ["compensation torque (hosm)"]
    for ax in (ax_tc, ax_ts):  # theta_hat alone: no bound of the plant's friction
        assert [line.get_linestyle() for line in ax.get_lines()] == ["-"]
