"""Critical node retention (paper Sec. III.B): which nodes of a raw cell path to keep.

All coordinates here are in CELLS of one grid: a cell is ``(row, col)`` (ints), its square covers
``[row, row+1] x [col, col+1]`` and its centre is ``(row + 0.5, col + 0.5)``. A cell path is an int
array ``(N, 2)`` of ``(row, col)``; lengths are in cells (``grid.cell_path_length``). ``blocked`` is
a bool ``(H, W)`` array, True = not traversable (see ``grid.inflate``). Line of sight is the exact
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
``theta``         Any-angle string pulling (:func:`.string_pulling.theta_pull`): ``farthest`` first, then nodes may
                  move OFF the raw path (to other free cell centres) while every segment stays
                  line-of-sight free: dropping nodes whose neighbours see each other, corner cutting
                  (replace a node B by two points on its neighbouring segments), sliding a node to
                  a neighbouring cell, and flipping a node to the other side of a small obstacle,
                  until no move shortens the path. Output nodes are free cells, not necessarily on
                  the raw path.

Every segment of every method's output is line-of-sight free on ``blocked`` provided each raw step
of the input path is (true for any legal 8-connected path on the same grid). If some raw step is not
free (illegal input), the methods keep that raw step rather than invent a new one.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .grid import cell_path_length
from .interrupt import Interrupted, StopFn, check_stop
from .string_pulling import theta_pull
from .visibility import Cell, line_of_sight, visible_from

__all__ = ["METHODS", "CriticalStats", "Interrupted", "StopFn", "count_turns", "critical_nodes",
           "critical_stats", "theta_pull"]

METHODS = ("paper", "paper_literal", "farthest", "fixed_point", "theta")

# The paper pass tests this many targets per anchor one by one before switching to windows of
# visible_from: a window's numpy set-up costs more than the early-exit walks on real paths.
# 8 -> 128 took benchmarks/bench_critical_nodes.py's 'paper' column from 3.0-3.4 to 0.5-0.7 ms
# on the ~100-cell paths, 8.7-12.0 to 5.7-5.8 ms on Berlin (282-356 cells), 15-18 to 3.3 ms on
# random512 (~520 cells) and 14.3 to 5 ms on the 1001-cell maze paths; the mean over 30
# tb3_sandbox plans (0.2 m radius) went from 1.6 to 0.34 ms.
_FIRST_WALKS = 128
# Box radii (cells) of the extra shadow filters in the exact farthest-visible search.
_SHADOW_RADII = (3, 8, 20, 48)


def count_turns(path: np.ndarray, tol: float = 1e-9) -> int:
    """Number of direction changes along a polyline (N, 2) (cells or metres).

    Repeated points are ignored; a turn is any interior vertex where the direction of travel
    changes (including a reversal). ``tol`` is the tolerance on the normalised cross product.
    """
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    d = np.diff(p, axis=0)
    n = np.hypot(d[:, 0], d[:, 1])
    d = d[n > tol] / n[n > tol, None]
    if len(d) < 2:
        return 0
    cross = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
    dot = (d[:-1] * d[1:]).sum(axis=1)
    return int(np.count_nonzero((np.abs(cross) > tol) | (dot < 0)))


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
    return CriticalStats(method, len(raw), len(critical), cell_path_length(raw), cell_path_length(critical),
                         count_turns(raw), count_turns(critical))


# ----------------------------------------------------------------------------------------------
# Critical node retention
# ----------------------------------------------------------------------------------------------
def _first_blocked(blocked: np.ndarray, anchor: Cell, targets: np.ndarray) -> int:
    """Index of the first target NOT visible from ``anchor`` (len(targets) if all are visible).

    The first ``_FIRST_WALKS`` targets are tested one by one with the early-exit test of
    :func:`line_of_sight` (a pure Python walk up to ``_PY_WALK_MAX`` cells), then growing
    windows (16, 32, ...) with :func:`visible_from`, so the cost stays proportional to the
    part of the path actually walked.
    """
    n = len(targets)
    a = (int(anchor[0]), int(anchor[1]))
    start = 0
    while start < min(n, _FIRST_WALKS):
        if not line_of_sight(blocked, a, (int(targets[start][0]), int(targets[start][1]))):
            return start
        start += 1
    win = 16
    while start < n:
        vis = visible_from(blocked, a, targets[start:start + win])
        bad = np.nonzero(~vis)[0]
        if bad.size:
            return start + int(bad[0])
        start += win
        win *= 2
    return n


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


_CONE_RADIUS = 48  # >= max(_SHADOW_RADII)
_CONE_LO, _CONE_HI = _cone_table(_CONE_RADIUS)


def _shadows(blocked: np.ndarray, anchor: Cell, radius: int) -> tuple[np.ndarray, np.ndarray]:
    """Angular shadows cast on the centre of ``anchor`` by the blocked cells within ``radius``.

    Uses the cones of :func:`_cone_table` (``radius <= _CONE_RADIUS``). Returns ``(lo, hi)``: cone
    starts sorted ascending and the RUNNING MAXIMUM of the cone ends in that order, so ``theta``
    is in the union iff ``theta <= hi[i]`` for the last ``i`` with ``lo[i] <= theta``. A target
    at Chebyshev distance > ``radius`` whose direction is in a shadow is not visible: the segment
    meets that closed square (at L-inf distance <= radius + 1/2 from the anchor centre) before it
    reaches the target centre.
    """
    r0, c0 = int(anchor[0]), int(anchor[1])
    r_lo, c_lo = max(r0 - radius, 0), max(c0 - radius, 0)
    br, bc = np.nonzero(blocked[r_lo:r0 + radius + 1, c_lo:c0 + radius + 1])
    br += r_lo - r0 + _CONE_RADIUS
    bc += c_lo - c0 + _CONE_RADIUS
    los, his = _CONE_LO[br, bc], _CONE_HI[br, bc]
    behind = (br == _CONE_RADIUS) & (bc < _CONE_RADIUS)
    if behind.any():  # the mirrored half of cones across the +-pi cut
        los = np.concatenate([los, np.full(int(behind.sum()), -math.pi)])
        his = np.concatenate([his, -_CONE_LO[br[behind], bc[behind]]])
    order = np.argsort(los)
    return los[order], np.maximum.accumulate(his[order])


# Angle tolerances (radians) of the shadow filters. Two distinct directions from a cell centre to
# cell centres / cell corners on grids up to ~10^4 cells across differ by more than ~1e-8 rad, so
# shrinking cones by _SHADOW_EPS never hides a visible target, and gaps narrower than _COVER_TOL
# in a union of cones are float noise of touching cones, not real openings.
_SHADOW_EPS = 1e-9
_COVER_TOL = 1e-12


def _in_shadow(los: np.ndarray, his: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """bool: ``theta`` (radians) inside the union of the cones, each shrunk by _SHADOW_EPS."""
    if los.size == 0:
        return np.zeros(theta.shape, dtype=bool)
    i = np.searchsorted(los, theta - _SHADOW_EPS, side="right") - 1
    return (i >= 0) & (theta <= his[np.maximum(i, 0)] - _SHADOW_EPS)


def _all_shadowed(los: np.ndarray, his: np.ndarray) -> bool:
    """True if the cones cover every direction (then nothing outside their box is visible)."""
    if los.size == 0:
        return False
    return bool(los[0] <= -math.pi + _COVER_TOL and his[-1] >= math.pi - _COVER_TOL
                and np.all(los[1:] <= his[:-1] + _COVER_TOL))


class _PathBuckets:
    """Spatial index of a cell path: which path indices lie within a box (squares of ``size``)."""

    def __init__(self, path: np.ndarray, size: int = 16) -> None:
        self.path = path
        self.size = size
        self.ncols = int(path[:, 1].max()) // size + 1 if len(path) else 1
        key = (path[:, 0] // size) * self.ncols + path[:, 1] // size
        self.order = np.argsort(key, kind="stable")  # path indices grouped by square, ascending
        self.keys = key[self.order]

    def near(self, r0: int, c0: int, radius: int, after: int) -> np.ndarray:
        """Ascending indices j > ``after`` with Chebyshev distance <= ``radius`` from (r0, c0)."""
        s = self.size
        rows = np.arange(max(r0 - radius, 0) // s, (r0 + radius) // s + 1)
        cols = np.arange(max(c0 - radius, 0) // s, min((c0 + radius) // s, self.ncols - 1) + 1)
        want = (rows[:, None] * self.ncols + cols[None, :]).ravel()
        lo = np.searchsorted(self.keys, want, side="left")
        hi = np.searchsorted(self.keys, want, side="right")
        idx = np.concatenate([self.order[a:b] for a, b in zip(lo.tolist(), hi.tolist()) if b > a]
                             or [np.zeros(0, dtype=np.int64)])
        idx = idx[idx > after]
        p = self.path[idx]
        ok = np.maximum(np.abs(p[:, 0] - r0), np.abs(p[:, 1] - c0)) <= radius
        return np.sort(idx[ok])


def _farthest_visible(blocked: np.ndarray, path: np.ndarray, i: int, buckets: _PathBuckets) -> int:
    """Largest index j > i of a path node visible from node i, or -1 if none is.

    Exact: every later node is considered (visibility is not monotone along a path). Cheap
    angular filters first drop nodes that are certainly hidden: for growing boxes around the anchor
    (radius 3, 8, 20, 48 cells) the shadows of the blocked cells in the box rule out farther nodes
    in their directions, and once the shadows cover the full circle nothing outside the box can be
    visible, so only the path nodes inside it (from ``buckets``) remain. The rest are tested exactly
    (early-exit walks from the far end when few, else :func:`visible_from` in batches of 32, 64, ...
    from the far end, stopping at the first batch with a visible node).
    """
    anchor = (int(path[i, 0]), int(path[i, 1]))
    r0, c0 = anchor
    shadows = []
    cand = None
    for radius in _SHADOW_RADII:
        los, his = _shadows(blocked, anchor, radius)
        if _all_shadowed(los, his):
            cand = buckets.near(r0, c0, radius, i)
            break
        shadows.append((radius, los, his))
        if len(path) - i - 1 <= 32:
            break
    if cand is None:
        cand = np.arange(i + 1, len(path))
    if len(cand) > 12 and shadows:
        dr = path[cand, 0] - r0
        dc = path[cand, 1] - c0
        cheb = np.maximum(np.abs(dr), np.abs(dc))
        theta = np.arctan2(dr, dc)
        hidden = np.zeros(len(cand), dtype=bool)
        for radius, los, his in shadows:
            hidden |= (cheb > radius) & _in_shadow(los, his, theta)
        cand = cand[~hidden]
    if len(cand) <= 12:  # few left: one early-exit test each beats the vectorised call overhead
        for j in cand[::-1].tolist():
            if line_of_sight(blocked, anchor, (int(path[j, 0]), int(path[j, 1]))):
                return j
        return -1
    end, size = len(cand), 32
    while end > 0:
        batch = cand[max(0, end - size):end]
        vis = visible_from(blocked, anchor, path[batch])
        hits = np.nonzero(vis)[0]
        if hits.size:
            return int(batch[hits[-1]])
        end -= size
        size *= 2
    return -1


def _paper_indices(blocked: np.ndarray, path: np.ndarray, literal: bool,
                   should_stop: StopFn = None) -> list[int]:
    """Indices of critical nodes by the paper's Steps 1-4.

    Step 1 walks from the anchor to the following nodes while anchor->node is free. Step 2/3 say
    "mark the previous node critical" and then "mark the current node critical, treat it as the new
    start node". We read the turning point as the PREVIOUS node: it becomes critical and the new
    anchor (the segment anchor->previous is free, anchor->current is not). Also marking the
    current node (``literal=True``) would retain a redundant node per turn and force the raw step
    previous->current into the path, so the result can be longer than necessary; that reading is
    kept only as ``paper_literal``.
    """
    n = len(path)
    keep = [0]
    anchor = 0
    while anchor < n - 1:
        check_stop(should_stop)
        j = anchor + 1 + _first_blocked(blocked, tuple(path[anchor]), path[anchor + 1:])
        if j >= n:  # goal visible from the anchor (Step 4)
            break
        prev = j - 1
        if prev == anchor:  # raw step itself not free (illegal input): keep it as it is
            prev = j
        keep.append(prev)
        if literal and prev != j and j != n - 1:
            keep.append(j)
            prev = j
        anchor = prev
    if keep[-1] != n - 1:
        keep.append(n - 1)
    return keep


def _farthest_indices(blocked: np.ndarray, path: np.ndarray,
                      should_stop: StopFn = None) -> list[int]:
    """From each anchor, jump to the farthest later node visible from it (all are tested)."""
    n = len(path)
    buckets = _PathBuckets(path)
    keep = [0]
    anchor = 0
    while anchor < n - 1:
        check_stop(should_stop)
        far = _farthest_visible(blocked, path, anchor, buckets)
        j = max(far, anchor + 1)  # far == -1: raw step not free (illegal input), keep it
        keep.append(j)
        anchor = j
    return keep


def _fixed_point(blocked: np.ndarray, path: np.ndarray, should_stop: StopFn = None) -> np.ndarray:
    """Alternate forward and backward ``farthest`` passes until no node is dropped."""
    cur = path[_farthest_indices(blocked, path, should_stop)]
    while True:
        back = cur[::-1]
        back = back[_farthest_indices(blocked, back, should_stop)][::-1]
        fwd = back[_farthest_indices(blocked, back, should_stop)]
        if len(fwd) >= len(cur):
            return cur if cell_path_length(cur) <= cell_path_length(fwd) else fwd
        cur = fwd


def critical_nodes(blocked: np.ndarray, path: np.ndarray, method: str = "paper",
                   should_stop: StopFn = None) -> np.ndarray:
    """Critical nodes of a cell path (paper Sec. III.B and better variants).

    ``blocked``: bool (H, W). ``path``: int (N, 2) ``(row, col)`` cells, start first. Returns an int
    array (K, 2) starting with the start and ending with the goal. For ``paper``,
    ``paper_literal``, ``farthest`` and ``fixed_point`` the rows are a subsequence of ``path``;
    ``theta`` may return free cells off the raw path. See the module docstring for the methods.
    ``should_stop``: optional callable polled once per anchor / string-pulling move; when it
    returns True the pass stops by raising :class:`Interrupted` (the planner's cancellation
    and time limit: a long maze path takes ~1 s with ``farthest`` / ``theta``).
    Raises ValueError for an unknown method or a path that is not (N, 2).
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; expected one of {METHODS}")
    path = np.asarray(path)
    if path.ndim != 2 or path.shape[1] != 2:
        raise ValueError(f"path must have shape (N, 2), got {path.shape}")
    path = path.astype(np.int64)
    if len(path) <= 2:
        return path.copy()
    blocked = np.asarray(blocked, dtype=bool)
    if method == "paper":
        return path[_paper_indices(blocked, path, literal=False, should_stop=should_stop)]
    if method == "paper_literal":
        return path[_paper_indices(blocked, path, literal=True, should_stop=should_stop)]
    if method == "farthest":
        return path[_farthest_indices(blocked, path, should_stop)]
    if method == "fixed_point":
        return _fixed_point(blocked, path, should_stop)
    return theta_pull(blocked, path[_farthest_indices(blocked, path, should_stop)],
                      should_stop=should_stop)
