"""Exact test of straight segments ("chords") against the blocked cells of a grid.

Coordinates: continuous grid coordinates ``(row_f, col_f)`` in CELLS of one grid
(:mod:`.grid`'s convention), or world points (metres, map frame) through the grid's transform
(:meth:`~.grid.GridMap.cell_transform`). ``blocked`` is a bool ``(H, W)`` array, True = not
traversable (e.g. ``InflatedGrid.blocked``). No ROS imports.

**The rule.** A segment is free iff it meets the CLOSED square ``[r, r+1] x [c, c+1]`` of no
blocked cell and stays inside the grid (cells beyond the map count as blocked), every square
widened by :func:`touch_tolerance_cells` on each side. So

* a segment through a grid vertex touches all four cells around it: the rule of the
  search's no-corner-cutting move set (:func:`~.grid.step_allowed`: a diagonal step between
  two centres passes through the vertex between them and needs both side cells free), and
  the supercover of :func:`~.visibility.line_of_sight`, which a critical node polyline obeys;
* a segment running along a grid line, or ending on one, touches the cells on both sides;
* the widening is :data:`~.grid.BORDER_TOLERANCE_M` / resolution (the half-open point rule's
  own tolerance) plus :data:`SLACK_CELLS` (rounding of the endpoints and of the crossing
  points): every point of a free segment is then free for
  :meth:`~.inflation.InflatedGrid.points_free` (a point that rule puts in a blocked cell is
  within the tolerance of that cell's closed square), so the test is never weaker than
  sampling the segment at any spacing, and stricter only within ~1e-8 cells of an obstacle.

**The traversal.** For every row band ``[r, r+1]`` the (widened) segment meets, the part of
the segment inside the band is one interval of columns; the cells of that band whose
(widened) closed squares meet the interval are read, early exit at the first blocked one.
This visits the supercover of the segment (Amanatides-Woo's cells plus both side cells at a
vertex and both sides of a line run along, which a single-step walk would need a special
case for), ``O(rows + cols)`` cells per segment.

Kernels are numba (nopython, cache=True) and do not check bounds; the Python wrappers
validate their inputs first (:func:`~.visibility.as_blocked`, finite (N, 2) points).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .grid import BORDER_TOLERANCE_M, GridMap, as_world_points
from .visibility import as_blocked

#: Absolute slack (cells) added to the border tolerance: covers the rounding of the
#: endpoints' grid coordinates and of the crossing points (~1e-13 cells on a 1e4-cell map);
#: far below the 1 / (2 L) cells by which a segment of L cells between two cell centres
#: misses a grid vertex it does not pass through.
SLACK_CELLS = 1e-9


def touch_tolerance_cells(resolution_m: float) -> float:
    """The widening (cells) of every closed square for a grid of ``resolution_m`` metres per
    cell: :data:`~.grid.BORDER_TOLERANCE_M` / resolution + :data:`SLACK_CELLS`."""
    return BORDER_TOLERANCE_M / float(resolution_m) + SLACK_CELLS


# ----------------------------------------------------------------------------------------------
# Kernels
# ----------------------------------------------------------------------------------------------
@njit(cache=True, nogil=True)
def segment_free_kernel(blocked: np.ndarray, r0: float, c0: float, r1: float, c1: float,
                        eps: float) -> bool:
    """The rule of the module docstring for the segment (r0, c0) - (r1, c1), grid cells.

    Contract: ``blocked`` C-contiguous bool (H, W); ``eps`` >= 0 (cells). Any coordinate may
    be non-finite or far outside (then False); the bounds are checked here before any read.
    """
    h, w = blocked.shape
    rmin, rmax = min(r0, r1), max(r0, r1)
    cmin, cmax = min(c0, c1), max(c0, c1)
    # inside: the widened squares met stay in rows 0..h-1 and columns 0..w-1 (False for NaN)
    if not (rmin > eps and rmax + eps < h and cmin > eps and cmax + eps < w):
        return False
    r_lo = int(math.ceil(rmin - 1.0 - eps))
    r_hi = int(math.floor(rmax + eps))
    dr = r1 - r0
    slope = (c1 - c0) / dr if dr != 0.0 else 0.0
    for r in range(r_lo, r_hi + 1):
        # the part of the segment with row coordinate in the widened band [r - eps, r+1+eps]
        ya = max(rmin, r - eps)
        yb = min(rmax, r + 1.0 + eps)
        if dr != 0.0:
            xa = c0 + (ya - r0) * slope
            xb = c0 + (yb - r0) * slope
            if xa > xb:
                xa, xb = xb, xa
            xa = max(xa, cmin)  # (rounding of the crossing points)
            xb = min(xb, cmax)
        else:
            xa, xb = cmin, cmax
        ca = int(math.ceil(xa - 1.0 - eps))
        cb = int(math.floor(xb + eps))
        for c in range(ca, cb + 1):
            if blocked[r, c]:
                return False
    return True


@njit(cache=True, nogil=True)
def _chords_free_grid_kernel(blocked: np.ndarray, rc: np.ndarray, eps: float,
                             out: np.ndarray) -> None:
    """out[i] = chord rc[i] - rc[i+1] (grid cells) is free. Contract: rc float64 (N, 2),
    out bool (N - 1,), N >= 1."""
    for i in range(rc.shape[0] - 1):
        out[i] = segment_free_kernel(blocked, rc[i, 0], rc[i, 1], rc[i + 1, 0], rc[i + 1, 1], eps)


@njit(cache=True, nogil=True)
def _chords_free_world_kernel(blocked: np.ndarray, xy: np.ndarray, ox: float, oy: float,
                              cs: float, sn: float, res: float, eps: float,
                              out: np.ndarray) -> None:
    """out[i] = chord xy[i] - xy[i+1] (world metres) is free; the points are taken to grid
    coordinates with :meth:`~.grid.GridMap.world_to_grid`'s arithmetic. Contract: xy float64
    (N, 2), out bool (N - 1,), N >= 1."""
    n = xy.shape[0]
    if n == 0:
        return
    dx = xy[0, 0] - ox
    dy = xy[0, 1] - oy
    pc = (cs * dx + sn * dy) / res
    pr = (-sn * dx + cs * dy) / res
    for i in range(n - 1):
        dx = xy[i + 1, 0] - ox
        dy = xy[i + 1, 1] - oy
        qc = (cs * dx + sn * dy) / res
        qr = (-sn * dx + cs * dy) / res
        out[i] = segment_free_kernel(blocked, pr, pc, qr, qc, eps)
        pr = qr
        pc = qc


# ----------------------------------------------------------------------------------------------
# Public API
# ----------------------------------------------------------------------------------------------
def _as_grid_points(rc: np.ndarray) -> np.ndarray:
    arr = np.asarray(rc, dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, 2))
    if arr.ndim == 1 and arr.shape[0] == 2:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"grid points must have shape (N, 2), got {arr.shape}")
    return np.ascontiguousarray(arr)


def segment_free(blocked: np.ndarray, a: tuple[float, float], b: tuple[float, float],
                 eps_cells: float = SLACK_CELLS) -> bool:
    """True if the segment between the grid points ``a`` and ``b`` (``(row_f, col_f)``, cells)
    touches no blocked cell (the module's rule, closed squares widened by ``eps_cells``).

    ``a == b`` tests the point (its closed cells: one, two on an edge, four at a vertex).
    Non-finite coordinates or a segment leaving the grid give False. Raises ValueError for
    a negative or non-finite ``eps_cells``.
    """
    blocked = as_blocked(blocked)
    eps = _check_eps(eps_cells)
    return bool(segment_free_kernel(blocked, float(a[0]), float(a[1]), float(b[0]),
                                    float(b[1]), eps))


def chords_free(blocked: np.ndarray, rc: np.ndarray, eps_cells: float = SLACK_CELLS) -> np.ndarray:
    """bool (N - 1,): chord ``i`` (from ``rc[i]`` to ``rc[i + 1]``) of the polyline ``rc``
    (N, 2) ``(row_f, col_f)`` cells touches no blocked cell (:func:`segment_free`); empty
    for N <= 1. Raises ValueError for another shape or a bad ``eps_cells``."""
    blocked = as_blocked(blocked)
    eps = _check_eps(eps_cells)
    pts = _as_grid_points(rc)
    out = np.zeros(max(pts.shape[0] - 1, 0), dtype=np.bool_)
    if pts.shape[0] >= 2:
        _chords_free_grid_kernel(blocked, pts, eps, out)
    return out


def world_chords_free(blocked: np.ndarray, grid: GridMap, xy: np.ndarray) -> np.ndarray:
    """bool (N - 1,): chord ``i`` of the world polyline ``xy`` (N, 2) metres, map frame,
    touches no blocked cell of ``blocked`` (the shape of ``grid``), closed squares widened by
    :func:`touch_tolerance_cells` (``grid.resolution``): a free chord's every point passes
    ``InflatedGrid.points_free``. Raises ValueError for another shape of ``xy`` or of
    ``blocked``."""
    blocked = as_blocked(blocked)
    if blocked.shape != (grid.height, grid.width):
        raise ValueError(f"blocked has shape {blocked.shape}, the grid ({grid.height}, "
                         f"{grid.width})")
    pts = as_world_points(xy)
    out = np.zeros(max(pts.shape[0] - 1, 0), dtype=np.bool_)
    if pts.shape[0] >= 2:
        ox, oy, cs, sn, res, _tol = grid.cell_transform()
        _chords_free_world_kernel(blocked, pts, ox, oy, cs, sn, res,
                                  touch_tolerance_cells(res), out)
    return out


class ChordCheck:
    """The exact chord test of one :class:`~.inflation.InflatedGrid` as a callable:
    ``ChordCheck(inflated)(xy (N, 2) metres) -> bool (N - 1,)``
    (:func:`world_chords_free` on ``inflated.blocked`` and ``inflated.grid``, validated once)."""

    def __init__(self, inflated) -> None:
        self.blocked = as_blocked(inflated.blocked)
        self.grid = inflated.grid
        if self.blocked.shape != (self.grid.height, self.grid.width):
            raise ValueError("the inflated grid's blocked array does not match its map")
        ox, oy, cs, sn, res, _tol = self.grid.cell_transform()
        self._transform = (ox, oy, cs, sn, res, touch_tolerance_cells(res))

    def __call__(self, xy: np.ndarray) -> np.ndarray:
        pts = as_world_points(xy)
        out = np.zeros(max(pts.shape[0] - 1, 0), dtype=np.bool_)
        if pts.shape[0] >= 2:
            _chords_free_world_kernel(self.blocked, pts, *self._transform, out)
        return out


def _check_eps(eps_cells: float) -> float:
    eps = float(eps_cells)
    if not (math.isfinite(eps) and eps >= 0.0):
        raise ValueError(f"eps_cells must be finite and >= 0, got {eps_cells!r}")
    return eps


__all__ = ["SLACK_CELLS", "ChordCheck", "chords_free", "segment_free", "segment_free_kernel",
           "touch_tolerance_cells", "world_chords_free"]
