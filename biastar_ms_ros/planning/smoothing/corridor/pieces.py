"""The pieces of the corridor smoother: box chain -> the polyline the Bezier pieces follow.

Boxes are inclusive cell ranges (r0, r1, c0, c1) (see :mod:`.boxes`); points are
cell coordinates (row_f, col_f) of the grid frame.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ...polyline import split_polyline


def merge_boxes(boxes: np.ndarray) -> np.ndarray:
    """Drop every box whose neighbours already overlap (by at least one cell): the chain
    stays connected from the first box to the last, with fewer, larger boxes."""
    b = np.ascontiguousarray(np.asarray(boxes), dtype=np.int64).reshape(-1, 4)
    out = np.empty_like(b)
    return out[:_merge_kernel(b, out)].copy()


@njit(cache=True)
def _merge_kernel(boxes, out):
    """Compiled body of :func:`merge_boxes`: the kept boxes into out (a stack); returns
    their count.  The caller checks the shapes ((B, 4) int64 both)."""
    k = 0
    for i in range(boxes.shape[0]):
        while k >= 2 and _overlap(out[k - 2], boxes[i]):
            k -= 1
        for c in range(4):
            out[k, c] = boxes[i, c]
        k += 1
    return k


@njit(cache=True)
def _overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two inclusive cell ranges share at least one cell."""
    return max(a[0], b[0]) <= min(a[1], b[1]) and max(a[2], b[2]) <= min(a[3], b[3])


def box_junctions(boxes: np.ndarray, goal_rc: np.ndarray) -> np.ndarray:
    """(B, 2) points (row_f, col_f): the centre of the intersection of boxes i and i+1, and
    the goal last; the segment from each to the next lies in one box (boxes are convex)."""
    a, b = boxes[:-1], boxes[1:]
    r = 0.5 * (np.maximum(a[:, 0], b[:, 0]) + np.minimum(a[:, 1], b[:, 1]) + 1)
    c = 0.5 * (np.maximum(a[:, 2], b[:, 2]) + np.minimum(a[:, 3], b[:, 3]) + 1)
    return np.vstack((np.column_stack((r, c)), np.asarray(goal_rc, dtype=float)[None, :]))


def piece_polyline(joints_rc: np.ndarray, start_rc: np.ndarray, box_of_joint: np.ndarray,
                   piece_cells: float) -> tuple[np.ndarray, np.ndarray]:
    """Split the box stretches (start -> joints[0] -> joints[1] ...) into pieces no longer
    than ``piece_cells`` (a round-off of 1e-9 piece allowed); returns (path (M + 1, 2)
    cells, box index (M,))."""
    pts = np.vstack((start_rc[None, :], joints_rc))
    path, seg = split_polyline(pts, piece_cells, count_slack=1e-9)
    return path, box_of_joint[seg]


def drop_empty_pieces(path: np.ndarray, piece_box: np.ndarray, eps: float):
    """Merge pieces of (almost) zero length into their neighbour (a joint at a vertex)."""
    seg = np.hypot(*np.diff(path, axis=0).T)
    keep = seg > eps
    if keep.all():
        return path, piece_box
    if not keep.any():
        return path[[0, -1]], piece_box[:1]
    pts = [path[0]]
    boxes = []
    for i in np.nonzero(keep)[0]:
        pts.append(path[i + 1])
        boxes.append(piece_box[i])
    pts[-1] = path[-1]
    return np.array(pts), np.array(boxes, dtype=np.int64)
