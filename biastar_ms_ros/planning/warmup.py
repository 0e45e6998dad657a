"""Warm-up: compile or load every compiled kernel before the first user-visible plan.

The hot loops are numba ``@njit(cache=True)`` functions: the first call in a process
compiles them (seconds) or loads them from numba's on-disk cache (a fraction of that).
:func:`warm_up` pays that once, up front, by running small plans through every algorithm,
critical node method and smoother of the planner (and the search variants the planner does
not reach by name: the exact stop rule, a cost grid) on a small generated grid, so it covers
every stage's kernels without knowing them.  The node, the CLI and the demo call it before
they report "ready".  Where the cache lives: docs/performance.md (NUMBA_CACHE_DIR).

Contract with :class:`~.planner.Planner`: a planner's first plan calls :func:`ensure_warm`
BEFORE its time limit starts (``time_limit_s`` covers planning, never compiling); the plan
that ran the warm-up reports it (``times_ms['warm_up']``) and logs it.  Thread safe: one
thread warms up, others wait for it; the warm-up's own planners have no warm-up of their
own (``warm_up=None``), and a direct :func:`warm_up` call counts as this process's warm-up.
"""
from __future__ import annotations

import threading
import time

import numpy as np

__all__ = ["ensure_warm", "warm_up"]

_WARM_S: float | None = None  # seconds the first warm_up() of this process took
_LOCK = threading.Lock()  # held by the thread that warms up (others wait)


def _warm_grid():
    """A 40 x 40 GridMap at 0.05 m with a wall and a pillar: every stage has work to do."""
    from .grid import GridMap
    data = np.zeros((40, 40), dtype=np.int8)
    data[8:32, 18:21] = 100  # wall with gaps at both ends
    data[26:30, 6:10] = 100  # pillar
    return GridMap(width=40, height=40, resolution=0.05, data=data)


def warm_up() -> float:
    """Run one small plan per algorithm / critical node method / smoother (and a few search
    variants) so that every kernel is compiled or loaded from the cache; returns the wall
    time taken in seconds (also kept as this process's warm-up: :func:`ensure_warm` will not
    run it again).  Never raises: a failing plan only means a stage was not warmed (the plan
    it would have slowed down reports its own error)."""
    global _WARM_S
    from . import planner as pl
    from .search import SearchGrid, search

    t0 = time.perf_counter()
    grid = _warm_grid()
    start, goal = (0.2, 0.2, 0.0), (1.8, 1.8, 0.0)
    configs = [dict(algorithm=a) for a in pl.ALGORITHMS]
    configs += [dict(critical_method=m) for m in pl.CRITICAL_METHODS]
    configs += [dict(smoother=s) for s in pl.SMOOTHERS]
    configs += [dict(stop_rule="exact"), dict(qp_solver="kkt")]
    for kw in configs:
        try:
            pl.Planner(pl.PlannerConfig(robot_radius_m=0.05, **kw),
                       warm_up=None).plan(grid, start, goal)
        except Exception:  # noqa: BLE001 - warm-up must not take the caller down
            pass
    try:  # stage 2 with a cost grid too (its own warm-up covers the cost-mode kernels)
        from . import critical_nodes
        critical_nodes.warm_up()
    except Exception:  # noqa: BLE001
        pass
    try:  # the corridor's long-path solver (a plan of the small grid never reaches it)
        from .smoothing import warm_up as smoothing_warm_up
        smoothing_warm_up()
    except Exception:  # noqa: BLE001
        pass
    try:  # a cost grid and the landmark Dijkstras through the search itself
        blocked = np.asarray(grid.data) != 0
        sg = SearchGrid(blocked, cost=np.full(blocked.shape, 2.0))
        for kw in (dict(algorithm="astar", landmarks=1), dict(algorithm="optimized")):
            search(sg, (0, 0), (39, 39), **kw)
    except Exception:  # noqa: BLE001
        pass
    seconds = time.perf_counter() - t0
    if _WARM_S is None:
        _WARM_S = seconds
    return seconds


def ensure_warm() -> tuple[float, bool]:
    """:func:`warm_up` once per process: returns (seconds the warm-up took, whether this
    call ran it).  Entry points (the nodes' ``main()``, the CLI, the demo) call it before
    they report "ready", and :meth:`~.planner.Planner.plan` before its time limit starts;
    later calls in the same process cost nothing.  Another thread's call waits until the
    warm-up is done."""
    if _WARM_S is not None:
        return _WARM_S, False
    with _LOCK:
        if _WARM_S is not None:  # done meanwhile (another thread, or a direct warm_up())
            return _WARM_S, False
        return warm_up(), True
