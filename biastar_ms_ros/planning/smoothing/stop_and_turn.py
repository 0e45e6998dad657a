"""Stop-and-turn: the polyline itself, timed with a rest-to-rest trapezoid per segment.

The safe fallback of every smoother: it is exactly on the polyline, so it is collision
free whenever the polyline is.  Metres, seconds, map frame.
"""

from __future__ import annotations

import math
from typing import ClassVar, Optional

import numpy as np

from ..polyline import merge_collinear_points, remove_duplicate_points
from ..trajectory import Limits, Trajectory, sample_times
from .base import SmoothInput, SmoothResult, all_free
from .min_snap.time_allocation import rest_to_rest_time


def _trapezoid_state(
    tau: np.ndarray, length: np.ndarray, limits: Limits
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance (m), speed (m/s), acceleration (m/s^2) at local time ``tau`` (s) of a
    rest-to-rest trapezoid over ``length`` metres (``tau`` and ``length`` same shape)."""
    v, a = float(limits.max_velocity), float(limits.max_acceleration)
    v_peak = np.minimum(v, np.sqrt(np.maximum(length, 0.0) * a))
    t_acc = v_peak / a
    d_acc = 0.5 * a * t_acc * t_acc
    t_cruise = np.where(v_peak >= v, np.maximum(length - 2.0 * d_acc, 0.0) / v, 0.0)
    total = 2.0 * t_acc + t_cruise
    tau = np.clip(tau, 0.0, total)
    s = np.empty_like(tau)
    spd = np.empty_like(tau)
    acc = np.empty_like(tau)
    ph1 = tau < t_acc
    ph2 = (~ph1) & (tau < t_acc + t_cruise)
    ph3 = ~(ph1 | ph2)
    s[ph1] = 0.5 * a * tau[ph1] ** 2
    spd[ph1] = a * tau[ph1]
    acc[ph1] = a
    s[ph2] = d_acc[ph2] + v_peak[ph2] * (tau[ph2] - t_acc[ph2])
    spd[ph2] = v_peak[ph2]
    acc[ph2] = 0.0
    rem = total[ph3] - tau[ph3]
    s[ph3] = length[ph3] - 0.5 * a * rem ** 2
    spd[ph3] = a * rem
    acc[ph3] = np.where(rem > 0.0, -a, 0.0)
    return np.clip(s, 0.0, length), spd, acc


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
    idx = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, lengths.shape[0] - 1)
    s, spd, acc = _trapezoid_state(t - knots[idx], lengths[idx], limits)
    pos = pts[idx] + s[:, None] * dirs[idx]
    pos[-1] = pts[-1]
    vel = spd[:, None] * dirs[idx]
    accel = acc[:, None] * dirs[idx]
    zero = np.zeros(t.shape[0])
    # Heading: direction of the segment being driven (robot rotates at the vertex): one
    # atan2 per segment, the same values as per sample.
    return Trajectory(
        t=t, x=pos[:, 0].copy(), y=pos[:, 1].copy(), vx=vel[:, 0].copy(), vy=vel[:, 1].copy(),
        ax=accel[:, 0].copy(), ay=accel[:, 1].copy(), jx=zero, jy=zero.copy(),
        heading=np.arctan2(dirs[:, 1], dirs[:, 0])[idx],
        jerk_squared_integral=math.inf, snap_squared_integral=math.inf,
    )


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

