"""Tests for biastar_ms_ros.planning.smoothing.bezier (paper eq. 19 baseline)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biastar_ms_ros.planning.smoothing.bezier import (
    bernstein_basis,
    bezier_curve,
    bezier_evaluate,
    bezier_samples_by_spacing,
    bezier_trajectory,
)
from biastar_ms_ros.planning.metrics import trajectory_metrics
from biastar_ms_ros.planning.smoothing.min_snap.solve import add_extra_control_points
from biastar_ms_ros.planning.smoothing import smooth_safe
from biastar_ms_ros.planning.polyline import path_length
from biastar_ms_ros.planning.trajectory import Limits

LIM = Limits(max_velocity=0.5, max_acceleration=1.0)


def _de_casteljau(points: np.ndarray, u: float) -> np.ndarray:
    p = np.array(points, dtype=float)
    while p.shape[0] > 1:
        p = (1.0 - u) * p[:-1] + u * p[1:]
    return p[0]


def _walk(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.uniform(-1.0, 1.0, (n, 2)), axis=0) + np.array([50.0, 20.0])


def test_matches_de_casteljau_and_eq19():
    pts = _walk(9, seed=1)
    u = np.linspace(0.0, 1.0, 37)
    ours = bezier_evaluate(pts, u)
    ref = np.array([_de_casteljau(pts, x) for x in u])
    assert np.allclose(ours, ref, atol=1e-12)
    # eq. 19 literally, 1-based indices: sum C(k-1, i-1) (1-t)^(k-i) t^(i-1) P_i
    k = pts.shape[0]
    t = 0.3
    lit = sum(math.comb(k - 1, i - 1) * (1 - t) ** (k - i) * t ** (i - 1) * pts[i - 1] for i in range(1, k + 1))
    assert np.allclose(bezier_evaluate(pts, np.array([t]))[0], lit, atol=1e-12)


def test_bernstein_rows_sum_to_one_for_high_degree():
    b = bernstein_basis(2000, np.linspace(0.0, 1.0, 101))
    assert np.all(np.isfinite(b)) and np.all(b >= 0)
    assert np.allclose(b.sum(axis=1), 1.0, atol=1e-10)
    assert b[0, 0] == 1.0 and b[-1, -1] == 1.0
    # the windowed evaluation used for curves equals the full Bernstein sum
    pts = _walk(2001, seed=9)
    u = np.linspace(0.0, 1.0, 301)
    assert np.allclose(bezier_evaluate(pts, u), bernstein_basis(2000, u) @ pts, atol=1e-9)


@pytest.mark.parametrize("n", [2, 3, 500])
def test_endpoints_are_first_and_last_control_point(n):
    pts = _walk(n, seed=n)
    curve = bezier_curve(pts, 200)
    assert np.array_equal(curve[0], pts[0]) and np.array_equal(curve[-1], pts[-1])
    traj = bezier_trajectory(pts, LIM, 0.05)
    assert np.array_equal(traj.positions()[0], pts[0]) and np.array_equal(traj.positions()[-1], pts[-1])


def test_500_control_points_finite_and_inside_hull():
    pts = _walk(500, seed=3)
    curve = bezier_curve(pts, 5000)
    assert np.all(np.isfinite(curve))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    assert np.all(curve >= lo - 1e-9) and np.all(curve <= hi + 1e-9)  # convex hull property
    traj = bezier_trajectory(pts, LIM, 0.1)
    for k in ("t", "x", "y", "vx", "vy", "ax", "ay", "jx", "jy", "heading"):
        assert np.all(np.isfinite(getattr(traj, k))), k
    # with the paper's extra control points (about 2000 points) it still works
    ext = add_extra_control_points(pts)
    assert np.all(np.isfinite(bezier_curve(ext, 1000)))


def test_derivative_matches_finite_difference():
    pts = _walk(12, seed=4)
    u = np.linspace(0.1, 0.9, 9)
    h = 1e-6
    fd = (bezier_evaluate(pts, u + h) - bezier_evaluate(pts, u - h)) / (2 * h)
    assert np.allclose(bezier_evaluate(pts, u, 1), fd, rtol=1e-6, atol=1e-6)


def test_smooth_timed_bezier_respects_limits_and_rests_at_ends():
    pts = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [4.0, 2.0], [4.0, 0.0]])
    traj = bezier_trajectory(pts, LIM, 0.005)
    speed = traj.speeds()
    acc = np.hypot(traj.ax, traj.ay)
    assert speed.max() <= LIM.max_velocity * (1 + 1e-6)
    assert acc.max() <= LIM.max_acceleration * (1 + 1e-6)
    assert max(speed.max() / LIM.max_velocity, acc.max() / LIM.max_acceleration) > 0.999  # tight
    for arr in (speed, acc, np.hypot(traj.jx, traj.jy)):
        assert arr[0] < 1e-12 and arr[-1] < 1e-12
    # analytic derivatives agree with finite differences of the samples
    vel_fd = np.gradient(traj.positions(), traj.t, axis=0)
    acc_fd = np.gradient(traj.velocities(), traj.t, axis=0)
    jerk_fd = np.gradient(traj.accelerations(), traj.t, axis=0)
    assert np.max(np.abs(vel_fd - traj.velocities())[1:-1]) < 1e-4
    assert np.max(np.abs(acc_fd - traj.accelerations())[1:-1]) < 1e-3
    assert np.max(np.abs(jerk_fd - traj.jerks())[1:-1]) < 1e-2
    # smooth timing: the jerk/snap integrals do not depend on the sample period
    m1 = trajectory_metrics(traj)
    m2 = trajectory_metrics(bezier_trajectory(pts, LIM, 0.05))
    assert m1["integrated_jerk_sq"] == pytest.approx(m2["integrated_jerk_sq"], rel=1e-3)
    assert m1["integrated_snap_sq"] == pytest.approx(m2["integrated_snap_sq"], rel=2e-2)


def test_speed_profile_timed_bezier_respects_limits():
    pts = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [4.0, 2.0], [4.0, 0.0]])
    traj = bezier_trajectory(pts, LIM, 0.01, timing="speed_profile")
    assert traj.speeds().max() <= LIM.max_velocity + 1e-9
    assert traj.speeds()[0] == 0.0 and traj.speeds()[-1] == 0.0
    assert np.hypot(traj.ax, traj.ay).max() <= LIM.max_acceleration * 1.02  # station discretisation
    assert np.all(np.diff(traj.t) > 0)
    vel_fd = np.gradient(traj.positions(), traj.t, axis=0)
    assert np.median(np.hypot(*(vel_fd - traj.velocities()).T)) < 0.01
    smooth = bezier_trajectory(pts, LIM, 0.01)
    assert traj.duration_s < smooth.duration_s  # the speed profile is faster
    with pytest.raises(ValueError):
        bezier_trajectory(pts, LIM, 0.01, timing="bogus")


def test_samples_by_spacing_bound():
    pts = _walk(30, seed=5)
    xy = bezier_samples_by_spacing(pts, 0.02)
    assert np.max(np.hypot(*np.diff(xy, axis=0).T)) <= 0.02 + 1e-12
    assert path_length(xy) <= path_length(pts)  # a Bezier curve is never longer than its polygon


def test_degenerate_inputs():
    one = bezier_trajectory(np.array([[1.0, 1.0], [1.0, 1.0]]), LIM, 0.05)
    assert len(one) == 1 and one.duration_s == 0.0
    two = bezier_trajectory(np.array([[0.0, 0.0], [1.0, 0.0]]), LIM, 0.05)
    assert np.allclose(two.y, 0.0) and two.x[-1] == 1.0
    assert np.array_equal(bezier_curve(np.array([[2.0, 3.0]]), 3), np.array([[2.0, 3.0]] * 3))
    with pytest.raises(ValueError):
        bezier_curve(np.array([[0.0, 0.0], [1.0, 1.0]]), 0)


def test_smooth_safe_bezier_reports_collisions_honestly():
    # corridor 0.3 m wide around an L: the Bezier curve cuts the inner corner
    res_m = 0.1

    def is_free(xy):
        xy = np.asarray(xy)
        in_h = (xy[:, 1] >= 0.0) & (xy[:, 1] < 0.3) & (xy[:, 0] >= 0.0) & (xy[:, 0] < 3.0)
        in_v = (xy[:, 0] >= 2.7) & (xy[:, 0] < 3.0) & (xy[:, 1] >= 0.0) & (xy[:, 1] < 3.0)
        return in_h | in_v

    pts = np.array([[0.15, 0.15], [2.85, 0.15], [2.85, 2.85]])
    for extra in (False, True):
        r = smooth_safe(pts, LIM, is_free, res_m / 2, method="bezier", extra_control_points=extra)
        assert r.method == "bezier" and r.polynomial is None and r.fallback is None
        assert not r.collision_free and r.collision_fixes == 0 and "collide" in r.message
    # a straight corridor: the Bezier curve of collinear points is the segment itself
    straight = np.array([[0.15, 0.15], [1.0, 0.15], [2.5, 0.15]])
    r = smooth_safe(straight, LIM, is_free, res_m / 2, method="bezier")
    assert r.collision_free and "collision free" in r.message
