"""Inflation: the obstacles of a map grown by the robot's protection radius.

A cell is blocked when its centre lies within the radius (metres) of the centre of an
obstacle cell (a Euclidean disk of cell centres, with a relative tolerance of 1e-6 so a
float32 resolution does not drop a ring). :func:`inflate` builds the
:class:`InflatedGrid` every search, critical node and smoothing stage plans on: obstacles,
blocked cells, reachability labels (:mod:`.labels`) and, on demand, the clearance field
(:mod:`.clearance`). :func:`disk_dilation` is the compiled binary dilation used for small
radii (in cells).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from . import clearance
from .budget import Budget
from .grid import DEFAULT_OCCUPIED_THRESHOLD, GridMap, as_world_points, world_cell
from .labels import free_labels


def _disk(radius_cells: float) -> np.ndarray:
    """Footprint of all cell centres within ``radius_cells`` of a cell centre."""
    limit = _with_tolerance(radius_cells)
    r = int(math.floor(limit))
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    return (yy * yy + xx * xx) <= limit * limit


def _with_tolerance(radius_cells: float) -> float:
    """The radius in cells with a relative tolerance of 1e-6: OccupancyGrid carries its
    resolution as float32 (0.05 arrives as 0.0500000007), which must not drop a ring
    of inflation when the radius is a whole number of cells."""
    return radius_cells * (1.0 + 1e-6) + 1e-9




@dataclass
class InflatedGrid:
    """A map with obstacles inflated by the robot's protection radius.

    Attributes:
        grid: the source map.
        radius_m: protection radius, metres.
        occupied: bool ``(H, W)``, the raw obstacles (unknown included per policy).
        blocked: bool ``(H, W)``, obstacles plus every cell whose centre lies
            within ``radius_m`` of an obstacle cell's centre.
        labels: int32 ``(H, W)``, connected components of the free cells under
            the movement rule (0 on blocked cells). Without corner cutting a
            diagonal move needs both side cells free, so 8-connectivity without
            corner cutting has exactly the components of 4-connectivity.
        distance_m: (property, computed once on first use and cached) float
            ``(H, W)``, distance from each cell centre to the nearest obstacle
            cell centre in metres; 0 on obstacles, ``inf`` when the map has none.
    """

    grid: GridMap
    radius_m: float
    occupied: np.ndarray
    blocked: np.ndarray
    labels: np.ndarray
    occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD
    unknown_is_obstacle: bool = True
    _distance_m: np.ndarray | None = field(default=None, repr=False)

    @property
    def distance_m(self) -> np.ndarray:
        """Clearance field in metres (exact Euclidean distance transform, cached)."""
        if self._distance_m is None:
            self._distance_m = clearance.distance_field_cells(self.occupied) * self.grid.resolution
        return self._distance_m

    @property
    def shape(self) -> tuple[int, int]:
        return self.blocked.shape  # type: ignore[return-value]

    @property
    def free(self) -> np.ndarray:
        return ~self.blocked

    def reachable(self, a: tuple[int, int], b: tuple[int, int]) -> bool:
        """Whether free cells ``a`` and ``b`` are connected under the movement rule."""
        la = self.labels[a[0], a[1]]
        return bool(la != 0 and la == self.labels[b[0], b[1]])

    def points_free(self, xy: np.ndarray) -> np.ndarray:
        """World points ``(N, 2)`` metres -> bool ``(N,)``: inside the map and not blocked.

        The cell of a point is :meth:`GridMap.world_to_cells`'s (same arithmetic, with
        :data:`~.grid.BORDER_TOLERANCE_M`), computed in one compiled pass; NaN or infinite
        points are not free.
        """
        xy = as_world_points(xy)
        out = np.empty(len(xy), dtype=np.bool_)
        _points_free_kernel(np.ascontiguousarray(self.blocked, dtype=np.bool_), xy,
                            *self.grid.cell_transform(), out)
        return out

    def clearance_m(self, xy: np.ndarray) -> np.ndarray:
        """Distance (metres) from the cell of each world point to the nearest obstacle
        cell centre; 0 outside the map, ``inf`` on a map without obstacles
        (:func:`.clearance.clearance_m`: reads :attr:`distance_m` when it already exists,
        else distance transforms of windows around the query cells only)."""
        return clearance.clearance_m(self.grid, self.occupied, xy, self._distance_m)

    def min_clearance_m(self, xy: np.ndarray, budget: Budget | None = None) -> float:
        """``clearance_m(xy).min()`` (metres; ``inf`` for no points or a map without
        obstacles, 0 when a point is outside the map or on an obstacle), without computing
        the clearance of every point (:func:`.clearance.min_clearance_m`, the planner's
        ``min_clearance_m`` metric; ``budget`` polled while it scans)."""
        return clearance.min_clearance_m(self.grid, self.occupied, xy, self._distance_m,
                                         budget=budget)

    def nearest_free(self, cell: tuple[int, int], max_distance_m: float,
                     label: int | None = None) -> tuple[int, int] | None:
        """Nearest free cell (by centre distance) within ``max_distance_m``.

        If ``label`` is given only cells of that connected component count, so
        a moved start or goal stays reachable from the other end.
        """
        r0, c0 = cell
        rad = int(math.ceil(max_distance_m / self.grid.resolution))
        h, w = self.blocked.shape
        r_lo, r_hi = max(0, r0 - rad), min(h, r0 + rad + 1)
        c_lo, c_hi = max(0, c0 - rad), min(w, c0 + rad + 1)
        if r_lo >= r_hi or c_lo >= c_hi:
            return None
        window = self.labels[r_lo:r_hi, c_lo:c_hi]
        ok = window != 0 if label is None else window == label
        rr, cc = np.nonzero(ok)
        if rr.size == 0:
            return None
        d2 = (rr + r_lo - r0) ** 2 + (cc + c_lo - c0) ** 2
        limit = (max_distance_m / self.grid.resolution) ** 2 + 1e-9
        i = int(np.argmin(d2))
        if d2[i] > limit:
            return None
        return int(rr[i] + r_lo), int(cc[i] + c_lo)



@njit(cache=True, nogil=True)
def _points_free_kernel(blocked, xy, ox, oy, cs, sn, res, tol_cells, out):
    """out[i] = world point xy[i] lies in a free cell of ``blocked``. Contract: blocked
    C-contiguous bool (H, W), xy float64 (N, 2), out bool (N,); the transform is the map's
    (:meth:`~.grid.GridMap.cell_transform`), the cell rule :func:`~.grid.world_cell`."""
    h, w = blocked.shape
    for i in range(xy.shape[0]):
        r, c = world_cell(xy[i, 0], xy[i, 1], ox, oy, cs, sn, res, tol_cells, h, w)
        out[i] = r >= 0 and not blocked[r, c]



#: The largest radius (cells) :func:`disk_dilation` takes (its scratch grows as R^2 W; the
#: inflation uses it up to ``_DILATION_MAX_RADIUS_CELLS``, a distance transform above).
MAX_DILATION_RADIUS_CELLS = 32


def disk_dilation(occupied: np.ndarray, radius_cells: float) -> np.ndarray:
    """Binary dilation of ``occupied`` (bool (H, W)) by the disk footprint :func:`_disk` of
    ``radius_cells`` (<= :data:`MAX_DILATION_RADIUS_CELLS`), cells outside the map counting as free: the same cells as
    ``scipy.ndimage.binary_dilation(occupied, structure=_disk(radius_cells))``.  Each disk row
    dy is an interval of half-width w(dy), so a cell is blocked when some row r + dy holds an
    obstacle within w(dy) columns: every input row's horizontal dilations by 0 .. max w are
    built once into a ring of 2R + 1 rows (:func:`_dilate_kernel`, branch-free byte loops the
    compiler vectorises), then every output row ORs its 2R + 1 rows (O(R) byte operations per
    cell, scratch (2R + 1)(R + 1) W bytes)."""
    disk = _disk(radius_cells)
    r = disk.shape[0] // 2
    if r > MAX_DILATION_RADIUS_CELLS:
        raise ValueError(f"disk_dilation supports radii up to {MAX_DILATION_RADIUS_CELLS} "
                         f"cells, got {radius_cells}")
    half = (np.abs(np.arange(-r, r + 1))[None, :] * disk - (~disk)).max(axis=1)  # w(dy), -1 none
    occ = np.ascontiguousarray(occupied, dtype=np.bool_)
    out = np.empty(occ.shape, dtype=np.bool_)
    wmax = max(int(half.max()), 0)
    words = (occ.shape[1] + 7) // 8  # ring rows padded to whole 8-byte words
    ring = np.zeros((2 * r + 1, wmax + 1, 8 * words), dtype=np.uint8)
    scratch = np.zeros(occ.shape[1] + 2 * wmax, dtype=np.uint8)
    acc = np.zeros(8 * words, dtype=np.uint8)
    _dilate_kernel(occ.view(np.uint8), half.astype(np.int64), out.view(np.uint8), ring,
                   ring.view(np.uint64), scratch, acc, acc.view(np.uint64))
    return out


@njit(cache=True, nogil=True)
def _row_dilations(occ, q, ring, slot, scratch):
    """ring[slot, j, c] = 1 when row ``q`` of ``occ`` has an obstacle within j columns of c
    (j = 0 .. ring.shape[1] - 1), else 0; ``scratch``: the row with j_max zeros on both sides.
    Branch-free loops with non-negative indices (vectorised)."""
    w = occ.shape[1]
    m = ring.shape[1] - 1
    row = occ[q]
    mid = scratch[m:m + w]
    h0 = ring[slot, 0]
    for c in range(w):
        mid[c] = row[c]
        h0[c] = row[c]
    for j in range(1, m + 1):
        prev, cur = ring[slot, j - 1], ring[slot, j]
        left, right = scratch[m - j:m - j + w], scratch[m + j:m + j + w]
        for c in range(w):
            cur[c] = prev[c] | left[c] | right[c]


@njit(cache=True, nogil=True)
def _dilate_kernel(occ, half, out, ring, ring64, scratch, acc, acc64):
    """out[r, c] = 1 when some row r + dy (inside the map) holds an obstacle within
    half[dy + R] columns of c (half: the disk's half-width per row, -1 for an empty row), else
    0.  Contract: occ and out C-contiguous uint8 (H, W) with values 0 / 1 (views of bool
    arrays), half int64 (2R + 1,), ring uint8 (2R + 1, max(half) + 1, 8 * words) zeroed
    scratch and ring64 its uint64 view, scratch uint8 (W + 2 max(half),) zeroed, acc uint8
    (8 * words,) and acc64 its uint64 view."""
    h, w = occ.shape
    size = half.shape[0]
    rr = size // 2
    words = acc64.shape[0]
    for q in range(min(rr, h)):  # rows 0 .. R - 1; row q + R joins before output row q
        _row_dilations(occ, q, ring, q % size, scratch)
    for r in range(h):
        if r + rr < h:
            _row_dilations(occ, r + rr, ring, (r + rr) % size, scratch)
        for i in range(words):
            acc64[i] = 0
        for k in range(size):
            q = r + k - rr
            if q < 0 or q >= h or half[k] < 0:
                continue
            src = ring64[q % size, half[k]]
            for i in range(words):
                acc64[i] |= src[i]
        dst = out[r]
        for c in range(w):
            dst[c] = acc[c]



#: Up to this radius (cells) a disk dilation is faster than a distance transform.
_DILATION_MAX_RADIUS_CELLS = 10.0


def inflate(grid: GridMap, radius_m: float,
            occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD,
            unknown_is_obstacle: bool = True) -> InflatedGrid:
    """Inflate the obstacles of ``grid`` by ``radius_m`` (metres, >= 0).

    A cell is blocked when its centre lies within ``radius_m`` of the centre of
    an obstacle cell (Euclidean disk). Small radii use a binary dilation with a
    disk (:func:`disk_dilation`, compiled); large ones the exact Euclidean distance
    transform, which is then kept as the clearance field. Reachability labels
    use 4-connectivity, which equals 8-connectivity without corner cutting (see
    :class:`InflatedGrid`).
    """
    radius_m = float(radius_m)
    if not math.isfinite(radius_m) or radius_m < 0.0:
        raise ValueError(f"protection radius must be finite and >= 0, got {radius_m}")
    occupied = grid.occupied(occupied_threshold, unknown_is_obstacle)
    radius_cells = radius_m / grid.resolution
    distance_m = None
    if _with_tolerance(radius_cells) < 1.0 or not occupied.any():
        blocked = occupied.copy()  # no neighbour centre is closer than 1 cell
    elif radius_cells <= _DILATION_MAX_RADIUS_CELLS:
        blocked = disk_dilation(occupied, radius_cells)
    else:
        distance_m = clearance.distance_field_cells(occupied) * grid.resolution
        blocked = distance_m <= _with_tolerance(radius_cells) * grid.resolution
    labels = free_labels(blocked)
    return InflatedGrid(grid=grid, radius_m=radius_m, occupied=occupied, blocked=blocked,
                        labels=labels, occupied_threshold=occupied_threshold,
                        unknown_is_obstacle=unknown_is_obstacle, _distance_m=distance_m)


__all__ = ["InflatedGrid", "disk_dilation", "inflate"]
