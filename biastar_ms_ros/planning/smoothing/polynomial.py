"""Degree-7 polynomial algebra and the piecewise polynomial trajectory (paper eq. 11-14).

Each segment i is a degree-7 polynomial per axis in the normalised segment time
tau = (t - t_i) / T_i in [0, 1]:

    p_i(tau) = sum_{j=0}^{7} c_ij tau^j          (coefficients c_ij in metres, map frame)
    d^r p / dt^r = T_i^{-r} d^r p / dtau^r

Here: the power-basis helpers (derivatives, Horner evaluation, the Bernstein conversion
and its convex-hull bounds, the cost matrices Q_r with c^T Q_r c = int_0^1 (d^r p /
dtau^r)^2 dtau, exact maxima of |d^r p| by a compiled Bernstein branch and bound) and
:class:`PiecewisePolynomial`, the result every polynomial smoother returns (evaluation,
sampling in time and by arc length, exact maxima, exact jerk and snap integrals).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from numba import njit

from ..trajectory import Trajectory, heading_from_velocity, sample_times
from .bernstein import N_COEF, derivative_basis, falling, falling_table, power_to_bernstein


#: Grid size of the sampled peak estimate used by the time refinement.
PEAK_GRID = 17


def norm_upper_bound_on_unit_interval(coeffs: np.ndarray) -> np.ndarray:
    """(S,) upper bound of max over tau in [0, 1] of |p_i(tau)| (Euclidean over axes).

    The curve lies in the convex hull of its Bernstein control points and the norm is
    convex, so the largest control-point norm bounds it (typically within ~10-30 %).
    ``coeffs`` (S, n, D) ascending power basis.
    """
    b = np.matmul(power_to_bernstein(coeffs.shape[1] - 1), coeffs)
    return np.sqrt((b * b).sum(axis=2).max(axis=1))


@njit(cache=True, nogil=True)
def _positions_skip_kernel(c, dur, knots, t, skip, out, seg, index):
    """The positions of the samples at times ``t`` (N,) seconds (sorted) whose segment is
    not ``skip``-ped, in order: out[m] = p(t[i]) (metres), seg[m] its segment, index[m] = i;
    returns their count m.  Located as :func:`_sample_kernel` (:func:`_locate_sample`: the
    last knot <= t, a function of t alone) and evaluated by its position Horner (the same
    operations in the same order, so the same values); the samples of a skipped segment
    are jumped over (a binary search for the first time at or after its end knot).
    Contract: c (S, n, 2), dur (S,) > 0, knots (S + 1,), t (N,) finite and
    non-decreasing, skip bool (S,), out (N, 2), seg and index int64 (N,)."""
    s_count = c.shape[0]
    last = knots[s_count]
    s_prev = -1
    m = 0
    i = 0
    count = t.shape[0]
    while i < count:
        s, s_prev, tau = _locate_sample(knots, dur, s_count, last, t[i], s_prev)
        if skip[s]:
            if s_prev >= s_count - 1:
                break  # the last segment (clipped times included): nothing after it
            end = knots[s_prev + 1]  # the first later sample at or after the next knot
            lo = i + 1
            hi = count
            while lo < hi:
                mid = (lo + hi) >> 1
                if t[mid] < end:
                    lo = mid + 1
                else:
                    hi = mid
            i = lo
            continue
        out[m, 0] = _horner_position(c, s, 0, tau)
        out[m, 1] = _horner_position(c, s, 1, tau)
        seg[m] = s
        index[m] = i
        m += 1
        i += 1
    return m


@njit(cache=True, nogil=True, inline="always")
def _horner_position(c, s, d, tau):
    """Position axis ``d`` of segment ``s`` at ``tau``: Horner from the top coefficient
    (:func:`_evaluate_kernel`'s operations for r = 0: its products by fall[k, 0] = 1 and
    its division by T^0 = 1 are exact and left out; degree 7 unrolled)."""
    n = c.shape[1]
    if n == N_COEF:
        v = c[s, 7, d]
        v = v * tau + c[s, 6, d]
        v = v * tau + c[s, 5, d]
        v = v * tau + c[s, 4, d]
        v = v * tau + c[s, 3, d]
        v = v * tau + c[s, 2, d]
        v = v * tau + c[s, 1, d]
        return v * tau + c[s, 0, d]
    v = c[s, n - 1, d]
    for k in range(n - 2, -1, -1):
        v = v * tau + c[s, k, d]
    return v


@njit(cache=True, nogil=True)
def _spacing_kernel(c, steps, knots, dur, path):
    """The samples of :meth:`PiecewisePolynomial.sample_by_spacing`: per segment s,
    n_s = max(1, int(steps[s])) equal steps in tau, both ends included, tau = j / n_s
    (float64 division of the integers, as numpy's), positions by :func:`_horner_position`.
    Returns (xy (M, 2), seg (M,) int64, tau (M,)); with ``path`` instead the samples of
    the path by arc length (:func:`~.safe.arc_length_path`): a knot once (the tau = 0
    sample of every segment after the first is left out) and ``tau`` replaced by the time
    knots[s] + tau dur[s] (s).  Contract: c (S, n, 2), steps (S,) finite integral >= 0
    floats, knots (S + 1,) and dur (S,) when ``path`` (else unused)."""
    s_count = c.shape[0]
    n_int = np.empty(s_count, np.int64)
    total = 0
    for s in range(s_count):
        k = np.int64(steps[s])
        n_int[s] = k if k > 1 else 1
        total += n_int[s] + 1
    if path:
        total -= s_count - 1
    xy = np.empty((total, 2))
    seg = np.empty(total, np.int64)
    tau = np.empty(total)
    m = 0
    for s in range(s_count):
        ns = n_int[s]
        for j in range(0 if (s == 0 or not path) else 1, ns + 1):
            x = np.float64(j) / np.float64(ns)
            xy[m, 0] = _horner_position(c, s, 0, x)
            xy[m, 1] = _horner_position(c, s, 1, x)
            seg[m] = s
            tau[m] = knots[s] + x * dur[s] if path else x
            m += 1
    return xy, seg, tau


@functools.lru_cache(maxsize=16)
def _cost_matrix_cached(order: int) -> np.ndarray:
    """Read-only :func:`cost_matrix` (a constant table, built once per order)."""
    q = np.zeros((N_COEF, N_COEF))
    for j in range(order, N_COEF):
        for k in range(order, N_COEF):
            q[j, k] = falling(j, order) * falling(k, order) / (j + k - 2 * order + 1)
    q.setflags(write=False)
    return q


def cost_matrix(order: int) -> np.ndarray:
    """(8, 8) matrix Q_r with c^T Q_r c = int_0^1 (d^r p / dtau^r)^2 dtau, degree 7."""
    return _cost_matrix_cached(int(order)).copy()


@functools.lru_cache(maxsize=64)
def _derivative_factors(n: int, order: int) -> np.ndarray:
    """(n - order, 1) read-only column of j! / (j - order)! for j = order .. n - 1."""
    fac = np.array([falling(j, order) for j in range(order, n)])[:, None]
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


_NO_DURATIONS = np.zeros(0)


def _evaluate(coeffs: np.ndarray, seg: np.ndarray, tau: np.ndarray,
              durations: Optional[np.ndarray], first: int, count: int) -> np.ndarray:
    """Derivatives ``first .. first + count - 1`` of segments ``seg`` (N,) at ``tau`` (N,):
    (N, count, D), per second^r with ``durations`` (S,) seconds, per tau^r with None.
    Contract for the kernel: 0 <= seg < S (callers clip or check), tau and seg (N,)."""
    c = np.ascontiguousarray(coeffs, dtype=np.float64)
    if first < 0 or count < 1:
        raise ValueError("derivative orders must be >= 0")
    seg = np.ascontiguousarray(seg, dtype=np.int64)
    tau = np.ascontiguousarray(tau, dtype=np.float64)
    out = np.empty((seg.shape[0], count, c.shape[2]))
    dur = _NO_DURATIONS if durations is None else np.ascontiguousarray(durations, dtype=np.float64)
    n = c.shape[1]
    _evaluate_kernel(c, seg, tau, dur, first, falling_table(max(n, first + count)), out)
    return out


@njit(cache=True, nogil=True)
def _evaluate_kernel(c, seg, tau, dur, first, fall, out):
    """out[i, q, :] = d^r p_seg[i] / d tau^r at tau[i], r = first + q, divided by dur[seg]^r
    when ``dur`` is not empty (Horner on the derivative coefficients c[k] * fall[k, r]).
    Contract: c (S, n, D), seg int64 (N,) in [0, S), tau (N,), dur (S,) or (0,), fall
    (>= max(n, r + 1), ...) falling factorials, out (N, count, D)."""
    n = c.shape[1]
    for i in range(seg.shape[0]):
        s = seg[i]
        x = tau[i]
        for q in range(out.shape[1]):
            r = first + q
            scale = 1.0
            if dur.shape[0] > 0:
                for _ in range(r):
                    scale *= dur[s]
            for d in range(c.shape[2]):
                if r >= n:
                    out[i, q, d] = 0.0
                    continue
                v = c[s, n - 1, d] * fall[n - 1, r]
                for k in range(n - 2, r - 1, -1):
                    v = v * x + c[s, k, d] * fall[k, r]
                out[i, q, d] = v / scale


@njit(cache=True, nogil=True, inline="always")
def _segment_tables(c, dur, fall, count, cf, sc):
    """The per-segment numbers of the sampling kernels, for 1 <= r < ``count``:
    cf[s, r, k, d] = c[s, k, d] * fall[k, r] (k from r to cf.shape[2] - 1) and
    sc[s, r] = dur[s]^r by repeated products (as :func:`_evaluate_kernel`).  Contract: cf
    (S, >= count, n, 2) zeros, sc (S, >= count) ones, n = cf.shape[2] <= c.shape[1]."""
    n = cf.shape[2]
    for s in range(c.shape[0]):
        for r in range(1, count):
            scale = 1.0
            for _ in range(r):
                scale *= dur[s]
            sc[s, r] = scale
            for k in range(r, n):
                for d in range(2):
                    cf[s, r, k, d] = c[s, k, d] * fall[k, r]


@njit(cache=True, nogil=True, inline="always")
def _locate_sample(knots, dur, s_count, last, x, s_prev):
    """``(segment, the segment before clipping, tau)`` of time ``x`` (s), as
    :meth:`PiecewisePolynomial._locate`: x clipped to [0, last], the last knot <= x
    (walked on from ``s_prev``, the previous sample's unclipped segment, while the times
    increase; else by binary search; ``s_prev`` < 0: none), clipped to [0, S - 1], and
    tau = (x - knot) / T clipped to [0, 1]."""
    if x < 0.0:
        x = 0.0
    if x > last:
        x = last
    if s_prev < 0 or knots[s_prev] > x:
        lo = 0
        hi = s_count + 1
        while lo < hi:  # first knot > x
            mid = (lo + hi) >> 1
            if knots[mid] <= x:
                lo = mid + 1
            else:
                hi = mid
        s = lo - 1
    else:  # sorted times: walk on from the previous sample's knot
        s = s_prev
        while s < s_count and knots[s + 1] <= x:
            s += 1
    unclipped = s
    if s < 0:
        s = 0
    if s > s_count - 1:
        s = s_count - 1
    tau = (x - knots[s]) / dur[s]
    if tau < 0.0:
        tau = 0.0
    if tau > 1.0:
        tau = 1.0
    return s, unclipped, tau


@njit(cache=True, nogil=True)
def _sample_kernel(c, dur, knots, t, fall, first, rows, seg):
    """rows[2 r + d, i] = d^r p / dt^r (axis d) at time t[i] (s), seg[i] its segment, for
    first <= r < rows.shape[0] / 2 (the rows of r < ``first`` are left as they are): the segment and tau of :meth:`PiecewisePolynomial._locate`
    (t clipped to [0, knots[-1]], the last knot <= t as ``searchsorted(side='right') - 1``
    clipped to [0, S - 1]: walked on from the previous sample's while the times increase,
    else by binary search; tau = (t - knot) / T
    clipped to [0, 1]), each value by :func:`_evaluate_kernel`'s Horner and scale (the same
    operations in the same order, so the same values; for positions without its exact
    products by 1; the products c[k] * fall[k, r] and the scales T^r, the same numbers
    for every sample of a segment, computed once per segment).  Contract: c (S, n, 2), dur (S,)
    > 0, knots (S + 1,) the cumulative sum of dur from 0, t (N,) finite, fall (>= max(n,
    count), ...) falling factorials, rows (2 count, N), seg int64 (N,)."""
    s_count, n = c.shape[0], c.shape[1]
    count = rows.shape[0] // 2
    last = knots[s_count]
    cf = np.zeros((s_count, count, n, 2))
    sc = np.ones((s_count, count))
    _segment_tables(c, dur, fall, count, cf, sc)
    s_prev = -1
    for i in range(t.shape[0]):
        s, s_prev, tau = _locate_sample(knots, dur, s_count, last, t[i], s_prev)
        seg[i] = s
        if first == 0:
            for d in range(2):  # positions: fall[k, 0] = 1 and scale 1 (exact, skipped)
                v = c[s, n - 1, d]
                for k in range(n - 2, -1, -1):
                    v = v * tau + c[s, k, d]
                rows[d, i] = v
        for r in range(max(first, 1), count):
            for d in range(2):
                if r >= n:
                    rows[2 * r + d, i] = 0.0
                    continue
                v = cf[s, r, n - 1, d]
                for k in range(n - 2, r - 1, -1):
                    v = v * tau + cf[s, r, k, d]
                rows[2 * r + d, i] = v / sc[s, r]


@njit(cache=True, nogil=True)
def _sample_kernel8(c, dur, knots, t, fall, first, rows, seg):
    """:func:`_sample_kernel` for degree 7 (8 coefficients, every smoother's), the same
    values, faster: the samples go by runs of consecutive samples in one segment, each
    run's first sample located by :func:`_locate_sample` and the later ones of the run
    (times t with knots[s] <= t < knots[s + 1]: the segment that locating gives, no
    clipping of t) with its tau = (t - knot) / T clipped to [0, 1]; then every
    derivative and axis of the run in a loop over its samples with the segment's
    numbers held (a loop the compiler can vectorise), the same Horner operations in the
    same order.  Contract: :func:`_sample_kernel`'s, with n = 8 and count
    (rows.shape[0] / 2) <= 4."""
    s_count = c.shape[0]
    count = rows.shape[0] // 2
    n_t = t.shape[0]
    last = knots[s_count]
    cf = np.zeros((s_count, 4, 8, 2))
    sc = np.ones((s_count, 4))
    _segment_tables(c, dur, fall, count, cf, sc)
    taus = np.empty(n_t)
    s_prev = -1
    i = 0
    while i < n_t:
        s, s_prev, tau = _locate_sample(knots, dur, s_count, last, t[i], s_prev)
        seg[i] = s
        taus[i] = tau
        j = i + 1
        if 0 <= s_prev < s_count:
            lo_t = knots[s_prev]
            end_t = knots[s_prev + 1]
            knot = knots[s]
            t_s = dur[s]
            while j < n_t and t[j] >= lo_t and t[j] < end_t:
                x = (t[j] - knot) / t_s
                if x < 0.0:
                    x = 0.0
                if x > 1.0:
                    x = 1.0
                taus[j] = x
                seg[j] = s
                j += 1
        if first == 0:
            for d in range(2):  # positions: fall[k, 0] = 1 and scale 1 (exact, skipped)
                _run_position(c, s, d, taus, i, j, rows)
        if count > 1 and first <= 1:
            for d in range(2):
                _run_derivative(cf, sc, s, 1, d, taus, i, j, rows)
        if count > 2 and first <= 2:
            for d in range(2):
                _run_derivative(cf, sc, s, 2, d, taus, i, j, rows)
        if count > 3 and first <= 3:
            for d in range(2):
                _run_derivative(cf, sc, s, 3, d, taus, i, j, rows)
        i = j


@njit(cache=True, nogil=True, inline="always")
def _run_position(c, s, d, taus, i, j, rows):
    """rows[d, q] = position axis ``d`` of segment ``s`` at taus[q], q in [i, j): the
    degree-7 Horner of :func:`_sample_kernel8` with the coefficients held."""
    c0, c1, c2, c3 = c[s, 0, d], c[s, 1, d], c[s, 2, d], c[s, 3, d]
    c4, c5, c6, c7 = c[s, 4, d], c[s, 5, d], c[s, 6, d], c[s, 7, d]
    for q in range(i, j):
        x = taus[q]
        v = c7
        v = v * x + c6
        v = v * x + c5
        v = v * x + c4
        v = v * x + c3
        v = v * x + c2
        v = v * x + c1
        rows[d, q] = v * x + c0


@njit(cache=True, nogil=True, inline="always")
def _run_derivative(cf, sc, s, r, d, taus, i, j, rows):
    """rows[2 r + d, q] = derivative ``r`` (1 .. 3) of axis ``d`` of segment ``s`` at
    taus[q], q in [i, j): :func:`_sample_kernel`'s Horner on cf[s, r, k, d] from k = 7
    down to r, divided by sc[s, r] (the same operations in the same order), the
    segment's numbers held (the entries below k = r are loaded but never used)."""
    c1, c2, c3 = cf[s, r, 1, d], cf[s, r, 2, d], cf[s, r, 3, d]
    c4, c5, c6, c7 = cf[s, r, 4, d], cf[s, r, 5, d], cf[s, r, 6, d], cf[s, r, 7, d]
    scale = sc[s, r]
    row = 2 * r + d
    if r == 1:
        for q in range(i, j):
            x = taus[q]
            v = c7
            v = v * x + c6
            v = v * x + c5
            v = v * x + c4
            v = v * x + c3
            v = v * x + c2
            rows[row, q] = (v * x + c1) / scale
    elif r == 2:
        for q in range(i, j):
            x = taus[q]
            v = c7
            v = v * x + c6
            v = v * x + c5
            v = v * x + c4
            v = v * x + c3
            rows[row, q] = (v * x + c2) / scale
    else:
        for q in range(i, j):
            x = taus[q]
            v = c7
            v = v * x + c6
            v = v * x + c5
            v = v * x + c4
            rows[row, q] = (v * x + c3) / scale


@functools.lru_cache(maxsize=16)
def _unit_grid(num_points: int) -> np.ndarray:
    grid = np.linspace(0.0, 1.0, num_points)
    grid.setflags(write=False)
    return grid


#: Relative tolerance of :func:`max_norm_on_unit_interval` on |p|^2: the branch and bound
#: stops when no interval's upper bound exceeds the best attained value by more.
MAX_NORM_REL_TOL = 1e-13

#: Subdivision depth limit of the branch and bound (intervals of 2^-60: rounding level).
_MAX_NORM_DEPTH = 60


def max_norm_on_unit_interval(coeffs: np.ndarray, grid: int = 17) -> np.ndarray:
    """max over tau in [0, 1] of |p_i(tau)| (Euclidean norm over axes) per segment.

    ``coeffs`` (S, n, D) ascending power basis, finite.  Exact to a relative
    :data:`MAX_NORM_REL_TOL` of |p|^2: a value attained on [0, 1] (at a grid point, an
    end, or a subdivision point), with every part of [0, 1] proven not to exceed it by
    more, by a branch and bound on the Bernstein coefficients of g = |p|^2 (the convex
    hull bounds g on each interval; intervals are halved by de Casteljau where the bound
    is above the best value; compiled, :func:`_max_norm_kernel`).  ``grid`` equally spaced
    points seed the best value.  Raises ``ValueError`` for a bad shape or non-finite input.
    """
    c = np.ascontiguousarray(coeffs, dtype=np.float64)
    if c.ndim != 3 or c.shape[1] < 1:
        raise ValueError(f"coefficients must be (S, n, D) with n >= 1, got {c.shape}")
    if not np.isfinite(c).all():
        raise ValueError("coefficients must be finite")
    out = np.empty(c.shape[0])
    if c.shape[0] == 0:
        return out
    m = 2 * (c.shape[1] - 1)
    _max_norm_kernel(c, power_to_bernstein(m), _unit_grid(max(2, int(grid))), MAX_NORM_REL_TOL,
                     _MAX_NORM_DEPTH, out)
    return out


@njit(cache=True, nogil=True)
def _max_norm_kernel(c, bern, grid, rel_tol, max_depth, out):
    """out[i] = max over [0, 1] of |p_i| (see :func:`max_norm_on_unit_interval`).

    Contract: c (S, n, D) finite float64 C-contiguous; bern the (m+1, m+1) power-to-Bernstein
    matrix of degree m = 2 (n - 1) (:func:`power_to_bernstein`); grid (G,) points in [0, 1];
    out (S,).  Work per segment: O(m^2) per subdivision, at most ``max_depth`` levels."""
    s, n, dim = c.shape
    m = 2 * (n - 1)
    cap = 2 * max_depth + 4
    g = np.empty(m + 1)
    stack = np.empty((cap, m + 1))
    depth = np.empty(cap, dtype=np.int64)
    tmp = np.empty(m + 1)
    left = np.empty(m + 1)
    for i in range(s):
        out[i] = math.sqrt(max(_max_norm_one(c, i, bern, grid, rel_tol, max_depth, 0.0,
                                             g, stack, depth, tmp, left), 0.0))


@njit(cache=True, nogil=True)
def _max_norm_one(c, i, bern, grid, rel_tol, max_depth, floor_sq, g, stack, depth, tmp, left):
    """The branch and bound of :func:`_max_norm_kernel` on segment i: max over [0, 1] of
    |p_i|^2, an attained value, exact to ``rel_tol`` when it is >= ``floor_sq`` (intervals
    whose bound is below max(best, floor_sq) (1 + rel_tol) are dropped: with floor_sq > 0
    a value below the floor only says the maximum is below it).  Work arrays: g (m+1,),
    stack (2 max_depth + 4, m+1), depth (same rows,) int64, tmp, left (m+1,)."""
    n, dim = c.shape[1], c.shape[2]
    m = 2 * (n - 1)
    cap = stack.shape[0]
    for k in range(m + 1):
        g[k] = 0.0
    for a in range(n):
        for b in range(n):
            acc = 0.0
            for d in range(dim):
                acc += c[i, a, d] * c[i, b, d]
            g[a + b] += acc
    best = 0.0
    for q in range(grid.shape[0]):
        x = grid[q]
        v = g[m]
        for k in range(m - 1, -1, -1):
            v = v * x + g[k]
        if v > best:
            best = v
    for k in range(m + 1):
        acc = 0.0
        for j in range(k + 1):
            acc += bern[k, j] * g[j]
        stack[0, k] = acc
    depth[0] = 0
    top = 1
    for e in (0, m):  # the ends are attained values
        if stack[0, e] > best:
            best = stack[0, e]
    while top > 0:
        top -= 1
        lvl = depth[top]
        ub = stack[top, 0]
        for k in range(1, m + 1):
            if stack[top, k] > ub:
                ub = stack[top, k]
        if ub <= max(best, floor_sq) * (1.0 + rel_tol) or lvl >= max_depth or top + 2 > cap:
            continue
        # de Casteljau at 1/2: the left half into tmp, the right half in place
        for k in range(m + 1):
            tmp[k] = stack[top, k]
        left[0] = tmp[0]
        for r in range(1, m + 1):
            for k in range(m - r + 1):
                tmp[k] = 0.5 * (tmp[k] + tmp[k + 1])
            left[r] = tmp[0]
        for k in range(m + 1):
            stack[top, k] = tmp[k]  # tmp[k] now holds the right half's k-th coefficient
        if left[m] > best:  # the value at the midpoint
            best = left[m]
        depth[top] = lvl + 1
        top += 1
        for k in range(m + 1):
            stack[top, k] = left[k]
        depth[top] = lvl + 1
        top += 1
    return best


@njit(cache=True, nogil=True)
def _peaks_kernel(dc, basis, bern, sampled, bound):
    """Per segment of the power-basis polynomials dc (S, n, D): sampled[i] the largest
    |p_i| at the grid points (basis (G, n): basis[g, k] = tau_g^k) and bound[i] the largest
    norm of its Bernstein coefficients (bern (n, n) = :func:`power_to_bernstein` (n - 1)),
    an upper bound of max |p_i| on [0, 1] (the convex hull).  The caller checks the shapes.
    The G grid values are summed side by side (coefficient k outermost: independent sums
    the CPU overlaps), each in coefficient order from 0.0, then maximised in grid order:
    the values of one sum per grid point (test_sampling_kernels)."""
    s, n, dim = dc.shape
    g_count = basis.shape[0]
    bt = np.ascontiguousarray(basis.T)
    w = np.empty((max(dim, 2), g_count))
    w0, w1 = w[0], w[1]  # (planar: two 1-d rows, which the compiler vectorises)
    for i in range(s):
        if dim == 2:
            for q in range(g_count):
                w0[q] = 0.0
                w1[q] = 0.0
            for k in range(n):
                c0 = dc[i, k, 0]
                c1 = dc[i, k, 1]
                for q in range(g_count):
                    w0[q] += bt[k, q] * c0
                    w1[q] += bt[k, q] * c1
        else:
            for d in range(dim):
                for q in range(g_count):
                    w[d, q] = 0.0
                for k in range(n):
                    ck = dc[i, k, d]
                    for q in range(g_count):
                        w[d, q] += bt[k, q] * ck
        top = 0.0
        for q in range(g_count):
            acc = 0.0
            if dim == 2:
                acc += w0[q] * w0[q]
                acc += w1[q] * w1[q]
            else:
                for d in range(dim):
                    acc += w[d, q] * w[d, q]
            if acc > top:
                top = acc
        sampled[i] = math.sqrt(top)
        top = 0.0
        for k in range(n):
            acc = 0.0
            for d in range(dim):
                v = 0.0
                for j in range(k + 1):
                    v += bern[k, j] * dc[i, j, d]
                acc += v * v
            if acc > top:
                top = acc
        bound[i] = math.sqrt(top)


@njit(cache=True, nogil=True)
def _global_max_search(dc, cand, scale, bound, exact_unit, best, bern, grid, rel_tol, max_depth):
    """max(best, max over the segments cand (int64, by decreasing bound / scale) of
    max |p_i| / scale_i) exactly to ``rel_tol``: each segment's branch and bound drops
    what cannot beat the best value found so far (any segment's); the search stops at the
    first segment whose bound (bound / scale, hull bound) is below it.  exact_unit (S,):
    known exact maxima (NaN: unknown), filled where a search was exact (its value at
    least the floor it was given).  dc (S, n, D) power basis, bern the power-to-Bernstein
    matrix of degree 2 (n - 1), grid (G,) seed points.  The caller checks the shapes."""
    n = dc.shape[1]
    m = 2 * (n - 1)
    cap = 2 * max_depth + 4
    g = np.empty(m + 1)
    stack = np.empty((cap, m + 1))
    depth = np.empty(cap, dtype=np.int64)
    tmp = np.empty(m + 1)
    left = np.empty(m + 1)
    for q in range(cand.shape[0]):
        i = cand[q]
        if bound[i] / scale[i] < best * (1.0 - 1e-9):  # (a tight hull rounds below the samples)
            break
        v = exact_unit[i]
        if math.isnan(v):
            floor = best * scale[i]
            v = math.sqrt(max(_max_norm_one(dc, i, bern, grid, rel_tol, max_depth, floor * floor,
                                            g, stack, depth, tmp, left), 0.0))
            if v >= floor:
                exact_unit[i] = v
        if v / scale[i] > best:
            best = v / scale[i]
    return best


def _kernel_array(a: np.ndarray) -> np.ndarray:
    """``a`` as a writable C-contiguous float64 array (copied only when it is not one): the
    kernels are compiled (and warmed up) for that layout, another would compile another
    specialisation at its first call."""
    if a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable:
        return a
    return np.array(a, dtype=np.float64, order="C")


@njit(cache=True, nogil=True)
def _unit_peaks_kernel(c, order, fall, basis, bern, dc, sampled, bound):
    """dc = d^order p / dtau^order of the power-basis polynomials c (S, N, D), i.e.
    c[:, order + k] * fall[order + k, order] (the products of :func:`derivative_coefficients`),
    then :func:`_peaks_kernel` of dc into sampled and bound (S,).  Contract: 1 <= order < N,
    fall (N, N) falling factorials (:func:`~.bernstein.falling_table`), basis
    (G, N - order), bern (N - order, N - order), dc (S, N - order, D)."""
    s, n, dim = dc.shape
    for i in range(s):
        for k in range(n):
            f = fall[order + k, order]
            for d in range(dim):
                dc[i, k, d] = c[i, order + k, d] * f
    _peaks_kernel(dc, basis, bern, sampled, bound)


@njit(cache=True, nogil=True, error_model="numpy")
def _global_max_candidates(dur, order, sampled, bound_unit, scale):
    """The numpy part of ``PiecewisePolynomial._global_max`` in one pass: scale (S,) =
    dur^order (dur, dur * dur: numpy's ``**`` for 1 and 2; libm ``pow`` above), top = the
    largest sampled / scale (NaN-propagating like numpy's max; IEEE divisions like numpy's:
    ``error_model='numpy'``), and the candidates (int64) with bound / scale >= top (1 - 1e-9)
    by decreasing bound / scale, ties by index (``argsort(kind='stable')``).  Returns (top,
    candidates) for :func:`_global_max_search`.  Contract: dur, sampled, bound_unit, scale
    (S,) float64, S >= 1."""
    s = dur.shape[0]
    for i in range(s):
        x = dur[i]
        if order == 1:
            scale[i] = x
        elif order == 2:
            scale[i] = x * x
        else:
            scale[i] = math.pow(x, float(order))
    top = sampled[0] / scale[0]
    for i in range(1, s):
        v = sampled[i] / scale[i]
        if not (top >= v or top != top):  # numpy's max: NaN wins
            top = v
    bound = np.empty(s)
    thr = top * (1.0 - 1e-9)  # (a tight hull rounds below the samples)
    count = 0
    for i in range(s):
        bound[i] = bound_unit[i] / scale[i]
        if bound[i] >= thr:
            count += 1
    cand = np.empty(count, dtype=np.int64)
    keys = np.empty(count)
    q = 0
    for i in range(s):
        if bound[i] >= thr:
            cand[q] = i
            keys[q] = -bound[i]
            q += 1
    return top, cand[np.argsort(keys, kind="mergesort")]


@functools.lru_cache(maxsize=8)
def _power_grid(num_points: int, n: int) -> np.ndarray:
    """(G, n) read-only tau_g^k at G equal steps of [0, 1]."""
    out = np.ascontiguousarray(np.vander(np.linspace(0.0, 1.0, num_points), n, increasing=True))
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=8)
def gauss_legendre_unit(nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes mapped to tau in [0, 1] and the half weights (read-only;
    ``leggauss`` recomputes them with an eigen-solve on every call)."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    tau = 0.5 * (x + 1.0)
    half = 0.5 * w
    tau.setflags(write=False)
    half.setflags(write=False)
    return tau, half


def segment_quadratic_costs(coeffs: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(S,) c_s^T Q c_s summed over both axes, for coefficients (S, n, 2) and a symmetric
    (n, n) ``q`` (e.g. :func:`cost_matrix`): the duration-free part of the exact jerk /
    snap integrals.  Shapes validated here, then compiled (:func:`_quadratic_cost_kernel`)."""
    c = np.ascontiguousarray(coeffs, dtype=np.float64)
    if not c.flags.writeable:  # the kernel is compiled (warmed up) for writable arrays
        c = c.copy()
    q = np.ascontiguousarray(q, dtype=np.float64)
    if c.ndim != 3 or q.shape != (c.shape[1], c.shape[1]):
        raise ValueError(f"coefficients (S, n, D) and q (n, n) needed, got {c.shape}, {q.shape}")
    out = np.empty(c.shape[0])
    _quadratic_cost_kernel(c, q, out)
    return out


@njit(cache=True, nogil=True)
def _quadratic_cost_kernel(c, q, out):
    """out[s] = sum_d c[s, :, d] @ q @ c[s, :, d]; c (S, n, D), q (n, n), out (S,), all
    C-contiguous float64 (contract checked by :func:`segment_quadratic_costs`)."""
    n, dims = c.shape[1], c.shape[2]
    for s in range(c.shape[0]):
        acc = 0.0
        for d in range(dims):
            for j in range(n):
                row = 0.0
                for k in range(n):
                    row += q[j, k] * c[s, k, d]
                acc += c[s, j, d] * row
        out[s] = acc


@njit(cache=True, nogil=True)
def _arc_length_kernel(dc, tau, w):
    """sum over segments and nodes of w[q] |sum_k dc[s, k] tau[q]^k| (Horner); dc (S, n, 2)
    with n >= 1, tau and w (Q,), all C-contiguous float64 (checked by
    :meth:`PiecewisePolynomial.arc_length`)."""
    n = dc.shape[1]
    total = 0.0
    for s in range(dc.shape[0]):
        seg = 0.0
        for g in range(tau.shape[0]):
            vx = dc[s, n - 1, 0]
            vy = dc[s, n - 1, 1]
            for k in range(n - 2, -1, -1):
                vx = vx * tau[g] + dc[s, k, 0]
                vy = vy * tau[g] + dc[s, k, 1]
            seg += math.hypot(vx, vy) * w[g]
        total += seg
    return total


@dataclass
class PiecewisePolynomial:
    """Piecewise degree-7 trajectory.

    Attributes:
        coefficients: (S, 8, 2) polynomial coefficients (metres) in the normalised segment
            time tau in [0, 1], ascending powers, columns (x, y).
        durations: (S,) segment durations T_i in seconds (> 0).  Trajectory time t runs
            from 0 to sum(durations).
        solver_used: 'banded', 'osqp' or 'kkt' (the QP solver), or 'none'.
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
        val = _evaluate(self.coefficients, idx, tau, self.durations, int(derivative), 1)[:, 0]
        return val[0] if scalar else val

    def evaluate_segment(self, segment: np.ndarray, tau: np.ndarray, derivative: int = 0) -> np.ndarray:
        """Physical derivative on given segments (N,) at normalised times tau (N,) -> (N, 2)."""
        seg = np.asarray(segment, dtype=np.int64).reshape(-1)
        seg = np.where(seg < 0, seg + self.num_segments, seg)  # numpy's negative indices
        if seg.size and not ((seg >= 0).all() and (seg < self.num_segments).all()):
            raise IndexError(f"segment index out of range 0..{self.num_segments - 1}")
        tau = np.asarray(tau, dtype=float).reshape(-1)
        if tau.shape != seg.shape:
            raise ValueError("segment and tau must have the same length")
        return _evaluate(self.coefficients, seg, tau, self.durations, int(derivative), 1)[:, 0]

    def sample(self, sample_period_s: float) -> Trajectory:
        """Uniform samples every ``sample_period_s`` seconds plus the final time."""
        return self.sample_located(sample_period_s)[0]

    def sample_located(self, sample_period_s: float,
                       positions: Optional[np.ndarray] = None) -> tuple[Trajectory, np.ndarray]:
        """:meth:`sample` and the segment index (N,) of every sample.  ``positions``: the
        positions :meth:`sample_positions_located` returned for this polynomial and period
        (then only the derivatives are evaluated; the trajectory is the same).

        One compiled pass (:func:`_sample_kernel`): every sample located (the segment and
        tau of :meth:`_locate`) and its position, velocity, acceleration and jerk
        evaluated with :func:`_evaluate_kernel`'s arithmetic (the same values), written
        straight into the trajectory's arrays."""
        t = sample_times(self.duration_s, sample_period_s)
        if positions is None:
            rows, idx = self._sample_rows(t, 4)
            if self.points is not None:
                rows[0:2, 0] = self.points[0]
                rows[0:2, -1] = self.points[-1]
        else:
            pos = np.asarray(positions, dtype=np.float64)
            if pos.shape != (t.shape[0], 2):
                raise ValueError(f"positions must be ({t.shape[0]}, 2), got {pos.shape}")
            rows = np.empty((8, t.shape[0]))
            rows[0:2] = pos.T
            rows, idx = self._sample_rows(t, 4, first=1, rows=rows)
        traj = Trajectory(
            t=t, x=rows[0], y=rows[1], vx=rows[2], vy=rows[3], ax=rows[4], ay=rows[5],
            jx=rows[6], jy=rows[7], heading=heading_from_velocity(rows[2], rows[3]),
            jerk_squared_integral=self.jerk_cost(), snap_squared_integral=self.snap_cost(),
        )
        return traj, idx

    def sample_positions_located(self, sample_period_s: float,
                                 skip: Optional[np.ndarray] = None
                                 ) -> tuple[np.ndarray, np.ndarray]:
        """The positions (N, 2) metres (C-contiguous) of :meth:`sample_located`'s trajectory
        (the same values, endpoints included) and the segment (N,) of every sample, without
        the derivatives and headings (what a collision check of the samples needs).

        ``skip``: bool (S,), True for segments whose samples are left out: then only the
        samples of the other segments, in order (the same values and segments as the rows
        of the full call; a collision check that already rejects a segment need not
        evaluate its samples).  One compiled pass (:func:`_positions_skip_kernel`)."""
        t = sample_times(self.duration_s, sample_period_s)
        if skip is None:
            skip = np.zeros(self.num_segments, dtype=np.bool_)
        else:
            skip = np.ascontiguousarray(skip, dtype=np.bool_).reshape(-1)
            if skip.shape[0] != self.num_segments:
                raise ValueError(f"skip must be ({self.num_segments},), got {skip.shape}")
        n = t.shape[0]
        out, seg, index = np.empty((n, 2)), np.empty(n, np.int64), np.empty(n, np.int64)
        m = _positions_skip_kernel(np.ascontiguousarray(self.coefficients, dtype=np.float64),
                                   np.ascontiguousarray(self.durations, dtype=np.float64),
                                   np.ascontiguousarray(self.knot_times), t, skip, out, seg,
                                   index)
        if m < n:
            out, seg = out[:m], seg[:m]
        if self.points is not None and m:
            if index[0] == 0:
                out[0] = self.points[0]
            if index[m - 1] == n - 1:
                out[m - 1] = self.points[-1]
        return out, seg

    def _sample_rows(self, t: np.ndarray, count: int, first: int = 0,
                     rows: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray]:
        """Derivatives ``first`` .. count - 1 (per second^r) at the times ``t`` (N,) seconds
        (sorted: fastest): rows (2 count, N) (row 2 r + d: derivative r of axis d; into
        ``rows`` when given, whose rows of r < ``first`` are kept) and the segments (N,)."""
        c = np.ascontiguousarray(self.coefficients, dtype=np.float64)
        n = c.shape[1]
        if c.shape[2] != 2:  # pragma: no cover - the class is planar
            raise ValueError("sampling needs planar (S, n, 2) coefficients")
        t = np.ascontiguousarray(t, dtype=np.float64).reshape(-1)
        if rows is None:  # positions alone: (N, 2) C-contiguous through the transpose
            rows = np.empty((t.shape[0], 2)).T if count == 1 else np.empty((2 * count, t.shape[0]))
        elif rows.shape != (2 * count, t.shape[0]) or rows.dtype != np.float64 \
                or not rows.flags.c_contiguous:
            raise ValueError(f"rows must be C-contiguous float64 ({2 * count}, {t.shape[0]})")
        idx = np.empty(t.shape[0], dtype=np.int64)
        kernel = _sample_kernel8 if n == N_COEF and count <= 4 else _sample_kernel
        kernel(c, np.ascontiguousarray(self.durations, dtype=np.float64),
                       np.ascontiguousarray(self.knot_times), t, falling_table(max(n, count)),
                       int(first), rows, idx)
        return rows, idx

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

        Exact like ``max(segment_max_...)`` (to :data:`MAX_NORM_REL_TOL`) but searches only
        the segments whose Bernstein upper bound reaches the largest sampled value, by
        decreasing bound, each branch and bound dropping what cannot beat the best value
        so far, until the next bound is below it (:func:`_global_max_candidates`,
        :func:`_global_max_search`).
        """
        cache = self.__dict__.setdefault("_unit_max_cache", {})
        if order in cache:
            return float((cache[order] / self.durations ** order).max())
        if self.coefficients.shape[1] != N_COEF or not 1 <= order < N_COEF:  # pragma: no cover
            return float(np.max(self._unit_maxima(order) / self.durations ** order))
        # The tau-quantities (sampled peaks, Bernstein bounds, root-found maxima of the
        # segments found so far) do not depend on the durations: kept per coefficient
        # array and shared with time_scaled() copies like ``_unit_max_cache``.
        peaks = self.__dict__.setdefault("_unit_peak_cache", {})
        entry = peaks.get(order)
        n = N_COEF - order
        if entry is None:
            s = self.num_segments
            entry = (np.empty((s, n, self.coefficients.shape[2])), np.empty(s), np.empty(s),
                     np.full(s, np.nan))
            _unit_peaks_kernel(_kernel_array(self.coefficients), order, falling_table(N_COEF),
                               _power_grid(PEAK_GRID, n), power_to_bernstein(n - 1), *entry[:3])
            peaks[order] = entry
        dc, sampled_unit, bound_unit, exact_unit = entry
        scale = np.empty(self.num_segments)
        top, cand = _global_max_candidates(_kernel_array(self.durations), order, sampled_unit,
                                           bound_unit, scale)
        return float(_global_max_search(dc, cand, scale, bound_unit, exact_unit, top,
                                        power_to_bernstein(2 * (n - 1)), _unit_grid(17),
                                        MAX_NORM_REL_TOL, _MAX_NORM_DEPTH))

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
            per = cache[order] = segment_quadratic_costs(self.coefficients,
                                                         _cost_matrix_cached(order))
        return float((per * self.durations ** (1 - 2 * order)).sum())

    def snap_cost(self) -> float:
        """Exact int_0^T |d^4 p/dt^4|^2 dt (m^2 / s^7), both axes."""
        return self._cost(4)

    def jerk_cost(self) -> float:
        """Exact int_0^T |d^3 p/dt^3|^2 dt (m^2 / s^5), both axes."""
        return self._cost(3)

    def arc_length(self, nodes: int = 16) -> float:
        """Path length (m) by Gauss-Legendre quadrature of the speed on every segment."""
        tau, w = gauss_legendre_unit(int(nodes))
        dc = np.ascontiguousarray(derivative_coefficients(self.coefficients, 1))  # d/dtau
        if dc.shape[1] < 1 or dc.shape[2] != 2:  # pragma: no cover - a constant / not planar
            speed = np.sqrt((np.matmul(np.vander(tau, max(dc.shape[1], 1), increasing=True),
                                       dc) ** 2).sum(axis=2))
            return float((speed @ w).sum())
        return float(_arc_length_kernel(dc, np.ascontiguousarray(tau), np.ascontiguousarray(w)))

    def _arc_bound(self) -> np.ndarray:
        """(S,) >= the arc length of each segment (max over tau of |dp/dtau|): the exact
        maxima when known, else the cheap Bernstein bound (already computed by max_speed()
        when that ran first)."""
        cache = self.__dict__.setdefault("_unit_max_cache", {})
        peaks = self.__dict__.get("_unit_peak_cache", {})
        if 1 in cache:
            return cache[1]
        if 1 in peaks:
            return peaks[1][2]
        return norm_upper_bound_on_unit_interval(derivative_coefficients(self.coefficients, 1))

    def sample_by_spacing(self, max_spacing_m: float, max_samples: float = 5e6,
                          with_parameters: bool = False):
        """Positions along the curve with arc length <= ``max_spacing_m`` between samples.

        Per segment n_i = ceil(B_i / spacing) equal steps in tau (both ends included),
        B_i >= max over tau of |dp/dtau| (Bernstein bound, so B_i / n_i bounds the arc
        length of a step).  Returns (positions (M, 2) metres, segment index (M,) int), and
        with ``with_parameters`` also tau (M,) of every sample.
        Raises ``ValueError`` if that would take more than ``max_samples`` samples (a
        curve swinging absurdly far; callers treat it as a failed solve).
        """
        if not (max_spacing_m > 0.0 and math.isfinite(max_spacing_m)):
            raise ValueError("max_spacing_m must be finite and > 0")
        steps = np.ceil(self._arc_bound() / max_spacing_m)
        total = float(steps.sum())
        if not (total <= max_samples):
            raise ValueError(f"sampling at {max_spacing_m} m would need {total:.3g} samples")
        xy, seg, tau = _spacing_kernel(np.ascontiguousarray(self.coefficients, dtype=np.float64),
                                       np.ascontiguousarray(steps, dtype=np.float64),
                                       _NO_DURATIONS, _NO_DURATIONS, False)
        if with_parameters:
            return xy, seg, tau
        return xy, seg

    def path_by_spacing(self, max_spacing_m: float, max_samples: float = 5e6
                        ) -> tuple[np.ndarray, np.ndarray]:
        """The samples of :meth:`sample_by_spacing` with every knot once (the first sample
        of every segment after the first, at tau = 0, is the last of the one before at
        tau = 1, up to rounding, and is left out) and their times (s): the knot time plus
        tau times the duration.  Returns (positions (P, 2) metres, times (P,) s); raises
        ``ValueError`` as :meth:`sample_by_spacing`."""
        if not (max_spacing_m > 0.0 and math.isfinite(max_spacing_m)):
            raise ValueError("max_spacing_m must be finite and > 0")
        steps = np.ceil(self._arc_bound() / max_spacing_m)
        total = float(steps.sum())
        if not (total <= max_samples):
            raise ValueError(f"sampling at {max_spacing_m} m would need {total:.3g} samples")
        xy, _seg, times = _spacing_kernel(np.ascontiguousarray(self.coefficients, dtype=np.float64),
                                          np.ascontiguousarray(steps, dtype=np.float64),
                                          np.ascontiguousarray(self.knot_times),
                                          np.ascontiguousarray(self.durations, dtype=np.float64),
                                          True)
        return xy, times
