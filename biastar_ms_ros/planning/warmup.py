"""Warm-up: compile or load every compiled kernel before the first user-visible plan.

The hot loops are numba ``@njit(cache=True)`` functions: the first call in a process
compiles them (seconds) or loads them from numba's on-disk cache (a fraction of that).
:func:`warm_up` pays that once, up front, by calling each stage's own warm-up on a small
generated map: the map preparation (inflation, labels, the free-point and clearance
checks), :func:`.search.warm_up`, :func:`.critical_nodes.warm_up` and the smoothing stage
(:func:`.smoothing.warm_up`: every smoother and QP solver on that map's path, then the
trajectory metrics on their results).  The node, the CLI and the demo call it before they report "ready".
Where the cache lives: docs/performance.md (NUMBA_CACHE_DIR).

Contract with :class:`~.planner.Planner`: a planner's first plan calls :func:`ensure_warm`
BEFORE its time limit starts (``time_limit_s`` covers planning, never compiling); the plan
that ran the warm-up reports it (``times_ms['warm_up']``) and logs it.  Thread safe: one
thread warms up, others wait for it; a direct :func:`warm_up` call counts as this
process's warm-up.  This module builds no planner (the planner imports it).
"""
from __future__ import annotations

import logging
import threading
import time

import numpy as np

from . import critical_nodes, search
from .grid import DEFAULT_OCCUPIED_THRESHOLD, GridMap
from .inflation import InflatedGrid, inflate
from .metrics import trajectory_metrics
from .smoothing import warm_up as smoothing_warm_up
from .trajectory import Limits

__all__ = ["ensure_warm", "warm_up"]

_LOG = logging.getLogger(__name__)
_WARM_S: float | None = None  # seconds the first warm_up() of this process took
_LOCK = threading.Lock()  # held by the thread that warms up (others wait)


def _warm_grid() -> GridMap:
    """A 40 x 40 GridMap at 0.05 m with a wall and a pillar: every stage has work to do."""
    data = np.zeros((40, 40), dtype=np.int8)
    data[8:32, 18:21] = 100  # wall with gaps at both ends
    data[26:30, 6:10] = 100  # pillar
    return GridMap(width=40, height=40, resolution=0.05, data=data)


def _warm_map(grid: GridMap) -> InflatedGrid:
    """The map preparation's kernels: inflation and labels, world <-> cell, the free-point
    and clearance checks."""
    inflated = inflate(grid, 0.05, DEFAULT_OCCUPIED_THRESHOLD, True)
    pts = np.array([[0.2, 0.2], [1.0, 1.0], [1.8, 1.8]])
    inflated.points_free(pts)
    inflated.min_clearance_m(pts)
    grid.world_to_cell(0.2, 0.2)
    return inflated


def _warm_smoothing(grid: GridMap, inflated: InflatedGrid) -> None:
    """The smoothing stage's kernels (:func:`.smoothing.warm_up`: every smoother and every
    minimum snap QP solver on the warm map's path, and the corridor's long-path solver) and
    the trajectory metrics on their results."""
    sg = search.SearchGrid(inflated.blocked)
    start, goal = grid.world_to_cell(0.2, 0.2), grid.world_to_cell(1.8, 1.8)
    found = search.search(sg, start, goal)
    if not found.ok:
        raise RuntimeError(f"smoothing warm-up: no path on the warm-up map: {found.message}")
    points = grid.cells_to_world(critical_nodes.critical_nodes(inflated.blocked, found.path))
    for sm in smoothing_warm_up(points, inflated, Limits(max_velocity=0.5, max_acceleration=1.0)):
        if sm.trajectory is not None:
            trajectory_metrics(sm.trajectory, polynomial=sm.polynomial)


def _stage(name: str, run, *args):
    """``run(*args)``, or None (logged, WARNING) when it raised."""
    try:
        return run(*args)
    except Exception as exc:  # noqa: BLE001 - warm-up must not take the caller down
        _LOG.warning("warm-up of the %s stage failed: %s: %s", name, type(exc).__name__, exc)
        return None


def warm_up() -> float:
    """Run each stage's warm-up on a small map so that every kernel is compiled or loaded
    from the cache; returns the wall time taken in seconds (also kept as this process's
    warm-up: :func:`ensure_warm` will not run it again).  Never raises: a failing stage is
    logged (WARNING) and only means that stage was not warmed (the plan it would have
    slowed down reports its own error)."""
    global _WARM_S
    t0 = time.perf_counter()
    grid = _warm_grid()
    inflated = _stage("map preparation", _warm_map, grid)
    _stage("search", search.warm_up)
    _stage("critical nodes", critical_nodes.warm_up)
    if inflated is not None:
        _stage("smoothing", _warm_smoothing, grid, inflated)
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
