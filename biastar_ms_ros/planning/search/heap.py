"""A 4-ary min-heap over parallel arrays, for the compiled search loops.

An entry ``i`` is ``(key[i], payload[i], g_at_push[i])`` with ``payload = node << 8 | keep``:
entries are ordered by ``(key, payload)`` lexicographically, i.e. by key, then by the smaller
flat node index (the loops' tie-breaking), then by the keep byte.  ``g_at_push`` is the
node's g when the entry was pushed: since a node is pushed only when its g strictly drops,
the entry with ``g_at_push == g[node]`` is the node's latest (lazy deletion: older entries
are skipped when popped).  ``keep`` is the 8-bit set of moves worth relaxing from the node
(see :func:`~.search_grid.keep_masks`).  Four children per node: half the depth of a
binary heap, and the children share a cache line.

The functions take the arrays and the current size and return the new size; the caller
guarantees capacity (``size < len(key)`` before a push) -- they do not check bounds.
"""
from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["flat_pop", "flat_push", "heap_pop", "heap_push", "new_heap"]


def new_heap(capacity: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Empty heap arrays (key float64, payload int64, g_at_push float64)."""
    return (np.empty(capacity, np.float64), np.empty(capacity, np.int64),
            np.empty(capacity, np.float64))


@njit(cache=True, nogil=True)
def heap_push(hk, hp, hg, size, key, node, g, keep):
    """Insert an entry; returns the new size (``size + 1``)."""
    p = (np.int64(node) << 8) | keep
    i = size
    while i > 0:
        q = (i - 1) >> 2
        qk = hk[q]
        if qk < key or (qk == key and hp[q] < p):
            break
        hk[i] = qk
        hp[i] = hp[q]
        hg[i] = hg[q]
        i = q
    hk[i] = key
    hp[i] = p
    hg[i] = g
    return size + 1


@njit(cache=True, nogil=True)
def heap_pop(hk, hp, hg, size):
    """Remove the smallest entry (``size > 0``); returns (key, node, g_at_push, keep,
    new size)."""
    key, p, g = hk[0], hp[0], hg[0]
    size -= 1
    if size > 0:
        lk, lp, lg = hk[size], hp[size], hg[size]
        i = 0
        while True:
            c = 4 * i + 1
            if c >= size:
                break
            end = c + 4 if c + 4 <= size else size
            best = c
            bk = hk[c]
            bp = hp[c]
            for j in range(c + 1, end):
                jk = hk[j]
                if jk < bk or (jk == bk and hp[j] < bp):
                    best = j
                    bk = jk
                    bp = hp[j]
            if lk < bk or (lk == bk and lp < bp):
                break
            hk[i] = bk
            hp[i] = bp
            hg[i] = hg[best]
            i = best
        hk[i] = lk
        hp[i] = lp
        hg[i] = lg
    return key, p >> 8, g, p & 255, size


# -- the pair heap of the plain A* loop ----------------------------------------------------------
# One float64 array ``hx`` of 2 * capacity: entry i is ``hx[2 i]`` (key) and ``hx[2 i + 1]``
# (payload ``node << 8 | keep`` as a float64: an integer below 2^39, exact in a double),
# ordered by (key, payload) like the heap above.  There is no g_at_push: in the plain A* loop
# (unidirectional, exact double keys ``g + w h`` with h a function of the node) a node's
# older entries never pop before its latest one (see :func:`~.astar.plain_chunk`).  A key
# and its payload share a cache line, and the four children of a node span 64 bytes: about
# a quarter less time per expansion than the three parallel arrays on the Moving AI maps
# (the same pops in the same order).


@njit(cache=True, nogil=True, inline="always")
def flat_push(hx, size, key, p):
    """Insert (``key``, payload ``p``) into the pair heap ``hx``; returns ``size + 1``."""
    i = size
    while i > 0:
        q = (i - 1) >> 2
        qk = hx[2 * q]
        if qk < key or (qk == key and hx[2 * q + 1] < p):
            break
        hx[2 * i] = qk
        hx[2 * i + 1] = hx[2 * q + 1]
        i = q
    hx[2 * i] = key
    hx[2 * i + 1] = p
    return size + 1


@njit(cache=True, nogil=True, inline="always")
def flat_pop(hx, size):
    """Remove the smallest entry of the pair heap (``size > 0``); returns (key, payload as a
    float64, new size)."""
    key = hx[0]
    p = hx[1]
    size -= 1
    if size > 0:
        lk = hx[2 * size]
        lp = hx[2 * size + 1]
        i = 0
        while True:
            c = 4 * i + 1
            if c >= size:
                break
            end = c + 4 if c + 4 <= size else size
            best = c
            bk = hx[2 * c]
            bp = hx[2 * c + 1]
            for j in range(c + 1, end):
                jk = hx[2 * j]
                if jk < bk or (jk == bk and hx[2 * j + 1] < bp):
                    best = j
                    bk = jk
                    bp = hx[2 * j + 1]
            if lk < bk or (lk == bk and lp < bp):
                break
            hx[2 * i] = bk
            hx[2 * i + 1] = bp
            i = best
        hx[2 * i] = lk
        hx[2 * i + 1] = lp
    return key, p, size
