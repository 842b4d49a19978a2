"""The committed Python LCM types are what lcm-gen makes of lcmtypes/*.lcm; they round-trip; the
fast codec of the control loops writes and reads the same bytes; the protocol page names the
current fingerprints."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from afc_drake.lcm.lcmtypes import afc_robot_command_t, afc_robot_status_t
from afc_drake.lcm.protocol import (
    answered_status,
    encode_command,
    encode_status,
    make_command,
    make_status,
    parse_command,
    parse_status,
    status_identity,
)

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
    status = make_status("a_robot", 2**53 - 1, 1_234_567, 42, names, [0.1, -0.2], [1e-9, 3.0], [0.5, -7.25],
                         [1, 2, 3], [0, 0, -9.81], bound_session_id=2**52 + 1, damping=True)
    back = afc_robot_status_t.decode(status.encode())
    assert (back.robot_name, back.robot_instance_id) == ("a_robot", 2**53 - 1)
    assert (back.utime, back.sequence, back.num_joints) == (1_234_567, 42, 2)
    assert (back.bound_session_id, back.damping) == (2**52 + 1, True)
    assert tuple(back.joint_names) == names
    assert list(back.joint_velocity_rad_per_s) == [1e-9, 3.0]  # doubles: no rounding
    assert list(back.imu_linear_acceleration_m_per_s2) == [0, 0, -9.81]
    command = make_command(9, 77, 6, 42, 1_234_567, names, [1.5, -2.0], utime=5)
    back = afc_robot_command_t.decode(command.encode())
    assert (back.robot_instance_id, back.session_id, back.sequence, back.status_sequence, back.status_utime,
            back.utime) == (9, 77, 6, 42, 1_234_567, 5)
    assert list(back.motor_current_a) == [1.5, -2.0]
    with pytest.raises(ValueError):  # the fingerprint tells the two types apart
        afc_robot_command_t.decode(status.encode())


NAMES = tuple(f"leg_{side}_{i}_joint" for side in ("left", "right") for i in range(1, 7))
ROBOT = "reemc_c"


def test_the_fast_codec_writes_and_reads_the_generated_bytes():
    rng = np.random.default_rng(0)
    x = rng.normal(size=3 * 12 + 6)
    generated = make_status(ROBOT, 11, 99, 7, NAMES, x[:12], x[12:24], x[24:36], x[36:39], x[39:],
                            bound_session_id=5, damping=True).encode()
    assert encode_status(ROBOT, 11, 99, 7, NAMES, x, bound_session_id=5, damping=True) == generated
    view, problem = parse_status(generated, ROBOT, NAMES)
    assert problem is None and (view.robot_instance_id, view.utime, view.sequence, view.bound_session_id,
                                view.damping) == (11, 99, 7, 5, True)
    assert np.array_equal(view.measurements, x)
    assert status_identity(generated) == (ROBOT, 11)
    current = rng.normal(size=12)
    generated = make_command(2, 3, 4, 5, 6, NAMES, current, utime=8).encode()
    assert encode_command(2, 3, 4, 5, 6, NAMES, current, utime=8) == generated
    view, problem = parse_command(generated, NAMES)
    assert problem is None and view[:6] == (2, 3, 4, 5, 6, 8) and np.array_equal(view.motor_current_a, current)
    assert answered_status(generated) == answered_status(generated, 2) == (5, 6)
    assert answered_status(generated, 7) is None  # for another robot instance


def test_the_fast_codec_leaves_odd_bytes_to_the_generated_decoder_which_says_what_is_wrong():
    good = encode_command(1, 3, 4, 5, 6, NAMES, np.zeros(12))
    renamed = make_command(1, 3, 4, 5, 6, NAMES[:-1] + ("leg_right_7_joint",), np.zeros(12)).encode()
    assert "joint_names differ" in parse_command(renamed, NAMES)[1]
    assert "bytes after the end" in parse_command(good + b"\x00", NAMES)[1]
    assert "fingerprint" in parse_command(encode_status(ROBOT, 1, 0, 0, NAMES, np.zeros(42)), NAMES)[1]
    assert "non-finite" in parse_command(encode_command(1, 3, 4, 5, 6, NAMES, np.full(12, np.nan)), NAMES)[1]
    assert "session_id" in parse_command(encode_command(1, -1, 4, 5, 6, NAMES, np.zeros(12)), NAMES)[1]
    # Another robot's status: its name, read by the generated decoder (and from the head alone).
    other = encode_status("talos", 1, 0, 0, NAMES, np.zeros(42))
    assert "robot_name is 'talos', expected 'reemc_c'" in parse_status(other, ROBOT, NAMES)[1]
    assert status_identity(other) == ("talos", 1) and status_identity(other[:20]) is None
    assert status_identity(good) is None  # a command
    # A damping flag byte other than 0/1 is still a flag (as the generated decoder reads it).
    data = bytearray(encode_status(ROBOT, 1, 0, 0, NAMES, np.zeros(42), damping=True))
    data[8 + 4 + len(ROBOT) + 1 + 32] = 7  # fingerprint, robot_name, four int64 fields
    assert parse_status(bytes(data), ROBOT, NAMES)[0].damping is True


def test_the_protocol_page_names_the_current_fingerprints():
    text = (ROOT / "docs" / "protocol.md").read_text()
    for lcm_type in (afc_robot_status_t, afc_robot_command_t):
        fingerprint = f"0x{lcm_type._get_packed_fingerprint().hex()}"
        assert fingerprint in text, f"docs/protocol.md: {lcm_type.__name__}'s fingerprint is {fingerprint}"
