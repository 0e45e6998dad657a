"""Maps and checks shared by the corridor tests (not collected: no test_ prefix)."""

from __future__ import annotations

import numpy as np

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.smoothing.bernstein import BEZIER_TO_POWER
from biastar_ms_ros.planning.trajectory import Limits


RES = 0.05


LIM = Limits(0.5, 0.5)


def room(height: int = 60, width: int = 80) -> GridMap:
    """A walled room with a block in the middle and a pillar (cells, 5 cm)."""
    data = np.zeros((height, width), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    data[20:40, 30:45] = 100
    data[10:14, 60:64] = 100
    return GridMap(width=width, height=height, resolution=RES, data=data)


def in_box_rc(p: np.ndarray, box: np.ndarray) -> np.ndarray:
    r0, r1, c0, c1 = box
    return (p[:, 0] >= r0) & (p[:, 0] <= r1 + 1) & (p[:, 1] >= c0) & (p[:, 1] <= c1 + 1)


def comb_maze(walls: int = 110):
    """A comb of ``walls`` one-cell walls, alternately open at the top and at the bottom
    (3-cell gaps), 12 rows high, 5 cm cells, and the serpentine polyline through it (cell
    coordinates row_f, col_f): a long winding corridor of > 200 boxes."""
    height, width = 12, 4 * walls + 4
    data = np.zeros((height, width), dtype=np.int8)
    pts = [(1.5, 0.5)]
    for k in range(walls):
        col = 4 * k + 2
        if k % 2 == 0:
            data[3:, col] = 100
            row, nxt = 1.5, 10.5
        else:
            data[:9, col] = 100
            row, nxt = 10.5, 1.5
        pts.append((row, col + 2.5))
        pts.append((nxt, col + 2.5) if k < walls - 1 else (row, col + 2.5 + 1.0))
    return GridMap(width=width, height=height, resolution=RES, data=data), np.array(pts)


def _retime_args_of(plan) -> tuple[tuple, dict]:
    """The arguments the corridor passes to retime_curve while ``plan()`` runs (spied)."""
    from biastar_ms_ros.planning.smoothing.corridor import smoother as corr

    got = {}
    real = corr.retime_curve

    def spy(*a, **k):
        got["args"] = (a, k)
        return real(*a, **k)

    corr.retime_curve = spy
    try:
        plan()
    finally:
        corr.retime_curve = real
    return got["args"]


def _two_bulges() -> tuple[tuple, dict]:
    """Two rest-to-rest-like pieces bulging toward the edges of boxes 0.01 cells around
    them, v = a = 5 cells: cut to 64 and 32 retimed pieces (max_level 6), some levels
    raised twice in one round (out of the box and over a limit)."""
    p0, p1 = np.array([0.0, 0.0]), np.array([40.0, 0.0])
    ctrl = np.array([[p0, p0, p0, p0, [20.0, 6.0], [38.0, 0.0], [39.0, 0.0], p1],
                     [p1, [41.0, 0.0], [42.0, 0.0], p1, p1 + [10.0, 6.0], p1 + [20.0, 0.0],
                      p1 + [20.0, 0.0], p1 + [20.0, 0.0]]])
    basis = np.vander(np.linspace(0.0, 1.0, 20001), 8, increasing=True)
    xy = [np.matmul(basis, np.matmul(BEZIER_TO_POWER, c)) for c in ctrl]
    lo = np.array([q.min(axis=0) - 0.01 for q in xy])
    hi = np.array([q.max(axis=0) + 0.01 for q in xy])
    return (ctrl, lo, hi, 5.0, 5.0, 0.5), dict(fit_tol=0.01, tol=0.0, max_level=6)


def retime_case(which: str) -> tuple[tuple, dict]:
    """The ``retime_curve`` arguments (positional, keyword) of a named retiming case:
    ``"comb"``, the winding comb of > 200 boxes (30 walls) as the corridor retimes it;
    ``"room"``, the room case whose pieces a planner with ramp fraction 0.7 cuts into 16;
    ``"two_bulges"``, the two hand-made bulging pieces of :func:`_two_bulges`."""
    from biastar_ms_ros.planning.inflation import inflate
    from biastar_ms_ros.planning.planner import Planner, PlannerConfig
    from biastar_ms_ros.planning.smoothing.corridor import smoother as corr

    if which == "two_bulges":
        return _two_bulges()
    if which == "comb":
        grid, pts_rc = comb_maze(30)
        inflated = inflate(grid, 0.0)
        return _retime_args_of(lambda: corr.corridor_trajectory(
            grid.grid_to_world(pts_rc), inflated, LIM))
    if which == "room":
        grid = room()
        planner = Planner(PlannerConfig(robot_radius_m=0.1, smoother="corridor",
                                        max_velocity=0.5, max_acceleration=0.5,
                                        corridor_ramp_fraction=0.7))
        return _retime_args_of(lambda: planner.plan(grid, grid.cell_to_world(50, 10),
                                                    grid.cell_to_world(8, 70)))
    raise ValueError(f"unknown retiming case {which!r}")
