"""Keep freed memory in an engine process, so that its next run reuses it.

A 25 s run at 1 kHz holds about 11 MB of results (states, commands, disturbances,
references). With glibc's defaults, blocks that large are mapped fresh for a run and
unmapped when freed, or trimmed off the heap's top, so each run touches some 2800 new
pages; a page fault costs microseconds on a virtual machine, a sizeable part of a compiled
run (docs/performance.md). With
:func:`retain_freed_memory`, blocks up to 32 MiB come from the heap and the heap is not
trimmed, so a process's later runs fault in no page: its memory stays at its peak.

The setting is the whole process's, so the tools make it for their own process (an offline
run, a campaign's workers, the bench); importing the library never does. Without glibc it
does nothing.
"""

from __future__ import annotations

import ctypes

# mallopt(3) parameters of glibc's malloc.h
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
#: Blocks up to this size come from the heap (glibc's largest mmap threshold on 64 bits).
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024
#: The heap is trimmed only when this much is free at its top.
TRIM_THRESHOLD_BYTES = 1024 ** 3

_retained = False


def retain_freed_memory() -> bool:
    """Set the C allocator so freed memory is kept for reuse; True if it is (glibc)."""
    global _retained
    if _retained:
        return True
    try:
        mallopt = ctypes.CDLL(None).mallopt    # the C library this process runs on
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    _retained = (mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) == 1
                 and mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES) == 1)
    return _retained
