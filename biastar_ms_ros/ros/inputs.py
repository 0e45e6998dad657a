"""The planner node's inputs: the map (or costmap) and the start.

* ``map_topic`` (``nav_msgs/OccupancyGrid``, reliable + transient_local, depth 1):
  validated, converted with one buffer copy and prepared (inflation, reachability) ONCE
  per map, in this callback, not per goal. A bad map is rejected (log line, ERROR
  diagnostics) and the previous one kept.
* The start: the most recent of ``initialpose_topic``
  (``geometry_msgs/PoseWithCovarianceStamped``, RViz "2D Pose Estimate"),
  ``start_topic`` (``PoseStamped``) and, when ``odom_topic`` is set, odometry
  (``nav_msgs/Odometry``, used only when its frame is the map frame); the ``start``
  parameter ``[x, y, yaw]`` when none of them was received.

Every pose is ``(x, y, yaw)`` in the map frame (:meth:`Inputs.map_frame`), metres and
radians. What is read lands in the shared :class:`~.state.PlannerState`.
"""
from __future__ import annotations

import time
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.node import Node

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.ros import messages as msgs
from biastar_ms_ros.ros.parameters import parse_start_parameter
from biastar_ms_ros.ros.qos import LATCHED_QOS, ODOM_QOS, POSE_QOS
from biastar_ms_ros.ros.state import PlannerState

_OK, _ERROR = DiagnosticStatus.OK, DiagnosticStatus.ERROR

#: ``diagnose(component, level, status, message, values)`` (:meth:`.outputs.Outputs.diagnose`).
Diagnose = Callable[[str, bytes, str, str, "dict[str, Any]"], None]


class Inputs:
    """The map and start callbacks of one planner node (see the module docstring)."""

    def __init__(self, node: Node, state: PlannerState, diagnose: Diagnose) -> None:
        self.node, self.state, self.diagnose = node, state, diagnose
        self._odom_frames_warned: set[str] = set()
        #: Called with every accepted map, after the node's planner prepared it (in the map
        #: callback: e.g. the Nav2 server prepares its planner ids' own planners).
        self.map_listeners: list[Callable[[GridMap], None]] = []

    def _str(self, name: str) -> str:
        return str(self.node.get_parameter(name).value)

    def create_subscriptions(self, map_group, pose_group) -> list[Any]:
        """The map subscription (in ``map_group``: conversion and inflation) and the start
        subscriptions (in ``pose_group``); returns them (for the caller to destroy)."""
        node, p = self.node, self._str
        subs = [
            node.create_subscription(OccupancyGrid, p("map_topic"), self.on_map, LATCHED_QOS,
                                     callback_group=map_group),
            node.create_subscription(PoseWithCovarianceStamped, p("initialpose_topic"),
                                     self.on_initialpose, POSE_QOS, callback_group=pose_group),
            node.create_subscription(PoseStamped, p("start_topic"), self.on_start_pose,
                                     POSE_QOS, callback_group=pose_group),
        ]
        if p("odom_topic"):
            subs.append(node.create_subscription(Odometry, p("odom_topic"), self.on_odom,
                                                 ODOM_QOS, callback_group=pose_group))
        return subs

    # ================================================================ frames
    def map_frame(self) -> str:
        """The frame everything must be in: ``map_frame``, or the map's when it is empty."""
        frame = self._str("map_frame")
        if frame:
            return frame
        with self.state.lock:
            grid = self.state.grid
            return grid.frame_id if grid is not None else "map"

    # ================================================================ map
    def on_map(self, msg: OccupancyGrid) -> None:
        """Accept a map: convert, check its frame, prepare it; or reject it and keep the
        previous one."""
        state = self.state
        t0 = time.perf_counter()
        try:
            grid = msgs.occupancy_grid_to_grid_map(
                msg, int(self.node.get_parameter("max_map_cells").value))
            want = self._str("map_frame")
            if want and grid.frame_id != want:
                raise msgs.MapError(f"map frame '{grid.frame_id}' is not map_frame '{want}'")
            with state.lock:
                planner = state.planner
            if planner is None:
                raise msgs.MapError("the planner is unconfigured")
            inflated = planner.prepare(grid)  # inflation + reachability, once per map
            with state.lock:
                state.grid = grid
                latest = state.planner
            if latest is not planner and latest is not None:  # parameters changed meanwhile
                latest.prepare(grid)
            for listener in self.map_listeners:
                listener(grid)
            ms = (time.perf_counter() - t0) * 1e3
            free = int((~inflated.blocked).sum())
            self.node.get_logger().info(
                f"map accepted: {grid.width} x {grid.height} cells at {grid.resolution} m, "
                f"frame '{grid.frame_id}', {free} free cells after inflation, {ms:.1f} ms")
            self.diagnose("map", _OK, "ok", "map accepted",
                          dict(width=grid.width, height=grid.height, resolution=grid.resolution,
                               frame=grid.frame_id, free_cells=free, prepare_ms=round(ms, 3)))
        except Exception as exc:
            kept = "the previous map is kept" if state.grid is not None else "no map yet"
            reason = str(exc) if isinstance(exc, ValueError) else f"{type(exc).__name__}: {exc}"
            self.node.get_logger().error(f"rejected map: {reason}; {kept}")
            self.diagnose("map", _ERROR, "invalid_input", f"rejected map: {reason}",
                          dict(kept_previous=state.grid is not None))

    # ================================================================ start
    def set_start(self, header, pose, source: str) -> None:
        """Take a stamped start pose from ``source`` (or reject it: log line, diagnostics)."""
        try:
            start = msgs.stamped_pose_to_xyyaw(header, pose, self.map_frame(), source)
        except Exception as exc:
            self.node.get_logger().error(f"rejected start on '{source}': {exc}")
            self.diagnose("start", _ERROR, "invalid_input", f"rejected start: {exc}",
                          dict(source=source))
            return
        with self.state.lock:
            self.state.start, self.state.start_source = start, source
        if source != "odometry":
            self.node.get_logger().info(
                f"start set from {source}: ({start[0]:.3f}, {start[1]:.3f}, {start[2]:.3f})")

    def on_initialpose(self, msg: PoseWithCovarianceStamped) -> None:
        self.set_start(msg.header, msg.pose.pose, "initialpose")

    def on_start_pose(self, msg: PoseStamped) -> None:
        self.set_start(msg.header, msg.pose, "start_pose")

    def on_odom(self, msg: Odometry) -> None:
        frame = self.map_frame()
        if msg.header.frame_id != frame:
            if msg.header.frame_id not in self._odom_frames_warned:
                self._odom_frames_warned.add(msg.header.frame_id)
                self.node.get_logger().warning(
                    f"ignoring odometry in frame '{msg.header.frame_id}': only odometry in the "
                    f"map frame '{frame}' is used as the start (no TF here)")
            return
        try:
            start = msgs.pose_to_xyyaw(msg.pose.pose)
        except msgs.PoseError as exc:
            self.node.get_logger().warning(f"ignoring odometry: {exc}", throttle_duration_sec=10.0)
            return
        with self.state.lock:
            self.state.start, self.state.start_source = start, "odometry"

    def current_start(self) -> tuple[tuple[float, float, float] | None, str]:
        """The start the next plan would use and where it came from."""
        with self.state.lock:
            if self.state.start is not None:
                return self.state.start, self.state.start_source
        try:
            s = parse_start_parameter(self.node.get_parameter("start").value)
        except ValueError:
            s = None
        return s, ("parameter" if s is not None else "")


__all__ = ["Inputs"]
