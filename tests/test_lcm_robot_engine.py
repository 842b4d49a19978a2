"""``afc-lcm-robot --engine``: the choice of the robot's physics, and the errors it gives."""

import sys

import pytest

from afc_drake.apps.common import EXIT_USAGE
from afc_drake.apps.lcm_robot import robot_main
from afc_drake.lcm.robot import ENGINES, EngineUnavailable, make_robot_station
from afc_drake.scenario import load_scenario


def test_an_unknown_engine_is_refused_by_name(capsys):
    with pytest.raises(SystemExit) as exit_:
        robot_main(["squat_lcm", "--engine", "bullet"])
    assert exit_.value.code == EXIT_USAGE
    assert "invalid choice: 'bullet'" in capsys.readouterr().err
    assert ENGINES == ("drake", "mujoco")
    with pytest.raises(ValueError, match="engine must be one of"):
        make_robot_station(load_scenario("diagrams/squat_lcm.yaml"), "bullet")


def test_engine_mujoco_without_the_package_exits_2_saying_how_to_install_it(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco: ModuleNotFoundError
    for name in ("afc_drake.plant.mujoco_station", "afc_drake.plant.mujoco_model"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    with pytest.raises(EngineUnavailable, match=r"pip install 'afc_drake\[mujoco\]'"):
        make_robot_station(load_scenario("diagrams/squat_lcm.yaml"), "mujoco")
    code = robot_main(["squat_lcm", "--engine", "mujoco", "--scenario-text", "{lcm: {url: 'memq://'}}",
                       "--out", str(tmp_path / "robot")])
    assert code == EXIT_USAGE
    err = capsys.readouterr().err
    assert "error: --engine mujoco needs the Python package 'mujoco'" in err and "Traceback" not in err
