"""The compiled sweeps of ``theta`` string pulling (string_pulling._theta_kernel) against the
Python loop they replaced (theta_reference.py), and the walk / weighted-length kernels the
critical node passes use against references written here.

A speed-up, not a new algorithm: every case must give the SAME cells as the reference, on
occupancy grids and on cost grids (float and coded), including the inputs a kernel is most
likely to get wrong (2- and 3-node polylines, polylines along the map border, one-row maps,
all-equal costs), and a time limit must still stop it.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from test_critical_nodes import dfs_path, random_case
from test_visibility import exact_touched
from theta_reference import theta_pull_reference

from biastar_ms_ros.planning import string_pulling as sp
from biastar_ms_ros.planning.budget import Budget, PlanInterrupted
from biastar_ms_ros.planning.critical_nodes import critical_nodes
from biastar_ms_ros.planning.multipliers import TABLE_SIZE, Coded
from biastar_ms_ros.planning.visibility import (_weighted_length_kernel, checked_cost,
                                                free_within, meets_square, walk, walk_to_block,
                                                weighted_length_within)


def coded(rng: np.random.Generator, shape, spread: float) -> Coded:
    """A checked coded cost grid: random codes into a random table of values in [1, spread]."""
    codes = rng.integers(0, TABLE_SIZE, size=shape).astype(np.uint8)
    table = 1.0 + (spread - 1.0) * rng.random(TABLE_SIZE)
    codes.setflags(write=False)
    table.setflags(write=False)
    return checked_cost(Coded(codes, table))


def assert_same(blocked, nodes, cost=None, **kw) -> np.ndarray:
    out = sp.theta_pull(blocked, nodes, cost=cost, **kw)
    ref = theta_pull_reference(blocked, nodes, cost=cost, **kw)
    assert out.dtype == np.int64 and out.shape == ref.shape
    assert out.tolist() == ref.tolist()
    return out


# ------------------------------------------------------------------------------------------
# Same cells as the Python loop
# ------------------------------------------------------------------------------------------
def seeds_with_paths(n: int, h: int, w: int, density: float, twisty: bool,
                     first: int = 0) -> list[int]:
    """The first ``n`` seeds from ``first`` on whose :func:`random_case` has a path of at least 3 cells (a
    seeded goal can land on the start or next to it: such a case checks nothing, so it is
    not a case; choosing the seeds here keeps every listed case a real one)."""
    seeds, seed = [], first
    while len(seeds) < n:
        _blocked, path = random_case(seed, h, w, density, twisty)
        if path is not None and len(path) >= 3:
            seeds.append(seed)
        seed += 1
    return seeds


CASES = [(seed, h, w, d, twisty)
         for (h, w, d) in ((24, 24, 0.15), (40, 17, 0.3), (9, 60, 0.2))
         for twisty in (False, True)
         for seed in seeds_with_paths(12, h, w, d, twisty)]
COST_SEEDS = [s for s in range(100) if seeds_with_paths(1, 30, 30, 0.15, s % 2 == 1,
                                                        first=s) == [s]][:10]


@pytest.mark.parametrize("case", CASES)
def test_the_compiled_sweeps_give_the_python_loops_cells_on_occupancy_grids(case):
    blocked, path = random_case(*case)
    assert path is not None and len(path) >= 3  # seeds_with_paths chose it
    # the farthest nodes (what a plan passes) and the raw path itself (every step a node)
    for nodes in (critical_nodes(blocked, path, "farthest"), path):
        assert_same(blocked, nodes)
        assert_same(blocked, nodes, max_passes=1)  # a pass limit stops both alike


def test_the_cases_above_do_move_nodes_off_the_raw_path():
    """The cases are not trivial: theta moves nodes off the raw path on most of them (a
    reference that only drops nodes would not check the cut, slide and flip)."""
    off = 0
    for case in CASES:
        blocked, path = random_case(*case)
        if path is None or len(path) < 3:
            continue
        out = sp.theta_pull(blocked, critical_nodes(blocked, path, "farthest"))
        off += not set(map(tuple, out.tolist())) <= set(map(tuple, path.tolist()))
    assert off >= len(CASES) // 3, off


@pytest.mark.parametrize("seed", COST_SEEDS)
@pytest.mark.parametrize("layout", ["float", "coded", "equal", "ones"])
def test_the_compiled_sweeps_give_the_python_loops_cells_on_cost_grids(seed, layout):
    blocked, path = random_case(seed, 30, 30, 0.15, seed % 2 == 1)
    assert path is not None and len(path) >= 3  # COST_SEEDS chose it
    rng = np.random.default_rng(seed)
    cost = {"float": lambda: 1.0 + 3.0 * rng.random(blocked.shape) ** 3,
            "coded": lambda: coded(rng, blocked.shape, 4.0),
            "equal": lambda: np.full(blocked.shape, 2.5),  # every cost ties
            "ones": lambda: np.ones(blocked.shape)}[layout]()
    for nodes in (critical_nodes(blocked, path, "farthest", cost=cost), path):
        assert_same(blocked, nodes, cost=cost)
    if layout == "ones":  # a grid of ones is the plain problem
        assert sp.theta_pull(blocked, path, cost=cost).tolist() == \
            sp.theta_pull(blocked, path).tolist()


@pytest.mark.parametrize("cost", [None, "float"])
def test_hostile_polylines(cost):
    rng = np.random.default_rng(3)
    blocked = np.zeros((12, 15), dtype=bool)
    blocked[4:8, 5:9] = True  # a block in the middle
    grid_cost = None if cost is None else 1.0 + rng.random(blocked.shape)
    # 2 nodes: returned as they are (also when they are far apart)
    two = np.array([[0, 0], [11, 14]])
    assert assert_same(blocked, two, grid_cost).tolist() == two.tolist()
    assert assert_same(blocked, two[:1], grid_cost).tolist() == [[0, 0]]
    assert assert_same(blocked, np.zeros((0, 2), dtype=np.int64), grid_cost).shape == (0, 2)
    # 3 nodes, a 2-cell step each
    assert_same(blocked, np.array([[0, 0], [0, 1], [1, 1]]), grid_cost)
    # along the map border: the top row, then down the right column, then along the bottom
    border = ([(0, c) for c in range(15)] + [(r, 14) for r in range(1, 12)]
              + [(11, c) for c in range(13, -1, -1)])
    assert_same(blocked, np.array(border), grid_cost)
    # around the block, hugging it: nodes on its border cells' neighbours
    ring = [(3, c) for c in range(4, 10)] + [(r, 9) for r in range(4, 9)] + \
        [(8, c) for c in range(8, 3, -1)]
    assert_same(blocked, np.array(ring), grid_cost)
    # repeated nodes (zero-length segments) and a back-and-forth
    assert_same(blocked, np.array([[0, 0], [0, 0], [0, 3], [0, 3], [2, 3], [0, 3], [0, 6]]),
                grid_cost)


def test_one_row_and_one_column_maps():
    for shape in ((1, 30), (30, 1)):
        blocked = np.zeros(shape, dtype=bool)
        line = np.array([(0, c) for c in range(30)]) if shape[0] == 1 else \
            np.array([(r, 0) for r in range(30)])
        out = assert_same(blocked, line)
        assert out.tolist() == [line[0].tolist(), line[-1].tolist()]
        assert_same(blocked, line, cost=np.full(shape, 3.0))


@pytest.mark.parametrize("seed", [1, 3, 8, 11])
def test_a_polyline_that_needs_more_room_than_the_first_arrays(monkeypatch, seed):
    """Corner cuts add nodes: with room for one node more at the start, the arrays grow in
    the middle of the sweeps (after some moves) and the result is still the reference's
    (the growth keeps the nodes and their dirty marks)."""
    blocked, path = random_case(seed, 40, 40, 0.2, True)
    nodes = critical_nodes(blocked, path, "farthest")
    want = theta_pull_reference(blocked, nodes)
    assert want.tolist() != nodes.tolist()  # the sweeps do move nodes here
    monkeypatch.setattr(sp, "_capacity", lambda n: n + 1)
    ends = []
    real = sp._theta_kernel

    def spy(*args):
        ends.append(real(*args))
        return ends[-1]

    monkeypatch.setattr(sp, "_theta_kernel", spy)
    assert sp.theta_pull(blocked, nodes).tolist() == want.tolist()
    assert sp._FULL in ends[1:], ends  # grown after a first run of moves


# ------------------------------------------------------------------------------------------
# The budget still stops it
# ------------------------------------------------------------------------------------------
def long_pull():
    rng = np.random.default_rng(11)
    blocked = rng.random((80, 80)) < 0.12
    blocked[0, 0] = blocked[79, 79] = False
    path = None
    while path is None:
        path = dfs_path(blocked, (0, 0), (79, 79), rng)
        if path is None:
            blocked[rng.integers(80), rng.integers(80)] = False
    return blocked, path


def test_a_spent_budget_stops_the_compiled_sweeps_between_runs():
    blocked, path = long_pull()
    polls = []

    def stop_at(n):
        def flag() -> bool:
            polls.append(1)
            return len(polls) >= n
        return flag

    # never stopped: polled more than once (the sweeps run in bounded runs), same result
    never = sp.theta_pull(blocked, path, budget=Budget(None, stop_at(10 ** 9)))
    assert never.tolist() == theta_pull_reference(blocked, path).tolist()
    total = len(polls)
    assert total >= 5, total
    # stopped at the 4th poll: it raises there, naming the stage, and runs no further
    polls.clear()
    with pytest.raises(PlanInterrupted) as info:
        sp.theta_pull(blocked, path, budget=Budget(None, stop_at(4)), stage="s")
    assert len(polls) == 4
    assert info.value.status == "cancelled" and info.value.stage == "s"
    # a deadline already past stops it before any work
    with pytest.raises(PlanInterrupted) as info:
        sp.theta_pull(blocked, path, budget=Budget(0.0))
    assert info.value.status == "timeout" and info.value.stage == "string pulling"


def test_each_run_of_the_sweeps_is_bounded():
    """A run examines at most MAX_EXAMS nodes before it returns to poll: the kernel called
    directly with a limit of 3 examinations stops after 3 and resumes where it stopped."""
    blocked, path = long_pull()
    n = len(path)
    pts = np.zeros((2 * n + 16, 2), dtype=np.int64)
    pts[:n] = path
    dirty = np.zeros(len(pts), dtype=bool)
    dirty[:n] = True
    state = np.array([n, 0, 0, 200 * n + 1000], dtype=np.int64)
    runs = 0
    while True:
        before = state[3]
        done = sp._theta_kernel(blocked, False, sp._NO_COST, pts, dirty, state, 100, 3)
        runs += 1
        assert before - state[3] <= 3  # at most 3 examinations, so at most 3 moves
        if done == sp._DONE:
            break
        assert done == sp._PAUSED
    assert runs > 10
    assert pts[:state[0]].tolist() == theta_pull_reference(blocked, path).tolist()


# ------------------------------------------------------------------------------------------
# The kernels under the critical node passes
# ------------------------------------------------------------------------------------------
def weighted_length_reference(cost, r0, c0, r1, c1) -> float:
    """The weighted length as the kernel computed it before (main faddf20), in Python: both
    crossing parameters every step, the piece's cell from its midpoint."""
    dr, dc = float(r1 - r0), float(c1 - c0)
    length = math.sqrt(dr * dr + dc * dc)
    if length == 0.0:
        return 0.0
    nr, nc = abs(r1 - r0), abs(c1 - c0)
    total, t_prev, i, j = 0.0, 0.0, 1, 1
    while True:
        tr = (2.0 * i - 1.0) / (2.0 * nr) if i <= nr else 2.0
        tc = (2.0 * j - 1.0) / (2.0 * nc) if j <= nc else 2.0
        if i <= nr and (j > nc or (2 * i - 1) * nc <= (2 * j - 1) * nr):
            t = tr
            if j <= nc and (2 * i - 1) * nc == (2 * j - 1) * nr:
                j += 1
            i += 1
        elif j <= nc:
            t = tc
            j += 1
        else:
            t = 1.0
        tm = 0.5 * (t_prev + min(t, 1.0))
        rr = int(math.floor(r0 + 0.5 + tm * dr))
        cc = int(math.floor(c0 + 0.5 + tm * dc))
        m = cost[rr, cc] if not isinstance(cost, tuple) else cost[1][cost[0][rr, cc]]
        total += (min(t, 1.0) - t_prev) * length * m
        t_prev = min(t, 1.0)
        if t_prev >= 1.0:
            return total


def segments(rng, h, w, n):
    """Random segments, a share of them axis-parallel, diagonal, steep 2:1 and 1:3, or
    zero-length: the crossings' special cases (vertices, one axis only)."""
    s = rng.integers(0, [h, w, h, w], size=(n, 4))
    q = n // 8
    d = rng.integers(-9, 10, size=q)
    s[:q, 2] = s[:q, 0]
    s[q:2 * q, 3] = s[q:2 * q, 1]
    s[2 * q:3 * q, 2:] = np.clip(s[2 * q:3 * q, :2] + np.stack([d, d], 1), 0, [h - 1, w - 1])
    s[3 * q:4 * q, 2:] = np.clip(s[3 * q:4 * q, :2] + np.stack([d, -d], 1), 0, [h - 1, w - 1])
    s[4 * q:5 * q, 2:] = np.clip(s[4 * q:5 * q, :2] + np.stack([2 * d, d], 1), 0,
                                 [h - 1, w - 1])
    s[5 * q:6 * q, 2:] = np.clip(s[5 * q:6 * q, :2] + np.stack([-d, 3 * d], 1), 0,
                                 [h - 1, w - 1])
    s[6 * q:6 * q + q // 4, 2:] = s[6 * q:6 * q + q // 4, :2]
    return s


@pytest.mark.parametrize("shape", [(20, 31), (1, 40), (40, 1), (7, 7)])
def test_the_weighted_length_is_the_previous_kernels_bit_for_bit(shape):
    rng = np.random.default_rng(sum(shape))
    floats = 1.0 + 3.0 * rng.random(shape)
    grid = coded(rng, shape, 3.0)
    for cost, ref_cost in ((floats, floats), (grid, (grid.codes, grid.table))):
        for r0, c0, r1, c1 in segments(rng, *shape, 800).tolist():
            want = weighted_length_reference(ref_cost, r0, c0, r1, c1)
            assert _weighted_length_kernel(cost, r0, c0, r1, c1) == want  # the same float
            # within a limit: the whole sum when it is within, else a partial sum above it
            assert weighted_length_within(cost, r0, c0, r1, c1, want) == want
            if want > 0:
                part = weighted_length_within(cost, r0, c0, r1, c1, 0.5 * want)
                assert 0.5 * want < part <= want


def test_the_walk_says_where_it_is_blocked_and_meets_square_is_the_supercover():
    rng = np.random.default_rng(8)
    blocked = rng.random((25, 25)) < 0.1
    for r0, c0, r1, c1 in segments(rng, 25, 25, 1500).tolist():
        cover = set(map(tuple, exact_touched((r0, c0), (r1, c1)).tolist()))
        k, br, bc = walk_to_block(blocked, r0, c0, r1, c1)
        assert k == walk(blocked, r0, c0, r1, c1)
        assert (k > 0) == (not any(blocked[c] for c in cover))
        if k < 0:
            assert blocked[br, bc] and (br, bc) in cover
        for xr in range(min(r0, r1) - 1, max(r0, r1) + 2):
            for xc in range(min(c0, c1) - 1, max(c0, c1) + 2):
                assert meets_square(r0, c0, r1, c1, xr, xc) == ((xr, xc) in cover)


def test_free_within_is_the_walk_and_the_weighted_length_in_one():
    rng = np.random.default_rng(13)
    blocked = rng.random((30, 26)) < 0.06
    cost = 1.0 + 2.0 * rng.random(blocked.shape)
    seen = set()
    for r0, c0, r1, c1 in segments(rng, 30, 26, 3000).tolist():
        free = walk(blocked, r0, c0, r1, c1) > 0
        w = _weighted_length_kernel(cost, r0, c0, r1, c1)
        for limit in (w, w * (1 - 1e-12), 0.5 * w, 1.2 * w):
            k, br, bc = free_within(blocked, cost, r0, c0, r1, c1, limit)
            assert (k > 0) == (free and w <= limit)
            if k < 0:  # blocked: where the walk stops
                assert walk_to_block(blocked, r0, c0, r1, c1) == (k, br, bc)
            if k == 0:
                assert w > limit
            seen.add(int(np.sign(k)))
    assert seen == {-1, 0, 1}
