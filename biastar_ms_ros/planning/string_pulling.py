"""Any-angle string pulling of a polyline of cell centres (the ``theta`` critical node method).

Cells in, cells out: a cell is ``(row, col)``, its centre ``(row + 0.5, col + 0.5)``; lengths are
in cells. Every segment of the output is line-of-sight free (:mod:`.visibility`) on ``blocked``
(bool ``(H, W)``, True = not traversable); with a cost grid no move makes the polyline
weighted-longer (:func:`.visibility.weighted_length`). See :func:`theta_pull`. No ROS imports.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .budget import UNLIMITED, Budget
from .visibility import (COST_RTOL, _weighted_length_kernel, as_blocked, as_cells, as_cost,
                         cells_inside, walk)

_NEIGHBOURS = np.array([(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)],
                       dtype=np.int64)
_GAIN = 1e-9  # a move must shorten the path by more than this (cells) to be taken
_REACH = 8  # cells a flip probes on each side of a blocked run (see _flip_kernel)
_NO_COST = np.ones((1, 1))  # the cost argument of the kernels without a cost grid (unread)


@njit(cache=True, nogil=True, inline="always")
def _hyp(r0, c0, r1, c1):
    """Distance of two cell centres (integer offsets: what math.hypot gives for them)."""
    return math.sqrt(float((r0 - r1) ** 2 + (c0 - c1) ** 2))


@njit(cache=True, nogil=True, inline="always")
def _at(b, a, s):
    """One coordinate of the cell containing the point at fraction ``s`` of the way from
    centre ``b`` to centre ``a``: one of the cells the segment b->a passes through, so free
    if that segment is."""
    return int(math.floor(b + 0.5 + s * (a - b)))


@njit(cache=True, nogil=True, inline="always")
def _corner_limit(cost, a0, a1, b0, b1, c0, c1):
    """The weighted length (cells x multiplier) a replacement of the corner a -> b -> c may
    have: that of a -> b -> c, plus the relative tolerance ``COST_RTOL``."""
    ref = (_weighted_length_kernel(cost, a0, a1, b0, b1)
           + _weighted_length_kernel(cost, b0, b1, c0, c1))
    return ref + COST_RTOL * max(1.0, ref)


@njit(cache=True, nogil=True, inline="always")
def _leg_within(cost, w, limit, r0, c0, r1, c1):
    """``w`` plus the weighted length of the leg (r0, c0) -> (r1, c1) while ``w`` is within
    ``limit``; ``w`` itself once it is over (the later legs need not be summed)."""
    if w <= limit:
        return w + _weighted_length_kernel(cost, r0, c0, r1, c1)
    return w


@njit(cache=True, nogil=True)
def _cut_corner_kernel(blocked, use_cost, cost, a0, a1, b0, b1, c0, c1):
    """The corner cut of :func:`theta_pull`: replace ``b`` by ``p`` on segment b->a and ``q``
    on b->c, the cells at the same fraction s of both segments, with p->q free; s is bisected
    for the largest cut that keeps a->p, p->q and q->c free.  Returns (found, new length of
    a..c, p row, p col, q row, q col) for the best shortening cut found (with ``use_cost``,
    among cuts not weighted-longer than a->b->c).

    A tight corner (b touches the obstacle it wraps) cannot be cut: the smallest cut (about
    one cell along the shorter segment) is tried first, and if even that is blocked there is
    none.  Then 7 bisection steps on s; with ``use_cost`` a shortening cut is taken only if
    a->p->q->c is not weighted-longer than a->b->c (:func:`_corner_limit`).  Contract:
    blocked C-contiguous bool (H, W) and, with ``use_cost``, cost float64 of its shape; a, b,
    c free cells inside it with free segments a->b, b->c."""
    s0 = 1.0 / max(1, min(max(abs(a0 - b0), abs(a1 - b1)), max(abs(c0 - b0), abs(c1 - b1))))
    if walk(blocked, _at(b0, a0, s0), _at(b1, a1, s0), _at(b0, c0, s0), _at(b1, c1, s0)) <= 0:
        return False, 0.0, 0, 0, 0, 0
    base = _hyp(a0, a1, b0, b1) + _hyp(b0, b1, c0, c1)
    found = False
    best = 0.0
    bp0 = bp1 = bq0 = bq1 = 0
    limit = -1.0  # the weighted length a cut may have, computed when first needed
    lo, hi = 0.0, 1.0
    for _ in range(7):
        s = 0.5 * (lo + hi)
        p0, p1, q0, q1 = _at(b0, a0, s), _at(b1, a1, s), _at(b0, c0, s), _at(b1, c1, s)
        if (not (p0 == a0 and p1 == a1) and not (q0 == c0 and q1 == c1)
                and not (p0 == b0 and p1 == b1) and not (q0 == b0 and q1 == b1)
                and walk(blocked, p0, p1, q0, q1) > 0 and walk(blocked, a0, a1, p0, p1) > 0
                and walk(blocked, q0, q1, c0, c1) > 0):
            length = _hyp(a0, a1, p0, p1) + _hyp(p0, p1, q0, q1) + _hyp(q0, q1, c0, c1)
            if length < base - _GAIN and (not found or length < best):
                ok = True
                if use_cost:
                    if limit < 0.0:
                        limit = _corner_limit(cost, a0, a1, b0, b1, c0, c1)
                    w = _leg_within(cost, 0.0, limit, a0, a1, p0, p1)
                    w = _leg_within(cost, w, limit, p0, p1, q0, q1)
                    ok = _leg_within(cost, w, limit, q0, q1, c0, c1) <= limit
                if ok:
                    found = True
                    best = length
                    bp0, bp1, bq0, bq1 = p0, p1, q0, q1
            lo = s
        else:
            hi = s
    return found, best, bp0, bp1, bq0, bq1


@njit(cache=True, nogil=True)
def _flip_kernel(blocked, a0, a1, c0, c1, base, reach):
    """Candidates of the flip of :func:`theta_pull`, a move of b to the other side of an
    obstacle that blocks a->c: samples a->c twice per cell; for each run of blocked samples,
    probes the cells 1..``reach`` cells from the run's middle, perpendicular to a->c on both
    sides.  Returns (lengths (K,), cells (K, 2), first): the K probe cells that
    are inside the grid, free and make a->x->c shorter than ``base - _GAIN``, sorted by
    (length, row, col); ``first`` is the first whose segments a->x and x->c are both free, or -1.
    Contract: blocked C-contiguous bool (H, W); a and c inside it. Lengths are sums of
    sqrt(dr^2 + dc^2) of integer offsets (what math.hypot gives for them)."""
    h, w = blocked.shape
    vr, vc = c0 - a0, c1 - a1
    n = 2 * max(abs(vr), abs(vc))
    m_count = max(n - 1, 0)
    hit = np.zeros(m_count, dtype=np.bool_)
    any_hit = False
    for i in range(m_count):
        t = (i + 1) / n
        r = int(math.floor(a0 + 0.5 + t * vr))
        cc = int(math.floor(a1 + 0.5 + t * vc))
        hit[i] = blocked[r, cc]
        any_hit = any_hit or hit[i]
    if not any_hit:
        return np.empty(0), np.empty((0, 2), dtype=np.int64), -1
    mids = np.empty(m_count, dtype=np.int64)
    nm = 0
    i = 0
    while i < m_count:
        if hit[i]:
            j = i
            while j + 1 < m_count and hit[j + 1]:
                j += 1
            mids[nm] = (i + j) // 2
            nm += 1
            i = j + 1
        else:
            i += 1
    norm = math.sqrt(float(vr * vr + vc * vc))
    nr, nc = -vc / norm, vr / norm
    probes = np.empty((nm * 2 * reach, 2), dtype=np.int64)
    k = 0
    for q in range(nm):
        t = (mids[q] + 1) / n
        mr, mc = a0 + 0.5 + t * vr, a1 + 0.5 + t * vc  # continuous grid coords
        for step in range(1, reach + 1):
            for sk in (step, -step):
                probes[k, 0] = int(math.floor(mr + sk * nr))
                probes[k, 1] = int(math.floor(mc + sk * nc))
                k += 1
    return _best_via_kernel(blocked, a0, a1, c0, c1, base, probes)


@njit(cache=True, nogil=True)
def _best_via_kernel(blocked, a0, a1, c0, c1, base, probes):
    """Candidate cells x among ``probes`` (K, 2) for a->x->c: (lengths, cells, first). Those
    inside the grid, free, and making a->x->c shorter than ``base - _GAIN``, sorted by
    (length, row, col); ``first`` is the first whose segments a->x and x->c are both free, or
    -1. Contract: blocked C-contiguous bool (H, W); a and c inside it. Lengths are sums of
    sqrt(dr^2 + dc^2) of integer offsets (what math.hypot gives for them)."""
    h, w = blocked.shape
    lengths = np.empty(probes.shape[0])
    cells = np.empty(probes.shape, dtype=np.int64)
    k = 0
    for q in range(probes.shape[0]):
        xr, xc = probes[q, 0], probes[q, 1]
        if 0 <= xr < h and 0 <= xc < w and not blocked[xr, xc]:
            length = (math.sqrt(float((a0 - xr) ** 2 + (a1 - xc) ** 2))
                      + math.sqrt(float((xr - c0) ** 2 + (xc - c1) ** 2)))
            if length < base - _GAIN:
                lengths[k] = length
                cells[k, 0] = xr
                cells[k, 1] = xc
                k += 1
    lengths, cells = lengths[:k], cells[:k]
    # lexicographic (length, row, col): stable sorts from the last key to the first
    order = np.argsort(cells[:, 1], kind="mergesort")
    order = order[np.argsort(cells[order, 0], kind="mergesort")]
    order = order[np.argsort(lengths[order], kind="mergesort")]
    lengths, cells = lengths[order], cells[order]
    for q in range(k):
        if (walk(blocked, a0, a1, cells[q, 0], cells[q, 1]) > 0
                and walk(blocked, cells[q, 0], cells[q, 1], c0, c1) > 0):
            return lengths, cells, q
    return lengths, cells, -1


@njit(cache=True, nogil=True)
def _pick_kernel(blocked, cost, a0, a1, b0, b1, c0, c1, cells, first):
    """The first index from ``first`` on of the candidate ``cells`` (K, 2) whose segments
    a->x and x->c are free and whose a->x->c is not weighted-longer than a->b->c (the test
    of :func:`_corner_limit`), or -1.  Contract: as :func:`_cut_corner_kernel`'s."""
    limit = -1.0
    for k in range(first, cells.shape[0]):
        x0, x1 = cells[k, 0], cells[k, 1]
        if walk(blocked, a0, a1, x0, x1) > 0 and walk(blocked, x0, x1, c0, c1) > 0:
            if limit < 0.0:
                limit = _corner_limit(cost, a0, a1, b0, b1, c0, c1)
            w = _leg_within(cost, 0.0, limit, a0, a1, x0, x1)
            if _leg_within(cost, w, limit, x0, x1, c0, c1) <= limit:
                return k
    return -1


#: Node examinations a :func:`_theta_kernel` call may do before it returns to poll the
#: budget: the first call does 1, each next one twice as many, up to this (each examination
#: is a few compiled walks and weighted lengths: microseconds to a few hundred on big maps).
MAX_EXAMS = 64
_DONE, _PAUSED, _FULL = 0, 1, 2  # what a _theta_kernel call ended with


def theta_pull(blocked: np.ndarray, nodes: np.ndarray, max_passes: int = 100,
               budget: Budget = UNLIMITED, cost: np.ndarray | None = None,
               stage: str = "string pulling") -> np.ndarray:
    """Any-angle string pulling of a polyline of cell centres (cells in, cells out).

    ``nodes``: int (K, 2) cells whose consecutive segments are line-of-sight free, e.g. the output
    of ``critical_nodes(..., 'farthest')``. Returns a polyline with the same first and last cell,
    every segment line-of-sight free, every node a free cell of the grid, and a length that is not
    longer (it never increases: only moves that shorten the path by > 1e-9 cells are taken).

    Local moves at an interior node b between a and c, repeated until no node changes (nodes whose
    neighbourhood did not change are not re-examined):

    * drop b if a->c is free;
    * cut the corner: replace b by two points on its neighbouring segments
      (:func:`_cut_corner_kernel`), which pulls the path towards the obstacle corner it wraps;
    * slide b to a free 8-neighbour (:func:`_best_via_kernel`), which settles it next to that
      corner;
    * flip b to the other side of an obstacle on a->c (:func:`_flip_kernel`): a change of
      homotopy no continuous pull can make.

    The best shortening move (shortest a..c; on a tie the first of cut, slide, flip) is applied.
    ``max_passes`` bounds the sweeps; at most ``200 K + 1000`` moves are made. The sweeps run
    compiled (:func:`_theta_kernel`) on the inputs validated here.
    ``budget``: the plan's :class:`~.budget.Budget`, polled between bounded runs of the sweeps
    (at most :data:`MAX_EXAMS` node examinations each); once it is spent
    :class:`~.budget.PlanInterrupted` is raised naming ``stage`` (the caller's stage:
    :func:`~.critical_nodes.critical_nodes` passes its own).
    ``cost``: optional float (H, W) cost multipliers >= 1; a move (or a drop) is then taken only
    if it does not make a..c weighted-longer. Raises ValueError for nodes outside the grid or a
    cost grid of another shape.
    """
    blocked = as_blocked(blocked)
    nodes = as_cells(np.asarray(nodes).reshape(-1, 2), "nodes")
    if not cells_inside(blocked.shape, nodes).all():
        raise ValueError(f"nodes leave the grid {blocked.shape}")
    cost = None if cost is None else as_cost(cost, blocked.shape)
    n = len(nodes)
    if n <= 2:
        return nodes.copy()
    if not isinstance(max_passes, (int, np.integer)) or isinstance(max_passes, bool):
        raise TypeError(f"max_passes must be an int, got {type(max_passes).__name__}")
    cap = _capacity(n)
    pts = np.zeros((cap, 2), dtype=np.int64)
    pts[:n] = nodes
    dirty = np.zeros(cap, dtype=np.bool_)
    dirty[:n] = True
    # state: node count, passes started, node index (0: a pass is to start), moves left
    state = np.array([n, 0, 0, 200 * n + 1000], dtype=np.int64)
    use_cost = cost is not None
    grid_cost = _NO_COST if cost is None else cost
    exams = 1
    while True:
        budget.check(stage)
        done = _theta_kernel(blocked, use_cost, grid_cost, pts, dirty, state, int(max_passes),
                             exams)
        if done == _DONE:
            return pts[:state[0]].copy()
        if done == _FULL:  # a corner cut needs room for one more node
            pts = np.concatenate([pts, np.zeros_like(pts)])
            dirty = np.concatenate([dirty, np.zeros_like(dirty)])
        else:
            exams = min(2 * exams, MAX_EXAMS)


def _capacity(n: int) -> int:
    """Nodes the sweeps' arrays hold at first for ``n`` input nodes (they grow when a corner
    cut needs more: a cut replaces one node by two)."""
    return 2 * n + 16


@njit(cache=True, nogil=True)
def _theta_kernel(blocked, use_cost, cost, pts, dirty, state, max_passes, max_exams):
    """The sweeps of :func:`theta_pull`, resumable: ``pts`` int64 (cap, 2) holds the
    polyline's ``state[0]`` nodes, ``dirty`` bool (cap,) which of them to examine, ``state`` =
    [nodes, passes started, node index (0 = start a pass), moves left].  Runs until no move
    is left (returns _DONE), until ``max_exams`` nodes were examined (_PAUSED, before the next
    examination), or until a corner cut would not fit in ``pts`` (_FULL, before it is
    examined; the caller grows both arrays).  Contract: blocked C-contiguous bool (H, W),
    every node inside it, consecutive nodes with free segments; with ``use_cost``, ``cost``
    float64 (H, W) >= 1 or a checked :class:`~.multipliers.Coded` grid of that shape."""
    n, passes, i, moves_left = state[0], state[1], state[2], state[3]
    probes = np.empty((8, 2), dtype=np.int64)
    exams = 0
    status = _DONE
    while True:
        if moves_left <= 0:
            break
        if i == 0:  # a new sweep, if a node is still to examine
            if passes >= max_passes:
                break
            any_dirty = False
            for k in range(1, n - 1):
                if dirty[k]:
                    any_dirty = True
                    break
            if not any_dirty:
                break
            passes += 1
            i = 1
        if i >= n - 1:
            i = 0  # the sweep is over
            continue
        if not dirty[i]:
            i += 1
            continue
        if exams >= max_exams:
            status = _PAUSED
            break
        if n + 1 > pts.shape[0]:
            status = _FULL
            break
        exams += 1
        a0, a1 = pts[i - 1, 0], pts[i - 1, 1]
        b0, b1 = pts[i, 0], pts[i, 1]
        c0, c1 = pts[i + 1, 0], pts[i + 1, 1]
        if walk(blocked, a0, a1, c0, c1) > 0 and (
                not use_cost or _weighted_length_kernel(cost, a0, a1, c0, c1)
                <= _corner_limit(cost, a0, a1, b0, b1, c0, c1)):
            for k in range(i, n - 1):  # drop b
                pts[k, 0] = pts[k + 1, 0]
                pts[k, 1] = pts[k + 1, 1]
                dirty[k] = dirty[k + 1]
            n -= 1
            dirty[i - 1] = True
            dirty[i] = True
            i = max(i - 1, 1)
            moves_left -= 1
            continue
        # the candidate moves, in the order cut, slide, flip; the first shortest wins
        kind = -1
        best = 0.0
        x0 = x1 = y0 = y1 = 0
        found, length, p0, p1, q0, q1 = _cut_corner_kernel(blocked, use_cost, cost, a0, a1,
                                                           b0, b1, c0, c1)
        if found:
            kind, best, x0, x1, y0, y1 = 2, length, p0, p1, q0, q1
        base = _hyp(a0, a1, b0, b1) + _hyp(b0, b1, c0, c1)
        for k in range(8):
            probes[k, 0] = b0 + _NEIGHBOURS[k, 0]
            probes[k, 1] = b1 + _NEIGHBOURS[k, 1]
        for move in range(2):
            if move == 0:
                lengths, cells, first = _best_via_kernel(blocked, a0, a1, c0, c1, base, probes)
            else:
                lengths, cells, first = _flip_kernel(blocked, a0, a1, c0, c1, base, _REACH)
            if first >= 0 and use_cost:
                first = _pick_kernel(blocked, cost, a0, a1, b0, b1, c0, c1, cells, first)
            if first >= 0 and (kind < 0 or lengths[first] < best):
                kind, best, x0, x1 = 1, lengths[first], cells[first, 0], cells[first, 1]
        if kind < 0:
            dirty[i] = False
            i += 1
            continue
        if kind == 2:  # b -> p, q: one node more
            for k in range(n, i + 1, -1):
                pts[k, 0] = pts[k - 1, 0]
                pts[k, 1] = pts[k - 1, 1]
                dirty[k] = dirty[k - 1]
            n += 1
            pts[i, 0], pts[i, 1] = x0, x1
            pts[i + 1, 0], pts[i + 1, 1] = y0, y1
            dirty[i] = True
            dirty[i + 1] = True
            dirty[i + 2] = True
        else:  # b -> x
            pts[i, 0], pts[i, 1] = x0, x1
            dirty[i] = True
            dirty[i + 1] = True
        dirty[i - 1] = True
        i = max(i - 1, 1)
        moves_left -= 1
    state[0], state[1], state[2], state[3] = n, passes, i, moves_left
    return status


def warm_up() -> None:
    """Compile (or load from numba's cache) the sweeps with every cost layout a plan passes
    (none, a caller's float grid, a checked float view, the preparation's checked coded
    grid), on a tiny polyline that reaches every move."""
    from .multipliers import TABLE_SIZE, Coded
    from .visibility import checked_cost

    blocked = np.zeros((4, 4), dtype=bool)
    blocked[1, 2] = True
    nodes = np.array([[0, 0], [2, 1], [3, 3]], dtype=np.int64)
    codes = np.zeros((6, 6), dtype=np.uint8)[1:-1, 1:-1]
    table = np.ones(TABLE_SIZE)
    codes.setflags(write=False)
    table.setflags(write=False)
    theta_pull(blocked, nodes)
    for cost in (np.ones((4, 4)), checked_cost(np.ones((4, 4))),
                 checked_cost(np.ones((6, 6))[1:-1, 1:-1]), checked_cost(Coded(codes, table))):
        theta_pull(blocked, nodes, cost=cost)
