"""What the planner node's parts share: the map, the planner, its configuration, the start
and the lifecycle flag, behind one lock.

The inputs (:mod:`.inputs`) write the map and the start, the parameters (the wiring in
:mod:`.planner_node`) the configuration and the planner, and the requests
(:mod:`.requests`, :mod:`.nav2_server`) read all of them. Read or write the fields under
:attr:`PlannerState.lock` (the request worker holds the same lock while it publishes, so
a result is never published on a map or settings swapped meanwhile). No ROS imports.
"""
from __future__ import annotations

import threading

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.planner import Planner, PlannerConfig


class PlannerState:
    """The shared planning state (see the module docstring).

    Fields: ``config`` (the parameters' :class:`PlannerConfig`), ``planner`` (None while
    unconfigured), ``grid`` (None before the first valid map), ``start`` /
    ``start_source`` (the latest start message, ``(x, y, yaw)`` in the map frame, metres
    and radians), ``active`` (requests are planned only while True) and ``state_label``
    (the lifecycle state named in the ``inactive`` message).
    """

    def __init__(self) -> None:
        self.lock = threading.Condition()
        self.config: PlannerConfig = PlannerConfig()
        self.planner: Planner | None = None
        self.grid: GridMap | None = None
        self.start: tuple[float, float, float] | None = None
        self.start_source = ""
        self.active = False
        self.state_label = "unconfigured"

    def configure(self, config: PlannerConfig) -> None:
        """Take a validated configuration (a fresh planner: no map prepared yet)."""
        with self.lock:
            self.config, self.planner = config, Planner(config)

    def configured(self) -> bool:
        """Whether :meth:`configure` ran (and :meth:`clear` did not since)."""
        with self.lock:
            return self.planner is not None

    def clear(self) -> None:
        """Drop the planner (and its caches), the map and the start."""
        with self.lock:
            self.planner, self.grid = None, None
            self.start, self.start_source = None, ""

    def snapshot(self) -> tuple[GridMap | None, Planner | None, PlannerConfig]:
        """``(grid, planner, config)`` of this moment, read together."""
        with self.lock:
            return self.grid, self.planner, self.config


__all__ = ["PlannerState"]
