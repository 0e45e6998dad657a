"""The landmark set-up's heap Dijkstra (a cost grid whose multipliers are too large for the
bucket queue) resumes where a spent budget stopped it: interrupted many times, the tables
equal an uninterrupted set-up's and no expansion is done twice (the expansions are counted
in the compiled loop's own state)."""
from __future__ import annotations

import numpy as np
import pytest

from biastar_ms_ros.planning.budget import Budget, PlanInterrupted
from biastar_ms_ros.planning.search import SearchGrid, landmark_distances, landmarks_ready
from biastar_ms_ros.planning.search import astar as astar_
from biastar_ms_ros.planning.search import landmarks as landmarks_


class PollCounter:
    """A cancel flag that fires on its ``n``-th poll (and after)."""

    def __init__(self, n: int) -> None:
        self.n, self.calls = n, 0

    def __call__(self) -> bool:
        self.calls += 1
        return self.calls >= self.n


class CountingChunk:
    """Wraps the general A* loop: adds up the expansions of every chunk it runs."""

    def __init__(self) -> None:
        self.real = astar_.astar_chunk
        self.expansions = 0
        self.calls = 0

    def __call__(self, *args):
        state = args[-2]
        before = int(state[2])
        code = self.real(*args)
        self.expansions += int(state[2]) - before
        self.calls += 1
        return code


def cost_grid() -> SearchGrid:
    rng = np.random.default_rng(5)
    blocked = rng.random((160, 170)) < 0.15
    blocked[:, 80] = True
    blocked[70:75, 80] = False  # one door between the halves
    cost = 1.0 + rng.random(blocked.shape) * 60.0  # moves up to ~86 cells: the heap loop
    return SearchGrid(blocked, cost=cost)


def test_the_heap_dijkstra_of_the_set_up_resumes_without_repeating_work(monkeypatch):
    k = 4
    counter = CountingChunk()
    monkeypatch.setattr(astar_, "astar_chunk", counter)
    fresh = landmark_distances(cost_grid(), k).copy()
    uninterrupted = counter.expansions
    assert counter.calls > 0 and uninterrupted > 5 * 1024  # the heap loop ran, in chunks
    counter.expansions = counter.calls = 0
    sg = cost_grid()
    inside, progress = 0, []
    for _attempt in range(500):
        try:
            table = landmark_distances(sg, k, Budget(None, PollCounter(3)))
            break
        except PlanInterrupted as exc:
            assert exc.status == "cancelled" and exc.stage == "landmark set-up"
            pending = sg.landmarks.pending  # None when stopped between two Dijkstras
            assert pending is None or isinstance(pending, landmarks_._HeapRun)
            inside += pending is not None
            progress.append(landmarks_ready(sg))
    else:
        pytest.fail(f"the set-up made no progress: {progress}")
    assert inside > 2 * (k + 1)  # stopped inside the Dijkstras, several times each
    assert np.array_equal(table, fresh)
    assert counter.expansions == uninterrupted  # resumed, never started over
    assert sg.landmarks.pending is None
    assert all(not ws.g.any() for ws in sg._pool)


def test_a_stopped_heap_dijkstra_of_another_source_is_dropped():
    sg = cost_grid()
    with pytest.raises(PlanInterrupted):
        landmark_distances(sg, 2, Budget(None, PollCounter(2)))
    run = sg.landmarks.pending
    assert isinstance(run, landmarks_._HeapRun) and run.ws.n > 0
    run.source += 1  # as if another landmark's Dijkstra had been stopped
    table = landmark_distances(sg, 2)
    assert np.array_equal(table, landmark_distances(cost_grid(), 2))
    assert not run.ws.g.any()  # its workspace was reset, not resumed
