"""The compiled time allocation, time refinement and banded solve of minimum snap
(min_snap/timing_kernels.py, solvers/banded.py) against the code they replaced, kept here
as the references: the numpy time allocation and neighbour ratio limit, the Python
refinement loop over ``solve_prepared`` and ``segment_limit_factors``, and the banded
kernel before its band was written out.  Bit for bit, on random and hostile inputs
(1 piece, 2 points, coincident points, huge and tiny distances, bad durations and ratios,
steps rejected until gamma is small, budgets spent between the solves)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from biastar_ms_ros.planning.smoothing.min_snap import time_allocation as ta_
from biastar_ms_ros.planning.smoothing.min_snap import timing_kernels as tk_
from biastar_ms_ros.planning.smoothing.min_snap.solvers import banded as banded_
from biastar_ms_ros.planning.smoothing.errors import MinSnapError
from biastar_ms_ros.planning.trajectory import Limits

from min_snap_cases import DEGENERATE, LIM, ZIGZAG, random_walk


# ---- the references: the code before the compiled passes --------------------------------
def _neighbour_ratio_ref(durations, max_ratio):
    t = np.asarray(durations, dtype=float).copy()
    r = float(max_ratio)
    if not (r >= 1.0) or t.shape[0] < 2 or not (t > 0).all():
        return t
    lr = math.log(r) * np.arange(t.shape[0])
    lt = np.log(t)
    fwd = np.maximum.accumulate(lt + lr) - lr
    bwd = (np.maximum.accumulate((lt - lr)[::-1]) + lr[::-1])[::-1]
    need = np.exp(np.maximum(fwd, bwd))
    return np.where(need > t * (1.0 + 1e-12), need, t)


def _profile_ref(points, limits, max_ratio):
    pts = np.asarray(points, dtype=float)
    lengths = np.hypot(*np.diff(pts, axis=0).T)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = ta_.profile_segment_times(lengths, ta_.cornering_knot_speeds(pts, limits), limits)
    t = np.maximum(t, 1e-9)
    return t if max_ratio is None else _neighbour_ratio_ref(t, max_ratio)


def _objective_ref(prep, t, limits):
    c = banded_.solve_prepared(prep, t)
    f = ta_.segment_limit_factors(c, t, limits)
    if not np.isfinite(f).all() or not (f > 0).all():
        raise MinSnapError("non-finite or zero peaks")
    return float(t.sum() * f.max()), f, c


def _refine_ref(points, durations, limits, iterations=3, max_ratio=5.0, poll=None):
    t = np.asarray(durations, dtype=float).copy()
    if poll is not None:
        poll()
    try:
        prep = banded_.prepare_points(points)
        best, f, c = _objective_ref(prep, t, limits)
    except MinSnapError:
        return t, 0, None
    gamma, accepted = 1.0, 0
    for _ in range(max(0, int(iterations))):
        if poll is not None:
            poll()
        trial = t * f ** gamma
        if max_ratio is not None:
            trial = _neighbour_ratio_ref(trial, max_ratio)
        try:
            value, f_trial, c_trial = _objective_ref(prep, trial, limits)
        except MinSnapError:
            break
        if value < best:
            t, f, best, c = trial, f_trial, value, c_trial
            accepted += 1
        else:
            gamma *= 0.5
    return t, accepted, c


@njit(cache=False)
def _band_entry_ref(diag, coup, i, j):
    bi, a = i // 3, i % 3
    bj, b = j // 3, j % 3
    if bi == bj:
        return diag[bi, a, b]
    if bi == bj + 1:
        return coup[bj, b, a]
    return 0.0


@njit(cache=False)
def _banded_kernel_ref(p, t, k00, k11, k01, k0p, k1p, hinv, out):
    s = t.shape[0]
    mean = 0.0
    for i in range(s):
        mean += t[i]
    mean /= s
    sc = np.empty((s, 3))
    w = np.empty(s)
    for i in range(s):
        tn = t[i] / mean
        sc[i, 0] = tn
        sc[i, 1] = tn * tn
        sc[i, 2] = tn * tn * tn
        w[i] = 1.0 / (sc[i, 2] * sc[i, 2] * tn)
    x = np.zeros((s + 1, 3, 2))
    if s > 1:
        kn = s - 1
        n = 3 * kn
        diag = np.empty((kn, 3, 3))
        coup = np.empty((max(kn - 1, 1), 3, 3))
        rhs = np.empty((n, 2))
        for k in range(kn):
            e, f = k, k + 1
            for a in range(3):
                for b in range(3):
                    diag[k, a, b] = (w[e] * sc[e, a] * sc[e, b] * k11[a, b]
                                     + w[f] * sc[f, a] * sc[f, b] * k00[a, b])
                    if k < kn - 1:
                        coup[k, a, b] = w[f] * sc[f, a] * sc[f, b] * k01[a, b]
                for ax in range(2):
                    g = (w[e] * sc[e, a] * k1p[a, 1] * (p[e + 1, ax] - p[e, ax])
                         + w[f] * sc[f, a] * k0p[a, 1] * (p[f + 1, ax] - p[f, ax]))
                    rhs[3 * k + a, ax] = -g
        scale = np.empty(n)
        for i in range(n):
            scale[i] = 1.0 / math.sqrt(diag[i // 3, i % 3, i % 3])
        band = 5
        low = np.zeros((n, band + 1))
        for i in range(n):
            for j in range(max(0, i - band), i + 1):
                acc = _band_entry_ref(diag, coup, i, j) * scale[i] * scale[j]
                for q in range(max(0, i - band), j):
                    acc -= low[i, i - q] * low[j, j - q]
                if i == j:
                    if not acc > 0.0:
                        return i + 1
                    low[i, 0] = math.sqrt(acc)
                else:
                    low[i, i - j] = acc / low[j, 0]
        y = np.empty((n, 2))
        for ax in range(2):
            for i in range(n):
                acc = rhs[i, ax] * scale[i]
                for q in range(max(0, i - band), i):
                    acc -= low[i, i - q] * y[q, ax]
                y[i, ax] = acc / low[i, 0]
            for i in range(n - 1, -1, -1):
                acc = y[i, ax]
                for q in range(i + 1, min(n, i + band + 1)):
                    acc -= low[q, q - i] * y[q, ax]
                y[i, ax] = acc / low[i, 0]
            for i in range(n):
                x[i // 3 + 1, i % 3, ax] = y[i, ax] * scale[i]
    d = np.empty(8)
    for i in range(s):
        for ax in range(2):
            d[0] = 0.0
            d[4] = p[i + 1, ax] - p[i, ax]
            for a in range(3):
                d[1 + a] = sc[i, a] * x[i, a, ax]
                d[5 + a] = sc[i, a] * x[i + 1, a, ax]
            for r in range(8):
                acc = 0.0
                for q in range(8):
                    acc += hinv[r, q] * d[q]
                out[i, r, ax] = acc
            out[i, 0, ax] += p[i, ax]
    return 0


def _banded(kernel, points, t):
    _, _, p = banded_.prepare_points(points)
    out = np.full((t.shape[0], 8, 2), np.nan)
    info = kernel(p, np.ascontiguousarray(t, dtype=np.float64), banded_._K00, banded_._K11,
                  banded_._K01, banded_._K0P, banded_._K1P, banded_._HERMITE_INV, out)
    return info, out


# ---- the cases ---------------------------------------------------------------------------
def _point_sets():
    """(name, points) of random walks of 2-200 points at scales 1e-4 .. 1e5 m and offsets up
    to 1e6 m, the shared degenerate sets and zigzags with coincident points."""
    rng = np.random.default_rng(23)
    out = [("zigzag", ZIGZAG), ("two points", ZIGZAG[:2]), ("three points", ZIGZAG[:3])]
    out += [(name, pts) for name, pts in DEGENERATE.items()]
    out.append(("coincident", np.repeat(ZIGZAG, 2, axis=0)))
    out.append(("coincident end", np.vstack((ZIGZAG, ZIGZAG[-1:]))))
    for k in range(40):
        n = int(rng.integers(2, 200))
        step = 10.0 ** rng.uniform(-4, 5)
        offset = rng.uniform(-1e6, 1e6, 2) * (k % 3 == 0)
        out.append((f"walk {k}", random_walk(n, seed=k, step=step) + offset))
    return out


POINTS = _point_sets()
LIMITS = [LIM, Limits(2.0, 0.2), Limits(0.1, 5.0), Limits(1e3, 1e-3)]


def _same(a, b):
    """Equal bit for bit (NaN where NaN), shapes included."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and np.array_equal(a.view(np.uint64) if a.dtype == float else a,
                                                 b.view(np.uint64) if b.dtype == float else b)


def test_pairwise_sum_is_numpys_sum_bit_for_bit():
    rng = np.random.default_rng(3)
    for n in list(range(0, 300)) + [511, 512, 513, 1024, 1031, 4096, 5000, 8191, 8193, 20011]:
        a = rng.uniform(0.0, 1.0, n) * 10.0 ** rng.uniform(-12, 12, n)
        assert _same(tk_.pairwise_sum(a), a.sum()), n


def test_numpy_semantics_helpers():
    nan = float("nan")
    for a, b in [(1.0, 2.0), (2.0, 1.0), (nan, 1.0), (1.0, nan), (-0.0, 0.0), (0.0, -0.0)]:
        assert _same(tk_.np_max(a, b), np.maximum(a, b)) or (a == b == 0.0)
        assert _same(tk_.np_min(a, b), np.minimum(a, b)) or (a == b == 0.0)
    rng = np.random.default_rng(4)
    x = np.concatenate((rng.uniform(0, 3, 4000), np.exp(rng.uniform(-40, 40, 4000))))
    for g in (1.0, 0.5, 0.25, 0.125, 2.0, 1.5):
        assert _same(np.array([tk_.np_power(v, g) for v in x]), x ** g), g


@pytest.mark.parametrize("ratio", [5.0, 1.0, 1.5, 1e300, float("inf"), 0.5, float("nan")])
def test_neighbour_ratio_limit_is_the_numpy_one(ratio):
    rng = np.random.default_rng(5)
    cases = [np.array([10.0, 0.01, 0.01, 10.0, 1.0]), np.ones(1), np.ones(0), np.ones(7),
             np.array([1.0, 0.0, 3.0]), np.array([1.0, -1.0]), np.array([1.0, np.nan, 2.0]),
             np.array([1e-300, 1e300, 1e-300]), np.array([np.inf, 1.0, 1.0])]
    cases += [10.0 ** rng.uniform(-9, 6, int(rng.integers(2, 300))) for _ in range(60)]
    for t in cases:
        with np.errstate(all="ignore"):
            ref = _neighbour_ratio_ref(t, ratio)
        got = ta_.limit_neighbour_ratio(t, ratio)
        assert _same(got, ref), (t, ratio)
        assert got is not t


@pytest.mark.parametrize("limits", LIMITS)
@pytest.mark.parametrize("max_ratio", [5.0, None, 1.0, 0.5])
def test_profile_allocation_is_the_numpy_one(limits, max_ratio):
    for name, pts in POINTS:
        ref = _profile_ref(pts, limits, max_ratio)
        got = ta_.allocate_segment_times(pts, limits, "profile", max_ratio)
        assert _same(got, ref), name
    assert ta_.allocate_segment_times(ZIGZAG[:1], limits).shape == (0,)


@pytest.mark.parametrize("limits", LIMITS[:3])
def test_banded_kernel_is_the_generic_band_loop_bit_for_bit(limits):
    rng = np.random.default_rng(6)
    for name, pts in POINTS:
        t = ta_.allocate_segment_times(pts, limits)
        for times in (t, t * rng.uniform(0.2, 5.0, t.shape[0]), np.full(t.shape, 1e-6)):
            info_ref, ref = _banded(_banded_kernel_ref, pts, times)
            info, got = _banded(banded_._banded_kernel, pts, times)
            assert info == info_ref, name
            if info == 0:
                assert _same(got, ref), name


def _banded_outcome(kernel, points, t):
    """(0, coefficients) of a solve that succeeds, else ('failed', None): not positive
    definite, non-finite coefficients (what ``solve_prepared`` rejects) or, with the old
    kernel's numba default error model, ``ZeroDivisionError``."""
    try:
        info, out = _banded(kernel, points, t)
    except ZeroDivisionError:
        return "failed", None
    return (0, out) if info == 0 and np.isfinite(out).all() else ("failed", None)


def test_banded_kernel_fails_where_the_old_one_failed_on_absurd_durations():
    rng = np.random.default_rng(8)
    outcomes = set()
    for k in range(300):
        pts = random_walk(int(rng.integers(2, 30)), seed=k)
        t = 10.0 ** rng.uniform(-12 * (k % 4), 12 * (k % 4), pts.shape[0] - 1)
        info_ref, ref = _banded_outcome(_banded_kernel_ref, pts, t)
        info, got = _banded_outcome(banded_._banded_kernel, pts, t)
        assert info == info_ref, k
        if info == 0:
            assert _same(got, ref), k
        outcomes.add(info)
    assert outcomes == {0, "failed"}
    t = np.ones(5)
    t[2] = 1e-60  # tn^-7 overflows: a failed minor or non-finite values, never an exception
    with pytest.raises(MinSnapError):
        banded_.solve_coefficients_banded(random_walk(6), t)


def _refine_cases():
    rng = np.random.default_rng(7)
    for name, pts in POINTS:
        if pts.shape[0] < 2 or (np.diff(pts, axis=0) == 0).all(axis=1).any():
            continue  # (coincident points: minimum_snap merges them first)
        t = ta_.allocate_segment_times(pts, LIM)
        yield name, pts, t
        yield name + " jittered", pts, t * rng.uniform(0.1, 10.0, t.shape[0])


@pytest.mark.parametrize("limits", LIMITS)
@pytest.mark.parametrize("iterations,max_ratio", [(3, 5.0), (8, 5.0), (3, None), (6, 1.2), (0, 5.0)])
def test_refinement_is_the_python_loop_bit_for_bit(limits, iterations, max_ratio):
    gammas = set()
    for name, pts, t in _refine_cases():
        ref = _refine_ref(pts, t, limits, iterations, max_ratio)
        got = ta_.refine_segment_times(pts, t, limits, iterations, max_ratio,
                                       return_coefficients=True)
        assert _same(got[0], ref[0]) and got[1] == ref[1], name
        assert (got[2] is None) == (ref[2] is None), name
        if ref[2] is not None:
            assert _same(got[2], ref[2]), name
        gammas.add(iterations - ref[1])
        short = ta_.refine_segment_times(pts, t, limits, iterations, max_ratio)
        assert len(short) == 2 and _same(short[0], ref[0]) and short[1] == ref[1]
    assert iterations == 0 or len(gammas) > 1  # some steps were rejected: gamma halved


def test_refinement_with_bad_durations_or_points_is_the_python_loop():
    pts = random_walk(12, seed=2)
    t = ta_.allocate_segment_times(pts, LIM)
    bad = [t[:-1], np.r_[t[:-1], np.nan], np.r_[t[:-1], np.inf], np.r_[t[:-1], 0.0],
           np.r_[t[:-1], -1.0], np.r_[t[:-1], 1e-300], t * 1e300, t * 1e-300, t[:0]]
    for times in bad:
        ref = _refine_ref(pts, times, LIM)
        got = ta_.refine_segment_times(pts, times, LIM, return_coefficients=True)
        assert _same(got[0], ref[0]) and got[1] == ref[1]
        assert (got[2] is None) == (ref[2] is None)
        if ref[2] is not None:
            assert _same(got[2], ref[2])
        if times.shape == t.shape and times[-1] == 1e-300:  # no solve: the times unchanged
            assert got[1] == 0 and got[2] is None and _same(got[0], times)
    with pytest.raises(ValueError):  # non-finite points: as_points' error, as before
        ta_.refine_segment_times(np.array([[0.0, 0.0], [np.nan, 1.0]]), np.ones(1), LIM)


class _Spent(Exception):
    pass


@pytest.mark.parametrize("stop_at", [1, 2, 3, 4])
def test_a_budget_spent_between_the_solves_stops_the_same_way(stop_at):
    pts = random_walk(40, seed=3)
    t = ta_.allocate_segment_times(pts, LIM)
    counts = []
    for refine in (_refine_ref, ta_.refine_segment_times):
        calls = []

        def poll():
            calls.append(1)
            if len(calls) == stop_at:
                raise _Spent

        with pytest.raises(_Spent):
            refine(pts, t, LIM, 3, 5.0, poll=poll)
        counts.append(len(calls))
    assert counts == [stop_at, stop_at]


@njit(cache=False, error_model="numpy")
def _sampled_peaks_ref(c, t, bv, ba, vmax, amax):
    """The sampled peaks kernel before its grid points were accumulated side by side."""
    for s in range(c.shape[0]):
        bestv = -1.0
        besta = -1.0
        for g in range(bv.shape[0]):
            vx = 0.0
            vy = 0.0
            ax = 0.0
            ay = 0.0
            for j in range(c.shape[1]):
                vx += bv[g, j] * c[s, j, 0]
                vy += bv[g, j] * c[s, j, 1]
                ax += ba[g, j] * c[s, j, 0]
                ay += ba[g, j] * c[s, j, 1]
            qv = vx * vx + vy * vy
            qa = ax * ax + ay * ay
            if qv > bestv or qv != qv:
                bestv = qv
            if qa > besta or qa != qa:
                besta = qa
        vmax[s] = math.sqrt(bestv) / t[s]
        amax[s] = math.sqrt(besta) / (t[s] * t[s])


def test_sampled_peaks_are_the_grid_by_grid_loop_bit_for_bit():
    rng = np.random.default_rng(10)
    for k in range(400):
        s = int(rng.integers(0, 60))
        c = rng.normal(size=(s, 8, 2)) * 10.0 ** rng.uniform(-8, 8, (s, 1, 1))
        t = 10.0 ** rng.uniform(-4, 4, s)
        if s and k % 7 == 0:  # NaN, inf and zero durations: the same values as before
            c[rng.integers(s), rng.integers(8), rng.integers(2)] = (np.nan, np.inf)[k % 2]
            t[rng.integers(s)] = 0.0
        out = [np.empty(s) for _ in range(4)]
        tk_.sampled_peaks_kernel(c, t, tk_.PEAK_BASIS_V, tk_.PEAK_BASIS_A, out[0], out[1])
        _sampled_peaks_ref(c, t, tk_.PEAK_BASIS_V, tk_.PEAK_BASIS_A, out[2], out[3])
        assert _same(out[0], out[2]) and _same(out[1], out[3]), k
