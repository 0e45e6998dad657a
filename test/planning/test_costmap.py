"""Costmaps: the Nav2-style inflation, the cost layers and the planner's costmap mode (the
``biastar-costmap`` tool is tested in test/test_map_tools.py).

Oracles: the inflation layer's formula evaluated cell by cell with ``math`` (no numpy
distance transform), and a plain Dijkstra over the 8-connected, no-corner-cutting moves
with the weighted edge cost ``L * (m[u] + m[v]) / 2``.
"""
from __future__ import annotations

import heapq
import math

import numpy as np
import pytest

from biastar_ms_ros.planning import costmap as cm
from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.planner import Planner, PlannerConfig
from map_fixtures import serpentine


def nav2_value(d_m: float, inscribed: float, inflation: float, k: float) -> int:
    """The inflation layer's cost (OccupancyGrid scale) at distance d, by hand."""
    if d_m == 0.0:
        return 100
    if d_m <= inscribed:
        return 99
    if d_m > inflation:
        return 0
    c = int(math.floor(252 * math.exp(-k * (d_m - inscribed))))
    return 0 if c == 0 else 1 + (97 * (c - 1)) // 251


def test_inflate_to_costmap_matches_the_inflation_formula():
    data = np.zeros((15, 20), np.int8)
    data[7, 9] = 100
    data[0, 0] = 100
    data[12, 3:6] = -1  # unknown cells, not obstacles
    grid = GridMap(width=20, height=15, resolution=0.1, origin_x=-1.0, data=data)
    out = cm.inflate_to_costmap(grid, inscribed_radius_m=0.2, inflation_radius_m=0.55,
                                cost_scaling_factor=3.0)
    assert (out.width, out.height, out.resolution, out.origin_x) == (20, 15, 0.1, -1.0)
    obstacles = [(7, 9), (0, 0)]
    for r in range(15):
        for c in range(20):
            d = min(math.hypot(r - a, c - b) for a, b in obstacles) * 0.1
            want = nav2_value(d, 0.2, 0.55, 3.0)
            if data[r, c] < 0 and want < 99:
                want = -1
            assert out.data[r, c] == want, (r, c, d)
    values = set(np.unique(out.data).tolist())
    assert {100, 99, 0, -1} <= values and any(1 <= v <= 98 for v in values)


def test_inflation_costs_decay_monotonically():
    d = np.linspace(0.0, 1.0, 201)
    v = cm.inflation_costs(d, 0.2, 0.8, 2.0)
    assert v[0] == 100 and (v[1:41] == 99).all()  # d <= 0.2
    assert (np.diff(v[41:].astype(int)) <= 0).all() and v[-1] == 0
    assert v.tolist() == [nav2_value(float(x), 0.2, 0.8, 2.0) for x in d]


@pytest.mark.parametrize("kwargs, text", [
    (dict(inscribed_radius_m=-0.1), "inscribed_radius_m must be finite"),
    (dict(inscribed_radius_m=0.5, inflation_radius_m=0.3), "is below the inscribed radius"),
    (dict(inscribed_radius_m=0.2, cost_scaling_factor=0.0), "cost_scaling_factor must be"),
    (dict(inscribed_radius_m=0.2, cost_scaling_factor=float("nan")), "cost_scaling_factor"),
])
def test_inflate_to_costmap_rejects_bad_settings(kwargs, text):
    with pytest.raises(ValueError, match=text):
        cm.inflate_to_costmap(GridMap(width=3, height=3, resolution=0.1), **kwargs)


def test_cost_layers_and_buffer_reuse():
    data = np.array([[0, 50, 98, 99, 100, -1]], np.int8)
    grid = GridMap(width=6, height=1, resolution=1.0, data=data)
    layers = cm.cost_layers(grid, lethal_cost=99, cost_weight=2.0, unknown_is_obstacle=False)
    assert layers.blocked.tolist() == [[False, False, False, True, True, False]]
    assert layers.multiplier[0, :3].tolist() == pytest.approx([1.0, 2.0, 2.96])
    assert layers.multiplier[0, 5] == 1.0  # unknown traversable: cost 0
    again = cm.cost_layers(grid, 100, 1.0, unknown_is_obstacle=True, reuse=layers)
    assert again is layers and layers.blocked.tolist() == [[0, 0, 0, 0, 1, 1]]
    other = cm.cost_layers(GridMap(width=2, height=1, resolution=1.0), 99, 2.0, reuse=layers)
    assert other is not layers  # another size: new buffers
    for bad in (dict(lethal_cost=0), dict(lethal_cost=101), dict(lethal_cost=True)):
        with pytest.raises(ValueError, match="lethal_cost"):
            cm.cost_layers(grid, cost_weight=1.0, **bad)
    with pytest.raises(ValueError, match="cost_weight"):
        cm.cost_layers(grid, 99, float("inf"))


def dijkstra_cost(blocked: np.ndarray, mult: np.ndarray, s, g) -> float:
    """Independent oracle: weighted 8-connected Dijkstra without corner cutting."""
    h, w = blocked.shape
    dist = {s: 0.0}
    heap = [(0.0, s)]
    while heap:
        d, u = heapq.heappop(heap)
        if u == g:
            return d
        if d > dist[u]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                v = (u[0] + dr, u[1] + dc)
                if (dr, dc) == (0, 0) or not (0 <= v[0] < h and 0 <= v[1] < w) or blocked[v]:
                    continue
                if dr and dc and (blocked[u[0], v[1]] or blocked[v[0], u[1]]):
                    continue
                nd = d + math.hypot(dr, dc) * (mult[u] + mult[v]) / 2.0
                if nd < dist.get(v, math.inf):
                    dist[v] = nd
                    heapq.heappush(heap, (nd, v))
    return math.inf


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("algorithm", ["astar", "optimized"])
def test_costmap_mode_raw_path_cost(seed, algorithm):
    """A* plans the minimum weighted cost (Dijkstra); the paper's search is not exact but
    never beats the optimum and avoids blocked cells."""
    rng = np.random.default_rng(seed)
    data = rng.integers(0, 99, size=(18, 22)).astype(np.int8)
    data[rng.random((18, 22)) < 0.15] = 100
    data[1, 1] = data[16, 20] = 0
    grid = GridMap(width=22, height=18, resolution=0.5, data=data)
    cfg = PlannerConfig(map_kind="costmap", algorithm=algorithm, critical_method="none",
                        smoother="none", cost_weight=3.0)
    res = Planner(cfg).plan(grid, grid.cell_to_world(1, 1), grid.cell_to_world(16, 20))
    blocked = data >= 99
    mult = 1.0 + 3.0 * np.clip(data, 0, None) / 100.0
    best = dijkstra_cost(blocked, mult, (1, 1), (16, 20))
    if not math.isfinite(best):
        assert res.status == "no_path"
        return
    assert res.status == "ok", res.message
    cells = [tuple(c) for c in res.raw_cells]
    assert not any(blocked[c] for c in cells)
    cost = sum(math.hypot(b[0] - a[0], b[1] - a[1]) * (mult[a] + mult[b]) / 2
               for a, b in zip(cells, cells[1:]))
    assert res.metrics["raw_cost"] == pytest.approx(cost)
    if algorithm == "astar":
        assert cost == pytest.approx(best)
    else:
        assert cost >= best - 1e-9


def test_costmap_mode_blocks_lethal_cells_and_has_no_inflation():
    data = np.zeros((10, 10), np.int8)
    data[:, 5] = 99  # an inscribed wall: blocked at lethal_cost 99, passable at 100
    data[4, 5] = 60
    grid = GridMap(width=10, height=10, resolution=0.1, data=data)
    start, goal = grid.cell_to_world(4, 1), grid.cell_to_world(4, 8)
    cfg = PlannerConfig(map_kind="costmap", robot_radius_m=0.3, smoother="none")
    res = Planner(cfg).plan(grid, start, goal)
    assert res.status == "ok"  # robot_radius does not inflate: the gap of one cell is open
    assert (4, 5) in {tuple(c) for c in res.raw_cells}
    res = Planner(PlannerConfig(map_kind="costmap", lethal_cost=60)).plan(grid, start, goal)
    assert res.status == "no_path"
    res = Planner(PlannerConfig(map_kind="costmap")).plan(grid, grid.cell_to_world(2, 5), goal)
    assert res.status == "start_occupied"


def test_a_new_map_never_recycles_a_preparation_held_by_a_plan_or_a_caller():
    """A plan in progress finishes on the grid it started with, and the preparations handed
    out by ``prepare`` keep their cells whatever maps follow (issue 25 item 2: the buffers of
    ``prepare(B)``'s result were recycled for the next map under its caller)."""
    planner = Planner(PlannerConfig(map_kind="costmap", algorithm="astar",
                                    critical_method="none", smoother="none"))
    a = serpentine(160)
    b_data = np.array(a.data)
    b_data[:, 80] = 100  # map B: a wall across every corridor -> no path on B
    b = GridMap(width=160, height=160, resolution=0.05, data=b_data)
    start, goal = a.cell_to_world(1, 1), a.cell_to_world(158, 1)
    ia = planner.prepare(a)
    blocked_a = ia.blocked.copy()
    seen = []

    def cancel_hook() -> bool:  # polled by the search while it runs on A
        if not seen:
            seen.append(planner.prepare(b))  # the node accepts map B meanwhile
        return False

    res = planner.plan(a, start, goal, cancel=cancel_hook)
    assert seen, "the search never polled"
    assert res.status == "ok"  # planned on A, although B arrived during the plan
    assert not np.shares_memory(seen[0].blocked, ia.blocked)
    assert np.array_equal(ia.blocked, blocked_a)
    assert not blocked_a[tuple(res.raw_cells.T)].any()
    blocked_b, free_b = seen[0].blocked.copy(), int((~seen[0].blocked).sum())
    for _ in range(3):  # later maps of the same size: new arrays, the held ones unchanged
        c = GridMap(width=160, height=160, resolution=0.05, data=np.zeros((160, 160), np.int8))
        ic = planner.prepare(c)
        assert not any(np.shares_memory(ic.blocked, x.blocked) for x in (ia, seen[0]))
        assert not ic.blocked.any()
        assert np.array_equal(ia.blocked, blocked_a)
        assert np.array_equal(seen[0].blocked, blocked_b)
        assert int((~seen[0].blocked).sum()) == free_b
    b = GridMap(width=160, height=160, resolution=0.05, data=b_data)  # B again, fresh
    assert planner.plan(b, start, goal).status == "no_path"


@pytest.mark.parametrize("critical_method", ["paper", "farthest", "theta"])
def test_the_cost_grid_is_checked_once_per_map_not_per_plan(monkeypatch, critical_method):
    """Issue 25 item 4: ``as_cost`` scanned every cell (finite, >= 1) in stage 2 of every
    plan, twice for ``theta`` (35-70 ms on 8000 x 8000). The preparation checks it once; the
    plans' stage 2 gets the checked grid and scans nothing (since issue 25 item 6 a coded
    grid: its 256-entry table is checked, never its cells)."""
    from biastar_ms_ros.planning import critical_nodes, string_pulling, visibility

    calls, scans = [], []

    def spy(real):
        def as_cost(cost, shape):
            calls.append(shape)
            return real(cost, shape)
        return as_cost

    def scan(arr):  # visibility's per-cell check of a float grid
        scans.append(arr.shape)
        return real_scan(arr)

    real_scan = visibility._check_multipliers
    monkeypatch.setattr(visibility, "_check_multipliers", scan)
    for module in (critical_nodes, string_pulling):
        monkeypatch.setattr(module, "as_cost", spy(visibility.as_cost))
    planner = Planner(PlannerConfig(map_kind="costmap", critical_method=critical_method,
                                    smoother="none"))
    grid = serpentine(60, wall_value=100)
    for _ in range(3):
        res = planner.plan(grid, grid.cell_to_world(1, 1), grid.cell_to_world(58, 1))
        assert res.ok, res.message
    assert calls and not scans, scans  # stage 2 ran on the grid, never scanning it
    # The check itself still refuses what it refused.
    with pytest.raises(ValueError, match="finite and >= 1"):
        visibility.as_cost(np.full((2, 2), 0.5), (2, 2))
    with pytest.raises(ValueError, match="finite and >= 1"):
        visibility.as_cost(np.array([[1.0, np.nan]]), (1, 2))
    with pytest.raises(ValueError, match="finite and >= 1"):
        visibility.checked_cost(np.array([[1.0, np.inf]]))
    checked = visibility.checked_cost(np.full((2, 2), 2.0))
    assert visibility.as_cost(checked, (2, 2)) is checked
    assert not getattr(checked - 1.5, "_checked", False)  # derived arrays are unchecked
    with pytest.raises(ValueError, match="finite and >= 1"):
        visibility.as_cost(checked - 1.5, (2, 2))
