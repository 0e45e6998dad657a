"""Timed trajectories, kinematic limits and polyline helpers.

Everything here is in SI units in the map frame: positions in metres (x, y), time in
seconds, velocity m/s, acceleration m/s^2, jerk m/s^3, snap m/s^4, curvature 1/m,
heading in radians (atan2 of the velocity, counter-clockwise from +x).

Contents
--------
* :class:`Limits` -- maximum speed and maximum acceleration magnitude.
* :class:`Trajectory` -- uniformly sampled trajectory (t, position, velocity,
  acceleration, jerk, heading).
* Sampling helpers: :func:`sample_times`, :func:`time_step_for_spacing`.

Polyline helpers (validation, duplicates, lengths, densification, headings) are in
:mod:`.polyline`.

The smoothers and their time parametrisations are in :mod:`.smoothing`, the metrics of a
trajectory in :mod:`.metrics`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from numba import njit


#: Speeds (m/s) at or below this are treated as "at rest" for the heading.
SPEED_EPS = 1e-6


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
    sample gets ``default``.  ``vx``, ``vy``: (N,) m/s.  Validated here, then one compiled
    pass (:func:`_heading_kernel`: ``hypot`` and ``atan2`` of libm, the functions numpy's
    ``hypot`` / ``arctan2`` call on this platform).
    """
    vx = np.ascontiguousarray(vx, dtype=np.float64).reshape(-1)
    vy = np.ascontiguousarray(vy, dtype=np.float64).reshape(-1)
    if vx.shape != vy.shape:
        raise ValueError(f"vx and vy must have the same length, got {vx.shape} and {vy.shape}")
    out = np.empty(vx.shape[0])
    _heading_kernel(vx, vy, float(speed_eps), float(default), out)
    return out


@njit(cache=True, nogil=True)
def _moving(vx, vy, lo, hi, eps):
    """hypot(vx, vy) > eps, exactly: decided by the cheap sqrt(vx^2 + vy^2) (within a few
    ulps of ``hypot`` in its safe range 1e-300 .. 1e300) when it is outside [lo, hi] (eps
    widened by 1e-12 relative), else by ``hypot``."""
    q = vx * vx + vy * vy
    if q > 1e-300 and q < 1e300:  # False for NaN
        r = math.sqrt(q)
        if r > hi:
            return True
        if r < lo:
            return False
    return math.hypot(vx, vy) > eps


@njit(cache=True, nogil=True)
def _heading_kernel(vx, vy, eps, default, out):
    """out[i] = atan2(vy[j], vx[j]) for j the last sample <= i with hypot(vx, vy) > eps (the
    first such sample before it, ``default`` everywhere when there is none).  Contract:
    vx, vy, out (N,) float64 (shapes checked by :func:`heading_from_velocity`)."""
    n = vx.shape[0]
    lo = eps * (1.0 - 1e-12) if eps > 0 else eps * (1.0 + 1e-12)
    hi = eps * (1.0 + 1e-12) if eps > 0 else eps * (1.0 - 1e-12)
    first = -1
    for i in range(n):
        if _moving(vx[i], vy[i], lo, hi, eps):
            first = i
            break
    if first < 0:
        for i in range(n):
            out[i] = default
        return
    held = math.atan2(vy[first], vx[first])
    for i in range(first):
        out[i] = held
    for i in range(first, n):
        if _moving(vx[i], vy[i], lo, hi, eps):
            held = math.atan2(vy[i], vx[i])
        out[i] = held


@dataclass
class Trajectory:
    """A time-sampled planar trajectory in the map frame.

    All arrays have shape (N,).  ``t`` is in seconds and starts at 0; positions in metres,
    velocities m/s, accelerations m/s^2, jerks m/s^3, heading rad.

    ``jerk_squared_integral`` / ``snap_squared_integral`` hold the exact integrals
    int |jerk|^2 dt (m^2/s^5) and int |snap|^2 dt (m^2/s^7) when the producer knows them
    (polynomials: exact; stop-and-turn: ``inf`` because the acceleration jumps), else
    ``None`` and :func:`~.metrics.trajectory_metrics` estimates them numerically from the samples.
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

    def step_lengths(self) -> np.ndarray:
        """(N - 1,) metres: the length of every chord between consecutive positions,
        ``np.hypot(*np.diff(positions(), axis=0).T)`` (the values of
        :func:`~.polyline.path_length` and :func:`~.polyline.cumulative_arc_length`; one
        compiled pass, :func:`_step_lengths_kernel`), computed once per trajectory and
        shared (read-only) by its users (the arc-length path's times and the length
        metric); the positions must not be modified in place after it."""
        cached = self.__dict__.get("_step_lengths")
        if cached is None or cached[0] is not self.x or cached[1] is not self.y:
            n = len(self)
            steps = np.empty(max(n - 1, 0))
            if n > 1:
                _step_lengths_kernel(np.ascontiguousarray(self.x, dtype=np.float64),
                                     np.ascontiguousarray(self.y, dtype=np.float64), steps)
            steps.setflags(write=False)
            cached = self.__dict__["_step_lengths"] = (self.x, self.y, steps)
        return cached[2]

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


@njit(cache=True, nogil=True)
def _step_lengths_kernel(x, y, out):
    """out[i] = hypot(x[i + 1] - x[i], y[i + 1] - y[i]) (libm's ``hypot``, the function
    numpy's ``hypot`` calls on this platform: the same values), ``hypot`` called once per
    run of equal differences (a function of them alone; stop-and-turn's cruise repeats
    them).  Contract: x, y (N,) float64, out (N - 1,)."""
    pdx = math.nan
    pdy = math.nan
    prev = 0.0
    for i in range(out.shape[0]):
        dx = x[i + 1] - x[i]
        dy = y[i + 1] - y[i]
        if not (dx == pdx and dy == pdy):  # (NaN: never equal, always hypot)
            prev = math.hypot(dx, dy)
            pdx = dx
            pdy = dy
        out[i] = prev


# --------------------------------------------------------------------------------------
# Sampling helpers
# --------------------------------------------------------------------------------------
#: Most samples one trajectory may have (:func:`sample_times` raises
#: :class:`SampleCountError` beyond it: memory stays bounded on absurd limits or periods).
MAX_SAMPLES = 1_000_000


class SampleCountError(ValueError):
    """A trajectory would need more than :data:`MAX_SAMPLES` samples (the message says how
    many, from which duration and period)."""


def sample_times(duration_s: float, sample_period_s: float) -> np.ndarray:
    """Times 0, dt, 2 dt, ... < duration, plus the final time ``duration_s`` (seconds).

    Raises :class:`SampleCountError` if that is more than :data:`MAX_SAMPLES` samples
    (or the duration is not finite)."""
    n, duration_s = _sample_bound(duration_s, sample_period_s)
    if n < 0:
        return np.zeros(1)
    out = np.empty(n + 2)
    m = _sample_times_kernel(n, float(sample_period_s), duration_s, out)
    return out[:m]


def _sample_bound(duration_s: float, sample_period_s: float) -> tuple[int, float]:
    """:func:`sample_times`' checks (the same errors) and its n = floor(duration / period
    + 1e-9) with the duration as a float; n = -1 for a duration <= 0 (one time, 0)."""
    if not (sample_period_s > 0.0 and math.isfinite(sample_period_s)):
        raise ValueError("sample_period_s must be finite and > 0")
    duration_s = float(duration_s)
    if not (duration_s > 0.0):
        return -1, duration_s
    count = duration_s / sample_period_s
    if not (count <= MAX_SAMPLES):
        raise SampleCountError(
            f"a trajectory of {duration_s:.6g} s sampled every {sample_period_s:.6g} s needs "
            f"{count:.3g} samples, more than the cap of {MAX_SAMPLES:.0e}")
    return int(math.floor(duration_s / sample_period_s + 1e-9)), duration_s


def sample_time_count(duration_s: float, sample_period_s: float) -> tuple[int, float]:
    """(N, last): the number of times :func:`sample_times` returns and its last time (s),
    without building them (the same checks and errors): times k * period (float64(k)
    times ``sample_period_s``) for k < N - 1, then ``last`` (the duration; 0 for a
    duration <= 0, N = 1)."""
    n, duration_s = _sample_bound(duration_s, sample_period_s)
    if n < 0:
        return 1, 0.0
    return int(_sample_count_kernel(n, float(sample_period_s), duration_s)), duration_s


@njit(cache=True, nogil=True)
def _sample_count_kernel(n, period, duration):
    """The count :func:`_sample_times_kernel` returns, by binary search on k (k * period
    increases with k, so the times kept are a prefix): the first k <= n with not k *
    period < duration (1 - 1e-12) (n + 1 when none), plus one for the final time."""
    bound = duration * (1.0 - 1e-12)
    lo = 0
    hi = n + 1
    while lo < hi:
        mid = (lo + hi) >> 1
        if float(mid) * period < bound:
            lo = mid + 1
        else:
            hi = mid
    return lo + 1


@njit(cache=True, nogil=True)
def _sample_times_kernel(n, period, duration, out):
    """out[k] = k * period (float64(k) times ``period``, numpy's ``arange(n + 1) * period``)
    for the k <= n with k * period < duration (1 - 1e-12) (a prefix: the times increase),
    then ``duration``; returns the count.  One pass instead of numpy's four (arange,
    product, mask, append).  Contract: n >= 0, out (>= n + 2,) float64."""
    bound = duration * (1.0 - 1e-12)
    m = 0
    for k in range(n + 1):
        v = float(k) * period
        if not v < bound:
            break
        out[m] = v
        m += 1
    out[m] = duration
    return m + 1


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
