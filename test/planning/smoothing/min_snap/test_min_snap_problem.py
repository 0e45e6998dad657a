"""The minimum snap QP (eq. 14-18, planning/smoothing/min_snap/problem.py): its constraints,
its optimality, the solvers' agreement on it."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from biastar_ms_ros.planning.smoothing.min_snap.problem import constraint_errors, minimum_snap_qp
from biastar_ms_ros.planning.smoothing.min_snap.solve import minimum_snap, solve_coefficients
from biastar_ms_ros.planning.smoothing.min_snap.solvers import QP_SOLVERS
from biastar_ms_ros.planning.smoothing.min_snap.time_allocation import allocate_segment_times
from biastar_ms_ros.planning.smoothing.polynomial import PiecewisePolynomial

from min_snap_cases import (
    LIM,
    NO_SPLIT,
    ZIGZAG,
    assert_constraints,
    assert_contains_in_order,
    knots,
    random_walk,
)


@pytest.mark.parametrize("points", [ZIGZAG, random_walk(31, seed=3)], ids=["zigzag", "walk30"])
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


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_continuity_ends_and_control_points(solver):
    raw = random_walk(21, seed=1)
    poly = minimum_snap(raw, LIM, solver=solver)
    pts = knots(raw)  # the input points plus the pieces of the long segments
    assert_contains_in_order(pts, raw)
    assert poly.solver_used == solver
    assert_constraints(poly, pts)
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
    assert_constraints(naive_poly, pts)  # it is feasible ...
    assert poly.snap_cost() < 0.9 * naive_poly.snap_cost()  # ... but clearly worse


def test_two_points_is_the_closed_form_septic():
    pts = np.array([[1.0, 2.0], [4.0, 6.0]])
    for solver in QP_SOLVERS:
        poly = minimum_snap(pts, LIM, solver=solver, **NO_SPLIT)
        expected = np.outer([0, 0, 0, 0, 35, -84, 70, -20], pts[1] - pts[0])
        expected[0] += pts[0]
        assert np.allclose(poly.coefficients[0], expected, atol=1e-5)
        assert poly.max_speed() <= LIM.max_velocity * (1 + 1e-9)


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_cross_check_reports_difference(solver):
    poly = minimum_snap(ZIGZAG, LIM, solver=solver, cross_check=True)
    assert poly.info["cross_check_max_diff"] <= 1e-6 * np.max(np.abs(poly.coefficients))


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
