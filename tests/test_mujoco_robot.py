"""The MuJoCo robot (``afc-lcm-robot --engine mujoco``): the robot description on a second physics
engine, behind the same protocol, and the unchanged controller against it.

The model against Drake's model of the same description (mass, CoM, soles, IMU axes, the
state's layout), the robot standing and falling as physics says, then the controller over LCM
in lock-step: in one process on ``memq://``, and as the two programs on UDP multicast.
Skipped where the ``mujoco`` package is not installed (``pip install 'afc_drake[mujoco]'``).
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco", reason="the MuJoCo robot needs the 'mujoco' package (pip install 'afc_drake[mujoco]')")

import mujoco  # noqa: E402
from pydrake.systems.analysis import Simulator  # noqa: E402

from afc_drake.analysis import metrics as metrics_mod  # noqa: E402
from afc_drake.numerics.constants import GRAVITY_MPS2  # noqa: E402
from afc_drake.plant.config import PlantConfig  # noqa: E402
from afc_drake.plant.mujoco_station import make_mujoco_station  # noqa: E402
from afc_drake.plant.station import make_simulated_station  # noqa: E402
from afc_drake.scenario import load_scenario  # noqa: E402
from afc_drake.simulation import simulate  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def quiet(config: PlantConfig) -> PlantConfig:
    """``config`` with noise-free sensors (exact comparisons)."""
    config = dataclasses.replace(config)
    config.encoders = dataclasses.replace(config.encoders)
    config.imu = dataclasses.replace(config.imu)
    for holder, name in ((config.encoders, "position"), (config.encoders, "velocity"), (config.imu, "gyro"),
                         (config.imu, "accelerometer")):
        setattr(holder, name, type(getattr(holder, name))())
    return config


def unpowered(station, seconds: float):
    """The station's simulator and context after ``seconds`` with zero motor current."""
    simulator = Simulator(station.diagram)
    context = simulator.get_mutable_context()
    station.diagram.GetInputPort("motor_current").FixValue(context, np.zeros(len(station.joint_names)))
    simulator.Initialize()
    simulator.AdvanceTo(seconds)
    return simulator, context


@pytest.fixture(scope="module")
def reemc():
    return make_mujoco_station(quiet(PlantConfig()), command="current")


@pytest.mark.parametrize("robot", ["reemc_c", "talos", "icub"])
def test_the_mujoco_model_is_the_drake_model_of_the_description(robot, reemc):
    """Same mass, the same CoM and sole frames at the start pose, the joints in the description's
    order with the drive table's friction (frictionloss: Coulomb, damping: viscous plus the
    model file's own damping, as Drake reads it) and the reflected rotor inertia as armature."""
    station = reemc if robot == "reemc_c" else make_mujoco_station(quiet(PlantConfig(robot=robot)), command="current")
    mj = station.mujoco
    model, plant = mj.model, station.plant
    context = plant.CreateDefaultContext()
    assert mujoco.mj_getTotalmass(model) == pytest.approx(plant.CalcTotalMass(context), rel=1e-12)
    root = station.diagram.CreateDefaultContext()
    x0 = station.diagram.GetOutputPort("ground_truth_state").Eval(root)
    plant.SetPositions(context, x0[:plant.num_positions()])
    data = mujoco.MjData(model)
    data.qpos[:], _ = station.mujoco_state(root)
    mujoco.mj_forward(model, data)
    assert np.allclose(data.subtree_com[mj.base_body], plant.CalcCenterOfMassPositionInWorld(context), atol=1e-12)
    for side, frame in zip(("left", "right"), mj.description.sole_frames):
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{side}_sole_site")
        X = plant.GetFrameByName(frame).CalcPoseInWorld(context)
        assert np.allclose(data.site_xpos[site], X.translation(), atol=1e-12)
        assert np.allclose(data.site_xmat[site].reshape(3, 3), X.rotation().matrix(), atol=1e-12)
    names = [model.joint(model.dof_jntid[dof]).name for dof in mj.dof_index]
    assert names == list(station.joint_names)
    table = mj.description.drives
    assert np.array_equal(model.dof_frictionloss[mj.dof_index], [table[j].friction.coulomb_nm for j in names])
    assert np.allclose(model.dof_damping[mj.dof_index], [table[j].friction.viscous_nms_per_rad
                                                         + plant.GetJointByName(j).default_damping() for j in names])
    reflected = [plant.get_joint_actuator(a).default_reflected_inertia() for a in plant.GetJointActuatorIndices()]
    assert np.allclose(model.dof_armature[mj.dof_index], reflected)
    assert (min(reflected) > 0) == (robot == "reemc_c")  # only REEM-C's model file gives rotor inertias
    # The soft constraints' time constants: 5 ms at the 1 ms step (contact and joint friction).
    soles = list(mj.sole_geoms)
    assert np.array_equal(model.geom_solref[soles], [[0.005, 1.0]] * 2)
    assert np.array_equal(model.dof_solref[mj.dof_index], [[0.005, 1.0]] * len(names))
    assert model.opt.timestep == 0.001 and model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC


def test_a_longer_plant_step_gets_constraints_of_two_steps():
    station = make_mujoco_station(quiet(PlantConfig(time_step_s=0.004)), command="current")
    model = station.mujoco.model
    assert model.opt.timestep == 0.004
    assert np.array_equal(model.geom_solref[list(station.mujoco.sole_geoms)], [[0.008, 1.0]] * 2)


def test_standing_still_the_imu_reads_gravity_in_its_own_frame(reemc):
    """REEM-C's IMU frame is turned by pi about x: standing level, its accelerometer reads
    +g along its -z axis (specific force, up in the world), its gyro nothing; the robot rests on
    both soles, sharing its weight, after the settling."""
    context = reemc.diagram.CreateDefaultContext()
    accel = reemc.diagram.GetOutputPort("imu_linear_acceleration").Eval(context)
    gyro = reemc.diagram.GetOutputPort("imu_angular_velocity").Eval(context)
    assert accel == pytest.approx([0.0, 0.0, -GRAVITY_MPS2], abs=0.01)  # level within 1 mrad
    assert np.abs(gyro).max() < 1e-9
    settling = reemc.settling
    assert 0 < settling["settle_drop_m"] < 1e-4 and settling["settle_residual_speed"] < 1e-5
    forces = reemc.diagram.GetOutputPort("sole_contact_forces").Eval(context)
    weight = mujoco.mj_getTotalmass(reemc.mujoco.model) * GRAVITY_MPS2
    assert forces[2] + forces[5] == pytest.approx(weight, rel=1e-3) and forces[6] == 8
    assert forces[2] == pytest.approx(forces[5], rel=0.1)


def test_an_unpowered_robot_folds_as_drakes_does_and_its_state_is_in_drakes_layout(reemc):
    """Zero current: the legs fold under the weight, held back by the joints' friction, on both
    engines alike (the pelvis drops the same within a few mm in 0.2 s). The logged state is in
    Drake's layout: Drake's CoM and CoM velocity of it are MuJoCo's own."""
    drake = make_simulated_station(quiet(PlantConfig()), command="current")
    z0 = [station.diagram.GetOutputPort("ground_truth_state").Eval(station.diagram.CreateDefaultContext())[6]
          for station in (reemc, drake)]
    _, drake_context = unpowered(drake, 0.2)
    _, context = unpowered(reemc, 0.2)
    x_mj = reemc.diagram.GetOutputPort("ground_truth_state").Eval(context)
    x_drake = drake.diagram.GetOutputPort("ground_truth_state").Eval(drake_context)
    print(f"unpowered 0.2 s: pelvis z {z0[0]:.5f} -> {x_mj[6]:.5f} m (MuJoCo), {z0[1]:.5f} -> {x_drake[6]:.5f} m (Drake)")
    assert z0[0] == pytest.approx(z0[1], abs=1e-4)  # settled: the soles a little in the ground
    assert x_mj[6] < z0[0] - 0.03 and x_drake[6] < z0[1] - 0.03
    assert x_mj[6] == pytest.approx(x_drake[6], abs=3e-3)
    plant, mj = reemc.plant, reemc.mujoco
    plant_context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(plant_context, x_mj)
    data = mujoco.MjData(mj.model)
    data.qpos[:], data.qvel[:] = reemc.mujoco_state(context)
    mujoco.mj_forward(mj.model, data)
    mujoco.mj_subtreeVel(mj.model, data)
    assert np.allclose(plant.CalcCenterOfMassPositionInWorld(plant_context), data.subtree_com[mj.base_body], atol=1e-12)
    v_com = plant.CalcCenterOfMassTranslationalVelocityInWorld(plant_context)
    assert np.linalg.norm(v_com) > 0.05
    assert np.allclose(v_com, data.subtree_linvel[mj.base_body], atol=1e-9)


# ------------------------------------------------------------------------------------------
# The controller against it, over LCM.


def run_in_process(scenario, *, controller_stops_at_s=None):
    """The MuJoCo robot and the controller ticking in turn on one memq:// transport, lock-step
    (`test_lcm_closed_loop.run_in_process`). Returns (robot, log, metrics)."""
    from test_lcm_closed_loop import run_in_process as lockstep  # noqa: PLC0415  (tests/ is on sys.path)

    return lockstep(scenario, engine="mujoco", controller_stops_at_s=controller_stops_at_s)


#: One squat cycle: the 1 s start delay, the 4 s cycle, and 1 s standing after it.
ONE_CYCLE = "duration: 6.0\ncontroller: {reference: {cycles: 1}}\nlcm: {url: 'memq://', lockstep: true}"


@pytest.mark.closed_loop
@pytest.mark.parametrize("scenario_file", ["squat_lcm", "talos_squat", "icub_squat"])
def test_the_controller_squats_the_mujoco_robot_as_well_as_drakes(scenario_file):
    """Issue 35, item 1: the unchanged controller, lock-step, against a robot of another engine
    (its contact, its Coulomb-viscous joint friction), REEM-C, TALOS and iCub: with hosm the CoM z
    RMSE within 1.5x that of the direct Drake run of the same squat, without compensation at least
    10x hosm's; no fall, every tick commanded, the soles loaded and in place."""
    scenario = load_scenario(ROOT / "diagrams" / f"{scenario_file}.yaml", ONE_CYCLE)
    direct = dataclasses.replace(scenario, lcm=None)
    log, wall, _, station, _ = simulate(direct, progress=False)
    drake = metrics_mod.compute(direct, log, wall, station)
    _, _, hosm = run_in_process(scenario)
    _, _, none = run_in_process(dataclasses.replace(
        scenario, controller=dataclasses.replace(scenario.controller, compensator="none")))
    print(f"{scenario_file}: CoM z RMSE: Drake direct {drake['com_z_rmse_m'] * 1e3:.3f} mm, MuJoCo hosm "
          f"{hosm['com_z_rmse_m'] * 1e3:.3f} mm, none {none['com_z_rmse_m'] * 1e3:.3f} mm; sole slip "
          f"{hosm['foot_slip_max_m'] * 1e3:.3f} mm")
    for m in (hosm, none):
        assert not m["fell"] and m["min_foot_normal_force_n"] > 50.0 and m["foot_slip_max_m"] < 1e-3
        lcm = m["lcm"]
        assert lcm["engine"] == "mujoco"
        assert lcm["accepted_count"] == lcm["ticks"] == 1200 and lcm["damping_tick_count"] == 0
        assert sum(lcm["rejected"].values()) == 0
    assert hosm["com_z_rmse_m"] <= 1.5 * drake["com_z_rmse_m"]
    assert none["com_z_rmse_m"] >= 10.0 * hosm["com_z_rmse_m"]


@pytest.mark.closed_loop
def test_a_stopped_controller_puts_the_mujoco_robot_into_damping_and_it_stands():
    """The damping mode is the protocol's, whatever the engine: three ticks after the last
    command the drives hold the pose, and the robot does not fall."""
    scenario = load_scenario(ROOT / "diagrams/stand_lcm.yaml", "duration: 3.0\nlcm: {url: 'memq://'}")
    robot, log, metrics = run_in_process(scenario, controller_stops_at_s=1.0)
    state = metrics["lcm"]
    assert state["last_status_answered"] == 199 and state["damping"] == 1
    ticks_to_damping = (state["damping_entered_s"] - 0.5 * scenario.plant.time_step_s) / robot.period_s - 199
    assert ticks_to_damping == pytest.approx(3)
    t, X = np.asarray(log["time_s"]), np.asarray(log["ground_truth_state_si"])
    after = t >= 1.0
    drop = X[after, 6][0] - X[after, 6].min()
    tilt = max(metrics_mod.tilt_angle(x[:4]) for x in X[after])
    print(f"after the stop: base drop {drop * 1e3:.2f} mm, peak tilt {tilt:.4f} rad")
    assert not metrics["fell"] and drop < 0.01 and tilt < 0.05


@pytest.mark.closed_loop
def test_afc_lcm_robot_engine_mujoco_runs_the_squat_with_afc_lcm_controller(tmp_path):
    """The two programs, UDP multicast with ttl=0, lock-step: ``afc-lcm-robot --engine mujoco``
    reports the engine and the squat of one cycle, every tick commanded, standing."""
    from test_lcm_closed_loop import run_processes  # noqa: PLC0415  (tests/ is on sys.path)

    text = "duration: 6.0\ncontroller: {reference: {cycles: 1}}"
    result, metrics, _, _ = run_processes(tmp_path, "diagrams/squat_lcm.yaml", text, [{"start": "now"}],
                                          logger=False, robot_args=["--engine", "mujoco"])
    assert [c["rc"] for c in result["controllers"]] == [0]
    lcm = metrics["lcm"]
    print("two processes, MuJoCo:", {k: metrics[k] for k in ("com_z_rmse_m", "foot_slip_max_m", "wall_time_s")})
    assert lcm["engine"] == "mujoco" and lcm["lockstep"] and lcm["lockstep_timeouts"] == 0
    assert lcm["accepted_count"] == lcm["ticks"] == 1200 and lcm["damping_tick_count"] == 0
    assert not metrics["fell"] and metrics["com_z_rmse_m"] < 1e-3
