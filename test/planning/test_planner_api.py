"""The planner API, status by status: ``Planner(PlannerConfig).plan(grid, start, goal)``.

Every expected cell below is worked out by hand on small maps (1 m cells, origin 0, so the
centre of cell ``(row, col)`` is ``(col + 0.5, row + 0.5)``), never with the planner's own
helpers. docs/robustness.md (status table) names these tests.
"""
from __future__ import annotations

import dataclasses
import math
import threading

import numpy as np
import pytest
from fake_clock import fake_clock

from biastar_ms_ros.planning import search as search_pkg
from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.planner import ALGORITHMS, STATUSES, Planner, PlannerConfig
from biastar_ms_ros.planning.smoothing.backend import QpBackend, using_backend


def grid_of(rows: list[str], resolution: float = 1.0) -> GridMap:
    """Rows as text, top line = row 0 (``#`` obstacle, ``.`` free)."""
    data = np.array([[100 if ch == "#" else 0 for ch in row] for row in rows], dtype=np.int8)
    return GridMap(width=data.shape[1], height=data.shape[0], resolution=resolution, data=data)


def centre(row: int, col: int) -> tuple[float, float]:
    return (col + 0.5, row + 0.5)


def plan(grid, start, goal, **cfg):
    cfg.setdefault("robot_radius_m", 0.0)
    cfg.setdefault("smoother", "none")
    return Planner(PlannerConfig(**cfg)).plan(grid, start, goal)


# A wall two cells thick (cols 3-4) splits the map: left component cols 0-2, right 5-8.
SPLIT = grid_of(["...##....",
                 "...##....",
                 "...##....",
                 "...##....",
                 "...##...."])
# Two obstacle blocks in an open map: rows 3-5 x cols 4-5 and rows 3-5 x cols 7-8.
BLOCKS = grid_of(["..........",
                  "..........",
                  "..........",
                  "....##.##.",
                  "....##.##.",
                  "....##.##.",
                  "..........",
                  ".........."])


# ===================================================================== occupied endpoints
def test_occupied_start_moves_to_the_nearest_free_cell_within_tolerance():
    # Start in cell (4, 4) of the left block: (4, 3) is 1 cell away, every other free cell
    # at least 2 (the block is 3 rows high, (4, 6) lies beyond col 5).
    res = plan(BLOCKS, centre(4, 4), centre(0, 0), tolerance_m=1.0)
    assert res.status == "ok", res.message
    assert res.start_cell == (4, 3) and res.goal_cell == (0, 0)
    assert tuple(res.raw_cells[0]) == (4, 3) and tuple(res.raw_cells[-1]) == (0, 0)


def test_occupied_start_is_not_moved_beyond_the_tolerance():
    res = plan(BLOCKS, centre(4, 4), centre(0, 0), tolerance_m=0.99)
    assert res.status == "start_occupied"
    assert "(4, 4)" in res.message and "0.99 m" in res.message
    assert len(res.raw_cells) == 0
    assert plan(BLOCKS, centre(4, 4), centre(0, 0)).status == "start_occupied"  # default 0


def test_occupied_goal_moves_within_tolerance_and_not_beyond():
    # Goal in (4, 8) of the right block: (4, 9) is 1 away, (4, 6) 2, (2, 8) 2.
    ok = plan(BLOCKS, centre(0, 0), centre(4, 8), tolerance_m=1.0)
    assert ok.status == "ok" and ok.goal_cell == (4, 9) and ok.start_cell == (0, 0)
    assert tuple(ok.raw_cells[-1]) == (4, 9)
    far = plan(BLOCKS, centre(0, 0), centre(4, 8), tolerance_m=0.5)
    assert far.status == "goal_occupied" and "(4, 8)" in far.message


def test_both_endpoints_occupied_move_within_tolerance():
    both = plan(BLOCKS, centre(4, 4), centre(4, 8), tolerance_m=1.0)
    assert both.status == "ok", both.message
    assert (both.start_cell, both.goal_cell) == ((4, 3), (4, 9))
    assert plan(BLOCKS, centre(4, 4), centre(4, 8), tolerance_m=0.5).status == "start_occupied"


def test_both_occupied_goal_cannot_move_far_enough():
    # Start (4, 4) moves 1 cell; goal (4, 5) (same block) needs 1 cell too: (4, 6).
    # Goal in the middle of a 3 x 2 block needs its own nearest cell within 1 m.
    res = plan(BLOCKS, centre(4, 4), centre(4, 7), tolerance_m=1.0)
    assert res.status == "ok" and res.goal_cell == (4, 6)
    deep = grid_of([".....", ".###.", ".###.", ".###.", "....."])
    res = plan(deep, centre(0, 0), centre(2, 2), tolerance_m=1.9)  # free cells 2 away
    assert res.status == "goal_occupied"
    assert plan(deep, centre(0, 0), centre(2, 2), tolerance_m=2.0).status == "ok"


def test_occupied_start_moves_only_into_the_goals_component():
    # Start in (2, 3): (2, 2) is 1 cell away but on the left of the wall, (2, 5) is 2 away on
    # the goal's side. The start must go to (2, 5), not to the nearer unreachable cell.
    res = plan(SPLIT, centre(2, 3), centre(2, 7), tolerance_m=2.0)
    assert res.status == "ok", res.message
    assert res.start_cell == (2, 5)
    # Within 1.5 m only the wrong side has a free cell.
    res = plan(SPLIT, centre(2, 3), centre(2, 7), tolerance_m=1.5)
    assert res.status == "start_occupied" and "reachable" in res.message


def test_occupied_goal_moves_only_into_the_starts_component():
    # Goal in (2, 4): (2, 5) is 1 away on the far side, (2, 2) 2 away on the start's side.
    res = plan(SPLIT, centre(2, 0), centre(2, 4), tolerance_m=2.0)
    assert res.status == "ok" and res.goal_cell == (2, 2)
    res = plan(SPLIT, centre(2, 0), centre(2, 4), tolerance_m=1.5)
    assert res.status == "goal_occupied" and "reachable" in res.message


def test_huge_tolerance_means_anywhere_on_the_map():
    # 1e308 m: no overflow; the nearest free cell of the goal's component is used.
    res = plan(BLOCKS, centre(4, 4), centre(0, 0), tolerance_m=1e308)
    assert res.status == "ok" and res.start_cell == (4, 3)


def test_tolerance_is_measured_in_metres_not_cells():
    fine = grid_of(["....##...."] * 3, resolution=0.1)
    # Cell (1, 4) (obstacle) -> (1, 3) is 0.1 m away, every other free cell 0.2 m or more.
    start = (4.5 * 0.1, 1.5 * 0.1)
    assert plan(fine, start, (0.05, 0.05), tolerance_m=0.1).start_cell == (1, 3)
    assert plan(fine, start, (0.05, 0.05), tolerance_m=0.09).status == "start_occupied"


# ===================================================================== invalid input
@pytest.mark.parametrize("start, goal, kwargs, fragment", [
    ((math.nan, 0.5), (2.5, 2.5), {}, "start pose is not finite"),
    ((0.5, 0.5), (2.5, math.inf), {}, "goal pose is not finite"),
    ((0.5, 0.5, math.nan), (2.5, 2.5), {}, "start pose is not finite"),
    ((0.5,), (2.5, 2.5), {}, "start pose is not finite"),
    (("a", 0.5), (2.5, 2.5), {}, "start pose is not finite"),
    (None, (2.5, 2.5), {}, "start pose is not finite"),
    ((0.5, 0.5), (2.5, 2.5), dict(tolerance_m=-0.1), "tolerance must be finite and >= 0"),
    ((0.5, 0.5), (2.5, 2.5), dict(tolerance_m=math.nan), "tolerance must be finite and >= 0"),
], ids=["start_nan", "goal_inf", "start_yaw_nan", "start_short", "start_text", "start_none",
        "tolerance_negative", "tolerance_nan"])
def test_invalid_input(start, goal, kwargs, fragment):
    res = Planner(PlannerConfig(robot_radius_m=0.0)).plan(BLOCKS, start, goal, **kwargs)
    assert res.status == "invalid_input" and fragment in res.message
    assert len(res.raw_cells) == 0 and res.trajectory is None


@pytest.mark.parametrize("start, goal, kwargs, status", [
    ((math.nan, 0.5), (2.5, 2.5), {}, "invalid_input"),
    ((0.5, 0.5), (2.5, 2.5), dict(tolerance_m=-0.1), "invalid_input"),
    ((0.5, 0.5), (10.0, 2.5), {}, "goal_outside_map"),
], ids=["start_nan", "tolerance_negative", "goal_outside"])
def test_a_bad_request_is_answered_as_such_before_the_map_is_prepared(start, goal, kwargs,
                                                                       status, monkeypatch):
    """The request's own checks come first: with cancel already set (or a spent budget) the
    answer is still the request's fault, never 'cancelled during map preparation' (which a
    slow preparation gave), and no preparation starts for it."""
    planner = Planner(PlannerConfig(robot_radius_m=0.0, time_limit_s=1e-9))
    acquired = []
    real = planner._acquire
    monkeypatch.setattr(planner, "_acquire", lambda *a, **k: acquired.append(1) or real(*a, **k))
    cancel = threading.Event()
    cancel.set()
    res = planner.plan(BLOCKS, start, goal, cancel=cancel, **kwargs)
    assert res.status == status, res.message
    assert acquired == []
    ok = planner.plan(BLOCKS, (0.5, 0.5), (2.5, 2.5), cancel=cancel)
    assert ok.status == "cancelled" and acquired == [1]  # a valid request does prepare


@pytest.mark.parametrize("grid", [None, "map.yaml", np.zeros((3, 3))], ids=["none", "str", "array"])
def test_no_map_is_invalid_input(grid):
    res = Planner().plan(grid, (0.5, 0.5), (1.5, 1.5))
    assert res.status == "invalid_input" and res.message == "no map"


def test_negative_tolerance_in_the_config_is_rejected_at_construction():
    with pytest.raises(ValueError, match=r"tolerance_m must be in \[0, 1.79769e\+308\], got -1.0"):
        Planner(PlannerConfig(tolerance_m=-1.0))


@pytest.mark.parametrize("weight", [math.inf, math.nan, 0.5, 1e300, 1e6 * (1 + 1e-9)])
def test_weight_out_of_range_is_rejected_at_construction(weight):
    with pytest.raises(ValueError, match="weight must be a finite number >= 1"):
        Planner(PlannerConfig(weight=weight, heuristic="weighted"))


# ===================================================================== outside / no path
@pytest.mark.parametrize("start, goal, status", [
    ((-0.5, 0.5), (2.5, 2.5), "start_outside_map"),
    ((0.5, 0.5), (10.0, 2.5), "goal_outside_map"),       # x == width: the far edge is out
    ((0.5, 0.5), (2.5, 8.0), "goal_outside_map"),        # y == height
    ((1e308, 0.5), (2.5, 2.5), "start_outside_map"),
])
def test_outside_the_map(start, goal, status):
    res = plan(BLOCKS, start, goal)
    assert res.status == status
    assert len(res.message) < 80  # 1e308 printed short, not as 309 digits
    assert ("1e+308" in res.message) == (start[0] == 1e308)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_a_wall_between_start_and_goal_is_no_path_for_every_algorithm(algorithm):
    res = plan(SPLIT, centre(2, 0), centre(2, 8), algorithm=algorithm)
    assert res.status == "no_path"
    assert res.message == "goal cell (2, 8) is not reachable from start cell (2, 0)"
    assert len(res.raw_cells) == 0


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_a_wall_with_a_gap_is_planned_through_the_gap(algorithm):
    gap = grid_of(["...##....", "...##....", ".........", "...##....", "...##...."])
    res = plan(gap, centre(0, 0), centre(0, 8), algorithm=algorithm)
    assert res.status == "ok"
    assert any(tuple(c) == (2, 3) for c in res.raw_cells)  # the only way through


def test_timeout_and_cancelled():
    big = GridMap(width=300, height=300, resolution=1.0)
    p = Planner(PlannerConfig(robot_radius_m=0.0, time_limit_s=1e-9, smoother="none"))
    assert p.plan(big, (0.5, 0.5), (299.5, 299.5)).status == "timeout"
    cancel = threading.Event()
    cancel.set()
    res = Planner(PlannerConfig(robot_radius_m=0.0)).plan(big, (0.5, 0.5), (299.5, 299.5),
                                                         cancel=cancel)
    assert res.status == "cancelled"


def test_every_status_is_documented():
    assert set(STATUSES) == {"ok", "start_outside_map", "goal_outside_map", "start_occupied",
                             "goal_occupied", "no_path", "timeout", "cancelled",
                             "invalid_input"}


# ===================================================================== the map cache
def test_a_map_cannot_be_changed_in_place():
    grid = grid_of(["....", "....", "...."])
    with pytest.raises(ValueError, match="read-only"):
        grid.data[1, :] = 100
    with pytest.raises(dataclasses.FrozenInstanceError):
        grid.resolution = 0.5  # type: ignore[misc]
    assert (grid.data == 0).all()


def test_a_map_does_not_share_the_callers_array():
    cells = np.zeros((3, 6), dtype=np.int8)
    grid = GridMap(width=6, height=3, resolution=1.0, data=cells)
    planner = Planner(PlannerConfig(robot_radius_m=0.0, smoother="none"))
    assert planner.plan(grid, centre(1, 0), centre(1, 5)).status == "ok"
    cells[:, 3] = 100  # the caller edits its own array: the map must not change under the cache
    assert (grid.data == 0).all()
    assert planner.plan(grid, centre(1, 0), centre(1, 5)).status == "ok"


def test_cache_after_a_map_edit_plans_on_the_new_map():
    open_map = grid_of(["......", "......", "......"])
    planner = Planner(PlannerConfig(robot_radius_m=0.0, smoother="none"))
    assert planner.plan(open_map, centre(1, 0), centre(1, 5)).status == "ok"
    walled = np.array(open_map.data)
    walled[:, 3] = 100
    edited = dataclasses.replace(open_map, data=walled)  # a changed map is a new GridMap
    res = planner.plan(edited, centre(1, 0), centre(1, 5))
    assert res.status == "no_path"  # not the cached open map
    fresh = Planner(PlannerConfig(robot_radius_m=0.0, smoother="none"))
    assert fresh.plan(edited, centre(1, 0), centre(1, 5)).status == "no_path"
    # ... and back: the first map is planned on again, with its own (open) cells.
    assert planner.plan(open_map, centre(1, 0), centre(1, 5)).status == "ok"
    assert planner.prepare(open_map).grid is open_map


# ===================================================================== the time limit of a QP
@dataclasses.dataclass
class TinyTimeLimit(QpBackend):
    """A backend that records the time limit each OSQP solve is told (what the plan has left)
    and hands OSQP ``tiny`` seconds instead: as if the deadline were that close, while the
    plan's own clock (polled between solves) is far from it."""

    told: list = dataclasses.field(default_factory=list)
    tiny: float = 1e-6

    def solve_time_limit_s(self):
        left = super().solve_time_limit_s()
        self.told.append(left)
        return None if left is None else min(left, self.tiny)


def long_corridor(cells: int) -> GridMap:
    """An empty 3 x ``cells`` map at 5 cm: with ``critical_method='none'`` the QP gets one
    control point per cell of the middle row."""
    return GridMap(width=cells, height=3, resolution=0.05, data=np.zeros((3, cells), np.int8))


@pytest.mark.parametrize("smoother", ["minimum_snap", "corridor"])
def test_a_qp_solve_stops_at_the_time_left_and_the_plan_says_timeout(smoother):
    grid = long_corridor(1500)
    config = PlannerConfig(robot_radius_m=0.0, critical_method="none", smoother=smoother,
                           time_limit_s=60.0, qp_solver="osqp")
    start, goal = (0.025, 0.075), (1500 * 0.05 - 0.025, 0.075)
    with using_backend(TinyTimeLimit()) as backend:
        res = Planner(config).plan(grid, start, goal)
    assert res.status == "timeout", res.message
    # the corridor's long paths take the banded solve, bounded by the same budget
    assert "during smoothing" in res.message and any(
        f"{who} stopped at its time limit" in res.message for who in ("OSQP", "banded corridor QP"))
    # The solve was told what was left of the plan's 60 s (not unbounded, not wall time).
    assert backend.told and all(t is not None and 0.0 < t <= 60.0 for t in backend.told)
    assert res.trajectory is None and len(res.smoothed) == 0


def test_a_qp_with_no_time_left_is_not_started_and_never_falls_back_to_kkt():
    from biastar_ms_ros.planning.budget import Budget, PlanInterrupted
    from biastar_ms_ros.planning.smoothing import SmoothingOptions, smooth_safe
    from biastar_ms_ros.planning.trajectory import Limits

    class Left(Budget):
        """A budget that is never spent by its clock but says ``left`` seconds are left."""

        def __init__(self, left):
            super().__init__(None, None)
            self.left = left

        def time_left(self):
            return self.left

    class NoKkt(QpBackend):
        def solve_kkt(self, problem, points, durations):
            raise AssertionError("the KKT fallback ran after a time limit")

    pts = np.column_stack((np.arange(400) * 0.05, np.zeros(400)))
    pts[1::2, 1] = 0.02  # a zigzag: not a trivial QP
    always_free = lambda xy: np.ones(len(xy), dtype=bool)  # noqa: E731
    for solver in ("banded", "osqp"):  # the default exact solve and OSQP
        for left in (0.0, -1.0, math.nan):
            with pytest.raises(PlanInterrupted, match="before a QP solve") as exc:
                smooth_safe(pts, Limits(), always_free, 0.025,
                            SmoothingOptions(solver=solver, backend=NoKkt(), budget=Left(left)))
            assert exc.value.status == "timeout" and exc.value.stage == "smoothing"
    with pytest.raises(PlanInterrupted, match="OSQP stopped at its time limit"):  # OSQP stops
        smooth_safe(pts, Limits(), always_free, 0.025,
                    SmoothingOptions(solver="osqp", backend=NoKkt(), budget=Left(1e-6)))
    with pytest.raises(PlanInterrupted):  # the exact KKT solve is not started either
        smooth_safe(pts, Limits(), always_free, 0.025,
                    SmoothingOptions(solver="kkt", budget=Left(0.0)))
    # unbounded, the same input is smoothed (so the raises above are the time limit's)
    for solver in ("banded", "osqp"):
        res = smooth_safe(pts, Limits(), always_free, 0.025,
                          SmoothingOptions(solver=solver, backend=NoKkt()))
        assert res.status == "ok" and res.fallback is None and res.solver_used == solver


# ===================================================================== landmark set-up
def blocks_grid(size: int = 200, seed: int = 3) -> GridMap:
    """A size x size map at 5 cm with 40 random 6 x 6 obstacle blocks and a free start
    corner (row 0..9, col 0..9) and goal corner."""
    rng = np.random.default_rng(seed)
    data = np.zeros((size, size), np.int8)
    for r, c in rng.integers(10, size - 16, size=(40, 2)):
        data[r:r + 6, c:c + 6] = 100
    return GridMap(width=size, height=size, resolution=0.05, data=data)


class PollCounter:
    """A cancel flag that fires on its ``n``-th poll (and after)."""

    def __init__(self, n: int) -> None:
        self.n, self.calls = n, 0

    def __call__(self) -> bool:
        self.calls += 1
        return self.calls >= self.n


def test_an_interrupted_landmark_set_up_is_resumed_to_the_same_table():
    from biastar_ms_ros.planning.budget import Budget, PlanInterrupted
    from biastar_ms_ros.planning.search import SearchGrid, landmark_distances, landmarks_ready
    blocked = np.asarray(blocks_grid().data) != 0
    fresh = landmark_distances(SearchGrid(blocked), 8).copy()
    sg = SearchGrid(blocked)
    progress = []
    # ~7 polls per Dijkstra here (9 of them with the seed pass; the polled chunks double
    # from 1024 expansions): 5 polls per call (15360 expansions) stop every Dijkstra of the
    # ~36000 free cells in the middle; it must resume there, or it never finishes.
    for _attempt in range(200):
        try:
            table = landmark_distances(sg, 8, Budget(None, PollCounter(5)))
            break
        except PlanInterrupted as exc:
            assert exc.status == "cancelled" and exc.stage == "landmark set-up"
            done = landmarks_ready(sg)
            assert str(exc) == (f"cancelled during landmark set-up ({done} of 8 landmarks "
                                "ready (kept: the next plan on this map resumes there))")
            assert not progress or done >= progress[-1]  # finished landmarks are kept
            progress.append(done)
    else:
        pytest.fail(f"the set-up made no progress: {progress}")
    assert len(progress) > 9  # more interruptions than Dijkstras: resumed mid-Dijkstra
    assert np.array_equal(table, fresh)  # the same placement and distances as in one go
    assert all(not ws.g.any() for ws in sg._pool)  # buffers reset after each interruption


def test_the_landmark_set_up_runs_within_the_plan_and_the_next_plan_resumes_it(monkeypatch):
    grid = blocks_grid()
    planner = Planner(PlannerConfig(robot_radius_m=0.0, landmarks=8, smoother="none"))
    planner.prepare(grid)  # a map's arrival: no landmark set-up (it would not be bounded)
    start, goal = (0.1, 0.1), (9.9, 9.9)
    res = planner.plan(grid, start, goal, cancel=lambda: True)
    assert res.status == "cancelled", res.message
    assert res.message.startswith("cancelled during landmark set-up (0 of 8 landmarks ready")
    res = planner.plan(grid, start, goal, cancel=PollCounter(20))
    assert res.status == "cancelled" and "during landmark set-up" in res.message
    done = int(res.message.split("(")[1].split(" of ")[0])
    assert 0 < done < 8, res.message
    clock = fake_clock(monkeypatch)
    real_setup = search_pkg.landmark_distances

    def late_setup(*args, **kwargs):  # the plan's clock is past its limit as the set-up starts
        clock.advance(3600.0)
        return real_setup(*args, **kwargs)

    monkeypatch.setattr(search_pkg, "landmark_distances", late_setup)
    res = planner.plan(grid, start, goal)
    assert res.status == "timeout", res.message
    monkeypatch.setattr(search_pkg, "landmark_distances", real_setup)
    assert res.message.startswith(f"time limit reached during landmark set-up ({done} of 8")
    res = planner.plan(grid, start, goal)
    assert res.status == "ok", res.message
    assert "landmarks" in res.times_ms  # this plan finished the set-up ...
    again = planner.plan(grid, start, goal)
    assert again.status == "ok" and "landmarks" not in again.times_ms  # ... once per map
    fresh = Planner(PlannerConfig(robot_radius_m=0.0, landmarks=8, smoother="none"))
    assert np.array_equal(fresh.plan(grid, start, goal).raw_cells, res.raw_cells)


# ===================================================================== warm-up and the time limit
def test_the_first_plan_warms_up_before_its_time_limit_starts(caplog, monkeypatch):
    """The warm-up (compiling the kernels: seconds on a cold numba cache) is not counted in
    the first plan's time limit: a warm-up longer than the limit still gives ``ok``. The
    warm-up moves the plan's clock by an hour (a fake clock: no sleep, no timing)."""
    calls = []
    clock = fake_clock(monkeypatch)

    def slow_warm_up() -> tuple[float, bool]:
        calls.append(clock())
        clock.advance(3600.0)
        return 1.5, True

    planner = Planner(PlannerConfig(robot_radius_m=0.0, smoother="none", time_limit_s=60.0),
                      warm_up=slow_warm_up)
    with caplog.at_level("INFO", logger="biastar_ms_ros.planning.planner"):
        res = planner.plan(SPLIT, centre(0, 0), centre(4, 2))
    assert res.status == "ok", res.message  # the hour of warm-up did not eat the 60 s limit
    assert res.times_ms["total"] < 60e3  # the plan's time starts after the warm-up
    assert res.times_ms["warm_up"] == pytest.approx(1500.0)
    assert any("compiled kernels ready in 1.50 s" in r.getMessage() for r in caplog.records)
    again = planner.plan(SPLIT, centre(0, 0), centre(4, 2))
    assert again.status == "ok" and "warm_up" not in again.times_ms and len(calls) == 1


def test_a_warm_up_that_did_nothing_or_failed_is_not_reported():
    for warm in (lambda: (0.7, False), lambda: 1 / 0):
        res = Planner(PlannerConfig(robot_radius_m=0.0, smoother="none"),
                      warm_up=warm).plan(SPLIT, centre(0, 0), centre(4, 2))
        assert res.status == "ok" and "warm_up" not in res.times_ms


@pytest.mark.parametrize("direct", [False, True], ids=["first_plan", "after_warm_up"])
def test_a_fresh_process_warms_up_once_outside_the_first_plans_limit(direct):
    """The real ensure_warm in a process of its own (numba's cache already filled by this
    suite's session warm-up, so it loads rather than compiles): the first plan reports the
    warm-up, the warm-up's own plans do not recurse into it, the second plan does not; after
    a direct ``warm_up()`` (as the benchmarks call it) no plan warms up again."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path as FsPath

    repo = FsPath(__file__).resolve().parents[2]
    code = (
        "import json, numpy as np\n"
        "from biastar_ms_ros.planning.grid import GridMap\n"
        "from biastar_ms_ros.planning.planner import Planner, PlannerConfig\n"
        "g = GridMap(width=20, height=20, resolution=0.05, data=np.zeros((20, 20), np.int8))\n"
        + ("from biastar_ms_ros.planning.warmup import warm_up\nwarm_up()\n" if direct else "")
        + "p = Planner(PlannerConfig(robot_radius_m=0.0))\n"
        "a, b = p.plan(g, (0.1, 0.1), (0.9, 0.9)), p.plan(g, (0.1, 0.1), (0.9, 0.5))\n"
        "print(json.dumps([a.status, a.times_ms, b.status, b.times_ms]))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=repo, capture_output=True, text=True,
                         env=dict(os.environ, PYTHONPATH=str(repo)), timeout=300)
    assert out.returncode == 0, out.stderr
    status_a, times_a, status_b, times_b = json.loads(out.stdout.strip().splitlines()[-1])
    assert status_a == status_b == "ok"
    assert "warm_up" not in times_b
    assert ("warm_up" not in times_a) if direct else (times_a["warm_up"] > 0)


# ===================================================================== endpoint checks
@pytest.mark.parametrize("start, goal, tolerance", [
    (centre(0, 0), centre(0, 8), 0.0),  # ok -> None
    (centre(0, 0), (-1.0, 0.5), 0.0),  # goal outside
    ((9.5, 0.5), (-1.0, 0.5), 0.0),  # both outside: the start first
    (centre(0, 3), centre(0, 8), 0.0),  # start in the wall
    (centre(0, 0), centre(4, 4), 0.0),  # goal in the wall
    (centre(0, 0), centre(0, 8), math.nan),  # tolerance not finite
    ((math.inf, 0.5), centre(0, 8), 0.0),  # pose not finite
    (centre(0, 0), centre(0, 1), 0.0),  # same component
])
def test_check_endpoints_says_what_the_plan_says(start, goal, tolerance):
    open_right = grid_of(["...##....", "...##....", "...##....", "...##....", "...##...."])
    planner = Planner(PlannerConfig(robot_radius_m=0.0, smoother="none"))
    verdict = planner.check_endpoints(open_right, start, goal, tolerance)
    res = planner.plan(open_right, start, goal, tolerance_m=tolerance)
    if res.status in ("ok", "no_path"):  # (no_path is the plan's: (0, 0) -> (0, 8) here)
        assert verdict is None
    else:
        assert verdict == (res.status, res.message)


def test_check_endpoints_never_replaces_the_planners_map():
    """A goal checked against the previous map (the node's map swapped meanwhile) must not
    re-prepare that map and evict the current one (was: an inflation per goal)."""
    planner = Planner(PlannerConfig(robot_radius_m=0.0, smoother="none"))
    old, new = grid_of(["....", "....", "...."]), grid_of(["....", ".#..", "...."])
    planner.prepare(old)
    current = planner.prepare(new)
    assert planner.check_endpoints(old, centre(0, 0), centre(9, 9)) == \
        ("goal_outside_map", "goal (9.500, 9.500) is outside the map")
    assert planner.check_endpoints(old, centre(0, 0), centre(1, 1)) is None  # not inflated
    assert planner.check_endpoints(new, centre(0, 0), centre(1, 1)) == \
        ("goal_occupied", "goal cell (1, 1) is inside an obstacle or its inflation zone")
    assert planner.prepare(new) is current  # still the cached preparation
    fresh = Planner(PlannerConfig(robot_radius_m=0.0, smoother="none"))
    assert fresh.check_endpoints(new, centre(0, 0), centre(1, 1))[0] == "goal_occupied"


# ===================================================================== one budget, one mapping
@pytest.mark.parametrize("when, message", [
    ("at once", "cancelled during search (before it started)"),
    ("landmarks", "cancelled during landmark set-up (0 of 2 landmarks ready (kept: the next "
                  "plan on this map resumes there))"),
    ("in search", "cancelled during search (after 0 expansions)"),
    ("after search", "cancelled during critical node retention (before it started)"),
    ("in critical", "cancelled during critical node retention"),
    ("after critical", "cancelled during smoothing (before it started)"),
    ("in smoothing", "cancelled during smoothing"),
])
def test_a_stop_names_the_stage_that_was_running(monkeypatch, when, message):
    """One budget per plan: wherever its cancel flag fires, the plan ends ``cancelled`` with
    the stage named, and keeps what the stages before produced."""
    import biastar_ms_ros.planning.planner as pl
    flag = threading.Event()

    def set_flag_then(fn):
        def wrapped(*a, **kw):
            flag.set()
            return fn(*a, **kw)
        return wrapped

    def then_set_flag(fn):
        def wrapped(*a, **kw):
            out = fn(*a, **kw)
            flag.set()
            return out
        return wrapped

    if when == "at once":
        flag.set()
    elif when == "landmarks":
        monkeypatch.setattr(pl.srch, "landmark_distances", set_flag_then(pl.srch.landmark_distances))
    elif when == "in search":
        monkeypatch.setattr(pl.srch, "search", set_flag_then(pl.srch.search))
    elif when == "after search":
        monkeypatch.setattr(pl.srch, "search", then_set_flag(pl.srch.search))
    elif when == "in critical":
        monkeypatch.setattr(pl.cn, "critical_nodes", set_flag_then(pl.cn.critical_nodes))
    elif when == "after critical":
        monkeypatch.setattr(pl.cn, "critical_nodes", then_set_flag(pl.cn.critical_nodes))
    else:
        monkeypatch.setattr(pl, "smooth_safe", set_flag_then(pl.smooth_safe))
    grid = blocks_grid(60)
    cfg = PlannerConfig(robot_radius_m=0.0, landmarks=2 if when == "landmarks" else 0)
    res = Planner(cfg).plan(grid, (0.1, 0.1), (2.9, 2.9), cancel=flag)
    assert res.status == "cancelled" and res.message == message
    times, raw, critical = {  # stages timed, search path kept, critical nodes kept
        "at once": ((), False, False), "landmarks": (("landmarks",), False, False),
        "in search": (("search",), False, False), "after search": (("search",), True, False),
        "in critical": (("search", "critical"), True, False),
        "after critical": (("search", "critical"), True, True),
        "in smoothing": (("search", "critical", "smooth"), True, True)}[when]
    assert set(res.times_ms) - {"total", "warm_up"} == set(times)
    assert (len(res.raw_cells) > 0) == raw and (len(res.critical_cells) > 0) == critical


@pytest.mark.parametrize("map_kind", ["occupancy", "costmap"])
@pytest.mark.parametrize("landmarks", [0, 3])
def test_prepare_key_reads_the_resolved_landmarks(map_kind, landmarks) -> None:
    """The preparation key's landmark count (read without resolving the configuration) is
    ``resolved().landmarks`` for every algorithm, preset and map kind."""
    from biastar_ms_ros.planning.config import ALGORITHMS
    from biastar_ms_ros.planning.planner import _resolved_landmarks
    for algorithm in ALGORITHMS:
        cfg = PlannerConfig(algorithm=algorithm, map_kind=map_kind, landmarks=landmarks)
        assert _resolved_landmarks(cfg) == cfg.resolved().landmarks, algorithm


def test_the_expansions_mask_is_built_only_when_read(monkeypatch):
    """The mask is O(map) (issue 21: ~0.5 ms a plan on the 1674 x 1006 costmap): a plan
    keeps what the search closed and builds the mask on the first read only, for one goal
    and for a plan through poses (the union of its legs' masks)."""
    from biastar_ms_ros.planning.search import api

    built = []
    real = api._ClosedCells.mask
    monkeypatch.setattr(api._ClosedCells, "mask", lambda self: built.append(1) or real(self))
    grid = grid_of([".....",
                    ".###.",
                    "....."])
    planner = Planner(PlannerConfig(robot_radius_m=0.0, smoother="none"))
    res = planner.plan(grid, centre(0, 0), centre(2, 4))
    through = planner.plan_through(grid, centre(0, 0), [centre(2, 4), centre(0, 4)])
    assert res.ok and through.ok and built == []  # nothing built by planning
    mask = res.expanded_mask
    assert built == [1] and mask.shape == (3, 5) and mask.dtype == bool
    assert mask[0, 0] and not mask[1, 1:4].any()  # the start was closed, walls never
    assert res.expanded_mask is mask and built == [1]  # built once
    union = through.expanded_mask
    assert len(built) == 3 and union.shape == (3, 5) and union[0, 0] and union[2, 4]
    assert dataclasses.replace(res, status="timeout").expanded_mask is mask
