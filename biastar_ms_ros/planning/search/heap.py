"""A binary min-heap over parallel arrays, for the compiled search loops.

An entry ``i`` is ``(key[i], node[i], g_at_push[i], keep[i])``; entries are ordered by
``(key, node)`` lexicographically (the smaller flat index wins a tie of keys), which is
the order the loops' tie-breaking is defined in.  ``g_at_push`` is the node's g when the
entry was pushed: since a node is pushed only when its g strictly drops, the entry with
``g_at_push == g[node]`` is the node's latest (lazy deletion: older entries are skipped
when popped).  ``keep`` is the 8-bit set of moves worth relaxing from the node (see
:func:`~.search_grid.keep_masks`).

The functions take the arrays and the current size and return the new size; the caller
guarantees capacity (``size < len(key)`` before a push) -- they do not check bounds.
"""
from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["heap_pop", "heap_push", "new_heap"]


def new_heap(capacity: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Empty heap arrays (key float64, node int32, g_at_push float64, keep uint8)."""
    return (np.empty(capacity, np.float64), np.empty(capacity, np.int32),
            np.empty(capacity, np.float64), np.empty(capacity, np.uint8))


@njit(cache=True)
def heap_push(hk, hv, hg, hm, size, key, node, g, keep):
    """Insert an entry; returns the new size (``size + 1``)."""
    i = size
    while i > 0:
        p = (i - 1) >> 1
        pk = hk[p]
        if pk < key or (pk == key and hv[p] < node):
            break
        hk[i] = pk
        hv[i] = hv[p]
        hg[i] = hg[p]
        hm[i] = hm[p]
        i = p
    hk[i] = key
    hv[i] = node
    hg[i] = g
    hm[i] = keep
    return size + 1


@njit(cache=True)
def heap_pop(hk, hv, hg, hm, size):
    """Remove the smallest entry (``size > 0``); returns (key, node, g_at_push, keep,
    new size)."""
    key, node, g, keep = hk[0], hv[0], hg[0], hm[0]
    size -= 1
    if size > 0:
        lk, lv, lg, lm = hk[size], hv[size], hg[size], hm[size]
        i = 0
        while True:
            c = 2 * i + 1
            if c >= size:
                break
            r = c + 1
            if r < size and (hk[r] < hk[c] or (hk[r] == hk[c] and hv[r] < hv[c])):
                c = r
            ck = hk[c]
            if lk < ck or (lk == ck and lv < hv[c]):
                break
            hk[i] = ck
            hv[i] = hv[c]
            hg[i] = hg[c]
            hm[i] = hm[c]
            i = c
        hk[i] = lk
        hv[i] = lv
        hg[i] = lg
        hm[i] = lm
    return key, node, g, keep, size
