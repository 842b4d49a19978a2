"""What the console programs share: argument parsing, logging set-up, loading the scenario."""

import argparse
import logging
import sys

from afc_drake.scenario import ScenarioError, load_scenario


def configure_logging() -> None:
    """The console programs' logging: warnings and errors, plus the one-time note of how long
    the compiled kernels took (`afc_drake.jit`, first run on a machine)."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("afc_drake.jit").setLevel(logging.INFO)


def _common_parser(description: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("scenario", help="scenario YAML file (diagrams/*.yaml)")
    parser.add_argument("--scenario-text", action="append", default=[],
                        help="YAML merged over the file, e.g. 'duration: 2.0' (repeatable; later ones win)")
    parser.add_argument("--out", default=None, help="output folder (default: runs/<scenario name>)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def _load(args):
    try:
        return load_scenario(args.scenario, args.scenario_text)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
