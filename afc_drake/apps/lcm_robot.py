"""``afc-lcm-robot``: the simulated robot that speaks the robot's LCM protocol."""

import argparse
import json
import sys
from pathlib import Path

from afc_drake.analysis.summary import summary_table
from afc_drake.apps.common import (
    EXIT_FAILED,
    EXIT_OK,
    EXIT_USAGE,
    add_cpu_argument,
    add_instance_id_argument,
    add_scenario_arguments,
    configure_logging,
    instance_id_text,
    output_folder,
)
from afc_drake.lcm.bridge import load_lcm_scenario
from afc_drake.lcm.robot import ENGINES, EngineUnavailable, run_robot
from afc_drake.realtime import pin_to_cpu
from afc_drake.robot.description import DescriptionError


def robot_main(argv=None) -> int:
    """afc-lcm-robot SCENARIO.yaml [--scenario-text YAML] [--out DIR] [--cpu N] [--engine drake|mujoco] [--instance-id N]"""
    parser = argparse.ArgumentParser(description="Simulated robot speaking the robot's LCM protocol.")
    add_scenario_arguments(parser)
    parser.add_argument("--out", default=None, help="output folder (default: runs/<scenario name>)")
    add_cpu_argument(parser)
    parser.add_argument("--engine", choices=ENGINES, default="drake",
                        help="the robot's physics: drake (the simulation's plant, default) or mujoco "
                             "(MuJoCo's, a robot the controller never saw; pip install 'afc_drake[mujoco]')")
    add_instance_id_argument(parser, "put in every status (default: a random one drawn at start)")
    args = parser.parse_args(argv)
    configure_logging()
    scenario = load_lcm_scenario(args.scenario, args.scenario_text + instance_id_text(args.instance_id))
    if scenario is None:
        return EXIT_USAGE
    try:
        pinning = pin_to_cpu(args.cpu)
        out = output_folder(args.out or Path("runs") / scenario.name)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    print(f"afc-lcm-robot: publishing {scenario.lcm.status_channel}, listening on {scenario.lcm.command_channel} "
          f"({scenario.lcm.url}, {'lock-step' if scenario.lcm.lockstep else 'real time'}; {args.engine}; {pinning})",
          file=sys.stderr, flush=True)
    try:
        metrics = run_robot(scenario, out, engine=args.engine)
    except (EngineUnavailable, DescriptionError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except TimeoutError as e:
        print(f"afc-lcm-robot: {e}", file=sys.stderr)
        return EXIT_FAILED
    print(summary_table(metrics))
    print("lcm: " + json.dumps(metrics.get("lcm", {})))
    print(f"wrote in {out}/: log.npz, metrics.json, scenario.json", file=sys.stderr)
    return EXIT_OK
