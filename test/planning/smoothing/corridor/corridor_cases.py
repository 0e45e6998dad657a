"""Maps and checks shared by the corridor tests (not collected: no test_ prefix)."""

from __future__ import annotations

import numpy as np

from biastar_ms_ros.planning.grid import GridMap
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
