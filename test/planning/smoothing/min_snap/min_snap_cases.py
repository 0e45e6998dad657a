"""Cases and checks shared by the minimum snap tests (not collected: no test_ prefix)."""

from __future__ import annotations

import math

import numpy as np

from biastar_ms_ros.planning.smoothing.min_snap import solve as min_snap_
from biastar_ms_ros.planning.smoothing.min_snap.problem import constraint_errors
from biastar_ms_ros.planning.smoothing.polynomial import PiecewisePolynomial
from biastar_ms_ros.planning.trajectory import Limits


LIM = Limits(max_velocity=0.5, max_acceleration=1.0)


NO_SPLIT = {"max_segment_length_m": None}


ZIGZAG = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [2.0, 1.5], [3.0, 0.0], [4.5, 0.2]])


def random_walk(n: int, seed: int = 0, step: float = 1.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.uniform(-step, step, (n, 2)), axis=0) + np.array([12.0, -7.0])


def knots(points: np.ndarray, limits: Limits = LIM) -> np.ndarray:
    """The control points minimum_snap uses by default, by the documented rule written out
    here (not the module's own helpers): consecutive points closer than
    MIN_SEGMENT_LENGTH_M merged (start and goal kept), then every segment longer than
    L = max(v_max^2 / a_max, path length / MAX_SPLIT_SEGMENTS) cut into ceil(d / L) equal
    pieces."""
    eps = min_snap_.MIN_SEGMENT_LENGTH_M
    pts = [tuple(map(float, p)) for p in np.asarray(points, dtype=float)]
    kept = [pts[0]]
    for p in pts[1:]:
        if math.dist(p, kept[-1]) > eps:
            kept.append(p)
    if len(kept) > 1 and kept[-1] != pts[-1] and math.dist(pts[-1], kept[-1]) <= eps:
        kept[-1] = pts[-1]
    total = sum(math.dist(a, b) for a, b in zip(kept, kept[1:]))
    piece = max(limits.max_velocity ** 2 / limits.max_acceleration,
                total / min_snap_.MAX_SPLIT_SEGMENTS)
    out = []
    for a, b in zip(kept, kept[1:]):
        n = max(1, math.ceil(math.dist(a, b) / piece - 1e-9))
        out += [(a[0] + k / n * (b[0] - a[0]), a[1] + k / n * (b[1] - a[1])) for k in range(n)]
    out.append(kept[-1])
    return np.array(out, dtype=float).reshape(-1, 2)


def assert_contains_in_order(knots: np.ndarray, points: np.ndarray) -> None:
    """Every point of ``points`` is (exactly) one of ``knots``, in the same order."""
    j = 0
    for p in points:
        while j < len(knots) and not np.array_equal(knots[j], p):
            j += 1
        assert j < len(knots), f"{p} missing from the knots"


def assert_constraints(poly: PiecewisePolynomial, points: np.ndarray, rel: float = 1e-6) -> None:
    err = constraint_errors(poly.coefficients, poly.durations, points)
    span = max(1.0, float(np.max(np.abs(points - points[0]))))
    assert err["position"] <= 1e-9 * span
    for r in range(3):
        assert err["continuity"][r] <= rel * err["scale"][r] + 1e-12, (r, err)
        assert err["ends"][r] <= rel * err["scale"][r] + 1e-12, (r, err)


#: Degenerate control point sets (metres): every solver must give a finite, constrained curve.
DEGENERATE = {
    "duplicates": np.array([[0, 0], [0, 0], [1, 0], [1, 0], [1, 1], [1, 1]], float),
    "collinear": np.array([[0, 0], [1, 1], [2, 2], [5, 5]], float),
    "tiny_segment": np.array([[0, 0], [1, 0], [1, 1e-5], [2, 1]], float),
    "tiny_at_ends": np.array([[0, 0], [2e-6, 0], [3, 0], [3, 4], [3, 4 + 2e-6]], float),
    "long_and_short": np.array([[0, 0], [100, 0], [100, 0.1], [0, 0.1]], float),
    "reversal": np.array([[0, 0], [2, 0], [0, 0]], float),
}
