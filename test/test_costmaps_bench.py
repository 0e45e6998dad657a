"""The ``costmaps`` section (issue 22): its records agree with their definitions.

A tiny seeded warehouse, two pairs: A* is the reference of every ratio (1 for itself), the
cost-aware configurations keep their proved cost bounds against A* (the optimum), the target
rows are computed from the summaries, and the figure is written.  How good a configuration
is, is what the benchmark measures, not what this checks.
"""
from __future__ import annotations

import math

import pytest

from biastar_ms_ros.bench import costmaps
from biastar_ms_ros.planning.planner import BOUNDED_PRESET, COSTMAP_DEFAULT

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def tiny():
    grid = costmaps.warehouse_map(260, 200, seed=1)
    return costmaps.run_map("tiny", grid, 2, seed=0, min_distance_m=2.0, keep_paths=True)


def test_warehouse_is_seeded_and_walled():
    a, b = costmaps.warehouse_map(300, 240, seed=3), costmaps.warehouse_map(300, 240, seed=3)
    assert (a.data == b.data).all() and a.resolution == 0.03
    assert (a.data[0] == 100).all() and (a.data[:, -1] == 100).all()
    assert 0.05 < (a.data == 100).mean() < 0.6


def test_ratios_are_against_astar_and_bounds_hold(tiny):
    assert tiny.n_pairs == 2
    for mode in ("occupancy", "costmap"):
        s = costmaps.summarise(tiny, mode, "astar")
        assert s["ok"] == 2 and s["cost"] == 1.0 and s["expansions"] == 1.0
        b = costmaps.summarise(tiny, mode, "bounded")
        assert 1.0 - 1e-9 <= b["cost"] <= b["cost_worst"] <= BOUNDED_PRESET["weight"] + 1e-9
    d = costmaps.summarise(tiny, "costmap", "auto")
    assert 1.0 - 1e-9 <= d["cost_worst"] <= COSTMAP_DEFAULT["weight"] + 1e-9
    assert "auto" not in tiny.records["occupancy"]  # auto is optimized there


def test_targets_are_computed_from_the_summaries(tiny):
    rows = costmaps.targets(tiny)
    assert len(rows) == 5
    b = costmaps.summarise(tiny, "costmap", "bounded")
    assert rows[0][1] == (b["cost"] <= costmaps.T1_COST_MEDIAN)
    assert rows[2][1] == (b["expansions"] <= costmaps.T1_EXPANSIONS)
    d_cost = costmaps.summarise(tiny, "costmap", "auto")["clr_median"]
    d_occ = costmaps.summarise(tiny, "occupancy", "optimized")["clr_median"]
    assert math.isfinite(d_cost) and rows[4][1] == (d_cost > d_occ)


def test_body_and_figure(tiny, tmp_path):
    fig = costmaps.figure(tiny, tmp_path / "f.png")
    assert fig is not None and fig.read_bytes()[:8] == PNG_MAGIC
    text = costmaps.body([tiny], fig)
    assert "### Targets" in text and "`bounded`" in text and "`auto`" in text
