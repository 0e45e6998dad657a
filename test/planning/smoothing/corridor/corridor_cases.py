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
