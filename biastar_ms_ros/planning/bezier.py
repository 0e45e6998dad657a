"""Global Bezier curve baseline (paper eq. 19), evaluated stably for many control points.

    B(u) = sum_{i=0}^{n} C(n, i) (1 - u)^(n - i) u^i P_i,   u in [0, 1],  n = K - 1

(the paper writes the same sum with 1-based indices).  The Bernstein weights are computed
in log space, log C(n, i) + i log u + (n - i) log(1 - u) with ``gammaln``/``xlogy``/
``xlog1py``, so 500+ control points neither overflow nor lose the endpoints (B(0) = P_0 and
B(1) = P_n exactly).  Points in metres (map frame), times in seconds.

The curve only *approximates* the control polygon: it passes through the first and last
control point but generally not through the others, so it can cut corners and hit
obstacles -- the paper reports exactly that for its BiA*-Bezier baseline.  Nothing here
repairs collisions; :func:`biastar_ms_ros.planning.min_snap.smooth_safe` with
``method='bezier'`` reports them honestly (``collision_free=False``).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import gammaln, xlog1py, xlogy

from .trajectory import (
    Limits,
    Trajectory,
    as_points,
    curvature_limited_speed_profile,
    remove_duplicate_points,
    sample_times,
)

#: Maximum number of Bernstein matrix entries evaluated at once (memory bound).
_CHUNK_ENTRIES = 2_000_000


def bernstein_basis(degree: int, u: np.ndarray) -> np.ndarray:
    """Bernstein weights b_{i,n}(u) for i = 0..n at parameters u (N,) -> (N, n+1).

    Computed as exp(log C(n, i) + i log u + (n - i) log(1 - u)); rows sum to 1.
    """
    n = int(degree)
    u = np.clip(np.asarray(u, dtype=float).reshape(-1), 0.0, 1.0)
    if n == 0:
        return np.ones((u.shape[0], 1))
    i = np.arange(n + 1, dtype=float)
    log_binom = gammaln(n + 1.0) - gammaln(i + 1.0) - gammaln(n - i + 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        log_b = log_binom[None, :] + xlogy(i[None, :], u[:, None]) + xlog1py(n - i[None, :], -u[:, None])
    return np.exp(log_b)


def _hodograph(points: np.ndarray, order: int) -> np.ndarray:
    """Control points of the order-th derivative curve (degree n - order)."""
    p = np.asarray(points, dtype=float)
    for _ in range(order):
        n = p.shape[0] - 1
        if n == 0:
            return np.zeros((1, 2))
        p = n * np.diff(p, axis=0)
    return p


def bezier_evaluate(points: np.ndarray, u: np.ndarray, derivative: int = 0) -> np.ndarray:
    """B^(derivative)(u) for control points (K, 2) metres at u (N,) in [0, 1] -> (N, 2).

    Derivatives are with respect to u (metres per unit parameter).
    """
    ctrl = _hodograph(as_points(points), int(derivative))
    u = np.asarray(u, dtype=float).reshape(-1)
    n = ctrl.shape[0] - 1
    out = np.empty((u.shape[0], 2))
    step = max(1, _CHUNK_ENTRIES // (n + 1))
    for a in range(0, u.shape[0], step):
        out[a:a + step] = bernstein_basis(n, u[a:a + step]) @ ctrl
    if derivative == 0 and u.shape[0]:
        ends = as_points(points)
        out[u <= 0.0] = ends[0]
        out[u >= 1.0] = ends[-1]
    return out


def bezier_curve(points: np.ndarray, num_samples: int) -> np.ndarray:
    """``num_samples`` points (N, 2) of the global Bezier curve at uniform u in [0, 1].

    Endpoints equal the first and last control point exactly.
    """
    num_samples = int(num_samples)
    if num_samples < 1:
        raise ValueError("num_samples must be >= 1")
    u = np.linspace(0.0, 1.0, num_samples) if num_samples > 1 else np.zeros(1)
    return bezier_evaluate(points, u, 0)


def bezier_samples_by_spacing(points: np.ndarray, max_spacing_m: float) -> np.ndarray:
    """Curve samples with arc length <= ``max_spacing_m`` between consecutive samples.

    Uses the hodograph bound |B'(u)| <= max_i |n (P_{i+1} - P_i)| (convex hull property),
    so N = ceil(bound / spacing) uniform steps in u suffice.
    """
    if not (max_spacing_m > 0.0 and math.isfinite(max_spacing_m)):
        raise ValueError("max_spacing_m must be finite and > 0")
    ctrl = as_points(points)
    if ctrl.shape[0] < 2:
        return ctrl.copy()
    bound = float(np.max(np.hypot(*_hodograph(ctrl, 1).T)))
    n_int = max(1, int(math.ceil(bound / max_spacing_m)))
    return bezier_curve(ctrl, n_int + 1)


def bezier_trajectory(
    points: np.ndarray,
    limits: Limits = Limits(),
    sample_period_s: float = 0.05,
    num_stations: int | None = None,
) -> Trajectory:
    """Timed global Bezier curve over control points (K, 2) metres.

    The curve is reparametrised by arc length and timed with a rest-to-rest,
    curvature-limited speed profile (:func:`curvature_limited_speed_profile`): speed
    <= v_max and tangential/centripetal acceleration each <= a_max / sqrt(2), so |a| <=
    a_max up to the discretisation of the ``num_stations`` stations (default
    max(2000, 4 K)).  Velocity and acceleration samples are analytic from the curve and
    the profile; jerk is a finite difference of the acceleration samples, so the
    trajectory carries no exact jerk/snap integrals.  Consecutive duplicate control
    points are removed; one distinct point gives a one-sample trajectory at rest.
    """
    limits.validate()
    ctrl = remove_duplicate_points(as_points(points))
    if ctrl.shape[0] < 2:
        return Trajectory.at_rest(ctrl[0])
    m = int(num_stations) if num_stations else max(2000, 4 * ctrl.shape[0])
    u = np.linspace(0.0, 1.0, m)
    pos = bezier_evaluate(ctrl, u, 0)
    s = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(pos, axis=0).T))))
    if s[-1] <= 0.0:
        return Trajectory.at_rest(ctrl[0])
    kappa = _curvature(bezier_evaluate(ctrl, u, 1), bezier_evaluate(ctrl, u, 2))
    v, a_t, t_st = curvature_limited_speed_profile(s, kappa, limits)

    t = sample_times(float(t_st[-1]), sample_period_s)
    k = np.clip(np.searchsorted(t_st, t, side="right") - 1, 0, m - 2)
    tau = np.maximum(t - t_st[k], 0.0)
    s_k = np.clip(s[k] + v[k] * tau + 0.5 * a_t[k] * tau ** 2, s[k], s[k + 1])
    v_k = np.clip(v[k] + a_t[k] * tau, 0.0, limits.max_velocity)
    v_k[-1] = 0.0
    uk = np.interp(s_k, s, u)
    uk[-1] = 1.0
    p_k = bezier_evaluate(ctrl, uk, 0)
    d1 = bezier_evaluate(ctrl, uk, 1)
    d2 = bezier_evaluate(ctrl, uk, 2)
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
