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
    python scripts/mutation_test.py show afc_drake.plant.lugre.x_lugre_step_rows__mutmut_3

Too slow for CI (an hour or more on 2 cores for every module); run it after changing the math.
Configuration: ``[tool.mutmut]`` in pyproject.toml. Needs the ``mutation`` extra
(``pip install -e ".[test,mutation]"``).
"""

import os
import sys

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


if __name__ == "__main__":
    if sys.argv[1:2] == ["run"] and os.environ.get("NUMBA_DISABLE_JIT") != "1":
        sys.exit("scripts/mutation_test.py run: set NUMBA_DISABLE_JIT=1, so that the mutants of the "
                 "kernels run as Python (compiled kernels would not see them)")
    _allow_kernels()
    cli()
