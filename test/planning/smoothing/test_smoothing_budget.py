"""The plan's budget on every smoother path that solves a QP: a solve stopped at its time limit
ends the plan ``timeout`` (never a fallback), and every solve is told the time actually left."""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from biastar_ms_ros.planning.budget import Budget, PlanInterrupted
from biastar_ms_ros.planning.inflation import inflate
from biastar_ms_ros.planning.smoothing import SmoothingOptions, smooth_safe
from biastar_ms_ros.planning.smoothing.backend import QpBackend
from biastar_ms_ros.planning.smoothing.corridor.options import CorridorOptions
from biastar_ms_ros.planning.smoothing.min_snap.solvers import QP_SOLVERS
from biastar_ms_ros.planning.trajectory import Limits

sys.path.insert(0, str(Path(__file__).parent / "corridor"))  # the corridor tests' cases
from corridor_cases import LIM, RES, comb_maze, room  # noqa: E402


@dataclasses.dataclass
class Recording(QpBackend):
    """A backend that records every time limit it hands out, bracketed by the clock, and hands
    the solver ``cut`` seconds at most (None: what is left): as if the deadline were that
    close while the plan's own checks between solves see it far away."""

    told: list = dataclasses.field(default_factory=list)
    cut: float | None = None

    def solve_time_limit_s(self):
        before = time.perf_counter()
        left = super().solve_time_limit_s()
        self.told.append((before, left, time.perf_counter()))
        return left if self.cut is None or left is None else min(left, self.cut)


class Left(Budget):
    """A budget its own checks never find spent, whose clock says ``left`` seconds are left."""

    def __init__(self, left: float):
        super().__init__(None, None)
        self.left = left

    def time_left(self) -> float:
        return self.left


def always_free(xy: np.ndarray) -> np.ndarray:
    return np.ones(len(xy), dtype=bool)


def zigzag(n: int = 400) -> np.ndarray:
    pts = np.column_stack((np.arange(n) * 0.05, np.zeros(n)))
    pts[1::2, 1] = 0.02
    return pts


def short_corridor():
    grid = room()
    inflated = inflate(grid, 0.1)
    pts = np.array([grid.cell_to_world(50, 10), grid.cell_to_world(50, 50),
                    grid.cell_to_world(5, 50), grid.cell_to_world(5, 70)])
    return pts, inflated, LIM


def long_corridor():
    grid, pts_rc = comb_maze()
    return grid.grid_to_world(pts_rc), inflate(grid, 0.0), LIM


#: every smoother path that solves a QP: (id, options, case, what the stop message names)
PATHS = [
    ("minimum_snap-osqp", dict(method="minimum_snap", solver="osqp"), "zigzag", "OSQP"),
    ("corridor-short-osqp", dict(method="corridor", corridor=CorridorOptions(short_solver="osqp")),
     "short", "OSQP"),
    ("corridor-short-interior_point", dict(method="corridor"), "short", "banded corridor QP"),
    ("corridor-long-interior_point", dict(method="corridor"), "long", "banded corridor QP"),
    ("corridor-long-windows", dict(method="corridor", corridor=CorridorOptions(long_solver="windows")),
     "long", "OSQP"),
]


def _case(name):
    if name == "zigzag":
        return zigzag(), None, Limits()
    return short_corridor() if name == "short" else long_corridor()


def _smooth(case, options, **kw):
    pts, inflated, limits = _case(case)
    is_free = always_free if inflated is None else inflated.points_free
    return smooth_safe(pts, limits, is_free, RES / 2 if inflated is not None else 0.025,
                       SmoothingOptions(**options, **kw), inflated=inflated)


@pytest.mark.parametrize("options, case, who", [p[1:] for p in PATHS], ids=[p[0] for p in PATHS])
def test_a_solve_stopped_at_its_time_limit_ends_timeout_without_fallback(options, case, who):
    # unbounded, the path solves its QP and does not fall back (so the stop below is the
    # limit's, on this path)
    free = _smooth(case, options, budget=Budget.within(600.0))
    assert free.status == "ok" and free.fallback is None, free.message
    backend = Recording(cut=1e-6)
    with pytest.raises(PlanInterrupted, match=f"{who} stopped at its time limit") as exc:
        _smooth(case, options, budget=Budget.within(600.0), backend=backend)
    assert exc.value.status == "timeout" and exc.value.stage == "smoothing"
    assert backend.told


@pytest.mark.parametrize("refine_iterations", [0, 3], ids=["fresh", "refined"])
@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_minimum_snap_with_no_time_left_is_not_started_in_any_solver(solver, refine_iterations):
    """Also the banded solve, which cannot be cut short: neither a fresh one nor the reuse of
    the time refinement's last solve (``refined``) runs with no time left."""
    with pytest.raises(PlanInterrupted, match="before a QP solve") as exc:
        smooth_safe(zigzag(), Limits(), always_free, 0.025, solver=solver,
                    refine_iterations=refine_iterations, budget=Left(0.0))
    assert exc.value.status == "timeout"


@pytest.mark.parametrize("options, case", [p[1:3] for p in PATHS], ids=[p[0] for p in PATHS])
def test_every_solve_is_told_the_time_actually_left(options, case):
    """Each solve is told deadline - now (bracketed by the clock readings around the call),
    not the plan's whole limit nor a stale value. The deadline is far (600 s) so that no load
    makes the plan run out of it: the test is about what each solve is told, not about time."""
    deadline = time.perf_counter() + 600.0
    backend = Recording()
    res = _smooth(case, options, budget=Budget(deadline), backend=backend)
    assert res.status == "ok" and res.fallback is None, res.message
    assert backend.told
    for before, left, after in backend.told:
        assert deadline - after <= left <= deadline - before
    lefts = [left for _, left, _ in backend.told]
    assert all(b <= a for a, b in zip(lefts, lefts[1:]))  # charged down, never refilled
