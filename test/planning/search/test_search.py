"""Tests of the search stage (biastar_ms_ros.planning.search).

Optimality is checked against the Moving AI benchmark's published optimal lengths (8-connected,
1 / sqrt(2), no corner cutting) and against an independent Dijkstra written here; every other
variant must return a valid path that is never shorter than the optimum.
"""
from __future__ import annotations

import heapq
import math
import threading
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from biastar_ms_ros import io as map_io
from biastar_ms_ros.planning.polyline import path_length
from biastar_ms_ros.planning.search import (
    HEURISTICS,
    KeyRule,
    SearchGrid,
    SearchResult,
    landmark_distances,
    landmarks_ready,
    search,
)
from biastar_ms_ros.planning.budget import Budget
from biastar_ms_ros.planning.search.chunks import FIRST_CHUNK, MAX_CHUNK
from biastar_ms_ros.planning.search.search_grid import KEEP_ALL

SQRT2 = math.sqrt(2.0)

# Every non-optimal configuration the module offers (all on the paper stop rule).
WEIGHTINGS = [("exp", 1.0), ("weighted", 1.5), ("weighted", 3.0), ("normalized_exp", 1.0),
              ("none", 1.0)]
SUBOPTIMAL_VARIANTS = (
    [dict(algorithm="bidirectional", stop_rule="paper")]
    + [dict(algorithm="optimized", heuristic=h, weight=w, target=t, stop_rule="paper")
       for t in ("current", "end") for h, w in WEIGHTINGS]
    + [dict(algorithm="optimized", stop_rule="exact")]
)


# ---------------------------------------------------------------------------------------------
# Independent helpers
# ---------------------------------------------------------------------------------------------
def assert_valid_path(blocked: np.ndarray, res: SearchResult, start, goal) -> None:
    """Path is (N, 2) int, starts/ends right, 8-connected steps, free cells, no corner cut."""
    assert res.status == "ok", res.message
    p = res.path
    assert p.ndim == 2 and p.shape[1] == 2 and p.shape[0] >= 1
    assert np.issubdtype(p.dtype, np.integer)
    assert tuple(p[0]) == tuple(start) and tuple(p[-1]) == tuple(goal)
    h, w = blocked.shape
    assert (p >= 0).all() and (p[:, 0] < h).all() and (p[:, 1] < w).all()
    assert not blocked[p[:, 0], p[:, 1]].any(), "path crosses a blocked cell"
    d = np.diff(p, axis=0)
    assert (np.abs(d) <= 1).all() and (np.abs(d).sum(axis=1) > 0).all(), "not an 8-connected step"
    diag = (d[:, 0] != 0) & (d[:, 1] != 0)
    a = p[:-1][diag]
    dd = d[diag]
    assert not blocked[a[:, 0] + dd[:, 0], a[:, 1]].any(), "corner cut"
    assert not blocked[a[:, 0], a[:, 1] + dd[:, 1]].any(), "corner cut"
    steps = np.where(diag, SQRT2, 1.0).sum()
    assert res.length_cells == pytest.approx(steps, rel=1e-12, abs=1e-12)


def dijkstra(blocked: np.ndarray, start, goal) -> float:
    """Reference shortest length (inf if unreachable), written without the module under test:
    :func:`cost_dijkstra` with every multiplier 1 (a move then costs exactly its step)."""
    return cost_dijkstra(blocked, np.ones(blocked.shape), start, goal)


def check_accounting(res: SearchResult, shape) -> None:
    assert res.expanded == res.expanded_forward + res.expanded_backward
    assert res.expanded_mask is not None and res.expanded_mask.shape == shape
    assert res.expanded_mask.dtype == bool
    assert res.expanded_mask.sum() <= res.expanded


# ---------------------------------------------------------------------------------------------
# Moving AI benchmarks
# ---------------------------------------------------------------------------------------------
MAP_NAMES = ["arena", "Berlin_0_256", "ht_chantry", "lak303d", "maze512-1-0", "random512-10-0"]
_CACHE: dict[str, tuple[np.ndarray, SearchGrid, list]] = {}


def load_case(shared_maps: Path, name: str):
    if name not in _CACHE:
        folder = shared_maps / "movingai"
        grid = map_io.load_movingai_map(folder / f"{name}.map")
        scen = map_io.load_movingai_scen(folder / f"{name}.map.scen")
        blocked = np.asarray(grid.data) != 0
        _CACHE[name] = (blocked, SearchGrid.from_blocked(blocked), scen)
    return _CACHE[name]


def pick(scen: list, n: int, max_bucket: int | None = None, power: float = 2.0) -> list:
    """About ``n`` scenarios at positions ``len * (i / n) ** power`` of the bucket-sorted file,
    plus the longest: every length range is represented, short ones more often than long ones
    (the cost grows with length), deterministically."""
    pool = sorted((s for s in scen if max_bucket is None or s.bucket <= max_bucket),
                  key=lambda s: s.bucket)
    idx = sorted({min(len(pool) - 1, int(len(pool) * (i / n) ** power)) for i in range(n)}
                 | {len(pool) - 1})
    return [pool[i] for i in idx]


# Optimal runs (astar + exact bidirectional): per map (count, max bucket or None = all, power).
OPTIMAL_PLAN = {"arena": (40, None, 2), "Berlin_0_256": (24, None, 3), "ht_chantry": (40, None, 2),
                "lak303d": (24, None, 3), "maze512-1-0": (11, None, 3),
                "random512-10-0": (11, None, 3)}
# Suboptimal runs (13 searches each): fewer, shorter scenarios on the big maps.
SUBOPT_PLAN = {"arena": (30, None, 2), "Berlin_0_256": (8, None, 2), "ht_chantry": (16, None, 2),
               "lak303d": (6, None, 2), "maze512-1-0": (10, 300, 2),
               "random512-10-0": (6, None, 2)}


@pytest.mark.parametrize("name", MAP_NAMES)
def test_movingai_optimal_lengths(shared_maps: Path, name: str) -> None:
    blocked, sg, scen = load_case(shared_maps, name)
    n, max_bucket, power = OPTIMAL_PLAN[name]
    chosen = pick(scen, n, max_bucket, power)
    assert len(chosen) >= n // 2 and chosen[-1].bucket == max(s.bucket for s in scen)
    for s in chosen:
        for kw in (dict(algorithm="astar"), dict(algorithm="bidirectional", stop_rule="exact")):
            res = search(sg, s.start_cell, s.goal_cell, **kw)
            assert_valid_path(blocked, res, s.start_cell, s.goal_cell)
            assert res.length_cells == pytest.approx(s.optimal, rel=1e-4), (kw, s)
            check_accounting(res, blocked.shape)


@pytest.mark.parametrize("name", MAP_NAMES)
def test_movingai_suboptimal_variants_valid(shared_maps: Path, name: str) -> None:
    blocked, sg, scen = load_case(shared_maps, name)
    n, max_bucket, power = SUBOPT_PLAN[name]
    for s in pick(scen, n, max_bucket, power):
        # The .scen optimum is rounded (5 to 8 decimals): compare against our own A* optimum,
        # which itself must match the file.
        best = search(sg, s.start_cell, s.goal_cell, algorithm="astar").length_cells
        assert best == pytest.approx(s.optimal, rel=1e-4)
        for kw in SUBOPTIMAL_VARIANTS:
            res = search(sg, s.start_cell, s.goal_cell, **kw)
            assert_valid_path(blocked, res, s.start_cell, s.goal_cell)
            assert res.length_cells >= best - 1e-6, (kw, s)
            check_accounting(res, blocked.shape)
            assert res.meeting_cell is not None
            assert res.meeting_cell in [tuple(c) for c in res.path.tolist()]
            if kw["stop_rule"] == "paper":  # the paper joins at a node closed by both searches
                assert res.expanded_mask[res.meeting_cell]


def test_weighted_astar_bound_on_movingai(shared_maps: Path) -> None:
    """Weighted A* (front-to-end, no re-expansions, consistent h) stays within w * optimal."""
    blocked, sg, scen = load_case(shared_maps, "lak303d")
    for s in pick(scen, 15):
        for w in (1.5, 3.0):
            res = search(sg, s.start_cell, s.goal_cell, algorithm="astar", heuristic="weighted",
                         weight=w)
            assert_valid_path(blocked, res, s.start_cell, s.goal_cell)
            assert s.optimal * (1 - 1e-4) <= res.length_cells <= w * s.optimal * (1 + 1e-4)


# ---------------------------------------------------------------------------------------------
# Property tests on random seeded grids
# ---------------------------------------------------------------------------------------------
@st.composite
def grid_case(draw):
    h = draw(st.integers(1, 24))
    w = draw(st.integers(1, 24))
    density = draw(st.sampled_from([0.0, 0.1, 0.25, 0.4, 0.55]))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    blocked = rng.random((h, w)) < density
    free = np.argwhere(~blocked)
    if len(free) == 0:
        blocked[0, 0] = False
        free = np.argwhere(~blocked)
    i = draw(st.integers(0, len(free) - 1))
    j = draw(st.integers(0, len(free) - 1))
    return blocked, tuple(int(x) for x in free[i]), tuple(int(x) for x in free[j])


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grid_case())
def test_random_grids_properties(case) -> None:
    blocked, start, goal = case
    sg = SearchGrid.from_blocked(blocked)
    ref = dijkstra(blocked, start, goal)
    astar = search(sg, start, goal, algorithm="astar")
    exact = search(sg, start, goal, algorithm="bidirectional", stop_rule="exact")
    if math.isinf(ref):
        for kw in [dict(algorithm="astar"), dict(algorithm="bidirectional", stop_rule="exact")] \
                + SUBOPTIMAL_VARIANTS:
            res = search(sg, start, goal, **kw)
            assert res.status == "no_path", kw
            assert res.path.shape == (0, 2) and math.isinf(res.length_cells)
            check_accounting(res, blocked.shape)
        return
    assert_valid_path(blocked, astar, start, goal)
    assert_valid_path(blocked, exact, start, goal)
    assert astar.length_cells == pytest.approx(ref, rel=1e-9, abs=1e-9)
    assert exact.length_cells == pytest.approx(astar.length_cells, rel=1e-9, abs=1e-9)
    for kw in SUBOPTIMAL_VARIANTS:
        res = search(sg, start, goal, **kw)
        assert_valid_path(blocked, res, start, goal)
        assert res.length_cells >= astar.length_cells - 1e-9, kw
        check_accounting(res, blocked.shape)
    for w in (1.5, 2.5):
        res = search(sg, start, goal, algorithm="astar", heuristic="weighted", weight=w)
        assert_valid_path(blocked, res, start, goal)
        assert res.length_cells <= w * ref + 1e-9


def _unpruned(sg: SearchGrid) -> SearchGrid:
    """The same grid with the parent-move pruning of the loops switched off."""
    out = SearchGrid.from_blocked(sg.blocked)
    out.keep_table = KEEP_ALL
    return out


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grid_case(), st.sampled_from([1.0, 1.5, 3.0]))
def test_parent_move_pruning_changes_nothing_but_time(case, weight) -> None:
    """Skipping the moves to cells the parent reached in one move (search_grid.KEEP) gives the
    very same search: expansions, expanded cells and path, for plain and weighted A*."""
    blocked, start, goal = case
    sg = SearchGrid.from_blocked(blocked)
    kw = dict(algorithm="astar", heuristic="weighted", weight=weight)
    a = search(sg, start, goal, **kw)
    b = search(_unpruned(sg), start, goal, **kw)
    assert a.status == b.status
    assert a.expanded == b.expanded
    assert np.array_equal(a.expanded_mask, b.expanded_mask)
    assert np.array_equal(a.path, b.path)


def test_parent_move_pruning_on_movingai(shared_maps: Path) -> None:
    for name in ("Berlin_0_256", "random512-10-0", "maze512-1-0"):
        blocked, sg, scen = load_case(shared_maps, name)
        plain = _unpruned(sg)
        for sc in pick(scen, 5, max_bucket=60):
            a = search(sg, sc.start_cell, sc.goal_cell, algorithm="astar")
            b = search(plain, sc.start_cell, sc.goal_cell, algorithm="astar")
            assert (a.expanded, a.path.tolist()) == (b.expanded, b.path.tolist()), name
            assert a.length_cells == pytest.approx(sc.optimal, rel=1e-4)


def test_buffers_are_reset_between_searches() -> None:
    """Reusing a SearchGrid (pooled g buffers) gives the same answers as a fresh one."""
    rng = np.random.default_rng(7)
    blocked = rng.random((60, 70)) < 0.25
    free = np.argwhere(~blocked)
    sg = SearchGrid.from_blocked(blocked)
    for k in range(40):
        a = tuple(free[rng.integers(len(free))])
        b = tuple(free[rng.integers(len(free))])
        algorithm = ("astar", "bidirectional", "optimized")[k % 3]
        r1 = search(sg, a, b, algorithm=algorithm, stop_rule="exact" if k % 2 else "paper")
        r2 = search(SearchGrid.from_blocked(blocked), a, b, algorithm=algorithm,
                    stop_rule="exact" if k % 2 else "paper")
        assert r1.status == r2.status
        assert np.array_equal(r1.path, r2.path)
        assert r1.expanded == r2.expanded
        if k % 5 == 0:  # an interrupted search must leave clean buffers too
            # The flag says stop from its second poll on: the first poll is before any
            # expansion, the second after FIRST_CHUNK expansions. So a search that needs
            # more than that is cancelled, one that needs fewer ends as it did above.
            polls = []
            r = search(sg, a, b, algorithm=algorithm, stop_rule="exact" if k % 2 else "paper",
                       cancel=lambda: bool(polls.append(1)) or len(polls) > 1)
            want = "cancelled" if r1.expanded > FIRST_CHUNK else r1.status
            assert r.status == want, (r.status, r1.status, r1.expanded)
    # A real mid-search interruption: corner to corner, A* needs about 2000 expansions.
    a, b = tuple(free[0]), tuple(free[-1])
    full = search(sg, a, b, algorithm="astar")
    assert full.status == "ok" and full.expanded > FIRST_CHUNK
    polls = []
    r = search(sg, a, b, algorithm="astar",
               cancel=lambda: bool(polls.append(1)) or len(polls) > 1)
    assert r.status == "cancelled" and len(polls) == 2
    again = search(sg, a, b, algorithm="astar")
    assert (again.expanded, again.path.tolist()) == (full.expanded, full.path.tolist())
    assert sg._pool and all(not ws.g.any() for ws in sg._pool)


def test_concurrent_searches_on_one_grid() -> None:
    rng = np.random.default_rng(3)
    blocked = rng.random((120, 120)) < 0.2
    blocked[0, 0] = blocked[-1, -1] = blocked[0, -1] = blocked[-1, 0] = False
    sg = SearchGrid.from_blocked(blocked)
    pairs = [((0, 0), (119, 119)), ((0, 119), (119, 0))] * 3
    expected = [search(SearchGrid.from_blocked(blocked), a, b, algorithm="astar").length_cells
                for a, b in pairs]
    got: list[float] = [0.0] * len(pairs)

    def work(i: int) -> None:
        got[i] = search(sg, *pairs[i], algorithm="astar").length_cells

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(pairs))]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert got == expected


# ---------------------------------------------------------------------------------------------
# Specific behaviour
# ---------------------------------------------------------------------------------------------
def test_no_corner_cutting_small_case() -> None:
    # Only a diagonal between two blocked cells connects the free cells: no path.
    blocked = np.array([[False, True], [True, False]])
    sg = SearchGrid.from_blocked(blocked)
    for alg in ("astar", "bidirectional", "optimized"):
        assert search(sg, (0, 0), (1, 1), algorithm=alg).status == "no_path"
    # One side cell free is still a corner cut: the path goes around (length 2, not sqrt 2).
    blocked = np.array([[False, False], [True, False]])
    res = search(SearchGrid.from_blocked(blocked), (0, 0), (1, 1), algorithm="astar")
    assert res.length_cells == pytest.approx(2.0)
    assert res.path.tolist() == [[0, 0], [0, 1], [1, 1]]
    res = search(SearchGrid.from_blocked(np.zeros((2, 2), bool)), (0, 0), (1, 1), algorithm="astar")
    assert res.length_cells == pytest.approx(SQRT2) and res.path.shape == (2, 2)


def test_start_equals_goal() -> None:
    sg = SearchGrid.from_blocked(np.zeros((5, 5), bool))
    for alg in ("astar", "bidirectional", "optimized"):
        res = search(sg, (2, 3), (2, 3), algorithm=alg)
        assert res.status == "ok" and res.path.tolist() == [[2, 3]] and res.length_cells == 0.0


def test_adjacent_start_goal_bidirectional_join() -> None:
    sg = SearchGrid.from_blocked(np.zeros((4, 4), bool))
    for stop in ("paper", "exact"):
        for alg in ("bidirectional", "optimized"):
            res = search(sg, (1, 1), (1, 2), algorithm=alg, stop_rule=stop)
            assert res.path.tolist() == [[1, 1], [1, 2]], (alg, stop)
            assert res.length_cells == 1.0


@pytest.mark.parametrize("kw", [
    dict(start=(-1, 0)), dict(start=(0, 5)), dict(goal=(5, 0)), dict(goal=(0, -2)),
    dict(start=(1, 1)), dict(goal=(1, 1)), dict(start=(0.5, 0)), dict(start="ab"),
    dict(start=None), dict(algorithm="dijkstra"), dict(heuristic="manhattan"),
    dict(target="middle"), dict(stop_rule="never"), dict(weight=-1.0), dict(weight=math.nan),
    dict(cancel=42),
])
def test_invalid_input_is_a_status(kw) -> None:
    blocked = np.zeros((5, 5), bool)
    blocked[1, 1] = True
    sg = SearchGrid.from_blocked(blocked)
    args = dict(start=(0, 0), goal=(4, 4))
    args.update(kw)
    res = search(sg, args.pop("start"), args.pop("goal"), **args)
    assert res.status == "invalid_input" and res.message
    assert res.path.shape == (0, 2)


def test_labels_short_circuit() -> None:
    blocked = np.zeros((6, 6), bool)
    blocked[:, 3] = True
    sg = SearchGrid.from_blocked(blocked)
    labels = np.where(blocked, 0, np.where(np.arange(6) < 3, 1, 2)[None, :].repeat(6, 0))
    res = search(sg, (0, 0), (5, 5), labels=labels)
    assert res.status == "no_path" and res.expanded == 0
    res = search(sg, (0, 0), (5, 1), labels=labels, algorithm="astar")
    assert res.status == "ok"
    assert search(sg, (0, 0), (5, 1), labels=labels[:3]).status == "invalid_input"


def big_open_case():
    rng = np.random.default_rng(11)
    blocked = rng.random((300, 300)) < 0.2
    blocked[:3, :3] = blocked[-3:, -3:] = False  # corners connected for this seed (checked)
    return SearchGrid.from_blocked(blocked)


def test_timeout_and_cancel() -> None:
    sg = big_open_case()
    for alg in ("astar", "bidirectional", "optimized"):
        res = search(sg, (0, 0), (299, 299), algorithm=alg, time_limit_s=0.0)
        assert res.status == "timeout" and res.expanded == 0 and res.path.shape == (0, 2)
        res = search(sg, (0, 0), (299, 299), algorithm=alg, cancel=lambda: True)
        assert res.status == "cancelled"
        ev = threading.Event()
        ev.set()
        assert search(sg, (0, 0), (299, 299), algorithm=alg, cancel=ev).status == "cancelled"
        res = search(sg, (0, 0), (299, 299), algorithm=alg, cancel=threading.Event())
        assert res.status == "ok"
    # Cancellation mid-search: the flag is polled every 1024 expansions.
    calls = []

    def cancel_on_second_poll() -> bool:
        calls.append(1)
        return len(calls) >= 2

    res = search(sg, (0, 0), (299, 299), algorithm="astar", cancel=cancel_on_second_poll)
    assert res.status == "cancelled" and res.expanded == 1024
    assert res.expanded_mask.sum() == 1024
    calls.clear()
    res = search(sg, (0, 0), (299, 299), algorithm="bidirectional", cancel=cancel_on_second_poll)
    assert res.status == "cancelled" and res.expanded == 1024
    assert res.expanded_forward == res.expanded_backward == 512
    # the pooled g buffers were reset although the searches stopped half-way
    assert all(not ws.g.any() for ws in sg._pool)
    # A generous limit does not interfere.
    assert search(sg, (0, 0), (299, 299), algorithm="astar", time_limit_s=60.0).status == "ok"


def test_exp_key_is_finite_and_order_preserving() -> None:
    rule = KeyRule.make("exp")
    assert rule.key(0.0, 0.0) == -math.inf  # f = 0 at a root on the target
    assert rule.key(3.0, 0.0) == pytest.approx(math.log(3.0))
    hs = [0.5, 1.0, 5.0, 50.0, 699.0, 700.0, 701.0, 709.9, 710.0, 5000.0, 20000.0, 28300.0]
    keys = [rule.key(10.0, h) for h in hs]
    assert all(math.isfinite(k) for k in keys)
    assert keys == sorted(keys) and len(set(keys)) == len(keys)
    # Small h: exactly the order of f = g + e^h h.
    pairs = [(g, h) for g in (1.0, 2.0, 7.5, 30.0) for h in (0.0, 0.3, 1.0, 2.0, 3.0)]
    f = [g + math.exp(h) * h for g, h in pairs]
    k = [rule.key(g, h) for g, h in pairs]
    assert np.argsort(f, kind="stable").tolist() == np.argsort(k, kind="stable").tolist()
    # Across the 700 switch the key is continuous (same value both ways).
    assert rule.key(5.0, 699.999999) == pytest.approx(rule.key(5.0, 700.0), abs=1e-5)
    norm = KeyRule.make("normalized_exp", h0=2.0)
    assert math.isfinite(norm.key(1.0, 28300.0))
    assert norm.key(1.0, 10.0) < norm.key(1.0, 10.5)
    assert norm.key_of_cost(math.e) == pytest.approx(1.0)
    lin = KeyRule.make("weighted", weight=2.0)
    assert lin.key(3.0, 4.0) == 11.0 and lin.key_of_cost(5.0) == 5.0
    for name in HEURISTICS:
        KeyRule.make(name)
    with pytest.raises(ValueError):
        KeyRule.make("bogus")


def test_e_power_h_overflow_thin_corridor() -> None:
    """h reaches ~20000 cells (e^h overflows past 709): keys stay finite, paths are found."""
    blocked = np.ones((3, 20000), bool)
    blocked[1, :] = False
    sg = SearchGrid.from_blocked(blocked)
    for kw in (dict(algorithm="optimized"), dict(algorithm="optimized", target="end"),
               dict(algorithm="optimized", heuristic="normalized_exp"),
               dict(algorithm="astar", heuristic="exp"),
               dict(algorithm="optimized", stop_rule="exact")):
        res = search(sg, (1, 0), (1, 19999), **kw)
        assert_valid_path(blocked, res, (1, 0), (1, 19999))
        assert res.length_cells == 19999.0, kw
    # A detour away from the goal late in the search: nodes with h > 709 are ordered by h.
    blocked = np.ones((5, 3000), bool)
    blocked[1, :] = False
    blocked[1, 1500] = True
    blocked[1:4, 1499:1502] = False
    blocked[2, 1500] = True
    sg = SearchGrid.from_blocked(blocked)
    for target in ("current", "end"):
        res = search(sg, (1, 0), (1, 2999), algorithm="optimized", target=target)
        assert_valid_path(blocked, res, (1, 0), (1, 2999))


def test_paper_rule_meets_at_node_closed_by_both() -> None:
    rng = np.random.default_rng(5)
    blocked = rng.random((80, 80)) < 0.25
    blocked[0, 0] = blocked[-1, -1] = False
    sg = SearchGrid.from_blocked(blocked)
    if math.isinf(dijkstra(blocked, (0, 0), (79, 79))):
        pytest.fail("seeded grid must be connected for this test")
    for alg in ("bidirectional", "optimized"):
        res = search(sg, (0, 0), (79, 79), algorithm=alg, stop_rule="paper")
        assert_valid_path(blocked, res, (0, 0), (79, 79))
        m = res.meeting_cell
        assert m is not None and res.expanded_mask[m]
        assert res.expanded_forward > 0 and res.expanded_backward > 0
        # the path is the forward half to m joined with the backward half from m
        k = [tuple(c) for c in res.path].index(m)
        assert path_length(res.path[: k + 1]) + path_length(res.path[k:]) == \
            pytest.approx(res.length_cells)


def test_defaults() -> None:
    sg = big_open_case()
    default = search(sg, (0, 0), (299, 299))
    explicit = search(sg, (0, 0), (299, 299), algorithm="optimized", heuristic="exp",
                      target="current", stop_rule="paper")
    assert default.status == "ok" and np.array_equal(default.path, explicit.path)
    assert default.expanded == explicit.expanded
    astar = search(sg, (0, 0), (299, 299), algorithm="astar")
    assert astar.expanded_backward == 0 and astar.meeting_cell is None
    # optimized expands far fewer nodes than A* here (the point of the paper) but is longer
    assert default.expanded < astar.expanded / 5
    assert default.length_cells >= astar.length_cells


# ---------------------------------------------------------------------------------------------
# Per-cell traversal cost (multipliers m >= 1, move u -> v costs step * (m[u] + m[v]) / 2)
# ---------------------------------------------------------------------------------------------
def cost_dijkstra(blocked: np.ndarray, mult: np.ndarray, start, goal) -> float:
    """Reference least cost with per-cell multipliers, written without the module under test."""
    h, w = blocked.shape
    dist = {tuple(start): 0.0}
    heap = [(0.0, tuple(start))]
    done = set()
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if (r, c) in done:
            continue
        done.add((r, c))
        if (r, c) == tuple(goal):
            return d
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if (dr == 0 and dc == 0) or not (0 <= rr < h and 0 <= cc < w) or blocked[rr, cc]:
                    continue
                if dr and dc and (blocked[r + dr, c] or blocked[r, c + dc]):
                    continue
                nd = d + (SQRT2 if dr and dc else 1.0) * (mult[r, c] + mult[rr, cc]) / 2.0
                if nd < dist.get((rr, cc), math.inf):
                    dist[(rr, cc)] = nd
                    heapq.heappush(heap, (nd, (rr, cc)))
    return math.inf


def path_cost(mult: np.ndarray, path: np.ndarray) -> float:
    d = np.abs(np.diff(path, axis=0)).sum(axis=1)
    step = np.where(d == 2, SQRT2, 1.0)
    m = mult[path[:, 0], path[:, 1]]
    return float(np.sum(step * (m[:-1] + m[1:]) / 2.0))


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grid_case(), st.integers(0, 2**32 - 1), st.sampled_from([1.5, 4.0, 20.0]))
def test_cost_grid_against_dijkstra(case, seed, spread) -> None:
    blocked, start, goal = case
    mult = 1.0 + (spread - 1.0) * np.random.default_rng(seed).random(blocked.shape)
    sg = SearchGrid.from_blocked(blocked, cost=mult)
    ref = cost_dijkstra(blocked, mult, start, goal)
    for kw in [dict(algorithm="astar"), dict(algorithm="bidirectional", stop_rule="exact")]:
        res = search(sg, start, goal, **kw)
        if math.isinf(ref):
            assert res.status == "no_path" and math.isinf(res.cost)
            continue
        assert_valid_path(blocked, res, start, goal)
        assert res.cost == pytest.approx(ref, rel=1e-9, abs=1e-9), kw  # optimal for the cost
        assert res.cost == pytest.approx(path_cost(mult, res.path), rel=1e-12, abs=1e-12)
    if math.isinf(ref):
        return
    for kw in SUBOPTIMAL_VARIANTS + [dict(algorithm="astar", landmarks=2)]:
        res = search(sg, start, goal, **kw)
        assert_valid_path(blocked, res, start, goal)
        assert res.cost >= ref - 1e-9, kw
        assert res.cost == pytest.approx(path_cost(mult, res.path), rel=1e-12, abs=1e-12)
    lm = search(sg, start, goal, algorithm="astar", landmarks=3)  # weighted distances: admissible
    assert lm.cost == pytest.approx(ref, rel=1e-9, abs=1e-9)


def test_unit_cost_grid_is_the_plain_search() -> None:
    """cost = all ones gives the very same searches as no cost grid (pruning off changes
    nothing but the time)."""
    rng = np.random.default_rng(4)
    blocked = rng.random((70, 60)) < 0.25
    free = [tuple(map(int, c)) for c in np.argwhere(~blocked)]
    plain, ones = SearchGrid.from_blocked(blocked), SearchGrid.from_blocked(blocked, np.ones((70, 60)))
    for k in range(12):
        a, b = free[rng.integers(len(free))], free[rng.integers(len(free))]
        for kw in [dict(algorithm="astar"), dict(algorithm="optimized"),
                   dict(algorithm="bidirectional", stop_rule="exact")]:
            r1, r2 = search(plain, a, b, **kw), search(ones, a, b, **kw)
            assert (r1.status, r1.expanded, r1.path.tolist()) == (r2.status, r2.expanded,
                                                                  r2.path.tolist())
            if r1.status == "ok":  # the sum of the unit costs, in another order
                assert r1.cost == r1.length_cells == pytest.approx(r2.cost, rel=1e-12)


@pytest.mark.parametrize("cost", [np.zeros((4, 5)), np.full((4, 5), 0.5), np.ones((5, 4)),
                                  np.full((4, 5), np.nan), np.full((4, 5), np.inf),
                                  np.full((4, 5), 1 + 1j), np.array([["a"] * 5] * 4)])
def test_cost_grid_rejects_bad_multipliers(cost) -> None:
    with pytest.raises(ValueError):
        SearchGrid.from_blocked(np.zeros((4, 5), bool), cost=cost)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grid_case())
def test_parent_move_pruning_changes_nothing_in_bidirectional_searches(case) -> None:
    blocked, start, goal = case
    sg = SearchGrid.from_blocked(blocked)
    plain = _unpruned(sg)
    for kw in SUBOPTIMAL_VARIANTS + [dict(algorithm="bidirectional", stop_rule="exact"),
                                     dict(algorithm="optimized", landmarks=2)]:
        a, b = search(sg, start, goal, **kw), search(plain, start, goal, **kw)
        assert (a.status, a.expanded, a.meeting_cell, a.path.tolist()) == \
            (b.status, b.expanded, b.meeting_cell, b.path.tolist()), kw


# ---------------------------------------------------------------------------------------------
# Landmark set-up bounds: a memory cap checked before any work, the plan's budget polled
# ---------------------------------------------------------------------------------------------
def test_landmarks_above_the_memory_cap_are_invalid_input() -> None:
    from biastar_ms_ros.planning.grid import GridMap
    from biastar_ms_ros.planning.planner import Planner, PlannerConfig
    from biastar_ms_ros.planning.search.landmarks import LANDMARK_MEMORY_CAP_BYTES
    sg = SearchGrid.from_blocked(np.zeros((1000, 1000), bool))
    res = search(sg, (0, 0), (999, 999), landmarks=64)
    assert res.status == "invalid_input"
    assert "landmarks=64" in res.message and "MiB" in res.message and "at most 33" in res.message
    assert landmarks_ready(sg) == 0 and sg.landmarks is None  # rejected before any set-up
    assert 33 * 8 * sg.size <= LANDMARK_MEMORY_CAP_BYTES < 34 * 8 * sg.size
    with pytest.raises(ValueError, match="landmarks=64"):
        landmark_distances(sg, 64)
    grid = GridMap(width=1000, height=1000, resolution=0.05)
    plan = Planner(PlannerConfig(landmarks=64, robot_radius_m=0.0)).plan(grid, (1, 1), (40, 40))
    assert plan.status == "invalid_input" and "landmarks=64" in plan.message


def test_landmark_setup_honours_the_time_limit_and_cancel() -> None:
    sg = SearchGrid.from_blocked(np.zeros((600, 600), bool))
    res = search(sg, (0, 0), (599, 599), landmarks=8, time_limit_s=0.001)
    assert res.status == "timeout" and "landmark set-up" in res.message
    res = search(sg, (0, 0), (599, 599), landmarks=8, cancel=lambda: True)
    assert res.status == "cancelled" and "landmark set-up" in res.message
    assert all(not ws.g.any() for ws in sg._pool)  # buffers reset after the interruption
    res = search(sg, (0, 0), (599, 599), algorithm="astar", heuristic="none", landmarks=2)
    assert res.status == "ok" and res.length_cells == pytest.approx(599 * SQRT2)


def test_a_budget_stops_the_search_and_names_the_stage() -> None:
    from biastar_ms_ros.planning.budget import Budget
    blocked = np.zeros((300, 300), bool)
    blocked[:299, 150] = True  # a wall with a gap at the far end: many expansions
    sg = SearchGrid.from_blocked(blocked)
    polls = []
    budget = Budget(None, lambda: bool(polls.append(1)) or len(polls) > 1)
    res = search(sg, (0, 0), (0, 299), algorithm="astar", budget=budget)
    assert res.status == "cancelled" and res.interrupted is not None
    assert res.interrupted.stage == "search" and res.interrupted.status == "cancelled"
    assert res.message == str(res.interrupted) == \
        f"cancelled during search (after {FIRST_CHUNK} expansions)"
    assert res.expanded == FIRST_CHUNK and res.expanded_mask.sum() == FIRST_CHUNK
    res = search(sg, (0, 0), (299, 299), budget=Budget(0.0))  # a deadline long past
    assert res.status == "timeout" and res.interrupted.stage == "search"
    assert res.message == "time limit reached during search (after 0 expansions)"
    res = search(sg, (0, 0), (299, 299), landmarks=2, budget=Budget(0.0))
    assert res.status == "timeout" and res.interrupted.stage == "landmark set-up"
    ok = search(sg, (0, 0), (299, 299), budget=Budget(None))
    assert ok.status == "ok" and ok.interrupted is None
    for bad in (dict(budget=Budget(None), time_limit_s=1.0), dict(budget=1.0), dict(cancel=3),
                dict(budget=Budget(None), cancel=lambda: False)):
        res = search(sg, (0, 0), (299, 299), **bad)
        assert res.status == "invalid_input" and res.message, bad


@pytest.mark.parametrize("algorithm", ["astar", "bidirectional", "optimized"])
def test_a_stop_overshoots_by_at_most_one_capped_chunk_of_expansions(algorithm) -> None:
    """A cancel set right after poll k - 1 stops the search at poll k: the expansions in
    between (the stop's overshoot, counted in work, not in wall time) are at most
    ``MAX_CHUNK`` = 2^15 (a few ms at the loops' speed), however long the search has run:
    the chunks double from FIRST_CHUNK and are then capped. A serpentine of ~110k
    expansions, stopped at every poll in turn (the search is deterministic)."""
    n = 450
    blocked = np.zeros((n, n), bool)
    for r in range(2, n - 1, 3):  # a wall every third row, its gap at alternating ends
        blocked[r, :] = True
        blocked[r, n - 2 if (r // 3) % 2 == 0 else 1] = False
    sg = SearchGrid.from_blocked(blocked)
    full = search(sg, (0, 0), (n - 1, n - 1), algorithm=algorithm)
    assert full.status == "ok" and full.expanded > 3 << 15
    stops = []  # expansions at the stop of the search cancelled on its k-th poll
    for k in range(1, 200):
        polls = []
        res = search(sg, (0, 0), (n - 1, n - 1), algorithm=algorithm,
                     budget=Budget(None, lambda: bool(polls.append(1)) or len(polls) >= k))
        if res.status == "ok":  # no poll k: the search ended first
            assert res.expanded == full.expanded and len(polls) == k - 1
            break
        assert res.status == "cancelled" and len(polls) == k, res.message
        assert res.message == f"cancelled during search (after {res.expanded} expansions)"
        stops.append(res.expanded)
    assert stops[0] == 0 and len(stops) >= 8, stops
    overshoots = np.diff(stops + [full.expanded])  # the last: the end came before a poll
    assert (overshoots > 0).all(), stops
    assert overshoots.max() <= 1 << 15 and overshoots.max() <= MAX_CHUNK, stops
