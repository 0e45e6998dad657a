"""glibc malloc set-up of the node processes: large blocks go back to the OS when freed.

glibc serves a request below its mmap threshold from the heap, and the threshold grows
(up to 32 MiB) each time a larger mmap'd block is freed.  A planner process frees map-sized
arrays (an ``OccupancyGrid``'s data, the preparation's temporaries, a plan's mask) of
megabytes: after the first of them, blocks of that size come from the heap, are zeroed
there by ``calloc`` (resident at once, where an mmap'd zero page costs nothing until it is
touched) and stay resident after ``free`` (heap fragments glibc does not trim).  Fixing the
threshold (which also stops its growth) keeps every block of at least
:data:`MMAP_THRESHOLD_BYTES` mmap'd: unmapped when freed, lazily zeroed when made.  Cost: a
system call per such block and its page faults, microseconds next to filling megabytes.
Measured in docs/performance.md (``benchmarks/rss_node.py``).
"""
from __future__ import annotations

import ctypes

__all__ = ["MMAP_THRESHOLD_BYTES", "return_large_blocks_to_os"]

#: Blocks of at least this many bytes are mmap'd (glibc's default starts at 128 KiB and grows).
MMAP_THRESHOLD_BYTES = 1 << 20
_M_MMAP_THRESHOLD = -3  # glibc's mallopt parameter (malloc.h)


def return_large_blocks_to_os(threshold_bytes: int = MMAP_THRESHOLD_BYTES) -> bool:
    """Fix glibc's mmap threshold at ``threshold_bytes`` for this process (see the module
    notes); returns whether it was set (False where the C library has no ``mallopt``, e.g.
    not glibc: then nothing changes).  Call it once, early, from an entry point."""
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, int(threshold_bytes)))
