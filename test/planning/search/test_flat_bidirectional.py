"""The bidirectional loop on flat pair heaps (bidirectional.flat_bidir_chunk, what search()
runs) against the general loop on lazy heaps (bidirectional.bidir_chunk, what
run_bidirectional runs): the same return code, meeting node, closed lists in order, g
arrays, expansion counts, heap targets and mu, chunk by chunk, on seeded random grids with
and without a cost grid and a landmark table, every key code, both heuristic targets and
both stop rules, and on hostile inputs (a 1 x 2 grid, ends in different components, a
corridor that fills the heaps, chunks of one expansion, a large open map)."""
from __future__ import annotations

import numpy as np
import pytest

from biastar_ms_ros.planning.search import SearchGrid, search
from biastar_ms_ros.planning.search.astar import LOWEST_BIT
from biastar_ms_ros.planning.search.bidirectional import bidir_chunk, flat_bidir_chunk
from biastar_ms_ros.planning.search.chunks import CONTINUE, EXHAUSTED, FOUND, GROW
from biastar_ms_ros.planning.search.keys import KIND_EXP, KIND_LINEAR
from biastar_ms_ros.planning.search.search_grid import Workspace

_NO_LM = np.zeros((0, 1), dtype=np.float64)
_DUMMY_POS = np.zeros(1, dtype=np.int32)


def _run(sg: SearchGrid, s: int, t: int, kind: int, w: float, scale: float, current: bool,
         exact: bool, dist: int, chunk: int, lm: np.ndarray, flat: bool, cap: int = 1024):
    """One loop to the end in chunks of ``chunk`` total expansions (growing the workspaces
    on GROW as search() does; ``cap``: the initial heap capacity); returns the per-chunk
    states and the final (code, meeting node, closed lists, g arrays)."""
    sr, sc = divmod(s, sg.padded_width)
    tr, tc = divmod(t, sg.padded_width)
    f, b = Workspace(sg.size), Workspace(sg.size)
    for ws in (f, b):
        ws.hx = np.empty(2 * cap)
        ws.hk, ws.hp, ws.hg = np.empty(cap), np.empty(cap, np.int64), np.empty(cap)
    f.start(s, flat=flat)
    b.start(t, flat=flat)
    ist = np.array([1, 1, 0, 0, 0, 0, 0, -1, tr, tc, sr, sc, 0], dtype=np.int64)
    fst = np.array([np.inf, np.inf])
    code = CONTINUE
    states = []
    lm_rows = lm if lm.shape[0] else _NO_LM
    while code in (CONTINUE, GROW):
        stop_at = int(ist[12]) + chunk
        while True:
            if flat:
                code = flat_bidir_chunk(sg.bits, sg.offsets, sg.d_rows, sg.d_cols, sg.steps,
                                        sg.keep_table, LOWEST_BIT, sg.mult, sg.has_cost,
                                        lm_rows, sg.padded_width, kind, w, scale, dist,
                                        current, exact, f.g, f.hx, f.pos, f.closed,
                                        b.g, b.hx, b.pos, b.closed, ist, fst, stop_at)
            else:
                code = bidir_chunk(sg.bits, sg.offsets, sg.d_rows, sg.d_cols, sg.steps,
                                   sg.keep_table, sg.mult, sg.has_cost, lm_rows,
                                   sg.padded_width, kind, w, scale, dist, current, exact,
                                   False, f.g, f.hk, f.hp, f.hg, _DUMMY_POS, f.closed,
                                   b.g, b.hk, b.hp, b.hg, _DUMMY_POS, b.closed,
                                   ist, fst, stop_at)
            f.size, b.size, f.nc, b.nc = (int(x) for x in ist[:4])
            if code != GROW:
                break
            f.grow()
            b.grow()
        # every field but the heap sizes (the lazy heap also holds stale entries)
        states.append((code, tuple(ist[2:].tolist()), tuple(fst.tolist())))
    out = (code, int(ist[7]), f.closed[:f.nc].copy(), b.closed[:b.nc].copy(), f.g.copy(),
           b.g.copy())
    for ws in (f, b):
        ws.reset()
        assert not ws.g.any() and (ws.pos is None or not ws.pos.any())
    return states, out


def _assert_same(sg, s, t, kind, w, scale, current, exact, dist, chunk, lm, cap=1024):
    lazy = _run(sg, s, t, kind, w, scale, current, exact, dist, chunk, lm, False, cap)
    flat = _run(sg, s, t, kind, w, scale, current, exact, dist, chunk, lm, True, cap)
    assert flat[0] == lazy[0]  # per chunk: code, counts, meeting node, targets, mu
    assert flat[1][:2] == lazy[1][:2]
    for x, y in zip(flat[1][2:], lazy[1][2:]):
        assert np.array_equal(x, y)
    return flat[1][0]


_KEYS = ((KIND_EXP, 1.0, 1.0), (KIND_EXP, 1.0, 0.05), (KIND_LINEAR, 1.0, 1.0),
         (KIND_LINEAR, 1.5, 1.0))


@pytest.mark.parametrize("seed", range(24))
def test_flat_loop_is_the_lazy_one_on_random_grids(seed: int) -> None:
    rng = np.random.default_rng(700 + seed)
    n = int(rng.integers(2, 40))
    shape = (n, n + int(rng.integers(0, 9)))
    blocked = rng.random(shape) < rng.choice([0.0, 0.1, 0.3, 0.45])
    blocked[0, 0] = blocked[-1, -1] = False  # at least two free cells
    cost = rng.uniform(1.0, 3.0, shape) if seed % 3 == 1 else None
    sg = SearchGrid.from_blocked(blocked, cost=cost)
    lm = rng.uniform(0.0, 2.0 * n, (int(rng.integers(1, 3)), sg.size)) if seed % 4 == 2 \
        else _NO_LM
    free = np.argwhere(~blocked)
    codes = set()
    for _ in range(3):
        a, b = free[rng.integers(len(free), size=2)]
        s, t = sg.index(*a), sg.index(*b)
        if s == t:
            s, t = sg.index(0, 0), sg.index(shape[0] - 1, shape[1] - 1)
        for kind, w, scale in _KEYS:
            for current in (True, False):
                for exact in (False, True):
                    codes.add(_assert_same(sg, s, t, kind, w, scale, current, exact,
                                           int(rng.integers(0, 2)), int(rng.integers(1, 40)),
                                           lm, cap=int(rng.choice([16, 1024]))))
    assert codes <= {FOUND, EXHAUSTED}


def test_hostile_inputs() -> None:
    # a 1 x 2 grid: the ends are neighbours
    sg = SearchGrid.from_blocked(np.zeros((1, 2), dtype=bool))
    for kind, w, scale in _KEYS:
        for exact in (False, True):
            assert _assert_same(sg, sg.index(0, 0), sg.index(0, 1), kind, w, scale, True,
                                exact, 0, 1, _NO_LM) == FOUND
    # the ends in different components: both rules exhaust a side
    blocked = np.zeros((9, 9), dtype=bool)
    blocked[:, 4] = True
    sg = SearchGrid.from_blocked(blocked)
    for exact in (False, True):
        assert _assert_same(sg, sg.index(0, 0), sg.index(8, 8), KIND_EXP, 1.0, 1.0, True,
                            exact, 0, 3, _NO_LM) == EXHAUSTED
    # everything blocked but the two ends, apart: nothing to expand beyond the roots
    blocked = np.ones((5, 5), dtype=bool)
    blocked[0, 0] = blocked[4, 4] = False
    sg = SearchGrid.from_blocked(blocked)
    for exact in (False, True):
        assert _assert_same(sg, sg.index(0, 0), sg.index(4, 4), KIND_LINEAR, 1.0, 1.0, False,
                            exact, 1, 1, _NO_LM) == EXHAUSTED
    # a serpentine corridor: long searches, the heaps grow from 16 slots, chunks of 1
    blocked = np.zeros((31, 31), dtype=bool)
    for r in range(1, 29, 4):
        blocked[r, 1:] = True
        blocked[r + 2, :-1] = True
    sg = SearchGrid.from_blocked(blocked)
    for kind, w, scale in _KEYS[::2]:
        for exact in (False, True):
            assert _assert_same(sg, sg.index(0, 30), sg.index(30, 0), kind, w, scale, True,
                                exact, 0, 1, _NO_LM, cap=16) == FOUND


def test_a_large_open_map() -> None:
    """1500 x 1500, 5 % blocked: tens of thousands of expansions over many chunks."""
    rng = np.random.default_rng(3)
    blocked = rng.random((1500, 1500)) < 0.05
    blocked[0, 0] = blocked[-1, -1] = False
    sg = SearchGrid.from_blocked(blocked)
    s, t = sg.index(0, 0), sg.index(1499, 1499)
    for kind, w, scale, exact in ((KIND_EXP, 1.0, 1.0, False), (KIND_LINEAR, 1.0, 1.0, True)):
        assert _assert_same(sg, s, t, kind, w, scale, True, exact, 0, 4096, _NO_LM) == FOUND


def test_search_runs_the_flat_loop(monkeypatch: pytest.MonkeyPatch) -> None:
    """search()'s bidirectional algorithms go through flat_bidir_chunk (first chunk inside
    bidir_first, later ones from api) and leave their workspaces at rest."""
    from biastar_ms_ros.planning.search import api
    calls = []
    real = api.flat_bidir_chunk

    def spy(*a):
        calls.append(1)
        return real(*a)

    monkeypatch.setattr(api, "flat_bidir_chunk", spy)
    walled = np.zeros((120, 120), dtype=bool)
    walled[:119, 60] = True  # open at the bottom row only: beyond the first chunk
    sg = SearchGrid.from_blocked(walled)
    for algorithm in ("optimized", "bidirectional"):
        res = search(sg, (0, 0), (0, 119), algorithm=algorithm)
        assert res.status == "ok" and res.expanded > 1024
    assert calls  # the continuation chunks
    for ws in sg._pool:
        assert ws.flat is False and not ws.g.any() and not ws.pos.any()
        assert ws.size == ws.nc == ws.n == 0
