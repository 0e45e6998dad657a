"""Metrics of a timed trajectory: duration, length, maxima, curvature, jerk and snap.

SI units in the map frame (metres, seconds, 1/m).
"""

from __future__ import annotations

import math
from typing import Callable, Optional

import numpy as np
from numba import njit

from .trajectory import Trajectory


def _trapz(f: np.ndarray, t: np.ndarray) -> float:
    if f.shape[0] < 2:
        return 0.0
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t)))


def trajectory_metrics(
    traj: Trajectory,
    clearance_fn: Optional[Callable[[np.ndarray], np.ndarray]] = None,
    polynomial: Optional[object] = None,
    speed_eps: Optional[float] = None,
) -> dict:
    """Kinematic and smoothness metrics of a trajectory (SI units).

    Args:
        traj: the sampled trajectory.
        clearance_fn: optional ``f(xy (N, 2) metres) -> (N,)`` clearance in metres (e.g.
            distance to the nearest obstacle); adds ``min_clearance`` / ``mean_clearance``.
        polynomial: optional object with ``max_speed()``, ``max_acceleration()``,
            ``jerk_cost()``, ``snap_cost()``, ``arc_length()`` (a min-snap
            ``PiecewisePolynomial``); its exact values replace the sampled estimates.
        speed_eps: curvature is evaluated only where speed > speed_eps (m/s).  Default
            ``max(1e-6, 0.05 * max_speed)``: at rest-to-rest ends of a minimum-snap
            trajectory the geometric curvature is unbounded (v ~ t^4), which says nothing
            about the path the robot drives.

    Returns a dict with keys ``duration`` (s), ``length`` (m), ``max_speed`` (m/s),
    ``max_acceleration`` (m/s^2), ``max_jerk`` (m/s^3, sampled),
    ``integrated_jerk_sq`` = int |jerk|^2 dt (m^2/s^5), ``integrated_snap_sq`` =
    int |snap|^2 dt (m^2/s^7),
    ``max_curvature`` (1/m), ``costs_exact`` (bool: the two integrals are exact, not
    finite-difference estimates), ``num_samples`` and optionally ``min_clearance``,
    ``mean_clearance`` (m).
    """
    t = np.asarray(traj.t, dtype=float)
    vx, vy, ax, ay, jx, jy = [np.ascontiguousarray(a, dtype=np.float64).reshape(-1)
                              for a in (traj.vx, traj.vy, traj.ax, traj.ay, traj.jx, traj.jy)]
    n = t.shape[0]
    if not (vx.shape[0] == vy.shape[0] == ax.shape[0] == ay.shape[0] == jx.shape[0]
            == jy.shape[0] == n):
        raise ValueError("trajectory arrays must all have the same length")
    # one compiled pass for the sampled maxima (the polynomial's exact values replace
    # speed, acceleration and length below, so those are sampled only without it)
    speed_max, acc_max, jerk2_max = _sample_maxima_kernel(vx, vy, ax, ay, jx, jy,
                                                          polynomial is None)
    out: dict = {
        "duration": traj.duration_s,
        "length": _polyline_length(traj) if polynomial is None else 0.0,
        "max_speed": float(speed_max) if n else 0.0,
        "max_acceleration": float(acc_max) if n else 0.0,
        "max_jerk": float(np.sqrt(jerk2_max)) if n else 0.0,
        "num_samples": int(n),
    }
    exact = traj.jerk_squared_integral is not None and traj.snap_squared_integral is not None
    if exact:
        jerk_int = float(traj.jerk_squared_integral)
        snap_int = float(traj.snap_squared_integral)
    else:
        jerk_mag2 = jx ** 2 + jy ** 2
        jerk_int = _trapz(jerk_mag2, t)
        if t.shape[0] >= 3 and np.all(np.diff(t) > 0):
            snap = np.column_stack((np.gradient(jx, t), np.gradient(jy, t)))
            snap_int = _trapz(snap[:, 0] ** 2 + snap[:, 1] ** 2, t)
        else:
            snap_int = 0.0
    if polynomial is not None:
        out["max_speed"] = float(polynomial.max_speed())
        out["max_acceleration"] = float(polynomial.max_acceleration())
        out["length"] = float(polynomial.arc_length())
        jerk_int = float(polynomial.jerk_cost())
        snap_int = float(polynomial.snap_cost())
        exact = True
    out["integrated_jerk_sq"] = jerk_int
    out["integrated_snap_sq"] = snap_int
    out["costs_exact"] = bool(exact)
    eps = max(1e-6, 0.05 * out["max_speed"]) if speed_eps is None else float(speed_eps)
    curvature = _max_curvature_kernel(vx, vy, ax, ay, eps)
    out["max_curvature"] = float(curvature) if curvature >= 0.0 or curvature != curvature else 0.0
    if clearance_fn is not None:
        clearance = np.asarray(clearance_fn(traj.positions()), dtype=float).reshape(-1)
        out["min_clearance"] = float(clearance.min()) if clearance.size else math.nan
        out["mean_clearance"] = float(clearance.mean()) if clearance.size else math.nan
    return out


def _polyline_length(traj: Trajectory) -> float:
    """:func:`~.polyline.path_length` of the trajectory's positions (m), from its shared
    :meth:`~.trajectory.Trajectory.step_lengths` (the same values, summed the same way)."""
    if len(traj) < 2:
        return 0.0
    return float(traj.step_lengths().sum())


@njit(cache=True, nogil=True)
def _nan_max(best, v):
    """max(best, v) where a NaN, once seen, stays (numpy's ``max`` propagates NaN)."""
    if v > best or v != v or best != best:
        return v if best == best else best
    return best


@njit(cache=True, nogil=True)
def _sample_maxima_kernel(vx, vy, ax, ay, jx, jy, speeds):
    """(max hypot(vx, vy), max hypot(ax, ay), max jx^2 + jy^2) over the samples (-inf for
    none; NaN when one is NaN, as numpy's ``max``); the first two only when ``speeds``
    (else -inf).  Contract: six (N,) float64 arrays."""
    s_best = -math.inf
    a_best = -math.inf
    j_best = -math.inf
    for i in range(vx.shape[0]):
        if speeds:
            # a sample equal to the one before it (a plateau: stop-and-turn's cruise and
            # constant acceleration) has its value, already in the maximum
            if i == 0 or not (vx[i] == vx[i - 1] and vy[i] == vy[i - 1]):
                s_best = _hypot_max(s_best, vx[i], vy[i])
            if i == 0 or not (ax[i] == ax[i - 1] and ay[i] == ay[i - 1]):
                a_best = _hypot_max(a_best, ax[i], ay[i])
        j_best = _nan_max(j_best, jx[i] * jx[i] + jy[i] * jy[i])
    return s_best, a_best, j_best


@njit(cache=True, nogil=True, inline="always")
def _hypot_max(best, x, y):
    """``_nan_max(best, hypot(x, y))``, exactly, with ``hypot`` called only where the
    cheap sqrt(x^2 + y^2) (within a few ulps of it in its safe range 1e-300 .. 1e300)
    cannot rule the value out by :data:`_MARGIN` (NaN and the ends of the range: always
    ``hypot``)."""
    q = x * x + y * y
    if q > 1e-300 and q < 1e300 and math.sqrt(q) < best * (1.0 - _MARGIN):
        return best  # below the best so far (finite, so no NaN to propagate)
    return _nan_max(best, math.hypot(x, y))


#: Relative margin of the cheap bounds of the curvature pass (sqrt(x^2 + y^2) is within a
#: few ulps (~1e-15) of ``hypot``; decisions closer than this use the exact functions).
_MARGIN = 1e-12


@njit(cache=True, nogil=True)
def _max_curvature_kernel(vx, vy, ax, ay, eps):
    """max over the samples with speed hypot(vx, vy) > ``eps`` of |vx ay - vy ax| / speed^3
    (1/m; speed^3 by ``pow`` as numpy's ``**``), -1 when no sample moves, NaN when a value
    is NaN.  Exactly that value: ``hypot`` and ``pow`` are called only where the cheap
    sqrt(vx^2 + vy^2) (used in its safe range 1e-300 .. 1e300) cannot decide the speed test
    or rule the sample out as the maximum by :data:`_MARGIN`.  Contract: four (N,) float64
    arrays."""
    best = -1.0
    lo = eps * (1.0 - _MARGIN) if eps > 0 else eps * (1.0 + _MARGIN)
    hi = eps * (1.0 + _MARGIN) if eps > 0 else eps * (1.0 - _MARGIN)
    for i in range(vx.shape[0]):
        q = vx[i] * vx[i] + vy[i] * vy[i]
        cheap = q > 1e-300 and q < 1e300  # False for NaN
        if cheap:
            r = math.sqrt(q)
            if r < lo:
                continue  # not moving
            if not r > hi:
                cheap = False
        if not cheap:
            speed = math.hypot(vx[i], vy[i])
            if not speed > eps:
                continue
            r = speed
        cross = abs(vx[i] * ay[i] - vy[i] * ax[i])
        # a sample whose cheap value is at or below the best less the margin cannot raise
        # it (skipped: with best > 0 its exact value is below the best, with best == 0
        # it is cross == 0, exactly 0; a straight drive's samples); the others get the
        # exact value (NaN included)
        if cross / (r * r * r) <= best * (1.0 - _MARGIN):
            continue
        speed = math.hypot(vx[i], vy[i])
        best = _nan_max(best, cross / math.pow(speed, 3.0))
    return best
