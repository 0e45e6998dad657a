"""search(algorithm='astar') with the default settings takes the short path of
api._plain_defaults (no option checks, Python-int cells only): it must give what the full
path gives (the same settings spelled out, ``heuristic='euclidean'``) -- status, path,
length, cost, expansions, closed cells and message -- on random grids with and without a
cost grid, short and long searches, unreachable goals, and hand every unusual input
(1 x 1 grids, blocked or outside cells, start == goal, numpy or bool cells, lists) to the
full checks, which report it as before."""
from __future__ import annotations

import numpy as np
import pytest

from biastar_ms_ros.planning.search import SearchGrid, search
from biastar_ms_ros.planning.search import api
from biastar_ms_ros.planning.search.chunks import FIRST_CHUNK


@pytest.fixture
def taken(monkeypatch) -> list:
    """The results the short path returned (None: it handed the query on)."""
    seen: list = []
    orig = api._plain_defaults

    def spy(*args):
        res = orig(*args)
        seen.append(res)
        return res

    monkeypatch.setattr(api, "_plain_defaults", spy)
    return seen


def _same(a, b) -> None:
    assert a.status == b.status, (a.message, b.message)
    np.testing.assert_array_equal(a.path, b.path)
    assert a.length_cells == b.length_cells and a.cost == b.cost  # bit for bit
    assert (a.expanded, a.expanded_forward, a.expanded_backward) \
        == (b.expanded, b.expanded_forward, b.expanded_backward)
    assert a.meeting_cell == b.meeting_cell and a.message == b.message
    np.testing.assert_array_equal(a.expanded_mask, b.expanded_mask)


@pytest.mark.parametrize("cost", [False, True])
@pytest.mark.parametrize("seed", range(6))
def test_the_short_path_is_the_full_path(seed: int, cost: bool, taken: list) -> None:
    rng = np.random.default_rng(900 + seed)
    shape = (int(rng.integers(1, 80)), int(rng.integers(1, 80)))
    blocked = rng.random(shape) < rng.choice([0.0, 0.2, 0.4])
    mult = 1.0 + rng.integers(0, 4, shape) * 0.5 if cost else None
    sg = SearchGrid.from_blocked(blocked, cost=mult)
    cells = [(int(r), int(c)) for r, c in np.argwhere(~blocked)] or [(0, 0)]
    for i in range(30):
        a = cells[int(rng.integers(len(cells)))]
        b = cells[int(rng.integers(len(cells)))] if i % 5 else (shape[0] - 1, shape[1] - 1)
        for distance in ("euclidean", "octile"):
            del taken[:]
            fast = search(sg, a, b, algorithm="astar", distance=distance)
            full = search(sg, a, b, algorithm="astar", heuristic="euclidean",
                          distance=distance)
            _same(fast, full)
            usable = a != b and not blocked[a] and not blocked[b]
            assert len(taken) == 1 and (taken[0] is not None) == usable


@pytest.mark.parametrize("cost", [False, True])
def test_a_long_search_on_the_short_path(cost: bool, taken: list) -> None:
    """A wall open at one end: far more than FIRST_CHUNK expansions, so the short path's
    search goes on chunk by chunk as the full one does."""
    blocked = np.zeros((120, 120), dtype=bool)
    blocked[:119, 60] = True
    mult = np.full(blocked.shape, 1.5) if cost else None
    sg = SearchGrid.from_blocked(blocked, cost=mult)
    for distance in ("euclidean", "octile"):
        fast = search(sg, (0, 0), (0, 119), algorithm="astar", distance=distance)
        full = search(sg, (0, 0), (0, 119), algorithm="astar", heuristic="euclidean",
                      distance=distance)
        assert fast.status == "ok" and fast.expanded > FIRST_CHUNK
        _same(fast, full)
    assert len(taken) == 2 and None not in taken


@pytest.mark.parametrize("start, goal", [
    ((0, 0), (0, 0)),  # start == goal
    ((0, 0), (2, 2)),  # the goal blocked
    ((2, 2), (0, 0)),  # the start blocked
    ((-1, 0), (0, 0)), ((0, 0), (0, 5)), ((5, 0), (0, 0)),  # outside
    ((True, 0), (0, 1)), ((0, 0), (np.int64(0), 1)), ([0, 0], (0, 1)),  # other types
    ((0.0, 0), (0, 1)), ((0, 0, 0), (0, 1)), ("ab", (0, 1)),
])
def test_unusual_cells_take_the_full_checks(start, goal, taken: list) -> None:
    blocked = np.zeros((5, 5), dtype=bool)
    blocked[2, 2] = True
    sg = SearchGrid.from_blocked(blocked)
    res = search(sg, start, goal, algorithm="astar")
    assert taken == [None]  # handed on
    ref = search(sg, start, goal, algorithm="astar", heuristic="euclidean")
    assert res.status == ref.status and res.message == ref.message
    np.testing.assert_array_equal(res.path, ref.path)


def test_tiny_and_closed_grids(taken: list) -> None:
    """A 1 x 1 grid (only start == goal), a free 1 x 2 grid, a grid whose only free cells
    are walled apart, and one whose every cell is blocked."""
    one = SearchGrid.from_blocked(np.zeros((1, 1), dtype=bool))
    assert search(one, (0, 0), (0, 0), algorithm="astar").status == "ok"
    two = SearchGrid.from_blocked(np.zeros((1, 2), dtype=bool))
    res = search(two, (0, 0), (0, 1), algorithm="astar")
    assert res.status == "ok" and res.length_cells == 1.0 and res.expanded == 2
    walled = np.zeros((3, 3), dtype=bool)
    walled[:, 1] = True
    res = search(SearchGrid.from_blocked(walled), (0, 0), (2, 2), algorithm="astar")
    assert res.status == "no_path" and res.expanded == 3 and len(res.path) == 0
    closed = SearchGrid.from_blocked(np.ones((4, 4), dtype=bool))
    res = search(closed, (0, 0), (3, 3), algorithm="astar")
    assert res.status == "invalid_input" and "blocked" in res.message
    assert [r is not None for r in taken] == [False, True, True, False]


def test_other_settings_never_take_the_short_path(taken: list) -> None:
    """Every non-default setting goes through the full checks (the short path assumes
    them): a budget, a time limit, a cancel flag, labels, landmarks, another weight,
    heuristic, target, stop rule or distance, another algorithm."""
    sg = SearchGrid.from_blocked(np.zeros((8, 8), dtype=bool))
    for kw in (dict(time_limit_s=1.0), dict(cancel=lambda: False),
               dict(labels=np.ones((8, 8), dtype=np.int32)), dict(landmarks=1),
               dict(heuristic="weighted", weight=1.5), dict(weight=2.0),
               dict(heuristic="exp"), dict(target="end"), dict(stop_rule="exact"),
               dict(distance="coarse")):
        res = search(sg, (0, 0), (7, 7), algorithm="astar", **kw)
        assert res.status in ("ok", "invalid_input"), (kw, res.message)
    for algorithm in ("optimized", "bidirectional", "jps"):
        assert search(sg, (0, 0), (7, 7), algorithm=algorithm).status == "ok"
    assert taken == []
