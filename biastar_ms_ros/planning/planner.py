"""The BiA*-MS planning class: search -> critical nodes -> smoothing, no ROS imports.

``Planner(config).plan(grid, start, goal)`` takes a :class:`~.grid.GridMap` and
start / goal poses in world coordinates (metres and radians, the map frame)
and returns one :class:`PlanResult`. Failures are statuses, never exceptions.
The inflated grid, its reachability labels and the search structure are cached
per map and per inflation settings, so a second call on the same map only
pays for the search.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Callable, Sequence

import numpy as np

from . import critical_nodes as cn
from . import search as srch
from .grid import DEFAULT_OCCUPIED_THRESHOLD, GridMap, InflatedGrid, cell_path_length, inflate
from .metrics import trajectory_metrics
from .smoothing.safe import SMOOTHERS, Interrupted, SmoothingOptions, SmoothResult, smooth_safe
from .trajectory import Limits, Trajectory

# The search's names (one list, in search/__init__.py) plus the planner's preset and 'auto'.
ALGORITHMS = srch.ALGORITHMS + ("balanced",)
HEURISTICS = ("auto",) + srch.HEURISTICS
HEURISTIC_TARGETS = ("auto",) + srch.TARGETS
STOP_RULES = srch.STOP_RULES
CRITICAL_METHODS = ("paper", "paper_literal", "farthest", "fixed_point", "theta", "none")
QP_SOLVERS = ("osqp", "kkt")

#: Ranges of the smoothing parameters (units in the names): outside them a plan would need
#: absurd sample counts (a 10 m path at 1e-6 m/s is 1e7 s) or no longer models a ground
#: robot; every trajectory is also capped at 1e6 samples (``trajectory.MAX_SAMPLES``).
SMOOTHING_RANGES = {"sample_period_s": (1e-3, 10.0), "max_velocity": (1e-3, 100.0),
                    "max_acceleration": (1e-3, 1000.0)}

#: Every status a plan can end with (the CLI's ``status``, the node's diagnostics).
STATUSES = ("ok", "start_outside_map", "goal_outside_map", "start_occupied", "goal_occupied",
            "no_path", "timeout", "cancelled", "invalid_input")

#: The ``balanced`` preset (issue 8), chosen by ``python -m biastar_ms_ros.bench.study``:
#: the paper's optimized bidirectional loop aiming at the other search's current node
#: (eq. 5/7), the constant weight 1.5 instead of e^h, the differential heuristic over 4
#: landmarks (exact distances, so the keys know about walls: no filling of the heuristic
#: depressions behind lakes and in mazes) and the any-angle ``theta`` critical node pass. On
#: the long half of every shared Moving AI map: median critical length <= 1.00 x optimal and
#: median expansions <= 20 % of A*'s (docs/results.md, section study).
BALANCED_PRESET = dict(algorithm="optimized", heuristic="weighted", weight=1.5,
                       heuristic_target="current", landmarks=4, critical_method="theta")


@dataclass
class PlannerConfig:
    """Parameters of one planner (units in the names: metres, seconds).

    ``algorithm``: ``astar`` | ``bidirectional`` | ``optimized`` (the paper's,
    default) | ``balanced`` (a preset, see :data:`BALANCED_PRESET`).
    ``heuristic``: weighting of h: ``auto`` (each algorithm as in the paper:
    plain Euclidean h for ``astar`` and ``bidirectional``, ``e^h * h`` for
    ``optimized``), ``exp`` (the paper's ``e^h * h``), ``weighted``
    (``weight * h``), ``normalized_exp`` (``e^(h/h0) * h``, h0 = start-goal
    distance) or ``euclidean`` (plain h). ``heuristic_target`` of the
    bidirectional searches: ``auto`` (``current`` for ``optimized``, ``end``
    for ``bidirectional``), ``current`` (toward the other search's current
    node, eq. 5 and 7) or ``end`` (toward T / S). ``landmarks``: 0 = Euclidean
    h; K > 0 = the differential heuristic over K landmarks (exact distances,
    computed once per inflated map: K Dijkstra passes, 8 bytes per cell and
    landmark), see :func:`~.search.search`.
    """

    algorithm: str = "optimized"
    heuristic: str = "auto"
    heuristic_target: str = "auto"
    weight: float = 1.5
    stop_rule: str = "paper"
    landmarks: int = 0
    robot_radius_m: float = 0.2
    tolerance_m: float = 0.0
    occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD
    unknown_is_obstacle: bool = True
    critical_method: str = "paper"
    smoother: str = "minimum_snap"
    extra_control_points: bool = False
    max_velocity: float = 0.5
    max_acceleration: float = 1.0
    sample_period_s: float = 0.1
    time_limit_s: float = 5.0
    max_collision_fixes: int = 20
    qp_solver: str = "osqp"

    def validate(self) -> list[str]:
        """Problems with this configuration (empty when it is valid)."""
        errors = []
        choices = dict(algorithm=ALGORITHMS, heuristic=HEURISTICS,
                       heuristic_target=HEURISTIC_TARGETS, stop_rule=STOP_RULES,
                       critical_method=CRITICAL_METHODS, smoother=SMOOTHERS,
                       qp_solver=QP_SOLVERS)
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                errors.append(f"{name} must be one of {', '.join(allowed)}, "
                              f"got {getattr(self, name)!r}")

        def positive(name: str, allow_zero: bool = False) -> None:
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0 \
                    or (v == 0 and not allow_zero):
                errors.append(f"{name} must be a finite number {'>=' if allow_zero else '>'} 0, "
                              f"got {v!r}")

        for name in ("max_velocity", "max_acceleration", "sample_period_s", "time_limit_s"):
            positive(name)
        for name, (lo, hi) in SMOOTHING_RANGES.items():  # absurd values cost unbounded samples
            v = getattr(self, name)
            if isinstance(v, (int, float)) and math.isfinite(v) and v > 0 and not lo <= v <= hi:
                errors.append(f"{name} must be in [{lo:g}, {hi:g}], got {v!r}")
        for name in ("robot_radius_m", "tolerance_m"):
            positive(name, allow_zero=True)
        errors += [e for e in (srch.weight_error(self.weight),
                               srch.landmarks_error(self.landmarks)) if e]
        if not (isinstance(self.occupied_threshold, int) and 1 <= self.occupied_threshold <= 100):
            errors.append(f"occupied_threshold must be an integer in 1..100, "
                          f"got {self.occupied_threshold!r}")
        if not (isinstance(self.max_collision_fixes, int) and 0 <= self.max_collision_fixes <= 1000):
            errors.append("max_collision_fixes must be an integer in 0..1000")
        return errors

    def resolved(self) -> "PlannerConfig":
        """The configuration with a preset (``balanced``) expanded into its settings."""
        if self.algorithm == "balanced":
            return replace(self, **BALANCED_PRESET)
        return self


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
    expanded_mask: np.ndarray | None = None
    metrics: dict[str, Any] = field(default_factory=dict)
    times_ms: dict[str, float] = field(default_factory=dict)
    smoother_info: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"


CancelFlag = Callable[[], bool] | threading.Event | None


def _finite_pose(p: Sequence[float]) -> bool:
    try:
        return len(p) >= 2 and all(math.isfinite(float(v)) for v in p)
    except (TypeError, ValueError):
        return False


def _headings(points: np.ndarray, goal_yaw: float, start_yaw: float) -> np.ndarray:
    """Yaw along a polyline ``(N, 2)``: direction to the next point, goal yaw last."""
    n = len(points)
    yaw = np.full(n, float(goal_yaw))
    if n >= 2:
        d = np.diff(points, axis=0)
        seg = np.arctan2(d[:, 1], d[:, 0])
        moving = np.hypot(d[:, 0], d[:, 1]) > 1e-12
        last = float(start_yaw)
        for i in range(n - 1):
            if moving[i]:
                last = float(seg[i])
            yaw[i] = last
    return yaw


class Planner:
    """BiA*-MS: search, critical node retention and smoothing on one map at a time."""

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config or PlannerConfig()
        errors = self.config.validate()
        if errors:
            raise ValueError("invalid planner configuration: " + "; ".join(errors))
        self._cache_key: tuple | None = None
        self._inflated: InflatedGrid | None = None
        self._sgrid: Any = None
        self._lock = threading.Lock()

    # ------------------------------------------------------------------ maps
    def prepare(self, grid: GridMap) -> InflatedGrid:
        """Inflate ``grid`` for this configuration (cached per map and settings)."""
        return self._prepared(grid)[0]

    def _prepared(self, grid: GridMap) -> tuple[InflatedGrid, Any]:
        """The cached (inflated grid, search grid) pair of ``grid``, read under one lock so a
        map swapped in by another thread never pairs one map's grid with another's."""
        c = self.config
        key = (id(grid), grid.data.ctypes.data, c.robot_radius_m, c.occupied_threshold,
               c.unknown_is_obstacle)
        with self._lock:
            if key != self._cache_key or self._inflated is None or self._inflated.grid is not grid:
                inflated = inflate(grid, c.robot_radius_m, c.occupied_threshold,
                                   c.unknown_is_obstacle)
                sgrid = srch.SearchGrid.from_blocked(inflated.blocked)
                landmarks = c.resolved().landmarks
                if landmarks:  # per-map set-up, not per goal: K Dijkstra passes, cached
                    sgrid.landmark_distances(landmarks)
                self._sgrid = sgrid
                self._inflated = inflated
                self._cache_key = key
            return self._inflated, self._sgrid

    # ------------------------------------------------------------------ plan
    def plan(self, grid: GridMap, start: Sequence[float], goal: Sequence[float],
             cancel: CancelFlag = None, tolerance_m: float | None = None,
             config: PlannerConfig | None = None) -> PlanResult:
        """Plan from ``start`` to ``goal``, each ``(x, y)`` or ``(x, y, yaw)`` in metres and
        radians in the map frame. Never raises for bad input: see ``PlanResult.status``."""
        t0 = time.perf_counter()
        cfg = (config or self.config).resolved()
        try:
            result = self._plan(grid, start, goal, cancel, tolerance_m, cfg, t0)
        except Exception as exc:  # the planner boundary: report, never raise
            result = PlanResult(status="invalid_input", algorithm=cfg.algorithm,
                                message=f"planning failed: {type(exc).__name__}: {exc}")
        result.times_ms["total"] = (time.perf_counter() - t0) * 1e3
        return result

    def _plan(self, grid, start, goal, cancel, tolerance_m, cfg: PlannerConfig,
              t0: float) -> PlanResult:
        res = PlanResult(status="ok", algorithm=cfg.algorithm)
        if not isinstance(grid, GridMap):
            return replace(res, status="invalid_input", message="no map")
        for name, pose in (("start", start), ("goal", goal)):
            if not _finite_pose(pose):
                return replace(res, status="invalid_input",
                               message=f"{name} pose is not finite: {pose!r}")
        tol = cfg.tolerance_m if tolerance_m is None else float(tolerance_m)
        if not math.isfinite(tol) or tol < 0:
            return replace(res, status="invalid_input", message=f"tolerance must be >= 0, got {tol}")
        if config_matches(self.config, cfg):
            inflated, sgrid = self._prepared(grid)
        else:  # a per-call configuration with other inflation settings: not cached
            inflated = inflate(grid, cfg.robot_radius_m, cfg.occupied_threshold,
                               cfg.unknown_is_obstacle)
            sgrid = srch.SearchGrid.from_blocked(inflated.blocked)

        cells = {}
        for name, pose in (("start", start), ("goal", goal)):
            cell = grid.world_to_cell(float(pose[0]), float(pose[1]))
            if cell is None:
                return replace(res, status=f"{name}_outside_map",
                               message=f"{name} ({pose[0]:.3f}, {pose[1]:.3f}) is outside the map")
            cells[name] = cell
        s, g = cells["start"], cells["goal"]
        s, g, status, msg = _resolve_endpoints(inflated, s, g, tol)
        if status != "ok":
            return replace(res, status=status, message=msg)
        res.start_cell, res.goal_cell = s, g

        # Stage 1: search.
        t = time.perf_counter()
        deadline = t0 + cfg.time_limit_s  # the whole plan's budget (search + critical nodes)
        remaining = deadline - t
        if remaining <= 0:
            return replace(res, status="timeout", message="time limit reached before the search")
        algorithm = cfg.algorithm
        sres = srch.search(sgrid, s, g, algorithm=algorithm,
                           heuristic=None if cfg.heuristic == "auto" else cfg.heuristic,
                           weight=cfg.weight,
                           target=None if cfg.heuristic_target == "auto" else cfg.heuristic_target,
                           stop_rule=cfg.stop_rule, time_limit_s=remaining, cancel=cancel,
                           labels=inflated.labels, landmarks=cfg.landmarks)
        res.times_ms["search"] = (time.perf_counter() - t) * 1e3
        res.expanded_mask = sres.expanded_mask
        res.metrics.update(expanded=int(sres.expanded), expanded_forward=int(sres.expanded_forward),
                           expanded_backward=int(sres.expanded_backward))
        if sres.status != "ok":
            return replace(res, status=sres.status, message=sres.message or sres.status)
        raw_cells = np.asarray(sres.path, dtype=np.int64)
        res.raw_cells = raw_cells
        res.raw = grid.cells_to_world(raw_cells)

        # Stage 2: critical node retention (interruptible: cancellation and the time limit are
        # polled once per anchor / string-pulling move).
        t = time.perf_counter()

        def should_stop() -> bool:
            return _cancelled(cancel) or time.perf_counter() >= deadline

        if cfg.critical_method == "none":
            crit_cells = raw_cells
        else:
            try:
                crit_cells = np.asarray(cn.critical_nodes(inflated.blocked, raw_cells,
                                                          method=cfg.critical_method,
                                                          should_stop=should_stop),
                                        dtype=np.int64)
            except cn.Interrupted:
                res.times_ms["critical"] = (time.perf_counter() - t) * 1e3
                if _cancelled(cancel):
                    return replace(res, status="cancelled",
                                   message="cancelled during critical node retention")
                return replace(res, status="timeout",
                               message="time limit reached during critical node retention")
        res.critical_cells = crit_cells
        res.critical = grid.cells_to_world(crit_cells)
        res.times_ms["critical"] = (time.perf_counter() - t) * 1e3
        res.metrics.update(
            raw_nodes=int(len(raw_cells)), critical_nodes=int(len(crit_cells)),
            raw_length_m=cell_path_length(res.raw), critical_length_m=cell_path_length(res.critical),
            raw_turns=int(cn.count_turns(raw_cells)), critical_turns=int(cn.count_turns(crit_cells)))
        if _cancelled(cancel):
            return replace(res, status="cancelled", message="cancelled after critical nodes")
        if time.perf_counter() >= deadline:
            return replace(res, status="timeout", message="time limit reached before smoothing")

        # Stage 3: smoothing into a timed trajectory (interruptible: cancellation and the
        # time limit are polled between QP solves).
        return self._smooth(res, cfg, grid, inflated, start, goal, should_stop, cancel)

    def _smooth(self, res: PlanResult, cfg: PlannerConfig, grid: GridMap, inflated: InflatedGrid,
                start: Sequence[float], goal: Sequence[float], should_stop: Callable[[], bool],
                cancel: CancelFlag) -> PlanResult:
        """Stage 3: ``res.critical`` -> ``res.trajectory`` (timed), ``res.smoothed`` (the
        path by arc length, poses at most one cell apart, chords free) and its metrics."""
        t = time.perf_counter()
        start_yaw = float(start[2]) if len(start) > 2 else 0.0
        goal_yaw = float(goal[2]) if len(goal) > 2 else None
        limits = Limits(max_velocity=cfg.max_velocity, max_acceleration=cfg.max_acceleration)
        options = SmoothingOptions(method=cfg.smoother, max_insertions=cfg.max_collision_fixes,
                                   extra_control_points=cfg.extra_control_points,
                                   solver=cfg.qp_solver, sample_period_s=cfg.sample_period_s,
                                   should_stop=should_stop)
        try:
            sm = smooth_safe(res.critical, limits, inflated.points_free, 0.5 * grid.resolution,
                             options, inflated=inflated)
        except Interrupted:
            res.times_ms["smooth"] = (time.perf_counter() - t) * 1e3
            if _cancelled(cancel):
                return replace(res, status="cancelled", message="cancelled during smoothing")
            return replace(res, status="timeout", message="time limit reached during smoothing")
        res.times_ms["smooth"] = (time.perf_counter() - t) * 1e3
        if sm.status != "ok":
            return replace(res, status="invalid_input", message=f"smoothing: {sm.message}")
        traj = sm.trajectory
        res.trajectory = traj
        path = sm.path if sm.path is not None else traj.positions()
        if goal_yaw is None:
            goal_yaw = float(traj.heading[-1]) if len(traj.t) else start_yaw
        res.smoothed = (np.column_stack([path, _headings(path, goal_yaw, start_yaw)])
                        if len(path) else np.zeros((0, 3)))
        res.smoothed_times_s = (np.asarray(sm.path_times_s, dtype=float)
                                if sm.path_times_s is not None else np.asarray(traj.t, float))
        res.smoother_info = dict(solver=sm.solver_used, fallback=sm.fallback,
                                 collision_free=bool(sm.collision_free), message=sm.message,
                                 control_points=int(len(sm.control_points)),
                                 corridor_boxes=int(len(sm.corridor.boxes)) if sm.corridor else 0)
        res.metrics.update(stage3_metrics(traj, sm, inflated, limits,
                                          float(res.metrics.get("critical_length_m", 0.0))))
        if not sm.collision_free:
            res.message = (f"{cfg.smoother} trajectory is NOT collision-free "
                           f"({sm.message})")
        elif sm.fallback:
            res.message = f"smoother fell back to {sm.fallback}: {sm.message}"
        return res


def stage3_metrics(traj: Trajectory, sm: SmoothResult, inflated: InflatedGrid, limits: Limits,
                   critical_length_m: float) -> dict[str, Any]:
    """The metrics of stage 3, the same for every smoother: duration (s) and its ratio to
    the trapezoid bound critical length / v_max + v_max / a_max, length (m), maxima,
    max curvature (1/m), min clearance (m, exact: ``inflated.clearance_m`` of the samples),
    integrated squared jerk and snap, QP solves, fallback."""
    m = trajectory_metrics(traj, polynomial=sm.polynomial)
    pts = traj.positions()
    clearance = inflated.clearance_m(pts) if len(pts) else np.zeros(0)
    bound = critical_length_m / limits.max_velocity + limits.max_velocity / limits.max_acceleration
    duration = float(m.get("duration", traj.duration_s))
    return dict(
        smoothed_length_m=float(m.get("length", cell_path_length(pts))),
        duration_s=duration,
        duration_ratio=duration / bound if critical_length_m > 0 else 1.0,
        max_speed=float(m.get("max_speed", 0.0)),
        max_acceleration=float(m.get("max_acceleration", 0.0)),
        max_curvature=float(m.get("max_curvature", 0.0)),
        integrated_jerk_sq=float(m.get("integrated_jerk_sq", 0.0)),
        integrated_snap_sq=float(m.get("integrated_snap_sq", 0.0)),
        min_clearance_m=float(clearance.min()) if len(clearance) else float("inf"),
        collision_fixes=int(sm.collision_fixes), smoother_fallback=sm.fallback,
        smoother_solves=int(sm.iterations), collision_free=bool(sm.collision_free))


def config_matches(a: PlannerConfig, b: PlannerConfig) -> bool:
    """Whether two configurations share an inflated grid."""
    return (a.robot_radius_m, a.occupied_threshold, a.unknown_is_obstacle) == \
        (b.robot_radius_m, b.occupied_threshold, b.unknown_is_obstacle)


def _cancelled(cancel: CancelFlag) -> bool:
    if cancel is None:
        return False
    if isinstance(cancel, threading.Event):
        return cancel.is_set()
    return bool(cancel())


def _resolve_endpoints(inflated: InflatedGrid, s: tuple[int, int], g: tuple[int, int],
                       tol_m: float) -> tuple[tuple[int, int], tuple[int, int], str, str]:
    """Validate start and goal cells; move an occupied one to the nearest free cell
    within ``tol_m`` that is reachable from the other end."""
    blocked = inflated.blocked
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
                f"start cell {s} is inside an obstacle or its inflation zone"
                + (f" and no reachable free cell is within {tol_m} m" if tol_m > 0 else ""))
        s = s2
    if not g_free:
        g2 = inflated.nearest_free(g, tol_m, label=inflated.labels[s]) if tol_m > 0 else None
        if g2 is None:
            return s, g, "goal_occupied", (
                f"goal cell {g} is inside an obstacle or its inflation zone"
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


__all__ = ["ALGORITHMS", "BALANCED_PRESET", "HEURISTICS", "PlanResult", "Planner",
           "PlannerConfig", "STATUSES", "asdict", "result_to_dict"]
