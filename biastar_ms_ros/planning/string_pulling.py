"""Any-angle string pulling of a polyline of cell centres (the ``theta`` critical node method).

Cells in, cells out: a cell is ``(row, col)``, its centre ``(row + 0.5, col + 0.5)``; lengths are
in cells. Every segment of the output is line-of-sight free (:mod:`.visibility`) on ``blocked``
(bool ``(H, W)``, True = not traversable); with a cost grid no move makes the polyline
weighted-longer (:func:`.visibility.weighted_length`). See :func:`theta_pull`. No ROS imports.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
from numba import njit

from .budget import UNLIMITED, Budget
from .visibility import (COST_RTOL, _weighted_length_kernel, as_blocked, as_cells, as_cost,
                         cells_inside, walk)

Cell = tuple[int, int]
#: ``ok(old, new)``: whether the polyline ``new`` may replace ``old`` (same end points) under a
#: cost grid; None without one.
CostCheck = Callable[[list[Cell], list[Cell]], bool] | None


def line_of_sight(blocked: np.ndarray, a: Cell, b: Cell) -> bool:
    """Exact line of sight on a grid already validated by :func:`theta_pull` (cells inside it
    by construction: on free segments or checked by the caller)."""
    return walk(blocked, a[0], a[1], b[0], b[1]) > 0


def _cost_check(cost: np.ndarray | None) -> CostCheck:
    """The weighted-length test of a move on ``cost`` (validated float64 grid), or None."""
    if cost is None:
        return None

    def ok(old: list[Cell], new: list[Cell]) -> bool:
        return _replace_ok(cost, np.array(old, dtype=np.int64), np.array(new, dtype=np.int64))

    return ok


@njit(cache=True, nogil=True)
def _polyline_wlen(cost, pts, limit):
    """Weighted length (cells) of the polyline ``pts`` (int64 (K, 2) cells) on ``cost``,
    segment by segment in order; returns as soon as the sum exceeds ``limit`` (then a value
    above it).  Contract: cells inside ``cost`` (float64 (H, W) C-contiguous)."""
    total = 0.0
    for i in range(pts.shape[0] - 1):
        total += _weighted_length_kernel(cost, pts[i, 0], pts[i, 1], pts[i + 1, 0],
                                         pts[i + 1, 1])
        if total > limit:
            break
    return total


@njit(cache=True, nogil=True)
def _replace_ok(cost, old, new):
    """Whether the polyline ``new`` is not weighted-longer than ``old`` (same ends), within
    :data:`~.visibility.COST_RTOL`: the test every move of :func:`theta_pull` passes on a
    cost grid."""
    ref = _polyline_wlen(cost, old, np.inf)
    limit = ref + COST_RTOL * max(1.0, ref)
    return _polyline_wlen(cost, new, limit) <= limit


def _dist(a: Cell, b: Cell) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


_NEIGHBOURS = np.array([(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)],
                       dtype=np.int64)
_GAIN = 1e-9  # a move must shorten the path by more than this (cells) to be taken


def _cut_corner(blocked: np.ndarray, a: Cell, b: Cell, c: Cell,
                cost: np.ndarray | None = None) -> tuple[float, list[Cell]] | None:
    """Replace corner ``b`` by ``p`` on segment b->a and ``q`` on b->c with p->q free.

    ``p`` and ``q`` are the cells at the same fraction s of both segments; s is bisected for the
    largest cut that keeps a->p, p->q and q->c free. Returns ``(new length of a..c, [p, q])`` for
    the best shortening cut found (with ``cost``, among cuts not weighted-longer than a->b->c),
    or None (:func:`_cut_corner_kernel`).
    """
    found, length, p0, p1, q0, q1 = _cut_corner_kernel(
        blocked, cost is not None, _NO_COST if cost is None else cost, a[0], a[1], b[0], b[1],
        c[0], c[1])
    return (length, [(p0, p1), (q0, q1)]) if found else None


_NO_COST = np.ones((1, 1))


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
    """:func:`_cut_corner` compiled: (found, length, p row, p col, q row, q col).

    A tight corner (b touches the obstacle it wraps) cannot be cut: the smallest cut (about
    one cell along the shorter segment) is tried first, and if even that is blocked there is
    none.  Then 7 bisection steps on s; with ``use_cost`` a shortening cut is taken only if
    a->p->q->c is not weighted-longer than a->b->c (:func:`_replace_ok`'s test).  Contract:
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


def _slide(blocked: np.ndarray, a: Cell, b: Cell, c: Cell,
           cost: np.ndarray | None = None) -> tuple[float, list[Cell]] | None:
    """Move ``b`` to the free neighbouring cell that shortens a->b->c most (both segments free)."""
    base = _dist(a, b) + _dist(b, c)
    probes = np.array(b, dtype=np.int64) + _NEIGHBOURS
    return _pick(blocked, a, b, c, _best_via_kernel(blocked, a[0], a[1], c[0], c[1], base, probes),
                 cost)


def _flip(blocked: np.ndarray, a: Cell, b: Cell, c: Cell, cost: np.ndarray | None = None,
          reach: int = 8) -> tuple[float, list[Cell]] | None:
    """Move ``b`` to the other side of an obstacle that blocks a->c (a change of homotopy).

    Samples a->c twice per cell; for each run of blocked samples, tries free cells 1..``reach``
    cells from the run's middle, perpendicular to a->c on both sides, and returns the shortest
    free a->x->c that beats a->b->c as ``(length, [x])`` (or None). This lets the path switch
    sides of small obstacles, which no continuous pull can do. The probes and the first free
    candidate are found by :func:`_flip_kernel`.
    """
    base = _dist(a, b) + _dist(b, c)
    return _pick(blocked, a, b, c, _flip_kernel(blocked, a[0], a[1], c[0], c[1], base, reach),
                 cost)


@njit(cache=True, nogil=True)
def _flip_kernel(blocked, a0, a1, c0, c1, base, reach):
    """Candidates of :func:`_flip`: (lengths (K,), cells (K, 2), first). The K probe cells that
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


def _pick(blocked: np.ndarray, a: Cell, b: Cell, c: Cell, found: tuple,
          cost: np.ndarray | None) -> tuple[float, list[Cell]] | None:
    """The move from a candidate kernel's ``(lengths, cells, first)``: the first candidate
    with free segments, or with a cost grid the first from there whose a->x->c is not
    weighted-longer than a->b->c (:func:`_pick_kernel`)."""
    lengths, cells, first = found
    if first < 0:
        return None
    if cost is not None:
        first = _pick_kernel(blocked, cost, a[0], a[1], b[0], b[1], c[0], c[1], cells, first)
        if first < 0:
            return None
    return float(lengths[first]), [(int(cells[first, 0]), int(cells[first, 1]))]


@njit(cache=True, nogil=True)
def _pick_kernel(blocked, cost, a0, a1, b0, b1, c0, c1, cells, first):
    """The first index from ``first`` on of the candidate ``cells`` (K, 2) whose segments
    a->x and x->c are free and whose a->x->c is not weighted-longer than a->b->c (the test
    of :func:`_replace_ok`), or -1.  Contract: as :func:`_cut_corner_kernel`'s."""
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
    * cut the corner: replace b by two points on its neighbouring segments (:func:`_cut_corner`),
      which pulls the path towards the obstacle corner it wraps;
    * slide b to a free 8-neighbour (:func:`_slide`), which settles it next to that corner;
    * flip b to the other side of an obstacle on a->c (:func:`_flip`).

    The best shortening move (shortest a..c) is applied. ``max_passes`` bounds the sweeps.
    ``budget``: the plan's :class:`~.budget.Budget`, polled before each node is examined; once
    it is spent :class:`~.budget.PlanInterrupted` is raised naming ``stage`` (the caller's
    stage: :func:`~.critical_nodes.critical_nodes` passes its own).
    ``cost``: optional float (H, W) cost multipliers >= 1; a move (or a drop) is then taken only
    if it does not make a..c weighted-longer. Raises ValueError for nodes outside the grid or a
    cost grid of another shape.
    """
    blocked = as_blocked(blocked)
    nodes = as_cells(np.asarray(nodes).reshape(-1, 2), "nodes")
    if not cells_inside(blocked.shape, nodes).all():
        raise ValueError(f"nodes leave the grid {blocked.shape}")
    cost = None if cost is None else as_cost(cost, blocked.shape)
    cost_ok = _cost_check(cost)
    pts = [(int(r), int(c)) for r, c in nodes]
    if len(pts) <= 2:
        return np.array(pts, dtype=np.int64).reshape(-1, 2)
    dirty = [True] * len(pts)
    moves_left = 200 * len(pts) + 1000  # each move shortens the path; this guards run time
    for _ in range(max_passes):
        if not any(dirty[1:-1]):
            break
        i = 1
        while i < len(pts) - 1 and moves_left > 0:
            if not dirty[i]:
                i += 1
                continue
            budget.check(stage)
            a, b, c = pts[i - 1], pts[i], pts[i + 1]
            if line_of_sight(blocked, a, c) and (cost_ok is None or cost_ok([a, b, c], [a, c])):
                del pts[i], dirty[i]
                dirty[i - 1] = True
                dirty[i] = True
                i = max(i - 1, 1)
                moves_left -= 1
                continue
            moves = [m for m in (_cut_corner(blocked, a, b, c, cost),
                                 _slide(blocked, a, b, c, cost),
                                 _flip(blocked, a, b, c, cost)) if m is not None]
            if not moves:
                dirty[i] = False
                i += 1
                continue
            new = min(moves, key=lambda m: m[0])[1]
            pts[i:i + 1] = new
            dirty[i:i + 1] = [True] * len(new)
            dirty[i - 1] = True
            dirty[i + len(new)] = True
            i = max(i - 1, 1)
            moves_left -= 1
    return np.array(pts, dtype=np.int64)


def warm_up() -> None:
    """Compile (or load from numba's cache) the compiled moves with every cost layout a plan
    passes (none, a caller's float grid, a checked float view, the preparation's checked
    coded grid): the tiny polylines of :func:`~.critical_nodes.warm_up` do not reach all of
    them."""
    from .multipliers import TABLE_SIZE, Coded
    from .visibility import checked_cost

    blocked = np.zeros((4, 4), dtype=bool)
    blocked[1, 2] = True
    pts = np.array([[0, 0], [3, 3]], dtype=np.int64)
    cells = np.array([[2, 1]], dtype=np.int64)
    codes = np.zeros((6, 6), dtype=np.uint8)[1:-1, 1:-1]
    table = np.ones(TABLE_SIZE)
    codes.setflags(write=False)
    table.setflags(write=False)
    _cut_corner_kernel(blocked, False, _NO_COST, 0, 0, 2, 1, 3, 3)
    for cost in (np.ones((4, 4)), checked_cost(np.ones((4, 4))),
                 checked_cost(np.ones((6, 6))[1:-1, 1:-1]), checked_cost(Coded(codes, table))):
        _replace_ok(cost, pts, pts)
        _cut_corner_kernel(blocked, True, cost, 0, 0, 2, 1, 3, 3)
        _pick_kernel(blocked, cost, 0, 0, 2, 1, 3, 3, cells, 0)
