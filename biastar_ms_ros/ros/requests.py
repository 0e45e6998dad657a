"""The planner node's requests: goals and ``plan_path`` calls, checked, queued, planned,
published and reported.

* ``goal_topic`` (``geometry_msgs/PoseStamped``, RViz "2D Goal Pose") plans from the
  current start (:meth:`~.inputs.Inputs.current_start`).
* Service ``plan_path`` (``nav_msgs/srv/GetPlan``) returns the smoothed path (empty on
  failure) and publishes the same topics; an empty ``start.header.frame_id`` means "use
  the node's current start".

A request is checked before it is queued (:meth:`Requests.prepare`): inactive node, wrong
frame, NaN/inf, zero quaternion, no start, no map, and a start or goal outside the map
or in an obstacle end at once with their status and do not cancel anything. A queued
request (:meth:`Requests.submit`) runs on the :class:`~.request_worker.RequestWorker`
thread; a newer request cancels it. Only the newest request's result is published, and
one planned on a map or settings replaced meanwhile is planned again (at most
:data:`MAX_REPLANS` times). Every request ends in :meth:`Requests.report`: one log line,
one ``/diagnostics`` message, ``req.done`` set and then its ``on_done`` callback (the
Nav2 action server answers its goal there, in the same thread). A published plan's
``plan/smoothed`` goes out before the report, its companions (``plan/raw``,
``plan/critical``, ``plan/trajectory``, ``plan/markers``, the same stamp) right after it.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import replace
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from nav_msgs.srv import GetPlan
from rclpy.node import Node

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.map_key import same_map
from biastar_ms_ros.planning.planner import PlannerConfig, PlanResult, Planner
from biastar_ms_ros.ros import cdr
from biastar_ms_ros.ros import messages as msgs
from biastar_ms_ros.ros.inputs import Inputs
from biastar_ms_ros.ros.outputs import Outputs
from biastar_ms_ros.ros.qos import POSE_QOS
from biastar_ms_ros.ros.request_worker import PlanRequest, RequestWorker
from biastar_ms_ros.ros.state import PlannerState
from biastar_ms_ros.ros.wire import PathArgs

_OK, _WARN, _ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR

#: Times a request is planned again when the map or the parameters change while it runs.
MAX_REPLANS = 3

#: ``plan(grid, planner, config, request) -> PlanResult``: how the worker plans a request
#: (default ``planner.plan(grid, req.start, req.goal, ...)``), given the map, the node's
#: planner and configuration of the moment (called again on a re-plan).
PlanCall = Callable[[GridMap, Planner, PlannerConfig, PlanRequest], PlanResult]


class Requests:
    """The request side of one planner node (see the module docstring)."""

    def __init__(self, node: Node, state: PlannerState, inputs: Inputs,
                 outputs: Outputs) -> None:
        self.node, self.state, self.inputs, self.outputs = node, state, inputs, outputs
        self.worker = RequestWorker(self._execute, self._report_dropped,
                                    self._report_internal_error, lock=state.lock,
                                    stopped=self._report_stopped)
        self._done_callbacks: dict[int, Callable[[PlanRequest], None]] = {}
        self._calls = 0  # plan_path calls in progress (cleanup waits for their answers)
        self._calls_cv = threading.Condition()
        self._plan_calls: dict[int, PlanCall] = {}

    def _str(self, name: str) -> str:
        return str(self.node.get_parameter(name).value)

    def create_interfaces(self, pose_group, service_group) -> tuple[list[Any], Any]:
        """The goal subscription (in ``pose_group``) and the ``plan_path`` service (in
        ``service_group``); returns ``(subscriptions, service)``."""
        node = self.node
        sub = node.create_subscription(PoseStamped, self._str("goal_topic"), self.on_goal,
                                       POSE_QOS, callback_group=pose_group)
        service = node.create_service(GetPlan, "plan_path", self.on_plan_path,
                                      callback_group=service_group)
        return [sub], service

    # ================================================================ preparation
    def new_id(self, on_done: Callable[[PlanRequest], None] | None = None) -> int:
        """A fresh request id; ``on_done(request)`` runs once, when that request is
        reported (:meth:`report`)."""
        rid = self.worker.new_id()
        if on_done is not None:
            self._done_callbacks[rid] = on_done
        return rid

    def prepare(self, source: str, goal_header, goal_pose, start_override=None,
                tolerance_m: float | None = None,
                on_done: Callable[[PlanRequest], None] | None = None) -> PlanRequest | None:
        """Check a request before it is queued; None (after :meth:`report`, so
        ``on_done`` has run) when it is rejected.

        Args:
            source: where it came from (``goal_pose``, ``plan_path``, ...), for the logs.
            goal_header, goal_pose: the goal (must be in the map frame).
            start_override: ``(header, pose)`` of the start, else the current start.
            tolerance_m: goal tolerance (m), default the configuration's.
            on_done: called once with the request when it is reported.
        """
        rid = self.new_id(on_done)
        frame = self.inputs.map_frame()
        state = self.state
        if not state.active:
            self.report(PlanRequest(id=rid, source=source, start=(math.nan,) * 3,
                                    goal=(math.nan,) * 3, tolerance_m=0.0),
                        PlanResult(status="inactive", message=(
                            f"the planner is not active (lifecycle state "
                            f"'{state.state_label}'): activate it to plan")))
            return None
        try:
            goal = msgs.stamped_pose_to_xyyaw(goal_header, goal_pose, frame, "goal")
            if start_override is not None:
                start = msgs.stamped_pose_to_xyyaw(start_override[0], start_override[1], frame,
                                                   "start")
            else:
                start, _start_source = self.inputs.current_start()
            return self.checked_request(rid, source, start, goal, tolerance_m)
        except Exception as exc:
            result = PlanResult(status="invalid_input", message=str(exc))
            self.report(PlanRequest(id=rid, source=source, start=(math.nan,) * 3,
                                    goal=(math.nan,) * 3, tolerance_m=0.0), result)
            return None

    def checked_request(self, rid: int, source: str,
                        start: tuple[float, float, float] | None,
                        goal: tuple[float, float, float],
                        tolerance_m: float | None, planner: Planner | None = None,
                        precheck: bool = True, plan: PlanCall | None = None
                        ) -> PlanRequest | None:
        """The request ``rid`` from ``start`` to ``goal`` (map frame), or None after
        :meth:`report` when the endpoints are decided now (outside the map, occupied:
        checked by ``planner``, default the node's, unless ``precheck`` is False).
        ``plan``: how the worker plans it (:data:`PlanCall`; default ``planner.plan``).

        Raises:
            msgs.PoseError: no start, no map yet, or a bad tolerance.
        """
        state = self.state
        if start is None:
            raise msgs.PoseError(
                f"no start pose known (publish {self._str('initialpose_topic')} or "
                f"{self._str('start_topic')}, or set the 'start' parameter)")
        if state.grid is None:
            raise msgs.PoseError(f"no map received yet on '{self._str('map_topic')}'")
        tol = state.config.tolerance_m if tolerance_m is None else float(tolerance_m)
        if not math.isfinite(tol) or tol < 0:
            raise msgs.PoseError(f"tolerance must be finite and >= 0, got {tol}")
        req = PlanRequest(id=rid, source=source, start=start, goal=goal, tolerance_m=tol)
        if plan is not None:
            self._plan_calls[rid] = plan
        # A goal (or start) outside the map or in an obstacle is decided now, before it is
        # queued, so under load it ends with its own status, not 'cancelled' by the next goal.
        with state.lock:
            grid = state.grid
            planner = planner if planner is not None else state.planner
        verdict = planner.check_endpoints(grid, start, goal, tol) \
            if planner is not None and precheck else None
        if verdict is not None:
            status, message = verdict
            self.report(req, PlanResult(status=status, message=message + " (on arrival)",
                                        algorithm=state.config.algorithm))
            return None
        return req

    def submit(self, req: PlanRequest) -> None:
        """Queue a prepared request as the newest one (it preempts the running one)."""
        self.worker.submit(req)

    # ================================================================ topic and service
    def on_goal(self, msg: PoseStamped) -> None:
        req = self.prepare("goal_pose", msg.header, msg.pose)
        if req is not None:
            self.submit(req)

    def wait_calls(self, timeout_s: float = 5.0) -> bool:
        """Wait until no ``plan_path`` call is in progress (each answered), at most
        ``timeout_s`` seconds (cleanup, before the service is destroyed)."""
        deadline = time.perf_counter() + timeout_s
        with self._calls_cv:
            while self._calls:
                left = deadline - time.perf_counter()
                if left <= 0:
                    return False
                self._calls_cv.wait(left)
            return True

    def on_plan_path(self, request: GetPlan.Request, response: GetPlan.Response
                     ) -> GetPlan.Response:
        with self._calls_cv:
            self._calls += 1
        try:
            return self._plan_path(request, response)
        finally:
            with self._calls_cv:
                self._calls -= 1
                self._calls_cv.notify_all()

    def _plan_path(self, request: GetPlan.Request, response: GetPlan.Response
                   ) -> GetPlan.Response:
        response.plan = Path()
        response.plan.header.frame_id = self.inputs.map_frame()
        response.plan.header.stamp = self.node.get_clock().now().to_msg()
        try:
            start = None
            if request.start.header.frame_id:
                start = (request.start.header, request.start.pose)
            req = self.prepare("plan_path", request.goal.header, request.goal.pose,
                               start_override=start, tolerance_m=request.tolerance)
            if req is None:
                return response
            self.submit(req)
            wait_s = self.state.config.time_limit_s + 30.0
            if not req.done.wait(wait_s):
                self.node.get_logger().error(
                    f"plan_path request {req.id}: no result after {wait_s} s")
                return response
            if req.smoothed_path is not None:
                response.plan = self.smoothed_object(req)
            elif req.superseded_by is not None:
                self._report_superseded_call(req)
        except Exception as exc:
            self.node.get_logger().error(f"plan_path failed: {type(exc).__name__}: {exc}")
        return response

    def smoothed_object(self, req: PlanRequest) -> Path | None:
        """The ``plan/smoothed`` message ``req`` published, as a ``nav_msgs/Path`` object
        (for a service response or an action result; None when it published none). Built
        from its result (:meth:`~.outputs.Outputs.smoothed_object`), not by deserializing
        the published bytes: the same message, ~10x faster."""
        if req.smoothed_path is None or req.result is None:
            return None
        if not isinstance(req.smoothed_path, bytes) or req.smoothed_header is None:
            return cdr.as_message(req.smoothed_path, Path)
        frame, stamp = req.smoothed_header
        return self.outputs.smoothed_object(req.result, frame, stamp)

    def smoothed_args(self, req: PlanRequest) -> PathArgs | None:
        """:meth:`smoothed_object`'s message as :class:`~.wire.PathArgs` (None when it
        published none, or published a message object: this RMW does not take the fast
        serialization, :func:`~.cdr.fast_serialization_available`)."""
        if req.result is None or not isinstance(req.smoothed_path, bytes) \
                or req.smoothed_header is None:
            return None
        frame, stamp = req.smoothed_header
        return self.outputs.smoothed_args(req.result, frame, stamp)

    def _report_superseded_call(self, req: PlanRequest) -> None:
        """A plan_path call whose request was superseded (by a goal, or cancelled by a
        deactivation) returns an empty path: say so apart from a failure."""
        msg = (f"plan_path request {req.id} superseded by request {req.superseded_by}: "
               "returning an empty path (the newer request's plan is published)")
        self.node.get_logger().warning(msg)
        self.outputs.diagnose("plan_path", _WARN, "superseded", msg,
                              dict(request_id=req.id, superseded_by=req.superseded_by))

    # ================================================================ worker
    def _report_dropped(self, req: PlanRequest, by_id: int) -> None:
        self.report(req, PlanResult(status="cancelled",
                                    message=f"superseded by request {by_id} before it started"))

    def _report_stopped(self, req: PlanRequest) -> None:
        self.report(req, PlanResult(status="cancelled",
                                    message="the planner stopped before the request started"))

    def _report_internal_error(self, req: PlanRequest, exc: BaseException) -> None:
        self.report(req, PlanResult(status="invalid_input",
                                    message=f"internal error {type(exc).__name__}: {exc}"))

    def _execute(self, req: PlanRequest) -> None:
        """Run one request on the worker thread (the map and settings of the moment)."""
        grid, planner, cfg = self.state.snapshot()
        self._run(req, grid, planner, cfg)

    def _run(self, req: PlanRequest, grid: GridMap | None, planner: Planner,
             cfg: PlannerConfig) -> None:
        state, out = self.state, self.outputs
        while True:
            if req.cancel.is_set():
                result = PlanResult(status="cancelled", message="cancelled before it started")
            elif req.id in self._plan_calls:
                result = self._plan_calls[req.id](grid, planner, cfg, req)
            else:
                result = planner.plan(grid, req.start, req.goal, cancel=req.cancel,
                                      tolerance_m=req.tolerance_m, config=cfg)
            req.stamp("planned")
            # The smoothed path (the product) is built and published first; its companions
            # (raw, critical, trajectory, markers) follow with the same stamp once the
            # request is reported (a Nav2 goal or a plan_path call is answered first).
            frame = self.inputs.map_frame()
            smoothed = out.smoothed_message(result, frame) \
                if result.ok and not req.cancel.is_set() else None
            with state.lock:  # check and publish atomically w.r.t. submit and on_map
                # A result computed on a map or settings replaced meanwhile is never
                # published (it may cross the new map's obstacles): plan again on the current.
                stale = state.config != cfg or not same_map(state.grid, grid)
                newest = self.worker.is_latest(req) and not stale
                if newest and smoothed is not None:
                    out.publish_smoothed(smoothed[0])
                    req.smoothed_path = smoothed[0]
                    req.smoothed_header = (frame, smoothed[1])
                    req.plan_stamp = msgs.stamp_key(smoothed[1])
                    req.stamp("published")
                replan = stale and not req.cancel.is_set() and req.replans < MAX_REPLANS
                if replan:
                    grid, planner, cfg = state.grid, state.planner, state.config
            if not replan:
                break
            req.replans += 1
            self.node.get_logger().info(f"plan {req.id}: the map or the parameters changed "
                                        "while planning; re-planning on the current map")
        if stale and not req.cancel.is_set():
            result = replace(result, status="cancelled", message=(
                f"the map or the parameters changed while planning ({req.replans} re-plans); "
                "not published"))
        companions = newest and smoothed is not None
        if result.ok and not newest:
            result = replace(result, status="cancelled",
                             message="finished but superseded by a newer request; not published")
        elif result.status == "cancelled" and req.superseded_by is not None:
            result = replace(result, message=f"{result.message} (superseded by request "
                                             f"{req.superseded_by})")
        self.report(req, result)
        if companions:  # after the answer: a caller waits for plan/smoothed, not for these
            try:
                out.publish_companions(result, grid, frame, smoothed[1], req.goal[2])
            except Exception as exc:  # the request is answered; say what is missing
                self.node.get_logger().error(
                    f"plan {req.id}: publishing plan/raw, plan/critical, plan/trajectory and "
                    f"plan/markers failed: {type(exc).__name__}: {exc}")
            req.stamp("companions")

    # ================================================================ reporting
    def report(self, req: PlanRequest, result: PlanResult) -> None:
        """One log line and one diagnostics message for a finished request; then
        ``req.done`` is set and its ``on_done`` callback (if any) runs.  Exactly once per
        request (:meth:`~.request_worker.PlanRequest.claim_report`): a second report of the
        same request is ignored."""
        if not req.claim_report():
            return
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
        self.outputs.diagnose("plan", level, result.status, result.message, values)
        req.stamp("reported")
        req.done.set()
        self._plan_calls.pop(req.id, None)
        callback = self._done_callbacks.pop(req.id, None)
        if callback is not None:
            try:
                callback(req)
            except Exception as exc:  # never out of the worker or a callback
                log.error(f"{what}: completion callback failed: {type(exc).__name__}: {exc}")


__all__ = ["MAX_REPLANS", "PlanCall", "Requests"]
