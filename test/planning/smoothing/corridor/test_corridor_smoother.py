"""The corridor smoother (planning/smoothing/corridor/smoother.py, its registry entry and the
planner's stage 3 with it): safe by construction, within the limits, the solvers of long
corridors, the fallback to minimum snap, the budget, the ramp fraction."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from biastar_ms_ros.planning.budget import Budget, PlanInterrupted
from biastar_ms_ros.planning.inflation import inflate
from biastar_ms_ros.planning.planner import SMOOTHERS, Planner, PlannerConfig
from biastar_ms_ros.planning.smoothing import smooth_safe
from biastar_ms_ros.planning.smoothing.backend import QpBackend
from biastar_ms_ros.planning.smoothing.bernstein import POWER_TO_BEZIER
from biastar_ms_ros.planning.smoothing.corridor import smoother as corr
from biastar_ms_ros.planning.smoothing.corridor.options import LONG_SOLVERS, CorridorOptions
from biastar_ms_ros.planning.smoothing.errors import MinSnapError

from corridor_cases import LIM, RES, comb_maze, in_box_rc, room


def _plan(smoother: str, **cfg):
    grid = room()
    planner = Planner(PlannerConfig(robot_radius_m=0.1, smoother=smoother, max_velocity=0.5,
                                    max_acceleration=0.5, sample_period_s=0.05, **cfg))
    return grid, planner, planner.plan(grid, grid.cell_to_world(50, 10), grid.cell_to_world(8, 70))


def test_corridor_is_registered_everywhere():
    assert "corridor" in SMOOTHERS and "minimum_snap" in SMOOTHERS
    assert PlannerConfig(smoother="corridor").validate() == []


def test_corridor_plan_is_safe_within_limits_and_at_rest():
    grid, planner, r = _plan("corridor")
    assert r.ok and r.smoother_info["fallback"] is None, r.message
    assert r.smoother_info["corridor_boxes"] >= 2
    inflated = planner.prepare(grid)
    tr = r.trajectory
    # independent dense check: the curve at 1 ms steps (<= 0.5 mm at 0.5 m/s), every point free
    t = np.linspace(0.0, tr.duration_s, int(tr.duration_s / 1e-3) + 2)
    cells = np.floor(grid.world_to_grid(np.column_stack((np.interp(t, tr.t, tr.x),
                                                         np.interp(t, tr.t, tr.y))))).astype(int)
    assert not inflated.blocked[cells[:, 0], cells[:, 1]].any()
    assert np.hypot(tr.vx, tr.vy).max() <= 0.5 * (1 + 1e-6)
    assert np.hypot(tr.ax, tr.ay).max() <= 0.5 * (1 + 1e-6)
    assert r.metrics["max_speed"] <= 0.5 * (1 + 1e-6) and r.metrics["max_acceleration"] <= 0.5 * (1 + 1e-6)
    assert np.allclose([tr.vx[[0, -1]], tr.vy[[0, -1]], tr.ax[[0, -1]], tr.ay[[0, -1]]], 0.0, atol=1e-9)
    assert np.allclose(r.smoothed[[0, -1], :2], r.critical[[0, -1]], atol=1e-12)
    for key in ("duration_s", "duration_ratio", "max_curvature", "min_clearance_m",
                "integrated_jerk_sq", "integrated_snap_sq", "smoother_solves", "smoother_fallback"):
        assert key in r.metrics
    assert r.metrics["smoother_solves"] >= 1 and r.metrics["min_clearance_m"] > 0.1
    bound = r.metrics["critical_length_m"] / 0.5 + 0.5 / 0.5
    assert r.metrics["duration_ratio"] == pytest.approx(r.metrics["duration_s"] / bound)


def test_every_piece_stays_in_its_box():
    grid = room()
    inflated = inflate(grid, 0.1)
    pts = np.array([grid.cell_to_world(50, 10), grid.cell_to_world(50, 50),
                    grid.cell_to_world(5, 50), grid.cell_to_world(5, 70)])
    res = corr.corridor_trajectory(pts, inflated, LIM)
    poly, c = res.polynomial, res.corridor
    # a short corridor: the banded interior point solve (no limit polygons)
    assert res.solver == "interior_point" and poly.solver_used == "interior_point"
    assert "piece(s) (banded interior point)" in res.message, res.message
    tau = np.linspace(0.0, 1.0, 201)
    for i in range(poly.num_segments):
        xy = poly.evaluate_segment(np.full(tau.shape, i), tau)
        assert in_box_rc(grid.world_to_grid(xy), c.boxes[c.piece_box[i]]).all(), i
    # the retimed pieces: C3 at every junction, control points (hull) in the piece's box
    assert re.search(r"retimed \d+ piece\(s\)", res.message) and c.piece_box.shape[0] == poly.num_segments
    knots = poly.knot_times[1:-1]
    for order in range(4):
        left = poly.evaluate(knots - 1e-9, derivative=order)
        right = poly.evaluate(knots + 1e-9, derivative=order)
        assert np.abs(left - right).max() <= 1e-4 * max(1.0, float(np.abs(left).max())), order
    ctrl = np.matmul(POWER_TO_BEZIER, poly.coefficients)
    for i in range(poly.num_segments):
        assert in_box_rc(grid.world_to_grid(ctrl[i]), c.boxes[c.piece_box[i]]).all(), i
    assert poly.max_speed() <= 0.5 * (1 + 1e-9) and poly.max_acceleration() <= 0.5 * (1 + 1e-9)


class NoQp(QpBackend):
    """A backend whose general QPs cannot be set up and whose banded corridor solve never
    converges (minimum snap's solves still work)."""

    def open_qp(self, *args, **kwargs):
        raise MinSnapError("forced: no QP solver (test)")

    def solve_corridor(self, *args, **kwargs):
        return None


def test_failed_corridor_falls_back_to_minimum_snap_and_says_why():
    grid = room()
    inflated = inflate(grid, 0.1)
    pts = np.array([grid.cell_to_world(50, 10), grid.cell_to_world(50, 50), grid.cell_to_world(5, 70)])
    r = smooth_safe(pts, LIM, inflated.points_free, RES / 2, method="corridor", inflated=inflated,
                    backend=NoQp())
    assert r.fallback == "minimum_snap" and r.polynomial is not None and r.collision_free
    assert "forced: no QP solver" in r.message and r.method == "corridor"
    none = smooth_safe(pts, LIM, inflated.points_free, RES / 2, method="corridor")  # no grid
    assert none.fallback == "minimum_snap" and "needs the inflated grid" in none.message


def _straight_case():
    grid = room()
    inflated = inflate(grid, 0.1)
    pts = np.array([grid.cell_to_world(50, 8), grid.cell_to_world(50, 72)])
    return grid, inflated, pts


def test_retimed_straight_line_is_near_the_trapezoid_bound():
    """A straight 3.2 m line: the time-optimal rest-to-rest motion is the trapezoid
    L / v + v / a (closed form); the retimed corridor trajectory is C3, so it may only
    lose the smoothing width at the ends, and it beats the QP's own timing."""
    grid, inflated, pts = _straight_case()
    length = float(np.hypot(*(pts[1] - pts[0])))
    bound = length / 0.5 + 0.5 / 0.5
    fast = corr.corridor_trajectory(pts, inflated, LIM)
    slow = corr.corridor_trajectory(pts, inflated, LIM, CorridorOptions(retime=False))
    assert re.search(r"retimed \d+ piece\(s\)", fast.message), fast.message
    poly = fast.polynomial
    assert bound <= poly.duration_s <= 1.05 * bound
    assert poly.duration_s < slow.polynomial.duration_s
    assert poly.max_speed() <= 0.5 * (1 + 1e-9) and poly.max_acceleration() <= 0.5 * (1 + 1e-9)
    ends = poly.evaluate(np.array([0.0, poly.duration_s]))
    assert np.allclose(ends, pts, atol=1e-9)
    for order in (1, 2, 3):  # at rest at both ends: v, a and jerk zero
        d = poly.evaluate(np.array([0.0, poly.duration_s]), derivative=order)
        assert np.allclose(d, 0.0, atol=1e-6), order


def test_thin_l_corridor_is_not_slower_than_stop_and_turn():
    from biastar_ms_ros.bench.smoothing import thin_l_case

    case = thin_l_case()
    r = smooth_safe(case.critical, case.limits, case.inflated.points_free,
                    0.5 * case.inflated.grid.resolution, method="corridor", inflated=case.inflated)
    stop = smooth_safe(case.critical, case.limits, case.inflated.points_free,
                       0.5 * case.inflated.grid.resolution, method="none")
    assert r.fallback is None and r.collision_free, r.message
    assert r.trajectory.duration_s <= stop.trajectory.duration_s


@pytest.mark.parametrize("long_solver, says, solver", [
    ("banded", "one banded interior point solve", "interior_point"),
    ("windows", "windows", "osqp_windows")])
def test_long_winding_maze_is_smoothed_without_fallback(long_solver, says, solver):
    grid, pts_rc = comb_maze()
    inflated = inflate(grid, 0.0)
    pts = grid.grid_to_world(pts_rc)
    r = smooth_safe(pts, LIM, inflated.points_free, RES / 2, method="corridor", inflated=inflated,
                    corridor=CorridorOptions(long_solver=long_solver))
    assert r.fallback is None and r.collision_free, r.message
    assert r.corridor.boxes.shape[0] > 200 and says in r.message, r.message
    assert r.solver_used == solver and r.polynomial.solver_used == solver  # who did the work
    poly = r.polynomial
    # independent dense check: samples every quarter cell or closer (|v| <= 0.5 m/s), all
    # in free cells
    n = int(np.ceil(0.5 * poly.duration_s / (RES / 4))) + 2
    xy = poly.evaluate(np.linspace(0.0, poly.duration_s, n))
    cells = np.floor(grid.world_to_grid(xy)).astype(int)
    assert not inflated.blocked[cells[:, 0], cells[:, 1]].any()
    assert poly.max_speed() <= 0.5 * (1 + 1e-6) and poly.max_acceleration() <= 0.5 * (1 + 1e-6)
    ends = np.array([0.0, poly.duration_s])
    assert np.allclose(poly.evaluate(ends), pts[[0, -1]], atol=1e-9)
    assert np.allclose(poly.evaluate(ends, derivative=1), 0.0, atol=1e-9)
    stop = smooth_safe(pts, LIM, inflated.points_free, RES / 2, method="none")
    assert poly.duration_s <= stop.trajectory.duration_s


@pytest.mark.parametrize("long_solver", LONG_SOLVERS)
def test_long_corridor_checks_the_budget_before_every_unit(long_solver):
    """The windows poll before every window, the banded solve before every interior point
    step (both bounded work)."""
    grid, pts_rc = comb_maze()
    inflated = inflate(grid, 0.0)
    pts = grid.grid_to_world(pts_rc)
    calls = []

    def stop_after_three() -> bool:
        calls.append(1)
        return len(calls) > 3

    with pytest.raises(PlanInterrupted) as exc:
        corr.corridor_trajectory(pts, inflated, LIM, CorridorOptions(long_solver=long_solver),
                                 budget=Budget(None, stop_after_three))
    assert exc.value.status == "cancelled" and exc.value.stage == "smoothing"
    assert len(calls) == 4  # units 1-3 ran, the 4th poll stopped before its work
    with pytest.raises(PlanInterrupted):  # a stop is not a corridor failure: no fallback
        smooth_safe(pts, LIM, inflated.points_free, RES / 2, method="corridor",
                    inflated=inflated, budget=Budget(None, lambda: True))


def test_sampled_scale_is_a_lower_bound_of_the_exact_limit_scale():
    """The retimed curve is compared with the QP's timing through this bound first: it must
    never exceed the exact (root-found) factor."""
    from biastar_ms_ros.planning.smoothing.polynomial import PiecewisePolynomial
    from biastar_ms_ros.planning.smoothing.min_snap.time_allocation import limit_time_scale

    rng = np.random.default_rng(11)
    for _ in range(5):
        coef = rng.normal(size=(6, 8, 2))
        poly = PiecewisePolynomial(coef, rng.uniform(0.5, 2.0, 6), solver_used="osqp")
        lower = corr.sampled_scale(poly, LIM)
        exact = limit_time_scale(poly, LIM, allow_speedup=True)
        assert 0.0 < lower <= exact * (1 + 1e-12)
        assert lower >= 0.5 * exact  # and not a vacuous one


def test_corridor_ramp_fraction_reaches_the_corridor_options(monkeypatch):
    """PlannerConfig.corridor_ramp_fraction -> SmoothingOptions.corridor.ramp_fraction
    (what corridor_trajectory is called with) -> the retiming's kernel width
    ramp_fraction * v_max / a_max seconds."""
    seen, widths = [], []
    real_corridor, real_retime = corr.corridor_trajectory, corr.retime_curve

    def spy_corridor(pts, inflated, limits, options, **kw):
        seen.append(options.ramp_fraction)
        return real_corridor(pts, inflated, limits, options, **kw)

    def spy_retime(ctrl, lo, hi, vmax, amax, ramp_s, **kw):
        widths.append(ramp_s)
        return real_retime(ctrl, lo, hi, vmax, amax, ramp_s, **kw)

    monkeypatch.setattr(corr, "corridor_trajectory", spy_corridor)
    monkeypatch.setattr(corr, "retime_curve", spy_retime)
    _grid, _planner, r = _plan("corridor", corridor_ramp_fraction=0.37)
    assert r.ok and r.smoother_info["fallback"] is None, r.message
    assert seen == [0.37]
    assert widths == [pytest.approx(0.37 * 0.5 / 0.5)]
    assert PlannerConfig().corridor_ramp_fraction == CorridorOptions().ramp_fraction


def _ramp_runs(start, goal, fractions):
    """(snap integral, duration s) of corridor plans in the room from cell ``start`` to
    ``goal`` (radius 0.1 m, v = a = 0.5) at every ramp fraction; each plan retimed, no
    fallback."""
    grid = room()
    runs = []
    for fraction in fractions:
        planner = Planner(PlannerConfig(robot_radius_m=0.1, smoother="corridor",
                                        max_velocity=0.5, max_acceleration=0.5,
                                        sample_period_s=0.05, corridor_ramp_fraction=fraction))
        r = planner.plan(grid, grid.cell_to_world(*start), grid.cell_to_world(*goal))
        assert r.ok and r.smoother_info["fallback"] is None, r.message
        assert re.search(r"retimed \d+ piece\(s\)", r.smoother_info["message"]), r.message
        runs.append((r.metrics["integrated_snap_sq"], r.metrics["duration_s"]))
    return runs


@pytest.mark.parametrize("goal", [(50, 72), (5, 50)], ids=["straight", "l_turn"])
def test_larger_corridor_ramp_fraction_is_smoother_and_not_faster(goal):
    """Hand-made cases in the room (a straight 3.2 m line, one L turn): a wider smoothing
    of the time law gives a lower snap integral and a duration that is not shorter."""
    runs = _ramp_runs((50, 8 if goal == (50, 72) else 10), goal, (0.1, 0.3, 1.0))
    snaps, durations = zip(*runs)
    assert snaps[0] > snaps[1] > snaps[2], runs
    assert durations[0] <= durations[1] <= durations[2], runs


def test_snap_decreases_monotonically_with_the_ramp_fraction_in_the_room():
    """The room case (50, 10) -> (8, 70) whose retimed pieces get subdivided shorter than
    the time-law grid: a wider smoothing must still lower the snap integral at every step
    (it jumped by 1000 x at 0.7 and 1.0 when the boundary derivatives were local fits),
    and the duration must not shrink."""
    runs = _ramp_runs((50, 10), (8, 70), (0.1, 0.3, 0.5, 0.7, 1.0))
    snaps, durations = zip(*runs)
    assert all(a > b for a, b in zip(snaps, snaps[1:])), runs
    assert all(a <= b * (1 + 1e-9) for a, b in zip(durations, durations[1:])), runs


class NoInteriorPoint(QpBackend):
    """A backend whose banded interior point solve never converges (injected)."""

    def solve_corridor(self, *args, **kwargs):
        return None


def test_a_banded_solve_that_does_not_converge_runs_the_windows_and_says_so():
    grid, pts_rc = comb_maze()
    inflated = inflate(grid, 0.0)
    pts = grid.grid_to_world(pts_rc)
    r = smooth_safe(pts, LIM, inflated.points_free, RES / 2, method="corridor",
                    inflated=inflated, backend=NoInteriorPoint())
    assert r.fallback is None and r.collision_free, r.message
    assert r.solver_used == "osqp_windows"
    assert "in windows of 60 (the banded solve did not converge)" in r.message, r.message


def test_the_windows_agree_with_the_banded_optimum_on_a_long_corridor():
    """The same QP shape two ways, timed by the QP's own times (no retiming): the windows'
    receding horizon (half of every window kept) is within 1 % of the one-solve optimum."""
    grid, pts_rc = comb_maze()
    inflated = inflate(grid, 0.0)
    pts = grid.grid_to_world(pts_rc)
    out = {}
    for long_solver in LONG_SOLVERS:
        res = corr.corridor_trajectory(pts, inflated, LIM, CorridorOptions(long_solver=long_solver,
                                                                           retime=False))
        out[res.solver] = res.polynomial
    banded, windows = out["interior_point"], out["osqp_windows"]
    assert windows.duration_s == pytest.approx(banded.duration_s, rel=0.01)
    assert windows.snap_cost() == pytest.approx(banded.snap_cost(), rel=0.05)


@pytest.mark.parametrize("ramp_fraction, branch", [(0.1, "retimed"), (1.0, "qp")])
def test_the_faster_of_the_retimed_and_the_qp_timing_is_kept(ramp_fraction, branch):
    """Both branches of the timing choice on the thin L: with a narrow smoothing kernel the
    retimed curve is faster than the QP's own timing and is kept; with a wide one it is
    slower and the QP's timing (the same curve as with ``retime=False``) is kept."""
    from biastar_ms_ros.bench.smoothing import thin_l_case

    case = thin_l_case()
    opts = CorridorOptions(ramp_fraction=ramp_fraction)
    r = corr.corridor_trajectory(case.critical, case.inflated, case.limits, opts)
    qp_timed = corr.corridor_trajectory(case.critical, case.inflated, case.limits,
                                        dataclasses.replace(opts, retime=False)).polynomial
    if branch == "retimed":
        assert re.search(r"retimed \d+ piece\(s\)", r.message), r.message
        assert r.polynomial.duration_s < qp_timed.duration_s
    else:
        assert "retimed slower" in r.message, r.message
        assert r.polynomial.duration_s == qp_timed.duration_s
        assert np.array_equal(r.polynomial.coefficients, qp_timed.coefficients)


def test_short_corridor_solvers_agree_and_osqp_takes_a_solve_the_banded_one_gives_up():
    """The room's short corridor: the banded interior point solve (default) and OSQP
    (``short_solver='osqp'``) solve the same QPs (OSQP to its 1e-5 tolerance): the same
    refinement, durations within 1 %; a backend whose banded solve never converges gets
    every solve from OSQP (solver 'osqp'), no fallback."""
    grid = room()
    inflated = inflate(grid, 0.1)
    pts = np.array([grid.cell_to_world(50, 10), grid.cell_to_world(50, 50),
                    grid.cell_to_world(5, 50), grid.cell_to_world(5, 70)])
    banded = corr.corridor_trajectory(pts, inflated, LIM)
    osqp = corr.corridor_trajectory(pts, inflated, LIM, CorridorOptions(short_solver="osqp"))
    assert banded.solver == "interior_point" and osqp.solver == "osqp"
    assert banded.refine_accepted == osqp.refine_accepted
    assert abs(banded.polynomial.duration_s / osqp.polynomial.duration_s - 1.0) <= 0.01
    fallback = corr.corridor_trajectory(pts, inflated, LIM, backend=NoInteriorPoint())
    assert fallback.solver == "osqp" and "(banded interior point)" not in fallback.message
    assert fallback.polynomial.duration_s == pytest.approx(osqp.polynomial.duration_s, rel=1e-12)
