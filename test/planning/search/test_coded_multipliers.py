"""Coded cost multipliers (issue 25 item 6): a cost grid of at most 256 distinct values is
kept as 1 byte per padded cell into a float64 table, and every search and stage-2 result is
bit-identical to the float64 layout; more distinct values keep the float64 layout."""
from __future__ import annotations

import numpy as np
import pytest

from biastar_ms_ros.planning import critical_nodes as cn
from biastar_ms_ros.planning.costmap import cost_layers
from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.multipliers import Coded, is_coded
from biastar_ms_ros.planning.search import SearchGrid, search
from biastar_ms_ros.planning.visibility import weighted_length


def _grid(seed: int, n: int = 48, levels: int = 7):
    rng = np.random.default_rng(seed)
    blocked = rng.random((n, n)) < 0.22
    blocked[0, 0] = blocked[-1, -1] = False
    cost = 1.0 + rng.integers(0, levels, size=(n, n)) * 0.37
    return blocked, cost


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("algorithm", ["astar", "bidirectional", "optimized"])
def test_coded_and_float_grids_give_bit_identical_searches(seed: int, algorithm: str) -> None:
    blocked, cost = _grid(seed)
    coded = SearchGrid(blocked, cost=cost)
    flt = SearchGrid(blocked, cost=cost, coded=False)
    assert is_coded(coded.mult) and not is_coded(flt.mult)
    assert coded.mult.codes.nbytes == coded.size  # 1 B per padded cell (float: 8)
    assert np.array_equal(coded.multiplier_grid(), flt.multiplier_grid())
    assert coded.max_mult == flt.max_mult == float(cost[~blocked].max())
    n = blocked.shape[0] - 1
    for kw in (dict(), dict(heuristic="weighted", weight=1.5), dict(landmarks=2)):
        a = search(coded, (0, 0), (n, n), algorithm=algorithm, **kw)
        b = search(flt, (0, 0), (n, n), algorithm=algorithm, **kw)
        assert a.status == b.status
        if a.status == "ok":
            assert a.cost == b.cost and np.array_equal(a.path, b.path)
        assert a.expanded == b.expanded
        if a.status == "ok":
            for method in cn.METHODS:
                assert np.array_equal(cn.critical_nodes(blocked, a.path, method, cost=coded.cost),
                                      cn.critical_nodes(blocked, a.path, method, cost=cost))


def test_more_than_256_distinct_values_keep_the_float_layout() -> None:
    rng = np.random.default_rng(3)
    blocked = np.zeros((20, 20), dtype=bool)
    cost = 1.0 + rng.random((20, 20))  # 400 distinct values
    sg = SearchGrid(blocked, cost=cost)
    assert not is_coded(sg.mult) and sg.mult.dtype == np.float64
    cost[:] = 1.0 + np.arange(400).reshape(20, 20) % 256 / 7.0  # exactly 256, one of them 1.0
    sg = SearchGrid(blocked, cost=cost)
    assert is_coded(sg.mult)
    assert np.array_equal(sg.multiplier_grid(), cost)
    cost[0, 0] = 99.5  # a 257th value
    assert not is_coded(SearchGrid(blocked, cost=cost).mult)


def test_a_costmap_is_coded_from_its_own_cells() -> None:
    rng = np.random.default_rng(8)
    data = rng.integers(-1, 101, size=(30, 40)).astype(np.int8)
    grid = GridMap(width=40, height=30, resolution=0.05, data=data)
    layers = cost_layers(grid, 99, 2.0, unknown_is_obstacle=False)
    assert np.shares_memory(layers.codes, grid.data)  # no copy, no float64 grid
    assert layers.table.shape == (256,)
    mult = layers.multiplier
    want = np.where(layers.blocked | (data < 0), 1.0, 1.0 + 2.0 * data / 100.0)
    assert np.array_equal(mult, want)
    sg = SearchGrid(layers.blocked, cost=layers.coded)
    assert np.array_equal(sg.multiplier_grid(), want)
    assert np.array_equal(sg.multiplier_grid(),
                          SearchGrid(layers.blocked, cost=mult, coded=False).multiplier_grid())


def test_coded_input_is_validated() -> None:
    blocked = np.zeros((3, 4), dtype=bool)
    table = np.ones(256)
    with pytest.raises(ValueError, match="uint8"):
        SearchGrid(blocked, cost=Coded(np.zeros((3, 4), np.int16), table))
    with pytest.raises(ValueError, match="shape"):
        SearchGrid(blocked, cost=Coded(np.zeros((4, 3), np.uint8), table))
    with pytest.raises(ValueError, match=r"\(256,\)"):
        SearchGrid(blocked, cost=Coded(np.zeros((3, 4), np.uint8), np.ones(10)))
    bad = table.copy()
    bad[7] = 0.5
    with pytest.raises(ValueError, match="finite and >= 1"):
        SearchGrid(blocked, cost=Coded(np.zeros((3, 4), np.uint8), bad))
    with pytest.raises(ValueError, match="entry 1.0"):
        SearchGrid(blocked, cost=Coded(np.zeros((3, 4), np.uint8), np.full(256, 2.0)))


def test_weighted_length_reads_a_coded_grid() -> None:
    codes = np.array([[0, 1, 2], [2, 1, 0]], dtype=np.uint8)
    table = np.ones(256)
    table[1], table[2] = 2.5, 4.0
    coded = Coded(codes, table)
    for a, b in (((0, 0), (1, 2)), ((0, 1), (1, 1)), ((1, 0), (0, 2))):
        assert weighted_length(coded, a, b) == weighted_length(table[codes], a, b)
