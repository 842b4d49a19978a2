"""LCM hardware bridge: protocol checks, safety of both sides, and injected faults (issue 7).

Fast tests only; the closed loops are in test_lcm_closed_loop.py and test_lcm_processes.py.
"""

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm

from afc_drake import models
from afc_drake.lcm.bridge import (
    LINK_FIELDS,
    LcmControllerLoop,
    command_currents,
    initial_link,
    link_step,
    make_command,
    make_lcm_station,
    make_status,
)
from afc_drake.lcm.lcmtypes import afc_robot_command_t
from afc_drake.lcm.robot import (
    RECEIVER_FIELDS,
    LcmRobot,
    damping_current,
    initial_receiver,
    receive_commands,
)
from afc_drake.plant.station import make_simulated_station
from afc_drake.scenario import ScenarioError, load_scenario

JOINTS = ("j1", "j2")
L = {name: i for i, name in enumerate(LINK_FIELDS)}
R = {name: i for i, name in enumerate(RECEIVER_FIELDS)}
STAND = "diagrams/stand_lcm.yaml"


def status(seq, q=(0.1, 0.2), names=JOINTS):
    zeros = [0.0] * len(q)
    return make_status(seq * 5000, seq, names, q, zeros, zeros, [0, 0, 0], [0, 0, 9.81]).encode()


def command(seq, answers, current=(1.0, -1.0), names=JOINTS):
    return make_command(seq * 5000, seq, answers, names, current).encode()


# ------------------------------------------------------------------------------------------
# Controller side: the status link.


def test_link_accepts_a_valid_status_and_holds_its_measurements():
    book, meas, event = link_step(initial_link(3), status(0), True, JOINTS, 3)
    assert meas is not None and np.allclose(meas[:2], [0.1, 0.2])
    assert book[L["link_ok"]] == 1 and book[L["last_sequence"]] == 0 and event is None


@pytest.mark.parametrize("data, why", [
    (b"\x00garbage", "not an afc_robot_status_t"),
    (status(1, names=("j1", "other")), "joint_names"),
    (status(1, q=(0.1, 0.2, 0.3), names=("j1", "j2", "j3")), "num_joints"),
    (status(1, q=(np.nan, 0.2)), "non-finite"),
])
def test_link_rejects_and_counts_malformed_statuses(data, why):
    book, _, _ = link_step(initial_link(3), status(0), True, JOINTS, 3)
    book, meas, event = link_step(book, data, True, JOINTS, 3)
    assert meas is None and why in event
    assert book[L["malformed_count"]] == 1 and book[L["last_sequence"]] == 0


def test_link_rejects_a_replayed_older_status():
    book = initial_link(3)
    for seq in (0, 1, 2):
        book, _, _ = link_step(book, status(seq), True, JOINTS, 3)
    book, meas, event = link_step(book, status(1, q=(9.0, 9.0)), True, JOINTS, 3)
    assert meas is None and "not after" in event
    assert book[L["out_of_sequence_count"]] == 1 and book[L["last_sequence"]] == 2


def test_link_goes_stale_after_more_than_three_ticks_and_recovers():
    book, _, _ = link_step(initial_link(3), status(0), True, JOINTS, 3)
    ok = []
    for _ in range(5):  # the same bytes again = nothing new
        book, _, event = link_step(book, status(0), False, JOINTS, 3)
        ok.append(book[L["link_ok"]])
    assert ok == [1, 1, 1, 0, 0]  # stale once older than 3 ticks
    assert book[L["stale_tick_count"]] == 2
    book, _, event = link_step(book, status(9), True, JOINTS, 3)
    assert book[L["link_ok"]] == 1 and "recovered" in event and book[L["missed_count"]] == 8


def test_commands_are_zero_when_the_link_is_not_ok():
    k, i_max = np.array([10.0, 20.0]), np.array([5.0, 5.0])
    assert np.allclose(command_currents([30.0, -200.0], True, k, i_max), [3.0, -5.0])  # limited
    assert np.allclose(command_currents([30.0, -200.0], False, k, i_max), 0.0)
    assert np.allclose(command_currents([np.nan, 40.0], True, k, i_max), [0.0, 2.0])


def test_lcm_station_has_the_simulated_station_measurement_ports():
    scenario = load_scenario(STAND, "lcm: {url: 'memq://'}")
    lcm_station = make_lcm_station(scenario, DrakeLcm("memq://")).diagram
    sim = make_simulated_station(scenario).diagram
    measurements = {sim.get_output_port(i).get_name() for i in range(sim.num_output_ports())}
    measurements = {m for m in measurements if not m.startswith("ground_truth_")}
    ours = {lcm_station.get_output_port(i).get_name() for i in range(lcm_station.num_output_ports())}
    assert measurements == {"joint_position", "joint_velocity", "motor_current", "imu_angular_velocity",
                            "imu_linear_acceleration"}
    assert measurements <= ours and not any(o.startswith("ground_truth_") for o in ours)
    assert lcm_station.get_input_port(0).get_name() == "joint_torque" and lcm_station.num_input_ports() == 1


# ------------------------------------------------------------------------------------------
# Robot side: the command link and damping.


def test_robot_accepts_clamps_and_rejects_commands():
    i_max = np.array([2.0, 2.0])
    kw = dict(time_s=0.0, joint_names=JOINTS, current_limit_a=i_max, timeout_ticks=3)
    book, held, _ = receive_commands(initial_receiver(), np.zeros(2), [command(0, 0, (1.0, -5.0))],
                                     status_sequence=0, **kw)
    assert np.allclose(held, [1.0, -2.0]) and book[R["clamped_count"]] == 1 and book[R["damping"]] == 0
    bad = [b"junk", command(1, 1, (np.inf, 0.0)), command(2, 1, names=("j2", "j1")),
           command(0, 1, (0.5, 0.5)),  # duplicate sequence
           command(3, 1 - 4, (0.5, 0.5))]  # answers a status 4 ticks old
    book, held2, events = receive_commands(book, held, bad, status_sequence=1, **kw)
    assert np.array_equal(held2, held)  # nothing applied
    assert (book[R["malformed_count"]], book[R["duplicate_count"]], book[R["stale_count"]]) == (3, 1, 1)
    assert len(events) == 5


def test_robot_goes_damping_only_after_three_ticks_without_a_command():
    kw = dict(joint_names=JOINTS, current_limit_a=np.array([2.0, 2.0]), timeout_ticks=3)
    book, held, _ = receive_commands(initial_receiver(), np.zeros(2), [command(0, 0)], status_sequence=0,
                                     time_s=0.0, **kw)
    modes = []
    for k in range(1, 5):
        book, held, _ = receive_commands(book, held, [], status_sequence=k, time_s=k * 0.005, **kw)
        modes.append(book[R["damping"]])
    assert modes == [0, 0, 1, 1] and book[R["damping_entered_s"]] == pytest.approx(0.015)
    # Damping opposes the motion and respects the limit.
    i = damping_current([1.0, -100.0], 30.0, np.array([10.0, 10.0]), np.array([4.0, 4.0]))
    assert np.allclose(i, [-3.0, 4.0])


def test_lcm_config_errors_name_the_key():
    with pytest.raises(ScenarioError, match="lcm.stale_status_ticks"):
        load_scenario(STAND, "lcm: {stale_status_ticks: 0}")
    with pytest.raises(ScenarioError, match="lcm.url"):
        load_scenario(STAND, "lcm: {url: 'tcp://x'}")
    with pytest.raises(ScenarioError, match="lcm.bogus"):
        load_scenario(STAND, "lcm: {bogus: 1}")


# ------------------------------------------------------------------------------------------
# Injected faults through the real systems on memq://.


def robot_status_bytes(n, seq, q):
    names = models.HUMANOID_JOINTS
    return make_status(seq * 5000, seq, names, q, np.zeros(n), np.zeros(n), np.zeros(3), [0, 0, 9.81]).encode()


def test_controller_loop_rejects_injected_malformed_stale_and_duplicated_statuses():
    scenario = load_scenario(STAND, "lcm: {url: 'memq://'}")
    lcm = DrakeLcm("memq://")
    loop = LcmControllerLoop(scenario, lcm)
    sent = []
    lcm.Subscribe(scenario.lcm.command_channel, lambda d: sent.append(afc_robot_command_t.decode(d)))
    channel, n = scenario.lcm.status_channel, len(models.HUMANOID_JOINTS)
    q0 = np.full(n, 0.1)

    def tick(data=None):
        if data is not None:
            lcm.Publish(channel, data)
        loop.tick()
        lcm.HandleSubscriptions(0)
        return sent[-1]

    assert np.any(np.abs(tick(robot_status_bytes(n, 0, q0)).motor_current_a) > 0)
    tick(robot_status_bytes(n, 1, q0))
    # Malformed: NaN joint position, then garbage bytes.
    bad_q = q0.copy()
    bad_q[3] = np.nan
    cmd = tick(robot_status_bytes(n, 2, bad_q))
    assert cmd.status_sequence == 1 and np.all(np.isfinite(cmd.motor_current_a))
    tick(b"\x01\x02not lcm")
    # Duplicated: an older status replayed.
    cmd = tick(robot_status_bytes(n, 0, np.zeros(n)))
    counters = loop.counters()
    assert (counters["malformed_count"], counters["out_of_sequence_count"]) == (2, 1)
    # Three ticks without a new valid status so far: still ok. The fourth: zero current.
    assert counters["link_ok"] == 1 and np.any(np.abs(cmd.motor_current_a) > 0)
    cmd = tick()
    assert loop.counters()["link_ok"] == 0 and np.allclose(cmd.motor_current_a, 0.0)
    cmd = tick(robot_status_bytes(n, 7, q0))  # a new valid status: torque again
    assert loop.counters()["link_ok"] == 1 and np.any(np.abs(cmd.motor_current_a) > 0)
    assert loop.counters()["accepted_count"] == 3


def test_robot_rejects_injected_commands_and_damps_when_they_stop():
    scenario = load_scenario(STAND, "duration: 0.2\nlcm: {url: 'memq://'}")
    lcm = DrakeLcm("memq://")
    robot = LcmRobot(scenario, lcm)
    names = models.HUMANOID_JOINTS
    n = len(names)
    channel = scenario.lcm.command_channel

    def tick(*messages):
        robot.publish_status()
        for m in messages:
            lcm.Publish(channel, m)
        robot.advance(robot.collect_commands())
        return robot.interface()

    good = make_command(0, 0, 0, names, np.full(n, 0.5)).encode()
    state = tick(good, good)  # the second copy is a duplicate
    assert (state["accepted_count"], state["duplicate_count"], state["damping"]) == (1, 1, 0)
    nan = np.full(n, 0.5)
    nan[0] = np.nan
    state = tick(make_command(0, 1, 1, names, nan).encode(),  # non-finite
                 make_command(0, 2, 1, names[:-1], np.zeros(n - 1)).encode(),  # wrong length
                 make_command(0, 3, 1, names, np.full(n, 1e3)).encode())  # out of range: clamped, applied
    assert (state["malformed_count"], state["clamped_count"], state["accepted_count"]) == (2, n, 2)
    state = tick(make_command(0, 4, -3, names, np.zeros(n)).encode())  # answers a status 5 ticks old
    assert state["stale_count"] == 1
    modes = [tick()["damping"] for _ in range(3)]
    assert modes == [0, 1, 1]  # no valid command since tick 1: damping from tick 4
    assert state["damping"] == 0 and robot.interface()["damping_entered_s"] == pytest.approx(4 * 0.005 + 0.0005)


def test_squat_lcm_is_the_squat_with_the_lcm_interface():
    plain, over_lcm = load_scenario("diagrams/squat.yaml"), load_scenario("diagrams/squat_lcm.yaml")
    assert over_lcm.lcm is not None and over_lcm.lcm.lockstep and plain.lcm is None
    for key in ("duration", "random_seed", "plant", "controller"):
        assert getattr(over_lcm, key) == getattr(plain, key), f"squat_lcm.yaml {key} differs from squat.yaml"
