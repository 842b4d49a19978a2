"""LCM hardware bridge: each side's rules, and injected faults through the real systems.

Fast tests only (the closed loops and the processes are in test_lcm_closed_loop.py). Faults go
in as raw bytes on the transport the systems listen to, built with the generated types or by
hand, never through the code under test; each test asserts the counters and that nothing
non-finite or beyond the drive limits reached the drives.
"""

import numpy as np
import pytest

from afc_drake.lcm.bridge import (
    LINK_FIELDS,
    ControllerRefused,
    LcmControllerLoop,
    allowed_jump,
    command_currents,
    initial_link,
    link_step,
    make_lcm_station,
)
from afc_drake.lcm.protocol import make_command, make_status
from afc_drake.lcm.robot import LcmRobot
from afc_drake.lcm.robot_rules import (
    RECEIVER_FIELDS,
    REJECTION_REASONS,
    damping_current,
    initial_receiver,
    receive_commands,
    received_total,
    simulated_utime,
)
from afc_drake.lcm.transport import Transport
from afc_drake.robot.description import describe
from afc_drake.scenario import ScenarioError, load_scenario
from afc_drake.simulation import make_station

REEMC = describe("reemc_c")

JOINTS = ("j1", "j2")
ROBOT = "test_robot"  # the robot of the pure-function tests
INSTANCE = 7  # its instance id
L = {name: i for i, name in enumerate(LINK_FIELDS)}
R = {name: i for i, name in enumerate(RECEIVER_FIELDS)}
STAND = "diagrams/stand_lcm.yaml"
T = 0.005


def status(seq, q=(0.1, 0.2), names=JOINTS, robot=ROBOT, instance=INSTANCE, **kw):
    zeros = [0.0] * len(q)
    return make_status(robot, instance, seq * 5000, seq, names, q, zeros, zeros, [0, 0, 0], [0, 0, 9.81],
                       **kw).encode()


def arrived(*statuses, at=0.0):
    """(bytes, arrival_s) pairs, one period apart from ``at``."""
    return [(data, at + i * T) for i, data in enumerate(statuses)]


def step(book, messages, last=b""):
    return link_step(book, messages, last, JOINTS, 3, T, ROBOT)


# ------------------------------------------------------------------------------------------
# Controller side: the status link.


def test_link_accepts_a_valid_status_and_holds_its_measurements():
    book, meas, used, events = step(initial_link(3), arrived(status(0, bound_session_id=7, damping=True)))
    assert meas is not None and np.allclose(meas[:2], [0.1, 0.2])
    assert book[L["link_ok"]] == 1 and book[L["last_sequence"]] == 0 and events == []
    assert (book[L["bound_session_id"]], book[L["robot_damping"]], book[L["last_utime"]]) == (7, 1, 0)
    assert used == status(0, bound_session_id=7, damping=True)


@pytest.mark.parametrize("data, why", [
    (b"\x00garbage", "not an afc_robot_status_t"),
    (status(1) + b"\x00" * 16, "16 bytes after the end"),
    (status(1)[:-3], "truncated"),
    (status(1, names=("j1", "other")), "joint_names"),
    (status(1, q=(0.1, 0.2, 0.3), names=("j1", "j2", "j3")), "num_joints"),
    (status(1, q=(np.nan, 0.2)), "joint_position_rad has non-finite"),
])
def test_link_rejects_and_counts_malformed_statuses(data, why):
    book, _, last, _ = step(initial_link(3), arrived(status(0)))
    book, meas, _, events = step(book, arrived(data, at=T), last)
    assert meas is None and why in events[0]
    assert book[L["malformed_count"]] == 1 and book[L["last_sequence"]] == 0


def test_link_rejects_a_replayed_older_status_and_ignores_a_resent_one():
    book, last = initial_link(3), b""
    for seq in (0, 1, 2):
        book, _, last, _ = step(book, arrived(status(seq), at=seq * T), last)
    book, meas, _, events = step(book, arrived(status(2), status(1, q=(9.0, 9.0)), at=3 * T), last)
    assert meas is None and "not after" in events[0]
    assert (book[L["resent_count"]], book[L["out_of_sequence_count"]], book[L["last_sequence"]]) == (1, 1, 2)


def test_a_status_re_sent_within_one_batch_counts_as_resent_not_out_of_sequence():
    """A robot waiting for its first command re-sends status 0; two copies can arrive in the
    controller's first batch."""
    book, meas, _, events = step(initial_link(3), arrived(status(0), status(0), status(0)))
    assert meas is not None and events == []
    assert (book[L["accepted_count"]], book[L["resent_count"]], book[L["out_of_sequence_count"]]) == (1, 2, 0)


def test_link_uses_the_newest_of_a_burst_and_counts_every_status_of_it():
    burst = [status(seq, q=(seq, seq)) for seq in range(1, 41)]
    book, _, last, _ = step(initial_link(3), arrived(status(0)))
    garbage = [b"\x07" * n for n in range(1, 6)]
    messages = arrived(*burst[:20], *garbage, *burst[20:], at=T)
    book, meas, _, _ = step(book, messages, last)
    assert np.allclose(meas[:2], [40, 40])  # the newest
    assert (book[L["accepted_count"]], book[L["superseded_count"]], book[L["malformed_count"]]) == (2, 39, 5)
    assert book[L["missed_count"]] == 0  # all of them were received
    used = sum(book[L[f"{k}_count"]] for k in ("accepted", "superseded", "resent", "malformed", "out_of_sequence",
                                               "sequence_jump"))
    assert used == 1 + len(messages)


def test_an_absurd_status_sequence_is_rejected_and_does_not_lock_the_link_out():
    book, last = initial_link(3), b""
    for seq in (0, 1):
        book, _, last, _ = step(book, arrived(status(seq), at=seq * T), last)
    book, meas, _, events = step(book, arrived(status(10**15), at=2 * T), last)
    assert meas is None and book[L["sequence_jump_count"]] == 1 and "wall time" in events[0]
    book, meas, _, _ = step(book, arrived(status(2), at=2.1 * T), last)
    assert meas is not None and book[L["last_sequence"]] == 2
    # A real gap is accepted: 1 s of lost statuses after 1 s of wall time.
    book, meas, _, _ = step(book, arrived(status(202), at=2.1 * T + 1.0), last)
    assert meas is not None and book[L["missed_count"]] == 199
    assert allowed_jump(1.0, -1.0, T, 3) == np.inf and allowed_jump(0.0101, 0.0, T, 3) == 3 + 4


def test_link_binds_the_first_instance_of_its_robot_and_counts_others_as_foreign():
    other_robot = status(0, robot="other_robot", instance=99)  # another robot's name (its own joints, say)
    twin = status(0, q=(5.0, 5.0), instance=8)  # the same robot name, another instance
    book, meas, last, events = step(initial_link(3), arrived(other_robot, status(0), twin))
    assert np.allclose(meas[:2], [0.1, 0.2]) and book[L["robot_instance_id"]] == INSTANCE
    assert (book[L["foreign_count"]], book[L["malformed_count"]], book[L["accepted_count"]]) == (2, 0, 1)
    assert len(events) == 1 and "ignoring the statuses of robot 'other_robot' instance 99" in events[0]
    book, meas, _, events = step(book, arrived(status(1, q=(5.0, 5.0), instance=8), status(1), at=T), last)
    assert np.allclose(meas[:2], [0.1, 0.2]) and book[L["foreign_count"]] == 3 and events == []
    assert book[L["out_of_sequence_count"]] == 0 and book[L["last_sequence"]] == 1


def test_link_with_an_instance_id_takes_only_that_instance():
    book, meas, _, _ = link_step(initial_link(3), arrived(status(0), status(0, instance=8)), b"", JOINTS, 3, T,
                                 ROBOT, 8)
    assert book[L["robot_instance_id"]] == 8 and book[L["foreign_count"]] == 1 and book[L["accepted_count"]] == 1


def test_link_goes_stale_after_more_than_three_ticks_and_recovers():
    book, _, last, _ = step(initial_link(3), arrived(status(0)))
    ok = []
    for _ in range(5):
        book, _, last, _ = step(book, [], last)
        ok.append(book[L["link_ok"]])
    assert ok == [1, 1, 1, 0, 0]  # stale once older than 3 ticks
    assert book[L["stale_tick_count"]] == 2
    book, _, _, events = step(book, arrived(status(9), at=0.05), last)
    assert book[L["link_ok"]] == 1 and "recovered" in events[-1] and book[L["missed_count"]] == 8


def test_commands_are_zero_when_the_link_is_not_ok():
    k, i_max = np.array([10.0, 20.0]), np.array([5.0, 5.0])
    assert np.allclose(command_currents([30.0, -200.0], True, k, i_max), [3.0, -5.0])  # limited
    assert np.allclose(command_currents([30.0, -200.0], False, k, i_max), 0.0)
    assert np.allclose(command_currents([np.nan, 40.0], True, k, i_max), [0.0, 2.0])


def test_lcm_station_has_the_simulated_station_measurement_ports():
    scenario = load_scenario(STAND, "lcm: {url: 'memq://'}")
    lcm_station = make_lcm_station(scenario).diagram
    sim = make_station(scenario).diagram
    measurements = {sim.get_output_port(i).get_name() for i in range(sim.num_output_ports())}
    measurements = {m for m in measurements if not m.startswith("ground_truth_")}
    ours = {lcm_station.get_output_port(i).get_name() for i in range(lcm_station.num_output_ports())}
    assert measurements == {"joint_position", "joint_velocity", "motor_current", "imu_angular_velocity",
                            "imu_linear_acceleration"}
    assert measurements <= ours and not any(o.startswith("ground_truth_") for o in ours)
    inputs = {lcm_station.get_input_port(i).get_name() for i in range(lcm_station.num_input_ports())}
    assert inputs == {"joint_torque", "received_statuses"}


# ------------------------------------------------------------------------------------------
# Robot side: the command rules.

I_MAX = np.array([2.0, 2.0])
RULES = dict(joint_names=JOINTS, current_limit_a=I_MAX, implausible_factor=1.5, timeout_ticks=3,
             robot_instance_id=INSTANCE,
             utime_of=lambda s: simulated_utime(s, T))


def command(seq, answers, current=(1.0, -1.0), names=JOINTS, session=11, utime=None, instance=INSTANCE):
    status_utime = simulated_utime(answers, T) if utime is None else utime
    return make_command(instance, session, seq, answers, status_utime, names, current).encode()


def receive(book, held, messages, tick):
    return receive_commands(book, held, messages, status_sequence=tick, time_s=tick * T, **RULES)


def bound_robot():
    """A receiver that obeys session 11 after its command 1 answering status 0."""
    book, held, events = receive(initial_receiver(3), np.zeros(2), [command(1, 0, (1.0, -2.5))], 0)
    assert ("bound", "obeying controller session 11") in events
    return book, held


def test_robot_starts_in_damping_mode_and_stays_there_until_a_valid_command():
    book, held = initial_receiver(3), np.zeros(2)
    assert book[R["damping"]] == 1 and book[R["bound_session_id"]] == 0
    for tick in range(5):  # no command: never a tick of held (zero) current
        book, held, events = receive(book, held, [], tick)
        assert book[R["damping"]] == 1 and not any(kind == "active" for kind, _ in events)
    assert book[R["damping_episode_count"]] == 0  # start-up is not an episode
    book, held, events = receive(book, held, [command(1, 5)], 5)
    assert book[R["damping"]] == 0 and ("active", "valid command: leaving damping-only mode") in events


def test_a_stray_command_for_another_instance_does_not_bind_a_robot_waiting_to_start():
    book, held, events = receive(initial_receiver(3), np.zeros(2), [command(1, 0, instance=8)], 0)
    assert [kind for kind, _ in events] == ["other_robot"] and book[R["other_robot_count"]] == 1
    assert (book[R["bound_session_id"]], book[R["damping"]], book[R["accepted_count"]]) == (0, 1, 0)


def test_robot_accepts_clamps_and_binds_the_first_session():
    book, held = bound_robot()
    assert np.allclose(held, [1.0, -2.0]) and book[R["clamped_count"]] == 1 and book[R["damping"]] == 0
    assert (book[R["bound_session_id"]], book[R["binding_count"]], book[R["accepted_count"]]) == (11, 1, 1)


@pytest.mark.parametrize("data, reason", [
    (b"junk", "malformed"),
    (command(2, 1) + b"\x00" * 16, "malformed"),  # trailing bytes
    (command(2, 1, (np.inf, 0.0)), "malformed"),
    (command(2, 1, names=("j2", "j1")), "malformed"),
    (command(2, 1, session=0), "malformed"),
    (command(2, 1, session=2**53), "malformed"),
    (command(2, 2), "future"),  # the robot is at status 1
    (command(2, 1 - 4), "stale"),
    (command(2, 1, utime=123), "status_mismatch"),
    (command(2, 1, (1e6, 0.0)), "implausible"),
    (command(2, 1, (1e300, 0.0)), "implausible"),
    (command(2, 1, (3.01, 0.0)), "implausible"),  # just beyond 1.5 x 2 A
    (command(2, 1, session=12), "other_session"),
    (command(2, 1, instance=8), "other_robot"),  # another robot instance's controller
    (command(2, 1, instance=0), "other_robot"),
    (command(1, 1), "duplicate"),  # sequence not after 1
    (command(2, 0), "duplicate"),  # answers status 0 again
    (command(3, 1), "sequence_jump"),  # 2 commands after the last, 1 status after it
    (command(10**9, 1), "sequence_jump"),
])
def test_robot_rejects_each_bad_command_by_its_reason_and_applies_nothing(data, reason):
    book, held = bound_robot()
    book2, held2, events = receive(book, held, [data], 1)
    assert np.array_equal(held2, held)
    assert [kind for kind, _ in events] == [reason]
    assert book2[R[f"{reason}_count"]] == 1 and received_total(book2) == 2
    assert book2[R["bound_session_id"]] == 11  # no lasting effect: the next real command is taken
    book3, held3, _ = receive(book2, held2, [command(2, 1, (0.5, 0.5))], 1)
    assert book3[R["accepted_count"]] == 2 and np.allclose(held3, 0.5)


def test_robot_counts_every_command_of_a_burst_of_40_and_uses_the_newest():
    book, held = bound_robot()
    copies = [command(2, 1, (0.3, 0.3))] * 10  # one valid, nine duplicates
    garbage = [bytes([n]) * n for n in range(1, 6)]
    fresh = [command(3, 2, (0.4, 0.4))]
    others = [command(s, 2, session=99) for s in range(1, 25)]
    burst = copies + garbage + others + fresh
    assert len(burst) == 40
    book, held, _ = receive(book, held, burst, 2)
    assert np.allclose(held, 0.4)  # the newest valid one, after the garbage
    assert (book[R["superseded_count"]], book[R["duplicate_count"]], book[R["malformed_count"]],
            book[R["other_session_count"]]) == (1, 9, 5, 24)
    assert received_total(book) == 1 + 40


def test_robot_goes_damping_after_three_silent_ticks_and_releases_the_session():
    book, held = bound_robot()
    modes = []
    for tick in range(1, 5):
        book, held, _ = receive(book, held, [], tick)
        modes.append(book[R["damping"]])
    assert modes == [0, 0, 1, 1] and book[R["damping_entered_s"]] == pytest.approx(3 * T)
    assert book[R["bound_session_id"]] == 0 and book[R["damping_episode_count"]] == 1
    # A new session takes over at once: a restarted controller.
    book, held, events = receive(book, held, [command(1, 4, session=12)], 4)
    assert book[R["bound_session_id"]] == 12 and book[R["binding_count"]] == 2 and book[R["damping"]] == 0


def test_after_a_release_the_robot_keeps_itself_for_the_released_session_for_takeover_ticks():
    book, held = bound_robot()
    for tick in range(1, 4):
        book, held, _ = receive(book, held, [], tick)  # session 11 silent: released at tick 3
    assert book[R["bound_session_id"]] == 0 and book[R["released_session_id"]] == 11

    def take(book, tick, session, seq):
        return receive_commands(book, held, [command(seq, tick, session=session)], status_sequence=tick,
                                time_s=tick * T, takeover_ticks=5, **RULES)[0]

    refused = take(book, 4, 12, 1)  # a second controller, 1 tick after the release: refused
    assert refused[R["other_session_count"]] == 1 and refused[R["bound_session_id"]] == 0
    back = take(book, 4, 11, 2)  # the released one comes back at once
    assert back[R["bound_session_id"]] == 11 and back[R["binding_count"]] == 2
    for tick in range(4, 8):  # still silent: after 3 + 5 ticks another session may bind
        book, held, _ = receive(book, held, [], tick)
    assert take(book, 8, 12, 1)[R["bound_session_id"]] == 12


def test_robot_counts_commands_lost_in_transport():
    book, held = bound_robot()
    book, held, _ = receive(book, held, [command(3, 2)], 2)  # command 2 never arrived
    assert book[R["commands_lost_count"]] == 1 and book[R["accepted_count"]] == 2


def test_damping_law_opposes_motion_holds_the_pose_and_respects_the_limit():
    k, i_max = np.array([10.0, 10.0]), np.array([4.0, 4.0])
    assert np.allclose(damping_current([1.0, -100.0], 30.0, k, i_max), [-3.0, 4.0])
    i = damping_current([0.0, 0.0], 30.0, k, i_max, stiffness_nm_per_rad=100.0, position_error_rad=[0.1, -0.2])
    assert np.allclose(i, [-1.0, 2.0])


def test_lcm_config_errors_name_the_key():
    with pytest.raises(ScenarioError, match="lcm.stale_status_ticks"):
        load_scenario(STAND, "lcm: {stale_status_ticks: 0}")
    with pytest.raises(ScenarioError, match="lcm.url"):
        load_scenario(STAND, "lcm: {url: 'tcp://x'}")
    with pytest.raises(ScenarioError, match="lcm.bogus"):
        load_scenario(STAND, "lcm: {bogus: 1}")
    with pytest.raises(ScenarioError, match="lcm.implausible_current_factor"):
        load_scenario(STAND, "lcm: {implausible_current_factor: 0.5}")


def test_the_default_channels_end_in_the_robots_name_and_an_instance_id_is_checked():
    stand = load_scenario(STAND)
    assert (stand.lcm.status_channel, stand.lcm.command_channel) == ("AFC_ROBOT_STATUS_reemc_c",
                                                                     "AFC_ROBOT_COMMAND_reemc_c")
    talos = load_scenario(STAND, "plant: {robot: talos}")
    assert talos.lcm.status_channel == "AFC_ROBOT_STATUS_talos"
    mine = load_scenario(STAND, "lcm: {status_channel: MINE_S, command_channel: MINE_C}")
    assert (mine.lcm.status_channel, mine.lcm.command_channel) == ("MINE_S", "MINE_C")
    assert load_scenario(STAND, "lcm: {robot_instance_id: 42}").lcm.robot_instance_id == 42
    for bad in (-1, 2**53):
        with pytest.raises(ScenarioError, match="lcm.robot_instance_id"):
            load_scenario(STAND, f"lcm: {{robot_instance_id: {bad}}}")


@pytest.mark.parametrize("url, why", [
    ("udpm://239.255.76.67:7667?ttl=1", "has ttl=1"),
    ("udpm://239.255.76.67:7667", "names no ttl"),
    ("udpm://239.255.76.67:7667?ttl=x", "not an integer"),
])
def test_a_multicast_url_must_stay_on_this_host_unless_the_scenario_allows_the_network(url, why):
    with pytest.raises(ScenarioError, match=f"lcm.url.*{why}.*allow_network"):
        load_scenario(STAND, f"lcm: {{url: '{url}'}}")
    assert load_scenario(STAND, f"lcm: {{url: '{url}', allow_network: true}}").lcm.url == url


# ------------------------------------------------------------------------------------------
# Injected faults through the real systems on one memq:// transport.

NAMES = REEMC.joint_names
N = len(NAMES)


def robot_status_bytes(seq, q, **kw):
    # At rest: gravity's reaction, up, in REEM-C's IMU frame (turned by pi about x).
    return make_status("reemc_c", 5, simulated_utime(seq, T), seq, NAMES, q, np.zeros(N), np.zeros(N), np.zeros(3),
                       [0, 0, -9.81], **kw).encode()


def level_pose(bend_rad):
    """REEM-C's joints with the knees bent by 2 ``bend_rad`` and the soles level with the pelvis."""
    q = np.zeros(N)
    for side in (0, 6):
        q[side + 2:side + 5] = (-bend_rad, 2 * bend_rad, -bend_rad)  # hip pitch, knee, ankle pitch
    return q


def test_controller_loop_rejects_injected_statuses_and_answers_only_fresh_ones():
    scenario = load_scenario(STAND, "lcm: {url: 'memq://'}")
    transport = Transport("memq://")
    loop = LcmControllerLoop(scenario, transport, session_id=5)
    sent = transport.subscribe(scenario.lcm.command_channel)
    channel, q0 = scenario.lcm.status_channel, level_pose(0.1)

    def tick(*data):
        for d in data:
            transport.publish(channel, d)
        loop.tick()
        transport.handle(0.0)
        return [m for m, _ in sent.take()]

    first = tick(robot_status_bytes(0, q0))
    assert len(first) == 1
    cmd = make_command(0, 0, 0, 0, 0, (), ())  # the generated type decodes what the loop sent
    cmd = type(cmd).decode(first[0])
    assert (cmd.robot_instance_id, cmd.session_id, cmd.sequence, cmd.status_sequence, cmd.status_utime) == (
        5, 5, 1, 0, 0)
    assert np.any(np.abs(cmd.motor_current_a) > 0)
    bad_q = q0.copy()
    bad_q[3] = np.nan
    assert tick(robot_status_bytes(1, bad_q)) == []  # malformed: nothing to answer
    assert tick(b"\x01\x02not lcm", robot_status_bytes(0, np.zeros(N))) == []  # garbage, replay
    assert tick(robot_status_bytes(10**12, q0)) == []  # absurd sequence
    answer = tick(robot_status_bytes(1, q0), robot_status_bytes(2, q0))  # a burst of two
    assert len(answer) == 1 and type(cmd).decode(answer[0]).status_sequence == 2
    counters = loop.counters()
    assert (counters["malformed_count"], counters["out_of_sequence_count"], counters["sequence_jump_count"],
            counters["superseded_count"], counters["accepted_count"]) == (2, 1, 1, 1, 2)
    assert loop.ticks == 2 and loop.sent == 2  # one command per status used, none otherwise


def test_a_second_controller_is_refused_and_stops_instead_of_fighting():
    scenario = load_scenario(STAND, "duration: 0.5\nlcm: {url: 'memq://'}")
    transport = Transport("memq://")
    robot = LcmRobot(scenario, transport)
    first = LcmControllerLoop(scenario, transport, session_id=1)
    second = LcmControllerLoop(scenario, transport, session_id=2)
    robot.publish_status()
    refused_at = None
    while robot.tick < robot.last_tick:
        first.tick()
        if robot.tick >= 20 and refused_at is None:
            try:
                second.tick()
            except ControllerRefused as e:
                refused_at = robot.tick
                assert "obeys controller session 1" in str(e)
        robot.advance(robot.collect_commands())
        robot.publish_status()
    state = robot.interface()
    assert refused_at is not None and refused_at - 20 <= scenario.lcm.command_timeout_ticks + 4
    assert state["other_session_count"] == second.sent and second.sent >= 1
    assert state["bound_session_id"] == 1 and state["binding_count"] == 1
    assert state["accepted_count"] == robot.tick and state["damping_tick_count"] == 0
    assert_drives_got_only_finite_currents_within_limits(robot)


def test_two_robots_and_two_controllers_on_one_bus_each_drive_their_own(tmp_path):
    """Issue 35, done-when 3: two simulated robots of one name with their instance ids, two
    controllers each given one of them, one memq:// bus, the default channels: each controller
    binds its own robot and each robot obeys its own controller; every status and command of
    the other pair is counted, never used."""
    ids = (1111, 2222)
    scenario = {i: load_scenario(STAND, f"duration: 0.1\nlcm: {{url: 'memq://', robot_instance_id: {i}}}") for i in ids}
    assert scenario[ids[0]].lcm.status_channel == scenario[ids[1]].lcm.status_channel == "AFC_ROBOT_STATUS_reemc_c"
    transport = Transport("memq://")
    robots = {i: LcmRobot(scenario[i], transport) for i in ids}
    controllers = {i: LcmControllerLoop(scenario[i], transport, session_id=i + 1) for i in ids}
    for robot in robots.values():
        robot.publish_status()
    ticks = robots[ids[0]].last_tick
    while robots[ids[0]].tick < ticks:
        for controller in controllers.values():
            controller.tick()
        for robot in robots.values():
            robot.advance(robot.collect_commands())
            robot.publish_status()
    for mine, other in (ids, ids[::-1]):
        robot, controller = robots[mine].interface(), controllers[mine].link_metrics()
        assert robot["bound_session_id"] == mine + 1 and robot["binding_count"] == 1
        assert robot["accepted_count"] == ticks and robot["damping_tick_count"] == 0
        assert robot["other_robot_count"] == controllers[other].sent == ticks  # the other's commands: counted
        assert sum(robot[f"{r}_count"] for r in REJECTION_REASONS) == robot["other_robot_count"]
        assert controller["robot_instance_id"] == mine and controller["commands_sent"] == ticks
        assert controller["foreign_count"] == ticks  # the other robot's statuses 0 .. ticks - 1
        assert controller["malformed_count"] == controller["out_of_sequence_count"] == 0
        assert_drives_got_only_finite_currents_within_limits(robots[mine])


def assert_drives_got_only_finite_currents_within_limits(robot):
    drive = robot.log()["drive_current_a"]
    assert np.all(np.isfinite(drive))
    assert np.all(np.abs(drive) <= robot.station.actuator.current_limit_a * (1 + 1e-12))


def test_robot_rejects_injected_commands_keeps_its_controller_and_damps_when_it_stops():
    scenario = load_scenario(STAND, "duration: 0.2\nlcm: {url: 'memq://'}")
    transport = Transport("memq://")
    robot = LcmRobot(scenario, transport)
    channel = scenario.lcm.command_channel
    limit = robot.station.actuator.current_limit_a
    seq = [0]

    def good(current=None):
        seq[0] += 1
        return make_command(robot.instance_id, 3, seq[0], robot.tick, simulated_utime(robot.tick, T), NAMES,
                            np.full(N, 0.5) if current is None else current).encode()

    def tick(*messages):
        for m in messages:
            transport.publish(channel, m)
        robot.advance(robot.collect_commands())
        robot.publish_status()
        return robot.interface()

    robot.publish_status()
    state = tick(good())
    assert (state["accepted_count"], state["bound_session_id"], state["damping"]) == (1, 3, 0)
    nan = np.full(N, 0.5)
    nan[0] = np.nan
    state = tick(*[b"\xff" * 7] * 5, good(np.full(N, 1.2) * limit))  # garbage just before a command
    assert (state["malformed_count"], state["accepted_count"], state["clamped_count"]) == (5, 2, N)
    me, now = robot.instance_id, simulated_utime(robot.tick, T)
    state = tick(make_command(me, 3, seq[0] + 1, robot.tick, now, NAMES, nan).encode(),
                 make_command(me, 3, 10**9, robot.tick, now, NAMES, np.zeros(N)).encode(),
                 make_command(me, 3, seq[0] + 1, robot.tick + 1, simulated_utime(robot.tick + 1, T), NAMES,
                              np.zeros(N)).encode(),  # a future status
                 make_command(me, 3, seq[0] + 1, robot.tick, now, NAMES, np.full(N, 1e300)).encode(),
                 good())
    assert (state["malformed_count"], state["sequence_jump_count"], state["future_count"],
            state["implausible_count"], state["accepted_count"]) == (6, 1, 1, 1, 3)
    modes = [tick()["damping"] for _ in range(3)]
    assert modes == [0, 0, 1]  # no valid command since tick 2: damping from the third silent tick
    assert received_total(list(robot.interface().values())) == 1 + 6 + 5  # every command sent
    assert set(robot.link_metrics()["rejected"]) == set(REJECTION_REASONS)
    assert_drives_got_only_finite_currents_within_limits(robot)


def test_the_first_command_drives_tick_0_and_costs_none_of_the_silence_budget():
    """The start: the first command is taken in at once (a forced update, so that it drives the
    first plant step). The periodic update of tick 0 must not take the tick in a second time and
    count it silent: it did, and a real-time start, which holds the first command for tick 1 too
    (the command answering status 1 drives tick 2), then damped whenever that answer came a tick
    late (CI: one damping tick in a real-time squat)."""
    scenario = load_scenario(STAND, "duration: 0.2\nlcm: {url: 'memq://'}")
    transport = Transport("memq://")
    robot = LcmRobot(scenario, transport)
    robot.publish_status()
    transport.publish(scenario.lcm.command_channel,
                      make_command(robot.instance_id, 3, 1, 0, simulated_utime(0, T), NAMES, np.full(N, 0.5)).encode())
    robot.advance(robot.collect_commands())
    robot.publish_status()
    state = robot.interface()
    assert (state["accepted_count"], state["ticks_without_command"], state["damping"]) == (1, 0, 0)
    modes = []
    for _ in range(scenario.lcm.command_timeout_ticks):
        robot.advance(robot.collect_commands())
        robot.publish_status()
        modes.append(robot.interface()["damping"])
    assert modes == [0] * (scenario.lcm.command_timeout_ticks - 1) + [1]


def test_lockstep_robot_waits_past_a_command_for_a_future_status():
    scenario = load_scenario(STAND, "duration: 0.2\nlcm: {url: 'memq://', lockstep: true, lockstep_timeout_s: 0.2}")
    transport = Transport("memq://")
    robot = LcmRobot(scenario, transport)
    robot.publish_status()
    future = make_command(robot.instance_id, 3, 1, 1, simulated_utime(1, T), NAMES, np.zeros(N)).encode()
    transport.publish(scenario.lcm.command_channel, future)
    messages = robot.collect_commands(wait_s=0.2)
    assert messages == [future] and robot.lockstep_timeouts == 1  # it waited the whole time
    robot.advance(messages)
    assert robot.interface()["future_count"] == 1 and robot.interface()["damping"] == 1


def test_squat_lcm_is_the_squat_with_the_lcm_interface():
    plain, over_lcm = load_scenario("diagrams/squat.yaml"), load_scenario("diagrams/squat_lcm.yaml")
    assert over_lcm.lcm is not None and over_lcm.lcm.lockstep and plain.lcm is None
    for key in ("duration", "random_seed", "plant", "controller"):
        assert getattr(over_lcm, key) == getattr(plain, key), f"squat_lcm.yaml {key} differs from squat.yaml"


# ------------------------------------------------------------------------------------------
# The transport: bursts are queued, not dropped.


@pytest.mark.parametrize("burst", [10, 40])
def test_the_transport_keeps_every_message_of_a_burst(burst):
    """Drake's DrakeLcm kept one message of a burst; our subscriptions queue lcm.queue_capacity.
    On udpm:// (ttl=0, a channel of its own) the burst comes from a second, independent LCM
    instance; where multicast does not come back to this host, memq:// in one instance."""
    import lcm as lcm_lib  # noqa: PLC0415

    from afc_drake.lcm.config import DEFAULT_LCM_URL  # noqa: PLC0415
    from afc_drake.lcm.transport import multicast_loopback_ok  # noqa: PLC0415

    url = DEFAULT_LCM_URL if multicast_loopback_ok(Transport(DEFAULT_LCM_URL)) else "memq://"
    transport = Transport(url, queue_capacity=256)
    channel = f"AFC_BURST_TEST_{burst}_{id(transport)}"
    inbox = transport.subscribe(channel)
    sender = lcm_lib.LCM(url) if url != "memq://" else transport._lcm
    for i in range(burst):
        sender.publish(channel, bytes([i]) * 64)
    import time  # noqa: PLC0415

    deadline = time.perf_counter() + 2.0
    transport.handle_until(deadline, done=lambda: len(inbox) >= burst)
    received = [data for data, _ in inbox.take()]
    assert received == [bytes([i]) * 64 for i in range(burst)]  # all, in order
