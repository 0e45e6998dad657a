"""Time allocation: segment durations (seconds) for the polynomial smoothers.

1. ``time_allocation='profile'`` (default): one trapezoidal speed profile over the whole
   polyline that does not stop at the control points; vertices are passed at a cornering
   speed from the turn angle (:func:`cornering_knot_speeds`, :func:`profile_segment_times`).
   ``'trapezoid'``: rest-to-rest per segment (:func:`rest_to_rest_time`);
   ``'proportional'``: length / v_max; ``'uniform'``: equal times.
2. Per-segment refinement (:func:`refine_segment_times`): solve exactly (O(S) banded
   elimination), multiply each T_i by its limit factor f_i = max(v_i/v_max,
   sqrt(a_i/a_max)) (sampled peaks), keep the step only if the duration after one global
   scale drops.
3. The neighbour ratio limit (:func:`limit_neighbour_ratio`) after every step.
4. One final global scale with the exact maxima (:func:`limit_time_scale`).

Also the speed profiles used elsewhere: :func:`rest_to_rest_time` (stop-and-turn) and
:func:`curvature_limited_speed_profile` (the Bezier baseline).  SI units throughout.
"""

from __future__ import annotations

import math
from typing import Callable, Optional

import numpy as np

from ...polyline import as_points
from ...trajectory import Limits
from ..bernstein import N_COEF
from ..polynomial import PiecewisePolynomial
from .solvers.banded import prepare_points
from .timing_kernels import (OK, PEAK_BASIS_A, PEAK_BASIS_V, neighbour_ratio_kernel,
                             profile_times_kernel, reachable_speeds_kernel,
                             refine_objective_kernel, refine_trial_kernel,
                             sampled_peaks_kernel)


#: The time allocations of :func:`allocate_segment_times` (``method=``; the first is the
#: default).
TIME_ALLOCATIONS = ("profile", "trapezoid", "proportional", "uniform")


def rest_to_rest_time(length_m: np.ndarray, limits: Limits) -> np.ndarray:
    """Duration (s) of a rest-to-rest trapezoidal speed profile over ``length_m`` metres.

    Trapezoid (accelerate at a_max, cruise at v_max, decelerate) when the segment is long
    enough to reach v_max (L >= v_max^2 / a_max), else triangular: T = 2 sqrt(L / a_max).
    Vectorised; length 0 gives 0.
    """
    limits.validate()
    v, a = float(limits.max_velocity), float(limits.max_acceleration)
    length = np.maximum(np.asarray(length_m, dtype=float), 0.0)
    trap = length / v + v / a
    tri = 2.0 * np.sqrt(length / a)
    return np.where(length >= v * v / a, trap, tri)


def turn_angles(points: np.ndarray) -> np.ndarray:
    """Heading change (rad, in [0, pi]) at every interior vertex of a polyline (K, 2) m.

    Returns (K-2,) angles; 0 = straight on, pi = reversal.  Input must be free of
    consecutive duplicates.
    """
    pts = as_points(points)
    if pts.shape[0] < 3:
        return np.zeros(0)
    d = np.diff(pts, axis=0)
    d = d / np.hypot(d[:, 0], d[:, 1])[:, None]
    cos = np.clip(np.sum(d[:-1] * d[1:], axis=1), -1.0, 1.0)
    return np.arccos(cos)


def cornering_knot_speeds(
    points: np.ndarray, limits: Limits, turn_fraction: float = 0.5
) -> np.ndarray:
    """Speeds (m/s) at the vertices of a polyline for a profile that does not stop there.

    A vertex with turn angle theta is passed at most at
    ``min(v_max, sqrt(a_max * d / theta), v_max * cos^2(theta / 2))``: the heading turns
    by theta over a distance d = ``turn_fraction`` * (shorter adjacent segment) with
    lateral acceleration v^2 theta / d <= a_max, and the cos^2 factor slows sharp turns
    down to a stop at a reversal.  Straight-on vertices keep v_max.  Start and goal are
    0 (rest).  Then forward / backward passes with a_max make the speeds reachable
    along the segments (|v_{k+1}^2 - v_k^2| <= 2 a_max L_k).

    Returns (K,) speeds; (K, 2) input in metres, free of consecutive duplicates.
    """
    limits.validate()
    pts = as_points(points)
    k = pts.shape[0]
    v = np.zeros(k)
    if k < 3:
        return v
    vmax, amax = float(limits.max_velocity), float(limits.max_acceleration)
    lengths = np.hypot(*np.diff(pts, axis=0).T)
    theta = turn_angles(pts)
    d = float(turn_fraction) * np.minimum(lengths[:-1], lengths[1:])
    with np.errstate(divide="ignore"):
        lateral = np.sqrt(amax * d / np.maximum(theta, 1e-12))
    v[1:-1] = np.minimum(np.minimum(vmax, lateral), vmax * np.cos(0.5 * theta) ** 2)
    return reachable_speeds(v, lengths, amax)


def reachable_speeds(speed_caps: np.ndarray, lengths_m: np.ndarray, accel: float) -> np.ndarray:
    """Largest speeds (K,) m/s <= ``speed_caps`` (K,) at K stations with |v_{k+1}^2 -
    v_k^2| <= 2 ``accel`` ``lengths_m[k]`` (K-1,) metres: one forward pass (reachable from
    the previous station), one backward pass (can still slow down for the next one).
    ``accel`` > 0 (m/s^2), lengths >= 0 (the callers' limits and lengths; values are
    not checked: they cannot make the kernel index out of range).  The shapes are
    validated here, then compiled (:func:`~.timing_kernels.reachable_speeds_kernel`).  Returns a new array."""
    v = np.array(speed_caps, dtype=np.float64).reshape(-1)
    ds = _writable(np.ascontiguousarray(lengths_m, dtype=np.float64).reshape(-1))
    a = float(accel)
    if v.shape[0] and ds.shape[0] != v.shape[0] - 1:
        raise ValueError(f"expected {v.shape[0] - 1} lengths, got {ds.shape[0]}")
    if v.shape[0] > 1:
        reachable_speeds_kernel(v, ds, a)
    return v


def profile_segment_times(
    lengths_m: np.ndarray, knot_speeds: np.ndarray, limits: Limits
) -> np.ndarray:
    """Segment durations (s) of a trapezoidal speed profile through given vertex speeds.

    Segment i (``lengths_m[i]`` metres) starts at ``knot_speeds[i]`` and ends at
    ``knot_speeds[i + 1]`` (m/s, assumed reachable, see :func:`cornering_knot_speeds`);
    in between it accelerates at a_max up to v_peak = min(v_max,
    sqrt(a_max L + (v0^2 + v1^2) / 2)), cruises and decelerates.  With all speeds 0
    this is :func:`rest_to_rest_time`.  Vectorised; returns (S,).
    """
    limits.validate()
    vmax, amax = float(limits.max_velocity), float(limits.max_acceleration)
    length = np.maximum(np.asarray(lengths_m, dtype=float), 0.0)
    v = np.asarray(knot_speeds, dtype=float)
    v0, v1 = v[:-1], v[1:]
    peak = np.minimum(vmax, np.sqrt(amax * length + 0.5 * (v0 * v0 + v1 * v1)))
    peak = np.maximum(peak, np.maximum(v0, v1))
    ramp = (peak * peak - 0.5 * (v0 * v0 + v1 * v1)) / amax  # distance spent ramping
    with np.errstate(divide="ignore", invalid="ignore"):
        cruise = np.where(peak > 0.0, np.maximum(length - ramp, 0.0) / np.where(peak > 0, peak, 1.0), 0.0)
    return (2.0 * peak - v0 - v1) / amax + cruise


def curvature_limited_speed_profile(
    s: np.ndarray, curvature: np.ndarray, limits: Limits
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rest-to-rest speed profile along a curve sampled at arc lengths ``s`` (M,) metres.

    The acceleration budget is split evenly: tangential |a_t| <= a_max / sqrt(2) and
    centripetal v^2 |kappa| <= a_max / sqrt(2), so |a| <= a_max (up to the discretisation
    of the stations); speed <= v_max.  Classic forward/backward pass.

    Args:
        s: (M,) non-decreasing arc lengths in metres (s[0] = 0).
        curvature: (M,) curvature (1/m) at the stations (sign ignored).
        limits: kinematic limits.

    Returns:
        (v, a_t, t): speed (M,) m/s at the stations, constant tangential acceleration
        (M-1,) m/s^2 on each interval, and the time (M,) s at each station.
    """
    limits.validate()
    s = np.asarray(s, dtype=float)
    kappa = np.abs(np.asarray(curvature, dtype=float))
    m = s.shape[0]
    a_t = limits.max_acceleration / math.sqrt(2.0)
    a_lat = limits.max_acceleration / math.sqrt(2.0)
    with np.errstate(divide="ignore"):
        cap = np.minimum(limits.max_velocity, np.sqrt(a_lat / np.maximum(kappa, 1e-300)))
    ds = np.maximum(np.diff(s), 0.0)
    v = cap.copy()
    v[0] = 0.0
    v[-1] = 0.0
    v = reachable_speeds(v, ds, a_t).reshape(v.shape)  # forward / backward pass
    vsum = v[:-1] + v[1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        dt = np.where(vsum > 0.0, 2.0 * ds / np.where(vsum > 0.0, vsum, 1.0), 0.0)
        acc = np.where(ds > 0.0, (v[1:] ** 2 - v[:-1] ** 2) / (2.0 * np.where(ds > 0.0, ds, 1.0)), 0.0)
    t = np.concatenate(([0.0], np.cumsum(dt)))
    return v, acc, t


def limit_neighbour_ratio(durations: np.ndarray, max_ratio: float) -> np.ndarray:
    """Raise durations (s) so no segment is shorter than its neighbour / ``max_ratio``.

    Equivalent to T_i = max_j T_j / max_ratio^|i - j| (one forward, one backward pass in
    log space: log T_i = max_j (log T_j - |i - j| log r), raised only where that exceeds
    T_i by more than a relative 1e-12).  Only ever lengthens segments; unchanged when
    ``max_ratio`` < 1, fewer than 2 durations or one <= 0.  ``durations`` (S,) (flattened);
    returns a new array.  Compiled (:func:`~.timing_kernels.neighbour_ratio_kernel`).
    """
    t = np.array(durations, dtype=np.float64).reshape(-1)
    r = float(max_ratio)
    neighbour_ratio_kernel(t, r, np.empty(t.shape[0]))
    return t


def allocate_segment_times(
    points: np.ndarray, limits: Limits, method: str = "profile", max_ratio: Optional[float] = 5.0
) -> np.ndarray:
    """Initial segment durations (S,) in seconds for control points (S+1, 2) metres.

    ``'profile'`` (default): one trapezoidal speed profile over the whole polyline that
    does *not* stop at the control points: every vertex is passed at a cornering speed
    from its turn angle (straight-on vertices, e.g. inserted midpoints or the extra
    quarter points, at full speed), with acceleration only where the speed has to change
    (:func:`~biastar_ms_ros.planning.trajectory.cornering_knot_speeds`,
    :func:`~biastar_ms_ros.planning.trajectory.profile_segment_times`).
    ``'trapezoid'``: rest-to-rest trapezoidal profile per segment (see
    :func:`rest_to_rest_time`: it plans a stop at every point, so long segments get
    relatively too little time and the one global limit scale then slows down every
    other segment too);
    ``'proportional'``: length / v_max; ``'uniform'``: equal times.  Then, unless
    ``max_ratio`` is None, no segment may be more than ``max_ratio`` times shorter than
    a neighbour (:func:`limit_neighbour_ratio`): a tiny segment next to a long one
    otherwise gets a duration so short that the optimum swings far off the polyline
    (e.g. a 0.07 m then a 5 m segment from rest: 15 m off with pure trapezoid times,
    1.3 m with the limit) and the QP becomes badly conditioned.  Only ratios matter for
    the shape; the final times are refined and scaled afterwards so the limits hold.
    """
    pts = as_points(points)
    if method == "profile":  # one compiled pass (the functions above, the same values)
        limits.validate()
        return profile_times(pts, limits, max_ratio)
    lengths = np.hypot(*np.diff(pts, axis=0).T)
    if method == "trapezoid":
        t = rest_to_rest_time(lengths, limits)
    elif method == "proportional":
        t = lengths / limits.max_velocity
    elif method == "uniform":
        t = np.full(lengths.shape, max(float(np.mean(lengths)), 1e-9) / limits.max_velocity)
    else:
        raise ValueError(f"unknown time allocation {method!r}")
    t = np.maximum(t, 1e-9)
    return t if max_ratio is None else limit_neighbour_ratio(t, max_ratio)


def profile_times(points: np.ndarray, limits: Limits, max_ratio: Optional[float] = 5.0) -> np.ndarray:
    """:func:`allocate_segment_times` ``'profile'`` for points and limits already validated
    (``as_points`` (S+1, 2) metres, S >= 1; :meth:`Limits.validate`): one compiled pass
    (:func:`~.timing_kernels.profile_times_kernel`).  Returns (S,) seconds."""
    s = points.shape[0] - 1
    t = np.empty(s)
    profile_times_kernel(np.ascontiguousarray(points), float(limits.max_velocity),
                         float(limits.max_acceleration), 0.5,
                         1.0 if max_ratio is None else float(max_ratio),
                         max_ratio is not None, t, np.empty(2 * s + 1))
    return t


def _writable(a: np.ndarray) -> np.ndarray:
    """``a``, copied if read-only: the kernels are compiled (and warmed up) for writable
    arrays, a read-only one would compile another specialisation at its first call."""
    return a if a.flags.writeable else a.copy()


def sampled_segment_peaks(coeffs: np.ndarray, durations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-segment max speed (m/s) and acceleration (m/s^2) on a 17-point tau grid.

    A cheap (slightly low) estimate of the root-found maxima
    (``PiecewisePolynomial.segment_max_speed`` / ``segment_max_acceleration``), good
    enough to steer the time refinement; the final limit check always uses exact maxima.
    ``coeffs``: (S, 8, 2) tau-coefficients (metres); ``durations``: (S,) seconds.
    Validated here, then one compiled pass (:func:`~.timing_kernels.sampled_peaks_kernel`).
    """
    c = _writable(np.ascontiguousarray(coeffs, dtype=np.float64))
    t = _writable(np.ascontiguousarray(durations, dtype=np.float64).reshape(-1))
    if c.ndim != 3 or c.shape[1:] != (N_COEF, 2) or c.shape[0] != t.shape[0]:
        raise ValueError(f"expected (S, {N_COEF}, 2) coefficients and (S,) durations, "
                         f"got {c.shape} and {t.shape}")
    vmax, amax = np.empty(t.shape[0]), np.empty(t.shape[0])
    sampled_peaks_kernel(c, t, PEAK_BASIS_V, PEAK_BASIS_A, vmax, amax)
    return vmax, amax


def segment_limit_factors(coeffs: np.ndarray, durations: np.ndarray, limits: Limits) -> np.ndarray:
    """(S,) factor f_i = max(v_peak / v_max, sqrt(a_peak / a_max)) per segment (sampled
    peaks): segment i alone would meet the limits with its time times f_i; > 1 = violating."""
    vpk, apk = sampled_segment_peaks(coeffs, durations)
    return np.maximum(vpk / limits.max_velocity, np.sqrt(apk / limits.max_acceleration))


def refine_segment_times(
    points: np.ndarray,
    durations: np.ndarray,
    limits: Limits,
    iterations: int = 3,
    max_ratio: Optional[float] = 5.0,
    return_coefficients: bool = False,
    poll: Optional[Callable[[], object]] = None,
):
    """Per-segment time scaling: stretch the segments that break the limits, shrink the
    ones that do not use them, re-solve, repeat.

    A single global scale slows every segment down as much as the worst one needs.  Here
    each solve (exact, :func:`~.banded.solve_coefficients_banded`) gives per-segment
    factors f_i = max(v_i / v_max, sqrt(a_i / a_max)) (:func:`segment_limit_factors`;
    > 1 = segment i violates) and
    the update is T_i <- T_i * f_i^gamma (then the neighbour ratio limit): violating
    segments get longer, segments below the limits shorter, a segment exactly at its
    limit keeps its time, so no segment within the limits is ever stretched.  A step is
    kept only if it lowers the duration the trajectory would have after one global
    limit scale, sum(T) * max(f); otherwise gamma is halved.  ``iterations`` bounds the
    trial solves.  The caller then applies the global scale with the exact (root-found)
    maxima, which guarantees the limits.

    Each round (the solve, its peaks and factors, the objective, the next trial's times) is
    one compiled call (:func:`~.timing_kernels.refine_objective_kernel`,
    :func:`~.timing_kernels.refine_trial_kernel`: the operations of the numpy code they
    replaced, the same values); the points are validated once here.

    Args: points (S+1, 2) metres; durations (S,) s (flattened); limits; ``poll``: called
    before every solve (the plan's budget: it raises when spent), None: never.
    Returns (durations (S,) s, number of accepted steps); with ``return_coefficients``
    also the (S, 8, 2) coefficients of the banded solve
    (:func:`~.banded.solve_coefficients_banded`) at the returned durations, or None
    when the first solve failed (the caller then solves itself).
    """
    t = np.array(durations, dtype=np.float64).reshape(-1)
    if poll is not None:
        poll()
    pts, origin, p = prepare_points(points)
    s = t.shape[0]
    if pts.shape[0] != s + 1 or s < 1:  # (the solve's MinSnapError: no refinement)
        return (t, 0, None) if return_coefficients else (t, 0)
    origin = np.ascontiguousarray(origin)
    vlim, alim = float(limits.max_velocity), float(limits.max_acceleration)
    # the current and the trial solution: (durations, coefficients, sampled peaks, factors)
    cur = (t, np.empty((s, N_COEF, 2)), np.empty(s), np.empty(s), np.empty(s))
    nxt = (np.empty(s), np.empty((s, N_COEF, 2)), np.empty(s), np.empty(s), np.empty(s))
    work = np.empty(s)
    status, best = refine_objective_kernel(p, origin, cur[0], vlim, alim, *cur[1:])
    if status != OK:
        return (t, 0, None) if return_coefficients else (t, 0)
    ratio = 1.0 if max_ratio is None else float(max_ratio)
    gamma, accepted = 1.0, 0
    for _ in range(max(0, int(iterations))):
        if poll is not None:
            poll()
        status, value = refine_trial_kernel(p, origin, cur[0], cur[4], gamma, ratio,
                                            max_ratio is not None, vlim, alim, *nxt, work)
        if status != OK:
            break
        if value < best:
            cur, nxt, best = nxt, cur, value
            accepted += 1
        else:
            gamma *= 0.5
    return (cur[0], accepted, cur[1]) if return_coefficients else (cur[0], accepted)


def limit_time_scale(poly: PiecewisePolynomial, limits: Limits, allow_speedup: bool = True) -> float:
    """Factor k for all durations so max speed <= v_max and max |a| <= a_max (one active).

    Speed scales with 1/k and acceleration with 1/k^2, so
    k = max(v_peak / v_max, sqrt(a_peak / a_max)); clamped to >= 1 unless allow_speedup.
    """
    limits.validate()
    k = max(poly.max_speed() / limits.max_velocity,
            math.sqrt(poly.max_acceleration() / limits.max_acceleration))
    if not (k > 0 and math.isfinite(k)):
        k = 1.0
    return max(k, 1.0) if not allow_speedup else k
