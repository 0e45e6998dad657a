"""Zeroed buffers whose untouched parts take no memory, also on kernels with transparent
huge pages.

A large ``np.zeros`` is fresh anonymous memory: a page becomes resident only when written.
But numpy asks the kernel for transparent huge pages on every array of 4 MiB and more
(``madvise(MADV_HUGEPAGE)``), and with THP in ``madvise`` or ``always`` mode the first
write into a 2 MiB region then makes all of it resident.  A search's g array is written in
a band along its path: on a 4000 x 4000 grid a corner-to-corner search (about 4000
expansions) touched every 2 MiB region of its 128 MiB g, so all of it was resident; with
4 KiB pages it holds what the band touches.  :func:`lazy_zeros` asks for normal pages
(``madvise(MADV_NOHUGEPAGE)``) on the buffers written sparsely: the search's g and slot
index arrays, the expanded-cell mask.  Where the call is missing (not Linux, no libc) it
is ``np.zeros``.
"""
from __future__ import annotations

import ctypes
import mmap

import numpy as np

__all__ = ["lazy_zeros"]

_MADV_NOHUGEPAGE = 14 + 1  # <sys/mman.h>: MADV_HUGEPAGE 14, MADV_NOHUGEPAGE 15
#: Arrays below this size never get huge pages from numpy (its own threshold is 4 MiB).
_MIN_BYTES = 1 << 22


def _madvise():
    try:
        f = ctypes.CDLL(None, use_errno=True).madvise
    except (OSError, AttributeError):
        return None
    f.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
    f.restype = ctypes.c_int
    return f


_MADVISE = _madvise()


def lazy_zeros(n: int, dtype) -> np.ndarray:
    """``np.zeros(n, dtype)`` backed by normal pages (see the module notes): only the 4 KiB
    pages written take memory.  The advice covers the whole pages inside the array."""
    a = np.zeros(n, dtype=dtype)
    if _MADVISE is not None and a.nbytes >= _MIN_BYTES:
        page = mmap.PAGESIZE
        p = a.ctypes.data
        start = (p + page - 1) // page * page
        end = (p + a.nbytes) // page * page
        if end > start:
            _MADVISE(start, end - start, _MADV_NOHUGEPAGE)  # advice only: a failure is harmless
    return a
