"""Unit tests of the RViz markers, biastar_ms_ros.ros.markers (no DDS)."""
from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from visualization_msgs.msg import Marker

from biastar_ms_ros.ros import markers


def test_markers():
    m = markers.points_marker(np.array([[0, 1], [2, 3]], float), "map", Time(), "critical",
                              4, Marker.SPHERE_LIST, 0.1, (1, 0, 0, 1))
    assert m.type == Marker.SPHERE_LIST and m.ns == "critical" and m.id == 4
    assert [(p.x, p.y) for p in m.points] == [(0, 1), (2, 3)]
    assert m.pose.orientation.w == 1.0 and m.color.a == 1.0
    assert markers.delete_all_marker("map", Time()).action == Marker.DELETEALL
    cells = np.arange(200).reshape(100, 2)
    assert len(markers.subsample_cells(cells, 30)) <= 30
    assert len(markers.subsample_cells(cells, 500)) == 100
    assert len(markers.subsample_cells(cells, 0)) == 0
