"""The minimum snap QP of the paper (eq. 14-18): matrices, constraints, scaling.

Minimise the physical integral of squared snap

    J = sum_i int_0^{T_i} |d^4 p_i / dt^4|^2 dt = sum_i T_i^{1-2*4} c_i^T Q c_i      (eq. 14)

subject to (eq. 15-17): position fixed at every control point; velocity, acceleration and
jerk continuous at interior control points; zero velocity, acceleration and jerk at start
and goal.  This is an equality-constrained QP (eq. 18).  The two axes share the matrices
(only the right-hand side differs).

Numerics: the solution in tau-coefficients depends only on the *ratios* of the segment
times (scaling all times by k leaves every c_ij unchanged, velocity scales by 1/k and
acceleration by 1/k^2), so time scaling needs no re-solve.  Internally the times are
normalised by their mean and the variables scaled (c_i = Tn_i^3.5 z_i) so the cost matrix
is the constant block-diagonal Q (normalised to a largest entry of 1); constraint rows are
equilibrated.  The pattern and P are cached per segment count.  A solution is accepted
when the physical constraint violations are below ``ACCEPT_TOL`` (relative).

:class:`MinimumSnapProblem` is the problem for a fixed segment count; the solving is done
by a solver backend (:mod:`..backend`), an object passed in that tests swap.
"""

from __future__ import annotations

import functools
import math
from typing import Optional

import numpy as np
import scipy.sparse as sp
from numba import njit

from ...polyline import as_points
from ..bernstein import N_COEF, falling, falling_table
from ..errors import MinSnapError
from ..polynomial import cost_matrix


#: Relative constraint violation (position vs path span, derivative jumps vs the
#: largest derivative at the knots) above which a solution is rejected.
ACCEPT_TOL = 1e-7


def constraint_errors(coeffs: np.ndarray, durations: np.ndarray, points: np.ndarray) -> dict:
    """Physical violations of the minimum-snap constraints (eq. 15-17).

    Args:
        coeffs: (S, 8, 2) tau-coefficients (metres); durations: (S,) seconds;
        points: (S+1, 2) control points (metres).

    Returns a dict with ``position`` (max |p(knot) - P| in m, per axis), ``continuity``
    (list of the max |jump| of derivative r = 1, 2, 3 at interior knots, per axis, SI
    units), ``ends`` (list of max |d^r p/dt^r| at start and goal, per axis, r = 1..3) and
    ``scale`` (list of the largest |d^r p/dt^r| on a 9-point grid per segment, r = 1..3,
    for relative tests).  One compiled pass (:func:`_constraint_errors_kernel`); the
    shapes are checked here.
    """
    c = np.ascontiguousarray(coeffs, dtype=np.float64)
    t = np.ascontiguousarray(durations, dtype=np.float64).reshape(-1)
    pts = np.ascontiguousarray(points, dtype=np.float64)
    s = t.shape[0]
    if c.shape != (s, N_COEF, 2) or pts.shape != (s + 1, 2) or s < 1:
        raise ValueError(f"need coefficients (S, {N_COEF}, 2), durations (S,) and points "
                         f"(S+1, 2), got {c.shape}, {t.shape}, {pts.shape}")
    out = np.empty(10)
    _constraint_errors_kernel(c, t, pts, _FALLING, out)
    return _errors_dict(out)


#: (8, 8) falling factorials of degree 7 (:func:`~..bernstein.falling_table`, built once).
_FALLING = falling_table(N_COEF)


def _errors_dict(out: np.ndarray) -> dict:
    """The dict of :func:`constraint_errors` from the kernel's 10 values."""
    return {"position": float(out[0]), "continuity": [float(v) for v in out[1:4]],
            "ends": [float(v) for v in out[4:7]], "scale": [float(v) for v in out[7:10]]}


@njit(cache=True, nogil=True)
def _constraint_errors_kernel(c, t, pts, fall, out):
    """out = (position, continuity r = 1..3, ends r = 1..3, scale r = 1..3) of
    :func:`constraint_errors`.  Contract: c (S, 8, 2) (planar: 2 axes), t (S,), pts (S+1, 2)
    float64, fall (8, 8) falling factorials, out (10,).

    Per segment and order r the products c[k] * fall[k, r] are formed once (the same
    products as a Horner step forming each) and the 9 grid points are evaluated side by
    side (one Horner chain each, k descending); every value and every running maximum is
    updated in the order of the one-point-at-a-time loops this replaced (r outer, then
    the segments), so the output does not depend on that layout (test_solution_check)."""
    s, n, dim = c.shape
    for k in range(10):
        out[k] = 0.0
    for i in range(s):
        for d in range(dim):
            end = 0.0
            for j in range(n):
                end += c[i, j, d]
            out[0] = max(out[0], abs(c[i, 0, d] - pts[i, d]), abs(end - pts[i + 1, d]))
    cf = np.empty((n, 2))  # c[i, k, d] * fall[k, r]
    xs = np.empty(9)
    for g in range(9):
        xs[g] = g / 8.0
    v0 = np.empty(9)  # the grid values of axis 0 and 1 (two 1-d rows: vectorised)
    v1 = np.empty(9)
    norm2 = np.empty(9)
    for i in range(s):
        for r in range(1, 4):
            tr = t[i] ** r
            for k in range(r, n):
                cf[k, 0] = c[i, k, 0] * fall[k, r]
                cf[k, 1] = c[i, k, 1] * fall[k, r]
            for g in range(9):
                v0[g] = cf[n - 1, 0]
                v1[g] = cf[n - 1, 1]
            for k in range(n - 2, r - 1, -1):
                a0 = cf[k, 0]
                a1 = cf[k, 1]
                for g in range(9):
                    v0[g] = v0[g] * xs[g] + a0
                    v1[g] = v1[g] * xs[g] + a1
            for g in range(9):  # the 9-point grid of the scale
                acc = 0.0
                acc += (v0[g] / tr) ** 2
                acc += (v1[g] / tr) ** 2
                norm2[g] = acc
            # max(out, sqrt(x)) keeps out when sqrt(x) is NaN or not larger, and out never
            # becomes NaN, so the running max of the 9 square roots is the square root of
            # the largest non-NaN norm2 (sqrt is monotone and exact): one sqrt, not 9
            top = -1.0
            for g in range(9):
                if norm2[g] > top:
                    top = norm2[g]
            if top >= 0.0:
                out[6 + r] = max(out[6 + r], math.sqrt(top))
            for d in range(dim):
                d1 = 0.0  # d^r p / dt^r at the end of segment i
                for k in range(r, n):
                    d1 += cf[k, d]
                d1 /= tr
                if i + 1 < s:
                    d0 = c[i + 1, r, d] * fall[r, r] / t[i + 1] ** r  # start of segment i + 1
                    out[r] = max(out[r], abs(d1 - d0))
                else:
                    out[3 + r] = max(out[3 + r], abs(d1))
                if i == 0:
                    out[3 + r] = max(out[3 + r], abs(c[0, r, d] * fall[r, r] / tr))


def check_solution(coeffs: np.ndarray, durations: np.ndarray, points: np.ndarray, who: str) -> None:
    """Raise :class:`MinSnapError` unless the coefficients are finite and the constraints
    hold to ``ACCEPT_TOL`` (relative: positions against max(1, the points' span from the
    first point), derivatives against their largest value on the grid of
    :func:`constraint_errors`, + 1e-12).  Well-shaped float64 input takes one compiled pass
    (:func:`_solution_check_kernel`); anything else the numpy checks (the same verdicts and
    errors: non-finite first, then :func:`constraint_errors`' ``ValueError``)."""
    c = np.ascontiguousarray(coeffs, dtype=np.float64)
    t = np.ascontiguousarray(durations, dtype=np.float64).reshape(-1)
    pts = np.ascontiguousarray(points, dtype=np.float64)
    s = t.shape[0]
    if c.shape == (s, N_COEF, 2) and pts.shape == (s + 1, 2) and s >= 1:
        out = np.empty(11)
        if not _solution_check_kernel(c, t, pts, _FALLING, out):
            raise MinSnapError(f"{who} produced non-finite coefficients")
        values = out.tolist()
        span = max(1.0, values[10])
        bad = values[0] > ACCEPT_TOL * span
        for r in range(3):
            tol = ACCEPT_TOL * values[7 + r] + 1e-12
            bad |= values[1 + r] > tol or values[4 + r] > tol
        if bad:
            raise MinSnapError(f"{who} solution violates the constraints: {_errors_dict(out)}")
        return
    if not np.isfinite(coeffs).all():
        raise MinSnapError(f"{who} produced non-finite coefficients")
    constraint_errors(coeffs, durations, points)  # raises ValueError for these shapes
    raise AssertionError("unreachable")  # pragma: no cover


@njit(cache=True, nogil=True)
def _solution_check_kernel(c, t, pts, fall, out):
    """False when c has a non-finite value; else True with out[0:10] the values of
    :func:`constraint_errors` (:func:`_constraint_errors_kernel`) and out[10] the largest
    |pts - pts[0]| (NaN when the points have a NaN, like numpy's max).  Contract: the shapes
    of :func:`constraint_errors`, C-contiguous float64, out (11,)."""
    for i in range(c.shape[0]):
        for j in range(c.shape[1]):
            for d in range(c.shape[2]):
                if not math.isfinite(c[i, j, d]):
                    return False
    _constraint_errors_kernel(c, t, pts, fall, out[:10])
    top = abs(pts[0, 0] - pts[0, 0])
    for i in range(pts.shape[0]):
        for d in range(pts.shape[1]):
            v = abs(pts[i, d] - pts[0, d])
            if not (top >= v or top != top):  # numpy's maximum: NaN wins
                top = v
    out[10] = top
    return True


def _continuity_template() -> np.ndarray:
    """Entries (row, col, base, seg, expo) of the 3 continuity rows at knot 0 (one block)."""
    out = []
    for r in (1, 2, 3):
        for j in range(r, N_COEF):
            out.append((r - 1, j, falling(j, r), 0, 3.5 - r))
        out.append((r - 1, N_COEF + r, -falling(r, r), 1, 3.5 - r))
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
    parts.append(np.array([(row + r - 1, r, falling(r, r), 0, 3.5 - r) for r in (1, 2, 3)]))
    row += 3
    parts.append(np.array([(row + r - 1, N_COEF * (s - 1) + j, falling(j, r), s - 1, 3.5 - r)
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
    # The cost is normalised to a largest entry of 1 (same minimiser; the raw 2 Q_4 has
    # entries up to 2e5, which OSQP converges on badly: docs/decisions.md).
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


class MinimumSnapProblem:
    """The scaled minimum-snap QP for a fixed number of segments (eq. 18), reused across
    solves.

    The constraint sparsity pattern and the (constant, scaled) cost matrix depend only on
    the number of segments, so repeated solves with new durations or new control points
    reuse the same tables and the OSQP object (``update(Ax=..., l=..., u=...)``) instead of
    setting it up again.  A solver backend solves it
    (:meth:`~..backend.QpBackend.solve_kkt`, :meth:`~..backend.QpBackend.solve_osqp`).

    Args:
        num_segments: S >= 1.
        osqp_settings: overrides of the OSQP settings (either naming convention).

    Attributes:
        p_full, p_triu: the scaled cost matrix (CSC), full and its upper triangle.
        osqp: the OSQP object of the last OSQP solve (None before one), kept for warm
            re-solves; ``osqp_setups`` / ``osqp_updates`` count its set-ups and updates.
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
         self.p_full, self.p_triu) = _solver_structure(self.num_segments)
        self.osqp = None
        self.osqp_setups = 0
        self.osqp_updates = 0

    def scaled(self, points: np.ndarray, durations: np.ndarray):
        """The scaled constraints for ``points`` (S+1, 2) metres and ``durations`` (S,)
        seconds: (A (CSC, rows equilibrated), b (rows, 2), zscale (8S,) with c = zscale * z,
        origin (2,): the first point, subtracted from the positions).  Raises
        :class:`MinSnapError` for durations that are not finite, > 0, one per segment."""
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

    def unscale(self, z: np.ndarray, zscale: np.ndarray, origin: np.ndarray) -> np.ndarray:
        """Scaled variables z (8S, 2) -> tau-coefficients (S, 8, 2) metres."""
        c = (z * zscale[:, None]).reshape(self.num_segments, N_COEF, 2)
        c[:, 0, :] += origin
        return c
