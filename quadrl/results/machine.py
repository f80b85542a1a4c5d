"""What machine a number was measured on: the one description that every report writes.

Standard library only (package versions come from the installed metadata, so that a
numpy-level report does not import torch to name its version).
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import os
import platform
from collections.abc import Iterable

PACKAGES = ("torch", "torchrl", "tensordict")
"""Packages whose installed version :func:`machine_info` reports by default."""


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``; ``platform`` elsewhere)."""
    with contextlib.suppress(OSError), open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine() or "unknown"


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS has one)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def load_average() -> str:
    """1-, 5- and 15-minute load averages, e.g. ``"2.1 1.7 1.9"`` (``"n/a"`` where the OS
    has none)."""
    try:
        return " ".join(f"{x:.1f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


def machine_info(packages: Iterable[str] = PACKAGES, load: bool = True) -> dict[str, str]:
    """CPU, cores, memory, OS, Python and package versions, and (with ``load``) the
    current load average: the machine table of every report and benchmark.

    Args:
        packages: distributions whose installed version to report (missing ones are left
            out).
        load: also report the load average now (``"load average"``).

    Returns:
        ``{name: value}`` strings in a fixed order.
    """
    info = {"cpu": cpu_model(), "cores": str(os.cpu_count())}
    usable = usable_cores()
    if str(usable) != info["cores"]:
        info["usable cores"] = str(usable)
    with contextlib.suppress(ValueError, OSError, AttributeError):
        pages, size = os.sysconf("SC_PHYS_PAGES"), os.sysconf("SC_PAGE_SIZE")
        info["memory"] = f"{pages * size / 2**30:.0f} GiB"
    info["os"] = platform.platform()
    info["python"] = platform.python_version()
    for name in packages:
        with contextlib.suppress(importlib.metadata.PackageNotFoundError):
            info[name] = importlib.metadata.version(name)
    if load:
        info["load average"] = load_average()
    return info


def machine_line(info: dict[str, str] | None = None) -> str:
    """``"Machine: cpu X; cores 2; ..."``: :func:`machine_info` as one sentence."""
    info = machine_info() if info is None else info
    return "Machine: " + "; ".join(f"{k} {v}" for k, v in info.items()) + "."
