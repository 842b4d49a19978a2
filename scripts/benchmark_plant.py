#!/usr/bin/env python3
"""Benchmark: real-time factor of the friction-affected humanoid plant (issue 2, item 6).

Simulates the humanoid standing for ``--duration`` seconds (default 10 s, 1 ms SAP step) in three
set-ups and prints the real-time factor (simulated / wall time) of each, best of ``--repeats``:

  bare_plant      MultibodyPlant + SceneGraph only, the joints held by Drake's own joint PD
                  (PdControllerGains on the actuators, the scenario's controller.joint_pd):
                  what Drake costs by itself;
  station         the full friction-affected station (LuGre at 1 kHz, drives, encoders, IMU,
                  noise), its encoders read at 200 Hz (a ZeroOrderHold) by the same joint PD
                  plus the static holding torque, in Drake's C++ primitives: the plant alone,
                  without a Python controller;
  station_no_fric the same with plant.friction_scale = 0 (LuGre still runs, on zero parameters);
  station_pd_hold the station under our (Python) joint PD hold at 200 Hz, as afc-simulate runs
                  diagrams/humanoid_stand_check.yaml.

The ratio station / bare_plant is the price of our Python blocks; it is the figure that carries
over between machines (and between hours of one shared machine, whose speed drifts: the set-ups
run interleaved, and the ratio is the median over rounds). Not a test: run it alone; the load
average is printed with the figures.

    python scripts/benchmark_plant.py [--duration 10] [--repeats 3]
"""

import argparse
import json
import os
import time

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import PdControllerGains
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    MatrixGain,
    Multiplexer,
    ZeroOrderHold,
)

from afc_drake.controllers.build import build_controller, connect_by_name, joint_hold_setpoint
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.plant.station import add_ground, initial_positions
from afc_drake.robot import models
from afc_drake.scenario import load_scenario, robot_description
from afc_drake.simulation import make_station


def timed_run(diagram, duration: float, fix=None) -> tuple[float, float]:
    """Real-time factors ``(wall clock, this process's CPU time)`` of one run: the second is
    what the run would get from a core of its own on a machine shared with other processes."""
    simulator = Simulator(diagram)
    if fix is not None:
        fix(simulator.get_mutable_context())
    simulator.Initialize()
    start, start_cpu = time.perf_counter(), time.process_time()
    simulator.AdvanceTo(duration)
    return (duration / (time.perf_counter() - start),
            duration / (time.process_time() - start_cpu))


def bare_plant(scenario):
    """The scenario's robot as Drake loads it (our description's adjustments, sole contact, the
    ground), standing under Drake's own joint PD plus the static holding torque: no Python block."""
    robot = robot_description(scenario)
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3, discrete_contact_approximation="sap"), builder)
    info = models.add_robot(plant, robot)
    add_ground(plant)
    pd = scenario.controller.joint_pd
    gains = PdControllerGains(p=pd.kp_nm_per_rad, d=pd.kd_nms_per_rad)
    for index in plant.GetJointActuatorIndices():
        plant.get_joint_actuator(index).set_controller_gains(gains)
    plant.Finalize()
    q0 = initial_positions(plant, scenario.plant, robot.joint_names)
    plant.SetDefaultPositions(q0)
    # The PD alone sags under gravity and the robot tips over (then most corners
    # leave the ground and the contact solve gets cheap): feed the static holding torque
    # forward, as the station's hold does, so that both set-ups simulate a standing robot.
    qj, tau_ff = joint_hold_setpoint(scenario, make_model_plant(robot), robot.joint_names)
    feedforward = builder.AddSystem(ConstantVectorSource(tau_ff))
    builder.Connect(feedforward.get_output_port(), plant.get_actuation_input_port())
    diagram = builder.Build()

    def fix(context):
        pc = plant.GetMyContextFromRoot(context)
        plant.get_desired_state_input_port(info.model_instance).FixValue(
            pc, np.concatenate([qj, np.zeros(len(qj))])
        )

    return diagram, fix


def station_loop(scenario):
    """The station under the scenario's controller (the Python joint PD hold)."""
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_station(scenario).diagram)
    controller = builder.AddNamedSystem("controller", build_controller(scenario))
    connect_by_name(builder, station, controller)
    return builder.Build(), None


def station_cpp_hold(scenario):
    """The station under the scenario's joint PD (``controller.joint_pd``, the bare plant's gains)
    plus the static holding torque, at ``controller.rate_hz``, in Drake's C++ primitives."""
    builder = DiagramBuilder()
    station = make_station(scenario)
    station_sys = builder.AddNamedSystem("station", station.diagram)
    n = len(station.joint_names)
    q0_joints, tau_ff = joint_hold_setpoint(scenario, make_model_plant(robot_description(scenario)), robot_description(scenario).joint_names)
    period = 1.0 / scenario.controller.rate_hz
    measured = builder.AddSystem(Multiplexer([n, n]))
    builder.Connect(station_sys.GetOutputPort("joint_position"), measured.get_input_port(0))
    builder.Connect(station_sys.GetOutputPort("joint_velocity"), measured.get_input_port(1))
    # tau = kp (q0 - q) - kd v + tau_ff = [-kp I, -kd I] [q; v] + (kp q0 + tau_ff): a gain and a
    # constant, held at the controller rate. (The hold comes last: the Adder's output depends on
    # time, so anything after it would be recomputed every plant step, the Python drives too;
    # and Drake's PidController would add a continuous integrator state.)
    kp, kd = scenario.controller.joint_pd.kp_nm_per_rad, scenario.controller.joint_pd.kd_nms_per_rad
    pd = builder.AddSystem(MatrixGain(np.hstack([-kp * np.eye(n), -kd * np.eye(n)])))
    builder.Connect(measured.get_output_port(), pd.get_input_port())
    offset = builder.AddSystem(ConstantVectorSource(kp * q0_joints + tau_ff))
    torque = builder.AddSystem(Adder(2, n))
    builder.Connect(pd.get_output_port(), torque.get_input_port(0))
    builder.Connect(offset.get_output_port(), torque.get_input_port(1))
    hold = builder.AddSystem(ZeroOrderHold(period, n))
    builder.Connect(torque.get_output_port(), hold.get_input_port())
    builder.Connect(hold.get_output_port(), station_sys.GetInputPort("joint_torque"))
    diagram = builder.Build()

    def fix(context):  # the hold starts from the holding torque, not from zero
        hold.SetVectorState(hold.GetMyMutableContextFromRoot(context), tau_ff)

    return diagram, fix


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    parser.add_argument("--repeats", type=int, default=3, help="rounds of runs (best is reported, and the median ratio)")
    args = parser.parse_args()
    base = load_scenario("diagrams/humanoid_stand_check.yaml", f"duration: {args.duration}")
    frictionless = load_scenario("diagrams/humanoid_stand_check.yaml", f"duration: {args.duration}\nplant: {{friction_scale: 0.0}}")
    setups = {
        "bare_plant": lambda: bare_plant(base),
        "station": lambda: station_cpp_hold(base),
        "station_no_fric": lambda: station_cpp_hold(frictionless),
        "station_pd_hold": lambda: station_loop(base),
    }
    # Interleaved (bare, station, no-fric, bare, ...): a shared machine's speed drifts by tens of
    # per cent over minutes, so each round's ratio compares runs taken side by side.
    rtfs = {name: [] for name in setups}
    cpu_rtfs = {name: [] for name in setups}
    for round_index in range(args.repeats):
        for name, make in setups.items():
            diagram, fix = make()
            rtf, cpu_rtf = timed_run(diagram, args.duration, fix)
            rtfs[name].append(rtf)
            cpu_rtfs[name].append(cpu_rtf)
            print(f"round {round_index + 1}: {name:16s} real-time factor {rtf:5.2f}x (CPU time {cpu_rtf:5.2f}x)",
                  flush=True)
    results = {}
    for name in setups:
        results[name] = max(rtfs[name])
        results[f"{name}_cpu_time"] = max(cpu_rtfs[name])
        print(f"{name:16s} best real-time factor {results[name]:5.2f}x  "
              f"(runs: {', '.join(f'{r:.2f}' for r in rtfs[name])})")
    ratios = [s / b for s, b in zip(cpu_rtfs["station"], cpu_rtfs["bare_plant"])]
    results["station_over_bare_plant"] = float(np.median(ratios))
    print(f"station / bare_plant (CPU time, median of {len(ratios)} rounds): "
          f"{results['station_over_bare_plant']:.2f}  (rounds: {', '.join(f'{r:.2f}' for r in ratios)})")
    results["load_average_1min"] = os.getloadavg()[0]
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
