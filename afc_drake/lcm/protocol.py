"""The robot's LCM messages as plain functions: build, decode strictly, check against a joint list.

Both sides use these: the controller's LCM station (:mod:`afc_drake.lcm.bridge`) and the robot
(:mod:`afc_drake.lcm.robot`). The messages and the rules built on them are documented field by
field in ``docs/protocol.md``.
"""

import math
import struct
from collections import namedtuple
from functools import lru_cache
from io import BytesIO
from typing import Optional

import numpy as np

from afc_drake.lcm.lcmtypes import afc_robot_command_t, afc_robot_status_t

IMU_AXES = 3

#: Session ids and robot instance ids are in [1, SESSION_ID_LIMIT): below 2^53, so that they are
#: exact as float64 (both sides keep their bookkeeping in Drake state vectors).
SESSION_ID_LIMIT = 2**53

#: (field, expected length or None for ``num_joints``) of each message's float arrays.
STATUS_ARRAYS = (
    ("joint_position_rad", None),
    ("joint_velocity_rad_per_s", None),
    ("motor_current_a", None),
    ("imu_angular_velocity_rad_per_s", IMU_AXES),
    ("imu_linear_acceleration_m_per_s2", IMU_AXES),
)
COMMAND_ARRAYS = (("motor_current_a", None),)

# Byte offsets of fixed header fields (after the 8-byte fingerprint), for the cheap look at a
# command's answered status that the robot's round-trip timing needs (not a validation).
_COMMAND_STATUS_OFFSET = 8 + 8 + 8 + 8  # fingerprint, robot_instance_id, session_id, sequence


def strict_decode(lcm_type, data: bytes):
    """``(msg, problem)``: ``data`` decoded as ``lcm_type``, or None and why not (another type,
    truncated, or bytes left over after the message)."""
    buf = BytesIO(data)
    if buf.read(8) != lcm_type._get_packed_fingerprint():
        return None, f"not an {lcm_type.__name__} (fingerprint)"
    try:
        msg = lcm_type._decode_one(buf)
    except Exception as e:  # noqa: BLE001  (struct.error, UnicodeError, MemoryError, ...)
        return None, f"not an {lcm_type.__name__} ({type(e).__name__}: truncated or corrupt)"
    extra = len(data) - buf.tell()
    if extra:
        return None, f"{extra} bytes after the end of the {lcm_type.__name__}"
    return msg, None


def joint_message_problem(msg, joint_names, arrays) -> Optional[str]:
    """Why ``msg`` cannot be used (wrong joint names, wrong lengths, non-finite), or None."""
    n = len(joint_names)
    if msg.num_joints != n:
        return f"num_joints is {msg.num_joints}, expected {n}"
    if tuple(msg.joint_names) != tuple(joint_names):
        wrong = [f"{a!r}!={b!r}" for a, b in zip(msg.joint_names, joint_names) if a != b]
        return f"joint_names differ from the robot's: {', '.join(wrong[:3])}"
    for name, size in arrays:
        values = getattr(msg, name)
        expected = n if size is None else size
        if len(values) != expected:
            return f"{name} has {len(values)} values, expected {expected}"
        if not all(map(math.isfinite, values)):  # plain floats: faster than NumPy for a dozen
            return f"{name} has non-finite values"
    return None


def session_id_problem(session_id: int, what: str = "session_id") -> Optional[str]:
    """Why ``session_id`` is not a controller session's (or, with ``what``, a robot instance
    id), or None."""
    if not 0 < session_id < SESSION_ID_LIMIT:
        return f"{what} {session_id} is outside [1, 2^53)"
    return None


def command_problem(msg, joint_names) -> Optional[str]:
    """:func:`joint_message_problem` of a command, plus its session id's range."""
    return session_id_problem(msg.session_id) or joint_message_problem(msg, joint_names, COMMAND_ARRAYS)


# ------------------------------------------------------------------------------------------
# The fast path: a message carrying exactly the robot's joints has a fixed byte layout.

#: A status as the controller uses it: the header fields and [q, qdot, i, gyro, accel] (SI).
StatusView = namedtuple("StatusView", "robot_instance_id utime sequence bound_session_id damping measurements")
#: A command as the robot uses it (field names as in ``afc_robot_command_t``).
CommandView = namedtuple(
    "CommandView", "robot_instance_id session_id sequence status_sequence status_utime utime motor_current_a")


class JointLayout:
    """The bytes of an ``lcm_type`` message that carries exactly ``joint_names``.

    LCM encodes a message as its fingerprint, its leading string fields (``leading``: the
    status's robot name, fixed for one robot), the fixed fields (``header``, a ``struct`` format
    ending with ``num_joints``), the joint names (length-prefixed, NUL-terminated) and the float
    arrays, big-endian. For a fixed robot and joint list all of it but the values is known in
    advance, so a message is decoded by comparing the names' bytes and reading the doubles in
    one call, and encoded by joining pre-built bytes: faster than the generated code, on a
    control loop's path. A message that does not fit the layout is left to the generated
    decoder, which says what is wrong with it (:func:`parse_status`, :func:`parse_command`).
    """

    def __init__(self, lcm_type, header: str, joint_names, arrays, leading=()):
        self.lcm_type = lcm_type
        self.joint_names = tuple(joint_names)
        n = len(self.joint_names)
        self._fingerprint = lcm_type._get_packed_fingerprint() + _lcm_strings(leading)
        self._header = struct.Struct(header)
        names = _lcm_strings(self.joint_names)
        self._names = names
        self._names_start = len(self._fingerprint) + self._header.size
        self._values_start = self._names_start + len(names)
        self.sizes = [n if size is None else size for _, size in arrays]
        self.array_names = [name for name, _ in arrays]
        self.count = sum(self.sizes)
        self.size = self._values_start + 8 * self.count

    def decode(self, data: bytes):
        """``(header fields without num_joints, float64 values)``, or None if ``data`` does not
        have this layout."""
        if (len(data) != self.size or not data.startswith(self._fingerprint)
                or data[self._names_start:self._values_start] != self._names):
            return None
        header = self._header.unpack_from(data, len(self._fingerprint))
        if header[-1] != len(self.joint_names):
            return None
        values = np.frombuffer(data, dtype=">f8", count=self.count, offset=self._values_start).astype(float)
        return header[:-1], values

    def encode(self, header, values) -> bytes:
        return b"".join((self._fingerprint, self._header.pack(*header, len(self.joint_names)), self._names,
                         np.asarray(values, dtype=">f8").tobytes()))

    def non_finite_array(self, values) -> Optional[str]:
        """The name of the first array of ``values`` holding a non-finite value, or None."""
        if np.isfinite(values).all():
            return None
        start = 0
        for name, size in zip(self.array_names, self.sizes):
            if not np.isfinite(values[start:start + size]).all():
                return name
            start += size
        return None


def _lcm_strings(texts) -> bytes:
    """LCM's encoding of a sequence of strings: each length-prefixed (with its NUL) and NUL-terminated."""
    return b"".join(struct.pack(">I", len(e) + 1) + e + b"\0" for e in (t.encode() for t in texts))


@lru_cache(maxsize=16)
def status_layout(robot_name: str, joint_names: tuple) -> JointLayout:
    return JointLayout(afc_robot_status_t, ">qqqqbi", joint_names, STATUS_ARRAYS, leading=(robot_name,))


@lru_cache(maxsize=16)
def command_layout(joint_names: tuple) -> JointLayout:
    return JointLayout(afc_robot_command_t, ">qqqqqqi", joint_names, COMMAND_ARRAYS)


_STATUS_FINGERPRINT = afc_robot_status_t._get_packed_fingerprint()


def status_identity(data: bytes):
    """``(robot_name, robot_instance_id)`` read from the head of a status's bytes without
    decoding the rest, or None if the bytes are not the head of an ``afc_robot_status_t``.
    It validates nothing else: the controller's look at whose status it is."""
    if not data.startswith(_STATUS_FINGERPRINT) or len(data) < 12:
        return None
    (length,) = struct.unpack_from(">I", data, 8)
    end = 12 + length
    if length < 1 or len(data) < end + 8 or data[end - 1] != 0:
        return None
    try:
        name = data[12:end - 1].decode("utf-8")
    except UnicodeDecodeError:
        return None
    return name, struct.unpack_from(">q", data, end)[0]


def parse_status(data: bytes, robot_name: str, joint_names):
    """``(StatusView, None)`` for a usable status of the robot ``robot_name`` with its
    ``joint_names``, else ``(None, why not)`` (the checks of :func:`decode_joint_message`, and
    the robot name)."""
    layout = status_layout(robot_name, tuple(joint_names))
    fast = layout.decode(data)
    if fast is None:
        msg, problem = strict_decode(afc_robot_status_t, data)
        if problem is None and msg.robot_name != robot_name:
            problem = f"robot_name is {msg.robot_name!r}, expected {robot_name!r}"
        if problem is None:
            problem = joint_message_problem(msg, joint_names, STATUS_ARRAYS)
        if problem is not None:
            return None, problem
        return StatusView(msg.robot_instance_id, msg.utime, msg.sequence, msg.bound_session_id, bool(msg.damping),
                          status_measurements(msg)), None
    (instance, utime, sequence, bound, damping), values = fast
    bad = layout.non_finite_array(values)
    if bad is not None:
        return None, f"{bad} has non-finite values"
    return StatusView(instance, utime, sequence, bound, damping != 0, values), None


def parse_command(data: bytes, joint_names):
    """``(CommandView, None)`` for a well-formed command of the robot's ``joint_names`` (exact
    decoding, names, lengths, finite, session id range), else ``(None, why not)``."""
    layout = command_layout(tuple(joint_names))
    fast = layout.decode(data)
    if fast is None:
        msg, problem = strict_decode(afc_robot_command_t, data)
        if problem is None:
            problem = command_problem(msg, joint_names)
        if problem is not None:
            return None, problem
        return CommandView(msg.robot_instance_id, msg.session_id, msg.sequence, msg.status_sequence,
                           msg.status_utime, msg.utime, np.asarray(msg.motor_current_a, float)), None
    header, values = fast
    view = CommandView(*header, values)
    problem = session_id_problem(view.session_id)
    if problem is not None:
        return None, problem
    if layout.non_finite_array(values) is not None:
        return None, "motor_current_a has non-finite values"
    return view, None


def encode_status(robot_name: str, robot_instance_id: int, utime: int, sequence: int, joint_names, measurements,
                  *, bound_session_id: int = 0, damping: bool = False) -> bytes:
    """The bytes of :func:`make_status` (``measurements``: [q, qdot, i, gyro, accel]), fast."""
    return status_layout(robot_name, tuple(joint_names)).encode(
        (int(robot_instance_id), int(utime), int(sequence), int(bound_session_id), 1 if damping else 0), measurements)


def encode_command(robot_instance_id: int, session_id: int, sequence: int, status_sequence: int, status_utime: int,
                   joint_names, current, *, utime: int = 0) -> bytes:
    """The bytes of :func:`make_command`, fast."""
    return command_layout(tuple(joint_names)).encode(
        (int(robot_instance_id), int(session_id), int(sequence), int(status_sequence), int(status_utime),
         int(utime)), current)


def status_measurements(msg) -> np.ndarray:
    """[q (n), qdot (n), i (n), gyro (3), accel (3)] of a status, SI units."""
    return np.concatenate([np.asarray(getattr(msg, name), float) for name, _ in STATUS_ARRAYS])


def make_status(robot_name: str, robot_instance_id: int, utime: int, sequence: int, joint_names, q, v, current,
                gyro, accel, *, bound_session_id: int = 0, damping: bool = False) -> afc_robot_status_t:
    msg = afc_robot_status_t()
    msg.robot_name, msg.robot_instance_id = str(robot_name), int(robot_instance_id)
    msg.utime, msg.sequence = int(utime), int(sequence)
    msg.bound_session_id, msg.damping = int(bound_session_id), bool(damping)
    msg.num_joints = len(joint_names)
    msg.joint_names = list(joint_names)
    msg.joint_position_rad = [float(x) for x in q]
    msg.joint_velocity_rad_per_s = [float(x) for x in v]
    msg.motor_current_a = [float(x) for x in current]
    msg.imu_angular_velocity_rad_per_s = [float(x) for x in gyro]
    msg.imu_linear_acceleration_m_per_s2 = [float(x) for x in accel]
    return msg


def make_command(robot_instance_id: int, session_id: int, sequence: int, status_sequence: int, status_utime: int,
                 joint_names, current, *, utime: int = 0) -> afc_robot_command_t:
    msg = afc_robot_command_t()
    msg.robot_instance_id = int(robot_instance_id)
    msg.session_id, msg.sequence = int(session_id), int(sequence)
    msg.status_sequence, msg.status_utime, msg.utime = int(status_sequence), int(status_utime), int(utime)
    msg.num_joints = len(joint_names)
    msg.joint_names = list(joint_names)
    msg.motor_current_a = [float(x) for x in current]
    return msg


def answered_status(data: bytes, robot_instance_id: Optional[int] = None):
    """``(status_sequence, status_utime)`` read from a command's header without decoding it, or
    None if the bytes are too short, of another type, or (with ``robot_instance_id``) for another
    robot instance. For timing only: it validates nothing else."""
    if len(data) < _COMMAND_STATUS_OFFSET + 16 or data[:8] != afc_robot_command_t._get_packed_fingerprint():
        return None
    if robot_instance_id is not None and struct.unpack_from(">q", data, 8)[0] != robot_instance_id:
        return None
    return struct.unpack_from(">qq", data, _COMMAND_STATUS_OFFSET)


def tick_index(time_s: float, period_s: float) -> int:
    """Tick number of a time on the grid ``k * period_s``."""
    return int(round(time_s / period_s))
