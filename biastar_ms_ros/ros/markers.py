"""RViz markers of a plan (``visualization_msgs/Marker``): list markers, the clearing
``DELETEALL`` and a bounded subsample of the expanded cells. Metres, the map frame."""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker


def points_marker(points: np.ndarray, frame_id: str, stamp: Time, ns: str, marker_id: int,
                  marker_type: int, scale: float, rgba: Sequence[float],
                  z: float = 0.0) -> Marker:
    """A list marker (``SPHERE_LIST``, ``CUBE_LIST``, ``POINTS``, ``LINE_STRIP``) through
    ``points`` ``(N, 2)`` metres at height ``z``."""
    m = Marker()
    m.header.frame_id = frame_id
    m.header.stamp = stamp
    m.ns = ns
    m.id = int(marker_id)
    m.type = int(marker_type)
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = float(scale)
    m.color = ColorRGBA(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3]))
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    m.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y in pts]
    return m


def delete_all_marker(frame_id: str, stamp: Time) -> Marker:
    """A ``DELETEALL`` marker (clears the previous plan's markers in RViz)."""
    m = Marker()
    m.header.frame_id = frame_id
    m.header.stamp = stamp
    m.action = Marker.DELETEALL
    return m


def subsample_cells(cells: np.ndarray, max_count: int) -> np.ndarray:
    """At most ``max_count`` rows of ``cells`` (a uniform stride), order kept."""
    cells = np.asarray(cells)
    if max_count <= 0:
        return cells[:0]
    if len(cells) <= max_count:
        return cells
    stride = int(math.ceil(len(cells) / max_count))
    return cells[::stride]


__all__ = ["delete_all_marker", "points_marker", "subsample_cells"]
