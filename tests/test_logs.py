"""log.npz: every signal of every shipped scenario kind has named columns with units, and
load_log reads them back by name."""

import numpy as np
import pytest

from afc_drake.analysis.logs import column_layout, load_log
from afc_drake.scenario import load_scenario
from afc_drake.simulation import simulate, write_log

SHORT = "duration: 0.05\nlogging: {baseline_compensator: ''}"


@pytest.mark.parametrize("name", ["squat", "manipulator_3dof", "identification", "humanoid_stand_check",
                                  "arm_hold_check"])
def test_every_logged_signal_has_its_columns_and_units(tmp_path, name):
    extra = "\ncontroller: {excitation: {joints: [leg_left_4_joint], seconds_per_joint: 0.05}}" if name == "identification" else ""
    scenario = load_scenario(f"diagrams/{name}.yaml", SHORT + extra)
    log, _, _, station, _ = simulate(scenario, progress=False)
    path = write_log(tmp_path / "log.npz", log, station)
    loaded = load_log(path)
    signals = [k for k, v in log.items() if np.ndim(v) == 2]
    assert len(signals) >= 5
    for key in signals:
        columns, units = loaded.columns(key), loaded.units(key)
        assert len(columns) == len(units) == np.shape(log[key])[1], key
        assert len(set(columns)) == len(columns), f"{key}: repeated column names"
        assert all(units), key
        np.testing.assert_array_equal(loaded[key], log[key])
    joint = station.joint_names[-1]
    np.testing.assert_array_equal(loaded.column("joint_position_rad", joint),
                                  log["joint_position_rad"][:, -1])
    assert loaded.units("joint_velocity_radps") == ["rad/s"] * len(station.joint_names)
    assert loaded.columns("time_s") == ["time"] and loaded.units("time_s") == ["s"]
    assert loaded["complete"] == np.bool_(True)


def test_state_columns_carry_drakes_names_and_their_units(tmp_path):
    scenario = load_scenario("diagrams/squat.yaml", SHORT)
    log, _, _, station, _ = simulate(scenario, progress=False)
    loaded = load_log(write_log(tmp_path / "log.npz", log, station))
    columns, units = loaded.columns("ground_truth_state_si"), loaded.units("ground_truth_state_si")
    assert units[columns.index("base_link_qw")] == "1"
    assert units[columns.index("base_link_z")] == "m"
    assert units[columns.index("leg_left_4_joint_q")] == "rad"
    assert units[columns.index("base_link_wx")] == "rad/s"
    assert units[columns.index("base_link_vz")] == "m/s"
    # the values sit in the named columns: the pelvis stands ~0.8 m up, the knees are bent
    assert 0.6 < loaded.column("ground_truth_state_si", "base_link_z")[0] < 1.1
    assert loaded.column("ground_truth_state_si", "leg_left_4_joint_q")[0] > 0.3
    theta = loaded.columns("controller_theta_hat_si")
    assert theta[0] == f"theta_c_{station.joint_names[0]}" and theta[-1] == f"theta_s_{station.joint_names[-1]}"
    assert loaded.units("controller_theta_hat_si")[-1] == "N m s/rad"
    assert loaded.units("sole_contact_forces_n") == ["N"] * 6 + ["1"]


def test_unknown_signals_and_columns_are_named_in_the_error():
    with pytest.raises(ValueError, match="no column layout for 'controller_mystery' \\(4 columns\\)"):
        column_layout("controller_mystery", 4, joint_names=["a", "b"], state_names=[])


def test_asking_for_a_missing_column_names_the_signal_and_its_columns(tmp_path):
    scenario = load_scenario("diagrams/manipulator_3dof.yaml", SHORT)
    log, _, _, station, _ = simulate(scenario, progress=False)
    loaded = load_log(write_log(tmp_path / "log.npz", log, station))
    with pytest.raises(KeyError, match="'joint_position_rad' has no column 'knee'; columns: \\['arm_joint_1'"):
        loaded.column("joint_position_rad", "knee")
    with pytest.raises(KeyError, match="log has no signal 'joint_angle'"):
        loaded["joint_angle"]
