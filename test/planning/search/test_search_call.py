"""search(algorithm='astar')'s inlined hot path (api._plain_defaults with a pooled
workspace on an occupancy grid: the first compiled call, the result built without
SearchResult.__init__, its message formatted when read) must give every field of
SearchResult that the full path gives (the same settings spelled out,
``heuristic='euclidean'``), read the usual ways (attributes, repr, dataclasses.asdict /
replace), on random and hostile queries: start == goal, unreachable goals, a long search
going on chunk by chunk, a budget stop, 1 x 1 and 1 x 2 grids."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from biastar_ms_ros.planning.search import SearchGrid, SearchResult, search
from biastar_ms_ros.planning.search import api
from biastar_ms_ros.planning.search.chunks import FIRST_CHUNK

#: every field but the wall time
FIELDS = [f.name for f in dataclasses.fields(SearchResult) if f.name != "elapsed_s"]


@pytest.fixture
def inlined(monkeypatch) -> list:
    """Counts of the fast calls that did not fall back to api._run_plain: [fast, fallbacks]."""
    count = [0, 0]
    orig_defaults, orig_run = api._plain_defaults, api._run_plain

    def defaults(*args):
        count[0] += 1
        return orig_defaults(*args)

    def run(*args, **kw):
        count[1] += 1
        return orig_run(*args, **kw)

    monkeypatch.setattr(api, "_plain_defaults", defaults)
    monkeypatch.setattr(api, "_run_plain", run)
    return count


def _same_fields(fast: SearchResult, full: SearchResult) -> None:
    for name in FIELDS:
        a, b = getattr(fast, name), getattr(full, name)
        if name == "_mask":
            a, b = fast.expanded_mask, full.expanded_mask
        if isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and a.shape == b.shape, name
            np.testing.assert_array_equal(a, b, err_msg=name)
        else:
            assert type(a) is type(b) and a == b, (name, a, b)
    assert type(fast.message) is str and fast.message == full.message
    norm = dict(elapsed_s=0.0)
    assert repr(dataclasses.replace(fast, **norm)) == repr(dataclasses.replace(full, **norm))
    da, db = dataclasses.asdict(fast), dataclasses.asdict(full)
    assert da.keys() == db.keys() and da["message"] == db["message"]
    assert fast.ok == full.ok and fast.elapsed_s > 0.0


@pytest.mark.parametrize("seed", range(8))
def test_the_inlined_result_is_the_full_result(seed: int, inlined: list) -> None:
    rng = np.random.default_rng(4200 + seed)
    shape = (int(rng.integers(1, 60)), int(rng.integers(1, 60)))
    blocked = rng.random(shape) < rng.choice([0.0, 0.25, 0.45])
    sg = SearchGrid.from_blocked(blocked)
    cells = [(int(r), int(c)) for r, c in np.argwhere(~blocked)] or [(0, 0)]
    for i in range(40):
        a = cells[int(rng.integers(len(cells)))]
        b = cells[int(rng.integers(len(cells)))] if i % 4 else a  # start == goal too
        for distance in ("euclidean", "octile"):
            fast = search(sg, a, b, algorithm="astar", distance=distance)
            full = search(sg, a, b, algorithm="astar", heuristic="euclidean",
                          distance=distance)
            _same_fields(fast, full)
    if len(cells) > 1:  # the pool held a workspace: most calls were inlined
        assert inlined[0] > 0 and inlined[1] < 2 * 40 * 2


def test_unreachable_long_and_tiny(inlined: list) -> None:
    """An unreachable goal (EXHAUSTED in the first chunk), a long search (chunk by chunk,
    the tail with the grid's own arguments made there), a 1 x 2 and a 1 x 1 grid."""
    walled = np.zeros((3, 3), dtype=bool)
    walled[:, 1] = True
    sg = SearchGrid.from_blocked(walled)
    search(sg, (0, 0), (2, 0), algorithm="astar")  # a pooled workspace from here on
    for _ in range(2):
        fast = search(sg, (0, 0), (2, 2), algorithm="astar")
        _same_fields(fast, search(sg, (0, 0), (2, 2), algorithm="astar",
                                  heuristic="euclidean"))
        assert fast.status == "no_path" and fast.message == "search space exhausted"
    long = np.zeros((120, 120), dtype=bool)
    long[:119, 60] = True
    sg = SearchGrid.from_blocked(long)
    search(sg, (0, 0), (0, 1), algorithm="astar")
    sg.plain_args = None  # made by the first call (an empty pool): the tail makes them again
    for distance in ("euclidean", "octile"):
        fast = search(sg, (0, 0), (0, 119), algorithm="astar", distance=distance)
        assert fast.expanded > FIRST_CHUNK
        _same_fields(fast, search(sg, (0, 0), (0, 119), algorithm="astar",
                                  heuristic="euclidean", distance=distance))
    for shape, goal in (((1, 2), (0, 1)), ((1, 1), (0, 0))):
        sg = SearchGrid.from_blocked(np.zeros(shape, dtype=bool))
        for _ in range(3):
            _same_fields(search(sg, (0, 0), goal, algorithm="astar"),
                         search(sg, (0, 0), goal, algorithm="astar", heuristic="euclidean"))
    before = inlined[1]
    sg = SearchGrid.from_blocked(np.zeros((4, 4), dtype=bool))
    for _ in range(4):
        search(sg, (0, 0), (3, 3), algorithm="astar")
    assert inlined[1] == before + 1  # only the first call (an empty pool) fell back
    assert len(sg._pool) == 1  # the workspace went back every time


def test_a_budget_stop_keeps_its_message() -> None:
    """A spent budget takes the full path: its status and text, the workspace back in the
    pool; the next call is inlined and as before."""
    sg = SearchGrid.from_blocked(np.zeros((30, 30), dtype=bool))
    ref = search(sg, (0, 0), (29, 29), algorithm="astar")
    stop = search(sg, (0, 0), (29, 29), algorithm="astar", cancel=lambda: True)
    assert stop.status == "cancelled" and type(stop.message) is str and stop.message
    assert stop.interrupted is not None and str(stop.interrupted) == stop.message
    _same_fields(search(sg, (0, 0), (29, 29), algorithm="astar"), ref)


def test_the_message_field() -> None:
    """SearchResult.message is a str field as before: default "", set by the constructor
    or by assignment; a found path's lazy (cells, length) reads as its text."""
    assert SearchResult(status="ok").message == ""
    assert SearchResult(status="ok", message="x").message == "x"
    res = SearchResult(status="ok")
    res.message = "y"
    assert res.message == "y" and "message='y'" in repr(res)
    res.message = (3, 2.0)
    assert res.message == "path of 3 cells, length 2.0000 cells"
    assert res.message is res.message  # formatted once
    assert dataclasses.replace(res).message == res.message
