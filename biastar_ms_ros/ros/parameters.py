"""The planner node's parameters: one table, and the callbacks that guard it.

:data:`PARAMETERS` lists every parameter once: its name, default, description, range
or choices, whether it is read-only, and the :class:`PlannerConfig` field it sets
(``field``; None for the node's own settings: topics, frame, outputs). The planning
parameters are generated from the fields' specs (planning/config.py: one default, one range,
one description per field, the same the API and the CLI use); ``config/planner.yaml``
repeats them for users, and :func:`yaml_problems` checks such a file against the table.

:class:`ParameterGuard` installs the three rclpy parameter callbacks on a node:

* pre-set: rclpy rejects read-only parameters, values of the wrong type and values
  outside a descriptor's range before the node's validation runs, and tells only the
  caller; the guard reports them too (log line + diagnostics), rclpy still rejects;
* on-set: a change is validated as a whole, through :meth:`PlannerConfig.validate`
  (one rule for the node, the CLI and the API) and :func:`parse_start_parameter`;
* post-set: an accepted change that touches a config field is handed to the node
  (``on_config``) as a new :class:`PlannerConfig`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.node import Node
from rclpy.parameter import Parameter

from biastar_ms_ros.io import MAX_MAP_CELLS
from biastar_ms_ros.planning.config import config_fields, parameter_name
from biastar_ms_ros.planning.planner import PlannerConfig


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, default, what it means, its range and the config field it sets.

    ``float_range`` / ``int_range`` are inclusive ``(lo, hi)`` (checked by rclpy and
    reported by :class:`ParameterGuard`); ``choices`` is documented in the descriptor's
    ``additional_constraints`` and checked by :meth:`PlannerConfig.validate`.
    ``default=None`` declares a dynamically typed parameter that starts unset.
    """

    name: str
    default: Any
    description: str
    field: str | None = None
    read_only: bool = False
    float_range: tuple[float, float] | None = None
    int_range: tuple[int, int] | None = None
    choices: tuple[str, ...] | None = None
    dynamic_typing: bool = False

    def descriptor(self) -> ParameterDescriptor:
        d = ParameterDescriptor(description=self.description, read_only=self.read_only,
                                dynamic_typing=self.dynamic_typing)
        if self.float_range is not None:
            d.floating_point_range = [FloatingPointRange(
                from_value=float(self.float_range[0]), to_value=float(self.float_range[1]),
                step=0.0)]
        if self.int_range is not None:
            d.integer_range = [IntegerRange(from_value=int(self.int_range[0]),
                                            to_value=int(self.int_range[1]), step=1)]
        if self.choices is not None:
            d.additional_constraints = "one of: " + ", ".join(self.choices)
        return d


def _config_parameters() -> list[ParamSpec]:
    """A parameter per :class:`PlannerConfig` field, from the field's spec: its ROS name,
    default, description (with the unit), range or choices (planning/config.py)."""
    out = []
    for f, s in config_fields(PlannerConfig):
        unit = "" if s.unit in ("-", "") or s.unit in s.description else f" ({s.unit})"
        out.append(ParamSpec(
            parameter_name(f), f.default, s.description + unit, field=f.name,
            float_range=s.range if s.kind is float else None,
            int_range=(int(s.range[0]), int(s.range[1])) if s.kind is int else None,
            choices=s.choices))
    return out


def _table() -> tuple[ParamSpec, ...]:
    P = ParamSpec
    return (
        # --- topics and frame (read-only: set at start-up) ---
        P("map_topic", "map", "nav_msgs/OccupancyGrid input (reliable, transient_local)",
          read_only=True),
        P("goal_topic", "goal_pose", "geometry_msgs/PoseStamped goals; each one triggers a plan",
          read_only=True),
        P("start_topic", "start_pose", "geometry_msgs/PoseStamped start poses", read_only=True),
        P("initialpose_topic", "initialpose",
          "geometry_msgs/PoseWithCovarianceStamped start poses (RViz)", read_only=True),
        P("odom_topic", "", "nav_msgs/Odometry used as the start when its frame is the map "
          "frame; empty = not subscribed", read_only=True),
        P("map_frame", "map", "frame of maps, poses and outputs; a map or pose in another frame "
          "is rejected. Empty = the frame of the received map", read_only=True),
        P("max_map_cells", MAX_MAP_CELLS, "a map with more cells (width x height) is rejected "
          "before it is copied (default io.MAX_MAP_CELLS = 1e8, as map_publisher's max_cells "
          "and biastar-plan --max-map-cells); raise it for a real map that large",
          read_only=True, int_range=(1, 2 ** 63 - 1)),
        # --- planning: one parameter per PlannerConfig field (planning/config.py) ---
        *_config_parameters(),
        # --- outputs ---
        P("publish_expanded", False, "add the search's expanded cells to plan/markers"),
        P("max_expanded_markers", 20000,
          "cap on expanded cells drawn (uniformly subsampled above it)",
          int_range=(0, 1_000_000)),
        P("trajectory_joint_name", "base_link", "joint name of plan/trajectory"),
        P("start", None, "fallback start [x, y] or [x, y, yaw] (metres, radians, map frame) "
          "used until a start message arrives; unset or [] = none", dynamic_typing=True),
    )


#: Every parameter of the planner nodes, in declaration order.
PARAMETERS: tuple[ParamSpec, ...] = _table()
#: ROS parameter -> PlannerConfig field.
CONFIG_PARAMS: dict[str, str] = {p.name: p.field for p in PARAMETERS if p.field}


def parameter_table() -> list[tuple[str, Any, ParameterDescriptor]]:
    """Every parameter of the node: ``(name, default, descriptor)``."""
    return [(p.name, p.default, p.descriptor()) for p in PARAMETERS]


def declare_parameters(node: Node) -> None:
    """Declare every parameter of :data:`PARAMETERS` on ``node`` (overrides apply)."""
    for p in PARAMETERS:
        node.declare_parameter(p.name, p.default, p.descriptor())


def parameter_values(node: Node) -> dict[str, Any]:
    """The current value of every parameter of the table."""
    return {p.name: node.get_parameter(p.name).value for p in PARAMETERS}


def config_from(values: dict[str, Any]) -> PlannerConfig:
    """The :class:`PlannerConfig` set by ``values`` (parameter name -> value); fields whose
    parameter is absent keep their defaults. Not validated: see :func:`problems`."""
    return PlannerConfig(**{f: values[p] for p, f in CONFIG_PARAMS.items() if p in values})


def parse_start_parameter(value: Any) -> tuple[float, float, float] | None:
    """The ``start`` parameter as ``(x, y, yaw)``; None when unset or empty.

    Raises:
        ValueError: not a list of 2 or 3 finite numbers.
    """
    if value is None:
        return None
    if isinstance(value, (str, bytes, bool)) or not hasattr(value, "__len__"):
        raise ValueError(f"start must be [x, y] or [x, y, yaw], got {value!r}")
    vals = list(value)
    if len(vals) == 0:
        return None
    if len(vals) not in (2, 3) or any(isinstance(v, (bool, str, bytes)) for v in vals):
        raise ValueError(f"start must be [x, y] or [x, y, yaw], got {vals!r}")
    nums = [float(v) for v in vals]
    if not all(math.isfinite(v) for v in nums):
        raise ValueError(f"start must be finite, got {nums!r}")
    return nums[0], nums[1], nums[2] if len(nums) == 3 else 0.0


def problems(values: dict[str, Any]) -> list[str]:
    """Why the parameter set ``values`` is invalid (empty when it is valid): the
    configuration's own rule (:meth:`PlannerConfig.validate`) and the ``start`` list."""
    found = config_from(values).validate()
    try:
        parse_start_parameter(values.get("start"))
    except ValueError as exc:
        found.append(str(exc))
    return found


def yaml_problems(values: dict[str, Any]) -> list[str]:
    """What is wrong with the ``ros__parameters`` of a params file (``config/planner.yaml``):
    unknown names, values of the wrong type, values outside a parameter's range or choices,
    and the configuration's own rule (:func:`problems`). Empty when the file is valid."""
    specs = {p.name: p for p in PARAMETERS}
    found = [f"unknown parameter {name!r}" for name in values if name not in specs]
    for name, value in values.items():
        p = specs.get(name)
        if p is None or p.dynamic_typing:
            continue
        kind = type(p.default)
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not kind:
            found.append(f"{name} must be a {kind.__name__}, got {value!r}")
            continue
        rng = p.float_range or p.int_range
        if rng is not None and not (rng[0] <= value <= rng[1]):
            found.append(f"{name} must lie in [{rng[0]}, {rng[1]}], got {value!r}")
    if not found:
        found += problems(values)
    return found


def describe_change(params: list[Parameter]) -> str:
    """``name=value, ...`` of a parameter change, for log lines."""
    return ", ".join(f"{p.name}={p.value!r}" for p in params)


class ParameterGuard:
    """The parameter callbacks of a planner node (see the module docstring).

    ``reject(params, reason)`` reports a rejected change (the node logs and diagnoses
    it); ``on_config(config, params)`` applies an accepted change of config fields;
    ``enforce()`` says whether the whole-set validation applies now.
    """

    def __init__(self, node: Node, reject: Callable[[list[Parameter], str], None],
                 on_config: Callable[[PlannerConfig, list[Parameter]], None],
                 enforce: Callable[[], bool] = lambda: True) -> None:
        self._node, self._reject, self._on_config = node, reject, on_config
        self._enforce = enforce
        node.add_pre_set_parameters_callback(self.report_rclpy_rejections)
        node.add_on_set_parameters_callback(self.validate_change)
        node.add_post_set_parameters_callback(self.apply_change)

    def report_rclpy_rejections(self, params: list[Parameter]) -> list[Parameter]:
        """Pre-set callback: report what rclpy is about to reject (read-only, wrong type,
        out of range); the list is returned unchanged: rclpy still does the rejecting."""
        for prm in params:
            try:
                desc = self._node.describe_parameter(prm.name)
            except Exception:  # undeclared: rclpy reports it
                continue
            if desc.read_only:
                self._reject([prm], f"{prm.name} is read-only (set it at start-up)")
                continue
            given = prm.type_
            if (not desc.dynamic_typing and desc.type != Parameter.Type.NOT_SET.value
                    and given != Parameter.Type.NOT_SET and given.value != desc.type):
                self._reject([prm], f"{prm.name} must be of type "
                                    f"{Parameter.Type(desc.type).name}, got {given.name}")
                continue
            value = prm.value
            ranges = list(desc.floating_point_range) + list(desc.integer_range)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not ranges:
                continue
            lo, hi = ranges[0].from_value, ranges[0].to_value
            if not (math.isfinite(float(value)) and lo <= value <= hi):
                self._reject([prm], f"{prm.name} must lie in [{lo}, {hi}]")
        return params

    def validate_change(self, params: list[Parameter]) -> SetParametersResult:
        """On-set callback: validate a change as a whole (ranges are checked by rclpy).
        While ``enforce()`` is false (a managed node not configured yet) any change is
        accepted: ``configure`` validates the whole set."""
        if not self._enforce():
            return SetParametersResult(successful=True)
        values = parameter_values(self._node)
        for prm in params:
            values[prm.name] = prm.value
        found = problems(values)
        if found:
            reason = "; ".join(found)
            self._reject(params, reason)
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def apply_change(self, params: list[Parameter]) -> None:
        """Post-set callback: hand an accepted change of config fields to the node."""
        if any(p.name in CONFIG_PARAMS for p in params):
            self._on_config(config_from(parameter_values(self._node)), params)


__all__ = ["CONFIG_PARAMS", "PARAMETERS", "ParamSpec", "ParameterGuard", "config_from",
           "declare_parameters", "describe_change", "parameter_table", "parameter_values",
           "parse_start_parameter", "problems", "yaml_problems"]
