"""The Nav2 planner-server parameters of the planner nodes, and the per-planner-id configs.

* ``global_frame`` (default ``map``): the frame of the returned paths; every pose is
  transformed into it through tf, and the map must be in it.
* ``robot_base_frame`` (default ``base_link``): the robot's frame; ``use_start: false``
  takes the start from the latest ``global_frame`` <- ``robot_base_frame`` transform.
* ``transform_tolerance`` (s, default 0.3, Nav2's costmap default): how old the robot's
  latest transform may be, and how far from a pose's stamp a transform may be.
* ``action_server_result_timeout`` (s, default 10, planner_server's; read-only): how long
  the actions keep a finished goal's result for a late ``get_result`` request (then the
  answer is status UNKNOWN). Every kept goal is in each goal-status message the actions
  publish, three per goal: rclpy's own default, 900 s, lets that array grow to hundreds of
  goals under a behaviour tree that replans every second.
* ``planner_ids`` (default ``["GridBased"]``, Nav2's default id; read-only): the ids a
  goal's ``planner_id`` may name. Each id takes overrides of any planning parameter as
  ``<id>.<parameter>`` (``GridBased.algorithm: balanced``, ``GridBased.map_kind:
  costmap``, ...), applied over the node's own values; ``<id>.plugin`` is accepted and
  ignored (Nav2's files name a plugin class there).

The overrides are read when the node is configured (construction for ``planner``,
``configure`` for ``managed_planner``), as Nav2 reads its plugins' parameters.
"""
from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from biastar_ms_ros.planning.planner import PlannerConfig
from biastar_ms_ros.ros.parameters import (CONFIG_PARAMS, ParamSpec, config_from,
                                           parameter_values, problems)

#: Nav2's default planner id (the default behaviour trees ask for it).
DEFAULT_PLANNER_ID = "GridBased"

NAV2_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("global_frame", "map", "frame of the Nav2 interface's paths; poses in other "
              "frames are transformed through tf (the map must be in this frame)",
              read_only=True),
    ParamSpec("robot_base_frame", "base_link", "the robot's frame: the start when a goal "
              "has use_start false", read_only=True),
    ParamSpec("transform_tolerance", 0.3, "s: the robot's latest transform may be this old; "
              "a pose's transform may be this far from its stamp",
              float_range=(0.0, 3600.0)),
    ParamSpec("action_server_result_timeout", 10.0, "s: how long a finished goal's result "
              "is kept for a late get_result request (planner_server's default)",
              float_range=(0.001, 86400.0), read_only=True),
    ParamSpec("planner_ids", [DEFAULT_PLANNER_ID], "planner ids a goal's planner_id may "
              "name; each takes '<id>.<parameter>' overrides of the planning parameters",
              read_only=True),
)


def declare_nav2_parameters(node: Node) -> list[str]:
    """Declare :data:`NAV2_PARAMETERS` and, for each planner id, ``<id>.plugin`` and
    ``<id>.<parameter>`` for every planning parameter (unset unless overridden); returns
    the planner ids.

    Raises:
        ValueError: ``planner_ids`` is empty, or an id is empty, repeated or has a dot.
    """
    for p in NAV2_PARAMETERS:
        node.declare_parameter(p.name, p.default, p.descriptor())
    ids = [str(i) for i in node.get_parameter("planner_ids").value or []]
    bad = [i for i in ids if not i or "." in i or ids.count(i) > 1]
    if not ids or bad:
        raise ValueError(f"planner_ids must be a non-empty list of distinct names without "
                         f"dots, got {ids!r}")
    for pid in ids:
        node.declare_parameter(f"{pid}.plugin", "", ParameterDescriptor(
            description="accepted for Nav2 parameter files; ignored", read_only=True))
        for name in CONFIG_PARAMS:
            node.declare_parameter(f"{pid}.{name}", None, ParameterDescriptor(
                description=f"planner id '{pid}': override of '{name}'", dynamic_typing=True,
                read_only=True))
    return ids


def overrides(node: Node, pid: str) -> dict[str, Any]:
    """The ``<pid>.<parameter>`` values set on ``node`` (parameter name -> value)."""
    found = {}
    for name in CONFIG_PARAMS:
        value = node.get_parameter(f"{pid}.{name}").value
        if value is not None:
            found[name] = value
    return found


def planner_configs(node: Node, ids: list[str]) -> dict[str, PlannerConfig]:
    """Each id's :class:`PlannerConfig`: the node's planning parameters with the id's
    overrides, validated as a whole (one rule: :func:`~.parameters.problems`).

    Raises:
        ValueError: an id's configuration is invalid (the id and every problem named).
    """
    base = parameter_values(node)
    configs, errors = {}, []
    for pid in ids:
        values = {**base, **overrides(node, pid)}
        try:
            found = problems(values)
        except Exception as exc:  # e.g. a string where a number belongs
            found = [f"{type(exc).__name__}: {exc}"]
        if found:
            errors.append(f"planner id '{pid}': " + "; ".join(found))
            continue
        configs[pid] = config_from(values)
    if errors:
        raise ValueError("invalid planner id parameters: " + " | ".join(errors))
    return configs


__all__ = ["DEFAULT_PLANNER_ID", "NAV2_PARAMETERS", "declare_nav2_parameters", "overrides",
           "planner_configs"]
