"""Tests of critical node retention (planning/critical_nodes.py, planning/string_pulling.py).

Segments are checked with the independent line-of-sight checkers of test_visibility.py.
"""
from __future__ import annotations

import math
import threading
from collections import deque

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from fake_clock import fake_clock
from test_visibility import MOVES, dense_free, exact_free

from biastar_ms_ros.planning import critical_nodes as cn
from biastar_ms_ros.planning.budget import Budget, PlanInterrupted
from biastar_ms_ros.planning.critical_nodes import (
    METHODS,
    CriticalStats,
    count_turns,
    critical_nodes,
    critical_stats,
)
from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.polyline import path_length
from biastar_ms_ros.planning.planner import Planner, PlannerConfig
from biastar_ms_ros.planning.string_pulling import theta_pull
from biastar_ms_ros.planning.visibility import line_of_sight, visible_from, weighted_length

SUBSEQUENCE_METHODS = ("paper", "paper_literal", "farthest", "fixed_point")


# ------------------------------------------------------------------------------------------
# Helpers
# ------------------------------------------------------------------------------------------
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


@pytest.mark.parametrize("method", METHODS)
def test_inputs_the_kernels_cannot_take_are_rejected(method):
    # Compiled code does not check bounds: a cell outside the grid must never reach it.
    blocked = np.zeros((3, 3), dtype=bool)
    for bad in ([[0, 0], [0, 1], [0, 3]], [[0, 0], [-1, 0], [0, 1]],
                [[0, 0], [2**40, 0], [0, 1]]):
        with pytest.raises(ValueError, match="leaves the grid"):
            critical_nodes(blocked, np.array(bad), method)
    with pytest.raises(ValueError, match="integer"):
        critical_nodes(blocked, np.array([[0, 0], [0.5, 1], [1, 2]]), method)
    with pytest.raises(ValueError, match="integer"):
        critical_nodes(blocked, np.array([[0, 0], [np.nan, 1], [1, 2]]), method)
    with pytest.raises(ValueError, match="2-D"):
        critical_nodes(np.zeros(9, dtype=bool), np.array([[0, 0], [0, 1], [0, 2]]), method)
    # float cells with integer values and a non-contiguous grid are accepted as they are
    view = np.zeros((3, 6), dtype=bool)[:, ::2]
    out = critical_nodes(view, np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 2.0]]), method)
    assert out.tolist() == [[0, 0], [1, 2]]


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


def closed(blocked, anchor, radius) -> bool:
    work = np.zeros(1, dtype=np.int64)
    return bool(cn._closed_radius(blocked, anchor[0], anchor[1], int(radius), cn._CONE_LO,
                                  cn._CONE_HI, work))


def test_shadow_cutoff_never_hides_a_visible_cell():
    # The farthest search skips every node beyond a box whose blocked cells shadow all
    # directions: nothing out there may be visible. Many random far targets graze shadow edges
    # at tiny angles, which catches over-wide shadows.
    rng = np.random.default_rng(8)
    closures = 0
    for density in (0.005, 0.02, 0.08, 0.2, 0.3, 0.4):
        blocked = rng.random((260, 260)) < density
        for _ in range(3):
            anchor = (int(rng.integers(100, 160)), int(rng.integers(100, 160)))
            blocked[anchor] = False
            targets = np.stack([rng.integers(0, 260, 4000), rng.integers(0, 260, 4000)], axis=1)
            vis = visible_from(blocked, anchor, targets)
            cheb = np.maximum(np.abs(targets[:, 0] - anchor[0]), np.abs(targets[:, 1] - anchor[1]))
            for radius in cn.SHADOW_RADII:
                if closed(blocked, anchor, radius):
                    closures += 1
                    assert not vis[cheb > radius].any(), (density, anchor, radius)
    assert closures >= 10  # the cut-off really happened
    # a walled-in anchor: the shadows close the circle, nothing outside the box is visible
    blocked = np.zeros((40, 40), dtype=bool)
    blocked[17:24, 17] = blocked[17:24, 23] = blocked[17, 17:24] = blocked[23, 17:24] = True
    assert closed(blocked, (20, 20), 3)
    blocked[17, 20] = False  # a one-cell gap opens a cone
    assert not closed(blocked, (20, 20), 3)
    assert line_of_sight(blocked, (20, 20), (0, 20))
    blocked[17, 20] = True
    blocked[20, 17] = False  # a gap straight behind (the cones across the +-pi cut)
    assert not closed(blocked, (20, 20), 3)
    assert line_of_sight(blocked, (20, 20), (20, 0))


# ------------------------------------------------------------------------------------------
# Cost grids (Nav2 costmaps): a shortcut must not be weighted-longer than what it replaces
# ------------------------------------------------------------------------------------------
def polyline_weighted_length(cost, pts) -> float:
    return sum(weighted_length(cost, tuple(a), tuple(b)) for a, b in zip(pts[:-1], pts[1:]))


def u_corridor(cheap: float = 1.0, band: float = 10.0):
    """An open 9 x 13 room whose cells cost ``band`` except a cheap U along the left column,
    the top row and the right column; the raw path follows the U from bottom left to bottom
    right. Every shortcut across the room is free of obstacles but crosses the costly band."""
    blocked = np.zeros((9, 13), dtype=bool)
    cost = np.full(blocked.shape, band)
    cost[:, 0] = cost[0, :] = cost[:, 12] = cheap
    path = ([(r, 0) for r in range(8, 0, -1)] + [(0, c) for c in range(13)]
            + [(r, 12) for r in range(1, 9)])
    return blocked, cost, np.array(path, dtype=np.int64)


@pytest.mark.parametrize("method", METHODS)
def test_shortcuts_do_not_cut_across_a_costly_band(method):
    blocked, cost, path = u_corridor()
    plain = critical_nodes(blocked, path, method)
    assert plain.tolist() == [[8, 0], [8, 12]]  # without costs: straight across the room
    out = critical_nodes(blocked, path, method, cost=cost)
    assert_valid_output(blocked, path, out, method)
    # the result keeps to the cheap U: its corners, and every segment runs along it
    assert [0, 0] in out.tolist() and [0, 12] in out.tolist(), out.tolist()
    for a, b in zip(out[:-1], out[1:]):
        assert a[0] == b[0] or a[1] == b[1], (a, b)
        assert (cost[tuple(a)] == 1.0) and (cost[tuple(b)] == 1.0)
    assert polyline_weighted_length(cost, out) <= polyline_weighted_length(cost, path) + 1e-9


def test_a_cheap_enough_band_is_still_cut():
    # The same room with a band of 1.2: crossing it (12 cells) is cheaper than the U (28 cells).
    blocked, cost, path = u_corridor(band=1.2)
    for method in METHODS:
        out = critical_nodes(blocked, path, method, cost=cost)
        assert out.tolist() == [[8, 0], [8, 12]], method


def naive_paper_cost(blocked, cost, path) -> list[int]:
    """Reference: the paper's walk, a node passing when it is visible and the shortcut's
    weighted length is not above the raw path part's (sum of the edge costs)."""
    edge = [weighted_length(cost, tuple(a), tuple(b)) for a, b in zip(path[:-1], path[1:])]
    pref = np.concatenate([[0.0], np.cumsum(edge)])

    def ok(i, j):
        ref = pref[j] - pref[i]
        return (line_of_sight(blocked, path[i], path[j])
                and weighted_length(cost, tuple(path[i]), tuple(path[j])) <= ref + 1e-9 * max(1, ref))

    keep, anchor, j = [0], 0, 1
    while j < len(path):
        if not ok(anchor, j):
            prev = j - 1 if j - 1 > anchor else j
            keep.append(prev)
            anchor, j = prev, prev + 1
            continue
        j += 1
    if keep[-1] != len(path) - 1:
        keep.append(len(path) - 1)
    return keep


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(CASES, st.sampled_from([1.5, 4.0, 20.0]))
def test_all_methods_with_random_cost_grids(case, spread):
    blocked, path = random_case(*case)
    rng = np.random.default_rng(case[0])
    cost = 1.0 + (spread - 1.0) * rng.random(blocked.shape) ** 3
    raw_w = polyline_weighted_length(cost, path)
    for method in METHODS:
        out = critical_nodes(blocked, path, method, cost=cost)
        assert_valid_output(blocked, path, out, method)
        assert polyline_weighted_length(cost, out) <= raw_w * (1 + 1e-9) + 1e-9, method
        # a cost grid of ones is the plain problem
        assert critical_nodes(blocked, path, method, cost=np.ones(blocked.shape)).tolist() == \
            critical_nodes(blocked, path, method).tolist(), method
    if len(path) > 2:
        assert critical_nodes(blocked, path, "paper", cost=cost).tolist() == \
            path[naive_paper_cost(blocked, cost, path)].tolist()


def test_bad_cost_grids_are_rejected():
    blocked, cost, path = u_corridor()
    for bad, match in ((np.ones((3, 3)), "shape"), (np.full(blocked.shape, 0.9), ">= 1"),
                       (np.full(blocked.shape, np.nan), ">= 1")):
        with pytest.raises(ValueError, match=match):
            critical_nodes(blocked, path, "paper", cost=bad)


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


@pytest.mark.parametrize("name", ["maze512-1-0", "ht_chantry", "random512-10-0"])
def test_real_map_paths_match_the_naive_references(shared_maps, name):
    # The compiled passes (doubling along rays, shadow cut-off) against the plain definitions.
    folder = shared_maps / "movingai"
    blocked = load_movingai_blocked(folder / f"{name}.map")
    lines = (folder / f"{name}.map.scen").read_text().splitlines()[1:]
    scens = sorted((line.split("\t") for line in lines if line.strip()), key=lambda s: float(s[8]))
    for s in (scens[len(scens) // 3], scens[(2 * len(scens)) // 3]):
        start, goal = (int(s[5]), int(s[4])), (int(s[7]), int(s[6]))
        path, _ = dijkstra_path(blocked, start, goal)
        assert critical_nodes(blocked, path, "paper").tolist() == \
            path[naive_paper(blocked, path)].tolist()
        assert critical_nodes(blocked, path, "farthest").tolist() == \
            path[naive_farthest(blocked, path)].tolist()


def test_ros_map_paths_match_the_naive_references(shared_maps):
    from biastar_ms_ros.planning.inflation import inflate
    from biastar_ms_ros.bench.sampling import sample_free_pairs
    from biastar_ms_ros.io import load_map_server_yaml

    grid = load_map_server_yaml(shared_maps / "ros" / "tb3_sandbox.yaml")
    inflated = inflate(grid, 0.2)
    for s, g in sample_free_pairs(inflated, 3, seed=4, min_distance_m=3.0):
        start, goal = grid.world_to_cell(*s[:2]), grid.world_to_cell(*g[:2])
        path, _ = dijkstra_path(inflated.blocked, start, goal)
        for method, naive in (("paper", naive_paper), ("farthest", naive_farthest)):
            assert critical_nodes(inflated.blocked, path, method).tolist() == \
                path[naive(inflated.blocked, path)].tolist(), method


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


def assert_stops_at_third_poll(blocked, path, method) -> None:
    """A budget whose cancel flag says stop at its third poll interrupts the pass right
    there, naming the stage."""
    calls = []

    def stop_at_third_poll() -> bool:
        calls.append(1)
        return len(calls) >= 3

    with pytest.raises(PlanInterrupted) as info:
        critical_nodes(blocked, path, method, budget=Budget(None, stop_at_third_poll))
    assert len(calls) == 3  # polled repeatedly, and nothing ran on after it said stop
    assert info.value.status == "cancelled" and info.value.stage == "critical node retention"
    assert str(info.value) == "cancelled during critical node retention"


@pytest.mark.parametrize("method", cn.METHODS)
def test_a_spent_budget_interrupts_every_method(method):
    blocked, path = serpentine()
    assert_stops_at_third_poll(blocked, path, method)
    never = critical_nodes(blocked, path, method, budget=Budget(None, lambda: False))
    assert never.tolist() == critical_nodes(blocked, path, method).tolist()
    assert len(never) > 2


def test_string_pulling_called_alone_names_its_own_stage():
    blocked, path = serpentine()
    nodes = critical_nodes(blocked, path, "farthest")
    with pytest.raises(PlanInterrupted) as info:
        theta_pull(blocked, nodes, budget=Budget(0.0))  # a deadline long past
    assert info.value.status == "timeout" and info.value.stage == "string pulling"
    assert str(info.value) == "time limit reached during string pulling"


def open_l_path(side: int) -> tuple[np.ndarray, np.ndarray]:
    """An empty square and an L along two of its sides: the start sees every node, so one
    anchor holds all the work of the paper's walk (the second leg is not on one ray)."""
    blocked = np.zeros((side, side), dtype=bool)
    path = [(0, c) for c in range(side)] + [(r, side - 1) for r in range(1, side)]
    return blocked, np.array(path, dtype=np.int64)


@pytest.mark.parametrize("method", ["paper", "paper_literal"])
def test_the_budget_is_polled_inside_one_anchor(method):
    # One anchor can hold all the work (about 1.5e6 cells examined here): the budget is
    # polled inside it, not only between anchors.
    blocked, path = open_l_path(1000)
    assert_stops_at_third_poll(blocked, path, method)
    assert critical_nodes(blocked, path, method).tolist() == [[0, 0], [999, 999]]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("shape", [(1, 20000), (20, 8000)])
def test_long_straight_paths_take_memory_linear_in_their_length(method, shape):
    # Memory linear in the path length, also on one long straight corridor.
    import tracemalloc

    h, w = shape
    blocked = np.zeros(shape, dtype=bool)
    path = np.stack([np.full(w, h // 2), np.arange(w)], axis=1)
    critical_nodes(blocked, path[:3], method)  # compiled code loaded before measuring
    tracemalloc.start()
    try:
        out = critical_nodes(blocked, path, method)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert out.tolist() == [[h // 2, 0], [h // 2, w - 1]]
    assert peak < 40 * path.nbytes, peak  # a few copies of the path, nothing quadratic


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
    """The plan's clock jumps past its limit as stage 2 starts (a fake clock, no sleep: the
    earlier stages never see the limit, however loaded the machine)."""
    grid, start, goal = _serpentine_grid()
    planner = Planner(PlannerConfig(robot_radius_m=0.0, critical_method="theta",
                                    time_limit_s=60.0))
    original = cn.critical_nodes
    clock = fake_clock(monkeypatch)

    def slow_start(*args, **kwargs):
        clock.advance(3600.0)  # the budget runs out inside stage 2
        return original(*args, **kwargs)

    monkeypatch.setattr(cn, "critical_nodes", slow_start)
    res = planner.plan(grid, start, goal)
    assert res.status == "timeout"
    assert "critical node" in res.message


def test_count_turns_equals_the_vectorised_formula():
    """The compiled count against the numpy formula it replaced, on random polylines with
    repeats, tiny noise (directions within the tolerance), reversals and NaN points."""
    def reference(path, tol=1e-9):
        p = np.asarray(path, dtype=float).reshape(-1, 2)
        d = np.diff(p, axis=0)
        n = np.hypot(d[:, 0], d[:, 1])
        d = d[n > tol] / n[n > tol, None]
        if len(d) < 2:
            return 0
        cross = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
        dot = (d[:-1] * d[1:]).sum(axis=1)
        return int(np.count_nonzero((np.abs(cross) > tol) | (dot < 0)))

    rng = np.random.default_rng(11)
    for t in range(600):
        n = int(rng.integers(0, 40))
        p = np.cumsum(rng.integers(-1, 2, (n, 2)), axis=0).astype(float)
        if t % 3 == 0:
            p = p * 0.05 + rng.normal(0.0, 1e-10, p.shape)
        if t % 7 == 0 and n:
            p[rng.integers(0, n)] = np.nan
        for tol in (1e-9, 1e-3):
            assert count_turns(p, tol) == reference(p, tol), (t, tol)
