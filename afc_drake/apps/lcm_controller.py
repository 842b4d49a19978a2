"""``afc-lcm-controller``: the scenario's controller diagram against a robot over LCM."""

import argparse
import json
import sys
from pathlib import Path

from afc_drake.apps.common import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    add_cpu_argument,
    add_instance_id_argument,
    add_scenario_arguments,
    configure_logging,
    instance_id_text,
    output_folder,
)
from afc_drake.lcm.bridge import ControllerRefused, LcmControllerLoop, LinkLost, load_lcm_scenario
from afc_drake.lcm.startup_checks import StartupRefused
from afc_drake.lcm.transport import make_transport
from afc_drake.realtime import frozen_heap, pin_to_cpu

EPILOG = """exit status: 0 at the end of the run; 1 when another controller session drives the robot,
the statuses stay out of sequence, or no status comes within lcm.startup_timeout_s; 2 for a bad
scenario or option, and when a start-up check refuses the robot before the first command (joint
names or order, joint limits, joint velocities, the accelerometer against gravity in the IMU
frame, the start pose; the message names what and where; nothing is commanded); 130 on Ctrl-C.
See docs/protocol.md."""


def controller_main(argv=None) -> int:
    """afc-lcm-controller SCENARIO.yaml [--scenario-text YAML] [--out DIR] [--cpu N] [--instance-id N]"""
    parser = argparse.ArgumentParser(description="Run the scenario's controller against a robot over LCM.",
                                     epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_scenario_arguments(parser)
    parser.add_argument("--out", default=None, help="output folder (default: runs/<scenario name>_controller)")
    add_cpu_argument(parser)
    add_instance_id_argument(parser, "drive only the robot whose statuses carry it (default: the first robot of "
                                     "the scenario's robot name)")
    args = parser.parse_args(argv)
    configure_logging()
    scenario = load_lcm_scenario(args.scenario, args.scenario_text + instance_id_text(args.instance_id))
    if scenario is None:
        return EXIT_USAGE
    try:
        pinning = pin_to_cpu(args.cpu)
        out = output_folder(args.out or Path("runs") / f"{scenario.name}_controller")
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    loop = LcmControllerLoop(scenario, make_transport(scenario.lcm, spin=scenario.lcm.controller_spin_wait))  # builds and compiles first
    print(f"afc-lcm-controller: session {loop.session_id} listening on {scenario.lcm.status_channel}, "
          f"publishing {scenario.lcm.command_channel} ({scenario.lcm.url}; {pinning})", file=sys.stderr, flush=True)
    code = EXIT_OK
    try:
        with frozen_heap():
            loop.run()
    except StartupRefused as e:
        print(f"afc-lcm-controller: refused to start: {e}", file=sys.stderr)
        code = EXIT_USAGE
    except (TimeoutError, ControllerRefused, LinkLost) as e:
        print(f"afc-lcm-controller: {e}", file=sys.stderr)
        code = EXIT_FAILED
    except KeyboardInterrupt:
        print("afc-lcm-controller: interrupted; writing what was measured", file=sys.stderr)
        code = EXIT_INTERRUPTED
    metrics = loop.link_metrics()
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    print(json.dumps(metrics))
    print(f"wrote in {out}/: metrics.json", file=sys.stderr)
    return code
