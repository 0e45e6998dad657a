"""The safe corridor: axis-aligned boxes of free cells along a polyline (compiled).

For each segment between consecutive critical nodes (Liu et al. 2017, safe flight
corridors; Gao et al. 2018): walk the cells the segment crosses (an exact cell traversal,
Amanatides & Woo), and keep extending one box, the bounding box of the cells crossed so
far, while every cell of it is free; when the next cell would bring a blocked cell into
the box, the box ends at the point where the segment enters that cell and a new box
starts with the last two cells crossed (so consecutive boxes share at least one cell).
A segment that a single box contains gets one box; a diagonal one past obstacles gets as
many as it needs.  Then every box grows greedily, one row or column at a time in the four
directions in turn, while it stays free, up to ``max_growth_cells`` per side.

Frames and units: cell coordinates ``(row_f, col_f)`` as ``GridMap.world_to_grid`` gives
them (cell (r, c) covers [r, r+1) x [c, c+1)); a box is the inclusive cell range
``(r0, r1, c0, c1)``, i.e. the closed region [r0, r1 + 1] x [c0, c1 + 1].

The kernels are compiled with numba and do not check bounds: :func:`corridor_boxes`
validates its inputs first and is the only caller.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..errors import CorridorError

#: Most cells one segment of the polyline may cross (bounds the walk; a longer segment is
#: rejected by :func:`corridor_boxes`).
MAX_SEGMENT_CELLS = 1 << 22


@njit(cache=True)
def _rect_free(blocked, r0, r1, c0, c1):
    """All cells of the inclusive range free (in bounds: the caller checks)."""
    for r in range(r0, r1 + 1):
        for c in range(c0, c1 + 1):
            if blocked[r, c]:
                return False
    return True


@njit(cache=True)
def _walk_segments(blocked, pts, boxes, joints, owner):
    """Seed boxes along the polyline ``pts`` (K, 2) (row_f, col_f), every vertex in a free
    cell and every segment free under the supercover rule.

    Writes box i as ``boxes[i] = (r0, r1, c0, c1)``, the point where box i ends (the entry
    point into the next box; the last one is the goal) to ``joints[i]`` and the segment it
    belongs to to ``owner[i]``.  Returns the number of boxes, or -1 if the arrays are too
    small, -2 if a segment crosses a blocked cell.
    """
    h, w = blocked.shape
    cap = boxes.shape[0]
    n = 0
    for s in range(pts.shape[0] - 1):
        r_a, c_a = pts[s, 0], pts[s, 1]
        r_b, c_b = pts[s + 1, 0], pts[s + 1, 1]
        r = int(math.floor(r_a))
        c = int(math.floor(c_a))
        r_end = int(math.floor(r_b))
        c_end = int(math.floor(c_b))
        dr, dc = r_b - r_a, c_b - c_a
        step_r = 1 if dr > 0 else -1
        step_c = 1 if dc > 0 else -1
        inf = 1e300
        if dr != 0.0:
            t_max_r = ((r + (1 if dr > 0 else 0)) - r_a) / dr
            t_delta_r = abs(1.0 / dr)
        else:
            t_max_r, t_delta_r = inf, inf
        if dc != 0.0:
            t_max_c = ((c + (1 if dc > 0 else 0)) - c_a) / dc
            t_delta_c = abs(1.0 / dc)
        else:
            t_max_c, t_delta_c = inf, inf
        b0, b1, e0, e1 = r, r, c, c  # the open box (rows b0..b1, cols e0..e1)
        prev_r, prev_c = r, c
        steps = 0
        while (r != r_end or c != c_end) and steps < (1 << 22):
            steps += 1
            if t_max_r < t_max_c - 1e-12:
                t = t_max_r
                r += step_r
                t_max_r += t_delta_r
            elif t_max_c < t_max_r - 1e-12:
                t = t_max_c
                c += step_c
                t_max_c += t_delta_c
            else:  # through a corner: both at once
                t = t_max_r
                r += step_r
                c += step_c
                t_max_r += t_delta_r
                t_max_c += t_delta_c
            if t > 1.0:  # rounding at the far end
                break
            if r < 0 or r >= h or c < 0 or c >= w or blocked[r, c]:
                return -2
            nb0, nb1 = min(b0, r), max(b1, r)
            ne0, ne1 = min(e0, c), max(e1, c)
            ok = True
            if nb0 < b0 or nb1 > b1:  # a new row
                rr = nb0 if nb0 < b0 else nb1
                ok = _rect_free(blocked, rr, rr, ne0, ne1)
            if ok and (ne0 < e0 or ne1 > e1):  # a new column
                cc = ne0 if ne0 < e0 else ne1
                ok = _rect_free(blocked, nb0, nb1, cc, cc)
            if ok:
                b0, b1, e0, e1 = nb0, nb1, ne0, ne1
            else:  # close the box where the segment enters (r, c); restart from the last two
                if n >= cap:
                    return -1
                boxes[n, 0], boxes[n, 1], boxes[n, 2], boxes[n, 3] = b0, b1, e0, e1
                joints[n, 0] = r_a + t * dr
                joints[n, 1] = c_a + t * dc
                owner[n] = s
                n += 1
                b0, b1 = min(prev_r, r), max(prev_r, r)
                e0, e1 = min(prev_c, c), max(prev_c, c)
                if not _rect_free(blocked, b0, b1, e0, e1):
                    b0, b1, e0, e1 = r, r, c, c
            prev_r, prev_c = r, c
        if n >= cap:
            return -1
        boxes[n, 0], boxes[n, 1], boxes[n, 2], boxes[n, 3] = b0, b1, e0, e1
        joints[n, 0] = r_b
        joints[n, 1] = c_b
        owner[n] = s
        n += 1
    return n


@njit(cache=True)
def _grow_boxes(blocked, boxes, n, max_growth):
    """Grow boxes[:n] in place, greedy in the four directions in turn (one row or column
    per move), while free and within ``max_growth`` cells of the seed per side."""
    h, w = blocked.shape
    for i in range(n):
        r0, r1, c0, c1 = boxes[i, 0], boxes[i, 1], boxes[i, 2], boxes[i, 3]
        s0, s1, t0, t1 = r0, r1, c0, c1
        alive = np.ones(4, dtype=np.bool_)
        while alive[0] or alive[1] or alive[2] or alive[3]:
            if alive[0]:
                if r0 > 0 and s0 - r0 < max_growth and _rect_free(blocked, r0 - 1, r0 - 1, c0, c1):
                    r0 -= 1
                else:
                    alive[0] = False
            if alive[1]:
                if r1 < h - 1 and r1 - s1 < max_growth and _rect_free(blocked, r1 + 1, r1 + 1, c0, c1):
                    r1 += 1
                else:
                    alive[1] = False
            if alive[2]:
                if c0 > 0 and t0 - c0 < max_growth and _rect_free(blocked, r0, r1, c0 - 1, c0 - 1):
                    c0 -= 1
                else:
                    alive[2] = False
            if alive[3]:
                if c1 < w - 1 and c1 - t1 < max_growth and _rect_free(blocked, r0, r1, c1 + 1, c1 + 1):
                    c1 += 1
                else:
                    alive[3] = False
        boxes[i, 0], boxes[i, 1], boxes[i, 2], boxes[i, 3] = r0, r1, c0, c1


def corridor_boxes(blocked: np.ndarray, points_rc: np.ndarray,
                   max_growth_cells: int = 16) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Boxes of free cells along a polyline.

    Args:
        blocked: bool (H, W), True where the inflated grid is blocked.
        points_rc: (K, 2) polyline vertices in cell coordinates (row_f, col_f), K >= 2;
            every vertex in a free cell of the map, every segment free (supercover).
        max_growth_cells: how far (cells) a box may grow past its seed on each side.

    Returns (boxes (M, 4) int64 inclusive (r0, r1, c0, c1), joints (M, 2) float: where box
    i ends along the polyline (the last one is the last vertex), owner (M,) int64: the
    segment of box i).  Consecutive boxes share at least one cell.  Raises
    :class:`CorridorError` when a segment crosses a blocked cell or leaves the map.
    """
    blocked = np.ascontiguousarray(blocked, dtype=np.bool_)
    pts = np.ascontiguousarray(points_rc, dtype=np.float64)
    if blocked.ndim != 2 or blocked.size == 0:
        raise CorridorError("blocked must be a non-empty 2-D array")
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2 or not np.isfinite(pts).all():
        raise CorridorError("points must be (K >= 2, 2) finite cell coordinates")
    h, w = blocked.shape
    cells = np.floor(pts).astype(np.int64)
    if (cells[:, 0] < 0).any() or (cells[:, 0] >= h).any() or (cells[:, 1] < 0).any() \
            or (cells[:, 1] >= w).any():
        raise CorridorError("a polyline vertex is outside the map")
    if blocked[cells[:, 0], cells[:, 1]].any():
        raise CorridorError("a polyline vertex is in a blocked cell")
    spans = np.abs(np.diff(cells, axis=0)).sum(axis=1)
    if (spans > MAX_SEGMENT_CELLS).any():
        raise CorridorError(f"a segment crosses more than {MAX_SEGMENT_CELLS} cells")
    growth = int(max_growth_cells)
    if growth < 0:
        raise CorridorError("max_growth_cells must be >= 0")
    cap = int(spans.sum()) + pts.shape[0] + 1  # at most one box per cell crossed
    boxes = np.zeros((cap, 4), dtype=np.int64)
    joints = np.zeros((cap, 2), dtype=np.float64)
    owner = np.zeros(cap, dtype=np.int64)
    n = _walk_segments(blocked, pts, boxes, joints, owner)
    if n == -2:
        raise CorridorError("a segment of the polyline crosses a blocked cell")
    if n < 0:  # pragma: no cover - cap is an upper bound
        raise CorridorError("internal: box buffer too small")
    _grow_boxes(blocked, boxes, n, growth)
    return boxes[:n].copy(), joints[:n].copy(), owner[:n].copy()
