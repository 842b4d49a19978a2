"""Compiled kernels for the controller's per-tick math (numba).

The controller's blocks are Python `LeafSystem`s, and their math works on 3-vectors and matrices
of 6 to 27 rows. For arrays this small NumPy spends most of each call in its wrapper (argument
checks, dispatch, a new array), and a tick makes many such calls. A function
decorated with :func:`kernel` is compiled by numba on first use to machine code that does the
same arithmetic without the per-call overhead (BLAS and LAPACK still do the matrix products and
solves, through SciPy's bindings).

A kernel is ordinary NumPy code: it reads like the rest of the project and runs as plain Python
with ``NUMBA_DISABLE_JIT=1`` (for a debugger, or to check a kernel against the interpreter).
Compiled code is cached on disk next to the module (``__pycache__``), so only the first run on a
machine pays the compilation (tens of seconds for all kernels); blocks call their kernels once
while they are built, so that a first run compiles before its control loop starts, never inside
a tick.

Kernels take float64 arrays: the plain-Python functions that wrap them convert their arguments
(``np.asarray(x, dtype=float)``), so callers may still pass lists. numba compiles one version per
combination of argument types, and a read-only array (what Drake's ``get_value()`` of a state
gives) is a type of its own: :func:`warm_up` runs a block's real tick once, so that the versions
compiled are exactly those its ticks use.
"""

import logging
import time

import numba
import numpy as np
from pydrake.systems.analysis import Simulator

_log = logging.getLogger(__name__)


#: Every kernel defined so far (modules register theirs when imported).
_KERNELS = []


def kernel(function):
    """``numba.njit`` with the on-disk cache: ``function`` compiled on its first call."""
    dispatcher = numba.njit(cache=True)(function)
    _KERNELS.append(dispatcher)
    return dispatcher


def uncached_kernels() -> list[str]:
    """Names of the imported kernels that have no compiled version on disk yet (or one of a
    different source): what the next diagram build will compile. Empty with NUMBA_DISABLE_JIT.

    Asks numba's own index (``_load_index``: empty when there is none or when its stamp, a hash
    of the source file's contents, does not match), not the files' times: a checkout that
    rewrites a module unchanged gives it a newer time, and numba rightly keeps its cache."""
    missing = []
    for dispatcher in _KERNELS:
        try:  # numba's cache bookkeeping; a numba without it just gets no announcement
            cache_file = dispatcher._cache._cache_file
            fresh = bool(cache_file._load_index())
        except AttributeError:
            continue
        if not fresh:
            missing.append(dispatcher.py_func.__qualname__)
    return missing


def announce_compilation() -> None:
    """Logs, before a build compiles anything, that it is about to and about how long it takes
    (the first run on a machine; later runs load the cache in about a second)."""
    missing = uncached_kernels()
    if missing:
        _log.info("first run on this machine: compiling %d of %d kernels of the per-tick math "
                  "(about 45-90 s on 2 cores; cached for later runs)", len(missing), len(_KERNELS))


def floats(a) -> np.ndarray:
    """``a`` as a C-contiguous float64 array (what the kernels are compiled for)."""
    return np.ascontiguousarray(a, dtype=float)


def warm_up(system, duration_s: float) -> None:
    """Runs ``system`` alone for ``duration_s`` on a scratch context (every vector input fixed at
    zero) and evaluates its outputs: the kernels that its events and outputs call are compiled,
    or loaded from the cache, with a tick's argument types, before any simulation starts."""
    start = time.perf_counter()
    context = system.CreateDefaultContext()
    for i in range(system.num_input_ports()):
        port = system.get_input_port(i)
        port.FixValue(context, np.zeros(port.size()))
    simulator = Simulator(system, context)
    simulator.Initialize()
    simulator.AdvanceTo(duration_s)
    for i in range(system.num_output_ports()):
        system.get_output_port(i).Eval(context)
    seconds = time.perf_counter() - start
    if seconds > 1.0:  # compiled, not loaded from the cache: say where the time went
        _log.info("%s: compiled its kernels in %.0f s (cached for later runs)",
                  system.get_name() or type(system).__name__, seconds)
