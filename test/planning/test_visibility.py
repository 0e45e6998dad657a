"""Tests of the exact grid line-of-sight test (planning/visibility.py).

Line of sight is checked against two checkers written here, independent of the module's crossing
arithmetic (test_critical_nodes.py imports them too):

* ``dense_touched``: samples the segment every ``EPS`` cells and marks every cell within an
  ``EPS`` square of a sample. Exact on grids up to 24 cells across: a touched cell has a segment
  point on its closed square, so some sample lies within EPS/2 of it; a cell the segment misses
  is at least 0.5 / (length * sqrt 2) > 0.0104 away from it in L-inf (segments between cell
  centres pass grid vertices at multiples of 1/2 in the cross product), far more than EPS.
* ``exact_touched``: separating-axis test of the segment against every closed cell square in its
  bounding box, in integer arithmetic (coordinates doubled), for long segments on real maps.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from biastar_ms_ros.planning import visibility as vis
from biastar_ms_ros.planning.visibility import line_of_sight, segment_cells, visible_from

MOVES = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]
EPS = 2e-3


# ------------------------------------------------------------------------------------------
# Independent checkers
# ------------------------------------------------------------------------------------------
def dense_touched(a, b, eps: float = EPS) -> set[tuple[int, int]]:
    """Cells within an eps square of dense samples of the segment between centres a and b."""
    p = np.array([a[0] + 0.5, a[1] + 0.5])
    q = np.array([b[0] + 0.5, b[1] + 0.5])
    n = max(2, int(np.hypot(*(q - p)) / eps) + 2)
    pts = p + np.linspace(0.0, 1.0, n)[:, None] * (q - p)
    codes = []
    for dy in (-eps, eps):
        for dx in (-eps, eps):
            c = np.floor(pts + [dy, dx]).astype(np.int64)
            codes.append(c[:, 0] * 100_000 + c[:, 1])
    u = np.unique(np.concatenate(codes))
    return set(zip((u // 100_000).tolist(), (u % 100_000).tolist()))


def dense_free(blocked: np.ndarray, a, b) -> bool:
    h, w = blocked.shape
    return all(0 <= r < h and 0 <= c < w and not blocked[r, c] for r, c in dense_touched(a, b))


def exact_touched(a, b) -> np.ndarray:
    """(K, 2) cells whose closed square meets the segment, by a separating-axis test."""
    (r0, c0), (r1, c1) = (int(a[0]), int(a[1])), (int(b[0]), int(b[1]))
    rows = np.arange(min(r0, r1), max(r0, r1) + 1)
    cols = np.arange(min(c0, c1), max(c0, c1) + 1)
    rr, cc = (m.ravel() for m in np.meshgrid(rows, cols, indexing="ij"))
    # doubled coordinates: centres are odd, cell corners even
    py, px, qy, qx = 2 * r0 + 1, 2 * c0 + 1, 2 * r1 + 1, 2 * c1 + 1
    side = np.stack([(qy - py) * (2 * (cc + dx) - px) - (qx - px) * (2 * (rr + dy) - py)
                     for dy in (0, 1) for dx in (0, 1)])
    touch = (side.min(axis=0) <= 0) & (side.max(axis=0) >= 0)  # the line meets the square
    return np.stack([rr[touch], cc[touch]], axis=1)  # bounding boxes overlap by construction


def exact_free(blocked: np.ndarray, a, b) -> bool:
    cells = exact_touched(a, b)
    return not blocked[cells[:, 0], cells[:, 1]].any()



# ------------------------------------------------------------------------------------------
# Line of sight: hand-made cases
# ------------------------------------------------------------------------------------------
def test_diagonal_step_through_a_vertex_needs_both_side_cells():
    blocked = np.zeros((2, 2), dtype=bool)
    assert line_of_sight(blocked, (0, 0), (1, 1))
    for side in ((0, 1), (1, 0)):
        b = blocked.copy()
        b[side] = True
        assert not line_of_sight(b, (0, 0), (1, 1)), side
        assert not line_of_sight(b, (1, 1), (0, 0)), side


def test_long_diagonal_touches_cells_at_every_vertex():
    blocked = np.zeros((5, 5), dtype=bool)
    blocked[1, 2] = True  # touches the segment only at the grid vertex (2, 2)
    assert not line_of_sight(blocked, (0, 0), (3, 3))
    assert line_of_sight(blocked, (0, 0), (1, 1))  # ends before vertex (2, 2)
    assert line_of_sight(blocked, (2, 0), (4, 2))  # parallel diagonal one row lower passes by


def test_shallow_segment_through_a_vertex():
    # (0.5, 0.5) -> (2.5, 6.5) passes exactly through the vertex (1, 2): cells (0,1), (0,2),
    # (1,1), (1,2) all count; (0, 3) and (2, 2) are near but not touched.
    cells = {tuple(c) for c in segment_cells((0, 0), (2, 6)).tolist()}
    assert {(0, 1), (0, 2), (1, 1), (1, 2)} <= cells
    assert (0, 3) not in cells and (2, 2) not in cells
    for cell in ((0, 2), (1, 1)):
        blocked = np.zeros((3, 7), dtype=bool)
        blocked[cell] = True
        assert not line_of_sight(blocked, (0, 0), (2, 6)), cell
    blocked = np.zeros((3, 7), dtype=bool)
    blocked[0, 3] = blocked[2, 2] = True
    assert line_of_sight(blocked, (0, 0), (2, 6))


def test_horizontal_and_vertical_segments_only_touch_their_row_or_column():
    # A segment between centres runs along the middle of a row, never along a cell edge, so the
    # cells beside it (rows above and below) are not touched.
    blocked = np.zeros((5, 8), dtype=bool)
    blocked[1, :] = blocked[3, :] = True
    assert line_of_sight(blocked, (2, 0), (2, 7))
    assert segment_cells((2, 0), (2, 7)).tolist() == [[2, c] for c in range(8)]
    blocked[2, 4] = True
    assert not line_of_sight(blocked, (2, 0), (2, 7))
    assert line_of_sight(blocked, (2, 0), (2, 3))
    blocked_t = np.ascontiguousarray(blocked.T)
    assert not line_of_sight(blocked_t, (0, 2), (7, 2))
    assert line_of_sight(blocked_t, (5, 2), (7, 2))
    assert segment_cells((7, 2), (0, 2)).tolist() == [[r, 2] for r in range(7, -1, -1)]


def test_same_cell_and_outside_grid():
    blocked = np.zeros((3, 3), dtype=bool)
    blocked[1, 1] = True
    assert line_of_sight(blocked, (0, 0), (0, 0))
    assert not line_of_sight(blocked, (1, 1), (1, 1))
    assert segment_cells((2, 2), (2, 2)).tolist() == [[2, 2]]
    assert not line_of_sight(blocked, (0, 0), (0, 3))
    assert not line_of_sight(blocked, (-1, 0), (0, 0))
    targets = np.array([[0, 3], [-1, 0], [0, 2]])
    assert visible_from(blocked, (0, 0), targets).tolist() == [False, False, True]


def test_blocked_endpoints_are_not_visible():
    blocked = np.zeros((4, 200), dtype=bool)
    blocked[0, 199] = True
    assert not line_of_sight(blocked, (0, 0), (0, 199))  # long segment
    assert not line_of_sight(blocked, (0, 199), (0, 0))
    assert not visible_from(blocked, (0, 199), np.array([[0, 0]]))[0]
    assert line_of_sight(blocked, (3, 0), (3, 199))


def test_long_segments_match_the_exact_checker():
    # Long segments (97..299 cells), many through grid vertices.
    rng = np.random.default_rng(21)
    for density in (0.0005, 0.002, 0.01):
        blocked = rng.random((300, 300)) < density
        for _ in range(60):
            a = (int(rng.integers(300)), int(rng.integers(300)))
            d = int(rng.integers(97, 300))
            b = (int(rng.integers(300)), int(rng.choice([max(a[1] - d, 0), min(a[1] + d, 299)])))
            if rng.random() < 0.3:  # exact diagonals, through many vertices
                d = min(299 - a[0], 299 - a[1], d)
                b = (a[0] + d, a[1] + d)
            assert line_of_sight(blocked, a, b) == exact_free(blocked, a, b), (a, b)
            assert (vis.walk(blocked, *a, *b) > 0) == exact_free(blocked, a, b)  # the kernel


def test_segment_cells_are_an_ordered_connected_supercover():
    rng = np.random.default_rng(3)
    for _ in range(300):
        a = tuple(int(v) for v in rng.integers(-30, 30, 2))
        b = tuple(int(v) for v in rng.integers(-30, 30, 2))
        cells = segment_cells(a, b)
        assert tuple(cells[0]) == a and tuple(cells[-1]) == b
        assert len({tuple(c) for c in cells.tolist()}) == len(cells)
        steps = np.abs(np.diff(cells, axis=0))
        assert steps.max(initial=0) <= 1  # every cell is 8-adjacent to the previous one
        dr, dc = abs(b[0] - a[0]), abs(b[1] - a[1])
        g = math.gcd(dr, dc)
        # vertex crossings happen where (2k-1)|dc| == (2m-1)|dr|: g of them when dr/g and dc/g
        # are both odd, none otherwise
        vertices = g if (dr and dc and (dr // g) % 2 == 1 and (dc // g) % 2 == 1) else 0
        assert len(cells) == 1 + dr + dc + vertices
        exact = {tuple(c) for c in exact_touched(a, b).tolist()}
        assert {tuple(c) for c in cells.tolist()} == exact


# ------------------------------------------------------------------------------------------
# Line of sight against the independent checkers
# ------------------------------------------------------------------------------------------
def test_line_of_sight_matches_dense_sampling_on_random_grids():
    rng = np.random.default_rng(11)
    for it in range(250):
        h, w = (int(v) for v in rng.integers(2, 25, 2))
        blocked = rng.random((h, w)) < rng.choice([0.02, 0.1, 0.3])
        a = (int(rng.integers(h)), int(rng.integers(w)))
        b = (int(rng.integers(h)), int(rng.integers(w)))
        if it % 4 == 0:  # exactly diagonal segments, the vertex-heavy case
            d = int(rng.integers(-24, 25))
            b = (int(np.clip(a[0] + d, 0, h - 1)),
                 int(np.clip(a[1] + d * rng.choice([-1, 1]), 0, w - 1)))
        expected = dense_free(blocked, a, b)
        assert line_of_sight(blocked, a, b) == expected, (a, b)
        assert (vis.walk(blocked, *a, *b) > 0) == expected  # the kernel itself
        assert {tuple(c) for c in segment_cells(a, b).tolist()} == dense_touched(a, b)


def test_visible_from_matches_line_of_sight_including_long_segments():
    rng = np.random.default_rng(5)
    for density in (0.0, 0.01, 0.05, 0.2):
        blocked = rng.random((90, 70)) < density
        for _ in range(6):
            a = (int(rng.integers(90)), int(rng.integers(70)))
            targets = np.stack([rng.integers(0, 90, 150), rng.integers(0, 70, 150)], axis=1)
            targets[:4] = [[0, 0], [89, 69], [a[0], 0], [89, a[1]]]  # grid edges, straight lines
            vis = visible_from(blocked, a, targets)
            ref = [exact_free(blocked, a, tuple(t)) for t in targets.tolist()]
            assert vis.tolist() == ref
            assert [line_of_sight(blocked, a, tuple(t)) for t in targets.tolist()] == ref


def test_every_legal_step_is_visible_and_every_corner_cut_is_not():
    rng = np.random.default_rng(7)
    blocked = rng.random((30, 30)) < 0.3
    legal = corner_cuts = 0
    for r in range(30):
        for c in range(30):
            if blocked[r, c]:
                continue
            for dr, dc in MOVES:
                b = (r + dr, c + dc)
                if not (0 <= b[0] < 30 and 0 <= b[1] < 30) or blocked[b]:
                    continue
                # The movement rule written out (not grid.step_allowed): a straight step to a
                # free cell is legal; a diagonal one also needs both side cells free.
                allowed = not (dr and dc) or not (blocked[r + dr, c] or blocked[r, c + dc])
                assert line_of_sight(blocked, (r, c), b) == allowed, ((r, c), b)
                legal += allowed
                corner_cuts += not allowed
    assert legal > 500 and corner_cuts > 100  # both kinds really occurred


# ------------------------------------------------------------------------------------------
# Weighted length (costmaps)
# ------------------------------------------------------------------------------------------
def sampled_weighted_length(cost: np.ndarray, a, b, n: int = 200_000) -> float:
    """Midpoint rule over n pieces: each piece's length times the cost of the cell of its
    midpoint (independent of the module's crossing arithmetic)."""
    p = np.array([a[0] + 0.5, a[1] + 0.5])
    q = np.array([b[0] + 0.5, b[1] + 0.5])
    t = (np.arange(n) + 0.5) / n
    pts = p + t[:, None] * (q - p)
    cells = np.floor(pts).astype(np.int64)
    return float(cost[cells[:, 0], cells[:, 1]].sum() * np.hypot(*(q - p)) / n)


def test_weighted_length_hand_made_cases():
    cost = np.ones((3, 5))
    cost[1, 2] = 3.0
    assert vis.weighted_length(cost, (1, 0), (1, 4)) == pytest.approx(4 + 2)  # 3 in cell (1,2)
    assert vis.weighted_length(cost, (1, 0), (1, 2)) == pytest.approx(0.5 + 1 + 1.5)
    assert vis.weighted_length(cost, (0, 0), (2, 4)) == pytest.approx(math.hypot(2, 4) * 1.5)  # a quarter in (1, 2)
    assert vis.weighted_length(cost, (0, 0), (0, 4)) == pytest.approx(4.0)  # misses (1, 2)
    assert vis.weighted_length(cost, (1, 1), (1, 1)) == 0.0
    # one 8-connected step: the search's edge cost step * (m[u] + m[v]) / 2, a vertex crossing
    # (the side cells hold none of the segment's length) included
    cost = np.array([[1.0, 7.0], [9.0, 2.0]])
    assert vis.weighted_length(cost, (0, 0), (1, 1)) == pytest.approx(math.sqrt(2) * 1.5)
    assert vis.weighted_length(cost, (0, 1), (1, 0)) == pytest.approx(math.sqrt(2) * 8.0)
    assert vis.weighted_length(cost, (0, 0), (0, 1)) == pytest.approx(4.0)
    with pytest.raises(ValueError, match=">= 1"):
        vis.weighted_length(np.full((2, 2), 0.5), (0, 0), (1, 1))
    with pytest.raises(ValueError, match="leaves the grid"):
        vis.weighted_length(np.ones((2, 2)), (0, 0), (2, 1))


def test_weighted_length_matches_the_midpoint_rule():
    rng = np.random.default_rng(13)
    cost = 1.0 + 9.0 * rng.random((30, 40))
    for it in range(60):
        a = (int(rng.integers(30)), int(rng.integers(40)))
        b = (int(rng.integers(30)), int(rng.integers(40)))
        if it % 5 == 0:  # exact diagonals through vertices
            d = int(min(29 - a[0], 39 - a[1]))
            b = (a[0] + d, a[1] + d)
        got = vis.weighted_length(cost, a, b)
        assert got == pytest.approx(sampled_weighted_length(cost, a, b), rel=1e-3, abs=1e-9)
    ones = np.ones((30, 40))
    assert vis.weighted_length(ones, (0, 0), (29, 17)) == pytest.approx(math.hypot(29, 17))
