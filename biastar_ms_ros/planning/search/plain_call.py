"""One unidirectional A* search with a target in as few compiled calls as possible: the
start, the first chunk of expansions (:data:`~.chunks.FIRST_CHUNK`), and, when the search
ended there, the walk-back, the path cells, the copy of the closed list and the reset of
the workspace, all in :func:`plain_first` (one call for a short search); a longer search
goes on chunk by chunk with the budget polled in between (:func:`~.chunks.run_chunked`,
the same poll points as :func:`~.astar.run_astar`) and ends in :func:`plain_finish`.

The same loop (:func:`~.astar.plain_chunk`), so the same expansions, g, closed order and
path as :func:`~.astar.run_astar` followed by the path walk of ``search()`` and the
workspace's :meth:`~.search_grid.Workspace.reset`.  Indices and arrays are not checked
here: the caller validated the cells and the workspace (``search()``).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ..grid import MOVES
from .astar import LOWEST_BIT, occupancy_chunk, plain_chunk
from .chunks import EXHAUSTED, FOUND
from .coarse import no_coarse
from ..multipliers import is_coded
from .search_grid import KEEP, _ROOT_G, _reset_g, walk_back

__all__ = ["kernel_mult", "occupancy_first", "plain_args", "plain_finish", "plain_first"]

# The movement tables of every occupancy grid (SearchGrid's d_rows, d_cols, steps and
# keep_table without a cost grid), compile-time constants of :func:`occupancy_first`.
_D_ROWS = np.array([dr for dr, _dc, _c in MOVES], dtype=np.int64)
_D_COLS = np.array([dc for _dr, dc, _c in MOVES], dtype=np.int64)
_STEPS = np.array([c for _dr, _dc, c in MOVES], dtype=np.float64)
# walk_back's multipliers on an occupancy grid (never read: has_cost is False).
_NO_MULT = np.ones(1, dtype=np.float64)


def plain_args(sg, lm: np.ndarray, coarse: tuple | None = None) -> tuple:
    """The grid's leading arguments of :func:`plain_first` / :func:`~.astar.plain_chunk`
    (move bytes, move table, pruning table, multipliers as :func:`kernel_mult`, landmark
    table ``lm``, the coarse bound's (table, block, padded width) of
    :func:`~.coarse.coarse_table`, None = off)."""
    return (sg.bits, sg.offsets, sg.d_rows, sg.d_cols, sg.steps, sg.keep_table, LOWEST_BIT,
            kernel_mult(sg.mult), sg.has_cost, lm) \
        + (no_coarse() if coarse is None else tuple(coarse))


def kernel_mult(mult):
    """A grid's multipliers as the compiled calls of a search take them: a coded grid's
    (codes, table) as a plain tuple (read the same way by :func:`~..multipliers.mult_at`;
    numba's dispatcher types a plain tuple of two arrays in ~0.5 us, the ``Coded`` named
    tuple in ~1.2 us), a float64 grid as it is."""
    return (mult.codes, mult.table) if is_coded(mult) else mult


@njit(cache=True, nogil=True)
def plain_finish(bits, offsets, steps, mult, has_cost, wp, g, hx, pos, closed, state, s,
                 target, found, reset_limit):
    """End a plain A* search from flat index ``s`` whose ``state`` = [heap size, closed,
    expansions] is in the workspace arrays ``g`` / ``hx`` / ``pos`` / ``closed``.

    ``found``: the target was closed; then the path is walked back from it
    (:func:`~.search_grid.walk_back`).  Returns (path: int64 (N, 2) cells start..target,
    (0, 2) when not found or when the walk-back failed; diagonal steps, -1 when the walk-back failed; closed: an int32 copy of the
    closed nodes in order; reset: whether every g and ``pos`` entry this search wrote was
    put back to 0 and ``state`` zeroed -- done when heap entries + closed nodes <=
    ``reset_limit``, else the arrays are left as they are, for the caller to drop)."""
    size = state[0]
    nc = state[1]
    out_closed = closed[:nc].copy()
    diag = 0
    if found:
        buf = np.empty(nc + 2, dtype=np.int64)
        n, diag = walk_back(bits, offsets, steps, mult, has_cost, g, target, s, buf)
        if n < 0:
            n, diag = 0, -1
    else:
        n = 0
        buf = np.empty(0, dtype=np.int64)
    path = np.empty((n, 2), dtype=np.int64)
    for i in range(n):
        v = buf[n - 1 - i]
        r = v // wp
        path[i, 0] = r - 1
        path[i, 1] = v - r * wp - 1
    reset = nc + size <= reset_limit
    if reset:
        _reset_g(g, pos, closed, nc, hx[1::2], size)
        state[0] = 0
        state[1] = 0
        state[2] = 0
    return path, diag, out_closed, reset


@njit(cache=True, nogil=True)
def plain_first(bits, offsets, d_rows, d_cols, steps, keep_table, lowest_bit, mult, has_cost,
                lm, ck, cb, cwp, target, t_row, t_col, wp, kind, w, scale, dist, g, hx, pos,
                closed, state, s, stop_at, reset_limit):
    """Open ``s`` (the workspace at rest: every g and ``pos`` 0) and run
    :func:`~.astar.plain_chunk` to ``stop_at`` expansions.  Returns (code, then
    :func:`plain_finish`'s four values when the code is FOUND or EXHAUSTED, else empty
    ones and ``reset`` False: the search goes on from ``state``)."""
    g[s] = _ROOT_G
    pos[s] = 1
    hx[0] = 0.0
    hx[1] = float((np.int64(s) << 8) | 255)
    state[0] = 1
    state[1] = 0
    state[2] = 0
    code = plain_chunk(bits, offsets, d_rows, d_cols, steps, keep_table, lowest_bit, mult,
                       has_cost, lm, ck, cb, cwp, target, t_row, t_col, wp, kind, w, scale,
                       dist, g, hx, pos, closed, state, stop_at)
    if code == FOUND or code == EXHAUSTED:
        path, diag, out_closed, reset = plain_finish(
            bits, offsets, steps, mult, has_cost, wp, g, hx, pos, closed, state, s, target,
            code == FOUND, reset_limit)
        return code, path, diag, out_closed, reset
    return code, np.empty((0, 2), dtype=np.int64), 0, np.empty(0, dtype=np.int32), False


@njit(cache=True, nogil=True)
def occupancy_first(bits, offsets, g, hx, pos, closed, state, s, target, wp, w, dist, stop_at,
                    reset_limit):
    """:func:`plain_first` on an occupancy grid with the exact key, neither landmarks nor
    the coarse bound (``search(algorithm='astar')``'s hot path): the same statements, the
    movement and pruning tables compile-time constants (an occupancy grid's own, see
    :class:`~.search_grid.SearchGrid`), so 14 arguments instead of 29 (numba's dispatcher
    types each on every call: ~2.5 us less per call).  The same return values and
    workspace state as :func:`plain_first` with those arguments; a search that goes on
    runs :func:`~.astar.plain_chunk` from ``state``."""
    g[s] = _ROOT_G
    pos[s] = 1
    hx[0] = 0.0
    hx[1] = float((np.int64(s) << 8) | 255)
    state[0] = 1
    state[1] = 0
    state[2] = 0
    t_row = target // wp
    code = occupancy_chunk(bits, offsets, _D_ROWS, _D_COLS, _STEPS, KEEP, LOWEST_BIT, target,
                           t_row, target - t_row * wp, wp, w, dist, g, hx, pos, closed, state,
                           stop_at)
    if code == FOUND or code == EXHAUSTED:
        path, diag, out_closed, reset = plain_finish(
            bits, offsets, _STEPS, _NO_MULT, False, wp, g, hx, pos, closed, state, s, target,
            code == FOUND, reset_limit)
        return code, path, diag, out_closed, reset
    return code, np.empty((0, 2), dtype=np.int64), 0, np.empty(0, dtype=np.int32), False
