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

Too slow for CI (an hour or more on 2 cores for every module); run it after changing the math.
Configuration: ``[tool.mutmut]`` in pyproject.toml. Needs the ``mutation`` extra
(``pip install -e ".[test,mutation]"``).
"""

import os
import subprocess
import sys
from collections import Counter, defaultdict

import libcst as cst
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


def summary() -> str:
    """Per module: mutants, killed (or timed out), survived, with no test, and the score
    (detected / all mutants; a mutant no test reaches counts against it)."""
    listing = subprocess.run([sys.executable, __file__, "results", "--all", "true"], check=True,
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


if __name__ == "__main__":
    if sys.argv[1:2] == ["summary"]:
        print(summary())
        sys.exit(0)
    if sys.argv[1:2] == ["run"] and os.environ.get("NUMBA_DISABLE_JIT") != "1":
        sys.exit("scripts/mutation_test.py run: set NUMBA_DISABLE_JIT=1, so that the mutants of the "
                 "kernels run as Python (compiled kernels would not see them)")
    _allow_kernels()
    cli()
