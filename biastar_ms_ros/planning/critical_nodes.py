"""Critical node retention (paper Sec. III.B): which nodes of a raw cell path to keep.

All coordinates here are in CELLS of one grid: a cell is ``(row, col)`` (ints), its square covers
``[row, row+1] x [col, col+1]`` and its centre is ``(row + 0.5, col + 0.5)``. A cell path is an int
array ``(N, 2)`` of ``(row, col)``; lengths are in cells (``polyline.path_length``). ``blocked`` is
a bool ``(H, W)`` array, True = not traversable (see ``inflation.inflate``). Line of sight is the exact
supercover test of :mod:`.visibility`. No ROS imports.

Critical node methods (``critical_nodes(..., method=...)``)
-----------------------------------------------------------
``paper``         Steps 1-4 of the paper: walk from the anchor along the path while the straight
                  segment anchor->node is free; at the first blocked node the PREVIOUS node becomes
                  critical and the new anchor.
``paper_literal`` The paper's Step 2/3 read word by word: both the previous and the current node
                  are marked critical and the current node becomes the new anchor (kept only to
                  reproduce the paper's node counts; it keeps one redundant raw step per turn).
``farthest``      From each anchor jump to the farthest LATER path node that is visible (all later
                  nodes are tested, visibility is not monotone along a path).
``fixed_point``   ``farthest`` forward, then backward over the reversed result, repeated until no
                  node can be dropped.
``theta``         Any-angle string pulling (:func:`.string_pulling.theta_pull`): ``farthest``
                  first, then nodes may move OFF the raw path (to other free cell centres) while every segment stays
                  line-of-sight free: dropping nodes whose neighbours see each other, corner cutting
                  (replace a node B by two points on its neighbouring segments), sliding a node to
                  a neighbouring cell, and flipping a node to the other side of a small obstacle,
                  until no move shortens the path. Output nodes are free cells, not necessarily on
                  the raw path.

Every segment of every method's output is line-of-sight free on ``blocked`` provided each raw step
of the input path is (true for any legal 8-connected path on the same grid). If some raw step is not
free (illegal input), the methods keep that raw step rather than invent a new one.

With a cost grid (``cost=``, per-cell multipliers m >= 1, e.g. a Nav2 costmap), a shortcut also
needs a weighted length (:func:`.visibility.weighted_length`) not above that of the path part it
replaces, so no method makes the path weighted-longer.

The passes are compiled kernels (numba) that resume from a small state array: they return to
Python to poll the plan's :class:`~.budget.Budget` after a bounded amount of work
(:data:`WORK_BUDGET`), and their memory is linear in the path length. :func:`critical_nodes` validates every input first.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .budget import UNLIMITED, Budget
from .multipliers import TABLE_SIZE, Coded
from .polyline import path_length
from .string_pulling import theta_pull
from .string_pulling import warm_up as string_pulling_warm_up
from .visibility import (COST_RTOL, _weighted_length_kernel, as_blocked, as_cells, as_cost,
                         cells_inside, checked_cost, free_within, meets_square, walk_to_block)

__all__ = ["CRITICAL_METHODS", "METHODS", "STAGE", "CriticalStats", "count_turns",
           "critical_nodes", "critical_stats", "theta_pull"]

#: The retention methods of :func:`critical_nodes`.
METHODS = ("paper", "paper_literal", "farthest", "fixed_point", "theta")
#: Every ``critical_method`` a plan may name: :data:`METHODS` and ``none`` (keep the raw path).
CRITICAL_METHODS = METHODS + ("none",)
#: The stage a stopped pass names.
STAGE = "critical node retention"

#: Work units (cells examined by the walks) a kernel call may spend before it returns to poll
#: ``should_stop``: a few hundred microseconds of compiled work.
WORK_BUDGET = 250_000


def count_turns(path: np.ndarray, tol: float = 1e-9) -> int:
    """Number of direction changes along a polyline (N, 2) (cells or metres).

    Repeated points are ignored; a turn is any interior vertex where the direction of travel
    changes (including a reversal). ``tol`` is the tolerance on the normalised cross product.
    """
    p = np.array(path, dtype=np.float64, order="C").reshape(-1, 2)  # writable: one signature
    return int(_count_turns_kernel(p, float(tol)))


@njit(cache=True, nogil=True)
def _count_turns_kernel(p, tol):
    """:func:`count_turns` in one pass: the unit directions of the segments longer than
    ``tol``, a turn where two consecutive ones have |cross| > tol or a negative dot.
    Contract: p C-contiguous float64 (N, 2)."""
    count = 0
    have = False
    px = 0.0
    py = 0.0
    for i in range(p.shape[0] - 1):
        dx = p[i + 1, 0] - p[i, 0]
        dy = p[i + 1, 1] - p[i, 1]
        norm = math.hypot(dx, dy)
        if not norm > tol:
            continue
        ux = dx / norm
        uy = dy / norm
        if have and (abs(px * uy - py * ux) > tol or px * ux + py * uy < 0.0):
            count += 1
        px, py, have = ux, uy, True
    return count


@dataclass(frozen=True)
class CriticalStats:
    """Paper Fig. 6 style metrics of a path before (raw) and after critical node retention."""

    method: str
    raw_nodes: int
    critical_nodes: int
    raw_length: float  # same units as the paths (cells here)
    critical_length: float
    raw_turns: int
    critical_turns: int

    @property
    def length_ratio(self) -> float:
        """critical_length / raw_length (1.0 for a zero-length raw path)."""
        return self.critical_length / self.raw_length if self.raw_length > 0 else 1.0


def critical_stats(raw: np.ndarray, critical: np.ndarray, method: str = "") -> CriticalStats:
    """Node counts, lengths and turn counts of ``raw`` and ``critical`` paths (N, 2)."""
    raw = np.asarray(raw).reshape(-1, 2)
    critical = np.asarray(critical).reshape(-1, 2)
    return CriticalStats(method, len(raw), len(critical), path_length(raw),
                         path_length(critical), count_turns(raw), count_turns(critical))




# ----------------------------------------------------------------------------------------------
# Shadow cut-off of the farthest search: when the blocked cells near an anchor cast shadows over
# every direction, no node beyond that box can be visible from it.
# ----------------------------------------------------------------------------------------------
#: Box radii (cells, Chebyshev) tried in turn around each anchor (see _farthest_step).
SHADOW_RADII = np.array([3, 8, 20, 48], dtype=np.int64)
#: Gaps narrower than this (radians) in a union of cones are float noise of touching cones, not
#: real openings: two distinct directions from a cell centre to cell corners on grids up to ~10^4
#: cells across differ by more than ~1e-8 rad.
_COVER_TOL = 1e-12


def _cone_table(radius: int) -> tuple[np.ndarray, np.ndarray]:
    """Shadow cones of every cell offset (d_row, d_col) within ``radius``, seen from a centre.

    A cell's shadow is the closed cone of directions (angles atan2(d_row, d_col), radians) spanned
    by its 4 corners; every ray in it meets that closed square. Returns ``lo, hi`` arrays of shape
    (2 radius + 1, 2 radius + 1) indexed ``[d_row + radius, d_col + radius]``. Cells straight
    behind (d_row == 0, d_col < 0) have cones across the +-pi cut: they are stored as the part
    below +pi, ``[lo, pi]``, and :func:`_shadows` adds the mirrored part ``[-pi, -lo]``.
    """
    d = np.arange(-radius, radius + 1, dtype=float)
    y = d[:, None, None] + np.array([-0.5, -0.5, 0.5, 0.5])
    x = d[None, :, None] + np.array([-0.5, 0.5, -0.5, 0.5])
    shape = (len(d), len(d), 4)
    ang = np.arctan2(np.broadcast_to(y, shape), np.broadcast_to(x, shape))
    lo, hi = ang.min(axis=2), ang.max(axis=2)
    behind = np.abs(hi - lo) > math.pi
    lo[behind] = np.abs(ang[behind]).min(axis=1)  # corners at +-(pi - a): keep [pi - a, pi]
    hi[behind] = math.pi
    lo[radius, radius], hi[radius, radius] = -math.pi, math.pi  # the anchor cell itself
    return lo, hi


_CONE_RADIUS = 48  # >= max(SHADOW_RADII)
_CONE_LO, _CONE_HI = _cone_table(_CONE_RADIUS)


@njit(cache=True, nogil=True)
def _inner(blocked, r, c, r_lo, r_hi, c_lo, c_hi):
    """Whether the 4 neighbours of (r, c) are blocked cells inside the box. Such a cell's shadow
    lies inside theirs (each of its corners is a corner of two of them, and their union is
    connected), so leaving it out does not change the union of the shadows."""
    return (r - 1 >= r_lo and r + 1 < r_hi and c - 1 >= c_lo and c + 1 < c_hi
            and blocked[r - 1, c] and blocked[r + 1, c] and blocked[r, c - 1]
            and blocked[r, c + 1])


@njit(cache=True, nogil=True)
def _closed_radius(blocked, r0, c0, radius, cone_lo, cone_hi, work):
    """True if the blocked cells within Chebyshev ``radius`` of the anchor (r0, c0) shadow every
    direction (the cones of :func:`_cone_table` cover [-pi, pi]); then a segment from the anchor
    centre to any cell farther than ``radius`` meets a blocked closed square before it ends.
    Contract: anchor inside ``blocked``, radius <= _CONE_RADIUS. work[0] += cells scanned."""
    h, w = blocked.shape
    rc = cone_lo.shape[0] // 2
    r_lo, r_hi = max(r0 - radius, 0), min(r0 + radius + 1, h)
    c_lo, c_hi = max(c0 - radius, 0), min(c0 + radius + 1, w)
    work[0] += (r_hi - r_lo) * (c_hi - c_lo)
    m = 0
    for r in range(r_lo, r_hi):
        for c in range(c_lo, c_hi):
            if blocked[r, c] and not _inner(blocked, r, c, r_lo, r_hi, c_lo, c_hi):
                m += 1 + (r == r0 and c < c0)
    if m == 0:
        return False
    los = np.empty(m)
    his = np.empty(m)
    k = 0
    for r in range(r_lo, r_hi):
        for c in range(c_lo, c_hi):
            if blocked[r, c] and not _inner(blocked, r, c, r_lo, r_hi, c_lo, c_hi):
                i, j = r - r0 + rc, c - c0 + rc
                los[k] = cone_lo[i, j]
                his[k] = cone_hi[i, j]
                k += 1
                if r == r0 and c < c0:  # straight behind: the mirrored half of the cone
                    los[k] = -np.pi
                    his[k] = -cone_lo[i, j]
                    k += 1
    order = np.argsort(los)
    if los[order[0]] > -np.pi + _COVER_TOL:
        return False
    reach = his[order[0]]
    for q in range(1, m):
        if los[order[q]] > reach + _COVER_TOL:
            return False
        reach = max(reach, his[order[q]])
    return reach >= np.pi - _COVER_TOL


# ----------------------------------------------------------------------------------------------
# Kernels. Contract of each (checked by critical_nodes): blocked C-contiguous bool (H, W); path
# C-contiguous int64 (N, 2), N >= 2, every cell inside blocked; keep int64 (N,); state int64 (4,);
# with use_cost, cost float64 (H, W) >= 1 and prefix float64 (N,) the weighted length of the path
# up to each node (prefix[0] = 0). A kernel runs until it is done (returns True) or has spent
# ``budget`` work units or finished ``max_anchors`` anchors (returns False, state saved).
# ----------------------------------------------------------------------------------------------
@njit(cache=True, nogil=True)
def _shortcut_ok(blocked, path, use_cost, cost, prefix, a, j, work, blocker):
    """Whether the segment path[a] -> path[j] may replace the path part a..j: free, and with a
    cost grid its weighted length not above that part's. work[0] += the cells examined.

    ``blocker`` int64 (2,): the blocked cell a failed walk of this pass stopped at (row -1:
    none yet).  A segment that meets its closed square (:func:`~.visibility.meets_square`,
    exact) is not free either, so it fails without a walk: the next nodes scanned from an
    anchor are neighbours, whose segments mostly run into the same obstacle.  With a cost
    grid the walk also sums the weighted length and stops once it is over the limit
    (:func:`~.visibility.free_within`)."""
    r0, c0, r1, c1 = path[a, 0], path[a, 1], path[j, 0], path[j, 1]
    if blocker[0] >= 0 and meets_square(r0, c0, r1, c1, blocker[0], blocker[1]):
        work[0] += 1
        return False
    if use_cost:  # free and not weighted-longer, in one walk (work: at most its cells)
        ref = prefix[j] - prefix[a]
        res, br, bc = free_within(blocked, cost, r0, c0, r1, c1,
                                  ref + COST_RTOL * max(1.0, ref))
        work[0] += abs(r1 - r0) + abs(c1 - c0) + 1
    else:
        res, br, bc = walk_to_block(blocked, r0, c0, r1, c1)
        work[0] += abs(res) + 1
    if res < 0:
        blocker[0], blocker[1] = br, bc
    return res > 0


@njit(cache=True, nogil=True)
def _same_step_end(path, a):
    """Last index e >= a + 1 with path[k] - path[a] == (k - a) * (path[a + 1] - path[a]) for
    every k in a..e: the nodes on one ray from path[a] at growing distance."""
    n = path.shape[0]
    sr = path[a + 1, 0] - path[a, 0]
    sc = path[a + 1, 1] - path[a, 1]
    e = a + 1
    while e + 1 < n and path[e + 1, 0] - path[e, 0] == sr and path[e + 1, 1] - path[e, 1] == sc:
        e += 1
    return e


#: A step's "the call's work budget is spent" (the kernel saves its state and returns).
_PAUSED = -2


@njit(cache=True, nogil=True)
def _paper_step(blocked, path, use_cost, cost, prefix, anchor, j, work, budget, blocker):
    """The paper's Steps 1-3 from ``anchor`` (see _paper_indices): the first node from ``j``
    on whose shortcut fails, or -1 when the goal passes (Step 4); returns (that node, j), or
    (_PAUSED, j) once ``work`` reaches ``budget``.

    Invariant: every node after the anchor and before ``j`` passes the shortcut test. On a
    run of nodes along one ray from the anchor the test is monotone (a segment's supercover
    contains that of any part of it; along a straight run the shortcut and the path part have the
    same weighted length), so that run is searched by doubling and bisection; the rest one node
    at a time, as the paper walks.
    """
    n = path.shape[0]
    ray_end = _same_step_end(path, anchor)
    if j <= ray_end:
        step = 1
        while j <= ray_end:
            k = min(j + step - 1, ray_end)
            if _shortcut_ok(blocked, path, use_cost, cost, prefix, anchor, k, work, blocker):
                j = k + 1
                step *= 2
                continue
            hi = k  # fails; the first failure lies in j..k
            while j < hi:
                mid = (j + hi) // 2
                if _shortcut_ok(blocked, path, use_cost, cost, prefix, anchor, mid, work, blocker):
                    j = mid + 1
                else:
                    hi = mid
            return hi, j
    while j < n:
        if not _shortcut_ok(blocked, path, use_cost, cost, prefix, anchor, j, work, blocker):
            return j, j
        j += 1
        if work[0] >= budget:
            return _PAUSED, j
    return -1, j


@njit(cache=True, nogil=True)
def _farthest_step(blocked, path, use_cost, cost, prefix, max_step, radii, cone_lo, cone_hi,
                   anchor, j, work, budget, blocker):
    """The largest index from ``j`` down whose shortcut from ``anchor`` passes (all are
    tested, from the far end: visibility is not monotone along a path), or -1; returns (that
    index, j), or (_PAUSED, j) once ``work`` reaches ``budget``.  Invariant: every node after
    ``j`` fails the test from the anchor.

    Nodes beyond the anchor's shadow bound (:func:`_closed_radius` for the radii in turn) are
    skipped without a walk; ``max_step`` (the largest Chebyshev step of the path, >= 1) lets the
    scan jump over the nodes that cannot be back inside the bound yet. A radius is tried only
    when the nodes still to scan, at the average walk cost from this anchor so far, would cost
    more than its box, so the cut-off costs little on open maps and saves most of the scan in
    mazes.
    """
    r0, c0 = path[anchor, 0], path[anchor, 1]
    bound = -1
    q = 0  # next radius to try
    start = work[0]
    walks = 0
    while j > anchor:
        if bound < 0 and q < radii.shape[0] and walks >= 4:
            side = 2 * radii[q] + 1
            # try it when the scan still ahead is likely to cost more than the box
            if (j - anchor) * (work[0] - start) >= walks * side * side:
                if _closed_radius(blocked, r0, c0, radii[q], cone_lo, cone_hi, work):
                    bound = radii[q]
                q += 1
        if bound >= 0:
            d = max(abs(path[j, 0] - r0), abs(path[j, 1] - c0))
            if d > bound:
                j -= (d - bound + max_step - 1) // max_step
                work[0] += 1
                continue
        walks += 1
        if _shortcut_ok(blocked, path, use_cost, cost, prefix, anchor, j, work, blocker):
            return j, j
        j -= 1
        if work[0] >= budget:
            return _PAUSED, j
    return -1, j


@njit(cache=True, nogil=True)
def _anchor_kernel(farthest, literal, blocked, path, use_cost, cost, prefix, max_step, radii,
                   cone_lo, cone_hi, keep, state, budget, max_anchors):
    """One pass from anchor to anchor, resumable: the next node kept after an anchor is the
    turning point of :func:`_paper_step` (``farthest`` False; with ``literal`` the node after it
    too) or :func:`_farthest_step`'s node (True; ``max_step`` .. ``cone_hi`` are read only
    then), which becomes the next anchor. state = [anchor, next j, kept, 0]; ``j`` starts at
    the anchor's next node for the paper's walk, at the goal for the farthest scan."""
    n = path.shape[0]
    anchor, j, nk = state[0], state[1], state[2]
    work = np.zeros(1, dtype=np.int64)
    blocker = np.full(2, -1, dtype=np.int64)  # see _shortcut_ok
    anchors = 0
    while anchor < n - 1:
        if work[0] >= budget or anchors >= max_anchors:
            state[0], state[1], state[2] = anchor, j, nk
            return False
        if farthest:
            nxt, j = _farthest_step(blocked, path, use_cost, cost, prefix, max_step, radii,
                                    cone_lo, cone_hi, anchor, j, work, budget, blocker)
        else:
            nxt, j = _paper_step(blocked, path, use_cost, cost, prefix, anchor, j, work, budget,
                                 blocker)
        if nxt == _PAUSED:
            state[0], state[1], state[2] = anchor, j, nk
            return False
        if farthest:
            if nxt < 0:  # no later node passes: the raw step is not free (illegal input)
                nxt = anchor + 1
        else:
            if nxt < 0:  # the goal passes from the anchor (Step 4)
                break
            found = nxt
            nxt = found - 1  # the previous node
            if nxt == anchor:  # raw step itself not free (illegal input): keep it as it is
                nxt = found
            if literal and nxt != found and found != n - 1:
                keep[nk] = nxt
                nk += 1
                nxt = found
        keep[nk] = nxt
        nk += 1
        anchor = nxt
        j = n - 1 if farthest else anchor + 1
        anchors += 1
    if keep[nk - 1] != n - 1:  # the paper's walk stopped before the goal (Step 4)
        keep[nk] = n - 1
        nk += 1
    state[0], state[1], state[2] = anchor, j, nk
    return True


@njit(cache=True, nogil=True)
def _polyline_prefix(cost, path, out):
    """out[k] = weighted length of path[0..k] (segment by segment); contract as the kernels."""
    out[0] = 0.0
    for k in range(1, path.shape[0]):
        out[k] = out[k - 1] + _weighted_length_kernel(cost, path[k - 1, 0], path[k - 1, 1],
                                                      path[k, 0], path[k, 1])


# ----------------------------------------------------------------------------------------------
# Drivers: validated inputs in, polls between bounded kernel calls
# ----------------------------------------------------------------------------------------------
_NO_COST = np.ones((1, 1))


def _prefix(cost: np.ndarray | None, path: np.ndarray) -> np.ndarray:
    """Weighted length of ``path`` up to each node (cells), or a dummy without a cost grid."""
    if cost is None:
        return np.zeros(1)
    out = np.empty(len(path))
    _polyline_prefix(cost, path, out)
    return out


def _run(kernel, args: tuple, n: int, first_j: int, budget: Budget) -> list[int]:
    """Drive a resumable kernel: poll ``budget`` before each call; calls are bounded by
    WORK_BUDGET and by an anchor count that doubles from 1 (so a short pass still polls a few
    times, a long one about once per budget). Returns the kept indices."""
    keep = np.zeros(n + 1, dtype=np.int64)
    state = np.array([0, first_j, 1, 0], dtype=np.int64)  # anchor 0, keep[0] = 0
    max_anchors = 1
    while True:
        budget.check(STAGE)
        if kernel(*args, keep, state, WORK_BUDGET, max_anchors):
            return keep[:state[2]].tolist()
        max_anchors = min(2 * max_anchors, 1 << 30)


def _paper_indices(blocked: np.ndarray, path: np.ndarray, literal: bool,
                   budget: Budget = UNLIMITED, cost: np.ndarray | None = None) -> list[int]:
    """Indices of critical nodes by the paper's Steps 1-4.

    Step 1 walks from the anchor to the following nodes while anchor->node is free. Step 2/3 say
    "mark the previous node critical" and then "mark the current node critical, treat it as the new
    start node". We read the turning point as the PREVIOUS node: it becomes critical and the new
    anchor (the segment anchor->previous is free, anchor->current is not). Also marking the
    current node (``literal=True``) would retain a redundant node per turn and force the raw step
    previous->current into the path, so the result can be longer than necessary; that reading is
    kept only as ``paper_literal``. With ``cost``, "free" also requires the segment's weighted
    length not above that of the path part it replaces.
    """
    args = (False, literal, blocked, path, cost is not None, _NO_COST if cost is None else cost,
            _prefix(cost, path), 1, SHADOW_RADII, _CONE_LO, _CONE_HI)
    return _run(_anchor_kernel, args, len(path), 1, budget)


def _farthest_indices(blocked: np.ndarray, path: np.ndarray, budget: Budget = UNLIMITED,
                      cost: np.ndarray | None = None) -> list[int]:
    """From each anchor, jump to the farthest later node visible from it (all are tested)."""
    path = np.ascontiguousarray(path)
    steps = np.abs(np.diff(path, axis=0)).max(initial=1)
    args = (True, False, blocked, path, cost is not None, _NO_COST if cost is None else cost,
            _prefix(cost, path), max(int(steps), 1), SHADOW_RADII, _CONE_LO, _CONE_HI)
    return _run(_anchor_kernel, args, len(path), len(path) - 1, budget)


def _fixed_point(blocked: np.ndarray, path: np.ndarray, budget: Budget = UNLIMITED,
                 cost: np.ndarray | None = None) -> np.ndarray:
    """Alternate forward and backward ``farthest`` passes until no node is dropped."""
    cur = path[_farthest_indices(blocked, path, budget, cost)]
    while True:
        back = np.ascontiguousarray(cur[::-1])
        back = back[_farthest_indices(blocked, back, budget, cost)][::-1]
        back = np.ascontiguousarray(back)
        fwd = back[_farthest_indices(blocked, back, budget, cost)]
        if len(fwd) >= len(cur):
            return cur if path_length(cur) <= path_length(fwd) else fwd
        cur = fwd


def critical_nodes(blocked: np.ndarray, path: np.ndarray, method: str = "paper",
                   budget: Budget = UNLIMITED, cost: np.ndarray | None = None) -> np.ndarray:
    """Critical nodes of a cell path (paper Sec. III.B and better variants).

    ``blocked``: bool (H, W). ``path``: int (N, 2) ``(row, col)`` cells inside the grid, start
    first (consecutive cells are normally 8-neighbours; other steps are kept as they are when
    they are not free). Returns an int array (K, 2) starting with the start and ending with the
    goal. For ``paper``, ``paper_literal``, ``farthest`` and ``fixed_point`` the rows are a
    subsequence of ``path``; ``theta`` may return free cells off the raw path. See the module
    docstring for the methods.

    ``cost``: optional float (H, W) per-cell cost multipliers m >= 1 (a costmap; None = plain
    lengths). A shortcut is then taken only where its weighted length
    (:func:`.visibility.weighted_length`) is not above the weighted length of the path part it
    replaces (for raw steps, the search's edge cost step_length * (m[u] + m[v]) / 2), so the
    result is never weighted-longer than the input.

    ``budget``: the plan's :class:`~.budget.Budget`, polled between bounded units of work (at
    most ``WORK_BUDGET`` cells examined, a few hundred microseconds); once it is spent the pass
    stops by raising :class:`~.budget.PlanInterrupted` (stage :data:`STAGE`). Memory is linear
    in the path length.

    Raises ValueError for an unknown method, a path that is not (N, 2) integer cells, a cell
    outside the grid, or a cost grid of another shape or with values below 1.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; expected one of {METHODS}")
    arr = np.asarray(path)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"path must have shape (N, 2), got {arr.shape}")
    path = as_cells(arr, "path")
    if len(path) <= 2:
        return path.copy()
    blocked = as_blocked(blocked)
    if not cells_inside(blocked.shape, path).all():
        raise ValueError(f"path leaves the grid {blocked.shape}")
    if cost is not None:
        cost = as_cost(cost, blocked.shape)
    if method == "paper":
        return path[_paper_indices(blocked, path, False, budget, cost)]
    if method == "paper_literal":
        return path[_paper_indices(blocked, path, True, budget, cost)]
    if method == "farthest":
        return path[_farthest_indices(blocked, path, budget, cost)]
    if method == "fixed_point":
        return _fixed_point(blocked, path, budget, cost)
    return theta_pull(blocked, path[_farthest_indices(blocked, path, budget, cost)],
                      budget=budget, cost=cost, stage=STAGE)


def warm_up(methods: tuple[str, ...] = METHODS) -> None:
    """Compile (or load from numba's cache) every kernel of this stage on a tiny input, with and
    without a cost grid, so that no plan pays for it. Takes ~0.1-0.3 s with a warm cache.
    ``methods``: one pipeline's subset (:mod:`~biastar_ms_ros.planning.warmup`); the any-angle
    moves of ``theta`` are warmed with it."""
    blocked = np.zeros((4, 4), dtype=bool)
    blocked[1, 2] = True
    path = np.array([[0, 0], [0, 1], [1, 1], [2, 2], [2, 3]], dtype=np.int64)
    # A plan's cost grid is its map's preparation's: the search grid's coded multipliers
    # (``SearchGrid.cost``: a read-only strided (H, W) view of its padded codes and a
    # read-only table; numba compiles read-only arrays apart); a caller's own float grid is
    # usually writable.
    codes = np.zeros((6, 6), dtype=np.uint8)[1:-1, 1:-1]
    table = np.ones(TABLE_SIZE)
    codes.setflags(write=False)
    table.setflags(write=False)
    for cost in (None, np.ones((4, 4)), checked_cost(Coded(codes, table))):
        for method in methods:
            critical_nodes(blocked, path, method, cost=cost)
    if "theta" in methods:
        string_pulling_warm_up()  # theta's moves with every cost layout
    count_turns(path)  # the planner's turn metrics
