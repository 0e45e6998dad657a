"""Small generated maps shared by tests in several folders (importable from any test: the
root conftest's folder, test/, is on sys.path)."""
from __future__ import annotations

import numpy as np

from biastar_ms_ros.planning.grid import GridMap


def serpentine(size: int, wall_value: int = 100) -> GridMap:
    """A ``size`` x ``size`` map (5 cm cells) of horizontal walls every 4 rows, each open at
    alternate ends: one long winding corridor."""
    data = np.zeros((size, size), np.int8)
    for i, r in enumerate(range(3, size - 3, 4)):
        data[r, :] = wall_value
        if i % 2:
            data[r, :2] = 0
        else:
            data[r, -2:] = 0
    return GridMap(width=size, height=size, resolution=0.05, data=data)
