"""Tests of the octile base heuristic (``search(..., distance='octile')``).

Oracles: the closed-form octile distance and an independent Dijkstra (``test_search``'s, written
without the module under test), the Moving AI .scen optima, and Euclidean A* itself for the
dominance property (a consistent h that is nowhere smaller expands no node with f < C* that the
smaller one would not: asserted on seeded cases, where ties at f = C* happen to fall the same way).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from biastar_ms_ros.planning.planner import PlannerConfig
from biastar_ms_ros.planning.search import DISTANCES, SearchGrid, search
from biastar_ms_ros.planning.search.keys import DIST_EUCLIDEAN, DIST_OCTILE, cell_distance

from test_search import assert_valid_path, dijkstra, grid_case, load_case, pick

SQRT2 = math.sqrt(2.0)
MOVES = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]


def octile(dr: int, dc: int) -> float:
    """Closed form: min(|dr|, |dc|) diagonal steps and the rest straight."""
    a, b = abs(dr), abs(dc)
    return min(a, b) * SQRT2 + (max(a, b) - min(a, b))


def test_distance_names() -> None:
    # 'coarse' (search/coarse.py) is the Euclidean code plus a block table, after the codes
    assert DISTANCES == ("euclidean", "octile", "coarse")
    assert DISTANCES.index("euclidean") == DIST_EUCLIDEAN
    assert DISTANCES.index("octile") == DIST_OCTILE


def test_octile_is_the_empty_grid_distance_and_consistent() -> None:
    """Exact on an obstacle-free grid (Dijkstra), never below Euclidean, and consistent:
    |h(u) - h(v)| <= step(u, v) for every move."""
    blocked = np.zeros((9, 13), dtype=bool)
    for r in range(9):
        for c in range(13):
            h = cell_distance(DIST_OCTILE, float(r - 4), float(c - 6))
            assert h == pytest.approx(octile(r - 4, c - 6), abs=1e-12)
            assert h == pytest.approx(dijkstra(blocked, (4, 6), (r, c)), abs=1e-9)
            assert h >= cell_distance(DIST_EUCLIDEAN, float(r - 4), float(c - 6)) - 1e-12
            for dr, dc in MOVES:
                step = SQRT2 if dr and dc else 1.0
                h2 = cell_distance(DIST_OCTILE, float(r - 4 + dr), float(c - 6 + dc))
                assert abs(h - h2) <= step + 1e-12


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grid_case())
def test_octile_searches_are_optimal_on_random_grids(case) -> None:
    """A*, exact front-to-end bidirectional A* and A* with landmarks on the octile h return
    the independent Dijkstra's length (or no_path)."""
    blocked, start, goal = case
    sg = SearchGrid.from_blocked(blocked)
    ref = dijkstra(blocked, start, goal)
    for kw in (dict(algorithm="astar"), dict(algorithm="astar", landmarks=2),
               dict(algorithm="bidirectional", stop_rule="exact")):
        res = search(sg, start, goal, distance="octile", **kw)
        if math.isinf(ref):
            assert res.status == "no_path", kw
            continue
        assert_valid_path(blocked, res, start, goal)
        assert abs(res.length_cells - ref) <= 1e-9, (kw, res.length_cells, ref)


@pytest.mark.parametrize("seed", range(12))
def test_octile_astar_expands_no_more_than_euclidean(seed: int) -> None:
    """Seeded 96 x 96 grids (20 % blocked), corner to corner and a random pair: same optimal
    length, octile expansions <= Euclidean expansions."""
    rng = np.random.default_rng(seed)
    blocked = rng.random((96, 96)) < 0.2
    free = np.argwhere(~blocked)
    a, b = free[rng.integers(len(free), size=2)]
    blocked[0, 0] = blocked[-1, -1] = False
    sg = SearchGrid.from_blocked(blocked)
    for s, t in (((0, 0), (95, 95)), (tuple(map(int, a)), tuple(map(int, b)))):
        eu = search(sg, s, t, algorithm="astar")
        oc = search(sg, s, t, algorithm="astar", distance="octile")
        assert oc.status == eu.status
        if eu.ok:
            assert abs(oc.length_cells - eu.length_cells) <= 1e-9
        assert oc.expanded <= eu.expanded, (s, t, oc.expanded, eu.expanded)


@pytest.mark.parametrize("name", ["arena", "Berlin_0_256", "ht_chantry", "lak303d",
                                  "random512-10-0"])
def test_octile_astar_on_movingai(shared_maps: Path, name: str) -> None:
    """The .scen optima, with no more expansions than Euclidean A* (summed over the picked
    scenarios and on each of them)."""
    blocked, sg, scen = load_case(shared_maps, name)
    total = [0, 0]
    for s in pick(scen, 12, None, 2):
        eu = search(sg, s.start_cell, s.goal_cell, algorithm="astar")
        oc = search(sg, s.start_cell, s.goal_cell, algorithm="astar", distance="octile")
        assert_valid_path(blocked, oc, s.start_cell, s.goal_cell)
        assert oc.length_cells == pytest.approx(s.optimal, rel=1e-4), s
        assert oc.expanded <= eu.expanded, s
        total[0] += eu.expanded
        total[1] += oc.expanded
    assert total[1] < total[0]


def test_octile_bidirectional_searches_return_valid_paths() -> None:
    rng = np.random.default_rng(7)
    blocked = rng.random((60, 60)) < 0.2
    blocked[0, 0] = blocked[-1, -1] = False
    sg = SearchGrid.from_blocked(blocked)
    ref = dijkstra(blocked, (0, 0), (59, 59))
    for algorithm in ("bidirectional", "optimized"):
        for target in ("current", "end"):
            res = search(sg, (0, 0), (59, 59), algorithm=algorithm, target=target,
                         distance="octile")
            if math.isinf(ref):
                assert res.status == "no_path"
            else:
                assert_valid_path(blocked, res, (0, 0), (59, 59))
                assert res.length_cells >= ref - 1e-9


@pytest.mark.parametrize("bad", ["manhattan", "", None, 1])
def test_unknown_distance_is_invalid_input(bad) -> None:
    sg = SearchGrid.from_blocked(np.zeros((4, 4), dtype=bool))
    res = search(sg, (0, 0), (3, 3), distance=bad)
    assert res.status == "invalid_input" and "distance" in res.message
    assert PlannerConfig(distance=bad).validate()


def test_planner_config_default_and_octile() -> None:
    assert PlannerConfig().distance == "euclidean"
    assert PlannerConfig(distance="octile").validate() == []
