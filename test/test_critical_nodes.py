"""Tests of critical node retention and the grid line-of-sight test (planning/critical_nodes.py).

Line of sight is checked against two checkers written here, independent of the module's crossing
arithmetic:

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
import threading
import time
from collections import deque

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from biastar_ms_ros.planning import critical_nodes as cn
from biastar_ms_ros.planning.critical_nodes import (
    METHODS,
    CriticalStats,
    count_turns,
    critical_nodes,
    critical_stats,
    line_of_sight,
    path_length,
    segment_cells,
    theta_pull,
    visible_from,
)
from biastar_ms_ros.planning.grid import GridMap, step_allowed
from biastar_ms_ros.planning.planner import Planner, PlannerConfig

SUBSEQUENCE_METHODS = ("paper", "paper_literal", "farthest", "fixed_point")
MOVES = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]
EPS = 2e-3


# ------------------------------------------------------------------------------------------
# Independent checkers and helpers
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


def neighbours(blocked: np.ndarray, r: int, c: int):
    """Legal 8-connected moves without corner cutting (written here, not taken from grid.py)."""
    h, w = blocked.shape
    for dr, dc in MOVES:
        nr, nc = r + dr, c + dc
        if not (0 <= nr < h and 0 <= nc < w) or blocked[nr, nc]:
            continue
        if dr and dc and (blocked[r, nc] or blocked[nr, c]):
            continue
        yield nr, nc


def bfs_path(blocked: np.ndarray, start, goal) -> np.ndarray | None:
    """Fewest-steps 8-connected path, or None."""
    parent = {start: None}
    queue = deque([start])
    while queue:
        u = queue.popleft()
        if u == goal:
            break
        for v in neighbours(blocked, *u):
            if v not in parent:
                parent[v] = u
                queue.append(v)
    return tree_path(parent, goal)


def tree_path(parent: dict, goal) -> np.ndarray | None:
    """The start -> goal path of a search tree given as child -> parent (start -> None)."""
    if goal not in parent:
        return None
    out = [goal]
    while parent[out[-1]] is not None:
        out.append(parent[out[-1]])
    return np.array(out[::-1], dtype=np.int64)


def dfs_path(blocked: np.ndarray, start, goal, rng) -> np.ndarray | None:
    """A twisty legal path: depth-first search with random neighbour order (tree path)."""
    parent = {start: None}
    stack = [start]
    while stack:
        u = stack.pop()
        if u == goal:
            break
        nbrs = list(neighbours(blocked, *u))
        rng.shuffle(nbrs)
        for v in nbrs:
            if v not in parent:
                parent[v] = u
                stack.append(v)
    return tree_path(parent, goal)


def random_case(seed: int, h: int, w: int, density: float, twisty: bool):
    """Seeded random grid and a legal path between two free cells of one component."""
    rng = np.random.default_rng(seed)
    blocked = rng.random((h, w)) < density
    free = np.argwhere(~blocked)
    if len(free) == 0:
        blocked[0, 0] = False
        free = np.array([[0, 0]])
    start = tuple(int(v) for v in free[rng.integers(len(free))])
    reach = bfs_reach(blocked, start)
    goal = reach[rng.integers(len(reach))]
    path = dfs_path(blocked, start, goal, rng) if twisty else bfs_path(blocked, start, goal)
    return blocked, path


def bfs_reach(blocked: np.ndarray, start) -> list[tuple[int, int]]:
    seen = {start}
    queue = deque([start])
    while queue:
        for v in neighbours(blocked, *queue.popleft()):
            if v not in seen:
                seen.add(v)
                queue.append(v)
    return sorted(seen)


def is_subsequence(sub: np.ndarray, path: np.ndarray) -> bool:
    rows = [tuple(r) for r in path.tolist()]
    j = 0
    for r in sub.tolist():
        while j < len(rows) and rows[j] != tuple(r):
            j += 1
        if j == len(rows):
            return False
        j += 1
    return True


def naive_paper(blocked, path) -> list[int]:
    """Reference: the paper's Steps 1-4 with the previous node as the new anchor."""
    keep, anchor, j = [0], 0, 1
    while j < len(path):
        if not line_of_sight(blocked, path[anchor], path[j]):
            prev = j - 1 if j - 1 > anchor else j
            keep.append(prev)
            anchor = prev
            j = prev + 1
            continue
        j += 1
    if keep[-1] != len(path) - 1:
        keep.append(len(path) - 1)
    return keep


def naive_farthest(blocked, path) -> list[int]:
    """Reference: from each anchor the last later node that is visible (brute force)."""
    keep, anchor = [0], 0
    while anchor < len(path) - 1:
        vis = [j for j in range(anchor + 1, len(path))
               if line_of_sight(blocked, path[anchor], path[j])]
        anchor = vis[-1] if vis else anchor + 1
        keep.append(anchor)
    return keep


def assert_valid_output(blocked, path, out, method, checker=dense_free):
    assert out.ndim == 2 and out.shape[1] == 2
    assert np.issubdtype(out.dtype, np.integer)
    assert tuple(out[0]) == tuple(path[0]) and tuple(out[-1]) == tuple(path[-1])
    for a, b in zip(out[:-1], out[1:]):
        assert checker(blocked, tuple(a), tuple(b)), (method, tuple(a), tuple(b))
    assert path_length(out) <= path_length(path) + 1e-9
    if method in SUBSEQUENCE_METHODS:
        assert is_subsequence(out, path)
    h, w = blocked.shape
    assert ((out[:, 0] >= 0) & (out[:, 0] < h) & (out[:, 1] >= 0) & (out[:, 1] < w)).all()
    assert not blocked[out[:, 0], out[:, 1]].any()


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
    assert not line_of_sight(blocked, (0, 0), (0, 199))  # long segment (vectorised branch)
    assert not line_of_sight(blocked, (0, 199), (0, 0))
    assert not visible_from(blocked, (0, 199), np.array([[0, 0]]))[0]
    assert line_of_sight(blocked, (3, 0), (3, 199))


def test_long_segments_match_the_exact_checker():
    # Long segments take the vectorised branch of line_of_sight.
    rng = np.random.default_rng(21)
    for density in (0.0005, 0.002, 0.01):
        blocked = rng.random((300, 300)) < density
        for _ in range(60):
            a = (int(rng.integers(300)), int(rng.integers(300)))
            d = int(rng.integers(cn._PY_WALK_MAX + 1, 300))
            b = (int(rng.integers(300)), int(rng.choice([max(a[1] - d, 0), min(a[1] + d, 299)])))
            if rng.random() < 0.3:  # exact diagonals, through many vertices
                d = min(299 - a[0], 299 - a[1], d)
                b = (a[0] + d, a[1] + d)
            assert line_of_sight(blocked, a, b) == exact_free(blocked, a, b), (a, b)
            assert cn._los_numpy(blocked, *a, *b) == cn._los_walk(blocked, *a, *b)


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
        assert cn._los_walk(blocked, *a, *b) == expected
        assert cn._los_numpy(blocked, *a, *b) == expected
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
                allowed = step_allowed(blocked, (r, c), b)
                assert line_of_sight(blocked, (r, c), b) == allowed, ((r, c), b)
                legal += allowed
                corner_cuts += not allowed
    assert legal > 500 and corner_cuts > 100  # both kinds really occurred


# ------------------------------------------------------------------------------------------
# Metrics
# ------------------------------------------------------------------------------------------
def test_path_length_and_turns():
    assert path_length(np.zeros((0, 2))) == 0.0
    assert path_length(np.array([[3, 4]])) == 0.0
    assert path_length(np.array([[0, 0], [3, 4], [3, 5]])) == pytest.approx(6.0)
    assert path_length(np.array([[0.0, 0.0], [0.3, 0.4]])) == pytest.approx(0.5)
    straight = np.array([[0, 0], [0, 1], [0, 2], [0, 3]])
    assert count_turns(straight) == 0
    assert count_turns(np.array([[0, 0], [0, 1], [0, 1], [0, 2]])) == 0  # repeats ignored
    assert count_turns(np.array([[0, 0], [0, 2], [2, 2]])) == 1
    assert count_turns(np.array([[0, 0], [1, 1], [1, 2], [2, 3], [2, 4]])) == 3
    assert count_turns(np.array([[0, 0], [0, 2], [0, 1]])) == 1  # a reversal is a turn
    assert count_turns(np.array([[0, 0]])) == 0


def test_critical_stats():
    raw = np.array([[0, 0], [0, 1], [0, 2], [1, 3], [2, 4]])
    crit = np.array([[0, 0], [0, 2], [2, 4]])
    s = critical_stats(raw, crit, "paper")
    assert isinstance(s, CriticalStats)
    assert (s.raw_nodes, s.critical_nodes, s.raw_turns, s.critical_turns) == (5, 3, 1, 1)
    assert s.raw_length == pytest.approx(2 + 2 * math.sqrt(2))
    assert s.critical_length == pytest.approx(2 + 2 * math.sqrt(2))
    assert s.length_ratio == pytest.approx(1.0)
    assert critical_stats(raw[:1], raw[:1]).length_ratio == 1.0


# ------------------------------------------------------------------------------------------
# Critical nodes: hand-made cases
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
def test_short_paths_are_returned_unchanged(method):
    blocked = np.zeros((3, 3), dtype=bool)
    one = np.array([[1, 1]])
    two = np.array([[1, 1], [1, 2]])
    assert critical_nodes(blocked, one, method).tolist() == [[1, 1]]
    assert critical_nodes(blocked, two, method).tolist() == [[1, 1], [1, 2]]
    assert critical_nodes(blocked, np.zeros((0, 2), dtype=int), method).shape == (0, 2)


def test_invalid_arguments():
    blocked = np.zeros((3, 3), dtype=bool)
    with pytest.raises(ValueError):
        critical_nodes(blocked, np.array([[0, 0], [0, 1]]), "nope")
    with pytest.raises(ValueError):
        critical_nodes(blocked, np.array([0, 0, 0]), "paper")


def l_shaped_room():
    """7x7 room with a wall in the lower left: the L path turns once at (1, 1)."""
    blocked = np.zeros((7, 7), dtype=bool)
    blocked[2:, :5] = True
    path = np.array([[6, 5], [5, 5], [4, 5], [3, 5], [2, 5], [1, 5],
                     [1, 4], [1, 3], [1, 2], [1, 1]])
    return blocked, path


def test_paper_keeps_the_turning_point_only():
    blocked, path = l_shaped_room()
    out = critical_nodes(blocked, path, "paper")
    # from (6,5) the segment to (1,4) cuts the wall corner at (2,4): the previous node (1,5) is
    # the turning point and becomes the anchor; the literal reading also keeps (1,4)
    assert out.tolist() == [[6, 5], [1, 5], [1, 1]]
    lit = critical_nodes(blocked, path, "paper_literal")
    assert lit.tolist() == [[6, 5], [1, 5], [1, 4], [1, 1]]
    assert path_length(out) <= path_length(lit)


def test_farthest_finds_a_node_visible_again_after_a_blocked_stretch():
    # The path dips behind a pillar and comes back into view: visibility is not monotone, the
    # paper's walk stops at the first hidden node, farthest jumps to the last visible one.
    blocked = np.zeros((5, 9), dtype=bool)
    blocked[1, 4] = True
    path = np.array([[2, 0], [2, 1], [2, 2], [2, 3], [1, 3], [0, 3], [0, 4], [0, 5], [1, 5],
                     [2, 5], [2, 6], [2, 7], [2, 8]])
    paper = critical_nodes(blocked, path, "paper")
    far = critical_nodes(blocked, path, "farthest")
    assert far.tolist() == [[2, 0], [2, 8]]
    assert len(paper) > 2
    assert path_length(far) < path_length(paper)


def test_theta_leaves_the_raw_path_to_hug_the_obstacle():
    # A detour along the top of an open room around a 3x3 block: the best subsequence still
    # climbs towards row 0, the any-angle pass pulls the path down to the block's corners.
    blocked = np.zeros((9, 9), dtype=bool)
    blocked[3:6, 3:6] = True
    path = np.array([[r, 0] for r in range(4, 0, -1)] + [[0, c] for c in range(0, 9)]
                    + [[r, 8] for r in range(1, 5)])
    fp = critical_nodes(blocked, path, "fixed_point")
    th = critical_nodes(blocked, path, "theta")
    assert_valid_output(blocked, path, th, "theta")
    on_path = {tuple(p) for p in path.tolist()}
    assert any(tuple(p) not in on_path for p in th.tolist())
    # it reaches the any-angle optimum over cell centres (brute force over all free centres)
    best = visibility_graph_optimum(blocked, (4, 0), (4, 8))
    assert path_length(th) == pytest.approx(best, abs=1e-9)
    assert path_length(th) < path_length(fp) - 1.0


def visibility_graph_optimum(blocked: np.ndarray, start, goal) -> float:
    """Shortest polyline through free cell centres with exactly free segments (brute force)."""
    from scipy.sparse.csgraph import dijkstra

    cells = [tuple(c) for c in np.argwhere(~blocked).tolist()]
    n = len(cells)
    dist = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            if exact_free(blocked, cells[i], cells[j]):
                dist[i, j] = dist[j, i] = math.dist(cells[i], cells[j])
    d = dijkstra(dist, indices=cells.index(start))
    return float(d[cells.index(goal)])


def test_illegal_raw_step_is_kept_not_skipped():
    # A jump across a wall is not a free segment; the methods keep that raw step instead of
    # inventing a different one, and do not loop forever.
    blocked = np.zeros((3, 6), dtype=bool)
    blocked[:, 2] = True
    path = np.array([[1, 0], [1, 1], [1, 3], [1, 4], [1, 5]])
    for method in METHODS:
        out = critical_nodes(blocked, path, method)
        assert tuple(out[0]) == (1, 0) and tuple(out[-1]) == (1, 5)
        assert [1, 1] in out.tolist() and [1, 3] in out.tolist(), method


def test_theta_pull_on_a_free_polyline_never_lengthens_it():
    blocked, path = l_shaped_room()
    poly = path[[0, 3, 5, 7, 9]]
    out = theta_pull(blocked, poly)
    assert_valid_output(blocked, poly, out, "theta")


# ------------------------------------------------------------------------------------------
# Critical nodes: properties on random grids
# ------------------------------------------------------------------------------------------
CASES = st.tuples(st.integers(0, 2**32 - 1), st.integers(4, 20), st.integers(4, 20),
                  st.sampled_from([0.0, 0.1, 0.2, 0.3]), st.booleans())


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(CASES)
def test_all_methods_on_random_grids(case):
    blocked, path = random_case(*case)
    for method in METHODS:
        out = critical_nodes(blocked, path, method)
        assert_valid_output(blocked, path, out, method)
    if len(path) > 2:
        paper = critical_nodes(blocked, path, "paper")
        assert paper.tolist() == path[naive_paper(blocked, path)].tolist()
        far = critical_nodes(blocked, path, "farthest")
        assert far.tolist() == path[naive_farthest(blocked, path)].tolist()
        th = critical_nodes(blocked, path, "theta")
        assert path_length(th) <= path_length(critical_nodes(blocked, path, "farthest")) + 1e-9


def test_farthest_is_exact_on_larger_grids():
    # Larger boxes exercise the wide shadow filters, the full-circle cut-off and the path index.
    for seed, density in ((1, 0.25), (2, 0.35), (3, 0.1), (4, 0.3)):
        rng = np.random.default_rng(seed)
        blocked = rng.random((70, 70)) < density
        free = np.argwhere(~blocked)
        start = tuple(int(v) for v in free[rng.integers(len(free))])
        reach = bfs_reach(blocked, start)
        goal = max(reach, key=lambda c: abs(c[0] - start[0]) + abs(c[1] - start[1]))
        path = dfs_path(blocked, start, goal, rng)
        assert len(path) > 50
        out = critical_nodes(blocked, path, "farthest")
        assert out.tolist() == path[naive_farthest(blocked, path)].tolist(), seed


def test_shadow_filters_never_hide_a_visible_cell():
    # The angular pre-filters of the farthest search must only drop hidden targets; many random
    # far targets graze shadow edges at tiny angles, which catches over-wide shadows.
    rng = np.random.default_rng(8)
    for density in (0.005, 0.02, 0.08):
        blocked = rng.random((260, 260)) < density
        for _ in range(3):
            anchor = (int(rng.integers(100, 160)), int(rng.integers(100, 160)))
            blocked[anchor] = False
            targets = np.stack([rng.integers(0, 260, 4000), rng.integers(0, 260, 4000)], axis=1)
            vis = visible_from(blocked, anchor, targets)
            dr, dc = targets[:, 0] - anchor[0], targets[:, 1] - anchor[1]
            cheb = np.maximum(np.abs(dr), np.abs(dc))
            theta = np.arctan2(dr, dc)
            for radius in cn._SHADOW_RADII:
                los, his = cn._shadows(blocked, anchor, radius)
                hidden = (cheb > radius) & cn._in_shadow(los, his, theta)
                assert not (hidden & vis).any(), (density, anchor, radius)
                assert hidden.any() or not blocked[anchor[0] - radius:anchor[0] + radius + 1,
                                                   anchor[1] - radius:anchor[1] + radius + 1].any()
                if cn._all_shadowed(los, his):
                    assert not vis[cheb > radius].any()
    # a walled-in anchor: the shadows close the circle, nothing outside the box is visible
    blocked = np.zeros((40, 40), dtype=bool)
    blocked[17:24, 17] = blocked[17:24, 23] = blocked[17, 17:24] = blocked[23, 17:24] = True
    los, his = cn._shadows(blocked, (20, 20), 3)
    assert cn._all_shadowed(los, his)
    blocked[17, 20] = False  # a one-cell gap opens a cone
    los, his = cn._shadows(blocked, (20, 20), 3)
    assert not cn._all_shadowed(los, his)
    assert line_of_sight(blocked, (20, 20), (0, 20))
    assert not cn._in_shadow(los, his, np.array([math.atan2(-20, 0)]))[0]


# ------------------------------------------------------------------------------------------
# Real maps
# ------------------------------------------------------------------------------------------
def load_movingai_blocked(path) -> np.ndarray:
    lines = path.read_text().splitlines()
    i = next(k for k, line in enumerate(lines) if line.strip() == "map")
    h = int(next(line.split()[1] for line in lines[:i] if line.startswith("height")))
    rows = [line.rstrip("\r") for line in lines[i + 1:i + 1 + h]]
    return np.array([[ch not in ".G" for ch in row] for row in rows], dtype=bool)


def dijkstra_path(blocked: np.ndarray, start, goal, weight: np.ndarray | None = None):
    """Cheapest 8-connected no-corner-cutting path by scipy's Dijkstra on the move graph.

    A move costs 1 or sqrt(2) times ``weight`` of the cell it enters (default 1: the optimum).
    Returns the path (N, 2) and its cost.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    h, w = blocked.shape
    weight = np.ones((h, w)) if weight is None else weight
    free = ~blocked
    src, dst, cost = [], [], []
    idx = np.arange(h * w).reshape(h, w)
    for dr, dc in MOVES:
        ok = np.zeros((h, w), dtype=bool)
        r0, r1 = max(0, -dr), h - max(0, dr)
        c0, c1 = max(0, -dc), w - max(0, dc)
        ok[r0:r1, c0:c1] = free[r0:r1, c0:c1] & free[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
        if dr and dc:
            ok[r0:r1, c0:c1] &= free[r0 + dr:r1 + dr, c0:c1] & free[r0:r1, c0 + dc:c1 + dc]
        rr, cc = np.nonzero(ok)
        src.append(idx[rr, cc])
        dst.append(idx[rr + dr, cc + dc])
        cost.append(math.hypot(dr, dc) * weight[rr + dr, cc + dc])
    graph = coo_matrix((np.concatenate(cost), (np.concatenate(src), np.concatenate(dst))),
                       shape=(h * w, h * w)).tocsr()
    dist, pred = dijkstra(graph, indices=idx[start], return_predecessors=True)
    node, out = idx[goal], []
    while node >= 0:
        out.append(divmod(int(node), w))
        node = pred[node]
    return np.array(out[::-1], dtype=np.int64), float(dist[idx[goal]])


@pytest.mark.parametrize("name", ["lak303d", "Berlin_0_256"])
def test_real_moving_ai_paths(shared_maps, name):
    folder = shared_maps / "movingai"
    blocked = load_movingai_blocked(folder / f"{name}.map")
    lines = (folder / f"{name}.map.scen").read_text().splitlines()[1:]
    scens = [line.split("\t") for line in lines if line.strip()]
    rng = np.random.default_rng(0)
    # fields: bucket, map, width, height, start x, start y, goal x, goal y, optimal length
    longest = sorted(scens, key=lambda s: float(s[8]))[-200:]
    # a wiggly suboptimal raw path: the cheapest path under random cell costs in [1, 4)
    weight = 1.0 + 3.0 * rng.random(blocked.shape)
    for s in [longest[k] for k in rng.choice(len(longest), 2, replace=False)]:
        start, goal = (int(s[5]), int(s[4])), (int(s[7]), int(s[6]))
        path, dist = dijkstra_path(blocked, start, goal)
        assert dist == pytest.approx(float(s[8]), abs=1e-3)  # same movement rule as Moving AI
        assert path_length(path) == pytest.approx(dist, abs=1e-6)
        wiggly, _ = dijkstra_path(blocked, start, goal, weight)
        assert path_length(wiggly) > dist + 1.0
        for raw in (path, wiggly):
            outs = {m: critical_nodes(blocked, raw, m) for m in METHODS}
            for method, out in outs.items():
                assert_valid_output(blocked, raw, out, method, checker=exact_free)
            assert path_length(outs["theta"]) <= path_length(outs["farthest"]) + 1e-9
        # any-angle beats the 8-connected optimum on these long scenarios
        assert path_length(critical_nodes(blocked, path, "theta")) < dist


# ----------------------------------------------------------------------------------------------
# Interruption (cancellation and the planner's time limit reach the critical node stage)
# ----------------------------------------------------------------------------------------------
def serpentine(n_rows: int = 9, width: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """A 1-cell corridor snaking down a grid, and the raw path along it (many turns)."""
    h = 2 * n_rows - 1
    blocked = np.ones((h, width), dtype=bool)
    path = []
    for k in range(n_rows):
        r = 2 * k
        cols = range(width) if k % 2 == 0 else range(width - 1, -1, -1)
        blocked[r, :] = False
        path.extend((r, c) for c in cols)
        if k < n_rows - 1:
            end = width - 1 if k % 2 == 0 else 0
            blocked[r + 1, end] = False
            path.append((r + 1, end))
    return blocked, np.array(path, dtype=np.int64)


@pytest.mark.parametrize("method", cn.METHODS)
def test_should_stop_interrupts_every_method(method):
    blocked, path = serpentine()
    calls = []

    def stop_at_third_poll() -> bool:
        calls.append(1)
        return len(calls) >= 3

    with pytest.raises(cn.Interrupted):
        critical_nodes(blocked, path, method, should_stop=stop_at_third_poll)
    assert len(calls) == 3  # polled repeatedly, and nothing ran on after it said stop
    never = critical_nodes(blocked, path, method, should_stop=lambda: False)
    assert never.tolist() == critical_nodes(blocked, path, method).tolist()
    assert len(never) > 2


def _serpentine_grid():
    blocked, path = serpentine()
    data = np.where(blocked, 100, 0).astype(np.int8)
    grid = GridMap(width=blocked.shape[1], height=blocked.shape[0], resolution=1.0, data=data)
    start = (path[0, 1] + 0.5, path[0, 0] + 0.5)  # world x = col, y = row (origin 0, yaw 0)
    goal = (path[-1, 1] + 0.5, path[-1, 0] + 0.5)
    return grid, start, goal


@pytest.mark.parametrize("method", ["paper", "theta"])
def test_planner_cancel_reaches_the_critical_node_stage(monkeypatch, method):
    grid, start, goal = _serpentine_grid()
    planner = Planner(PlannerConfig(robot_radius_m=0.0, critical_method=method))
    assert planner.plan(grid, start, goal).status == "ok"
    flag = threading.Event()
    original = cn.critical_nodes

    def cancel_once_started(*args, **kwargs):
        flag.set()  # the search is over; cancellation arrives while stage 2 runs
        return original(*args, **kwargs)

    monkeypatch.setattr(cn, "critical_nodes", cancel_once_started)
    res = planner.plan(grid, start, goal, cancel=flag)
    assert res.status == "cancelled"
    assert "critical node" in res.message
    assert res.critical_cells is None or len(res.critical_cells) == 0


def test_planner_time_limit_covers_the_critical_node_stage(monkeypatch):
    grid, start, goal = _serpentine_grid()
    planner = Planner(PlannerConfig(robot_radius_m=0.0, critical_method="theta",
                                    time_limit_s=0.5))
    original = cn.critical_nodes

    def slow_start(*args, **kwargs):
        time.sleep(0.6)  # the budget runs out inside stage 2
        return original(*args, **kwargs)

    monkeypatch.setattr(cn, "critical_nodes", slow_start)
    res = planner.plan(grid, start, goal)
    assert res.status == "timeout"
    assert "critical node" in res.message
