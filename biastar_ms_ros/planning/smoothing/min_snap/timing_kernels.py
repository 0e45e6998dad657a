"""The compiled passes of minimum snap's time allocation and time refinement.

:mod:`.time_allocation` validates its inputs once and calls these; each one repeats the
numpy code it replaced operation for operation, in the same order, so the results are the
same bits (``test_timing_kernels.py`` compares them with that numpy code):

* numpy's semantics where they matter: ``np.maximum`` / ``np.minimum`` / ``np.clip``
  propagate NaN (:func:`np_max`, :func:`np_min`), ``x ** g`` is ``sqrt`` for g = 0.5 and
  ``x * x`` for g = 2 (:func:`np_power`), ``ndarray.sum`` adds pairwise in blocks of 8
  (:func:`pairwise_sum`);
* the transcendental functions (``log``, ``exp``, ``acos``, ``cos``, ``hypot``, ``pow``,
  ``sqrt``) are libm's, the ones numpy's float64 loops call on this platform (x86-64 without
  AVX-512: numpy has no SIMD float64 versions of them there; with AVX-512 numpy's own
  ``exp`` / ``log`` could differ from libm by an ulp, and so could these kernels' results
  from the numpy code's).

Divisions follow numpy too (``error_model='numpy'``: x / 0 is inf or NaN, not an error), here
and in the banded solve they call: a kernel compiled first as another kernel's callee keeps
that caller's error model for every later call too, so one model for all of them keeps the
results independent of which one was compiled first.  Units: metres, seconds, m/s, m/s^2.  Contracts (shapes, finiteness) are
the callers'.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..bernstein import derivative_basis
from ..polynomial import PEAK_GRID
from .solvers.banded import _HERMITE_INV, _K00, _K01, _K0P, _K11, _K1P, _banded_kernel

#: The neighbour ratio limit raises a duration only when the need exceeds it by more.
RAISE_MARGIN = 1.0 + 1e-12

#: (PEAK_GRID, 8) tau-derivative bases of order 1 and 2 of the sampled peaks
#: (:func:`~..bernstein.derivative_basis`; constants of the compiled code).
PEAK_BASIS_V = np.ascontiguousarray(derivative_basis(PEAK_GRID, 1))
PEAK_BASIS_A = np.ascontiguousarray(derivative_basis(PEAK_GRID, 2))

#: Status codes of :func:`refine_objective_kernel` / :func:`refine_trial_kernel`.
OK, BAD_DURATIONS, NOT_POSITIVE_DEFINITE, NON_FINITE_COEFFICIENTS, BAD_PEAKS = 0, 1, 2, 3, 4


@njit(cache=True, nogil=True, inline="always")
def np_max(a, b):
    """``np.maximum(a, b)`` for two floats: NaN when either is NaN."""
    if a >= b or a != a:
        return a
    return b


@njit(cache=True, nogil=True, inline="always")
def np_min(a, b):
    """``np.minimum(a, b)`` for two floats: NaN when either is NaN."""
    if a <= b or a != a:
        return a
    return b


@njit(cache=True, nogil=True, inline="always")
def np_power(x, g):
    """``x ** g`` of a float64 array with a scalar exponent, as numpy computes it: ``sqrt``
    for g = 0.5, ``x * x`` for g = 2, libm's ``pow`` otherwise."""
    if g == 0.5:
        return math.sqrt(x)
    if g == 2.0:
        return x * x
    return x ** g


@njit(cache=True, nogil=True)
def _pairwise_block(a, lo, n):
    """numpy's pairwise summation of a[lo:lo + n] for n <= 128 (``pairwise_sum`` of its
    float loops): sequential below 8 elements, else 8 running sums and the rest."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    m = n - n % 8
    i = 8
    while i < m:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True, nogil=True)
def pairwise_sum(a):
    """``a.sum()`` of a 1-D C-contiguous float64 array, bit for bit: the identity 0 plus
    numpy's pairwise sum, whose ranges above 128 elements are split in two halves (the first
    a multiple of 8) and summed left + right.  The recursion runs on explicit stacks (a
    recursive kernel does not load from numba's cache)."""
    n = a.shape[0]
    if n <= 128:
        return 0.0 + _pairwise_block(a, 0, n)
    los = np.empty(128, dtype=np.int64)  # the ranges still open: start, length, state
    lens = np.empty(128, dtype=np.int64)
    state = np.empty(128, dtype=np.int64)  # 0: left half next, 1: right half next, 2: add
    vals = np.empty(128)  # the sums of the finished halves
    top, nv = 0, 0
    los[0], lens[0], state[0] = 0, n, 0
    while top >= 0:
        lo, m = los[top], lens[top]
        if m <= 128:
            vals[nv] = _pairwise_block(a, lo, m)
            nv += 1
            top -= 1
            continue
        half = m // 2
        half -= half % 8
        if state[top] == 0:
            state[top] = 1
            top += 1
            los[top], lens[top], state[top] = lo, half, 0
        elif state[top] == 1:
            state[top] = 2
            top += 1
            los[top], lens[top], state[top] = lo + half, m - half, 0
        else:
            nv -= 1
            vals[nv - 1] = vals[nv - 1] + vals[nv]
            top -= 1
    return 0.0 + vals[0]


@njit(cache=True, nogil=True, error_model="numpy")
def neighbour_ratio_kernel(t, r, fwd):
    """:func:`~.time_allocation.limit_neighbour_ratio` in place on t (S,): T_i raised to
    max_j T_j / r^|i - j| (in log space, two running maxima) where that exceeds it by more
    than :data:`RAISE_MARGIN`; nothing when r < 1 (or NaN), S < 2 or a T_i <= 0 (or NaN).
    fwd (S,) is work space."""
    n = t.shape[0]
    if not (r >= 1.0) or n < 2:
        return
    for i in range(n):
        if not (t[i] > 0.0):
            return
    lr = math.log(r)
    acc = 0.0
    for i in range(n):  # running max of log T_j + j log r
        x = math.log(t[i]) + lr * i
        acc = x if i == 0 else np_max(acc, x)
        fwd[i] = acc - lr * i
    acc = 0.0
    for i in range(n - 1, -1, -1):  # running max of log T_j - j log r from the end
        x = math.log(t[i]) - lr * i
        acc = x if i == n - 1 else np_max(acc, x)
        need = math.exp(np_max(fwd[i], acc + lr * i))
        if need > t[i] * RAISE_MARGIN:
            t[i] = need


@njit(cache=True, nogil=True)
def reachable_speeds_kernel(v, ds, a):
    """In place on v (K,); ds (K-1,), a > 0 (contract checked by
    :func:`~.time_allocation.reachable_speeds`)."""
    k = v.shape[0]
    for i in range(k - 1):
        v[i + 1] = min(v[i + 1], math.sqrt(v[i] * v[i] + 2.0 * a * ds[i]))
    for i in range(k - 2, -1, -1):
        v[i] = min(v[i], math.sqrt(v[i + 1] * v[i + 1] + 2.0 * a * ds[i]))


@njit(cache=True, nogil=True, error_model="numpy")
def profile_times_kernel(pts, vmax, amax, turn_fraction, ratio, use_ratio, out, work):
    """The ``'profile'`` time allocation of :func:`~.time_allocation.allocate_segment_times`
    into out (S,) for control points pts (S+1, 2) (finite, C-contiguous): the cornering
    vertex speeds (:func:`~.time_allocation.cornering_knot_speeds`), the trapezoidal profile
    through them (:func:`~.time_allocation.profile_segment_times`), at least 1e-9 s each,
    then the neighbour ratio limit when ``use_ratio``.  work (2 S + 1,) is work space."""
    k = pts.shape[0]
    s = k - 1
    lengths = work[:s]
    v = work[s:s + k]
    for i in range(s):
        lengths[i] = math.hypot(pts[i + 1, 0] - pts[i, 0], pts[i + 1, 1] - pts[i, 1])
    for i in range(k):
        v[i] = 0.0
    if k >= 3:
        for i in range(k - 2):
            h0, h1 = lengths[i], lengths[i + 1]
            ux0 = (pts[i + 1, 0] - pts[i, 0]) / h0
            uy0 = (pts[i + 1, 1] - pts[i, 1]) / h0
            ux1 = (pts[i + 2, 0] - pts[i + 1, 0]) / h1
            uy1 = (pts[i + 2, 1] - pts[i + 1, 1]) / h1
            cos = (0.0 + ux0 * ux1) + uy0 * uy1
            theta = math.acos(np_min(np_max(cos, -1.0), 1.0))
            d = turn_fraction * np_min(h0, h1)
            lateral = math.sqrt(amax * d / np_max(theta, 1e-12))
            half = math.cos(0.5 * theta)
            v[i + 1] = np_min(np_min(vmax, lateral), vmax * (half * half))
        reachable_speeds_kernel(v, lengths, amax)
    for i in range(s):
        length = np_max(lengths[i], 0.0)
        v0, v1 = v[i], v[i + 1]
        peak = np_min(vmax, math.sqrt(amax * length + 0.5 * (v0 * v0 + v1 * v1)))
        peak = np_max(peak, np_max(v0, v1))
        ramp = (peak * peak - 0.5 * (v0 * v0 + v1 * v1)) / amax
        cruise = np_max(length - ramp, 0.0) / peak if peak > 0.0 else 0.0
        out[i] = np_max((2.0 * peak - v0 - v1) / amax + cruise, 1e-9)
    if use_ratio:
        neighbour_ratio_kernel(out, ratio, work[:s])


@njit(cache=True, nogil=True, error_model="numpy")
def sampled_peaks_kernel(c, t, bv, ba, vmax, amax):
    """Contract (checked by :func:`~.time_allocation.sampled_segment_peaks`): c (S, 8, 2),
    t (S,), bv and ba (G, 8) bases, vmax and amax (S,) outputs, all C-contiguous float64.
    vmax[s] = sqrt(max_g |bv[g] @ c[s]|^2) / t[s], amax[s] likewise with ba over t[s]^2 (the
    basis products summed in coefficient order, like the matmul they replace).  The G grid
    points are accumulated side by side (coefficient j outermost: independent sums the CPU
    overlaps), each in the same order, then maximised in grid order."""
    s_count, n = c.shape[0], c.shape[1]
    g_count = bv.shape[0]
    bvt = np.ascontiguousarray(bv.T)
    bat = np.ascontiguousarray(ba.T)
    vx = np.empty(g_count)
    vy = np.empty(g_count)
    ax = np.empty(g_count)
    ay = np.empty(g_count)
    for s in range(s_count):
        for g in range(g_count):
            vx[g] = 0.0
            vy[g] = 0.0
            ax[g] = 0.0
            ay[g] = 0.0
        for j in range(n):
            c0 = c[s, j, 0]
            c1 = c[s, j, 1]
            for g in range(g_count):
                vx[g] += bvt[j, g] * c0
                vy[g] += bvt[j, g] * c1
                ax[g] += bat[j, g] * c0
                ay[g] += bat[j, g] * c1
        bestv = -1.0
        besta = -1.0
        for g in range(g_count):
            qv = vx[g] * vx[g] + vy[g] * vy[g]
            qa = ax[g] * ax[g] + ay[g] * ay[g]
            if qv > bestv or qv != qv:
                bestv = qv
            if qa > besta or qa != qa:
                besta = qa
        vmax[s] = math.sqrt(bestv) / t[s]
        amax[s] = math.sqrt(besta) / (t[s] * t[s])


@njit(cache=True, nogil=True, error_model="numpy")
def refine_objective_kernel(p, origin, t, vlim, alim, c, vpk, apk, f):
    """One objective of the time refinement (:func:`~.time_allocation._refine_objective`)
    at durations t (S,) s: the banded solve into c (S, 8, 2) (p (S+1, 2) the control
    points minus ``origin`` (2,), :func:`~.solvers.banded.prepare_points`), the sampled
    peaks vpk, apk (S,) (:data:`PEAK_BASIS_V`, :data:`PEAK_BASIS_A`) and
    the factors f (S,) = max(vpk / vlim, sqrt(apk / alim)).  Returns (status, sum(t) *
    max(f)): status :data:`OK`, or why :func:`~.solvers.banded.solve_prepared` /
    :func:`~.time_allocation._refine_objective` would raise (the value is then 0)."""
    s = t.shape[0]
    for i in range(s):
        if not (t[i] > 0.0) or not math.isfinite(t[i]):
            return BAD_DURATIONS, 0.0
    if _banded_kernel(p, t, _K00, _K11, _K01, _K0P, _K1P, _HERMITE_INV, c) > 0:
        return NOT_POSITIVE_DEFINITE, 0.0
    for i in range(s):
        c[i, 0, 0] += origin[0]
        c[i, 0, 1] += origin[1]
    for i in range(s):
        for j in range(c.shape[1]):
            if not (math.isfinite(c[i, j, 0]) and math.isfinite(c[i, j, 1])):
                return NON_FINITE_COEFFICIENTS, 0.0
    sampled_peaks_kernel(c, t, PEAK_BASIS_V, PEAK_BASIS_A, vpk, apk)
    top = 0.0
    for i in range(s):
        fi = np_max(vpk[i] / vlim, math.sqrt(apk[i] / alim))
        if not (math.isfinite(fi) and fi > 0.0):
            return BAD_PEAKS, 0.0
        f[i] = fi
        top = fi if i == 0 else max(top, fi)
    return OK, pairwise_sum(t) * top


@njit(cache=True, nogil=True, error_model="numpy")
def refine_trial_kernel(p, origin, t, f, gamma, ratio, use_ratio, vlim, alim, trial, c, vpk, apk,
                        f_trial, work):
    """One trial step of the time refinement: trial (S,) = t * f ** gamma, then the
    neighbour ratio limit when ``use_ratio`` (work (S,) work space), then
    :func:`refine_objective_kernel` at trial (into c, vpk, apk, f_trial)."""
    for i in range(t.shape[0]):
        trial[i] = t[i] * np_power(f[i], gamma)
    if use_ratio:
        neighbour_ratio_kernel(trial, ratio, work)
    return refine_objective_kernel(p, origin, trial, vlim, alim, c, vpk, apk, f_trial)
