"""search(algorithm='astar')'s compiled call sequence (search/plain_call.py: start, first
chunk, walk-back, cells and reset in one call; longer searches chunk by chunk) against the
general driver it replaced (astar.run_astar with the Python walk-back, cells_of and
Workspace.reset): the same status, path, length, cost, expansions and closed cells, on
seeded random grids with and without a cost grid, short and long searches; a budget spent
between chunks; the pool policy; and the public API's input errors on the fast checks."""
from __future__ import annotations

import math

import numpy as np
import pytest

from biastar_ms_ros.planning.budget import Budget
from biastar_ms_ros.planning.grid import SQRT2
from biastar_ms_ros.planning.search import SearchGrid, search
from biastar_ms_ros.planning.search import api, search_grid
from biastar_ms_ros.planning.search.astar import run_astar
from biastar_ms_ros.planning.search.chunks import FIRST_CHUNK, FOUND
from biastar_ms_ros.planning.search.keys import DIST_EUCLIDEAN, DIST_OCTILE, KeyRule
from biastar_ms_ros.planning.search.search_grid import Workspace

_NO_LM = np.zeros((0, 1), dtype=np.float64)


def _reference(sg: SearchGrid, start, goal, heuristic: str, weight: float, dist: int):
    """The general driver: run_astar in a fresh workspace, walk back in Python, cells_of."""
    ws = Workspace(sg.size)
    s, t = sg.index(*start), sg.index(*goal)
    kind, w, scale = KeyRule.make(heuristic, weight).codes(quantised=False)
    code = run_astar(sg, ws, s, t, kind, w, scale, _NO_LM, Budget(), dist)
    closed = ws.closed_indices().copy()
    if code != FOUND:
        return "no_path", np.zeros((0, 2), dtype=np.int64), math.inf, math.inf, closed
    fwd, diag = api._walk(sg, ws, t, s)
    nodes = fwd[::-1]
    length = (len(nodes) - 1 - diag) + diag * SQRT2
    cost = length if not sg.has_cost else api._path_cost(sg, nodes)
    return "ok", sg.cells_of(nodes), length, cost, closed


def _grid(seed: int, shape=(70, 90), density=0.3, cost=False) -> SearchGrid:
    rng = np.random.default_rng(seed)
    blocked = rng.random(shape) < density
    blocked[0, 0] = blocked[-1, -1] = False
    mult = 1.0 + rng.integers(0, 4, shape) * 0.75 if cost else None
    return SearchGrid.from_blocked(blocked, cost=mult)


@pytest.mark.parametrize("cost", [False, True])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_search_equals_the_general_driver(seed: int, cost: bool) -> None:
    """Random pairs (some unreachable, some beyond FIRST_CHUNK expansions), both base
    distances, plain and weighted keys; the same workspace pool reused throughout."""
    sg = _grid(seed, density=0.3 if seed != 2 else 0.05, cost=cost)
    rng = np.random.default_rng(100 + seed)
    free = np.argwhere(~sg.blocked)
    long_seen = 0
    for i in range(40):
        a, b = free[rng.integers(len(free), size=2)]
        start, goal = (int(a[0]), int(a[1])), (int(b[0]), int(b[1]))
        if i < 4:  # corner to corner: long
            start, goal = (0, 0), (sg.height - 1, sg.width - 1)
        heuristic, weight = ("weighted", 1.5) if i % 3 == 2 else ("euclidean", 1.0)
        for dist, name in ((DIST_EUCLIDEAN, "euclidean"), (DIST_OCTILE, "octile")):
            res = search(sg, start, goal, algorithm="astar", heuristic=heuristic,
                         weight=weight, distance=name)
            status, path, length, cost_ref, closed = _reference(sg, start, goal, heuristic,
                                                                weight, dist)
            if start == goal:
                assert res.status == "ok" and len(res.path) == 1
                continue
            assert res.status == status, res.message
            np.testing.assert_array_equal(res.path, path)
            assert res.length_cells == length and res.cost == cost_ref  # bit for bit
            assert res.expanded == res.expanded_forward == len(closed)
            assert res.expanded_backward == 0
            mask = np.zeros(sg.size, dtype=bool)
            mask[closed] = True
            np.testing.assert_array_equal(
                res.expanded_mask, mask.reshape(sg.height + 2, -1)[1:-1, 1:-1])
            long_seen += len(closed) > FIRST_CHUNK
    assert long_seen > 0  # the chunk-by-chunk continuation ran
    for ws in sg._pool:  # back at rest
        assert not ws.g.any() and not ws.pos.any() and not ws.flat
        assert ws.size == ws.nc == ws.n == 0


def _walled() -> SearchGrid:
    """120 x 120 with a wall down column 60 open only at the bottom row: (0, 0) -> (0, 119)
    expands far more than FIRST_CHUNK nodes."""
    blocked = np.zeros((120, 120), dtype=bool)
    blocked[:119, 60] = True
    return SearchGrid.from_blocked(blocked)


def test_a_budget_spent_between_chunks_stops_with_the_expansions_so_far() -> None:
    """A cancel flag set after the first poll: 'cancelled' after FIRST_CHUNK expansions,
    no path, the closed cells so far in the mask, the workspace back at rest; then the same
    query unbudgeted finds the path."""
    sg = _walled()
    full = search(sg, (0, 0), (0, 119), algorithm="astar")
    assert full.status == "ok" and full.expanded > FIRST_CHUNK
    polls = []

    def cancel() -> bool:
        polls.append(1)
        return len(polls) > 1  # the first poll (before the first expansion) passes

    res = search(sg, (0, 0), (0, 119), algorithm="astar", cancel=cancel)
    assert res.status == "cancelled" and res.interrupted is not None
    assert res.interrupted.stage == "search" and len(polls) == 2
    assert res.expanded == FIRST_CHUNK and int(res.expanded_mask.sum()) == FIRST_CHUNK
    assert res.expanded_mask[full.expanded_mask].sum() == FIRST_CHUNK  # its first closed
    assert len(res.path) == 0 and res.length_cells == math.inf
    for ws in sg._pool:
        assert not ws.g.any() and not ws.pos.any() and not ws.flat
    again = search(sg, (0, 0), (0, 119), algorithm="astar")
    np.testing.assert_array_equal(again.path, full.path)
    assert again.expanded == full.expanded


def test_a_spent_budget_before_the_first_expansion() -> None:
    sg = SearchGrid.from_blocked(np.zeros((10, 10), dtype=bool))
    res = search(sg, (0, 0), (9, 9), algorithm="astar", time_limit_s=0.0)
    assert res.status == "timeout" and res.expanded == 0 and not res.expanded_mask.any()
    assert "after 0 expansions" in res.message
    assert search(sg, (0, 0), (9, 9), algorithm="astar").status == "ok"


def test_the_pool_policy_of_release(monkeypatch) -> None:
    """A full pool drops the workspace (nothing reset, nothing appended); on a 'big' grid a
    search touching more than the limit drops it too, a small one is pooled at rest."""
    sg = SearchGrid.from_blocked(np.zeros((60, 60), dtype=bool))
    search(sg, (0, 0), (59, 59), algorithm="astar")
    assert len(sg._pool) == 1
    sg._pool.extend([Workspace(sg.size) for _ in range(search_grid._POOL_MAX - 1)])
    kept = list(sg._pool)
    with monkeypatch.context() as m:  # another search holds a new workspace: the pool is full
        m.setattr(SearchGrid, "_acquire", lambda self: Workspace(self.size))
        assert search(sg, (0, 0), (59, 59), algorithm="astar").status == "ok"
    assert len(sg._pool) == search_grid._POOL_MAX  # ... so it was dropped
    assert all(ws is k for ws, k in zip(sg._pool, kept))
    monkeypatch.setattr(api, "_BIG_GRID", 1)
    monkeypatch.setattr(api, "_POOL_TOUCHED_MAX", 50)
    sg2 = SearchGrid.from_blocked(np.zeros((60, 60), dtype=bool))
    search(sg2, (0, 0), (59, 59), algorithm="astar")  # touches well over 50 cells
    assert sg2._pool == []
    search(sg2, (0, 0), (0, 3), algorithm="astar")  # a few cells
    assert len(sg2._pool) == 1 and not sg2._pool[0].g.any()


@pytest.mark.parametrize("start, message", [
    ((True, 0), "must be a (row, col) pair of ints"),
    ((0.5, 0), "must be a (row, col) pair of ints"),
    ((0, 0, 0), "must be a (row, col) pair of ints"),
    ((-1, 0), "outside"),
    ((0, 10), "outside"),
])
def test_invalid_cells_still_get_their_error(start, message) -> None:
    sg = SearchGrid.from_blocked(np.zeros((10, 10), dtype=bool))
    res = search(sg, start, (9, 9), algorithm="astar")
    assert res.status == "invalid_input" and message in res.message


@pytest.mark.parametrize("kw", [dict(weight=float("nan")), dict(weight=0.5),
                                dict(weight=True), dict(weight="2"), dict(landmarks=True),
                                dict(landmarks=-1), dict(landmarks=1.0),
                                dict(time_limit_s="x"), dict(cancel=3)])
def test_invalid_parameters_still_get_their_error(kw) -> None:
    sg = SearchGrid.from_blocked(np.zeros((10, 10), dtype=bool))
    res = search(sg, (0, 0), (9, 9), algorithm="astar", heuristic="weighted", **kw)
    assert res.status == "invalid_input", kw


def test_numpy_and_int_inputs_take_the_same_path() -> None:
    """np.int64 cells, an int weight and a numpy landmark count are still accepted."""
    sg = SearchGrid.from_blocked(np.zeros((10, 10), dtype=bool))
    a = search(sg, (np.int64(0), np.int64(0)), (9, 9), algorithm="astar")
    b = search(sg, [0, 0], (9, 9), algorithm="astar", heuristic="weighted", weight=1,
               landmarks=np.int64(0))
    c = search(sg, (0, 0), (9, 9), algorithm="astar")
    for r in (a, b):
        assert r.status == "ok"
        np.testing.assert_array_equal(r.path, c.path)
