"""Polyline primitives shared by the trajectory helpers and the smoothers.

A polyline is a float ``(K, 2)`` array of vertices. The functions here are unit-agnostic:
lengths are in the units of the points (metres in the map frame, or cells), and every
length argument must be in those same units.

* :func:`cumulative_arc_length` -- arc length from the first vertex to each vertex.
* :func:`split_polyline` -- cut every segment into the fewest equal pieces no longer than
  a given length, originals kept bit-exact (collision checks, minimum-snap pieces,
  corridor pieces).
"""

from __future__ import annotations

import numpy as np


def cumulative_arc_length(points: np.ndarray) -> np.ndarray:
    """Arc length (units of ``points``) from ``points[0]`` to every vertex.

    Args:
        points: ``(K, 2)`` vertices (any K >= 0; reshaped to ``(-1, 2)``).

    Returns:
        ``(K,)`` non-decreasing array starting at 0 (an empty array for K = 0).
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if pts.shape[0] == 0:
        return np.zeros(0)
    return np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))))


def split_polyline(points: np.ndarray, max_piece_length: float,
                   count_slack: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Cut every segment of a polyline into equal pieces no longer than ``max_piece_length``.

    A segment of length L becomes ``max(1, ceil(L / max_piece_length - count_slack))``
    equal pieces (a zero-length segment stays one piece). ``count_slack`` (a number of
    pieces, >= 0) lets a segment a round-off longer than a whole number of pieces keep
    that number: the pieces may then exceed ``max_piece_length`` by a relative
    ``count_slack``; with 0 no piece is longer than ``max_piece_length``.

    Args:
        points: ``(K, 2)`` finite vertices, K >= 2 (units: metres or cells).
        max_piece_length: finite and > 0, in the units of ``points`` (not checked here:
            callers validate it and handle K < 2 themselves).
        count_slack: see above (pieces).

    Returns:
        ``(M + 1, 2)`` points: every original vertex, bit-exact and in order, with the new
        points on the segments between them; and ``(M,)`` int64 index of the original
        segment each of the M pieces lies on (non-decreasing).
    """
    pts = np.asarray(points, dtype=float)
    seg = np.diff(pts, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    n = np.maximum(1, np.ceil(length / max_piece_length - count_slack)).astype(np.int64)
    idx = np.repeat(np.arange(seg.shape[0]), n)
    starts = np.concatenate(([0], np.cumsum(n)[:-1]))
    frac = (np.arange(idx.shape[0]) - starts[idx]) / n[idx]
    out = pts[idx] + frac[:, None] * seg[idx]
    out[starts] = pts[:-1]  # originals bit-exact
    return np.vstack((out, pts[-1:])), idx


__all__ = ["cumulative_arc_length", "split_polyline"]
