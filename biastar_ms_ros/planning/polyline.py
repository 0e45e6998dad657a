"""Polyline helpers, the one home of each: every stage imports them from here.

A polyline is a float ``(K, 2)`` array of vertices. The functions here are unit-agnostic:
lengths are in the units of the points (metres in the map frame, or cells for a cell path
``(row, col)``), and every length argument must be in those same units; yaw is in radians,
counter-clockwise from +x of the points' frame.

* :func:`path_length` -- the one polyline length (cell paths in cells, world paths in m).
* :func:`cumulative_arc_length` -- arc length from the first vertex to each vertex.
* :func:`split_polyline` -- cut every segment into the fewest equal pieces no longer than
  a given length, originals kept bit-exact (collision checks, minimum-snap pieces,
  corridor pieces); :func:`densify_polyline` -- its vertices, validated.
* :func:`as_points`, :func:`remove_duplicate_points`, :func:`merge_collinear_points` --
  validation and clean-up of a smoother's input.
* :func:`headings` -- the one yaw-along-a-path rule (planner results and ROS paths).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Consecutive points closer than this (metres) are treated as duplicates.
DUPLICATE_EPS_M = 1e-9


def path_length(path: np.ndarray) -> float:
    """Length of a polyline of cells or points ``(N, 2)``, in the input's units (0 for
    fewer than two vertices)."""
    path = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(path) < 2:
        return 0.0
    return float(np.hypot(*np.diff(path, axis=0).T).sum())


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


def as_points(points: np.ndarray) -> np.ndarray:
    """Validate and return ``points`` as a float (K, 2) array (metres).

    Raises ``ValueError`` for a wrong shape, no points, or non-finite values.
    """
    arr = np.asarray(points, dtype=float)
    if arr.ndim == 1 and arr.shape[0] == 2:
        arr = arr.reshape(1, 2)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] == 0:
        raise ValueError(f"points must have shape (K, 2) with K >= 1, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError("points contain NaN or inf")
    return arr


def remove_duplicate_points(points: np.ndarray, eps_m: float = DUPLICATE_EPS_M) -> np.ndarray:
    """Drop consecutive points closer than ``eps_m`` metres to the previously kept one.

    The first point is always kept and the last input point is always the last output
    point (it replaces the previously kept point if the two are closer than ``eps_m``,
    unless that point is the first one), so start and goal are preserved exactly.
    """
    pts = as_points(points)
    if pts.shape[0] > 1 and (np.hypot(*np.diff(pts, axis=0).T) > eps_m).all():
        return pts.copy()  # fast path: no duplicates at all
    kept = [pts[0]]
    for p in pts[1:]:
        if float(np.hypot(*(p - kept[-1]))) > eps_m:
            kept.append(p)
    last = pts[-1]
    if len(kept) > 1 and not np.array_equal(kept[-1], last):
        if float(np.hypot(*(last - kept[-1]))) <= eps_m:
            kept[-1] = last
    return np.array(kept, dtype=float).reshape(-1, 2)


def merge_collinear_points(points: np.ndarray, angle_eps_rad: float = 1e-9) -> np.ndarray:
    """Remove interior vertices where the polyline goes straight on (turn angle ~ 0).

    Reversals (turn angle ~ pi) are kept because the robot has to stop there.  Input
    must be free of consecutive duplicates.  Validated here, then one compiled pass
    (:func:`_merge_collinear_kernel`).
    """
    pts = as_points(points)
    if pts.shape[0] < 3:
        return pts.copy()
    keep = np.zeros(pts.shape[0], dtype=np.bool_)
    _merge_collinear_kernel(np.ascontiguousarray(pts, dtype=np.float64), float(angle_eps_rad),
                            keep)
    return np.asarray(pts[keep], dtype=float)


@njit(cache=True, nogil=True)
def _merge_collinear_kernel(pts, eps, keep):
    """keep[i]: vertex i stays (the ends always; an interior vertex unless the turn from
    the last kept vertex through it to the next is within ``eps`` of straight on, or a
    neighbour coincides with it).  Contract: pts (K, 2) float64, K >= 3, keep (K,) False."""
    k = pts.shape[0]
    keep[0] = True
    last = 0
    for i in range(1, k - 1):
        d0x = pts[i, 0] - pts[last, 0]
        d0y = pts[i, 1] - pts[last, 1]
        d1x = pts[i + 1, 0] - pts[i, 0]
        d1y = pts[i + 1, 1] - pts[i, 1]
        n0 = math.hypot(d0x, d0y)
        n1 = math.hypot(d1x, d1y)
        if n0 == 0.0 or n1 == 0.0:
            continue
        cross = (d0x * d1y - d0y * d1x) / (n0 * n1)
        dot = (d0x * d1x + d0y * d1y) / (n0 * n1)
        if abs(cross) <= eps and dot > 0.0:
            continue
        keep[i] = True
        last = i
    keep[k - 1] = True




def densify_polyline(points: np.ndarray, max_spacing_m: float) -> np.ndarray:
    """Points along the polyline, every vertex included, consecutive spacing <= max_spacing_m.

    ``points`` (K, 2) metres; returns an (M, 2) array in metres (every segment cut into the
    fewest equal pieces, :func:`~.polyline.split_polyline`); used to collision-check a
    polyline. Raises ``ValueError`` unless ``max_spacing_m`` is finite and > 0.
    """
    if not (max_spacing_m > 0.0 and math.isfinite(max_spacing_m)):
        raise ValueError("max_spacing_m must be finite and > 0")
    pts = as_points(points)
    if pts.shape[0] == 1:
        return pts.copy()
    return split_polyline(pts, max_spacing_m)[0]


def headings(points: np.ndarray, goal_yaw: float | None = None,
             start_yaw: float = 0.0) -> np.ndarray:
    """Yaw (rad) at each vertex of a polyline ``(N, 2)``: the direction of the segment to
    the next vertex; a zero-length segment (shorter than 1e-12) keeps the direction of the
    last moving one, and before the first moving segment the yaw is ``start_yaw`` (the
    robot turns where it starts to move). The last vertex gets ``goal_yaw``, or when None
    the last moving segment's direction (``start_yaw`` if none moves).

    Returns:
        ``(N,)`` float array (empty for N = 0).
    """
    pts = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 2))
    yaw = np.empty(pts.shape[0])
    _headings_kernel(pts, float(start_yaw), goal_yaw is None,
                     0.0 if goal_yaw is None else float(goal_yaw), yaw)
    return yaw


@njit(cache=True, nogil=True)
def _headings_kernel(pts, start_yaw, hold_last, goal_yaw, yaw):
    """:func:`headings` in one pass: yaw[i] = atan2 of the last segment up to i longer
    than 1e-12 (``hypot``; libm's ``atan2`` and ``hypot``, the functions numpy's
    ``arctan2`` / ``hypot`` call on this platform), ``start_yaw`` before the first; the
    last vertex ``goal_yaw``, or with ``hold_last`` the one before it (``start_yaw`` for a
    single vertex).  Contract: pts (N, 2) float64, yaw (N,) float64."""
    n = pts.shape[0]
    held = start_yaw
    for i in range(n - 1):
        dx = pts[i + 1, 0] - pts[i, 0]
        dy = pts[i + 1, 1] - pts[i, 1]
        if math.hypot(dx, dy) > 1e-12:
            held = math.atan2(dy, dx)
        yaw[i] = held
    if n >= 1:
        yaw[n - 1] = (yaw[n - 2] if n >= 2 else start_yaw) if hold_last else goal_yaw


__all__ = ["DUPLICATE_EPS_M", "as_points", "cumulative_arc_length", "densify_polyline",
           "headings", "merge_collinear_points", "path_length", "remove_duplicate_points",
           "split_polyline"]
