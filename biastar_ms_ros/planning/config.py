"""The planner's configuration, declared once per field and composed per stage.

Each stage has a dataclass of its own settings: :class:`MapConfig` (how a map becomes
obstacles), :class:`SearchConfig` (stage 1), :class:`CriticalConfig` (stage 2) and
:class:`SmoothingConfig` (stage 3, with the corridor smoother's option). Every field carries
its one default and a :class:`FieldSpec` in its metadata: unit, range, choices, description,
ROS parameter name and CLI flag. From those specs come

* the validation (:func:`field_errors`, used by ``PlannerConfig.validate``);
* the ROS parameter table (``ros/parameters.py``: name, default, range, description);
* the CLI flags (``cli.py``: every field reachable);
* the YAML check (``config/planner.yaml`` against the table);
* the per-planner-id overrides of a Nav2 planner server (:func:`apply_overrides`,
  ``planner.config_from_overrides``).

:func:`composed` builds the flat ``PlannerConfig`` (planning/planner.py) from the parts: its
fields are the parts' fields, flat and in that order, so ``PlannerConfig(algorithm=...,
smoother=...)``, ``dataclasses.replace`` and the attribute names stay as they were; its
``map``, ``search``, ``critical`` and ``smoothing`` properties give the composed parts.

Units: metres, seconds, metres per second (squared); ``%`` an occupancy percentage; cells;
``-`` unitless. Ranges are inclusive unless ``min_exclusive``.
"""
from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator, Mapping

from . import critical_nodes as _cn
from .search import options as _srch
from .grid import DEFAULT_OCCUPIED_THRESHOLD
from .smoothing import SMOOTHERS, SmoothingOptions
from .smoothing.corridor import CorridorOptions
from .smoothing.min_snap.solvers import QP_SOLVERS

# ------------------------------------------------------------------ the vocabularies
#: The search's names (one list, in planning/search) plus the planner's presets
#: (``planner.PRESETS``) and ``auto`` (``planner.PlannerConfig.resolved``).
ALGORITHMS: tuple[str, ...] = _srch.ALGORITHMS + ("balanced", "bounded", "auto")
HEURISTICS: tuple[str, ...] = ("auto",) + _srch.HEURISTICS
HEURISTIC_TARGETS: tuple[str, ...] = ("auto",) + _srch.TARGETS
STOP_RULES: tuple[str, ...] = _srch.STOP_RULES
DISTANCES: tuple[str, ...] = _srch.DISTANCES
#: Stage 2's methods and ``none`` (keep every raw node), as critical_nodes names them.
CRITICAL_METHODS: tuple[str, ...] = _cn.CRITICAL_METHODS
#: ``occupancy``: threshold + inflation by the robot radius; ``costmap``: a Nav2 costmap
#: (no inflation of ours; cells >= lethal_cost blocked, the others cost more, see costmap.py).
MAP_KINDS: tuple[str, ...] = ("occupancy", "costmap")


@dataclass(frozen=True)
class FieldSpec:
    """What one configuration field means and which values it takes.

    Attributes:
        kind: ``bool``, ``int``, ``float`` or ``str`` (an int is accepted for a float).
        unit: ``m``, ``s``, ``m/s``, ``m/s^2``, ``%``, ``cells`` or ``-`` (unitless).
        description: one line for the ROS descriptor, the CLI help and the docs.
        range: inclusive ``(lo, hi)`` of a number (``min_exclusive``: lo itself refused).
        choices: the allowed names of a ``str`` field.
        param: the ROS parameter name (default: the field name).
        flag: the CLI option (default: ``--`` + param with ``-`` for ``_``).
        check: a stage's own validator (value -> reason, "" when valid), used instead of
            the generic range message so the stage and the configuration say the same.
    """

    kind: type
    unit: str
    description: str
    range: tuple[float, float] | None = None
    min_exclusive: bool = False
    choices: tuple[str, ...] | None = None
    param: str | None = None
    flag: str | None = None
    check: Callable[[Any], str] | None = None

    def error(self, name: str, value: Any) -> str:
        """Why ``value`` is not valid for the field ``name``, or "" when it is."""
        if self.check is not None:
            return self.check(value)
        if self.kind is str:
            if self.choices is not None and value not in self.choices:
                return f"{name} must be one of {', '.join(self.choices)}, got {value!r}"
            return "" if isinstance(value, str) else f"{name} must be a string, got {value!r}"
        if self.kind is bool:
            return "" if isinstance(value, bool) else f"{name} must be true or false, got {value!r}"
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        if self.kind is int:
            lo, hi = self.range  # type: ignore[misc]
            if not (number and isinstance(value, int) and lo <= value <= hi):
                return f"{name} must be an integer in {int(lo)}..{int(hi)}, got {value!r}"
            return ""
        lo, hi = self.range  # type: ignore[misc]
        if not (number and math.isfinite(value)):
            return f"{name} must be a finite number, got {value!r}"
        if value < lo or (self.min_exclusive and value == lo) or value > hi:
            low = "(" if self.min_exclusive else "["
            return f"{name} must be in {low}{lo:g}, {hi:g}], got {value!r}"
        return ""


def spec(default: Any, kind: type, unit: str, description: str, **more: Any) -> Any:
    """A dataclass field with its default and its :class:`FieldSpec` (metadata ``spec``)."""
    return field(default=default, metadata={"spec": FieldSpec(kind, unit, description, **more)})


def field_spec(f: dataclasses.Field) -> FieldSpec:
    """The :class:`FieldSpec` of a configuration dataclass field."""
    return f.metadata["spec"]


# ------------------------------------------------------------------ the stages' settings
@dataclass
class MapConfig:
    """How a map becomes obstacles (and costs): the robot, the thresholds, the map kind."""

    robot_radius_m: float = spec(
        0.2, float, "m", "protection radius around obstacles, metres (map_kind occupancy; a "
        "costmap is already inflated)", range=(0.0, 1000.0), param="robot_radius")
    occupied_threshold: int = spec(
        DEFAULT_OCCUPIED_THRESHOLD, int, "%",
        "occupancy (percent) at or above which a cell is an obstacle", range=(1, 100))
    unknown_is_obstacle: bool = spec(True, bool, "-", "treat unknown (-1) cells as obstacles")
    map_kind: str = spec(
        "occupancy", str, "-", "occupancy: threshold + inflation by robot_radius; costmap: the "
        "map is a Nav2 costmap (0 free, 1-98 cost, 99 inscribed, 100 lethal, -1 unknown), no "
        "inflation of ours", choices=MAP_KINDS)
    lethal_cost: int = spec(99, int, "-", "costmap mode: cells with this value or more are "
                            "blocked", range=(1, 100))
    cost_weight: float = spec(
        2.0, float, "-", "costmap mode: a move of length L costs L * (1 + cost_weight * value "
        "/ 100), averaged over its two cells (like Smac's cost_travel_multiplier)",
        range=(0.0, 100.0))


@dataclass
class SearchConfig:
    """Stage 1, the grid search (see :func:`~.search.search`), and the endpoints' tolerance.

    ``heuristic``: ``auto`` (each algorithm as in the paper: plain Euclidean h for ``astar``
    and ``bidirectional``, ``e^h * h`` for ``optimized``), ``exp``, ``weighted`` (``weight *
    h``), ``normalized_exp`` (``e^(h/h0) * h``, h0 = start-goal distance) or ``euclidean``.
    ``heuristic_target`` of the bidirectional searches: ``auto`` (``current`` for
    ``optimized``, ``end`` for ``bidirectional``), ``current`` (eq. 5 and 7) or ``end``.
    ``landmarks``: 0 = Euclidean h; K > 0 = the differential heuristic over K landmarks
    (exact distances, once per inflated map: K Dijkstra passes, 8 bytes per cell and
    landmark).
    """

    algorithm: str = spec(
        "auto", str, "-", "search algorithm; auto (default) depends on map_kind: the paper's "
        "optimized on occupancy maps, cost-aware weighted A* (w = 1.5, cost <= 1.5 x optimal) "
        "on costmaps; bounded = on occupancy maps jump point search (optimal) with 8 landmarks, "
        "octile h and theta critical nodes, on costmaps weighted A* (w = 1.05) with 8 landmarks, octile h "
        "and theta critical nodes (cost <= 1.05 x optimal); balanced = the study's preset; "
        "jps = jump point search (optimal, occupancy maps only)",
        choices=ALGORITHMS)
    heuristic: str = spec("auto", str, "-", "heuristic weighting of the bidirectional "
                          "searches", choices=HEURISTICS)
    heuristic_target: str = spec("auto", str, "-", "heuristic aims at the other search's "
                                 "current node or at its end", choices=HEURISTIC_TARGETS)
    weight: float = spec(1.5, float, "-", "weight of the 'weighted' heuristic, in [1, "
                         "MAX_WEIGHT = 1e6]", range=(1.0, _srch.MAX_WEIGHT),
                         check=_srch.weight_error)
    stop_rule: str = spec("paper", str, "-", "bidirectional stop rule", choices=STOP_RULES)
    landmarks: int = spec(0, int, "-", "0 = Euclidean heuristic; K > 0 = differential "
                          "heuristic over K landmarks (computed once per map; 'balanced' uses "
                          "4)", range=(0, _srch.MAX_LANDMARKS), check=_srch.landmarks_error)
    distance: str = spec("euclidean", str, "-", "base heuristic distance: euclidean (the "
                         "paper's), octile (exact on an empty grid, tighter, still "
                         "admissible) or coarse (astar only: euclidean raised to a per-goal "
                         "coarse-grid bound that knows walls, consistent)", choices=DISTANCES)
    tolerance_m: float = spec(0.0, float, "m", "an occupied start/goal may move to the nearest "
                              "free cell within this distance, metres (any finite value: a huge "
                              "one means anywhere on the map)", range=(0.0, sys.float_info.max),
                              param="tolerance")


@dataclass
class CriticalConfig:
    """Stage 2, critical node retention (:func:`~.critical_nodes.critical_nodes`)."""

    critical_method: str = spec("paper", str, "-", "critical node retention method",
                                choices=CRITICAL_METHODS)


_OPTIONS = SmoothingOptions()


@dataclass
class SmoothingConfig:
    """Stage 3, the smoother (:func:`~.smoothing.smooth_safe`) and its limits.

    Defaults of the smoother's own options (sample period, collision fixes, the corridor's
    ramp fraction) are those of :class:`~.smoothing.base.SmoothingOptions` and
    :class:`~.smoothing.corridor.options.CorridorOptions`: one default, kept by the stage.
    ``corridor_ramp_fraction`` (``smoother: corridor``): the smoothing width of the retimed
    time law, ``corridor_ramp_fraction * max_velocity / max_acceleration`` seconds (at most a
    tenth of the move): larger is smoother (lower snap) and a little slower.
    """

    smoother: str = spec("minimum_snap", str, "-", "trajectory smoother", choices=SMOOTHERS)
    extra_control_points: bool = spec(False, bool, "-", "add the paper's quarter and mid "
                                      "points between critical nodes")
    qp_solver: str = spec(
        _OPTIONS.solver, str, "-", "minimum snap QP solver: banded (the QP's exact optimum by "
        "eliminating its equality constraints, O(S), default), osqp (OSQP, the paper's solver: "
        "the same optimum within its tolerance) or kkt (exact sparse LU of the KKT system); "
        "banded and osqp fall back to kkt if they fail", choices=QP_SOLVERS)
    max_velocity: float = spec(0.5, float, "m/s", "maximum speed, m/s", range=(1e-3, 100.0))
    max_acceleration: float = spec(1.0, float, "m/s^2", "maximum acceleration, m/s^2",
                                   range=(1e-3, 1000.0))
    sample_period_s: float = spec(_OPTIONS.sample_period_s, float, "s",
                                  "trajectory sample period, seconds", range=(1e-3, 10.0),
                                  param="sample_period")
    corridor_ramp_fraction: float = spec(
        CorridorOptions.ramp_fraction, float, "-", "smoother corridor: smoothing width of the "
        "retimed time law, unitless, as a fraction of max_velocity / max_acceleration: the "
        "time law is smoothed over corridor_ramp_fraction * max_velocity / max_acceleration "
        "seconds (the time an acceleration change takes; at most a tenth of the move); larger "
        "= smoother (lower snap), slightly slower", range=(0.01, 10.0))
    max_collision_fixes: int = spec(_OPTIONS.max_insertions, int, "-", "collision repairs of "
                                    "the smoothed trajectory before falling back",
                                    range=(0, 1000))

    def corridor_options(self) -> CorridorOptions:
        """The corridor smoother's options these settings give."""
        return CorridorOptions(ramp_fraction=float(self.corridor_ramp_fraction))

    def options(self, **runtime: Any) -> SmoothingOptions:
        """The :class:`~.smoothing.base.SmoothingOptions` of these settings; ``runtime``
        adds the per-plan ones (``budget``)."""
        return SmoothingOptions(method=self.smoother, max_insertions=self.max_collision_fixes,
                                extra_control_points=self.extra_control_points,
                                solver=self.qp_solver, sample_period_s=self.sample_period_s,
                                corridor=self.corridor_options(), **runtime)


#: The parts of a PlannerConfig, by property name, in field order.
PARTS: dict[str, type] = {"map": MapConfig, "search": SearchConfig,
                          "critical": CriticalConfig, "smoothing": SmoothingConfig}


# ------------------------------------------------------------------ composition
def composed(cls: type) -> type:
    """Class decorator: a flat dataclass with the fields of every part of :data:`PARTS`
    (their defaults and specs, in that order) followed by ``cls``'s own annotated fields,
    and a property per part returning that part's dataclass built from the flat values."""
    own = dict(cls.__dict__.get("__annotations__", {}))
    annotations: dict[str, Any] = {}
    for part in PARTS.values():
        for f in dataclasses.fields(part):
            if f.name in own:
                raise TypeError(f"{cls.__name__}.{f.name} is already a field of {part.__name__}")
            annotations[f.name] = f.type
            setattr(cls, f.name, field(default=f.default, metadata=f.metadata))
    annotations.update(own)
    cls.__annotations__ = annotations
    for name, part in PARTS.items():
        names = tuple(f.name for f in dataclasses.fields(part))

        def view(self, _part=part, _names=names):
            return _part(**{n: getattr(self, n) for n in _names})

        view.__doc__ = f"The :class:`{part.__name__}` part of this configuration (a copy)."
        setattr(cls, name, property(view))
    return dataclass(cls)


def config_fields(config_cls: type) -> Iterator[tuple[dataclasses.Field, FieldSpec]]:
    """Every field of a configuration dataclass that has a spec, with that spec."""
    for f in dataclasses.fields(config_cls):
        if "spec" in f.metadata:
            yield f, field_spec(f)


def field_errors(config: Any) -> list[str]:
    """Every field of ``config`` (a configuration dataclass) its spec refuses, one reason
    each, in field order."""
    return [e for f, s in config_fields(type(config)) if (e := s.error(f.name, getattr(config, f.name)))]


def parameter_name(f: dataclasses.Field) -> str:
    """The ROS parameter name of a configuration field."""
    return field_spec(f).param or f.name


def cli_flag(f: dataclasses.Field) -> str:
    """The command-line option of a configuration field (``--robot-radius``)."""
    s = field_spec(f)
    return s.flag or "--" + (s.param or f.name).replace("_", "-")


def apply_overrides(base: Any, overrides: Mapping[str, Any]) -> Any:
    """A validated copy of the configuration ``base`` with the flat ``overrides`` applied.
    Keys are parameter names (``robot_radius``, ``sample_period``, ``max_planning_time``) or
    field names (``robot_radius_m``); a Nav2 planner server passes the ``<planner id>.<name>``
    values with the prefix stripped (``planner.config_from_overrides`` starts from the
    defaults).

    Raises:
        ValueError: an unknown key, or values the configuration refuses (every reason,
            joined by "; ").
    """
    by_name: dict[str, str] = {}
    for f, _ in config_fields(type(base)):
        by_name[f.name] = f.name
        by_name[parameter_name(f)] = f.name
    unknown = sorted(k for k in overrides if k not in by_name)
    if unknown:
        raise ValueError("unknown planner parameter" + ("s " if len(unknown) > 1 else " ")
                         + ", ".join(unknown))
    config = dataclasses.replace(base, **{by_name[k]: v for k, v in overrides.items()})
    errors = config.validate()
    if errors:
        raise ValueError("; ".join(errors))
    return config


__all__ = ["ALGORITHMS", "CRITICAL_METHODS", "CriticalConfig", "DISTANCES", "FieldSpec",
           "HEURISTICS", "HEURISTIC_TARGETS", "MAP_KINDS", "MapConfig", "PARTS",
           "STOP_RULES", "SearchConfig", "SmoothingConfig", "cli_flag", "composed",
           "apply_overrides", "config_fields", "field_errors", "field_spec",
           "parameter_name", "spec"]
