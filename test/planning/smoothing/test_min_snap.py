"""Tests for biastar_ms_ros.planning.smoothing: the paper's minimum snap (eq. 11-18), its QP,
backend, banded solve and time allocation, and the safety wrapper (smooth_safe)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from biastar_ms_ros.planning.metrics import trajectory_metrics
from biastar_ms_ros.planning.polyline import densify_polyline, remove_duplicate_points
from biastar_ms_ros.planning.smoothing import banded as banded_
from biastar_ms_ros.planning.smoothing import min_snap as min_snap_
from biastar_ms_ros.planning.smoothing import osqp_backend as backend_
from biastar_ms_ros.planning.smoothing import polynomial as poly_
from biastar_ms_ros.planning.smoothing import time_allocation as ta_
from biastar_ms_ros.planning.smoothing.min_snap import (
    add_extra_control_points,
    minimum_snap,
    solve_coefficients,
)
from biastar_ms_ros.planning.smoothing.osqp_backend import QpBackend, osqp_settings
from biastar_ms_ros.planning.smoothing.polynomial import PiecewisePolynomial, max_norm_on_unit_interval
from biastar_ms_ros.planning.smoothing.qp import (
    MinimumSnapSolver,
    MinSnapError,
    constraint_errors,
    minimum_snap_qp,
)
from biastar_ms_ros.planning.smoothing.safe import smooth_safe
from biastar_ms_ros.planning.smoothing.stop_and_turn import stop_and_turn_trajectory
from biastar_ms_ros.planning.smoothing.time_allocation import allocate_segment_times
from biastar_ms_ros.planning.trajectory import Limits

LIM = Limits(max_velocity=0.5, max_acceleration=1.0)
#: The old pipeline: no splitting of long segments (keeps the knots == the input points).
NO_SPLIT = {"max_segment_length_m": None}
ZIGZAG = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [2.0, 1.5], [3.0, 0.0], [4.5, 0.2]])


def _random_walk(n: int, seed: int = 0, step: float = 1.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.uniform(-step, step, (n, 2)), axis=0) + np.array([12.0, -7.0])


def _knots(points: np.ndarray, limits: Limits = LIM) -> np.ndarray:
    """The control points minimum_snap uses by default, by the documented rule written out
    here (not the module's own helpers): consecutive points closer than
    MIN_SEGMENT_LENGTH_M merged (start and goal kept), then every segment longer than
    L = max(v_max^2 / a_max, path length / MAX_SPLIT_SEGMENTS) cut into ceil(d / L) equal
    pieces."""
    eps = min_snap_.MIN_SEGMENT_LENGTH_M
    pts = [tuple(map(float, p)) for p in np.asarray(points, dtype=float)]
    kept = [pts[0]]
    for p in pts[1:]:
        if math.dist(p, kept[-1]) > eps:
            kept.append(p)
    if len(kept) > 1 and kept[-1] != pts[-1] and math.dist(pts[-1], kept[-1]) <= eps:
        kept[-1] = pts[-1]
    total = sum(math.dist(a, b) for a, b in zip(kept, kept[1:]))
    piece = max(limits.max_velocity ** 2 / limits.max_acceleration,
                total / min_snap_.MAX_SPLIT_SEGMENTS)
    out = []
    for a, b in zip(kept, kept[1:]):
        n = max(1, math.ceil(math.dist(a, b) / piece - 1e-9))
        out += [(a[0] + k / n * (b[0] - a[0]), a[1] + k / n * (b[1] - a[1])) for k in range(n)]
    out.append(kept[-1])
    return np.array(out, dtype=float).reshape(-1, 2)


def _assert_contains_in_order(knots: np.ndarray, points: np.ndarray) -> None:
    """Every point of ``points`` is (exactly) one of ``knots``, in the same order."""
    j = 0
    for p in points:
        while j < len(knots) and not np.array_equal(knots[j], p):
            j += 1
        assert j < len(knots), f"{p} missing from the knots"


def _assert_constraints(poly: PiecewisePolynomial, points: np.ndarray, rel: float = 1e-6) -> None:
    err = constraint_errors(poly.coefficients, poly.durations, points)
    span = max(1.0, float(np.max(np.abs(points - points[0]))))
    assert err["position"] <= 1e-9 * span
    for r in range(3):
        assert err["continuity"][r] <= rel * err["scale"][r] + 1e-12, (r, err)
        assert err["ends"][r] <= rel * err["scale"][r] + 1e-12, (r, err)


# ---------------------------------------------------------------------------------------
# Solver agreement and constraints
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("points", [ZIGZAG, _random_walk(31, seed=3)], ids=["zigzag", "walk30"])
def test_osqp_and_kkt_agree(points):
    t = allocate_segment_times(points, LIM)
    c_osqp, used_o, info = solve_coefficients(points, t, "osqp")
    c_kkt, used_k, _ = solve_coefficients(points, t, "kkt")
    assert used_o == "osqp", info  # well-conditioned problem: OSQP must really succeed
    assert used_k == "kkt"
    scale = np.max(np.abs(c_kkt))
    assert np.max(np.abs(c_osqp - c_kkt)) <= 1e-6 * scale
    po = PiecewisePolynomial(c_osqp, t)
    pk = PiecewisePolynomial(c_kkt, t)
    tt = np.linspace(0.0, po.duration_s, 777)
    span = np.max(np.abs(points - points[0]))
    assert np.max(np.abs(po.evaluate(tt) - pk.evaluate(tt))) <= 1e-6 * span


@pytest.mark.parametrize("solver", ["banded", "osqp", "kkt"])
def test_continuity_ends_and_control_points(solver):
    raw = _random_walk(21, seed=1)
    poly = minimum_snap(raw, LIM, solver=solver)
    pts = _knots(raw)  # the input points plus the pieces of the long segments
    _assert_contains_in_order(pts, raw)
    assert poly.solver_used == solver
    _assert_constraints(poly, pts)
    # direct evaluation: continuity of p, v, a, j from both sides of every interior knot
    s = poly.num_segments
    for r in range(4):
        left = poly.evaluate_segment(np.arange(s - 1), np.ones(s - 1), r)
        right = poly.evaluate_segment(np.arange(1, s), np.zeros(s - 1), r)
        scale = max(1.0, float(np.max(np.abs(poly.evaluate(np.linspace(0, poly.duration_s, 500), r)))))
        assert np.max(np.abs(left - right)) <= 1e-6 * scale
    assert np.allclose(poly.evaluate(poly.knot_times), pts, atol=1e-9)
    for r in (1, 2, 3):
        assert np.max(np.abs(poly.evaluate(0.0, r))) <= 1e-7
        assert np.max(np.abs(poly.evaluate(poly.duration_s, r))) <= 1e-7


def test_extra_control_points_are_quarter_points_and_used():
    pts = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 2.0]])
    ext = add_extra_control_points(pts)
    assert ext.shape == (9, 2)
    assert np.allclose(ext[:5, 0], [0, 1, 2, 3, 4]) and np.allclose(ext[4:, 1], [0, 0.5, 1, 1.5, 2])
    poly = minimum_snap(pts, LIM, extra_control_points=True, **NO_SPLIT)
    assert poly.num_segments == 8
    assert np.allclose(poly.evaluate(poly.knot_times), ext, atol=1e-9)
    split = minimum_snap(pts, LIM, extra_control_points=True)  # default: 1 m pieces split further
    assert split.num_segments == 24
    _assert_contains_in_order(split.control_points, ext)


# ---------------------------------------------------------------------------------------
# Time allocation and scaling
# ---------------------------------------------------------------------------------------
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


@pytest.mark.parametrize("method", ["profile", "trapezoid", "proportional", "uniform"])
def test_time_allocation_variants(method):
    t = allocate_segment_times(ZIGZAG, LIM, method)
    assert t.shape == (ZIGZAG.shape[0] - 1,) and np.all(t > 0)
    poly = minimum_snap(ZIGZAG, LIM, time_allocation=method)
    _assert_constraints(poly, _knots(ZIGZAG))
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


# ---------------------------------------------------------------------------------------
# Optimality
# ---------------------------------------------------------------------------------------
def test_kkt_solution_is_optimal_in_the_nullspace():
    pts = ZIGZAG
    t = allocate_segment_times(pts, LIM)
    c, _, _ = solve_coefficients(pts, t, "kkt")
    h, a, b = minimum_snap_qp(pts, t)
    h, a = h.toarray(), a.toarray()
    x = c[:, :, 0].reshape(-1)
    assert np.allclose(a @ x, b[:, 0], atol=1e-9)
    null = scipy.linalg.null_space(a)
    assert null.shape[1] == 3 * (pts.shape[0] - 2)  # v, a, j free at each interior knot
    # stationarity: the gradient has no component in the feasible directions
    g = 2 * h @ x
    assert np.max(np.abs(null.T @ g)) <= 1e-8 * max(1.0, np.max(np.abs(g)))
    cost = x @ h @ x
    rng = np.random.default_rng(0)
    for _ in range(20):
        d = null @ rng.normal(size=null.shape[1])
        for eps in (1e-3, 1e-1):
            y = x + eps * d / np.linalg.norm(d)
            assert np.allclose(a @ y, b[:, 0], atol=1e-8)
            assert y @ h @ y > cost


def test_snap_cost_exact_and_lower_than_stopping_at_every_point():
    pts = ZIGZAG
    t = allocate_segment_times(pts, LIM)
    c, _, _ = solve_coefficients(pts, t, "kkt")
    poly = PiecewisePolynomial(c, t)
    # exact cost equals a fine numerical quadrature of |snap|^2
    tt = np.linspace(0.0, poly.duration_s, 400001)
    snap2 = np.sum(poly.evaluate(tt, 4) ** 2, axis=1)
    numeric = float(np.sum(0.5 * (snap2[1:] + snap2[:-1]) * np.diff(tt)))
    assert poly.snap_cost() == pytest.approx(numeric, rel=1e-5)
    h, _, _ = minimum_snap_qp(pts, t)
    assert poly.snap_cost() == pytest.approx(sum(c[:, :, k].ravel() @ h @ c[:, :, k].ravel() for k in (0, 1)))
    # naive feasible alternative: rest-to-rest septic on every segment (stop at each point)
    basis = np.array([0, 0, 0, 0, 35, -84, 70, -20], float)
    naive = np.zeros_like(c)
    for i in range(pts.shape[0] - 1):
        naive[i] = np.outer(basis, pts[i + 1] - pts[i])
        naive[i, 0] += pts[i]
    naive_poly = PiecewisePolynomial(naive, t)
    _assert_constraints(naive_poly, pts)  # it is feasible ...
    assert poly.snap_cost() < 0.9 * naive_poly.snap_cost()  # ... but clearly worse


def test_two_points_is_the_closed_form_septic():
    pts = np.array([[1.0, 2.0], [4.0, 6.0]])
    for solver in ("banded", "osqp", "kkt"):
        poly = minimum_snap(pts, LIM, solver=solver, **NO_SPLIT)
        expected = np.outer([0, 0, 0, 0, 35, -84, 70, -20], pts[1] - pts[0])
        expected[0] += pts[0]
        assert np.allclose(poly.coefficients[0], expected, atol=1e-5)
        assert poly.max_speed() <= LIM.max_velocity * (1 + 1e-9)


# ---------------------------------------------------------------------------------------
# Degenerate inputs
# ---------------------------------------------------------------------------------------
DEGENERATE = {
    "duplicates": np.array([[0, 0], [0, 0], [1, 0], [1, 0], [1, 1], [1, 1]], float),
    "collinear": np.array([[0, 0], [1, 1], [2, 2], [5, 5]], float),
    "tiny_segment": np.array([[0, 0], [1, 0], [1, 1e-5], [2, 1]], float),
    "tiny_at_ends": np.array([[0, 0], [2e-6, 0], [3, 0], [3, 4], [3, 4 + 2e-6]], float),
    "long_and_short": np.array([[0, 0], [100, 0], [100, 0.1], [0, 0.1]], float),
    "reversal": np.array([[0, 0], [2, 0], [0, 0]], float),
}


@pytest.mark.parametrize("split", [False, True], ids=["no_split", "split"])
@pytest.mark.parametrize("name", sorted(DEGENERATE))
@pytest.mark.parametrize("solver", ["banded", "osqp", "kkt"])
def test_degenerate_inputs_are_finite(name, solver, split):
    pts = DEGENERATE[name]
    poly = minimum_snap(pts, LIM, solver=solver, **({} if split else NO_SPLIT))
    traj = poly.sample(0.05)
    for k in ("t", "x", "y", "vx", "vy", "ax", "ay", "jx", "jy", "heading"):
        assert np.all(np.isfinite(getattr(traj, k))), k
    assert poly.solver_used == solver
    cleaned = remove_duplicate_points(pts, min_snap_.MIN_SEGMENT_LENGTH_M)
    assert np.allclose(poly.control_points, _knots(pts) if split else cleaned, atol=1e-8)
    assert np.array_equal(traj.positions()[-1], cleaned[-1])
    assert traj.speeds().max() <= LIM.max_velocity * (1 + 1e-6)
    m = trajectory_metrics(traj, polynomial=poly)
    assert all(math.isfinite(v) for v in m.values() if isinstance(v, float))
    assert poly.arc_length() <= 1.2 * float(np.sum(np.hypot(*np.diff(cleaned, axis=0).T)))
    if name == "collinear":
        assert np.max(np.abs(traj.x - traj.y)) < 1e-9  # stays on the line
    if name == "duplicates":
        assert poly.num_segments == (8 if split else 2)


def test_single_point_and_start_equals_goal():
    with pytest.raises(ValueError):
        minimum_snap(np.array([[1.0, 1.0], [1.0, 1.0]]), LIM)
    res = smooth_safe(np.array([[1.0, 1.0], [1.0, 1.0]]), LIM, lambda xy: np.ones(len(xy), bool), 0.05)
    assert res.status == "ok" and res.collision_free and len(res.trajectory) == 1
    assert res.trajectory.duration_s == 0.0 and res.trajectory.vx[0] == 0.0
    assert res.polynomial is None and res.solver_used == "none"


def test_invalid_input_is_a_status_not_an_exception():
    res = smooth_safe(np.array([[0.0, np.nan], [1.0, 1.0]]), LIM, lambda xy: np.ones(len(xy), bool), 0.05)
    assert res.status == "invalid_input" and not res.collision_free and len(res.trajectory) == 0


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.floats(-20, 20), st.floats(-20, 20)), min_size=2, max_size=12))
def test_random_polylines_give_finite_constrained_trajectories(raw):
    pts = np.array(raw, dtype=float)
    cleaned = remove_duplicate_points(pts, min_snap_.MIN_SEGMENT_LENGTH_M)
    if cleaned.shape[0] < 2:
        with pytest.raises(ValueError):
            minimum_snap(pts, LIM, solver="kkt")
        return
    poly = minimum_snap(pts, LIM, solver="kkt")
    assert np.all(np.isfinite(poly.coefficients)) and np.all(poly.durations > 0)
    assert np.allclose(poly.control_points, _knots(pts), atol=1e-6 * max(1.0, np.abs(cleaned).max()))
    assert poly.max_speed() <= LIM.max_velocity * (1 + 1e-9)


# ---------------------------------------------------------------------------------------
# Solver plumbing
# ---------------------------------------------------------------------------------------
def test_solver_object_is_reused_with_update():
    pts = _random_walk(11, seed=7)
    solver = MinimumSnapSolver(10)
    t = allocate_segment_times(pts, LIM)
    c1, _ = solver.solve_osqp(pts, t)
    t2 = t * np.linspace(0.7, 1.4, t.shape[0])  # new time ratios, same sparsity
    c2, _ = solver.solve_osqp(pts + 0.5, t2)
    assert solver.osqp_setups == 1 and solver.osqp_updates == 1
    ref = solver.solve_kkt(pts + 0.5, t2)
    assert np.max(np.abs(c2 - ref)) <= 1e-6 * np.max(np.abs(ref))
    assert not np.allclose(c1, c2)


def test_osqp_settings_translate_between_versions():
    new = osqp_settings({"polish": False, "max_iter": 7}, legacy=False)
    assert new["polishing"] is False and "polish" not in new and new["max_iter"] == 7
    old = osqp_settings({"polishing": False}, legacy=True)
    assert old["polish"] is False and "polishing" not in old and "warm_start" in old


def test_forced_osqp_failure_falls_back_to_kkt():
    pts = ZIGZAG
    poly = minimum_snap(pts, LIM, solver="osqp", osqp_settings={"max_iter": 1, "polishing": False})
    assert poly.solver_used == "kkt" and "osqp_error" in poly.info and "OSQP failed" in poly.message
    _assert_constraints(poly, _knots(pts))
    res = smooth_safe(pts, LIM, lambda xy: np.ones(len(xy), bool), 0.05, solver="osqp",
                      osqp_settings={"max_iter": 1, "polishing": False})
    assert res.solver_used == "kkt" and res.fallback == "kkt" and res.collision_free
    assert res.polynomial is not None and "OSQP failed" in res.message


class BandedFailing(QpBackend):
    """A backend whose banded solve fails (injected)."""

    def solve_banded(self, points, durations):
        raise MinSnapError("forced banded failure")


def test_the_default_solver_is_the_exact_banded_solve():
    from biastar_ms_ros.planning.planner import PlannerConfig
    from biastar_ms_ros.planning.smoothing.safe import SmoothingOptions

    assert PlannerConfig().qp_solver == "banded" and SmoothingOptions().solver == "banded"
    assert min_snap_.QP_SOLVERS[0] == "banded"
    poly = minimum_snap(ZIGZAG, LIM)
    assert poly.solver_used == "banded" and "solver=banded" in poly.message
    # it is the QP's optimum: the exact KKT solve for the same points and times
    ref, used, _ = solve_coefficients(poly.control_points, poly.durations, "kkt")
    assert used == "kkt"
    assert np.max(np.abs(poly.coefficients - ref)) <= 1e-8 * np.max(np.abs(ref))
    res = smooth_safe(ZIGZAG, LIM, lambda xy: np.ones(len(xy), bool), 0.05)
    assert res.solver_used == "banded" and res.fallback is None


def test_forced_banded_failure_falls_back_to_kkt():
    poly = minimum_snap(ZIGZAG, LIM, backend=BandedFailing())
    assert poly.solver_used == "kkt" and "forced banded failure" in poly.info["banded_error"]
    assert "banded solve failed" in poly.message
    _assert_constraints(poly, _knots(ZIGZAG))
    res = smooth_safe(ZIGZAG, LIM, lambda xy: np.ones(len(xy), bool), 0.05,
                      backend=BandedFailing())
    assert res.solver_used == "kkt" and res.fallback == "kkt" and res.polynomial is not None


def test_unknown_solver_is_refused():
    with pytest.raises(ValueError, match="unknown solver"):
        solve_coefficients(ZIGZAG, np.ones(3), "cholesky")


def test_banded_solve_is_not_started_without_time_left():
    t = np.ones(len(ZIGZAG) - 1)
    backend = QpBackend(time_left_s=lambda: 0.0)
    with pytest.raises(backend_.QpTimeLimit):
        solve_coefficients(ZIGZAG, t, "banded", backend=backend)
    c, used, _ = solve_coefficients(ZIGZAG, t, "banded",
                                    backend=QpBackend(time_left_s=lambda: 10.0))
    assert used == "banded" and np.isfinite(c).all()


class FailingBackend(QpBackend):
    """A backend whose banded, OSQP and KKT solves all fail (injected, no monkeypatching)."""

    def solve_banded(self, points, durations):
        raise MinSnapError("forced failure")

    def solve_osqp(self, problem, points, durations):
        raise MinSnapError("forced failure")

    def solve_kkt(self, problem, points, durations):
        raise MinSnapError("forced failure")


def test_forced_total_solver_failure_falls_back_to_stop_and_turn():
    res = smooth_safe(ZIGZAG, LIM, lambda xy: np.ones(len(xy), bool), 0.05,
                      backend=FailingBackend())
    assert res.fallback == "stop_and_turn" and res.polynomial is None and res.solver_used == "none"
    assert res.collision_free and "forced failure" in res.message
    assert np.array_equal(res.trajectory.positions()[-1], ZIGZAG[-1])


@pytest.mark.parametrize("solver", ["banded", "osqp", "kkt"])
def test_cross_check_reports_difference(solver):
    poly = minimum_snap(ZIGZAG, LIM, solver=solver, cross_check=True)
    assert poly.info["cross_check_max_diff"] <= 1e-6 * np.max(np.abs(poly.coefficients))


# ---------------------------------------------------------------------------------------
# Collision loop on a synthetic grid
# ---------------------------------------------------------------------------------------
RES = 0.1


def _l_corridor():
    """30 x 30 cells of 0.1 m; free: bottom rows 0-2 (y < 0.3) and right cols 27-29."""
    blocked = np.ones((30, 30), bool)
    blocked[0:3, :] = False
    blocked[:, 27:30] = False

    def is_free(xy):
        xy = np.asarray(xy, dtype=float)
        col = np.floor(xy[:, 0] / RES).astype(int)
        row = np.floor(xy[:, 1] / RES).astype(int)
        ok = (row >= 0) & (row < 30) & (col >= 0) & (col < 30)
        out = np.zeros(xy.shape[0], bool)
        out[ok] = ~blocked[row[ok], col[ok]]
        return out

    return is_free, np.array([[0.15, 0.15], [2.85, 0.15], [2.85, 2.85]])


def test_plain_minimum_snap_cuts_the_corner_and_the_loop_fixes_it():
    # without splitting the two 2.7 m segments the curve cuts the corner
    is_free, pts = _l_corridor()
    plain = minimum_snap(pts, LIM, **NO_SPLIT)
    xy, _ = plain.sample_by_spacing(RES / 2)
    assert not np.all(is_free(xy))  # the test is meaningful: plain min-snap collides
    res = smooth_safe(pts, LIM, is_free, RES / 2, **NO_SPLIT)
    assert res.status == "ok" and res.method == "minimum_snap"
    # the midpoint repair fixes this corner without any fallback (two inserted midpoints)
    assert res.fallback is None
    assert res.collision_fixes > 0 and res.collision_free and res.polynomial is not None
    assert res.control_points.shape[0] == pts.shape[0] + res.collision_fixes
    dense = res.polynomial.evaluate(np.linspace(0.0, res.polynomial.duration_s, 50001))
    assert np.all(is_free(dense))  # independent, much denser check
    assert np.all(is_free(res.trajectory.positions()))
    assert res.trajectory.speeds().max() <= LIM.max_velocity * (1 + 1e-6)


def test_collision_loop_without_budget_falls_back_to_stop_and_turn():
    is_free, pts = _l_corridor()
    res = smooth_safe(pts, LIM, is_free, RES / 2, max_insertions=0, **NO_SPLIT)
    assert res.fallback == "stop_and_turn" and res.polynomial is None
    assert res.collision_free and "stop-and-turn" in res.message
    assert np.all(is_free(res.trajectory.positions()))


def test_sample_by_spacing_bound_holds():
    poly = minimum_snap(_random_walk(10, seed=2), LIM)
    xy, seg = poly.sample_by_spacing(0.03)
    same = seg[1:] == seg[:-1]
    steps = np.hypot(*np.diff(xy, axis=0).T)[same]
    assert steps.max() <= 0.03 + 1e-12
    assert poly.arc_length() == pytest.approx(float(np.hypot(*np.diff(xy, axis=0).T).sum()), rel=1e-3)


def test_input_polyline_in_collision_is_reported():
    is_free, _ = _l_corridor()
    bad = np.array([[0.15, 0.15], [2.85, 2.85]])  # straight through the wall
    res = smooth_safe(bad, LIM, is_free, RES / 2)
    assert not res.collision_free and "not collision free" in res.message


def test_method_aliases_and_bezier_is_not_repaired():
    is_free, pts = _l_corridor()
    none = smooth_safe(pts, LIM, is_free, RES / 2, method="none")
    assert none.method == "stop_and_turn" and none.collision_free and none.fallback is None
    bez = smooth_safe(pts, LIM, is_free, RES / 2, method="bezier")
    assert bez.method == "bezier" and not bez.collision_free and bez.collision_fixes == 0
    assert bez.fallback is None and "collide" in bez.message
    with pytest.raises(ValueError):
        smooth_safe(pts, LIM, is_free, RES / 2, method="spline")


def test_smooth_safe_trajectory_matches_polyline_when_free():
    pts = ZIGZAG
    res = smooth_safe(pts, LIM, lambda xy: np.ones(len(xy), bool), 0.05, extra_control_points=True,
                      **NO_SPLIT)
    assert res.collision_fixes == 0 and res.fallback is None and res.collision_free
    assert res.control_points.shape[0] == 4 * pts.shape[0] - 3
    assert np.array_equal(res.trajectory.positions()[-1], pts[-1])
    assert res.trajectory.positions()[0] == pytest.approx(pts[0])
    # the control points of the curve are the polyline's quarter points
    assert np.allclose(res.polynomial.control_points, add_extra_control_points(pts))


def test_heading_starts_in_the_direction_of_motion():
    pts = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 1.0]])
    traj = minimum_snap(pts, LIM).sample(0.05)
    assert traj.speeds()[0] == pytest.approx(0.0, abs=1e-12)
    assert traj.heading[0] == pytest.approx(traj.heading[1])
    assert abs(traj.heading[1] - math.atan2(traj.vy[1], traj.vx[1])) < 1e-12
    assert np.all(np.isfinite(traj.heading))


def test_osqp_failure_then_collision_fallback_keeps_the_solver_note():
    is_free, pts = _l_corridor()
    res = smooth_safe(pts, LIM, is_free, RES / 2, max_insertions=0, solver="osqp",
                      osqp_settings={"max_iter": 1, "polishing": False}, **NO_SPLIT)
    assert res.fallback == "stop_and_turn" and "OSQP failed" in res.message


# ---------------------------------------------------------------------------------------
# Time allocation without stops, per-segment refinement, splitting of long segments
# ---------------------------------------------------------------------------------------
def _straightish(length: float = 8.0, n: int = 9) -> np.ndarray:
    """A long, gently bending polyline (a few degrees at every vertex)."""
    x = np.linspace(0.0, length, n)
    return np.column_stack((x, 0.15 * np.sin(x / length * np.pi)))


def test_banded_solver_matches_kkt():
    for pts in (ZIGZAG, _random_walk(31, seed=3), _knots(_random_walk(8, seed=4)), ZIGZAG[:2]):
        t = allocate_segment_times(pts, LIM) * np.random.default_rng(1).uniform(0.5, 2.0, pts.shape[0] - 1)
        t = ta_.limit_neighbour_ratio(t, 5.0)
        ref, _, _ = solve_coefficients(pts, t, "kkt")
        c = banded_.solve_coefficients_banded(pts, t)
        assert np.max(np.abs(c - ref)) <= 1e-7 * np.max(np.abs(ref))
        _assert_constraints(PiecewisePolynomial(c, t), pts)
    with pytest.raises(MinSnapError):
        banded_.solve_coefficients_banded(ZIGZAG, np.ones(2))
    t = np.ones(len(ZIGZAG) - 1)
    for bad_t in (np.where(np.arange(len(t)) == 1, np.nan, t), -t, 0.0 * t):
        with pytest.raises(MinSnapError):
            banded_.solve_coefficients_banded(ZIGZAG, bad_t)
    bad_pts = ZIGZAG.copy()
    bad_pts[2, 0] = np.inf
    with pytest.raises(ValueError, match="NaN or inf"):
        banded_.solve_coefficients_banded(bad_pts, t)


@pytest.mark.parametrize("segments", [1, 2, 3, 4, 5, 7, 60, 400])
def test_compiled_banded_solve_is_the_kkt_optimum(segments):
    """The compiled banded Cholesky (band edges: 1-5 segments) against the exact sparse KKT
    solve of the QP, and optimal: moving the free knot derivatives raises the snap cost."""
    rng = np.random.default_rng(segments)
    pts = np.cumsum(rng.normal(size=(segments + 1, 2)), axis=0)
    t = rng.uniform(0.5, 1.5, segments)
    c = banded_.solve_coefficients_banded(pts, t)
    ref, used, _ = solve_coefficients(pts, t, "kkt")
    assert used == "kkt"
    assert np.max(np.abs(c - ref)) <= 1e-8 * np.max(np.abs(ref))
    poly = PiecewisePolynomial(c, t)
    _assert_constraints(poly, pts)
    if segments > 1:  # a feasible perturbation: a Hermite bump in one interior knot's velocity
        bump = np.zeros((segments, 8, 2))
        k = int(rng.integers(1, segments))
        m = np.zeros((8, 8))
        for r in range(4):
            m[r, r] = math.factorial(r)
            m[4 + r] = [math.perm(j, r) for j in range(8)]
        d_end = np.zeros((8, 2))
        d_end[5] = [1e-3 * t[k - 1], 0.0]  # segment k-1 ends with this tau-velocity
        d_start = np.zeros((8, 2))
        d_start[1] = [1e-3 * t[k], 0.0]  # segment k starts with the same physical velocity
        bump[k - 1] = np.linalg.solve(m, d_end)
        bump[k] = np.linalg.solve(m, d_start)
        for sign in (1.0, -1.0):
            moved = PiecewisePolynomial(c + sign * bump, t)
            _assert_constraints(moved, pts)
            assert moved.snap_cost() > poly.snap_cost()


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
    pts = _knots(ZIGZAG)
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
    for pts in (ZIGZAG, _random_walk(12, seed=8), DEGENERATE["long_and_short"]):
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
    pts = _knots(ZIGZAG)
    d = allocate_segment_times(pts, LIM) * np.linspace(1.0, 2.0, pts.shape[0] - 1)
    poly = minimum_snap(pts, LIM, durations=d, **NO_SPLIT)
    assert np.allclose(poly.durations / d, poly.info["time_scale"])
    with pytest.raises(ValueError):
        minimum_snap(ZIGZAG, LIM, durations=np.ones(ZIGZAG.shape[0] - 1))  # split: more segments


def test_split_long_segments_and_auto_length():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.1], [1.0, 0.3]])
    out = min_snap_.split_long_segments(pts, 0.25)
    assert out.shape == (4 + 3 + 0 + 0, 2)  # 1 m -> 4 pieces, 0.1 and 0.2 m unchanged
    _assert_contains_in_order(out, pts)
    assert np.max(np.hypot(*np.diff(out, axis=0).T)) <= 0.25 + 1e-12
    assert np.array_equal(min_snap_.split_long_segments(pts, math.inf), pts)
    assert min_snap_.auto_segment_length(pts, LIM) == pytest.approx(0.25)  # v^2 / a
    long_path = np.array([[0.0, 0.0], [1000.0, 0.0]])
    assert min_snap_.auto_segment_length(long_path, LIM) == pytest.approx(1000.0 / min_snap_.MAX_SPLIT_SEGMENTS)
    with pytest.raises(ValueError):
        minimum_snap(pts, LIM, max_segment_length_m="bogus")
    with pytest.raises(ValueError):
        minimum_snap(pts, LIM, max_segment_length_m=-1.0)


def test_two_points_with_split_cruise_faster_than_one_septic():
    pts = np.array([[1.0, 2.0], [4.0, 6.0]])  # 5 m straight
    septic = minimum_snap(pts, LIM, **NO_SPLIT)
    split = minimum_snap(pts, LIM)
    assert septic.duration_s == pytest.approx(35 / 16 * 5.0 / LIM.max_velocity, rel=1e-6)
    assert split.duration_s < 0.6 * septic.duration_s
    xy, _ = split.sample_by_spacing(0.01)
    d = pts[1] - pts[0]
    lateral = np.abs((xy[:, 0] - pts[0, 0]) * d[1] - (xy[:, 1] - pts[0, 1]) * d[0]) / np.hypot(*d)
    assert lateral.max() < 1e-9  # stays on the segment


def test_default_smoothing_of_the_l_corridor_needs_no_fix_and_beats_stop_and_turn():
    is_free, pts = _l_corridor()
    res = smooth_safe(pts, LIM, is_free, RES / 2)
    assert res.fallback is None and res.collision_free and res.collision_fixes == 0
    assert res.polynomial is not None and res.iterations == 1
    _assert_contains_in_order(res.control_points, pts)
    dense = res.polynomial.evaluate(np.linspace(0.0, res.polynomial.duration_s, 50001))
    assert np.all(is_free(dense))
    # one corner only: stop-and-turn stops once; the smooth ramps cost about as much
    stop = smooth_safe(pts, LIM, is_free, RES / 2, method="none").trajectory.duration_s
    assert res.trajectory.duration_s < 1.1 * stop
    old = smooth_safe(pts, LIM, is_free, RES / 2, time_allocation="trapezoid", refine_iterations=0, **NO_SPLIT)
    assert old.trajectory.duration_s > 1.5 * stop and old.collision_fixes > 0


def test_sampling_an_absurd_curve_is_refused():
    poly = minimum_snap(ZIGZAG, LIM)
    with pytest.raises(ValueError):
        poly.sample_by_spacing(1e-9, max_samples=1e6)


def test_auto_pieces_are_not_shorter_than_two_cells():
    fast = Limits(max_velocity=0.1, max_acceleration=5.0)  # v^2 / a = 2 mm
    pts = np.array([[0.0, 0.0], [1.0, 0.0]])
    res = smooth_safe(pts, fast, lambda xy: np.ones(len(xy), bool), 0.025)
    assert res.control_points.shape[0] == 11  # 0.1 m pieces, not 2 mm
    assert res.trajectory.speeds().max() <= fast.max_velocity * (1 + 1e-6)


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
                          [poly_._falling(j, 2) * 2 * j for j in range(2, 8)])
    assert poly.arc_length() == pytest.approx(poly.arc_length(16), rel=0)
    tau, w = poly_._gauss_legendre_unit(16)
    assert not tau.flags.writeable and not w.flags.writeable
    assert np.sum(w) == pytest.approx(1.0)


def test_osqp_is_created_with_its_own_default_algebra():
    import osqp  # a hard dependency (requirements.txt pins 1.x)
    from osqp import interface

    assert not backend_._osqp_legacy(osqp)
    assert backend_._osqp_algebra() == interface.default_algebra()
    assert backend_._new_osqp(osqp).algebra == interface.default_algebra()


def test_legacy_osqp_is_created_without_an_algebra():
    """osqp 0.6 (e.g. a distribution package) has no ``algebra`` keyword: not passed."""
    calls = []

    class Legacy:  # stands in for the osqp 0.6 module
        __version__ = "0.6.7"

        @staticmethod
        def OSQP(**kwargs):
            calls.append(kwargs)
            return "solver"

    assert backend_._osqp_legacy(Legacy)
    assert backend_._new_osqp(Legacy) == "solver" and calls == [{}]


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


# ---------------------------------------------------------------------------------------
# Last resort before stop-and-turn: stops at the segments that still collide
# ---------------------------------------------------------------------------------------
def test_rest_to_rest_segment_is_the_two_point_minimum_snap():
    a, b = np.array([1.0, 2.0]), np.array([4.0, 6.0])
    for limits in (LIM, Limits(max_velocity=5.0, max_acceleration=0.2)):
        seg = min_snap_.rest_to_rest_segment(a, b, limits)
        ref = minimum_snap(np.vstack((a, b)), limits, **NO_SPLIT)
        assert seg.durations[0] == pytest.approx(ref.durations[0], rel=1e-9)
        assert np.allclose(seg.coefficients, ref.coefficients, atol=1e-9)
        assert seg.max_speed() <= limits.max_velocity
        assert seg.max_acceleration() <= limits.max_acceleration
        active = max(seg.max_speed() / limits.max_velocity,
                     seg.max_acceleration() / limits.max_acceleration)
        assert active == pytest.approx(1.0, rel=1e-9)  # the shortest such duration


def _thin_l_corridor():
    """60 x 60 cells of 0.1 m, free only in row 0 (y < 0.1) and column 59 (x >= 5.9): a
    one-cell L corridor, and its centreline with a control point every 0.8 m (17 points)."""
    n = 60
    blocked = np.ones((n, n), bool)
    blocked[0, :] = False
    blocked[:, n - 1] = False

    def is_free(xy):
        xy = np.asarray(xy, dtype=float)
        col = np.floor(xy[:, 0] / RES).astype(int)
        row = np.floor(xy[:, 1] / RES).astype(int)
        ok = (row >= 0) & (row < n) & (col >= 0) & (col < n)
        out = np.zeros(xy.shape[0], bool)
        out[ok] = ~blocked[row[ok], col[ok]]
        return out

    c, end = RES / 2, n * RES - RES / 2
    leg = np.append(np.arange(c, end - 1e-9, 0.8), end)
    pts = np.vstack([np.column_stack([leg, np.full(len(leg), c)]),
                     np.column_stack([np.full(len(leg) - 1, end), leg[1:]])])
    return is_free, pts


def test_stops_at_the_colliding_segments_instead_of_stop_and_turn():
    is_free, pts = _thin_l_corridor()
    plain = minimum_snap(pts, LIM, **NO_SPLIT)
    xy, seg = plain.sample_by_spacing(RES / 2)
    bad = np.unique(seg[~is_free(xy)])
    assert 0 < bad.size < 4  # meaningful: plain minimum snap cuts the corner, near it only
    res = smooth_safe(pts, LIM, is_free, RES / 2, max_insertions=0, **NO_SPLIT)
    assert res.status == "ok" and res.fallback == "stops" and res.collision_free
    assert "stops at" in res.message
    poly = res.polynomial
    assert poly is not None and np.allclose(poly.control_points, pts)
    dense = poly.evaluate(np.linspace(0.0, poly.duration_s, 50001))
    assert np.all(is_free(dense)) and np.all(is_free(res.trajectory.positions()))
    assert res.trajectory.speeds().max() <= LIM.max_velocity * (1 + 1e-9)
    # C3 everywhere: at every knot the left and right limits of v, a, j agree, and the
    # robot is at rest (v = a = j = 0) exactly at the stop knots, which surround the corner
    knots = poly.knot_times
    eps = 1e-9
    stopped = []
    for i in range(1, len(knots) - 1):
        left = [poly.evaluate_segment([i - 1], [1.0], r)[0] for r in (1, 2, 3)]
        right = [poly.evaluate_segment([i], [0.0], r)[0] for r in (1, 2, 3)]
        for lv, rv in zip(left, right):
            assert np.allclose(lv, rv, atol=1e-6 * (1 + np.abs(lv).max()))
        if all(np.abs(v).max() < eps for v in left):
            stopped.append(i)
    assert stopped and set(stopped) <= set(range(int(bad.min()), int(bad.max()) + 2))
    assert len(stopped) < len(pts) - 2  # not stop-and-turn in disguise


def test_too_many_stops_fall_back_to_stop_and_turn():
    is_free, pts = _l_corridor()  # 3 points: the one interior knot would have to be a stop
    res = smooth_safe(pts, LIM, is_free, RES / 2, max_insertions=0, **NO_SPLIT)
    assert res.fallback == "stop_and_turn" and "half of the knots" in res.message


def _constraint_errors_oracle(c: np.ndarray, t: np.ndarray, pts: np.ndarray) -> dict:
    """The violations of :func:`constraint_errors` with numpy's own polynomial derivatives."""
    from numpy.polynomial import polynomial as P
    s = len(t)
    pos = max(np.abs(c[:, 0] - pts[:-1]).max(), np.abs(c.sum(axis=1) - pts[1:]).max())
    cont, ends, scale = [], [], []
    grid = np.linspace(0.0, 1.0, 9)
    for r in (1, 2, 3):
        der = np.array([[P.polyder(c[i, :, d], r) for d in range(2)] for i in range(s)])
        at0 = np.array([[P.polyval(0.0, der[i, d]) for d in range(2)] for i in range(s)])
        at1 = np.array([[P.polyval(1.0, der[i, d]) for d in range(2)] for i in range(s)])
        at0, at1 = at0 / t[:, None] ** r, at1 / t[:, None] ** r
        cont.append(np.abs(at1[:-1] - at0[1:]).max() if s > 1 else 0.0)
        ends.append(max(np.abs(at0[0]).max(), np.abs(at1[-1]).max()))
        vals = np.array([[P.polyval(grid, der[i, d]) for d in range(2)] for i in range(s)])
        scale.append((np.hypot(vals[:, 0], vals[:, 1]) / t[:, None] ** r).max())
    return {"position": pos, "continuity": cont, "ends": ends, "scale": scale}


@pytest.mark.parametrize("segments", [1, 2, 9])
def test_constraint_errors_match_numpy_polynomials(segments):
    rng = np.random.default_rng(segments)
    c = rng.normal(size=(segments, 8, 2))
    t = rng.uniform(0.2, 3.0, segments)
    pts = rng.normal(size=(segments + 1, 2))
    got = constraint_errors(c, t, pts)
    want = _constraint_errors_oracle(c, t, pts)
    assert got["position"] == pytest.approx(want["position"], rel=1e-12)
    for key in ("continuity", "ends", "scale"):
        assert got[key] == pytest.approx(want[key], rel=1e-12, abs=1e-12), key
    with pytest.raises(ValueError):
        constraint_errors(c, t[:-1], pts)


@pytest.mark.parametrize("offset", [0.0, 1e4])
def test_banded_solve_passes_its_check_on_a_long_fine_line(offset):
    """4990 control points 5 cm apart (the control point cap's case, bench_limits
    qp_at_the_cap), also far from the origin: each septic is built relative to its own start
    point, so no coefficient is a difference of two large positions (that cancellation once
    broke the jerk continuity check here and fell back to KKT)."""
    pts = np.column_stack((offset + 0.05 * np.arange(4990), np.full(4990, offset + 0.075)))
    pts[1::2, 1] += 0.01  # not quite straight
    t = allocate_segment_times(pts, LIM)
    c, used, info = solve_coefficients(pts, t, "banded")
    assert used == "banded", info
    err = constraint_errors(c, t, pts)
    for r in range(3):
        assert err["continuity"][r] <= 1e-9 * err["scale"][r]


def test_compiled_sampled_peaks_match_the_numpy_reference_and_polyval():
    from numpy.polynomial import polynomial as P
    rng = np.random.default_rng(11)
    tau = np.linspace(0.0, 1.0, poly_.PEAK_GRID)
    for _ in range(200):
        s = int(rng.integers(1, 40))
        c = rng.normal(size=(s, 8, 2)) * 10.0 ** rng.uniform(-3, 3)
        t = 10.0 ** rng.uniform(-2, 1, s)
        v_new, a_new = ta_.sampled_segment_peaks(c, t)
        v_ref, a_ref = ta_._sampled_segment_peaks_reference(c, t)
        np.testing.assert_allclose(v_new, v_ref, rtol=1e-13, atol=0)
        np.testing.assert_allclose(a_new, a_ref, rtol=1e-13, atol=0)
        k = int(rng.integers(s))  # an independent oracle for one segment: polyval on the grid
        v = np.stack([P.polyval(tau, P.polyder(c[k, :, d], 1)) for d in (0, 1)], axis=1)
        a = np.stack([P.polyval(tau, P.polyder(c[k, :, d], 2)) for d in (0, 1)], axis=1)
        assert math.isclose(v_new[k], np.hypot(*v.T).max() / t[k], rel_tol=1e-12)
        assert math.isclose(a_new[k], np.hypot(*a.T).max() / t[k] ** 2, rel_tol=1e-12)
    with pytest.raises(ValueError, match="coefficients"):
        ta_.sampled_segment_peaks(np.zeros((3, 8, 2)), np.ones(2))


def test_refinement_returns_the_coefficients_of_its_durations():
    for pts in (ZIGZAG, _random_walk(12, seed=8)):
        pts = _knots(pts)
        t0 = allocate_segment_times(pts, LIM)
        t, accepted, c = ta_.refine_segment_times(pts, t0, LIM, return_coefficients=True)
        t_only, accepted_only = ta_.refine_segment_times(pts, t0, LIM)
        assert np.array_equal(t, t_only) and accepted == accepted_only
        assert np.array_equal(c, banded_.solve_coefficients_banded(pts, t))
        # minimum snap reuses them: the same polynomial as a fresh final solve
        reused, used, _ = solve_coefficients(pts, t, "banded", banded_coefficients=c)
        fresh, _, _ = solve_coefficients(pts, t, "banded")
        assert used == "banded" and np.array_equal(reused, fresh)
    # an overriding backend is always asked (injected failures still fall back)
    _, used, info = solve_coefficients(pts, t, "banded", backend=BandedFailing(),
                                       banded_coefficients=c)
    assert used == "kkt" and "forced banded failure" in info["banded_error"]
    # and the reused ones go through the same time-limit check
    with pytest.raises(backend_.QpTimeLimit):
        solve_coefficients(pts, t, "banded", backend=QpBackend(time_left_s=lambda: 0.0),
                           banded_coefficients=c)


def test_compiled_reachable_speeds_match_the_python_passes():
    rng = np.random.default_rng(5)
    for _ in range(300):
        k = int(rng.integers(0, 60))
        caps = rng.uniform(0.0, 2.0, k) * (rng.uniform(size=k) > 0.2)
        ds = rng.exponential(0.3, max(k - 1, 0)) * (rng.uniform(size=max(k - 1, 0)) > 0.1)
        a = float(10.0 ** rng.uniform(-1, 1))
        new = ta_.reachable_speeds(caps, ds, a)
        assert np.array_equal(new, ta_._reachable_speeds_reference(caps, ds, a))  # bit for bit
        if k > 1:  # the contract itself: within the caps, and reachable both ways
            assert np.all(new <= caps)
            assert np.all(np.abs(np.diff(new ** 2)) <= 2.0 * a * ds * (1 + 1e-12) + 1e-15)
    with pytest.raises(ValueError, match="lengths"):
        ta_.reachable_speeds(np.ones(3), np.ones(3), 1.0)


def test_compiled_costs_and_arc_length_match_the_numpy_forms():
    rng = np.random.default_rng(9)
    for _ in range(200):
        s = int(rng.integers(1, 40))
        c = rng.normal(size=(s, 8, 2)) * 10.0 ** rng.uniform(-2, 2)
        for order in (3, 4):
            q = poly_._cost_matrix_cached(order)
            ref = np.einsum("sjd,jk,skd->s", c, q, c)
            np.testing.assert_allclose(poly_.segment_quadratic_costs(c, q), ref,
                                       rtol=1e-11, atol=1e-13 * np.abs(c).max() ** 2)
        tau, w = poly_._gauss_legendre_unit(16)
        dc = np.ascontiguousarray(poly_.derivative_coefficients(c, 1))
        got = PiecewisePolynomial(c, np.ones(s)).arc_length()
        assert math.isclose(got, poly_._arc_length_reference(dc, tau, w), rel_tol=1e-13)
    # hand-made: a straight segment p(tau) = (3 tau, 4 tau) has length 5, and its snap is 0
    line = np.zeros((1, 8, 2))
    line[0, 1] = (3.0, 4.0)
    poly = PiecewisePolynomial(line, np.array([2.0]))
    assert math.isclose(poly.arc_length(), 5.0, rel_tol=1e-14) and poly.snap_cost() == 0.0
    with pytest.raises(ValueError, match="coefficients"):
        poly_.segment_quadratic_costs(np.zeros((2, 8, 2)), np.eye(7))


def test_compiled_wrappers_accept_read_only_arrays():
    rng = np.random.default_rng(2)
    c, t = rng.normal(size=(5, 8, 2)), rng.uniform(0.5, 2.0, 5)
    caps, ds = rng.uniform(0, 1, 6), rng.uniform(0, 1, 5)
    expected = (ta_.sampled_segment_peaks(c, t), ta_.reachable_speeds(caps, ds, 1.0),
                poly_.segment_quadratic_costs(c, poly_._cost_matrix_cached(4)))
    for a in (c, t, caps, ds):
        a.flags.writeable = False
    got = (ta_.sampled_segment_peaks(c, t), ta_.reachable_speeds(caps, ds, 1.0),
           poly_.segment_quadratic_costs(c, poly_._cost_matrix_cached(4)))
    for e, g in zip(expected, got):
        for x, y in zip(np.atleast_2d(e), np.atleast_2d(g)):
            assert np.array_equal(x, y)
    assert ta_._sampled_peaks_kernel.signatures == ta_._sampled_peaks_kernel.signatures[:1]
