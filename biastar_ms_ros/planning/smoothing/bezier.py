"""Global Bezier curve baseline (paper eq. 19), evaluated stably for many control points.

    B(u) = sum_{i=0}^{n} C(n, i) (1 - u)^(n - i) u^i P_i,   u in [0, 1],  n = K - 1

(the paper writes the same sum with 1-based indices).  The Bernstein weights are computed
in log space, log C(n, i) + i log u + (n - i) log(1 - u) with ``gammaln``, so 500+
control points neither overflow nor lose the endpoints (B(0) = P_0 and
B(1) = P_n exactly).  Points in metres (map frame), times in seconds.

The curve only *approximates* the control polygon: it passes through the first and last
control point but generally not through the others, so it can cut corners and hit
obstacles -- the paper reports exactly that for its BiA*-Bezier baseline.  Nothing here
repairs collisions; :func:`biastar_ms_ros.planning.smoothing.safe.smooth_safe` with
``method='bezier'`` reports them honestly (``collision_free=False``).
"""

from __future__ import annotations

import math
from typing import Callable, ClassVar, Optional

import numpy as np
import scipy.sparse as sp
from scipy.special import gammaln

from ..polyline import as_points, cumulative_arc_length, remove_duplicate_points
from ..trajectory import Limits, Trajectory, sample_times
from .base import SmoothInput, SmoothResult
from .min_snap.time_allocation import curvature_limited_speed_profile

#: Maximum number of Bernstein weights evaluated at once: the memory bound of an evaluation
#: and its unit of work between two polls of the plan's budget (``poll``: a chunk takes
#: ~10 ms; the curve's evaluations poll before every chunk, so a spent budget stops a
#: Bezier plan after at most the chunk in progress, whatever the control point and sample
#: counts).
CHUNK_ENTRIES = 1 << 18

#: A poll of the plan's budget: raises when it is spent (None: never polled).
Poll = Optional[Callable[[], None]]


def _log_binomials(n: int) -> np.ndarray:
    i = np.arange(n + 1, dtype=float)
    return gammaln(n + 1.0) - gammaln(i + 1.0) - gammaln(n - i + 1.0)


def _log_weights(n: int, u: np.ndarray, idx: np.ndarray, log_binom: np.ndarray) -> np.ndarray:
    """log b_{i,n}(u) for parameters u (N,) and indices idx (N, W); -inf where zero."""
    inner = (u > 0.0) & (u < 1.0)
    lu = np.log(np.where(inner, u, 0.5))
    l1u = np.log1p(-np.where(inner, u, 0.5))
    out = log_binom[idx] + idx * lu[:, None] + (n - idx) * l1u[:, None]
    # u = 0 or 1: the basis is one-hot (b_0 = 1 at u = 0, b_n = 1 at u = 1)
    out[u <= 0.0] = np.where(idx[u <= 0.0] == 0, 0.0, -np.inf)
    out[u >= 1.0] = np.where(idx[u >= 1.0] == n, 0.0, -np.inf)
    return out


def bernstein_basis(degree: int, u: np.ndarray) -> np.ndarray:
    """Bernstein weights b_{i,n}(u) for i = 0..n at parameters u (N,) -> (N, n+1).

    Computed as exp(log C(n, i) + i log u + (n - i) log(1 - u)); rows sum to 1.
    """
    n = int(degree)
    u = np.clip(np.asarray(u, dtype=float).reshape(-1), 0.0, 1.0)
    if n == 0:
        return np.ones((u.shape[0], 1))
    idx = np.broadcast_to(np.arange(n + 1), (u.shape[0], n + 1))
    return np.exp(_log_weights(n, u, idx, _log_binomials(n)))


def _hodograph(points: np.ndarray, order: int) -> np.ndarray:
    """Control points of the order-th derivative curve (degree n - order)."""
    p = np.asarray(points, dtype=float)
    for _ in range(order):
        n = p.shape[0] - 1
        if n == 0:
            return np.zeros((1, 2))
        p = n * np.diff(p, axis=0)
    return p


def bezier_evaluate(points: np.ndarray, u: np.ndarray, derivative: int = 0,
                    poll: Poll = None) -> np.ndarray:
    """B^(derivative)(u) for control points (K, 2) metres at u (N,) in [0, 1] -> (N, 2).

    Derivatives are with respect to u (metres per unit parameter).  For high degrees
    only the Bernstein weights with |i - n u| <= 5 sqrt(n) are summed: by Hoeffding's
    inequality the neglected weights sum to < 2 exp(-50) ~ 4e-22, and 2000 control
    points stay cheap.  Evaluated in chunks of at most :data:`CHUNK_ENTRIES` weights;
    ``poll`` (the budget's, raising when spent) is called before every chunk.
    """
    ctrl = _hodograph(as_points(points), int(derivative))
    u = np.clip(np.asarray(u, dtype=float).reshape(-1), 0.0, 1.0)
    n = ctrl.shape[0] - 1
    out = np.empty((u.shape[0], 2))
    if n == 0:
        out[:] = ctrl[0]
        return out
    log_binom = _log_binomials(n)
    half = int(math.ceil(5.0 * math.sqrt(n))) + 1  # Hoeffding: tail mass < 2 exp(-50)
    width = min(n + 1, 2 * half + 1)
    step = max(1, CHUNK_ENTRIES // width)
    for a in range(0, u.shape[0], step):
        if poll is not None:
            poll()
        uc = u[a:a + step]
        start = np.clip(np.round(n * uc).astype(np.int64) - half, 0, n + 1 - width)
        idx = start[:, None] + np.arange(width)[None, :]
        w = np.exp(_log_weights(n, uc, idx, log_binom))
        rows = uc.shape[0]
        mat = sp.csr_matrix((w.ravel(), idx.ravel(), np.arange(0, rows * width + 1, width)),
                            shape=(rows, n + 1))
        out[a:a + step] = mat @ ctrl
    if derivative == 0 and u.shape[0]:
        ends = as_points(points)
        out[u <= 0.0] = ends[0]
        out[u >= 1.0] = ends[-1]
    return out


def bezier_curve(points: np.ndarray, num_samples: int, poll: Poll = None) -> np.ndarray:
    """``num_samples`` points (N, 2) of the global Bezier curve at uniform u in [0, 1].

    Endpoints equal the first and last control point exactly.
    """
    num_samples = int(num_samples)
    if num_samples < 1:
        raise ValueError("num_samples must be >= 1")
    u = np.linspace(0.0, 1.0, num_samples) if num_samples > 1 else np.zeros(1)
    return bezier_evaluate(points, u, 0, poll)


def bezier_samples_by_spacing(points: np.ndarray, max_spacing_m: float,
                              poll: Poll = None) -> np.ndarray:
    """Curve samples with arc length <= ``max_spacing_m`` between consecutive samples.

    Uses the hodograph bound |B'(u)| <= max_i |n (P_{i+1} - P_i)| (convex hull property),
    so N = ceil(bound / spacing) uniform steps in u suffice.  ``poll``: as for
    :func:`bezier_evaluate`.
    """
    if not (max_spacing_m > 0.0 and math.isfinite(max_spacing_m)):
        raise ValueError("max_spacing_m must be finite and > 0")
    ctrl = as_points(points)
    if ctrl.shape[0] < 2:
        return ctrl.copy()
    bound = float(np.max(np.hypot(*_hodograph(ctrl, 1).T)))
    n_int = max(1, int(math.ceil(bound / max_spacing_m)))
    return bezier_curve(ctrl, n_int + 1, poll)


#: Rest-to-rest septic easing u(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7 (ascending).
_EASE = np.array([0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0])


def _ease(tau: np.ndarray, order: int) -> np.ndarray:
    """d^order u / dtau^order of the septic easing at tau (N,)."""
    c = _EASE.copy()
    for _ in range(order):
        c = c[1:] * np.arange(1, c.shape[0])
    return np.polynomial.polynomial.polyval(np.asarray(tau, dtype=float), c)


def _chain(ctrl: np.ndarray, tau: np.ndarray, duration: float, orders: int = 3,
           poll: Poll = None) -> list[np.ndarray]:
    """Position and time derivatives 1..orders of B(u(t/T)) at tau (N,) -> list of (N, 2)."""
    u = np.clip(_ease(tau, 0), 0.0, 1.0)
    b = [bezier_evaluate(ctrl, u, r, poll) for r in range(orders + 1)]
    u1, u2, u3 = (_ease(tau, r) / duration ** r for r in (1, 2, 3))
    out = [b[0]]
    if orders >= 1:
        out.append(b[1] * u1[:, None])
    if orders >= 2:
        out.append(b[2] * (u1 ** 2)[:, None] + b[1] * u2[:, None])
    if orders >= 3:
        out.append(b[3] * (u1 ** 3)[:, None] + b[2] * (3.0 * u1 * u2)[:, None] + b[1] * u3[:, None])
    return out


def _max_norm_dense(fn, m: int) -> float:
    """max over tau in [0, 1] of |fn(tau)| (rows), grid of m points + local refinement."""
    tau = np.linspace(0.0, 1.0, m)
    val = np.hypot(*fn(tau).T)
    best = float(val.max())
    h = 1.0 / (m - 1)
    for i in np.argsort(val)[-3:]:  # refine around the three largest grid values
        fine = np.clip(np.linspace(tau[i] - h, tau[i] + h, 129), 0.0, 1.0)
        best = max(best, float(np.hypot(*fn(fine).T).max()))
    return best


def bezier_trajectory(
    points: np.ndarray,
    limits: Limits = Limits(),
    sample_period_s: float = 0.05,
    timing: str = "smooth",
    num_stations: int | None = None,
    poll: Poll = None,
) -> Trajectory:
    """Timed global Bezier curve over control points (K, 2) metres.

    ``timing='smooth'`` (default): B(u(t / T)) with the rest-to-rest septic easing
    u(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7, so velocity, acceleration and jerk
    are zero at both ends and every derivative is continuous (jerk and snap are finite
    and comparable with minimum snap).  T is the smallest duration with speed <= v_max
    and |a| <= a_max (maxima found on a dense grid of ``num_stations`` points, default
    max(2000, 4 K), refined locally; speed scales 1/T and acceleration 1/T^2).
    Velocity, acceleration and jerk samples are analytic (chain rule).

    ``timing='speed_profile'``: arc-length reparametrisation with the curvature-limited
    rest-to-rest speed profile of :func:`curvature_limited_speed_profile` (faster, but the
    tangential acceleration jumps, so jerk is a finite difference and its integral
    depends on the sample period).

    Consecutive duplicate control points are removed; one distinct point gives a
    one-sample trajectory at rest.  ``poll`` (the plan's budget, raising when spent) is
    called before every chunk of :data:`CHUNK_ENTRIES` Bernstein weights.
    """
    limits.validate()
    if timing not in ("smooth", "speed_profile"):
        raise ValueError(f"unknown timing {timing!r}")
    ctrl = remove_duplicate_points(as_points(points))
    if ctrl.shape[0] < 2:
        return Trajectory.at_rest(ctrl[0])
    m = int(num_stations) if num_stations else max(2000, 4 * ctrl.shape[0])
    if timing == "smooth":
        h1, h2 = _hodograph(ctrl, 1), _hodograph(ctrl, 2)

        def speed1(tau: np.ndarray) -> np.ndarray:  # |dB/dt| for T = 1
            return bezier_evaluate(h1, _ease(tau, 0), 0, poll) * _ease(tau, 1)[:, None]

        def accel1(tau: np.ndarray) -> np.ndarray:  # |d2B/dt2| for T = 1
            u = _ease(tau, 0)
            return (bezier_evaluate(h2, u, 0, poll) * (_ease(tau, 1) ** 2)[:, None]
                    + bezier_evaluate(h1, u, 0, poll) * _ease(tau, 2)[:, None])

        v1 = _max_norm_dense(speed1, m)
        a1 = _max_norm_dense(accel1, m)
        duration = max(v1 / limits.max_velocity, math.sqrt(a1 / limits.max_acceleration))
        if not (duration > 0.0 and math.isfinite(duration)):
            return Trajectory.at_rest(ctrl[0])
        t = sample_times(duration, sample_period_s)
        pos, vel, acc, jerk = _chain(ctrl, t / duration, duration, 3, poll)
        pos[0], pos[-1] = ctrl[0], ctrl[-1]
        return Trajectory.from_derivatives(t, pos, vel, acc, jerk)

    u = np.linspace(0.0, 1.0, m)
    pos = bezier_evaluate(ctrl, u, 0, poll)
    s = cumulative_arc_length(pos)
    if s[-1] <= 0.0:
        return Trajectory.at_rest(ctrl[0])
    kappa = _curvature(bezier_evaluate(ctrl, u, 1, poll), bezier_evaluate(ctrl, u, 2, poll))
    v, a_t, t_st = curvature_limited_speed_profile(s, kappa, limits)

    t = sample_times(float(t_st[-1]), sample_period_s)
    k = np.clip(np.searchsorted(t_st, t, side="right") - 1, 0, m - 2)
    tau = np.maximum(t - t_st[k], 0.0)
    s_k = np.clip(s[k] + v[k] * tau + 0.5 * a_t[k] * tau ** 2, s[k], s[k + 1])
    v_k = np.clip(v[k] + a_t[k] * tau, 0.0, limits.max_velocity)
    v_k[-1] = 0.0
    uk = np.interp(s_k, s, u)
    uk[-1] = 1.0
    p_k = bezier_evaluate(ctrl, uk, 0, poll)
    d1 = bezier_evaluate(ctrl, uk, 1, poll)
    d2 = bezier_evaluate(ctrl, uk, 2, poll)
    norm = np.hypot(d1[:, 0], d1[:, 1])
    tangent = d1 / np.where(norm > 0.0, norm, 1.0)[:, None]
    normal = np.column_stack((-tangent[:, 1], tangent[:, 0]))
    kap = _curvature(d1, d2)
    vel = v_k[:, None] * tangent
    acc = a_t[k][:, None] * tangent + (v_k ** 2 * kap)[:, None] * normal
    acc[-1] = a_t[-1] * tangent[-1]
    if t.shape[0] >= 3:
        jerk = np.column_stack((np.gradient(acc[:, 0], t), np.gradient(acc[:, 1], t)))
    else:
        jerk = np.zeros_like(acc)
    return Trajectory.from_derivatives(t, p_k, vel, acc, jerk)


def _curvature(d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
    """Signed curvature (1/m) from first/second derivatives w.r.t. any parameter."""
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    speed = np.hypot(d1[:, 0], d1[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(speed > 1e-12, cross / np.maximum(speed, 1e-12) ** 3, 0.0)
    return np.nan_to_num(k, nan=0.0, posinf=0.0, neginf=0.0)


#: The Bezier baseline's cap on control points (one global curve: its cost grows faster
#: than linearly; the time at the cap: docs/robustness.md).
MAX_BEZIER_CONTROL_POINTS = 1000


class BezierSmoother:
    """The paper's baseline (eq. 19): one global Bezier curve over the control points;
    collisions are reported (``collision_free=False``), never repaired."""

    name: ClassVar[str] = "bezier"
    aliases: ClassVar[tuple[str, ...]] = ()
    listed_name: ClassVar[str] = "bezier"
    max_control_points: ClassVar[Optional[int]] = MAX_BEZIER_CONTROL_POINTS

    def smooth(self, inp: SmoothInput) -> SmoothResult:
        ctrl, opt = inp.ctrl, inp.options
        poll = opt.poll if opt.budget is not None else None
        traj = bezier_trajectory(ctrl, inp.limits, opt.sample_period_s, poll=poll)
        check = inp.check(bezier_samples_by_spacing(ctrl, inp.max_spacing_m, poll), traj)
        msg = ("Bezier baseline: collision free" if check.ok else
               f"Bezier baseline: {check.blocked} of {check.size} samples collide (not repaired)")
        return inp.result(traj, ctrl, msg, collision_free=check.ok, iterations=1)

