"""Minimum snap through control points (planning/smoothing/min_snap/solve.py): extra and
split control points, the rest-to-rest segment, degenerate and random inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from biastar_ms_ros.planning.metrics import trajectory_metrics
from biastar_ms_ros.planning.polyline import remove_duplicate_points
from biastar_ms_ros.planning.smoothing import smooth_safe
from biastar_ms_ros.planning.smoothing.min_snap import solve as min_snap_
from biastar_ms_ros.planning.smoothing.min_snap.solve import add_extra_control_points, minimum_snap
from biastar_ms_ros.planning.smoothing.min_snap.solvers import QP_SOLVERS
from biastar_ms_ros.planning.trajectory import Limits

from min_snap_cases import DEGENERATE, LIM, NO_SPLIT, assert_contains_in_order, knots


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
    assert_contains_in_order(split.control_points, ext)


@pytest.mark.parametrize("split", [False, True], ids=["no_split", "split"])
@pytest.mark.parametrize("name", sorted(DEGENERATE))
@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_degenerate_inputs_are_finite(name, solver, split):
    pts = DEGENERATE[name]
    poly = minimum_snap(pts, LIM, solver=solver, **({} if split else NO_SPLIT))
    traj = poly.sample(0.05)
    for k in ("t", "x", "y", "vx", "vy", "ax", "ay", "jx", "jy", "heading"):
        assert np.all(np.isfinite(getattr(traj, k))), k
    assert poly.solver_used == solver
    cleaned = remove_duplicate_points(pts, min_snap_.MIN_SEGMENT_LENGTH_M)
    assert np.allclose(poly.control_points, knots(pts) if split else cleaned, atol=1e-8)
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
    assert np.allclose(poly.control_points, knots(pts), atol=1e-6 * max(1.0, np.abs(cleaned).max()))
    assert poly.max_speed() <= LIM.max_velocity * (1 + 1e-9)


def test_split_long_segments_and_auto_length():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.1], [1.0, 0.3]])
    out = min_snap_.split_long_segments(pts, 0.25)
    assert out.shape == (4 + 3 + 0 + 0, 2)  # 1 m -> 4 pieces, 0.1 and 0.2 m unchanged
    assert_contains_in_order(out, pts)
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


def _dedup_cases():
    rng = np.random.default_rng(12)
    for k in range(60):
        n = int(rng.integers(1, 40))
        pts = np.cumsum(rng.normal(size=(n, 2)) * 10.0 ** rng.uniform(-8, 8), axis=0)
        if k % 3 == 0 and n > 2:  # repeated points
            pts[int(rng.integers(1, n))] = pts[int(rng.integers(0, n - 1))]
        yield pts, 1e-6
    a = np.array([[0.0, 0.0], [0.75, 1.0], [0.75, 1.5], [4.0, 5.0]])  # 1.25, 0.5, 4.85.. apart
    for eps in (1.25, 0.5, 0.25, 0.0, -1.0, float("nan"), 1e300):
        yield a, eps  # exactly eps apart is a duplicate; NaN eps: the slow path
    yield np.array([[1.0, 2.0]]), 1e-6  # one point
    yield np.array([[1.0, 2.0], [1.0, 2.0]]), 1e-6  # two equal points
    yield np.array([[-1e308, 0.0], [1e308, 1e308]]), 1e-6  # the difference overflows
    yield np.asfortranarray(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])), 0.5
    ro = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    ro.flags.writeable = False
    yield ro, 0.5
    yield np.arange(12.0).reshape(3, 4)[:, ::2], 0.1  # a strided view


def test_distinct_points_equals_remove_duplicate_points():
    """minimum_snap's duplicate removal (the no-duplicate case compiled) returns what
    remove_duplicate_points returns, as a new array, for every input."""
    for pts, eps in _dedup_cases():
        with np.errstate(over="ignore"):
            want = remove_duplicate_points(pts, eps)
            got = min_snap_.distinct_points(pts, eps)
        assert got.tobytes() == want.tobytes() and got.shape == want.shape
        assert not np.shares_memory(got, pts)
        p = np.array(pts, dtype=float, order="C")
        with np.errstate(over="ignore", invalid="ignore"):
            ref = p.shape[0] > 1 and bool((np.hypot(*np.diff(p, axis=0).T) > eps).all())
        assert min_snap_._all_apart_kernel(p, float(eps)) == ref
    with pytest.raises(ValueError):
        min_snap_.distinct_points(np.array([[0.0, np.nan], [1.0, 1.0]]), 1e-6)
