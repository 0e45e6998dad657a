"""Per-cell cost multipliers as the compiled loops read them: a float64 array, or a coded
grid (one uint8 code per cell into a 256-entry float64 table).

A costmap's multipliers are ``m = 1 + cost_weight * value / 100`` of the cell's byte
(:func:`.costmap.cost_layers`): at most 256 distinct float64 values.  Stored as codes they
take 1 byte per cell instead of 8, and ``table[code]`` is the SAME float64 the float grid
would hold, bit for bit, so every edge cost, g and path is unchanged.

:class:`Coded` is a ``(codes, table)`` named tuple; numba types it as a tuple and compiles
a kernel apart for it, so one kernel body serves both layouts when it reads a multiplier
through :func:`mult_at` (flat index) or :func:`cost_at` (row, column): ``m[i]`` on a float
array, ``table[codes[i]]`` on a :class:`Coded` (inlined).  ``table`` always has 256 entries,
so any uint8 code is in range: a coded grid needs no per-cell validation, only its table's.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.extending import overload

__all__ = ["Coded", "TABLE_SIZE", "check_coded", "cost_at", "encode", "fill_border", "is_coded",
           "mult_at"]

#: Entries of a :class:`Coded` table (every uint8 code).
TABLE_SIZE = 256


class Coded(NamedTuple):
    """Multipliers as ``table[codes]``: ``codes`` uint8 (any shape: the flat padded grid of a
    search, or an (H, W) view for stage 2), ``table`` float64 (256,), unitless, >= 1."""

    codes: np.ndarray
    table: np.ndarray


def is_coded(m: object) -> bool:
    """Whether ``m`` is a :class:`Coded` grid (else a float array, or None)."""
    return isinstance(m, Coded)


def check_coded(m: Coded, shape: tuple[int, ...] | None = None) -> Coded:
    """``m`` if its codes are a uint8 array (of ``shape`` when given) and its table a
    float64 (256,) C-contiguous array of finite values >= 1; ValueError otherwise.  O(256):
    no cell is scanned (every code indexes the table)."""
    c, t = m.codes, m.table
    if not (isinstance(c, np.ndarray) and c.dtype == np.uint8):
        raise ValueError(f"coded multipliers: codes must be a uint8 array, got "
                         f"{getattr(c, 'dtype', type(c))}")
    if shape is not None and c.shape != tuple(shape):
        raise ValueError(f"cost must have the grid's shape {tuple(shape)}, got {c.shape}")
    if not (isinstance(t, np.ndarray) and t.dtype == np.float64 and t.shape == (TABLE_SIZE,)
            and t.flags.c_contiguous):
        raise ValueError("coded multipliers: the table must be C-contiguous float64 (256,)")
    if not (t.min() >= 1.0 and np.isfinite(t.max())):
        raise ValueError("cost multipliers must be finite and >= 1")
    return m


def mult_at(m, i):
    """The multiplier at flat index ``i`` of ``m`` (a 1-D float array or a :class:`Coded`
    of 1-D codes).  Compiled code inlines it; from Python it works too (slowly)."""
    if isinstance(m, tuple):
        return m[1][m[0][i]]
    return m[i]


def cost_at(m, r, c):
    """The multiplier at cell (r, c) of ``m`` (a 2-D float array or a :class:`Coded` of 2-D
    codes); see :func:`mult_at`."""
    if isinstance(m, tuple):
        return m[1][m[0][r, c]]
    return m[r, c]


@overload(mult_at, inline="always")
def _mult_at_impl(m, i):
    if isinstance(m, types.BaseTuple):
        def coded(m, i):
            return m[1][m[0][i]]
        return coded

    def flat(m, i):
        return m[i]
    return flat


@overload(cost_at, inline="always")
def _cost_at_impl(m, r, c):
    if isinstance(m, types.BaseTuple):
        def coded(m, r, c):
            return m[1][m[0][r, c]]
        return coded

    def grid(m, r, c):
        return m[r, c]
    return grid


def encode(cost: np.ndarray, blocked: np.ndarray, out: np.ndarray) -> np.ndarray | None:
    """Code the multipliers of the free cells of ``cost`` (C-contiguous float64 (H, W)) into
    ``out`` (uint8 (H + 2, W + 2): the padded grid; code 0 = 1.0 on the border and on
    ``blocked`` cells): returns the float64 (256,) table (unused entries 1.0), or None when
    the free cells hold more than 255 distinct values other than 1.0 (``out`` partly
    written).  Raises ValueError when a free cell's multiplier is not finite or < 1."""
    table = np.ones(TABLE_SIZE, dtype=np.float64)
    n = _encode_kernel(blocked, cost, cost.view(np.uint64), out, table,
                       np.full(4 * TABLE_SIZE, -1, dtype=np.int64))
    if n == -1:
        raise ValueError("cost multipliers must be finite and >= 1 on free cells")
    if n < 0:
        return None
    return table


@njit(cache=True, nogil=True, inline="always")
def fill_border(a, value):
    """Set the one-cell border of a padded (H + 2, W + 2) array ``a`` to ``value``."""
    h2, w2 = a.shape
    for c in range(w2):
        a[0, c] = value
        a[h2 - 1, c] = value
    for r in range(1, h2 - 1):
        a[r, 0] = value
        a[r, w2 - 1] = value


@njit(cache=True, nogil=True)
def _encode_kernel(blocked, cost, cost_bits, out, table, slots):
    """:func:`encode`'s pass: codes in order of first appearance (code 0 is 1.0), found
    through an open-addressing hash of the value's bits (``slots``: 1024 entries, -1 =
    empty, else the code).  Returns the number of codes, -1 for an invalid free cell, -2
    when a 257th distinct value appears.  Equal bits are equal values here (every accepted
    value is finite and >= 1: no NaN, no signed zero)."""
    h, w = blocked.shape
    mask = slots.shape[0] - 1
    one = np.uint64(0x3FF0000000000000)  # the bits of 1.0
    n = 1  # code 0 = 1.0
    fill_border(out, 0)
    for r in range(h):
        for c in range(w):
            if blocked[r, c]:
                out[r + 1, c + 1] = 0
                continue
            m = cost[r, c]
            if not (m >= 1.0 and m < np.inf):  # False for NaN too
                return -1
            b = cost_bits[r, c]
            if b == one:
                out[r + 1, c + 1] = 0
                continue
            s = np.int64((b * np.uint64(0x9E3779B97F4A7C15)) >> np.uint64(54)) & mask
            while True:
                k = slots[s]
                if k < 0:
                    if n == table.shape[0]:
                        return -2
                    slots[s] = n
                    table[n] = m
                    k = n
                    n += 1
                    break
                if table[k] == m:  # finite, >= 1: equal values have equal bits
                    break
                s = (s + 1) & mask
            out[r + 1, c + 1] = k
    return n

