"""Grid map model: occupancy classification, world <-> cell transforms, the movement rule.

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

The stages built on the map live next to it: :mod:`.inflation` (the robot's protection
radius, :class:`~.inflation.InflatedGrid`), :mod:`.clearance` (distances to obstacles),
:mod:`.labels` (connected free regions); polyline lengths are :mod:`.polyline`'s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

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
        """Cells ``(N, 2)`` ``(row, col)`` -> world points of their centres, metres (the
        values of :meth:`grid_to_world` of ``cells + 0.5``: one compiled pass,
        :func:`_cells_to_world_kernel`)."""
        rc = np.ascontiguousarray(np.asarray(cells, dtype=float).reshape(-1, 2))
        out = np.empty(rc.shape)
        _cells_to_world_kernel(rc, float(self.origin_x), float(self.origin_y),
                               float(self._cos), float(self._sin), float(self.resolution), out)
        return out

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

    def cell_transform(self) -> tuple[float, float, float, float, float, float]:
        """The transform as the scalars :func:`world_cell` takes: ``(origin_x, origin_y,
        cos(yaw), sin(yaw), resolution, BORDER_TOLERANCE_M / resolution)`` (metres,
        metres, -, -, metres per cell, cells)."""
        return (self.origin_x, self.origin_y, self._cos, self._sin, self.resolution,
                BORDER_TOLERANCE_M / self.resolution)

    def world_to_cell(self, x: float, y: float) -> tuple[int, int] | None:
        """Cell ``(row, col)`` containing the world point, or None outside the map (or not
        finite): :meth:`world_to_cells`'s arithmetic on one point, in Python floats (the same
        IEEE operations in the same order, without the arrays)."""
        dx = float(x) - self.origin_x
        dy = float(y) - self.origin_y
        cs, sn = float(self._cos), float(self._sin)
        tol = BORDER_TOLERANCE_M / self.resolution
        try:
            gx = (cs * dx + sn * dy) / self.resolution
            gy = (-sn * dx + cs * dy) / self.resolution
            r, c = math.floor(gy + tol), math.floor(gx + tol)
        except (OverflowError, ValueError):  # inf or NaN
            return None
        if 0 <= r < self.height and 0 <= c < self.width:
            return r, c
        return None



@njit(cache=True, nogil=True)
def _occupied_kernel(data, threshold, unknown_is_obstacle, out):
    """out = (data >= threshold) | (unknown_is_obstacle & (data < 0)), one pass. Contract:
    data int8 (H, W) C-contiguous, out bool (H, W)."""
    h, w = data.shape
    for r in range(h):
        for c in range(w):
            v = data[r, c]
            out[r, c] = v >= threshold or (unknown_is_obstacle and v < 0)


def as_world_points(xy: np.ndarray) -> np.ndarray:
    """World points as C-contiguous float64 (N, 2); ValueError for another shape."""
    arr = np.asarray(xy, dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, 2))
    if arr.ndim == 1 and arr.shape[0] == 2:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"points must have shape (N, 2), got {arr.shape}")
    return np.ascontiguousarray(arr)


@njit(cache=True, nogil=True)
def world_cell(x, y, ox, oy, cs, sn, res, tol_cells, h, w):
    """(row, col) of the world point (x, y) in an (h, w) grid, or (-1, -1) outside it or for a
    non-finite point: :meth:`GridMap.world_to_cells`'s half-open rule in compiled form, for
    kernels that take the map's transform as scalars (origin ``ox, oy`` in metres, ``cs, sn``
    the cos / sin of its yaw, ``res`` metres per cell, ``tol_cells`` =
    :data:`BORDER_TOLERANCE_M` / ``res``)."""
    dx = x - ox
    dy = y - oy
    gx = (cs * dx + sn * dy) / res
    gy = (-sn * dx + cs * dy) / res
    r = math.floor(gy + tol_cells)
    c = math.floor(gx + tol_cells)
    if r >= 0 and r < h and c >= 0 and c < w:  # False for NaN
        return int(r), int(c)
    return -1, -1



@njit(cache=True, nogil=True)
def _cells_to_world_kernel(rc, ox, oy, cs, sn, res, out):
    """out[i] = the centre of cell rc[i] = (row, col) in the world, metres, with
    :meth:`GridMap.grid_to_world`'s operations in its order: gx = (col + 0.5) res,
    gy = (row + 0.5) res, x = ox + cs gx - sn gy, y = oy + sn gx + cs gy (the same values).
    Contract: rc, out (N, 2) float64."""
    for i in range(rc.shape[0]):
        gx = (rc[i, 1] + 0.5) * res
        gy = (rc[i, 0] + 0.5) * res
        out[i, 0] = ox + cs * gx - sn * gy
        out[i, 1] = oy + sn * gx + cs * gy
