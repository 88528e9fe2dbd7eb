"""How many CPU cores this process may use: the bound of every thread pool rptcal starts."""

from __future__ import annotations

import os

__all__ = ["usable_cores"]


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity, else the machine's count), at least 1.

    Returns
    -------
    int
        The number of cores.
    """
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)
