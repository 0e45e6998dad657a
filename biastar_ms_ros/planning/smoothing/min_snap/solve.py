"""Minimum snap through a sequence of control points: the paper's smoother (sec. III.C).

For control points P_0 .. P_S (metres, map frame) build S degree-7 segments that pass
exactly through every point with v, a, j continuous and zero at both ends, minimising
the integral of squared snap (eq. 11-18, :mod:`.problem`).  That QP has only equality
constraints, so its optimum is the solution of a linear system: by default it is solved
exactly by eliminating the constraints (:mod:`.solvers.banded`, a banded Cholesky in O(S);
``solver='banded'``).  ``solver='osqp'`` solves the QP with OSQP, the paper's tool (the
same optimum within OSQP's tolerance, ~1e-10 relative after polishing); ``'kkt'`` solves
the full KKT system with a sparse LU (exact, O(S) memory but slower).  Each falls back to
``'kkt'`` when it fails (:mod:`..backend`).  Before solving, segments longer than
``max_segment_length_m`` ('auto' = v_max^2 / a_max, at most ``MAX_SPLIT_SEGMENTS``
pieces per path) are cut into equal pieces on the polyline
(:func:`split_long_segments`): one septic per long segment cannot cruise and its
optimum swings off the line next to short segments; with the pieces the curve hugs the
polyline.  Times: :mod:`.time_allocation`.  Collision safety is the caller's
(:mod:`.safe`).
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
from numba import njit

from ...polyline import as_points, path_length, remove_duplicate_points, split_polyline
from ...trajectory import Limits
from ..backend import QpBackend, default_backend
from ..errors import MinSnapError
from ..polynomial import PiecewisePolynomial
from .problem import MinimumSnapProblem, check_solution
from .solvers import QP_SOLVERS
from .time_allocation import (allocate_segment_times, limit_time_scale, profile_times,
                              refine_segment_times)


#: Control points closer than this (metres) are merged before solving.
MIN_SEGMENT_LENGTH_M = 1e-6


@njit(cache=True, nogil=True)
def _all_apart_kernel(p, eps):
    """True when the K >= 2 points p (K, 2) are each more than ``eps`` (metres) from the
    next one (``np.hypot`` of the differences > eps: the test of
    :func:`~biastar_ms_ros.planning.polyline.remove_duplicate_points`' fast path, which
    then returns a copy), else False (also for a NaN distance or K < 2)."""
    if p.shape[0] < 2:
        return False
    for i in range(p.shape[0] - 1):
        if not math.hypot(p[i + 1, 0] - p[i, 0], p[i + 1, 1] - p[i, 1]) > eps:
            return False
    return True


def distinct_points(points: np.ndarray, eps_m: float) -> np.ndarray:
    """:func:`~biastar_ms_ros.planning.polyline.remove_duplicate_points` (the same new
    array) with its common case, no duplicates, decided in one compiled pass
    (:func:`_all_apart_kernel`).  ``points`` (K, 2) metres, validated by ``as_points``."""
    pts = as_points(points).copy()  # C-contiguous, writable: the kernel's one signature
    if _all_apart_kernel(pts, float(eps_m)):
        return pts
    return remove_duplicate_points(pts, eps_m)

def add_extra_control_points(points: np.ndarray) -> np.ndarray:
    """Insert the 1/4, 1/2 and 3/4 points of every segment (paper experiment, sec. IV.C).

    (K, 2) -> (4K - 3, 2) metres; the original points are kept.
    """
    pts = as_points(points)
    if pts.shape[0] < 2:
        return pts.copy()
    a, b = pts[:-1], pts[1:]
    fr = np.array([0.0, 0.25, 0.5, 0.75])
    inner = a[:, None, :] + fr[None, :, None] * (b - a)[:, None, :]
    return np.vstack((inner.reshape(-1, 2), pts[-1:]))


def split_long_segments(points: np.ndarray, max_length_m: float) -> np.ndarray:
    """Split every segment longer than ``max_length_m`` into equal pieces (metres).

    The new points lie on the polyline (collision free wherever the polyline is) and are
    straight-on vertices, so the profile allocation passes them at full speed.  They let
    the curve cruise along long segments: one degree-7 piece per long segment cannot
    (a single rest-to-rest septic peaks at 35/16 of its mean speed) and its optimum
    swings off the line next to short segments.  (K, 2) -> (K', 2), originals kept.
    """
    pts = as_points(points)
    if pts.shape[0] < 2 or not (max_length_m > 0.0 and math.isfinite(max_length_m)):
        return pts.copy()
    return split_polyline(pts, max_length_m, count_slack=1e-9)[0]


#: Auto splitting never makes more than this many pieces out of one path.
MAX_SPLIT_SEGMENTS = 128


def auto_segment_length(points: np.ndarray, limits: Limits) -> float:
    """Piece length (m) for :func:`split_long_segments` when ``'auto'``: v_max^2 / a_max
    (0.25 m at 0.5 m/s, 1 m/s^2 -- a piece then lasts about as long as a speed ramp),
    but never shorter than path length / ``MAX_SPLIT_SEGMENTS`` (bounds the QP size)."""
    length = path_length(as_points(points))
    return max(limits.max_velocity ** 2 / limits.max_acceleration, length / MAX_SPLIT_SEGMENTS)


def resolve_segment_length(points: np.ndarray, limits: Limits, value) -> Optional[float]:
    if value is None:
        return None
    if isinstance(value, str):
        if value != "auto":
            raise ValueError(f"max_segment_length_m must be a number, 'auto' or None, got {value!r}")
        return auto_segment_length(points, limits)
    value = float(value)
    if not (value > 0.0 and math.isfinite(value)):
        raise ValueError("max_segment_length_m must be finite and > 0")
    return value


def solve_coefficients(
    points: np.ndarray,
    durations: np.ndarray,
    solver: str = "banded",
    osqp_settings: Optional[dict] = None,
    cross_check: bool = False,
    problem: Optional[MinimumSnapProblem] = None,
    backend: Optional[QpBackend] = None,
    banded_coefficients: Optional[np.ndarray] = None,
) -> tuple[np.ndarray, str, dict]:
    """Solve the minimum-snap QP for fixed durations.

    Args:
        points: (S+1, 2) control points, metres, no consecutive duplicates.
        durations: (S,) segment durations in seconds.
        solver: one of :data:`QP_SOLVERS`: 'banded' (default: the QP's exact optimum by
            elimination, O(S)), 'osqp' (OSQP, same optimum within its tolerance) or 'kkt'
            (exact sparse LU of the KKT system); 'banded' and 'osqp' fall back to 'kkt'
            when they fail (``info['banded_error']`` / ``info['osqp_error']``).
        osqp_settings: OSQP setting overrides (e.g. ``{'max_iter': 1}`` to force failure).
        cross_check: also solve with another method ('kkt', or 'banded' when 'kkt' was
            used) and report the max coefficient difference in
            ``info['cross_check_max_diff']``.
        problem: a :class:`~.problem.MinimumSnapProblem` with S segments to reuse.
        backend: the solver backend (None: :func:`~..backend.default_backend`).
        banded_coefficients: (S, 8, 2) coefficients already solved by
            :func:`~.solvers.banded.solve_coefficients_banded` for exactly these points and
            durations (the time refinement's last solve), or None.  With
            ``solver='banded'`` and the stock :meth:`~..backend.QpBackend.solve_banded`
            they are used instead of solving again: the same time-limit check and the
            same constraint check (:func:`~.problem.check_solution`), so the same result.

    Returns (coefficients (S, 8, 2), solver_used, info).  Raises :class:`MinSnapError` if
    every solver failed, :class:`~biastar_ms_ros.planning.budget.PlanInterrupted` if the backend's time ran
    out (before a solve, or inside OSQP).
    """
    pts = as_points(points)
    s = pts.shape[0] - 1
    if s < 1:
        raise MinSnapError("need at least two control points")
    if solver not in QP_SOLVERS:
        raise ValueError(f"unknown solver {solver!r} (one of {', '.join(QP_SOLVERS)})")
    if backend is None:
        backend = default_backend()
    info: dict = {}
    coeffs = None
    used = solver
    if solver == "banded":
        try:
            if banded_coefficients is not None and _stock_banded(backend):
                backend.solve_time_limit_s()
                check_solution(banded_coefficients, durations, pts, "banded")
                coeffs = banded_coefficients
            else:
                coeffs = backend.solve_banded(pts, durations)
        except MinSnapError as exc:
            info["banded_error"] = str(exc)
            used = "kkt"
    if solver != "banded" or coeffs is None:
        if problem is None or problem.num_segments != s:
            problem = MinimumSnapProblem(s, osqp_settings)
    if solver == "osqp":
        try:
            coeffs, status = backend.solve_osqp(problem, pts, durations)
            info["osqp_status"] = status
        except MinSnapError as exc:
            info["osqp_error"] = str(exc)
            used = "kkt"
    if coeffs is None:
        coeffs = backend.solve_kkt(problem, pts, durations)
    if cross_check:
        try:
            other = (backend.solve_banded(pts, durations) if used == "kkt"
                     else backend.solve_kkt(MinimumSnapProblem(s, osqp_settings), pts, durations))
            info["cross_check_max_diff"] = float(np.max(np.abs(other - coeffs)))
        except MinSnapError as exc:
            info["cross_check_error"] = str(exc)
    return coeffs, used, info


def _stock_banded(backend: QpBackend) -> bool:
    """True when ``backend`` solves the banded problem with the stock method (a subclass
    may override it, e.g. to inject a failure: then it is always called)."""
    return type(backend).solve_banded is QpBackend.solve_banded


def minimum_snap(
    points: np.ndarray,
    limits: Limits = Limits(),
    *,
    extra_control_points: bool = False,
    solver: str = "banded",
    time_allocation: str = "profile",
    max_time_ratio: Optional[float] = 5.0,
    durations: Optional[np.ndarray] = None,
    allow_speedup: bool = True,
    osqp_settings: Optional[dict] = None,
    cross_check: bool = False,
    refine_iterations: int = 3,
    max_segment_length_m="auto",
    backend: Optional[QpBackend] = None,
    min_segment_length_m: float = MIN_SEGMENT_LENGTH_M,
) -> PiecewisePolynomial:
    """Minimum-snap trajectory through ``points`` (K, 2) metres, respecting ``limits``.

    Consecutive duplicates (closer than ``min_segment_length_m``, metres; the caller
    scales it with the map resolution) are removed first;
    ``extra_control_points`` adds the 1/4, 1/2, 3/4 points of every segment; then
    segments longer than ``max_segment_length_m`` (metres; ``'auto'`` =
    :func:`auto_segment_length`, None = never) are split into equal pieces
    (:func:`split_long_segments`).  Segment times come from ``durations`` (seconds, one
    per segment after cleaning and splitting; used as given) or ``time_allocation``
    with the neighbour ratio limit ``max_time_ratio`` (see
    :func:`allocate_segment_times`) refined per segment by ``refine_iterations``
    re-solves (:func:`refine_segment_times`); finally all times are scaled by one
    factor so the limits hold exactly (see :func:`limit_time_scale`).  ``solver``: one of
    :data:`QP_SOLVERS` (see :func:`solve_coefficients`); ``backend``: the QP solver
    backend (None: the default).  Raises
    ``ValueError`` for fewer than two distinct points and :class:`MinSnapError` if no
    solver succeeded.
    """
    limits.validate()
    pts = distinct_points(points, min_segment_length_m)
    if pts.shape[0] < 2:
        raise ValueError("minimum_snap needs at least two distinct points")
    if extra_control_points:
        pts = add_extra_control_points(pts)
    piece = resolve_segment_length(pts, limits, max_segment_length_m)
    if piece is not None:
        pts = split_long_segments(pts, piece)
    refined, banded = 0, None
    if durations is None and time_allocation == "profile":  # (pts and limits validated)
        t = profile_times(pts, limits, max_time_ratio)
    elif durations is None:
        t = allocate_segment_times(pts, limits, time_allocation, max_time_ratio)
    else:
        t = np.asarray(durations, dtype=float).reshape(-1)
        if t.shape[0] != pts.shape[0] - 1:
            raise ValueError(f"expected {pts.shape[0] - 1} durations, got {t.shape[0]}")
    if durations is None and refine_iterations > 0 and pts.shape[0] > 2:
        budget = None if backend is None else backend.budget
        poll = None if budget is None else (lambda: budget.check("smoothing"))
        t, refined, banded = refine_segment_times(pts, t, limits, refine_iterations,
                                                  max_time_ratio, return_coefficients=True,
                                                  poll=poll)
    coeffs, used, info = solve_coefficients(pts, t, solver, osqp_settings, cross_check,
                                            backend=backend, banded_coefficients=banded)
    info["refine_iterations"] = refined
    msg = [f"solver={used}"]
    if "osqp_error" in info:
        msg.append(f"OSQP failed ({info['osqp_error']}); used exact KKT")
    if "banded_error" in info:
        msg.append(f"banded solve failed ({info['banded_error']}); used exact KKT")
    poly = PiecewisePolynomial(coeffs, t, used, "", info, pts)
    k = limit_time_scale(poly, limits, allow_speedup)
    poly = poly.time_scaled(k)
    msg.append(f"time scale {k:.4g}")
    poly.message = "; ".join(msg)
    return poly


def _rest_to_rest_peaks() -> tuple[float, float]:
    """Peak speed and acceleration factors of the rest-to-rest smoothstep
    s(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7 on [0, 1]: max ds/dtau (at tau = 1/2)
    and max |d2s/dtau2| (where the third derivative vanishes), both from exact roots."""
    ds = np.polynomial.Polynomial([0, 0, 0, 140, -420, 420, -140])
    d2 = ds.deriv()
    crit = [r.real for r in d2.deriv().roots() if abs(r.imag) < 1e-12 and 0 <= r.real <= 1]
    return float(ds(0.5)), float(max(abs(d2(t)) for t in crit + [0.0, 1.0]))


_S1_MAX, _S2_MAX = _rest_to_rest_peaks()


def rest_to_rest_segment(a: np.ndarray, b: np.ndarray, limits: Limits) -> "PiecewisePolynomial":
    """The one-segment minimum snap trajectory from rest at ``a`` to rest at ``b`` (metres).

    With the positions given and velocity, acceleration and jerk zero at both ends, the 8
    conditions fix the degree-7 polynomial: ``a + (b - a) s(tau)`` with the smoothstep ``s``
    of :func:`_rest_to_rest_peaks`, on the straight segment.  Its duration (seconds) is the
    shortest that keeps the peak speed ``L s'(1/2) / T`` and the peak acceleration
    ``L max|s''| / T^2`` within ``limits`` (L = segment length).
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    d = b - a
    length = float(np.hypot(d[0], d[1]))
    coeffs = np.zeros((1, 8, 2))
    coeffs[0, 0] = a
    coeffs[0, 4:] = np.outer([35.0, -84.0, 70.0, -20.0], d)
    duration = max(length * _S1_MAX / limits.max_velocity,
                   math.sqrt(length * _S2_MAX / limits.max_acceleration), 1e-9)
    duration *= 1.0 + 1e-12  # keep the peaks at or below the limits after rounding
    return PiecewisePolynomial(coeffs, np.array([duration]), solver_used="none",
                               message="rest-to-rest segment", points=np.vstack((a, b)))
