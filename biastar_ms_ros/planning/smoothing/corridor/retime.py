"""Retiming of the corridor curve: its time-optimal traversal as C3 degree-7 pieces.

The corridor QP fixes the SHAPE; its piece times only steer it.  Here the same curve is
traversed as fast as the limits allow and refitted as a piecewise polynomial in time:

1. Stations: every piece of the curve sampled at ``samples`` equal steps of its
   parameter (the two end pieces, where the curve leaves / reaches rest, also at
   (j / samples)^4 from that end); arc length between stations (5-node Gauss-Legendre),
   curvature at each.
2. Speed (:func:`topp_speeds`, compiled): the classic forward / backward pass of
   time-optimal path parametrisation (TOPP) on the stations: speed <= v_max, centripetal
   kappa v^2 <= a_max, tangential acceleration within the rest of the budget
   sqrt(a_max^2 - (kappa v^2)^2); at rest at both ends.
3. The time law s(t) (exact between stations: constant tangential acceleration) on a
   uniform grid, smoothed by a cubic B-spline kernel of width ``ramp_s``: its
   bang-bang accelerations become continuous and the ends start and stop with zero
   acceleration and jerk; S(t) the quintic B-spline (C4) whose coefficients are the
   smoothed grid samples.
4. Pieces: degree-7 Hermite interpolation of x(t) = C(u(S(t))) (arc length inverted by
   Newton steps on a Gauss-Legendre s(u)): p, v, a, j at both ends by the exact chain
   rule, so the position lies on the curve and adjacent pieces share the boundary state
   of one smooth function (C3; short pieces stay as smooth as long ones); each curve
   piece is cut into 2, 4, ... 2^k retimed pieces until the Bezier control points of
   every retimed piece lie inside the box of its curve piece (the convex hull property
   then keeps it collision free, as for the QP's own pieces) and its sampled peaks are within ``fit_tol`` of the limits;
   each round refits only the curve pieces whose level changed (the other boundary times
   are the same numbers, k / n = 2k / 2n, so their states and fits are kept).

Steps 1, 3 and 4 are compiled with numba: the stations, the grid law and its convolution,
and the subdivision rounds in one call (the B-spline sums, the arc length inversion, the
chain rule, the fits, the levels).  ``compiled=False`` runs the same steps in numpy (the
reference the tests compare with, bit for bit).

Units: cells (x = column, y = row, as the QP) and seconds; the caller scales the result to
the exact limits (one global factor, about 1 here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from numba import njit

from ..bernstein import N_COEF, POWER_TO_BEZIER, derivative_basis


@njit(cache=True)
def topp_speeds(ds, kappa, vmax, amax):
    """Fastest speeds at the stations of a sampled curve (the module's step 2).

    ds (N-1,) distances between stations, kappa (N,) curvature; vmax, amax the limits
    (consistent units).  Returns (N,) speeds, 0 at both ends.
    The caller checks the shapes.
    """
    n = kappa.shape[0]
    v = np.empty(n)
    for i in range(n):
        k = abs(kappa[i])
        c = vmax
        if k * vmax * vmax > amax:
            c = math.sqrt(amax / k)
        v[i] = c
    v[0] = 0.0
    v[n - 1] = 0.0
    for i in range(n - 1):  # forward: reachable from the start
        lat = abs(kappa[i]) * v[i] * v[i]
        at = math.sqrt(max(amax * amax - lat * lat, 0.0))
        w = math.sqrt(v[i] * v[i] + 2.0 * at * ds[i])
        if w < v[i + 1]:
            v[i + 1] = w
    for i in range(n - 1, 0, -1):  # backward: can still stop at the goal
        lat = abs(kappa[i]) * v[i] * v[i]
        at = math.sqrt(max(amax * amax - lat * lat, 0.0))
        w = math.sqrt(v[i] * v[i] + 2.0 * at * ds[i - 1])
        if w < v[i - 1]:
            v[i - 1] = w
    return v


@dataclass
class Retimed:
    """The retimed trajectory: Bezier control points (N, 8, 2) cells, durations (N,) s,
    the curve piece (box) of every retimed piece (N,), the TOPP duration (s)."""

    ctrl: np.ndarray
    durations: np.ndarray
    piece: np.ndarray
    topp_duration_s: float


def _hermite_matrix() -> np.ndarray:
    """(8, 8) M with power coefficients c = M @ (p0, v0, a0, j0, p1, v1, a1, j1) of a
    degree-7 piece on tau in [0, 1] (derivatives with respect to tau)."""
    rows = []
    for end in (0.0, 1.0):
        for r in range(4):
            row = np.zeros(N_COEF)
            for j in range(r, N_COEF):
                f = math.factorial(j) / math.factorial(j - r)
                row[j] = f * (end ** (j - r) if j - r > 0 else 1.0)
            rows.append(row)
    a = np.array(rows)  # (p0, v0, a0, j0, p1, ...) = a @ c
    return np.linalg.inv(a)


_HERMITE = _hermite_matrix()


#: (9, 8) first / second tau-derivative bases at 9 equal steps (the fit's sampled peaks)
_VEL_GRID = np.ascontiguousarray(derivative_basis(9, 1))
_ACC_GRID = np.ascontiguousarray(derivative_basis(9, 2))


#: Below this squared norm (or with a NaN / inf) the sampled peak takes every sample's hypot.
_PEAK_TINY = 1e-290


@njit(cache=True)
def _peak_norm(pk, col, m2, every):
    """max over the rows g of pk (G, 6) of hypot(pk[g, col], pk[g, col + 1]), the same
    number as over all rows: hypot only where the squared norm (held in the G rows of
    pk[:, 4 + col // 2]) is within 1e-9 of the largest m2 (every row when ``every``: a
    NaN or inf seen, or m2 below :data:`_PEAK_TINY`, where the squares lose precision).
    Each other row's norm is below the largest by more than hypot's rounding."""
    thr = m2 * (1.0 - 1e-9)
    out = 0.0
    for g in range(pk.shape[0]):
        if every or pk[g, 4 + col // 2] >= thr:
            out = max(out, math.hypot(pk[g, col], pk[g, col + 1]))
    return out


@njit(cache=True)
def _fit_one(der, h, i, piece, lo_t, hi_t, herm, p2b, vel_grid, acc_grid, vlim, alim,
             bez, inside, over, e, coef, pk):
    """One fit of :func:`_fit_kernel` (retimed piece i; e, coef (8, 2) and pk (G, 6)
    scratch)."""
    hq = h[i]
    pw = 1.0
    for r in range(4):  # scale d/dt -> d/dtau
        for d in range(2):
            e[r, d] = der[i, r, d] * pw
            e[4 + r, d] = der[i + 1, r, d] * pw
        pw *= hq
    for a in range(8):
        for d in range(2):
            acc = 0.0
            for b in range(8):
                acc += herm[a, b] * e[b, d]
            coef[a, d] = acc
    pc = piece[i]
    ok = True
    for a in range(8):
        for d in range(2):
            acc = 0.0
            for b in range(8):
                acc += p2b[a, b] * coef[b, d]
            bez[i, a, d] = acc
            if not (acc >= lo_t[pc, d] and acc <= hi_t[pc, d]):
                ok = False
    inside[i] = ok
    mv = 0.0
    ma = 0.0
    odd = False  # a NaN or inf among the samples
    for g in range(vel_grid.shape[0]):
        vx = 0.0
        vy = 0.0
        ax = 0.0
        ay = 0.0
        for b in range(8):
            vx += vel_grid[g, b] * coef[b, 0]
            vy += vel_grid[g, b] * coef[b, 1]
            ax += acc_grid[g, b] * coef[b, 0]
            ay += acc_grid[g, b] * coef[b, 1]
        sv = vx * vx + vy * vy
        sa = ax * ax + ay * ay
        pk[g, 0] = vx
        pk[g, 1] = vy
        pk[g, 2] = ax
        pk[g, 3] = ay
        pk[g, 4] = sv
        pk[g, 5] = sa
        if not (abs(sv) < math.inf and abs(sa) < math.inf):
            odd = True
        mv = max(mv, sv)
        ma = max(ma, sa)
    vm = _peak_norm(pk, 0, mv, odd or not mv >= _PEAK_TINY)  # the sampled peaks, as the
    am = _peak_norm(pk, 2, ma, odd or not ma >= _PEAK_TINY)  # max of every sample's hypot
    over[i] = vm / hq > vlim or am / (hq * hq) > alim


@njit(cache=True)
def _fit_kernel(der, h, q, piece, lo_t, hi_t, herm, p2b, vel_grid, acc_grid, vlim, alim,
                bez, inside, over):
    """The fits of step 4 for the retimed pieces q (int64): piece i from the boundary states
    der[i], der[i + 1] (p, v, a, j per second) and its duration h[i] by the Hermite matrix
    herm (8, 8); bez[i] its Bezier control points (p2b the power-to-Bezier matrix),
    inside[i] whether they lie in [lo_t, hi_t] of its curve piece piece[i], over[i]
    whether its sampled speed (vel_grid (G, 8)) exceeds vlim or its sampled acceleration
    (acc_grid) alim.  The caller checks the shapes."""
    e = np.empty((8, 2))
    coef = np.empty((8, 2))
    pk = np.empty((vel_grid.shape[0], 6))
    for qi in range(q.shape[0]):
        _fit_one(der, h, q[qi], piece, lo_t, hi_t, herm, p2b, vel_grid, acc_grid, vlim, alim,
                 bez, inside, over, e, coef, pk)


_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)

def bspline5(x: np.ndarray, r: int) -> np.ndarray:
    """The r-th derivative (r <= 4) of the centred cardinal quintic B-spline (support
    [-3, 3], C4, integral 1) at x."""
    out = np.zeros_like(x)
    for k in range(7):
        out += (-1.0) ** k * math.comb(6, k) * np.maximum(x + 3.0 - k, 0.0) ** (5 - r)
    return out / math.factorial(5 - r)


def time_law(ss: np.ndarray, dt: float, tc: np.ndarray) -> np.ndarray:
    """(C, 4) S, S', S'', S''' at the times tc (s) of the C4 time law
    S(t) = sum_k ss_k B5(t / dt - k): the quintic B-spline whose coefficients are the
    smoothed grid samples ss (G,) of spacing dt, extended as constants beyond both ends.
    One function for every piece boundary, so the end derivatives of adjacent retimed
    pieces come from the same smooth law however short the pieces are."""
    g = ss.shape[0]
    base = np.floor(tc / dt).astype(np.int64)
    out = np.zeros((tc.shape[0], 4))
    for off in range(-3, 4):
        k = base + off
        x = tc / dt - k
        coef = ss[np.clip(k, 0, g - 1)]
        for r in range(4):
            out[:, r] += coef * bspline5(x, r) / dt ** r
    return out


@njit(cache=True)
def _law_at(ss, dt, tcv):
    """The time law and its first three derivatives of :func:`_time_law_kernel` at one
    time tcv (s)."""
    g = ss.shape[0]
    binom = (1.0, -6.0, 15.0, -20.0, 15.0, -6.0, 1.0)  # (-1)^q C(6, q)
    sc1 = 1.0 / (24.0 * dt)  # 1 / ((5 - r)! dt^r)
    sc2 = 1.0 / (6.0 * dt * dt)
    sc3 = 1.0 / (2.0 * dt * dt * dt)
    base = math.floor(tcv / dt)
    o0 = 0.0
    o1 = 0.0
    o2 = 0.0
    o3 = 0.0
    for off in range(-3, 4):
        k = base + off
        x = tcv / dt - k
        coef = ss[min(max(int(k), 0), g - 1)]
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        a3 = 0.0
        for q in range(7):
            y = x + 3.0 - q
            if y > 0.0:
                y2 = y * y
                y3 = y2 * y
                bq = binom[q]
                a0 += bq * (y3 * y2)
                a1 += bq * (y2 * y2)
                a2 += bq * y3
                a3 += bq * y2
        o0 += coef * a0
        o1 += coef * a1
        o2 += coef * a2
        o3 += coef * a3
    # 0.0 + ...: what adding to a zeroed output gives (signed zeros too)
    return 0.0 + o0 / 120.0, 0.0 + o1 * sc1, 0.0 + o2 * sc2, 0.0 + o3 * sc3


@njit(cache=True)
def _time_law_kernel(ss, dt, tc, out):
    """Compiled :func:`time_law` (the same terms; the powers y^(5 - r) by products, and
    the seven offsets summed per derivative before the 1 / ((5 - r)! dt^r) factor): out
    (C, 4) gets S, S', S'', S''' at the times tc added.  The caller checks the shapes (out
    zeroed, ss non-empty)."""
    for c in range(tc.shape[0]):
        l0, l1, l2, l3 = _law_at(ss, dt, tc[c])
        out[c, 0] += l0
        out[c, 1] += l1
        out[c, 2] += l2
        out[c, 3] += l3


def composed_derivatives(c: np.ndarray, u_st: np.ndarray, s_st: np.ndarray, ss: np.ndarray,
                          dt: float, tc: np.ndarray) -> np.ndarray:
    """(C, 4, 2): position, velocity, acceleration, jerk of x(t) = C(u(S(t))) at the
    non-decreasing times tc (s): S the time law (:func:`time_law`, arc length in cells),
    u(s) the curve parameter at arc length s (stations u_st, s_st), C the curve (power
    basis c (M, 8, 2)).  Exact chain rule: the position lies on the curve and the
    derivatives are those of one C4 function of time."""
    m = c.shape[0]
    law = np.zeros((tc.shape[0], 4))
    if tc.shape[0]:
        _time_law_kernel(np.ascontiguousarray(ss, dtype=np.float64), float(dt),
                         np.ascontiguousarray(tc, dtype=np.float64), law)
    total = float(s_st[-1])
    target = np.maximum.accumulate(np.clip(law[:, 0], 0.0, total))
    u = _invert_arc_length(c, u_st, s_st, target)
    out = np.empty((tc.shape[0], 4, 2))
    _chain_kernel(np.ascontiguousarray(c, dtype=np.float64), u, law, out)
    return out


@njit(cache=True)
def _chain_one(c, ug, l1, l2, l3, out, g, d):
    """out[g] (4, 2) of :func:`_chain_kernel` from the curve parameter ug and the time
    law's first three derivatives l1, l2, l3; d (4, 2) scratch."""
    m = c.shape[0]
    pc = min(max(int(math.floor(ug)), 0), m - 1)
    tau = ug - pc
    for r in range(4):
        d[r, 0] = 0.0
        d[r, 1] = 0.0
        for j in range(r, 8):
            fac = 1.0
            for q in range(j - r + 1, j + 1):
                fac *= q
            tp = tau ** (j - r)
            d[r, 0] += fac * tp * c[pc, j, 0]
            d[r, 1] += fac * tp * c[pc, j, 1]
    sig = max(math.hypot(d[1, 0], d[1, 1]), 1e-12)
    c1c2 = d[1, 0] * d[2, 0] + d[1, 1] * d[2, 1]
    sig_u = c1c2 / sig
    sig_uu = (((d[2, 0] * d[2, 0] + d[2, 1] * d[2, 1]) + (d[1, 0] * d[3, 0] + d[1, 1] * d[3, 1]))
              / sig - c1c2 ** 2 / sig ** 3)
    u1 = l1 / sig  # S(t) = phi(u(t)) with phi' = sigma, differentiated three times
    u2 = (l2 - sig_u * u1 ** 2) / sig
    u3 = (l3 - sig_uu * u1 ** 3 - 3.0 * sig_u * u1 * u2) / sig
    for k in range(2):
        out[g, 0, k] = d[0, k]
        out[g, 1, k] = d[1, k] * u1
        out[g, 2, k] = d[2, k] * (u1 ** 2) + d[1, k] * u2
        out[g, 3, k] = d[3, k] * (u1 ** 3) + 3.0 * d[2, k] * (u1 * u2) + d[1, k] * u3


@njit(cache=True)
def _chain_kernel(c, u, law, out):
    """Compiled chain rule of :func:`composed_derivatives`: out[g] (4, 2) the position and
    its first three time derivatives of x(t) = C(u(S(t))) from the curve parameter u[g]
    (piece index + tau) and the time law's S and its derivatives law[g] (4,) (c (M, 8, 2)
    power basis; the caller checks the shapes)."""
    d = np.zeros((4, 2))  # C and its parameter derivatives
    for g in range(u.shape[0]):
        _chain_one(c, u[g], law[g, 1], law[g, 2], law[g, 3], out, g, d)


@njit(cache=True)
def _station_kernel(c, owner, tau, gl_x, gl_w, speed, cross, dsl):
    """Compiled body of :func:`stations`: at every station g (piece owner[g], parameter
    tau[g]) the parameter speed |C'| and the cross product C' x C''; dsl[g] the arc length
    to station g + 1 when it is on the same piece (5-node Gauss-Legendre), else 0.
    c (M, 8, 2) power basis; the caller checks the shapes and owner < M."""
    n = tau.shape[0]
    deg = c.shape[1] - 1
    for g in range(n):
        p = owner[g]
        t = tau[g]
        d1x = 0.0
        d1y = 0.0
        d2x = 0.0
        d2y = 0.0
        for k in range(deg, 0, -1):
            d1x = d1x * t + k * c[p, k, 0]
            d1y = d1y * t + k * c[p, k, 1]
        for k in range(deg, 1, -1):
            d2x = d2x * t + k * (k - 1) * c[p, k, 0]
            d2y = d2y * t + k * (k - 1) * c[p, k, 1]
        speed[g] = math.sqrt(d1x * d1x + d1y * d1y)
        cross[g] = d1x * d2y - d1y * d2x
        dsl[g] = 0.0
        if g + 1 < n and owner[g + 1] == p:
            t0 = t
            half = 0.5 * (tau[g + 1] - t0)
            acc = 0.0
            for q in range(gl_x.shape[0]):
                x = t0 + half * (gl_x[q] + 1.0)
                dx = 0.0
                dy = 0.0
                for k in range(deg, 0, -1):
                    dx = dx * x + k * c[p, k, 0]
                    dy = dy * x + k * c[p, k, 1]
                acc += gl_w[q] * math.sqrt(dx * dx + dy * dy)
            dsl[g] = half * acc


@njit(cache=True)
def _nan_max(a, b):
    """``np.maximum(a, b)`` of two floats (NaN if either is)."""
    if a != a or b != b:
        return a + b
    return a if a >= b else b


@njit(cache=True, error_model="numpy")
def _stations_kernel(c, first, inner, last, gl_x, gl_w):
    """Compiled :func:`stations` (its numpy steps' numbers): the stations of the first
    piece at the parameters ``first``, of each inner piece at ``inner``, of the last at
    ``last`` (one piece: ``first``), their parameter speeds, cross products and arc
    length steps (:func:`_station_kernel`'s loops), the curvature (0 where the parameter
    speed is below 1e-3 of its piece's largest), the piece ends merged.  Returns
    (u, s, ds, kappa, junction) as :func:`stations`.  The caller checks the shapes."""
    m = c.shape[0]
    counts = np.empty(m, dtype=np.int64)
    for p in range(m):
        counts[p] = inner.shape[0]
    counts[0] = first.shape[0]
    if m > 1:
        counts[m - 1] = last.shape[0]
    n = 0
    for p in range(m):
        n += counts[p]
    tau = np.empty(n)
    owner = np.empty(n, dtype=np.int64)
    g = 0
    for p in range(m):
        src = first if p == 0 else (last if p == m - 1 else inner)
        for k in range(src.shape[0]):
            tau[g] = src[k]
            owner[g] = p
            g += 1
    speed = np.empty(n)
    cross = np.empty(n)
    dsl = np.empty(n)
    _station_kernel(c, owner, tau, gl_x, gl_w, speed, cross, dsl)
    kappa = np.empty(n)
    g = 0
    for p in range(m):
        ref = speed[g]
        for k in range(1, counts[p]):
            ref = _nan_max(ref, speed[g + k])
        for k in range(counts[p]):
            sp = speed[g + k]
            if sp > 1e-3 * ref:
                kappa[g + k] = abs(cross[g + k]) / math.pow(max(sp, 1e-300), 3.0)
            else:
                kappa[g + k] = 0.0
        g += counts[p]
    kn = n - (m - 1)  # tau = 1 of pieces 0..M-2 dropped (the next piece's tau = 0)
    u = np.empty(kn)
    s = np.empty(kn)
    kap = np.empty(kn)
    ds = np.zeros(kn - 1)
    junction = np.empty(m + 1, dtype=np.int64)
    g = 0
    r = 0
    s_run = 0.0
    for p in range(m):
        junction[p] = r
        for k in range(counts[p]):
            if k == counts[p] - 1 and p < m - 1:  # dropped: its step (0) is added below
                if g < n - 1:
                    ds[r - 1] += dsl[g]
                s_run += dsl[g]
                g += 1
                continue
            u[r] = owner[g] + tau[g]
            s[r] = s_run
            if k == 0 and p > 0:  # the merged end: the larger curvature of the two
                kap[r] = _nan_max(kappa[g], kappa[g - 1])
            else:
                kap[r] = kappa[g]
            if g < n - 1:
                ds[r] += dsl[g]
                s_run += dsl[g]
            r += 1
            g += 1
    junction[m] = kn - 1
    return u, s, ds, kap, junction


def stations(c: np.ndarray, samples: int, compiled: bool = True) -> tuple[np.ndarray, ...]:
    """Stations along a curve of M power-basis pieces c (M, 8, 2): (u (N,) the parameter
    piece index + tau, s (N,) arc length (Gauss-Legendre per step), ds (N - 1,) the steps
    (exact even where s rounds them away), kappa (N,) curvature,
    junction (M + 1,) the station index of every piece boundary).  ``samples`` equal
    steps of tau per piece; the end pieces (where the curve leaves / reaches rest and s
    grows like tau^4) also get nodes at (j / samples)^4 from their rest end.
    ``compiled``: the steps after the parameters in one kernel (:func:`_stations_kernel`);
    False: in numpy (the reference the tests compare with, bit for bit)."""
    m = c.shape[0]
    uni = np.linspace(0.0, 1.0, samples + 1)
    fine = np.unique(np.concatenate((uni, uni ** 4)))
    if compiled:
        ends = (np.unique(np.concatenate((fine, 1.0 - fine))),) * 2 if m == 1 else \
            (fine, np.unique(1.0 - fine))
        return _stations_kernel(np.ascontiguousarray(c, dtype=np.float64), ends[0], uni,
                                ends[1], _GL_X, _GL_W)
    if m == 1:
        taus = [np.unique(np.concatenate((fine, 1.0 - fine)))]
    else:  # the first, the M - 2 inner pieces (all the same steps), the last
        taus = [fine, np.tile(uni, m - 2), np.unique(1.0 - fine)]
    counts = np.full(m, uni.shape[0])
    counts[0], counts[-1] = taus[0].shape[0], taus[-1].shape[0]
    tau = np.ascontiguousarray(np.concatenate(taus))
    owner = np.repeat(np.arange(m), counts)
    speed = np.empty(tau.shape[0])
    cross = np.empty(tau.shape[0])
    dsl = np.empty(tau.shape[0])
    _station_kernel(np.ascontiguousarray(c, dtype=np.float64), owner, tau, _GL_X, _GL_W,
                    speed, cross, dsl)
    # near the rest ends the parametrisation degenerates (speed ~ tau^3): no curvature
    # limit where the parameter speed is below 1e-3 of its piece's largest (the speed of
    # the traversal is ~0 there anyway)
    ref = np.maximum.reduceat(speed, np.concatenate(([0], np.cumsum(counts)[:-1])))
    ok = speed > 1e-3 * ref[owner]
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = np.where(ok, np.abs(cross) / np.maximum(speed, 1e-300) ** 3, 0.0)
    # arc length inside each piece, then the piece ends merged (tau = 1 of piece i is
    # tau = 0 of piece i + 1)
    dsl = dsl[:-1]  # station g -> g + 1 (0 across a piece boundary)
    s_all = np.concatenate(([0.0], np.cumsum(dsl)))
    last = np.cumsum(counts) - 1  # index of every piece's tau = 1
    keep = np.ones(tau.shape[0], dtype=bool)
    keep[last[:-1]] = False  # drop tau = 1 of pieces 0..M-2 (the next piece's tau = 0)
    kap = kappa.copy()
    kap[last[:-1] + 1] = np.maximum(kappa[last[:-1] + 1], kappa[last[:-1]])
    u = (owner + tau)[keep]
    junction = np.concatenate((np.cumsum(np.concatenate(([0], counts[:-1] - 1))), [keep.sum() - 1]))
    rank = np.cumsum(keep) - 1
    ds = np.bincount(rank[:-1], weights=dsl, minlength=int(keep.sum()) - 1)[:int(keep.sum()) - 1]
    return u, s_all[keep], ds, kap[keep], junction


@njit(cache=True)
def _invert_one(c, u_st, s_st, tg, j, gl_x, gl_w, newton):
    """The curve parameter at arc length tg of :func:`_invert_kernel`, and the station j
    it starts from (targets non-decreasing: the search resumes at the previous j)."""
    n_st = s_st.shape[0]
    m = c.shape[0]
    while j < n_st - 2 and s_st[j + 1] <= tg:
        j += 1
    u0 = u_st[j]
    piece = min(int(math.floor(u0 + 1e-12)), m - 1)
    tau0 = u0 - piece
    tau1 = min(u_st[j + 1] - piece, 1.0)
    span = s_st[j + 1] - s_st[j]
    frac = (tg - s_st[j]) / span if span > 0.0 else 0.0
    tau = tau0 + min(max(frac, 0.0), 1.0) * (tau1 - tau0)
    for _ in range(newton):
        integral = 0.0
        half = 0.5 * (tau - tau0)
        for q in range(gl_x.shape[0]):
            x = tau0 + half * (gl_x[q] + 1.0)
            dx = 0.0
            dy = 0.0
            for k in range(c.shape[1] - 1, 0, -1):
                dx = dx * x + k * c[piece, k, 0]
                dy = dy * x + k * c[piece, k, 1]
            integral += gl_w[q] * math.sqrt(dx * dx + dy * dy)
        integral *= half
        dx = 0.0
        dy = 0.0
        for k in range(c.shape[1] - 1, 0, -1):
            dx = dx * tau + k * c[piece, k, 0]
            dy = dy * tau + k * c[piece, k, 1]
        speed = max(math.sqrt(dx * dx + dy * dy), 1e-12)
        err = s_st[j] + integral - tg
        tau = min(max(tau - err / speed, tau0), tau1)
    return piece + tau, j


@njit(cache=True)
def _invert_kernel(c, u_st, s_st, target, gl_x, gl_w, newton, out):
    """Compiled body of :func:`_invert_arc_length` (the caller checks the shapes)."""
    j = 0
    for g in range(target.shape[0]):  # targets are non-decreasing
        out[g], j = _invert_one(c, u_st, s_st, target[g], j, gl_x, gl_w, newton)


def _invert_arc_length(c: np.ndarray, u_st: np.ndarray, s_st: np.ndarray,
                       target: np.ndarray, newton: int = 4) -> np.ndarray:
    """Curve parameters u (piece index + tau) at the non-decreasing arc lengths
    ``target``: linear interpolation between the stations (u_st, s_st), then Newton steps
    on s(u) = s_station + the Gauss-Legendre integral of |C'| from the station (smooth in
    the target, unlike the interpolation, whose kinks would show as acceleration
    spikes).  c (M, 8, 2) power-basis pieces."""
    out = np.empty(target.shape[0])
    _invert_kernel(np.ascontiguousarray(c, dtype=np.float64), np.ascontiguousarray(u_st),
                   np.ascontiguousarray(s_st), np.ascontiguousarray(target, dtype=np.float64),
                   _GL_X, _GL_W, int(newton), out)
    return out


@njit(cache=True)
def _linspace_at(i, num, stop, step):
    """Element i of ``np.linspace(0.0, stop, num)`` (num >= 2), the same number: numpy's
    i * (stop / (num - 1)) + 0.0 with the end set to ``stop`` (step = stop / (num - 1);
    a step that underflows to 0 divides first, as numpy does)."""
    if i == num - 1:
        return stop
    if step == 0.0:
        return (i / (num - 1)) * stop + 0.0
    return i * step + 0.0


@njit(cache=True)
def _smoothed_law(t, s, v, ds, tg, n_uniform, stop, kern, total, out):
    """Compiled step 3 of the module doc: the time law s(t) at the grid times tg (exact
    between stations: constant tangential acceleration; stations at times t, arc lengths
    s, speeds v, steps ds), padded with len(kern) - 1 samples at rest on both ends,
    convolved with the (symmetric) kernel (valid part; eight outputs at a time, each summed
    in the kernel order), clipped to [0, total] and made non-decreasing.  tg empty: the
    grid is ``np.linspace(0.0, stop, n_uniform)`` (n_uniform >= 2; its numbers computed
    here, :func:`_linspace_at`).  out: (G + len(kern) - 1,) for G grid times.  The caller
    checks the shapes."""
    uniform = tg.shape[0] == 0
    n = n_uniform if uniform else tg.shape[0]
    step = stop / (n - 1) if uniform else 0.0
    nk = kern.shape[0]
    pad = nk - 1
    sg = np.empty(n + 2 * pad)
    for i in range(pad):
        sg[i] = 0.0
        sg[pad + n + i] = total
    j = 0
    last = ds.shape[0] - 1
    seg = -1
    acc = 0.0
    for i in range(n):
        x = _linspace_at(i, n, stop, step) if uniform else tg[i]
        while j < t.shape[0] - 1 and t[j + 1] <= x:  # searchsorted(t, x, 'right') - 1
            j += 1
        if min(j, last) != seg:  # the tangential acceleration of the station step
            seg = min(j, last)
            acc = (v[seg + 1] ** 2 - v[seg] ** 2) / (2.0 * max(ds[seg], 1e-300))
        d = x - t[seg]
        sg[pad + i] = min(s[seg] + v[seg] * d + 0.5 * acc * d * d, s[seg + 1])
    rk = kern[::-1].copy()
    m = out.shape[0]
    i = 0
    while i + 8 <= m:  # eight independent sums, each in the same order as one alone
        c0 = 0.0
        c1 = 0.0
        c2 = 0.0
        c3 = 0.0
        c4 = 0.0
        c5 = 0.0
        c6 = 0.0
        c7 = 0.0
        for q in range(nk):
            kq = rk[q]
            c0 += sg[i + q] * kq
            c1 += sg[i + 1 + q] * kq
            c2 += sg[i + 2 + q] * kq
            c3 += sg[i + 3 + q] * kq
            c4 += sg[i + 4 + q] * kq
            c5 += sg[i + 5 + q] * kq
            c6 += sg[i + 6 + q] * kq
            c7 += sg[i + 7 + q] * kq
        out[i] = c0
        out[i + 1] = c1
        out[i + 2] = c2
        out[i + 3] = c3
        out[i + 4] = c4
        out[i + 5] = c5
        out[i + 6] = c6
        out[i + 7] = c7
        i += 8
    while i < m:
        c0 = 0.0
        for q in range(nk):
            c0 += sg[i + q] * rk[q]
        out[i] = c0
        i += 1
    run = 0.0
    for i in range(m):
        acc = min(max(out[i], 0.0), total)
        if i == 0 or acc > run:
            run = acc
        out[i] = run


def _cubic_bspline(x: np.ndarray) -> np.ndarray:
    """The cubic B-spline kernel on [-2, 2] (C2, integral 1)."""
    a = np.abs(x)
    return np.where(a < 1.0, 2.0 / 3.0 - a * a + 0.5 * a ** 3,
                    np.where(a < 2.0, (2.0 - a) ** 3 / 6.0, 0.0))


@njit(cache=True)
def _junction_times(x, ss, dt, out):
    """``np.interp(x, ss, tt)`` for tt = np.arange(len(ss)) * dt (the new time of the
    samples ss), the same numbers without the (G,) tt: numpy's index search (the last j
    with ss[j] <= x), its end and exact-hit cases, slope (tt[j+1] - tt[j]) / (ss[j+1] -
    ss[j]) and its retry from the right end of the step.  ss (G >= 2,) non-decreasing;
    x (K,) not NaN.  The caller checks the shapes."""
    g = ss.shape[0]
    for i in range(x.shape[0]):
        xv = x[i]
        if xv > ss[g - 1]:
            out[i] = (g - 1) * dt
            continue
        if xv < ss[0]:
            out[i] = 0 * dt
            continue
        lo = 0
        hi = g
        while lo < hi:  # searchsorted(ss, xv, 'right')
            mid = lo + ((hi - lo) >> 1)
            if xv >= ss[mid]:
                lo = mid + 1
            else:
                hi = mid
        j = lo - 1
        fj = j * dt
        if j == g - 1 or ss[j] == xv:
            out[i] = fj
            continue
        fj1 = (j + 1) * dt
        slope = (fj1 - fj) / (ss[j + 1] - ss[j])
        r = slope * (xv - ss[j]) + fj
        if math.isnan(r):
            r = slope * (xv - ss[j + 1]) + fj1
            if math.isnan(r) and fj == fj1:
                r = fj
        out[i] = r


@njit(cache=True)
def _rounds_kernel(c, u_st, s_st, ss, dt, t_junction, t_end, x0, x1, lo_t, hi_t, herm, p2b,
                   vel_grid, acc_grid, vlim, alim, max_level, incremental, gl_x, gl_w, newton):
    """Step 4's subdivision rounds in one call (the numpy rounds of
    :func:`retime_curve` with ``compiled=False``, the same numbers): every curve piece p
    cut into 2^level[p] retimed pieces between the junction times t_junction (M + 1,),
    their boundary states by the chain rule (:func:`composed_derivatives`' arithmetic,
    each round's new boundaries in one pass: their time law, its running maximum, the arc
    length inversion, the chain rule), the ends set to x0, x1 at rest, the fits
    (:func:`_fit_one`); a curve piece whose retimed pieces leave its box, or exceed a
    limit (below ``max_level``), is cut finer; each round keeps the boundaries and fits
    of the others (``incremental``).

    Returns (status, bez (N, 8, 2), h (N,), piece (N,)): status 0 done, 1 a retimed piece
    of zero or negative duration, 2 a piece out of its box at ``max_level``.
    The caller checks the shapes."""
    m = c.shape[0]
    total = s_st[s_st.shape[0] - 1]
    level = np.ones(m, dtype=np.int64)
    changed = np.ones(m, dtype=np.bool_)
    old_start = np.zeros(m, dtype=np.int64)
    old_n = np.ones(m, dtype=np.int64)
    start = np.zeros(m, dtype=np.int64)
    bad = np.zeros(m, dtype=np.bool_)
    loose = np.zeros(m, dtype=np.bool_)
    der = np.empty((0, 4, 2))
    bez = np.empty((0, 8, 2))
    inside = np.empty(0, dtype=np.bool_)
    over = np.empty(0, dtype=np.bool_)
    e = np.empty((8, 2))
    coef = np.empty((8, 2))
    pk = np.empty((vel_grid.shape[0], 6))
    dsc = np.zeros((4, 2))
    fresh = True  # no boundary or fit known (the first round, or not incremental)
    while True:
        nb = 0
        for p in range(m):
            start[p] = nb
            nb += 1 << level[p]
        piece = np.empty(nb, dtype=np.int64)
        bounds = np.empty(nb + 1)
        for p in range(m):
            n_sub = 1 << level[p]
            a = t_junction[p]
            w = t_junction[p + 1] - a
            for loc in range(n_sub):
                piece[start[p] + loc] = p
                bounds[start[p] + loc] = a + (loc / n_sub) * w
        bounds[nb] = t_end
        h = np.empty(nb)
        for i in range(nb):
            h[i] = bounds[i + 1] - bounds[i]
            if not h[i] > 0.0:
                return 1, bez, h, piece
        nd = np.empty((nb + 1, 4, 2))
        new = np.ones(nb + 1, dtype=np.bool_)
        if not fresh:  # the boundaries known before (the same times: k / n == 2k / 2n)
            for p in range(m):
                n_sub = 1 << level[p]
                ratio = n_sub // old_n[p]
                for loc in range(n_sub):
                    if loc % ratio == 0:
                        i = start[p] + loc
                        new[i] = False
                        nd[i] = der[old_start[p] + loc // ratio]
            new[nb] = False
            nd[nb] = der[der.shape[0] - 1]
        run = 0.0
        first = True
        jst = 0
        for i in range(nb + 1):  # the new boundaries, in time order
            if not new[i]:
                continue
            l0, l1, l2, l3 = _law_at(ss, dt, bounds[i])
            tgt = min(max(l0, 0.0), total)
            if first or tgt > run:
                run = tgt
            first = False
            ug, jst = _invert_one(c, u_st, s_st, run, jst, gl_x, gl_w, newton)
            _chain_one(c, ug, l1, l2, l3, nd, i, dsc)
        for k in range(2):
            nd[0, 0, k] = x0[k]
            nd[nb, 0, k] = x1[k]
            for r in range(1, 4):
                nd[0, r, k] = 0.0
                nd[nb, r, k] = 0.0
        nbz = np.empty((nb, 8, 2))
        nin = np.empty(nb, dtype=np.bool_)
        nov = np.empty(nb, dtype=np.bool_)
        for p in range(m):
            n_sub = 1 << level[p]
            for loc in range(n_sub):
                i = start[p] + loc
                if fresh or changed[p]:
                    _fit_one(nd, h, i, piece, lo_t, hi_t, herm, p2b, vel_grid, acc_grid,
                             vlim, alim, nbz, nin, nov, e, coef, pk)
                else:
                    q = old_start[p] + loc
                    nbz[i] = bez[q]
                    nin[i] = inside[q]
                    nov[i] = over[q]
        der, bez, inside, over = nd, nbz, nin, nov
        any_bad = False
        any_loose = False
        for p in range(m):
            bad[p] = False
            loose[p] = False
        for i in range(nb):
            if not inside[i]:
                bad[piece[i]] = True
            if over[i]:
                loose[piece[i]] = True
        for p in range(m):
            if bad[p]:
                any_bad = True
                if level[p] >= max_level:
                    return 2, bez, h, piece
        for p in range(m):
            if loose[p]:
                if level[p] < max_level:
                    any_loose = True
                else:
                    loose[p] = False
        if not any_bad and not any_loose:
            for k in range(2):
                for r in range(4):
                    bez[0, r, k] = x0[k]
                    bez[nb - 1, 4 + r, k] = x1[k]
            return 0, bez, h, piece
        for p in range(m):
            old_start[p] = start[p]
            old_n[p] = 1 << level[p]
            if bad[p]:
                level[p] += 1
            if loose[p]:
                level[p] += 1
            changed[p] = (1 << level[p]) != old_n[p]
        fresh = not incremental


_NO_GRID = np.empty(0)


def retime_curve(ctrl: np.ndarray, lo: np.ndarray, hi: np.ndarray, vmax: float, amax: float,
                 ramp_s: float, samples: int = 16, max_level: int = 4,
                 tol: float = 1e-9, fit_tol: float = 0.01,
                 max_grid: int = 200_000, ramp_share: float = 0.1,
                 incremental: bool = True, compiled: bool = True) -> Optional[Retimed]:
    """The time-optimal traversal of a Bezier curve as C3 degree-7 pieces (module doc).

    Args:
        ctrl: (M, 8, 2) Bezier control points of the curve pieces (cells), C3 with zero
            derivatives at both ends (the QP's solution; its times do not matter).
        lo, hi: (M, 2) the box of every curve piece (cells): the retimed pieces' control
            points must stay inside (up to ``tol``).
        vmax, amax: limits in cells/s and cells/s^2; ramp_s: width of the smoothing kernel
            of the time law (s, > 0): the time an acceleration change takes.
        samples: stations per curve piece.
        max_level: a curve piece is cut into at most 2^max_level retimed pieces.
        max_grid: most samples of the time law (a longer trajectory gets a wider
            smoothing kernel than ``ramp_s``).
        ramp_share: the kernel is at most this fraction of the time-optimal duration (a
            short move that never reaches v_max would otherwise lose most of its time to a
            kernel scaled by v_max / a_max).
        fit_tol: a curve piece is also cut finer (up to max_level) while one of its retimed
            pieces exceeds a limit by more than this fraction (sampled peaks).
        incremental: refit at each level only the curve pieces whose level changed (their
            other boundaries and fits are kept; the same result); False refits every
            piece at every level (the reference the tests compare with).
        compiled: the grid's times, the junction times and the subdivision rounds in
            compiled kernels (:func:`_rounds_kernel`); False: the same steps in numpy
            (the reference the tests compare with, bit for bit).

    Returns :class:`Retimed`, or None when some piece cannot be kept inside its box at the
    finest level or the curve is degenerate (the caller keeps the QP's own timing).
    """
    c = np.matmul(np.linalg.inv(POWER_TO_BEZIER), ctrl)  # (M, 8, 2) power basis in tau
    m = c.shape[0]
    u_st, s, ds, kap, junction = stations(c, int(samples), compiled)
    x = np.stack((ctrl[0, 0], ctrl[-1, -1]))
    total = float(s[-1])
    if not (total > 0.0 and np.isfinite(total)):
        return None
    v = topp_speeds(np.ascontiguousarray(ds), np.ascontiguousarray(kap), float(vmax),
                     float(amax))
    vs = v[:-1] + v[1:]
    if not (vs > 0.0).all():
        return None
    t = np.concatenate(([0.0], np.cumsum(2.0 * ds / vs)))
    # the time law s(t) smoothed by a cubic B-spline of width ``ramp_s`` (consistent
    # derivatives: the bang-bang accelerations become continuous, the ends at rest)
    ramp_s = min(float(ramp_s), float(ramp_share) * t[-1])  # short moves: a narrower one
    dt = max(ramp_s / 16.0, t[-1] / max_grid)  # long trajectories: a wider kernel
    n = max(int(math.ceil(t[-1] / dt)), 8)
    half = 8
    kern = _cubic_bspline(np.linspace(-2.0, 2.0, 2 * half + 1))
    kern /= kern.sum()
    ss = np.empty(n + 1 + 2 * half)  # the 'valid' convolution of the padded samples
    lo_t, hi_t = lo - tol, hi + tol
    vlim, alim = vmax * (1.0 + fit_tol), amax * (1.0 + fit_tol)
    if compiled:  # the grid np.linspace(0, t[-1], n + 1) and the samples' times computed inside
        dt = _linspace_at(1, n + 1, float(t[-1]), float(t[-1]) / n)
        _smoothed_law(t, s, v, np.ascontiguousarray(ds), _NO_GRID, n + 1, float(t[-1]), kern,
                      total, ss)
        t_junction = np.empty(m + 1)
        _junction_times(np.ascontiguousarray(s[junction]), ss, dt, t_junction)
        t_end = (ss.shape[0] - 1) * dt
        t_junction[0], t_junction[-1] = 0.0, t_end
        status, bez, h, piece = _rounds_kernel(
            np.ascontiguousarray(c, dtype=np.float64), np.ascontiguousarray(u_st),
            np.ascontiguousarray(s), ss, float(dt), t_junction, float(t_end),
            np.ascontiguousarray(x[0], dtype=np.float64),
            np.ascontiguousarray(x[1], dtype=np.float64),
            np.ascontiguousarray(lo_t, dtype=np.float64),
            np.ascontiguousarray(hi_t, dtype=np.float64),
            _HERMITE, POWER_TO_BEZIER, _VEL_GRID, _ACC_GRID, float(vlim), float(alim),
            int(max_level), bool(incremental), _GL_X, _GL_W, 4)
        if status != 0:
            return None
        return Retimed(ctrl=bez, durations=h, piece=piece, topp_duration_s=float(t[-1]))
    tg = np.linspace(0.0, t[-1], n + 1)
    dt = tg[1] - tg[0]
    _smoothed_law(t, s, v, np.ascontiguousarray(ds), tg, 0, 0.0, kern, total, ss)
    tt = np.arange(ss.shape[0]) * dt  # the new time of ss (starts at rest)
    t_junction = np.interp(s[junction], ss, tt)  # (M + 1,) when the curve's junctions are passed
    t_junction[0], t_junction[-1] = 0.0, tt[-1]
    level = np.ones(m, dtype=np.int64)  # pieces per curve piece = 2^level
    bez = over = inside = der = None
    changed = np.ones(m, dtype=bool)  # curve pieces whose level changed (all at first)
    old_start = old_n = None
    while True:
        n_sub = 1 << level
        piece = np.repeat(np.arange(m), n_sub)
        start = np.concatenate(([0], np.cumsum(n_sub)[:-1]))
        local = np.arange(piece.shape[0]) - start[piece]
        frac = local / n_sub[piece]
        t0 = t_junction[piece] + frac * (t_junction[piece + 1] - t_junction[piece])
        bounds = np.concatenate((t0, [tt[-1]]))
        h = np.diff(bounds)
        if not (h > 0).all():
            return None
        # only the pieces of curve pieces whose level changed are refitted: the other
        # boundaries (the same times: k / n == 2k / 2n exactly) and fits are kept
        redo = changed[piece]  # (N,) retimed pieces to fit
        if der is None:
            der = composed_derivatives(c, u_st, s, ss, dt, bounds)
            bez, inside, over = (np.empty((piece.shape[0], N_COEF, 2)),
                                 np.empty(piece.shape[0], dtype=bool),
                                 np.empty(piece.shape[0], dtype=bool))
        else:
            ratio = (n_sub // old_n)[piece]  # 1, 2 or 4 (a piece both bad and loose)
            keep_b = np.append(local % ratio == 0, True)  # boundaries known before
            old_b = np.append(old_start[piece] + local // ratio, der.shape[0] - 1)
            nd = np.empty((bounds.shape[0], 4, 2))
            nd[keep_b] = der[old_b[keep_b]]
            nd[~keep_b] = composed_derivatives(c, u_st, s, ss, dt, bounds[~keep_b])
            der = nd
            old_q = old_start[piece] + local
            nb, ni, no = (np.empty((piece.shape[0], N_COEF, 2)),
                          np.empty(piece.shape[0], dtype=bool),
                          np.empty(piece.shape[0], dtype=bool))
            nb[~redo], ni[~redo], no[~redo] = bez[old_q[~redo]], inside[old_q[~redo]], over[old_q[~redo]]
            bez, inside, over = nb, ni, no
        der[0, 0], der[-1, 0] = x[0], x[1]
        der[0, 1:] = 0.0
        der[-1, 1:] = 0.0
        q = np.nonzero(redo)[0]
        _fit_kernel(der, h, q, piece, lo_t, hi_t, _HERMITE, POWER_TO_BEZIER, _VEL_GRID,
                    _ACC_GRID, vlim, alim, bez, inside, over)
        bad = np.unique(piece[~inside])
        if (level[bad] >= max_level).any():
            return None
        loose = np.unique(piece[over])
        loose = loose[level[loose] < max_level]
        if bad.size == 0 and loose.size == 0:
            bez[0, :4] = ctrl[0, 0]
            bez[-1, 4:] = ctrl[-1, -1]
            return Retimed(ctrl=bez, durations=h, piece=piece, topp_duration_s=float(t[-1]))
        old_start, old_n = start, n_sub
        level[bad] += 1
        level[loose] += 1
        changed = (1 << level) != old_n
        if not incremental:
            changed[:], der = True, None
