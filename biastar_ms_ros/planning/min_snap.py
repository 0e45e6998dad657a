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
  cost matrix is the constant block-diagonal Q (normalised to a largest entry of 1: with
  the raw 2 Q_4, entries up to 2e5, OSQP needed thousands of iterations on 50+ segments);
  constraint rows are equilibrated.  The pattern and P are cached per segment count.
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
* :func:`solve_coefficients_banded`: the same optimum by eliminating the constraints (free
  v, a, j at the interior knots, block-tridiagonal normal equations, banded Cholesky);
  O(S) and the cheapest, used for the re-solves of the time refinement.

Time allocation
---------------
The old scheme (rest-to-rest trapezoid per segment, then ONE global scale so the worst
segment meets the limits) planned a stop at every control point and then slowed every
segment down as much as the worst one needed: on the demo map 80 s for what stop-and-turn
drives in 37 s.  Now, by default:

1. Split: segments longer than ``max_segment_length_m`` ('auto' = v_max^2 / a_max, 0.25 m
   at 0.5 m/s, 1 m/s^2, at most ``MAX_SPLIT_SEGMENTS`` pieces per path) are cut into
   equal pieces on the polyline (:func:`split_long_segments`).  One septic per long
   segment cannot cruise (a rest-to-rest septic peaks at 35/16 of its mean speed) and its
   optimum swings off the line next to short segments; with the pieces the curve cruises
   and hugs the polyline (max deviation on tb3_sandbox / depot a few cm instead of
   0.5-2 m), so the collision loop rarely has anything to fix.
2. ``time_allocation='profile'``: one trapezoidal speed profile over the whole polyline
   that does not stop at the control points; vertices are passed at a cornering speed
   from the turn angle (:func:`~biastar_ms_ros.planning.trajectory.cornering_knot_speeds`).
3. Per-segment refinement (:func:`refine_segment_times`, ``refine_iterations``, default
   3): solve exactly with the O(S) banded elimination (:func:`solve_coefficients_banded`),
   multiply each T_i by its limit factor f_i = max(v_i/v_max, sqrt(a_i/a_max)) (sampled
   peaks: violating segments stretch, segments below the limits shrink), keep the step
   only if the duration after one global scale drops.
4. The neighbour ratio limit (no segment shorter than 1/``max_time_ratio``, default 5, of
   a neighbour -- a very short segment next to a long one otherwise makes the optimum
   swing metres off the polyline) after every step.
5. One final global scale with the exact maxima (real roots of the derivative of |v|^2
   and |a|^2, root-finding only the segments whose Bernstein bound can reach the
   maximum): k = max(v_max/v_lim, sqrt(a_max/a_lim)) so both limits hold with one of them
   active (may also speed up; ``allow_speedup=False`` only ever slows down).

``time_allocation='trapezoid'`` with ``refine_iterations=0`` and
``max_segment_length_m=None`` is the old behaviour; ``'proportional'`` (T_i proportional
to length) and ``'uniform'`` remain available.  Given ``durations`` are only scaled
globally.

Collision safety (:func:`smooth_safe`)
--------------------------------------
Sample the curve with spacing <= ``max_spacing_m`` (per segment, using a Bernstein upper
bound of the speed), test samples with ``is_free``; for every colliding segment insert the
midpoint of its chord as a new control point and re-solve (Richter, Bry & Roy 2016).
Bounded by ``max_insertions`` / ``max_iterations``; if still colliding, fall back to
:func:`~biastar_ms_ros.planning.trajectory.stop_and_turn_trajectory` of the input
polyline and say so.  Solver fallback chain: OSQP -> KKT -> stop-and-turn.
"""

from __future__ import annotations

import functools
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
    cornering_knot_speeds,
    densify_polyline,
    profile_segment_times,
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
    end = c.sum(axis=1)
    position = float(max(np.abs(start - pts[:-1]).max(), np.abs(end - pts[1:]).max()))
    cont, ends, scale = [], [], []
    for r in (1, 2, 3):
        dc = derivative_coefficients(c, r)
        tr = t[:, None] ** r
        d0 = dc[:, 0, :] / tr
        d1 = dc.sum(axis=1) / tr
        cont.append(float(np.abs(d1[:-1] - d0[1:]).max()) if t.shape[0] > 1 else 0.0)
        ends.append(float(max(np.abs(d0[0]).max(), np.abs(d1[-1]).max())))
        # a scale for relative tests on a 9-point grid, no need for exact maxima
        vals = np.matmul(_derivative_basis(9, r), c)  # (S, 9, 2)
        scale.append(float((np.hypot(vals[..., 0], vals[..., 1]) / tr).max()))
    return {"position": position, "continuity": cont, "ends": ends, "scale": scale}


def _check_solution(coeffs: np.ndarray, durations: np.ndarray, points: np.ndarray, who: str) -> None:
    """Raise :class:`MinSnapError` unless the constraints hold to ``ACCEPT_TOL`` (relative)."""
    if not np.isfinite(coeffs).all():
        raise MinSnapError(f"{who} produced non-finite coefficients")
    err = constraint_errors(coeffs, durations, points)
    span = max(1.0, float(np.abs(points - points[0]).max()))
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


@functools.lru_cache(maxsize=16)
def _derivative_basis(num_points: int, order: int) -> np.ndarray:
    """(G, 8) matrix B with (B @ c)[g] = d^order p / dtau^order at tau_g = g / (G - 1).

    ``np.matmul(B, coeffs)`` evaluates (S, 8, D) coefficients on the grid -> (S, G, D).
    """
    tau = np.linspace(0.0, 1.0, num_points)
    out = np.zeros((num_points, N_COEF))
    for j in range(order, N_COEF):
        out[:, j] = _falling(j, order) * tau ** (j - order)
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=16)
def _bernstein_matrix(degree: int) -> np.ndarray:
    """(n+1, n+1) matrix M with Bernstein coefficients b = M @ a of the power-basis
    coefficients a (ascending) of a degree-n polynomial on [0, 1]: b_k = sum_{j<=k}
    C(k, j) / C(n, j) a_j."""
    n = int(degree)
    m = np.zeros((n + 1, n + 1))
    for k in range(n + 1):
        for j in range(k + 1):
            m[k, j] = math.comb(k, j) / math.comb(n, j)
    m.setflags(write=False)
    return m


def norm_upper_bound_on_unit_interval(coeffs: np.ndarray) -> np.ndarray:
    """(S,) upper bound of max over tau in [0, 1] of |p_i(tau)| (Euclidean over axes).

    The curve lies in the convex hull of its Bernstein control points and the norm is
    convex, so the largest control-point norm bounds it (typically within ~10-30 %).
    ``coeffs`` (S, n, D) ascending power basis.
    """
    b = np.matmul(_bernstein_matrix(coeffs.shape[1] - 1), coeffs)
    return np.sqrt((b * b).sum(axis=2).max(axis=1))


@functools.lru_cache(maxsize=16)
def _cost_matrix_cached(order: int) -> np.ndarray:
    """Read-only :func:`cost_matrix` (a constant table, built once per order)."""
    q = np.zeros((N_COEF, N_COEF))
    for j in range(order, N_COEF):
        for k in range(order, N_COEF):
            q[j, k] = _falling(j, order) * _falling(k, order) / (j + k - 2 * order + 1)
    q.setflags(write=False)
    return q


def cost_matrix(order: int) -> np.ndarray:
    """(8, 8) matrix Q_r with c^T Q_r c = int_0^1 (d^r p / dtau^r)^2 dtau, degree 7."""
    return _cost_matrix_cached(int(order)).copy()


@functools.lru_cache(maxsize=64)
def _derivative_factors(n: int, order: int) -> np.ndarray:
    """(n - order, 1) read-only column of j! / (j - order)! for j = order .. n - 1."""
    fac = np.array([_falling(j, order) for j in range(order, n)])[:, None]
    fac.setflags(write=False)
    return fac


def derivative_coefficients(coeffs: np.ndarray, order: int) -> np.ndarray:
    """d^order/dtau^order of polynomials (..., n, D) ascending -> (..., n - order, D)."""
    n = coeffs.shape[-2]
    if order == 0:
        return coeffs.copy()
    if order >= n:
        return np.zeros(coeffs.shape[:-2] + (1, coeffs.shape[-1]))
    return coeffs[..., order:, :] * _derivative_factors(int(n), int(order))


def _horner(coeffs: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Evaluate per-sample polynomials coeffs (N, n, D) at tau (N,) -> (N, D)."""
    out = coeffs[:, -1, :].copy()
    tt = tau[:, None]
    for k in range(coeffs.shape[1] - 2, -1, -1):
        out *= tt
        out += coeffs[:, k, :]
    return out


def _polyval_rows(coef: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Evaluate scalar polynomials coef (S, m+1) at x (S, K) -> (S, K)."""
    out = np.repeat(coef[:, -1:], x.shape[1], axis=1)
    for k in range(coef.shape[1] - 2, -1, -1):
        out *= x
        out += coef[:, k:k + 1]
    return out


def _real_roots_unit(h: np.ndarray) -> np.ndarray:
    """Real roots in [0, 1] of polynomials h (S, m+1) ascending; (S, m) padded with NaN."""
    s, mp1 = h.shape
    m = mp1 - 1
    if m < 1:
        return np.full((s, 1), np.nan)
    scale = np.abs(h).max(axis=1)
    lead = h[:, -1]
    full = np.abs(lead) > 1e-9 * scale
    if full.all():  # the usual case: one batched eigen-solve, no masking
        roots = np.linalg.eigvals(_companion_batch(h[:, :-1] / lead[:, None]))
    else:
        roots = np.full((s, m), np.nan, dtype=complex)
        if full.any():
            roots[full] = np.linalg.eigvals(_companion_batch(h[full, :-1] / lead[full, None]))
        for i in np.nonzero((~full) & (scale > 0))[0]:
            nz = np.nonzero(np.abs(h[i]) > 1e-9 * scale[i])[0]
            deg = int(nz[-1]) if nz.size else 0
            if deg >= 1:
                r = np.polynomial.polynomial.polyroots(h[i, : deg + 1])
                roots[i, : r.shape[0]] = r
    re = roots.real
    # NaN (no root) and +-inf real parts fail the range tests
    ok = (np.abs(roots.imag) <= 1e-6) & (re >= -1e-9) & (re <= 1.0 + 1e-9)
    return np.where(ok, np.minimum(np.maximum(re, 0.0), 1.0), np.nan)


@functools.lru_cache(maxsize=16)
def _companion_template(m: int) -> np.ndarray:
    """(m, m) read-only companion matrix with ones on the subdiagonal, last column 0."""
    comp = np.zeros((m, m))
    if m > 1:
        comp[1:, :-1] = np.eye(m - 1)
    comp.setflags(write=False)
    return comp


def _companion_batch(a: np.ndarray) -> np.ndarray:
    """(K, m, m) companion matrices of the monic polynomials with lower coefficients a (K, m)."""
    m = a.shape[1]
    comp = np.empty((a.shape[0], m, m))
    comp[:] = _companion_template(m)
    comp[:, :, -1] = -a
    return comp


@functools.lru_cache(maxsize=16)
def _unit_grid(num_points: int) -> np.ndarray:
    grid = np.linspace(0.0, 1.0, num_points)
    grid.setflags(write=False)
    return grid


def max_norm_on_unit_interval(coeffs: np.ndarray, grid: int = 17) -> np.ndarray:
    """max over tau in [0, 1] of |p_i(tau)| (Euclidean norm over axes) per segment.

    ``coeffs`` (S, n, D) ascending.  Exact up to root accuracy: candidates are the real
    roots of d|p|^2/dtau (batched companion-matrix eigenvalues) plus a safety grid.
    """
    s, n, d = coeffs.shape
    # g = |p|^2: all products p_i . p_j at once, then summed into g[i + j] in the same
    # order (i ascending) as one product row at a time
    prod = np.einsum("sid,sjd->sij", coeffs, coeffs)
    g = np.zeros((s, 2 * n - 1))
    for i in range(n):
        g[:, i:i + n] += prod[:, i, :]
    if g.shape[1] > 1:
        h = g[:, 1:] * np.arange(1, g.shape[1])[None, :]
        roots = _real_roots_unit(h)
        cand = np.empty((s, grid + roots.shape[1]))
        cand[:, grid:] = roots
    else:
        cand = np.empty((s, grid))
    cand[:, :grid] = _unit_grid(grid)
    missing = np.isnan(cand)
    vals = _polyval_rows(g, np.where(missing, 0.0, cand))
    vals[missing] = -np.inf
    return np.sqrt(np.maximum(vals.max(axis=1), 0.0))


# --------------------------------------------------------------------------------------
# Piecewise polynomial result
# --------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=8)
def _gauss_legendre_unit(nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes mapped to tau in [0, 1] and the half weights (read-only;
    ``leggauss`` recomputes them with an eigen-solve on every call)."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    tau = 0.5 * (x + 1.0)
    half = 0.5 * w
    tau.setflags(write=False)
    half.setflags(write=False)
    return tau, half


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
        if self.durations.shape[0] == 0 or not (self.durations > 0).all():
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
        return float(self.durations.sum())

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
        out = PiecewisePolynomial(self.coefficients.copy(), self.durations * float(k),
                                  self.solver_used, self.message, info, self.points)
        out.__dict__["_unit_max_cache"] = dict(self.__dict__.get("_unit_max_cache", {}))
        out.__dict__["_unit_peak_cache"] = dict(self.__dict__.get("_unit_peak_cache", {}))
        out.__dict__["_unit_cost_cache"] = dict(self.__dict__.get("_unit_cost_cache", {}))
        return out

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
        return self._sample_located(sample_period_s)[0]

    def _sample_located(self, sample_period_s: float) -> tuple[Trajectory, np.ndarray]:
        """:meth:`sample` and the segment index (N,) of every sample."""
        t = sample_times(self.duration_s, sample_period_s)
        idx, tau = self._locate(t)
        # Derivatives 0..3 in one Horner pass: the table holds the derivative
        # coefficients of every segment padded with leading zeros (0 * tau + c == c,
        # so the values are the same as four separate evaluations).
        c = self.coefficients
        n = c.shape[1]
        table = np.zeros((n, c.shape[0], 4, c.shape[2]))  # (power, segment, r, axis)
        for r in range(min(4, n)):
            table[: n - r, :, r, :] = derivative_coefficients(c, r).transpose(1, 0, 2)
        per = table[:, idx]  # (n, N, 4, 2)
        out = per[-1].copy()
        tt = tau[:, None, None]
        for k in range(n - 2, -1, -1):
            out *= tt
            out += per[k]
        dur = self.durations[idx]
        out /= np.stack([dur ** r for r in range(4)], axis=1)[:, :, None]
        d = [out[:, r, :] for r in range(4)]
        if self.points is not None:
            d[0][0] = self.points[0]
            d[0][-1] = self.points[-1]
        traj = Trajectory.from_derivatives(
            t, d[0], d[1], d[2], d[3],
            jerk_squared_integral=self.jerk_cost(), snap_squared_integral=self.snap_cost(),
        )
        return traj, idx

    def _unit_maxima(self, order: int) -> np.ndarray:
        """(S,) max over tau of |d^order p / dtau^order| (root-found).

        Independent of the durations, so it is computed once per coefficient array and
        shared with :meth:`time_scaled` copies (do not modify ``coefficients`` in place).
        """
        cache = self.__dict__.setdefault("_unit_max_cache", {})
        if order not in cache:
            cache[order] = max_norm_on_unit_interval(derivative_coefficients(self.coefficients, order))
        return cache[order]

    def segment_max_speed(self) -> np.ndarray:
        """(S,) maximum speed (m/s) on each segment (root-found)."""
        return self._unit_maxima(1) / self.durations

    def segment_max_acceleration(self) -> np.ndarray:
        """(S,) maximum acceleration magnitude (m/s^2) on each segment (root-found)."""
        return self._unit_maxima(2) / self.durations ** 2

    def _global_max(self, order: int) -> float:
        """max over the trajectory of |d^order p / dt^order| (SI), root-found.

        Exact like ``max(segment_max_...)`` but root-finds only the segments whose
        Bernstein upper bound reaches the largest sampled value (usually a few).
        """
        cache = self.__dict__.setdefault("_unit_max_cache", {})
        scale = self.durations ** order
        if order in cache:
            return float((cache[order] / scale).max())
        if self.coefficients.shape[1] != N_COEF:  # pragma: no cover - another degree
            return float(np.max(self._unit_maxima(order) / scale))
        # The tau-quantities (sampled peaks, Bernstein bounds, root-found maxima of the
        # segments found so far) do not depend on the durations: kept per coefficient
        # array and shared with time_scaled() copies like ``_unit_max_cache``.
        peaks = self.__dict__.setdefault("_unit_peak_cache", {})
        if order not in peaks:
            dc = derivative_coefficients(self.coefficients, order)
            grid = np.matmul(_derivative_basis(PEAK_GRID, order), self.coefficients)
            peaks[order] = (dc, np.sqrt((grid * grid).sum(axis=2).max(axis=1)),
                            norm_upper_bound_on_unit_interval(dc),
                            np.full(self.num_segments, np.nan))
        dc, sampled_unit, bound_unit, exact_unit = peaks[order]
        sampled = sampled_unit / scale
        bound = bound_unit / scale
        top = sampled.max()
        cand = np.nonzero(bound >= top)[0]
        todo = cand[np.isnan(exact_unit[cand])]
        if todo.size:
            exact_unit[todo] = max_norm_on_unit_interval(dc[todo])
        exact = exact_unit[cand] / scale[cand]
        return float(max(exact.max(), top))

    def max_speed(self) -> float:
        """Maximum speed (m/s) over the whole trajectory (root-found)."""
        return self._global_max(1)

    def max_acceleration(self) -> float:
        """Maximum acceleration magnitude (m/s^2) over the whole trajectory (root-found)."""
        return self._global_max(2)

    def _cost(self, order: int) -> float:
        # c_i^T Q c_i per segment does not depend on the durations: kept per coefficient
        # array (shared with time_scaled() copies); only the T_i^(1 - 2r) weights change.
        cache = self.__dict__.setdefault("_unit_cost_cache", {})
        per = cache.get(order)
        if per is None:
            q = _cost_matrix_cached(order)
            per = cache[order] = np.einsum("sjd,jk,skd->s", self.coefficients, q, self.coefficients)
        return float((per * self.durations ** (1 - 2 * order)).sum())

    def snap_cost(self) -> float:
        """Exact int_0^T |d^4 p/dt^4|^2 dt (m^2 / s^7), both axes."""
        return self._cost(4)

    def jerk_cost(self) -> float:
        """Exact int_0^T |d^3 p/dt^3|^2 dt (m^2 / s^5), both axes."""
        return self._cost(3)

    def arc_length(self, nodes: int = 16) -> float:
        """Path length (m) by Gauss-Legendre quadrature of the speed on every segment."""
        tau, w = _gauss_legendre_unit(int(nodes))
        dc = derivative_coefficients(self.coefficients, 1)  # d/dtau
        # Horner on the (S, nodes, 2) grid by broadcasting (same operations per node)
        v = np.repeat(dc[:, -1:, :], tau.shape[0], axis=1)
        tt = tau[None, :, None]
        for k in range(dc.shape[1] - 2, -1, -1):
            v *= tt
            v += dc[:, k:k + 1, :]
        speed = np.hypot(v[..., 0], v[..., 1])
        return float((speed @ w).sum())

    def sample_by_spacing(self, max_spacing_m: float,
                          max_samples: float = 5e6) -> tuple[np.ndarray, np.ndarray]:
        """Positions along the curve with arc length <= ``max_spacing_m`` between samples.

        Per segment n_i = ceil(B_i / spacing) equal steps in tau (both ends included),
        B_i >= max over tau of |dp/dtau| (Bernstein bound, so B_i / n_i bounds the arc
        length of a step).  Returns (positions (M, 2) metres, segment index (M,) int).
        Raises ``ValueError`` if that would take more than ``max_samples`` samples (a
        curve swinging absurdly far; callers treat it as a failed solve).
        """
        if not (max_spacing_m > 0.0 and math.isfinite(max_spacing_m)):
            raise ValueError("max_spacing_m must be finite and > 0")
        cache = self.__dict__.setdefault("_unit_max_cache", {})
        peaks = self.__dict__.get("_unit_peak_cache", {})
        # >= arc length of each segment: exact maxima when known, else the cheap bound
        # (already computed by max_speed() when that ran first)
        if 1 in cache:
            bound = cache[1]
        elif 1 in peaks:
            bound = peaks[1][2]
        else:
            bound = norm_upper_bound_on_unit_interval(derivative_coefficients(self.coefficients, 1))
        steps = np.ceil(bound / max_spacing_m)
        total = float(steps.sum())
        if not (total <= max_samples):
            raise ValueError(f"sampling at {max_spacing_m} m would need {total:.3g} samples")
        n_int = np.maximum(1, steps.astype(np.int64))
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
    if not (r >= 1.0) or t.shape[0] < 2 or not (t > 0).all():
        return t
    # in log space: log T_i = max_j (log T_j - |i - j| log r), two running maxima
    lr = math.log(r) * np.arange(t.shape[0])
    lt = np.log(t)
    fwd = np.maximum.accumulate(lt + lr) - lr
    bwd = (np.maximum.accumulate((lt - lr)[::-1]) + lr[::-1])[::-1]
    need = np.exp(np.maximum(fwd, bwd))
    return np.where(need > t * (1.0 + 1e-12), need, t)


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
    :func:`~biastar_ms_ros.planning.trajectory.rest_to_rest_time`; the old default: it
    plans a stop at every point, so long segments get relatively too little time and
    the one global limit scale then slows down every other segment too);
    ``'proportional'``: length / v_max; ``'uniform'``: equal times.  Then, unless
    ``max_ratio`` is None, no segment may be more than ``max_ratio`` times shorter than
    a neighbour (:func:`limit_neighbour_ratio`): a tiny segment next to a long one
    otherwise gets a duration so short that the optimum swings far off the polyline
    (e.g. a 0.07 m then a 5 m segment from rest: 15 m off with pure trapezoid times,
    1.3 m with the limit) and the QP becomes badly conditioned.  Only ratios matter for
    the shape; the final times are refined and scaled afterwards so the limits hold.
    """
    pts = as_points(points)
    lengths = np.hypot(*np.diff(pts, axis=0).T)
    if method == "profile":
        t = profile_segment_times(lengths, cornering_knot_speeds(pts, limits), limits)
    elif method == "trapezoid":
        t = rest_to_rest_time(lengths, limits)
    elif method == "proportional":
        t = lengths / limits.max_velocity
    elif method == "uniform":
        t = np.full(lengths.shape, max(float(np.mean(lengths)), 1e-9) / limits.max_velocity)
    else:
        raise ValueError(f"unknown time allocation {method!r}")
    t = np.maximum(t, 1e-9)
    return t if max_ratio is None else limit_neighbour_ratio(t, max_ratio)


def _hermite_matrices() -> tuple[np.ndarray, np.ndarray]:
    """(M^-1, K) for degree 7: c = M^-1 D with D = (p, dp, d2p, d3p) (tau derivatives) at
    tau = 0 and at tau = 1, and c^T Q_4 c = D^T K D.  M is a constant 8 x 8 matrix."""
    m = np.zeros((N_COEF, N_COEF))
    for r in range(4):
        m[r, r] = _falling(r, r)
        m[4 + r, :] = [_falling(j, r) for j in range(N_COEF)]
    m_inv = np.linalg.solve(m, np.eye(N_COEF))  # constant 8 x 8, not the problem size
    return m_inv, m_inv.T @ cost_matrix(4) @ m_inv


_HERMITE_INV, _HERMITE_COST = _hermite_matrices()
_F0, _F1, _POS = [1, 2, 3], [5, 6, 7], [0, 4]  # rows of D: start / end (v, a, j), positions
_K00 = _HERMITE_COST[np.ix_(_F0, _F0)]
_K11 = _HERMITE_COST[np.ix_(_F1, _F1)]
_K01 = _HERMITE_COST[np.ix_(_F0, _F1)]
_K0P = _HERMITE_COST[np.ix_(_F0, _POS)]
_K1P = _HERMITE_COST[np.ix_(_F1, _POS)]
_BAND_U = 5  # upper bandwidth of a 3 x 3 block-tridiagonal matrix
_TRIU3 = np.triu_indices(3)
_FULL3 = tuple(a.ravel() for a in np.meshgrid(np.arange(3), np.arange(3), indexing="ij"))


@functools.lru_cache(maxsize=64)
def _banded_structure(num_segments: int):
    """Index tables of :func:`solve_coefficients_banded` for S >= 2 segments (read-only).

    Returns (flat positions in the (u + 1, n) upper-form band of the diagonal-block
    entries then the coupling-block entries, their flat indices in a 3 x 3 block, the
    row of H each band entry belongs to clipped at 0, and whether that row exists).
    """
    s = int(num_segments)
    u = _BAND_U
    n_free = 3 * (s - 1)
    base = 3 * np.arange(s - 1)
    rr, cc = _TRIU3
    rows = [(u + rr - cc)[None, :].repeat(s - 1, axis=0).ravel()]
    cols = [(base[:, None] + cc[None, :]).ravel()]
    src_diag = 3 * rr + cc
    rr, cc = _FULL3
    src_off = 3 * rr + cc
    if s > 2:  # coupling of knot k (start of segment k) and knot k+1 (its end)
        rows.append((u + rr - cc - 3)[None, :].repeat(s - 2, axis=0).ravel())
        cols.append((base[:-1, None] + 3 + cc[None, :]).ravel())
    flat = np.concatenate(rows) * n_free + np.concatenate(cols)
    band_rows = np.arange(n_free)[None, :] - (u - np.arange(u + 1))[:, None]  # row of ab[d, j]
    valid = band_rows >= 0
    band_rows = np.clip(band_rows, 0, None)
    out = (flat, src_diag, src_off, band_rows, valid)
    for arr in out:
        arr.setflags(write=False)
    return out


@functools.lru_cache(maxsize=1)
def _lapack_pbsv():
    from scipy.linalg import lapack

    return lapack.dpbsv


_POWERS_123 = np.arange(1, 4)[None, :]
_POWERS_123.setflags(write=False)


def solve_coefficients_banded(points: np.ndarray, durations: np.ndarray) -> np.ndarray:
    """Exact minimum-snap coefficients by eliminating the equality constraints.

    Every segment is the Hermite septic of its end derivatives (p, v, a, j), so fixing
    the positions and the zero end derivatives leaves the velocity, acceleration and
    jerk at the S-1 interior knots as the free unknowns (continuity then holds by
    construction).  The snap cost is a block-tridiagonal (3 x 3 blocks) positive
    definite quadratic in them; it is Jacobi-equilibrated and solved with a banded
    Cholesky (``scipy.linalg.solveh_banded``) in O(S).  Same optimum as the KKT / OSQP
    solves (the tests compare them); used for the cheap re-solves of the time
    refinement (:func:`refine_segment_times`).

    Args: points (S+1, 2) metres without consecutive duplicates; durations (S,) s > 0.
    Returns (S, 8, 2) tau-coefficients.  Raises :class:`MinSnapError` on failure.
    """
    return _solve_banded_prepared(_banded_points(points), durations)


def _banded_points(points: np.ndarray) -> tuple:
    """The duration-independent part of :func:`solve_coefficients_banded` for one set of
    control points (the time refinement re-solves the same points several times):
    (points, origin, points - origin, K1P @ (P_i, P_i+1) of segments 0..S-2,
    K0P @ (P_i, P_i+1) of segments 1..S-1, Hermite data template with the positions)."""
    pts = as_points(points)
    origin = pts[0]
    p = pts - origin
    pp = np.stack((p[:-1], p[1:]), axis=1)  # (S, 2 positions, 2 axes)
    d = np.zeros((pts.shape[0] - 1, N_COEF, 2))
    d[:, 0] = p[:-1]
    d[:, 4] = p[1:]
    return pts, origin, p, np.matmul(_K1P, pp[:-1]), np.matmul(_K0P, pp[1:]), d


def _solve_banded_prepared(prep: tuple, durations: np.ndarray) -> np.ndarray:
    pts, origin, p, k1p, k0p, d_template = prep
    t = np.asarray(durations, dtype=float).reshape(-1)
    s = t.shape[0]
    if pts.shape[0] != s + 1 or s < 1:
        raise MinSnapError("need len(points) == len(durations) + 1 >= 2")
    if not (t > 0).all() or not np.isfinite(t).all():
        raise MinSnapError("durations must be finite and > 0")
    tn = t / t.mean()
    sc = tn[:, None] ** _POWERS_123  # (S, 3): tn, tn^2, tn^3
    w = tn ** -7.0
    x = np.zeros((s + 1, 3, 2))  # (v, a, j) per knot in normalised time, ends stay 0
    if s > 1:
        n_free = 3 * (s - 1)
        # per-segment blocks w * diag(sc) K diag(sc) in the (v, a, j) of its two knots
        wsc = w[:, None, None] * sc[:, :, None]  # (S, 3, 1)
        outer = wsc * sc[:, None, :]  # (S, 3, 3)
        # knot k = 1..S-1 collects the end of segment k-1 and the start of segment k
        diag = outer[:-1] * _K11 + outer[1:] * _K00
        grad = (wsc[:-1] * k1p + wsc[1:] * k0p).reshape(n_free, 2)
        scale = 1.0 / np.sqrt(diag.reshape(s - 1, 9)[:, ::4].reshape(-1))  # the diagonals
        flat, src_diag, src_off, band_rows, valid = _banded_structure(s)
        ab = np.zeros((_BAND_U + 1, n_free))  # upper form: ab[u + i - j, j] = H[i, j], i <= j
        vals = diag.reshape(s - 1, 9)[:, src_diag].ravel()
        if s > 2:  # coupling of knot k (start of segment k) and knot k+1 (its end)
            vals = np.concatenate((vals, (outer[1:-1] * _K01).reshape(s - 2, 9)[:, src_off].ravel()))
        ab.reshape(-1)[flat] = vals
        ab *= scale[None, :] * np.where(valid, scale[band_rows], 0.0)
        # LAPACK pbsv directly: what scipy.linalg.solveh_banded(lower=False) calls for
        # a band of more than two rows, without its per-call validation
        _, sol, info = _lapack_pbsv()(ab, -grad * scale[:, None], lower=0)
        if info > 0:
            raise MinSnapError(f"banded solve failed: {info}th leading minor not positive definite")
        if info < 0:
            raise MinSnapError(f"banded solve failed: illegal value in {-info}th argument of pbsv")
        x[1:-1] = (sol * scale[:, None]).reshape(s - 1, 3, 2)
    d = d_template.copy()
    sc3 = sc[:, :, None]
    d[:, 1:4] = sc3 * x[:-1]
    d[:, 5:8] = sc3 * x[1:]
    c = np.matmul(_HERMITE_INV, d)
    c[:, 0, :] += origin
    if not np.isfinite(c).all():
        raise MinSnapError("banded solve produced non-finite values")
    return c


#: Grid size of the sampled peak estimate used by the time refinement.
PEAK_GRID = 17


def sampled_segment_peaks(coeffs: np.ndarray, durations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-segment max speed (m/s) and acceleration (m/s^2) on a 17-point tau grid.

    A cheap (slightly low) estimate of the root-found maxima
    (``PiecewisePolynomial.segment_max_speed`` / ``segment_max_acceleration``), good
    enough to steer the time refinement; the final limit check always uses exact maxima.
    """
    t = np.asarray(durations, dtype=float)
    v = np.matmul(_derivative_basis(PEAK_GRID, 1), coeffs)  # (S, 17, 2) tau derivatives
    a = np.matmul(_derivative_basis(PEAK_GRID, 2), coeffs)
    vmax = np.sqrt((v * v).sum(axis=2).max(axis=1)) / t
    amax = np.sqrt((a * a).sum(axis=2).max(axis=1)) / t ** 2
    return vmax, amax


def segment_limit_factors(coeffs: np.ndarray, durations: np.ndarray, limits: Limits) -> np.ndarray:
    """(S,) factor f_i = max(v_peak / v_max, sqrt(a_peak / a_max)) per segment (sampled
    peaks): segment i alone would meet the limits with its time times f_i; > 1 = violating."""
    vpk, apk = sampled_segment_peaks(coeffs, durations)
    return np.maximum(vpk / limits.max_velocity, np.sqrt(apk / limits.max_acceleration))


def _refine_objective(points: np.ndarray, t: np.ndarray, limits: Limits,
                      prep: Optional[tuple] = None) -> tuple[float, np.ndarray]:
    """(duration after one global limit scale, per-segment factors f) for segment times
    t (s); ``prep`` = :func:`_banded_points` of ``points`` when already known."""
    c = _solve_banded_prepared(_banded_points(points) if prep is None else prep, t)
    f = segment_limit_factors(c, t, limits)
    if not np.isfinite(f).all() or not (f > 0).all():
        raise MinSnapError("non-finite or zero peaks")
    return float(t.sum() * f.max()), f


def refine_segment_times(
    points: np.ndarray,
    durations: np.ndarray,
    limits: Limits,
    iterations: int = 3,
    max_ratio: Optional[float] = 5.0,
) -> tuple[np.ndarray, int]:
    """Per-segment time scaling: stretch the segments that break the limits, shrink the
    ones that do not use them, re-solve, repeat.

    A single global scale (the old allocation) slows every segment down as much as the
    worst one needs.  Here each solve (exact, :func:`solve_coefficients_banded`, a few
    tenths of a millisecond) gives per-segment factors f_i = max(v_i / v_max,
    sqrt(a_i / a_max)) (:func:`segment_limit_factors`; > 1 = segment i violates) and
    the update is T_i <- T_i * f_i^gamma (then the neighbour ratio limit): violating
    segments get longer, segments below the limits shorter, a segment exactly at its
    limit keeps its time, so no segment within the limits is ever stretched.  A step is
    kept only if it lowers the duration the trajectory would have after one global
    limit scale, sum(T) * max(f); otherwise gamma is halved.  ``iterations`` bounds the
    trial solves.  The caller then applies the global scale with the exact (root-found)
    maxima, which guarantees the limits.

    Args: points (S+1, 2) metres; durations (S,) s; limits.
    Returns (durations (S,) s, number of accepted steps).
    """
    t = np.asarray(durations, dtype=float).copy()
    try:
        prep = _banded_points(points)
        best, f = _refine_objective(points, t, limits, prep)
    except MinSnapError:
        return t, 0
    gamma, accepted = 1.0, 0
    for _ in range(max(0, int(iterations))):
        trial = t * f ** gamma
        if max_ratio is not None:
            trial = limit_neighbour_ratio(trial, max_ratio)
        try:
            value, f_trial = _refine_objective(points, trial, limits, prep)
        except MinSnapError:
            break
        if value < best:
            t, f, best = trial, f_trial, value
            accepted += 1
        else:
            gamma *= 0.5
    return t, accepted


def split_long_segments(points: np.ndarray, max_length_m: float) -> np.ndarray:
    """Split every segment longer than ``max_length_m`` into equal pieces (metres).

    The new points lie on the polyline (collision free wherever the polyline is) and are
    straight-on vertices, so the profile allocation passes them at full speed.  They let
    the curve cruise along long segments: one degree-7 piece per long segment cannot
    (a single rest-to-rest septic peaks at 35/16 of its mean speed) and its optimum
    swings off the line next to short segments.  (K, 2) -> (K', 2), originals kept.
    """
    pts = as_points(points)
    if pts.shape[0] < 2 or not (max_length_m > 0.0 and math.isfinite(max_length_m)):
        return pts.copy()
    seg = np.diff(pts, axis=0)
    n = np.maximum(1, np.ceil(np.hypot(seg[:, 0], seg[:, 1]) / max_length_m - 1e-9)).astype(np.int64)
    idx = np.repeat(np.arange(seg.shape[0]), n)
    starts = np.concatenate(([0], np.cumsum(n)[:-1]))
    frac = (np.arange(idx.shape[0]) - starts[idx]) / n[idx]
    out = pts[idx] + frac[:, None] * seg[idx]
    out[starts] = pts[:-1]  # originals bit-exact
    return np.vstack((out, pts[-1:]))


#: Auto splitting never makes more than this many pieces out of one path.
MAX_SPLIT_SEGMENTS = 128


def auto_segment_length(points: np.ndarray, limits: Limits) -> float:
    """Piece length (m) for :func:`split_long_segments` when ``'auto'``: v_max^2 / a_max
    (0.25 m at 0.5 m/s, 1 m/s^2 -- a piece then lasts about as long as a speed ramp),
    but never shorter than path length / ``MAX_SPLIT_SEGMENTS`` (bounds the QP size)."""
    length = float(np.sum(np.hypot(*np.diff(as_points(points), axis=0).T)))
    return max(limits.max_velocity ** 2 / limits.max_acceleration, length / MAX_SPLIT_SEGMENTS)


def _resolve_segment_length(points: np.ndarray, limits: Limits, value) -> Optional[float]:
    if value is None:
        return None
    if isinstance(value, str):
        if value != "auto":
            raise ValueError(f"max_segment_length_m must be a number, 'auto' or None, got {value!r}")
        return auto_segment_length(points, limits)
    value = float(value)
    if not (value > 0.0 and math.isfinite(value)):
        raise ValueError("max_segment_length_m must be finite and > 0")
    return value


# --------------------------------------------------------------------------------------
# QP structure
# --------------------------------------------------------------------------------------
def _continuity_template() -> np.ndarray:
    """Entries (row, col, base, seg, expo) of the 3 continuity rows at knot 0 (one block)."""
    out = []
    for r in (1, 2, 3):
        for j in range(r, N_COEF):
            out.append((r - 1, j, _falling(j, r), 0, 3.5 - r))
        out.append((r - 1, N_COEF + r, -_falling(r, r), 1, 3.5 - r))
    return np.array(out, dtype=float)


_CONTINUITY = _continuity_template()


@functools.lru_cache(maxsize=32)
def _constraint_entries(num_segments: int):
    """Sparsity pattern of the constraints for S segments (independent of the times).

    Returns (rows, cols, base, seg, expo, num_rows, pos_rows): entry value in the scaled
    variables z (c_i = Tn_i^3.5 z_i) is ``base * Tn[seg] ** expo`` before row scaling.
    ``pos_rows`` = (start-position rows, end-position rows) to fill the right-hand side.
    Row order: start positions (S), end positions (S), zero v/a/j at the start (3) and
    at the goal (3), then v/a/j continuity at every interior knot (3 per knot).
    Vectorised and cached per S (the arrays are read-only).
    """
    s = int(num_segments)
    i = np.arange(s)
    parts = [
        np.column_stack((i, N_COEF * i, np.ones(s), i, np.full(s, 3.5))),  # start positions
        np.column_stack((np.repeat(s + i, N_COEF), np.arange(N_COEF * s), np.ones(N_COEF * s),
                         np.repeat(i, N_COEF), np.full(N_COEF * s, 3.5))),  # end positions
    ]
    row = 2 * s
    parts.append(np.array([(row + r - 1, r, _falling(r, r), 0, 3.5 - r) for r in (1, 2, 3)]))
    row += 3
    parts.append(np.array([(row + r - 1, N_COEF * (s - 1) + j, _falling(j, r), s - 1, 3.5 - r)
                           for r in (1, 2, 3) for j in range(r, N_COEF)]))
    row += 3
    if s > 1:
        k = np.repeat(np.arange(s - 1), _CONTINUITY.shape[0])
        block = np.tile(_CONTINUITY, (s - 1, 1))
        block[:, 0] += row + 3 * k
        block[:, 1] += N_COEF * k
        block[:, 3] += k
        parts.append(block)
        row += 3 * (s - 1)
    e = np.vstack(parts)
    rows, cols, seg = (e[:, c].astype(np.int64) for c in (0, 1, 3))
    base, expo = e[:, 2].copy(), e[:, 4].copy()
    pos_rows = (np.arange(s), s + np.arange(s))
    for arr in (rows, cols, base, seg, expo) + pos_rows:
        arr.setflags(write=False)
    return rows, cols, base, seg, expo, row, pos_rows


def _block_diagonal_csc(block: np.ndarray, count: int) -> sp.csc_matrix:
    """``count`` copies of the dense square ``block`` on the diagonal, as CSC (only the
    block's nonzero entries are stored)."""
    n = block.shape[0]
    bi, bj = np.nonzero(block.T)  # column-major order of the block: bi = col, bj = row
    cols = (n * np.arange(count)[:, None] + bi[None, :]).ravel()
    rows = (n * np.arange(count)[:, None] + bj[None, :]).ravel()
    data = np.tile(block.T[bi, bj], count)
    indptr = np.concatenate(([0], np.cumsum(np.bincount(cols, minlength=n * count))))
    return sp.csc_matrix((data, rows, indptr), shape=(n * count, n * count))


@functools.lru_cache(maxsize=32)
def _solver_structure(num_segments: int):
    """Cached per S: (CSC permutation, A indices, A indptr, P full, P upper triangle)."""
    rows, cols, _, _, _, num_rows, _ = _constraint_entries(num_segments)
    n = N_COEF * num_segments
    perm = np.lexsort((rows, cols))  # CSC data order (by column, then row) -> entry index
    indices = rows[perm]
    indptr = np.concatenate(([0], np.cumsum(np.bincount(cols, minlength=n))))
    # The cost is normalised to a largest entry of 1 (same minimiser): with the raw
    # 2 Q_4 (entries up to 2e5) OSQP needed thousands of iterations on 50+ segments
    # and often ended 'solved inaccurate'; normalised it stops after ~75.
    q = 2.0 * cost_matrix(4)
    q = q / np.max(np.abs(q))
    p_full = _block_diagonal_csc(q, num_segments)
    p_triu = _block_diagonal_csc(np.triu(q), num_segments)
    for arr in (perm, indices, indptr):
        arr.setflags(write=False)
    return perm, indices, indptr, p_full, p_triu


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


@functools.lru_cache(maxsize=1)
def _osqp_algebra() -> Optional[str]:
    """The algebra osqp 1.x would pick by default (None: 0.6 / not selectable).

    ``osqp.OSQP()`` without ``algebra`` looks the default up on every construction by
    trying to import the 'cuda' and 'mkl' extension modules; failed imports are not
    cached, so that search of ``sys.path`` cost ~0.5 ms per setup.  Resolved once per
    process with osqp's own ``default_algebra()`` (same choice, including the
    ``OSQP_ALGEBRA_BACKEND`` environment variable) and passed explicitly.
    """
    try:
        from osqp import interface
        return str(interface.default_algebra())
    except Exception:  # noqa: BLE001 - osqp 0.6 or an unusual build: let osqp decide
        return None


def _new_osqp(osqp):
    """``osqp.OSQP()`` with the cached default algebra when the interface accepts it."""
    algebra = None if _osqp_legacy(osqp) else _osqp_algebra()
    if algebra is not None:
        try:
            return osqp.OSQP(algebra=algebra)
        except TypeError:  # pragma: no cover - an interface without the keyword
            pass
    return osqp.OSQP()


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


#: OSQP's default initial rho (same in 0.6 and 1.x).
_OSQP_DEFAULT_RHO = 0.1


def _osqp_reset_rho(solver, rho: float) -> None:
    """Set rho back to its initial value before a re-solve.

    Adaptive rho ends a solve at whatever suited that problem (1e-6 after one axis of a
    2000-segment problem); starting the other axis or new times from there took 20-30x
    more iterations.  Best effort: older interfaces without ``update_settings(rho=...)``
    keep the adapted value.
    """
    try:
        solver.update_settings(rho=float(rho))
    except Exception:  # noqa: BLE001 - only a speed hint
        pass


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
        (self._perm, self._a_indices, self._a_indptr,
         self._p_full, self._p_triu) = _solver_structure(self.num_segments)
        self._osqp = None
        self.osqp_setups = 0
        self.osqp_updates = 0

    # ---- scaled problem --------------------------------------------------------------
    def _scaled(self, points: np.ndarray, durations: np.ndarray):
        t = np.asarray(durations, dtype=float)
        if t.shape != (self.num_segments,) or not (t > 0).all() or not np.isfinite(t).all():
            raise MinSnapError("durations must be finite, > 0 and one per segment")
        tn = t / t.mean()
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
                solver = _new_osqp(osqp)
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
            rho = float(osqp_settings(self.user_osqp_settings, False).get("rho", _OSQP_DEFAULT_RHO))
            for axis in (0, 1):
                if axis == 1:
                    self._osqp.update(l=b[:, 1].copy(), u=b[:, 1].copy())
                if axis == 1 or self.osqp_updates:
                    _osqp_reset_rho(self._osqp, rho)
                res = _osqp_solve_call(self._osqp)
                ok, status = _osqp_status(res)
                statuses.append(status)
                if not ok:
                    raise MinSnapError(f"OSQP status '{status}' (axis {'xy'[axis]})")
                x = np.asarray(res.x, dtype=float)
                if x.shape != (self.num_vars,) or not np.isfinite(x).all():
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
    time_allocation: str = "profile",
    max_time_ratio: Optional[float] = 5.0,
    durations: Optional[np.ndarray] = None,
    allow_speedup: bool = True,
    osqp_settings: Optional[dict] = None,
    cross_check: bool = False,
    refine_iterations: int = 3,
    max_segment_length_m="auto",
) -> PiecewisePolynomial:
    """Minimum-snap trajectory through ``points`` (K, 2) metres, respecting ``limits``.

    Consecutive duplicates (closer than ``MIN_SEGMENT_LENGTH_M``) are removed first;
    ``extra_control_points`` adds the 1/4, 1/2, 3/4 points of every segment; then
    segments longer than ``max_segment_length_m`` (metres; ``'auto'`` =
    :func:`auto_segment_length`, None = never) are split into equal pieces
    (:func:`split_long_segments`).  Segment times come from ``durations`` (seconds, one
    per segment after cleaning and splitting; used as given) or ``time_allocation``
    with the neighbour ratio limit ``max_time_ratio`` (see
    :func:`allocate_segment_times`) refined per segment by ``refine_iterations``
    re-solves (:func:`refine_segment_times`); finally all times are scaled by one
    factor so the limits hold exactly (see :func:`limit_time_scale`).  Raises
    ``ValueError`` for fewer than two distinct points and :class:`MinSnapError` if no
    solver succeeded.
    """
    limits.validate()
    pts = remove_duplicate_points(as_points(points), MIN_SEGMENT_LENGTH_M)
    if pts.shape[0] < 2:
        raise ValueError("minimum_snap needs at least two distinct points")
    if extra_control_points:
        pts = add_extra_control_points(pts)
    piece = _resolve_segment_length(pts, limits, max_segment_length_m)
    if piece is not None:
        pts = split_long_segments(pts, piece)
    refined = 0
    if durations is None:
        t = allocate_segment_times(pts, limits, time_allocation, max_time_ratio)
    else:
        t = np.asarray(durations, dtype=float).reshape(-1)
        if t.shape[0] != pts.shape[0] - 1:
            raise ValueError(f"expected {pts.shape[0] - 1} durations, got {t.shape[0]}")
    if durations is None and refine_iterations > 0 and pts.shape[0] > 2:
        t, refined = refine_segment_times(pts, t, limits, refine_iterations, max_time_ratio)
    coeffs, used, info = solve_coefficients(pts, t, solver, osqp_settings, cross_check)
    info["refine_iterations"] = refined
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
        fallback: None | 'kkt' (OSQP failed, exact KKT used) | 'stops' (the repair loop
            ran out: the robot stops at both ends of the segments that still collided, see
            :func:`_minimum_snap_with_stops`) | 'stop_and_turn'.
        message: human-readable explanation.
        collision_free: every dense sample (spacing <= max_spacing_m) and every sample of
            ``trajectory`` passed ``is_free``.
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


def _rest_to_rest_peaks() -> tuple[float, float]:
    """Peak speed and acceleration factors of the rest-to-rest smoothstep
    s(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7 on [0, 1]: max ds/dtau (at tau = 1/2)
    and max |d2s/dtau2| (where the third derivative vanishes), both from exact roots."""
    ds = np.polynomial.Polynomial([0, 0, 0, 140, -420, 420, -140])
    d2 = ds.deriv()
    crit = [r.real for r in d2.deriv().roots() if abs(r.imag) < 1e-12 and 0 <= r.real <= 1]
    return float(ds(0.5)), float(max(abs(d2(t)) for t in crit + [0.0, 1.0]))


_S1_MAX, _S2_MAX = _rest_to_rest_peaks()


def rest_to_rest_segment(a: np.ndarray, b: np.ndarray, limits: Limits) -> "PiecewisePolynomial":
    """The one-segment minimum snap trajectory from rest at ``a`` to rest at ``b`` (metres).

    With the positions given and velocity, acceleration and jerk zero at both ends, the 8
    conditions fix the degree-7 polynomial: ``a + (b - a) s(tau)`` with the smoothstep ``s``
    of :func:`_rest_to_rest_peaks`, on the straight segment.  Its duration (seconds) is the
    shortest that keeps the peak speed ``L s'(1/2) / T`` and the peak acceleration
    ``L max|s''| / T^2`` within ``limits`` (L = segment length).
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    d = b - a
    length = float(np.hypot(d[0], d[1]))
    coeffs = np.zeros((1, 8, 2))
    coeffs[0, 0] = a
    coeffs[0, 4:] = np.outer([35.0, -84.0, 70.0, -20.0], d)
    duration = max(length * _S1_MAX / limits.max_velocity,
                   math.sqrt(length * _S2_MAX / limits.max_acceleration), 1e-9)
    duration *= 1.0 + 1e-12  # keep the peaks at or below the limits after rounding
    return PiecewisePolynomial(coeffs, np.array([duration]), solver_used="none",
                               message="rest-to-rest segment", points=np.vstack((a, b)))


def _minimum_snap_with_stops(
    ctrl: np.ndarray,
    bad: np.ndarray,
    limits: Limits,
    is_free: Callable[[np.ndarray], np.ndarray],
    max_spacing_m: float,
    sample_period_s: float,
    solver: str,
    options: dict,
    max_stop_fraction: float = 0.5,
) -> Optional[tuple["PiecewisePolynomial", Trajectory, int, int]]:
    """Last resort of :func:`smooth_safe` before stop-and-turn: stop at some knots.

    The robot comes to rest (velocity, acceleration and jerk zero) at both ends of every
    segment that still collides, and the pieces between stops are solved as independent
    rest-to-rest minimum snap problems, so the whole curve stays C3 (every derivative is zero
    on both sides of a stop).  A piece of one segment between two stops moves along the
    straight segment (a rest-to-rest degree-7 polynomial is monotone and, with the data of
    both coordinates on one line, stays on it), which is collision free when the polyline is:
    so collisions left in the new curve add stops at their segments, until the curve is free.

    ``ctrl``: (K, 2) control points (metres); ``bad``: indices of the colliding segments.
    Returns (polynomial, trajectory, number of interior stops, solves), or None when the
    pieces cannot be solved, the stops cannot clear a collision (e.g. the polyline itself
    collides) or more than ``max_stop_fraction`` of the interior knots would be stops: the
    caller then falls back to stop-and-turn, which for that many stops is as good (it stops
    at every vertex but merges straight-on ones, and its trapezoidal profile is faster than
    the rest-to-rest polynomials) and far cheaper to compute.
    """
    k = len(ctrl)
    stops = {0, k - 1}
    bad = np.asarray(bad, dtype=int)
    stops.update(bad.tolist())
    stops.update((bad + 1).tolist())
    solves = 0
    # (a, b) -> (piece, its colliding segments as ctrl segment indices); a piece is an
    # independent rest-to-rest curve, so both survive the later rounds unchanged.
    cache: dict[tuple[int, int], tuple[PiecewisePolynomial, np.ndarray]] = {}
    for _ in range(k + 1):  # each round adds a stop or returns
        if len(stops) - 2 > max_stop_fraction * max(k - 2, 1):
            return None
        knots = sorted(stops)
        spans = list(zip(knots[:-1], knots[1:]))
        new = [ab for ab in spans if ab not in cache]
        samples, owners = [], []
        for a, b in new:
            if b == a + 1:  # one segment: the rest-to-rest polynomial is fixed
                p = rest_to_rest_segment(ctrl[a], ctrl[b], limits)
            else:
                solves += 1
                try:
                    p = minimum_snap(ctrl[a:b + 1], limits, solver=solver,
                                     max_segment_length_m=None, **options)
                except (MinSnapError, ValueError):
                    return None
                if not np.isfinite(p.coefficients).all() or p.num_segments != b - a:
                    return None  # (the pieces must keep ctrl's segments one to one)
            try:
                xy, seg = p.sample_by_spacing(max_spacing_m)
            except ValueError:
                return None
            cache[(a, b)] = (p, np.zeros(0, dtype=int))
            samples.append(xy)
            owners.append(seg + a)
        if samples:  # one collision query for every new piece
            seg_all = np.concatenate(owners)
            hit_all = seg_all[~_all_free(is_free, np.vstack(samples))]
            for a, b in new:
                hit = np.unique(hit_all[(hit_all >= a) & (hit_all < b)])
                if hit.size:
                    cache[(a, b)] = (cache[(a, b)][0], hit)
        hit = np.concatenate([cache[ab][1] for ab in spans])
        if not hit.size:
            pieces = [cache[ab][0] for ab in spans]
            used = {p.solver_used for p in pieces}
            poly = PiecewisePolynomial(
                np.concatenate([p.coefficients for p in pieces]),
                np.concatenate([p.durations for p in pieces]),
                solver_used="kkt" if "kkt" in used else solver if used - {"none"} else "none",
                points=ctrl,
                message=f"rest-to-rest minimum snap over {len(pieces)} piece(s)",
                info=dict(stops=len(knots) - 2))
            traj, traj_seg = poly._sample_located(sample_period_s)  # handed out: checked too
            free = _all_free(is_free, traj.positions())
            if free.all():
                return poly, traj, len(knots) - 2, solves
            hit = traj_seg[~free]
        more = (set(hit.tolist()) | set((hit + 1).tolist())) - stops
        if not more:  # a collision the stops cannot clear (the polyline itself collides)
            return None
        stops |= more
    return None  # pragma: no cover - k rounds add every knot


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
    time_allocation: str = "profile",
    osqp_settings: Optional[dict] = None,
    max_time_ratio: Optional[float] = 5.0,
    refine_iterations: int = 3,
    max_segment_length_m="auto",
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
        refine_iterations: re-solves of :func:`refine_segment_times` per minimum-snap
            solve (0 = one global time scale only, the old behaviour).
        max_segment_length_m: minimum snap only: split longer polyline segments into
            equal pieces first (metres, ``'auto'`` or None; see :func:`minimum_snap`;
            'auto' here is at least 4 * ``max_spacing_m``, about two cells).  The pieces
            are on the polyline and are part of ``control_points``.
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

    polyline_free = bool(_all_free(is_free, densify_polyline(pts, max_spacing_m)).all())
    poly_note = "" if polyline_free else "; WARNING: the input polyline itself is not collision free"
    ctrl = add_extra_control_points(pts) if extra_control_points else pts
    if method == "minimum_snap":
        piece = _resolve_segment_length(ctrl, limits, max_segment_length_m)
        if piece is not None and max_segment_length_m == "auto":
            piece = max(piece, 4.0 * max_spacing_m)  # pieces under ~2 cells only cost time
        if piece is not None:
            ctrl = split_long_segments(ctrl, piece)

    notes: list[str] = []

    def stop_and_turn(reason: str, fixes: int, iterations: int, fallback: Optional[str]) -> SmoothResult:
        traj = stop_and_turn_trajectory(pts, limits, sample_period_s)
        msg = "; ".join([reason] + notes) + poly_note
        free = polyline_free and bool(_all_free(is_free, traj.positions()).all())
        return SmoothResult(traj, None, pts, fixes, "none", fallback, msg,
                            free, method, "ok", iterations)

    if method == "stop_and_turn":
        return stop_and_turn("stop-and-turn along the polyline", 0, 0, None)

    if method == "bezier":
        from .bezier import bezier_samples_by_spacing, bezier_trajectory

        traj = bezier_trajectory(ctrl, limits, sample_period_s)
        dense = np.vstack((bezier_samples_by_spacing(ctrl, max_spacing_m), traj.positions()))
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
                                max_time_ratio=max_time_ratio, osqp_settings=osqp_settings,
                                refine_iterations=refine_iterations, max_segment_length_m=None)
        except (MinSnapError, ValueError) as exc:
            return stop_and_turn(f"minimum snap failed ({exc}); fell back to stop-and-turn",
                                 fixes, iteration, "stop_and_turn")
        if poly.solver_used != current:
            notes.append(poly.message)
            fallback = "kkt"
            current = poly.solver_used
        if not np.isfinite(poly.coefficients).all():
            return stop_and_turn("minimum snap produced non-finite values; stop-and-turn",
                                 fixes, iteration, "stop_and_turn")
        try:
            xy, seg = poly.sample_by_spacing(max_spacing_m)
        except ValueError as exc:
            return stop_and_turn(f"minimum snap curve unusable ({exc}); fell back to stop-and-turn",
                                 fixes, iteration, "stop_and_turn")
        traj, traj_seg = poly._sample_located(sample_period_s)  # handed out: checked too
        xy = np.vstack((xy, traj.positions()))
        seg = np.concatenate((seg, traj_seg))
        free = _all_free(is_free, xy)
        if free.all():
            msg = f"minimum snap ok after {fixes} insertion(s), {iteration} solve(s); {poly.message}"
            if notes:
                msg += "; " + "; ".join(notes)
            return SmoothResult(traj, poly, ctrl, fixes, current, fallback,
                                msg + poly_note, True, method, "ok", iteration)
        bad = np.unique(seg[~free])
        budget = max_insertions - fixes
        if budget <= 0 or iteration > max_iterations:
            with_stops = _minimum_snap_with_stops(
                ctrl, bad, limits, is_free, max_spacing_m, sample_period_s, current,
                dict(time_allocation=time_allocation, max_time_ratio=max_time_ratio,
                     osqp_settings=osqp_settings, refine_iterations=refine_iterations))
            if with_stops is not None:
                poly, traj, n_stops, solves = with_stops
                msg = (f"minimum snap still collided in {bad.size} segment(s) after {fixes} "
                       f"insertion(s), {iteration} solve(s); fell back to minimum snap with "
                       f"stops at {n_stops} of {len(ctrl) - 2} interior knots ({solves} "
                       "more solve(s))")
                if notes:
                    msg += "; " + "; ".join(notes)
                return SmoothResult(traj, poly, ctrl, fixes, poly.solver_used, "stops",
                                    msg + poly_note, True, method, "ok", iteration + solves)
            return stop_and_turn(
                f"minimum snap still collides in {bad.size} segment(s) after {fixes} insertion(s); "
                "stops at those segments did not clear it within half of the knots; fell back "
                "to stop-and-turn", fixes, iteration, "stop_and_turn")
        bad = bad[:budget]
        mids = 0.5 * (ctrl[bad] + ctrl[bad + 1])
        ctrl = np.insert(ctrl, bad + 1, mids, axis=0)
        fixes += int(bad.size)
    raise AssertionError("unreachable")  # pragma: no cover
