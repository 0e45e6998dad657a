"""Planner.plan_through: one trajectory through several goals, without stopping at them."""
from __future__ import annotations

import numpy as np
import pytest

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.planner import Planner, PlannerConfig

RES = 0.05


def walled() -> GridMap:
    data = np.zeros((60, 80), np.int8)
    data[20:40, 30:34] = 100  # a block in the middle
    return GridMap(width=80, height=60, resolution=RES, origin_x=0.0, origin_y=0.0, data=data)


START = (0.3, 0.3, 0.0)
GOALS = [(1.0, 2.5, 0.0), (3.5, 2.5, 0.0), (3.5, 0.5, 1.0)]


def test_one_trajectory_through_every_goal_at_speed():
    grid = walled()
    res = Planner(PlannerConfig()).plan_through(grid, START, GOALS)
    assert res.ok, res.message
    traj = res.trajectory
    pos = np.column_stack([traj.x, traj.y])
    speed = np.hypot(traj.vx, traj.vy)
    for g in GOALS[:-1]:
        d = np.hypot(*(pos - g[:2]).T)
        i = int(np.argmin(d))
        assert d[i] <= RES  # through the goal's cell centre: within a cell
        assert speed[i] > 0.05  # and not at rest there
    assert np.hypot(*(pos[-1] - GOALS[-1][:2])) <= RES
    assert speed[0] < 1e-9 and speed[-1] < 1e-9
    assert (speed[1:-1] > 0).all()  # at rest only at the start and the last goal
    assert res.metrics["legs"] == 3
    assert abs(res.smoothed[-1, 2] - GOALS[-1][2]) < 1e-9  # the last goal's heading
    assert np.hypot(*np.diff(res.smoothed[:, :2], axis=0).T).max() <= RES + 1e-9


@pytest.mark.parametrize("bad, status", [((1.6, 1.5), "goal_occupied"),
                                         ((9.6, 1.5), "goal_outside_map")])
def test_a_failing_leg_ends_the_plan_and_is_named(bad, status):
    res = Planner(PlannerConfig()).plan_through(walled(), START, [GOALS[0], bad, GOALS[2]])
    assert res.status == status
    assert res.message.startswith("leg 2 of 3") and res.metrics["failed_leg"] == 2


def test_no_goals_and_the_one_time_limit():
    planner = Planner(PlannerConfig())
    assert planner.plan_through(walled(), START, []).status == "invalid_input"
    res = planner.plan_through(walled(), START, GOALS, config=PlannerConfig(time_limit_s=1e-6))
    assert res.status == "timeout"
