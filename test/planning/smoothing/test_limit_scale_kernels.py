"""The compiled exact maxima of the limit scale (``PiecewisePolynomial._global_max``: the
derivative coefficients, the sampled peaks and hull bounds, the candidate order and the
search in compiled passes) against the numpy code they replaced, kept here as the
reference with the one-sum-at-a-time peaks kernel it called: the same maxima and the same
cached arrays bit for bit, on random and hostile inputs (1-piece curves, two points,
collinear points, durations of 1e-300 .. 1e300 s whose powers under- or overflow, huge
and tiny coefficients, NaN and inf coefficients, ties between segments)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from biastar_ms_ros.planning.smoothing import polynomial as poly_
from biastar_ms_ros.planning.smoothing.bernstein import power_to_bernstein
from biastar_ms_ros.planning.smoothing.min_snap.solve import minimum_snap
from biastar_ms_ros.planning.smoothing.polynomial import PiecewisePolynomial
from biastar_ms_ros.planning.trajectory import Limits


@njit(cache=False)
def _peaks_reference(dc, basis, bern, sampled, bound):
    """``_peaks_kernel`` before the side-by-side sums (one sum per grid point)."""
    s, n, dim = dc.shape
    for i in range(s):
        top = 0.0
        for q in range(basis.shape[0]):
            acc = 0.0
            for d in range(dim):
                v = 0.0
                for k in range(n):
                    v += basis[q, k] * dc[i, k, d]
                acc += v * v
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


def _global_max_reference(coefficients, durations, order):
    """``_global_max`` (its uncached path) before the compiled pass: (maximum, the cache
    entry (dc, sampled, bound, exact maxima))."""
    with np.errstate(all="ignore"):
        scale = durations ** order
    dc = np.ascontiguousarray(poly_.derivative_coefficients(coefficients, order))
    n = dc.shape[1]
    s = durations.shape[0]
    sampled_unit, bound_unit = np.empty(s), np.empty(s)
    _peaks_reference(dc, poly_._power_grid(poly_.PEAK_GRID, n), power_to_bernstein(n - 1),
                     sampled_unit, bound_unit)
    exact_unit = np.full(s, np.nan)
    scale = np.ascontiguousarray(scale, dtype=np.float64)
    with np.errstate(all="ignore"):
        top = float((sampled_unit / scale).max())
        bound = bound_unit / scale
        cand = np.nonzero(bound >= top * (1.0 - 1e-9))[0]
        cand = np.ascontiguousarray(cand[np.argsort(-bound[cand], kind="stable")], dtype=np.int64)
    try:
        best = float(poly_._global_max_search(dc, cand, scale, bound_unit, exact_unit, top,
                                              power_to_bernstein(2 * (n - 1)), poly_._unit_grid(17),
                                              poly_.MAX_NORM_REL_TOL, poly_._MAX_NORM_DEPTH))
    except ZeroDivisionError as exc:  # a candidate's scale of 0 (an underflowed power)
        best = exc
    return best, (dc, sampled_unit, bound_unit, exact_unit)


def _same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _cases():
    rng = np.random.default_rng(23)
    lim = Limits(max_velocity=0.5, max_acceleration=0.5)
    for k in range(40):  # minimum snap curves, 1 .. 200 segments
        n = int(rng.integers(2, 202 if k % 4 == 0 else 12))
        pts = np.cumsum(rng.uniform(-1.0, 1.0, (n, 2)) * 10.0 ** rng.uniform(-3, 3), axis=0)
        p = minimum_snap(pts, lim, max_segment_length_m=None)
        yield p.coefficients, p.durations
    p = minimum_snap(np.array([[0.0, 0.0], [3.0, 4.0]]), lim, max_segment_length_m=None)
    yield p.coefficients, p.durations  # two points: 1 piece
    p = minimum_snap(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [5.0, 5.0]]), lim,
                     max_segment_length_m=None)
    yield p.coefficients, p.durations  # collinear
    base = p.coefficients
    for dur in (1e-300, 1e-160, 1e-9, 1e6, 1e160, 1e300):  # powers under- / overflow
        yield base, np.full(base.shape[0], dur)
    yield base, np.array([1e-300, 1.0, 1e300])
    for mag in (1e-300, 1e-150, 1e150, 1e300):  # tiny / huge coefficients (overflowing squares)
        yield base * mag, p.durations
    for bad in (np.nan, np.inf, -np.inf):  # a non-finite coefficient in a segment that the
        c = base.copy()                     # finite ones outrank (a non-finite candidate
        c[1, 5, 0] = bad                    # makes the branch and bound halve NaN intervals
        yield c, p.durations                # to its depth limit, old and new: not a case)
    tie = np.repeat(base[1:2], 7, axis=0)  # equal segments: the candidate order by index
    yield tie, np.ones(7)
    yield np.zeros((3, 8, 2)), np.ones(3)  # a constant curve: every maximum 0
    still = base.copy()
    still[-1] = 0.0  # a constant last piece of 1e-300 s: 0 / 0 = NaN (order 2, 3): NaN wins
    yield still, np.array([1.0, 2.0, 1e-300])
    for _ in range(10):  # random power-basis coefficients of any size
        s = int(rng.integers(1, 60))
        yield rng.normal(size=(s, 8, 2)) * 10.0 ** rng.uniform(-5, 5), 10.0 ** rng.uniform(-3, 3, s)


def test_compiled_global_maxima_equal_the_numpy_code_bit_for_bit():
    count = raised = 0
    for c, d in _cases():
        # (not order 3 of the 1e150+ coefficients: their squares overflow and the branch and
        # bound then halves NaN intervals down to its depth limit, 2^60 of them, old and new)
        for order in (1, 2) if np.abs(c[np.isfinite(c)]).max(initial=0.0) > 1e100 else (1, 2, 3):
            ref, entry = _global_max_reference(c, d, order)
            poly = PiecewisePolynomial(c, d)
            try:
                got = poly._global_max(order)
            except ZeroDivisionError as exc:
                got = exc
            if isinstance(ref, ZeroDivisionError):
                assert isinstance(got, ZeroDivisionError)
                raised += 1
            else:
                assert _same(got, ref), (order, got, ref)
            cached = poly.__dict__["_unit_peak_cache"][order]
            for a, b in zip(cached, entry):
                assert _same(a, b)
            count += 1
    assert count > 150 and 0 < raised < 10


def test_time_scaled_copies_and_repeated_calls_give_the_reference_values():
    """The cached path (a time-scaled copy, a second call) is the same pass with the cached
    arrays: the same bits as the reference at the scaled durations."""
    rng = np.random.default_rng(4)
    for c, d in list(_cases())[:20]:
        poly = PiecewisePolynomial(c, d)
        first = (poly.max_speed(), poly.max_acceleration())
        assert (poly.max_speed(), poly.max_acceleration()) == first
        k = float(rng.uniform(0.1, 10.0))
        scaled = poly.time_scaled(k)
        for order in (1, 2):
            ref, _ = _global_max_reference(c, d * k, order)
            assert _same(scaled._global_max(order), ref)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_peaks_kernel_equals_the_one_sum_per_point_kernel(dim):
    rng = np.random.default_rng(dim)
    for n in (1, 5, 6, 7):
        for trial in range(8):
            s = int(rng.integers(1, 40))
            dc = rng.normal(size=(s, n, dim)) * 10.0 ** rng.uniform(-200, 200)
            if trial == 7:
                dc[0, 0, 0] = np.nan
            args = (poly_._power_grid(poly_.PEAK_GRID, n), power_to_bernstein(n - 1))
            want = (np.empty(s), np.empty(s))
            got = (np.empty(s), np.empty(s))
            _peaks_reference(dc, *args, *want)
            poly_._peaks_kernel(dc, *args, *got)
            assert _same(got[0], want[0]) and _same(got[1], want[1])


def test_a_read_only_or_fortran_polynomial_gives_the_same_maxima():
    p = minimum_snap(np.array([[0.0, 0.0], [2.0, 1.0], [3.0, 3.0]]), Limits(0.5, 0.5),
                     max_segment_length_m=None)
    ref = (p.max_speed(), p.max_acceleration())
    c = np.asfortranarray(p.coefficients)
    d = p.durations.copy()
    c.flags.writeable = False
    d.flags.writeable = False
    q = PiecewisePolynomial(c, d)
    assert (q.max_speed(), q.max_acceleration()) == ref
