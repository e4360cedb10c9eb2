"""CPU threads for streaming inference: OpenMP spinning and the default torch thread count."""

from __future__ import annotations

import os
import sys

#: libgomp spin iterations before an idle OpenMP worker sleeps (see :func:`bounded_openmp_spin`).
GOMP_SPIN_ITERATIONS = 100_000


def bounded_openmp_spin() -> None:
    """Let idle OpenMP workers spin briefly, then sleep (before torch is imported; an explicit
    ``OMP_WAIT_POLICY`` or ``GOMP_SPINCOUNT`` wins).

    Measured on a 2-core Xeon shared with other processes (``simvo bench stream``): with
    ``OMP_WAIT_POLICY=PASSIVE`` (spin count 0, used before) every parallel region has to wake its
    worker and the small preset's engine ran ~2.8x slower on two threads than with libgomp's
    default spinning; ``GOMP_SPINCOUNT=100000`` (tens of microseconds) was as fast as the default
    (300,000) and gives the core back sooner to the reader thread and other processes, which
    spinning workers without a bound starved (tiny models ~70x slower).
    """
    if "torch" not in sys.modules and "OMP_WAIT_POLICY" not in os.environ:
        os.environ.setdefault("GOMP_SPINCOUNT", str(GOMP_SPIN_ITERATIONS))


def default_threads() -> int:
    """Torch threads when --threads is not given: the usable CPUs less one for the reader thread, at least 1."""
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, cpus - 1)
