"""The unidirectional A* loop (compiled): one loop for every key rule, heuristic and cost.

Key codes (:mod:`.keys`): the exact double ``f = g + w h`` for linear keys on the Euclidean
heuristic (plain and weighted A*, ties broken by the smaller flat index), else the quantised
key ``floor(key * 2^32)`` (exponential keys, landmarks; ties to the smaller index).  The
heuristic is the Euclidean distance in cells to the target, raised to the differential
(landmark) bound over the rows of ``lm`` when it has any.  ``target = -1`` with ``w = 0``
is Dijkstra's algorithm over everything reachable (the landmark set-up).

State conventions (package notes): ``g[v]`` cost-so-far, 0 = not reached, NEGATED once v
is closed; closed nodes are final and recorded in expansion order.  Every search with a
target runs :func:`plain_chunk` (one heap entry per open node, decrease-key); the general
loop :func:`astar_chunk` (lazy deletion: a heap entry is the node's latest when its
``g_at_push`` equals ``g[v]``, older ones are skipped) runs the target-less Dijkstra and is
the reference the tests hold the indexed loop to.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ..budget import Budget
from .coarse import coarse_h, no_coarse
from .chunks import CONTINUE, EXHAUSTED, FOUND, GROW, run_chunked
from .heap import flat_pop, flat_sift_up, heap_pop, heap_push
from .keys import DIST_EUCLIDEAN, DIST_OCTILE, KIND_EXACT, cell_distance, heap_key
from ..multipliers import mult_at
from .search_grid import SearchGrid, Workspace, check_mult, move_cost

__all__ = ["astar_chunk", "check_distance", "close", "free_index", "occupancy_chunk",
           "open_entry", "plain_chunk", "run_astar", "stop_code"]

#: LOWEST_BIT[m]: the index of the lowest set bit of the byte m (0 for m = 0), so a loop over
#: the set bits of a move byte visits them in increasing order, as ``for k in range(8)`` does.
LOWEST_BIT = np.array([0] + [(m & -m).bit_length() - 1 for m in range(1, 256)], dtype=np.uint8)

#: :func:`stop_code`'s "go on": none of the loops' return codes.
GO = -1


@njit(cache=True, nogil=True, inline="always")
def stop_code(n, stop_at, size, cap, nc, ccap):
    """Why a loop stops before its next expansion (``n`` expansions so far, ``size`` of
    ``cap`` heap entries, ``nc`` of ``ccap`` closed): :data:`~.chunks.CONTINUE` (``stop_at``
    reached), ``EXHAUSTED`` (open list empty) or ``GROW`` (fewer than 8 free heap slots or
    a full closed list), else :data:`GO`."""
    if n >= stop_at:
        return CONTINUE
    if size == 0:
        return EXHAUSTED
    if size + 8 > cap or nc >= ccap:
        return GROW
    return GO


@njit(cache=True, nogil=True, inline="always")
def close(g, closed, nc, n, u, gu):
    """Close ``u`` (cost-so-far ``gu``), the A* loops' expansion: its g negated, recorded
    after the ``nc`` nodes closed before it; returns the new closed count and expansion
    count (``n + 1``)."""
    g[u] = -gu
    closed[nc] = u
    return nc + 1, n + 1


@njit(cache=True, nogil=True)
def astar_chunk(bits, offsets, d_rows, d_cols, steps, keep_table, mult, has_cost, lm,
                target, t_row, t_col, wp, kind, w, scale, dist,
                g, hk, hp, hg, closed, state, stop_at):
    """Run A* until ``state[2]`` (expansions) reaches ``stop_at``; ``state`` = [heap size,
    closed count, expansions] in and out.  Returns :data:`~.chunks.CONTINUE`, ``FOUND``
    (target closed), ``EXHAUSTED`` (open list empty) or ``GROW`` (fewer than 8 free heap
    slots or a full closed list, nothing changed).  Indices are not checked: the caller
    validates every array (see :func:`run_astar`)."""
    size = state[0]
    nc = state[1]
    n = state[2]
    cap = hk.shape[0]
    ccap = closed.shape[0]
    n_lm = lm.shape[0]
    while True:
        code = stop_code(n, stop_at, size, cap, nc, ccap)
        if code != GO:
            break
        _key, u, gp, km, size = heap_pop(hk, hp, hg, size)
        gu = g[u]
        if gu < 0.0 or gp != gu:  # closed already, or not its latest entry
            continue
        # 1) close u
        nc, n = close(g, closed, nc, n, u, gu)
        if u == target:
            code = FOUND
            break
        # 2) relax the legal moves worth relaxing (parent-move pruning: keep_table)
        b = bits[u]
        m = b & km
        ur = u // wp
        uc = u - ur * wp
        mu = mult_at(mult, u) if has_cost else 1.0
        for k in range(8):
            if m & (1 << k):
                v = u + offsets[k]
                ng = gu + move_cost(steps, mult, has_cost, k, mu, v)
                gv = g[v]
                if gv == 0.0 or ng < gv:  # not reached yet, or a strictly lower g
                    g[v] = ng
                    # 3) heuristic toward the target (cells) and the key
                    if w == 0.0 and n_lm == 0:
                        h = 0.0
                    else:
                        h = cell_distance(dist, ur + d_rows[k] - t_row,
                                          uc + d_cols[k] - t_col)
                        for j in range(n_lm):
                            d = abs(lm[j, v] - lm[j, target])
                            if d > h:
                                h = d
                    size = heap_push(hk, hp, hg, size, heap_key(kind, ng, h, w, scale),
                                     v, ng, keep_table[k, b])
    state[0] = size
    state[1] = nc
    state[2] = n
    return code


@njit(cache=True, nogil=True)
def plain_chunk(bits, offsets, d_rows, d_cols, steps, keep_table, lowest_bit, mult, has_cost,
                lm, ck, cb, cwp, target, t_row, t_col, wp, kind, w, scale, dist, g, hx, pos,
                closed, state, stop_at):
    """:func:`astar_chunk` with a target on the indexed pair heap ``hx`` / ``pos``
    (:func:`~.heap.flat_sift_up`): every key code, with or without a cost grid and
    landmarks (the hot paths: plain or weighted A* on an occupancy grid, weighted A* on a
    costmap, ``bounded``'s landmark keys).  The same expansions in the same order, so the
    same closed list, g and path as :func:`astar_chunk` with those arguments.  ``cb > 0``
    raises h to the coarse bound of the block table ``ck`` (:func:`~.coarse.coarse_h`;
    ``cb = 0``: off, the general loop has no such term).

    One heap entry per open node instead of one per g drop: the general loop's older
    entries of a node have larger keys than its latest one (h is a function of the node,
    g only drops, every key code is non-decreasing in g) and are skipped when popped, so
    the valid pops are in (key, node) order in both (on a costmap, weighted A* pushed about
    twice per expansion there).  A drop of g that leaves the key EQUAL (below the rounding of f) only replaces
    the entry's keep byte: the node keeps its place in that order; the general loop may
    pop the older entry first and skip it, or (the same position) expand it.  Both keep
    bytes prune only relaxations that fail (:func:`~.search_grid.keep_masks`: the margin is
    2 - sqrt 2 cells, the g difference below one rounding step of f).  The hot case (no
    cost grid, landmarks or coarse bound, the exact key) runs :func:`occupancy_chunk`.
    ``state`` and the return codes are :func:`astar_chunk`'s.  Indices are not checked (see
    :func:`run_astar`)."""
    n_lm = lm.shape[0]
    if not has_cost and n_lm == 0 and cb == 0 and kind == KIND_EXACT:  # the hot path
        return occupancy_chunk(bits, offsets, d_rows, d_cols, steps, keep_table, lowest_bit,
                               target, t_row, t_col, wp, w, dist, g, hx, pos, closed, state,
                               stop_at)
    size = state[0]
    nc = state[1]
    n = state[2]
    cap = hx.shape[0] // 2
    ccap = closed.shape[0]
    while True:
        code = stop_code(n, stop_at, size, cap, nc, ccap)
        if code != GO:
            break
        _key, pf, size = flat_pop(hx, pos, size)
        p = np.int64(pf)
        u = p >> 8
        gu = g[u]
        ur = u // wp
        uc = u - ur * wp
        # 1) close u (every entry is an open node's only one)
        nc, n = close(g, closed, nc, n, u, gu)
        if u == target:
            code = FOUND
            break
        # 2) relax the kept legal moves, lowest bit first
        b = bits[u]
        m = b & (p & 255)
        mu = mult_at(mult, u) if has_cost else 1.0
        while m:
            k = lowest_bit[m]
            m &= m - 1
            v = u + offsets[k]
            ng = gu + move_cost(steps, mult, has_cost, k, mu, v)
            gv = g[v]
            if gv == 0.0 or ng < gv:  # not reached yet, or a strictly lower g
                g[v] = ng
                vr = ur + d_rows[k]
                vc = uc + d_cols[k]
                h = cell_distance(dist, vr - t_row, vc - t_col)
                if cb:  # the coarse bound of the block table ck (block cb, padded width cwp)
                    hc = coarse_h(ck, cb, cwp, vr - 1, vc - 1)
                    if hc > h:
                        h = hc
                for j in range(n_lm):
                    d = abs(lm[j, v] - lm[j, target])
                    if d > h:
                        h = d
                size = open_entry(hx, pos, size, v, heap_key(kind, ng, h, w, scale),
                                  float((np.int64(v) << 8) | keep_table[k, b]))
    state[0] = size
    state[1] = nc
    state[2] = n
    return code


@njit(cache=True, nogil=True, inline="always")
def open_entry(hx, pos, size, v, key, pv):
    """Give node ``v`` (whose g just dropped) the entry (``key``, payload ``pv``) in the
    indexed pair heap of ``size`` entries; returns the new size.  A key below the entry's
    old one moves it up; an equal key (a drop below the rounding of f) keeps its place in
    the (key, node) order and only replaces the keep byte."""
    slot = pos[v]
    if slot == 0:  # not in the heap: a new entry
        flat_sift_up(hx, pos, size, key, pv)
        return size + 1
    if key < hx[2 * slot - 2]:  # a lower key: up from its slot
        flat_sift_up(hx, pos, slot - 1, key, pv)
    else:  # the same key: the same place in the (key, node) order
        hx[2 * slot - 1] = pv
    return size


@njit(cache=True, nogil=True)
def occupancy_chunk(bits, offsets, d_rows, d_cols, steps, keep_table, lowest_bit, target,
                    t_row, t_col, wp, w, dist, g, hx, pos, closed, state, stop_at):
    """:func:`plain_chunk` on an occupancy grid with the exact key ``f = g + w h`` and
    neither landmarks nor the coarse bound (plain and weighted A*, the hot path): the same
    statements without the cost, landmark and coarse terms, so the same expansions in the
    same order, g and heap.  Fewer live values let the compiled loop keep its state in
    registers (3-10 % less time per expansion on the Moving AI maps).  ``state`` and the
    return codes are :func:`astar_chunk`'s.  Indices are not checked (see
    :func:`run_astar`)."""
    size = state[0]
    nc = state[1]
    n = state[2]
    cap = hx.shape[0] // 2
    ccap = closed.shape[0]
    while True:
        code = stop_code(n, stop_at, size, cap, nc, ccap)
        if code != GO:
            break
        _key, pf, size = flat_pop(hx, pos, size)
        p = np.int64(pf)
        u = p >> 8
        gu = g[u]
        ur = u // wp
        uc = u - ur * wp
        nc, n = close(g, closed, nc, n, u, gu)
        if u == target:
            code = FOUND
            break
        b = bits[u]
        m = b & (p & 255)
        while m:
            k = lowest_bit[m]
            m &= m - 1
            v = u + offsets[k]
            ng = gu + steps[k]
            gv = g[v]
            if gv == 0.0 or ng < gv:  # not reached yet, or a strictly lower g
                g[v] = ng
                h = cell_distance(dist, ur + d_rows[k] - t_row, uc + d_cols[k] - t_col)
                size = open_entry(hx, pos, size, v, ng + w * h,
                                  float((np.int64(v) << 8) | keep_table[k, b]))
    state[0] = size
    state[1] = nc
    state[2] = n
    return code


def check_workspace(sg: SearchGrid, ws: Workspace, lm: np.ndarray) -> None:
    """The compiled loops' array contract (raises ValueError): every array 1-D C-contiguous
    of its dtype and length, landmark rows of the grid's size.  The workspace part is checked
    once per new or grown workspace, the landmark table on every call."""
    if lm.dtype != np.float64 or lm.ndim != 2 or not lm.flags.c_contiguous \
            or (lm.shape[0] and lm.shape[1] != sg.size):
        raise ValueError(f"landmark table: expected C-contiguous float64 (K, {sg.size}), "
                         f"got {lm.dtype} {lm.shape}")
    if ws.checked:
        return
    check_mult(sg)
    for name, a, dtype, n in (("bits", sg.bits, np.uint8, sg.size), ("g", ws.g, np.float64, sg.size)):
        if a.dtype != dtype or a.ndim != 1 or a.shape[0] != n or not a.flags.c_contiguous:
            raise ValueError(f"search array {name}: expected C-contiguous {np.dtype(dtype)} "
                             f"({n},), got {a.dtype} {a.shape}")
    if not (len(ws.hk) == len(ws.hp) == len(ws.hg)) or len(ws.closed) < 1 \
            or ws.hk.dtype != np.float64 or ws.hp.dtype != np.int64 or ws.hg.dtype != np.float64 \
            or ws.closed.dtype != np.int32 or ws.hx.dtype != np.float64 \
            or ws.hx.ndim != 1 or len(ws.hx) < 32 or len(ws.hx) % 2 \
            or (ws.pos is not None and (ws.pos.dtype != np.int32 or ws.pos.shape != (sg.size,)
                                        or not ws.pos.flags.c_contiguous)):
        raise ValueError("search heap or closed arrays of the wrong length or dtype")
    if sg.keep_table.shape != (8, 256) or sg.keep_table.dtype != np.uint8:
        raise ValueError("keep table must be uint8 (8, 256)")
    ws.checked = True


def run_astar(sg: SearchGrid, ws: Workspace, s: int, t: int, kind: int, w: float,
              scale: float, lm: np.ndarray, budget: Budget, dist: int = DIST_EUCLIDEAN,
              stage: str = "search", resume: bool = False) -> int:
    """A* from flat index ``s`` to ``t`` (``t = -1``: no target, Dijkstra with ``w = 0``
    and no landmarks) in workspace ``ws`` (all g at 0 = not reached on entry; the caller resets it).
    ``resume``: ``ws`` holds a run of the same ``s``, ``t`` and parameters (not the plain
    loop) that an earlier call's spent budget stopped: go on from its heap, closed list and
    expansion count instead of starting over.

    Contract checked here: ``s`` (and ``t`` unless -1) is an in-map index of a free cell,
    the arrays match the grid (:func:`check_workspace`), ``t = -1`` only without
    landmarks and with ``w = 0``, ``dist`` a base distance code of :mod:`.keys`.  Returns the
    code of :func:`~.chunks.run_chunked` (FOUND or EXHAUSTED); a spent ``budget`` raises
    :class:`~biastar_ms_ros.planning.budget.PlanInterrupted` naming ``stage``.
    """
    check_workspace(sg, ws, lm)
    check_distance(dist)
    for name, i in (("start", s), ("target", t)):
        if i == -1 and name == "target":
            if lm.shape[0] or w != 0.0:
                raise ValueError("a search without target takes w = 0 and no landmarks")
            continue
        if not (0 <= i < sg.size and free_index(sg, i)):
            raise ValueError(f"{name} index {i} is not a free cell of the grid")
    t_row, t_col = divmod(t, sg.padded_width) if t >= 0 else (0, 0)
    has_cost = sg.has_cost
    plain = t >= 0  # every search with a target: the indexed pair heap
    state = np.zeros(3, dtype=np.int64)
    if resume:
        if plain or ws.flat or ws.indexed or ws.size < 1:
            raise ValueError("only a stopped run of the general loop resumes")
        state[:] = (ws.size, ws.nc, ws.n)
    else:
        ws.start(s, flat=plain)
        if plain:
            check_workspace(sg, ws, lm)  # the index array is made by the first flat start
        state[0] = 1
    if plain:
        args = (sg.bits, sg.offsets, sg.d_rows, sg.d_cols, sg.steps, sg.keep_table,
                LOWEST_BIT, sg.mult, has_cost, lm, *no_coarse(), int(t), int(t_row), int(t_col),
                int(sg.padded_width), int(kind), float(w), float(scale), int(dist))
    else:  # the landmark set-up's heap Dijkstra (no target)
        args = (sg.bits, sg.offsets, sg.d_rows, sg.d_cols, sg.steps, sg.keep_table, sg.mult,
                has_cost, lm, int(t), int(t_row), int(t_col), int(sg.padded_width), int(kind),
                float(w), float(scale), int(dist))

    def chunk(stop_at: int) -> int:
        if plain:
            code = plain_chunk(*args, ws.g, ws.hx, ws.pos, ws.closed, state, int(stop_at))
        else:
            code = astar_chunk(*args, ws.g, ws.hk, ws.hp, ws.hg, ws.closed, state,
                               int(stop_at))
        ws.size, ws.nc, ws.n = state.tolist()
        return code

    def grow() -> None:
        ws.grow()
        check_workspace(sg, ws, lm)

    return run_chunked(chunk, grow, lambda: ws.n, budget, stage)


def check_distance(dist: int) -> None:
    """Raise ValueError unless ``dist`` is a base distance code of :mod:`.keys`."""
    if dist not in (DIST_EUCLIDEAN, DIST_OCTILE):
        raise ValueError(f"unknown base distance code {dist!r}")


def free_index(sg: SearchGrid, i: int) -> bool:
    """Whether flat index ``i`` is an in-map free cell (a free cell may have no legal move)."""
    r, c = divmod(i, sg.padded_width)
    return 1 <= r <= sg.height and 1 <= c <= sg.width and not sg.blocked[r - 1, c - 1]
