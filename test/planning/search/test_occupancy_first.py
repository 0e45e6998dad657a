"""plain_call.occupancy_first (search(algorithm='astar')'s first compiled call on an
occupancy grid) against plain_call.plain_first with the grid's own tables: the same code,
path, diagonal count, closed list, reset and workspace state, then the same continuation by
plain_chunk, on seeded random grids and hostile inputs (a 1 x 1 grid with start == target,
every other cell blocked, ends in different components, stops after 1 expansion, a large
open map)."""
from __future__ import annotations

import numpy as np
import pytest

from biastar_ms_ros.planning.search import SearchGrid
from biastar_ms_ros.planning.search.astar import plain_chunk
from biastar_ms_ros.planning.search.chunks import CONTINUE, EXHAUSTED, FOUND, GROW
from biastar_ms_ros.planning.search.keys import DIST_EUCLIDEAN, DIST_OCTILE, KIND_EXACT
from biastar_ms_ros.planning.search.plain_call import occupancy_first, plain_args, plain_first
from biastar_ms_ros.planning.search.search_grid import Workspace

_NO_LM = np.zeros((0, 1), dtype=np.float64)


def _run(sg: SearchGrid, s: int, t: int, w: float, dist: int, stop_at: int,
         reset_limit: int, fast: bool):
    """The first call (``fast``: occupancy_first, else plain_first), then plain_chunk to
    the end in chunks of ``stop_at`` expansions; returns the first call's values, the
    workspace state after it and the final (code, closed list, g)."""
    ws = Workspace(sg.size)
    ws.pos = np.zeros(sg.size, dtype=np.int32)
    wp = sg.padded_width
    args = plain_args(sg, _NO_LM)
    if fast:
        first = occupancy_first(sg.bits, sg.offsets, ws.g, ws.hx, ws.pos, ws.closed,
                                ws.state, s, t, wp, w, dist, stop_at, reset_limit)
    else:
        first = plain_first(*args, t, t // wp, t % wp, wp, KIND_EXACT, w, 1.0, dist, ws.g,
                            ws.hx, ws.pos, ws.closed, ws.state, s, stop_at, reset_limit)
    after = (ws.state.copy(), ws.g.copy(), ws.pos.copy(), ws.closed[:ws.state[1]].copy())
    code = first[0]
    ws.flat = True
    while code in (CONTINUE, GROW):
        if code == GROW:
            ws.size = int(ws.state[0])
            ws.nc = int(ws.state[1])
            ws.grow()
        code = plain_chunk(*args, t, t // wp, t % wp, wp, KIND_EXACT, w, 1.0, dist, ws.g,
                           ws.hx, ws.pos, ws.closed, ws.state, int(ws.state[2]) + stop_at)
    return first, after, (code, ws.closed[:ws.state[1]].copy(), ws.g.copy())


def _assert_same(sg, s, t, w, dist, stop_at, reset_limit=1 << 62):
    a = _run(sg, s, t, w, dist, stop_at, reset_limit, False)
    b = _run(sg, s, t, w, dist, stop_at, reset_limit, True)
    (code_a, path_a, diag_a, closed_a, reset_a), (code_b, path_b, diag_b, closed_b, reset_b) = \
        a[0], b[0]
    assert code_a == code_b and diag_a == diag_b and reset_a == reset_b
    assert np.array_equal(path_a, path_b) and np.array_equal(closed_a, closed_b)
    for x, y in zip(a[1] + a[2][1:], b[1] + b[2][1:]):
        assert np.array_equal(x, y)
    assert a[2][0] == b[2][0]
    return a[2][0] if code_a in (CONTINUE, GROW) else code_a


@pytest.mark.parametrize("seed", range(20))
def test_occupancy_first_is_plain_first(seed: int) -> None:
    rng = np.random.default_rng(900 + seed)
    n = int(rng.integers(1, 60))
    shape = (n, max(1, n + int(rng.integers(-3, 9))))
    blocked = rng.random(shape) < rng.choice([0.0, 0.1, 0.3, 0.45])
    blocked[0, 0] = False
    sg = SearchGrid.from_blocked(blocked)
    free = np.argwhere(~blocked)
    codes = set()
    for _ in range(4):
        a, b = free[rng.integers(len(free), size=2)]
        for w in (1.0, 1.5):
            for dist in (DIST_EUCLIDEAN, DIST_OCTILE):
                codes.add(_assert_same(sg, sg.index(*a), sg.index(*b), w, dist,
                                       int(rng.choice([1, 7, 1024])),
                                       int(rng.choice([-1, 5, 1 << 62]))))
    assert codes <= {FOUND, EXHAUSTED}


def test_hostile_inputs() -> None:
    one = SearchGrid.from_blocked(np.zeros((1, 1), dtype=bool))  # start == target
    assert _assert_same(one, one.index(0, 0), one.index(0, 0), 1.0, 0, 1024) == FOUND
    blocked = np.ones((6, 7), dtype=bool)  # two free cells, apart
    blocked[0, 0] = blocked[5, 6] = False
    sg = SearchGrid.from_blocked(blocked)
    assert _assert_same(sg, sg.index(0, 0), sg.index(5, 6), 1.0, 0, 1024) == EXHAUSTED
    walled = np.zeros((40, 40), dtype=bool)
    walled[:, 20] = True  # two components
    sg = SearchGrid.from_blocked(walled)
    for stop_at in (1, 1024):
        assert _assert_same(sg, sg.index(0, 0), sg.index(39, 39), 1.0, 1, stop_at) \
            == EXHAUSTED


def test_a_large_open_map() -> None:
    """2000 x 2000, 10 % blocked, corner to corner: many chunks and heap growth."""
    rng = np.random.default_rng(5)
    blocked = rng.random((2000, 2000)) < 0.1
    blocked[0, 0] = blocked[-1, -1] = False
    sg = SearchGrid.from_blocked(blocked)
    assert _assert_same(sg, sg.index(0, 0), sg.index(1999, 1999), 1.0, DIST_OCTILE, 1024) \
        == FOUND
