"""Time allocation of minimum snap (planning/smoothing/min_snap/time_allocation.py): the
speed profiles, the per-segment refinement, the exact limit scale and their compiled
kernels."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biastar_ms_ros.planning.polyline import densify_polyline
from biastar_ms_ros.planning.smoothing import bernstein as bern_
from biastar_ms_ros.planning.smoothing import polynomial as poly_
from biastar_ms_ros.planning.smoothing.min_snap import time_allocation as ta_
from biastar_ms_ros.planning.smoothing.min_snap.solve import minimum_snap, solve_coefficients
from biastar_ms_ros.planning.smoothing.min_snap.solvers import banded as banded_
from biastar_ms_ros.planning.smoothing.min_snap.time_allocation import allocate_segment_times
from biastar_ms_ros.planning.smoothing.polynomial import PiecewisePolynomial
from biastar_ms_ros.planning.smoothing.stop_and_turn import stop_and_turn_trajectory
from biastar_ms_ros.planning.trajectory import Limits

from min_snap_cases import DEGENERATE, LIM, NO_SPLIT, ZIGZAG, assert_constraints, knots, random_walk


@pytest.mark.parametrize("limits", [Limits(0.5, 1.0), Limits(2.0, 0.2), Limits(0.1, 5.0)])
def test_time_scaling_respects_limits_and_one_is_active(limits):
    poly = minimum_snap(ZIGZAG, limits)
    traj = poly.sample(0.002)
    assert traj.speeds().max() <= limits.max_velocity * (1 + 1e-6)
    assert np.hypot(traj.ax, traj.ay).max() <= limits.max_acceleration * (1 + 1e-6)
    v_ratio = poly.max_speed() / limits.max_velocity
    a_ratio = poly.max_acceleration() / limits.max_acceleration
    assert max(v_ratio, a_ratio) == pytest.approx(1.0, abs=1e-9)
    assert v_ratio <= 1 + 1e-9 and a_ratio <= 1 + 1e-9


def test_no_speedup_only_slows_down():
    d = allocate_segment_times(ZIGZAG, LIM)
    generous = Limits(100.0, 100.0)  # the LIM times are far slower than these limits
    poly = minimum_snap(ZIGZAG, generous, durations=d, allow_speedup=False)
    assert poly.info["time_scale"] == pytest.approx(1.0)
    assert np.allclose(poly.durations, d)


def test_coefficients_invariant_under_global_time_scaling():
    t = allocate_segment_times(ZIGZAG, LIM)
    c1, _, _ = solve_coefficients(ZIGZAG, t, "kkt")
    c2, _, _ = solve_coefficients(ZIGZAG, 3.7 * t, "kkt")
    assert np.allclose(c1, c2, rtol=0, atol=1e-9 * np.max(np.abs(c1)))
    p1 = PiecewisePolynomial(c1, t)
    p2 = p1.time_scaled(2.0)
    assert p2.max_speed() == pytest.approx(p1.max_speed() / 2.0)
    assert p2.max_acceleration() == pytest.approx(p1.max_acceleration() / 4.0)


@pytest.mark.parametrize("method", ta_.TIME_ALLOCATIONS)
def test_time_allocation_variants(method):
    t = allocate_segment_times(ZIGZAG, LIM, method)
    assert t.shape == (ZIGZAG.shape[0] - 1,) and np.all(t > 0)
    poly = minimum_snap(ZIGZAG, LIM, time_allocation=method)
    assert_constraints(poly, knots(ZIGZAG))
    with pytest.raises(ValueError):
        allocate_segment_times(ZIGZAG, LIM, "bogus")


def test_neighbour_ratio_limit():
    t = ta_.limit_neighbour_ratio(np.array([10.0, 0.01, 0.01, 10.0, 1.0]), 5.0)
    assert np.allclose(t, [10.0, 2.0, 2.0, 10.0, 2.0])
    assert np.all(t[1:] >= t[:-1] / 5.0 - 1e-12) and np.all(t[:-1] >= t[1:] / 5.0 - 1e-12)
    same = np.array([1.0, 2.0, 3.0])
    assert np.array_equal(ta_.limit_neighbour_ratio(same, 5.0), same)


def test_short_first_segment_stays_near_the_polyline():
    # first critical node one cell (diagonal) from the start, then a long straight
    from scipy.spatial import cKDTree

    pts = np.array([[0.0, 0.0], [0.05, 0.05], [5.0, 0.05], [5.0, 3.0]])
    tree = cKDTree(densify_polyline(pts, 0.005))

    def deviation(poly):
        xy, _ = poly.sample_by_spacing(0.01)
        return float(tree.query(xy)[0].max())

    assert deviation(minimum_snap(pts, LIM)) < 0.1  # default: split + profile + refinement
    old = {"time_allocation": "trapezoid", "refine_iterations": 0, **NO_SPLIT}
    assert deviation(minimum_snap(pts, LIM, **old)) < 1.5
    # documents why the limit exists: raw trapezoid times swing the curve metres away
    assert deviation(minimum_snap(pts, LIM, max_time_ratio=None, **old)) > 5.0


def _straightish(length: float = 8.0, n: int = 9) -> np.ndarray:
    """A long, gently bending polyline (a few degrees at every vertex)."""
    x = np.linspace(0.0, length, n)
    return np.column_stack((x, 0.15 * np.sin(x / length * np.pi)))


def test_straightish_polyline_is_faster_than_stop_and_turn():
    pts = _straightish()
    length = float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))
    stop = stop_and_turn_trajectory(pts, LIM).duration_s
    poly = minimum_snap(pts, LIM)
    # cruise at v_max plus one smooth speed ramp at each end (~ 2 v/a in total)
    ramp = LIM.max_velocity / LIM.max_acceleration
    assert length / LIM.max_velocity < poly.duration_s < length / LIM.max_velocity + 2.5 * ramp
    assert poly.duration_s < 0.85 * stop  # stop-and-turn stops at all 7 bends
    traj = poly.sample(0.002)
    assert traj.speeds().max() <= LIM.max_velocity * (1 + 1e-6)
    assert np.hypot(traj.ax, traj.ay).max() <= LIM.max_acceleration * (1 + 1e-6)
    # the old allocation (rest-to-rest per segment, one global scale) is far slower
    old = minimum_snap(pts, LIM, time_allocation="trapezoid", refine_iterations=0, **NO_SPLIT)
    assert old.duration_s > 1.3 * stop


def _limit_factors_oracle(coeffs: np.ndarray, durations: np.ndarray, limits: Limits) -> np.ndarray:
    """Per-segment factor f_i = max(v_peak / v_max, sqrt(a_peak / a_max)), computed with
    numpy's own polynomial derivatives on the 17-point tau grid the refinement samples
    (the segment alone meets both limits with its time times f_i: v scales with 1/f,
    a with 1/f^2), independent of the module's derivative tables."""
    from numpy.polynomial import polynomial as P
    tau = np.linspace(0.0, 1.0, 17)
    out = []
    for c, t in zip(coeffs, durations):
        v = np.stack([P.polyval(tau, P.polyder(c[:, d], 1)) for d in (0, 1)], axis=1) / t
        a = np.stack([P.polyval(tau, P.polyder(c[:, d], 2)) for d in (0, 1)], axis=1) / t ** 2
        out.append(max(np.hypot(*v.T).max() / limits.max_velocity,
                       np.sqrt(np.hypot(*a.T).max() / limits.max_acceleration)))
    return np.array(out)


def test_refinement_stretches_only_violating_segments():
    pts = knots(ZIGZAG)
    t0 = allocate_segment_times(pts, LIM)
    c0 = banded_.solve_coefficients_banded(pts, t0)
    t0 = t0 * np.median(_limit_factors_oracle(c0, t0, LIM))  # same shape, half violate
    f0 = _limit_factors_oracle(c0, t0, LIM)
    assert np.any(f0 > 1.0) and np.any(f0 < 1.0)  # a meaningful start
    t1, accepted = ta_.refine_segment_times(pts, t0, LIM, iterations=1, max_ratio=None)
    assert accepted == 1
    assert np.allclose(t1, t0 * f0)  # full step: T_i * f_i
    assert np.all(t1[f0 <= 1.0] <= t0[f0 <= 1.0])  # segments within the limits never grow
    assert np.all(t1[f0 > 1.0] > t0[f0 > 1.0])
    # a step is only kept if the duration after one global scale goes down
    def scaled_duration(t):
        poly = PiecewisePolynomial(banded_.solve_coefficients_banded(pts, t), t)
        return poly.duration_s * ta_.limit_time_scale(poly, LIM)
    t3, _ = ta_.refine_segment_times(pts, t0, LIM, iterations=3)
    assert scaled_duration(t3) < 0.95 * scaled_duration(t0)


def test_refined_trajectory_respects_limits_exactly():
    for pts in (ZIGZAG, random_walk(12, seed=8), DEGENERATE["long_and_short"]):
        poly = minimum_snap(pts, LIM)
        unrefined = minimum_snap(pts, LIM, refine_iterations=0)
        assert unrefined.info["refine_iterations"] == 0
        # each of these knot sets has segments the first allocation gets wrong: refining
        # the segment times shortens the limit-scaled trajectory
        assert poly.info["refine_iterations"] >= 1
        assert poly.duration_s < 0.95 * unrefined.duration_s
        v_ratio = poly.max_speed() / LIM.max_velocity
        a_ratio = poly.max_acceleration() / LIM.max_acceleration
        assert max(v_ratio, a_ratio) == pytest.approx(1.0, abs=1e-9)
        tt = np.linspace(0.0, poly.duration_s, 100001)
        assert np.hypot(*poly.evaluate(tt, 1).T).max() <= LIM.max_velocity * (1 + 1e-9)
        assert np.hypot(*poly.evaluate(tt, 2).T).max() <= LIM.max_acceleration * (1 + 1e-9)


def test_given_durations_are_only_scaled_globally():
    pts = knots(ZIGZAG)
    d = allocate_segment_times(pts, LIM) * np.linspace(1.0, 2.0, pts.shape[0] - 1)
    poly = minimum_snap(pts, LIM, durations=d, **NO_SPLIT)
    assert np.allclose(poly.durations / d, poly.info["time_scale"])
    with pytest.raises(ValueError):
        minimum_snap(ZIGZAG, LIM, durations=np.ones(ZIGZAG.shape[0] - 1))  # split: more segments


def _sampled_segment_peaks_oracle(coeffs: np.ndarray,
                                  durations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The numpy form of ``sampled_segment_peaks``."""
    t = np.asarray(durations, dtype=float)
    v = np.matmul(bern_.derivative_basis(poly_.PEAK_GRID, 1), coeffs)  # (S, 17, 2) tau derivatives
    a = np.matmul(bern_.derivative_basis(poly_.PEAK_GRID, 2), coeffs)
    vmax = np.sqrt((v * v).sum(axis=2).max(axis=1)) / t
    amax = np.sqrt((a * a).sum(axis=2).max(axis=1)) / t ** 2
    return vmax, amax


def test_compiled_sampled_peaks_match_the_numpy_reference_and_polyval():
    from numpy.polynomial import polynomial as P
    rng = np.random.default_rng(11)
    tau = np.linspace(0.0, 1.0, poly_.PEAK_GRID)
    for _ in range(200):
        s = int(rng.integers(1, 40))
        c = rng.normal(size=(s, 8, 2)) * 10.0 ** rng.uniform(-3, 3)
        t = 10.0 ** rng.uniform(-2, 1, s)
        v_new, a_new = ta_.sampled_segment_peaks(c, t)
        v_ref, a_ref = _sampled_segment_peaks_oracle(c, t)
        np.testing.assert_allclose(v_new, v_ref, rtol=1e-13, atol=0)
        np.testing.assert_allclose(a_new, a_ref, rtol=1e-13, atol=0)
        k = int(rng.integers(s))  # an independent oracle for one segment: polyval on the grid
        v = np.stack([P.polyval(tau, P.polyder(c[k, :, d], 1)) for d in (0, 1)], axis=1)
        a = np.stack([P.polyval(tau, P.polyder(c[k, :, d], 2)) for d in (0, 1)], axis=1)
        assert math.isclose(v_new[k], np.hypot(*v.T).max() / t[k], rel_tol=1e-12)
        assert math.isclose(a_new[k], np.hypot(*a.T).max() / t[k] ** 2, rel_tol=1e-12)
    with pytest.raises(ValueError, match="coefficients"):
        ta_.sampled_segment_peaks(np.zeros((3, 8, 2)), np.ones(2))


def _reachable_speeds_oracle(v: np.ndarray, ds: np.ndarray, a: float) -> np.ndarray:
    """The Python form of ``reachable_speeds``: the forward and backward passes."""
    vl, dl = np.asarray(v, dtype=float).tolist(), np.asarray(ds, dtype=float).tolist()
    for i in range(len(vl) - 1):
        vl[i + 1] = min(vl[i + 1], math.sqrt(vl[i] * vl[i] + 2.0 * a * dl[i]))
    for i in range(len(vl) - 2, -1, -1):
        vl[i] = min(vl[i], math.sqrt(vl[i + 1] * vl[i + 1] + 2.0 * a * dl[i]))
    return np.array(vl, dtype=float)


def test_compiled_reachable_speeds_match_the_python_passes():
    rng = np.random.default_rng(5)
    for _ in range(300):
        k = int(rng.integers(0, 60))
        caps = rng.uniform(0.0, 2.0, k) * (rng.uniform(size=k) > 0.2)
        ds = rng.exponential(0.3, max(k - 1, 0)) * (rng.uniform(size=max(k - 1, 0)) > 0.1)
        a = float(10.0 ** rng.uniform(-1, 1))
        new = ta_.reachable_speeds(caps, ds, a)
        assert np.array_equal(new, _reachable_speeds_oracle(caps, ds, a))  # bit for bit
        if k > 1:  # the contract itself: within the caps, and reachable both ways
            assert np.all(new <= caps)
            assert np.all(np.abs(np.diff(new ** 2)) <= 2.0 * a * ds * (1 + 1e-12) + 1e-15)
    with pytest.raises(ValueError, match="lengths"):
        ta_.reachable_speeds(np.ones(3), np.ones(3), 1.0)


def test_compiled_wrappers_accept_read_only_arrays():
    rng = np.random.default_rng(2)
    c, t = rng.normal(size=(5, 8, 2)), rng.uniform(0.5, 2.0, 5)
    caps, ds = rng.uniform(0, 1, 6), rng.uniform(0, 1, 5)
    expected = (ta_.sampled_segment_peaks(c, t), ta_.reachable_speeds(caps, ds, 1.0),
                poly_.segment_quadratic_costs(c, poly_.cost_matrix(4)))
    for a in (c, t, caps, ds):
        a.flags.writeable = False
    got = (ta_.sampled_segment_peaks(c, t), ta_.reachable_speeds(caps, ds, 1.0),
           poly_.segment_quadratic_costs(c, poly_.cost_matrix(4)))
    for e, g in zip(expected, got):
        for x, y in zip(np.atleast_2d(e), np.atleast_2d(g)):
            assert np.array_equal(x, y)
    kernel = ta_.sampled_peaks_kernel
    assert kernel.signatures == kernel.signatures[:1]
