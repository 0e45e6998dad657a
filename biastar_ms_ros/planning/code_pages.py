"""Releasing the compiler's code pages once the compiled kernels are loaded.

numba compiles and loads kernels through LLVM (llvmlite's ``libllvmlite.so``, ~170 MB on
disk).  Initialising LLVM and loading kernels from numba's cache executes code all over
that library: ~55-70 MiB of its pages end up mapped into the process (file pages, counted
in its resident set) and stay there, although a process whose kernels are all loaded never
runs LLVM code again (calling a compiled kernel goes from numba's dispatcher straight into
the kernel's machine code).  :func:`release_compiler_code` unmaps those pages from the
process (``madvise(MADV_DONTNEED)``): they stay in the kernel's page cache (reclaimable,
shared with any other process that maps the library) and are mapped back, page by page,
the next time LLVM runs (a kernel compiled or loaded later: a pipeline warmed after a
parameter change, a kernel signature no warm-up covered), after which the next release
drops them again.

Only pages that are exactly the file's contents are released: the library's mappings that
are not writable and hold no private (copy-on-write) page, i.e. its code and read-only
data; its relocated and writable data are never touched.  Linux only; elsewhere (or
without llvmlite loaded) nothing happens.  Measured in docs/performance.md
(``benchmarks/rss_fixed.py``, ``benchmarks/rss_node.py``).
"""
from __future__ import annotations

import ctypes
import sys
from pathlib import Path

__all__ = ["LIBRARY_NAME", "compiler_mappings", "release_compiler_code"]

#: The shared library whose clean pages are released.
LIBRARY_NAME = "libllvmlite.so"
_MADV_DONTNEED = 4  # <sys/mman.h>, Linux
_SMAPS = Path("/proc/self/smaps")


def compiler_mappings(name: str = LIBRARY_NAME) -> list[dict]:
    """The mappings of ``name`` in this process (from ``/proc/self/smaps``): each a dict with
    ``start``, ``end`` (addresses), ``perms``, ``rss_kib`` and ``private_kib`` (its
    anonymous, i.e. copy-on-write, KiB).  Empty when the library is not loaded or there is
    no ``/proc``."""
    out: list[dict] = []
    try:
        lines = _SMAPS.read_text().splitlines()
    except OSError:
        return out
    cur: dict | None = None
    for line in lines:
        fields = line.split()
        if not fields:
            continue
        if not fields[0].endswith(":") and "-" in fields[0]:
            path = fields[5] if len(fields) > 5 else ""
            if Path(path).name == name:
                lo, hi = (int(x, 16) for x in fields[0].split("-"))
                cur = dict(start=lo, end=hi, perms=fields[1], rss_kib=0, private_kib=0)
                out.append(cur)
            else:
                cur = None
        elif cur is not None and fields[0] == "Rss:":
            cur["rss_kib"] = int(fields[1])
        elif cur is not None and fields[0] == "Anonymous:":
            cur["private_kib"] = int(fields[1])
    return out


def release_compiler_code(name: str = LIBRARY_NAME) -> float:
    """Unmap the resident clean pages of ``name`` (see the module notes) from this process;
    returns the MiB they were (0.0 when none, or not on Linux).  Safe at any time, also
    while another thread runs LLVM: a released page is mapped back when it is next used."""
    if not sys.platform.startswith("linux"):
        return 0.0
    try:
        madvise = ctypes.CDLL(None, use_errno=True).madvise
    except (OSError, AttributeError):
        return 0.0
    madvise.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
    madvise.restype = ctypes.c_int
    released = 0
    for m in compiler_mappings(name):
        if "w" in m["perms"] or m["private_kib"] != 0 or m["rss_kib"] == 0:
            continue  # writable or copy-on-write pages: the process's own data, kept
        if madvise(m["start"], m["end"] - m["start"], _MADV_DONTNEED) == 0:
            released += m["rss_kib"]
    return released / 1024.0
