"""CPU cores and the worker threads rptcal runs work on besides the main thread."""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

__all__ = ["usable_cores", "worker_pool"]

_POOL: ThreadPoolExecutor | None = None
_POOL_LOCK = threading.Lock()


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


def worker_pool() -> ThreadPoolExecutor:
    """The process's pool of worker threads, one per usable core, made on first use.

    It lives as long as the process: a thread keeps its own allocator arena, and a new thread
    for every call would have its arrays fault in (and zero) fresh pages each time, which on an
    hour-long log costs what the thread saves. Tasks put in it must not wait for other tasks of
    it.

    Returns
    -------
    concurrent.futures.ThreadPoolExecutor
        The pool.
    """
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(usable_cores(), thread_name_prefix="rptcal-worker")
        return _POOL
