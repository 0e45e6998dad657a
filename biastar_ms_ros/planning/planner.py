"""The BiA*-MS planning class: search -> critical nodes -> smoothing, no ROS imports.

``Planner(config).plan(grid, start, goal)`` takes a :class:`~.grid.GridMap` and
start / goal poses in world coordinates (metres and radians, the map frame)
and returns one :class:`PlanResult`. Failures are statuses, never exceptions.
The inflated grid, its reachability labels and the search structure are cached
per map and per inflation settings, so a second call on the same map only
pays for the search.
"""
from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Callable, Sequence

import numpy as np

from . import critical_nodes as cn
from . import search as srch
from .budget import Budget, PlanInterrupted, now
from .config import (ALGORITHMS, CRITICAL_METHODS, DISTANCES, HEURISTIC_TARGETS, HEURISTICS,
                     MAP_KINDS, STOP_RULES, apply_overrides, composed, field_errors, spec)
from .costmap import cost_layers
from .grid import GridMap
from .inflation import InflatedGrid, inflate
from .labels import free_labels
from .map_key import map_key
from .polyline import headings, path_length
from .search.landmarks import (LANDMARK_MEMORY_CAP_BYTES, borrow_landmarks, envelope,
                               landmark_source)
from .metrics import trajectory_metrics
from .smoothing import SMOOTHERS, SmoothingOptions, SmoothResult, smooth_safe
from .smoothing.corridor import CorridorOptions
from .smoothing.min_snap.solvers import QP_SOLVERS as _MIN_SNAP_SOLVERS
from .trajectory import Limits, Trajectory
from .visibility import checked_cost
from .warmup import ensure_warm

_LOG = logging.getLogger(__name__)

QP_SOLVERS = _MIN_SNAP_SOLVERS  # banded (default, exact) | osqp | kkt

#: Every status a plan can end with (the CLI's ``status``, the node's diagnostics).
STATUSES = ("ok", "start_outside_map", "goal_outside_map", "start_occupied", "goal_occupied",
            "no_path", "timeout", "cancelled", "invalid_input")

#: The ``balanced`` preset: the paper's optimized bidirectional loop aiming at the other
#: search's current node (eq. 5/7) with the constant weight 1.5 instead of e^h, the
#: differential heuristic over 4 landmarks (exact distances, so the keys know about walls)
#: and the any-angle ``theta`` critical node pass.  Why these: docs/decisions.md (chosen by
#: ``python -m biastar_ms_ros.bench.study``; its numbers in docs/results.md, section study).
BALANCED_PRESET = dict(algorithm="optimized", heuristic="weighted", weight=1.5,
                       heuristic_target="current", landmarks=4, critical_method="theta")

#: The ``bounded`` preset in COSTMAP mode: weighted A* (unidirectional, f = g + w h,
#: w = 1.05) on the differential heuristic over 8 landmarks (exact distances of the map's
#: own move costs, so they know the costs) with the octile base distance and the any-angle
#: ``theta`` critical nodes.
#: Bound: h = max(octile, landmark terms) is consistent (every term is, and the
#: multipliers are >= 1), weighted A* with a consistent h that never reopens a closed node
#: returns a raw path whose weighted cost is <= w x the optimum (up to the 2^-32 key
#: quantum; test/planning/search/test_bounded.py checks it against an independent
#: Dijkstra).  ``theta`` never makes the path costlier than the raw one, so the critical
#: path is bounded by the same w x the 8-connected optimum; relative to A* + ``theta`` no
#: bound holds (the any-angle pass may shorten the two raw paths by different amounts:
#: docs/results.md shows the worst case).  The landmark count is capped by the memory the
#: map allows (at least 1 landmark then, see :func:`effective_landmarks`); the bound does
#: not depend on it.  Its per-map set-up is K Dijkstra passes (docs/results.md, section
#: costmaps).  The cost-aware configuration of costmap mode.
BOUNDED_PRESET = dict(algorithm="astar", heuristic="weighted", weight=1.05, landmarks=8,
                      distance="octile", critical_method="theta")
#: The ``bounded`` preset in OCCUPANCY mode, the short-path preset: jump point search
#: (:mod:`~.search.jps`, uniform costs only) on the differential heuristic over 8 landmarks
#: with the octile base distance, and the ``theta`` critical nodes.  Bound: the raw path is
#: OPTIMAL (its length is A*'s, bound 1.0: JPS is A* over the jump points, and h =
#: max(octile, landmark terms) is consistent; test/planning/search/test_jps.py checks it
#: against an independent Dijkstra), and ``theta`` never makes it longer, so the critical
#: path is <= the 8-connected optimum.  Relative to A* + ``theta`` no bound holds (two
#: optimal raw paths of different shapes are shortened by different amounts:
#: docs/results.md, section study, shows the worst case).  The landmarks are fitted to the
#: memory cap as in :data:`BOUNDED_PRESET` (same per-map set-up).
BOUNDED_OCCUPANCY_PRESET = dict(algorithm="jps", heuristic="auto", weight=1.0,
                                distance="octile", landmarks=8, critical_method="theta")
#: What ``algorithm: auto`` (the default) is in costmap mode: weighted A* with w = 1.5 on
#: the plain Euclidean h (cost <= 1.5 x the optimal weighted cost, same argument as
#: :data:`BOUNDED_PRESET`), no per-map set-up, so a costmap republished every second costs
#: nothing to prepare; the paper's e^h * h key is close to greedy and ignores the costs.
#: In occupancy mode ``auto`` is the paper's ``optimized`` (unchanged).
COSTMAP_DEFAULT = dict(algorithm="astar", heuristic="weighted", weight=1.5)
#: The presets by name (``algorithm=`` values that stand for several settings).
PRESETS: dict[str, dict[str, Any]] = {"balanced": BALANCED_PRESET, "bounded": BOUNDED_PRESET}
#: The presets whose settings differ in occupancy mode (they replace :data:`PRESETS`' there).
OCCUPANCY_PRESETS: dict[str, dict[str, Any]] = {"bounded": BOUNDED_OCCUPANCY_PRESET}


def effective_landmarks(cfg: "PlannerConfig", size: int) -> int:
    """The landmark count a plan with the resolved ``cfg`` uses on a search grid of ``size``
    padded cells: ``cfg.landmarks``, except for a preset that asks for more than the memory
    cap allows there (:func:`~.search.landmarks.landmarks_memory_error`): then as many as
    fit, at least 1 (an explicit ``landmarks`` above the cap stays an ``invalid_input``)."""
    k = int(cfg.landmarks)
    if not getattr(cfg, "_fit_landmarks", False) or k == 0:
        return k
    return max(1, min(k, LANDMARK_MEMORY_CAP_BYTES // (8 * int(size))))


def describe_algorithm(cfg: "PlannerConfig") -> str:
    """The configured algorithm in words, for the log line: what ``auto`` and a preset
    stand for in this ``map_kind``."""
    name = cfg.algorithm
    r = cfg.resolved()
    what = "jump point search (optimal)" if r.algorithm == "jps" else f"{r.algorithm}"
    if r.heuristic == "weighted":
        what += f", weighted h (w = {r.weight:g}: cost <= {r.weight:g} x optimal)" \
            if r.algorithm == "astar" else f", weighted h (w = {r.weight:g})"
    if r.landmarks:
        what += f", {r.landmarks} landmarks"
    if r.distance != "euclidean":
        what += f", {r.distance} h"
    if r.critical_method != "paper":
        what += f", {r.critical_method} critical nodes"
    if name == "auto":
        return (f"auto ({what} on this {cfg.map_kind} map; auto = the paper's optimized on "
                "occupancy maps, cost-aware weighted A* on costmaps)")
    return name if name == r.algorithm and name not in PRESETS else f"{name} ({what})"


@composed
class PlannerConfig:
    """Parameters of one planner (units in the names: metres, seconds).

    Composed per stage (planning/config.py): the fields are those of
    :class:`~.config.MapConfig` (``robot_radius_m``, ``occupied_threshold``,
    ``unknown_is_obstacle``, ``map_kind``, ``lethal_cost``, ``cost_weight``),
    :class:`~.config.SearchConfig` (``algorithm``, ``heuristic``, ``heuristic_target``,
    ``weight``, ``stop_rule``, ``landmarks``, ``distance``, ``tolerance_m``),
    :class:`~.config.CriticalConfig` (``critical_method``) and
    :class:`~.config.SmoothingConfig` (``smoother``, ``extra_control_points``,
    ``qp_solver``, ``max_velocity``, ``max_acceleration``, ``sample_period_s``,
    ``corridor_ramp_fraction``, ``max_collision_fixes``), flat, with their defaults, units,
    ranges and choices, plus the plan's own ``time_limit_s``. So
    ``PlannerConfig(algorithm="astar", smoother="corridor")`` and ``dataclasses.replace``
    work field by field, and ``config.map`` / ``.search`` / ``.critical`` / ``.smoothing``
    give each stage its part. ``algorithm``: ``auto`` (default: the paper's ``optimized``
    in occupancy mode, :data:`COSTMAP_DEFAULT` in costmap mode) or a preset (``balanced``,
    ``bounded``: :data:`PRESETS`, :data:`OCCUPANCY_PRESETS`), expanded by
    :meth:`resolved`; ``map_kind: costmap`` reads the map as a Nav2 costmap (see
    :mod:`~.costmap`).
    """

    time_limit_s: float = spec(5.0, float, "s", "a plan taking longer ends with status "
                               "'timeout', seconds (> 0)", range=(0.0, 1e6), min_exclusive=True,
                               param="max_planning_time", flag="--time-limit")

    def validate(self) -> list[str]:
        """Problems with this configuration (empty when it is valid): every field checked
        against its spec (range, choices, type; the search's own rule for ``weight`` and
        ``landmarks``)."""
        return field_errors(self)

    def resolved(self) -> "PlannerConfig":
        """The configuration with ``auto`` and a preset (:data:`PRESETS`; in occupancy mode
        :data:`OCCUPANCY_PRESETS` first) expanded into their settings (``auto``:
        ``optimized`` in occupancy mode, :data:`COSTMAP_DEFAULT` in costmap mode)."""
        if self.algorithm == "auto":
            if self.map_kind == "costmap":
                return replace(self, **COSTMAP_DEFAULT)
            return replace(self, algorithm="optimized")
        preset = PRESETS.get(self.algorithm)
        if self.map_kind != "costmap":
            preset = OCCUPANCY_PRESETS.get(self.algorithm, preset)
        if preset is None:
            return self
        out = replace(self, **preset)
        out._fit_landmarks = True  # type: ignore[attr-defined]  # see effective_landmarks
        return out


def config_from_overrides(overrides: dict[str, Any],
                          base: PlannerConfig | None = None) -> PlannerConfig:
    """A validated :class:`PlannerConfig`: ``base`` (default: the defaults) with the flat
    ``overrides`` (parameter or field names, e.g. a Nav2 planner id's ``<id>.<name>``
    values with the prefix stripped) applied; ValueError naming every unknown key or
    refused value (:func:`~.config.apply_overrides`)."""
    return apply_overrides(PlannerConfig() if base is None else base, overrides)


@dataclass
class PlanResult:
    """Everything one planning request produced.

    World arrays are metres in the map frame. ``smoothed`` is ``(M, 3)``
    ``(x, y, yaw)``, the trajectory's path sampled by arc length (poses at most one cell
    apart, every chord between them free), ``smoothed_times_s`` ``(M,)`` when the
    trajectory passes each pose; ``trajectory`` is the timed trajectory (seconds from the
    start of motion) or None. ``metrics`` holds expanded nodes, node counts,
    lengths (metres), clearance (metres), speed and acceleration maxima,
    integrated squared jerk and snap, collision fixes. ``times_ms`` holds
    ``search``, ``critical``, ``smooth`` and ``total`` (milliseconds).
    """

    status: str
    message: str = ""
    algorithm: str = ""
    start_cell: tuple[int, int] | None = None
    goal_cell: tuple[int, int] | None = None
    raw_cells: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    raw: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    critical_cells: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    critical: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    smoothed: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    smoothed_times_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    trajectory: Trajectory | None = None
    _mask: "np.ndarray | Callable[[], np.ndarray | None] | None" = field(default=None,
                                                                         repr=False)
    metrics: dict[str, Any] = field(default_factory=dict)
    times_ms: dict[str, float] = field(default_factory=dict)
    smoother_info: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def expanded_mask(self) -> np.ndarray | None:
        """bool (H, W): True where the search closed the cell, or None.  Built on first read
        (O(map)) from what the search kept: a plan whose mask nobody reads never builds it."""
        mask = self._mask
        if callable(mask):
            mask = self._mask = mask()
        return mask

    @expanded_mask.setter
    def expanded_mask(self, value: "np.ndarray | Callable[[], np.ndarray | None] | None"
                      ) -> None:
        self._mask = value


CancelFlag = Callable[[], bool] | threading.Event | None


def _finite_pose(p: Sequence[float]) -> bool:
    try:
        return len(p) >= 2 and all(math.isfinite(float(v)) for v in p)
    except (TypeError, ValueError):
        return False


class Planner:
    """BiA*-MS: search, critical node retention and smoothing on one map at a time.

    ``warm_up``: called by :meth:`plan` BEFORE the plan's time limit starts (the compiled
    kernels are compiled or loaded from numba's cache there, so ``time_limit_s`` never pays
    for it); returns (seconds, whether this call did the work).  The default,
    :func:`~.warmup.ensure_warm`, is asked with each plan's configuration and warms the
    kernels of that pipeline the process has not loaded yet (once per pipeline); another
    callable is called once, without arguments; None: no warm-up.  A plan that did the
    work reports it in ``times_ms['warm_up']`` and logs it (INFO, logger
    ``biastar_ms_ros.planning.planner``).
    """

    def __init__(self, config: PlannerConfig | None = None,
                 warm_up: Callable[[], tuple[float, bool]] | None = ensure_warm) -> None:
        self.config = config or PlannerConfig()
        errors = self.config.validate()
        if errors:
            raise ValueError("invalid planner configuration: " + "; ".join(errors))
        self._warm_up = warm_up  # None once called
        self._warm_lock = threading.Lock()
        self._cache = _PreparationCache()

    # ------------------------------------------------------------------ maps
    def prepare(self, grid: GridMap) -> InflatedGrid:
        """Prepare ``grid`` for this configuration and make it the planner's current map
        (a map's arrival): inflation, or in ``costmap`` mode the lethal cells (no inflation)
        and the cost grid, validated here once; reachability labels; the search grid.  Cached
        by content (:func:`~.map_key.map_key`), so the same cells republished in a new
        ``GridMap`` keep their preparation, landmark tables included.  Runs in the caller's
        thread, unbounded; plans meanwhile keep planning on the previous map.  The result is
        never recycled or changed while anyone holds it (its ``grid`` is ``grid``)."""
        entry = self._cache.get(grid, self.config, declare=True)
        inflated = entry.inflated
        return inflated if inflated.grid is grid else replace(inflated, grid=grid)

    def _prepared(self, grid: GridMap, acquire: bool = False,
                  budget: Budget | None = None) -> "_Prepared":
        """The preparation of ``grid`` for this configuration (see :class:`_PreparationCache`);
        ``acquire``: count a user of it; ``budget``: bound the wait (PlanInterrupted)."""
        return self._cache.get(grid, self.config, acquire=acquire, budget=budget)

    def check_endpoints(self, grid: GridMap, start: Sequence[float], goal: Sequence[float],
                        tolerance_m: float = 0.0) -> tuple[str, str] | None:
        """What :meth:`plan` would say about ``start`` and ``goal`` (``(x, y[, yaw])``, metres,
        map frame) before any search, as ``(status, message)`` with :meth:`plan`'s words
        (the same check, :func:`_endpoint_check`), or None when those checks pass:
        ``invalid_input`` (a pose or the tolerance not finite), ``start_outside_map``,
        ``goal_outside_map``, then, when ``tolerance_m`` is 0 (with a tolerance an occupied
        end may move: the plan searches for the nearest free cell), ``start_occupied`` and
        ``goal_occupied``.  ``no_path`` is left to the plan.  Cheap enough for a callback:
        it uses this planner's preparation of ``grid`` and never replaces it (a ``grid``
        other than the planner's current map gets the outside-the-map checks only); only a
        planner that holds no map yet prepares ``grid`` here."""
        entry = self._cache.cached(grid, self.config) if isinstance(grid, GridMap) else None
        if entry is None and self._cache.empty() and isinstance(grid, GridMap):
            entry = self._prepared(grid)
        exact = isinstance(tolerance_m, (int, float)) and tolerance_m <= 0  # no end may move
        inflated = entry.inflated if entry is not None and exact else None
        status, message, _s, _g = _endpoint_check(grid, inflated, start, goal, tolerance_m)
        return None if status in ("ok", "no_path") else (status, message)

    def _acquire(self, grid: GridMap, cfg: "PlannerConfig",
                 budget: Budget | None = None) -> "_Prepared":
        """The preparation a plan uses, marked in use until :meth:`_release` (a plan finishes
        on the grid it started with).  Its build, or the wait for a build another thread
        runs, counts against the plan's ``budget`` (:class:`PlanInterrupted` naming ``map
        preparation``; the build goes on and the next plan on that map finds it ready)."""
        if config_matches(self.config, cfg):
            return self._prepared(grid, acquire=True, budget=budget)
        # A per-call configuration with other map settings: built for this plan, not cached.
        return _PreparationCache.run_build(grid, cfg, None, budget, user=True)

    def _release(self, entry: "_Prepared") -> None:
        self._cache.release(entry)

    # ------------------------------------------------------------------ plan
    def plan(self, grid: GridMap, start: Sequence[float], goal: Sequence[float],
             cancel: CancelFlag = None, tolerance_m: float | None = None,
             config: PlannerConfig | None = None) -> PlanResult:
        """Plan from ``start`` to ``goal``, each ``(x, y)`` or ``(x, y, yaw)`` in metres and
        radians in the map frame. Never raises for bad input: see ``PlanResult.status``.
        The time limit starts after the warm-up of the first plan (see the class notes);
        ``times_ms['total']`` is the time from there."""
        warm_s = self._warm_kernels(config or self.config)
        t0 = now()  # the budget's clock
        cfg = (config or self.config).resolved()
        entry = None
        try:
            # The request's own checks (map, finite poses and tolerance, ends inside the map)
            # come before the map's preparation: bad input is answered as such, whatever the
            # budget, and prepares nothing.
            tol = cfg.tolerance_m if tolerance_m is None else tolerance_m
            status, msg, s, g = _endpoint_check(grid, None, start, goal, tol)
            if status != "ok":
                result = PlanResult(status=status, algorithm=cfg.algorithm, message=msg)
            else:
                budget = Budget(t0 + cfg.time_limit_s, cancel)  # the whole plan's (every stage)
                entry = self._acquire(grid, cfg, budget)
                result = self._plan(grid, entry, start, goal, s, g, float(tol), cfg, budget)
        except PlanInterrupted as exc:  # the map's preparation did not finish in the budget
            result = PlanResult(status=exc.status, algorithm=cfg.algorithm, message=str(exc))
        except Exception as exc:  # the planner boundary: report, never raise
            result = PlanResult(status="invalid_input", algorithm=cfg.algorithm,
                                message=f"planning failed: {type(exc).__name__}: {exc}")
        finally:
            if entry is not None:
                self._release(entry)
        result.times_ms["total"] = (now() - t0) * 1e3
        if warm_s is not None:
            result.times_ms["warm_up"] = warm_s * 1e3
        return result

    def _warm_kernels(self, config: PlannerConfig) -> float | None:
        """Run the warm-up (before the plan's deadline): its seconds when this call did the
        work, else None.  The default (:func:`~.warmup.ensure_warm`) is asked on every plan
        with the plan's ``config`` (free once that pipeline's kernels are loaded; a pipeline
        this process has not warmed, e.g. a per-request configuration, is warmed here and
        logged); another ``warm_up`` callable is called once.  A failing warm-up is logged
        and not retried."""
        if self._warm_up is ensure_warm:
            try:
                seconds, ran = ensure_warm(config)
            except Exception as exc:  # noqa: BLE001 - the plan reports its own errors
                _LOG.warning("warm-up of the compiled kernels failed: %s: %s",
                             type(exc).__name__, exc)
                self._warm_up = None
                return None
            if not ran:
                return None
            _LOG.info("compiled kernels of this plan's pipeline ready in %.2f s (compiled or "
                      "loaded from numba's cache before the plan; not counted in its time "
                      "limit)", seconds)
            return float(seconds)
        if self._warm_up is None:
            return None
        with self._warm_lock:  # a concurrent first plan waits here, outside its time limit
            warm, self._warm_up = self._warm_up, None
            if warm is None:
                return None
            try:
                seconds, ran = warm()
            except Exception as exc:  # noqa: BLE001 - the plan reports its own errors
                _LOG.warning("warm-up of the compiled kernels failed: %s: %s",
                             type(exc).__name__, exc)
                return None
        if not ran:
            return None
        _LOG.info("compiled kernels ready in %.2f s (compiled or loaded from numba's cache before "
                  "this process's first plan; not counted in its time limit)", seconds)
        return float(seconds)

    def _plan(self, grid, entry: "_Prepared", start, goal, s: tuple[int, int],
              g: tuple[int, int], tol_m: float, cfg: PlannerConfig,
              budget: Budget) -> PlanResult:
        """Resolve the end cells ``s`` and ``g`` (those of ``start`` and ``goal``, which
        passed :func:`_endpoint_check`'s checks up to the map's preparation) on the
        prepared map (:func:`_resolve_endpoints`, tolerance ``tol_m``), then run the stages
        within ONE ``budget`` (the plan's: ``t0 + time_limit_s``, ``cancel``); a spent
        budget becomes the plan's status here, and only here."""
        res = PlanResult(status="ok", algorithm=cfg.algorithm)
        s, g, status, msg = _resolve_endpoints(entry.inflated, s, g, tol_m)
        if status != "ok":
            return replace(res, status=status, message=msg)
        res.start_cell, res.goal_cell = s, g
        try:
            return self._stages(res, grid, entry, start, goal, cfg, budget)
        except PlanInterrupted as exc:  # the one mapping of a stop: its status, its message
            return replace(res, status=exc.status, message=str(exc))

    def _stages(self, res: PlanResult, grid: GridMap, entry: "_Prepared", start: Sequence[float],
                goal: Sequence[float], cfg: PlannerConfig, budget: Budget) -> PlanResult:
        """Landmark set-up, search, critical node retention and smoothing on ``res`` (filled
        in place, so a stop keeps what the stages before it produced); each stage polls
        ``budget`` and the boundaries between them check it: a spent budget raises
        :class:`~.budget.PlanInterrupted` naming the stage."""
        inflated, sgrid = entry.inflated, entry.sgrid
        s, g = res.start_cell, res.goal_cell
        landmarks = effective_landmarks(cfg, sgrid.size)
        if landmarks:
            failed = _landmark_setup(res, sgrid, landmarks, budget)
            if failed is not None:
                return failed

        # Stage 1: search.
        budget.check("search", "before it started")
        with _timed(res.times_ms, "search"):
            sres = srch.search(
                sgrid, s, g, algorithm=cfg.algorithm,
                heuristic=None if cfg.heuristic == "auto" else cfg.heuristic, weight=cfg.weight,
                target=None if cfg.heuristic_target == "auto" else cfg.heuristic_target,
                stop_rule=cfg.stop_rule, budget=budget, labels=inflated.labels,
                landmarks=landmarks, distance=cfg.distance)
        res.expanded_mask = lambda: sres.expanded_mask  # built when read (O(map))
        res.metrics.update(expanded=int(sres.expanded), expanded_forward=int(sres.expanded_forward),
                           expanded_backward=int(sres.expanded_backward),
                           raw_cost=float(sres.cost))
        if sres.interrupted is not None:
            raise sres.interrupted
        if sres.status != "ok":
            return replace(res, status=sres.status, message=sres.message or sres.status)
        raw_cells = np.asarray(sres.path, dtype=np.int64)
        res.raw_cells = raw_cells
        res.raw = grid.cells_to_world(raw_cells)

        # Stage 2: critical node retention (polls the budget between bounded units of
        # compiled work and per string-pulling move).
        budget.check(cn.STAGE, "before it started")
        with _timed(res.times_ms, "critical"):
            if cfg.critical_method == "none":
                crit_cells = raw_cells
            else:
                # On a costmap a shortcut must not cost more than the path part it replaces.
                weighted = {} if entry.cost is None else {"cost": entry.cost}
                crit_cells = np.asarray(cn.critical_nodes(inflated.blocked, raw_cells,
                                                          method=cfg.critical_method,
                                                          budget=budget, **weighted),
                                        dtype=np.int64)
            res.critical_cells = crit_cells
            res.critical = grid.cells_to_world(crit_cells)
        res.metrics.update(
            raw_nodes=int(len(raw_cells)), critical_nodes=int(len(crit_cells)),
            raw_length_m=path_length(res.raw), critical_length_m=path_length(res.critical),
            raw_turns=int(cn.count_turns(raw_cells)), critical_turns=int(cn.count_turns(crit_cells)))

        # Stage 3: smoothing into a timed trajectory (polled between QP solves; every QP
        # solve gets the time left as its own time limit).
        budget.check("smoothing", "before it started")
        return self._smooth(res, cfg, grid, inflated, start, goal, budget)

    def _smooth(self, res: PlanResult, cfg: PlannerConfig, grid: GridMap, inflated: InflatedGrid,
                start: Sequence[float], goal: Sequence[float], budget: Budget) -> PlanResult:
        """Stage 3: ``res.critical`` -> ``res.trajectory`` (timed), ``res.smoothed`` (the
        path by arc length, poses at most one cell apart, chords free) and its metrics,
        within ``budget`` (polled between solves; the time left is each QP solve's limit)."""
        start_yaw = float(start[2]) if len(start) > 2 else 0.0
        goal_yaw = float(goal[2]) if len(goal) > 2 else None
        limits = Limits(max_velocity=cfg.max_velocity, max_acceleration=cfg.max_acceleration)
        options = SmoothingOptions(method=cfg.smoother, max_insertions=cfg.max_collision_fixes,
                                   extra_control_points=cfg.extra_control_points,
                                   solver=cfg.qp_solver, sample_period_s=cfg.sample_period_s,
                                   corridor=CorridorOptions(
                                       ramp_fraction=float(cfg.corridor_ramp_fraction)),
                                   budget=budget)
        with _timed(res.times_ms, "smooth"):  # a stop raises PlanInterrupted (stage smoothing)
            sm = smooth_safe(res.critical, limits, inflated.points_free, 0.5 * grid.resolution,
                             options, inflated=inflated)
        if sm.status != "ok":
            return replace(res, status="invalid_input", message=f"smoothing: {sm.message}")
        traj = sm.trajectory
        res.trajectory = traj
        path = sm.path if sm.path is not None else traj.positions()
        if goal_yaw is None:
            goal_yaw = float(traj.heading[-1]) if len(traj.t) else start_yaw
        res.smoothed = (np.column_stack([path, headings(path, goal_yaw, start_yaw)])
                        if len(path) else np.zeros((0, 3)))
        res.smoothed_times_s = (np.asarray(sm.path_times_s, dtype=float)
                                if sm.path_times_s is not None else np.asarray(traj.t, float))
        res.smoother_info = dict(solver=sm.solver_used, fallback=sm.fallback,
                                 collision_free=bool(sm.collision_free), message=sm.message,
                                 control_points=int(len(sm.control_points)),
                                 corridor_boxes=int(len(sm.corridor.boxes)) if sm.corridor else 0)
        try:
            res.metrics.update(stage3_metrics(traj, sm, inflated, limits,
                                              float(res.metrics.get("critical_length_m", 0.0)),
                                              budget))
        except PlanInterrupted as exc:  # the clearance scan polls the budget too
            return replace(res, status=exc.status, message=str(exc), trajectory=None,
                           smoothed=np.zeros((0, 3)), smoothed_times_s=np.zeros(0))
        if not sm.collision_free:
            res.message = (f"{cfg.smoother} trajectory is NOT collision-free "
                           f"({sm.message})")
        elif sm.fallback:
            res.message = f"smoother fell back to {sm.fallback}: {sm.message}"
        return res


    # ------------------------------------------------------------------ through poses
    def plan_through(self, grid: GridMap, start: Sequence[float],
                     goals: Sequence[Sequence[float]], cancel: CancelFlag = None,
                     tolerance_m: float | None = None,
                     config: PlannerConfig | None = None) -> PlanResult:
        """One plan from ``start`` through every pose of ``goals`` in order (each ``(x, y)``
        or ``(x, y, yaw)``, metres and radians, map frame): one timed trajectory.

        Each leg is searched and reduced to its critical nodes (stages 1-2, as :meth:`plan`
        with no smoothing); the legs' critical nodes, joined at the intermediate goals'
        cells, are smoothed ONCE (stage 3). The intermediate goals are interior waypoints:
        the trajectory passes their cell centres (minimum snap passes its waypoints; the
        other smoothers stay within their corridor) with velocity free and continuous, at
        rest only at the start and the last goal; their headings are ignored. One time
        limit (``time_limit_s``) covers every leg and the smoothing. A leg that fails ends
        the plan with that leg's status (``goal_occupied`` for an occupied intermediate
        goal, ...), a message naming the leg, and ``metrics['failed_leg']`` (1-based).
        ``tolerance_m`` applies to every leg; a leg starts where the previous one ended.
        """
        t0 = now()  # the budget's clock
        cfg = (config or self.config).resolved()
        deadline = t0 + cfg.time_limit_s
        legs: list[PlanResult] = []
        here = tuple(float(v) for v in start)
        n = len(goals)
        if n == 0:
            return PlanResult(status="invalid_input", algorithm=cfg.algorithm,
                              message="no goals to plan through")
        for i, goal in enumerate(goals):
            remaining = deadline - now()
            leg_cfg = replace(cfg, smoother="none", time_limit_s=max(remaining, 1e-9))
            res = self.plan(grid, here, goal, cancel=cancel, tolerance_m=tolerance_m,
                            config=leg_cfg) if remaining > 0 else PlanResult(
                status="timeout", algorithm=cfg.algorithm, message="time limit reached")
            if not res.ok:
                g = tuple(float(v) for v in goal)[:2]
                res.metrics["failed_leg"] = i + 1
                res.message = (f"leg {i + 1} of {n} (to ({g[0]:.3f}, {g[1]:.3f})): "
                               f"{res.message or res.status}")
                res.times_ms["total"] = (now() - t0) * 1e3
                return res
            legs.append(res)
            end = res.critical[-1] if len(res.critical) else here[:2]
            here = (float(end[0]), float(end[1])) + tuple(float(v) for v in goal)[2:3]
        # Join the legs: each later leg starts at the previous one's last cell.
        raw_cells = np.concatenate([legs[0].raw_cells] + [r.raw_cells[1:] for r in legs[1:]])
        crit_cells = np.concatenate([legs[0].critical_cells]
                                    + [r.critical_cells[1:] for r in legs[1:]])
        res = PlanResult(status="ok", algorithm=cfg.algorithm, start_cell=legs[0].start_cell,
                         goal_cell=legs[-1].goal_cell, raw_cells=raw_cells,
                         raw=grid.cells_to_world(raw_cells), critical_cells=crit_cells,
                         critical=grid.cells_to_world(crit_cells))
        res.expanded_mask = lambda: _union_mask(legs)
        for k in ("search", "critical"):
            res.times_ms[k] = float(sum(r.times_ms.get(k, 0.0) for r in legs))
        res.metrics.update(expanded=int(sum(r.metrics.get("expanded", 0) for r in legs)),
                           legs=n, raw_nodes=int(len(raw_cells)),
                           critical_nodes=int(len(crit_cells)),
                           raw_length_m=path_length(res.raw),
                           critical_length_m=path_length(res.critical))
        budget = Budget(deadline, cancel)  # what is left of the plan's budget
        status = budget.stop_status()
        if status is not None:
            res = replace(res, status=status, message=f"{status} before smoothing")
        else:
            entry = self._acquire(grid, cfg)
            try:
                res = self._smooth(res, cfg, grid, entry.inflated, start, goals[-1], budget)
            except Exception as exc:  # the planner boundary: report, never raise
                res = replace(res, status="invalid_input",
                              message=f"planning failed: {type(exc).__name__}: {exc}")
            finally:
                self._release(entry)
        res.times_ms["total"] = (now() - t0) * 1e3
        return res


def stage3_metrics(traj: Trajectory, sm: SmoothResult, inflated: InflatedGrid, limits: Limits,
                   critical_length_m: float, budget: Budget | None = None) -> dict[str, Any]:
    """The metrics of stage 3, the same for every smoother: duration (s) and its ratio to
    the trapezoid bound critical length / v_max + v_max / a_max, length (m), maxima,
    max curvature (1/m), min clearance (m, exact: ``inflated.min_clearance_m`` of the samples,
    polling ``budget``: :class:`PlanInterrupted`, stage ``metrics``), integrated squared jerk
    and snap, QP solves, fallback."""
    m = trajectory_metrics(traj, polynomial=sm.polynomial)
    pts = traj.positions()
    bound = critical_length_m / limits.max_velocity + limits.max_velocity / limits.max_acceleration
    duration = float(m["duration"])
    return dict(
        smoothed_length_m=float(m["length"]),
        duration_s=duration,
        duration_ratio=duration / bound if critical_length_m > 0 else 1.0,
        max_speed=float(m["max_speed"]),
        max_acceleration=float(m["max_acceleration"]),
        max_curvature=float(m["max_curvature"]),
        integrated_jerk_sq=float(m["integrated_jerk_sq"]),
        integrated_snap_sq=float(m["integrated_snap_sq"]),
        min_clearance_m=inflated.min_clearance_m(pts, budget=budget),
        collision_fixes=int(sm.collision_fixes), smoother_fallback=sm.fallback,
        smoother_solves=int(sm.iterations), collision_free=bool(sm.collision_free))


def _resolved_landmarks(c: PlannerConfig) -> int:
    """``c.resolved().landmarks`` without building the resolved configuration (the same
    lookup as :meth:`PlannerConfig.resolved`)."""
    if c.algorithm == "auto":
        settings = COSTMAP_DEFAULT if c.map_kind == "costmap" else {}
    else:
        preset = PRESETS.get(c.algorithm)
        if c.map_kind != "costmap":
            preset = OCCUPANCY_PRESETS.get(c.algorithm, preset)
        settings = preset or {}
    return settings.get("landmarks", c.landmarks)


def _prepare_key(c: PlannerConfig) -> tuple:
    """The settings a map's preparation depends on."""
    if c.map_kind == "costmap":
        return ("costmap", c.lethal_cost, float(c.cost_weight), c.unknown_is_obstacle,
                _resolved_landmarks(c))
    return ("occupancy", c.robot_radius_m, c.occupied_threshold, c.unknown_is_obstacle,
            _resolved_landmarks(c))


def config_matches(a: PlannerConfig, b: PlannerConfig) -> bool:
    """Whether two configurations share a prepared map (inflation or cost layers)."""
    return _prepare_key(a) == _prepare_key(b)


@dataclass(eq=False)
class _Prepared:
    """One map prepared for planning: the blocked cells (``inflated``), the search grid
    (with its landmark tables, filled by the first plans), the per-cell cost multiplier
    (costmap mode: a checked view of the search grid's multipliers; else None).  Never
    recycled: its arrays live while a plan or a caller of :meth:`Planner.prepare` holds
    them.  ``users``: plans running on it."""

    key: tuple | None
    inflated: InflatedGrid
    sgrid: Any
    cost: np.ndarray | None = None
    users: int = 0


#: Seconds between two polls of a plan's budget while it waits for a map's preparation.
PREPARE_POLL_S = 0.005


class _Build:
    """A preparation under way (single flight: every request for the same key waits for it)."""

    def __init__(self, seq: int) -> None:
        self.seq = seq
        self.done = threading.Event()
        self.entry: _Prepared | None = None
        self.error: BaseException | None = None


class _PreparationCache:
    """The planner's prepared maps, keyed on content (:func:`~.map_key.map_key` plus the
    settings the preparation depends on), never on the message object.

    Rules (issue 25 item 2, issue 22 target 4):

    * ``current``: the map :meth:`Planner.prepare` declared last (a map's arrival), or,
      while none is declared, the map the last plan prepared.  ``other``: the map of a plan
      on another map while one is declared (e.g. a plan on the previous map that started
      just as the new one arrived): it never evicts the declared map; a new declaration
      drops it.
    * A build runs outside the lock: plans on the current map go on planning meanwhile and
      never wait for another map's build.  One build per key at a time; other requests for
      that key wait for it.  A plan's wait (and its own build, run on a helper thread) polls
      its :class:`~.budget.Budget` every :data:`PREPARE_POLL_S` and ends with
      :class:`~.budget.PlanInterrupted` (stage ``map preparation``); the build goes on and is
      cached for the next plan.  :meth:`Planner.prepare` builds in the caller's thread.
    * A build finishing after one requested later was installed is not installed (an older
      map never evicts a newer one); its requester still gets it.
    * Nothing is ever recycled: an entry's arrays are freed when no plan and no caller
      holds them any more (a preparation handed out never changes under its holder).
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._current: _Prepared | None = None
        self._current_seq = 0
        self._declared = False
        self._other: _Prepared | None = None
        self._builds: dict[tuple, _Build] = {}
        self._seq = 0

    def empty(self) -> bool:
        with self._lock:
            return self._current is None and self._other is None and not self._builds

    def _lookup(self, key: tuple) -> _Prepared | None:
        for entry in (self._current, self._other):
            if entry is not None and entry.key == key:
                return entry
        return None

    def cached(self, grid: GridMap, c: PlannerConfig) -> _Prepared | None:
        """The finished preparation of ``grid`` if the cache holds one (never builds)."""
        key = map_key(grid) + _prepare_key(c)
        with self._lock:
            return self._lookup(key)

    def get(self, grid: GridMap, c: PlannerConfig, acquire: bool = False,
            budget: Budget | None = None, declare: bool = False) -> _Prepared:
        """The preparation of ``grid`` for ``c``: cached, or built (see the class notes)."""
        key = map_key(grid) + _prepare_key(c)
        while True:
            with self._lock:
                entry = self._lookup(key)
                if entry is not None:
                    if acquire:
                        entry.users += 1
                    if declare and entry is not self._current:
                        self._install(entry, self._seq + 1, declare=True)
                        self._seq += 1
                    elif declare:
                        self._declared, self._other = True, None
                    return entry
                build = self._builds.get(key)
                owner = build is None
                if owner:
                    self._seq += 1
                    build = self._builds[key] = _Build(self._seq)
            if owner:
                return self._run(build, grid, c, key, acquire, budget, declare)
            _wait(build, budget)  # another thread builds this map: wait, then look again
            if build.error is not None:
                raise build.error

    def _run(self, build: _Build, grid: GridMap, c: PlannerConfig, key: tuple,
             acquire: bool, budget: Budget | None, declare: bool) -> _Prepared:
        with self._lock:
            prev = self._current  # its landmark tables may serve the new map (_build)

        def work() -> None:
            try:
                entry = _build(grid, c, key, prev)
            except BaseException as exc:  # noqa: BLE001 - handed to every waiter
                with self._lock:
                    build.error = exc
                    del self._builds[key]
                build.done.set()
                return
            with self._lock:
                del self._builds[key]
                if build.seq > self._current_seq or self._current is None:
                    self._install(entry, build.seq, declare)
                elif not declare and self._declared:
                    self._other = entry
                build.entry = entry
            build.done.set()

        if budget is None or budget.deadline is None and budget.cancel is None:
            work()  # prepare(): in the caller's thread
        else:
            threading.Thread(target=work, name="biastar-prepare", daemon=True).start()
            _wait(build, budget)
        if build.error is not None:
            raise build.error
        entry = build.entry
        if acquire:
            with self._lock:
                entry.users += 1
        return entry

    def _install(self, entry: _Prepared, seq: int, declare: bool) -> None:
        """Make ``entry`` current or (a plan's map while another is declared) ``other``;
        under the lock."""
        if declare or not self._declared:
            if entry is self._other:
                self._other = None
            self._current, self._current_seq = entry, seq
            self._declared = self._declared or declare
            if declare:
                self._other = None
        else:
            self._other = entry

    def release(self, entry: _Prepared) -> None:
        with self._lock:
            entry.users -= 1

    @staticmethod
    def run_build(grid: GridMap, c: PlannerConfig, key: tuple | None,
                  budget: Budget | None, user: bool = False) -> _Prepared:
        """An uncached build for one plan (a per-call configuration), bounded like a cached
        one: on a helper thread while the caller polls ``budget``."""
        build = _Build(0)

        def work() -> None:
            try:
                build.entry = _build(grid, c, key)
            except BaseException as exc:  # noqa: BLE001 - re-raised in the caller
                build.error = exc
            build.done.set()

        threading.Thread(target=work, name="biastar-prepare", daemon=True).start()
        _wait(build, budget)
        if build.error is not None:
            raise build.error
        if user:
            build.entry.users += 1
        return build.entry


def _wait(build: _Build, budget: Budget | None) -> None:
    """Wait for ``build``, polling ``budget`` (PlanInterrupted at its end)."""
    if budget is None:
        build.done.wait()
        return
    while not build.done.wait(PREPARE_POLL_S):
        budget.check("map preparation", "the preparation goes on; the next plan on this map "
                                        "uses it")


def _build(grid: GridMap, c: PlannerConfig, key: tuple | None,
           prev: "_Prepared | None" = None) -> _Prepared:
    """Prepare ``grid`` for configuration ``c`` (new arrays, never shared with another
    preparation).  In ``costmap`` mode the cost multiplier is coded (the map's cells index a
    256-entry table, finite, >= 1, checked once): no stage checks its cells.  With
    landmarks, a map that updates ``prev`` (the planner's current map: same shape, at most
    :data:`LANDMARK_UPDATE_FRACTION` of the cells changed) shares its landmark tables
    (:func:`_share_landmarks`)."""
    if c.map_kind == "costmap":
        layers = cost_layers(grid, c.lethal_cost, float(c.cost_weight), c.unknown_is_obstacle)
        free_labels(layers.blocked, out=layers.labels)  # 4-connectivity, as inflate()
        inflated = InflatedGrid(grid=grid, radius_m=0.0, occupied=layers.blocked,
                                blocked=layers.blocked, labels=layers.labels,
                                occupied_threshold=c.lethal_cost,
                                unknown_is_obstacle=c.unknown_is_obstacle)
        # the search grid keeps a read-only view of the lethal cells (no stage writes them)
        sgrid = srch.SearchGrid.from_blocked(layers.blocked, cost=layers.coded,
                                             share_blocked=True)
        # Stage 2 reads the search grid's own coded multipliers (1 B per padded cell and the
        # 256-entry table, 1 on blocked cells as the layer): no float64 grid anywhere.
        cost = checked_cost(sgrid.cost)
    else:
        cost = None
        inflated = inflate(grid, c.robot_radius_m, c.occupied_threshold, c.unknown_is_obstacle)
        # The search grid keeps a read-only view of the inflated mask (1 B per cell less):
        # no stage writes a prepared map.
        sgrid = srch.SearchGrid.from_blocked(inflated.blocked, share_blocked=True)
    # The landmarks (K Dijkstra passes, per map) are set up by the first plan, within its
    # time limit (_landmark_setup), not here: a map's arrival never blocks on them.
    if prev is not None and effective_landmarks(c.resolved(), sgrid.size):
        _share_landmarks(prev, grid, sgrid)
    return _Prepared(key=key, inflated=inflated, sgrid=sgrid, cost=cost)


#: Largest share of changed cells for which a new map counts as an update of the previous
#: one and shares its landmark tables (above it, it sets up its own).
LANDMARK_UPDATE_FRACTION = 0.05


def _share_landmarks(prev: "_Prepared", grid: GridMap, sgrid: Any) -> None:
    """Let ``sgrid`` (the new map ``grid``) use the landmark tables ``prev``'s grid uses,
    when ``grid`` is an update of ``prev``'s map (same shape, at most
    :data:`LANDMARK_UPDATE_FRACTION` of the cells changed): directly when no cost went down
    and no cell became free there (the tables stay admissible and consistent, proof in
    :mod:`~.search.landmarks`), else through the cell-wise minimum of both metrics
    (:func:`~.search.landmarks.envelope`, whose tables the next plans set up once; every
    later map above it shares them).  The bounds of ``bounded`` hold either way."""
    old = prev.inflated.grid.data
    new = grid.data
    if old.shape != new.shape or prev.sgrid.has_cost != sgrid.has_cost:
        return
    if np.count_nonzero(old != new) > LANDMARK_UPDATE_FRACTION * new.size:
        return
    base = landmark_source(prev.sgrid)
    if borrow_landmarks(sgrid, base):  # a cost went down: share the envelope's tables
        borrow_landmarks(sgrid, envelope(base, sgrid))


def _landmark_setup(res: PlanResult, sgrid: Any, k: int, budget: Budget) -> PlanResult | None:
    """The map's K landmark tables (the first plans on a map pay for them, within their
    ``budget``; ``res.times_ms['landmarks']``): None when ready, the ``invalid_input`` result
    above the memory cap; a spent budget raises :class:`~.budget.PlanInterrupted` (stage
    ``landmark set-up``; the landmarks finished are kept: the next plan resumes there)."""
    if srch.landmarks_ready(sgrid) >= k:
        return None
    with _timed(res.times_ms, "landmarks"):
        try:
            srch.landmark_distances(sgrid, k, budget)
        except ValueError as exc:  # above the memory cap, checked before any work
            return replace(res, status="invalid_input", message=str(exc))
    return None


def _union_mask(legs: list[PlanResult]) -> np.ndarray | None:
    """The cells any leg's search closed (None when no leg has a mask)."""
    masks = [m for m in (r.expanded_mask for r in legs) if m is not None]
    return np.logical_or.reduce(masks) if masks else None


class _timed:
    """``with _timed(times_ms, name):`` records the wall time of the block in
    ``times_ms[name]`` (milliseconds), also when it raises (a stopped stage reports how
    long it ran).  A class, not a generator context manager: a third of the calls."""

    __slots__ = ("times_ms", "name", "t")

    def __init__(self, times_ms: dict[str, float], name: str) -> None:
        self.times_ms, self.name = times_ms, name

    def __enter__(self) -> None:
        self.t = time.perf_counter()

    def __exit__(self, *exc: Any) -> None:
        self.times_ms[self.name] = (time.perf_counter() - self.t) * 1e3


def _fmt_m(v: float) -> str:
    """A coordinate for a message: 3 decimals, or 6 significant digits when huge (1e308
    would otherwise print 309 digits)."""
    v = float(v)
    return f"{v:.3f}" if abs(v) < 1e9 else f"{v:.6g}"


def _outside_message(name: str, pose: Sequence[float]) -> str:
    return f"{name} ({_fmt_m(pose[0])}, {_fmt_m(pose[1])}) is outside the map"


def _occupied_message(name: str, cell: tuple[int, int]) -> str:
    return f"{name} cell {cell} is inside an obstacle or its inflation zone"


def _endpoint_check(grid: Any, inflated: InflatedGrid | None, start: Any, goal: Any,
                    tolerance_m: Any) -> tuple[str, str, tuple[int, int] | None,
                                               tuple[int, int] | None]:
    """The one endpoint check of :meth:`Planner.plan` and :meth:`Planner.check_endpoints`,
    in this order: a map (``invalid_input: no map``), finite poses (``(x, y[, yaw])``,
    metres, map frame) and tolerance (metres, finite, >= 0; else ``invalid_input``), both
    ends inside the map (``start_outside_map``, ``goal_outside_map``), then, given the
    ``inflated`` grid of ``grid`` (None: stop here), :func:`_resolve_endpoints` (an
    occupied end moved within the tolerance, ``*_occupied``, ``no_path``).  Returns
    (status, message, start cell, goal cell) with status ``ok`` when every check ran and
    passed; the cells ``(row, col)`` are the moved ones, None before they are known."""
    if not isinstance(grid, GridMap):
        return "invalid_input", "no map", None, None
    for name, pose in (("start", start), ("goal", goal)):
        if not _finite_pose(pose):
            return "invalid_input", f"{name} pose is not finite: {pose!r}", None, None
    try:
        tol = float(tolerance_m)
    except (TypeError, ValueError):
        tol = math.nan
    if not math.isfinite(tol) or tol < 0:
        return "invalid_input", f"tolerance must be finite and >= 0, got {tol}", None, None
    cells = []
    for name, pose in (("start", start), ("goal", goal)):
        cell = grid.world_to_cell(float(pose[0]), float(pose[1]))
        if cell is None:
            return f"{name}_outside_map", _outside_message(name, pose), None, None
        cells.append(cell)
    s, g = cells
    if inflated is None:
        return "ok", "", s, g
    s, g, status, msg = _resolve_endpoints(inflated, s, g, tol)
    return status, msg, s, g


def _resolve_endpoints(inflated: InflatedGrid, s: tuple[int, int], g: tuple[int, int],
                       tol_m: float) -> tuple[tuple[int, int], tuple[int, int], str, str]:
    """Validate start and goal cells ``(row, col)``; move an occupied one to the nearest
    free cell (by centre distance) within ``tol_m`` metres that is reachable from the other
    end. Both occupied: the start moves to its nearest free cell, the goal into that cell's
    component. A tolerance beyond the map's diagonal means the same as the diagonal."""
    blocked = inflated.blocked
    grid = inflated.grid
    tol_m = min(tol_m, math.hypot(grid.width, grid.height) * grid.resolution)
    s_free, g_free = not blocked[s], not blocked[g]
    if not s_free and not g_free and tol_m > 0:
        # Both occupied: move the start anywhere free, then the goal into its component.
        s2 = inflated.nearest_free(s, tol_m)
        if s2 is None:
            return s, g, "start_occupied", f"start cell {s} is occupied and no free cell is " \
                                           f"within {tol_m} m"
        s, s_free = s2, True
    if not s_free:
        label = inflated.labels[g] if g_free else None
        s2 = inflated.nearest_free(s, tol_m, label=label) if tol_m > 0 else None
        if s2 is None:
            return s, g, "start_occupied", (
                _occupied_message("start", s)
                + (f" and no reachable free cell is within {tol_m} m" if tol_m > 0 else ""))
        s = s2
    if not g_free:
        g2 = inflated.nearest_free(g, tol_m, label=inflated.labels[s]) if tol_m > 0 else None
        if g2 is None:
            return s, g, "goal_occupied", (
                _occupied_message("goal", g)
                + (f" and no reachable free cell is within {tol_m} m" if tol_m > 0 else ""))
        g = g2
    if not inflated.reachable(s, g):
        return s, g, "no_path", f"goal cell {g} is not reachable from start cell {s}"
    return s, g, "ok", ""


def _json_value(v: Any) -> Any:
    """Plain JSON value: numpy scalars unwrapped, non-finite floats (e.g. the infinite
    snap integral of a stop-and-turn trajectory) as None, since strict JSON has no inf."""
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def result_to_dict(result: PlanResult, grid: GridMap | None = None,
                   include_trajectory: bool = True) -> dict[str, Any]:
    """A JSON-ready summary of a result (the CLI's line format)."""
    out: dict[str, Any] = {
        "status": result.status, "message": result.message, "algorithm": result.algorithm,
        "expanded": int(result.metrics.get("expanded", 0)),
        "raw": result.raw.tolist(), "raw_length": float(result.metrics.get("raw_length_m", 0.0)),
        "critical": result.critical.tolist(),
        "critical_length": float(result.metrics.get("critical_length_m", 0.0)),
        "metrics": {k: _json_value(v) for k, v in result.metrics.items()},
        "times_ms": {k: round(float(v), 3) for k, v in result.times_ms.items()},
    }
    if include_trajectory and result.trajectory is not None:
        tr = result.trajectory
        out["trajectory"] = {k: np.asarray(getattr(tr, k)).tolist()
                             for k in ("t", "x", "y", "vx", "vy", "ax", "ay")}
    return out


__all__ = ["ALGORITHMS", "BALANCED_PRESET", "BOUNDED_OCCUPANCY_PRESET", "BOUNDED_PRESET",
           "COSTMAP_DEFAULT", "OCCUPANCY_PRESETS",
           "CRITICAL_METHODS", "DISTANCES", "HEURISTICS", "HEURISTIC_TARGETS", "MAP_KINDS",
           "PRESETS", "QP_SOLVERS", "SMOOTHERS", "STOP_RULES", "PlanResult", "Planner",
           "PlannerConfig", "STATUSES", "asdict", "config_from_overrides",
           "describe_algorithm", "effective_landmarks", "result_to_dict"]
