"""The planner's preparation cache (issue 25 item 2, issue 22 target 4): keyed on content,
never recycled under a holder, bounded by the plan's budget, never evicting a newer map.

Slow preparations are simulated by holding ``planner._build`` on an event for one map, so
the tests assert what happens while a build runs, never how long it takes.
"""
from __future__ import annotations

import dataclasses
import threading

import numpy as np
import pytest

from biastar_ms_ros.planning import planner as planner_mod
from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.map_key import map_key, same_map
from biastar_ms_ros.planning.planner import Planner, PlannerConfig


def open_map(size: int = 40, wall_col: int | None = None) -> GridMap:
    data = np.zeros((size, size), np.int8)
    if wall_col is not None:
        data[:, wall_col] = 100
    return GridMap(width=size, height=size, resolution=0.05, data=data)


def republished(grid: GridMap) -> GridMap:
    """The same content in a new message (a new GridMap and a new array)."""
    return GridMap(width=grid.width, height=grid.height, resolution=grid.resolution,
                   origin_x=grid.origin_x, origin_y=grid.origin_y, origin_yaw=grid.origin_yaw,
                   data=np.array(grid.data), frame_id=grid.frame_id)


class HeldBuild:
    """Wraps ``planner._build``: a build of ``grid`` (by content) waits for :meth:`release`."""

    def __init__(self, monkeypatch, grid: GridMap) -> None:
        self.key = map_key(grid)
        self.started, self.go = threading.Event(), threading.Event()
        self.finished = threading.Event()  # a held build returned
        self.calls = 0
        real = planner_mod._build

        def build(g, *args, **kwargs):
            if map_key(g) != self.key:
                return real(g, *args, **kwargs)
            self.calls += 1
            self.started.set()
            assert self.go.wait(30.0), "the held build was never released"
            try:
                return real(g, *args, **kwargs)
            finally:
                self.finished.set()

        monkeypatch.setattr(planner_mod, "_build", build)

    def release(self) -> None:
        self.go.set()


def in_thread(fn, *args):
    out: list = []
    t = threading.Thread(target=lambda: out.append(fn(*args)), daemon=True)
    t.start()
    return t, out


CFG = dict(robot_radius_m=0.0, algorithm="astar", critical_method="none", smoother="none")


def test_map_key_is_content_and_geometry():
    a = open_map()
    assert map_key(a) == map_key(republished(a)) and same_map(a, republished(a))
    assert map_key(a) != map_key(open_map(wall_col=5))
    moved = GridMap(width=40, height=40, resolution=0.05, origin_x=0.05, data=np.array(a.data))
    assert map_key(a) != map_key(moved) and not same_map(a, moved)
    assert map_key(a) is map_key(a)  # computed once per map object


@pytest.mark.parametrize("map_kind", ["occupancy", "costmap"])
def test_an_identical_republished_map_keeps_its_preparation_and_landmarks(map_kind):
    """Issue 22 target 4: each republished message was a new cache key, so the landmark
    set-up started over for every goal (all plans 'timeout' on 2000 x 2000 with 0.3 s)."""
    planner = Planner(PlannerConfig(algorithm="balanced", map_kind=map_kind,
                                    robot_radius_m=0.0, smoother="none"))
    data = np.array(open_map(60, wall_col=30).data)
    data[50:, 30] = 0  # a gap at the bottom of the wall
    grid = GridMap(width=60, height=60, resolution=0.05, data=data)
    start, goal = grid.cell_to_world(5, 5), grid.cell_to_world(5, 55)
    first_inflated = planner.prepare(grid)
    first = planner.plan(grid, start, goal)
    assert first.ok and "landmarks" in first.times_ms  # the first plan pays the set-up
    for _ in range(3):
        copy = republished(grid)
        inflated = planner.prepare(copy)  # the node prepares every accepted map
        assert inflated.grid is copy
        assert inflated.blocked is first_inflated.blocked  # the same preparation
        res = planner.plan(copy, start, goal)
        assert res.ok and "landmarks" not in res.times_ms, res.times_ms
        assert np.array_equal(res.raw_cells, first.raw_cells)
    changed = np.array(data)
    changed[10, 10] = 100
    other = GridMap(width=60, height=60, resolution=0.05, data=changed)
    assert planner.prepare(other).blocked is not first_inflated.blocked
    assert planner.prepare(other).blocked[10, 10]


def test_a_plan_on_the_current_map_never_waits_for_the_next_maps_build(monkeypatch):
    """Issue 25 item 2: a plan that started while the next map was prepared waited for that
    build, then rebuilt its own (older) map and evicted the new one."""
    planner = Planner(PlannerConfig(**CFG))
    a, b = open_map(), open_map(wall_col=20)
    planner.prepare(a)
    held = HeldBuild(monkeypatch, b)
    t_prep, _ = in_thread(planner.prepare, b)  # the node's map callback
    assert held.started.wait(10.0)
    t_plan, out = in_thread(planner.plan, a, a.cell_to_world(1, 1), a.cell_to_world(1, 38))
    t_plan.join(10.0)
    assert not t_plan.is_alive(), "the plan on the current map waited for the other build"
    assert out[0].status == "ok"
    held.release()
    t_prep.join(10.0)
    assert planner.prepare(b).blocked[0, 20]  # the new map is current
    assert held.calls == 1


def test_a_plan_waiting_for_its_maps_preparation_keeps_its_budget(monkeypatch):
    """The preparation counts against the plan's limit and its cancel flag; the build goes
    on and the next plan on that map uses it (no second build)."""
    planner = Planner(PlannerConfig(time_limit_s=0.2, **CFG))
    a = open_map()
    held = HeldBuild(monkeypatch, a)
    res = planner.plan(a, a.cell_to_world(1, 1), a.cell_to_world(1, 38))
    assert res.status == "timeout" and "map preparation" in res.message, res.message
    assert held.started.is_set() and not held.finished.is_set()  # returned while held
    cancel = threading.Event()
    cancel.set()
    res = planner.plan(a, a.cell_to_world(1, 1), a.cell_to_world(1, 38), cancel=cancel)
    assert res.status == "cancelled" and "map preparation" in res.message, res.message
    held.release()
    # A plan with time to wait joins the build under way (or finds it cached): no sleep.
    patient = dataclasses.replace(planner.config, time_limit_s=60.0)
    assert planner.plan(a, a.cell_to_world(1, 1), a.cell_to_world(1, 38), config=patient).ok
    assert held.finished.is_set() and held.calls == 1  # one build, shared by the three plans


def test_a_plan_on_a_superseded_map_never_evicts_the_newer_one(monkeypatch):
    """A plan on the previous map after the new one was declared (the node's window between
    ``prepare(new)`` and its own map swap) plans on its map without evicting the new one."""
    planner = Planner(PlannerConfig(**CFG))
    old, new = open_map(), open_map(wall_col=20)
    planner.prepare(old)
    current = planner.prepare(new)
    res = planner.plan(old, old.cell_to_world(1, 1), old.cell_to_world(1, 38))
    assert res.ok  # planned on the old map's own cells (no wall)
    assert planner.prepare(new) is current or planner.prepare(new).blocked is current.blocked
    res = planner.plan(new, new.cell_to_world(1, 1), new.cell_to_world(1, 38))
    assert res.status == "no_path"


def test_plans_after_a_declared_map_on_another_map_reuse_its_preparation(monkeypatch):
    planner = Planner(PlannerConfig(**CFG))
    a, b = open_map(), open_map(wall_col=20)
    planner.prepare(b)
    calls = []
    real = planner_mod._build
    monkeypatch.setattr(planner_mod, "_build",
                        lambda g, *args, **kw: calls.append(1) or real(g, *args, **kw))
    for _ in range(3):
        assert planner.plan(a, a.cell_to_world(1, 1), a.cell_to_world(1, 38)).ok
        assert planner.plan(b, b.cell_to_world(1, 1), b.cell_to_world(1, 38)).status == "no_path"
    assert len(calls) == 1  # a: built once, kept beside the declared b
