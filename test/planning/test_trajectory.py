"""Tests for biastar_ms_ros.planning.trajectory (limits, sampling, stop-and-turn, metrics);
the polyline helpers' are in test_polyline.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biastar_ms_ros.planning.metrics import trajectory_metrics
from biastar_ms_ros.planning.polyline import densify_polyline
from biastar_ms_ros.planning.smoothing.stop_and_turn import stop_and_turn_trajectory
from biastar_ms_ros.planning.smoothing.min_snap.time_allocation import (
    cornering_knot_speeds,
    curvature_limited_speed_profile,
    profile_segment_times,
    rest_to_rest_time,
    turn_angles,
)
from biastar_ms_ros.planning.trajectory import Limits, Trajectory, heading_from_velocity, sample_times, time_step_for_spacing

LIM = Limits(max_velocity=0.5, max_acceleration=1.0)


def test_limits_defaults_and_validation():
    assert Limits() == Limits(0.5, 1.0)
    with pytest.raises(ValueError):
        Limits(max_velocity=0.0).validate()
    with pytest.raises(ValueError):
        Limits(max_acceleration=float("nan")).validate()


def test_rest_to_rest_time_trapezoid_and_triangle():
    # v^2/a = 0.25 m: 1 m is a trapezoid, 0.1 m a triangle.
    t = rest_to_rest_time(np.array([1.0, 0.1, 0.0, 0.25]), LIM)
    assert t[0] == pytest.approx(1.0 / 0.5 + 0.5 / 1.0)
    assert t[1] == pytest.approx(2.0 * math.sqrt(0.1 / 1.0))
    assert t[2] == 0.0
    assert t[3] == pytest.approx(1.0)  # boundary: both formulas agree


def test_sample_times_ends_exactly_at_duration():
    t = sample_times(1.05, 0.1)
    assert t[0] == 0.0 and t[-1] == 1.05
    assert np.all(np.diff(t) > 0) and np.all(np.diff(t) <= 0.1 + 1e-12)
    assert np.array_equal(sample_times(0.0, 0.1), np.zeros(1))
    t2 = sample_times(1.0, 0.1)
    assert t2.shape[0] == 11 and t2[-1] == 1.0
    with pytest.raises(ValueError):
        sample_times(1.0, 0.0)


def test_time_step_for_spacing():
    assert time_step_for_spacing(0.5, 0.025) == pytest.approx(0.05)
    assert time_step_for_spacing(0.0, 0.025, max_dt_s=0.3) == 0.3
    assert 0.5 * time_step_for_spacing(0.5, 0.01) <= 0.01 + 1e-15


def test_heading_holds_when_at_rest_and_uses_first_motion():
    vx = np.array([0.0, 0.0, 1.0, 0.0, 0.0, -1.0])
    vy = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    h = heading_from_velocity(vx, vy)
    assert h[0] == pytest.approx(math.pi / 4) and h[1] == pytest.approx(math.pi / 4)
    assert h[3] == pytest.approx(math.pi / 4) and h[4] == pytest.approx(math.pi / 4)
    assert h[5] == pytest.approx(math.pi)
    assert np.all(heading_from_velocity(np.zeros(3), np.zeros(3), default=0.7) == 0.7)


def test_stop_and_turn_is_exact_and_within_limits():
    pts = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 0.1], [0.5, 1.0]])
    traj = stop_and_turn_trajectory(pts, LIM, 0.01)
    lengths = np.hypot(*np.diff(pts, axis=0).T)
    assert traj.duration_s == pytest.approx(float(np.sum(rest_to_rest_time(lengths, LIM))))
    assert np.allclose(traj.positions()[0], pts[0]) and np.array_equal(traj.positions()[-1], pts[-1])
    assert traj.speeds().max() <= LIM.max_velocity + 1e-12
    assert np.hypot(traj.ax, traj.ay).max() <= LIM.max_acceleration + 1e-12
    # every sample lies on the polyline
    dens = densify_polyline(pts, 1e-3)
    pos = traj.positions()
    dmin = np.min(np.hypot(pos[:, None, 0] - dens[None, :, 0], pos[:, None, 1] - dens[None, :, 1]), axis=1)
    assert dmin.max() < 1e-3
    # it stops at every vertex: speed ~ 0 around the vertex times
    knots = np.concatenate(([0.0], np.cumsum(rest_to_rest_time(lengths, LIM))))
    for tk in knots:
        i = int(np.argmin(np.abs(traj.t - tk)))
        assert traj.speeds()[i] <= LIM.max_acceleration * 0.011
    # exact integrals are infinite (acceleration jumps), and the metrics say so honestly
    m = trajectory_metrics(traj)
    assert m["costs_exact"] and math.isinf(m["integrated_jerk_sq"])


def test_stop_and_turn_degenerate_inputs():
    one = stop_and_turn_trajectory(np.array([[1.0, 2.0], [1.0, 2.0]]), LIM, 0.1)
    assert len(one) == 1 and one.duration_s == 0.0 and one.x[0] == 1.0 and one.vx[0] == 0.0
    straight = stop_and_turn_trajectory(np.array([[0, 0], [1, 0], [2, 0]], float), LIM, 0.1)
    # collinear vertex merged: one trapezoid over 2 m, no stop in the middle
    assert straight.duration_s == pytest.approx(float(rest_to_rest_time(np.array([2.0]), LIM)[0]))


def _circle_trajectory(radius: float, speed: float, n: int = 2001) -> Trajectory:
    w = speed / radius
    t = np.linspace(0.0, 2 * math.pi / w, n)
    pos = radius * np.column_stack((np.cos(w * t), np.sin(w * t)))
    vel = speed * np.column_stack((-np.sin(w * t), np.cos(w * t)))
    acc = -speed * w * np.column_stack((np.cos(w * t), np.sin(w * t)))
    jerk = speed * w * w * np.column_stack((np.sin(w * t), -np.cos(w * t)))
    return Trajectory.from_derivatives(t, pos, vel, acc, jerk)


def test_metrics_on_a_circle_match_analytic_values():
    r, v = 2.0, 0.4
    traj = _circle_trajectory(r, v)
    m = trajectory_metrics(traj, clearance_fn=lambda xy: 3.0 - np.hypot(xy[:, 0], xy[:, 1]))
    w = v / r
    assert m["max_speed"] == pytest.approx(v)
    assert m["max_acceleration"] == pytest.approx(v * w)
    assert m["max_curvature"] == pytest.approx(1.0 / r)
    assert m["length"] == pytest.approx(2 * math.pi * r, rel=1e-5)
    assert m["duration"] == pytest.approx(2 * math.pi / w)
    assert not m["costs_exact"]
    assert m["integrated_jerk_sq"] == pytest.approx((v * w * w) ** 2 * m["duration"], rel=1e-4)
    assert m["integrated_snap_sq"] == pytest.approx((v * w ** 3) ** 2 * m["duration"], rel=1e-3)
    assert m["min_clearance"] == pytest.approx(1.0)


def test_metrics_of_single_sample_are_finite():
    m = trajectory_metrics(Trajectory.at_rest(np.array([1.0, 1.0])))
    assert m["duration"] == 0.0 and m["length"] == 0.0 and m["max_curvature"] == 0.0
    assert all(math.isfinite(v) for v in m.values() if isinstance(v, float))


def test_curvature_limited_profile_straight_line_is_trapezoid():
    s = np.linspace(0.0, 2.0, 4001)
    v, a, t = curvature_limited_speed_profile(s, np.zeros_like(s), LIM)
    at = LIM.max_acceleration / math.sqrt(2.0)
    expected = 2.0 / LIM.max_velocity + LIM.max_velocity / at
    assert t[-1] == pytest.approx(expected, rel=1e-3)
    assert v.max() == pytest.approx(LIM.max_velocity) and v[0] == 0.0 and v[-1] == 0.0
    assert np.abs(a).max() <= at + 1e-9


def test_curvature_limited_profile_respects_lateral_limit():
    s = np.linspace(0.0, 3.0, 3001)
    kappa = np.full_like(s, 10.0)  # tight arc: v <= sqrt(a / sqrt2 / kappa)
    v, _, _ = curvature_limited_speed_profile(s, kappa, LIM)
    assert np.max(v ** 2 * 10.0) <= LIM.max_acceleration / math.sqrt(2.0) + 1e-12


def test_turn_angles():
    pts = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [1, 0]], float)
    assert np.allclose(turn_angles(pts), [0.0, math.pi / 2, 3 * math.pi / 4])
    assert turn_angles(pts[:2]).shape == (0,)


def test_cornering_knot_speeds_stop_only_where_needed():
    pts = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [2, 0.5], [4, 0.5]], float)
    v = cornering_knot_speeds(pts, LIM)
    assert v[0] == 0.0 and v[-1] == 0.0
    assert v[1] == pytest.approx(LIM.max_velocity)  # straight on
    assert 0.0 < v[2] < LIM.max_velocity  # 90 degree turn: slower
    assert v[3] == pytest.approx(0.0, abs=1e-12)  # reversal: stop
    assert np.all(v <= LIM.max_velocity + 1e-12)
    seg = np.hypot(*np.diff(pts, axis=0).T)
    assert np.all(np.abs(np.diff(v ** 2)) <= 2 * LIM.max_acceleration * seg + 1e-12)  # reachable


def test_profile_segment_times():
    # all vertex speeds 0: the rest-to-rest trapezoid / triangle
    lengths = np.array([1.0, 0.1, 2.0])
    assert np.allclose(profile_segment_times(lengths, np.zeros(4), LIM), rest_to_rest_time(lengths, LIM))
    # cruising through: length / v_max
    assert profile_segment_times(np.array([2.0]), np.full(2, 0.5), LIM)[0] == pytest.approx(4.0)
    # accelerate 0 -> 0.5 (0.5 s over 0.125 m), then cruise 0.875 m (1.75 s)
    assert profile_segment_times(np.array([1.0]), np.array([0.0, 0.5]), LIM)[0] == pytest.approx(2.25)
    # a straight polyline timed through its vertices equals one trapezoid over the whole
    pts = np.column_stack((np.linspace(0.0, 3.0, 7), np.zeros(7)))
    t = profile_segment_times(np.hypot(*np.diff(pts, axis=0).T), cornering_knot_speeds(pts, LIM), LIM)
    assert t.sum() == pytest.approx(float(rest_to_rest_time(np.array([3.0]), LIM)[0]))


def test_step_lengths_are_numpys_chord_lengths_once_per_trajectory():
    """Trajectory.step_lengths: np.hypot of the position differences (what path_length
    and cumulative_arc_length compute), read-only, computed once and shared, recomputed
    when the position arrays are replaced; the length metric and the arc-length path's
    times use it with the same values."""
    from biastar_ms_ros.planning.metrics import trajectory_metrics
    from biastar_ms_ros.planning.polyline import cumulative_arc_length, path_length
    from biastar_ms_ros.planning.smoothing.safe import _times_by_arc_length
    rng = np.random.default_rng(2)
    for n in (0, 1, 2, 500):
        p = np.cumsum(rng.normal(size=(n, 2)) * rng.choice([1e-6, 1.0, 1e4], (n, 1)), axis=0)
        z = np.zeros(n)
        traj = Trajectory(t=np.arange(n) * 0.1, x=p[:, 0].copy(), y=p[:, 1].copy(), vx=z, vy=z,
                          ax=z, ay=z, jx=z, jy=z, heading=z)
        steps = traj.step_lengths()
        np.testing.assert_array_equal(steps, np.hypot(*np.diff(p, axis=0).T) if n else z[:0])
        assert steps.shape == (max(n - 1, 0),) and not steps.flags.writeable
        assert traj.step_lengths() is steps  # once
        assert trajectory_metrics(traj)["length"] == path_length(p)
        if n:
            path = p[:: max(1, n // 7)]
            s_path, s_traj = cumulative_arc_length(path), cumulative_arc_length(p)
            if s_traj[-1] > 0 and s_path[-1] > 0:
                s_path = s_path * (s_traj[-1] / s_path[-1])
            keep = np.concatenate(([True], np.diff(s_traj) > 0))
            want = (np.interp(s_path, s_traj[keep], traj.t[keep]) if keep.sum() > 1
                    else np.zeros(len(path)))
            want[-1] = traj.t[-1]
            np.testing.assert_array_equal(_times_by_arc_length(path, traj),
                                          np.maximum.accumulate(want))
        if n >= 2:  # new position arrays: new lengths
            traj.x = traj.x * 2.0
            np.testing.assert_array_equal(traj.step_lengths(),
                                          np.hypot(np.diff(traj.x), np.diff(traj.y)))


def test_step_lengths_with_repeated_differences_equal_numpys():
    """The compiled chord lengths call hypot once per run of equal differences: runs, runs
    equal in one axis only, signed zeros, NaN and inf, and a stop-and-turn trajectory
    (its cruise repeats the differences) give numpy's np.hypot of the differences."""
    from biastar_ms_ros.planning.smoothing.stop_and_turn import stop_and_turn_trajectory
    rng = np.random.default_rng(9)
    d = np.repeat(rng.normal(size=(40, 2)), rng.integers(1, 6, 40), axis=0)
    d[::7, 1] = rng.normal(size=d[::7, 1].shape)  # equal dx, another dy
    d[5::11, 0] = -d[5::11, 0]
    d[3:6] = [[0.0, 1.0], [-0.0, 1.0], [0.0, -1.0]]
    d[20:23] = [[np.nan, 1.0], [np.nan, 1.0], [np.inf, 2.0]]
    p = np.vstack(([0.0, 0.0], np.cumsum(d, axis=0)))
    trajs = [Trajectory(t=np.arange(len(p)) * 0.1, x=p[:, 0].copy(), y=p[:, 1].copy(),
                        vx=p[:, 0], vy=p[:, 0], ax=p[:, 0], ay=p[:, 0], jx=p[:, 0],
                        jy=p[:, 0], heading=p[:, 0]),
             stop_and_turn_trajectory(np.cumsum(rng.uniform(-3, 3, (9, 2)), axis=0),
                                      Limits(max_velocity=0.5, max_acceleration=0.5), 0.05)]
    for traj in trajs:
        want = np.hypot(*np.diff(traj.positions(), axis=0).T)
        np.testing.assert_array_equal(traj.step_lengths(), want)
