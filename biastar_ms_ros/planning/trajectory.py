"""Timed trajectories, kinematic limits, metrics and simple time parametrisations.

Everything here is in SI units in the map frame: positions in metres (x, y), time in
seconds, velocity m/s, acceleration m/s^2, jerk m/s^3, snap m/s^4, curvature 1/m,
heading in radians (atan2 of the velocity, counter-clockwise from +x).

Contents
--------
* :class:`Limits` -- maximum speed and maximum acceleration magnitude.
* :class:`Trajectory` -- uniformly sampled trajectory (t, position, velocity,
  acceleration, jerk, heading).
* :func:`trajectory_metrics` -- max speed / acceleration / curvature, integrated squared
  jerk and snap, duration, length, optional clearance.
* :func:`stop_and_turn_trajectory` -- the polyline itself, timed with a rest-to-rest
  trapezoidal (or triangular) speed profile on every segment.  This is the safe fallback:
  it is exactly on the polyline, so it is collision free whenever the polyline is.
* :func:`curvature_limited_speed_profile` -- speed profile along an arbitrary curve
  (used by the Bezier baseline).
* Sampling helpers: :func:`sample_times`, :func:`time_step_for_spacing`,
  :func:`densify_polyline`, :func:`path_length`, :func:`rest_to_rest_time`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from .grid import cell_path_length

#: Speeds (m/s) at or below this are treated as "at rest" for the heading.
SPEED_EPS = 1e-6

#: Consecutive points closer than this (metres) are treated as duplicates.
DUPLICATE_EPS_M = 1e-9


# --------------------------------------------------------------------------------------
# Limits
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Limits:
    """Kinematic limits of the robot.

    Attributes:
        max_velocity: maximum speed |v| in m/s (> 0).
        max_acceleration: maximum acceleration magnitude |a| in m/s^2 (> 0).  For
            curves it bounds the total (tangential + centripetal) acceleration.
    """

    max_velocity: float = 0.5
    max_acceleration: float = 1.0

    def validate(self) -> "Limits":
        """Return ``self`` or raise ``ValueError`` if a limit is not finite and > 0."""
        for name in ("max_velocity", "max_acceleration"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"Limits.{name} must be finite and > 0, got {value!r}")
        return self


# --------------------------------------------------------------------------------------
# Trajectory
# --------------------------------------------------------------------------------------
def heading_from_velocity(
    vx: np.ndarray, vy: np.ndarray, speed_eps: float = SPEED_EPS, default: float = 0.0
) -> np.ndarray:
    """Heading (rad) = atan2(vy, vx), robust where the robot is (almost) at rest.

    Where speed <= ``speed_eps`` (m/s) the last heading is held; samples before the first
    movement take the heading of the first movement.  If the robot never moves, every
    sample gets ``default``.
    """
    vx = np.asarray(vx, dtype=float)
    vy = np.asarray(vy, dtype=float)
    n = vx.shape[0]
    if n == 0:
        return np.zeros(0)
    moving = np.hypot(vx, vy) > speed_eps
    if not np.any(moving):
        return np.full(n, float(default))
    raw = np.arctan2(vy, vx)
    idx = np.where(moving, np.arange(n), -1)
    idx = np.maximum.accumulate(idx)
    idx[idx < 0] = int(np.argmax(moving))  # before the first movement
    return raw[idx]


@dataclass
class Trajectory:
    """A time-sampled planar trajectory in the map frame.

    All arrays have shape (N,).  ``t`` is in seconds and starts at 0; positions in metres,
    velocities m/s, accelerations m/s^2, jerks m/s^3, heading rad.

    ``jerk_squared_integral`` / ``snap_squared_integral`` hold the exact integrals
    int |jerk|^2 dt (m^2/s^5) and int |snap|^2 dt (m^2/s^7) when the producer knows them
    (polynomials: exact; stop-and-turn: ``inf`` because the acceleration jumps), else
    ``None`` and :func:`trajectory_metrics` estimates them numerically from the samples.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    jx: np.ndarray
    jy: np.ndarray
    heading: np.ndarray
    jerk_squared_integral: Optional[float] = None
    snap_squared_integral: Optional[float] = None

    @classmethod
    def from_derivatives(
        cls,
        t: np.ndarray,
        pos: np.ndarray,
        vel: np.ndarray,
        acc: np.ndarray,
        jerk: np.ndarray,
        jerk_squared_integral: Optional[float] = None,
        snap_squared_integral: Optional[float] = None,
        speed_eps: float = SPEED_EPS,
    ) -> "Trajectory":
        """Build from (N,) times and (N, 2) position/velocity/acceleration/jerk arrays."""
        t = np.asarray(t, dtype=float).reshape(-1)
        pos, vel, acc, jerk = (np.asarray(a, dtype=float).reshape(-1, 2) for a in (pos, vel, acc, jerk))
        heading = heading_from_velocity(vel[:, 0], vel[:, 1], speed_eps)
        return cls(
            t=t,
            x=pos[:, 0].copy(),
            y=pos[:, 1].copy(),
            vx=vel[:, 0].copy(),
            vy=vel[:, 1].copy(),
            ax=acc[:, 0].copy(),
            ay=acc[:, 1].copy(),
            jx=jerk[:, 0].copy(),
            jy=jerk[:, 1].copy(),
            heading=heading,
            jerk_squared_integral=jerk_squared_integral,
            snap_squared_integral=snap_squared_integral,
        )

    @classmethod
    def at_rest(cls, point: np.ndarray, heading: float = 0.0) -> "Trajectory":
        """A single sample at ``point`` (metres) with zero velocity, duration 0."""
        p = np.asarray(point, dtype=float).reshape(2)
        z = np.zeros(1)
        return cls(
            t=z.copy(), x=np.array([p[0]]), y=np.array([p[1]]),
            vx=z.copy(), vy=z.copy(), ax=z.copy(), ay=z.copy(), jx=z.copy(), jy=z.copy(),
            heading=np.array([float(heading)]),
            jerk_squared_integral=0.0, snap_squared_integral=0.0,
        )

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration_s(self) -> float:
        """Duration in seconds (t[-1] - t[0]; 0 for fewer than two samples)."""
        return float(self.t[-1] - self.t[0]) if len(self) > 1 else 0.0

    def positions(self) -> np.ndarray:
        """(N, 2) positions (x, y) in metres."""
        return np.column_stack((self.x, self.y))

    def velocities(self) -> np.ndarray:
        """(N, 2) velocities in m/s."""
        return np.column_stack((self.vx, self.vy))

    def accelerations(self) -> np.ndarray:
        """(N, 2) accelerations in m/s^2."""
        return np.column_stack((self.ax, self.ay))

    def jerks(self) -> np.ndarray:
        """(N, 2) jerks in m/s^3."""
        return np.column_stack((self.jx, self.jy))

    def speeds(self) -> np.ndarray:
        """(N,) speeds in m/s."""
        return np.hypot(self.vx, self.vy)


# --------------------------------------------------------------------------------------
# Small geometric / sampling helpers
# --------------------------------------------------------------------------------------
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
    must be free of consecutive duplicates.
    """
    pts = as_points(points)
    if pts.shape[0] < 3:
        return pts.copy()
    kept = [pts[0]]
    for i in range(1, pts.shape[0] - 1):
        d0 = pts[i] - kept[-1]
        d1 = pts[i + 1] - pts[i]
        n0 = float(np.hypot(*d0))
        n1 = float(np.hypot(*d1))
        if n0 == 0.0 or n1 == 0.0:
            continue
        cross = (d0[0] * d1[1] - d0[1] * d1[0]) / (n0 * n1)
        dot = (d0[0] * d1[0] + d0[1] * d1[1]) / (n0 * n1)
        if abs(cross) <= angle_eps_rad and dot > 0.0:
            continue
        kept.append(pts[i])
    kept.append(pts[-1])
    return np.array(kept, dtype=float)


path_length = cell_path_length  # one polyline length for every stage (grid.py)


def densify_polyline(points: np.ndarray, max_spacing_m: float) -> np.ndarray:
    """Points along the polyline, every vertex included, consecutive spacing <= max_spacing_m.

    Returns an (M, 2) array in metres; used to collision-check a polyline.
    """
    if not (max_spacing_m > 0.0 and math.isfinite(max_spacing_m)):
        raise ValueError("max_spacing_m must be finite and > 0")
    pts = as_points(points)
    if pts.shape[0] == 1:
        return pts.copy()
    seg = np.diff(pts, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    n_int = np.maximum(1, np.ceil(lengths / max_spacing_m).astype(int))
    seg_idx = np.repeat(np.arange(seg.shape[0]), n_int)
    starts = np.concatenate(([0], np.cumsum(n_int)[:-1]))
    frac = (np.arange(seg_idx.shape[0]) - starts[seg_idx]) / n_int[seg_idx]
    out = pts[seg_idx] + frac[:, None] * seg[seg_idx]
    return np.vstack((out, pts[-1:]))


def sample_times(duration_s: float, sample_period_s: float) -> np.ndarray:
    """Times 0, dt, 2 dt, ... < duration, plus the final time ``duration_s`` (seconds)."""
    if not (sample_period_s > 0.0 and math.isfinite(sample_period_s)):
        raise ValueError("sample_period_s must be finite and > 0")
    duration_s = float(duration_s)
    if not (duration_s > 0.0):
        return np.zeros(1)
    n = int(math.floor(duration_s / sample_period_s + 1e-9))
    t = np.arange(n + 1) * sample_period_s
    t = t[t < duration_s * (1.0 - 1e-12)]
    return np.append(t, duration_s)


def time_step_for_spacing(max_speed_mps: float, max_spacing_m: float, max_dt_s: float = 1.0) -> float:
    """Largest time step dt (s) with ``max_speed * dt <= max_spacing`` (capped at max_dt_s).

    Sampling a trajectory whose speed never exceeds ``max_speed_mps`` with this step
    gives consecutive samples at most ``max_spacing_m`` apart along the curve.
    """
    if not (max_spacing_m > 0.0):
        raise ValueError("max_spacing_m must be > 0")
    if max_speed_mps <= 0.0 or not math.isfinite(max_speed_mps):
        return float(max_dt_s)
    return float(min(max_dt_s, max_spacing_m / max_speed_mps))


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
    # the two passes on Python floats (the same double arithmetic as numpy scalars,
    # without the per-element indexing overhead)
    vl, ll = v.tolist(), lengths.tolist()
    for i in range(k - 1):  # forward: reachable from the previous vertex
        vl[i + 1] = min(vl[i + 1], math.sqrt(vl[i] * vl[i] + 2.0 * amax * ll[i]))
    for i in range(k - 2, -1, -1):  # backward: can still slow down for the next one
        vl[i] = min(vl[i], math.sqrt(vl[i + 1] * vl[i + 1] + 2.0 * amax * ll[i]))
    return np.array(vl, dtype=float)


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


# --------------------------------------------------------------------------------------
# Stop-and-turn
# --------------------------------------------------------------------------------------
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
    traj = Trajectory.from_derivatives(
        t, pos, vel, accel, np.zeros_like(pos),
        jerk_squared_integral=math.inf, snap_squared_integral=math.inf,
    )
    # Heading: direction of the segment being driven (robot rotates at the vertex).
    traj.heading = np.arctan2(dirs[idx, 1], dirs[idx, 0])
    return traj


# --------------------------------------------------------------------------------------
# Speed profile along a curve (used by the Bezier baseline)
# --------------------------------------------------------------------------------------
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
    vl, dl = v.tolist(), ds.tolist()  # Python floats: same arithmetic, no indexing overhead
    for i in range(m - 1):  # forward pass
        vl[i + 1] = min(vl[i + 1], math.sqrt(vl[i] * vl[i] + 2.0 * a_t * dl[i]))
    for i in range(m - 2, -1, -1):  # backward pass
        vl[i] = min(vl[i], math.sqrt(vl[i + 1] * vl[i + 1] + 2.0 * a_t * dl[i]))
    v = np.array(vl, dtype=float).reshape(v.shape)
    vsum = v[:-1] + v[1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        dt = np.where(vsum > 0.0, 2.0 * ds / np.where(vsum > 0.0, vsum, 1.0), 0.0)
        acc = np.where(ds > 0.0, (v[1:] ** 2 - v[:-1] ** 2) / (2.0 * np.where(ds > 0.0, ds, 1.0)), 0.0)
    t = np.concatenate(([0.0], np.cumsum(dt)))
    return v, acc, t


# --------------------------------------------------------------------------------------
# Metrics
# --------------------------------------------------------------------------------------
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
