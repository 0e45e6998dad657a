"""A dedicated solver of the corridor QP without limit polygons: banded, interior point.

With the limit polygon rows off (the default), the corridor QP of :mod:`.corridor_qp`
separates by axis: the cost (snap Gram + acceleration term + junction pull), the C1..C3
continuity equalities and the box bounds of the control points are all per axis.  Per
axis the variables are the control points with each junction point shared by its two
pieces (C0 by construction: 7 M + 1 of them), so simple bounds and the C1..C3 rows
remain.  Ordered by piece, with the three multipliers of each junction right after its
point, the KKT matrix is banded (half bandwidth 10) whatever the number of pieces.

The bounds are handled by a primal-dual interior point method (Mehrotra's predictor-
corrector; the iterates stay strictly inside the boxes): each step factors the banded
KKT matrix plus the barrier diagonal once (LAPACK ``gbtrf``) and solves it twice
(``gbtrs``), O(M) work.  It converges in 12-20 steps on the corridors seen so far,
so the whole corridor is one solve (no windows); a problem that does not converge in
``max_iter`` steps returns None (the caller solves it with OSQP, in windows).

Units: cells and normalised times, as :class:`~.corridor_qp.CorridorQp` (whose optimum
this is: the tests compare them).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
from scipy.linalg import lapack

from .corridor_qp import _ACC_TRIU, _GRAM
from .polynomial import DEGREE

_ACC = _ACC_TRIU + np.triu(_ACC_TRIU, 1).T
_R = (1, 2, 3)  # the continuity orders held by rows (C0: a shared variable)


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
    blocks = (tn[:, None, None] ** -7.0) * _GRAM[None] + acc_w * (tn[:, None, None] ** -3.0) * _ACC[None]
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


def _band_matvec(ab: np.ndarray, kl: int, x: np.ndarray) -> np.ndarray:
    """K @ x for the band storage of :func:`_banded_kkt` (K square, kl = ku)."""
    n = x.shape[0]
    out = np.zeros(n)
    for d in range(-kl, kl + 1):  # entry K[i, i + d] at ab[kl - d, i + d]
        if d >= 0:
            out[:n - d] += ab[kl - d, d:] * x[d:]
        else:
            out[-d:] += ab[kl - d, :n + d] * x[:n + d]
    return out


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
        acc_w: the weight of the acceleration Gram (as :class:`~.corridor_qp.CorridorQp`).
        max_iter: interior point steps before giving up; tol: the relative tolerance of
            the duality measure and of the residuals.
        poll: called before every step (O(M) work each; raises to stop).
    """
    m = int(tn.shape[0])
    ny = DEGREE * m + 1
    pos_y, pos_nu, n, _ = _structure(m)
    blo = np.concatenate((np.repeat(lo, DEGREE), lo[-1:])).astype(float)
    bhi = np.concatenate((np.repeat(hi, DEGREE), hi[-1:])).astype(float)
    blo[DEGREE:-1:DEGREE] = np.maximum(lo[:-1], lo[1:])  # junctions: in both boxes
    bhi[DEGREE:-1:DEGREE] = np.minimum(hi[:-1], hi[1:])
    fixed = np.zeros(ny, dtype=bool)
    y = 0.5 * (blo + bhi)
    fixed[:4], y[:4] = True, start
    if goal is not None:
        fixed[-4:], y[-4:] = True, goal
    if not (bhi[~fixed] - blo[~fixed] > 1e-9).all():
        return None
    if fixed.all():  # one piece between a fixed start and goal: nothing to solve
        return AxisSolution(y=y, iterations=0)
    scale = float(np.max(tn ** -7.0))
    delta = 1e-12 * scale
    ab, kl = _banded_kkt(tn, acc_w, pull, delta)
    g = np.zeros(ny)
    if m > 1:
        g[DEGREE * np.arange(1, m)] = -pull * seeds
    free = ~fixed
    pf = pos_y[free]
    pfix = pos_y[fixed]
    band_cols = np.arange(-kl, kl + 1)
    c = pfix[:, None] + band_cols[None, :]
    okc = (c >= 0) & (c < n)
    fix_r, fix_c = (kl + pfix[:, None] - c)[okc], c[okc]
    base = ab.copy()  # the Newton matrix without the barrier terms: fixed rows identity
    base[fix_r, fix_c] = 0.0
    base[kl, pfix] = 1.0
    lo_f, hi_f = blo[free], bhi[free]
    z_l = np.full(lo_f.shape[0], scale)
    z_u = np.full(lo_f.shape[0], scale)
    nu = np.zeros(m - 1 if m > 1 else 0)
    x = np.zeros(n)
    x[pos_y] = y
    nb = 2 * lo_f.shape[0]
    work = np.zeros((3 * kl + 1, n), order="F")  # LAPACK's layout: no copy per call
    for it in range(1, max_iter + 1):
        if poll is not None:
            poll()
        kx = _band_matvec(ab, kl, x)
        yf = x[pf]
        s_l, s_u = yf - lo_f, hi_f - yf
        grad = kx[pos_y] + g  # H y + E' nu + g
        r_d = grad[free] - z_l + z_u
        r_p = kx[pos_nu.ravel()] + delta * x[pos_nu.ravel()]  # E y
        mu = float((s_l @ z_l + s_u @ z_u) / nb)
        if (mu <= tol * scale and np.abs(r_d).max() <= 1e3 * tol * scale * (1.0 + np.abs(yf).max())
                and (r_p.size == 0 or np.abs(r_p).max() <= 1e-8)):
            return AxisSolution(y=x[pos_y].copy(), iterations=it)
        work[kl:] = base
        work[2 * kl, pf] += z_l / s_l + z_u / s_u
        lu, piv, info = lapack.dgbtrf(work, kl, kl, overwrite_ab=1)
        if info != 0:
            return None

        def direction(t_l, t_u):
            rhs = np.zeros(n)
            rhs[pf] = -grad[free] + t_l / s_l - t_u / s_u
            rhs[pos_nu.ravel()] = -r_p
            d, inf2 = lapack.dgbtrs(lu, kl, kl, rhs, piv)
            dy = d[pf]
            return d, dy, (t_l - s_l * z_l - z_l * dy) / s_l, (t_u - s_u * z_u + z_u * dy) / s_u

        def step(dy, dzl, dzu):
            a = 1.0
            for v, dv in ((s_l, dy), (s_u, -dy), (z_l, dzl), (z_u, dzu)):
                neg = dv < 0
                if neg.any():
                    a = min(a, float((-v[neg] / dv[neg]).min()))
            return a

        _, dy_a, dzl_a, dzu_a = direction(np.zeros_like(s_l), np.zeros_like(s_u))
        a_aff = step(dy_a, dzl_a, dzu_a)
        mu_aff = float(((s_l + a_aff * dy_a) @ (z_l + a_aff * dzl_a)
                        + (s_u - a_aff * dy_a) @ (z_u + a_aff * dzu_a)) / nb)
        sigma = (mu_aff / mu) ** 3 if mu > 0 else 0.0
        d, dy, dzl, dzu = direction(sigma * mu - dy_a * dzl_a, sigma * mu + dy_a * dzu_a)
        a = min(1.0, 0.99 * step(dy, dzl, dzu))
        if not np.isfinite(d).all():
            return None
        d[pfix] = 0.0
        x += a * d
        z_l += a * dzl
        z_u += a * dzu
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

    Args: as :class:`~.corridor_qp.CorridorQp` (lo, hi (M, 2) cells; start, goal (2,) at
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
