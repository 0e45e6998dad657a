"""Tests for biastar_ms_ros.planning.polyline: lengths, splitting, clean-up, headings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biastar_ms_ros.planning.polyline import (cumulative_arc_length, densify_polyline, headings,
                                              merge_collinear_points, path_length,
                                              remove_duplicate_points, split_polyline)


def test_path_length():
    assert path_length(np.zeros((0, 2))) == 0.0
    assert path_length(np.array([[3, 4]])) == 0.0
    assert path_length(np.array([[0, 0], [3, 4], [3, 5]])) == pytest.approx(6.0)
    assert path_length(np.array([[0, 0], [1, 0], [2, 1]])) == pytest.approx(1 + math.sqrt(2))


def test_densify_polyline_spacing_and_vertices():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.33]])
    d = densify_polyline(pts, 0.1)
    steps = np.hypot(*np.diff(d, axis=0).T)
    assert np.all(steps <= 0.1 + 1e-12)
    for p in pts:
        assert np.min(np.hypot(*(d - p).T)) < 1e-12
    assert path_length(d) == pytest.approx(path_length(pts))


def _split_by_hand(pts, max_len, slack=0.0):
    """Oracle: the pieces segment by segment with a Python loop."""
    out, seg_of = [], []
    for i in range(len(pts) - 1):
        a, b = pts[i], pts[i + 1]
        n = max(1, math.ceil(math.hypot(*(b - a)) / max_len - slack))
        for k in range(n):
            out.append(a if k == 0 else a + (k / n) * (b - a))
            seg_of.append(i)
    out.append(pts[-1])
    return np.array(out), np.array(seg_of)


def test_split_polyline_against_a_loop_and_keeps_vertices_exact():
    rng = np.random.default_rng(7)
    pts = np.cumsum(rng.uniform(-1.3, 1.3, (40, 2)), axis=0)
    pts[5] = pts[4]  # a zero-length segment stays one piece
    for max_len in (0.05, 0.3, 1.0, 10.0):
        got, seg = split_polyline(pts, max_len)
        want, want_seg = _split_by_hand(pts, max_len)
        assert np.allclose(got, want, atol=1e-12, rtol=0)
        assert np.array_equal(seg, want_seg)
        starts = np.flatnonzero(np.diff(np.concatenate(([-1], seg))))
        assert np.array_equal(got[starts], pts[:-1]) and np.array_equal(got[-1], pts[-1])
        assert np.hypot(*np.diff(got, axis=0).T).max() <= max_len * (1 + 1e-12)


def test_split_polyline_count_slack_keeps_a_round_off_longer_segment_whole():
    pts = np.array([[0.0, 0.0], [1.0 + 1e-12, 0.0]])
    assert split_polyline(pts, 0.25)[0].shape == (6, 2)  # 4.000000000004 -> 5 pieces
    assert split_polyline(pts, 0.25, count_slack=1e-9)[0].shape == (5, 2)


def test_cumulative_arc_length_against_a_loop():
    rng = np.random.default_rng(3)
    pts = rng.uniform(-5, 5, (25, 2))
    want = [0.0]
    for a, b in zip(pts[:-1], pts[1:]):
        want.append(want[-1] + math.hypot(*(b - a)))
    assert np.allclose(cumulative_arc_length(pts), want, rtol=1e-14, atol=0)
    assert np.array_equal(cumulative_arc_length(pts[:1]), [0.0])
    assert cumulative_arc_length(np.zeros((0, 2))).shape == (0,)


def test_remove_duplicates_keeps_start_and_goal_exactly():
    pts = np.array([[0, 0], [0, 0], [1, 0], [1, 0], [2, 0], [2 + 1e-12, 0]], float)
    out = remove_duplicate_points(pts)
    assert out.shape == (3, 2)
    assert np.array_equal(out[0], pts[0]) and np.array_equal(out[-1], pts[-1])
    single = remove_duplicate_points(np.array([[3.0, 4.0], [3.0, 4.0]]))
    assert single.shape == (1, 2)


def test_merge_collinear_keeps_turns_and_reversals():
    pts = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [2, 0.5]], float)
    out = merge_collinear_points(pts)
    assert np.array_equal(out, np.array([[0, 0], [2, 0], [2, 1], [2, 0.5]], float))


def _headings_loop(points: np.ndarray, goal_yaw: float, start_yaw: float) -> np.ndarray:
    """The loop form of the planner's old _headings (now polyline.headings) (yaw to the next point, held at rest)."""
    n = len(points)
    yaw = np.full(n, float(goal_yaw))
    if n >= 2:
        d = np.diff(points, axis=0)
        seg = np.arctan2(d[:, 1], d[:, 0])
        moving = np.hypot(d[:, 0], d[:, 1]) > 1e-12
        last = float(start_yaw)
        for i in range(n - 1):
            if moving[i]:
                last = float(seg[i])
            yaw[i] = last
    return yaw


def test_vectorised_headings_match_the_loop():
    """The planner's rule (pinned by the golden plans): the loop it replaced."""
    rng = np.random.default_rng(3)
    for _ in range(300):
        n = int(rng.integers(0, 30))
        pts = np.cumsum(rng.normal(size=(n, 2)) * (rng.uniform(size=(n, 1)) > 0.3), axis=0)
        gy, sy = rng.uniform(-np.pi, np.pi, 2)
        new = headings(pts, gy, sy)
        assert np.array_equal(new, _headings_loop(pts, gy, sy))
    # a hand-made case: at rest first (start yaw), then east, a pause (held), then north
    pts = np.array([[0, 0], [0, 0], [1, 0], [1, 0], [1, 1]], dtype=float)
    np.testing.assert_array_equal(headings(pts, 0.5, -1.0),
                                  [-1.0, 0.0, 0.0, np.pi / 2, 0.5])


def test_headings_without_goal_yaw_and_at_rest():
    """The one headings rule: the start yaw until the path first moves, the last moving
    segment's direction at the end when no goal yaw is given."""
    pts = np.array([[0, 0], [1, 0], [1, 0], [1, 1], [0, 1]], float)
    assert headings(pts, goal_yaw=0.25) == pytest.approx([0.0, 0.0, math.pi / 2, math.pi, 0.25])
    # leading duplicates keep the start yaw; without goal yaw the last keeps the last segment's
    yaw = headings(np.array([[0, 0], [0, 0], [0, 1]], float), start_yaw=0.3)
    np.testing.assert_array_equal(yaw, [0.3, math.pi / 2, math.pi / 2])
    np.testing.assert_array_equal(headings(np.array([[0, 0], [0, 0]], float), None, 0.7),
                                  [0.7, 0.7])
    assert headings(np.array([[2.0, 2.0]]), None, start_yaw=1.0) == pytest.approx([1.0])
    assert headings(np.array([[2.0, 2.0]]), -2.0, start_yaw=1.0) == pytest.approx([-2.0])
    assert len(headings(np.zeros((0, 2)))) == 0


def _headings_numpy(points, goal_yaw=None, start_yaw=0.0):
    """headings() before its compiled pass (the vectorised numpy form)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    n = len(pts)
    yaw = np.full(n, float(start_yaw) if goal_yaw is None else float(goal_yaw))
    if n >= 2:
        d = np.diff(pts, axis=0)
        seg = np.arctan2(d[:, 1], d[:, 0])
        moving = np.hypot(d[:, 0], d[:, 1]) > 1e-12
        last = np.maximum.accumulate(np.where(moving, np.arange(n - 1), -1))
        yaw[:-1] = np.where(last >= 0, seg[np.maximum(last, 0)], float(start_yaw))
        if goal_yaw is None:
            yaw[-1] = yaw[-2]
    return yaw


def test_compiled_headings_equal_the_numpy_headings():
    """Bit for bit on random paths and hostile ones: steps of 1e-12 (a rounding either
    side), huge and tiny coordinates, NaN and inf vertices, 0, 1 and 2 vertices, with and
    without a goal yaw."""
    rng = np.random.default_rng(12)
    cases = [np.cumsum(rng.normal(size=(int(rng.integers(0, 60)), 2))
                       * (rng.uniform(size=(1, 1)) > 0.3), axis=0) for _ in range(200)]
    cases.append(rng.normal(size=(5000, 2)) * 1e300)
    step = np.array([[0.0, 0.0], [1e-12, 0.0], [1e-12 + 1e-12, 0.0], [np.nextafter(3e-12, 1), 0.0],
                     [3e-12, 7e-13], [3e-12, 7e-13 + 1e-28]])
    cases += [step, step * 1e-300, step + 1e6,
              np.array([[0.0, 0.0], [np.nan, 1.0], [2.0, 2.0], [np.inf, 0.0], [1.0, -np.inf]]),
              np.zeros((0, 2)), np.array([[1.0, 2.0]]), np.array([[1.0, 2.0], [1.0, 2.0]]),
              np.array([[1.0, 2.0], [0.0, -3.0]])]
    for pts in cases:
        for goal in (None, 0.7, -3.0):
            for start in (0.0, 2.5):
                got = headings(pts, goal, start)
                want = _headings_numpy(pts, goal, start)
                assert got.shape == want.shape
                np.testing.assert_array_equal(got, want)
