"""Warm-up: compile or load the compiled kernels a pipeline uses before its first plan.

The hot loops are numba ``@njit(cache=True)`` functions: the first call in a process
compiles them (seconds) or loads them from numba's on-disk cache (a fraction of that), and
every kernel loaded stays in the process (0.01-1.4 MiB each: its code and numba's type
records; docs/performance.md, ``benchmarks/rss_fixed.py``).  :func:`warm_up` pays that up
front by calling each stage's own warm-up on a small generated map: the map preparation
(inflation, labels, the free-point and clearance checks), :func:`.search.warm_up`,
:func:`.critical_nodes.warm_up` and the smoothing stage (:func:`.smoothing.warm_up`, then
the trajectory metrics on its results).

Two scopes.  ``warm_up()`` (no configuration): every kernel of every algorithm, critical
node method, smoother, QP solver and map kind (the CLI, the benchmarks, the managed node
before it knows its parameters).  ``warm_up(configs)``: only what those planner
configurations use (:func:`pipeline_parts`: the map kind's preparation and search grid,
the resolved algorithm with its landmarks, the critical node method, the smoother with its
QP solver and its fallbacks); the planner node warms its own pipeline (and its Nav2
planner ids') that way, so its process holds only those kernels.  A later plan with another
pipeline (a parameter change, a per-request configuration) warms the parts it adds when it
starts, before its time limit, and says so in the log (:func:`ensure_warm`).

Contract with :class:`~.planner.Planner`: a plan calls :func:`ensure_warm` with its
configuration BEFORE its time limit starts (``time_limit_s`` covers planning, never
compiling); the plan that warmed reports it (``times_ms['warm_up']``) and logs it.  Thread
safe: one thread warms up, others wait for it.  This module builds no planner (the planner
imports it).  :func:`release_compiler_code_after_warm_up`: see :mod:`.code_pages`.
"""
from __future__ import annotations

import logging
import threading
import time
from typing import Any

import numpy as np

from . import code_pages, critical_nodes, search
from .grid import DEFAULT_OCCUPIED_THRESHOLD, GridMap
from .inflation import InflatedGrid, inflate
from .metrics import trajectory_metrics
from .smoothing import warm_up as smoothing_warm_up
from .trajectory import Limits

__all__ = ["ensure_warm", "pipeline_parts", "release_compiler_code_after_warm_up", "warm_up",
           "warmed_parts"]

_LOG = logging.getLogger(__name__)
_WARM_S: float | None = None  # seconds the first warm_up() of this process took
_LOCK = threading.Lock()  # held by the thread that warms up (others wait)
#: The parts (:func:`pipeline_parts`) warmed in this process; ``ALL`` once everything was.
_WARMED: set[str] = set()
ALL = "all"
#: Whether each warm-up ends by releasing the compiler's code pages (:mod:`.code_pages`).
_RELEASE = False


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


def _warm_smoothing(grid: GridMap, inflated: InflatedGrid, runs: list[dict] | None = None,
                    long_corridor: bool = True) -> None:
    """The smoothing stage's kernels (:func:`.smoothing.warm_up`: every smoother and every
    minimum snap QP solver on the warm map's path, and the corridor's long-path solver; or
    ``runs`` and ``long_corridor`` only) and the trajectory metrics on their results."""
    sg = search.SearchGrid(inflated.blocked)
    start, goal = grid.world_to_cell(0.2, 0.2), grid.world_to_cell(1.8, 1.8)
    found = search.search(sg, start, goal)
    if not found.ok:
        raise RuntimeError(f"smoothing warm-up: no path on the warm-up map: {found.message}")
    points = grid.cells_to_world(critical_nodes.critical_nodes(inflated.blocked, found.path))
    for sm in smoothing_warm_up(points, inflated, Limits(max_velocity=0.5, max_acceleration=1.0),
                                runs=runs, long_corridor=long_corridor):
        if sm.trajectory is not None:
            trajectory_metrics(sm.trajectory, polynomial=sm.polynomial)


def _stage(name: str, run, *args):
    """``run(*args)``, or None (logged, WARNING) when it raised."""
    try:
        return run(*args)
    except Exception as exc:  # noqa: BLE001 - warm-up must not take the caller down
        _LOG.warning("warm-up of the %s stage failed: %s: %s", name, type(exc).__name__, exc)
        return None


#: The configuration fields that choose the parts (the others are values, not code paths).
_PLAN_FIELDS = ("map_kind", "algorithm", "heuristic", "heuristic_target", "stop_rule",
                "distance", "landmarks", "critical_method", "smoother", "qp_solver",
                "extra_control_points")


def pipeline_parts(config: Any) -> frozenset[str]:
    """The warm-up parts a planner configuration (a
    :class:`~.planner.PlannerConfig`) uses, after ``resolved()`` (``auto`` and the presets
    expanded): ``search:<algorithm>:<free|cost>`` (the map kind's search grid and the
    algorithm with both stop rules and base distances), ``landmarks:<algorithm>:<free|cost>``
    when it sets landmarks up, ``critical:<method>`` (every cost layout),
    ``smoothing:<smoother>:<qp_solver>`` (with its fallbacks: minimum snap falls back to
    the KKT solve and stop-and-turn, the corridor to minimum snap; the trajectory metrics).
    The map preparation's kernels are warmed with the first of them."""
    cfg = config.resolved()
    kind = "cost" if cfg.map_kind == "costmap" else "free"
    parts = {f"search:{cfg.algorithm}:{kind}", f"critical:{cfg.critical_method}",
             f"smoothing:{cfg.smoother}:{cfg.qp_solver}"}
    if int(cfg.landmarks) > 0:
        parts.add(f"landmarks:{cfg.algorithm}:{kind}")
    return frozenset(parts)


def _smoothing_runs(smoother: str, solver: str) -> tuple[list[dict], bool]:
    """The smoothings (``SmoothingOptions`` fields) that warm ``smoother`` with ``solver``
    and its fallbacks, and whether the corridor's long-path solver is one of them."""
    from .smoothing.registry import resolve

    name = resolve(smoother)
    runs = [dict(method=smoother, solver=solver)]
    if name in ("minimum_snap", "corridor"):
        runs += [dict(method="minimum_snap", solver=solver), dict(method="minimum_snap",
                                                                   solver="kkt")]
    runs.append(dict(method="none"))
    return runs, name == "corridor"


def _warm_part(part: str, grid: GridMap, inflated: InflatedGrid | None, config: Any) -> None:
    """Warm one part of :func:`pipeline_parts` (``config``: the configuration it came from)."""
    what, _, rest = part.partition(":")
    if what == "search":
        algorithm, kind = rest.split(":")
        search.warm_up(algorithms=(algorithm,), costs=(kind == "cost",), landmark_algorithms=())
    elif what == "landmarks":
        algorithm, kind = rest.split(":")
        search.warm_up(algorithms=(), costs=(kind == "cost",), landmark_algorithms=(algorithm,))
    elif what == "critical":
        if rest != "none":
            critical_nodes.warm_up(methods=(rest,))
    elif what == "smoothing" and inflated is not None:
        runs, long_corridor = _smoothing_runs(*rest.split(":"))
        _warm_smoothing(grid, inflated, runs, long_corridor)


def warm_up(configs: Any = None) -> float:
    """Compile or load from the cache every kernel (``configs`` None), or the kernels of the
    planner configurations ``configs`` (one or an iterable of
    :class:`~.planner.PlannerConfig`) that this process has not warmed yet; returns the wall
    time taken in seconds (the first call's is kept as this process's warm-up).  Never
    raises: a failing stage or part is logged (WARNING) and only means it was not warmed
    (the plan it would have slowed down reports its own error)."""
    global _WARM_S
    t0 = time.perf_counter()
    grid = _warm_grid()
    if configs is None:
        inflated = _stage("map preparation", _warm_map, grid)
        _stage("search", search.warm_up)
        _stage("critical nodes", critical_nodes.warm_up)
        if inflated is not None:
            _stage("smoothing", _warm_smoothing, grid, inflated)
        _WARMED.add(ALL)
    elif ALL not in _WARMED:
        todo = [(part, cfg) for cfg in _as_configs(configs) for part in sorted(pipeline_parts(cfg))]
        todo = [(part, cfg) for part, cfg in todo if part not in _WARMED]
        if todo:
            inflated = None
            if "map" not in _WARMED:
                inflated = _stage("map preparation", _warm_map, grid)
                _WARMED.add("map")
            inflated = inflated or inflate(grid, 0.05, DEFAULT_OCCUPIED_THRESHOLD, True)
            for part, cfg in todo:
                if part not in _WARMED:
                    _stage(part, _warm_part, part, grid, inflated, cfg)
                    _WARMED.add(part)
    seconds = time.perf_counter() - t0
    if _WARM_S is None:
        _WARM_S = seconds
    if _RELEASE:
        code_pages.release_compiler_code()
    return seconds


def _as_configs(configs: Any) -> list[Any]:
    return [configs] if hasattr(configs, "resolved") else list(configs)


def warmed_parts() -> frozenset[str]:
    """The parts this process has warmed (``{'all'}`` after a whole warm-up)."""
    return frozenset(_WARMED)


def release_compiler_code_after_warm_up(enabled: bool = True) -> float:
    """From now on every warm-up of this process ends by releasing the compiler's code
    pages (:func:`.code_pages.release_compiler_code`; entry points of long-running
    processes call it, the planner node does); releases them now too.  Returns the MiB
    released now."""
    global _RELEASE
    _RELEASE = bool(enabled)
    return code_pages.release_compiler_code() if enabled else 0.0


def ensure_warm(configs: Any = None) -> tuple[float, bool]:
    """:func:`warm_up` once per process and scope: returns (seconds the warm-up took,
    whether this call did any).  ``configs`` None: everything, unless this process has
    warmed anything already (entry points, the CLI, the demo); otherwise only the parts of
    ``configs`` not warmed yet (the planner, before each plan's time limit starts, with
    the plan's configuration: free once its parts are warm).  Another thread's call
    waits until the warm-up is done."""
    if configs is None:
        if _WARM_S is not None:
            return _WARM_S, False
    elif ALL in _WARMED or _all_warm(configs):
        return (_WARM_S or 0.0), False
    with _LOCK:
        if configs is None and _WARM_S is not None:  # done meanwhile
            return _WARM_S, False
        if configs is not None and (ALL in _WARMED or _all_warm(configs)):
            return (_WARM_S or 0.0), False
        seconds = warm_up(configs)
        if configs is not None:
            _WARM_KEYS.update(_key(cfg) for cfg in _as_configs(configs))
        return seconds, True


#: The kernel-choosing fields (:data:`_PLAN_FIELDS`, as given, before ``resolved()``) of the
#: configurations whose parts are all warm: a plan's check is one set look-up (~1 us; the
#: parts themselves take ~60 us to derive).
_WARM_KEYS: set[tuple] = set()


def _key(config: Any) -> tuple:
    return tuple(getattr(config, name) for name in _PLAN_FIELDS)


def _all_warm(configs: Any) -> bool:
    """Whether every part of ``configs`` is warm (fast for a configuration seen warm)."""
    for cfg in _as_configs(configs):
        if _key(cfg) in _WARM_KEYS:
            continue
        if not all(p in _WARMED for p in pipeline_parts(cfg)):
            return False
        _WARM_KEYS.add(_key(cfg))
    return True
