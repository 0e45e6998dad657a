"""The cost bound of weighted A* (f = g + w h, consistent h, no reopening): cost <= w x optimal.

Checked against an independent Dijkstra (pure Python, heapq) over the movement rule
(8-connected, 1 / sqrt 2, no corner cutting, a move u -> v costs step * (m[u] + m[v]) / 2)
on random costmaps, including ones with a high-cost band across the straight line that a
greedy search cuts through, and on random occupancy grids; for the search with and without
landmarks, and for the planner's ``bounded`` preset and costmap-mode default (``auto``).
"""
from __future__ import annotations

import heapq
import math

import numpy as np
import pytest

from biastar_ms_ros.planning import search as srch
from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.planner import (BOUNDED_PRESET, COSTMAP_DEFAULT, Planner,
                                             PlannerConfig, describe_algorithm,
                                             effective_landmarks)

SQRT2 = math.sqrt(2.0)
# Relative slack of the bound: the keys are quantised to 2^-32 (package notes).
EPS = 1e-9


def dijkstra(blocked: np.ndarray, mult: np.ndarray, s: tuple[int, int]) -> np.ndarray:
    """Optimal costs from ``s`` to every cell (inf where unreachable); written from the
    movement rule, shares no code with the search."""
    h, w = blocked.shape
    dist = np.full((h, w), np.inf)
    dist[s] = 0.0
    heap = [(0.0, s)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if d > dist[r, c]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                if dr == dc == 0:
                    continue
                rr, cc = r + dr, c + dc
                if not (0 <= rr < h and 0 <= cc < w) or blocked[rr, cc]:
                    continue
                if dr and dc and (blocked[r + dr, c] or blocked[r, c + dc]):
                    continue  # no corner cutting
                step = SQRT2 if dr and dc else 1.0
                nd = d + step * 0.5 * (mult[r, c] + mult[rr, cc])
                if nd < dist[rr, cc]:
                    dist[rr, cc] = nd
                    heapq.heappush(heap, (nd, (rr, cc)))
    return dist


def path_cost(blocked: np.ndarray, mult: np.ndarray, path: np.ndarray) -> float:
    """Cost of a cell path under the movement rule; asserts every move is legal."""
    total = 0.0
    for (r0, c0), (r1, c1) in zip(path[:-1], path[1:]):
        dr, dc = int(r1 - r0), int(c1 - c0)
        assert max(abs(dr), abs(dc)) == 1 and not blocked[r1, c1]
        if dr and dc:
            assert not blocked[r0 + dr, c0] and not blocked[r0, c0 + dc], "corner cut"
        total += (SQRT2 if dr and dc else 1.0) * 0.5 * (mult[r0, c0] + mult[r1, c1])
    return total


def random_costmap(rng: np.random.Generator, h: int = 36, w: int = 36, band: bool = True
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Blocked mask and multipliers: random obstacles, a smooth random cost field and
    (``band``) a thick high-cost band (multiplier 6-12) across the map with one cheap gap
    near an edge, so that the cheap path detours and a greedy one goes through the band."""
    blocked = rng.random((h, w)) < rng.uniform(0.05, 0.2)
    mult = 1.0 + rng.uniform(0, 2) * rng.random((h, w)) ** 3
    if band:
        c0 = int(rng.integers(w // 3, 2 * w // 3))
        mult[:, c0:c0 + 4] = rng.uniform(6.0, 12.0)
        gap = int(rng.integers(1, 4)) if rng.random() < 0.5 else h - int(rng.integers(2, 5))
        mult[gap:gap + 2, c0:c0 + 4] = 1.0
        blocked[gap:gap + 2, c0:c0 + 4] = False
    mult[blocked] = 1.0
    return blocked, mult


def free_pair(rng: np.random.Generator, blocked: np.ndarray, dist_fn, tries: int = 200):
    """A start on the left, a goal on the right, mutually reachable (or None)."""
    h, w = blocked.shape
    for _ in range(tries):
        s = (int(rng.integers(0, h)), int(rng.integers(0, w // 4)))
        g = (int(rng.integers(0, h)), int(rng.integers(3 * w // 4, w)))
        if blocked[s] or blocked[g]:
            continue
        d = dist_fn(s)
        if math.isfinite(d[g]):
            return s, g, d
    return None


@pytest.mark.parametrize("band", [True, False])
@pytest.mark.parametrize("weight,landmarks", [(1.05, 0), (1.05, 8), (1.2, 0), (1.5, 4),
                                              (3.0, 8)])
def test_weighted_astar_cost_within_w_of_the_optimum_on_costmaps(weight, landmarks, band):
    rng = np.random.default_rng(int(weight * 100) + landmarks + 1000 * band)
    checked = 0
    for _ in range(12):
        blocked, mult = random_costmap(rng, band=band)
        pick = free_pair(rng, blocked, lambda s: dijkstra(blocked, mult, s))
        if pick is None:
            continue
        s, g, dist = pick
        sg = srch.SearchGrid(blocked, cost=mult)
        res = srch.search(sg, s, g, algorithm="astar", heuristic="weighted", weight=weight,
                          landmarks=landmarks)
        assert res.ok, res.message
        opt = dist[g]
        cost = path_cost(blocked, mult, res.path)
        assert cost == pytest.approx(res.cost, rel=1e-12)
        assert opt * (1 - EPS) <= cost <= weight * opt * (1 + EPS), (cost / opt, weight)
        checked += 1
    assert checked >= 8


@pytest.mark.parametrize("weight,landmarks", [(1.05, 8), (1.5, 0), (2.0, 4)])
def test_weighted_astar_length_within_w_of_the_optimum_on_occupancy_grids(weight, landmarks):
    rng = np.random.default_rng(7 + landmarks)
    ones = np.ones((48, 48))
    checked = 0
    for _ in range(10):
        blocked = rng.random((48, 48)) < 0.25
        pick = free_pair(rng, blocked, lambda s: dijkstra(blocked, ones, s))
        if pick is None:
            continue
        s, g, dist = pick
        res = srch.search(srch.SearchGrid(blocked), s, g, algorithm="astar",
                          heuristic="weighted", weight=weight, landmarks=landmarks)
        assert res.ok
        length = path_cost(blocked, ones, res.path)
        assert length == pytest.approx(res.length_cells, rel=1e-12)
        assert dist[g] * (1 - EPS) <= length <= weight * dist[g] * (1 + EPS)
        checked += 1
    assert checked >= 6


def _costmap_grid(blocked: np.ndarray, mult: np.ndarray, cost_weight: float) -> GridMap:
    """A costmap GridMap whose cost layers are ``blocked`` / ``mult`` (values rounded: the
    returned multipliers are the exact ones the planner reads)."""
    values = np.clip(np.round((mult - 1.0) * 100.0 / cost_weight), 0, 98).astype(np.int8)
    values[blocked] = 100
    return GridMap(width=blocked.shape[1], height=blocked.shape[0], resolution=0.1,
                   data=values)


@pytest.mark.parametrize("algorithm,bound", [("bounded", BOUNDED_PRESET["weight"]),
                                             ("auto", COSTMAP_DEFAULT["weight"])])
def test_planner_costmap_configurations_keep_their_bound_through_high_cost_bands(algorithm,
                                                                                  bound):
    """Through the planner in costmap mode: raw cost <= w x the oracle's optimum on maps
    whose straight line crosses a costly band; the paper's greedy key cuts through it
    (checked too, so the maps do separate the two)."""
    rng = np.random.default_rng(3)
    cw = 10.0  # multipliers up to 1 + 10 * 98 / 100 = 10.8: a band worth detouring around
    planner = Planner(PlannerConfig(map_kind="costmap", algorithm=algorithm, cost_weight=cw,
                                    smoother="none"), warm_up=None)
    paper = Planner(PlannerConfig(map_kind="costmap", algorithm="optimized", cost_weight=cw,
                                  smoother="none"), warm_up=None)
    greedy_worse, checked = 0, 0
    for _ in range(10):
        blocked, mult = random_costmap(rng)
        grid = _costmap_grid(blocked, mult, cw)
        layers_mult = 1.0 + cw * np.asarray(grid.data, float) / 100.0
        layers_mult[blocked] = 1.0
        pick = free_pair(rng, blocked, lambda s: dijkstra(blocked, layers_mult, s))
        if pick is None:
            continue
        s, g, dist = pick
        res = planner.plan(grid, grid.cell_to_world(*s), grid.cell_to_world(*g))
        assert res.ok, res.message
        opt = dist[g]
        assert res.metrics["raw_cost"] <= bound * opt * (1 + EPS), res.metrics["raw_cost"] / opt
        ref = paper.plan(grid, grid.cell_to_world(*s), grid.cell_to_world(*g))
        greedy_worse += ref.ok and ref.metrics["raw_cost"] > bound * opt
        checked += 1
    assert checked >= 6
    assert greedy_worse >= 1  # the maps make a greedy search pay


def test_auto_is_the_paper_on_occupancy_maps_and_cost_aware_on_costmaps():
    occ = PlannerConfig().resolved()
    assert PlannerConfig().algorithm == "auto"
    assert occ == PlannerConfig(algorithm="optimized").resolved()
    cm = PlannerConfig(map_kind="costmap").resolved()
    assert (cm.algorithm, cm.heuristic, cm.weight, cm.landmarks) == ("astar", "weighted", 1.5, 0)
    # the paper's configuration stays selectable by name, unchanged, in both modes
    paper = PlannerConfig(map_kind="costmap", algorithm="optimized").resolved()
    assert (paper.algorithm, paper.heuristic) == ("optimized", "auto")
    assert "optimized" in describe_algorithm(PlannerConfig())
    assert "costmap" in describe_algorithm(PlannerConfig(map_kind="costmap"))
    assert "w = 1.5" in describe_algorithm(PlannerConfig(map_kind="costmap"))


def test_bounded_preset_fits_its_landmarks_to_the_memory_cap():
    from biastar_ms_ros.planning.search.landmarks import LANDMARK_MEMORY_CAP_BYTES

    cfg = PlannerConfig(algorithm="bounded", map_kind="costmap").resolved()
    assert cfg.landmarks == 8 and cfg.critical_method == "theta"
    assert effective_landmarks(cfg, 1000) == 8
    big = LANDMARK_MEMORY_CAP_BYTES // (8 * 3)  # room for 3 landmarks
    assert effective_landmarks(cfg, big) == 3
    assert effective_landmarks(cfg, 10 * LANDMARK_MEMORY_CAP_BYTES) == 1
    explicit = PlannerConfig(algorithm="astar", landmarks=8)
    assert effective_landmarks(explicit.resolved(), big) == 8  # explicit: invalid_input later
