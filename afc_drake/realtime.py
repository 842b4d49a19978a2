"""Keeping Python's garbage collector out of the control loop's timing.

CPython's cyclic collector runs when enough container objects (tuples, lists, dataclasses) have
been allocated, and a collection of the oldest generation walks every tracked object in the
process: after importing pydrake, NumPy and matplotlib and building a diagram, that is some
10^5 objects, all of them alive until the run ends. A collection that lands inside a controller
tick makes that tick the slowest of the run (the p99 tick; ``scripts/benchmark_controller.py``
measures it, docs/results.md).

:func:`frozen_heap` moves everything alive when the loop starts (the imports, the diagram, its
contexts) into the collector's permanent generation for the length of the loop, Python's own
tool for this (:func:`gc.freeze`). The collector keeps running on what the loop allocates, so
garbage cycles made during the run are still collected; on leaving, the frozen objects are handed
back, so a process that runs many scenarios (the tests, ``afc-compare``) frees old diagrams as
before.
"""

import gc
import os
from contextlib import contextmanager

import numpy as np


@contextmanager
def frozen_heap():
    """Context manager: ``gc.collect(); gc.freeze()`` on entry, ``gc.unfreeze()`` on exit."""
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def log_at_doubling(count: int) -> bool:
    """True at counts 1, 2, 4, 8, ...: a condition that repeats every tick (a rejected sample, a
    non-finite residual) is logged at ever longer intervals, never once per tick of the loop."""
    return count > 0 and count & (count - 1) == 0


def percentiles_ms(name: str, seconds) -> dict:
    """``{name_p50_ms, name_p99_ms, name_max_ms}`` of durations in seconds (None without any)."""
    ms = np.asarray(seconds, float) * 1e3
    if not ms.size:
        return {f"{name}_p50_ms": None, f"{name}_p99_ms": None, f"{name}_max_ms": None}
    return {f"{name}_p50_ms": float(np.percentile(ms, 50)), f"{name}_p99_ms": float(np.percentile(ms, 99)),
            f"{name}_max_ms": float(ms.max())}


def pin_to_cpu(cpu) -> str:
    """Pins this process to CPU ``cpu`` (an int; None leaves it alone); returns what was done, for
    the program's start-up line. Unprivileged, unlike a real-time scheduling class."""
    if cpu is None:
        return "no CPU pinning"
    available = sorted(os.sched_getaffinity(0))
    if cpu not in available:
        raise ValueError(f"--cpu {cpu}: this process may run on CPUs {available}")
    os.sched_setaffinity(0, {cpu})
    return f"pinned to CPU {cpu}"
