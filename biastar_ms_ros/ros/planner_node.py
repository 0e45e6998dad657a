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

Code: the parameters are one table (:mod:`.parameters`), the request queue is
:mod:`.request_worker`, the QoS profiles are :mod:`.qos`; this module keeps the
wiring (:class:`PlannerWiring`, shared with the managed node) and the node.
The process-wide GIL switch interval is set by :func:`main`, not by the node.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import replace
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from nav_msgs.srv import GetPlan
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.exceptions import ParameterException
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.planner import (PlannerConfig, PlanResult, Planner, config_matches,
                                             describe_algorithm)
from biastar_ms_ros.ros import conversions as conv
from biastar_ms_ros.ros.entry import GIL_SWITCH_INTERVAL_S, run_main
from biastar_ms_ros.ros.parameters import (ParameterGuard, declare_parameters,
                                           describe_change, parameter_table,
                                           parameter_values, parse_start_parameter, problems,
                                           config_from)
from biastar_ms_ros.ros.qos import DIAGNOSTICS_DEPTH, LATCHED_QOS, ODOM_QOS, POSE_QOS
from biastar_ms_ros.ros.request_worker import PlanRequest, RequestWorker

_OK, _WARN, _ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR

#: Executor threads of the planner's entry points: at least one per callback group that may
#: run at once (default: parameters and lifecycle; map; poses and goals; plan_path).
EXECUTOR_THREADS = 4

#: Times a request is planned again when the map or the parameters change while it runs.
MAX_REPLANS = 3
#: The fixed output topics (relative names; latched): what RViz shows (rviz/biastar.rviz).
OUTPUT_TOPICS = {"raw": "plan/raw", "critical": "plan/critical", "smoothed": "plan/smoothed",
                 "trajectory": "plan/trajectory", "markers": "plan/markers"}


def checked_config(node: Node) -> PlannerConfig:
    """The :class:`PlannerConfig` of ``node``'s declared parameters.

    Raises:
        ValueError: the parameters are invalid (every problem named).
    """
    values = parameter_values(node)
    found = problems(values)
    if found:
        raise ValueError("invalid planner parameters: " + "; ".join(found))
    return config_from(values)


class PlannerWiring:
    """What both planner nodes (``planner`` and ``managed_planner``) share: the map, the
    start, the request worker, the input callbacks, the outputs and the diagnostics.

    The node declares the parameters (:func:`declare_parameters`) and owns the
    lifecycle; this object owns everything else: :meth:`configure` takes the
    validated configuration, :meth:`create_interfaces` creates the publishers,
    subscriptions and the service (``make_publisher`` / ``destroy_publisher`` let a
    managed node use lifecycle publishers), :meth:`cleanup` drops them with the map
    and the caches. Requests are planned only while :attr:`active`; others get the
    status ``inactive``. ``/diagnostics``, the parameter callbacks and the worker
    thread exist from construction on.
    """

    def __init__(self, node: Node) -> None:
        self.node = node
        self._lock = threading.Condition()
        self._config: PlannerConfig = PlannerConfig()
        self._planner: Planner | None = None  # None while unconfigured
        self._grid: GridMap | None = None
        self._start: tuple[float, float, float] | None = None
        self._start_source = ""
        self._odom_frames_warned: set[str] = set()
        self.active = False
        # Deep enough for a burst of superseded requests: each one gets its diagnostics.
        self._pub_diag = node.create_publisher(DiagnosticArray, "/diagnostics",
                                               DIAGNOSTICS_DEPTH)
        self.guard = ParameterGuard(node, self._reject_parameters, self._apply_config,
                                    enforce=self.configured)
        self.worker = RequestWorker(self._execute, self._report_dropped,
                                    self._report_internal_error, lock=self._lock)
        self._interfaces: list[tuple[Any, Any]] = []
        self.state_label = "unconfigured"  # for the 'inactive' message
        # Paths and trajectories are published pre-serialized when this RMW reads the
        # fast writer's bytes (conversions.fast_serialization_available; checked once).
        self._serialized_outputs = conv.fast_serialization_available()

    def configure(self, config: PlannerConfig) -> None:
        """Take a validated configuration (a fresh planner: no map prepared yet)."""
        with self._lock:
            self._config, self._planner = config, Planner(config)

    def configured(self) -> bool:
        """Whether :meth:`configure` ran (and :meth:`cleanup` did not since)."""
        with self._lock:
            return self._planner is not None

    def cleanup(self) -> None:
        """Back to unconfigured: cancel requests, destroy the interfaces, drop the map, the
        start and the planner's caches."""
        self.active = False
        self.worker.cancel_all()
        self.destroy_interfaces()
        with self._lock:
            self._planner, self._grid = None, None
            self._start, self._start_source = None, ""

    # ================================================================ accessors
    @property
    def grid(self) -> GridMap | None:
        """The map requests are planned on (None before the first valid map)."""
        with self._lock:
            return self._grid

    @property
    def config(self) -> PlannerConfig:
        """The planner configuration the parameters set now."""
        with self._lock:
            return self._config

    # ================================================================ interfaces
    def create_interfaces(self, make_publisher=None, destroy_publisher=None) -> None:
        """Create the output publishers, the input subscriptions and ``plan_path``."""
        node = self.node
        make_publisher = make_publisher or node.create_publisher
        destroy_publisher = destroy_publisher or node.destroy_publisher
        out = OUTPUT_TOPICS
        self._pub_raw = make_publisher(Path, out["raw"], LATCHED_QOS)
        self._pub_critical = make_publisher(Path, out["critical"], LATCHED_QOS)
        self._pub_smoothed = make_publisher(Path, out["smoothed"], LATCHED_QOS)
        self._pub_traj = make_publisher(MultiDOFJointTrajectory, out["trajectory"], LATCHED_QOS)
        self._pub_markers = make_publisher(MarkerArray, out["markers"], LATCHED_QOS)
        pubs = [self._pub_raw, self._pub_critical, self._pub_smoothed, self._pub_traj,
                self._pub_markers]

        # Inputs: the map in its own group (conversion + inflation), poses serialised.
        p = self._str
        map_group = MutuallyExclusiveCallbackGroup()
        pose_group = MutuallyExclusiveCallbackGroup()
        # plan_path waits for its result in the callback: one call at a time (its own
        # mutually exclusive group), so waiting calls hold one executor thread, never all of
        # them; with EXECUTOR_THREADS >= the number of groups, parameters (the node's default
        # group), maps and poses always find a thread. Further calls queue in DDS.
        service_group = MutuallyExclusiveCallbackGroup()
        subs = [
            node.create_subscription(OccupancyGrid, p("map_topic"), self._on_map, LATCHED_QOS,
                                     callback_group=map_group),
            node.create_subscription(PoseWithCovarianceStamped, p("initialpose_topic"),
                                     self._on_initialpose, POSE_QOS, callback_group=pose_group),
            node.create_subscription(PoseStamped, p("start_topic"), self._on_start_pose,
                                     POSE_QOS, callback_group=pose_group),
        ]
        if p("odom_topic"):
            subs.append(node.create_subscription(Odometry, p("odom_topic"), self._on_odom,
                                                 ODOM_QOS, callback_group=pose_group))
        subs.append(node.create_subscription(PoseStamped, p("goal_topic"), self._on_goal,
                                             POSE_QOS, callback_group=pose_group))
        service = node.create_service(GetPlan, "plan_path", self._on_plan_path,
                                      callback_group=service_group)
        self._interfaces = [(destroy_publisher, x) for x in pubs] + \
            [(node.destroy_subscription, x) for x in subs] + [(node.destroy_service, service)]

    def destroy_interfaces(self) -> None:
        """Destroy what :meth:`create_interfaces` created (the managed node's cleanup)."""
        for destroy, obj in self._interfaces:
            destroy(obj)
        self._interfaces = []

    def ready_message(self) -> str:
        p, cfg = self._str, self.config
        return (f"BiA*-MS planner ready: map on '{p('map_topic')}', goals on "
                f"'{p('goal_topic')}', algorithm {describe_algorithm(cfg)}, robot radius "
                f"{cfg.robot_radius_m} m")

    def shutdown(self) -> None:
        """Stop the worker (cancels what runs and waits for it)."""
        self.worker.stop()

    # ================================================================ parameters
    def _str(self, name: str) -> str:
        return str(self.node.get_parameter(name).value)

    def _reject_parameters(self, params: list[Parameter], reason: str) -> None:
        """One log line and diagnostics for a rejected parameter change (old values kept)."""
        names = describe_change(params)
        self.node.get_logger().warning(f"rejected parameter change: {reason} ({names})")
        self.diagnose("parameters", _ERROR, "invalid_input",
                       f"rejected parameter change: {reason}", {"parameters": names})

    def _apply_config(self, cfg: PlannerConfig, params: list[Parameter]) -> None:
        """Apply an accepted change: the new config (and the inflation if it changed)."""
        try:
            with self._lock:
                old_planner, grid = self._planner, self._grid
            if old_planner is None:  # unconfigured: configure reads the parameters
                return
            if config_matches(old_planner.config, cfg):
                planner = old_planner  # same inflation: keep the prepared map
            else:
                planner = Planner(cfg)
                if grid is not None:
                    planner.prepare(grid)
            with self._lock:
                self._planner, self._config = planner, cfg
            self.node.get_logger().info(f"planner parameters updated: {describe_change(params)}")
        except Exception as exc:  # never out of a callback
            self.node.get_logger().error(
                f"applying parameters failed: {type(exc).__name__}: {exc}")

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
            grid = conv.occupancy_grid_to_grid_map(
                msg, int(self.node.get_parameter("max_map_cells").value))
            want = self._str("map_frame")
            if want and grid.frame_id != want:
                raise conv.MapError(f"map frame '{grid.frame_id}' is not map_frame '{want}'")
            with self._lock:
                planner = self._planner
            if planner is None:
                raise conv.MapError("the planner is unconfigured")
            inflated = planner.prepare(grid)  # inflation + reachability, once per map
            with self._lock:
                self._grid = grid
                latest = self._planner
            if latest is not planner and latest is not None:  # parameters changed meanwhile
                latest.prepare(grid)
            ms = (time.perf_counter() - t0) * 1e3
            free = int((~inflated.blocked).sum())
            self.node.get_logger().info(
                f"map accepted: {grid.width} x {grid.height} cells at {grid.resolution} m, "
                f"frame '{grid.frame_id}', {free} free cells after inflation, {ms:.1f} ms")
            self.diagnose("map", _OK, "ok", "map accepted",
                           dict(width=grid.width, height=grid.height, resolution=grid.resolution,
                                frame=grid.frame_id, free_cells=free, prepare_ms=round(ms, 3)))
        except Exception as exc:
            kept = "the previous map is kept" if self._grid is not None else "no map yet"
            reason = str(exc) if isinstance(exc, ValueError) else f"{type(exc).__name__}: {exc}"
            self.node.get_logger().error(f"rejected map: {reason}; {kept}")
            self.diagnose("map", _ERROR, "invalid_input", f"rejected map: {reason}",
                           dict(kept_previous=self._grid is not None))

    def _set_start(self, header, pose, source: str) -> None:
        try:
            start = conv.stamped_pose_to_xyyaw(header, pose, self.map_frame(), source)
        except Exception as exc:
            self.node.get_logger().error(f"rejected start on '{source}': {exc}")
            self.diagnose("start", _ERROR, "invalid_input", f"rejected start: {exc}",
                           dict(source=source))
            return
        with self._lock:
            self._start, self._start_source = start, source
        if source != "odometry":
            self.node.get_logger().info(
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
                self.node.get_logger().warning(
                    f"ignoring odometry in frame '{msg.header.frame_id}': only odometry in the "
                    f"map frame '{frame}' is used as the start (no TF here)")
            return
        try:
            start = conv.pose_to_xyyaw(msg.pose.pose)
        except conv.PoseError as exc:
            self.node.get_logger().warning(f"ignoring odometry: {exc}", throttle_duration_sec=10.0)
            return
        with self._lock:
            self._start, self._start_source = start, "odometry"

    def current_start(self) -> tuple[tuple[float, float, float] | None, str]:
        """The start the next plan would use and where it came from."""
        with self._lock:
            if self._start is not None:
                return self._start, self._start_source
        try:
            s = parse_start_parameter(self.node.get_parameter("start").value)
        except ValueError:
            s = None
        return s, ("parameter" if s is not None else "")

    def _prepare_request(self, source: str, goal_header, goal_pose, start_override=None,
                         tolerance_m: float | None = None) -> PlanRequest | None:
        """Check a request before it is queued; None (after a log line and diagnostics)
        when it is rejected."""
        rid = self.worker.new_id()
        frame = self.map_frame()
        if not self.active:
            self._report(PlanRequest(id=rid, source=source, start=(math.nan,) * 3,
                                     goal=(math.nan,) * 3, tolerance_m=0.0),
                         PlanResult(status="inactive", message=(
                             f"the planner is not active (lifecycle state "
                             f"'{self.state_label}'): activate it to plan")))
            return None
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
        req = PlanRequest(id=rid, source=source, start=start, goal=goal, tolerance_m=tol)
        # A goal (or start) outside the map or in an obstacle is decided now, before it is
        # queued, so under load it ends with its own status, not 'cancelled' by the next goal.
        with self._lock:
            grid, planner = self._grid, self._planner
        verdict = planner.check_endpoints(grid, start, goal, tol) if planner is not None \
            else None
        if verdict is not None:
            status, message = verdict
            self._report(req, PlanResult(status=status, message=message + " (on arrival)",
                                         algorithm=self._config.algorithm))
            return None
        return req

    def _on_goal(self, msg: PoseStamped) -> None:
        req = self._prepare_request("goal_pose", msg.header, msg.pose)
        if req is not None:
            self.worker.submit(req)

    def _on_plan_path(self, request: GetPlan.Request, response: GetPlan.Response
                      ) -> GetPlan.Response:
        response.plan = Path()
        response.plan.header.frame_id = self.map_frame()
        response.plan.header.stamp = self.node.get_clock().now().to_msg()
        try:
            start = None
            if request.start.header.frame_id:
                start = (request.start.header, request.start.pose)
            req = self._prepare_request("plan_path", request.goal.header, request.goal.pose,
                                        start_override=start, tolerance_m=request.tolerance)
            if req is None:
                return response
            self.worker.submit(req)
            wait_s = self._config.time_limit_s + 30.0
            if not req.done.wait(wait_s):
                self.node.get_logger().error(
                    f"plan_path request {req.id}: no result after {wait_s} s")
                return response
            if req.smoothed_path is not None:
                response.plan = conv.as_message(req.smoothed_path, Path)
            elif req.superseded_by is not None:
                self._report_superseded_call(req)
        except Exception as exc:
            self.node.get_logger().error(f"plan_path failed: {type(exc).__name__}: {exc}")
        return response

    def _report_superseded_call(self, req: PlanRequest) -> None:
        """A plan_path call whose request was superseded (by a goal, or cancelled by a
        deactivation) returns an empty path: say so apart from a failure."""
        msg = (f"plan_path request {req.id} superseded by request {req.superseded_by}: "
               "returning an empty path (the newer request's plan is published)")
        self.node.get_logger().warning(msg)
        self.diagnose("plan_path", _WARN, "superseded", msg,
                      dict(request_id=req.id, superseded_by=req.superseded_by))

    # ================================================================ worker
    def _report_dropped(self, req: PlanRequest, by_id: int) -> None:
        self._report(req, PlanResult(status="cancelled",
                                     message=f"superseded by request {by_id} before it started"))

    def _report_internal_error(self, req: PlanRequest, exc: BaseException) -> None:
        self._report(req, PlanResult(status="invalid_input",
                                     message=f"internal error {type(exc).__name__}: {exc}"))

    def _execute(self, req: PlanRequest) -> None:
        """Run one request on the worker thread (the map and settings of the moment)."""
        with self._lock:
            grid, planner, cfg = self._grid, self._planner, self._config
        self._run(req, grid, planner, cfg)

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
                newest = self.worker.is_latest(req) and not stale
                if newest and smoothed is not None:
                    self._pub_smoothed.publish(smoothed[0])
                    req.smoothed_path = smoothed[0]
                    req.plan_stamp = conv.stamp_key(smoothed[1])
                replan = stale and not req.cancel.is_set() and req.replans < MAX_REPLANS
                if replan:
                    grid, planner, cfg = self._grid, self._planner, self._config
            if not replan:
                break
            req.replans += 1
            self.node.get_logger().info(f"plan {req.id}: the map or the parameters changed "
                                        "while planning; re-planning on the current map")
        if stale and not req.cancel.is_set():
            result = replace(result, status="cancelled", message=(
                f"the map or the parameters changed while planning ({req.replans} re-plans); "
                "not published"))
        if newest and smoothed is not None:
            self._publish_companions(req, result, grid, smoothed[1])
        if result.ok and not newest:
            result = replace(result, status="cancelled",
                             message="finished but superseded by a newer request; not published")
        elif result.status == "cancelled" and req.superseded_by is not None:
            result = replace(result, message=f"{result.message} (superseded by request "
                                             f"{req.superseded_by})")
        self._report(req, result)

    # ================================================================ outputs
    def _path_out(self, points: np.ndarray, frame: str, stamp, **kwargs) -> Path | bytes:
        """A path output: :func:`~.conversions.serialize_path` bytes when this RMW reads
        them, else the :func:`~.conversions.make_path` message (the same content)."""
        if self._serialized_outputs:
            return conv.serialize_path(points, frame, stamp, **kwargs)
        return conv.make_path(points, frame, stamp, **kwargs)

    def _smoothed_message(self, result: PlanResult) -> tuple[Path | bytes, Any]:
        """``(plan/smoothed, its stamp)``, stamped now; pose ``i`` (the path by arc length)
        is stamped ``now + t[i]``, when the trajectory passes it. The message is a
        ``nav_msgs/Path`` or its serialized bytes (see :meth:`_path_out`)."""
        stamp = self.node.get_clock().now().to_msg()
        times = None
        if len(result.smoothed_times_s) == len(result.smoothed) and len(result.smoothed):
            times = result.smoothed_times_s - float(result.smoothed_times_s[0])
        return self._path_out(result.smoothed, self.map_frame(), stamp, times_s=times), stamp

    def _publish_companions(self, req: PlanRequest, result: PlanResult, grid: GridMap,
                            stamp) -> None:
        """``plan/raw``, ``plan/critical``, ``plan/trajectory`` and ``plan/markers``."""
        frame = self.map_frame()
        goal_yaw = req.goal[2]
        traj = result.trajectory
        if traj is not None:
            yaw = result.smoothed[:, 2] if len(result.smoothed) == len(traj.t) else None
            make = conv.serialize_trajectory if self._serialized_outputs \
                else conv.make_trajectory_msg
            self._pub_traj.publish(make(traj, frame, stamp, self._str("trajectory_joint_name"),
                                        yaw=yaw))
        self._pub_raw.publish(self._path_out(result.raw, frame, stamp, goal_yaw=goal_yaw))
        self._pub_critical.publish(self._path_out(result.critical, frame, stamp,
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
        if self.node.get_parameter("publish_expanded").value and result.expanded_mask is not None:
            cells = np.argwhere(result.expanded_mask)
            cap = int(self.node.get_parameter("max_expanded_markers").value)
            cells = conv.subsample_cells(cells, cap)
            arr.markers.append(conv.points_marker(grid.cells_to_world(cells), frame, stamp,
                                                  "expanded", 2, Marker.CUBE_LIST, res,
                                                  (0.2, 0.5, 1.0, 0.35)))
        return arr

    def diagnose(self, component: str, level: bytes, status: str, message: str,
                  values: dict[str, Any]) -> None:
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
        log = self.node.get_logger()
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
        self.diagnose("plan", level, result.status, result.message, values)
        req.done.set()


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


class PlannerAccessors:
    """What benchmarks, the demo and tests read from either planner node (``self.wiring``
    is the node's :class:`PlannerWiring`)."""

    wiring: PlannerWiring

    @property
    def grid(self) -> GridMap | None:
        """The map requests are planned on (None before the first valid map)."""
        return self.wiring.grid

    @property
    def config(self) -> PlannerConfig:
        """The planner configuration in use (the last one the parameters set)."""
        return self.wiring.config

    def current_start(self) -> tuple[tuple[float, float, float] | None, str]:
        """The start the next plan would use and where it came from."""
        return self.wiring.current_start()

    def map_frame(self) -> str:
        """The frame everything must be in."""
        return self.wiring.map_frame()

    def worker_alive(self) -> bool:
        """Whether the planning thread runs."""
        return self.wiring.worker.is_alive()


class PlannerNode(PlannerAccessors, Node):
    """BiA*-MS global planner: map + start + goal in, paths, trajectory, markers out.

    Plans from construction on (see :class:`~.managed_planner.ManagedPlannerNode` for
    the lifecycle version). Raises ValueError for invalid parameters.
    """

    def __init__(self, node_name: str = "planner", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.wiring: PlannerWiring | None = None
        try:
            declare_parameters(self)
            cfg = checked_config(self)
            self.wiring = PlannerWiring(self)
            self.wiring.configure(cfg)
            self.wiring.create_interfaces()
        except BaseException:
            # A node that cannot start releases its rcl node (and its /rosout publisher,
            # registered per node name) now, not whenever the exception is collected.
            self.destroy_node()
            raise
        self.wiring.active, self.wiring.state_label = True, "active"
        self.get_logger().info(self.wiring.ready_message())

    def destroy_node(self) -> None:
        if self.wiring is not None:
            self.wiring.shutdown()
        super().destroy_node()


def make_executor() -> MultiThreadedExecutor:
    """The entry points' executor (:data:`EXECUTOR_THREADS` threads)."""
    return MultiThreadedExecutor(num_threads=EXECUTOR_THREADS)


def main(args: list[str] | None = None) -> int:
    """``ros2 run biastar_ms_ros planner [--ros-args ...]``."""
    return run_main(args, "planner", "BiA*-MS global planner node. Parameters: see "
                    "config/planner.yaml; e.g. --ros-args --params-file config/planner.yaml "
                    "-p robot_radius:=0.2", PlannerNode, make_executor,
                    (ValueError, ParameterException), switch_interval_s=GIL_SWITCH_INTERVAL_S,
                    warm=True)


__all__ = ["LATCHED_QOS", "POSE_QOS", "PlanRequest", "PlannerNode", "PlannerWiring",
           "checked_config", "main", "parameter_table", "parse_start_parameter"]


if __name__ == "__main__":
    raise SystemExit(main())
