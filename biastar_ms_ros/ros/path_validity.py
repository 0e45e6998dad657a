"""``is_path_valid``'s check, vectorised: which poses of a path lie on blocked cells.

As Nav2 Jazzy's planner server: the check starts at the pose closest to the robot (when
its pose is known; poses already passed are not checked), and a pose is invalid when it
is outside the map or on a cell the planner treats as blocked (an obstacle or its
inflation in ``occupancy`` mode; a lethal or inscribed cost, ``>= lethal_cost``, in
``costmap`` mode). Non-finite poses are invalid. No ROS imports: positions come in as
arrays (metres, the map frame).
"""
from __future__ import annotations

import numpy as np

from biastar_ms_ros.planning.grid import GridMap

#: ``invalid_pose_indices`` holds at most this many indices (the first ones); the answer
#: ``is_valid`` is exact whatever the path's length.
MAX_REPORTED_INDICES = 100_000


def closest_index(xy: np.ndarray, robot_xy: tuple[float, float] | None) -> int:
    """Index of the pose of ``xy`` ``(N, 2)`` nearest ``robot_xy`` (the first of equals;
    0 when ``robot_xy`` is None or no pose is finite)."""
    if robot_xy is None or len(xy) == 0:
        return 0
    d2 = (xy[:, 0] - robot_xy[0]) ** 2 + (xy[:, 1] - robot_xy[1]) ** 2
    d2 = np.where(np.isfinite(d2), d2, np.inf)
    i = int(np.argmin(d2))
    return i if np.isfinite(d2[i]) else 0


def invalid_poses(grid: GridMap, blocked: np.ndarray, xy: np.ndarray, first: int = 0
                  ) -> np.ndarray:
    """Indices (into ``xy``, ascending, ``>= first``) of the poses that are outside
    ``grid``, not finite, or on a ``blocked`` cell (``blocked``: ``(height, width)`` bool,
    the planner's preparation of ``grid``)."""
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)[first:]
    if len(pts) == 0:
        return np.zeros(0, dtype=np.int64)
    cells, inside = grid.world_to_cells(pts)
    bad = ~inside
    rows, cols = cells[inside, 0].astype(np.intp), cells[inside, 1].astype(np.intp)
    bad[inside] = blocked[rows, cols]
    return np.flatnonzero(bad).astype(np.int64) + int(first)


__all__ = ["MAX_REPORTED_INDICES", "closest_index", "invalid_poses"]
