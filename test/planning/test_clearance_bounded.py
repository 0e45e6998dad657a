"""The ``min_clearance_m`` metric is bounded by the map's real neighbourhood and polls the
plan's budget (issue 25 item 3: its ring scan visited rings outside the map, O(d^2) on
elongated maps, and polled nothing: a 2.5 m plan with a 1 s limit ended ``ok`` after 3.0 s on
40 x 50000 and 12.3 s on 1 x 100000)."""
from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from biastar_ms_ros.planning import clearance
from biastar_ms_ros.planning.budget import Budget, PlanInterrupted
from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.planner import Planner, PlannerConfig


def strip(h: int, w: int, obstacle: tuple[int, int] | None = None) -> GridMap:
    data = np.zeros((h, w), np.int8)
    if obstacle is not None:
        data[obstacle] = 100
    return GridMap(width=w, height=h, resolution=0.05, data=data)


def test_a_ring_visits_only_its_part_inside_the_map():
    occ = np.zeros((1, 100000), np.bool_)
    best, work = clearance._ring_min_d2(occ, 0, 50000, 40000, 0.0, -1)
    assert best == -1 and work <= 2  # the two cells (0, 50000 -+ 40000), not 8 x 40000
    occ = np.zeros((40, 50000), np.bool_)
    best, work = clearance._ring_min_d2(occ, 20, 25000, 10000, 0.0, -1)
    assert work <= 2 * 40  # two columns of 40 cells at most
    occ[0, 35000] = True
    assert clearance._ring_min_d2(occ, 20, 25000, 10000, 0.0, -1)[0] == 10000 ** 2 + 20 ** 2


@pytest.mark.parametrize("shape, obstacle", [((1, 100000), None), ((1, 100000), (0, 99990)),
                                             ((40, 50000), (0, 49990)), ((7, 9), (3, 4)),
                                             ((30, 3), (29, 0))])
def test_min_clearance_is_exact_on_elongated_maps(shape, obstacle):
    grid = strip(*shape, obstacle=obstacle)
    occ = grid.data >= 65
    h, w = shape
    cells = np.array([[h // 2, c] for c in range(min(w, 60))])
    xy = grid.cells_to_world(cells)
    got = clearance.min_clearance_m(grid, occ, xy)
    if obstacle is None:
        assert got == math.inf
    else:
        d = np.hypot(cells[:, 0] - obstacle[0], cells[:, 1] - obstacle[1]).min()
        assert got == pytest.approx(d * grid.resolution, rel=1e-12)


def test_min_clearance_polls_the_budget_while_it_scans():
    grid = strip(40, 50000, obstacle=(0, 49999))
    occ = grid.data >= 65
    xy = grid.cells_to_world([(20, 5)])
    polls = []

    def cancel() -> bool:  # true from the third poll on: stops inside the first point's scan
        polls.append(1)
        return len(polls) >= 3

    with pytest.raises(PlanInterrupted) as info:
        clearance.min_clearance_m(grid, occ, xy, budget=Budget(None, cancel))
    assert info.value.status == "cancelled" and info.value.stage == "metrics"
    assert len(polls) == 3
    # Resumed across the polls, the scan finds the exact value.
    assert clearance.min_clearance_m(grid, occ, xy, budget=Budget(None, lambda: False)) == \
        pytest.approx(math.hypot(20, 49994) * 0.05)


def test_a_plan_is_cancelled_during_the_clearance_metric(monkeypatch):
    """The plan's budget reaches the metric: cancelled there, the plan says so and returns
    no trajectory."""
    grid = strip(40, 50000, obstacle=(0, 49999))
    entered = threading.Event()
    real = clearance.min_clearance_m

    def spy(*args, **kwargs):
        entered.set()
        return real(*args, **kwargs)

    monkeypatch.setattr(clearance, "min_clearance_m", spy)
    planner = Planner(PlannerConfig(robot_radius_m=0.0, smoother="none", time_limit_s=30.0))
    res = planner.plan(grid, grid.cell_to_world(20, 10), grid.cell_to_world(20, 60),
                       cancel=entered.is_set)
    assert entered.is_set()
    assert res.status == "cancelled" and "metrics" in res.message, res.message
    assert res.trajectory is None and len(res.smoothed) == 0
