"""The coarse-grid lower bound (``distance='coarse'``, planning/search/coarse.py).

The bound is checked against an independent Dijkstra (test_bounded.dijkstra: pure Python,
the movement rule, no code shared with the search) on random costmaps and block sizes:
admissible at every free cell, consistent on every legal move, "unreachable" only where
there is no path; weighted A* with it keeps cost <= w x the optimum and plain A* with it
stays optimal.  Then the hostile inputs, the rack-row case (far fewer expansions than the
Euclidean h, a behaviour check on a seeded map) and a budget stop inside the set-up.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from biastar_ms_ros.planning.budget import Budget
from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.planner import Planner, PlannerConfig
from biastar_ms_ros.planning.search import SearchGrid, search
from biastar_ms_ros.planning.search.coarse import (STAGE, UNREACHABLE, coarse_h,
                                                   coarse_table)

from test_bounded import dijkstra

EPS = 1e-9


def _random_case(rng: np.random.Generator):
    h, w = (int(x) for x in rng.integers(1, 36, size=2))
    blocked = rng.random((h, w)) < rng.uniform(0.0, 0.55)
    if rng.random() < 0.5:  # a wall with one gap, so that detours matter
        r = int(rng.integers(0, h))
        blocked[r, :] = True
        blocked[r, int(rng.integers(0, w))] = False
    mult = 1.0 + rng.random((h, w)) * float(rng.choice([0.0, 1.0, 4.0]))
    return blocked, mult


def _bound_grid(sg: SearchGrid, table: tuple, blocked: np.ndarray) -> np.ndarray:
    k, block, cwp = table
    h, w = blocked.shape
    return np.array([[coarse_h(k, block, cwp, r, c) if not blocked[r, c] else np.nan
                      for c in range(w)] for r in range(h)])


def test_the_bound_is_admissible_consistent_and_unreachable_only_without_a_path():
    rng = np.random.default_rng(20261224)
    checked = tight = 0
    for _ in range(120):
        blocked, mult = _random_case(rng)
        free = np.argwhere(~blocked)
        if len(free) == 0:
            continue
        t = tuple(int(x) for x in free[rng.integers(len(free))])
        block = int(rng.integers(1, 7))
        sg = SearchGrid(blocked, cost=mult)
        hc = _bound_grid(sg, coarse_table(sg, t, block=block), blocked)
        exact = dijkstra(blocked, mult, t)
        fr = ~blocked
        unreachable = hc >= UNREACHABLE
        assert np.all(np.isinf(exact[fr & unreachable])), "unreachable where a path exists"
        finite = fr & ~unreachable
        assert np.all(hc[finite] <= exact[finite] + EPS), "the bound exceeds the optimum"
        tight += int(np.count_nonzero(finite & (hc > 0)))
        h, w = blocked.shape
        for r, c in np.argwhere(finite):
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    rr, cc = r + dr, c + dc
                    if (dr or dc) and 0 <= rr < h and 0 <= cc < w and not blocked[rr, cc] \
                            and not (dr and dc and (blocked[r + dr, c] or blocked[r, c + dc])):
                        # a legal move costs >= 1 (multipliers >= 1): |dh| <= 1 is consistent
                        assert abs(hc[r, c] - hc[rr, cc]) <= 1.0 + EPS
                        checked += 1
    assert checked > 10000 and tight > 1000  # the cases are not trivial


def test_weighted_astar_with_it_keeps_the_bound_and_plain_astar_stays_optimal():
    rng = np.random.default_rng(7)
    ran = 0
    for _ in range(80):
        blocked, mult = _random_case(rng)
        free = np.argwhere(~blocked)
        if len(free) < 2:
            continue
        s, t = (tuple(int(x) for x in free[i]) for i in rng.choice(len(free), 2, replace=False))
        sg = SearchGrid(blocked, cost=mult)
        opt = dijkstra(blocked, mult, s)[t]
        plain = search(sg, s, t, algorithm="astar", heuristic="euclidean", distance="coarse")
        weighted = search(sg, s, t, algorithm="astar", heuristic="weighted", weight=1.5,
                          distance="coarse")
        if math.isinf(opt):
            assert plain.status == weighted.status == "no_path"
            continue
        ran += 1
        assert plain.ok and weighted.ok
        assert plain.cost <= opt * (1 + EPS)
        assert weighted.cost <= 1.5 * opt * (1 + EPS)
    assert ran > 40


def test_hostile_inputs():
    one = SearchGrid(np.zeros((1, 1), dtype=bool))
    res = search(one, (0, 0), (0, 0), algorithm="astar", distance="coarse")
    assert res.ok and len(res.path) == 1
    k, block, cwp = coarse_table(one, (0, 0))
    assert coarse_h(k, block, cwp, 0, 0) == 0.0
    row = SearchGrid(np.zeros((1, 200), dtype=bool))  # one row, partial last block
    res = search(row, (0, 0), (0, 199), algorithm="astar", heuristic="weighted", weight=1.5,
                 distance="coarse")
    assert res.ok and res.cost == pytest.approx(199.0)
    blocked = np.ones((30, 30), dtype=bool)
    blocked[5, 5] = False
    alone = SearchGrid(blocked)
    assert search(alone, (5, 5), (5, 5), algorithm="astar", distance="coarse").ok
    with pytest.raises(ValueError, match="outside"):
        coarse_table(alone, (30, 0))
    with pytest.raises(ValueError, match="block"):
        coarse_table(alone, (5, 5), block=0)
    for algorithm in ("bidirectional", "optimized", "jps"):
        bad = search(alone, (5, 5), (5, 5), algorithm=algorithm, distance="coarse")
        assert bad.status == "invalid_input" and "coarse" in bad.message


def test_a_goal_in_a_sealed_room_is_no_path_without_a_search():
    blocked = np.zeros((400, 400), dtype=bool)
    blocked[180:220, 180] = blocked[180:220, 219] = True  # a room, walls 1 cell thick
    blocked[180, 180:220] = blocked[219, 180:220] = True
    blocked[100:300, 100:110] = True  # and a thick wall elsewhere
    sg = SearchGrid(blocked)
    res = search(sg, (10, 10), (200, 200), algorithm="astar", heuristic="weighted",
                 weight=1.5, distance="coarse")
    assert res.status == "no_path"
    # 1-cell walls are no walls at the block scale: the coarse check cannot prove it, the
    # search exhausts the outside as the Euclidean one does; a room sealed by walls a block
    # thick is proved at once
    blocked[160:240, 160:176] = blocked[160:240, 224:240] = True
    blocked[160:176, 160:240] = blocked[224:240, 160:240] = True
    sealed = SearchGrid(blocked)
    res = search(sealed, (10, 10), (200, 200), algorithm="astar", heuristic="weighted",
                 weight=1.5, distance="coarse")
    assert res.status == "no_path" and res.expanded == 0
    plain = search(sealed, (10, 10), (200, 200), algorithm="astar", heuristic="weighted",
                   weight=1.5)
    assert plain.status == "no_path" and plain.expanded > 100000


def _rack_rows() -> np.ndarray:
    """A seeded hall of long rack rows (12 cells deep, about 780 long, cross aisles at the
    ends only) with a few pallets in the aisles."""
    rng = np.random.default_rng(3)
    blocked = np.zeros((600, 900), dtype=bool)
    for r in range(40, 560, 60):
        blocked[r:r + 12, int(rng.integers(40, 80)):int(rng.integers(820, 860))] = True
    for _ in range(30):
        r, c = int(rng.integers(0, 590)), int(rng.integers(0, 890))
        blocked[r:r + 6, c:c + 6] = True
    return blocked


def test_a_goal_behind_a_rack_row_expands_far_fewer_nodes():
    blocked = _rack_rows()
    # an inflation-like band of cost 3 along the racks and pallets, 1 in the aisles
    near = np.zeros_like(blocked)
    for dr in range(-4, 5):
        for dc in range(-4, 5):
            near |= np.roll(np.roll(blocked, dr, axis=0), dc, axis=1)
    mult = np.where(near & ~blocked, 3.0, 1.0)
    sg = SearchGrid(blocked, cost=mult)
    s, t = (250, 450), (200, 450)  # across the middle of a rack row (rows 220-231)
    assert not blocked[s] and not blocked[t]
    euclid = search(sg, s, t, algorithm="astar", heuristic="weighted", weight=1.5)
    coarse = search(sg, s, t, algorithm="astar", heuristic="weighted", weight=1.5,
                    distance="coarse")
    opt = search(sg, s, t, algorithm="astar", heuristic="euclidean")
    assert euclid.ok and coarse.ok and opt.ok
    assert coarse.expanded < 0.25 * euclid.expanded
    assert coarse.cost <= 1.5 * opt.cost * (1 + EPS)


def test_a_budget_stop_inside_the_set_up_keeps_nothing_half_made():
    blocked = np.zeros((1000, 1000), dtype=bool)  # 125 block rows: 4 bands
    sg = SearchGrid(blocked)
    polls = []

    def cancel() -> bool:
        polls.append(1)
        return len(polls) >= 3  # the third poll: inside the passability pass

    res = search(sg, (0, 0), (999, 999), algorithm="astar", distance="coarse",
                 budget=Budget(None, cancel))
    assert res.status == "cancelled" and res.interrupted is not None
    assert res.interrupted.stage == STAGE and res.expanded == 0
    assert sg.coarse is None  # the passable blocks are kept only once complete
    res = search(sg, (0, 0), (999, 999), algorithm="astar", distance="coarse")
    assert res.ok and sg.coarse is not None
    spent = search(sg, (0, 0), (999, 999), algorithm="astar", distance="coarse",
                   time_limit_s=0.0)
    assert spent.status == "timeout" and spent.interrupted.stage == STAGE


def test_the_planner_takes_it_per_configuration_on_a_costmap():
    data = np.zeros((300, 400), np.int8)
    data[100:112, 20:380] = 100
    grid = GridMap(width=400, height=300, resolution=0.05, data=data)
    cfg = PlannerConfig(map_kind="costmap", algorithm="auto", distance="coarse",
                        robot_radius_m=0.0)
    assert cfg.validate() == []
    planner = Planner(cfg)
    res = planner.plan(grid, (10.0, 4.0), (10.0, 6.5))
    base = planner.plan(grid, (10.0, 4.0), (10.0, 6.5), config=PlannerConfig(
        map_kind="costmap", algorithm="auto", robot_radius_m=0.0))
    assert res.status == base.status == "ok"
    assert res.metrics["expanded"] < base.metrics["expanded"]
    occupancy = Planner(PlannerConfig(distance="coarse")).plan(grid, (10.0, 4.0), (10.0, 6.5))
    assert occupancy.status == "invalid_input" and "coarse" in occupancy.message
