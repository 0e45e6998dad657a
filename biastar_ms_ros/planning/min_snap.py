"""Minimum-snap trajectory through a sequence of control points (paper section III.C).

Problem (paper eq. 11-18).  For control points P_0 .. P_S (metres, map frame) build S
segments, each a degree-7 polynomial per axis in the normalised segment time
tau = (t - t_i) / T_i in [0, 1]:

    p_i(tau) = sum_{j=0}^{7} c_ij tau^j          (coefficients c_ij in metres)
    d^r p / dt^r = T_i^{-r} d^r p / dtau^r

and minimise the physical integral of squared snap

    J = sum_i int_0^{T_i} |d^4 p_i / dt^4|^2 dt = sum_i T_i^{1-2*4} c_i^T Q c_i      (eq. 14)

subject to (eq. 15-17): position fixed at every control point; velocity, acceleration and
jerk continuous at interior control points; zero velocity, acceleration and jerk at start
and goal.  This is an equality-constrained QP (eq. 18).  The two axes share the matrices
(only the right-hand side differs).

Numerics
--------
* The solution in tau-coefficients depends only on the *ratios* of the segment times:
  scaling all times by k leaves every c_ij unchanged and scales velocity by 1/k and
  acceleration by 1/k^2.  Time scaling therefore needs no re-solve.  Internally the times
  are normalised by their mean and the variables are scaled (c_i = Tn_i^3.5 z_i) so the
  cost matrix is the constant block-diagonal Q; constraint rows are equilibrated.
* ``solver='osqp'``: OSQP on the sparse QP (all constraints l = u).  ADMM runs to
  eps_abs = eps_rel = 1e-6, then polishing solves the reduced KKT system, which for this
  equality-constrained problem gives the solution to ~1e-10 relative (tighter ADMM
  tolerances only cost iterations: at 1e-10 a 400-segment problem took 3 s and ended
  'solved inaccurate').  The answer is verified: status 'solved' and physical constraint
  violations (position vs path span, derivative jumps vs the largest derivative) below
  ``ACCEPT_TOL`` = 1e-7; otherwise the exact KKT solve is used (``solver_used='kkt'``).
  The OSQP object is reused for the second axis (only l/u change) and, through
  :class:`MinimumSnapSolver`, across re-solves with new times or points
  (``update(Ax=..., l=..., u=...)``; P is constant).  Supports osqp 0.6.x and 1.x
  (setting names ``polish``/``polishing``, ``warm_start``/``warm_starting``; ``solve()``
  with or without ``raise_error``; status via ``status_val == 1``).
* ``solver='kkt'``: the KKT system [[2H, A^T], [A, 0]] [c; lambda] = [0; b] solved with a
  sparse LU (scipy ``splu``), both axes as two right-hand sides of one factorisation.
  No dense inverse anywhere.

Time allocation
---------------
``time_allocation='trapezoid'`` (default): T_i = duration of a rest-to-rest trapezoidal
profile over the segment length with the given limits, then no segment shorter than
1/``max_time_ratio`` (default 5) of a neighbour -- without that limit a very short segment
next to a long one (typical: the first critical node one cell from the start) makes the
optimum swing metres off the polyline.  Alternatives: ``'proportional'`` (T_i
proportional to length) and ``'uniform'``.  After solving, the maximum speed and
acceleration are found exactly (real roots of the derivative of |v|^2 and |a|^2 per
segment) and all times are scaled by one factor k = max(v_max/v_lim, sqrt(a_max/a_lim)) so
both limits hold with one of them active (``allow_speedup=False`` only ever slows down).

Collision safety (:func:`smooth_safe`)
--------------------------------------
Sample the curve with spacing <= ``max_spacing_m`` (per segment, using the root-found
maximum speed), test samples with ``is_free``; for every colliding segment insert the
midpoint of its chord as a new control point and re-solve (Richter, Bry & Roy 2016).
Bounded by ``max_insertions`` / ``max_iterations``; if still colliding, fall back to
:func:`~biastar_ms_ros.planning.trajectory.stop_and_turn_trajectory` of the input
polyline and say so.  Solver fallback chain: OSQP -> KKT -> stop-and-turn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .trajectory import (
    Limits,
    Trajectory,
    as_points,
    densify_polyline,
    remove_duplicate_points,
    rest_to_rest_time,
    sample_times,
    stop_and_turn_trajectory,
)

DEGREE = 7
N_COEF = DEGREE + 1
#: Control points closer than this (metres) are merged before solving.
MIN_SEGMENT_LENGTH_M = 1e-6
#: Relative constraint violation (position vs path span, derivative jumps vs the
#: largest derivative at the knots) above which a solution is rejected.
ACCEPT_TOL = 1e-7

_DEFAULT_OSQP_SETTINGS = {
    "eps_abs": 1e-6,
    "eps_rel": 1e-6,
    "max_iter": 4000,
    "polishing": True,
    "polish_refine_iter": 10,
    "warm_starting": True,
    "verbose": False,
}
_RENAMED_OSQP_SETTINGS = {"polishing": "polish", "warm_starting": "warm_start"}  # 1.x -> 0.6


class MinSnapError(RuntimeError):
    """Raised when a minimum-snap solve fails (caught by :func:`smooth_safe`)."""


def constraint_errors(coeffs: np.ndarray, durations: np.ndarray, points: np.ndarray) -> dict:
    """Physical violations of the minimum-snap constraints (eq. 15-17).

    Args:
        coeffs: (S, 8, 2) tau-coefficients (metres); durations: (S,) seconds;
        points: (S+1, 2) control points (metres).

    Returns a dict with ``position`` (max |p(knot) - P| in m), ``continuity`` (list of the
    max |jump| of derivative r = 1, 2, 3 at interior knots, SI units), ``ends`` (list of
    max |d^r p/dt^r| at start and goal, r = 1..3) and ``scale`` (list of the largest
    |d^r p/dt^r| on a 9-point grid per segment, r = 1..3, for relative tests).
    """
    c = np.asarray(coeffs, dtype=float)
    t = np.asarray(durations, dtype=float)
    pts = np.asarray(points, dtype=float)
    start = c[:, 0, :]
    end = np.sum(c, axis=1)
    position = float(max(np.max(np.abs(start - pts[:-1])), np.max(np.abs(end - pts[1:]))))
    cont, ends, scale = [], [], []
    for r in (1, 2, 3):
        dc = derivative_coefficients(c, r)
        d0 = dc[:, 0, :] / t[:, None] ** r
        d1 = np.sum(dc, axis=1) / t[:, None] ** r
        cont.append(float(np.max(np.abs(d1[:-1] - d0[1:]))) if t.shape[0] > 1 else 0.0)
        ends.append(float(max(np.max(np.abs(d0[0])), np.max(np.abs(d1[-1])))))
        grid = np.linspace(0.0, 1.0, 9)  # a scale for relative tests, no need for exact maxima
        vals = np.stack([_horner(dc, np.full(t.shape[0], g)) for g in grid], axis=0)
        scale.append(float(np.max(np.hypot(vals[..., 0], vals[..., 1]) / t[None, :] ** r)))
    return {"position": position, "continuity": cont, "ends": ends, "scale": scale}


def _check_solution(coeffs: np.ndarray, durations: np.ndarray, points: np.ndarray, who: str) -> None:
    """Raise :class:`MinSnapError` unless the constraints hold to ``ACCEPT_TOL`` (relative)."""
    if not np.all(np.isfinite(coeffs)):
        raise MinSnapError(f"{who} produced non-finite coefficients")
    err = constraint_errors(coeffs, durations, points)
    span = max(1.0, float(np.max(np.abs(points - points[0]))))
    bad = err["position"] > ACCEPT_TOL * span
    for r in range(3):
        tol = ACCEPT_TOL * err["scale"][r] + 1e-12
        bad |= err["continuity"][r] > tol or err["ends"][r] > tol
    if bad:
        raise MinSnapError(f"{who} solution violates the constraints: {err}")


# --------------------------------------------------------------------------------------
# Polynomial helpers (coefficients ascending in tau)
# --------------------------------------------------------------------------------------
def _falling(j: int, r: int) -> float:
    """j! / (j - r)!  (0 if j < r): coefficient of tau^(j-r) in d^r/dtau^r tau^j."""
    if j < r:
        return 0.0
    out = 1.0
    for k in range(j - r + 1, j + 1):
        out *= k
    return out


def cost_matrix(order: int) -> np.ndarray:
    """(8, 8) matrix Q_r with c^T Q_r c = int_0^1 (d^r p / dtau^r)^2 dtau, degree 7."""
    q = np.zeros((N_COEF, N_COEF))
    for j in range(order, N_COEF):
        for k in range(order, N_COEF):
            q[j, k] = _falling(j, order) * _falling(k, order) / (j + k - 2 * order + 1)
    return q


def derivative_coefficients(coeffs: np.ndarray, order: int) -> np.ndarray:
    """d^order/dtau^order of polynomials (..., n, D) ascending -> (..., n - order, D)."""
    n = coeffs.shape[-2]
    if order == 0:
        return coeffs.copy()
    if order >= n:
        return np.zeros(coeffs.shape[:-2] + (1, coeffs.shape[-1]))
    fac = np.array([_falling(j, order) for j in range(order, n)])
    return coeffs[..., order:, :] * fac[:, None]


def _horner(coeffs: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Evaluate per-sample polynomials coeffs (N, n, D) at tau (N,) -> (N, D)."""
    out = coeffs[:, -1, :].copy()
    for k in range(coeffs.shape[1] - 2, -1, -1):
        out = out * tau[:, None] + coeffs[:, k, :]
    return out


def _polyval_rows(coef: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Evaluate scalar polynomials coef (S, m+1) at x (S, K) -> (S, K)."""
    out = np.repeat(coef[:, -1:], x.shape[1], axis=1)
    for k in range(coef.shape[1] - 2, -1, -1):
        out = out * x + coef[:, k:k + 1]
    return out


def _real_roots_unit(h: np.ndarray) -> np.ndarray:
    """Real roots in [0, 1] of polynomials h (S, m+1) ascending; (S, m) padded with NaN."""
    s, mp1 = h.shape
    m = mp1 - 1
    out = np.full((s, max(m, 1)), np.nan)
    if m < 1:
        return out
    scale = np.max(np.abs(h), axis=1)
    lead = h[:, -1]
    full = np.abs(lead) > 1e-9 * scale
    roots = np.full((s, m), np.nan, dtype=complex)
    if np.any(full):
        a = h[full, :-1] / lead[full, None]
        comp = np.zeros((a.shape[0], m, m))
        if m > 1:
            comp[:, 1:, :-1] = np.eye(m - 1)
        comp[:, :, -1] = -a
        roots[full] = np.linalg.eigvals(comp)
    for i in np.nonzero((~full) & (scale > 0))[0]:
        nz = np.nonzero(np.abs(h[i]) > 1e-9 * scale[i])[0]
        deg = int(nz[-1]) if nz.size else 0
        if deg >= 1:
            r = np.polynomial.polynomial.polyroots(h[i, : deg + 1])
            roots[i, : r.shape[0]] = r
    re = roots.real
    ok = np.isfinite(re) & (np.abs(roots.imag) <= 1e-6) & (re >= -1e-9) & (re <= 1.0 + 1e-9)
    out[:, :m] = np.where(ok, np.clip(re, 0.0, 1.0), np.nan)
    return out


def max_norm_on_unit_interval(coeffs: np.ndarray, grid: int = 17) -> np.ndarray:
    """max over tau in [0, 1] of |p_i(tau)| (Euclidean norm over axes) per segment.

    ``coeffs`` (S, n, D) ascending.  Exact up to root accuracy: candidates are the real
    roots of d|p|^2/dtau (batched companion-matrix eigenvalues) plus a safety grid.
    """
    s, n, d = coeffs.shape
    g = np.zeros((s, 2 * n - 1))
    for i in range(n):
        g[:, i:i + n] += np.einsum("sd,sjd->sj", coeffs[:, i, :], coeffs)
    cand = np.repeat(np.linspace(0.0, 1.0, grid)[None, :], s, axis=0)
    if g.shape[1] > 1:
        h = g[:, 1:] * np.arange(1, g.shape[1])[None, :]
        roots = _real_roots_unit(h)
        cand = np.concatenate((cand, roots), axis=1)
    vals = _polyval_rows(g, np.nan_to_num(cand, nan=0.0))
    vals = np.where(np.isnan(cand), -np.inf, vals)
    return np.sqrt(np.maximum(np.max(vals, axis=1), 0.0))


# --------------------------------------------------------------------------------------
# Piecewise polynomial result
# --------------------------------------------------------------------------------------
@dataclass
class PiecewisePolynomial:
    """Piecewise degree-7 trajectory.

    Attributes:
        coefficients: (S, 8, 2) polynomial coefficients (metres) in the normalised segment
            time tau in [0, 1], ascending powers, columns (x, y).
        durations: (S,) segment durations T_i in seconds (> 0).  Trajectory time t runs
            from 0 to sum(durations).
        solver_used: 'osqp' or 'kkt'.
        message: human-readable notes (solver status, fallbacks, time scale).
        info: extra diagnostics (time_scale, osqp_status, cross_check_max_diff, ...).
        points: optional (S+1, 2) exact control points (metres); when given, samples at
            t = 0 and t = duration are exactly the first and last point.
    """

    coefficients: np.ndarray
    durations: np.ndarray
    solver_used: str = "kkt"
    message: str = ""
    info: dict = field(default_factory=dict)
    points: Optional[np.ndarray] = None

    def __post_init__(self) -> None:
        self.coefficients = np.asarray(self.coefficients, dtype=float)
        self.durations = np.asarray(self.durations, dtype=float).reshape(-1)
        if self.coefficients.ndim != 3 or self.coefficients.shape[0] != self.durations.shape[0]:
            raise ValueError("coefficients must be (S, n, 2) and durations (S,)")
        if self.durations.shape[0] == 0 or np.any(~(self.durations > 0)):
            raise ValueError("need at least one segment and strictly positive durations")
        if self.points is not None:
            self.points = np.asarray(self.points, dtype=float).reshape(-1, 2)
            if self.points.shape[0] != self.durations.shape[0] + 1:
                raise ValueError("points must have one row more than durations")

    # ---- basic properties ------------------------------------------------------------
    @property
    def num_segments(self) -> int:
        return int(self.durations.shape[0])

    @property
    def knot_times(self) -> np.ndarray:
        """(S+1,) times (s) of the control points, starting at 0."""
        return np.concatenate(([0.0], np.cumsum(self.durations)))

    @property
    def duration_s(self) -> float:
        return float(np.sum(self.durations))

    @property
    def control_points(self) -> np.ndarray:
        """(S+1, 2) positions (metres) at the knots (the exact ``points`` when known)."""
        if self.points is not None:
            return self.points.copy()
        ends = np.sum(self.coefficients[-1], axis=0)
        return np.vstack((self.coefficients[:, 0, :], ends[None, :]))

    def time_scaled(self, k: float) -> "PiecewisePolynomial":
        """Same path with every duration multiplied by ``k`` (> 0): v / k, a / k^2."""
        info = dict(self.info)
        info["time_scale"] = float(info.get("time_scale", 1.0)) * float(k)
        return PiecewisePolynomial(self.coefficients.copy(), self.durations * float(k),
                                   self.solver_used, self.message, info, self.points)

    # ---- evaluation ------------------------------------------------------------------
    def _locate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        knots = self.knot_times
        t = np.clip(t, 0.0, knots[-1])
        idx = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, self.num_segments - 1)
        tau = np.clip((t - knots[idx]) / self.durations[idx], 0.0, 1.0)
        return idx, tau

    def evaluate(self, t, derivative: int = 0) -> np.ndarray:
        """Derivative ``derivative`` (0 = position m, 1 = velocity m/s, ...) at times t (s).

        ``t`` scalar -> (2,), array (N,) -> (N, 2).  Times outside [0, duration] are clamped.
        """
        scalar = np.ndim(t) == 0
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        idx, tau = self._locate(tt)
        dc = derivative_coefficients(self.coefficients, int(derivative))
        val = _horner(dc[idx], tau) / (self.durations[idx] ** int(derivative))[:, None]
        return val[0] if scalar else val

    def evaluate_segment(self, segment: np.ndarray, tau: np.ndarray, derivative: int = 0) -> np.ndarray:
        """Physical derivative on given segments (N,) at normalised times tau (N,) -> (N, 2)."""
        segment = np.asarray(segment, dtype=int)
        dc = derivative_coefficients(self.coefficients, int(derivative))
        return _horner(dc[segment], np.asarray(tau, dtype=float)) / (
            self.durations[segment] ** int(derivative))[:, None]

    def sample(self, sample_period_s: float) -> Trajectory:
        """Uniform samples every ``sample_period_s`` seconds plus the final time."""
        t = sample_times(self.duration_s, sample_period_s)
        pos = self.evaluate(t, 0)
        if self.points is not None:
            pos[0] = self.points[0]
            pos[-1] = self.points[-1]
        return Trajectory.from_derivatives(
            t, pos, self.evaluate(t, 1), self.evaluate(t, 2), self.evaluate(t, 3),
            jerk_squared_integral=self.jerk_cost(), snap_squared_integral=self.snap_cost(),
        )

    def segment_max_speed(self) -> np.ndarray:
        """(S,) maximum speed (m/s) on each segment (root-found)."""
        return max_norm_on_unit_interval(derivative_coefficients(self.coefficients, 1)) / self.durations

    def segment_max_acceleration(self) -> np.ndarray:
        """(S,) maximum acceleration magnitude (m/s^2) on each segment (root-found)."""
        return max_norm_on_unit_interval(derivative_coefficients(self.coefficients, 2)) / self.durations ** 2

    def max_speed(self) -> float:
        """Maximum speed (m/s) over the whole trajectory."""
        return float(np.max(self.segment_max_speed()))

    def max_acceleration(self) -> float:
        """Maximum acceleration magnitude (m/s^2) over the whole trajectory."""
        return float(np.max(self.segment_max_acceleration()))

    def _cost(self, order: int) -> float:
        q = cost_matrix(order)
        per = np.einsum("sjd,jk,skd->s", self.coefficients, q, self.coefficients)
        return float(np.sum(per * self.durations ** (1 - 2 * order)))

    def snap_cost(self) -> float:
        """Exact int_0^T |d^4 p/dt^4|^2 dt (m^2 / s^7), both axes."""
        return self._cost(4)

    def jerk_cost(self) -> float:
        """Exact int_0^T |d^3 p/dt^3|^2 dt (m^2 / s^5), both axes."""
        return self._cost(3)

    def arc_length(self, nodes: int = 16) -> float:
        """Path length (m) by Gauss-Legendre quadrature of the speed on every segment."""
        x, w = np.polynomial.legendre.leggauss(nodes)
        tau = 0.5 * (x + 1.0)
        s = self.num_segments
        seg = np.repeat(np.arange(s), nodes)
        dc = derivative_coefficients(self.coefficients, 1)  # d/dtau
        v = _horner(dc[seg], np.tile(tau, s))
        speed = np.hypot(v[:, 0], v[:, 1]).reshape(s, nodes)
        return float(np.sum(speed @ (0.5 * w)))

    def sample_by_spacing(self, max_spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Positions along the curve with arc length <= ``max_spacing_m`` between samples.

        Per segment n_i = ceil(max_speed_i * T_i / spacing) equal steps in tau (both ends
        included).  Returns (positions (M, 2) metres, segment index (M,) int).
        """
        if not (max_spacing_m > 0.0 and math.isfinite(max_spacing_m)):
            raise ValueError("max_spacing_m must be finite and > 0")
        bound = self.segment_max_speed() * self.durations  # >= arc length of segment
        n_int = np.maximum(1, np.ceil(bound / max_spacing_m).astype(np.int64))
        seg = np.repeat(np.arange(self.num_segments), n_int + 1)
        starts = np.concatenate(([0], np.cumsum(n_int + 1)[:-1]))
        tau = (np.arange(seg.shape[0]) - starts[seg]) / n_int[seg]
        return _horner(self.coefficients[seg], tau), seg


# --------------------------------------------------------------------------------------
# Control points and time allocation
# --------------------------------------------------------------------------------------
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


def limit_neighbour_ratio(durations: np.ndarray, max_ratio: float) -> np.ndarray:
    """Raise durations (s) so no segment is shorter than its neighbour / ``max_ratio``.

    Equivalent to T_i = max_j T_j / max_ratio^|i - j| (one forward, one backward pass).
    Only ever lengthens segments.
    """
    t = np.asarray(durations, dtype=float).copy()
    r = float(max_ratio)
    if not (r >= 1.0) or t.shape[0] < 2:
        return t
    for i in range(1, t.shape[0]):
        t[i] = max(t[i], t[i - 1] / r)
    for i in range(t.shape[0] - 2, -1, -1):
        t[i] = max(t[i], t[i + 1] / r)
    return t


def allocate_segment_times(
    points: np.ndarray, limits: Limits, method: str = "trapezoid", max_ratio: Optional[float] = 5.0
) -> np.ndarray:
    """Initial segment durations (S,) in seconds for control points (S+1, 2) metres.

    ``'trapezoid'``: rest-to-rest trapezoidal profile per segment (see
    :func:`~biastar_ms_ros.planning.trajectory.rest_to_rest_time`); ``'proportional'``:
    length / v_max; ``'uniform'``: equal times.  Then, unless ``max_ratio`` is None, no
    segment may be more than ``max_ratio`` times shorter than a neighbour
    (:func:`limit_neighbour_ratio`): a tiny segment next to a long one otherwise gets a
    duration so short that the optimum swings far off the polyline (e.g. a 0.07 m then
    a 5 m segment from rest: 15 m off with pure trapezoid times, 1.3 m with the limit)
    and the QP becomes badly conditioned.  Only ratios matter for the shape; the final
    times are scaled afterwards so the limits hold.
    """
    pts = as_points(points)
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


# --------------------------------------------------------------------------------------
# QP structure
# --------------------------------------------------------------------------------------
def _constraint_entries(num_segments: int):
    """Sparsity pattern of the constraints for S segments (independent of the times).

    Returns (rows, cols, base, seg, expo, num_rows, pos_rows): entry value in the scaled
    variables z (c_i = Tn_i^3.5 z_i) is ``base * Tn[seg] ** expo`` before row scaling.
    ``pos_rows`` = (start-position rows, end-position rows) to fill the right-hand side.
    """
    s = num_segments
    rows, cols, base, seg, expo = [], [], [], [], []

    def add(r, c, b, sg, e):
        rows.append(r); cols.append(c); base.append(b); seg.append(sg); expo.append(e)

    for i in range(s):  # position at the start of every segment
        add(i, N_COEF * i, 1.0, i, 3.5)
    for i in range(s):  # position at the end of every segment
        for j in range(N_COEF):
            add(s + i, N_COEF * i + j, 1.0, i, 3.5)
    row = 2 * s
    for r in (1, 2, 3):  # zero velocity / acceleration / jerk at the start
        add(row, r, _falling(r, r), 0, 3.5 - r)
        row += 1
    for r in (1, 2, 3):  # ... and at the goal
        for j in range(r, N_COEF):
            add(row, N_COEF * (s - 1) + j, _falling(j, r), s - 1, 3.5 - r)
        row += 1
    for k in range(s - 1):  # continuity of derivatives 1..3 at interior knots
        for r in (1, 2, 3):
            for j in range(r, N_COEF):
                add(row, N_COEF * k + j, _falling(j, r), k, 3.5 - r)
            add(row, N_COEF * (k + 1) + r, -_falling(r, r), k + 1, 3.5 - r)
            row += 1
    pos_rows = (np.arange(s), s + np.arange(s))
    return (np.array(rows), np.array(cols), np.array(base), np.array(seg), np.array(expo),
            row, pos_rows)


def minimum_snap_qp(points: np.ndarray, durations: np.ndarray) -> tuple[sp.csr_matrix, sp.csr_matrix, np.ndarray]:
    """The unscaled QP of eq. 18 in the tau-coefficients, for inspection and tests.

    Variables: c = (c_0, ..., c_{S-1}), c_i = 8 tau-coefficients of segment i (one axis).
    Returns (H (8S, 8S), A (m, 8S), b (m, 2)) with physical snap cost
    J = sum_axes c^T H c and constraints A c = b (rows as in :func:`_constraint_entries`,
    derivative rows in physical units with the given durations in seconds).
    """
    pts = as_points(points)
    t = np.asarray(durations, dtype=float)
    s = t.shape[0]
    if pts.shape[0] != s + 1:
        raise ValueError("need len(points) == len(durations) + 1")
    q = cost_matrix(4)
    h = sp.block_diag([q * ti ** (-7) for ti in t], format="csr")
    rows, cols, base, seg, expo, m, (r0, r1) = _constraint_entries(s)
    vals = base * t[seg] ** (expo - 3.5)  # physical: derivative r carries T^-r
    a = sp.csr_matrix((vals, (rows, cols)), shape=(m, N_COEF * s))
    b = np.zeros((m, 2))
    b[r0] = pts[:-1]
    b[r1] = pts[1:]
    return h, a, b


def _osqp_module():
    try:
        import osqp  # noqa: F401
    except Exception as exc:  # pragma: no cover - depends on the installation
        raise MinSnapError(f"osqp not available: {exc}") from exc
    return osqp


def _osqp_legacy(osqp) -> bool:
    version = str(getattr(osqp, "__version__", "1"))
    return version.split(".")[0] == "0"


def osqp_settings(user: Optional[dict], legacy: bool) -> dict:
    """Default OSQP settings merged with ``user``; names translated for osqp 0.6 / 1.x."""
    merged = dict(_DEFAULT_OSQP_SETTINGS)
    for k, v in (user or {}).items():
        new = {old: new for new, old in _RENAMED_OSQP_SETTINGS.items()}.get(k, k)
        merged[new] = v
    if legacy:
        merged = {_RENAMED_OSQP_SETTINGS.get(k, k): v for k, v in merged.items()}
    return merged


def _osqp_solve_call(solver):
    try:
        return solver.solve(raise_error=False)
    except TypeError:  # osqp 0.6: no raise_error argument
        return solver.solve()


def _osqp_status(res) -> tuple[bool, str]:
    info = res.info
    status = str(getattr(info, "status", "unknown"))
    val = getattr(info, "status_val", None)
    try:
        ok = int(val) == 1
    except (TypeError, ValueError):
        ok = status.strip().lower() == "solved"
    return ok, status


class MinimumSnapSolver:
    """Reusable minimum-snap solver for a fixed number of segments.

    The constraint sparsity pattern and the (constant, scaled) cost matrix depend only on
    the number of segments, so repeated solves with new durations or new control points
    reuse the OSQP object (``update(Ax=..., l=..., u=...)``) instead of setting it up again.

    Args:
        num_segments: S >= 1.
        osqp_settings: overrides of the OSQP settings (either naming convention).
    """

    def __init__(self, num_segments: int, osqp_settings: Optional[dict] = None):
        if num_segments < 1:
            raise ValueError("num_segments must be >= 1")
        self.num_segments = int(num_segments)
        self.user_osqp_settings = dict(osqp_settings or {})
        (self._rows, self._cols, self._base, self._seg, self._expo,
         self.num_rows, self._pos_rows) = _constraint_entries(self.num_segments)
        n = N_COEF * self.num_segments
        self.num_vars = n
        codes = np.arange(1, self._rows.shape[0] + 1, dtype=float)
        pattern = sp.coo_matrix((codes, (self._rows, self._cols)), shape=(self.num_rows, n)).tocsc()
        pattern.sort_indices()
        self._perm = pattern.data.astype(np.int64) - 1  # CSC data order -> entry index
        self._a_indices = pattern.indices.copy()
        self._a_indptr = pattern.indptr.copy()
        self._p_full = sp.block_diag([2.0 * cost_matrix(4)] * self.num_segments, format="csc")
        self._p_triu = sp.triu(self._p_full, format="csc")
        self._osqp = None
        self.osqp_setups = 0
        self.osqp_updates = 0

    # ---- scaled problem --------------------------------------------------------------
    def _scaled(self, points: np.ndarray, durations: np.ndarray):
        t = np.asarray(durations, dtype=float)
        if t.shape != (self.num_segments,) or np.any(~(t > 0)) or not np.all(np.isfinite(t)):
            raise MinSnapError("durations must be finite, > 0 and one per segment")
        tn = t / np.mean(t)
        vals = self._base * tn[self._seg] ** self._expo
        row_scale = np.zeros(self.num_rows)
        np.maximum.at(row_scale, self._rows, np.abs(vals))
        vals = vals / row_scale[self._rows]
        a = sp.csc_matrix((vals[self._perm], self._a_indices, self._a_indptr),
                          shape=(self.num_rows, self.num_vars))
        origin = points[0]
        b = np.zeros((self.num_rows, 2))
        r0, r1 = self._pos_rows
        b[r0] = points[:-1] - origin
        b[r1] = points[1:] - origin
        b /= row_scale[:, None]
        zscale = np.repeat(tn ** 3.5, N_COEF)  # c = zscale * z
        return a, b, zscale, origin

    def _unscale(self, z: np.ndarray, zscale: np.ndarray, origin: np.ndarray) -> np.ndarray:
        c = (z * zscale[:, None]).reshape(self.num_segments, N_COEF, 2)
        c[:, 0, :] += origin
        return c

    # ---- solvers ---------------------------------------------------------------------
    def solve_kkt(self, points: np.ndarray, durations: np.ndarray) -> np.ndarray:
        """Exact solve of the KKT system (sparse LU, both axes at once) -> (S, 8, 2)."""
        pts = as_points(points)
        a, b, zscale, origin = self._scaled(pts, durations)
        kkt = sp.bmat([[self._p_full, a.T], [a, None]], format="csc")
        rhs = np.vstack((np.zeros((self.num_vars, 2)), b))
        try:
            lu = spla.splu(kkt)
            sol = lu.solve(rhs)
        except Exception as exc:  # singular matrix etc.
            raise MinSnapError(f"KKT solve failed: {exc}") from exc
        if not np.all(np.isfinite(sol)):
            raise MinSnapError("KKT solve produced non-finite values")
        coeffs = self._unscale(sol[: self.num_vars], zscale, origin)
        _check_solution(coeffs, durations, pts, "KKT")
        return coeffs

    def solve_osqp(self, points: np.ndarray, durations: np.ndarray) -> tuple[np.ndarray, str]:
        """OSQP solve of both axes (solver object reused) -> ((S, 8, 2), status string).

        Raises :class:`MinSnapError` if OSQP is unavailable, does not report 'solved', or
        the returned point violates the equality constraints.
        """
        osqp = _osqp_module()
        pts = as_points(points)
        a, b, zscale, origin = self._scaled(pts, durations)
        legacy = _osqp_legacy(osqp)
        try:
            if self._osqp is None:
                solver = osqp.OSQP()
                solver.setup(self._p_triu, np.zeros(self.num_vars), a, b[:, 0], b[:, 0].copy(),
                             **osqp_settings(self.user_osqp_settings, legacy))
                self._osqp = solver
                self.osqp_setups += 1
            else:
                self._osqp.update(Ax=a.data.copy())
                self._osqp.update(l=b[:, 0].copy(), u=b[:, 0].copy())
                self.osqp_updates += 1
            z = np.zeros((self.num_vars, 2))
            statuses = []
            for axis in (0, 1):
                if axis == 1:
                    self._osqp.update(l=b[:, 1].copy(), u=b[:, 1].copy())
                res = _osqp_solve_call(self._osqp)
                ok, status = _osqp_status(res)
                statuses.append(status)
                if not ok:
                    raise MinSnapError(f"OSQP status '{status}' (axis {'xy'[axis]})")
                x = np.asarray(res.x, dtype=float)
                if x.shape != (self.num_vars,) or not np.all(np.isfinite(x)):
                    raise MinSnapError("OSQP returned no finite solution")
                z[:, axis] = x
        except MinSnapError:
            raise
        except Exception as exc:
            self._osqp = None
            raise MinSnapError(f"OSQP error: {exc}") from exc
        coeffs = self._unscale(z, zscale, origin)
        _check_solution(coeffs, durations, pts, "OSQP")
        return coeffs, statuses[-1]


def _solve_kkt(solver: MinimumSnapSolver, points: np.ndarray, durations: np.ndarray) -> np.ndarray:
    return solver.solve_kkt(points, durations)


def _solve_osqp(solver: MinimumSnapSolver, points: np.ndarray, durations: np.ndarray) -> tuple[np.ndarray, str]:
    return solver.solve_osqp(points, durations)


def solve_coefficients(
    points: np.ndarray,
    durations: np.ndarray,
    solver: str = "osqp",
    osqp_settings: Optional[dict] = None,
    cross_check: bool = False,
    solver_obj: Optional[MinimumSnapSolver] = None,
) -> tuple[np.ndarray, str, dict]:
    """Solve the minimum-snap QP for fixed durations.

    Args:
        points: (S+1, 2) control points, metres, no consecutive duplicates.
        durations: (S,) segment durations in seconds.
        solver: 'osqp' (falls back to 'kkt' on failure) or 'kkt'.
        osqp_settings: OSQP setting overrides (e.g. ``{'max_iter': 1}`` to force failure).
        cross_check: also solve with the other method and report the max coefficient
            difference in ``info['cross_check_max_diff']``.
        solver_obj: a :class:`MinimumSnapSolver` with S segments to reuse.

    Returns (coefficients (S, 8, 2), solver_used, info).  Raises :class:`MinSnapError` if
    every solver failed.
    """
    pts = as_points(points)
    s = pts.shape[0] - 1
    if s < 1:
        raise MinSnapError("need at least two control points")
    if solver not in ("osqp", "kkt"):
        raise ValueError(f"unknown solver {solver!r}")
    if solver_obj is None or solver_obj.num_segments != s:
        solver_obj = MinimumSnapSolver(s, osqp_settings)
    info: dict = {}
    coeffs = None
    used = solver
    if solver == "osqp":
        try:
            coeffs, status = _solve_osqp(solver_obj, pts, durations)
            info["osqp_status"] = status
        except MinSnapError as exc:
            info["osqp_error"] = str(exc)
            used = "kkt"
    if coeffs is None:
        coeffs = _solve_kkt(solver_obj, pts, durations)
    if cross_check:
        try:
            other = (_solve_kkt(solver_obj, pts, durations) if used == "osqp"
                     else _solve_osqp(MinimumSnapSolver(s, osqp_settings), pts, durations)[0])
            info["cross_check_max_diff"] = float(np.max(np.abs(other - coeffs)))
        except MinSnapError as exc:
            info["cross_check_error"] = str(exc)
    return coeffs, used, info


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


def minimum_snap(
    points: np.ndarray,
    limits: Limits = Limits(),
    *,
    extra_control_points: bool = False,
    solver: str = "osqp",
    time_allocation: str = "trapezoid",
    max_time_ratio: Optional[float] = 5.0,
    durations: Optional[np.ndarray] = None,
    allow_speedup: bool = True,
    osqp_settings: Optional[dict] = None,
    cross_check: bool = False,
) -> PiecewisePolynomial:
    """Minimum-snap trajectory through ``points`` (K, 2) metres, respecting ``limits``.

    Consecutive duplicates (closer than ``MIN_SEGMENT_LENGTH_M``) are removed first;
    ``extra_control_points`` adds the 1/4, 1/2, 3/4 points of every segment.  Segment
    times come from ``durations`` (seconds, one per segment after cleaning) or
    ``time_allocation`` with the neighbour ratio limit ``max_time_ratio`` (see
    :func:`allocate_segment_times`); they are then scaled so the limits hold (see
    :func:`limit_time_scale`).  Raises ``ValueError`` for fewer than two distinct points
    and :class:`MinSnapError` if no solver succeeded.
    """
    limits.validate()
    pts = remove_duplicate_points(as_points(points), MIN_SEGMENT_LENGTH_M)
    if pts.shape[0] < 2:
        raise ValueError("minimum_snap needs at least two distinct points")
    if extra_control_points:
        pts = add_extra_control_points(pts)
    if durations is None:
        t = allocate_segment_times(pts, limits, time_allocation, max_time_ratio)
    else:
        t = np.asarray(durations, dtype=float).reshape(-1)
        if t.shape[0] != pts.shape[0] - 1:
            raise ValueError(f"expected {pts.shape[0] - 1} durations, got {t.shape[0]}")
    coeffs, used, info = solve_coefficients(pts, t, solver, osqp_settings, cross_check)
    msg = [f"solver={used}"]
    if "osqp_error" in info:
        msg.append(f"OSQP failed ({info['osqp_error']}); used exact KKT")
    poly = PiecewisePolynomial(coeffs, t, used, "", info, pts)
    k = limit_time_scale(poly, limits, allow_speedup)
    poly = poly.time_scaled(k)
    msg.append(f"time scale {k:.4g}")
    poly.message = "; ".join(msg)
    return poly


# --------------------------------------------------------------------------------------
# Collision-safe smoothing
# --------------------------------------------------------------------------------------
@dataclass
class SmoothResult:
    """Outcome of :func:`smooth_safe`.

    Attributes:
        trajectory: sampled trajectory to execute (always present; 0 samples only for
            ``status='invalid_input'``).
        polynomial: the minimum-snap polynomial, or None (Bezier / stop-and-turn / 1 point).
        control_points: (K, 2) control points used (metres) including inserted ones.
        collision_fixes: number of midpoints inserted by the collision loop.
        solver_used: 'osqp' | 'kkt' | 'none'.
        fallback: None | 'kkt' (OSQP failed, exact KKT used) | 'stop_and_turn'.
        message: human-readable explanation.
        collision_free: every dense sample (spacing <= max_spacing_m) passed ``is_free``.
        method: 'minimum_snap' | 'bezier' | 'stop_and_turn'.
        status: 'ok' or 'invalid_input'.
        iterations: solves performed by the collision loop.
    """

    trajectory: Trajectory
    polynomial: Optional[PiecewisePolynomial]
    control_points: np.ndarray
    collision_fixes: int
    solver_used: str
    fallback: Optional[str]
    message: str
    collision_free: bool
    method: str = "minimum_snap"
    status: str = "ok"
    iterations: int = 0


def _empty_trajectory() -> Trajectory:
    z = np.zeros(0)
    return Trajectory(z, z, z, z, z, z, z, z, z, z)


def _all_free(is_free: Callable[[np.ndarray], np.ndarray], xy: np.ndarray) -> np.ndarray:
    return np.asarray(is_free(np.asarray(xy, dtype=float).reshape(-1, 2)), dtype=bool).reshape(-1)


def smooth_safe(
    points: np.ndarray,
    limits: Limits,
    is_free: Callable[[np.ndarray], np.ndarray],
    max_spacing_m: float,
    method: str = "minimum_snap",
    max_insertions: int = 200,
    extra_control_points: bool = False,
    solver: str = "osqp",
    sample_period_s: float = 0.05,
    max_iterations: int = 20,
    time_allocation: str = "trapezoid",
    osqp_settings: Optional[dict] = None,
    max_time_ratio: Optional[float] = 5.0,
) -> SmoothResult:
    """Smooth a collision-free polyline into a timed trajectory that stays collision free.

    Args:
        points: (K, 2) polyline vertices (metres, map frame), e.g. the critical nodes.
        limits: kinematic limits.
        is_free: ``f(xy (N, 2) metres) -> bool (N,)``, True where the point is free in the
            inflated grid (e.g. ``InflatedGrid.points_free``).
        max_spacing_m: maximum distance between collision-check samples (pass half a cell).
        method: 'minimum_snap' (collision loop + fallbacks), 'bezier' (paper baseline:
            one global Bezier curve; collisions are only *reported*, never repaired, so
            ``collision_free`` may be False) or 'stop_and_turn' (alias 'none': no
            smoothing, the polyline timed with stop-and-turn).
        max_insertions: total midpoints the loop may insert before giving up.
        extra_control_points: add 1/4, 1/2, 3/4 points of every segment first (paper).
        solver: 'osqp' or 'kkt' (see :func:`solve_coefficients`).
        sample_period_s: period of the returned trajectory samples (s).
        max_iterations: maximum re-solves of the collision loop.
        time_allocation, max_time_ratio: see :func:`allocate_segment_times`.
        osqp_settings: OSQP overrides (tests use ``{'max_iter': 1}`` to force a failure).

    Never raises for bad geometry; invalid input gives ``status='invalid_input'``.
    """
    limits.validate()
    if method == "none":
        method = "stop_and_turn"
    if method not in ("minimum_snap", "bezier", "stop_and_turn"):
        raise ValueError(f"unknown method {method!r}")
    try:
        pts = remove_duplicate_points(as_points(points), MIN_SEGMENT_LENGTH_M)
    except ValueError as exc:
        return SmoothResult(_empty_trajectory(), None, np.zeros((0, 2)), 0, "none", None,
                            f"invalid input: {exc}", False, method, "invalid_input", 0)
    if pts.shape[0] == 1:
        free = bool(_all_free(is_free, pts)[0])
        return SmoothResult(Trajectory.at_rest(pts[0]), None, pts, 0, "none", None,
                            "start == goal: trajectory at rest", free, method, "ok", 0)

    polyline_free = bool(np.all(_all_free(is_free, densify_polyline(pts, max_spacing_m))))
    poly_note = "" if polyline_free else "; WARNING: the input polyline itself is not collision free"
    ctrl = add_extra_control_points(pts) if extra_control_points else pts

    notes: list[str] = []

    def stop_and_turn(reason: str, fixes: int, iterations: int, fallback: Optional[str]) -> SmoothResult:
        traj = stop_and_turn_trajectory(pts, limits, sample_period_s)
        msg = "; ".join([reason] + notes) + poly_note
        return SmoothResult(traj, None, pts, fixes, "none", fallback, msg,
                            polyline_free, method, "ok", iterations)

    if method == "stop_and_turn":
        return stop_and_turn("stop-and-turn along the polyline", 0, 0, None)

    if method == "bezier":
        from .bezier import bezier_samples_by_spacing, bezier_trajectory

        traj = bezier_trajectory(ctrl, limits, sample_period_s)
        dense = bezier_samples_by_spacing(ctrl, max_spacing_m)
        n_bad = int(np.count_nonzero(~_all_free(is_free, dense)))
        free = n_bad == 0
        msg = ("Bezier baseline: collision free" if free else
               f"Bezier baseline: {n_bad} of {dense.shape[0]} samples collide (not repaired)")
        return SmoothResult(traj, None, ctrl, 0, "none", None, msg + poly_note, free, method, "ok", 1)

    current = solver
    fallback: Optional[str] = None
    fixes = 0
    for iteration in range(1, max_iterations + 2):
        ctrl = remove_duplicate_points(ctrl, MIN_SEGMENT_LENGTH_M)  # keeps indices aligned
        try:
            poly = minimum_snap(ctrl, limits, solver=current, time_allocation=time_allocation,
                                max_time_ratio=max_time_ratio, osqp_settings=osqp_settings)
        except (MinSnapError, ValueError) as exc:
            return stop_and_turn(f"minimum snap failed ({exc}); fell back to stop-and-turn",
                                 fixes, iteration, "stop_and_turn")
        if poly.solver_used != current:
            notes.append(poly.message)
            fallback = "kkt"
            current = poly.solver_used
        if not np.all(np.isfinite(poly.coefficients)):
            return stop_and_turn("minimum snap produced non-finite values; stop-and-turn",
                                 fixes, iteration, "stop_and_turn")
        xy, seg = poly.sample_by_spacing(max_spacing_m)
        free = _all_free(is_free, xy)
        if np.all(free):
            traj = poly.sample(sample_period_s)
            msg = f"minimum snap ok after {fixes} insertion(s), {iteration} solve(s); {poly.message}"
            if notes:
                msg += "; " + "; ".join(notes)
            return SmoothResult(traj, poly, ctrl, fixes, current, fallback,
                                msg + poly_note, True, method, "ok", iteration)
        bad = np.unique(seg[~free])
        budget = max_insertions - fixes
        if budget <= 0 or iteration > max_iterations:
            return stop_and_turn(
                f"minimum snap still collides in {bad.size} segment(s) after {fixes} insertion(s); "
                "fell back to stop-and-turn", fixes, iteration, "stop_and_turn")
        bad = bad[:budget]
        mids = 0.5 * (ctrl[bad] + ctrl[bad + 1])
        ctrl = np.insert(ctrl, bad + 1, mids, axis=0)
        fixes += int(bad.size)
    raise AssertionError("unreachable")  # pragma: no cover
