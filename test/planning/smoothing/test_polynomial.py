"""The piecewise polynomial (planning/smoothing/polynomial.py): exact maxima, sampling in
time and by arc length, exact costs and arc length, cached tables."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biastar_ms_ros.planning.smoothing import bernstein as bern_
from biastar_ms_ros.planning.smoothing import polynomial as poly_
from biastar_ms_ros.planning.smoothing.min_snap.solve import minimum_snap
from biastar_ms_ros.planning.smoothing.polynomial import (
    PiecewisePolynomial,
    max_norm_on_unit_interval,
)
from biastar_ms_ros.planning.trajectory import Limits


LIM = Limits(max_velocity=0.5, max_acceleration=1.0)


ZIGZAG = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [2.0, 1.5], [3.0, 0.0], [4.5, 0.2]])


def _random_walk(n: int, seed: int = 0, step: float = 1.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.uniform(-step, step, (n, 2)), axis=0) + np.array([12.0, -7.0])


def test_root_found_maxima_match_dense_sampling():
    poly = minimum_snap(_random_walk(15, seed=5), LIM)
    tt = np.linspace(0.0, poly.duration_s, 200001)
    v = np.hypot(*poly.evaluate(tt, 1).T).max()
    a = np.hypot(*poly.evaluate(tt, 2).T).max()
    assert poly.max_speed() >= v - 1e-12 and poly.max_speed() == pytest.approx(v, rel=1e-6)
    assert poly.max_acceleration() >= a - 1e-12 and poly.max_acceleration() == pytest.approx(a, rel=1e-6)
    # degenerate polynomials (leading coefficient 0, constant, zero) are handled
    c = np.zeros((3, 4, 2))
    c[0, 1, 0] = 1.0  # p = tau (x)   -> max 1
    c[1, 0, 1] = -2.0  # constant      -> max 2
    assert np.allclose(max_norm_on_unit_interval(c), [1.0, 2.0, 0.0])


def test_sample_by_spacing_bound_holds():
    poly = minimum_snap(_random_walk(10, seed=2), LIM)
    xy, seg = poly.sample_by_spacing(0.03)
    same = seg[1:] == seg[:-1]
    steps = np.hypot(*np.diff(xy, axis=0).T)[same]
    assert steps.max() <= 0.03 + 1e-12
    assert poly.arc_length() == pytest.approx(float(np.hypot(*np.diff(xy, axis=0).T).sum()), rel=1e-3)


def test_sampling_an_absurd_curve_is_refused():
    poly = minimum_snap(ZIGZAG, LIM)
    with pytest.raises(ValueError):
        poly.sample_by_spacing(1e-9, max_samples=1e6)


def test_global_maxima_cache_is_shared_with_time_scaled_copies():
    """max_speed / max_acceleration keep their root-found tau-maxima per coefficient
    array; a time-scaled copy reuses them and still gives the exact scaled maxima."""
    poly = minimum_snap(ZIGZAG, LIM, refine_iterations=0, allow_speedup=False)
    base = PiecewisePolynomial(poly.coefficients, poly.durations, points=poly.points)
    v, a = base.max_speed(), base.max_acceleration()
    assert v == pytest.approx(float(np.max(base.segment_max_speed())), rel=1e-12)
    assert a == pytest.approx(float(np.max(base.segment_max_acceleration())), rel=1e-12)
    fresh = PiecewisePolynomial(poly.coefficients, poly.durations, points=poly.points)
    assert fresh.max_speed() == v and fresh.max_acceleration() == a  # same values, no cache
    for k in (0.5, 1.0, 3.0):
        scaled = fresh.time_scaled(k)
        assert scaled.__dict__["_unit_peak_cache"][1][0] is fresh.__dict__["_unit_peak_cache"][1][0]
        other = PiecewisePolynomial(poly.coefficients, poly.durations * k, points=poly.points)
        assert scaled.max_speed() == pytest.approx(other.max_speed(), rel=1e-12)
        assert scaled.max_acceleration() == pytest.approx(other.max_acceleration(), rel=1e-12)
        assert scaled.max_speed() == pytest.approx(v / k, rel=1e-12)
        assert scaled.max_acceleration() == pytest.approx(a / k ** 2, rel=1e-12)


def _interior_peaks(s: int, order: int, rng, tie: bool) -> np.ndarray:
    """(s, 8, 2) power-basis segments whose d^order/dtau^order has its largest norm
    inside (0, 1), off the 17-point seed grid: x^(order) = h (1 - b (tau - t0)^2) plus a
    small quintic, y^(order) a small cubic; peak heights h within 1e-7 of 1 with ``tie``."""
    P = np.polynomial.Polynomial
    out = np.zeros((s, 8, 2))
    for i in range(s):
        t0 = rng.uniform(0.1, 0.9)
        h = 1.0 + (1e-7 if tie else 0.3) * rng.uniform(-1.0, 1.0)
        qx = h * (1.0 - rng.uniform(0.5, 2.0) * P([-t0, 1.0]) ** 2) + 1e-3 * P(rng.normal(size=6))
        qy = 0.05 * P([-t0, 1.0]) ** 3
        for axis, q in ((0, qx), (1, qy)):
            coef = q.integ(order).coef
            out[i, :coef.shape[0], axis] = coef
    return out


def test_global_maxima_search_equals_every_segment_root_found():
    """The search with a shared best value (only what can beat it is refined) gives the
    maximum of every segment's own root-found maximum where the peaks are inside the
    segments (off the seed grid), also when hundreds of segments peak within 1e-7 of each
    other (a retimed curve at its limits) under different durations; a second call (the
    cached maxima of the segments searched) and a time-scaled copy give the same."""
    rng = np.random.default_rng(7)
    for trial in range(24):
        order = 1 + trial % 2
        s = int(rng.integers(1, 300))
        c = _interior_peaks(s, order, rng, tie=trial % 4 >= 2)
        d = 1.0 + (1e-8 if trial % 4 >= 2 else 0.2) * rng.uniform(-1.0, 1.0, s)
        poly = PiecewisePolynomial(c, d)
        get = poly.max_speed if order == 1 else poly.max_acceleration
        ref = float(np.max(max_norm_on_unit_interval(
            poly_.derivative_coefficients(c, order)) / d ** order))
        grid = np.matmul(bern_.derivative_basis(poly_.PEAK_GRID, order), c)
        top = float((np.hypot(grid[..., 0], grid[..., 1]).max(axis=1) / d ** order).max())
        assert ref > top * (1.0 + 1e-9)  # the largest value is not on the seed grid
        assert get() == pytest.approx(ref, rel=1e-12, abs=0.0)
        assert get() == pytest.approx(ref, rel=1e-12, abs=0.0)  # the cached maxima
        k = float(rng.uniform(0.3, 3.0))
        scaled = poly.time_scaled(k)
        got = scaled.max_speed() if order == 1 else scaled.max_acceleration()
        assert got == pytest.approx(ref / k ** order, rel=1e-12, abs=0.0)


def test_cached_tables_are_not_shared_mutable_state():
    q = poly_.cost_matrix(4)
    q[:] = 0.0  # the caller's copy
    assert np.max(poly_.cost_matrix(4)) > 0.0
    poly = minimum_snap(ZIGZAG, LIM)
    assert poly.snap_cost() > 0.0
    c = np.arange(16.0).reshape(1, 8, 2)
    d = poly_.derivative_coefficients(c, 2)
    d[:] = 0.0
    assert np.array_equal(poly_.derivative_coefficients(c, 2)[0, :, 0],
                          [bern_.falling(j, 2) * 2 * j for j in range(2, 8)])
    assert poly.arc_length() == pytest.approx(poly.arc_length(16), rel=0)
    tau, w = poly_.gauss_legendre_unit(16)
    assert not tau.flags.writeable and not w.flags.writeable
    assert np.sum(w) == pytest.approx(1.0)


def test_sample_matches_evaluate_for_every_derivative():
    """sample() evaluates derivatives 0..3 in one pass; same values as evaluate()."""
    poly = minimum_snap(ZIGZAG, LIM)
    traj = poly.sample(0.05)
    cols = [traj.positions(), traj.velocities(), traj.accelerations(), traj.jerks()]
    for r, got in enumerate(cols):
        want = poly.evaluate(traj.t, r)
        if r == 0:  # the ends are the exact control points
            want[0], want[-1] = poly.points[0], poly.points[-1]
        assert np.array_equal(got, want), r
    assert traj.snap_squared_integral == poly.snap_cost()
    assert traj.jerk_squared_integral == poly.jerk_cost()


def _max_norm_oracle(c: np.ndarray) -> np.ndarray:
    """max over [0, 1] of |p_i| from numpy's polynomial roots of d|p|^2/dtau, one segment at
    a time (independent of the module's kernel), plus the ends."""
    from numpy.polynomial import polynomial as P
    out = []
    for seg in c:
        g = sum(P.polymul(seg[:, d], seg[:, d]) for d in range(seg.shape[1]))
        cand = [0.0, 1.0]
        h = P.polyder(g)
        if np.any(h != 0):
            r = P.polyroots(np.trim_zeros(h, "b"))
            cand += [x.real for x in r if abs(x.imag) < 1e-7 and 0.0 <= x.real <= 1.0]
        out.append(math.sqrt(max(0.0, max(P.polyval(np.array(cand), g)))))
    return np.array(out)


@pytest.mark.parametrize("n", [1, 2, 3, 5, 7, 8])
@pytest.mark.parametrize("scale", [1e-6, 1.0, 1e6])
def test_max_norm_branch_and_bound_matches_the_roots(n, scale):
    """The compiled Bernstein branch and bound against the root-based oracle on random
    polynomials, and never below a dense sampling (it is an attained value that no part of
    [0, 1] exceeds by more than the tolerance)."""
    rng = np.random.default_rng(n)
    c = rng.normal(size=(60, n, 2)) * scale
    got = max_norm_on_unit_interval(c)
    want = _max_norm_oracle(c)
    assert np.allclose(got, want, rtol=1e-12, atol=0.0)
    tau = np.linspace(0.0, 1.0, 4001)
    dense = np.sqrt(np.max(np.sum(np.stack([np.polynomial.polynomial.polyval(tau, c[:, :, d].T)
                                            for d in range(2)]) ** 2, axis=0), axis=1))
    assert np.all(got >= dense * (1 - 1e-12))


def test_max_norm_degenerate_rows_and_bad_input():
    """Rows whose leading coefficients vanish (lower degree), a double root of the derivative,
    constants and zeros; a bad shape or non-finite input is refused."""
    c = np.zeros((5, 8, 2))
    c[0, :3, 0] = np.polynomial.polynomial.polyfromroots([0.25, 0.75])  # (tau-1/4)(tau-3/4)
    c[1, 0, 1] = -2.0  # constant
    c[3, :4, 1] = np.polynomial.polynomial.polyfromroots([0.5, 0.5, 0.5])  # flat at 1/2
    c[4, 7, 0] = 1.0  # tau^7
    got = max_norm_on_unit_interval(c)
    assert np.allclose(got, [3 / 16, 2.0, 0.0, 1 / 8, 1.0], rtol=1e-12, atol=1e-15)
    assert max_norm_on_unit_interval(np.zeros((0, 8, 2))).shape == (0,)
    with pytest.raises(ValueError):
        max_norm_on_unit_interval(np.zeros((3, 8)))
    bad = np.zeros((1, 8, 2))
    bad[0, 3, 0] = np.nan
    with pytest.raises(ValueError):
        max_norm_on_unit_interval(bad)


def _arc_length_oracle(dc: np.ndarray, tau: np.ndarray, w: np.ndarray) -> float:
    """The numpy form of the compiled arc length quadrature."""
    v = np.repeat(dc[:, -1:, :], tau.shape[0], axis=1)
    tt = tau[None, :, None]
    for k in range(dc.shape[1] - 2, -1, -1):
        v *= tt
        v += dc[:, k:k + 1, :]
    speed = np.hypot(v[..., 0], v[..., 1])
    return float((speed @ w).sum())


def test_compiled_costs_and_arc_length_match_the_numpy_forms():
    rng = np.random.default_rng(9)
    for _ in range(200):
        s = int(rng.integers(1, 40))
        c = rng.normal(size=(s, 8, 2)) * 10.0 ** rng.uniform(-2, 2)
        for order in (3, 4):
            q = poly_.cost_matrix(order)
            ref = np.einsum("sjd,jk,skd->s", c, q, c)
            np.testing.assert_allclose(poly_.segment_quadratic_costs(c, q), ref,
                                       rtol=1e-11, atol=1e-13 * np.abs(c).max() ** 2)
        tau, w = poly_.gauss_legendre_unit(16)
        dc = np.ascontiguousarray(poly_.derivative_coefficients(c, 1))
        got = PiecewisePolynomial(c, np.ones(s)).arc_length()
        assert math.isclose(got, _arc_length_oracle(dc, tau, w), rel_tol=1e-13)
    # hand-made: a straight segment p(tau) = (3 tau, 4 tau) has length 5, and its snap is 0
    line = np.zeros((1, 8, 2))
    line[0, 1] = (3.0, 4.0)
    poly = PiecewisePolynomial(line, np.array([2.0]))
    assert math.isclose(poly.arc_length(), 5.0, rel_tol=1e-14) and poly.snap_cost() == 0.0
    with pytest.raises(ValueError, match="coefficients"):
        poly_.segment_quadratic_costs(np.zeros((2, 8, 2)), np.eye(7))
