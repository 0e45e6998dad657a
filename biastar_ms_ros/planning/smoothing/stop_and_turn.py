"""Stop-and-turn: the polyline itself, timed with a rest-to-rest trapezoid per segment.

The safe fallback of every smoother: it is exactly on the polyline, so it is collision
free whenever the polyline is.  Metres, seconds, map frame.
"""

from __future__ import annotations

import math
from typing import ClassVar, Optional

import numpy as np
from numba import njit

from ..polyline import merge_collinear_points, remove_duplicate_points
from ..trajectory import Limits, Trajectory, sample_times
from .base import SmoothInput, SmoothResult, all_free
from .min_snap.time_allocation import rest_to_rest_time


def stop_and_turn_trajectory(
    points: np.ndarray, limits: Limits = Limits(), sample_period_s: float = 0.05
) -> Trajectory:
    """Time the polyline through ``points`` (K, 2, metres) stopping at every vertex.

    Each segment gets a rest-to-rest trapezoidal (triangular if short) speed profile
    bounded by ``limits``; the robot turns in place (instantaneously -- no angular limit
    is modelled) at every vertex.  Consecutive duplicates are removed and straight-on
    interior vertices are merged (the path is the same, so no stop is needed there).
    Positions are exactly on the polyline, so the result is collision free whenever the
    polyline is.  Jerk samples are the almost-everywhere derivative (0); the exact
    ``jerk_squared_integral``/``snap_squared_integral`` are ``inf`` because acceleration
    jumps.  A single point (or start == goal) gives a one-sample trajectory at rest.
    """
    limits.validate()
    pts = merge_collinear_points(remove_duplicate_points(points))
    if pts.shape[0] < 2:
        return Trajectory.at_rest(pts[0])
    seg = np.diff(pts, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    dirs = seg / lengths[:, None]
    seg_t = rest_to_rest_time(lengths, limits)
    knots = np.concatenate(([0.0], np.cumsum(seg_t)))
    t = sample_times(float(knots[-1]), sample_period_s)
    # Heading: direction of the segment being driven (robot rotates at the vertex): one
    # atan2 per segment, the same values as per sample.
    yaw = np.arctan2(dirs[:, 1], dirs[:, 0])
    rows = np.empty((7, t.shape[0]))
    _stop_and_turn_kernel(np.ascontiguousarray(pts), np.ascontiguousarray(dirs), lengths,
                          knots, yaw, t, float(limits.max_velocity),
                          float(limits.max_acceleration), rows)
    return Trajectory(
        t=t, x=rows[0], y=rows[1], vx=rows[2], vy=rows[3], ax=rows[4], ay=rows[5],
        jx=np.zeros(t.shape[0]), jy=np.zeros(t.shape[0]), heading=rows[6],
        jerk_squared_integral=math.inf, snap_squared_integral=math.inf,
    )


@njit(cache=True, nogil=True)
def _stop_and_turn_kernel(pts, dirs, lengths, knots, yaw, t, v, a, rows):
    """The samples of :func:`stop_and_turn_trajectory` at the sorted times ``t`` (N,) s:
    rows 0-1 position (m), 2-3 velocity (m/s), 4-5 acceleration (m/s^2), 6 heading (rad) =
    ``yaw`` of the segment.  Segment j of sample i: the last knot <= t[i] (numpy's
    ``searchsorted(side='right') - 1``) clipped to [0, S - 1]; then the trapezoid's
    operations in the order of the numpy code it replaced (the same values: the reference in
    test_sampling_kernels), the position pts[j] + s dirs[j] and the
    last sample exactly the last vertex.  Contract: pts (S + 1, 2), dirs (S, 2), lengths,
    yaw (S,), knots (S + 1,) non-decreasing from 0, t (N,) non-decreasing, rows (7, N)."""
    s_count = lengths.shape[0]
    n = t.shape[0]
    # the trapezoid of every segment, once (the same operations per segment as per sample)
    peaks = np.empty(s_count)
    accs = np.empty(s_count)
    d_accs = np.empty(s_count)
    cruises = np.empty(s_count)
    totals = np.empty(s_count)
    for k in range(s_count):
        length = lengths[k]
        lp = length if length > 0.0 else 0.0
        r = math.sqrt(lp * a)
        v_peak = v if v <= r else r  # np.minimum (no NaN here)
        t_acc = v_peak / a
        d_acc = 0.5 * a * t_acc * t_acc
        t_cruise = 0.0
        if v_peak >= v:
            c = length - 2.0 * d_acc
            t_cruise = (c if c > 0.0 else 0.0) / v
        peaks[k] = v_peak
        accs[k] = t_acc
        d_accs[k] = d_acc
        cruises[k] = t_cruise
        totals[k] = 2.0 * t_acc + t_cruise
    j = 0
    for i in range(n):
        x = t[i]
        while j + 1 <= s_count and knots[j + 1] <= x:
            j += 1
        k = j if j < s_count else s_count - 1
        length = lengths[k]
        tau = x - knots[k]
        v_peak = peaks[k]
        t_acc = accs[k]
        d_acc = d_accs[k]
        t_cruise = cruises[k]
        total = totals[k]
        if tau < 0.0:
            tau = 0.0
        if tau > total:
            tau = total
        if tau < t_acc:
            s = 0.5 * a * (tau * tau)
            spd = a * tau
            acc = a
        elif tau < t_acc + t_cruise:
            s = d_acc + v_peak * (tau - t_acc)
            spd = v_peak
            acc = 0.0
        else:
            rem = total - tau
            s = length - 0.5 * a * (rem * rem)
            spd = a * rem
            acc = -a if rem > 0.0 else 0.0
        if s < 0.0:
            s = 0.0
        if s > length:
            s = length
        rows[0, i] = pts[k, 0] + s * dirs[k, 0]
        rows[1, i] = pts[k, 1] + s * dirs[k, 1]
        rows[2, i] = spd * dirs[k, 0]
        rows[3, i] = spd * dirs[k, 1]
        rows[4, i] = acc * dirs[k, 0]
        rows[5, i] = acc * dirs[k, 1]
        rows[6, i] = yaw[k]
    if n:
        rows[0, n - 1] = pts[s_count, 0]
        rows[1, n - 1] = pts[s_count, 1]


def stop_and_turn_result(inp: SmoothInput, reason: str, fixes: int, iterations: int,
                         fallback: Optional[str], notes: tuple = ()) -> SmoothResult:
    """Stop-and-turn along the input polyline, with ``reason`` (and ``notes``) as the message:
    the smoother ``none`` and the last fallback of minimum snap.  Collision free when the
    polyline is and every trajectory sample is free."""
    traj = stop_and_turn_trajectory(inp.pts, inp.limits, inp.options.sample_period_s)
    msg = "; ".join([reason] + list(notes))
    free = inp.polyline_free and bool(all_free(inp.is_free, traj.positions()).all())
    return inp.result(traj, inp.pts, msg, collision_free=free, collision_fixes=fixes,
                      fallback=fallback, iterations=iterations)


class StopAndTurnSmoother:
    """No smoothing: the polyline timed with stop-and-turn (option name ``none``)."""

    name: ClassVar[str] = "stop_and_turn"
    aliases: ClassVar[tuple[str, ...]] = ("none",)
    listed_name: ClassVar[str] = "none"
    max_control_points: ClassVar[Optional[int]] = None

    def smooth(self, inp: SmoothInput) -> SmoothResult:
        return stop_and_turn_result(inp, "stop-and-turn along the polyline", 0, 0, None)

