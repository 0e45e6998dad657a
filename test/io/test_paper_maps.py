"""The seeded paper-style maps and the bundled demo map."""
from __future__ import annotations

import numpy as np
import pytest

from biastar_ms_ros.planning.inflation import inflate
from biastar_ms_ros.io import load_map_server_yaml
from biastar_ms_ros.io.paper_maps import (DEMO_CLEARANCE_CELLS, DEMO_MAP_YAML, PAPER_SIZES,
                                                demo_map, demo_scenario, paper_endpoints,
                                                paper_scenario, paper_style_map)
from biastar_ms_ros.planning.planner import Planner, PlannerConfig


@pytest.mark.parametrize("size", PAPER_SIZES)
def test_paper_scenarios_are_solvable_with_a_one_cell_radius(size):
    grid, start, goal = paper_scenario(size)
    assert (grid.width, grid.height, grid.resolution) == (size, size, 1.0)
    assert set(np.unique(grid.data)) <= {0, 100}
    inner = grid.data[1:-1, 1:-1] == 100
    assert 0.12 <= inner.mean() <= 0.3  # blocks of a paper-like density
    assert (grid.data[0] == 100).all() and (grid.data[:, -1] == 100).all()  # border wall
    s, g = paper_endpoints(size)
    assert grid.world_to_cell(*start) == s and grid.world_to_cell(*goal) == g
    assert s[0] < size / 4 and g[0] > 3 * size / 4  # opposite corners
    inflated = inflate(grid, grid.resolution)
    assert inflated.reachable(s, g)
    result = Planner(PlannerConfig(robot_radius_m=grid.resolution)).plan(grid, start, goal)
    assert result.status == "ok", result.message


def test_same_seed_same_map_other_seed_other_map():
    a = paper_style_map(60, seed=3)
    assert np.array_equal(a.data, paper_style_map(60, seed=3).data)
    assert not np.array_equal(a.data, paper_style_map(60, seed=4).data)
    b = paper_style_map(60, seed=3, resolution=0.05, origin=(1.0, 2.0), border=False)
    assert (b.resolution, b.origin_x, b.origin_y) == (0.05, 1.0, 2.0)
    assert not (b.data[0] == 100).all()


def test_bad_arguments():
    with pytest.raises(ValueError):
        paper_style_map(5)
    with pytest.raises(ValueError):
        paper_style_map(40, density=0.9)


def test_bundled_demo_map_is_the_generated_one():
    loaded = load_map_server_yaml(DEMO_MAP_YAML)
    generated = demo_map()
    assert np.array_equal(loaded.data, generated.data)
    assert (loaded.resolution, loaded.origin_x, loaded.origin_y) == \
        (generated.resolution, generated.origin_x, generated.origin_y)
    grid, start, goal = demo_scenario()
    inflated = inflate(grid, DEMO_CLEARANCE_CELLS * grid.resolution)  # the node's 0.2 m default
    assert inflated.reachable(grid.world_to_cell(*start[:2]), grid.world_to_cell(*goal[:2]))
