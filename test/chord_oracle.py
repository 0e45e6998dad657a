"""An exact, slow, independent chord oracle shared by tests (importable from any test: the
root conftest's folder, test/, is on sys.path).

A segment is free iff it meets the CLOSED square ``[r, r+1] x [c, c+1]`` of no blocked cell
and of no cell beyond the grid: Liang-Barsky clipping against every cell of the segment's
bounding box (one cell wider), in exact rational arithmetic (``fractions.Fraction`` of the
float grid coordinates), no traversal and no tolerance. The planner's chord test
(planning/segments.py) is this rule with squares widened by ~1e-8 cells, so a chord it calls
free is free here.
"""
from __future__ import annotations

import math
from fractions import Fraction

import numpy as np


def _meets_closed_square(p0, p1, r: int, c: int) -> bool:
    """Whether the closed segment p0-p1 (Fractions, (row, col)) meets [r, r+1] x [c, c+1]."""
    t0, t1 = Fraction(0), Fraction(1)
    for k, lo, hi in ((0, r, r + 1), (1, c, c + 1)):
        d = p1[k] - p0[k]
        if d == 0:
            if not lo <= p0[k] <= hi:
                return False
            continue
        ta, tb = (lo - p0[k]) / d, (hi - p0[k]) / d
        if ta > tb:
            ta, tb = tb, ta
        t0, t1 = max(t0, ta), min(t1, tb)
        if t0 > t1:
            return False
    return True


def oracle_segment_free(blocked: np.ndarray, a, b) -> bool:
    """Exact: the segment between the grid points ``a`` and ``b`` (``(row_f, col_f)``, cells)
    meets no blocked cell's closed square nor one beyond the grid (False for NaN / inf)."""
    a = (float(a[0]), float(a[1]))
    b = (float(b[0]), float(b[1]))
    if not all(math.isfinite(v) for v in (*a, *b)):
        return False
    p0 = (Fraction(a[0]), Fraction(a[1]))
    p1 = (Fraction(b[0]), Fraction(b[1]))
    h, w = blocked.shape
    r_lo, r_hi = math.floor(min(a[0], b[0])) - 1, math.floor(max(a[0], b[0])) + 1
    c_lo, c_hi = math.floor(min(a[1], b[1])) - 1, math.floor(max(a[1], b[1])) + 1
    for r in range(r_lo, r_hi + 1):
        for c in range(c_lo, c_hi + 1):
            if _meets_closed_square(p0, p1, r, c):
                if not (0 <= r < h and 0 <= c < w) or blocked[r, c]:
                    return False
    return True


def oracle_world_chords_free(blocked: np.ndarray, grid, xy: np.ndarray) -> np.ndarray:
    """bool (N - 1,): :func:`oracle_segment_free` of every chord of the world polyline ``xy``
    (N, 2) metres, taken to grid coordinates by ``grid.world_to_grid``."""
    rc = grid.world_to_grid(np.asarray(xy, dtype=float).reshape(-1, 2))
    return np.array([oracle_segment_free(blocked, rc[i], rc[i + 1]) for i in range(len(rc) - 1)],
                    dtype=bool)
