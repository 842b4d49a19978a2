"""``afc-lcm-controller``: the scenario's controller diagram against a robot over LCM.

It writes to ``--out`` (default ``runs/<scenario name>_controller``): ``metrics.json`` (the link's
counters and timing), ``scenario.json``, ``log.npz`` (its own log: `afc_drake.lcm.controller_log`;
not with ``--no-log``) and the figures a log without ground truth has (not with ``--no-plots``).
They are written after the run ends, also after Ctrl-C, a lost link or a refusal, with what was
recorded until then (``complete`` false in the log).
"""

import argparse
import json
import sys
from dataclasses import asdict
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
    describe_written,
    instance_id_text,
    output_folder,
)
from afc_drake.lcm.bridge import ControllerRefused, LcmControllerLoop, LinkLost, load_lcm_scenario
from afc_drake.lcm.controller_log import write_controller_run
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
    """afc-lcm-controller SCENARIO.yaml [--scenario-text YAML] [--out DIR] [--no-log] [--no-plots] [--cpu N]
    [--instance-id N]"""
    parser = argparse.ArgumentParser(description="Run the scenario's controller against a robot over LCM.",
                                     epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_scenario_arguments(parser)
    parser.add_argument("--out", default=None, help=(
        "output folder (default: runs/<scenario name>_controller): metrics.json, scenario.json, log.npz (the "
        "controller's log, one row per command: what it received, computed and sent; read it with "
        "afc_drake.analysis.logs.load_log) and the figures without ground truth (balance, compensator, "
        "plant_check); written when the run ends, also after Ctrl-C or a lost link"))
    parser.add_argument("--no-log", action="store_true", help="record no log.npz (and so no figures)")
    parser.add_argument("--no-plots", action="store_true", help="write no figures")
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
    loop = LcmControllerLoop(scenario, make_transport(scenario.lcm, spin=scenario.lcm.controller_spin_wait),
                             log=not args.no_log)  # builds and compiles first
    print(f"afc-lcm-controller: session {loop.session_id} listening on {scenario.lcm.status_channel}, "
          f"publishing {scenario.lcm.command_channel} ({scenario.lcm.url}; {pinning})", file=sys.stderr, flush=True)
    code, error = EXIT_OK, None
    try:
        with frozen_heap():
            loop.run()
    except StartupRefused as e:
        print(f"afc-lcm-controller: refused to start: {e}", file=sys.stderr)
        code, error = EXIT_USAGE, f"refused to start: {e}"
    except (TimeoutError, ControllerRefused, LinkLost) as e:
        print(f"afc-lcm-controller: {e}", file=sys.stderr)
        code, error = EXIT_FAILED, str(e)
    except KeyboardInterrupt:
        print("afc-lcm-controller: interrupted; writing what was measured", file=sys.stderr)
        code = EXIT_INTERRUPTED
    metrics = loop.link_metrics()
    files = [out / "metrics.json", out / "scenario.json"]
    files[0].write_text(json.dumps(metrics, indent=2) + "\n")
    files[1].write_text(json.dumps(asdict(scenario), indent=2) + "\n")
    print(json.dumps(metrics))
    try:
        files += write_controller_run(loop, out, plots=not args.no_plots, complete=code == EXIT_OK, error=error)
    except KeyboardInterrupt:
        print("afc-lcm-controller: interrupted while writing the log", file=sys.stderr)
        code = EXIT_INTERRUPTED
    print(describe_written(out, files), file=sys.stderr)
    return code
