"""The planner node's outputs: the plan topics, the RViz markers and ``/diagnostics``.

Topics (relative names, latched, the map frame, stamped with the time the plan was
finished): ``plan/raw``, ``plan/critical``, ``plan/smoothed`` (``nav_msgs/Path``; the
smoothed pose ``i`` is stamped ``stamp + t[i]``), ``plan/trajectory``
(``trajectory_msgs/MultiDOFJointTrajectory``) and ``plan/markers``
(``visualization_msgs/MarkerArray``). ``/diagnostics`` exists from construction on (a
failed lifecycle transition can be reported); the plan topics from
:meth:`Outputs.create_publishers` (the managed node passes lifecycle publishers).

Paths and trajectories are published pre-serialized (:mod:`.cdr`) when this RMW reads
those bytes (checked once per process), else as message objects of the same content.
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Path
from rclpy.node import Node
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.planner import PlanResult
from biastar_ms_ros.ros import cdr, markers
from biastar_ms_ros.ros import messages as msgs
from biastar_ms_ros.ros.path_objects import path_message
from biastar_ms_ros.ros.qos import DIAGNOSTICS_DEPTH, LATCHED_QOS, output_events
from biastar_ms_ros.ros.wire import PathArgs

#: The fixed output topics (relative names; latched): what RViz shows (rviz/biastar.rviz).
OUTPUT_TOPICS = {"raw": "plan/raw", "critical": "plan/critical", "smoothed": "plan/smoothed",
                 "trajectory": "plan/trajectory", "markers": "plan/markers"}


class Outputs:
    """The publishers of one planner node and the messages they carry."""

    def __init__(self, node: Node) -> None:
        self.node = node
        # Deep enough for a burst of superseded requests: each one gets its diagnostics.
        self._pub_diag = node.create_publisher(DiagnosticArray, "/diagnostics",
                                               DIAGNOSTICS_DEPTH,
                                               event_callbacks=output_events())
        self.serialized = cdr.fast_serialization_available()

    def create_publishers(self, make_publisher: Callable[..., Any]) -> list[Any]:
        """Create the plan topics' publishers with ``make_publisher(type, topic, qos,
        event_callbacks=...)`` (:func:`~.qos.output_events`); returns them (for the caller
        to destroy)."""
        out = OUTPUT_TOPICS

        def make(msg_type, topic):
            return make_publisher(msg_type, topic, LATCHED_QOS, event_callbacks=output_events())
        self._pub_raw = make(Path, out["raw"])
        self._pub_critical = make(Path, out["critical"])
        self._pub_smoothed = make(Path, out["smoothed"])
        self._pub_traj = make(MultiDOFJointTrajectory, out["trajectory"])
        self._pub_markers = make(MarkerArray, out["markers"])
        return [self._pub_raw, self._pub_critical, self._pub_smoothed, self._pub_traj,
                self._pub_markers]

    def _param(self, name: str) -> Any:
        return self.node.get_parameter(name).value

    # ================================================================ paths
    def path_out(self, points: np.ndarray, frame: str, stamp, **kwargs) -> Path | bytes:
        """A path output: :func:`~.cdr.serialize_path` bytes when this RMW reads them,
        else the :func:`~.messages.make_path` message (the same content)."""
        if self.serialized:
            return cdr.serialize_path(points, frame, stamp, **kwargs)
        return msgs.make_path(points, frame, stamp, **kwargs)

    def smoothed_message(self, result: PlanResult, frame: str) -> tuple[Path | bytes, Any]:
        """``(plan/smoothed, its stamp)``, stamped now; pose ``i`` (the path by arc length)
        is stamped ``now + t[i]``, when the trajectory passes it. The message is a
        ``nav_msgs/Path`` or its serialized bytes (see :meth:`path_out`)."""
        stamp = self.node.get_clock().now().to_msg()
        return self.path_out(result.smoothed, frame, stamp, times_s=_pose_times(result)), stamp

    def smoothed_object(self, result: PlanResult, frame: str, stamp) -> Path:
        """The ``nav_msgs/Path`` object of :meth:`smoothed_message` stamped ``stamp`` (the
        same message; built by :func:`~.path_objects.path_message`), for an action result
        or a service response."""
        return path_message(result.smoothed, frame, stamp, times_s=_pose_times(result))

    def smoothed_args(self, result: PlanResult, frame: str, stamp) -> PathArgs:
        """:meth:`smoothed_object`'s message as :class:`~.wire.PathArgs` (for an action
        result sent as CDR bytes, :mod:`.wire`)."""
        return PathArgs(result.smoothed, frame, stamp, _pose_times(result))

    def publish_smoothed(self, message: Path | bytes) -> None:
        """Publish ``plan/smoothed`` (a message of :meth:`smoothed_message`)."""
        self._pub_smoothed.publish(message)

    def publish_companions(self, result: PlanResult, grid: GridMap, frame: str, stamp,
                           goal_yaw: float) -> None:
        """``plan/raw``, ``plan/critical``, ``plan/trajectory`` and ``plan/markers`` of
        ``result`` (planned on ``grid``), stamped ``stamp``; ``goal_yaw`` (rad) is the
        heading of the raw and critical paths' last pose."""
        traj = result.trajectory
        if traj is not None:
            yaw = result.smoothed[:, 2] if len(result.smoothed) == len(traj.t) else None
            make = cdr.serialize_trajectory if self.serialized else msgs.make_trajectory_msg
            self._pub_traj.publish(make(traj, frame, stamp,
                                        str(self._param("trajectory_joint_name")), yaw=yaw))
        self._pub_raw.publish(self.path_out(result.raw, frame, stamp, goal_yaw=goal_yaw))
        self._pub_critical.publish(self.path_out(result.critical, frame, stamp,
                                                 goal_yaw=goal_yaw))
        self._pub_markers.publish(self.markers(result, grid, frame, stamp))

    def markers(self, result: PlanResult, grid: GridMap, frame: str, stamp) -> MarkerArray:
        """``plan/markers``: the critical nodes (spheres and their polyline) and, when
        ``publish_expanded``, at most ``max_expanded_markers`` expanded cells."""
        res = grid.resolution
        arr = MarkerArray()
        arr.markers.append(markers.delete_all_marker(frame, stamp))
        arr.markers.append(markers.points_marker(result.critical, frame, stamp, "critical", 0,
                                                 Marker.SPHERE_LIST, max(2.0 * res, 0.05),
                                                 (1.0, 0.1, 0.6, 1.0), z=0.02))
        arr.markers.append(markers.points_marker(result.critical, frame, stamp,
                                                 "critical_path", 1, Marker.LINE_STRIP,
                                                 max(0.5 * res, 0.01), (1.0, 0.1, 0.6, 0.8),
                                                 z=0.02))
        if self._param("publish_expanded") and result.expanded_mask is not None:
            cells = np.argwhere(result.expanded_mask)
            cap = int(self._param("max_expanded_markers"))
            cells = markers.subsample_cells(cells, cap)
            arr.markers.append(markers.points_marker(grid.cells_to_world(cells), frame, stamp,
                                                     "expanded", 2, Marker.CUBE_LIST, res,
                                                     (0.2, 0.5, 1.0, 0.35)))
        return arr

    # ================================================================ diagnostics
    def diagnose(self, component: str, level: bytes, status: str, message: str,
                 values: dict[str, Any]) -> None:
        """One ``/diagnostics`` message: status ``"<node>: <component>"`` with the keys
        ``status``, ``message`` and ``values`` (never raises)."""
        try:
            arr = DiagnosticArray()
            arr.header.stamp = self.node.get_clock().now().to_msg()
            st = DiagnosticStatus(level=level, name=f"{self.node.get_name()}: {component}",
                                  message=status, hardware_id=self.node.get_fully_qualified_name())
            kv = [KeyValue(key="status", value=status), KeyValue(key="message", value=message)]
            kv += [KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()]
            st.values = kv
            arr.status = [st]
            self._pub_diag.publish(arr)
        except Exception as exc:  # e.g. during shutdown
            self.node.get_logger().debug(f"diagnostics not published: {exc}")


def _pose_times(result: PlanResult) -> np.ndarray | None:
    """Seconds after the stamp at which the trajectory passes each smoothed pose (None
    when the times do not match the poses)."""
    if len(result.smoothed_times_s) == len(result.smoothed) and len(result.smoothed):
        return result.smoothed_times_s - float(result.smoothed_times_s[0])
    return None


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.6g}"
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if v is None:
        return ""
    return str(v)


__all__ = ["OUTPUT_TOPICS", "Outputs"]
