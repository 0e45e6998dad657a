"""Metrics of a timed trajectory: duration, length, maxima, curvature, jerk and snap.

SI units in the map frame (metres, seconds, 1/m).
"""

from __future__ import annotations

import math
from typing import Callable, Optional

import numpy as np

from .polyline import path_length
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
    pos = traj.positions()
    vel = traj.velocities()
    acc = traj.accelerations()
    jerk = traj.jerks()
    speed = np.hypot(vel[:, 0], vel[:, 1])
    acc_mag = np.hypot(acc[:, 0], acc[:, 1])
    jerk_mag2 = jerk[:, 0] ** 2 + jerk[:, 1] ** 2
    out: dict = {
        "duration": traj.duration_s,
        "length": path_length(pos),
        "max_speed": float(speed.max()) if speed.size else 0.0,
        "max_acceleration": float(acc_mag.max()) if acc_mag.size else 0.0,
        "max_jerk": float(np.sqrt(jerk_mag2.max())) if jerk_mag2.size else 0.0,
        "num_samples": int(t.shape[0]),
    }
    exact = traj.jerk_squared_integral is not None and traj.snap_squared_integral is not None
    if exact:
        jerk_int = float(traj.jerk_squared_integral)
        snap_int = float(traj.snap_squared_integral)
    else:
        jerk_int = _trapz(jerk_mag2, t)
        if t.shape[0] >= 3 and np.all(np.diff(t) > 0):
            snap = np.column_stack((np.gradient(jerk[:, 0], t), np.gradient(jerk[:, 1], t)))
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
    moving = speed > eps
    if np.any(moving):
        cross = np.abs(vel[moving, 0] * acc[moving, 1] - vel[moving, 1] * acc[moving, 0])
        out["max_curvature"] = float(np.max(cross / speed[moving] ** 3))
    else:
        out["max_curvature"] = 0.0
    if clearance_fn is not None:
        clearance = np.asarray(clearance_fn(pos), dtype=float).reshape(-1)
        out["min_clearance"] = float(clearance.min()) if clearance.size else math.nan
        out["mean_clearance"] = float(clearance.mean()) if clearance.size else math.nan
    return out
