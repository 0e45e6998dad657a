"""A dedicated solver of the corridor QP without limit polygons: banded, interior point.

The corridor now solves this QP in Hermite knot variables (:mod:`.knots`: no continuity
rows, an SPD band of half width 7); this formulation through the KKT system stays as
the reference the tests compare the knot solver with.

With the limit polygon rows off (the default), the corridor QP of :mod:`..problem`
separates by axis: the cost (snap Gram + acceleration term + junction pull), the C1..C3
continuity equalities and the box bounds of the control points are all per axis.  Per
axis the variables are the control points with each junction point shared by its two
pieces (C0 by construction: 7 M + 1 of them), so simple bounds and the C1..C3 rows
remain.  Ordered by piece, with the three multipliers of each junction right after its
point, the KKT matrix is banded (half bandwidth 10) whatever the number of pieces.

The bounds are handled by a primal-dual interior point method (Mehrotra's predictor-
corrector; the iterates stay strictly inside the boxes): each step factors the banded
KKT matrix plus the barrier diagonal once and solves it twice, O(M) work.  The matrix
is symmetric quasi-definite (cost + barrier positive definite on the free points, the
multiplier block -delta I), so a band LDL^T without pivoting exists in this order
(Vanderbei 1995); a pivot of the wrong sign stops the solve (None).  Compiled with
numba (the step, the factorisation, the solves); ``solve_axis`` validates the inputs.  It converges in 12-20 steps on the corridors seen so far,
so the whole corridor is one solve (no windows); a problem that does not converge in
``max_iter`` steps returns None (the caller solves it with OSQP, in windows).

Units: cells and normalised times, as :class:`~..problem.CorridorQp` (whose optimum
this is: the tests compare them).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
from numba import njit

from ...bernstein import ACCELERATION_GRAM_TRIU, DEGREE, SNAP_GRAM

_ACC = ACCELERATION_GRAM_TRIU + np.triu(ACCELERATION_GRAM_TRIU, 1).T
_R = (1, 2, 3)  # the continuity orders held by rows (C0: a shared variable)
#: the initial bound multipliers, relative to the largest snap weight max(tn^-7)
_Z0 = 1e-2


@dataclass
class AxisSolution:
    """One axis: the shared control points y (7 M + 1,) (cells) and the interior point
    steps taken."""

    y: np.ndarray
    iterations: int


@functools.lru_cache(maxsize=32)
def _structure(m: int):
    """Index tables of the M-piece KKT system (read-only): the position of every y and of
    every multiplier (M - 1, 3) in the interleaved order, and the band widths (kl, ku)
    found from the pattern."""
    ny = DEGREE * m + 1
    i = np.arange(ny)
    pos_y = i + 3 * np.minimum(m - 1, np.maximum(0, (i - 1) // DEGREE))
    jj = np.arange(1, m)  # junction J at y[7 J], between pieces J - 1 and J
    pos_nu = pos_y[DEGREE * jj][:, None] + np.arange(1, 4)[None, :]
    n = ny + 3 * (m - 1)
    # pattern: piece blocks and continuity rows (and their transposes)
    rows, cols = [], []
    piece = np.arange(m)
    loc = DEGREE * piece[:, None] + np.arange(DEGREE + 1)[None, :]  # (M, 8) y of piece
    pl = pos_y[loc]
    rows.append(np.repeat(pl, DEGREE + 1, axis=1).ravel())
    cols.append(np.tile(pl, (1, DEGREE + 1)).ravel())
    if m > 1:
        near = DEGREE * jj[:, None] + np.arange(-3, 4)[None, :]  # (M - 1, 7)
        pn = pos_y[near]
        for r in range(3):
            rows.append(np.repeat(pos_nu[:, r:r + 1], 7, axis=1).ravel())
            cols.append(pn.ravel())
    r_ = np.concatenate(rows)
    c_ = np.concatenate(cols)
    kl = int(max(0, (r_ - c_).max(), (c_ - r_).max()))
    out = (pos_y, pos_nu, n, kl)
    for a in out[:2]:
        a.setflags(write=False)
    return out


def _continuity(tn: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per order r = 1..3: (offsets (7,) from the junction's y, coefficients (M - 1, 7))
    of the row Delta^r at the end of piece J - 1 minus (T_{J-1} / T_J)^r Delta^r at the
    start of piece J."""
    rho = tn[:-1] / tn[1:]
    out = []
    for r in _R:
        coef = np.zeros((rho.shape[0], 7))
        for q in range(r + 1):
            c = (-1) ** (r - q) * math.comb(r, q)
            coef[:, 3 + q - r] += c  # y[7J - r + q] (end of piece J - 1; q = r: the junction)
            coef[:, 3 + q] -= c * rho ** r  # y[7J + q] (start of piece J)
        out.append((np.arange(-3, 4), coef))
    return out


def _banded_kkt(tn: np.ndarray, acc_w: float, pull: np.ndarray, delta: float):
    """(ab, kl) the KKT matrix in LAPACK general band storage without the LU's extra rows
    (ab[kl + i - j, j] = K[i, j]), symmetric, the multiplier diagonal at -delta."""
    m = tn.shape[0]
    pos_y, pos_nu, n, kl = _structure(m)
    ab = np.zeros((2 * kl + 1, n))
    flat = ab.reshape(-1)
    piece = np.arange(m)
    loc = DEGREE * piece[:, None] + np.arange(DEGREE + 1)[None, :]
    pl = pos_y[loc]
    blocks = (tn[:, None, None] ** -7.0) * SNAP_GRAM[None] + acc_w * (tn[:, None, None] ** -3.0) * _ACC[None]
    rr = np.repeat(pl, DEGREE + 1, axis=1).ravel()
    cc = np.tile(pl, (1, DEGREE + 1)).ravel()
    np.add.at(flat, (kl + rr - cc) * n + cc, blocks.ravel())
    if m > 1:
        jy = pos_y[DEGREE * np.arange(1, m)]
        flat[kl * n + jy] += pull
        for r, (off, coef) in enumerate(_continuity(tn)):
            pn = pos_y[DEGREE * np.arange(1, m)[:, None] + off[None, :]]  # (M - 1, 7)
            pr = np.repeat(pos_nu[:, r:r + 1], 7, axis=1)
            flat[((kl + pr - pn) * n + pn).ravel()] = coef.ravel()  # row nu, column y
            flat[((kl + pn - pr) * n + pr).ravel()] = coef.ravel()  # row y, column nu
        flat[kl * n + pos_nu.ravel()] = -delta
    return ab, kl


@njit(cache=True)
def _sym_matvec(lb, x, out):
    """out = K x for a symmetric band matrix in lower storage lb[j, d] = K[j + d, j] (one
    row per column: the factor's inner loops run along memory)."""
    n = x.shape[0]
    kl = lb.shape[1] - 1
    for j in range(n):
        out[j] = lb[j, 0] * x[j]
    for j in range(n):
        for d in range(1, min(kl, n - 1 - j) + 1):
            v = lb[j, d]
            out[j + d] += v * x[j]
            out[j] += v * x[j + d]


@njit(cache=True)
def ldl_factor(w, kind):
    """In-place band LDL^T (no pivoting) of a symmetric quasi-definite matrix in lower
    storage (w[j, d] = K[j + d, j]): w[:, 0] becomes D, w[:, 1:] the unit lower factor.  False when a pivot has the
    wrong sign for its row (> 0 for y rows (kind 0 / 1), < 0 for multiplier rows (2))."""
    n = w.shape[0]
    kl = w.shape[1] - 1
    for j in range(n):
        dj = w[j, 0]
        if not (dj > 0.0 if kind[j] != 2 else dj < 0.0) or not math.isfinite(dj):
            return False
        top = min(kl, n - 1 - j)
        for p in range(1, top + 1):
            lp = w[j, p]
            if lp != 0.0:
                f = lp / dj
                for q in range(p, top + 1):
                    w[j + p, q - p] -= f * w[j, q]
        for p in range(1, top + 1):
            w[j, p] /= dj
    return True


@njit(cache=True)
def ldl_solve(w, b):
    """b <- (L D L^T)^-1 b for the factor of :func:`ldl_factor`."""
    n = w.shape[0]
    kl = w.shape[1] - 1
    for j in range(n):
        bj = b[j]
        for p in range(1, min(kl, n - 1 - j) + 1):
            b[j + p] -= w[j, p] * bj
    for j in range(n):
        b[j] /= w[j, 0]
    for j in range(n - 1, -1, -1):
        acc = b[j]
        for p in range(1, min(kl, n - 1 - j) + 1):
            acc -= w[j, p] * b[j + p]
        b[j] = acc


@njit(cache=True)
def _max_step(v, dv, kind, a):
    """The largest step <= a keeping v + step dv > 0 on the free y rows (kind 1)."""
    for i in range(v.shape[0]):
        if kind[i] == 1 and dv[i] < 0.0:
            r = -v[i] / dv[i]
            if r < a:
                a = r
    return a


@njit(cache=True)
def _ipm_step(k_full, k_newton, kind, lo, hi, g, delta, x, z_l, z_u, w, tol_mu, tol_d, tol_p):
    """One Mehrotra predictor-corrector step of the interior point method on the banded
    KKT system (the module doc); returns 1 converged (x unchanged), 0 stepped, -1 failed.

    k_full: the KKT matrix (lower band); k_newton: the same with the fixed rows and
    columns replaced by the identity; kind (n,): 0 fixed y, 1 free y, 2 multiplier;
    lo, hi (n,): the bounds of the free y; g (n,): the linear cost on the y rows;
    delta: the multiplier regularisation; x (n,): y and multipliers; z_l, z_u (n,): the
    bound multipliers (> 0 on the free rows); w: work of the shape of k_newton; the
    tolerances: duality measure, dual and primal residuals.  The caller checks shapes.
    """
    n = x.shape[0]
    kx = np.empty(n)
    _sym_matvec(k_full, x, kx)
    nb = 0
    mu = 0.0
    rd = 0.0
    rp = 0.0
    ymax = 0.0
    s_l = np.zeros(n)
    s_u = np.zeros(n)
    grad = np.zeros(n)
    for i in range(n):
        if kind[i] == 1:
            s_l[i] = x[i] - lo[i]
            s_u[i] = hi[i] - x[i]
            grad[i] = kx[i] + g[i]
            mu += s_l[i] * z_l[i] + s_u[i] * z_u[i]
            nb += 2
            rd = max(rd, abs(grad[i] - z_l[i] + z_u[i]))
            ymax = max(ymax, abs(x[i]))
        elif kind[i] == 2:
            grad[i] = kx[i] + delta * x[i]  # the continuity residual E y
            rp = max(rp, abs(grad[i]))
    mu /= max(nb, 1)
    if mu <= tol_mu and rd <= tol_d * (1.0 + ymax) and rp <= tol_p:
        return 1
    for j in range(n):
        for d in range(w.shape[1]):
            w[j, d] = k_newton[j, d]
    for i in range(n):
        if kind[i] == 1:
            w[i, 0] += z_l[i] / s_l[i] + z_u[i] / s_u[i]
    if not ldl_factor(w, kind):
        return -1
    dx_a = np.zeros(n)
    dzl_a = np.zeros(n)
    dzu_a = np.zeros(n)
    for i in range(n):  # predictor: complementarity target 0
        if kind[i] == 1:
            dx_a[i] = -grad[i]
        elif kind[i] == 2:
            dx_a[i] = -grad[i]
    ldl_solve(w, dx_a)
    for i in range(n):
        if kind[i] == 1:
            dzl_a[i] = (-s_l[i] * z_l[i] - z_l[i] * dx_a[i]) / s_l[i]
            dzu_a[i] = (-s_u[i] * z_u[i] + z_u[i] * dx_a[i]) / s_u[i]
        else:
            dx_a[i] = 0.0 if kind[i] == 0 else dx_a[i]
    neg = -dx_a
    a = _max_step(s_l, dx_a, kind, 1.0)
    a = _max_step(s_u, neg, kind, a)
    a = _max_step(z_l, dzl_a, kind, a)
    a = _max_step(z_u, dzu_a, kind, a)
    mu_aff = 0.0
    for i in range(n):
        if kind[i] == 1:
            mu_aff += ((s_l[i] + a * dx_a[i]) * (z_l[i] + a * dzl_a[i])
                       + (s_u[i] - a * dx_a[i]) * (z_u[i] + a * dzu_a[i]))
    mu_aff /= max(nb, 1)
    sigma = (mu_aff / mu) ** 3 if mu > 0.0 else 0.0
    dx = np.zeros(n)
    t_l = np.zeros(n)
    t_u = np.zeros(n)
    for i in range(n):  # corrector: target sigma mu with the second-order term
        if kind[i] == 1:
            t_l[i] = sigma * mu - dx_a[i] * dzl_a[i]
            t_u[i] = sigma * mu + dx_a[i] * dzu_a[i]
            dx[i] = -grad[i] + t_l[i] / s_l[i] - t_u[i] / s_u[i]
        elif kind[i] == 2:
            dx[i] = -grad[i]
    ldl_solve(w, dx)
    dzl = np.zeros(n)
    dzu = np.zeros(n)
    for i in range(n):
        if kind[i] == 1:
            dzl[i] = (t_l[i] - s_l[i] * z_l[i] - z_l[i] * dx[i]) / s_l[i]
            dzu[i] = (t_u[i] - s_u[i] * z_u[i] + z_u[i] * dx[i]) / s_u[i]
        elif kind[i] == 0:
            dx[i] = 0.0
        if not math.isfinite(dx[i]):
            return -1
    neg = -dx
    a = _max_step(s_l, dx, kind, 1.0 / 0.99)
    a = _max_step(s_u, neg, kind, a)
    a = _max_step(z_l, dzl, kind, a)
    a = _max_step(z_u, dzu, kind, a)
    a = min(1.0, 0.99 * a)
    for i in range(n):
        x[i] += a * dx[i]
        z_l[i] += a * dzl[i]
        z_u[i] += a * dzu[i]
    return 0


def solve_axis(lo: np.ndarray, hi: np.ndarray, start: np.ndarray, goal: Optional[np.ndarray],
               tn: np.ndarray, seeds: np.ndarray, pull: np.ndarray, acc_w: float,
               max_iter: int = 60, tol: float = 1e-9,
               poll: Optional[Callable[[], None]] = None) -> Optional[AxisSolution]:
    """One axis of the corridor QP of M pieces (the module doc), or None (not converged).

    Args:
        lo, hi: (M,) the bounds of every piece's control points (cells, margin applied;
            hi - lo > 0).
        start: (4,) the first four control points (fixed); goal: (4,) the last four or
            None (a free end).
        tn: (M,) normalised piece times (> 0); seeds (M - 1,) and pull (M - 1,) >= 0: the
            cost 0.5 pull_J (y_J - seed_J)^2 of every junction point.
        acc_w: the weight of the acceleration Gram (as :class:`~..problem.CorridorQp`).
        max_iter: interior point steps before giving up; tol: the relative tolerance of
            the duality measure and of the residuals.
        poll: called before every step (O(M) work each; raises to stop).
    """
    m = int(tn.shape[0])
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    if not (lo.shape == hi.shape == tn.shape == (m,) and m >= 1 and np.isfinite(tn).all()
            and (tn > 0).all() and np.isfinite(lo).all() and np.isfinite(hi).all()):
        raise ValueError("solve_axis: lo, hi, tn must be finite (M,) arrays, tn > 0")
    ny = DEGREE * m + 1
    pos_y, pos_nu, n, _ = _structure(m)
    blo = np.concatenate((np.repeat(lo, DEGREE), lo[-1:]))
    bhi = np.concatenate((np.repeat(hi, DEGREE), hi[-1:]))
    blo[DEGREE:-1:DEGREE] = np.maximum(lo[:-1], lo[1:])  # junctions: in both boxes
    bhi[DEGREE:-1:DEGREE] = np.minimum(hi[:-1], hi[1:])
    fixed = np.zeros(ny, dtype=bool)
    y = 0.5 * (blo + bhi)
    fixed[:4], y[:4] = True, start
    if goal is not None:
        fixed[-4:], y[-4:] = True, goal
    if not (bhi[~fixed] - blo[~fixed] > 1e-9).all() or not np.isfinite(y).all():
        return None
    if fixed.all():  # one piece between a fixed start and goal: nothing to solve
        return AxisSolution(y=y, iterations=0)
    scale = float(np.max(tn ** -7.0))
    delta = 1e-12 * scale
    ab, kl = _banded_kkt(tn, acc_w, pull, delta)
    k_full = np.ascontiguousarray(ab[kl:].T)  # lower storage: k_full[j, d] = K[j + d, j]
    kind = np.full(n, 2, dtype=np.int64)
    kind[pos_y] = np.where(fixed, 0, 1)
    k_newton = k_full.copy()  # fixed rows and columns -> identity (their steps are 0)
    pfix = pos_y[fixed]
    k_newton[pfix, :] = 0.0
    for d in range(1, kl + 1):
        col = pfix - d
        ok = col >= 0
        k_newton[col[ok], d] = 0.0
    k_newton[pfix, 0] = 1.0
    lo_n = np.zeros(n)
    hi_n = np.zeros(n)
    g = np.zeros(n)
    lo_n[pos_y], hi_n[pos_y] = blo, bhi
    if m > 1:
        g[pos_y[DEGREE * np.arange(1, m)]] = -pull * seeds
    x = np.zeros(n)
    x[pos_y] = y
    z_l = np.where(kind == 1, _Z0 * scale, 0.0)
    z_u = z_l.copy()
    w = np.empty_like(k_newton)
    for it in range(1, max_iter + 1):
        if poll is not None:
            poll()
        code = _ipm_step(k_full, k_newton, kind, lo_n, hi_n, g, delta, x, z_l, z_u, w,
                         tol * scale, 1e3 * tol * scale, 1e-10)
        if code == 1:
            return AxisSolution(y=x[pos_y].copy(), iterations=it)
        if code < 0:
            return None
    return None


def pieces_from_axes(yx: np.ndarray, yy: np.ndarray, m: int) -> np.ndarray:
    """(M, 8, 2) Bezier control points from the shared points of both axes (7 M + 1,)."""
    idx = DEGREE * np.arange(m)[:, None] + np.arange(DEGREE + 1)[None, :]
    return np.stack((yx[idx], yy[idx]), axis=2)


def solve_corridor(lo: np.ndarray, hi: np.ndarray, start: np.ndarray, goal: np.ndarray,
                   tn: np.ndarray, seeds: np.ndarray, seed_weights: np.ndarray,
                   junction_weight: float, acceleration_weight: float,
                   poll: Optional[Callable[[], None]] = None) -> Optional[tuple[np.ndarray, int]]:
    """The whole corridor QP without limit polygons, both axes (the module doc).

    Args: as :class:`~..problem.CorridorQp` (lo, hi (M, 2) cells; start, goal (2,) at
    rest; tn (M,); seeds (M - 1, 2); seed_weights (M - 1,); the two weights), and
    ``poll`` called before every interior point step.

    Returns (control points (M, 8, 2) cells, interior point steps of both axes), or None
    when an axis did not converge (the caller solves it another way).
    """
    m = int(tn.shape[0])
    pull = (float(junction_weight) * float(np.mean(tn ** -7.0)) * np.asarray(seed_weights, float)
            if m > 1 else np.zeros(0))
    ys, steps = [], 0
    for axis in (0, 1):
        sol = solve_axis(lo[:, axis], hi[:, axis], np.full(4, float(start[axis])),
                         np.full(4, float(goal[axis])), tn, seeds[:, axis], pull,
                         float(acceleration_weight), poll=poll)
        if sol is None:
            return None
        ys.append(sol.y)
        steps += sol.iterations
    return pieces_from_axes(ys[0], ys[1], m), steps


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels on a three-piece corridor, so that
    the first long plan does not pay for it (called by :func:`~biastar_ms_ros.planning.warmup.warm_up`)."""
    lo = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    hi = np.array([[3.0, 1.0], [3.0, 3.0], [5.0, 3.0]])
    out = solve_corridor(lo, hi, np.array([0.5, 0.5]), np.array([4.5, 2.5]), np.ones(3),
                         np.array([[2.5, 0.5], [2.5, 2.5]]), np.ones(2), 1e-3, 0.0)
    if out is None:
        raise RuntimeError("the corridor solver's warm-up problem was not solved")
