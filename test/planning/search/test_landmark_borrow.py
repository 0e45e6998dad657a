"""Landmark tables shared across costmap updates (:func:`landmarks.borrow_landmarks`): a grid
whose costs only went up borrows the previous grid's tables, a grid whose costs went down
borrows those of the cell-wise minimum (:func:`landmarks.envelope`); weighted A* keeps its
bound (cost <= w x optimal) on the new grid, checked against the independent Dijkstra of
test_bounded; and the planner shares the tables across republished, changed costmaps."""
from __future__ import annotations

import numpy as np
import pytest

from biastar_ms_ros.planning import search as srch
from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.multipliers import is_coded
from biastar_ms_ros.planning.planner import Planner, PlannerConfig
from biastar_ms_ros.planning.search.landmarks import (borrow_landmarks, envelope,
                                                      landmark_source, lower_bound_error)

from test_bounded import EPS, dijkstra, free_pair, path_cost, random_costmap


def _raised(rng: np.random.Generator, blocked: np.ndarray, mult: np.ndarray):
    """The map with costs raised on a random third of the cells (some by a lot), a raised
    band, and a few new obstacles: a metric above the original one."""
    blocked2 = blocked | (rng.random(blocked.shape) < 0.04)
    mult2 = mult * (1.0 + rng.choice([0.0, 0.3, 4.0], size=mult.shape)
                    * (rng.random(mult.shape) < 0.33))
    c = int(rng.integers(2, blocked.shape[1] - 6))
    mult2[:, c:c + 3] += 5.0
    return blocked2, mult2


def _check_bound(blocked, mult, sg, rng, weight, k, pairs=4) -> int:
    """Search ``sg`` (the grid of ``blocked`` / ``mult``) with ``k`` landmarks for a few
    pairs; assert each raw cost is within ``weight`` of the oracle's optimum."""
    checked = 0
    for _ in range(pairs):
        pick = free_pair(rng, blocked, lambda s: dijkstra(blocked, mult, s))
        if pick is None:
            continue
        s, g, dist = pick
        res = srch.search(sg, s, g, algorithm="astar", heuristic="weighted", weight=weight,
                          landmarks=k, distance="octile")
        assert res.ok, res.message
        cost = path_cost(blocked, mult, res.path)  # legal on the NEW grid
        assert cost == pytest.approx(res.cost, rel=1e-12)
        opt = dist[g]
        assert opt * (1 - EPS) <= cost <= weight * opt * (1 + EPS), (cost / opt, weight)
        checked += 1
    return checked


@pytest.mark.parametrize("weight", [1.0, 1.05, 1.5])
def test_tables_of_a_lower_metric_keep_the_bound_on_raised_costs(weight: float) -> None:
    rng = np.random.default_rng(int(weight * 1000))
    checked = 0
    for _ in range(8):
        blocked, mult = random_costmap(rng)
        base = srch.SearchGrid(blocked, cost=mult)
        srch.landmark_distances(base, 6)
        blocked2, mult2 = _raised(rng, blocked, mult)
        sg = srch.SearchGrid(blocked2, cost=mult2)
        assert borrow_landmarks(sg, base) == ""
        assert landmark_source(sg) is base and srch.landmarks_ready(sg) == 6
        rows = base.landmarks.rows
        checked += _check_bound(blocked2, mult2, sg, rng, weight, 6)
        assert base.landmarks.rows is rows  # no table was set up again
    assert checked >= 12


def test_a_lower_cost_or_a_freed_cell_is_refused_and_the_envelope_serves_both() -> None:
    rng = np.random.default_rng(11)
    blocked, mult = random_costmap(rng)
    base = srch.SearchGrid(blocked, cost=mult)
    srch.landmark_distances(base, 4)
    free = np.argwhere(~blocked & (mult > 1.2))
    lower = mult.copy()
    lower[tuple(free[0])] = 1.0  # one free cell cheaper
    assert "below" in lower_bound_error(base, srch.SearchGrid(blocked, cost=lower))
    assert borrow_landmarks(srch.SearchGrid(blocked, cost=lower), base) != ""
    freed = blocked.copy()
    freed[tuple(np.argwhere(blocked)[0])] = False  # an obstacle gone
    assert "blocked" in lower_bound_error(base, srch.SearchGrid(freed, cost=mult))
    # A map that moved an obstacle: cheaper in one place, costlier in another.
    blocked2, mult2 = _raised(rng, freed, lower)
    sg = srch.SearchGrid(blocked2, cost=mult2)
    assert borrow_landmarks(sg, base) != ""
    env = envelope(base, sg)
    assert lower_bound_error(env, sg) == "" and lower_bound_error(env, base) == ""
    assert borrow_landmarks(sg, env) == "" and landmark_source(sg) is env
    assert srch.landmarks_ready(sg) == 0  # the envelope's own tables, set up on first use
    assert _check_bound(blocked2, mult2, sg, rng, 1.05, 4, pairs=6) >= 3
    assert srch.landmarks_ready(env) == 4
    # a grid with its own tables, another shape or kind never borrows
    assert borrow_landmarks(base, env) != ""
    assert "shape" in lower_bound_error(base, srch.SearchGrid(blocked[:-1], cost=mult[:-1]))
    assert "cost grid" in lower_bound_error(base, srch.SearchGrid(blocked))


def _costmap(values: np.ndarray) -> GridMap:
    return GridMap(width=values.shape[1], height=values.shape[0], resolution=0.1,
                   data=values.astype(np.int8))


def test_planner_shares_landmarks_across_changed_costmaps() -> None:
    """bounded on a costmap republished with a small change: an added obstacle reuses the
    tables (no set-up in the plan); a moved one (a cost went down) sets up the envelope's
    once; the next moves reuse those.  Every plan keeps cost <= 1.05 x the optimum."""
    rng = np.random.default_rng(5)
    h, w = 60, 80
    base = np.zeros((h, w), np.int8)
    base[rng.random((h, w)) < 0.05] = 100
    base[:, 30:34] = 60  # a costly band
    base[5:8, 30:34] = 0
    planner = Planner(PlannerConfig(map_kind="costmap", algorithm="bounded", smoother="none",
                                    cost_weight=5.0), warm_up=None)

    def plan_on(values: np.ndarray) -> dict:
        grid = _costmap(values)
        planner.prepare(grid)
        entry = planner._prepared(grid)
        blocked = np.asarray(entry.inflated.blocked)
        c = entry.sgrid.cost  # coded multipliers: table[codes] are the loops' doubles
        mult = c.table[c.codes] if is_coded(c) else np.asarray(c)
        pick = free_pair(rng, blocked, lambda s: dijkstra(blocked, mult, s))
        assert pick is not None
        s, g, dist = pick
        res = planner.plan(grid, grid.cell_to_world(*s), grid.cell_to_world(*g))
        assert res.ok, res.message
        assert res.metrics["raw_cost"] <= 1.05 * dist[g] * (1 + EPS)
        return dict(setup="landmarks" in res.times_ms, source=landmark_source(entry.sgrid),
                    sgrid=entry.sgrid)

    def with_block(r: int, c: int) -> np.ndarray:
        v = base.copy()
        v[r:r + 3, c:c + 3] = 100
        return v

    first = plan_on(base)
    assert first["setup"] and first["source"] is first["sgrid"]
    added = plan_on(with_block(20, 50))  # costs only up: the same tables
    assert not added["setup"] and added["source"] is first["sgrid"]
    moved = plan_on(with_block(40, 10))  # the block moved: its old place got cheaper...
    assert added["source"] is first["sgrid"]  # ...but it is above the first map: shared
    assert not moved["setup"] and moved["source"] is first["sgrid"]
    cleared = base.copy()
    cleared[np.argwhere(base == 100)[0][0], np.argwhere(base == 100)[0][1]] = 0
    gone = plan_on(cleared)  # an obstacle of the first map gone: the envelope, set up once
    assert gone["setup"] and gone["source"] is not first["sgrid"]
    again = cleared.copy()
    again[45:48, 60:63] = 100
    later = plan_on(again)
    assert not later["setup"] and later["source"] is gone["source"]
    cheaper = again.copy()
    r = int(np.flatnonzero(again[:, 31] == 60)[0])
    cheaper[r, 31] = 0  # one cell of the band cheaper (free before too): below the envelope
    lower = plan_on(cheaper)
    assert lower["setup"] and lower["source"] not in (gone["source"], lower["sgrid"])
    planner = Planner(planner.config, warm_up=None)  # two costmaps of one table (the ranks)
    assert plan_on(base)["setup"]
    one_cheaper = base.copy()
    one_cheaper[int(np.flatnonzero(base[:, 32] == 60)[0]), 32] = 0
    assert plan_on(one_cheaper)["setup"]  # a cost went down: not the first map's tables
    other = np.zeros((h, w), np.int8)  # a different map (most cells changed): its own tables
    other[:, ::2] = 40
    new = plan_on(other)
    assert new["setup"] and new["source"] is new["sgrid"]
