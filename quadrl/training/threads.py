"""The torch intra-op thread count: ``torch_threads: 0`` picks it from the idle cores.

Measured on the 2-core machine (``docs/benchmarks.md``, "Threads"): with the cores to
itself, a second thread makes training 30-40 % faster; with any other process on them, two
threads collapse to a fraction of one thread's speed (4-26x slower), because the intra-op
workers spin waiting for each other while the OS runs someone else. So more threads pay
only on cores nobody else uses. ``auto`` counts as idle what the 1-minute load average
leaves free after this process's own thread, and is re-read every iteration, so a run that
started alone drops to one thread when others start.
"""

from __future__ import annotations

import os

import torch

AUTO = 0
"""The ``torch_threads`` value that selects :func:`auto_threads`."""

MAX_AUTO_THREADS = 4
"""Cap of the automatic choice: the update's matmuls (64-wide layers) gain little beyond it."""


def auto_threads(max_threads: int = MAX_AUTO_THREADS) -> int:
    """``1 + idle cores`` beyond this process's first thread, in ``[1, max_threads]``.

    Idle cores: usable cores minus the 1-minute load average (which counts this process
    too, so one core is always kept for it). On a busy 2-core machine this is 1.
    """
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    try:
        load = os.getloadavg()[0]
    except OSError:  # no load average on this platform: be safe
        return 1
    idle = int((cores or 1) - max(load, 1.0))
    return max(1, min(max_threads, 1 + idle))


def resolve_threads(requested: int | None) -> int | None:
    """The thread count for ``torch_threads``: ``None`` keeps torch's default, ``0`` is
    :func:`auto_threads`, a positive int is taken as given."""
    if requested is None:
        return None
    if requested == AUTO:
        return auto_threads()
    return requested


def apply_threads(requested: int | None) -> None:
    """``torch.set_num_threads`` for ``torch_threads`` (no call when it would not change)."""
    n = resolve_threads(requested)
    if n is not None and n != torch.get_num_threads():
        torch.set_num_threads(n)
