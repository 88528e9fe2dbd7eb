"""The C allocator of this process: keep freed memory for the next arrays (glibc's malloc).

A long log's analysis makes and drops many temporary arrays of 0.1–30 MB (the block means of an
hour at 1 kHz are 72 000 floats, 576 kB, and the plateau detector makes dozens of them per
signal). glibc's ``malloc`` hands a block above its mmap threshold (128 kB at first, raised to the
size of such a block once one is freed) straight back to the OS when it is freed, and trims the
top of a heap beyond twice that threshold, so the next array of the same size faults its pages
in again and the kernel zeroes them. On a virtual machine a page fault is costly: the plateaus
of one drivetrain of such a log took some 2 800 faults and a third of their time on them.

:func:`keep_freed_memory` sets both thresholds once per process (which also ends their
adjustment): blocks below :data:`MMAP_THRESHOLD` come from the heaps, and up to
:data:`TRIM_THRESHOLD` of freed memory at the top of a heap stays mapped for the next arrays.
Only the placement of memory changes, never a value. Elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import functools
import sys

__all__ = ["MMAP_THRESHOLD", "TRIM_THRESHOLD", "keep_freed_memory"]

#: Blocks at least this large are mapped from the OS one by one (glibc's largest value) [byte].
MMAP_THRESHOLD = 32 * 1024 * 1024
#: Freed memory at the top of a heap beyond this is handed back to the OS [byte].
TRIM_THRESHOLD = 64 * 1024 * 1024

_M_TRIM_THRESHOLD = -1  # mallopt parameters of glibc's <malloc.h>
_M_MMAP_THRESHOLD = -3


@functools.lru_cache(maxsize=1)
def keep_freed_memory() -> bool:
    """Have ``malloc`` keep freed memory for the next arrays (module notes), once per process.

    Returns
    -------
    bool
        Whether both thresholds were set (False where the C library is not glibc).
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
        libc.gnu_get_libc_version  # noqa: B018 (glibc only: musl's mallopt does nothing)
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and \
        bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
