"""The BiA*-MS planner node (console script ``planner``).

Inputs (all poses must be in the map frame; there is no TF here):

* ``map`` (``nav_msgs/OccupancyGrid``, reliable + transient_local, depth 1).
  Validated, converted with one buffer copy and inflated ONCE per map (in this
  callback, not per goal). A bad map is rejected and the previous one kept.
* ``goal_pose`` (``geometry_msgs/PoseStamped``, RViz "2D Goal Pose"): plans.
* The start: the most recent of ``initialpose``
  (``geometry_msgs/PoseWithCovarianceStamped``, RViz "2D Pose Estimate"),
  ``start_pose`` (``PoseStamped``) and, when ``odom_topic`` is set, odometry
  (``nav_msgs/Odometry``, used only when its frame is the map frame); the
  ``start`` parameter ``[x, y, yaw]`` when none of them was received.

Outputs (map frame, stamped with the time the plan was finished):
``plan/raw``, ``plan/critical``, ``plan/smoothed`` (``nav_msgs/Path``, latched;
the smoothed poses are stamped ``stamp + t``), ``plan/trajectory``
(``trajectory_msgs/MultiDOFJointTrajectory``, latched), ``plan/markers``
(``visualization_msgs/MarkerArray``, latched) and ``/diagnostics`` after every
request and every map / start message that was rejected. Service
``plan_path`` (``nav_msgs/srv/GetPlan``) returns the smoothed path (empty on
failure) and publishes the same topics.

Behaviour: planning runs in one worker thread, so the executor keeps serving
map / pose / parameter callbacks. A new request (goal or service call)
cancels the plan in progress and any request still waiting; only the newest
request's result is published. Messages that are rejected before planning
(wrong frame, NaN/inf, zero quaternion, no start, no map) do not cancel
anything. Failures never raise out of a callback: one log line plus
diagnostics, and the node serves the next request.

Quaternions: a non-normalised quaternion is normalised (its yaw is unchanged);
a zero-length or non-finite one is rejected. In ``plan_path`` an empty
``start.header.frame_id`` means "use the node's current start".
"""
from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from nav_msgs.srv import GetPlan
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.exceptions import ParameterException
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.utilities import remove_ros_args
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.planner import (ALGORITHMS, CRITICAL_METHODS, HEURISTIC_TARGETS,
                                             HEURISTICS, QP_SOLVERS, SMOOTHERS, STOP_RULES,
                                             PlannerConfig, PlanResult, Planner,
                                             config_matches)
from biastar_ms_ros.ros import conversions as conv
from biastar_ms_ros.ros.entry import run_node

#: Reliable + transient_local, depth 1: a late subscriber still gets the last message.
LATCHED_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Goals and start poses (RViz publishes reliable, volatile).
POSE_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

_OK, _WARN, _ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR

#: GIL switch interval (s) set for the process, so the planning thread does not starve the
#: executor threads (CPython's default is 5 ms).  1 ms was enough on a pyenv 3.11.7 build, but
#: on Debian's 3.11.2 (the interpreter scripts/env.sh now picks) soak_node at 20 Hz had 8-10 %
#: of goals superseded by bursts and goal -> path p90 27-100 ms; at 0.2 ms: none superseded in
#: 1000 goals, latency median 15.7 ms, p90 19 ms, planning time unchanged (7.1 ms median).
GIL_SWITCH_INTERVAL_S = 0.0002

#: Times a request is planned again when the map or the parameters change while it runs.
MAX_REPLANS = 3

#: ROS parameter -> PlannerConfig field.
CONFIG_PARAMS: dict[str, str] = {
    "algorithm": "algorithm", "heuristic": "heuristic", "heuristic_target": "heuristic_target",
    "weight": "weight", "stop_rule": "stop_rule", "landmarks": "landmarks",
    "robot_radius": "robot_radius_m",
    "tolerance": "tolerance_m", "occupied_threshold": "occupied_threshold",
    "unknown_is_obstacle": "unknown_is_obstacle", "critical_method": "critical_method",
    "smoother": "smoother", "extra_control_points": "extra_control_points",
    "max_velocity": "max_velocity", "max_acceleration": "max_acceleration",
    "sample_period": "sample_period_s", "max_planning_time": "time_limit_s",
    "max_collision_fixes": "max_collision_fixes", "qp_solver": "qp_solver",
}


def _frange(lo: float, hi: float) -> list[FloatingPointRange]:
    return [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]


def _irange(lo: int, hi: int) -> list[IntegerRange]:
    return [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]


def _choices(values: tuple[str, ...]) -> str:
    return "one of: " + ", ".join(values)


def parameter_table() -> list[tuple[str, Any, ParameterDescriptor]]:
    """Every parameter of the node: ``(name, default, descriptor)``.

    Planning defaults are :class:`PlannerConfig`'s, so the two cannot drift;
    ``config/planner.yaml`` repeats them for users.
    """
    d = PlannerConfig()
    ro = dict(read_only=True)
    return [
        ("map_topic", "map", ParameterDescriptor(
            description="nav_msgs/OccupancyGrid input (reliable, transient_local)", **ro)),
        ("goal_topic", "goal_pose", ParameterDescriptor(
            description="geometry_msgs/PoseStamped goals; each one triggers a plan", **ro)),
        ("start_topic", "start_pose", ParameterDescriptor(
            description="geometry_msgs/PoseStamped start poses", **ro)),
        ("initialpose_topic", "initialpose", ParameterDescriptor(
            description="geometry_msgs/PoseWithCovarianceStamped start poses (RViz)", **ro)),
        ("odom_topic", "", ParameterDescriptor(
            description="nav_msgs/Odometry used as the start when its frame is the map "
                        "frame; empty = not subscribed", **ro)),
        ("map_frame", "map", ParameterDescriptor(
            description="frame of maps, poses and outputs; a map or pose in another frame is "
                        "rejected. Empty = the frame of the received map", **ro)),
        ("robot_radius", d.robot_radius_m, ParameterDescriptor(
            description="protection radius around obstacles, metres",
            floating_point_range=_frange(0.0, 10.0))),
        ("occupied_threshold", d.occupied_threshold, ParameterDescriptor(
            description="occupancy (percent) at or above which a cell is an obstacle",
            integer_range=_irange(1, 100))),
        ("unknown_is_obstacle", d.unknown_is_obstacle, ParameterDescriptor(
            description="treat unknown (-1) cells as obstacles")),
        ("algorithm", d.algorithm, ParameterDescriptor(
            description="search algorithm", additional_constraints=_choices(ALGORITHMS))),
        ("heuristic", d.heuristic, ParameterDescriptor(
            description="heuristic weighting of the bidirectional searches",
            additional_constraints=_choices(HEURISTICS))),
        ("heuristic_target", d.heuristic_target, ParameterDescriptor(
            description="heuristic aims at the other search's current node or at its end",
            additional_constraints=_choices(HEURISTIC_TARGETS))),
        ("weight", d.weight, ParameterDescriptor(
            description="weight of the 'weighted' heuristic (>= 1)",
            floating_point_range=_frange(1.0, 100.0))),
        ("stop_rule", d.stop_rule, ParameterDescriptor(
            description="bidirectional stop rule", additional_constraints=_choices(STOP_RULES))),
        ("landmarks", d.landmarks, ParameterDescriptor(
            description="0 = Euclidean heuristic; K > 0 = differential heuristic over K "
                        "landmarks (computed once per map; 'balanced' uses 4)",
            integer_range=_irange(0, 64))),
        ("tolerance", d.tolerance_m, ParameterDescriptor(
            description="an occupied start/goal may move to the nearest free cell within "
                        "this distance, metres (goal_pose requests)",
            floating_point_range=_frange(0.0, 100.0))),
        ("critical_method", d.critical_method, ParameterDescriptor(
            description="critical node retention method",
            additional_constraints=_choices(CRITICAL_METHODS))),
        ("smoother", d.smoother, ParameterDescriptor(
            description="trajectory smoother", additional_constraints=_choices(SMOOTHERS))),
        ("extra_control_points", d.extra_control_points, ParameterDescriptor(
            description="add the paper's quarter and mid points between critical nodes")),
        ("qp_solver", d.qp_solver, ParameterDescriptor(
            description="minimum snap QP solver", additional_constraints=_choices(QP_SOLVERS))),
        ("max_velocity", d.max_velocity, ParameterDescriptor(
            description="maximum speed, m/s (> 0)", floating_point_range=_frange(0.0, 100.0))),
        ("max_acceleration", d.max_acceleration, ParameterDescriptor(
            description="maximum acceleration, m/s^2 (> 0)",
            floating_point_range=_frange(0.0, 100.0))),
        ("sample_period", d.sample_period_s, ParameterDescriptor(
            description="trajectory sample period, seconds (> 0)",
            floating_point_range=_frange(0.0, 10.0))),
        ("max_planning_time", d.time_limit_s, ParameterDescriptor(
            description="a plan taking longer ends with status 'timeout', seconds (> 0)",
            floating_point_range=_frange(0.0, 3600.0))),
        ("max_collision_fixes", d.max_collision_fixes, ParameterDescriptor(
            description="collision repairs of the smoothed trajectory before falling back",
            integer_range=_irange(0, 1000))),
        ("publish_expanded", False, ParameterDescriptor(
            description="add the search's expanded cells to plan/markers")),
        ("max_expanded_markers", 20000, ParameterDescriptor(
            description="cap on expanded cells drawn (uniformly subsampled above it)",
            integer_range=_irange(0, 1_000_000))),
        ("trajectory_joint_name", "base_link", ParameterDescriptor(
            description="joint name of plan/trajectory")),
        ("start", None, ParameterDescriptor(
            description="fallback start [x, y] or [x, y, yaw] (metres, radians, map frame) "
                        "used until a start message arrives; unset or [] = none",
            dynamic_typing=True)),
    ]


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


@dataclass
class PlanRequest:
    """One planning request (a goal message or a service call)."""

    id: int
    source: str
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    tolerance_m: float
    received: float = field(default_factory=time.perf_counter)
    cancel: threading.Event = field(default_factory=threading.Event)
    done: threading.Event = field(default_factory=threading.Event)
    superseded_by: int | None = None
    result: PlanResult | None = None
    smoothed_path: Path | None = None
    plan_stamp: str = ""
    replans: int = 0


class PlannerNode(Node):
    """BiA*-MS global planner: map + start + goal in, paths, trajectory, markers out."""

    def __init__(self, node_name: str = "planner", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        for name, default, desc in parameter_table():
            if default is None:
                self.declare_parameter(name, None, desc)
            else:
                self.declare_parameter(name, default, desc)
        cfg = self._config_from(self._param_values())
        errors = cfg.validate()
        if errors:
            raise ValueError("invalid planner parameters: " + "; ".join(errors))
        parse_start_parameter(self.get_parameter("start").value)

        self._lock = threading.Condition()
        self._config = cfg
        self._planner = Planner(cfg)
        self._grid: GridMap | None = None
        self._start: tuple[float, float, float] | None = None
        self._start_source = ""
        self._next_id = 0
        self._latest_id = 0
        self._pending: PlanRequest | None = None
        self._active: PlanRequest | None = None
        self._stopping = False
        self._odom_frames_warned: set[str] = set()

        self.add_pre_set_parameters_callback(self._report_rclpy_rejections)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

        # Outputs.
        self._pub_raw = self.create_publisher(Path, "plan/raw", LATCHED_QOS)
        self._pub_critical = self.create_publisher(Path, "plan/critical", LATCHED_QOS)
        self._pub_smoothed = self.create_publisher(Path, "plan/smoothed", LATCHED_QOS)
        self._pub_traj = self.create_publisher(MultiDOFJointTrajectory, "plan/trajectory",
                                               LATCHED_QOS)
        self._pub_markers = self.create_publisher(MarkerArray, "plan/markers", LATCHED_QOS)
        # Deep enough for a burst of superseded requests: each one gets its diagnostics.
        self._pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 100)

        # Inputs: the map in its own group (conversion + inflation), poses serialised.
        p = self._str
        self._map_group = MutuallyExclusiveCallbackGroup()
        self._pose_group = MutuallyExclusiveCallbackGroup()
        self._service_group = ReentrantCallbackGroup()
        self.create_subscription(OccupancyGrid, p("map_topic"), self._on_map, LATCHED_QOS,
                                 callback_group=self._map_group)
        self.create_subscription(PoseWithCovarianceStamped, p("initialpose_topic"),
                                 self._on_initialpose, POSE_QOS, callback_group=self._pose_group)
        self.create_subscription(PoseStamped, p("start_topic"), self._on_start_pose, POSE_QOS,
                                 callback_group=self._pose_group)
        if p("odom_topic"):
            self.create_subscription(Odometry, p("odom_topic"), self._on_odom,
                                     qos_profile_sensor_data, callback_group=self._pose_group)
        self.create_subscription(PoseStamped, p("goal_topic"), self._on_goal, POSE_QOS,
                                 callback_group=self._pose_group)
        self.create_service(GetPlan, "plan_path", self._on_plan_path,
                            callback_group=self._service_group)

        # The worker is CPU-bound pure Python; with the default 5 ms GIL switch interval every
        # executor thread that waits (rcl wait, take, publish) needs up to 5 ms to get the GIL
        # back, so under a goal stream the executor falls behind and the reader queues overflow.
        if sys.getswitchinterval() > GIL_SWITCH_INTERVAL_S:
            sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        self._worker = threading.Thread(target=self._worker_loop, name="biastar_planner",
                                        daemon=True)
        self._worker.start()
        self.get_logger().info(
            f"BiA*-MS planner ready: map on '{p('map_topic')}', goals on '{p('goal_topic')}', "
            f"algorithm {cfg.algorithm}, robot radius {cfg.robot_radius_m} m")

    # ================================================================ parameters
    def _str(self, name: str) -> str:
        return str(self.get_parameter(name).value)

    def _param_values(self) -> dict[str, Any]:
        return {name: self.get_parameter(name).value for name, _, _ in parameter_table()}

    @staticmethod
    def _config_from(values: dict[str, Any]) -> PlannerConfig:
        kwargs = {f: values[p] for p, f in CONFIG_PARAMS.items() if p in values}
        return PlannerConfig(**kwargs)

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate a parameter change as a whole (ranges are checked by rclpy)."""
        values = self._param_values()
        for prm in params:
            values[prm.name] = prm.value
        problems = self._config_from(values).validate()
        try:
            parse_start_parameter(values.get("start"))
        except ValueError as exc:
            problems.append(str(exc))
        if problems:
            reason = "; ".join(problems)
            self._reject_parameters(params, reason)
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _reject_parameters(self, params: list[Parameter], reason: str) -> None:
        """One log line and diagnostics for a rejected parameter change (old values kept)."""
        names = ", ".join(f"{p.name}={p.value!r}" for p in params)
        self.get_logger().warning(f"rejected parameter change: {reason} ({names})")
        self._diagnose("parameters", _ERROR, "invalid_input",
                       f"rejected parameter change: {reason}", {"parameters": names})

    def _report_rclpy_rejections(self, params: list[Parameter]) -> list[Parameter]:
        """Pre-set callback: rclpy rejects read-only parameters, values of the wrong type and
        values outside a descriptor's range before the node's own validation runs, and says
        so only to the caller; report them here too (log line + diagnostics).  The list is
        returned unchanged: rclpy still does the rejecting."""
        for prm in params:
            try:
                desc = self.describe_parameter(prm.name)
            except Exception:  # undeclared: rclpy reports it
                continue
            if desc.read_only:
                self._reject_parameters([prm], f"{prm.name} is read-only (set it at start-up)")
                continue
            given = prm.type_
            if (not desc.dynamic_typing and desc.type != Parameter.Type.NOT_SET.value
                    and given != Parameter.Type.NOT_SET and given.value != desc.type):
                self._reject_parameters(
                    [prm], f"{prm.name} must be of type {Parameter.Type(desc.type).name}, "
                           f"got {given.name}")
                continue
            value = prm.value
            ranges = list(desc.floating_point_range) + list(desc.integer_range)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not ranges:
                continue
            lo, hi = ranges[0].from_value, ranges[0].to_value
            if not (math.isfinite(float(value)) and lo <= value <= hi):
                self._reject_parameters([prm], f"{prm.name} must lie in [{lo}, {hi}]")
        return params

    def _after_set_parameters(self, params: list[Parameter]) -> None:
        """Apply an accepted change: rebuild the planner config (and the inflation if needed)."""
        if not any(p.name in CONFIG_PARAMS for p in params):
            return
        try:
            cfg = self._config_from(self._param_values())
            with self._lock:
                old_planner, grid = self._planner, self._grid
            if config_matches(old_planner.config, cfg):
                planner = old_planner  # same inflation: keep the prepared map
            else:
                planner = Planner(cfg)
                if grid is not None:
                    planner.prepare(grid)
            with self._lock:
                self._planner, self._config = planner, cfg
            changed = ", ".join(f"{p.name}={p.value!r}" for p in params)
            self.get_logger().info(f"planner parameters updated: {changed}")
        except Exception as exc:  # never out of a callback
            self.get_logger().error(f"applying parameters failed: {type(exc).__name__}: {exc}")

    # ================================================================ frames
    def map_frame(self) -> str:
        """The frame everything must be in: ``map_frame``, or the map's when it is empty."""
        frame = self._str("map_frame")
        if frame:
            return frame
        with self._lock:
            return self._grid.frame_id if self._grid is not None else "map"

    # ================================================================ inputs
    def _on_map(self, msg: OccupancyGrid) -> None:
        t0 = time.perf_counter()
        try:
            grid = conv.occupancy_grid_to_grid_map(msg)
            want = self._str("map_frame")
            if want and grid.frame_id != want:
                raise conv.MapError(f"map frame '{grid.frame_id}' is not map_frame '{want}'")
            with self._lock:
                planner = self._planner
            inflated = planner.prepare(grid)  # inflation + reachability, once per map
            with self._lock:
                self._grid = grid
                latest = self._planner
            if latest is not planner:  # parameters changed meanwhile
                latest.prepare(grid)
            ms = (time.perf_counter() - t0) * 1e3
            free = int((~inflated.blocked).sum())
            self.get_logger().info(
                f"map accepted: {grid.width} x {grid.height} cells at {grid.resolution} m, "
                f"frame '{grid.frame_id}', {free} free cells after inflation, {ms:.1f} ms")
            self._diagnose("map", _OK, "ok", "map accepted",
                           dict(width=grid.width, height=grid.height, resolution=grid.resolution,
                                frame=grid.frame_id, free_cells=free, prepare_ms=round(ms, 3)))
        except Exception as exc:
            kept = "the previous map is kept" if self._grid is not None else "no map yet"
            reason = str(exc) if isinstance(exc, ValueError) else f"{type(exc).__name__}: {exc}"
            self.get_logger().error(f"rejected map: {reason}; {kept}")
            self._diagnose("map", _ERROR, "invalid_input", f"rejected map: {reason}",
                           dict(kept_previous=self._grid is not None))

    def _set_start(self, header, pose, source: str) -> None:
        try:
            start = conv.stamped_pose_to_xyyaw(header, pose, self.map_frame(), source)
        except Exception as exc:
            self.get_logger().error(f"rejected start on '{source}': {exc}")
            self._diagnose("start", _ERROR, "invalid_input", f"rejected start: {exc}",
                           dict(source=source))
            return
        with self._lock:
            self._start, self._start_source = start, source
        if source != "odometry":
            self.get_logger().info(
                f"start set from {source}: ({start[0]:.3f}, {start[1]:.3f}, {start[2]:.3f})")

    def _on_initialpose(self, msg: PoseWithCovarianceStamped) -> None:
        self._set_start(msg.header, msg.pose.pose, "initialpose")

    def _on_start_pose(self, msg: PoseStamped) -> None:
        self._set_start(msg.header, msg.pose, "start_pose")

    def _on_odom(self, msg: Odometry) -> None:
        frame = self.map_frame()
        if msg.header.frame_id != frame:
            if msg.header.frame_id not in self._odom_frames_warned:
                self._odom_frames_warned.add(msg.header.frame_id)
                self.get_logger().warning(
                    f"ignoring odometry in frame '{msg.header.frame_id}': only odometry in the "
                    f"map frame '{frame}' is used as the start (no TF here)")
            return
        try:
            start = conv.pose_to_xyyaw(msg.pose.pose)
        except conv.PoseError as exc:
            self.get_logger().warning(f"ignoring odometry: {exc}", throttle_duration_sec=10.0)
            return
        with self._lock:
            self._start, self._start_source = start, "odometry"

    def current_start(self) -> tuple[tuple[float, float, float] | None, str]:
        """The start the next plan would use and where it came from."""
        with self._lock:
            if self._start is not None:
                return self._start, self._start_source
        try:
            s = parse_start_parameter(self.get_parameter("start").value)
        except ValueError:
            s = None
        return s, ("parameter" if s is not None else "")

    def _new_id(self) -> int:
        with self._lock:
            self._next_id += 1
            return self._next_id

    def _prepare_request(self, source: str, goal_header, goal_pose, start_override=None,
                         tolerance_m: float | None = None) -> PlanRequest | None:
        """Check a request before it is queued; None (after a log line and diagnostics)
        when it is rejected."""
        rid = self._new_id()
        frame = self.map_frame()
        try:
            goal = conv.stamped_pose_to_xyyaw(goal_header, goal_pose, frame, "goal")
            if start_override is not None:
                start = conv.stamped_pose_to_xyyaw(start_override[0], start_override[1], frame,
                                                   "start")
                start_source = source
            else:
                start, start_source = self.current_start()
            if start is None:
                raise conv.PoseError(
                    f"no start pose known (publish {self._str('initialpose_topic')} or "
                    f"{self._str('start_topic')}, or set the 'start' parameter)")
            if self._grid is None:
                raise conv.PoseError(f"no map received yet on '{self._str('map_topic')}'")
            tol = self._config.tolerance_m if tolerance_m is None else float(tolerance_m)
            if not math.isfinite(tol) or tol < 0:
                raise conv.PoseError(f"tolerance must be finite and >= 0, got {tol}")
        except Exception as exc:
            result = PlanResult(status="invalid_input", message=str(exc))
            self._report(PlanRequest(id=rid, source=source, start=(math.nan,) * 3,
                                     goal=(math.nan,) * 3, tolerance_m=0.0), result)
            return None
        return PlanRequest(id=rid, source=source, start=start, goal=goal, tolerance_m=tol)

    def _on_goal(self, msg: PoseStamped) -> None:
        req = self._prepare_request("goal_pose", msg.header, msg.pose)
        if req is not None:
            self._submit(req)

    def _on_plan_path(self, request: GetPlan.Request, response: GetPlan.Response
                      ) -> GetPlan.Response:
        response.plan = Path()
        response.plan.header.frame_id = self.map_frame()
        response.plan.header.stamp = self.get_clock().now().to_msg()
        try:
            start = None
            if request.start.header.frame_id:
                start = (request.start.header, request.start.pose)
            req = self._prepare_request("plan_path", request.goal.header, request.goal.pose,
                                        start_override=start, tolerance_m=request.tolerance)
            if req is None:
                return response
            self._submit(req)
            wait_s = self._config.time_limit_s + 30.0
            if not req.done.wait(wait_s):
                self.get_logger().error(f"plan_path request {req.id}: no result after {wait_s} s")
                return response
            if req.smoothed_path is not None:
                response.plan = req.smoothed_path
        except Exception as exc:
            self.get_logger().error(f"plan_path failed: {type(exc).__name__}: {exc}")
        return response

    # ================================================================ worker
    def _submit(self, req: PlanRequest) -> None:
        """Queue ``req`` as the newest request; cancel the running and the waiting one."""
        with self._lock:
            self._latest_id = req.id
            dropped = self._pending
            if self._active is not None:
                self._active.superseded_by = req.id
                self._active.cancel.set()
            self._pending = req
            self._lock.notify_all()
        if dropped is not None:
            dropped.superseded_by = req.id
            dropped.cancel.set()
            self._report(dropped, PlanResult(status="cancelled",
                                             message=f"superseded by request {req.id} "
                                                     "before it started"))

    def _worker_loop(self) -> None:
        while True:
            with self._lock:
                while self._pending is None and not self._stopping:
                    self._lock.wait()
                if self._stopping:
                    return
                req, self._pending = self._pending, None
                self._active = req
                grid, planner, cfg = self._grid, self._planner, self._config
            try:
                self._run(req, grid, planner, cfg)
            except Exception as exc:  # the worker must survive anything
                try:
                    self._report(req, PlanResult(
                        status="invalid_input",
                        message=f"internal error {type(exc).__name__}: {exc}"))
                except Exception:
                    pass
                req.done.set()
            finally:
                with self._lock:
                    self._active = None

    def _run(self, req: PlanRequest, grid: GridMap | None, planner: Planner,
             cfg: PlannerConfig) -> None:
        while True:
            if req.cancel.is_set():
                result = PlanResult(status="cancelled", message="cancelled before it started")
            else:
                result = planner.plan(grid, req.start, req.goal, cancel=req.cancel,
                                      tolerance_m=req.tolerance_m, config=cfg)
            # The smoothed path (the product) is built and published first; its companions
            # (raw, critical, trajectory, markers) follow with the same stamp.
            smoothed = self._smoothed_message(result) \
                if result.ok and not req.cancel.is_set() else None
            with self._lock:  # check and publish atomically w.r.t. _submit and _on_map
                # A result computed on a map or settings replaced meanwhile is never
                # published (it may cross the new map's obstacles): plan again on the current.
                stale = self._config != cfg or not _same_map(self._grid, grid)
                newest = req.id == self._latest_id and not req.cancel.is_set() and not stale
                if newest and smoothed is not None:
                    self._pub_smoothed.publish(smoothed)
                    req.smoothed_path = smoothed
                    req.plan_stamp = conv.stamp_key(smoothed.header.stamp)
                replan = stale and not req.cancel.is_set() and req.replans < MAX_REPLANS
                if replan:
                    grid, planner, cfg = self._grid, self._planner, self._config
            if not replan:
                break
            req.replans += 1
            self.get_logger().info(f"plan {req.id}: the map or the parameters changed while "
                                   "planning; re-planning on the current map")
        if stale and not req.cancel.is_set():
            result = replace(result, status="cancelled", message=(
                f"the map or the parameters changed while planning ({req.replans} re-plans); "
                "not published"))
        if newest and smoothed is not None:
            self._publish_companions(req, result, grid, smoothed.header.stamp)
        if result.ok and not newest:
            result = replace(result, status="cancelled",
                             message="finished but superseded by a newer request; not published")
        elif result.status == "cancelled" and req.superseded_by is not None:
            result = replace(result, message=f"{result.message} (superseded by request "
                                             f"{req.superseded_by})")
        self._report(req, result)

    # ================================================================ outputs
    def _smoothed_message(self, result: PlanResult) -> Path:
        """``plan/smoothed``, stamped now; pose ``i`` is stamped ``now + t[i]``."""
        stamp = self.get_clock().now().to_msg()
        traj = result.trajectory
        times = None
        if traj is not None and len(traj.t) == len(result.smoothed) and len(traj.t):
            times = np.asarray(traj.t, float) - float(traj.t[0])
        return conv.make_path(result.smoothed, self.map_frame(), stamp, times_s=times)

    def _publish_companions(self, req: PlanRequest, result: PlanResult, grid: GridMap,
                            stamp) -> None:
        """``plan/raw``, ``plan/critical``, ``plan/trajectory`` and ``plan/markers``."""
        frame = self.map_frame()
        goal_yaw = req.goal[2]
        traj = result.trajectory
        if traj is not None:
            yaw = result.smoothed[:, 2] if len(result.smoothed) == len(traj.t) else None
            self._pub_traj.publish(conv.make_trajectory_msg(
                traj, frame, stamp, self._str("trajectory_joint_name"), yaw=yaw))
        self._pub_raw.publish(conv.make_path(result.raw, frame, stamp, goal_yaw=goal_yaw))
        self._pub_critical.publish(conv.make_path(result.critical, frame, stamp,
                                                  goal_yaw=goal_yaw))
        self._pub_markers.publish(self._markers(result, grid, frame, stamp))

    def _markers(self, result: PlanResult, grid: GridMap, frame: str, stamp) -> MarkerArray:
        res = grid.resolution
        arr = MarkerArray()
        arr.markers.append(conv.delete_all_marker(frame, stamp))
        arr.markers.append(conv.points_marker(result.critical, frame, stamp, "critical", 0,
                                              Marker.SPHERE_LIST, max(2.0 * res, 0.05),
                                              (1.0, 0.1, 0.6, 1.0), z=0.02))
        arr.markers.append(conv.points_marker(result.critical, frame, stamp, "critical_path", 1,
                                              Marker.LINE_STRIP, max(0.5 * res, 0.01),
                                              (1.0, 0.1, 0.6, 0.8), z=0.02))
        if self.get_parameter("publish_expanded").value and result.expanded_mask is not None:
            cells = np.argwhere(result.expanded_mask)
            cap = int(self.get_parameter("max_expanded_markers").value)
            cells = conv.subsample_cells(cells, cap)
            arr.markers.append(conv.points_marker(grid.cells_to_world(cells), frame, stamp,
                                                  "expanded", 2, Marker.CUBE_LIST, res,
                                                  (0.2, 0.5, 1.0, 0.35)))
        return arr

    def _diagnose(self, component: str, level: bytes, status: str, message: str,
                  values: dict[str, Any]) -> None:
        try:
            arr = DiagnosticArray()
            arr.header.stamp = self.get_clock().now().to_msg()
            st = DiagnosticStatus(level=level, name=f"{self.get_name()}: {component}",
                                  message=status, hardware_id=self.get_fully_qualified_name())
            kv = [KeyValue(key="status", value=status), KeyValue(key="message", value=message)]
            kv += [KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()]
            st.values = kv
            arr.status = [st]
            self._pub_diag.publish(arr)
        except Exception as exc:  # e.g. during shutdown
            self.get_logger().debug(f"diagnostics not published: {exc}")

    def _report(self, req: PlanRequest, result: PlanResult) -> None:
        """One log line and one diagnostics message for a finished request."""
        req.result = result
        m, t = result.metrics, result.times_ms
        fallback = result.smoother_info.get("fallback") if result.smoother_info else None
        values: dict[str, Any] = dict(
            request_id=req.id, source=req.source, algorithm=result.algorithm,
            start=req.start, goal=req.goal, start_cell=result.start_cell,
            goal_cell=result.goal_cell, latency_ms=(time.perf_counter() - req.received) * 1e3)
        for k in ("search", "critical", "smooth", "total"):
            if k in t:
                values[f"time_{k}_ms"] = t[k]
        for k in ("expanded", "raw_nodes", "critical_nodes", "raw_length_m", "critical_length_m",
                  "smoothed_length_m", "duration_s", "collision_fixes", "collision_free",
                  "min_clearance_m", "max_speed", "max_acceleration"):
            if k in m:
                values[k] = m[k]
        values["smoothed_points"] = len(result.smoothed)
        values["smoother_fallback"] = fallback or ""
        if result.smoother_info:
            values["smoother_solver"] = result.smoother_info.get("solver", "")
        if req.superseded_by is not None:
            values["superseded_by"] = req.superseded_by
        if req.plan_stamp:
            values["plan_stamp"] = req.plan_stamp
        if req.replans:
            values["replans"] = req.replans
        what = f"plan {req.id} ({req.source})"
        log = self.get_logger()
        if result.ok:
            warn = bool(fallback) or not m.get("collision_free", True)
            level = _WARN if warn else _OK
            text = (f"{what} ok: {m.get('raw_nodes', 0)} raw / {m.get('critical_nodes', 0)} "
                    f"critical nodes, {m.get('smoothed_length_m', 0.0):.2f} m smoothed, "
                    f"{t.get('total', 0.0):.1f} ms")
            if result.message:
                text += f"; {result.message}"
            if warn:  # separate call sites: rclpy fixes a call site's severity
                log.warning(text)
            else:
                log.info(text)
        elif result.status == "cancelled":
            level = _WARN
            log.info(f"{what} cancelled: {result.message}")
        else:
            level = _ERROR
            log.error(f"{what} failed: {result.status}: {result.message}")
        self._diagnose("plan", level, result.status, result.message, values)
        req.done.set()

    # ================================================================ shutdown
    def destroy_node(self) -> None:
        with self._lock:
            self._stopping = True
            for r in (self._active, self._pending):
                if r is not None:
                    r.cancel.set()
            self._lock.notify_all()
        self._worker.join(timeout=5.0)
        super().destroy_node()


def _same_map(a: GridMap | None, b: GridMap | None) -> bool:
    """Whether two maps are the same object or have the same geometry and cells."""
    if a is b:
        return True
    if a is None or b is None:
        return False
    return ((a.width, a.height, a.resolution, a.origin_x, a.origin_y, a.origin_yaw, a.frame_id)
            == (b.width, b.height, b.resolution, b.origin_x, b.origin_y, b.origin_yaw, b.frame_id)
            and np.array_equal(a.data, b.data))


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


def main(args: list[str] | None = None) -> int:
    """``ros2 run biastar_ms_ros planner [--ros-args ...]``."""
    argv = sys.argv if args is None else list(args)
    argparse.ArgumentParser(
        prog="planner", description="BiA*-MS global planner node. Parameters: see "
        "config/planner.yaml; e.g. --ros-args --params-file config/planner.yaml "
        "-p robot_radius:=0.2").parse_args(remove_ros_args(args=argv)[1:])
    return run_node(argv, PlannerNode, MultiThreadedExecutor, "planner",
                    (ValueError, ParameterException))


if __name__ == "__main__":
    raise SystemExit(main())
