"""The minimum snap smoother's collision repair loop (planning/smoothing/min_snap/repair.py)
and the dispatch around it (smooth_safe): midpoints, stops at the colliding segments,
stop-and-turn, the notes of every fallback."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biastar_ms_ros.planning.smoothing import smooth_safe
from biastar_ms_ros.planning.smoothing.min_snap.solve import add_extra_control_points, minimum_snap
from biastar_ms_ros.planning.trajectory import Limits

from min_snap_cases import LIM, NO_SPLIT, ZIGZAG, assert_contains_in_order, knots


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


def test_default_smoothing_of_the_l_corridor_needs_no_fix_and_beats_stop_and_turn():
    is_free, pts = _l_corridor()
    res = smooth_safe(pts, LIM, is_free, RES / 2)
    assert res.fallback is None and res.collision_free and res.collision_fixes == 0
    assert res.polynomial is not None and res.iterations == 1
    assert_contains_in_order(res.control_points, pts)
    dense = res.polynomial.evaluate(np.linspace(0.0, res.polynomial.duration_s, 50001))
    assert np.all(is_free(dense))
    # one corner only: stop-and-turn stops once; the smooth ramps cost about as much
    stop = smooth_safe(pts, LIM, is_free, RES / 2, method="none").trajectory.duration_s
    assert res.trajectory.duration_s < 1.1 * stop
    old = smooth_safe(pts, LIM, is_free, RES / 2, time_allocation="trapezoid", refine_iterations=0, **NO_SPLIT)
    assert old.trajectory.duration_s > 1.5 * stop and old.collision_fixes > 0


def test_auto_pieces_are_not_shorter_than_two_cells():
    fast = Limits(max_velocity=0.1, max_acceleration=5.0)  # v^2 / a = 2 mm
    pts = np.array([[0.0, 0.0], [1.0, 0.0]])
    res = smooth_safe(pts, fast, lambda xy: np.ones(len(xy), bool), 0.025)
    assert res.control_points.shape[0] == 11  # 0.1 m pieces, not 2 mm
    assert res.trajectory.speeds().max() <= fast.max_velocity * (1 + 1e-6)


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
