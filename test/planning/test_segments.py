"""The exact chord test (planning/segments.py) against an independent exact oracle.

The oracle (test/chord_oracle.py, ``oracle_segment_free``) clips the segment against the
closed square of every cell of its bounding box (one cell wider), Liang-Barsky in exact
rational arithmetic (``fractions.Fraction`` of the float coordinates): slow, no traversal, no
tolerance. The kernel
widens squares by ``eps``; at ``eps = 0`` they must agree exactly, and the world-frame test
must never be weaker than the planner's point test at any sampling.
"""
from __future__ import annotations

import math
from unittest import mock

import numpy as np
import pytest
from chord_oracle import oracle_segment_free
from hypothesis import given, settings
from hypothesis import strategies as st

from biastar_ms_ros.planning.grid import MOVES, GridMap, step_allowed
from biastar_ms_ros.planning.inflation import inflate
from biastar_ms_ros.planning.segments import (ChordCheck, chords_free, segment_free,
                                              touch_tolerance_cells, world_chords_free)
from biastar_ms_ros.planning.visibility import line_of_sight


# ============================================================================ the rule
def test_a_segment_through_a_vertex_touches_all_four_cells():
    """The no-corner-cutting rule: a diagonal between two centres passes through the vertex
    between them and needs both side cells free."""
    for side in ((0, 1), (1, 0)):
        blocked = np.zeros((3, 3), bool)
        blocked[side] = True
        assert not segment_free(blocked, (0.5, 0.5), (1.5, 1.5))
        assert not segment_free(blocked, (1.0, 1.0), (1.0, 1.0))  # the vertex itself
    blocked = np.zeros((3, 3), bool)
    blocked[0, 1] = True
    assert segment_free(blocked, (0.5, 0.5), (1.5, 0.5))


def test_a_segment_along_a_grid_line_touches_both_sides():
    blocked = np.zeros((3, 4), bool)
    blocked[0, 2] = True
    assert not segment_free(blocked, (1.0, 0.5), (1.0, 3.5))  # on row line 1, beside (0, 2)
    assert segment_free(blocked, (1.0 + 1e-6, 0.5), (1.0 + 1e-6, 3.5))
    assert not segment_free(blocked, (1.5, 2.5), (1.0, 2.5))  # ends on the edge of (0, 2)


def test_the_grid_border_counts_as_blocked():
    blocked = np.zeros((3, 3), bool)
    assert segment_free(blocked, (0.5, 0.5), (2.5, 2.5))
    assert not segment_free(blocked, (0.0, 0.5), (0.5, 0.5))  # touches row -1
    assert not segment_free(blocked, (0.5, 0.5), (0.5, 3.0))  # touches column 3
    assert not segment_free(blocked, (0.5, 0.5), (0.5, 1e300))
    assert not segment_free(blocked, (0.5, math.nan), (0.5, 0.5))
    assert not segment_free(blocked, (0.5, 0.5), (math.inf, 0.5))


def test_the_grazing_corner_is_found_where_half_cell_samples_miss_it():
    """A chord cutting 34 um (at 5 cm cells: 6.8e-4 cells) into a blocked cell's corner between
    two samples half a cell apart: the samples are free, the chord is not."""
    blocked = np.zeros((10, 13), bool)
    blocked[5, 5] = True
    cut = 6.8e-4
    # a chord of slope -1, 0.28 cells long (its two ends are the only samples at half a
    # cell), through (5 + cut / 2, 5 + cut / 2) inside (5, 5)'s corner
    a = np.array([4.9, 5.1 + cut])
    b = np.array([5.1 + cut, 4.9])
    assert np.hypot(*(b - a)) < 0.5
    assert not blocked[tuple(np.floor([a, b]).astype(int).T)].any()
    assert not segment_free(blocked, a, b)
    assert not oracle_segment_free(blocked, a, b)
    assert segment_free(blocked, a - cut, b - cut)  # moved off the corner: free


def test_step_rule_and_line_of_sight_are_the_same_rule():
    """Centre to centre, the test is the search's move rule (8 neighbours) and the critical
    nodes' line of sight (any two cells), on random grids."""
    rng = np.random.default_rng(7)
    for _ in range(40):
        blocked = rng.random((7, 8)) < 0.3
        for r in range(7):
            for c in range(8):
                for dr, dc, _cost in MOVES:
                    b = (r + dr, c + dc)
                    if not (0 <= b[0] < 7 and 0 <= b[1] < 8):
                        continue
                    want = step_allowed(blocked, (r, c), b)
                    got = segment_free(blocked, (r + 0.5, c + 0.5), (b[0] + 0.5, b[1] + 0.5))
                    assert got == want
        cells = rng.integers(0, [7, 8], size=(30, 2))
        for a, b in zip(cells[:-1], cells[1:]):
            want = line_of_sight(blocked, tuple(a), tuple(b))
            assert segment_free(blocked, tuple(a + 0.5), tuple(b + 0.5)) == want, (a, b)


_coord = st.one_of(st.floats(-1.0, 9.0, allow_nan=False),
                   st.integers(-1, 9).map(float),  # on grid lines
                   st.integers(-2, 18).map(lambda k: k / 2.0))  # lines and centres


@settings(max_examples=400, deadline=None, derandomize=True)
@given(st.integers(0, 2 ** 31 - 1), _coord, _coord, _coord, _coord)
def test_the_kernel_equals_the_exact_oracle(seed, r0, c0, r1, c1):
    blocked = np.random.default_rng(seed).random((8, 8)) < 0.25
    want = oracle_segment_free(blocked, (r0, c0), (r1, c1))
    assert segment_free(blocked, (r0, c0), (r1, c1), eps_cells=0.0) == want
    if segment_free(blocked, (r0, c0), (r1, c1)):  # the default slack only adds blocks
        assert want


def test_chords_free_is_the_test_of_every_chord():
    rng = np.random.default_rng(3)
    blocked = rng.random((12, 12)) < 0.2
    pts = rng.uniform(0.0, 12.0, size=(200, 2))
    got = chords_free(blocked, pts)
    assert got.shape == (199,)
    assert list(got) == [segment_free(blocked, a, b) for a, b in zip(pts[:-1], pts[1:])]
    assert chords_free(blocked, pts[:1]).shape == (0,)
    assert chords_free(blocked, np.zeros((0, 2))).shape == (0,)


def test_inputs_are_validated():
    blocked = np.zeros((3, 3), bool)
    with pytest.raises(ValueError, match="2-D"):
        segment_free(np.zeros(3, bool), (0.5, 0.5), (1.5, 1.5))
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        chords_free(blocked, np.zeros((4, 3)))
    with pytest.raises(ValueError, match="eps_cells"):
        segment_free(blocked, (0.5, 0.5), (1.5, 1.5), eps_cells=-1.0)
    with pytest.raises(ValueError, match="eps_cells"):
        chords_free(blocked, np.zeros((2, 2)), eps_cells=math.nan)
    grid = GridMap(width=3, height=3, resolution=0.1)
    with pytest.raises(ValueError, match="shape"):
        world_chords_free(np.zeros((3, 4), bool), grid, np.zeros((2, 2)))


# ============================================================================ world frame
@pytest.mark.parametrize("yaw", [0.0, 0.4, -math.pi / 2])
def test_a_free_world_chord_is_free_at_every_point_for_points_free(yaw):
    """Never weaker than sampling: every point of a chord the test calls free passes
    ``InflatedGrid.points_free`` (dense samples), on rotated maps with decimal origins."""
    rng = np.random.default_rng(11)
    data = np.where(rng.random((15, 17)) < 0.15, 100, 0).astype(np.int8)
    grid = GridMap(width=17, height=15, resolution=0.05, origin_x=2.05, origin_y=-1.3,
                   origin_yaw=yaw, data=data)
    inflated = inflate(grid, 0.0, 65, True)
    check = ChordCheck(inflated)
    # chords between random points and between cell centres and grid vertices (exact lines)
    rc = np.vstack([rng.uniform(-0.5, 15.5, size=(300, 2)),
                    rng.integers(0, 16, size=(100, 2)) + rng.choice([0.0, 0.5], size=(100, 2))])
    xy = grid.grid_to_world(rc)
    got = check(xy)
    assert np.array_equal(got, world_chords_free(inflated.blocked, grid, xy))
    assert got.any() and not got.all()
    t = np.linspace(0.0, 1.0, 401)
    for i in np.nonzero(got)[0]:
        dense = xy[i] + t[:, None] * (xy[i + 1] - xy[i])
        assert inflated.points_free(dense).all(), i
    # and equal to the exact oracle (in grid coordinates) unless within the tolerance
    tol = touch_tolerance_cells(grid.resolution)
    for i in range(len(rc) - 1):
        exact = oracle_segment_free(inflated.blocked, tuple(rc[i]), tuple(rc[i + 1]))
        if got[i]:
            assert exact, i
        elif exact:  # blocked only by the widening: a cell within the tolerance
            assert not segment_free(inflated.blocked, rc[i], rc[i + 1], eps_cells=2 * tol)


# ============================================================================ the smoothers
def test_the_repair_loop_clears_a_curve_chord_that_grazes_a_corner():
    """The demo map's default plan: the first minimum snap curve has a chord between two of
    its half-cell check samples 37 um (3.7e-4 cells) inside the blocked cell (71, 26), with
    both samples free; the repair sees it (one midpoint) and every chord of the final
    curve's check samples is exactly free."""
    from chord_oracle import oracle_world_chords_free

    from biastar_ms_ros.io.paper_maps import demo_scenario
    from biastar_ms_ros.planning import planner as planner_mod
    from biastar_ms_ros.planning.smoothing import smooth_safe

    grid, start, goal = demo_scenario()
    calls = []

    def spy(*args, **kwargs):
        calls.append((args, kwargs))
        return smooth_safe(*args, **kwargs)

    with mock.patch.object(planner_mod, "smooth_safe", spy):
        res = planner_mod.Planner(planner_mod.PlannerConfig(time_limit_s=600.0)).plan(
            grid, start, goal)
    assert res.ok, res.message
    (critical, lim, is_free, spacing, options), kwargs = calls[0]
    inflated = kwargs["inflated"]
    assert spacing == 0.5 * grid.resolution
    sm = smooth_safe(critical, lim, is_free, spacing, options, inflated=inflated)
    assert sm.collision_free and sm.fallback is None and sm.collision_fixes >= 1, sm.message
    dense = sm.polynomial.sample_by_spacing(spacing)[0]
    assert oracle_world_chords_free(inflated.blocked, grid, dense).all()
    # without the grid (chords sampled every half cell) the graze goes unseen: no repair
    blind = smooth_safe(critical, lim, is_free, spacing, options)
    assert blind.collision_fixes == 0
    dense = blind.polynomial.sample_by_spacing(spacing)[0]
    assert inflated.points_free(dense).all()
    assert not oracle_world_chords_free(inflated.blocked, grid, dense).all()


@pytest.mark.parametrize("method", ["minimum_snap", "corridor", "bezier", "none"])
def test_a_published_path_with_a_blocked_chord_is_never_returned_as_free(method):
    """When the published path's sampling still has a blocked chord after its halvings
    (here: the first sampling is forced to report one), the Bezier baseline says so
    (``collision_free=False``) and the others fall back to stop-and-turn of the input
    polyline, said in the message; the arc-length sampler's flag tells the truth both ways."""
    from biastar_ms_ros.planning.smoothing import safe
    from biastar_ms_ros.planning.trajectory import Limits

    grid = GridMap(width=20, height=20, resolution=0.1)
    inflated = inflate(grid, 0.0, 65, True)
    pts = grid.cells_to_world([(2, 2), (2, 15), (15, 15)])
    lim = Limits(0.5, 1.0)
    clear = safe.smooth_safe(pts, lim, inflated.points_free, 0.05, method=method,
                             inflated=inflated)
    assert clear.collision_free and clear.fallback is None, clear.message
    real = safe.arc_length_path
    _path, _times, free = real(clear, lambda xy: np.zeros(max(len(xy) - 1, 0), bool), 0.1)
    assert free is False
    assert real(clear, ChordCheck(inflated), 0.1)[2] is True
    calls = []

    def first_blocked(result, chords, spacing, **kw):
        path, times, free = real(result, chords, spacing, **kw)
        calls.append(result.method)
        return path, times, free and len(calls) > 1

    with mock.patch.object(safe, "arc_length_path", first_blocked):
        sm = safe.smooth_safe(pts, lim, inflated.points_free, 0.05, method=method,
                              inflated=inflated)
    assert "published path's chords" in sm.message
    if method == "bezier":
        assert not sm.collision_free and len(calls) == 1
    else:
        assert sm.collision_free and sm.fallback == "stop_and_turn" and len(calls) == 2
        assert sm.polynomial is None
        assert ChordCheck(inflated)(sm.path).all()
