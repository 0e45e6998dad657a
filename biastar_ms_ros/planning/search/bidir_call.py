"""One bidirectional search in as few compiled calls as possible: both starts, the first
chunk of expansions (:data:`~.chunks.FIRST_CHUNK`), and, when the search ended there, both
walk-backs, the joined path's cells, the copies of both closed lists and the reset of both
workspaces, all in :func:`bidir_first` (one call for a short search); a longer search goes
on chunk by chunk with the budget polled in between (:func:`~.chunks.run_chunked`, the same
poll points as :func:`~.bidirectional.run_bidirectional`) and ends in :func:`bidir_finish`.

The loop is :func:`~.bidirectional.flat_bidir_chunk` on the workspaces' flat pair heaps
(``hx`` / ``pos``), whose expansions, g, closed orders and meeting node are those of
:func:`~.bidirectional.bidir_chunk`, so the result is that of
:func:`~.bidirectional.run_bidirectional` followed by the path walk of ``search()`` and the
workspaces' :meth:`~.search_grid.Workspace.reset`.  Indices and arrays are not checked
here: the caller validated the cells and the workspaces (``search()``).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .bidirectional import flat_bidir_chunk
from .chunks import EXHAUSTED, FOUND
from .search_grid import _ROOT_G, _reset_g, walk_back

__all__ = ["bidir_finish", "bidir_first"]


@njit(cache=True, nogil=True)
def _open_root(g, hx, pos, root):
    """:meth:`~.search_grid.Workspace.start` of a bidirectional side on its flat heap."""
    g[root] = _ROOT_G
    pos[root] = 1
    hx[0] = 0.0
    hx[1] = float((np.int64(root) << 8) | 255)


@njit(cache=True, nogil=True)
def bidir_finish(bits, offsets, steps, mult, has_cost, wp, g0, hx0, pos0, cl0,
                 g1, hx1, pos1, cl1, ist, s, t, found, reset_limit):
    """End a bidirectional search from ``s`` (forward side 0) and ``t`` (backward side 1)
    whose state ``ist`` (:func:`~.bidirectional.bidir_chunk`'s) is in the workspace arrays.

    ``found``: the sides met at ``ist[7]``; then both half-paths are walked back from it
    (:func:`~.search_grid.walk_back`) and joined.  Returns (path: int64 (N, 2) cells s..t,
    (0, 2) when not found or when a walk-back failed; diagonal steps, -1 when a walk-back
    failed; the int32 copies of both closed lists; per side whether every g and ``pos``
    entry it wrote was put back to 0 -- done when its heap entries +
    closed nodes <= ``reset_limit``, else its arrays are left for the caller to drop)."""
    size0, size1, nc0, nc1 = ist[0], ist[1], ist[2], ist[3]
    meet = ist[7]
    out0 = cl0[:nc0].copy()
    out1 = cl1[:nc1].copy()
    n = 0
    diag = 0
    buf0 = np.empty(0, dtype=np.int64)
    buf1 = np.empty(0, dtype=np.int64)
    n0 = n1 = 0
    if found:
        buf0 = np.empty(nc0 + 2, dtype=np.int64)
        buf1 = np.empty(nc1 + 2, dtype=np.int64)
        n0, d0 = walk_back(bits, offsets, steps, mult, has_cost, g0, meet, s, buf0)
        n1, d1 = walk_back(bits, offsets, steps, mult, has_cost, g1, meet, t, buf1)
        if n0 < 0 or n1 < 0:
            diag = -1
        else:
            n = n0 + n1 - 1
            diag = d0 + d1
    path = np.empty((n, 2), dtype=np.int64)
    for i in range(n):  # s .. meet (the forward walk reversed), then meet's successors .. t
        v = buf0[n0 - 1 - i] if i < n0 else buf1[i - n0 + 1]
        r = v // wp
        path[i, 0] = r - 1
        path[i, 1] = v - r * wp - 1
    reset0 = nc0 + size0 <= reset_limit
    if reset0:
        _reset_g(g0, pos0, cl0, nc0, hx0[1::2], size0)
    reset1 = nc1 + size1 <= reset_limit
    if reset1:
        _reset_g(g1, pos1, cl1, nc1, hx1[1::2], size1)
    return path, diag, out0, out1, reset0, reset1


@njit(cache=True, nogil=True)
def bidir_first(bits, offsets, d_rows, d_cols, steps, keep_table, lowest_bit, mult, has_cost,
                lm, wp, kind, w, scale, dist, current, exact,
                g0, hx0, pos0, cl0, g1, hx1, pos1, cl1, ist, fst, s, t, stop_at, reset_limit):
    """Open ``s`` forward and ``t`` backward (both workspaces at rest: every g and ``pos``
    0), set ``ist`` / ``fst`` up as :func:`~.bidirectional.run_bidirectional` does and run
    :func:`~.bidirectional.flat_bidir_chunk` to ``stop_at`` total expansions.  Returns (code,
    then :func:`bidir_finish`'s six values when the code is FOUND or EXHAUSTED, else empty
    ones and no reset: the search goes on from ``ist`` / ``fst``)."""
    _open_root(g0, hx0, pos0, s)
    _open_root(g1, hx1, pos1, t)
    sr = s // wp
    tr = t // wp
    ist[0] = 1
    ist[1] = 1
    for i in range(2, 7):
        ist[i] = 0
    ist[7] = -1
    ist[8] = tr
    ist[9] = t - tr * wp
    ist[10] = sr
    ist[11] = s - sr * wp
    ist[12] = 0
    fst[0] = np.inf
    fst[1] = np.inf
    code = flat_bidir_chunk(bits, offsets, d_rows, d_cols, steps, keep_table, lowest_bit, mult,
                            has_cost, lm, wp, kind, w, scale, dist, current, exact,
                            g0, hx0, pos0, cl0, g1, hx1, pos1, cl1, ist, fst, stop_at)
    if code == FOUND or code == EXHAUSTED:
        path, diag, out0, out1, reset0, reset1 = bidir_finish(
            bits, offsets, steps, mult, has_cost, wp, g0, hx0, pos0, cl0,
            g1, hx1, pos1, cl1, ist, s, t, code == FOUND, reset_limit)
        return code, path, diag, out0, out1, reset0, reset1
    return (code, np.empty((0, 2), dtype=np.int64), 0, np.empty(0, dtype=np.int32),
            np.empty(0, dtype=np.int32), False, False)
