"""Nav2's planner-server interface: ``compute_path_to_pose``, ``compute_path_through_poses``
and ``is_path_valid`` (``nav2_msgs``, Jazzy), relative to the node's namespace.

Behaviour, as Nav2 Jazzy's ``planner_server`` (``nav2_planner/src/planner_server.cpp``
and ``nav2_util::SimpleActionServer``):

* Goals are accepted only while the node is active (else rejected). A new goal preempts
  the running one, of either action and of the topic interface alike (they share one
  request worker): the older goal ends aborted, ``error_code`` NONE (``planner_server``
  aborts a preempted goal with an empty result) and an ``error_msg`` that says it was
  superseded. A cancel ends the goal canceled.
* The start: ``goal.start`` when ``use_start``, else the robot's pose, the latest
  ``global_frame`` <- ``robot_base_frame`` transform no older than
  ``transform_tolerance``. A pose in another frame is transformed through tf (at its
  stamp within the tolerance; stamp 0: the latest). A missing or stale transform, an
  empty frame id: ``TF_ERROR``.
* ``planner_id`` names one of ``planner_ids`` (:mod:`.nav2_params`); empty with one id
  configured selects it; anything else is ``INVALID_PLANNER`` and the message lists the
  known ids.
* A result carries the smoothed path (``plan/smoothed``'s message: sampled by arc length,
  stamped, in ``global_frame``) and ``planning_time``; the path is also published on
  ``plan``. A failure sets ``error_code`` from :data:`ERROR_NAMES` (the one status ->
  Nav2 code table) and a one-line ``error_msg``, and aborts the goal.
* Through poses: one plan through every goal in order
  (:meth:`~biastar_ms_ros.planning.planner.Planner.plan_through`): one trajectory,
  through the intermediate goals without stopping; ``plan/trajectory`` carries it. No
  goals: ``NO_VIAPOINTS_GIVEN``; more than :data:`MAX_VIAPOINTS`: ``UNKNOWN``; a failing
  leg: its code and a message naming the leg.
* ``is_path_valid``: an empty path is invalid; the check starts at the pose closest to
  the robot when tf gives its pose (else at pose 0: stricter than Jazzy, which then
  checks nothing); a pose outside the latest map or on a blocked cell (an obstacle or
  its inflation; lethal or inscribed in ``costmap`` mode) is invalid and listed in
  ``invalid_pose_indices`` (:mod:`.path_validity`).

Every goal gets exactly one answer, one log line and one ``/diagnostics`` message (the
request side's report, :meth:`~.requests.Requests.report`); goals still running when
the node deactivates or shuts down are cancelled and answered (aborted) first.
"""
from __future__ import annotations

import array
import collections
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from nav_msgs.msg import Path
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.task import Future, Task

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.planner import Planner, PlannerConfig, PlanResult, config_matches
from biastar_ms_ros.ros import messages as msgs
from biastar_ms_ros.ros.action_server import PromptActionServer, resume
from biastar_ms_ros.ros.inputs import Inputs
from biastar_ms_ros.ros.nav2_params import declare_nav2_parameters, planner_configs
from biastar_ms_ros.ros.outputs import Outputs
from biastar_ms_ros.ros.path_validity import MAX_REPORTED_INDICES, closest_index, invalid_poses
from biastar_ms_ros.ros.qos import LATCHED_QOS, output_events
from biastar_ms_ros.ros.request_worker import PlanRequest, thread_cpu
from biastar_ms_ros.ros.requests import Requests
from biastar_ms_ros.ros.state import PlannerState
from biastar_ms_ros.ros import wire
from biastar_ms_ros.ros.tf_buffer import TfError, make_tf_lookup

try:  # the pip route builds nav2_msgs into .venv (scripts/env.sh); the apt route has it
    from nav2_msgs.action import ComputePathThroughPoses, ComputePathToPose
    from nav2_msgs.srv import IsPathValid
    NAV2_MSGS_ERROR = ""
except ImportError as _exc:  # no compiler when env.sh ran: the node runs without it
    ComputePathThroughPoses = ComputePathToPose = IsPathValid = None  # type: ignore
    NAV2_MSGS_ERROR = f"{type(_exc).__name__}: {_exc}"

#: Our status -> the name of Nav2's error code (the ONE table; both actions define the
#: same names, ``NO_VIAPOINTS_GIVEN`` only through poses). Any other status (no map yet,
#: a NaN or zero-quaternion pose, a deactivation, too many goals) is ``UNKNOWN``.
ERROR_NAMES = {
    "invalid_planner": "INVALID_PLANNER",
    "tf_error": "TF_ERROR",
    "start_outside_map": "START_OUTSIDE_MAP",
    "goal_outside_map": "GOAL_OUTSIDE_MAP",
    "start_occupied": "START_OCCUPIED",
    "goal_occupied": "GOAL_OCCUPIED",
    "timeout": "TIMEOUT",
    "no_path": "NO_VALID_PATH",
    "no_viapoints": "NO_VIAPOINTS_GIVEN",
}

#: Most goals one ``compute_path_through_poses`` goal may hold (more: ``UNKNOWN``).
MAX_VIAPOINTS = 1000

#: Seconds :meth:`Nav2Server.shutdown` waits for the goals in flight to be answered.
SHUTDOWN_WAIT_S = 2.0

_NAN3 = (math.nan, math.nan, math.nan)


def error_code(result_type: Any, status: str) -> int:
    """Nav2's ``error_code`` of our ``status`` in ``result_type`` (an action's Result)."""
    name = ERROR_NAMES.get(status, "UNKNOWN")
    return int(getattr(result_type, name, result_type.UNKNOWN))



class _Refused(Exception):
    """A goal that ends before planning: ``status`` (a key of :data:`ERROR_NAMES` or
    ``invalid_input``) and a one-line message."""

    def __init__(self, status: str, message: str) -> None:
        super().__init__(message)
        self.status, self.message = status, message


@dataclass
class _Goal:
    """One action goal in flight: its handle, its request (once queued) and its answer."""

    handle: Any
    done: Future
    answered: threading.Event = field(default_factory=threading.Event)
    request: PlanRequest | None = None


class Nav2Server:
    """The Nav2 actions and service of one planner node (see the module docstring).

    Construction declares the Nav2 parameters (:mod:`.nav2_params`) and starts the tf
    buffer; :meth:`configure` reads the planner ids' configurations;
    :meth:`create_interfaces` creates the actions, the service and ``plan``;
    :meth:`shutdown` answers every goal in flight.
    """

    def __init__(self, node: Node, state: PlannerState, inputs: Inputs, requests: Requests,
                 outputs: Outputs) -> None:
        self.node, self.state, self.inputs = node, state, inputs
        self.requests, self.outputs = requests, outputs
        self.ids = declare_nav2_parameters(node)
        # tf2_ros where importable, else the own buffer over tf2_msgs (:mod:`.tf_buffer`).
        self.tf, self._tf_listener = make_tf_lookup(node)
        self._lock = threading.Lock()
        self._goals: dict[bytes, _Goal] = {}
        self._configs: dict[str, PlannerConfig] = {}
        self._configs_base: PlannerConfig | None = None
        self._planners: dict[str, Planner] = {}
        self._pub_plan = None
        #: The latest goals' hand-off times (``time.perf_counter()`` s): each goal's
        #: request's :attr:`~.request_worker.PlanRequest.stamps`, with the goal's arrival
        #: (``goal_ready``, ``goal_taken``, ``accepted``:
        #: :attr:`~.action_server.PromptActionServer.on_execute_task`), ``execute`` (the
        #: execute callback started), ``resumed`` (it resumed after the report),
        #: ``result_path``, ``plan_published``, ``answered`` (the goal's state set) and
        #: ``sent`` (rclpy sent the result); for the latency breakdown
        #: (``benchmarks/bench_nav2.py``).
        self.timings: collections.deque[dict[str, float]] = collections.deque(maxlen=64)
        #: The same goals' :attr:`~.request_worker.PlanRequest.cpu` (thread id, thread CPU
        #: time at each point), in the order of :attr:`timings`.
        self.cpu_timings: collections.deque[dict[str, tuple[int, float]]] = \
            collections.deque(maxlen=64)
        self._unsent: dict[int, PlanRequest] = {}
        self._wire: dict[Any, bool] = {}  # action Result type -> sent as CDR (:mod:`.wire`)
        self._tasks: dict[bytes, Task] = {}  # goal uuid -> its execute task, while it runs
        self._arrivals: dict[bytes, dict[str, tuple[float, tuple[int, float]]]] = {}
        inputs.map_listeners.append(self._prepare_planners)

    # ================================================================ parameters
    def _param(self, name: str) -> Any:
        return self.node.get_parameter(name).value

    def configure(self) -> None:
        """Read and validate the planner ids' configurations.

        Raises:
            ValueError: an id's overrides are invalid (every problem named).
        """
        configs = planner_configs(self.node, self.ids)
        with self.state.lock:
            base = self.state.config
        with self._lock:
            self._configs, self._configs_base, self._planners = configs, base, {}

    def _id_config(self, pid: str, base: PlannerConfig) -> PlannerConfig:
        """``pid``'s configuration over the base ``base`` (re-read when the node's planning
        parameters changed since)."""
        with self._lock:
            if self._configs_base is not base and self._configs_base != base:
                self._configs = planner_configs(self.node, self.ids)
                self._configs_base = base
            return self._configs[pid]

    def resolve_id(self, planner_id: str) -> str:
        """The configured id a goal's ``planner_id`` selects.

        Raises:
            _Refused: ``invalid_planner`` (the message lists the known ids).
        """
        pid = str(planner_id)
        if not pid and len(self.ids) == 1:
            return self.ids[0]
        if pid not in self.ids:
            known = ", ".join(self.ids)
            raise _Refused("invalid_planner", f"planner id '{pid}' is not one of the "
                           f"configured planner_ids: {known}")
        return pid

    def _planner_of(self, pid: str, base_planner: Planner, base: PlannerConfig
                    ) -> tuple[Planner, PlannerConfig]:
        """The planner and configuration ``pid`` plans with: the node's planner when the
        id's map preparation is the node's (same inflation / cost settings), else the id's
        own planner (prepared once per map)."""
        cfg = self._id_config(pid, base)
        if config_matches(base_planner.config, cfg):
            return base_planner, cfg
        with self._lock:
            planner = self._planners.get(pid)
            if planner is None or not config_matches(planner.config, cfg):
                planner = self._planners[pid] = Planner(cfg)
        return planner, cfg

    def _prepare_planners(self, grid: GridMap) -> None:
        """Map listener: prepare every id's own planner on a new map (not per goal)."""
        with self.state.lock:
            base_planner, base = self.state.planner, self.state.config
        if base_planner is None or not self._configs:
            return
        for pid in self.ids:
            try:
                planner, _cfg = self._planner_of(pid, base_planner, base)
                if planner is not base_planner:
                    planner.prepare(grid)
            except Exception as exc:  # never out of the map callback
                self.node.get_logger().error(f"planner id '{pid}': preparing the map failed: "
                                             f"{type(exc).__name__}: {exc}")

    # ================================================================ interfaces
    def create_interfaces(self, make_publisher: Callable[..., Any],
                          destroy_publisher: Callable[[Any], None]) -> list[tuple[Any, Any]]:
        """The two actions, ``is_path_valid`` and ``plan``; returns ``(destroy, object)``
        pairs (the actions' destroy answers their goals first)."""
        node = self.node
        self._pub_plan = make_publisher(Path, "plan", LATCHED_QOS, event_callbacks=output_events())
        group = ReentrantCallbackGroup()
        keep_s = float(self._param("action_server_result_timeout"))
        to_pose = PromptActionServer(node, ComputePathToPose, "compute_path_to_pose",
                                     execute_callback=self._execute_to_pose,
                                     goal_callback=self._accept_goal,
                                     cancel_callback=self._cancel_goal, callback_group=group,
                                     result_timeout=keep_s)
        through = PromptActionServer(node, ComputePathThroughPoses,
                                     "compute_path_through_poses",
                                     execute_callback=self._execute_through_poses,
                                     goal_callback=self._accept_goal,
                                     cancel_callback=self._cancel_goal, callback_group=group,
                                     result_timeout=keep_s)
        for server in (to_pose, through):
            server.on_result_sent, server.on_execute_task = self._result_sent, self._task_of
        # Results sent as CDR bytes where this rclpy and RMW take them (:mod:`.wire`).
        self._wire = {action.Result: wire.available(action)
                      for action in (ComputePathToPose, ComputePathThroughPoses)}
        if not all(self._wire.values()):
            node.get_logger().info("Nav2 results go through rclpy's message conversion (the "
                                   "CDR route's check did not pass here)")
        service = node.create_service(IsPathValid, "is_path_valid", self._on_is_path_valid,
                                      callback_group=MutuallyExclusiveCallbackGroup())
        return [(destroy_publisher, self._pub_plan), (self._destroy_action, to_pose),
                (self._destroy_action, through), (node.destroy_service, service)]

    def _destroy_action(self, server: ActionServer) -> None:
        self.shutdown()
        server.destroy()

    def shutdown(self, wait_s: float = SHUTDOWN_WAIT_S) -> None:
        """Cancel every goal in flight and wait (at most ``wait_s`` s) until each is
        answered (the executor must still spin; a deactivation or cleanup runs in one)."""
        with self._lock:
            goals = list(self._goals.values())
        for g in goals:
            if g.request is not None:
                g.request.cancel.set()
        deadline = time.monotonic() + wait_s
        for g in goals:
            g.answered.wait(max(0.0, deadline - time.monotonic()))

    # ================================================================ actions
    def _accept_goal(self, goal_request: Any) -> GoalResponse:
        """Goals are accepted while the node is active (as ``SimpleActionServer``)."""
        if not self.state.active:
            self.node.get_logger().warning(
                f"goal rejected: the planner is not active (lifecycle state "
                f"'{self.state.state_label}')")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _cancel_goal(self, handle: Any) -> CancelResponse:
        with self._lock:
            g = self._goals.get(bytes(handle.goal_id.uuid))
        if g is not None and g.request is not None:
            g.request.cancel.set()
        return CancelResponse.ACCEPT

    async def _execute_to_pose(self, handle: Any) -> Any:
        goal = handle.request
        return await self._execute(handle, ComputePathToPose.Result, "compute_path_to_pose",
                                   lambda rid: self._to_pose_request(rid, goal))

    async def _execute_through_poses(self, handle: Any) -> Any:
        goal = handle.request
        return await self._execute(handle, ComputePathThroughPoses.Result,
                                   "compute_path_through_poses",
                                   lambda rid: self._through_poses_request(rid, goal))

    async def _execute(self, handle: Any, result_type: Any, source: str,
                       build: Callable[[int], PlanRequest | None]) -> Any:
        """Queue the goal's request, wait (without holding an executor thread) for its
        report, and answer the goal from it (the reporting thread resumes this coroutine:
        :meth:`_resume`)."""
        received = self.node.get_clock().now()
        t_execute, cpu_execute = time.perf_counter(), thread_cpu()
        done = Future(executor=self.node.executor)  # completed by _resume
        key = bytes(handle.goal_id.uuid)
        g = _Goal(handle=handle, done=done)
        with self._lock:
            self._goals[key] = g
        try:
            rid = self.requests.new_id(on_done=lambda r: self._resume(key, done, r))
            try:
                req = build(rid)
            except _Refused as exc:
                self._report_refused(rid, source, exc.status, exc.message)
                req = None
            except Exception as exc:  # a message the conversions reject, ...
                self._report_refused(rid, source, "invalid_input",
                                     f"{type(exc).__name__}: {exc}" if not
                                     isinstance(exc, ValueError) else str(exc))
                req = None
            if req is not None:
                g.request = req
                if handle.is_cancel_requested or not self.state.active:
                    req.cancel.set()
                self.requests.submit(req)
            finished: PlanRequest = await done
            t_resumed, cpu_resumed = time.perf_counter(), thread_cpu()
            out = self._answer(handle, result_type, finished, received)
            with self._lock:
                arrival = self._arrivals.pop(key, {})
            for point, (at, cpu) in arrival.items():
                finished.stamp(point, at, cpu)
            finished.stamp("execute", t_execute, cpu_execute)
            finished.stamp("resumed", t_resumed, cpu_resumed)
            finished.stamp("answered")
            self._record(out, finished)
            return out
        except Exception as exc:  # never out of the executor: answer the goal
            self.node.get_logger().error(f"{source}: {type(exc).__name__}: {exc}")
            out = result_type()
            out.error_code = int(result_type.UNKNOWN)
            out.error_msg = f"internal error: {type(exc).__name__}: {exc}"
            handle.abort()
            return out
        finally:
            with self._lock:
                self._goals.pop(key, None)
                self._tasks.pop(key, None)
            g.answered.set()

    def _task_of(self, key: bytes, task: Task,
                 arrival: dict[str, tuple[float, tuple[int, float]]]) -> None:
        """A goal's execute task (:class:`~.action_server.PromptActionServer`), kept while
        it runs (finished ones go: the executor may have run one before it got here), and
        its arrival stamps, for :attr:`timings`."""
        with self._lock:
            self._tasks = {k: t for k, t in self._tasks.items() if not t.done()}
            if not task.done():
                self._tasks[key] = task
            self._arrivals[key] = arrival
            while len(self._arrivals) > self.timings.maxlen:
                self._arrivals.pop(next(iter(self._arrivals)))

    def _resume(self, key: bytes, done: Future, req: PlanRequest) -> None:
        """A goal's request was reported (on the worker thread, or wherever it ended):
        complete ``done`` and resume the goal's execute task right here, so the goal is
        answered and its result sent without waiting for an executor wake-up and a thread
        hand-off (after ``done``, the task runs to its end without another ``await``). A
        Task never runs twice at once: when another thread holds it (the executor resumes
        pending tasks on every wake-up, or this is the task itself refusing its goal), the
        call does nothing and the executor is woken to resume it."""
        done.set_result(req)
        with self._lock:
            task = self._tasks.get(key)
        resume(task, self.node.executor)

    def _record(self, result: Any, req: PlanRequest) -> None:
        """Keep a goal's hand-off times (:attr:`timings`, :attr:`cpu_timings`); ``sent``
        follows."""
        with self._lock:
            self.timings.append(req.stamps)
            self.cpu_timings.append(req.cpu)
            self._unsent[id(result)] = req
            while len(self._unsent) > self.timings.maxlen:  # results never requested
                self._unsent.pop(next(iter(self._unsent)))

    def _result_sent(self, result: Any) -> None:
        with self._lock:
            req = self._unsent.pop(id(result), None)
        if req is not None:
            req.stamp("sent")

    def _report_refused(self, rid: int, source: str, status: str, message: str) -> None:
        self.requests.report(PlanRequest(id=rid, source=source, start=_NAN3, goal=_NAN3,
                                         tolerance_m=0.0),
                             PlanResult(status=status, message=message))

    def _answer(self, handle: Any, result_type: Any, req: PlanRequest, received) -> Any:
        """The goal's terminal state and result from its request's report."""
        result = req.result if req.result is not None else PlanResult(
            status="invalid_input", message="the request ended without a result")
        path = None
        if result.ok:
            args = self.requests.smoothed_args(req) if self._wire.get(result_type) else None
            if args is not None:  # sent as CDR bytes (:mod:`.wire`), the same message
                out, path = wire.path_result(result_type, args), args
            else:
                out, path = result_type(), self.requests.smoothed_object(req)
                if path is not None:
                    out.path = path
        if path is not None:
            req.stamp("result_path")
            out.planning_time = (self.node.get_clock().now() - received).to_msg()
            try:
                if self._pub_plan is not None:
                    self._pub_plan.publish(req.smoothed_path)
            except Exception as exc:  # e.g. destroyed meanwhile: the goal is still answered
                self.node.get_logger().debug(f"plan not published: {exc}")
            req.stamp("plan_published")
            handle.succeed()
            return out
        out = result_type()
        if result.status == "cancelled" and handle.is_cancel_requested:
            out.error_msg = "canceled by the client"
            handle.canceled()
            return out
        message = " ".join((result.message or result.status).split())
        if result.status == "cancelled" and req.superseded_by is not None:
            out.error_code = int(result_type.NONE)  # as planner_server's preemption
            out.error_msg = f"superseded by a newer request ({req.superseded_by}): {message}"
        else:
            out.error_code = error_code(result_type, result.status)
            out.error_msg = f"{result.status}: {message}"
        handle.abort()
        return out

    # ================================================================ requests
    def _require_map(self) -> GridMap:
        with self.state.lock:
            grid = self.state.grid
        if grid is None:
            raise _Refused("invalid_input",
                           f"no map received yet on '{self._param('map_topic')}'")
        frame = str(self._param("global_frame"))
        if grid.frame_id != frame:
            raise _Refused("invalid_input", f"the map is in frame '{grid.frame_id}', not "
                           f"global_frame '{frame}'")
        return grid

    def _pose_in_global(self, stamped: Any, what: str) -> tuple[float, float, float]:
        """``(x, y, yaw)`` of a ``PoseStamped`` in ``global_frame`` (m, rad).

        Raises:
            _Refused: ``tf_error`` (no or stale transform, empty frame) or
                ``invalid_input`` (NaN/inf, zero quaternion).
        """
        try:
            local = msgs.pose_to_xyyaw(stamped.pose)
            quat = msgs.normalized_quaternion(stamped.pose.orientation)
        except msgs.PoseError as exc:
            raise _Refused("invalid_input", f"{what}: {exc}") from None
        frame, target = stamped.header.frame_id, str(self._param("global_frame"))
        if frame == target:
            return local
        if not frame:
            raise _Refused("tf_error", f"{what} has an empty frame_id")
        stamp_ns = msgs.time_to_ns(stamped.header.stamp)
        p = stamped.pose.position
        try:
            return self.tf.transform_pose(target, frame, (float(p.x), float(p.y), float(p.z)),
                                          quat, stamp_ns * 1e-9 if stamp_ns > 0 else None,
                                          float(self._param("transform_tolerance")))
        except TfError as exc:
            raise _Refused("tf_error", f"{what}: no transform '{target}' <- '{frame}': "
                           f"{exc}") from None

    def _robot_pose(self) -> tuple[float, float, float]:
        """The robot's pose in ``global_frame``: the latest transform, within the tolerance.

        Raises:
            _Refused: ``tf_error``.
        """
        target, base = str(self._param("global_frame")), str(self._param("robot_base_frame"))
        try:
            return self.tf.lookup(target, base, None, float(self._param("transform_tolerance")))
        except TfError as exc:
            raise _Refused("tf_error", f"no robot pose: transform '{target}' <- '{base}': "
                           f"{exc}") from None

    def _start(self, goal: Any) -> tuple[float, float, float]:
        if goal.use_start:
            return self._pose_in_global(goal.start, "start")
        return self._robot_pose()

    def _plan_with(self, pid: str, through: list[tuple[float, float, float]] | None
                   ) -> Callable[[GridMap, Planner, PlannerConfig, PlanRequest], PlanResult]:
        """The worker's plan call for id ``pid`` (resolved on the map and base settings of
        the moment, so a re-plan after a change uses the new ones)."""
        def plan(grid: GridMap, planner: Planner, base: PlannerConfig,
                 req: PlanRequest) -> PlanResult:
            p, cfg = self._planner_of(pid, planner, base)
            if through is None:
                return p.plan(grid, req.start, req.goal, cancel=req.cancel,
                              tolerance_m=req.tolerance_m, config=cfg)
            return p.plan_through(grid, req.start, through, cancel=req.cancel,
                                  tolerance_m=req.tolerance_m, config=cfg)
        return plan

    def _checked(self, rid: int, source: str, pid: str, start, goal, through=None
                 ) -> PlanRequest | None:
        with self.state.lock:
            base_planner, base = self.state.planner, self.state.config
        if base_planner is None:
            raise _Refused("invalid_input", "the planner is unconfigured")
        planner, cfg = self._planner_of(pid, base_planner, base)
        return self.requests.checked_request(
            rid, source, start, goal, cfg.tolerance_m, planner=planner,
            precheck=through is None, plan=self._plan_with(pid, through))

    def _to_pose_request(self, rid: int, goal: Any) -> PlanRequest | None:
        pid = self.resolve_id(goal.planner_id)
        self._require_map()
        start = self._start(goal)
        target = self._pose_in_global(goal.goal, "goal")
        return self._checked(rid, "compute_path_to_pose", pid, start, target)

    def _through_poses_request(self, rid: int, goal: Any) -> PlanRequest | None:
        n = len(goal.goals)
        if n == 0:
            raise _Refused("no_viapoints", "no viapoints given: goals is empty")
        if n > MAX_VIAPOINTS:
            raise _Refused("invalid_input", f"{n} goals, more than the {MAX_VIAPOINTS} one "
                           "goal may hold")
        pid = self.resolve_id(goal.planner_id)
        self._require_map()
        start = self._start(goal)
        poses = [self._pose_in_global(g, f"goal {i + 1} of {n}")
                 for i, g in enumerate(goal.goals)]
        return self._checked(rid, "compute_path_through_poses", pid, start, poses[-1],
                             through=poses)

    # ================================================================ is_path_valid
    def _on_is_path_valid(self, request: Any, response: Any) -> Any:
        t0 = time.perf_counter()
        response.is_valid = False
        log = self.node.get_logger()
        try:
            poses = request.path.poses
            n = len(poses)
            if n == 0:
                log.warning("is_path_valid: an empty path is invalid")
                return response
            if not self.state.active:
                log.warning(f"is_path_valid: the planner is not active (lifecycle state "
                            f"'{self.state.state_label}'): answering invalid")
                return response
            with self.state.lock:
                grid, base_planner, base = self.state.grid, self.state.planner, self.state.config
            if grid is None or base_planner is None:
                log.warning("is_path_valid: no map received yet: answering invalid")
                return response
            xy = np.fromiter((c for ps in poses for c in (ps.pose.position.x,
                                                            ps.pose.position.y)),
                             dtype=float, count=2 * n).reshape(n, 2)
            frame, target = request.path.header.frame_id, str(self._param("global_frame"))
            if frame and frame != target:
                t = self.tf.lookup(target, frame, None, float(self._param("transform_tolerance")))
                c, s = math.cos(t[2]), math.sin(t[2])
                xy = np.column_stack((t[0] + c * xy[:, 0] - s * xy[:, 1],
                                      t[1] + s * xy[:, 0] + c * xy[:, 1]))
            try:
                rx, ry, _ = self._robot_pose()
                first = closest_index(xy, (rx, ry))
            except _Refused:
                first = 0
            planner, _cfg = self._planner_of(self.ids[0], base_planner, base)
            blocked = planner.prepare(grid).blocked
            bad = invalid_poses(grid, blocked, xy, first)
            response.is_valid = len(bad) == 0
            response.invalid_pose_indices = array.array(
                "i", bad[:MAX_REPORTED_INDICES].astype(np.int32).tobytes())
            if len(bad):
                log.info(f"is_path_valid: {len(bad)} of {n - first} poses from pose {first} "
                         f"are blocked or outside the map (first {int(bad[0])}), "
                         f"{(time.perf_counter() - t0) * 1e3:.1f} ms")
        except TfError as exc:
            log.error(f"is_path_valid: path frame '{request.path.header.frame_id}': {exc}")
        except Exception as exc:  # never out of a callback
            log.error(f"is_path_valid failed: {type(exc).__name__}: {exc}")
        return response


__all__ = ["ERROR_NAMES", "MAX_VIAPOINTS", "NAV2_MSGS_ERROR", "Nav2Server", "error_code"]
