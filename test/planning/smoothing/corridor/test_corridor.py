"""Tests for the corridor smoother (planning/smoothing/corridor_boxes.py, corridor.py, its
registry entry in safe.py) and the planner's stage 3 with it (issue 13)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.inflation import inflate
from biastar_ms_ros.planning.planner import SMOOTHERS, Planner, PlannerConfig
from biastar_ms_ros.planning.smoothing import corridor as corr
from biastar_ms_ros.planning.smoothing.corridor_boxes import CorridorError, corridor_boxes
from biastar_ms_ros.planning.smoothing.osqp_backend import QpBackend
from biastar_ms_ros.planning.smoothing.polynomial import _bernstein_matrix
from biastar_ms_ros.planning.smoothing.qp import MinSnapError
from biastar_ms_ros.planning.smoothing.safe import Interrupted, smooth_safe
from biastar_ms_ros.planning.polyline import densify_polyline
from biastar_ms_ros.planning.trajectory import Limits

RES = 0.05
LIM = Limits(0.5, 0.5)


def room(height: int = 60, width: int = 80) -> GridMap:
    """A walled room with a block in the middle and a pillar (cells, 5 cm)."""
    data = np.zeros((height, width), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    data[20:40, 30:45] = 100
    data[10:14, 60:64] = 100
    return GridMap(width=width, height=height, resolution=RES, data=data)


def _in_box_rc(p: np.ndarray, box: np.ndarray) -> np.ndarray:
    r0, r1, c0, c1 = box
    return (p[:, 0] >= r0) & (p[:, 0] <= r1 + 1) & (p[:, 1] >= c0) & (p[:, 1] <= c1 + 1)


def test_boxes_are_free_overlap_and_cover_the_polyline():
    blocked = np.zeros((40, 40), bool)
    blocked[10:20, 12:30] = True
    blocked[30:36, 12:20] = True  # beside the diagonal, inside its bounding box
    pts = np.array([[5.5, 5.5], [5.5, 35.5], [35.5, 35.5], [22.5, 10.5], [35.5, 2.5]])
    boxes, joints, owner = corridor_boxes(blocked, pts, max_growth_cells=6)
    for r0, r1, c0, c1 in boxes:  # brute force: every cell of every box free
        assert not blocked[r0:r1 + 1, c0:c1 + 1].any()
    for a, b in zip(boxes[:-1], boxes[1:]):  # consecutive boxes share a cell
        assert max(a[0], b[0]) <= min(a[1], b[1]) and max(a[2], b[2]) <= min(a[3], b[3])
    # every point of the polyline is in the box of its stretch (start -> joint 0 -> ...)
    stretch = np.vstack((pts[:1], joints))
    for i, box in enumerate(boxes):
        dense = densify_polyline(stretch[i:i + 2], 0.05)
        assert _in_box_rc(dense, box).all()
    assert np.allclose(joints[-1], pts[-1]) and list(owner) == sorted(owner)
    # the diagonal segment (35.5, 35.5) -> (22.5, 10.5) past the block needs several boxes
    assert np.count_nonzero(owner == 2) >= 2


def test_boxes_grow_within_the_cap():
    blocked = np.zeros((50, 50), bool)
    boxes, _, _ = corridor_boxes(blocked, np.array([[25.5, 25.5], [25.5, 30.5]]), max_growth_cells=3)
    assert boxes.tolist() == [[22, 28, 22, 33]]


@pytest.mark.parametrize("pts, why", [
    (np.array([[1.5, 1.5], [15.5, 1.5]]), "blocked cell"),  # crosses the wall
    (np.array([[1.5, 1.5], [99.5, 1.5]]), "outside"),
    (np.array([[1.5, 1.5], [np.nan, 1.5]]), "finite"),
    (np.array([[1.5, 1.5]]), "K >= 2"),
])
def test_bad_corridor_input_is_rejected_before_the_kernel(pts, why):
    blocked = np.zeros((20, 20), bool)
    blocked[10, :] = True
    with pytest.raises(CorridorError, match=why):
        corridor_boxes(blocked, pts)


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
    tau = np.linspace(0.0, 1.0, 201)
    for i in range(poly.num_segments):
        xy = poly.evaluate_segment(np.full(tau.shape, i), tau)
        assert _in_box_rc(grid.world_to_grid(xy), c.boxes[c.piece_box[i]]).all(), i
    # the retimed pieces: C3 at every junction, control points (hull) in the piece's box
    assert re.search(r"retimed \d+ piece\(s\)", res.message) and c.piece_box.shape[0] == poly.num_segments
    knots = poly.knot_times[1:-1]
    for order in range(4):
        left = poly.evaluate(knots - 1e-9, derivative=order)
        right = poly.evaluate(knots + 1e-9, derivative=order)
        assert np.abs(left - right).max() <= 1e-4 * max(1.0, float(np.abs(left).max())), order
    ctrl = np.matmul(np.asarray(_bernstein_matrix(7)), poly.coefficients)
    for i in range(poly.num_segments):
        assert _in_box_rc(grid.world_to_grid(ctrl[i]), c.boxes[c.piece_box[i]]).all(), i
    assert poly.max_speed() <= 0.5 * (1 + 1e-9) and poly.max_acceleration() <= 0.5 * (1 + 1e-9)


class NoQp(QpBackend):
    """A backend whose general QPs cannot be set up (minimum snap's solves still work)."""

    def open_qp(self, *args, **kwargs):
        raise MinSnapError("forced: no QP solver (test)")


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
    slow = corr.corridor_trajectory(pts, inflated, LIM, corr.CorridorOptions(retime=False))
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


def comb_maze(walls: int = 110):
    """A comb of ``walls`` one-cell walls, alternately open at the top and at the bottom
    (3-cell gaps), 12 rows high, 5 cm cells, and the serpentine polyline through it (cell
    coordinates row_f, col_f): a long winding corridor of > 200 boxes."""
    height, width = 12, 4 * walls + 4
    data = np.zeros((height, width), dtype=np.int8)
    pts = [(1.5, 0.5)]
    for k in range(walls):
        col = 4 * k + 2
        if k % 2 == 0:
            data[3:, col] = 100
            row, nxt = 1.5, 10.5
        else:
            data[:9, col] = 100
            row, nxt = 10.5, 1.5
        pts.append((row, col + 2.5))
        pts.append((nxt, col + 2.5) if k < walls - 1 else (row, col + 2.5 + 1.0))
    return GridMap(width=width, height=height, resolution=RES, data=data), np.array(pts)


@pytest.mark.parametrize("long_solver, says", [("banded", "one banded interior point solve"),
                                               ("windows", "windows")])
def test_long_winding_maze_is_smoothed_without_fallback(long_solver, says):
    grid, pts_rc = comb_maze()
    inflated = inflate(grid, 0.0)
    pts = grid.grid_to_world(pts_rc)
    r = smooth_safe(pts, LIM, inflated.points_free, RES / 2, method="corridor", inflated=inflated,
                    corridor=corr.CorridorOptions(long_solver=long_solver))
    assert r.fallback is None and r.collision_free, r.message
    assert r.corridor.boxes.shape[0] > 200 and says in r.message, r.message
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


@pytest.mark.parametrize("long_solver", ["banded", "windows"])
def test_long_corridor_polls_should_stop_before_every_unit(long_solver):
    """The windows poll before every window, the banded solve before every interior point
    step (both bounded work)."""
    grid, pts_rc = comb_maze()
    inflated = inflate(grid, 0.0)
    pts = grid.grid_to_world(pts_rc)
    calls = []

    def stop_after_three() -> bool:
        calls.append(1)
        return len(calls) > 3

    with pytest.raises(corr.CorridorFailure, match="stopped"):
        corr.corridor_trajectory(pts, inflated, LIM, corr.CorridorOptions(long_solver=long_solver),
                                 should_stop=stop_after_three)
    assert len(calls) == 4  # units 1-3 ran, the 4th poll stopped before its work
    with pytest.raises(Interrupted):
        smooth_safe(pts, LIM, inflated.points_free, RES / 2, method="corridor",
                    inflated=inflated, should_stop=lambda: True)


def test_short_move_is_not_slowed_by_the_retiming_kernel():
    """A 5 cm move with v_max / a_max = 6.7 s never gets near v_max: its time-optimal
    rest-to-rest time is 2 sqrt(L / a) (closed form); the smoothing kernel is capped at a
    tenth of the move, so the trajectory stays within 20 % of it."""
    grid = room()
    inflated = inflate(grid, 0.1)
    pts = np.array([grid.cell_to_world(50, 10), grid.cell_to_world(50, 11)])
    lim = Limits(2.0, 0.3)
    r = corr.corridor_trajectory(pts, inflated, lim)
    bang = 2.0 * np.sqrt(RES / 0.3)
    assert re.search(r"retimed \d+ piece\(s\)", r.message), r.message
    assert bang <= r.polynomial.duration_s <= 1.2 * bang
    assert r.polynomial.max_acceleration() <= 0.3 * (1 + 1e-9)


def test_topp_speeds_match_closed_forms():
    """The compiled forward / backward passes against closed forms: on a straight line the
    speed is min(v_max, sqrt(2 a s), sqrt(2 a (L - s))); on an arc of curvature kappa the
    cruise speed is min(v_max, sqrt(a_max / kappa)), and it is never exceeded."""
    from biastar_ms_ros.planning.smoothing.corridor_retime import _topp_speeds

    ds = np.full(999, 0.01)
    s = np.concatenate(([0.0], np.cumsum(ds)))
    v = _topp_speeds(ds, np.zeros(1000), 1.0, 0.5)
    want = np.minimum(1.0, np.sqrt(2.0 * 0.5 * np.minimum(s, s[-1] - s)))
    assert np.allclose(v, want, atol=1e-12)
    v = _topp_speeds(ds, np.full(1000, 4.0), 1.0, 1.0)
    assert v.max() <= 0.5 + 1e-12 and abs(v[500] - 0.5) < 1e-3
    assert v[0] == 0.0 and v[-1] == 0.0


def test_sampled_scale_is_a_lower_bound_of_the_exact_limit_scale():
    """The retimed curve is compared with the QP's timing through this bound first: it must
    never exceed the exact (root-found) factor."""
    from biastar_ms_ros.planning.smoothing.polynomial import PiecewisePolynomial
    from biastar_ms_ros.planning.smoothing.time_allocation import limit_time_scale

    rng = np.random.default_rng(11)
    for _ in range(5):
        coef = rng.normal(size=(6, 8, 2))
        poly = PiecewisePolynomial(coef, rng.uniform(0.5, 2.0, 6), solver_used="osqp")
        lower = corr._sampled_scale(poly, LIM)
        exact = limit_time_scale(poly, LIM, allow_speedup=True)
        assert 0.0 < lower <= exact * (1 + 1e-12)
        assert lower >= 0.5 * exact  # and not a vacuous one


def test_corridor_ramp_fraction_reaches_the_corridor_options(monkeypatch):
    """PlannerConfig.corridor_ramp_fraction -> SmoothingOptions.corridor.ramp_fraction
    (what corridor_trajectory is called with) -> the retiming's kernel width
    ramp_fraction * v_max / a_max seconds."""
    from biastar_ms_ros.planning.smoothing import safe

    seen, widths = [], []
    real_corridor, real_retime = safe.corridor_trajectory, corr.retime_curve

    def spy_corridor(pts, inflated, limits, options, **kw):
        seen.append(options.ramp_fraction)
        return real_corridor(pts, inflated, limits, options, **kw)

    def spy_retime(ctrl, lo, hi, vmax, amax, ramp_s, **kw):
        widths.append(ramp_s)
        return real_retime(ctrl, lo, hi, vmax, amax, ramp_s, **kw)

    monkeypatch.setattr(safe, "corridor_trajectory", spy_corridor)
    monkeypatch.setattr(corr, "retime_curve", spy_retime)
    _grid, _planner, r = _plan("corridor", corridor_ramp_fraction=0.37)
    assert r.ok and r.smoother_info["fallback"] is None, r.message
    assert seen == [0.37]
    assert widths == [pytest.approx(0.37 * 0.5 / 0.5)]
    assert PlannerConfig().corridor_ramp_fraction == corr.CorridorOptions().ramp_fraction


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


def test_time_law_reproduces_linear_samples_and_its_kernel_is_a_partition_of_unity():
    """Closed forms for the quintic B-spline time law: its kernel sums to 1 over the
    integer shifts (derivatives sum to 0), and linear samples ss_k = a + b k give
    S(t) = a + b t / dt, S' = b / dt, S'' = S''' = 0 away from the clamped ends."""
    from biastar_ms_ros.planning.smoothing.corridor_retime import _bspline5, _time_law

    x = np.linspace(0.0, 1.0, 37)
    for r in range(4):
        total = sum(_bspline5(x - k, r) for k in range(-4, 5))
        assert np.allclose(total, 1.0 if r == 0 else 0.0, atol=1e-9), r
    dt = 0.05
    ss = 2.0 + 0.3 * np.arange(200)
    tc = np.linspace(10 * dt, 180 * dt, 101)
    law = _time_law(ss, dt, tc)
    assert np.allclose(law[:, 0], 2.0 + 0.3 * tc / dt, atol=1e-9)
    assert np.allclose(law[:, 1], 0.3 / dt, atol=1e-7)
    assert np.allclose(law[:, 2:], 0.0, atol=1e-5)


def test_composed_derivatives_on_a_straight_line_are_the_time_law_along_it():
    """A straight Bezier piece with an uneven parametrisation (control points bunched at
    the start): x(t) = p0 + e S(t) for the unit direction e whatever the parameter speed,
    so every derivative is e times the time law's (closed form), the position on the
    line."""
    from biastar_ms_ros.planning.smoothing.corridor_retime import (
        _P2B, _composed_derivatives, _stations, _time_law)

    p0, e, length = np.array([1.0, 2.0]), np.array([0.6, 0.8]), 5.0
    w = np.array([0.0, 0.02, 0.05, 0.1, 0.3, 0.6, 0.85, 1.0])
    ctrl = (p0[None] + w[:, None] * length * e[None])[None]
    c = np.matmul(np.linalg.inv(_P2B), ctrl)
    u_st, s, _, _, _ = _stations(c, 64)
    assert s[-1] == pytest.approx(length, rel=1e-9)
    dt = 0.01
    tg = np.arange(400) * dt
    ss = length * (1.0 - np.cos(np.pi * np.clip(tg / tg[-1], 0, 1))) / 2.0
    tc = np.linspace(0.3, 3.7, 23)
    der = _composed_derivatives(c, u_st, s, ss, dt, tc)
    law = _time_law(ss, dt, tc)
    for r in range(4):
        want = (p0[None] if r == 0 else 0.0) + law[:, r][:, None] * e[None]
        assert np.allclose(der[:, r], want, atol=1e-6 * max(1.0, np.abs(want).max())), r
