"""Receding-horizon solve of a long corridor QP: overlapping windows of pieces.

One QP over every piece of a long winding corridor (a maze query: 1,300+ boxes) is large
and its ADMM iterations grow with it.  Here pieces [a, a + W) are solved as one
:class:`~..problem.CorridorQp` whose first four control points (position, velocity,
acceleration and jerk at piece a) are fixed to the previous window's solution and whose
end is free (the goal at rest in the last window); the first half of the window is kept
and the next window starts there.  The pieces keep their times, so the kept pieces join
C3 (the fixed control points encode the derivatives for the same piece time).  The cost
grows linearly with the number of pieces.  Units: as the QP (cells, normalised times).
"""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from ...backend import QpBackend
from ...bernstein import N_COEF
from ...errors import WindowFailure
from ..problem import CorridorQp


def _attempts(qp_options: dict) -> list[dict]:
    """The QP settings to try in turn: as given, then without the acceleration term (OSQP
    ends some windows of narrow boxes 'solved inaccurate' with it)."""
    out = [qp_options]
    if qp_options.get("acceleration_weight", 0.0) > 0.0:
        out.append(dict(qp_options, acceleration_weight=0.0))
    return out


def solve_windows(lo: np.ndarray, hi: np.ndarray, start: np.ndarray, goal: np.ndarray,
                  tn: np.ndarray, seeds: np.ndarray, seed_weights: np.ndarray, vb: float,
                  ab: float, backend: QpBackend, window: int, qp_options: dict,
                  stop_check: Optional[Callable[[], None]] = None) -> tuple[np.ndarray, int]:
    """Control points (M, 8, 2) of the corridor curve of M pieces, solved in windows.

    Args:
        lo, hi: (M, 2) the boxes of the pieces (cells); start, goal: (2,) cells.
        tn: (M,) normalised piece times; seeds (M - 1, 2), seed_weights (M - 1,): the
            junction pull (see :class:`~..problem.CorridorQp`).
        vb, ab: limits per normalised time unit; backend: the QP backend.
        window: pieces per window (>= 2); qp_options: further keyword arguments of
            :class:`~..problem.CorridorQp` (junction_weight, limit polygons).
        stop_check: called before every window (raises to stop).

    Returns (control points, QP solves).  Raises :class:`WindowFailure`.
    """
    m = int(tn.shape[0])
    w = max(int(window), 2)
    out = np.empty((m, N_COEF, 2))
    first = np.asarray(start, dtype=float)
    a, solves = 0, 0
    while a < m:
        if stop_check is not None:
            stop_check()
        b = min(m, a + w)
        last = b == m
        ok, status = False, ""
        for opts in _attempts(qp_options):
            qp = CorridorQp(lo[a:b], hi[a:b], first, goal if last else None, vb, ab, backend,
                            seeds=seeds[a:b - 1], seed_weights=seed_weights[a:b - 1], **opts)
            ok, status, ctrl = qp.solve(tn[a:b])
            solves += qp.solves
            if ok:
                break
        if not ok:
            raise WindowFailure(f"window of pieces {a}..{b - 1} of {m} not solved ({status})")
        keep = b - a if last else max(1, (b - a) // 2)
        out[a:a + keep] = ctrl[:keep]
        if not last:
            first = ctrl[keep, :4].copy()
        a += keep
    return out, solves
