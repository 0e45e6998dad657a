"""The content key of a map: its geometry and a digest of its cells, once per ``GridMap``.

Two ``GridMap`` objects with the same key hold the same cells in the same place, so a
preparation (inflation, labels, search grid, landmarks) made for one serves the other: a
costmap republished with identical content keeps its prepared state.  The digest is
SHA-256 over the int8 cells (hashlib releases the GIL for large buffers; about 1.5 ns per
cell on the shared machine, see docs/robustness.md), computed once per map object and
remembered while the object lives.  No ROS imports.
"""
from __future__ import annotations

import hashlib
import threading
import weakref

import numpy as np

from .grid import GridMap

__all__ = ["map_key", "same_map"]

_KEYS: "weakref.WeakKeyDictionary[GridMap, tuple]" = weakref.WeakKeyDictionary()
_LOCK = threading.Lock()


def map_key(grid: GridMap) -> tuple:
    """``(width, height, resolution, origin_x, origin_y, origin_yaw, frame_id, digest)`` of
    ``grid`` (cells, metres, radians; ``digest``: 32 bytes of SHA-256 over the cells, row 0
    first).  Computed on the first call for a map object and cached with it."""
    with _LOCK:
        key = _KEYS.get(grid)
    if key is None:
        cells = np.ascontiguousarray(grid.data, dtype=np.int8)
        digest = hashlib.sha256(memoryview(cells).cast("B")).digest()
        key = (grid.width, grid.height, grid.resolution, grid.origin_x, grid.origin_y,
               grid.origin_yaw, grid.frame_id, digest)
        with _LOCK:
            _KEYS[grid] = key
    return key


def same_map(a: GridMap | None, b: GridMap | None) -> bool:
    """Whether two maps (or None) are the same object or have the same geometry and cells."""
    if a is b:
        return True
    if a is None or b is None:
        return False
    return map_key(a) == map_key(b)
