"""The bidirectional loop (compiled): the paper's Algorithm 1 with eq. 5-10, both stop rules.

Forward from S and backward from T, one expansion each in turn.  Stop rules: ``paper`` (a
node just closed by one search is closed by the other, Algorithm 1 lines 7 / 24) and
``exact`` (the best meeting cost mu = min g_F(v) + g_B(v) is <= the smaller quantised min key
of the two open lists).  Heuristic target: ``current`` (each side aims at the node the
other side expanded most recently, initially its root, eq. 5 and 7) or ``end`` (T for
forward, S for backward).  Keys are quantised (``floor(key * 2^32)``, ties to the smaller
flat index), computed when a node is pushed (Algorithm 1 lines 13 / 30).  Cells throughout
(cost units on a cost grid).

Deviation from Algorithm 1, on purpose: a neighbour's g (and so its implied parent) changes
only on strict improvement, and closed nodes stay closed (see the package notes).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ..budget import Budget
from .astar import check_distance, check_workspace, free_index
from .chunks import CONTINUE, EXHAUSTED, FOUND, GROW, run_chunked
from .heap import flat_pop, flat_update, heap_pop, heap_push, indexed_pop, indexed_update
from .keys import DIST_EUCLIDEAN, KIND_LINEAR, cell_distance, heap_key, key_of_cost
from ..multipliers import mult_at
from .search_grid import SearchGrid, Workspace, move_cost

__all__ = ["bidir_chunk", "flat_bidir_chunk", "run_bidirectional"]

# The index argument of bidir_chunk for lazy heaps (not read).
_NO_INDEX = np.zeros(1, dtype=np.int32)

# _side_step outcomes
_EXPANDED = 0
_MET = 1  # paper rule: the node just closed is closed by the other side too
_EMPTY = 2  # this side's open list ran out
_NIPPED = 3  # exact rule: closed by the other side, neighbours not visited


@njit(cache=True, nogil=True)
def _drop_stale(g, hk, hp, hg, size):
    """Pop entries off the top while the top node is closed or the entry not its latest;
    returns the new size."""
    while size > 0:
        u = hp[0] >> 8
        if g[u] < 0.0 or hg[0] != g[u]:
            _k, _u, _g, _m, size = heap_pop(hk, hp, hg, size)
        else:
            break
    return size


@njit(cache=True, nogil=True, inline="always")
def _side_step(bits, offsets, d_rows, d_cols, steps, keep_table, mult, has_cost, lm, wp,
               kind, w, scale, dist, exact, indexed, g, hk, hp, hg, pos, closed, size, nc, og,
               tgt_row, tgt_col, mu, mu_key, meet):
    """One expansion of one side (``g`` its buffer, ``og`` the other side's); returns
    (outcome, u, size, nc, mu, mu_key, meet).  ``indexed``: the open list is the indexed
    heap (``hk``, ``hp``, ``pos``: one entry per open node, :func:`~.heap.indexed_update`),
    else the lazy one (``hk``, ``hp``, ``hg``: an entry per push, stale ones skipped).
    Inlined into both call sites in :func:`bidir_chunk` (as a call it was passed the
    fields of ~20 arrays per expansion; inlined, the optimized BiA* took 0.83-0.95 x the
    time on the long Moving AI queries, the same expansions)."""
    u = -1
    km = 0
    if indexed:
        if size > 0:
            _key, u, km, size = indexed_pop(hk, hp, pos, size)
    else:
        while size > 0:
            _key, x, gp, km, size = heap_pop(hk, hp, hg, size)
            if g[x] < 0.0 or gp != g[x]:  # closed already, or not its latest entry
                continue
            u = x
            break
    if u < 0:
        return _EMPTY, u, size, nc, mu, mu_key, meet
    gu = g[u]
    g[u] = -gu
    closed[nc] = u
    nc += 1
    if og[u] < 0.0:  # closed by the other side too
        if not exact:  # Algorithm 1 lines 7 / 24
            return _MET, u, size, nc, mu, mu_key, meet
        # Exact rule, 'nipping' (Kwa's BS*): any path through u costs >= g(u) + g_other(u)
        # >= mu; its neighbours need no visit.
        return _NIPPED, u, size, nc, mu, mu_key, meet
    b = bits[u]
    m = b & km
    ur = u // wp
    uc = u - ur * wp
    ti = tgt_row * wp + tgt_col
    n_lm = lm.shape[0]
    mu_u = mult_at(mult, u) if has_cost else 1.0
    for k in range(8):
        if m & (1 << k):
            v = u + offsets[k]
            ng = gu + move_cost(steps, mult, has_cost, k, mu_u, v)
            # Algorithm 1 lines 11-20 / 28-37 as meant: g changes only on strict
            # improvement; closed nodes (negative g) stay closed.
            gv = g[v]
            if gv == 0.0 or ng < gv:
                g[v] = ng
                h = cell_distance(dist, ur + d_rows[k] - tgt_row, uc + d_cols[k] - tgt_col)
                for j in range(n_lm):  # differential heuristic (landmarks=K)
                    d = abs(lm[j, v] - lm[j, ti])
                    if d > h:
                        h = d
                if indexed:
                    size = indexed_update(hk, hp, pos, size, heap_key(kind, ng, h, w, scale),
                                          v, keep_table[k, b])
                else:
                    size = heap_push(hk, hp, hg, size, heap_key(kind, ng, h, w, scale), v,
                                     ng, keep_table[k, b])
                ogv = og[v]  # 0: not reached by the other side, no meeting through v
                if exact and ogv != 0.0:
                    mm = ng + (-ogv if ogv < 0.0 else ogv)
                    if mm < mu:
                        mu = mm
                        meet = v
                        mu_key = key_of_cost(kind, mm)
    return _EXPANDED, u, size, nc, mu, mu_key, meet


@njit(cache=True, nogil=True)
def bidir_chunk(bits, offsets, d_rows, d_cols, steps, keep_table, mult, has_cost, lm, wp,
                kind, w, scale, dist, current, exact, indexed,
                g0, hk0, hp0, hg0, pos0, cl0, g1, hk1, hp1, hg1, pos1, cl1,
                ist, fst, stop_at):
    """Run the bidirectional loop until ``ist[12]`` (total expansions) reaches ``stop_at``.

    ``ist`` (int64, in and out): [heap size F, heap size B, closed F, closed B, expansions
    F, expansions B, side to expand, meeting node or -1, forward target row, col, backward
    target row, col, total]; ``fst`` (float64): [mu, quantised key of mu].  Side 0 is
    forward (``g0`` ...), 1 backward.  ``indexed``: the open lists are indexed heaps
    (``pos0`` / ``pos1``; see :func:`_side_step`), else lazy ones (``hg0`` / ``hg1``): the
    same expansions in the same order, since the lazy heap's valid entries are the nodes'
    latest ones and both order by (key, node).  Returns :data:`~.chunks.CONTINUE`, ``FOUND``
    (``ist[7]`` is the meeting node), ``EXHAUSTED`` or ``GROW``.  Indices are not checked:
    the caller validates every array (see :func:`run_bidirectional`).
    """
    size0, size1, nc0, nc1 = ist[0], ist[1], ist[2], ist[3]
    n0, n1, side, meet = ist[4], ist[5], ist[6], ist[7]
    t0r, t0c, t1r, t1c, total = ist[8], ist[9], ist[10], ist[11], ist[12]
    mu, mu_key = fst[0], fst[1]
    code = CONTINUE
    while True:
        if total >= stop_at:
            break
        if exact:
            # Drop stale tops so both min keys are real, then test mu against them.
            if not indexed:  # an indexed heap holds no stale entry
                size0 = _drop_stale(g0, hk0, hp0, hg0, size0)
                size1 = _drop_stale(g1, hk1, hp1, hg1, size1)
            if size0 == 0 or size1 == 0:
                code = FOUND if meet >= 0 else EXHAUSTED
                break
            if mu_key <= hk0[0] or mu_key <= hk1[0]:
                code = FOUND
                break
        if side == 0:
            if size0 + 8 > hk0.shape[0] or nc0 >= cl0.shape[0]:
                code = GROW
                break
            out, u, size0, nc0, mu, mu_key, meet = _side_step(
                bits, offsets, d_rows, d_cols, steps, keep_table, mult, has_cost, lm, wp,
                kind, w, scale, dist, exact, indexed, g0, hk0, hp0, hg0, pos0, cl0, size0, nc0,
                g1,
                t0r, t0c, mu, mu_key, meet)
        else:
            if size1 + 8 > hk1.shape[0] or nc1 >= cl1.shape[0]:
                code = GROW
                break
            out, u, size1, nc1, mu, mu_key, meet = _side_step(
                bits, offsets, d_rows, d_cols, steps, keep_table, mult, has_cost, lm, wp,
                kind, w, scale, dist, exact, indexed, g1, hk1, hp1, hg1, pos1, cl1, size1, nc1,
                g0,
                t1r, t1c, mu, mu_key, meet)
        if out == _EMPTY:  # this side exhausted its component (paper rule: never met)
            code = EXHAUSTED
            break
        if side == 0:
            n0 += 1
        else:
            n1 += 1
        total += 1
        if out == _MET:
            meet = u
            code = FOUND
            break
        if out == _EXPANDED and current:  # the other side now aims at u (eq. 5 / 7)
            if side == 0:
                t1r = u // wp
                t1c = u - t1r * wp
            else:
                t0r = u // wp
                t0c = u - t0r * wp
        side ^= 1
    ist[0], ist[1], ist[2], ist[3] = size0, size1, nc0, nc1
    ist[4], ist[5], ist[6], ist[7] = n0, n1, side, meet
    ist[8], ist[9], ist[10], ist[11], ist[12] = t0r, t0c, t1r, t1c, total
    fst[0], fst[1] = mu, mu_key
    return code


@njit(cache=True, nogil=True, inline="always")
def _flat_side_step(bits, offsets, d_rows, d_cols, steps, keep_table, lowest_bit, mult,
                    has_cost, lm, n_lm, wp, kind, w, scale, dist, exact, g, hx, pos, closed,
                    size, nc, og, tgt_row, tgt_col, mu, mu_key, meet):
    """:func:`_side_step` on the flat pair heap ``hx`` / ``pos`` of :mod:`.heap` (one entry
    per open node, :func:`~.heap.flat_update`), the moves visited lowest set bit first
    through ``lowest_bit`` (the order of ``for k in range(8)``), the first ``n_lm`` rows of
    ``lm`` read: the same outcome, g, heap order and meeting bookkeeping.  Inlined (see
    :func:`_flat_loop`)."""
    if size == 0:
        return _EMPTY, -1, size, nc, mu, mu_key, meet
    _key, pf, size = flat_pop(hx, pos, size)
    p = np.int64(pf)
    u = p >> 8
    gu = g[u]
    g[u] = -gu
    closed[nc] = u
    nc += 1
    if og[u] < 0.0:  # closed by the other side too
        if not exact:  # Algorithm 1 lines 7 / 24
            return _MET, u, size, nc, mu, mu_key, meet
        return _NIPPED, u, size, nc, mu, mu_key, meet  # exact rule: see _side_step
    b = bits[u]
    m = b & (p & 255)
    ur = u // wp
    uc = u - ur * wp
    ti = tgt_row * wp + tgt_col
    mu_u = mult_at(mult, u) if has_cost else 1.0
    while m:
        k = lowest_bit[m]
        m &= m - 1
        v = u + offsets[k]
        ng = gu + move_cost(steps, mult, has_cost, k, mu_u, v)
        gv = g[v]
        if gv == 0.0 or ng < gv:  # strict improvement only; closed nodes stay closed
            g[v] = ng
            h = cell_distance(dist, ur + d_rows[k] - tgt_row, uc + d_cols[k] - tgt_col)
            for j in range(n_lm):  # differential heuristic (landmarks=K)
                d = abs(lm[j, v] - lm[j, ti])
                if d > h:
                    h = d
            size = flat_update(hx, pos, size, v, heap_key(kind, ng, h, w, scale),
                               float((np.int64(v) << 8) | keep_table[k, b]))
            if exact:
                ogv = og[v]  # 0: not reached by the other side, no meeting through v
                if ogv != 0.0:
                    mm = ng + (-ogv if ogv < 0.0 else ogv)
                    if mm < mu:
                        mu = mm
                        meet = v
                        mu_key = key_of_cost(kind, mm)
    return _EXPANDED, u, size, nc, mu, mu_key, meet


@njit(cache=True, nogil=True)
def flat_bidir_chunk(bits, offsets, d_rows, d_cols, steps, keep_table, lowest_bit, mult,
                     has_cost, lm, wp, kind, w, scale, dist, current, exact,
                     g0, hx0, pos0, cl0, g1, hx1, pos1, cl1, ist, fst, stop_at):
    """:func:`bidir_chunk` on flat pair heaps (``hx0`` / ``pos0`` forward, ``hx1`` / ``pos1``
    backward, :mod:`.heap`), every key code, cost grid, landmark table and stop rule: the
    same expansions in the same order, meeting node, g and closed lists (both heaps order
    by (key, node) and hold exactly the nodes' latest entries, as the lazy heap's valid
    ones are), so the same search as :func:`bidir_chunk` with either of its heaps.
    ``ist``, ``fst`` and the return codes are :func:`bidir_chunk`'s (GROW: fewer than 8
    free slots in a heap of ``len(hx) // 2``, or a full closed list).  Indices are not
    checked: the caller validates every array (``search()``).

    On an occupancy grid without landmarks under the paper rule (the default pipeline's
    search) the loop is compiled a second time with the cost, landmark and exact-rule
    terms known to be off (fewer live values in the loop, ~5 % less time per expansion on
    lak303d; the same statements otherwise)."""
    if not has_cost and lm.shape[0] == 0 and not exact:
        return _flat_loop(bits, offsets, d_rows, d_cols, steps, keep_table, lowest_bit, mult,
                          False, lm, 0, wp, kind, w, scale, dist, current, False,
                          g0, hx0, pos0, cl0, g1, hx1, pos1, cl1, ist, fst, stop_at)
    return _flat_loop(bits, offsets, d_rows, d_cols, steps, keep_table, lowest_bit, mult,
                      has_cost, lm, lm.shape[0], wp, kind, w, scale, dist, current, exact,
                      g0, hx0, pos0, cl0, g1, hx1, pos1, cl1, ist, fst, stop_at)


@njit(cache=True, nogil=True, inline="always")
def _flat_loop(bits, offsets, d_rows, d_cols, steps, keep_table, lowest_bit, mult, has_cost,
               lm, n_lm, wp, kind, w, scale, dist, current, exact,
               g0, hx0, pos0, cl0, g1, hx1, pos1, cl1, ist, fst, stop_at):
    """The body of :func:`flat_bidir_chunk` (inlined there twice: ``has_cost`` and
    ``n_lm`` constants on the hot path).

    Why this loop: on the long Moving AI queries the default search (the exponential key
    on lazy heaps, :func:`bidir_chunk`) spent most of its ~550 ns per expansion in the
    three-array heap (1.5 pushes and 1.3 pops per expansion, a quarter of the pops
    stale)."""
    size0, size1, nc0, nc1 = ist[0], ist[1], ist[2], ist[3]
    n0, n1, side, meet = ist[4], ist[5], ist[6], ist[7]
    t0r, t0c, t1r, t1c, total = ist[8], ist[9], ist[10], ist[11], ist[12]
    mu, mu_key = fst[0], fst[1]
    code = CONTINUE
    while True:
        if total >= stop_at:
            break
        if exact:  # mu against both min keys (a flat heap holds no stale entry)
            if size0 == 0 or size1 == 0:
                code = FOUND if meet >= 0 else EXHAUSTED
                break
            if mu_key <= hx0[0] or mu_key <= hx1[0]:
                code = FOUND
                break
        if side == 0:
            if size0 + 8 > hx0.shape[0] // 2 or nc0 >= cl0.shape[0]:
                code = GROW
                break
            out, u, size0, nc0, mu, mu_key, meet = _flat_side_step(
                bits, offsets, d_rows, d_cols, steps, keep_table, lowest_bit, mult, has_cost,
                lm, n_lm, wp, kind, w, scale, dist, exact, g0, hx0, pos0, cl0, size0, nc0, g1,
                t0r, t0c, mu, mu_key, meet)
        else:
            if size1 + 8 > hx1.shape[0] // 2 or nc1 >= cl1.shape[0]:
                code = GROW
                break
            out, u, size1, nc1, mu, mu_key, meet = _flat_side_step(
                bits, offsets, d_rows, d_cols, steps, keep_table, lowest_bit, mult, has_cost,
                lm, n_lm, wp, kind, w, scale, dist, exact, g1, hx1, pos1, cl1, size1, nc1, g0,
                t1r, t1c, mu, mu_key, meet)
        if out == _EMPTY:  # this side exhausted its component (paper rule: never met)
            code = EXHAUSTED
            break
        if side == 0:
            n0 += 1
        else:
            n1 += 1
        total += 1
        if out == _MET:
            meet = u
            code = FOUND
            break
        if out == _EXPANDED and current:  # the other side now aims at u (eq. 5 / 7)
            if side == 0:
                t1r = u // wp
                t1c = u - t1r * wp
            else:
                t0r = u // wp
                t0c = u - t0r * wp
        side ^= 1
    ist[0], ist[1], ist[2], ist[3] = size0, size1, nc0, nc1
    ist[4], ist[5], ist[6], ist[7] = n0, n1, side, meet
    ist[8], ist[9], ist[10], ist[11], ist[12] = t0r, t0c, t1r, t1c, total
    fst[0], fst[1] = mu, mu_key
    return code


def run_bidirectional(sg: SearchGrid, ws_f: Workspace, ws_b: Workspace, s: int, t: int,
                      kind: int, w: float, scale: float, current: bool, exact: bool,
                      lm: np.ndarray, budget: Budget, dist: int = DIST_EUCLIDEAN
                      ) -> tuple[int, int]:
    """Bidirectional search between flat indices ``s`` and ``t`` (distinct free in-map
    cells, checked here with the arrays: :func:`~.astar.check_workspace`) in two workspaces
    with every g at 0 = not reached (the caller resets them).  ``kind``: a quantised key code;
    ``dist``: the base distance code of :mod:`.keys` (Euclidean or octile).

    Returns (code of :func:`~.chunks.run_chunked`, meeting index or -1); a spent ``budget``
    raises :class:`~biastar_ms_ros.planning.budget.PlanInterrupted` (stage ``search``).
    """
    for ws in (ws_f, ws_b):
        check_workspace(sg, ws, lm)
    check_distance(dist)
    for name, i in (("start", s), ("goal", t)):
        if not (0 <= i < sg.size and free_index(sg, i)):
            raise ValueError(f"{name} index {i} is not a free cell of the grid")
    if s == t or ws_f is ws_b or kind not in (1, 2):
        raise ValueError("bidirectional search: distinct ends, two workspaces, a quantised key")
    sr, sc = divmod(s, sg.padded_width)
    tr, tc = divmod(t, sg.padded_width)
    # Indexed heaps for the linear keys (0.66-0.74 x the lazy heap's time on the long Moving
    # AI queries, exact rule); the lazy ones for the exponential keys, whose near-greedy
    # searches re-push little (indexed 0.93-1.08 x there): the same expansions either way.
    indexed = kind == KIND_LINEAR
    ws_f.start(s, indexed=indexed)
    ws_b.start(t, indexed=indexed)
    for ws in (ws_f, ws_b):
        check_workspace(sg, ws, lm)  # the index arrays are made by the first indexed start
    ist = np.array([1, 1, 0, 0, 0, 0, 0, -1, tr, tc, sr, sc, 0], dtype=np.int64)
    fst = np.array([np.inf, np.inf], dtype=np.float64)
    args = (sg.bits, sg.offsets, sg.d_rows, sg.d_cols, sg.steps, sg.keep_table, sg.mult,
            sg.has_cost, lm, int(sg.padded_width), int(kind), float(w), float(scale), int(dist),
            bool(current), bool(exact), indexed)

    pos_f = ws_f.pos if indexed else _NO_INDEX
    pos_b = ws_b.pos if indexed else _NO_INDEX

    def chunk(stop_at: int) -> int:
        code = bidir_chunk(*args, ws_f.g, ws_f.hk, ws_f.hp, ws_f.hg, pos_f, ws_f.closed,
                           ws_b.g, ws_b.hk, ws_b.hp, ws_b.hg, pos_b, ws_b.closed,
                           ist, fst, int(stop_at))
        ws_f.size, ws_b.size, ws_f.nc, ws_b.nc, ws_f.n, ws_b.n = ist[:6].tolist()
        return code

    def grow() -> None:
        for ws in (ws_f, ws_b):
            ws.grow()
            check_workspace(sg, ws, lm)

    code = run_chunked(chunk, grow, lambda: int(ist[12]), budget, "search")
    return code, int(ist[7])
