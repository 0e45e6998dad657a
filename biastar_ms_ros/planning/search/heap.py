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

__all__ = ["flat_pop", "flat_sift_up", "flat_update", "heap_pop", "heap_push", "indexed_pop",
           "indexed_update",
           "new_heap"]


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


@njit(cache=True, nogil=True, inline="always")
def _min_child(hk, hp, c, size):
    """The smallest of the (up to) four children ``c .. c + 3`` of a 4-ary heap over
    ``(hk, hp)`` (key, then node code, as every heap here orders): (index, key, code)."""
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
    return best, bk, bp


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
            best, bk, bp = _min_child(hk, hp, c, size)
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


# -- the indexed pair heap of the plain A* loop and the flat bidirectional loop ---------------
# One float64 array ``hx`` of 2 * capacity: entry i is ``hx[2 i]`` (key) and ``hx[2 i + 1]``
# (payload ``node << 8 | keep`` as a float64: an integer below 2^39, exact in a double),
# ordered by (key, payload) like the heap above, and ``pos`` (int32, one per node): the
# node's slot + 1, 0 when it is not in the heap.  One entry per node (a lower g moves the
# entry up: :func:`flat_sift_up` from its slot), so no stale entries are pushed or popped
# (on the open Moving AI maps the lazy heap popped 1.2-1.6 entries per expansion) and the
# heap holds only the open nodes.  A key and its payload share a cache line, and the four
# children of a node span 64 bytes.  The bidirectional loop's keys may also grow
# (:func:`flat_update` sifts up or down).  Callers guarantee capacity and valid slots.


@njit(cache=True, nogil=True, inline="always")
def _flat_set(hx, pos, i, key, p):
    """Store (``key``, payload ``p``) in slot ``i`` of the flat heap and record the slot."""
    hx[2 * i] = key
    hx[2 * i + 1] = p
    pos[np.int64(p) >> 8] = i + 1


@njit(cache=True, nogil=True, inline="always")
def flat_sift_up(hx, pos, i, key, p):
    """Place (``key``, payload ``p``) at slot ``i`` (a new slot at the end, or the slot of
    the same node's entry whose key is not smaller) and sift it up, keeping ``pos``."""
    while i > 0:
        q = (i - 1) >> 2
        qk = hx[2 * q]
        qp = hx[2 * q + 1]
        if qk < key or (qk == key and qp < p):
            break
        _flat_set(hx, pos, i, qk, qp)
        i = q
    _flat_set(hx, pos, i, key, p)


@njit(cache=True, nogil=True, inline="always")
def flat_pop(hx, pos, size):
    """Remove the smallest entry (``size > 0``), keeping ``pos`` (0 for the removed node);
    returns (key, payload as a float64, new size).

    Bottom-up: the hole at the root moves down the path of smallest children to a leaf,
    then the last entry sifts up from there (:func:`flat_sift_up`).  The last entry almost
    always belongs near the bottom, so this skips the comparison with it on every level of
    the way down (~2 % of an expansion on the Moving AI maps); the heap order, and so the
    pops, are those of any other correct heap."""
    key = hx[0]
    p = hx[1]
    pos[np.int64(p) >> 8] = 0
    size -= 1
    if size > 0:
        i = 0
        while True:
            c = 4 * i + 1
            if c >= size:  # a leaf of the heap without its last entry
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
            _flat_set(hx, pos, i, bk, bp)
            i = best
        flat_sift_up(hx, pos, i, hx[2 * size], hx[2 * size + 1])
    return key, p, size


@njit(cache=True, nogil=True, inline="always")
def _flat_sift_down(hx, pos, i, size, key, p):
    """Place (``key``, payload ``p``) at slot ``i`` of a flat heap of ``size`` entries (the
    slot of the same node's entry whose key is not larger) and sift it down, keeping
    ``pos``."""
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
        if key < bk or (key == bk and p < bp):
            break
        _flat_set(hx, pos, i, bk, bp)
        i = best
    _flat_set(hx, pos, i, key, p)


@njit(cache=True, nogil=True, inline="always")
def flat_update(hx, pos, size, v, key, p):
    """Give node ``v`` the entry (``key``, payload ``p``) in the flat heap of ``size``
    entries: a new entry, or its entry moved up or down to the new place in the (key,
    payload) order (the bidirectional keys aim at a moving target, so a node's key may
    grow); returns the new size.  Capacity: ``size`` below the heap's before an insert."""
    slot = pos[v]
    if slot == 0:
        flat_sift_up(hx, pos, size, key, p)
        return size + 1
    i = slot - 1
    old = hx[2 * i]
    if key < old or (key == old and p < hx[2 * i + 1]):
        flat_sift_up(hx, pos, i, key, p)
    else:
        _flat_sift_down(hx, pos, i, size, key, p)
    return size


# -- the indexed heap of the bidirectional loop ----------------------------------------------
# ``hk`` / ``hp`` as the heap above (key, payload ``node << 8 | keep``), ordered the same way,
# with ``pos`` (int32 per node: slot + 1, 0 = not in the heap): one entry per open node.  A
# node's new key may be larger than its old one (the bidirectional keys aim at a moving
# target), so an update sifts up or down.  No g_at_push is read.


@njit(cache=True, nogil=True, inline="always")
def _indexed_place(hk, hp, pos, i, size, key, p):
    """Put (``key``, ``p``) at slot ``i`` of a heap of ``size`` entries (``i`` free or the
    node's own old slot) and restore the order upward or downward, keeping ``pos``."""
    moved = False
    while i > 0:
        q = (i - 1) >> 2
        qk = hk[q]
        qp = hp[q]
        if qk < key or (qk == key and qp < p):
            break
        hk[i] = qk
        hp[i] = qp
        pos[qp >> 8] = i + 1
        i = q
        moved = True
    if not moved:
        while True:
            c = 4 * i + 1
            if c >= size:
                break
            best, bk, bp = _min_child(hk, hp, c, size)
            if key < bk or (key == bk and p < bp):
                break
            hk[i] = bk
            hp[i] = bp
            pos[bp >> 8] = i + 1
            i = best
    hk[i] = key
    hp[i] = p
    pos[p >> 8] = i + 1


@njit(cache=True, nogil=True)
def indexed_update(hk, hp, pos, size, key, node, keep):
    """Insert ``node`` with ``key`` (and its keep byte), or give its entry that key and
    keep byte; returns the new size.  Capacity: ``size < len(hk)`` before an insert."""
    p = (np.int64(node) << 8) | keep
    s = pos[node]
    if s == 0:
        _indexed_place(hk, hp, pos, size, size + 1, key, p)
        return size + 1
    _indexed_place(hk, hp, pos, s - 1, size, key, p)
    return size


@njit(cache=True, nogil=True)
def indexed_pop(hk, hp, pos, size):
    """Remove the smallest entry (``size > 0``); returns (key, node, keep, new size)."""
    key = hk[0]
    p = hp[0]
    pos[p >> 8] = 0
    size -= 1
    if size > 0:
        _indexed_place(hk, hp, pos, 0, size, hk[size], hp[size])
    return key, p >> 8, p & 255, size
