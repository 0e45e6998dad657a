"""The plain A* loop (astar.plain_chunk, the indexed pair heap) against the general loop
(astar.astar_chunk) on the same arguments: the same closed nodes in the same order, the same
g everywhere and the same open entries, on seeded random grids, weighted keys and the shared
Moving AI maps; and the search() results it backs."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from biastar_ms_ros import io as map_io
from biastar_ms_ros.planning.search import SearchGrid, search
from biastar_ms_ros.planning.search.astar import LOWEST_BIT, astar_chunk, plain_chunk
from biastar_ms_ros.planning.search.bidirectional import bidir_chunk
from biastar_ms_ros.planning.search.chunks import CONTINUE, EXHAUSTED, FOUND, GROW
from biastar_ms_ros.planning.search.coarse import no_coarse
from biastar_ms_ros.planning.search.keys import DIST_EUCLIDEAN, DIST_OCTILE, KIND_EXACT
from biastar_ms_ros.planning.search.search_grid import Workspace

_NO_LM = np.zeros((0, 1), dtype=np.float64)


def _run_both(sg: SearchGrid, s: int, t: int, w: float, dist: int, chunk: int,
              kind: int = KIND_EXACT, lm: np.ndarray = _NO_LM):
    """Both loops to the end in chunks of ``chunk`` expansions (growing as the driver does);
    returns ((code, closed, g, open nodes) of the general loop, the same of the plain one)."""
    out = []
    tr, tc = divmod(t, sg.padded_width)
    for plain in (False, True):
        ws = Workspace(sg.size)
        ws.start(s, flat=plain)
        state = np.array([1, 0, 0], dtype=np.int64)
        code = CONTINUE
        while code in (CONTINUE, GROW):
            stop_at = int(state[2]) + chunk
            while True:
                if plain:
                    code = plain_chunk(sg.bits, sg.offsets, sg.d_rows, sg.d_cols, sg.steps,
                                       sg.keep_table, LOWEST_BIT, sg.mult, sg.has_cost, lm,
                                       *no_coarse(), t, tr, tc, sg.padded_width, kind, w, 1.0, dist, ws.g,
                                       ws.hx, ws.pos, ws.closed, state, stop_at)
                else:
                    code = astar_chunk(sg.bits, sg.offsets, sg.d_rows, sg.d_cols, sg.steps,
                                       sg.keep_table, sg.mult, sg.has_cost, lm, t, tr, tc,
                                       sg.padded_width, kind, w, 1.0, dist, ws.g, ws.hk,
                                       ws.hp, ws.hg, ws.closed, state, stop_at)
                ws.size, ws.nc = int(state[0]), int(state[1])
                if code != GROW:
                    break
                ws.grow()
        heap_nodes = (ws.hx[1:2 * ws.size:2].astype(np.int64) if plain
                      else ws.hp[:ws.size]) >> 8
        open_nodes = np.unique(heap_nodes[ws.g[heap_nodes] > 0.0])
        out.append((code, ws.closed[:ws.nc].copy(), ws.g.copy(), open_nodes))
        if plain:  # one entry per open node, each at the slot its index says
            nodes = ws.hx[1:2 * ws.size:2].astype(np.int64) >> 8
            assert len(set(nodes.tolist())) == ws.size
            assert np.array_equal(ws.pos[nodes], np.arange(1, ws.size + 1))
            assert np.count_nonzero(ws.pos) == ws.size
        ws.reset()
        assert not ws.g.any(), "reset left a g behind"
        assert ws.pos is None or not ws.pos.any(), "reset left a heap index behind"
    return out


def _assert_same(a, b) -> None:
    assert a[0] == b[0]
    assert np.array_equal(a[1], b[1]), "closed order differs"
    assert np.array_equal(a[2], b[2]), "g differs"
    assert np.array_equal(a[3], b[3]), "open nodes differ"


@pytest.mark.parametrize("seed", range(40))
def test_plain_loop_is_the_general_loop_on_random_grids(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 60))
    blocked = rng.random((n, n + int(rng.integers(0, 9)))) < rng.choice([0.0, 0.1, 0.3, 0.45])
    blocked[0, 0] = blocked[-1, -1] = False  # at least two free cells
    free = np.argwhere(~blocked)
    sg = SearchGrid.from_blocked(blocked)
    for _ in range(4):
        a, b = free[rng.integers(len(free), size=2)]
        s, t = sg.index(*a), sg.index(*b)
        for w in (1.0, 1.5, 3.0):
            for dist in (DIST_EUCLIDEAN, DIST_OCTILE):
                gen, pl = _run_both(sg, s, t, w, dist, chunk=int(rng.integers(1, 50)))
                assert gen[0] in (FOUND, EXHAUSTED)
                _assert_same(gen, pl)


@pytest.mark.parametrize("seed", range(30))
def test_plain_loop_is_the_general_loop_on_costmaps_and_landmarks(seed: int) -> None:
    """Cost grids (multipliers 1..4, high-cost bands), landmark tables, quantised keys: the
    indexed loop expands what the lazy one does, in the same order, with the same g."""
    from biastar_ms_ros.planning.search.keys import KIND_LINEAR
    from biastar_ms_ros.planning.search.landmarks import landmark_distances
    rng = np.random.default_rng(500 + seed)
    n = int(rng.integers(5, 50))
    shape = (n, n + int(rng.integers(0, 9)))
    blocked = rng.random(shape) < rng.choice([0.0, 0.1, 0.3])
    blocked[0, 0] = blocked[-1, -1] = False
    cost = 1.0 + rng.choice([0.0, 0.5, 3.0], size=shape) * (rng.random(shape) < 0.4)
    cost[:, shape[1] // 2] = 4.0  # a high-cost band across the map
    free = np.argwhere(~blocked)
    for with_cost in (False, True):
        sg = SearchGrid.from_blocked(blocked, cost=cost if with_cost else None)
        lm = np.ascontiguousarray(landmark_distances(sg, int(rng.integers(1, 5))))
        for _ in range(3):
            a, b = free[rng.integers(len(free), size=2)]
            s, t = sg.index(*a), sg.index(*b)
            for kind, table in ((KIND_EXACT, _NO_LM), (KIND_LINEAR, _NO_LM), (KIND_LINEAR, lm)):
                for w in (1.0, 1.05, 1.5):
                    gen, pl = _run_both(sg, s, t, w, int(rng.integers(0, 2)),
                                        int(rng.integers(1, 50)), kind=kind, lm=table)
                    assert gen[0] in (FOUND, EXHAUSTED)
                    _assert_same(gen, pl)


def test_plain_loop_is_the_general_loop_on_movingai(shared_maps: Path) -> None:
    folder = shared_maps / "movingai"
    for name in ("arena", "Berlin_0_256", "ht_chantry", "random512-10-0"):
        grid = map_io.load_movingai_map(folder / f"{name}.map")
        scen = map_io.load_movingai_scen(str(folder / f"{name}.map.scen"))
        sg = SearchGrid.from_blocked(np.asarray(grid.data) != 0)
        for sc in sorted(scen, key=lambda x: x.optimal)[::max(1, len(scen) // 6)]:
            s, t = sg.index(*sc.start_cell), sg.index(*sc.goal_cell)
            for dist in (DIST_EUCLIDEAN, DIST_OCTILE):
                gen, pl = _run_both(sg, s, t, 1.0, dist, chunk=1 << 15)
                assert gen[0] == FOUND
                _assert_same(gen, pl)


def test_search_takes_the_plain_loop_and_keeps_its_results(monkeypatch) -> None:
    """search(algorithm='astar') runs the pair heap (through plain_call.occupancy_first on
    an occupancy grid, plain_call.plain_first on a cost grid) and returns the optimal
    length, on an occupancy grid and on a cost grid of ones; the pooled workspaces come
    back at rest."""
    from biastar_ms_ros.planning.search import api
    rng = np.random.default_rng(3)
    blocked = rng.random((80, 90)) < 0.25
    blocked[0, 0] = blocked[79, 89] = False
    sg = SearchGrid.from_blocked(blocked)
    seen = []
    orig, orig_occ = api.plain_first, api.occupancy_first

    def spy(*args):
        seen.append(("plain", args[-3]))  # the root
        return orig(*args)

    def spy_occ(*args):
        seen.append(("occupancy", args[7]))  # the root
        return orig_occ(*args)

    monkeypatch.setattr(api, "plain_first", spy)
    monkeypatch.setattr(api, "occupancy_first", spy_occ)
    a = search(sg, (0, 0), (79, 89), algorithm="astar")
    assert seen == [("occupancy", sg.index(0, 0))]
    assert a.status == "ok", a.message  # the seeded grid has a path
    b = search(SearchGrid.from_blocked(blocked, cost=np.ones(blocked.shape)), (0, 0),
               (79, 89), algorithm="astar", weight=1.5, heuristic="weighted", landmarks=2)
    # the search (the landmark Dijkstras do not use it)
    assert seen[1:] == [("plain", sg.index(0, 0))]
    b = search(SearchGrid.from_blocked(blocked, cost=np.ones(blocked.shape)), (0, 0), (79, 89),
               algorithm="astar")
    assert a.length_cells == pytest.approx(b.length_cells, abs=1e-9)
    for ws in sg._pool:
        assert not ws.g.any() and not ws.flat and not ws.pos.any()


# -- the bidirectional loop: indexed heaps against the lazy ones --------------------------------
def _bidir_both(sg: SearchGrid, s: int, t: int, kind: int, w: float, scale: float,
                current: bool, exact: bool, dist: int, chunk: int):
    """bidir_chunk to the end with lazy heaps, then with indexed ones; per run (code,
    meeting node, closed lists, g arrays)."""
    out = []
    sr, sc = divmod(s, sg.padded_width)
    tr, tc = divmod(t, sg.padded_width)
    for indexed in (False, True):
        f, b = Workspace(sg.size), Workspace(sg.size)
        f.start(s, indexed=indexed)
        b.start(t, indexed=indexed)
        dummy = np.zeros(1, dtype=np.int32)
        ist = np.array([1, 1, 0, 0, 0, 0, 0, -1, tr, tc, sr, sc, 0], dtype=np.int64)
        fst = np.array([np.inf, np.inf])
        code = CONTINUE
        while code in (CONTINUE, GROW):
            stop_at = int(ist[12]) + chunk
            while True:
                code = bidir_chunk(sg.bits, sg.offsets, sg.d_rows, sg.d_cols, sg.steps,
                                   sg.keep_table, sg.mult, False, _NO_LM, sg.padded_width,
                                   kind, w, scale, dist, current, exact, indexed,
                                   f.g, f.hk, f.hp, f.hg, f.pos if indexed else dummy, f.closed,
                                   b.g, b.hk, b.hp, b.hg, b.pos if indexed else dummy, b.closed,
                                   ist, fst, stop_at)
                f.size, b.size, f.nc, b.nc = (int(x) for x in ist[:4])
                if code != GROW:
                    break
                f.grow()
                b.grow()
        out.append((code, int(ist[7]), f.closed[:f.nc].copy(), b.closed[:b.nc].copy(),
                    f.g.copy(), b.g.copy()))
        for ws in (f, b):
            ws.reset()
            assert not ws.g.any() and (ws.pos is None or not ws.pos.any())
    return out


@pytest.mark.parametrize("seed", range(30))
def test_indexed_bidirectional_loop_is_the_lazy_one(seed: int) -> None:
    from biastar_ms_ros.planning.search.keys import KIND_EXP, KIND_LINEAR
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(5, 50))
    blocked = rng.random((n, n + int(rng.integers(0, 9)))) < rng.choice([0.0, 0.1, 0.3, 0.45])
    blocked[0, 0] = blocked[-1, -1] = False  # at least two free cells
    free = np.argwhere(~blocked)
    sg = SearchGrid.from_blocked(blocked)
    for _ in range(3):
        a, b = free[rng.integers(len(free), size=2)]
        s, t = sg.index(*a), sg.index(*b)
        if s == t:
            continue
        for kind, w, scale in ((KIND_EXP, 1.0, 1.0), (KIND_EXP, 1.0, 0.05), (KIND_LINEAR, 1.0, 1.0),
                               (KIND_LINEAR, 1.5, 1.0)):
            for current in (True, False):
                for exact in (False, True):
                    lazy, idx = _bidir_both(sg, s, t, kind, w, scale, current, exact,
                                            int(rng.integers(0, 2)), int(rng.integers(1, 40)))
                    assert lazy[0] == idx[0] and lazy[1] == idx[1]
                    for x, y in zip(lazy[2:], idx[2:]):
                        assert np.array_equal(x, y)


def test_indexed_bidirectional_loop_on_movingai(shared_maps: Path) -> None:
    from biastar_ms_ros.planning.search.keys import KIND_EXP, KIND_LINEAR
    folder = shared_maps / "movingai"
    for name in ("Berlin_0_256", "ht_chantry", "random512-10-0"):
        grid = map_io.load_movingai_map(folder / f"{name}.map")
        scen = map_io.load_movingai_scen(str(folder / f"{name}.map.scen"))
        sg = SearchGrid.from_blocked(np.asarray(grid.data) != 0)
        for sc in sorted(scen, key=lambda x: x.optimal)[::max(1, len(scen) // 4)]:
            s, t = sg.index(*sc.start_cell), sg.index(*sc.goal_cell)
            for kind, current, exact in ((KIND_EXP, True, False), (KIND_LINEAR, False, True)):
                lazy, idx = _bidir_both(sg, s, t, kind, 1.0, 1.0, current, exact, 0, 1 << 15)
                assert lazy[0] == idx[0] == FOUND and lazy[1] == idx[1]
                for x, y in zip(lazy[2:], idx[2:]):
                    assert np.array_equal(x, y)
