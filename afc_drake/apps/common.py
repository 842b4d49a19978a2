"""What the console programs share: argument parsing, logging set-up, loading the scenario,
checking the output folder, and the exit codes.

Exit codes: 0 done, 1 the run failed (the simulation stopped on an error), 2 bad input (scenario,
flag, output folder; the message names it), 130 interrupted by Ctrl-C (what was simulated is
written, ``metrics.json`` says ``"complete": false``).
"""

import argparse
import logging
import sys
from pathlib import Path

from afc_drake.robot import resources
from afc_drake.scenario import ScenarioError, load_scenario

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
#: 128 + SIGINT, what a shell reports for a program stopped by Ctrl-C.
EXIT_INTERRUPTED = 130


#: Drake warnings that say nothing to a user of this project: the ground is a rigid half space
#: (point contact; we use no deformable bodies), and visualizers do not draw half spaces.
QUIET_DRAKE_WARNINGS = (
    "Rigid (non-deformable) half spaces are not currently supported for deformable contact",
    "Meshcat does not display HalfSpace geometry",
)


class _DropMessages(logging.Filter):
    def __init__(self, prefixes):
        super().__init__()
        self._prefixes = tuple(prefixes)

    def filter(self, record) -> bool:
        return not record.getMessage().startswith(self._prefixes)


def configure_logging(*, quiet_meshcat: bool = False) -> None:
    """The console programs' logging: warnings and errors, plus the notes of the compiled kernels
    (`afc_drake.jit`: what is being compiled before the first run on a machine, and how long it
    took). ``quiet_meshcat``: leave out Drake's "Meshcat listening" line (a replay-only server)."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("afc_drake.jit").setLevel(logging.INFO)
    logging.getLogger("afc_drake.simulation").setLevel(logging.INFO)
    drake = logging.getLogger("drake")
    drake.addFilter(_DropMessages(QUIET_DRAKE_WARNINGS + (("Meshcat listening",) if quiet_meshcat else ())))


def interrupted(program: str) -> int:
    """Ctrl-C outside the simulation loop (building the diagram, writing outputs): one line, 130."""
    print(f"{program}: interrupted", file=sys.stderr)
    return EXIT_INTERRUPTED


def fail(message: str, code: int = EXIT_USAGE):
    """Prints ``error: message`` and exits with ``code`` (no traceback)."""
    print(f"error: {message}", file=sys.stderr)
    sys.exit(code)


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    """The positional scenario (a file or the name of a shipped scenario) and ``--scenario-text``."""
    parser.add_argument("scenario", help="scenario: a YAML file, or the name of a shipped scenario "
                        f"({', '.join(resources.scenario_names())}; see --list)")
    parser.add_argument("--scenario-text", action="append", default=[],
                        help="YAML merged over the file, e.g. 'duration: 2.0' (repeatable; later ones win)")


def add_cpu_argument(parser: argparse.ArgumentParser) -> None:
    """``--cpu N`` of the two LCM programs."""
    parser.add_argument("--cpu", type=int, default=None,
                        help="pin the process to this CPU (keep the robot and the controller on different ones)")


def add_instance_id_argument(parser: argparse.ArgumentParser, meaning: str) -> None:
    """``--instance-id N`` of the two LCM programs: ``lcm.robot_instance_id``."""
    parser.add_argument("--instance-id", type=int, default=None, metavar="N",
                        help=f"the robot instance id, in [1, 2^53): {meaning} (sets lcm.robot_instance_id)")


def instance_id_text(instance_id) -> list[str]:
    """The ``--scenario-text`` that sets ``lcm.robot_instance_id`` to ``--instance-id``'s value."""
    return [] if instance_id is None else [f"{{lcm: {{robot_instance_id: {int(instance_id)}}}}}"]


def _common_parser(description: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=description)
    add_scenario_arguments(parser)
    parser.add_argument("--out", default=None, help="output folder (default: runs/<scenario name>)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def _load(args):
    """The scenario of ``args.scenario`` (a path or a shipped name) with ``args.scenario_text``
    merged over it; a bad scenario prints what is wrong and exits 2."""
    try:
        return load_scenario(resources.scenario_path(args.scenario), args.scenario_text)
    except (ScenarioError, resources.ResourceError) as e:
        fail(str(e))


def describe_written(out: Path, files) -> str:
    """``wrote in OUT/: a, b; none/: c, d`` - every file written, grouped by folder."""
    out = Path(out)
    groups: dict[str, list[str]] = {}
    for p in dict.fromkeys(Path(f) for f in files):
        try:
            rel = p.relative_to(out)
        except ValueError:
            rel = p
        folder = "" if str(rel.parent) == "." else f"{rel.parent}/"
        groups.setdefault(folder, []).append(rel.name)
    parts = [f"{folder or ''}{': ' if folder else ''}{', '.join(sorted(names))}"
             for folder, names in sorted(groups.items(), key=lambda kv: (kv[0] != "", kv[0]))]
    return f"wrote in {out}/: " + "; ".join(parts)


def make_output_folder(path, *, flag: str = "--out") -> Path:
    """``path`` as an output folder, created if missing. Raises ValueError naming ``flag`` for a
    path that is a file, lies under one, or cannot be created."""
    out = Path(path)
    for parent in (out, *out.parents):
        if parent.exists() and not parent.is_dir():
            where = "is" if parent == out else f"lies under {parent}, which is"
            raise ValueError(f"{flag}: {out} {where} a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ValueError(f"{flag}: cannot create {out}: {e.strerror}") from None
    return out


def output_folder(path, *, flag: str = "--out") -> Path:
    """:func:`make_output_folder` for a console program: a bad folder exits 2 with the message."""
    try:
        return make_output_folder(path, flag=flag)
    except ValueError as e:
        fail(str(e))
