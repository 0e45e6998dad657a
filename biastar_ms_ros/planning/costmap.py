"""Nav2-style costmaps: make one from a map_server map, and read one for planning.

Values are those of a Nav2 costmap published as ``nav_msgs/OccupancyGrid``
(nav2_costmap_2d's publisher translation of its 0..255 costs):

* ``0`` free, ``1..98`` a cost, ``99`` inscribed (the robot's footprint would touch an
  obstacle), ``100`` lethal (an obstacle), ``-1`` unknown.

:func:`inflate_to_costmap` is the inflation layer's rule (exponential decay):
a cell at distance ``d`` (metres, cell centre to the nearest obstacle cell centre) gets
lethal at ``d = 0``, inscribed for ``d <= inscribed_radius_m``, and for
``inscribed_radius_m < d <= inflation_radius_m`` the cost
``floor(252 * exp(-cost_scaling_factor * (d - inscribed_radius_m)))`` on Nav2's
0..252 scale, translated to 1..98 as the costmap publisher does
(``1 + 97 * (c - 1) // 251``; 0 stays free). Unknown cells stay unknown unless they
are inscribed or lethal (Nav2's ``inflate_unknown: false``).

:func:`cost_layers` is what the planner reads in ``map_kind: costmap`` mode: cells
``>= lethal_cost`` (and unknown ones, per policy) are blocked; every other cell has the
edge-cost multiplier ``m = 1 + cost_weight * value / 100`` (unknown traversable
cells count as 0), so a move of length ``L`` cells between cells ``u`` and ``v``
costs ``L * (m[u] + m[v]) / 2`` (like Smac's ``cost_travel_multiplier``).
"""
from __future__ import annotations

import math

import numpy as np

from .clearance import distance_field_cells
from .grid import DEFAULT_OCCUPIED_THRESHOLD, GridMap
from .multipliers import TABLE_SIZE, Coded

#: OccupancyGrid values of a Nav2 costmap.
FREE, INSCRIBED, LETHAL, UNKNOWN = 0, 99, 100, -1
#: Nav2's internal scale: the largest cost that is not an obstacle (253 = inscribed).
_NAV2_MAX_NON_OBSTACLE = 252
#: nav2_bringup's inflation parameters (metres, 1/metre).
DEFAULT_INFLATION_RADIUS_M = 0.55
DEFAULT_COST_SCALING_FACTOR = 3.0


def inflation_costs(distance_m: np.ndarray, inscribed_radius_m: float,
                    inflation_radius_m: float, cost_scaling_factor: float) -> np.ndarray:
    """Costmap values (int8, OccupancyGrid scale) of cells at ``distance_m`` metres from the
    nearest obstacle cell centre (0 = the obstacle itself; ``inf`` = no obstacle)."""
    d = np.asarray(distance_m, dtype=np.float64)
    out = np.zeros(d.shape, np.int8)
    decay = (d > inscribed_radius_m) & (d <= inflation_radius_m)
    nav2 = np.floor(_NAV2_MAX_NON_OBSTACLE
                    * np.exp(-cost_scaling_factor * (d[decay] - inscribed_radius_m)))
    nav2 = nav2.astype(np.int64)
    out[decay] = np.where(nav2 > 0, 1 + (97 * (nav2 - 1)) // 251, 0)
    out[d <= inscribed_radius_m] = INSCRIBED
    out[d == 0.0] = LETHAL
    return out


def inflate_to_costmap(grid: GridMap, inscribed_radius_m: float,
                       inflation_radius_m: float = DEFAULT_INFLATION_RADIUS_M,
                       cost_scaling_factor: float = DEFAULT_COST_SCALING_FACTOR,
                       occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> GridMap:
    """The Nav2-style costmap of a map_server map (see the module docstring).

    Obstacles are cells ``>= occupied_threshold``; unknown cells are not obstacles and
    stay unknown unless within ``inscribed_radius_m``. Same geometry and frame as ``grid``.

    Raises:
        ValueError: a radius is negative or not finite, the inflation radius is below the
            inscribed radius, or the scaling factor is not finite and > 0.
    """
    for name, v in (("inscribed_radius_m", inscribed_radius_m),
                    ("inflation_radius_m", inflation_radius_m)):
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"{name} must be finite and >= 0, got {v}")
    if inflation_radius_m < inscribed_radius_m:
        raise ValueError(f"inflation_radius_m {inflation_radius_m} is below the inscribed "
                         f"radius {inscribed_radius_m}")
    if not (math.isfinite(cost_scaling_factor) and cost_scaling_factor > 0.0):
        raise ValueError(f"cost_scaling_factor must be finite and > 0, "
                         f"got {cost_scaling_factor}")
    obstacle = grid.occupied(occupied_threshold, unknown_is_obstacle=False)
    distance_m = distance_field_cells(obstacle) * grid.resolution
    costs = inflation_costs(distance_m, inscribed_radius_m, inflation_radius_m,
                            cost_scaling_factor)
    unknown = (grid.data < 0) & (costs < INSCRIBED)
    costs[unknown] = UNKNOWN
    return GridMap(width=grid.width, height=grid.height, resolution=grid.resolution,
                   origin_x=grid.origin_x, origin_y=grid.origin_y, origin_yaw=grid.origin_yaw,
                   data=costs, frame_id=grid.frame_id)


class CostLayers:
    """The blocked mask and the edge-cost multiplier of one costmap (``(H, W)`` arrays).

    ``blocked`` (bool) and ``labels`` (int32, a buffer the caller fills with the connected
    components) are owned by this object and rewritten in place by :func:`cost_layers` when
    it is passed as ``reuse``.  The multiplier is kept coded, 0 bytes per cell of its own:
    :attr:`coded` is ``table[codes]`` with ``codes`` the costmap's own cells (a read-only
    uint8 view of the map's int8 data) and ``table`` float64 (256,), >= 1, 1.0 on blocked
    and unknown values; :attr:`multiplier` makes the float64 (H, W) grid from them.
    """

    def __init__(self, shape: tuple[int, int]) -> None:
        self.blocked = np.empty(shape, np.bool_)
        self.labels = np.empty(shape, np.int32)
        self.codes: np.ndarray = np.zeros(shape, np.uint8)
        self.table: np.ndarray = np.ones(TABLE_SIZE)

    @property
    def shape(self) -> tuple[int, int]:
        return self.blocked.shape  # type: ignore[return-value]

    @property
    def coded(self) -> Coded:
        """The multipliers as a :class:`~.multipliers.Coded` grid (no copy)."""
        return Coded(self.codes, self.table)

    @property
    def multiplier(self) -> np.ndarray:
        """A new float64 (H, W) array of the multipliers (>= 1; 1 on blocked cells): 8 B per
        cell, for callers that want the float grid (the planner reads :attr:`coded`)."""
        return self.table[self.codes]


def cost_layers(grid: GridMap, lethal_cost: int, cost_weight: float,
                unknown_is_obstacle: bool = True, reuse: CostLayers | None = None
                ) -> CostLayers:
    """Blocked mask and multiplier ``m = 1 + cost_weight * value / 100`` of a costmap (coded:
    the table of the 256 byte values, indexed by the map's own cells).

    ``reuse``: layers of a map of the same size whose arrays may be overwritten (no
    allocation then); otherwise new ones are made.

    Raises:
        ValueError: ``lethal_cost`` not in 1..100 or ``cost_weight`` not finite and >= 0.
    """
    if isinstance(lethal_cost, bool) or not (isinstance(lethal_cost, (int, np.integer))
                                             and 1 <= lethal_cost <= 100):
        raise ValueError(f"lethal_cost must be an integer in 1..100, got {lethal_cost!r}")
    if not (math.isfinite(cost_weight) and cost_weight >= 0.0):
        raise ValueError(f"cost_weight must be finite and >= 0, got {cost_weight!r}")
    shape = (grid.height, grid.width)
    out = reuse if reuse is not None and reuse.shape == shape else CostLayers(shape)
    # One pass per layer: lookup tables indexed by the cell's byte (-1 is byte 255).
    values = np.arange(256, dtype=np.int64)
    values[values > 127] -= 256  # the int8 value of each byte
    lethal = values >= lethal_cost
    unknown = values < 0
    blocked_table = lethal | unknown if unknown_is_obstacle else lethal
    mult_table = np.where(blocked_table | unknown, 1.0, 1.0 + cost_weight * values / 100.0)
    codes = grid.data.view(np.uint8)
    np.take(blocked_table, codes, out=out.blocked, mode="clip")  # codes are 0..255: in range
    out.codes = codes if not codes.flags.writeable else codes.copy()
    out.codes.setflags(write=False)
    out.table = mult_table.astype(np.float64)
    out.table.setflags(write=False)
    return out


__all__ = ["CostLayers", "DEFAULT_COST_SCALING_FACTOR", "DEFAULT_INFLATION_RADIUS_M",
           "INSCRIBED", "LETHAL", "cost_layers", "inflate_to_costmap", "inflation_costs"]
