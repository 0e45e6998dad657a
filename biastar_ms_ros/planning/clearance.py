"""Clearance: distances (cells or metres) from cell centres to the nearest obstacle cell centre.

Exact Euclidean distances between cell centres (the clearance metric of a plan and the cost
mode's distance field):

* :func:`distance_field_cells` -- the whole map's distance transform (scipy).
* :func:`local_clearance_cells` -- the same values at given cells, from windows around them.
* :func:`clearance_m` / :func:`min_clearance_m` -- per world point, and their minimum, in
  metres (``InflatedGrid.clearance_m`` / ``.min_clearance_m`` delegate here); the minimum is a
  compiled pruned ring search that never builds a distance field.

World points are metres in the map frame; a point's cell is
:meth:`~.grid.GridMap.world_to_cells`'s.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy import ndimage

from .budget import Budget
from .grid import GridMap, as_world_points, world_cell


def clearance_m(grid: GridMap, occupied: np.ndarray, xy: np.ndarray,
                distance_m: np.ndarray | None = None) -> np.ndarray:
    """Distance (metres) from the cell of each world point ``xy`` (N, 2) to the nearest
    obstacle cell centre of ``occupied`` (bool (H, W) of ``grid``); 0 outside the map,
    ``inf`` on a map without obstacles.

    Exact, and local: ``distance_m`` (the map's full distance field in metres, when the
    caller already has it) is read, else a distance transform of windows around the query
    cells only (:func:`local_clearance_cells`), so a metric on a large map costs about the
    area around the path, not the map.
    """
    cells, inside = grid.world_to_cells(xy)
    out = np.zeros(len(cells))
    if not inside.any():
        return out
    if distance_m is not None:
        d = distance_m[cells[inside, 0], cells[inside, 1]]
    else:
        d = local_clearance_cells(occupied, cells[inside]) * grid.resolution
    out[inside] = d
    return out


def min_clearance_m(grid: GridMap, occupied: np.ndarray, xy: np.ndarray,
                    distance_m: np.ndarray | None = None, budget: Budget | None = None) -> float:
    """``clearance_m(grid, occupied, xy).min()`` (metres; ``inf`` for no points or a map
    without obstacles, 0 when a point is outside the map or on an obstacle), without
    computing the clearance of every point: a compiled pass
    (:func:`_min_clearance_d2_kernel`) that searches around each point's cell only between a
    lower bound carried from the previous point and the smallest distance found so far (the
    planner's ``min_clearance_m`` metric); ``distance_m`` as in :func:`clearance_m`.

    Work: the rings are clipped to the map (a ring of radius k costs at most
    ``min(k, H) + min(k, W)`` cells, so an elongated map costs its real neighbourhood, not
    k^2), at most the map's cells for the first point, then about sqrt(best) x (step + 1)
    cells per point (best = the smallest squared distance in cells, step = cells between
    consecutive points).  ``budget``: polled every :data:`CLEARANCE_WORK` cells scanned
    (:class:`~.budget.PlanInterrupted`, stage ``metrics``)."""
    pts = as_world_points(xy)
    if len(pts) == 0:
        return math.inf
    if distance_m is not None:
        cells, inside = grid.world_to_cells(pts)
        if not inside.all():
            return 0.0
        return float(distance_m[cells[:, 0], cells[:, 1]].min())
    cells = np.empty((len(pts), 2), dtype=np.int64)
    occ = np.ascontiguousarray(occupied, dtype=np.bool_)
    if not _world_cells_kernel(pts, *grid.cell_transform(), occ.shape[0], occ.shape[1], cells):
        return 0.0
    state = np.array([0, 0, -1, -1, -1], dtype=np.int64)  # point, ring, best, previous cell
    lo2 = np.zeros(1)
    while True:
        if budget is not None:
            budget.check("metrics", "min_clearance_m")
        d2 = _min_clearance_d2_kernel(occ, cells, state, lo2, CLEARANCE_WORK)
        if d2 != _MORE:
            break
    return math.inf if d2 < 0 else math.sqrt(d2) * grid.resolution


#: Cells :func:`_min_clearance_d2_kernel` scans between two polls of the budget (~0.1 ms).
CLEARANCE_WORK = 1 << 16
#: :func:`_min_clearance_d2_kernel`'s result when its work for this call is done but not the scan.
_MORE = -3


@njit(cache=True, nogil=True)
def _world_cells_kernel(xy, ox, oy, cs, sn, res, tol_cells, h, w, cells):
    """The cells of world points ``xy`` (N, 2) into ``cells`` (N, 2) (:func:`~.grid.world_cell`);
    False as soon as one is outside the map (or not finite)."""
    for i in range(xy.shape[0]):
        r, c = world_cell(xy[i, 0], xy[i, 1], ox, oy, cs, sn, res, tol_cells, h, w)
        if r < 0:
            return False
        cells[i, 0] = r
        cells[i, 1] = c
    return True


@njit(cache=True, nogil=True)
def _isqrt_below(x):
    """The largest integer m >= 0 with m * m < x, or -1 when x <= 0 (x an integer)."""
    if x <= 0:
        return -1
    m = int(math.sqrt(x))
    while m * m >= x:
        m -= 1
    while (m + 1) * (m + 1) < x:
        m += 1
    return m


@njit(cache=True, nogil=True)
def _ring_min_d2(occupied, r0, c0, k, lo2, best):
    """``(best', cells)``: the smallest squared distance (cells^2) below ``best`` (-1: none yet,
    the whole ring) from (r0, c0) to an obstacle of the Chebyshev ring k, over the ring cells
    inside the map whose squared distance is not below ``lo2`` (float; nearer cells are known
    to hold no obstacle), ``best`` if none is nearer; and the number of ring positions
    visited.  Only the parts of the ring inside the map are visited: a side outside is
    skipped and the offsets along a side stop at the map's edge.  Contract: occupied
    C-contiguous bool (H, W), (r0, c0) inside it."""
    h, w = occupied.shape
    kk = k * k
    m_hi = k if best < 0 else min(k, _isqrt_below(best - kk))
    m_lo = int(math.sqrt(max(0.0, lo2 - kk)))  # floor: never above the bound (extra work only)
    work = 0
    for side in range(2):  # 0: the rows r0 -+ k (|dc| = m), 1: the columns c0 -+ k (|dr| = m)
        if side == 0:
            if r0 - k < 0 and r0 + k >= h:
                continue  # both rows outside the map
            reach = max(c0, w - 1 - c0)  # |dc| beyond this leaves the map on both sides
            top = min(m_hi, reach)
        else:
            if c0 - k < 0 and c0 + k >= w:
                continue
            reach = max(r0, h - 1 - r0)
            top = min(m_hi, k - 1, reach)
        for m in range(m_lo, top + 1):
            d2 = kk + m * m
            work += 1
            for along in (-m, m):
                for across in (-k, k):
                    r = r0 + (across if side == 0 else along)
                    c = c0 + (along if side == 0 else across)
                    if 0 <= r < h and 0 <= c < w and occupied[r, c] and (best < 0 or d2 < best):
                        best = d2
                if m == 0:
                    break
    return best, work


@njit(cache=True, nogil=True)
def _min_clearance_d2_kernel(occupied, cells, state, lo2_state, max_work):
    """Smallest squared distance (cells^2) from the cells ``cells`` (N, 2), inside the map, to
    an obstacle centre of ``occupied``; -1 if the map has no obstacle; :data:`_MORE` when
    ``max_work`` ring positions were visited and the scan is not done: call again with the
    same ``state`` (int64 [point, ring, best, previous row, previous col]; ring 0: the point
    is not started) and ``lo2_state`` (float64 [1]: the point's lower bound) to resume.

    Exact: the first point's Chebyshev rings k = 1, 2, ... are scanned while k^2 < best (a
    cell of ring k is at least k away). After a point, its distance is at least sqrt(best)
    (every nearer cell was scanned), so the next point, ``step`` away, has none nearer than
    sqrt(best) - step: only the cells between that and sqrt(best) are scanned (the same
    cell again is skipped). Contract: occupied C-contiguous bool (H, W), cells int64 (N, 2)
    inside it."""
    h, w = occupied.shape
    n = cells.shape[0]
    i, k, best, pr, pc = state[0], state[1], state[2], state[3], state[4]
    lo2 = lo2_state[0]
    work = 0
    while i < n:
        r0 = cells[i, 0]
        c0 = cells[i, 1]
        if k == 0:  # a new point
            if r0 == pr and c0 == pc:
                i += 1
                continue
            if occupied[r0, c0]:
                return 0
            lo2 = 0.0
            k = 1
            if best >= 0:
                lo = math.sqrt(best) - math.sqrt((r0 - pr) ** 2 + (c0 - pc) ** 2) - 1e-9
                if lo > 0.0:
                    lo2 = lo * lo
                    k = max(1, int(lo / math.sqrt(2.0)))  # rings nearer than lo hold nothing
        while best < 0 or k * k < best:
            if r0 - k < 0 and c0 - k < 0 and r0 + k >= h and c0 + k >= w:
                if best < 0:
                    return -1  # the whole map scanned from this cell: no obstacle at all
                break
            best, done = _ring_min_d2(occupied, r0, c0, k, lo2, best)
            k += 1
            work += done + 1
            if work >= max_work:
                state[0], state[1], state[2], state[3], state[4] = i, k, best, pr, pc
                lo2_state[0] = lo2
                return _MORE
        pr = r0
        pc = c0
        k = 0
        i += 1
    return best


#: Side (cells) of the tiles :func:`local_clearance_cells` groups query cells into, and the
#: first margin (cells) of a tile's window.
_CLEARANCE_TILE = 128
_CLEARANCE_MARGIN = 16


def local_clearance_cells(occupied: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Exact distance (cells) from each cell centre of ``cells`` (N, 2), inside the grid, to the
    nearest obstacle cell centre of ``occupied`` (bool (H, W)); 0 on obstacles, inf without any.

    Equal to the full-map Euclidean distance transform at those cells, at the cost of windows
    around them: the cells are grouped into tiles of ``_CLEARANCE_TILE``; each tile's window
    (the tile's cells' bounding box plus a margin, clipped to the map) gets its own distance
    transform. An obstacle outside the window is farther from a cell than the window's edge,
    so a distance found that is not above the cell's distance to the nearest edge that is not
    a map border is the true one; otherwise the margin doubles and the tile is redone.
    """
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    h, w = occupied.shape
    out = np.empty(len(cells))
    if len(cells) == 0:
        return out
    key = (cells[:, 0] // _CLEARANCE_TILE) * (w // _CLEARANCE_TILE + 1) + cells[:, 1] // _CLEARANCE_TILE
    order = np.argsort(key, kind="stable")
    bounds = np.flatnonzero(np.diff(key[order])) + 1
    for idx in np.split(order, bounds):
        rc = cells[idx]
        r_min, c_min = rc.min(axis=0)
        r_max, c_max = rc.max(axis=0)
        margin = _CLEARANCE_MARGIN
        while True:
            r0, r1 = max(r_min - margin, 0), min(r_max + margin + 1, h)
            c0, c1 = max(c_min - margin, 0), min(c_max + margin + 1, w)
            window = occupied[r0:r1, c0:c1]
            whole = r0 == 0 and c0 == 0 and r1 == h and c1 == w
            if not window.any():
                if whole:
                    out[idx] = np.inf
                    break
                margin *= 2
                continue
            d = distance_field_cells(window)[rc[:, 0] - r0, rc[:, 1] - c0]
            # distance from each cell centre to the nearest cell centre outside the window,
            # over the window edges that are not map borders
            edge = np.full(len(rc), np.inf)
            if r0 > 0:
                edge = np.minimum(edge, rc[:, 0] - r0 + 1)
            if r1 < h:
                edge = np.minimum(edge, r1 - rc[:, 0])
            if c0 > 0:
                edge = np.minimum(edge, rc[:, 1] - c0 + 1)
            if c1 < w:
                edge = np.minimum(edge, c1 - rc[:, 1])
            if whole or (d <= edge).all():
                out[idx] = d
                break
            margin *= 2
    return out



def distance_field_cells(occupied: np.ndarray) -> np.ndarray:
    """Euclidean distance (cells) from each cell centre to the nearest obstacle centre."""
    if not occupied.any():
        return np.full(occupied.shape, np.inf)
    if occupied.all():
        return np.zeros(occupied.shape)
    return ndimage.distance_transform_edt(~occupied)


__all__ = ["clearance_m", "distance_field_cells", "local_clearance_cells", "min_clearance_m"]
