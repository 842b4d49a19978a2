#!/usr/bin/env python3
"""Mutation testing of the plant and controller math with mutmut, the numba kernels included.

mutmut plants one small change at a time (a flipped sign, ``<`` for ``<=``, a dropped term) in a
copy of the package and runs the tests that cover the changed function; a mutant the tests do not
notice has "survived" and shows a gap in them. docs/mutation_testing.md lists what survived and why.

mutmut leaves decorated functions alone, and the per-tick math is written as ``@kernel``
functions (numba). With ``NUMBA_DISABLE_JIT=1`` a kernel is its plain Python function, so this
wrapper lets mutmut treat a function whose only decorators are ``@kernel`` as undecorated; the
tests then run the mutated Python. Everything else is mutmut's own command line::

    NUMBA_DISABLE_JIT=1 python scripts/mutation_test.py run        # all modules of [tool.mutmut]
    NUMBA_DISABLE_JIT=1 python scripts/mutation_test.py run "afc_drake.plant.lugre*"
    python scripts/mutation_test.py results                         # the survivors
    python scripts/mutation_test.py summary                         # per module: killed, survived, score
    python scripts/mutation_test.py show afc_drake.plant.lugre.x_lugre_step_rows__mutmut_3

Two options of this wrapper (not mutmut's), before or after the command, each repeatable or
comma-separated, for modules that are not (yet) in ``[tool.mutmut]``::

    --only afc_drake/locomotion/dcm_plan.py     # mutate these files instead of only_mutate
    --tests tests/test_dcm_plan.py              # add these to the test selection

    NUMBA_DISABLE_JIT=1 python scripts/mutation_test.py run --max-children 1 \
        --only afc_drake/locomotion/dcm_plan.py --tests tests/test_dcm_plan.py
    python scripts/mutation_test.py summary --only afc_drake/locomotion/dcm_plan.py

``--only`` changes which mutants exist, not the verdicts of the others (mutmut keeps them);
``results``/``summary`` list the modules of ``--only`` when given, else those of only_mutate.
``--tests`` changes the test selection, after which mutmut judges every mutant again.

Too slow for CI (an hour or more on 2 cores for every module); run it after changing the math.
Configuration: ``[tool.mutmut]`` in pyproject.toml. Needs the ``mutation`` extra
(``pip install -e ".[test,mutation]"``).
"""

import os
import subprocess
import sys
from collections import Counter, defaultdict

import libcst as cst
from mutmut import configuration
from mutmut.__main__ import cli
from mutmut.mutation import file_mutation

#: Decorators that leave a function's body plain Python under NUMBA_DISABLE_JIT.
TRANSPARENT_DECORATORS = frozenset({"kernel"})


def _is_kernel(function: cst.FunctionDef) -> bool:
    return bool(function.decorators) and all(
        isinstance(d.decorator, cst.Name) and d.decorator.value in TRANSPARENT_DECORATORS
        for d in function.decorators
    )


def _allow_kernels() -> None:
    """mutmut skips every decorated function; judge a ``@kernel`` function as if undecorated
    (its trampoline and mutants keep the decorator, a no-op without the JIT)."""
    original = file_mutation.MutationVisitor._skip_node_and_children

    def skip(self, node):
        if isinstance(node, cst.FunctionDef) and _is_kernel(node):
            decorators = node.decorators
            object.__setattr__(node, "decorators", ())  # libcst nodes are frozen; restored below
            try:
                return original(self, node)
            finally:
                object.__setattr__(node, "decorators", decorators)
        return original(self, node)

    file_mutation.MutationVisitor._skip_node_and_children = skip


#: mutmut's verdicts that count as "the tests noticed the mutant".
DETECTED = ("killed", "timeout")


def summary(only: list[str] = ()) -> str:
    """Per module (of ``only`` when given, else of only_mutate): mutants, killed (or timed out),
    survived, with no test, and the score (detected / all mutants; a mutant no test reaches
    counts against it)."""
    only_args = [arg for path in only for arg in ("--only", path)]
    listing = subprocess.run([sys.executable, __file__, "results", "--all", "true", *only_args], check=True,
                             capture_output=True, text=True).stdout
    counts = defaultdict(Counter)
    for line in listing.splitlines():
        name, sep, status = line.strip().rpartition(": ")
        if not sep or "__mutmut_" not in name:
            continue
        module = name.split(".x_")[0].split(".x\u01c1")[0].split(".xǁ")[0]
        counts[module][status] += 1
    rows = ["| module | mutants | killed | survived | no tests | score |", "|---|---:|---:|---:|---:|---:|"]
    for module, c in sorted(counts.items()):
        total = sum(c.values())
        detected = sum(c[s] for s in DETECTED)
        rows.append(f"| `{module}` | {total} | {detected} | {c['survived']} | {c['no tests']} | "
                    f"{100.0 * detected / total:.1f} % |")
    return "\n".join(rows)


def take_option(argv: list[str], name: str) -> list[str]:
    """Remove every ``name VALUE`` and ``name=VALUE`` from ``argv``: the values, comma-separated
    lists split, in order."""
    values, rest, k = [], [], 0
    while k < len(argv):
        arg = argv[k]
        if arg == name:
            if k + 1 >= len(argv):
                sys.exit(f"scripts/mutation_test.py: {name} needs a value")
            values.append(argv[k + 1])
            k += 2
            continue
        if arg.startswith(name + "="):
            values.append(arg[len(name) + 1:])
        else:
            rest.append(arg)
        k += 1
    argv[:] = rest
    return [v for value in values for v in value.split(",") if v]


def _override_config(only: list[str], tests: list[str]) -> None:
    """Make mutmut's configuration mutate ``only`` (instead of only_mutate, when given) and run
    ``tests`` besides the test selection, however often mutmut loads it (a forked worker
    inherits the patch)."""
    missing = [path for path in only + tests if not os.path.exists(path.split("::")[0])]
    if missing:
        sys.exit(f"scripts/mutation_test.py: no such file: {', '.join(missing)}")
    load = configuration._load_config

    def load_overridden():
        loaded = load()
        if only:
            loaded.only_mutate = list(only)
        loaded.pytest_add_cli_args_test_selection = (
            loaded.pytest_add_cli_args_test_selection
            + [t for t in tests if t not in loaded.pytest_add_cli_args_test_selection])
        return loaded

    configuration._load_config = load_overridden
    configuration.reset_config()


if __name__ == "__main__":
    only, tests = take_option(sys.argv, "--only"), take_option(sys.argv, "--tests")
    if only or tests:
        _override_config(only, tests)
    if sys.argv[1:2] == ["summary"]:
        print(summary(only))
        sys.exit(0)
    if sys.argv[1:2] == ["run"] and os.environ.get("NUMBA_DISABLE_JIT") != "1":
        sys.exit("scripts/mutation_test.py run: set NUMBA_DISABLE_JIT=1, so that the mutants of the "
                 "kernels run as Python (compiled kernels would not see them)")
    _allow_kernels()
    cli()
