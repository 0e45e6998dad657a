"""Exact grid line of sight between cell centres (the "supercover" of a segment).

All coordinates here are in CELLS of one grid: a cell is ``(row, col)`` (ints), its square covers
``[row, row+1] x [col, col+1]`` and its centre is ``(row + 0.5, col + 0.5)``. ``blocked`` is a
bool ``(H, W)`` array, True = not traversable (see ``inflation.inflate``). No ROS imports.

:func:`line_of_sight` tests the straight segment between two CELL CENTRES. It is free only if every
cell whose CLOSED square the segment meets is free: cells it passes through, cells it touches at a
corner (where the segment goes exactly through a grid vertex, all 4 cells around that vertex count)
and cells beside an edge it runs along (impossible between two cell centres, which sit at
half-integer coordinates, but the maths below would include both). This is the "supercover" of the
segment and is exactly consistent with the 8-connected no-corner-cutting movement rule: a straight
step touches its 2 cells, a diagonal step from (r, c) to (r+1, c+1) passes through the vertex
(r+1, c+1) and therefore needs (r, c+1) and (r+1, c) free as well. All crossing parameters are
handled in exact integer arithmetic (no floating point tolerance).

:func:`segment_cells` lists that supercover, :func:`visible_from` tests one anchor against many
targets, :func:`weighted_length` integrates a per-cell cost multiplier along a segment.

Compiled kernels (numba, nopython) do the walks; they do not check array bounds, so the Python
wrappers here validate their inputs first (:func:`as_blocked`, endpoints inside the grid). Other
modules' kernels call :func:`walk` directly on arrays they have validated the same way.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .multipliers import Coded, check_coded, cost_at, is_coded

Cell = tuple[int, int]


# ----------------------------------------------------------------------------------------------
# Input validation (the contract of every kernel below)
# ----------------------------------------------------------------------------------------------
def as_blocked(blocked: np.ndarray) -> np.ndarray:
    """``blocked`` as a C-contiguous bool (H, W) array (no copy when it already is one).

    Raises ValueError for anything that is not two-dimensional.
    """
    arr = np.ascontiguousarray(blocked, dtype=np.bool_)
    if arr.ndim != 2:
        raise ValueError(f"blocked must be a 2-D grid, got shape {arr.shape}")
    return arr


def as_cells(cells: np.ndarray, what: str = "cells") -> np.ndarray:
    """``cells`` as a C-contiguous int64 (N, 2) array of ``(row, col)``.

    Raises ValueError for another shape or for non-integer values.
    """
    arr = np.asarray(cells)
    if arr.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{what} must have shape (N, 2), got {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer):
        if not np.isfinite(arr).all() or (arr != np.round(arr)).any():
            raise ValueError(f"{what} must be integer cells")
    return np.ascontiguousarray(arr, dtype=np.int64)


def cells_inside(shape: tuple[int, int], cells: np.ndarray) -> np.ndarray:
    """bool (N,): which ``(row, col)`` of ``cells`` (N, 2) lie inside a grid of ``shape``."""
    return ((cells[:, 0] >= 0) & (cells[:, 0] < shape[0])
            & (cells[:, 1] >= 0) & (cells[:, 1] < shape[1]))


def _inside(shape: tuple[int, int], r: int, c: int) -> bool:
    return 0 <= r < shape[0] and 0 <= c < shape[1]


# ----------------------------------------------------------------------------------------------
# Kernels
# ----------------------------------------------------------------------------------------------
@njit(cache=True, nogil=True, inline="always")
def _cell(steep, major, minor):
    """(row, col) of a cell given by its major and minor coordinates (rows major if steep)."""
    if steep:
        return major, minor
    return minor, major


@njit(cache=True, nogil=True, inline="always")
def _trace(blocked, check, cost, weigh, r0, c0, r1, c1, limit):
    """The one walk along a segment between the centres (r0, c0) and (r1, c1) that
    :func:`walk_to_block` (``check``), :func:`weighted_length_within` (``weigh``) and
    :func:`free_within` (both) specialise: ``(k, row, col, total)``.

    ``check``: the supercover's cells are tested on ``blocked`` in order; k counts the cells
    examined and is ``-k`` at the first blocked one, (row, col).  ``weigh``: ``total`` sums
    ``cost`` piece by piece (the segment cut at every grid line it crosses, each piece's
    length times its cell's multiplier) and the walk ends with k = 0 once it is over
    ``limit`` (the pieces are >= 0: the whole sum is over it too).

    The walk goes along the major axis (the one with more grid lines to cross): between two
    of its crossings the segment crosses at most one line of the other axis, so each step is
    one major crossing, preceded by that minor crossing if its key is smaller, or joined by
    it (a grid vertex: both side cells are touched; both lines are crossed at the same t,
    the two quotients being the same float, the correctly rounded value of one rational).
    Keys: the i-th major line is crossed at t = (2i - 1) / (2 n_maj), the j-th minor one at
    (2j - 1) / (2 n_min); times 2 n_maj n_min they are the integers (2i - 1) n_min and
    (2j - 1) n_maj.  Contract: both endpoints inside the grids read (not checked).
    """
    if check and blocked[r0, c0]:
        return -1, r0, c0, 0.0
    nr = abs(r1 - r0)
    nc = abs(c1 - c0)
    steep = nr >= nc
    n_maj, n_min = (nr, nc) if steep else (nc, nr)
    s_r = 1 if r1 > r0 else -1
    s_c = 1 if c1 > c0 else -1
    s_maj, s_min = (s_r, s_c) if steep else (s_c, s_r)
    maj, mnr = (r0, c0) if steep else (c0, r0)
    dr = float(r1 - r0)
    dc = float(c1 - c0)
    length = math.sqrt(dr * dr + dc * dc)
    two_maj = 2.0 * n_maj
    two_min = 2.0 * max(n_min, 1)
    total = 0.0
    t_prev = 0.0
    j = 1
    kj = n_maj  # key of the next minor crossing, (2 j - 1) n_maj
    k = 1
    for i in range(1, n_maj + 1):
        ki = (2 * i - 1) * n_min  # key of the i-th major crossing
        if j <= n_min and kj < ki:  # the minor crossing comes first
            if weigh:
                t = (2.0 * j - 1.0) / two_min
                r, c = _cell(steep, maj, mnr)
                total += (t - t_prev) * length * cost_at(cost, r, c)
                if total > limit:
                    return 0, 0, 0, total
                t_prev = t
            mnr += s_min
            j += 1
            kj += 2 * n_maj
            k += 1
            if check:
                r, c = _cell(steep, maj, mnr)
                if blocked[r, c]:
                    return -k, r, c, total
        if weigh:
            t = (2.0 * i - 1.0) / two_maj
            r, c = _cell(steep, maj, mnr)
            total += (t - t_prev) * length * cost_at(cost, r, c)
            if total > limit:
                return 0, 0, 0, total
            t_prev = t
        if j <= n_min and kj == ki:  # through a grid vertex
            if check:
                k += 2
                r, c = _cell(steep, maj + s_maj, mnr)
                if blocked[r, c]:
                    return -k, r, c, total
                r, c = _cell(steep, maj, mnr + s_min)
                if blocked[r, c]:
                    return -k, r, c, total
            mnr += s_min
            j += 1
            kj += 2 * n_maj
        maj += s_maj
        k += 1
        if check:
            r, c = _cell(steep, maj, mnr)
            if blocked[r, c]:
                return -k, r, c, total
    if weigh:
        r, c = _cell(steep, maj, mnr)
        total += (1.0 - t_prev) * length * cost_at(cost, r, c)
        if total > limit:
            return 0, 0, 0, total
    return k, 0, 0, total


_NO_BLOCKED = np.zeros((1, 1), dtype=np.bool_)  # the grids a specialisation of _trace never reads
_NO_COST = np.ones((1, 1))


@njit(cache=True, nogil=True)
def walk_to_block(blocked: np.ndarray, r0: int, c0: int, r1: int,
                  c1: int) -> tuple[int, int, int]:
    """:func:`walk`, and where it stopped: ``(k, row, col)`` with ``k`` as :func:`walk` returns
    it and, when ``k < 0``, (row, col) the blocked cell found (0, 0 when free).
    Contract: ``blocked`` C-contiguous bool (H, W); both endpoints inside it (not checked)."""
    k, r, c, _ = _trace(blocked, True, _NO_COST, False, r0, c0, r1, c1, np.inf)
    return k, r, c


@njit(cache=True, nogil=True)
def free_within(blocked: np.ndarray, cost: np.ndarray, r0: int, c0: int, r1: int, c1: int,
                limit: float) -> tuple[int, int, int]:
    """Whether the segment between the centres (r0, c0) and (r1, c1) is free on ``blocked``
    AND its weighted length on ``cost`` (:func:`weighted_length_within`) is within
    ``limit``, in one walk: ``(k, row, col)``, k > 0 yes, k < 0 blocked at (row, col) (met
    before the sum went over the limit), k = 0 over the limit.  Contract: as both."""
    k, r, c, _ = _trace(blocked, True, cost, True, r0, c0, r1, c1, limit)
    return k, r, c


@njit(cache=True, nogil=True)
def walk(blocked: np.ndarray, r0: int, c0: int, r1: int, c1: int) -> int:
    """Exact supercover walk from centre (r0, c0) to centre (r1, c1), early exit.

    Contract: ``blocked`` C-contiguous bool (H, W); both endpoints inside it (not checked).
    Returns the number k >= 1 of cells examined, positive if the segment is free and negative
    (-k) at the first blocked cell: the sign is the answer, the magnitude the work done
    (:func:`walk_to_block`, which also says where).

    Crossing parameters are compared as integers: along the segment from centre a to centre b,
    the k-th row line is crossed at t = (2k-1) / (2|dr|) and the m-th column line at
    t = (2m-1) / (2|dc|); multiplying by 2|dr||dc| gives the keys (2k-1)|dc| and (2m-1)|dr|.
    Equal keys mean the segment goes through a grid vertex (all 4 cells around it count).
    """
    return walk_to_block(blocked, r0, c0, r1, c1)[0]


@njit(cache=True, nogil=True)
def meets_square(r0: int, c0: int, r1: int, c1: int, xr: int, xc: int) -> bool:
    """Whether the segment between the centres of (r0, c0) and (r1, c1) meets the CLOSED
    square of cell (xr, xc): the supercover's rule, in exact integer arithmetic (doubled
    coordinates: centres odd, grid lines even).  The segment's bounding box must meet the
    square and the square's corners must not all lie strictly on one side of its line.  So
    for a blocked (xr, xc) it returns True only for segments :func:`walk` finds blocked."""
    ar, ac, br, bc = 2 * r0 + 1, 2 * c0 + 1, 2 * r1 + 1, 2 * c1 + 1
    lo_r, lo_c = 2 * xr, 2 * xc
    if (max(ar, br) < lo_r or min(ar, br) > lo_r + 2 or max(ac, bc) < lo_c
            or min(ac, bc) > lo_c + 2):
        return False
    vr, vc = br - ar, bc - ac
    pos = neg = False
    for pr in (lo_r, lo_r + 2):
        for pc in (lo_c, lo_c + 2):
            side = vr * (pc - ac) - vc * (pr - ar)
            if side == 0:
                return True
            if side > 0:
                pos = True
            else:
                neg = True
    return pos and neg


@njit(cache=True, nogil=True)
def _visible_from_kernel(blocked: np.ndarray, r0: int, c0: int, targets: np.ndarray,
                         out: np.ndarray) -> None:
    """out[i] = segment (r0, c0) -> targets[i] is free. Contract: every cell inside ``blocked``."""
    for i in range(targets.shape[0]):
        out[i] = walk(blocked, r0, c0, targets[i, 0], targets[i, 1]) > 0


@njit(cache=True, nogil=True)
def weighted_length_within(cost: np.ndarray, r0: int, c0: int, r1: int, c1: int,
                           limit: float) -> float:
    """Integral of ``cost`` along the segment between the centres (r0, c0) and (r1, c1), cells,
    summed piece by piece from (r0, c0): the whole sum, or the first partial sum above
    ``limit`` (the pieces are >= 0, so the whole sum is above it too).

    Contract: ``cost`` float64 (H, W) or a :class:`~.multipliers.Coded` of uint8 (H, W)
    codes (read through :func:`~.multipliers.cost_at`); both endpoints inside it. The segment is cut
    at every grid line it crosses; each piece lies in one cell and contributes its length times
    that cell's cost (cells touched only at a vertex hold no piece).  The lines are crossed at
    t = (2k - 1) / (2 n) (n = |dr| or |dc|), merged by their integer keys (:func:`_trace`).
    """
    return _trace(_NO_BLOCKED, False, cost, True, r0, c0, r1, c1, limit)[3]


@njit(cache=True, nogil=True)
def _weighted_length_kernel(cost: np.ndarray, r0: int, c0: int, r1: int, c1: int) -> float:
    """The whole integral of :func:`weighted_length_within` (cells); same contract."""
    return weighted_length_within(cost, r0, c0, r1, c1, np.inf)


# ----------------------------------------------------------------------------------------------
# Public API
# ----------------------------------------------------------------------------------------------
def line_of_sight(blocked: np.ndarray, a: Cell, b: Cell) -> bool:
    """True if the straight segment between the centres of cells ``a`` and ``b`` is free.

    ``a``, ``b``: ``(row, col)`` cells. ``blocked``: bool (H, W), True = not traversable. Free means
    every cell whose closed square the segment meets (passes through, touches at a vertex, or runs
    along an edge of) is free, see the module docstring. Endpoints outside the grid give False;
    ``a == b`` is free iff that cell is free.
    """
    blocked = as_blocked(blocked)
    r0, c0 = int(a[0]), int(a[1])
    r1, c1 = int(b[0]), int(b[1])
    shape = blocked.shape
    if not (_inside(shape, r0, c0) and _inside(shape, r1, c1)):
        return False
    return walk(blocked, r0, c0, r1, c1) > 0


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

    Same exact test as :func:`line_of_sight` for each target (targets outside the grid, or an
    anchor outside it or blocked, give False). Work is one early-exit walk per target.
    """
    blocked = as_blocked(blocked)
    targets = as_cells(np.asarray(targets).reshape(-1, 2), "targets")
    out = np.zeros(len(targets), dtype=np.bool_)
    r0, c0 = int(anchor[0]), int(anchor[1])
    if not _inside(blocked.shape, r0, c0) or blocked[r0, c0] or len(targets) == 0:
        return out
    ok = cells_inside(blocked.shape, targets)
    if ok.all():
        _visible_from_kernel(blocked, r0, c0, targets, out)
        return out
    inner = np.zeros(int(ok.sum()), dtype=np.bool_)
    _visible_from_kernel(blocked, r0, c0, np.ascontiguousarray(targets[ok]), inner)
    out[ok] = inner
    return out


#: Relative tolerance of a weighted-length comparison (float noise of two sums of the same
#: terms): a shortcut of weighted length w may replace a path part of weighted length ``ref``
#: when ``w <= ref + COST_RTOL * max(1, ref)`` (critical node retention and string pulling).
COST_RTOL = 1e-9


class CheckedCost(np.ndarray):
    """A cost multiplier grid checked once (C-contiguous float64, every value finite and
    >= 1) by :func:`checked_cost`, read-only: :func:`as_cost` passes it through without a
    scan (a map's preparation checks its costmap once; no plan scans it again).  Any array
    derived from it (a view, a slice, arithmetic) is unchecked again.  The owner of the
    array it views must not write to it."""

    _checked: bool = False

    def __array_finalize__(self, obj: object) -> None:
        self._checked = False


def checked_cost(cost: "np.ndarray | Coded", shape: tuple[int, int] | None = None
                 ) -> "CheckedCost | Coded":
    """``cost`` checked as :func:`as_cost` does (ValueError otherwise), once, as a read-only
    :class:`CheckedCost` view: no copy of a float64 grid, strided or not.  A
    :class:`~.multipliers.Coded` grid (the planner's: the search grid's codes and table) is
    returned as it is, its table checked (O(256): every code indexes it)."""
    if is_coded(cost):
        return check_coded(cost, shape)
    arr = np.asarray(cost)
    if arr.dtype != np.float64:
        arr = np.ascontiguousarray(arr, dtype=np.float64)
    if shape is not None and arr.shape != tuple(shape):
        raise ValueError(f"cost must have the grid's shape {tuple(shape)}, got {arr.shape}")
    _check_multipliers(arr)
    out = arr.view(CheckedCost)
    out.flags.writeable = False
    out._checked = True
    return out


def as_cost(cost: "np.ndarray | Coded", shape: tuple[int, int]) -> "np.ndarray | Coded":
    """A cost multiplier grid as float64 of ``shape``, every value finite and >= 1 (C-contiguous,
    or the :class:`CheckedCost` given, which may be a strided view), or a
    :class:`~.multipliers.Coded` grid of ``shape`` (its table checked, O(256)).

    Raises ValueError otherwise (a multiplier below 1 would make shortcuts look cheaper than
    the search's own edges and break the length bound of critical node retention).  A
    :class:`CheckedCost` of ``shape`` is returned as it is, without a scan; anything else is
    scanned (two reductions, no temporary of the grid's size).
    """
    if isinstance(cost, CheckedCost) and cost._checked and cost.shape == tuple(shape):
        return cost
    if is_coded(cost):
        return check_coded(cost, shape)
    arr = np.ascontiguousarray(cost, dtype=np.float64)
    if arr.shape != tuple(shape):
        raise ValueError(f"cost must have the grid's shape {tuple(shape)}, got {arr.shape}")
    _check_multipliers(arr)
    return arr


def _check_multipliers(arr: np.ndarray) -> None:
    """ValueError unless every value is finite and >= 1 (two reductions, no temporary of the
    grid's size; NaN fails the minimum)."""
    if arr.size and not (arr.min() >= 1.0 and math.isfinite(arr.max())):
        raise ValueError("cost multipliers must be finite and >= 1")


def weighted_length(cost: np.ndarray, a: Cell, b: Cell) -> float:
    """Weighted length (cells) of the segment between the centres of ``a`` and ``b``.

    ``cost``: float (H, W) per-cell multipliers m >= 1 (or a :class:`~.multipliers.Coded`
    grid). The weighted length is the integral of m
    along the segment: the length of the segment inside each cell of its supercover times m of
    that cell (cells touched only at a grid vertex contain none of its length). With m = 1
    everywhere it is the Euclidean length. For one 8-connected step it is
    ``step_length * (m[a] + m[b]) / 2``, the search's edge cost. Raises ValueError for an
    endpoint outside the grid.
    """
    cost = as_cost(cost, cost.codes.shape if is_coded(cost) else np.shape(cost))
    r0, c0, r1, c1 = int(a[0]), int(a[1]), int(b[0]), int(b[1])
    shape = cost.codes.shape if is_coded(cost) else cost.shape
    if not (_inside(shape, r0, c0) and _inside(shape, r1, c1)):
        raise ValueError(f"segment {a} -> {b} leaves the grid {shape}")
    return float(_weighted_length_kernel(cost, r0, c0, r1, c1))
