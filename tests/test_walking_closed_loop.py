"""The walk of diagrams/walk.yaml in closed loop (issue 18), and the walking tasks' wrench.

Physical facts: the robot does not fall, every sole lands within 1 cm of its planned placement,
the pelvis ends where the plan puts it, the CoM and DCM follow the plan; the task-space wrench
gives, through the TSID, exactly the accelerations it was computed for.
"""

import numpy as np
import pytest
from stances import bent_knee_stance

from afc_drake.balance.contact_wrenches import wrench_map
from afc_drake.balance.task_wrench import task_space_wrench
from afc_drake.balance.tsid import solve_tsid, swing_sole_rows
from afc_drake.kinematics.com_kinematics import compute_task_kinematics
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.scenario import ScenarioError, load_scenario
from afc_drake.simulation import run

WALK = "diagrams/walk.yaml"


@pytest.mark.parametrize("load_share", [(1.0, 1.0), (1.0, 0.0), (0.0, 1.0), (0.7, 0.3)])
def test_the_task_wrench_gives_the_task_accelerations_through_the_tsid(load_share):
    """task_space_wrench's wrench, split over the soles in contact and handed to the TSID with
    the swing task, yields the CoM acceleration, the base angular acceleration and the swinging
    sole's acceleration it was computed for (the stance soles fixed)."""
    plant = make_model_plant("reemc_c")
    rng = np.random.default_rng(11)
    q, v, ctx = bent_knee_stance(plant, rng, joint_sigma_rad=0.05, velocity_sigma=0.5)
    load_share = np.array(load_share)
    kin = compute_task_kinematics(plant, ctx, np.concatenate([q, v]), "reemc_c", load_share)
    X = wrench_map(kin.sole_positions_m, kin.com_position_m)
    a_com, alpha = rng.normal(0.0, 0.5, 3), rng.normal(0.0, 2.0, 3)
    tasks = rng.normal(0.0, 2.0, 12)
    w = task_space_wrench(kin.M, kin.h, kin.J_c, kin.Jcdot_v, kin.J_com, kin.com_bias_acceleration,
                          load_share, tasks, a_com, alpha, X)
    from afc_drake.balance.contact_wrenches import distribute_weighted
    F = distribute_weighted(X, w, load_share)
    F_d, Jcdot_v = swing_sole_rows(F, kin.Jcdot_v, tasks, load_share)
    sol = solve_tsid(kin.M, kin.h, kin.J_c, Jcdot_v, F_d, kin.qdot_j, 0.0)
    vdot = np.concatenate([sol.vdot_base, sol.qddot_j])
    np.testing.assert_allclose(kin.J_com @ vdot + kin.com_bias_acceleration, a_com, atol=1e-7)
    np.testing.assert_allclose(vdot[0:3], alpha, atol=1e-7)
    for k in range(2):
        rows = slice(6 * k, 6 * k + 6)
        expected = tasks[rows] if load_share[k] == 0.0 else np.zeros(6)
        np.testing.assert_allclose(kin.J_c[rows] @ vdot + kin.Jcdot_v[rows], expected, atol=1e-7)


def test_walking_and_model_adaptation_together_is_refused():
    with pytest.raises(ScenarioError, match="controller.model_adaptation.enabled"):
        load_scenario(WALK, "{controller: {model_adaptation: {enabled: true}}}")


KEYS = ("fell", "steps_taken", "foot_placement_error_max_m", "final_pelvis_error_m", "com_rmse_m", "dcm_rmse_m",
        "base_tilt_max_rad", "ekf_base_position_error_max_m", "ekf_tilt_error_max_rad")


def assert_walked_onto_the_plan(m, footsteps):
    """Issue 18, items 1 and 4: no fall, every footstep within 1 cm of its placement, the pelvis
    within 5 cm of the plan; the EKF's base within 2 cm of the truth and its tilt within 5 mrad
    throughout (world frame: the plan's is the estimator's, so its drift counts)."""
    print({k: m[k] for k in KEYS})
    assert not m["fell"]
    assert m["footsteps_planned"] == footsteps and m["steps_taken"] == footsteps
    assert m["foot_placement_error_max_m"] <= 0.01
    assert m["final_pelvis_error_m"] <= 0.05
    assert m["com_rmse_m"] <= 0.01 and m["dcm_rmse_m"] <= 0.02
    assert m["ekf_base_position_error_max_m"] <= 0.02 and m["ekf_tilt_error_max_rad"] <= 0.005


@pytest.fixture(scope="module")
def walks(tmp_path_factory):
    """``walk(seed, compensator) -> (metrics, out folder)`` of diagrams/walk.yaml, each run once
    per module (the forward walk on seed 0 with hosm serves two tests)."""
    done = {}

    def walk(seed, compensator="hosm"):
        if (seed, compensator) not in done:
            out = tmp_path_factory.mktemp(f"walk_{seed}_{compensator}")
            scenario = load_scenario(WALK, f"{{random_seed: {seed}, controller: {{compensator: {compensator}}}}}")
            assert scenario.controller.state_source == "ekf"
            done[seed, compensator] = run(scenario, out, progress=False), out
        return done[seed, compensator]

    return walk


@pytest.mark.closed_loop
@pytest.mark.parametrize("seed", [0, 3])
def test_reemc_walks_ten_footsteps_onto_its_plan_on_the_ekf(walks, seed):
    """10 footsteps of 0.15 m on the EKF with hosm (diagrams/walk.yaml as shipped), on two noise
    seeds; seed 3 is the one whose last footstep lands short without the double-support hold
    (S5) (docs/results.md)."""
    m, out = walks(seed)
    assert_walked_onto_the_plan(m, 10)
    assert (out / "walking.png").stat().st_size > 0 and (out / "walking.pdf").exists()


@pytest.mark.closed_loop
def test_hosm_halves_the_com_and_dcm_error_of_the_uncompensated_walk(walks):
    """Issue 18, item 2, on the EKF: both walk the 10 footsteps; hosm's CoM error against the
    plan is at most half of the uncompensated one's, and so are its DCM error and its vertical
    CoM error. The CoM error relative to the soles that stand also counts each footstep's
    placement error, and hosm's soles land less exactly: that ratio is printed, not asserted
    (the figures: docs/results.md, "Walking")."""
    hosm, _ = walks(0)
    none, _ = walks(0, "none")
    assert not hosm["fell"] and not none["fell"] and none["steps_taken"] == hosm["steps_taken"] == 10
    print(f"CoM RMSE: none {none['com_rmse_m']:.3e} m, hosm {hosm['com_rmse_m']:.3e} m; DCM {none['dcm_rmse_m']:.3e} / "
          f"{hosm['dcm_rmse_m']:.3e} m; z {none['com_z_rmse_m']:.3e} / {hosm['com_z_rmse_m']:.3e} m; over the feet "
          f"{none['com_rmse_feet_m']:.3e} / {hosm['com_rmse_feet_m']:.3e} m")
    assert hosm["com_rmse_m"] <= 0.5 * none["com_rmse_m"]
    assert hosm["dcm_rmse_m"] <= 0.5 * none["dcm_rmse_m"]
    assert hosm["com_z_rmse_m"] <= 0.5 * none["com_z_rmse_m"]


def touch_downs(log, tick_s):
    """Per planned touch-down of the walk's log: ``(sole, true contact (s), the schedule's
    touch-down (s), the largest rise of the estimated normal force over its mean in the swing's
    first half, within 2 ticks of the true contact (N))``. The true contact: the first sample of
    the swing's second half with a true normal force above 5 N; the schedule's: the first sample
    there with a load share above 0."""
    t = np.asarray(log["time_s"])
    true_force = np.asarray(log["sole_contact_forces_n"])
    plan = np.asarray(log["controller_walking_planned_contact_schedule_unitless"])
    used = np.asarray(log["controller_walking_contact_schedule_unitless"])
    estimate = np.asarray(log["controller_estimated_contact_wrenches_si"])
    out = []
    for sole in (0, 1):
        swing = plan[:, sole] <= 0.0
        for k in np.where(swing[:-1] & ~swing[1:])[0] + 1:
            lift = k
            while lift > 0 and swing[lift - 1]:
                lift -= 1
            window = range((lift + k) // 2, min(len(t), k + int(round(0.2 / tick_s))))
            contact = next(j for j in window if true_force[j, 3 * sole + 2] > 5.0)
            decided = next(j for j in window if used[j, sole] > 0.0)
            near = slice(contact - 2, contact + 3)
            rise = np.max(estimate[near, 6 * sole + 2]) - np.mean(estimate[lift + 10:(lift + k) // 2, 6 * sole + 2])
            out.append((sole, float(t[contact]), float(t[decided]), float(rise)))
    return out


@pytest.mark.closed_loop
def test_touch_downs_are_decided_from_the_estimated_wrench_within_two_ticks_of_the_true_contact(walks):
    """Issue 18, item 4: the walk decides each touch-down from the plan and the estimated sole
    wrench (the momentum observer), with no force sensor and no ground truth, within 2 ticks of
    the true contact (the plan alone is several ticks late), and
    the estimated normal force rises by the detection threshold over its swing value within 2
    ticks of each true contact (it is one tick late and swings by hundreds of N in the ticks
    after: the decision latches the first rise)."""
    m, out = walks(0)
    from afc_drake.analysis.logs import load_log
    from afc_drake.scenario import load_scenario as load

    scenario = load(WALK)
    tick = 1.0 / scenario.controller.rate_hz
    from afc_drake.controllers.gains import resolve_gains

    threshold = resolve_gains(scenario).controller.walking.contact_detection.touchdown_force_n
    events = touch_downs(load_log(out / "log.npz"), tick)
    print("schedule - true contact [ms]:", [round(1e3 * (d - c)) for _, c, d, _ in sorted(events, key=lambda e: e[1])],
          "estimated normal force's rise near the contact [N]:", [round(r) for *_, r in events])
    assert len(events) == 10
    for sole, contact, decided, rise in events:
        assert abs(decided - contact) <= 2 * tick + 1e-9, (sole, contact, decided)
        assert rise >= threshold, (sole, contact, rise)


@pytest.mark.closed_loop
def test_reemc_walks_twenty_footsteps_in_place_on_the_ekf(tmp_path):
    scenario = load_scenario(WALK, "{duration: 24.0, controller: {walking: {steps: 20, step_length_m: 0.0}}}")
    assert_walked_onto_the_plan(run(scenario, tmp_path, progress=False), 20)


@pytest.mark.closed_loop
def test_talos_walks_ten_footsteps_onto_its_plan_on_the_ekf(tmp_path):
    """diagrams/talos_walk.yaml: TALOS from its description alone, walk.yaml's plan and
    controller, hosm with its direction evaluated implicitly (docs/equations.md, Eq. (16))."""
    scenario = load_scenario("diagrams/talos_walk.yaml")
    assert scenario.plant.robot == "talos" and scenario.controller.state_source == "ekf"
    assert scenario.controller.compensator == "hosm" and scenario.controller.compensator_gains.implicit_direction
    assert_walked_onto_the_plan(run(scenario, tmp_path, progress=False), 10)


@pytest.mark.closed_loop
def test_talos_falls_at_its_first_single_support_with_the_explicit_direction(tmp_path):
    """The same walk with the paper's explicit Eq. (16): one sample of theta_c reverses the
    swinging foot's ankle, the direction chatters and TALOS falls before 3.5 s."""
    scenario = load_scenario("diagrams/talos_walk.yaml",
                             "{duration: 3.5, controller: {compensator_gains: {implicit_direction: false}}}")
    m = run(scenario, tmp_path, progress=False)
    print({k: m[k] for k in ("fell", "steps_taken", "base_tilt_max_rad")})
    assert m["fell"]
