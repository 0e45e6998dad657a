"""The solvers of minimum snap (planning/smoothing/min_snap/solvers/: banded, OSQP, KKT) and
the backend that runs them: agreement, reuse, OSQP versions, injected failures and their
fallbacks, the time budget of a solve."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from biastar_ms_ros.planning.budget import Budget, PlanInterrupted
from biastar_ms_ros.planning.smoothing import osqp_interface as osqp_
from biastar_ms_ros.planning.smoothing import smooth_safe
from biastar_ms_ros.planning.smoothing.backend import QpBackend
from biastar_ms_ros.planning.smoothing.errors import MinSnapError
from biastar_ms_ros.planning.smoothing.min_snap import time_allocation as ta_
from biastar_ms_ros.planning.smoothing.min_snap.problem import MinimumSnapProblem, constraint_errors
from biastar_ms_ros.planning.smoothing.min_snap.solve import minimum_snap, solve_coefficients
from biastar_ms_ros.planning.smoothing.min_snap.solvers import banded as banded_
from biastar_ms_ros.planning.smoothing.min_snap.solvers import QP_SOLVERS
from biastar_ms_ros.planning.smoothing.min_snap.time_allocation import allocate_segment_times
from biastar_ms_ros.planning.smoothing.osqp_interface import osqp_settings
from biastar_ms_ros.planning.smoothing.polynomial import PiecewisePolynomial

from min_snap_cases import LIM, ZIGZAG, assert_constraints, knots, random_walk


def test_solver_object_is_reused_with_update():
    pts = random_walk(11, seed=7)
    problem, backend = MinimumSnapProblem(10), QpBackend()
    t = allocate_segment_times(pts, LIM)
    c1, _ = backend.solve_osqp(problem, pts, t)
    t2 = t * np.linspace(0.7, 1.4, t.shape[0])  # new time ratios, same sparsity
    c2, _ = backend.solve_osqp(problem, pts + 0.5, t2)
    assert problem.osqp_setups == 1 and problem.osqp_updates == 1
    ref = backend.solve_kkt(problem, pts + 0.5, t2)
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
    assert_constraints(poly, knots(pts))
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
    from biastar_ms_ros.planning.smoothing import SmoothingOptions

    assert PlannerConfig().qp_solver == "banded" and SmoothingOptions().solver == "banded"
    assert QP_SOLVERS[0] == "banded"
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
    assert_constraints(poly, knots(ZIGZAG))
    res = smooth_safe(ZIGZAG, LIM, lambda xy: np.ones(len(xy), bool), 0.05,
                      backend=BandedFailing())
    assert res.solver_used == "kkt" and res.fallback == "kkt" and res.polynomial is not None


def test_unknown_solver_is_refused():
    with pytest.raises(ValueError, match="unknown solver"):
        solve_coefficients(ZIGZAG, np.ones(3), "cholesky")


def test_banded_solve_is_not_started_without_time_left():
    t = np.ones(len(ZIGZAG) - 1)
    backend = QpBackend(budget=Budget(time.perf_counter() - 1.0))
    with pytest.raises(PlanInterrupted, match="before a QP solve"):
        solve_coefficients(ZIGZAG, t, "banded", backend=backend)
    c, used, _ = solve_coefficients(ZIGZAG, t, "banded",
                                    backend=QpBackend(budget=Budget.within(10.0)))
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


def test_banded_solver_matches_kkt():
    for pts in (ZIGZAG, random_walk(31, seed=3), knots(random_walk(8, seed=4)), ZIGZAG[:2]):
        t = allocate_segment_times(pts, LIM) * np.random.default_rng(1).uniform(0.5, 2.0, pts.shape[0] - 1)
        t = ta_.limit_neighbour_ratio(t, 5.0)
        ref, _, _ = solve_coefficients(pts, t, "kkt")
        c = banded_.solve_coefficients_banded(pts, t)
        assert np.max(np.abs(c - ref)) <= 1e-7 * np.max(np.abs(ref))
        assert_constraints(PiecewisePolynomial(c, t), pts)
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
    assert_constraints(poly, pts)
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
            assert_constraints(moved, pts)
            assert moved.snap_cost() > poly.snap_cost()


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


def test_osqp_is_created_with_its_own_default_algebra():
    import osqp  # a hard dependency (requirements.txt pins 1.x)
    from osqp import interface

    assert not osqp_.osqp_legacy(osqp)
    assert osqp_.osqp_algebra() == interface.default_algebra()
    assert osqp_.new_osqp(osqp).algebra == interface.default_algebra()


def test_legacy_osqp_is_created_without_an_algebra():
    """osqp 0.6 (e.g. a distribution package) has no ``algebra`` keyword: not passed."""
    calls = []

    class Legacy:  # stands in for the osqp 0.6 module
        __version__ = "0.6.7"

        @staticmethod
        def OSQP(**kwargs):
            calls.append(kwargs)
            return "solver"

    assert osqp_.osqp_legacy(Legacy)
    assert osqp_.new_osqp(Legacy) == "solver" and calls == [{}]


def test_refinement_returns_the_coefficients_of_its_durations():
    for pts in (ZIGZAG, random_walk(12, seed=8)):
        pts = knots(pts)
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
    with pytest.raises(PlanInterrupted):
        solve_coefficients(pts, t, "banded", backend=QpBackend(budget=Budget(time.perf_counter() - 1.0)),
                           banded_coefficients=c)
