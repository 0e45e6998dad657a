"""The corridor QP without limit polygons in Hermite knot variables: banded SPD, interior point.

The same strictly convex QP as :class:`~..problem.CorridorQp` (and :mod:`.ipm`) with the
limit polygon rows off, per axis (the problem separates by axis), in other unknowns.

Units: positions in cells (relative to the start, as the QP), times normalised (the
pieces' times ``tn``, mean 1), so a velocity is in cells per normalised time unit, etc.

**Knot variables.**  Piece i (i = 0..M-1, duration T_i) runs from knot i to knot i + 1.
Knot J carries the state q_J = (p, v, a, j): position, velocity, acceleration and jerk of
the curve there (cells, cells / T, cells / T^2, cells / T^3).  A degree-7 Bezier piece
on [0, T] has p'(0) = 7 (c1 - c0) / T, p''(0) = 42 (c2 - 2 c1 + c0) / T^2 and
p'''(0) = 210 (c3 - 3 c2 + 3 c1 - c0) / T^3 (and the mirror images at T), so its
control points are, with sigma = +T_i from knot i and sigma = -T_i from knot i + 1,

    c_k     = p_i     + k sigma v / 7 + C(k, 2) sigma^2 a / 42 + C(k, 3) sigma^3 j / 210,
    c_{7-k} = p_{i+1} + the same with (v, a, j) of knot i + 1 and sigma = -T_i,

for k = 0..3: the first four control points depend on knot i alone, the last four on knot
i + 1 alone.  Adjacent pieces share the knot, so the curve is C0..C3 by construction: no
continuity rows and no multipliers.  For conditioning the unknowns are the scaled states
x_J = (p, h_J v, h_J^2 a, h_J^3 j) with h_J = sqrt(T_{J-1} T_J) (h_0 = T_0, h_M = T_{M-1}),
all in cells; then c = E x with rows r(k, rho) = (1, k rho / 7, C(k, 2) rho^2 / 42,
C(k, 3) rho^3 / 210), rho = sigma / h_J.  The end knots 0 and M are fixed (the given first
/ last four control points, at rest in the corridor), the interior knots 1..M-1 free:
n = 4 (M - 1) unknowns per axis.

**Cost.**  Per piece 1/2 c_i^T Q_i c_i with Q_i = T_i^-7 G_snap + w T_i^-3 G_acc (the
Bernstein Gram matrices of :class:`~..problem.CorridorQp`, c_i the piece's 8 control
points), i.e. 1/2 [x_i; x_{i+1}]^T E_i^T Q_i E_i [x_i; x_{i+1}]: a sum of quadratics in
neighbouring knots, so the Hessian H is block tridiagonal with 4 x 4 blocks: a band of
half width 7.  The junction pull 1/2 pull_J (p_J - seed_J)^2 adds to the diagonal and the
linear term; the fixed end knots move to the linear term.  H is positive definite: a C3
piecewise septic of zero snap is one cubic, and with both end states fixed the only such
difference is zero.

**Constraints.**  Every control point inside its box: for free knot J the three last of
piece J - 1 (in piece J - 1's box), the knot's position (in the intersection of both
boxes) and the three first of piece J (in piece J's box): seven rows l <= A_J x_J <= u,
each linear in the four variables of ONE knot (A is block diagonal, 7 x 4 per knot).

**Interior point.**  Primal-dual, Mehrotra's predictor-corrector, with the slacks taken
from x (s_l = A x - l, s_u = u - A x): started at x_J = (midpoint of the junction's box
intersection, 0, 0, 0) -- all seven control points at that point, strictly inside -- and
every step keeps s > 0, so every iterate is feasible.  Each step solves the normal
equations (H + A^T (Z_l / S_l + Z_u / S_u) A) dx = rhs twice with one band Cholesky
(LDL^T, :func:`band_ldl`; A^T D A is 4 x 4 block diagonal, so the matrix keeps
H's band): SPD, half band 7, n = 4 (M - 1), against the quasi-definite KKT matrix of
:mod:`.ipm` (half band 10, n = 10 M).  A non-positive pivot or no convergence in
``max_iter`` steps returns None (the caller solves the corridor with OSQP, in windows).
"""

from __future__ import annotations

import math
import threading
from concurrent.futures import ThreadPoolExecutor, wait
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
from numba import njit

from ...bernstein import DEGREE, SNAP_GRAM
from .ipm import _ACC, _Z0

#: (k, C(k, 1) / 7, C(k, 2) / 42, C(k, 3) / 210) for k = 0..3: the coefficients of
#: (p, sigma v, sigma^2 a, sigma^3 j) in the control point k steps from a knot
_TAYLOR = np.array([[1.0, k / 7.0, math.comb(k, 2) / 42.0, math.comb(k, 3) / 210.0]
                    for k in range(4)])
_TAYLOR.setflags(write=False)
_HALF_BAND = 7


def _state_of(ctrl4: np.ndarray, sigma: float) -> np.ndarray:
    """(p, v, a, j) of the knot whose control points k = 0..3 steps away (sigma = +T from
    the start of a piece, -T from its end) are ``ctrl4`` (4,)."""
    c0, c1, c2, c3 = (float(v) for v in ctrl4)
    return np.array([c0, 7.0 * (c1 - c0) / sigma, 42.0 * (c2 - 2.0 * c1 + c0) / sigma ** 2,
                     210.0 * (c3 - 3.0 * c2 + 3.0 * c1 - c0) / sigma ** 3])


def knot_matrices(tn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(h (M + 1,) the knots' time scales, E (M, 8, 8) control points of piece i from its
    two scaled knots [x_i; x_{i+1}]) (the module doc)."""
    m = tn.shape[0]
    h = np.empty(m + 1)
    h[0], h[-1] = tn[0], tn[-1]
    h[1:-1] = np.sqrt(tn[:-1] * tn[1:])
    e = np.zeros((m, 8, 8))
    _fill_knot_rows(np.ascontiguousarray(tn, dtype=np.float64), h, _TAYLOR, e)
    return h, e


@njit(cache=True, nogil=True)
def _fill_knot_rows(tn, h, taylor, e):
    """e[i] of :func:`knot_matrices` (zeroed by the caller): the rows r(k, rho) of the
    module doc, rho = tn_i / h_i for c0..c3 and -tn_i / h_{i+1} for c7..c4."""
    for i in range(tn.shape[0]):
        r0 = tn[i] / h[i]
        r1 = -tn[i] / h[i + 1]
        for k in range(4):
            for c in range(4):
                e[i, k, c] = taylor[k, c] * r0 ** c
                e[i, 7 - k, 4 + c] = taylor[k, c] * r1 ** c


@njit(cache=True, nogil=True)
def _assemble(hp, n_free, band):
    """band (n, 8) lower storage (band[j, d] = H[j + d, j]) of the free knots' Hessian from
    the piece blocks hp (M, 8, 8) (piece i couples knots i, i + 1; free knot J at 4 (J - 1))."""
    m = hp.shape[0]
    for i in range(m):
        for a in range(8):
            ka = i + a // 4  # knot of local variable a
            if ka < 1 or ka > n_free:
                continue
            ga = 4 * (ka - 1) + a % 4
            for b in range(8):
                kb = i + b // 4
                if kb < 1 or kb > n_free:
                    continue
                gb = 4 * (kb - 1) + b % 4
                if gb >= ga:
                    band[ga, gb - ga] += hp[i, a, b]


@njit(cache=True, nogil=True)
def band_ldl(w):
    """In-place LDL^T of a symmetric positive definite band matrix of half band 7 in lower
    storage (w[j, d] = K[j + d, j], w (n, 8)): w[:, 0] becomes D, w[:, 1:] the unit lower
    factor.  False when a pivot is not positive and finite (not positive definite).
    (The columns with a full band below them run with constant loop bounds: unrolled.)"""
    n = w.shape[0]
    for j in range(n):
        dj = w[j, 0]
        if not (dj > 0.0) or not math.isfinite(dj):
            return False
        inv = 1.0 / dj
        if j + 7 < n:
            for p in range(1, 8):
                f = w[j, p] * inv
                for q in range(p, 8):
                    w[j + p, q - p] -= f * w[j, q]
            for p in range(1, 8):
                w[j, p] *= inv
        else:
            top = n - 1 - j
            for p in range(1, top + 1):
                f = w[j, p] * inv
                for q in range(p, top + 1):
                    w[j + p, q - p] -= f * w[j, q]
            for p in range(1, top + 1):
                w[j, p] *= inv
    return True


@njit(cache=True, nogil=True)
def band_ldl_solve(w, b):
    """b <- (L D L^T)^-1 b for the factor of :func:`band_ldl` (L y = b column by column,
    L^T x = y row by row)."""
    n = w.shape[0]
    for j in range(n):  # L y = b: y_j known, subtract L[j + p, j] y_j below it
        bj = b[j]
        if j + 7 < n:
            for p in range(1, 8):
                b[j + p] -= w[j, p] * bj
        else:
            for p in range(1, n - j):
                b[j + p] -= w[j, p] * bj
    for j in range(n):
        b[j] /= w[j, 0]
    for j in range(n - 1, -1, -1):  # L^T x = y
        acc = b[j]
        if j + 7 < n:
            acc -= (((w[j, 1] * b[j + 1] + w[j, 2] * b[j + 2])
                     + (w[j, 3] * b[j + 3] + w[j, 4] * b[j + 4]))
                    + ((w[j, 5] * b[j + 5] + w[j, 6] * b[j + 6]) + w[j, 7] * b[j + 7]))
        else:
            for p in range(1, n - j):
                acc -= w[j, p] * b[j + p]
        b[j] = acc


@njit(cache=True, nogil=True)
def _band_matvec(lb, x, out):
    """out = H x for H in lower band storage lb[j, d] = H[j + d, j]."""
    n = x.shape[0]
    kl = lb.shape[1] - 1
    for j in range(n):
        out[j] = lb[j, 0] * x[j]
    for j in range(n):
        xj = x[j]
        acc = out[j]
        if kl == 7 and j + 7 < n:  # the full band: constant bounds (unrolled)
            for d in range(1, 8):
                v = lb[j, d]
                out[j + d] += v * xj
                acc += v * x[j + d]
        else:
            for d in range(1, min(kl, n - 1 - j) + 1):
                v = lb[j, d]
                out[j + d] += v * xj
                acc += v * x[j + d]
        out[j] = acc


@njit(cache=True, nogil=True)
def _max_step(v, dv, a):
    """The largest step <= a keeping v + step dv > 0 (v > 0; the quotient only when it is
    the smaller)."""
    if dv < 0.0 and v < -a * dv:
        return -v / dv
    return a


@njit(cache=True, nogil=True)
def _knot_step(hb, g, a_blk, lo, hi, x, z_l, z_u, w, tol_mu, tol_d, wk, wr):
    """One Mehrotra predictor-corrector step on the knot problem (the module doc); returns
    1 converged (x unchanged), 0 stepped, -1 failed (a pivot, a non-finite step).

    hb (n, 8) the Hessian's lower band; g (n,) the linear cost; a_blk (K, 7, 4), lo, hi
    (K, 7): the rows and bounds (A block diagonal: 7 rows on the 4 variables of each free
    knot); x (n,); z_l, z_u (K, 7) the bound multipliers (> 0); w: work of hb's shape;
    wk (3, n), wr (7, K, 7) work.  The caller checks the shapes and that l < A x < u."""
    n = x.shape[0]
    kn = a_blk.shape[0]
    grad, dx_a, dx = wk[0], wk[1], wk[2]
    s_l, s_u, ds_a, dzl_a, dzu_a, i_l, i_u = wr[0], wr[1], wr[2], wr[3], wr[4], wr[5], wr[6]
    _band_matvec(hb, x, grad)
    mu = 0.0
    rd = 0.0
    xmax = 0.0
    for kk in range(kn):  # slacks (and their inverses), duality measure, dual residual
        b = 4 * kk
        r0 = grad[b] + g[b]
        r1 = grad[b + 1] + g[b + 1]
        r2 = grad[b + 2] + g[b + 2]
        r3 = grad[b + 3] + g[b + 3]
        for r in range(7):
            a0 = a_blk[kk, r, 0]
            a1 = a_blk[kk, r, 1]
            a2 = a_blk[kk, r, 2]
            a3 = a_blk[kk, r, 3]
            ax = a0 * x[b] + a1 * x[b + 1] + a2 * x[b + 2] + a3 * x[b + 3]
            sl = ax - lo[kk, r]
            su = hi[kk, r] - ax
            s_l[kk, r] = sl
            s_u[kk, r] = su
            i_l[kk, r] = 1.0 / sl
            i_u[kk, r] = 1.0 / su
            zl = z_l[kk, r]
            zu = z_u[kk, r]
            mu += sl * zl + su * zu
            dz = zl - zu
            r0 -= a0 * dz
            r1 -= a1 * dz
            r2 -= a2 * dz
            r3 -= a3 * dz
        grad[b] += g[b]
        grad[b + 1] += g[b + 1]
        grad[b + 2] += g[b + 2]
        grad[b + 3] += g[b + 3]
        rd = max(rd, abs(r0), abs(r1), abs(r2), abs(r3))
        xmax = max(xmax, abs(x[b]))
    mu /= 14.0 * kn
    if mu <= tol_mu and rd <= tol_d * (1.0 + xmax):
        return 1
    for j in range(n):  # the normal matrix H + A^T (Z_l / S_l + Z_u / S_u) A
        for d in range(8):
            w[j, d] = hb[j, d]
    for kk in range(kn):
        b = 4 * kk
        for r in range(7):
            a0 = a_blk[kk, r, 0]
            a1 = a_blk[kk, r, 1]
            a2 = a_blk[kk, r, 2]
            a3 = a_blk[kk, r, 3]
            dr = z_l[kk, r] * i_l[kk, r] + z_u[kk, r] * i_u[kk, r]
            w[b, 0] += dr * a0 * a0
            w[b, 1] += dr * a0 * a1
            w[b, 2] += dr * a0 * a2
            w[b, 3] += dr * a0 * a3
            w[b + 1, 0] += dr * a1 * a1
            w[b + 1, 1] += dr * a1 * a2
            w[b + 1, 2] += dr * a1 * a3
            w[b + 2, 0] += dr * a2 * a2
            w[b + 2, 1] += dr * a2 * a3
            w[b + 3, 0] += dr * a3 * a3
    if not band_ldl(w):
        return -1
    # predictor: complementarity target 0
    for i in range(n):
        dx_a[i] = -grad[i]
    band_ldl_solve(w, dx_a)
    a = 1.0
    for kk in range(kn):
        b = 4 * kk
        for r in range(7):
            d = (a_blk[kk, r, 0] * dx_a[b] + a_blk[kk, r, 1] * dx_a[b + 1]
                 + a_blk[kk, r, 2] * dx_a[b + 2] + a_blk[kk, r, 3] * dx_a[b + 3])
            ds_a[kk, r] = d  # ds_l = A dx, ds_u = -A dx
            zl = z_l[kk, r]
            zu = z_u[kk, r]
            dzl = -zl - zl * d * i_l[kk, r]
            dzu = -zu + zu * d * i_u[kk, r]
            dzl_a[kk, r] = dzl
            dzu_a[kk, r] = dzu
            a = _max_step(s_l[kk, r], d, a)
            a = _max_step(s_u[kk, r], -d, a)
            a = _max_step(zl, dzl, a)
            a = _max_step(zu, dzu, a)
    mu_aff = 0.0
    for kk in range(kn):
        for r in range(7):
            d = ds_a[kk, r]
            mu_aff += ((s_l[kk, r] + a * d) * (z_l[kk, r] + a * dzl_a[kk, r])
                       + (s_u[kk, r] - a * d) * (z_u[kk, r] + a * dzu_a[kk, r]))
    mu_aff /= 14.0 * kn
    sigma = (mu_aff / mu) ** 3 if mu > 0.0 else 0.0
    smu = sigma * mu
    # corrector: target sigma mu with the second-order term; rhs = A^T q - grad
    for kk in range(kn):
        b = 4 * kk
        q0 = 0.0
        q1 = 0.0
        q2 = 0.0
        q3 = 0.0
        for r in range(7):
            d = ds_a[kk, r]
            t_l = smu - d * dzl_a[kk, r]
            t_u = smu + d * dzu_a[kk, r]
            dzl_a[kk, r] = t_l  # kept for the multiplier steps below
            dzu_a[kk, r] = t_u
            qv = t_l * i_l[kk, r] - t_u * i_u[kk, r]
            q0 += a_blk[kk, r, 0] * qv
            q1 += a_blk[kk, r, 1] * qv
            q2 += a_blk[kk, r, 2] * qv
            q3 += a_blk[kk, r, 3] * qv
        dx[b] = q0 - grad[b]
        dx[b + 1] = q1 - grad[b + 1]
        dx[b + 2] = q2 - grad[b + 2]
        dx[b + 3] = q3 - grad[b + 3]
    band_ldl_solve(w, dx)
    for i in range(n):
        if not math.isfinite(dx[i]):
            return -1
    a = 1.0 / 0.99
    for kk in range(kn):
        b = 4 * kk
        for r in range(7):
            d = (a_blk[kk, r, 0] * dx[b] + a_blk[kk, r, 1] * dx[b + 1]
                 + a_blk[kk, r, 2] * dx[b + 2] + a_blk[kk, r, 3] * dx[b + 3])
            sl = s_l[kk, r]
            su = s_u[kk, r]
            zl = z_l[kk, r]
            zu = z_u[kk, r]
            dzl = (dzl_a[kk, r] - sl * zl - zl * d) * i_l[kk, r]
            dzu = (dzu_a[kk, r] - su * zu + zu * d) * i_u[kk, r]
            dzl_a[kk, r] = dzl
            dzu_a[kk, r] = dzu
            a = _max_step(sl, d, a)
            a = _max_step(su, -d, a)
            a = _max_step(zl, dzl, a)
            a = _max_step(zu, dzu, a)
    a = min(1.0, 0.99 * a)
    for i in range(n):
        x[i] += a * dx[i]
    for kk in range(kn):
        for r in range(7):
            z_l[kk, r] += a * dzl_a[kk, r]
            z_u[kk, r] += a * dzu_a[kk, r]
    return 0


_SNAP_GRAM = np.ascontiguousarray(SNAP_GRAM, dtype=np.float64)
_ACC_GRAM = np.ascontiguousarray(_ACC, dtype=np.float64)


@njit(cache=True, nogil=True)
def _piece_blocks(e, tn, snap, acc, acc_w, hp):
    """hp[i] = E_i^T Q_i E_i with Q_i = tn_i^-7 snap + acc_w tn_i^-3 acc (the module doc's
    cost of piece i in its two knots); E_i block diagonal (two 4 x 4 blocks), so Q E
    sums over the 4 non-zero rows of each column.  The caller checks the shapes."""
    qe = np.empty((8, 8))
    qi = np.empty((8, 8))
    for i in range(e.shape[0]):
        w7 = tn[i] ** -7.0
        w3 = acc_w * tn[i] ** -3.0
        for a in range(8):
            for b in range(8):
                qi[a, b] = w7 * snap[a, b] + w3 * acc[a, b]
        for a in range(8):
            for b in range(8):
                r0 = 0 if b < 4 else 4
                acc_ = 0.0
                for c in range(r0, r0 + 4):
                    acc_ += qi[a, c] * e[i, c, b]
                qe[a, b] = acc_
        for a in range(8):
            r0 = 0 if a < 4 else 4
            for b in range(8):
                acc_ = 0.0
                for c in range(r0, r0 + 4):
                    acc_ += e[i, c, a] * qe[c, b]
                hp[i, a, b] = acc_


@dataclass(frozen=True)
class KnotSystem:
    """What both axes share (the times, the cost weights): h (M + 1,), E (M, 8, 8), the
    piece blocks E^T Q E (M, 8, 8), the Hessian's lower band (4 (M - 1), 8) with the pull
    and the constraint rows (M - 1, 7, 4) (the module doc)."""

    tn: np.ndarray
    h: np.ndarray
    e: np.ndarray
    hp: np.ndarray
    hb: np.ndarray
    a_blk: np.ndarray
    pull: np.ndarray


def knot_system(tn: np.ndarray, pull: np.ndarray, acc_w: float) -> KnotSystem:
    """The shared part of both axes' problems for times tn (M,) > 0, the junction pull
    (M - 1,) >= 0 and the acceleration weight."""
    m = tn.shape[0]
    h, e = knot_matrices(tn)
    hp = np.empty((m, 8, 8))
    _piece_blocks(e, np.ascontiguousarray(tn, dtype=np.float64), _SNAP_GRAM, _ACC_GRAM,
                  float(acc_w), hp)
    kn = m - 1
    hb = np.zeros((4 * kn, _HALF_BAND + 1))
    a_blk = np.empty((kn, 7, 4))
    if kn > 0:
        _assemble(hp, kn, hb)
        hb[0::4, 0] += pull
        # the rows of every free knot J = 1..M-1: c4, c5, c6 of piece J - 1, p, c1, c2, c3
        a_blk[:, :3] = e[:-1, 4:7, 4:]
        a_blk[:, 3] = (1.0, 0.0, 0.0, 0.0)
        a_blk[:, 4:] = e[1:, 1:4, :4]
    return KnotSystem(tn=tn, h=h, e=e, hp=hp, hb=hb, a_blk=a_blk, pull=pull)


def solve_axis(lo: np.ndarray, hi: np.ndarray, start: np.ndarray, goal: np.ndarray,
               tn: np.ndarray, seeds: np.ndarray, pull: np.ndarray, acc_w: float,
               max_iter: int = 60, tol: float = 1e-11,
               poll: Optional[Callable[[], None]] = None,
               system: Optional[KnotSystem] = None) -> Optional[tuple[np.ndarray, int]]:
    """One axis of the corridor QP of M pieces in knot variables (the module doc).

    Args:
        lo, hi: (M,) the bounds of every piece's control points (cells, margin applied).
        start, goal: (4,) the first / last four control points (fixed).
        tn: (M,) normalised piece times (> 0); seeds (M - 1,) and pull (M - 1,) >= 0: the
            cost 0.5 pull_J (p_J - seed_J)^2 of every junction point.
        acc_w: the weight of the acceleration Gram (as :class:`~..problem.CorridorQp`).
        max_iter: interior point steps before giving up; tol: the relative tolerance of
            the duality measure and of the dual residual (as :func:`.ipm.solve_axis`,
            whose default is 1e-9: 1e-11 here puts the objective within ~1e-8 of the
            optimum's, for 2-3 more steps).
        poll: called before every step (raises to stop).
        system: :func:`knot_system` of (tn, pull, acc_w) when the caller has it (both
            axes share it).

    Returns (control points (M, 8) cells, steps), or None (empty box intersection, a
    failed factorisation, not converged).
    """
    m = int(tn.shape[0])
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    start = np.asarray(start, dtype=float).reshape(4)
    goal = np.asarray(goal, dtype=float).reshape(4)
    pull = np.asarray(pull, dtype=float)
    seeds = np.asarray(seeds, dtype=float)
    if not (lo.shape == hi.shape == tn.shape == (m,) and m >= 1 and np.isfinite(tn).all()
            and (tn > 0).all() and np.isfinite(lo).all() and np.isfinite(hi).all()
            and np.isfinite(start).all() and np.isfinite(goal).all()
            and pull.shape == seeds.shape == (m - 1,) and np.isfinite(seeds).all()
            and np.isfinite(pull).all() and (pull >= 0).all()):
        raise ValueError("solve_axis: lo, hi, tn must be finite (M,) arrays, tn > 0, "
                         "start / goal finite (4,), seeds / pull finite (M - 1,), pull >= 0")
    if m == 1:  # one piece between a fixed start and goal: nothing to solve
        return np.concatenate((start, goal))[None, :], 0
    kn = m - 1
    j_lo = np.maximum(lo[:-1], lo[1:])  # the junctions: in both boxes
    j_hi = np.minimum(hi[:-1], hi[1:])
    if not ((j_hi - j_lo > 1e-9).all() and (hi - lo > 1e-9).all()):
        return None
    sy = system if system is not None else knot_system(tn, pull, float(acc_w))
    h, e, hp = sy.h, sy.e, sy.hp
    # the fixed end knots, scaled, and their coupling to the free ones (linear cost)
    x_first = _state_of(start, float(tn[0])) * h[0] ** np.arange(4)
    x_last = _state_of(goal[::-1], -float(tn[-1])) * h[-1] ** np.arange(4)
    n = 4 * kn
    g = np.zeros(n)
    g[0::4] = -pull * seeds
    g[:4] += hp[0, 4:, :4] @ x_first
    g[-4:] += hp[-1, :4, 4:] @ x_last
    b_lo = np.column_stack((np.repeat(lo[:-1, None], 3, 1), j_lo, np.repeat(lo[1:, None], 3, 1)))
    b_hi = np.column_stack((np.repeat(hi[:-1, None], 3, 1), j_hi, np.repeat(hi[1:, None], 3, 1)))
    x = np.zeros(n)
    x[0::4] = 0.5 * (j_lo + j_hi)
    scale = float(np.max(tn ** -7.0))
    z_l = np.full((kn, 7), _Z0 * scale)
    z_u = z_l.copy()
    w = np.empty_like(sy.hb)
    wk = np.empty((3, n))
    wr = np.empty((7, kn, 7))
    for it in range(1, max_iter + 1):
        if poll is not None:
            poll()
        code = _knot_step(sy.hb, g, sy.a_blk, b_lo, b_hi, x, z_l, z_u, w, tol * scale,
                          1e3 * tol * scale, wk, wr)
        if code < 0:
            return None
        if code == 1:
            break
    else:
        return None
    knots = np.vstack((x_first, x.reshape(kn, 4), x_last))  # (M + 1, 4)
    ctrl = np.matmul(e, np.concatenate((knots[:-1], knots[1:]), axis=1)[:, :, None])[:, :, 0]
    ctrl[0, :4], ctrl[-1, 4:] = start, goal
    ctrl[1:, 0] = ctrl[:-1, DEGREE] = knots[1:-1, 0]  # the junctions: one number
    return ctrl, it


#: Corridors of more pieces solve their two axes at once (the y axis in a second thread,
#: :func:`solve_corridor`); below it a thread costs more than it saves.
PARALLEL_MIN_PIECES = 200

_POOL: Optional[ThreadPoolExecutor] = None
_POOL_LOCK = threading.Lock()


def _axis_pool() -> ThreadPoolExecutor:
    """The one worker thread of the y axes (created at the first use)."""
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="corridor-axis")
        return _POOL


class _AxisStopped(Exception):
    """The other axis failed or was interrupted: this one stops at its next step."""


def solve_corridor(lo: np.ndarray, hi: np.ndarray, start: np.ndarray, goal: np.ndarray,
                   tn: np.ndarray, seeds: np.ndarray, seed_weights: np.ndarray,
                   junction_weight: float, acceleration_weight: float,
                   poll: Optional[Callable[[], None]] = None,
                   parallel: bool = True) -> Optional[tuple[np.ndarray, int]]:
    """The whole corridor QP without limit polygons, both axes, in knot variables (the
    module doc); arguments and result as :func:`.ipm.solve_corridor`: (control points
    (M, 8, 2) cells, interior point steps of both axes), or None when an axis did not
    converge (the caller solves it another way).

    ``parallel`` and at least :data:`PARALLEL_MIN_PIECES` pieces: the y axis runs in a
    worker thread while this one solves x (the kernels release the GIL; the same numbers
    as one after the other).  ``poll`` is called before every step of both axes, one call
    at a time; what it raises in either is raised here, and the other axis stops at its
    next step without calling it again (the same number of polls as one after the other
    when the budget stops the solve)."""
    m = int(tn.shape[0])
    tn = np.asarray(tn, dtype=float)
    pull = (float(junction_weight) * float(np.mean(tn ** -7.0)) * np.asarray(seed_weights, float)
            if m > 1 else np.zeros(0))
    system = None
    if m > 1 and np.isfinite(tn).all() and (tn > 0).all():
        system = knot_system(tn, pull, float(acceleration_weight))

    def axis_solve(axis: int, poll_: Optional[Callable[[], None]]):
        return solve_axis(lo[:, axis], hi[:, axis], np.full(4, float(start[axis])),
                          np.full(4, float(goal[axis])), tn, seeds[:, axis], pull,
                          float(acceleration_weight), poll=poll_, system=system)

    if parallel and m >= PARALLEL_MIN_PIECES:
        stop = threading.Event()
        lock = threading.Lock()

        def shared_poll() -> None:  # one poll at a time; after a raise, none
            with lock:
                if stop.is_set():
                    raise _AxisStopped()
                if poll is not None:
                    try:
                        poll()
                    except BaseException:
                        stop.set()
                        raise

        future = _axis_pool().submit(axis_solve, 1, shared_poll)
        try:
            first = axis_solve(0, shared_poll)
        except _AxisStopped:  # the worker's poll raised first: raised below
            first = None
        except BaseException:
            stop.set()
            wait([future])
            raise
        if first is None:
            stop.set()
        try:
            second = future.result()
        except _AxisStopped:
            second = None
        sols = (first, second)
    else:
        sols = []
        for axis in (0, 1):
            sols.append(axis_solve(axis, poll))
            if sols[-1] is None:
                break
    if any(sol is None for sol in sols):
        return None
    return np.stack([sol[0] for sol in sols], axis=2), sols[0][1] + sols[1][1]


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels on a three-piece corridor."""
    lo = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    hi = np.array([[3.0, 1.0], [3.0, 3.0], [5.0, 3.0]])
    out = solve_corridor(lo, hi, np.array([0.5, 0.5]), np.array([4.5, 2.5]), np.ones(3),
                         np.array([[2.5, 0.5], [2.5, 2.5]]), np.ones(2), 1e-3, 0.0)
    if out is None:
        raise RuntimeError("the corridor knot solver's warm-up problem was not solved")
