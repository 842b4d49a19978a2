"""The committed Python LCM types are what lcm-gen makes of lcmtypes/*.lcm, and round-trip."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from afc_drake.lcm.bridge import make_command, make_status
from afc_drake.lcm.lcmtypes import afc_robot_command_t, afc_robot_status_t

ROOT = Path(__file__).resolve().parent.parent
SOURCES = sorted((ROOT / "lcmtypes").glob("*.lcm"))
GENERATED = ROOT / "afc_drake" / "lcm" / "lcmtypes"


def lcm_gen() -> str:
    exe = shutil.which("lcm-gen") or str(Path(sys.executable).parent / "lcm-gen")
    if not Path(exe).exists():
        pytest.skip("lcm-gen not installed (it ships with the PyPI lcm package)")
    return exe


def test_generated_python_matches_the_lcm_sources(tmp_path):
    assert [p.stem for p in SOURCES] == ["afc_robot_command_t", "afc_robot_status_t"]
    subprocess.run([lcm_gen(), "-p", "--ppath", str(tmp_path), *map(str, SOURCES)], check=True)
    fresh = sorted(p.name for p in tmp_path.glob("*.py"))
    committed = sorted(p.name for p in GENERATED.glob("*.py") if p.name != "__init__.py")
    assert fresh == committed
    for name in fresh:
        assert (tmp_path / name).read_text() == (GENERATED / name).read_text(), f"{name}: regenerate with lcm-gen"


def test_messages_round_trip_exactly():
    names = ("a_joint", "b_joint")
    status = make_status(1_234_567, 42, names, [0.1, -0.2], [1e-9, 3.0], [0.5, -7.25], [1, 2, 3], [0, 0, -9.81])
    back = afc_robot_status_t.decode(status.encode())
    assert (back.utime, back.sequence, back.num_joints) == (1_234_567, 42, 2)
    assert tuple(back.joint_names) == names
    assert list(back.joint_velocity_rad_per_s) == [1e-9, 3.0]  # doubles: no rounding
    assert list(back.imu_linear_acceleration_m_per_s2) == [0, 0, -9.81]
    command = make_command(5, 6, 42, names, [1.5, -2.0])
    back = afc_robot_command_t.decode(command.encode())
    assert (back.sequence, back.status_sequence, list(back.motor_current_a)) == (6, 42, [1.5, -2.0])
    with pytest.raises(ValueError):  # the fingerprint tells the two types apart
        afc_robot_command_t.decode(status.encode())
