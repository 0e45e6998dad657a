"""Jump point search (``algorithm='jps'``): optimal under the movement rule WITHOUT corner
cutting, checked against an independent oracle.

The oracle is test_bounded's heapq Dijkstra, written from the movement rule (8-connected, 1 /
sqrt 2, a diagonal needs both side cells free), sharing no code with the search.  Maps:
random densities, narrow one-cell gaps in walls, diagonal squeezes (two blocked cells
touching at a corner, which a corner-cutting search would slip between), 1 x N and N x 1
strips.  The result is also checked as a path: consecutive 8-neighbours, free cells, legal
diagonals, its length the sum of its steps.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from biastar_ms_ros.planning import search as srch
from biastar_ms_ros.planning.budget import Budget
from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.planner import (BOUNDED_OCCUPANCY_PRESET, BOUNDED_PRESET, Planner,
                                             PlannerConfig, describe_algorithm)
from biastar_ms_ros.planning.search import chunks, jps
from test_bounded import dijkstra as weighted_dijkstra

SQRT2 = math.sqrt(2.0)


def dijkstra(blocked: np.ndarray, s: tuple[int, int]) -> np.ndarray:
    """Optimal lengths from ``s`` to every cell (inf where unreachable): test_bounded's
    independent Dijkstra with every multiplier 1 (each move costs its step exactly)."""
    return weighted_dijkstra(blocked, np.ones(blocked.shape), s)


def path_length(blocked: np.ndarray, path: np.ndarray, s, g) -> float:
    """Length of a cell path; asserts it is a legal 8-connected path of free cells s..g."""
    assert path.ndim == 2 and path.shape[1] == 2 and len(path) >= 1
    assert tuple(path[0]) == tuple(s) and tuple(path[-1]) == tuple(g)
    h, w = blocked.shape
    for r, c in path:
        assert 0 <= r < h and 0 <= c < w and not blocked[r, c]
    total = 0.0
    for (r0, c0), (r1, c1) in zip(path[:-1], path[1:]):
        dr, dc = int(r1 - r0), int(c1 - c0)
        assert max(abs(dr), abs(dc)) == 1, "not an 8-neighbour step"
        if dr and dc:
            assert not blocked[r0 + dr, c0] and not blocked[r0, c0 + dc], "corner cut"
        total += SQRT2 if dr and dc else 1.0
    return total


def squeezes(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Diagonal squeezes: blocked 2 x 2 blocks with two opposite cells removed, plus walls
    with one-cell gaps."""
    b = np.zeros((h, w), dtype=bool)
    for _ in range(h * w // 12):
        r, c = int(rng.integers(0, h - 1)), int(rng.integers(0, w - 1))
        if rng.random() < 0.5:
            b[r, c] = b[r + 1, c + 1] = True
        else:
            b[r + 1, c] = b[r, c + 1] = True
    for _ in range(2):  # a wall with single-cell gaps
        if rng.random() < 0.5:
            c = int(rng.integers(1, w - 1))
            b[:, c] = True
            b[rng.integers(0, h, size=2), c] = False
        else:
            r = int(rng.integers(1, h - 1))
            b[r, :] = True
            b[r, rng.integers(0, w, size=2)] = False
    return b


def maps(seed: int, n: int):
    rng = np.random.default_rng(seed)
    for i in range(n):
        h, w = int(rng.integers(2, 40)), int(rng.integers(2, 40))
        kind = i % 3
        if kind == 0:
            b = rng.random((h, w)) < rng.uniform(0.0, 0.45)
        elif kind == 1:
            b = squeezes(rng, max(h, 3), max(w, 3))
        else:  # rooms: sparse noise plus walls with gaps
            b = squeezes(rng, max(h, 3), max(w, 3)) & (rng.random((max(h, 3), max(w, 3))) < 0.3)
            b |= rng.random(b.shape) < 0.08
        yield rng, b


@pytest.mark.parametrize("seed", range(4))
def test_jps_length_equals_the_oracle_optimum_on_random_maps(seed):
    checked = no_path = 0
    for rng, blocked in maps(seed, 40):
        free = np.argwhere(~blocked)
        if len(free) < 2:
            continue
        sg = srch.SearchGrid(blocked)
        s = tuple(int(x) for x in free[rng.integers(len(free))])
        dist = dijkstra(blocked, s)
        for _ in range(5):
            g = tuple(int(x) for x in free[rng.integers(len(free))])
            for distance, k in (("octile", 0), ("euclidean", 0), ("octile", 3)):
                res = srch.search(sg, s, g, algorithm="jps", distance=distance, landmarks=k)
                if not math.isfinite(dist[g]):
                    assert res.status == "no_path", res.message
                    assert len(res.path) == 0 and res.length_cells == math.inf
                    no_path += distance == "octile"
                    continue
                assert res.ok, res.message
                length = path_length(blocked, res.path, s, g)
                assert length == pytest.approx(res.length_cells, abs=1e-9)
                assert res.length_cells == pytest.approx(dist[g], abs=1e-9), (s, g)
                assert res.cost == res.length_cells and res.meeting_cell is None
                assert res.expanded == res.expanded_mask.sum() >= (s != g)
                assert res.scanned >= len(res.path) - 1
                checked += 1
    assert checked >= 200 and no_path >= 3


def test_jps_expands_few_jump_points_where_a_star_expands_many():
    """An open room with pillars: the same optimal length, far fewer expansions."""
    blocked = np.zeros((120, 160), dtype=bool)
    blocked[10:110:20, 15:150:25] = True
    blocked[60, 20:140] = True
    sg = srch.SearchGrid(blocked)
    a = srch.search(sg, (2, 3), (117, 155), algorithm="astar", heuristic="none",
                    distance="octile")
    j = srch.search(sg, (2, 3), (117, 155), algorithm="jps", distance="octile")
    assert j.ok and j.length_cells == pytest.approx(a.length_cells, abs=1e-9)
    assert j.expanded * 10 < a.expanded
    assert j.scanned > j.expanded  # the work is in the scans: reported apart


@pytest.mark.parametrize("shape", [(1, 30), (30, 1), (1, 2), (2, 1)])
def test_jps_on_one_cell_wide_strips(shape):
    blocked = np.zeros(shape, dtype=bool)
    sg = srch.SearchGrid(blocked)
    end = (shape[0] - 1, shape[1] - 1)
    res = srch.search(sg, (0, 0), end, algorithm="jps")
    assert res.ok and res.length_cells == max(shape) - 1
    assert len(res.path) == max(shape)
    assert path_length(blocked, res.path, (0, 0), end) == max(shape) - 1
    back = srch.search(sg, end, (0, 0), algorithm="jps")
    assert back.ok and back.length_cells == max(shape) - 1
    if max(shape) > 3:
        cut = blocked.copy()
        cut.flat[max(shape) // 2] = True
        assert srch.search(srch.SearchGrid(cut), (0, 0), end, algorithm="jps").status == "no_path"


def test_jps_start_equals_goal_and_no_path_and_diagonal_squeeze():
    blocked = np.zeros((5, 5), dtype=bool)
    sg = srch.SearchGrid(blocked)
    res = srch.search(sg, (2, 2), (2, 2), algorithm="jps")
    assert res.ok and res.length_cells == 0.0 and [tuple(p) for p in res.path] == [(2, 2)]
    # a diagonal squeeze only: (0, 0) -> (1, 1) would cut the corners of (0, 1) and (1, 0)
    squeeze = np.array([[0, 1], [1, 0]], dtype=bool)
    res = srch.search(srch.SearchGrid(squeeze), (0, 0), (1, 1), algorithm="jps")
    assert res.status == "no_path" and res.expanded == 1
    walled = np.zeros((6, 6), dtype=bool)
    walled[:, 3] = True
    res = srch.search(srch.SearchGrid(walled), (0, 0), (5, 5), algorithm="jps")
    assert res.status == "no_path" and res.message == "search space exhausted"


def test_jps_budget_stops_it_with_timeout_or_cancelled():
    blocked = np.zeros((300, 300), dtype=bool)
    blocked[::7, 5:295] = True
    sg = srch.SearchGrid(blocked)
    res = srch.search(sg, (1, 0), (299, 299), algorithm="jps", budget=Budget(0.0))
    assert res.status == "timeout" and res.interrupted is not None
    assert res.interrupted.stage == "search" and not res.path.size
    polls = []

    def cancel() -> bool:  # stop at the third poll: mid-search
        polls.append(1)
        return len(polls) >= 3

    old = jps.SCAN_UNIT
    jps.SCAN_UNIT = 1
    try:
        res = srch.search(sg, (1, 0), (299, 299), algorithm="jps", cancel=cancel)
    finally:
        jps.SCAN_UNIT = old
    assert res.status == "cancelled" and res.expanded > 0 and res.scanned > 0
    # the workspace went back clean: the next search is exact again
    ok = srch.search(sg, (1, 0), (299, 299), algorithm="jps")
    assert ok.ok and ok.length_cells == pytest.approx(dijkstra(blocked, (1, 0))[299, 299])


def test_jps_resumes_exactly_after_every_unit_of_work(monkeypatch):
    """Chunks of one cell visit (the loop stops and resumes mid-expansion and mid-scan):
    the same path, jump points and visits as in one go."""
    rng = np.random.default_rng(5)
    blocked = rng.random((70, 90)) < 0.2
    free = np.argwhere(~blocked)
    sg = srch.SearchGrid(blocked)
    pairs = [(tuple(free[i]), tuple(free[j])) for i, j in rng.integers(len(free), size=(6, 2))]
    whole = [srch.search(sg, s, g, algorithm="jps") for s, g in pairs]
    monkeypatch.setattr(jps, "SCAN_UNIT", 1)
    monkeypatch.setattr(chunks, "FIRST_CHUNK", 1)
    monkeypatch.setattr(chunks, "MAX_CHUNK", 1)
    for (s, g), ref in zip(pairs, whole):
        res = srch.search(sg, s, g, algorithm="jps")
        assert res.status == ref.status
        assert np.array_equal(res.path, ref.path)
        assert (res.expanded, res.scanned) == (ref.expanded, ref.scanned)


@pytest.mark.parametrize("weight", [1.5, 3.0])
def test_weighted_jps_keeps_the_weighted_a_star_bound(weight):
    checked = 0
    for i, (rng, blocked) in enumerate(maps(11, 30)):
        free = np.argwhere(~blocked)
        if len(free) < 2:
            continue
        s, g = (tuple(int(x) for x in free[i]) for i in rng.integers(len(free), size=2))
        opt = dijkstra(blocked, s)[g]
        if not math.isfinite(opt):
            continue
        res = srch.search(srch.SearchGrid(blocked), s, g, algorithm="jps",
                          heuristic="weighted", weight=weight, distance="octile",
                          landmarks=4 * (i % 2))
        assert res.ok
        length = path_length(blocked, res.path, s, g)
        assert opt - 1e-9 <= length <= weight * opt + 1e-9
        checked += 1
    assert checked >= 15


def test_jps_refuses_cost_grids_and_exponential_keys():
    blocked = np.zeros((8, 8), dtype=bool)
    costly = srch.SearchGrid(blocked, cost=np.full((8, 8), 2.0))
    res = srch.search(costly, (0, 0), (7, 7), algorithm="jps")
    assert res.status == "invalid_input" and "uniform move costs" in res.message
    sg = srch.SearchGrid(blocked)
    assert srch.search(sg, (0, 0), (7, 7), algorithm="jps", heuristic="exp").status == \
        "invalid_input"
    assert "jps" in srch.ALGORITHMS


def test_bounded_is_jps_in_occupancy_mode_and_weighted_a_star_on_costmaps():
    occ = PlannerConfig(algorithm="bounded").resolved()
    assert (occ.algorithm, occ.distance, occ.landmarks, occ.critical_method) == \
        ("jps", "octile", 8, "theta")
    assert BOUNDED_OCCUPANCY_PRESET["algorithm"] == "jps"
    cm = PlannerConfig(algorithm="bounded", map_kind="costmap").resolved()
    assert (cm.algorithm, cm.heuristic, cm.weight, cm.landmarks) == \
        (BOUNDED_PRESET["algorithm"], "weighted", BOUNDED_PRESET["weight"], 8)
    assert "jump point search" in describe_algorithm(PlannerConfig(algorithm="bounded"))


def test_planner_bounded_occupancy_plan_is_optimal_and_theta_never_longer():
    rng = np.random.default_rng(2)
    blocked = rng.random((40, 50)) < 0.25
    blocked[0, 0] = blocked[39, 49] = False
    dist = dijkstra(blocked, (0, 0))
    if not math.isfinite(dist[39, 49]):
        blocked[0:40, 0] = False
        blocked[39, :] = False
        dist = dijkstra(blocked, (0, 0))
    grid = GridMap(width=50, height=40, resolution=0.1,
                   data=np.where(blocked, 100, 0).astype(np.int8))
    planner = Planner(PlannerConfig(algorithm="bounded", robot_radius_m=0.0, smoother="none"),
                      warm_up=None)
    s, g = grid.cell_to_world(0, 0), grid.cell_to_world(39, 49)
    res = planner.plan(grid, s, g)
    assert res.ok, res.message
    inflated_blocked = planner.prepare(grid).blocked
    assert np.array_equal(inflated_blocked, blocked)
    assert path_length(blocked, res.raw_cells, (0, 0), (39, 49)) == \
        pytest.approx(dist[39, 49], abs=1e-9)
    assert res.metrics["critical_length_m"] <= res.metrics["raw_length_m"] + 1e-9
    assert "landmarks" in res.times_ms  # the per-map set-up, paid by the first plan
    again = planner.plan(grid, s, g)
    assert np.array_equal(again.raw_cells, res.raw_cells) and "landmarks" not in again.times_ms
