"""SearchGrid construction: the compiled move bytes against the movement rule written out
here, and recycling a grid's buffers (``reuse=``) for a new map of the same shape."""
from __future__ import annotations

import math

import numpy as np
import pytest

from biastar_ms_ros.planning.search import SearchGrid, search
from test_search import cost_dijkstra

# (d_row, d_col) of move k = bit k of the move byte, as documented in planning.grid.MOVES
MOVES = ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1))


def brute_bits(blocked: np.ndarray) -> np.ndarray:
    """The move byte of every padded cell by the rule: both cells inside and free, a
    diagonal also needs both side cells free."""
    h, w = blocked.shape

    def free(r, c):
        return 0 <= r < h and 0 <= c < w and not blocked[r, c]

    out = np.zeros((h + 2, w + 2), dtype=np.uint8)
    for r in range(h):
        for c in range(w):
            if not free(r, c):
                continue
            for k, (dr, dc) in enumerate(MOVES):
                ok = free(r + dr, c + dc) and (not (dr and dc)
                                               or (free(r + dr, c) and free(r, c + dc)))
                out[r + 1, c + 1] |= ok << k
    return out.reshape(-1)


def test_move_bytes_follow_the_rule_on_random_grids() -> None:
    rng = np.random.default_rng(3)
    for _ in range(150):
        h, w = (int(x) for x in rng.integers(1, 14, 2))
        blocked = rng.random((h, w)) < rng.random()
        np.testing.assert_array_equal(SearchGrid(blocked).bits, brute_bits(blocked))
        # a non-contiguous input gives the same bytes
        np.testing.assert_array_equal(SearchGrid(np.asfortranarray(blocked)).bits,
                                      brute_bits(blocked))


def test_bad_multipliers_rejected() -> None:
    blocked = np.zeros((3, 4), bool)
    blocked[1, 1] = True
    for bad in (math.nan, math.inf, 0.5):
        cost = np.full((3, 4), 2.0)
        cost[0, 2] = bad
        with pytest.raises(ValueError, match="finite and >= 1"):
            SearchGrid(blocked, cost=cost)
    for coded in (True, False):
        cost = np.full((3, 4), 2.0)
        cost[1, 1] = math.nan  # on a blocked cell: never read, accepted, stored as 1
        assert SearchGrid(blocked, cost=cost, coded=coded).multiplier_grid()[1, 1] == 1.0


@pytest.mark.parametrize("with_cost", [False, True])
def test_reused_grid_plans_the_new_map(with_cost: bool) -> None:
    rng = np.random.default_rng(5 + with_cost)
    h, w = 30, 40
    old_blocked = rng.random((h, w)) < 0.3
    old_cost = 1.0 + 3.0 * rng.random((h, w)) if with_cost else None
    old = SearchGrid(old_blocked, cost=old_cost)
    search(old, (0, 0), (h - 1, w - 1))  # fills its workspace pool
    for _ in range(5):
        blocked = rng.random((h, w)) < 0.25
        blocked[0, 0] = blocked[-1, -1] = False
        cost = 1.0 + 3.0 * rng.random((h, w)) if with_cost else None
        new = SearchGrid(blocked, cost=cost, reuse=old)
        np.testing.assert_array_equal(new.bits, brute_bits(blocked))
        np.testing.assert_array_equal(new.blocked, blocked)
        assert not new.blocked.flags.writeable
        with pytest.raises(RuntimeError, match="recycled"):
            search(old, (0, 0), (h - 1, w - 1))
        for algorithm in ("astar", "optimized"):
            res = search(new, (0, 0), (h - 1, w - 1), algorithm=algorithm)
            mult = cost if with_cost else np.ones((h, w))
            ref = cost_dijkstra(blocked, mult, (0, 0), (h - 1, w - 1))
            if math.isinf(ref):
                assert res.status == "no_path"
            else:
                assert res.status == "ok"
                if algorithm == "astar":
                    assert res.cost == pytest.approx(ref, rel=1e-9)
        old = new


def test_reuse_of_another_shape_allocates() -> None:
    old = SearchGrid(np.zeros((5, 5), bool))
    new = SearchGrid(np.zeros((6, 5), bool), reuse=old)
    assert new.bits is not old.bits
    assert search(old, (0, 0), (4, 4)).status == "ok"  # not retired


def test_occupancy_mode_recycles_only_grids_no_plan_uses() -> None:
    """In occupancy mode too, a map arriving during a plan leaves the plan on its grid, and
    the recycled search grids of later maps plan those maps."""
    from biastar_ms_ros.planning.grid import GridMap
    from biastar_ms_ros.planning.planner import Planner, PlannerConfig
    from map_fixtures import serpentine

    planner = Planner(PlannerConfig(map_kind="occupancy", robot_radius_m=0.0,
                                    algorithm="astar", critical_method="none",
                                    smoother="none"))
    a = serpentine(160)
    walled = np.array(a.data)
    walled[:, 80] = 100  # a wall across every corridor: no path
    start, goal = a.cell_to_world(1, 1), a.cell_to_world(158, 1)
    seen = []

    def cancel_hook() -> bool:  # polled while the search runs on A
        if not seen:
            seen.append(planner.prepare(GridMap(width=160, height=160, resolution=0.05,
                                                data=walled)))
        return False

    res = planner.plan(a, start, goal, cancel=cancel_hook)
    assert seen and res.status == "ok"
    for data, status in ((walled, "no_path"), (np.array(a.data), "ok"), (walled, "no_path")):
        grid = GridMap(width=160, height=160, resolution=0.05, data=data)
        assert planner.plan(grid, start, goal).status == status


def test_a_shared_mask_is_kept_not_copied_and_never_written() -> None:
    """``share_blocked`` (issue 23 target 3: the planner's search grid keeps a view of the
    inflated mask, 1 B per cell less): a C-contiguous bool mask is kept as a read-only view,
    anything else is copied; recycling a grid that shares its mask allocates a new one
    instead of writing it."""
    rng = np.random.default_rng(11)
    mask = rng.random((20, 30)) < 0.3
    mask[0, 0] = mask[-1, -1] = False
    assert not np.shares_memory(SearchGrid(mask).blocked, mask)  # the default copies
    strided = np.zeros((20, 60), dtype=bool)[:, ::2]
    assert not np.shares_memory(SearchGrid(strided, share_blocked=True).blocked, strided)
    shared = SearchGrid(mask, share_blocked=True)
    assert np.shares_memory(shared.blocked, mask) and not shared.blocked.flags.writeable
    assert mask.flags.writeable  # the caller's array keeps its flags (and numba types)
    assert np.array_equal(shared.bits, SearchGrid(mask).bits)
    before = mask.copy()
    again = SearchGrid(np.zeros_like(before), reuse=shared)
    assert np.array_equal(mask, before)
    assert not np.shares_memory(again.blocked, mask)
    assert search(again, (0, 0), (19, 29)).ok


def test_the_planners_search_grid_shares_the_inflated_mask() -> None:
    from biastar_ms_ros.planning.grid import GridMap
    from biastar_ms_ros.planning.planner import Planner, PlannerConfig

    data = np.zeros((30, 40), dtype=np.int8)
    data[10:20, 15:18] = 100
    grid = GridMap(width=40, height=30, resolution=0.05, data=data)
    for kind in ("occupancy", "costmap"):
        planner = Planner(PlannerConfig(map_kind=kind, robot_radius_m=0.1, smoother="none"),
                          warm_up=None)
        inflated = planner.prepare(grid)
        sg = planner._prepared(grid).sgrid
        assert np.shares_memory(sg.blocked, inflated.blocked)
        res = planner.plan(grid, grid.cell_to_world(1, 1), grid.cell_to_world(28, 38))
        assert res.ok, res.message
