"""The rules the robot applies to each command it receives, as plain functions (no Drake).

The simulated robot (:mod:`afc_drake.lcm.robot`) runs them once per tick in its
``CommandReceiver``; a real robot's driver applies the same rules (``docs/protocol.md``).

The rules a command must pass (:func:`receive_commands`, ``docs/protocol.md``): it decodes
exactly, names the robot's joints, is finite; it is for this robot instance; it answers one of the last
``lcm.command_timeout_ticks`` statuses the robot published (sequence and utime); its currents are
plausible (within ``lcm.implausible_current_factor`` times the drive limits; within those, they
are clamped to the limits); it comes from the session the robot obeys (the first valid session
binds; the binding is released when the session has been silent for the time-out, and for
``lcm.takeover_ticks`` more only the released session may bind again); and it is
newer than that session's last command, by no more commands than statuses. Every command
received is used or counted by its reason. With no valid command for
``lcm.command_timeout_ticks`` ticks (and before the first one) the drives go to damping mode:
``i = (-damping * qdot - stiffness * (q - q_hold)) / k_nom``, holding the joints where they were
when the mode began (``lcm.hold_stiffness_nm_per_rad``; 0 for damping only).

The robot's bookkeeping (its session, the last command, the counters) is one float vector,
named by ``RECEIVER_FIELDS``, which is also its ``robot_interface`` output.
"""

import numpy as np

from afc_drake.lcm.protocol import parse_command

#: Why a received command was not used; each has a counter ``<reason>_count``.
REJECTION_REASONS = (
    "malformed",  # does not decode exactly, wrong joints or lengths, non-finite, bad session_id
    "other_robot",  # for another robot instance (robot_instance_id)
    "future",  # answers a status the robot has not published
    "stale",  # answers a status older than command_timeout_ticks
    "status_mismatch",  # status_utime is not that status's utime
    "implausible",  # a current beyond implausible_current_factor * limit
    "other_session",  # from a session other than the bound one
    "duplicate",  # not newer than the session's last command (sequence or answered status)
    "sequence_jump",  # sequence ahead of the last by more than the statuses in between
)

#: Named entries of CommandReceiver's bookkeeping (state) and ``robot_interface`` output.
RECEIVER_FIELDS = (
    "bound_session_id",  # the session obeyed, 0 for none
    "released_session_id",  # the last session released for silence, 0 for none
    "last_command_sequence",  # of the last accepted command, -1 before one
    "last_status_answered",  # status_sequence of that command, -1 before one
    "ticks_without_command",  # ticks since the last accepted command
    "damping",  # 1 in damping-only mode
    "accepted_count",  # commands that drove a tick (at most one a tick)
    "superseded_count",  # valid, but a newer valid command of the same tick drove it
    *(f"{reason}_count" for reason in REJECTION_REASONS),
    "commands_lost_count",  # gaps in the bound session's sequence
    "binding_count",  # times the robot bound to a session
    "clamped_count",  # joint currents clamped to the drive limit
    "damping_tick_count",  # ticks spent in damping-only mode
    "damping_episode_count",  # times damping-only mode was entered after a command
    "damping_entered_s",  # time the last damping-only period began, -1 if none yet
)
#: The index of each of ``RECEIVER_FIELDS`` in the bookkeeping vector.
RECEIVER_INDEX = {name: i for i, name in enumerate(RECEIVER_FIELDS)}


def initial_receiver(timeout_ticks: int) -> np.ndarray:
    """Before the first command: no session, damping only (as after ``timeout_ticks`` silent ticks)."""
    book = np.zeros(len(RECEIVER_FIELDS))
    book[RECEIVER_INDEX["last_command_sequence"]] = -1
    book[RECEIVER_INDEX["last_status_answered"]] = -1
    book[RECEIVER_INDEX["ticks_without_command"]] = timeout_ticks
    book[RECEIVER_INDEX["damping"]] = 1.0
    book[RECEIVER_INDEX["damping_entered_s"]] = -1.0
    return book


def received_total(book) -> int:
    """Commands handed to :func:`receive_commands` so far: accepted, superseded or rejected."""
    return int(sum(book[RECEIVER_INDEX[f"{name}_count"]] for name in ("accepted", "superseded", *REJECTION_REASONS)))


def damping_current(qdot, damping_nms_per_rad: float, torque_per_amp_nm, current_limit_a, *,
                    stiffness_nm_per_rad: float = 0.0, position_error_rad=0.0) -> np.ndarray:
    """Damping-mode drive law: the current of joint torque
    ``-damping * qdot - stiffness * (q - q_hold)`` (``position_error_rad = q - q_hold``), limited."""
    tau = -damping_nms_per_rad * np.asarray(qdot) - stiffness_nm_per_rad * np.asarray(position_error_rad)
    return np.clip(tau / torque_per_amp_nm, -current_limit_a, current_limit_a)


def command_rejection(msg, book, *, robot_instance_id: int, status_sequence: int, utime_of, current_limit_a,
                      implausible_factor: float, timeout_ticks: int, takeover_ticks: int = 0):
    """``(reason, text)`` if the decoded, well-formed command ``msg`` is not to be used now, else None.

    ``robot_instance_id``: this robot's; ``utime_of(s)``: the utime the robot published with status ``s``."""
    if msg.robot_instance_id != robot_instance_id:
        return "other_robot", f"for robot instance {msg.robot_instance_id}, this one is {robot_instance_id}"
    age = status_sequence - msg.status_sequence
    if age < 0:
        return "future", f"answers status {msg.status_sequence}, the robot is at {status_sequence}"
    if age > timeout_ticks:
        return "stale", f"answers status {msg.status_sequence}, {age} ticks old (limit {timeout_ticks})"
    if msg.status_utime != utime_of(msg.status_sequence):
        return "status_mismatch", (f"status_utime {msg.status_utime} is not status {msg.status_sequence}'s "
                                   f"{utime_of(msg.status_sequence)}")
    current = msg.motor_current_a
    if np.any(np.abs(current) > implausible_factor * current_limit_a):
        joint = int(np.argmax(np.abs(current) / current_limit_a))
        return "implausible", (f"current {current[joint]:.4g} A on joint {joint} is beyond "
                               f"{implausible_factor:g} x its limit {current_limit_a[joint]:.4g} A")
    bound = book[RECEIVER_INDEX["bound_session_id"]]
    if bound == 0:
        released = book[RECEIVER_INDEX["released_session_id"]]
        ticks_since_release = book[RECEIVER_INDEX["ticks_without_command"]] + 1 - timeout_ticks  # this tick included
        reserved = ticks_since_release < takeover_ticks
        if released != 0 and msg.session_id != released and reserved:
            return "other_session", (f"session {msg.session_id}: the robot keeps itself for session {int(released)} "
                                     f"for {takeover_ticks} ticks after releasing it")
        return None  # binds
    if msg.session_id != bound:
        return "other_session", f"session {msg.session_id}, the robot obeys session {int(bound)}"
    last_seq, last_status = book[RECEIVER_INDEX["last_command_sequence"]], book[RECEIVER_INDEX["last_status_answered"]]
    if msg.sequence <= last_seq or msg.status_sequence <= last_status:
        return "duplicate", (f"sequence {msg.sequence} answering status {msg.status_sequence}; the last accepted "
                             f"was {int(last_seq)} answering {int(last_status)}")
    if msg.sequence - last_seq > msg.status_sequence - last_status:
        return "sequence_jump", (f"sequence {msg.sequence} is {msg.sequence - last_seq:.0f} after the last "
                                 f"accepted, over {msg.status_sequence - last_status:.0f} statuses")
    return None


def receive_commands(book, held_current, messages, *, robot_instance_id: int, status_sequence: int, utime_of,
                     time_s: float, joint_names, current_limit_a, implausible_factor: float, timeout_ticks: int,
                     takeover_ticks: int = 0):
    """One robot tick of the command link.

    ``messages``: the command bytes received for this tick, in arrival order. Each is checked
    (module docstring); the newest accepted one sets the held current (clamped to the limits).
    Returns (new book, new held current, list of ``(kind, text)`` events: a rejection reason,
    ``"clamped"``, ``"bound"``, ``"damping"`` or ``"active"``).
    """
    book = np.array(book, float)
    held = np.array(held_current, float)
    limit = np.asarray(current_limit_a, float)
    events = []
    accepted = False
    for data in messages:
        msg, problem = parse_command(data, joint_names)
        rejection = ("malformed", problem) if problem is not None else command_rejection(
            msg, book, robot_instance_id=robot_instance_id, status_sequence=status_sequence, utime_of=utime_of,
            current_limit_a=limit,
            implausible_factor=implausible_factor, timeout_ticks=timeout_ticks, takeover_ticks=takeover_ticks)
        if rejection is not None:
            book[RECEIVER_INDEX[f"{rejection[0]}_count"]] += 1
            events.append(rejection)
            continue
        if book[RECEIVER_INDEX["bound_session_id"]] == 0:
            book[RECEIVER_INDEX["bound_session_id"]] = msg.session_id
            book[RECEIVER_INDEX["binding_count"]] += 1
            events.append(("bound", f"obeying controller session {msg.session_id}"))
        elif book[RECEIVER_INDEX["last_command_sequence"]] >= 0:
            book[RECEIVER_INDEX["commands_lost_count"]] += msg.sequence - book[RECEIVER_INDEX["last_command_sequence"]] - 1
        current = msg.motor_current_a
        clamped = np.abs(current) > limit
        if clamped.any():
            book[RECEIVER_INDEX["clamped_count"]] += int(clamped.sum())
            events.append(("clamped", f"command {msg.sequence}: {int(clamped.sum())} current(s) clamped to the limit"))
        held = np.clip(current, -limit, limit)
        book[RECEIVER_INDEX["last_command_sequence"]] = msg.sequence
        book[RECEIVER_INDEX["last_status_answered"]] = msg.status_sequence
        book[RECEIVER_INDEX["superseded_count"]] += accepted  # the previous accepted one of this tick
        accepted = True
    if accepted:
        book[RECEIVER_INDEX["accepted_count"]] += 1
        book[RECEIVER_INDEX["ticks_without_command"]] = 0
    else:
        book[RECEIVER_INDEX["ticks_without_command"]] += 1
    damping = book[RECEIVER_INDEX["ticks_without_command"]] >= timeout_ticks
    if damping and not book[RECEIVER_INDEX["damping"]]:
        book[RECEIVER_INDEX["damping_entered_s"]] = time_s
        book[RECEIVER_INDEX["damping_episode_count"]] += 1
        events.append(("damping", f"no valid command for {int(book[RECEIVER_INDEX['ticks_without_command']])} ticks: damping "
                                  f"only; session {int(book[RECEIVER_INDEX['bound_session_id']])} released"))
    elif not damping and book[RECEIVER_INDEX["damping"]]:
        events.append(("active", "valid command: leaving damping-only mode"))
    if damping:  # the session that went silent no longer holds the robot
        if book[RECEIVER_INDEX["bound_session_id"]] != 0:
            book[RECEIVER_INDEX["released_session_id"]] = book[RECEIVER_INDEX["bound_session_id"]]
        book[RECEIVER_INDEX["bound_session_id"]] = 0
        book[RECEIVER_INDEX["damping_tick_count"]] += 1
    book[RECEIVER_INDEX["damping"]] = 1.0 if damping else 0.0
    return book, held, events


def simulated_utime(sequence: int, period_s: float) -> int:
    """The simulated robot's status utime of tick ``sequence``: its time in microseconds."""
    return round(sequence * period_s * 1e6)
