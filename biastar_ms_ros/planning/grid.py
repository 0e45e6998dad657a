"""Grid map model: occupancy classification, world <-> cell transforms, inflation.

Conventions (used by every stage of the planner):

* Arrays have shape ``(height, width)`` and are indexed ``[row, col]``.
  Row 0 is at the map origin, i.e. the lowest ``y`` of the map frame for a
  ``nav_msgs/OccupancyGrid`` or a map_server map (the same row-major layout as
  ``OccupancyGrid.data``). For a Moving AI map row 0 is the first text line and
  ``y == row``.
* A *cell* is ``(row, col)``. Continuous *grid coordinates* ``(row_f, col_f)``
  are in cell units: cell ``(r, c)`` covers ``[r, r+1) x [c, c+1)`` and its
  centre is ``(r + 0.5, c + 0.5)``.
* World points are metres in the map frame (REP 103), arrays ``(N, 2)`` of
  ``(x, y)``. The map origin is the pose of the outer corner of cell ``(0, 0)``
  (``OccupancyGrid.info.origin``); its yaw rotates the grid about that corner.
* The movement rule lives here (:data:`MOVES`, :func:`step_allowed`):
  8-connected moves of cost 1 (straight) and sqrt(2) (diagonal), with no corner
  cutting: a diagonal move needs both side cells free.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy import ndimage

#: Occupancy value above or at which a known cell counts as an obstacle
#: (the usual costmap default: 65 %, like map_server's occupied_thresh 0.65).
DEFAULT_OCCUPIED_THRESHOLD = 65

SQRT2 = math.sqrt(2.0)

#: The 8 moves as (d_row, d_col, cost_in_cells): the four straight moves, then the four
#: diagonal ones. The search uses this table (bit k of a cell's legal-move byte is move k)
#: and this order: it tries predecessors and relaxes neighbours in it, so the order is part
#: of its tie-breaking.
MOVES: tuple[tuple[int, int, float], ...] = (
    (-1, 0, 1.0), (1, 0, 1.0), (0, -1, 1.0), (0, 1, 1.0),
    (-1, -1, SQRT2), (-1, 1, SQRT2), (1, -1, SQRT2), (1, 1, SQRT2),
)


def step_allowed(blocked: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    """Whether one move from cell ``a`` to the neighbouring cell ``b`` is legal.

    The single statement of the movement rule: both cells inside the grid and
    free, ``b`` one of the 8 neighbours of ``a``, and for a diagonal move both
    side cells ``(a_row, b_col)`` and ``(b_row, a_col)`` free (no corner cutting).
    """
    h, w = blocked.shape
    (r0, c0), (r1, c1) = a, b
    dr, dc = r1 - r0, c1 - c0
    if max(abs(dr), abs(dc)) != 1:
        return False
    for r, c in ((r0, c0), (r1, c1)):
        if not (0 <= r < h and 0 <= c < w) or blocked[r, c]:
            return False
    if dr and dc:
        return not blocked[r0, c1] and not blocked[r1, c0]
    return True


def path_is_valid(blocked: np.ndarray, path: np.ndarray) -> bool:
    """Whether a cell path ``(N, 2)`` of ``(row, col)`` obeys the movement rule."""
    path = np.asarray(path)
    if path.ndim != 2 or path.shape[0] == 0 or path.shape[1] != 2:
        return False
    h, w = blocked.shape
    r, c = path[0]
    if not (0 <= r < h and 0 <= c < w) or blocked[r, c]:
        return False
    return all(step_allowed(blocked, tuple(path[i]), tuple(path[i + 1]))
               for i in range(len(path) - 1))


def cell_path_length(path: np.ndarray) -> float:
    """Length of a polyline of cells or points ``(N, 2)``, in the input's units."""
    path = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(path) < 2:
        return 0.0
    return float(np.hypot(*np.diff(path, axis=0).T).sum())


#: Map resolutions the pipeline handles (metres per cell). Finer cells fall below the
#: smoother's and the border rule's fixed tolerances; coarser ones overflow sample counts and
#: the QP's scaling (OSQP rejects the problem at 1e300).
MIN_RESOLUTION_M = 1e-4
MAX_RESOLUTION_M = 1e3
#: Largest map origin coordinate (metres): 1000 km, where a float64 still resolves 1e-10 m,
#: so world <-> cell transforms and :data:`BORDER_TOLERANCE_M` stay exact enough.
MAX_ABS_ORIGIN_M = 1e6
#: A world point closer than this to a cell border (metres) belongs to the cell the
#: half-open rule names: the one on the far side from the origin. It absorbs the rounding of
#: decimal resolutions and origins (0.15 / 0.05 = 2.9999999999999996, which would otherwise
#: put the far edge of a 3-cell map inside it); a point 1e-9 m inside the far edge is inside.
BORDER_TOLERANCE_M = 5e-10


def _read_only_int8(data: object, height: int, width: int) -> np.ndarray:
    """``data`` as a read-only int8 ``(height, width)`` array that nothing else can write:
    a copy, unless ``data`` already is such an array owning its memory."""
    arr = np.asarray(data)
    if not (arr.dtype == np.int8 and arr.base is None and not arr.flags.writeable):
        arr = np.array(arr, dtype=np.int8, copy=True)
    arr = arr.reshape(height, width)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class GridMap:
    """An occupancy grid with the fields of ``nav_msgs/OccupancyGrid``; immutable.

    Attributes:
        width, height: size in cells.
        resolution: metres per cell, in [:data:`MIN_RESOLUTION_M`, :data:`MAX_RESOLUTION_M`].
        origin_x, origin_y, origin_yaw: pose of the outer corner of cell
            ``(0, 0)`` in the map frame (metres, radians); ``|origin_x|, |origin_y| <=``
            :data:`MAX_ABS_ORIGIN_M`.
        data: int8 array ``(height, width)``: -1 unknown, 0..100 occupancy
            probability in percent; row 0 at the origin. Read-only, and never shared
            with the caller's array (it is copied), so a map cannot change under a
            planner's cache: a changed map is a new ``GridMap``
            (``dataclasses.replace(grid, data=new)``).
        frame_id: the frame the map is expressed in (REP 105: ``map``).

    Fields cannot be reassigned (a frozen dataclass); equality is identity.

    Raises:
        ValueError: a field is out of range (the message names it and its value).
    """

    width: int
    height: int
    resolution: float
    origin_x: float = 0.0
    origin_y: float = 0.0
    origin_yaw: float = 0.0
    data: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    frame_id: str = "map"

    def __post_init__(self) -> None:
        put = object.__setattr__  # frozen: fields are set once, here
        width, height, resolution = int(self.width), int(self.height), float(self.resolution)
        if width <= 0 or height <= 0:
            raise ValueError(f"map size must be positive, got {width} x {height}")
        if not (math.isfinite(resolution) and resolution > 0.0):
            raise ValueError(f"map resolution must be finite and > 0, got {resolution}")
        if not MIN_RESOLUTION_M <= resolution <= MAX_RESOLUTION_M:
            raise ValueError(f"map resolution {resolution:.6g} m is outside the supported "
                             f"range [{MIN_RESOLUTION_M:g}, {MAX_RESOLUTION_M:g}] m")
        put(self, "width", width)
        put(self, "height", height)
        put(self, "resolution", resolution)
        for name in ("origin_x", "origin_y", "origin_yaw"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ValueError(f"map {name} must be finite, got {value}")
            if name != "origin_yaw" and abs(value) > MAX_ABS_ORIGIN_M:
                raise ValueError(f"map {name} {value:.6g} m is beyond the supported "
                                 f"+-{MAX_ABS_ORIGIN_M:g} m")
            put(self, name, value)
        data = np.zeros((height, width), np.int8) if self.data is None else np.asarray(self.data)
        if data.size != width * height:
            raise ValueError(
                f"map data has {data.size} cells, expected width*height = "
                f"{width}*{height} = {width * height}")
        if data.size and (data.min() < -1 or data.max() > 100):
            raise ValueError("map values must lie in -1..100 "
                             f"(got {int(data.min())}..{int(data.max())})")
        put(self, "data", _read_only_int8(data, height, width))
        put(self, "frame_id", str(self.frame_id))
        put(self, "_cos", math.cos(self.origin_yaw))
        put(self, "_sin", math.sin(self.origin_yaw))

    # ----------------------------------------------------------- classification
    def occupied(self, occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD,
                 unknown_is_obstacle: bool = True) -> np.ndarray:
        """Bool ``(H, W)``: obstacle cells (value >= threshold, or unknown per policy)."""
        out = np.empty(self.data.shape, dtype=np.bool_)
        _occupied_kernel(np.ascontiguousarray(self.data), int(occupied_threshold),
                         bool(unknown_is_obstacle), out)
        return out

    def counts(self, occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> dict[str, int]:
        """Numbers of free, occupied and unknown cells (unknown counted apart)."""
        unknown = int((self.data < 0).sum())
        occupied = int((self.data >= occupied_threshold).sum())
        return {"free": self.data.size - unknown - occupied, "occupied": occupied,
                "unknown": unknown}

    # --------------------------------------------------------------- transforms
    def world_to_grid(self, xy: np.ndarray) -> np.ndarray:
        """World points ``(N, 2)`` (metres, map frame) -> grid coords ``(row_f, col_f)``."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        with np.errstate(over="ignore", invalid="ignore"):  # huge points: inf, not a warning
            dx = xy[:, 0] - self.origin_x
            dy = xy[:, 1] - self.origin_y
            # Rotate by -yaw into the grid's axes, then scale to cells.
            gx = (self._cos * dx + self._sin * dy) / self.resolution
            gy = (-self._sin * dx + self._cos * dy) / self.resolution
        return np.stack([gy, gx], axis=1)

    def grid_to_world(self, rc: np.ndarray) -> np.ndarray:
        """Grid coords ``(N, 2)`` ``(row_f, col_f)`` -> world points ``(x, y)`` in metres."""
        rc = np.asarray(rc, dtype=float).reshape(-1, 2)
        gx = rc[:, 1] * self.resolution
        gy = rc[:, 0] * self.resolution
        x = self.origin_x + self._cos * gx - self._sin * gy
        y = self.origin_y + self._sin * gx + self._cos * gy
        return np.stack([x, y], axis=1)

    def cells_to_world(self, cells: np.ndarray) -> np.ndarray:
        """Cells ``(N, 2)`` ``(row, col)`` -> world points of their centres, metres."""
        return self.grid_to_world(np.asarray(cells, dtype=float).reshape(-1, 2) + 0.5)

    def cell_to_world(self, row: int, col: int) -> tuple[float, float]:
        """Centre of cell ``(row, col)`` in the map frame, metres."""
        x, y = self.cells_to_world(np.array([[row, col]]))[0]
        return float(x), float(y)

    def world_to_cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points ``(N, 2)`` -> (cells ``(N, 2)`` int, inside ``(N,)`` bool).

        Cells are half-open (``[r, r+1) x [c, c+1)``), decided with
        :data:`BORDER_TOLERANCE_M`: a point that close to a border counts as on it, so
        the origin edge is inside and the far edge (``origin + size * resolution``) is
        outside whatever the rounding of a decimal resolution or origin. Points outside
        the map (or not finite) are flagged ``inside=False`` (their cell is clipped only
        so it can be used as an index; never rely on it).
        """
        with np.errstate(over="ignore", invalid="ignore"):
            rc = np.floor(self.world_to_grid(xy) + BORDER_TOLERANCE_M / self.resolution)
        finite = np.isfinite(rc).all(axis=1)
        rc = np.where(finite[:, None], rc, -1.0)
        inside = (finite & (rc[:, 0] >= 0) & (rc[:, 0] < self.height)
                  & (rc[:, 1] >= 0) & (rc[:, 1] < self.width))
        cells = np.stack([np.clip(rc[:, 0], 0, self.height - 1),
                          np.clip(rc[:, 1], 0, self.width - 1)], axis=1).astype(np.int64)
        return cells, inside

    def world_to_cell(self, x: float, y: float) -> tuple[int, int] | None:
        """Cell ``(row, col)`` containing the world point, or None outside the map."""
        cells, inside = self.world_to_cells(np.array([[x, y]], dtype=float))
        if not inside[0]:
            return None
        return int(cells[0, 0]), int(cells[0, 1])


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
            self._distance_m = _distance_field_cells(self.occupied) * self.grid.resolution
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
        :data:`BORDER_TOLERANCE_M`), computed in one compiled pass; NaN or infinite points are
        not free.
        """
        xy = _as_points(xy)
        out = np.empty(len(xy), dtype=np.bool_)
        g = self.grid
        _points_free_kernel(_c_bool(self.blocked), xy, g.origin_x, g.origin_y, g._cos, g._sin,
                            g.resolution, BORDER_TOLERANCE_M / g.resolution, out)
        return out

    def clearance_m(self, xy: np.ndarray) -> np.ndarray:
        """Distance (metres) from the cell of each world point to the nearest obstacle
        cell centre; 0 outside the map, ``inf`` on a map without obstacles.

        Exact, and local: the distance field of :attr:`distance_m` is used when it already
        exists, else a distance transform of windows around the query cells only
        (:func:`local_clearance_cells`), so a metric on a large map costs about the area
        around the path, not the map.
        """
        cells, inside = self.grid.world_to_cells(xy)
        out = np.zeros(len(cells))
        if not inside.any():
            return out
        if self._distance_m is not None:
            d = self._distance_m[cells[inside, 0], cells[inside, 1]]
        else:
            d = local_clearance_cells(self.occupied, cells[inside]) * self.grid.resolution
        out[inside] = d
        return out

    def min_clearance_m(self, xy: np.ndarray) -> float:
        """``clearance_m(xy).min()`` (metres; ``inf`` for no points or a map without
        obstacles, 0 when a point is outside the map or on an obstacle), without computing
        the clearance of every point: one compiled pass (:func:`_min_clearance_d2_kernel`)
        that searches around each point's cell only between a lower bound carried from the
        previous point and the smallest distance found so far (the planner's
        ``min_clearance_m`` metric). Work: at most the map's cells for the first point, then
        about sqrt(best) x (step + 1) cells per point (best = the smallest squared distance
        in cells, step = cells between consecutive points)."""
        pts = _as_points(xy)
        if len(pts) == 0:
            return math.inf
        if self._distance_m is not None:
            cells, inside = self.grid.world_to_cells(pts)
            if not inside.all():
                return 0.0
            return float(self._distance_m[cells[:, 0], cells[:, 1]].min())
        g = self.grid
        cells = np.empty((len(pts), 2), dtype=np.int64)
        d2 = _min_clearance_d2_kernel(_c_bool(self.occupied), pts, g.origin_x, g.origin_y,
                                      g._cos, g._sin, g.resolution,
                                      BORDER_TOLERANCE_M / g.resolution, cells)
        if d2 == _OUTSIDE:
            return 0.0
        return math.inf if d2 < 0 else math.sqrt(d2) * g.resolution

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
def _occupied_kernel(data, threshold, unknown_is_obstacle, out):
    """out = (data >= threshold) | (unknown_is_obstacle & (data < 0)), one pass. Contract:
    data int8 (H, W) C-contiguous, out bool (H, W)."""
    h, w = data.shape
    for r in range(h):
        for c in range(w):
            v = data[r, c]
            out[r, c] = v >= threshold or (unknown_is_obstacle and v < 0)


def _as_points(xy: np.ndarray) -> np.ndarray:
    """World points as C-contiguous float64 (N, 2); ValueError for another shape."""
    arr = np.asarray(xy, dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, 2))
    if arr.ndim == 1 and arr.shape[0] == 2:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"points must have shape (N, 2), got {arr.shape}")
    return np.ascontiguousarray(arr)


def _c_bool(arr: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(arr, dtype=np.bool_)


@njit(cache=True, nogil=True)
def _points_free_kernel(blocked, xy, ox, oy, cs, sn, res, tol_cells, out):
    """out[i] = world point xy[i] lies in a free cell of ``blocked``. Contract: blocked
    C-contiguous bool (H, W), xy float64 (N, 2), out bool (N,); the transform is the map's
    (origin, cos / sin of its yaw, resolution) and ``tol_cells`` its border tolerance in
    cells, as in ``GridMap.world_to_cells``."""
    h, w = blocked.shape
    for i in range(xy.shape[0]):
        r, c = _world_cell(xy[i, 0], xy[i, 1], ox, oy, cs, sn, res, tol_cells, h, w)
        out[i] = r >= 0 and not blocked[r, c]


@njit(cache=True, nogil=True)
def _world_cell(x, y, ox, oy, cs, sn, res, tol_cells, h, w):
    """(row, col) of the world point (x, y) in an (h, w) grid with the map's transform (see
    ``_points_free_kernel``), or (-1, -1) outside it or for a non-finite point."""
    dx = x - ox
    dy = y - oy
    gx = (cs * dx + sn * dy) / res
    gy = (-sn * dx + cs * dy) / res
    r = math.floor(gy + tol_cells)
    c = math.floor(gx + tol_cells)
    if r >= 0 and r < h and c >= 0 and c < w:  # False for NaN
        return int(r), int(c)
    return -1, -1


#: :func:`_min_clearance_d2_kernel`'s result when a point lies outside the map.
_OUTSIDE = -2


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
    """Smallest squared distance (cells^2) below ``best`` (-1: none yet, the whole ring) from
    (r0, c0) to an obstacle of the Chebyshev ring k, over the ring cells whose squared
    distance is not below ``lo2`` (float; nearer cells are known to hold no obstacle); the
    result is ``best`` if none is nearer. Contract: occupied C-contiguous bool (H, W)."""
    h, w = occupied.shape
    kk = k * k
    m_hi = k if best < 0 else min(k, _isqrt_below(best - kk))
    m_lo = int(math.sqrt(max(0.0, lo2 - kk)))  # floor: never above the bound (extra work only)
    for side in range(2):  # 0: the rows r0 -+ k (|dc| = m), 1: the columns c0 -+ k (|dr| = m)
        for m in range(m_lo, (m_hi if side == 0 else min(m_hi, k - 1)) + 1):
            d2 = kk + m * m
            for along in (-m, m):
                for across in (-k, k):
                    r = r0 + (across if side == 0 else along)
                    c = c0 + (along if side == 0 else across)
                    if 0 <= r < h and 0 <= c < w and occupied[r, c] and (best < 0 or d2 < best):
                        best = d2
                if m == 0:
                    break
    return best


@njit(cache=True, nogil=True)
def _min_clearance_d2_kernel(occupied, xy, ox, oy, cs, sn, res, tol_cells, cells):
    """Smallest squared distance (cells^2) from the cell centre of a world point of ``xy``
    (N, 2) to an obstacle centre of ``occupied``; -1 if the map has no obstacle, ``_OUTSIDE``
    if a point is outside the map (or not finite). The cell of a point is
    ``GridMap.world_to_cells``'s (same arithmetic as ``_points_free_kernel``).

    Exact: the first point's Chebyshev rings k = 1, 2, ... are scanned while k^2 < best (a
    cell of ring k is at least k away). After a point, its distance is at least sqrt(best)
    (every nearer cell was scanned), so the next point, ``step`` away, has none nearer than
    sqrt(best) - step: only the cells between that and sqrt(best) are scanned (the same
    cell again is skipped). Contract: occupied C-contiguous bool (H, W), xy float64 (N, 2),
    cells int64 (N, 2) scratch; the transform is the map's (origin, cos / sin of its yaw,
    resolution) and ``tol_cells`` its border tolerance in cells."""
    h, w = occupied.shape
    n = xy.shape[0]
    for i in range(n):
        r, c = _world_cell(xy[i, 0], xy[i, 1], ox, oy, cs, sn, res, tol_cells, h, w)
        if r < 0:
            return _OUTSIDE
        cells[i, 0] = r
        cells[i, 1] = c
    best = -1
    pr = -1
    pc = -1
    for i in range(n):
        r0 = cells[i, 0]
        c0 = cells[i, 1]
        if r0 == pr and c0 == pc:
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
            best = _ring_min_d2(occupied, r0, c0, k, lo2, best)
            k += 1
        pr = r0
        pc = c0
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
            d = _distance_field_cells(window)[rc[:, 0] - r0, rc[:, 1] - c0]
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


def _distance_field_cells(occupied: np.ndarray) -> np.ndarray:
    """Euclidean distance (cells) from each cell centre to the nearest obstacle centre."""
    if not occupied.any():
        return np.full(occupied.shape, np.inf)
    if occupied.all():
        return np.zeros(occupied.shape)
    return ndimage.distance_transform_edt(~occupied)


def disk_dilation(occupied: np.ndarray, radius_cells: float) -> np.ndarray:
    """Binary dilation of ``occupied`` (bool (H, W)) by the disk footprint :func:`_disk` of
    ``radius_cells`` (<= 254), cells outside the map counting as free: the same cells as
    ``scipy.ndimage.binary_dilation(occupied, structure=_disk(radius_cells))``, computed row by
    row (each disk row is an interval of half-width w(dy)): one pass for each cell's distance to
    the nearest obstacle in its row, one for the OR over the disk's rows."""
    disk = _disk(radius_cells)
    r = disk.shape[0] // 2
    if r > 254:
        raise ValueError(f"disk_dilation supports radii up to 254 cells, got {radius_cells}")
    half = (np.abs(np.arange(-r, r + 1))[None, :] * disk - (~disk)).max(axis=1)  # w(dy), -1 none
    occ = np.ascontiguousarray(occupied, dtype=np.bool_)
    near = np.empty(occ.shape, dtype=np.uint8)
    _row_distance_kernel(occ, r + 1, near)
    out = np.empty(occ.shape, dtype=np.bool_)
    _disk_or_kernel(near, half.astype(np.int64), out)
    return out


@njit(cache=True, nogil=True)
def _row_distance_kernel(occ, cap, near):
    """near[r, c] = min(cap, |c - c'|) over obstacles (r, c') of the same row (cap if none).
    Contract: occ C-contiguous bool (H, W), near uint8 (H, W), cap <= 255."""
    h, w = occ.shape
    for r in range(h):
        d = cap
        for c in range(w):
            d = 0 if occ[r, c] else min(d + 1, cap)
            near[r, c] = d
        d = cap
        for c in range(w - 1, -1, -1):
            d = 0 if occ[r, c] else min(d + 1, cap)
            if d < near[r, c]:
                near[r, c] = d


@njit(cache=True, nogil=True)
def _disk_or_kernel(near, half, out):
    """out[r, c] = any over dy of near[r + dy, c] <= half[dy + R] (rows inside the map), where
    half (2R + 1,) holds the disk's half-width per row (-1: empty row). Contract: near uint8
    (H, W), out bool (H, W)."""
    h, w = near.shape
    rr = half.shape[0] // 2
    for r in range(h):
        for c in range(w):
            out[r, c] = False
        for k in range(half.shape[0]):
            q = r + k - rr
            if q < 0 or q >= h or half[k] < 0:
                continue
            lim = half[k]
            for c in range(w):
                if near[q, c] <= lim:
                    out[r, c] = True


def free_labels(blocked: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """int32 (H, W) labels of the 4-connected components of the free cells of ``blocked`` (bool
    (H, W)), 0 on blocked cells, numbered 1, 2, ... in the raster order of each component's first
    cell: the same array as ``scipy.ndimage.label(~blocked)`` (4-connectivity), by a compiled
    two-pass union-find. ``out``: an int32 (H, W) C-contiguous array to fill (a reused buffer)."""
    blocked = np.ascontiguousarray(blocked, dtype=np.bool_)
    if blocked.ndim != 2:
        raise ValueError(f"blocked must be a 2-D grid, got shape {blocked.shape}")
    h, w = blocked.shape
    if out is None:
        out = np.empty((h, w), dtype=np.int32)
    elif out.shape != (h, w) or out.dtype != np.int32 or not out.flags.c_contiguous:
        raise ValueError("out must be a C-contiguous int32 array of the grid's shape")
    # a provisional label per run of free cells at most: <= ceil(W / 2) per row
    parent = np.empty(min(h * w, (h * w + h) // 2) + 2, dtype=np.int32)
    _label_kernel(blocked, out, parent)
    return out


@njit(cache=True, nogil=True)
def _find(parent, x):
    while parent[x] != x:
        parent[x] = parent[parent[x]]  # path halving
        x = parent[x]
    return x


@njit(cache=True, nogil=True)
def _label_kernel(blocked, out, parent):
    """Two-pass 4-connected labelling (see free_labels), run by run: each run of free cells
    in a row takes one provisional label, new when no labelled cell is above it, else the
    smallest root among those above (the others are united with it). Provisional labels
    grow in raster order and a union keeps the smaller root, so a component's root is the label of its first
    cell and roots numbered in increasing order give scipy's numbering. Contract: blocked bool
    (H, W), out int32 (H, W), parent int32 with room for every provisional label + 1."""
    h, w = blocked.shape
    nxt = 1
    for r in range(h):
        c = 0
        while c < w:
            if blocked[r, c]:
                out[r, c] = 0
                c += 1
                continue
            start = c  # a run of free cells [start, c) in row r: one label
            while c < w and not blocked[r, c]:
                c += 1
            lab = 0
            if r > 0:
                prev = 0
                for x in range(start, c):
                    u = out[r - 1, x]
                    if u == 0 or u == prev:
                        continue
                    prev = u
                    a = _find(parent, u)
                    if lab == 0:
                        lab = a
                    elif a != lab:
                        if a < lab:
                            parent[lab] = a
                            lab = a
                        else:
                            parent[a] = lab
            if lab == 0:
                parent[nxt] = nxt
                lab = nxt
                nxt += 1
            for x in range(start, c):
                out[r, x] = lab
    # parent[k] <= k: flattening in increasing order resolves every root, and roots in
    # increasing order are the components in the raster order of their first cells
    count = 0
    for k in range(1, nxt):
        p = parent[k]
        if p == k:
            count += 1
            parent[k] = count
        else:
            parent[k] = parent[p]  # p < k: already the final label of its root
    for r in range(h):
        for c in range(w):
            v = out[r, c]
            if v:
                out[r, c] = parent[v]
    return count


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
        distance_m = _distance_field_cells(occupied) * grid.resolution
        blocked = distance_m <= _with_tolerance(radius_cells) * grid.resolution
    labels = free_labels(blocked)
    return InflatedGrid(grid=grid, radius_m=radius_m, occupied=occupied, blocked=blocked,
                        labels=labels, occupied_threshold=occupied_threshold,
                        unknown_is_obstacle=unknown_is_obstacle, _distance_m=distance_m)


def sample_free_pairs(inflated: InflatedGrid, n: int, seed: int = 0,
                      min_distance_m: float = 0.0,
                      max_tries: int = 100_000) -> list[tuple[tuple[float, float, float],
                                                               tuple[float, float, float]]]:
    """``n`` seeded (start, goal) poses ``(x, y, yaw)`` (metres, radians, map frame) at
    centres of free cells of the largest connected free region, at least
    ``min_distance_m`` apart: benchmark and test scenarios on maps without a .scen file."""
    labels = inflated.labels
    if not (labels > 0).any():
        return []
    biggest = int(np.bincount(labels[labels > 0]).argmax())
    cells = np.argwhere(labels == biggest)
    rng = np.random.default_rng(seed)
    pairs = []
    for _ in range(max_tries):
        if len(pairs) >= n:
            break
        a, b = cells[rng.integers(len(cells), size=2)]
        sa, sb = inflated.grid.cell_to_world(*a), inflated.grid.cell_to_world(*b)
        if math.dist(sa, sb) < min_distance_m:
            continue
        pairs.append(((*sa, float(rng.uniform(-math.pi, math.pi))),
                      (*sb, float(rng.uniform(-math.pi, math.pi)))))
    return pairs
