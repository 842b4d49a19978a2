"""``afc-lcm-controller``: the scenario's controller diagram against a robot over LCM."""

import argparse
import json
import sys

import numpy as np

from afc_drake.apps.common import add_scenario_arguments, configure_logging
from afc_drake.lcm.bridge import LcmControllerLoop, load_lcm_scenario, make_lcm
from afc_drake.realtime import frozen_heap


def controller_main(argv=None) -> int:
    """afc-lcm-controller SCENARIO.yaml [--scenario-text YAML]: the controller next to the robot."""
    parser = argparse.ArgumentParser(description="Run the scenario's controller against a robot over LCM.")
    add_scenario_arguments(parser)
    args = parser.parse_args(argv)
    configure_logging()
    scenario = load_lcm_scenario(args.scenario, args.scenario_text)
    if scenario is None:
        return 2
    loop = LcmControllerLoop(scenario, make_lcm(scenario.lcm))
    print(f"afc-lcm-controller: listening on {scenario.lcm.status_channel}, publishing "
          f"{scenario.lcm.command_channel} ({scenario.lcm.url})", file=sys.stderr, flush=True)
    try:
        with frozen_heap():
            counters = loop.run()
    except TimeoutError as e:
        print(f"afc-lcm-controller: {e}", file=sys.stderr)
        return 1
    ticks_ms = np.asarray(loop.tick_wall_s) * 1e3
    print(json.dumps({"ticks": loop.ticks, "tick_p50_ms": float(np.percentile(ticks_ms, 50)),
                      "tick_p99_ms": float(np.percentile(ticks_ms, 99)), **counters}))
    return 0
