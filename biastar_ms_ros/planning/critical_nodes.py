"""Critical node retention (paper Sec. III.B) and an exact grid line-of-sight test.

All coordinates here are in CELLS of one grid: a cell is ``(row, col)`` (ints), its square covers
``[row, row+1] x [col, col+1]`` and its centre is ``(row + 0.5, col + 0.5)``. A cell path is an int
array ``(N, 2)`` of ``(row, col)``. Lengths returned by :func:`path_length` are in the units of the
input (cells here; metres if you pass metres). ``blocked`` is a bool ``(H, W)`` array, True = not
traversable (see ``grid.inflate``). No ROS imports.

Line of sight
-------------
:func:`line_of_sight` tests the straight segment between two CELL CENTRES. It is free only if every
cell whose CLOSED square the segment meets is free: cells it passes through, cells it touches at a
corner (where the segment goes exactly through a grid vertex, all 4 cells around that vertex count)
and cells beside an edge it runs along (impossible between two cell centres, which sit at
half-integer coordinates, but the maths below would include both). This is the "supercover" of the
segment and is exactly consistent with the 8-connected no-corner-cutting movement rule: a straight
step touches its 2 cells, a diagonal step from (r, c) to (r+1, c+1) passes through the vertex
(r+1, c+1) and therefore needs (r, c+1) and (r+1, c) free as well. All crossing parameters are
handled in exact integer arithmetic (no floating point tolerance).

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
``theta``         Any-angle string pulling (:func:`theta_pull`): ``farthest`` first, then nodes may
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
from typing import Callable

import numpy as np

from .grid import cell_path_length

Cell = tuple[int, int]

METHODS = ("paper", "paper_literal", "farthest", "fixed_point", "theta")

#: ``should_stop`` callback of the passes: returns True to abandon the pass (cancellation or
#: time limit); checked once per anchor / per string-pulling move, i.e. every few microseconds
#: to a few milliseconds of work.
StopFn = Callable[[], bool] | None


class Interrupted(Exception):
    """Raised by :func:`critical_nodes` / :func:`theta_pull` when ``should_stop()`` is True."""


def _check(should_stop: StopFn) -> None:
    if should_stop is not None and should_stop():
        raise Interrupted("critical node retention interrupted")

# Segments whose Chebyshev length is at most this use the pure Python walk (early exit, no numpy
# call overhead); longer ones use the vectorised version, whose fixed cost (~20 numpy calls) equals
# a walk of roughly 100-150 cells (measured with benchmarks/bench_critical_nodes.py).
_PY_WALK_MAX = 96
# The paper pass tests this many targets per anchor one by one before switching to windows of
# visible_from: a window's numpy set-up costs more than the early-exit walks on real paths.
# 8 -> 128 took benchmarks/bench_critical_nodes.py's 'paper' column from 3.0-3.4 to 0.5-0.7 ms
# on the ~100-cell paths, 8.7-12.0 to 5.7-5.8 ms on Berlin (282-356 cells), 15-18 to 3.3 ms on
# random512 (~520 cells) and 14.3 to 5 ms on the 1001-cell maze paths; the mean over 30
# tb3_sandbox plans (0.2 m radius) went from 1.6 to 0.34 ms.
_FIRST_WALKS = 128
# Box radii (cells) of the extra shadow filters in the exact farthest-visible search.
_SHADOW_RADII = (3, 8, 20, 48)


# ----------------------------------------------------------------------------------------------
# Line of sight
# ----------------------------------------------------------------------------------------------
def _inside(shape: tuple[int, int], r: int, c: int) -> bool:
    return 0 <= r < shape[0] and 0 <= c < shape[1]


def _los_walk(blocked: np.ndarray, r0: int, c0: int, r1: int, c1: int) -> bool:
    """Exact supercover walk in pure Python (early exit). Endpoints must be inside the grid.

    Crossing parameters are compared as integers: along the segment from centre a to centre b,
    the k-th row line is crossed at t = (2k-1) / (2|dr|) and the m-th column line at
    t = (2m-1) / (2|dc|); multiplying by 2|dr||dc| gives the keys (2k-1)|dc| and (2m-1)|dr|.
    Equal keys mean the segment goes through a grid vertex (all 4 cells around it count).
    """
    if blocked[r0, c0]:
        return False
    dr, dc = r1 - r0, c1 - c0
    sr = 1 if dr > 0 else -1
    sc = 1 if dc > 0 else -1
    nr, nc = abs(dr), abs(dc)
    key_r, key_c = nc, nr  # keys of the first row / column crossing
    step_r, step_c = 2 * nc, 2 * nr
    r, c = r0, c0
    while nr or nc:
        if nr and (not nc or key_r < key_c):
            r += sr
            key_r += step_r
            nr -= 1
        elif nc and (not nr or key_c < key_r):
            c += sc
            key_c += step_c
            nc -= 1
        else:  # through a grid vertex: both side cells are touched
            if blocked[r + sr, c] or blocked[r, c + sc]:
                return False
            r += sr
            c += sc
            key_r += step_r
            key_c += step_c
            nr -= 1
            nc -= 1
        if blocked[r, c]:
            return False
    return True


def _crossing_cells(r0: int, c0: int, dr: np.ndarray, dc: np.ndarray, k: np.ndarray):
    """Cells touched where segments from centre (r0, c0) cross their k-th ROW grid line.

    ``dr``, ``dc`` (A, 1) int offsets to the target cells, ``k`` (K,) or (A, K) crossing indices
    (1 based, <= |dr|; callers clamp or mask the rest). The crossing point lies between rows rb
    and ra; its column coordinate is x = Nx / (2|dr|) with Nx = (2 c0 + 1)|dr| + dc (2k - 1).
    If x is an integer the point is a grid vertex and columns x-1 and x are both touched.
    Returns (rb, ra, col, exact). For column crossings call with rows and columns swapped.
    """
    adr = np.abs(dr)
    sr = np.where(dr >= 0, 1, -1)  # dr == 0: keeps masked garbage indices in range
    den = np.maximum(2 * adr, 1)
    num = (2 * c0 + 1) * adr + dc * (2 * k - 1)
    col = num // den
    exact = (num % den) == 0
    rb = r0 + sr * (k - 1)
    ra = rb + sr
    return rb, ra, col, exact


def _los_numpy(blocked: np.ndarray, r0: int, c0: int, r1: int, c1: int) -> bool:
    """Vectorised exact test for one segment (all crossing cells at once), Python int inputs.

    Row line k (k = 1..|dr|) is crossed between rows r0 + sr (k-1) and r0 + sr k at column
    coordinate x = ((2 c0 + 1)|dr| + dc (2k - 1)) / (2|dr|); an integer x is a grid vertex, whose
    4 cells are checked here (a vertex is also a column crossing, so the column pass below only
    needs the 2 cells beside each crossing).
    """
    if blocked[r0, c0] or blocked[r1, c1]:
        return False
    dr, dc = r1 - r0, c1 - c0
    if dr:
        adr, sr = abs(dr), (1 if dr > 0 else -1)
        col, rem = np.divmod((2 * c0 + 1) * adr + dc * np.arange(1, 2 * adr, 2), 2 * adr)
        rows = np.arange(r0, r0 + sr * (adr + 1), sr)  # rows r0 .. r1
        if blocked[rows[:-1], col].any() or blocked[rows[1:], col].any():
            return False
        ex = rem == 0
        if ex.any():
            cm = col[ex] - 1
            if blocked[rows[:-1][ex], cm].any() or blocked[rows[1:][ex], cm].any():
                return False
    if dc:
        adc, sc = abs(dc), (1 if dc > 0 else -1)
        row = ((2 * r0 + 1) * adc + dr * np.arange(1, 2 * adc, 2)) // (2 * adc)
        cols = np.arange(c0, c0 + sc * (adc + 1), sc)
        if blocked[row, cols[:-1]].any() or blocked[row, cols[1:]].any():
            return False
    return True


def line_of_sight(blocked: np.ndarray, a: Cell, b: Cell) -> bool:
    """True if the straight segment between the centres of cells ``a`` and ``b`` is free.

    ``a``, ``b``: ``(row, col)`` cells. ``blocked``: bool (H, W), True = not traversable. Free means
    every cell whose closed square the segment meets (passes through, touches at a vertex, or runs
    along an edge of) is free, see the module docstring. Endpoints outside the grid give False;
    ``a == b`` is free iff that cell is free.
    """
    r0, c0 = int(a[0]), int(a[1])
    r1, c1 = int(b[0]), int(b[1])
    shape = blocked.shape
    if not (_inside(shape, r0, c0) and _inside(shape, r1, c1)):
        return False
    if max(abs(r1 - r0), abs(c1 - c0)) <= _PY_WALK_MAX:
        return _los_walk(blocked, r0, c0, r1, c1)
    return _los_numpy(blocked, r0, c0, r1, c1)


def segment_cells(a: Cell, b: Cell) -> np.ndarray:
    """All cells whose closed square the segment between the centres of ``a`` and ``b`` meets.

    Returns an int array (K, 2) of ``(row, col)``, without duplicates, ordered from ``a`` to ``b``
    along the segment (the two side cells of a vertex crossing come right after each other).
    ``K = 1 + |dr| + |dc| + (number of vertex crossings)``. May contain cells outside a grid if
    ``a``/``b`` are outside it. ``line_of_sight(blocked, a, b)`` equals
    ``not blocked[cells[:, 0], cells[:, 1]].any()`` for endpoints inside the grid.
    """
    r0, c0 = int(a[0]), int(a[1])
    dr, dc = int(b[0]) - r0, int(b[1]) - c0
    nr, nc = abs(dr), abs(dc)
    sr = 1 if dr > 0 else -1
    sc = 1 if dc > 0 else -1
    keys = np.concatenate([np.arange(1, 2 * nr, 2) * nc, np.arange(1, 2 * nc, 2) * nr])
    is_row = np.concatenate([np.ones(nr, dtype=np.int64), np.zeros(nc, dtype=np.int64)])
    order = np.lexsort((1 - is_row, keys))  # by key, row crossing first at a vertex
    keys, is_row = keys[order], is_row[order]
    steps = np.stack([is_row * sr, (1 - is_row) * sc], axis=1)
    start = np.array([[r0, c0]], dtype=np.int64)
    cells = np.vstack([start, start + np.cumsum(steps, axis=0)])
    # a row event i and a column event i+1 at the same parameter: the segment meets a grid vertex
    vertex = np.nonzero((keys[:-1] == keys[1:]) & (is_row[:-1] == 1) & (is_row[1:] == 0))[0]
    if vertex.size:
        other_side = cells[vertex] + np.array([0, sc])
        cells = np.insert(cells, vertex + 2, other_side, axis=0)
    return cells.astype(np.int64)


def visible_from(blocked: np.ndarray, anchor: Cell, targets: np.ndarray) -> np.ndarray:
    """Line of sight from one cell centre to many: bool (M,) for ``targets`` int (M, 2).

    Same exact test as :func:`line_of_sight`, vectorised over targets. The crossings of all targets
    are examined in growing chunks (2, 4, 8, ... crossings), and a target drops out at the first
    chunk that touches a blocked cell, so blocked segments cost little even when they are long.
    """
    targets = np.asarray(targets, dtype=np.int64).reshape(-1, 2)
    blocked = np.asarray(blocked, dtype=bool)
    out = np.zeros(len(targets), dtype=bool)
    h, w = blocked.shape
    r0, c0 = int(anchor[0]), int(anchor[1])
    if not _inside(blocked.shape, r0, c0) or blocked[r0, c0] or len(targets) == 0:
        return out
    tr, tc = targets[:, 0], targets[:, 1]
    ok = (tr >= 0) & (tr < h) & (tc >= 0) & (tc < w)
    idx = np.nonzero(ok)[0]
    idx = idx[~blocked[tr[idx], tc[idx]]]
    dr = (tr[idx] - r0)[:, None]
    dc = (tc[idx] - c0)[:, None]
    adr, adc = np.abs(dr), np.abs(dc)
    nmax = np.maximum(adr, adc)[:, 0]
    k0, chunk = 1, 2
    has_r, has_c = (adr > 0)[:, 0], (adc > 0)[:, 0]
    while idx.size:
        k = np.arange(k0, k0 + chunk)[None, :]
        # Row crossings k..k+chunk-1, clamped to the last real crossing (repeats are harmless).
        # Targets without row crossings get in-range garbage indices and are masked by has_r.
        rb, ra, col, ex = _crossing_cells(r0, c0, dr, dc, np.minimum(k, adr))
        colm = col - (ex & has_r[:, None])
        t = blocked[rb, col] | blocked[ra, col] | blocked[rb, colm] | blocked[ra, colm]
        hit = t.any(axis=1) & has_r
        # Column crossings; a grid vertex is also a row crossing, so its 4 cells are done above.
        cb, ca, row, _ = _crossing_cells(c0, r0, dc, dr, np.minimum(k, adc))
        t = blocked[row, cb] | blocked[row, ca]
        hit |= t.any(axis=1) & has_c
        done = ~hit & (nmax < k0 + chunk)
        out[idx[done]] = True
        keep = ~hit & ~done
        if not keep.all():
            idx, dr, dc, adr, adc = idx[keep], dr[keep], dc[keep], adr[keep], adc[keep]
            nmax, has_r, has_c = nmax[keep], has_r[keep], has_c[keep]
        k0 += chunk
        chunk *= 2
    return out


# ----------------------------------------------------------------------------------------------
# Metrics
# ----------------------------------------------------------------------------------------------
path_length = cell_path_length  # one polyline length for every stage (grid.py)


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
    return CriticalStats(method, len(raw), len(critical), path_length(raw), path_length(critical),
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
        _check(should_stop)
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
        _check(should_stop)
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
            return cur if path_length(cur) <= path_length(fwd) else fwd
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


# ----------------------------------------------------------------------------------------------
# Any-angle string pulling ("theta")
# ----------------------------------------------------------------------------------------------
def _dist(a: Cell, b: Cell) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


_NEIGHBOURS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))
_GAIN = 1e-9  # a move must shorten the path by more than this (cells) to be taken


def _cell_at(b: Cell, a: Cell, s: float) -> Cell:
    """The cell containing the point at fraction ``s`` of the way from centre b to centre a.

    It is one of the cells the segment b->a passes through, so it is free if that segment is.
    """
    return (int(math.floor(b[0] + 0.5 + s * (a[0] - b[0]))),
            int(math.floor(b[1] + 0.5 + s * (a[1] - b[1]))))


def _cut_corner(blocked: np.ndarray, a: Cell, b: Cell, c: Cell) -> tuple[float, list[Cell]] | None:
    """Replace corner ``b`` by ``p`` on segment b->a and ``q`` on b->c with p->q free.

    ``p`` and ``q`` are the cells at the same fraction s of both segments; s is bisected for the
    largest cut that keeps a->p, p->q and q->c free. Returns ``(new length of a..c, [p, q])`` for
    the best shortening cut found, or None.
    """
    # A tight corner (b touches the obstacle it wraps) cannot be cut: try the smallest cut (about
    # one cell along the shorter segment) first and give up if even that is blocked.
    s0 = 1.0 / max(1, min(max(abs(a[0] - b[0]), abs(a[1] - b[1])),
                          max(abs(c[0] - b[0]), abs(c[1] - b[1]))))
    if not line_of_sight(blocked, _cell_at(b, a, s0), _cell_at(b, c, s0)):
        return None
    base = _dist(a, b) + _dist(b, c)
    best = None
    lo, hi = 0.0, 1.0
    for _ in range(7):
        s = 0.5 * (lo + hi)
        p, q = _cell_at(b, a, s), _cell_at(b, c, s)
        if (p != a and q != c and p != b and q != b and line_of_sight(blocked, p, q)
                and line_of_sight(blocked, a, p) and line_of_sight(blocked, q, c)):
            length = _dist(a, p) + _dist(p, q) + _dist(q, c)
            if length < base - _GAIN and (best is None or length < best[0]):
                best = (length, [p, q])
            lo = s
        else:
            hi = s
    return best


def _slide(blocked: np.ndarray, a: Cell, b: Cell, c: Cell) -> tuple[float, list[Cell]] | None:
    """Move ``b`` to the free neighbouring cell that shortens a->b->c most (both segments free)."""
    base = _dist(a, b) + _dist(b, c)
    return _best_via(blocked, a, c, base, ((b[0] + dr, b[1] + dc) for dr, dc in _NEIGHBOURS))


def _flip(blocked: np.ndarray, a: Cell, b: Cell, c: Cell,
          reach: int = 8) -> tuple[float, list[Cell]] | None:
    """Move ``b`` to the other side of an obstacle that blocks a->c (a change of homotopy).

    Samples a->c twice per cell; for each run of blocked samples, tries free cells 1..``reach``
    cells from the run's middle, perpendicular to a->c on both sides, and returns the shortest
    free a->x->c that beats a->b->c as ``(length, [x])`` (or None). This lets the path switch
    sides of small obstacles, which no continuous pull can do.
    """
    vr, vc = c[0] - a[0], c[1] - a[1]
    n = 2 * max(abs(vr), abs(vc))
    t = np.arange(1, n) / n
    rows = np.floor(a[0] + 0.5 + t * vr).astype(np.int64)
    cols = np.floor(a[1] + 0.5 + t * vc).astype(np.int64)
    hit = blocked[rows, cols]
    if not hit.any():
        return None
    edges = np.diff(np.concatenate([[0], hit.view(np.int8), [0]]))
    mids = ((np.nonzero(edges == 1)[0] + np.nonzero(edges == -1)[0] - 1) // 2).tolist()
    norm = math.hypot(vr, vc)
    nr, nc = -vc / norm, vr / norm
    base = _dist(a, b) + _dist(b, c)

    def probes():
        for m in mids:
            mr, mc = a[0] + 0.5 + t[m] * vr, a[1] + 0.5 + t[m] * vc  # continuous grid coords
            for k in range(1, reach + 1):
                for sk in (k, -k):
                    yield int(math.floor(mr + sk * nr)), int(math.floor(mc + sk * nc))

    return _best_via(blocked, a, c, base, probes())


def _best_via(blocked: np.ndarray, a: Cell, c: Cell, base: float, cells) -> tuple | None:
    """Among free candidate cells x inside the grid, the one with the shortest a->x->c
    (shorter than ``base`` by more than the minimum gain) whose two segments are both free:
    ``(length, [x])``, or None."""
    h, w = blocked.shape
    cands = []
    for x in cells:
        if 0 <= x[0] < h and 0 <= x[1] < w and not blocked[x]:
            length = _dist(a, x) + _dist(x, c)
            if length < base - _GAIN:
                cands.append((length, x))
    for length, x in sorted(cands):
        if line_of_sight(blocked, a, x) and line_of_sight(blocked, x, c):
            return length, [x]
    return None


def theta_pull(blocked: np.ndarray, nodes: np.ndarray, max_passes: int = 100,
               should_stop: StopFn = None) -> np.ndarray:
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
    ``should_stop``: see :func:`critical_nodes` (polled before each node is examined).
    """
    blocked = np.asarray(blocked, dtype=bool)
    pts = [(int(r), int(c)) for r, c in np.asarray(nodes).reshape(-1, 2)]
    if len(pts) <= 2:
        return np.array(pts, dtype=np.int64).reshape(-1, 2)
    dirty = [True] * len(pts)
    budget = 200 * len(pts) + 1000  # moves; each shortens the path, this only guards run time
    for _ in range(max_passes):
        if not any(dirty[1:-1]):
            break
        i = 1
        while i < len(pts) - 1 and budget > 0:
            if not dirty[i]:
                i += 1
                continue
            _check(should_stop)
            a, b, c = pts[i - 1], pts[i], pts[i + 1]
            if line_of_sight(blocked, a, c):
                del pts[i], dirty[i]
                dirty[i - 1] = True
                dirty[i] = True
                i = max(i - 1, 1)
                budget -= 1
                continue
            moves = [m for m in (_cut_corner(blocked, a, b, c), _slide(blocked, a, b, c),
                                 _flip(blocked, a, b, c)) if m is not None]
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
            budget -= 1
    return np.array(pts, dtype=np.int64)
