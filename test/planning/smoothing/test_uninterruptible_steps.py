"""The steps of stage 3 that cannot poll the plan's budget themselves are bounded in work:

* ``qp_solver: kkt``: its one sparse LU runs on a worker thread while the plan polls; a budget
  spent during it (deadline or cancel) ends the solve AT ONCE, the factorisation still
  running (it finishes on the worker, its result dropped), never after it;
* ``bezier``: the curve is evaluated in chunks of at most ``CHUNK_ENTRIES`` Bernstein weights
  and the budget is polled before each, so after the deadline no further chunk starts.

The budgets here are spent by the instrumented work itself (no wall-clock asserts)."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from biastar_ms_ros.planning.budget import Budget, PlanInterrupted
from biastar_ms_ros.planning.smoothing import SmoothingOptions, smooth_safe
from biastar_ms_ros.planning.smoothing import bezier as bezier_
from biastar_ms_ros.planning.smoothing.backend import QpBackend
from biastar_ms_ros.planning.smoothing.min_snap.problem import MinimumSnapProblem
from biastar_ms_ros.planning.smoothing.min_snap import time_allocation as ta_
from biastar_ms_ros.planning.smoothing.min_snap.solvers import kkt as kkt_
from biastar_ms_ros.planning.smoothing.min_snap.time_allocation import allocate_segment_times
from biastar_ms_ros.planning.trajectory import Limits

LIM = Limits(max_velocity=0.5, max_acceleration=0.5)


class Switch(Budget):
    """A budget with no deadline that its own work spends: ``spend('timeout')`` makes it
    expired, ``spend('cancelled')`` sets its cancel flag."""

    def __init__(self) -> None:
        self.flag = threading.Event()
        super().__init__(None, self.flag)
        self.timed_out = False

    def spend(self, how: str) -> None:
        if how == "timeout":
            self.timed_out = True
        else:
            self.flag.set()

    def expired(self) -> bool:
        return self.timed_out


def always_free(xy: np.ndarray) -> np.ndarray:
    return np.ones(len(xy), dtype=bool)


def line(n: int) -> np.ndarray:
    """n control points along a slightly bent line, 5 cm apart (metres)."""
    pts = np.column_stack((np.arange(n) * 0.05, np.zeros(n)))
    pts[1::3, 1] = 0.01
    return pts


class BlockingLu:
    """Stands in for ``kkt._factor_and_solve``: spends the budget, then blocks until
    ``release`` (at most 20 s), then factorises for real."""

    def __init__(self, budget: Switch, how: str) -> None:
        self.budget, self.how = budget, how
        self.release, self.finished = threading.Event(), threading.Event()
        self.calls = 0
        self.real = kkt_._factor_and_solve

    def __call__(self, kkt, rhs):
        self.calls += 1
        self.budget.spend(self.how)
        self.release.wait(20.0)
        try:
            return self.real(kkt, rhs)
        finally:
            self.finished.set()


@pytest.mark.parametrize("how", ["timeout", "cancelled"])
def test_a_budget_spent_during_the_kkt_factorisation_ends_the_solve_before_it_finishes(
        monkeypatch, how):
    pts = line(301)
    t = allocate_segment_times(pts, LIM)
    problem = MinimumSnapProblem(300)
    reference = QpBackend().solve_kkt(problem, pts, t)  # unbounded: in the caller's thread
    budget = Switch()
    lu = BlockingLu(budget, how)
    monkeypatch.setattr(kkt_, "_factor_and_solve", lu)
    with pytest.raises(PlanInterrupted) as err:
        QpBackend().bounded(budget).solve_kkt(problem, pts, t)
    still_running = not lu.finished.is_set()
    lu.release.set()
    assert still_running, "the solve waited for the factorisation instead of abandoning it"
    assert err.value.status == how and err.value.stage == "smoothing"
    assert "KKT" in str(err.value)
    assert lu.finished.wait(20.0)
    # The worker is free again and a bounded solve gives the unbounded solve's coefficients.
    monkeypatch.setattr(kkt_, "_factor_and_solve", lu.real)
    again = QpBackend().bounded(Budget(None)).solve_kkt(problem, pts, t)
    assert np.array_equal(again, reference)
    assert lu.calls == 1


def test_a_plan_with_qp_solver_kkt_ends_timeout_during_its_factorisation(monkeypatch):
    budget = Switch()
    lu = BlockingLu(budget, "timeout")
    monkeypatch.setattr(kkt_, "_factor_and_solve", lu)
    with pytest.raises(PlanInterrupted) as err:
        smooth_safe(line(400), LIM, always_free, 0.025,
                    SmoothingOptions(method="minimum_snap", solver="kkt", budget=budget))
    still_running = not lu.finished.is_set()
    lu.release.set()
    assert still_running and err.value.status == "timeout" and lu.calls == 1
    assert lu.finished.wait(20.0)


class CountingWeights:
    """Wraps ``bezier._log_weights`` (one call per chunk of the curve's evaluation): spends
    the budget inside chunk number ``spend_at`` and counts the chunks and weights after."""

    def __init__(self, budget: Switch, spend_at: int) -> None:
        self.budget, self.spend_at = budget, spend_at
        self.real = bezier_._log_weights
        self.chunks = 0
        self.largest = 0
        self.after = 0  # chunks started after the one that spent the budget

    def __call__(self, n, u, idx, log_binom):
        self.chunks += 1
        self.largest = max(self.largest, idx.size)
        if self.chunks > self.spend_at:
            self.after += 1
        out = self.real(n, u, idx, log_binom)
        if self.chunks == self.spend_at:
            self.budget.spend("timeout")
        return out


def bezier_chunks(monkeypatch, pts: np.ndarray) -> int:
    counter = CountingWeights(Switch(), spend_at=10 ** 9)
    monkeypatch.setattr(bezier_, "_log_weights", counter)
    smooth_safe(pts, LIM, always_free, 0.025, SmoothingOptions(method="bezier"))
    monkeypatch.setattr(bezier_, "_log_weights", counter.real)
    return counter.chunks


@pytest.mark.parametrize("where", [0.1, 0.5, 0.9])
def test_a_budget_spent_during_the_bezier_curve_starts_no_further_chunk(monkeypatch, where):
    # small chunks, so that a 200-point curve is many units of work
    monkeypatch.setattr(bezier_, "CHUNK_ENTRIES", 8192)
    pts = line(200)
    total = bezier_chunks(monkeypatch, pts)
    assert total >= 20
    budget = Switch()
    counter = CountingWeights(budget, spend_at=max(1, int(where * total)))
    monkeypatch.setattr(bezier_, "_log_weights", counter)
    with pytest.raises(PlanInterrupted) as err:
        smooth_safe(pts, LIM, always_free, 0.025,
                    SmoothingOptions(method="bezier", budget=budget))
    assert err.value.status == "timeout" and err.value.stage == "smoothing"
    assert counter.after == 0  # the chunk in progress was the last
    assert counter.largest <= bezier_.CHUNK_ENTRIES


def test_the_bezier_result_does_not_depend_on_the_chunking(monkeypatch):
    pts = line(200)
    ref = smooth_safe(pts, LIM, always_free, 0.025, SmoothingOptions(method="bezier"))
    monkeypatch.setattr(bezier_, "CHUNK_ENTRIES", 1000)
    small = smooth_safe(pts, LIM, always_free, 0.025,
                        SmoothingOptions(method="bezier", budget=Budget(None)))
    for name in ("t", "x", "y", "vx", "vy", "ax", "ay"):
        assert np.array_equal(getattr(ref.trajectory, name), getattr(small.trajectory, name))
    assert np.array_equal(ref.path, small.path)


@pytest.mark.parametrize("how", ["timeout", "cancelled"])
def test_a_budget_spent_during_the_time_refinement_starts_no_further_solve(monkeypatch, how):
    budget, calls = Switch(), []

    def counted(real):
        def solve(*args):  # the refinement's rounds (one banded solve each): spend the
            calls.append(len(calls))  # budget in the second
            if len(calls) == 2:
                budget.spend(how)
            return real(*args)
        return solve

    for name in ("refine_objective_kernel", "refine_trial_kernel"):
        monkeypatch.setattr(ta_, name, counted(getattr(ta_, name)))
    with pytest.raises(PlanInterrupted) as err:
        smooth_safe(line(400), LIM, always_free, 0.025,
                    SmoothingOptions(method="minimum_snap", budget=budget))
    assert err.value.status == how and err.value.stage == "smoothing"
    assert len(calls) == 2  # the solve in progress was the last
