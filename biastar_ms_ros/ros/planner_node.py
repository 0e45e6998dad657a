"""The BiA*-MS planner node (console script ``planner``).

Inputs (:mod:`.inputs`; all poses must be in the map frame): the map or costmap on
``map_topic`` and the start (``initialpose``, ``start_pose``, odometry or the ``start``
parameter). Requests (:mod:`.requests`): goals on ``goal_topic`` and the ``plan_path``
service (``nav_msgs/srv/GetPlan``). Outputs (:mod:`.outputs`, map frame, stamped with the
time the plan was finished): ``plan/raw``, ``plan/critical``, ``plan/smoothed``
(``nav_msgs/Path``, latched; the smoothed poses are stamped ``stamp + t``),
``plan/trajectory`` (``trajectory_msgs/MultiDOFJointTrajectory``, latched),
``plan/markers`` (``visualization_msgs/MarkerArray``, latched) and ``/diagnostics`` after
every request and every map / start message that was rejected.

Behaviour: planning runs in one worker thread (:mod:`.request_worker`), so the executor
keeps serving map / pose / parameter callbacks. A new request (goal or service call)
cancels the plan in progress and any request still waiting; only the newest request's
result is published. Messages that are rejected before planning (wrong frame, NaN/inf,
zero quaternion, no start, no map) do not cancel anything. Failures never raise out of a
callback: one log line plus diagnostics, and the node serves the next request.

Quaternions: a non-normalised quaternion is normalised (its yaw is unchanged); a
zero-length or non-finite one is rejected. In ``plan_path`` an empty
``start.header.frame_id`` means "use the node's current start".

Code: this module is the wiring (:class:`PlannerWiring`, shared with the managed node)
and the node; the parameters are one table (:mod:`.parameters`), the QoS profiles are
:mod:`.qos`. The process-wide GIL switch interval is set by :func:`main`, not by the node.
"""
from __future__ import annotations

from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.exceptions import ParameterException
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.planner import (PlannerConfig, Planner, config_matches,
                                             describe_algorithm)
from biastar_ms_ros.ros.entry import GIL_SWITCH_INTERVAL_S, run_main, warm_pipelines
from biastar_ms_ros.ros.inputs import Inputs
from biastar_ms_ros.ros.nav2_server import NAV2_MSGS_ERROR, Nav2Server
from biastar_ms_ros.ros.outputs import OUTPUT_TOPICS, Outputs
from biastar_ms_ros.ros.parameters import (ParameterGuard, declare_parameters,
                                           describe_change, parameter_table,
                                           parameter_values, parse_start_parameter, problems,
                                           config_from)
from biastar_ms_ros.ros.qos import LATCHED_QOS, POSE_QOS
from biastar_ms_ros.ros.request_worker import PlanRequest, RequestWorker
from biastar_ms_ros.ros.requests import MAX_REPLANS, Requests
from biastar_ms_ros.ros.state import PlannerState

_ERROR = DiagnosticStatus.ERROR

#: Executor threads of the planner's entry points: at least one per callback group that may
#: run at once (default: parameters and lifecycle; map; poses and goals; plan_path).
EXECUTOR_THREADS = 4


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


#: Seconds cleanup waits for the cancelled requests and plan_path calls to be answered.
CLEANUP_WAIT_S = 5.0

class PlannerWiring:
    """What both planner nodes (``planner`` and ``managed_planner``) share: the state
    (:mod:`.state`), the inputs (:mod:`.inputs`), the requests (:mod:`.requests`), the
    outputs (:mod:`.outputs`) and the parameter callbacks.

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
        self.state = PlannerState()
        self.outputs = Outputs(node)
        self.inputs = Inputs(node, self.state, self.outputs.diagnose)
        self.requests = Requests(node, self.state, self.inputs, self.outputs)
        # Nav2's planner-server interface (actions, is_path_valid), where nav2_msgs exists.
        self.nav2: Nav2Server | None = None
        if NAV2_MSGS_ERROR:
            node.get_logger().warning(f"the Nav2 interface (compute_path_to_pose, ...) is not "
                                      f"available: nav2_msgs cannot be imported "
                                      f"({NAV2_MSGS_ERROR}); run scripts/env.sh")
        else:
            try:
                self.nav2 = Nav2Server(node, self.state, self.inputs, self.requests,
                                       self.outputs)
            except ImportError as exc:  # neither tf2_ros nor tf2_msgs
                node.get_logger().warning(f"the Nav2 interface is not available: no tf "
                                          f"({exc}); run scripts/env.sh")
        self.guard = ParameterGuard(node, self._reject_parameters, self._apply_config,
                                    enforce=self.configured)
        self._interfaces: list[tuple[Any, Any]] = []

    # ================================================================ lifecycle
    @property
    def active(self) -> bool:
        """Whether requests are planned (else they end ``inactive``)."""
        return self.state.active

    @active.setter
    def active(self, value: bool) -> None:
        self.state.active = bool(value)

    @property
    def state_label(self) -> str:
        """The lifecycle state named in the ``inactive`` message."""
        return self.state.state_label

    @state_label.setter
    def state_label(self, value: str) -> None:
        self.state.state_label = value

    @property
    def worker(self) -> RequestWorker:
        """The request worker (queue, preemption, cancellation)."""
        return self.requests.worker

    def configure(self, config: PlannerConfig) -> None:
        """Take a validated configuration (a fresh planner: no map prepared yet) and the
        Nav2 planner ids' configurations.

        Raises:
            ValueError: a planner id's overrides are invalid (nothing is configured).
        """
        configs = [config]
        if self.nav2 is not None:
            from biastar_ms_ros.ros.nav2_params import planner_configs
            # raises before anything changes
            configs += planner_configs(self.node, self.nav2.ids).values()
        self.state.configure(config)
        if self.nav2 is not None:
            self.nav2.configure()
        warm_pipelines(self.node, configs)  # before the node says ready

    def configured(self) -> bool:
        """Whether :meth:`configure` ran (and :meth:`cleanup` did not since)."""
        return self.state.configured()

    def deactivate(self) -> None:
        """Stop planning: cancel the requests (each is answered) and wait for the Nav2
        goals in flight to be answered."""
        self.active = False
        self.worker.cancel_all()
        if self.nav2 is not None:
            self.nav2.shutdown()

    def cleanup(self) -> None:
        """Back to unconfigured: cancel requests, destroy the interfaces, drop the map, the
        start and the planner's caches."""
        self.deactivate()
        # Every request and plan_path call is answered before the service goes (issue 25
        # item 1: a call running during cleanup got no response): a cancelled plan stops
        # within its cancellation latency.
        self.worker.wait_idle(CLEANUP_WAIT_S)
        self.requests.wait_calls(CLEANUP_WAIT_S)
        self.destroy_interfaces()
        self.state.clear()

    def shutdown(self) -> None:
        """Answer the Nav2 goals in flight, then stop the worker (cancels what runs and
        waits for it)."""
        self.active = False
        if self.nav2 is not None:
            self.worker.cancel_all()
            self.nav2.shutdown()
        self.worker.stop()

    # ================================================================ accessors
    @property
    def grid(self) -> GridMap | None:
        """The map requests are planned on (None before the first valid map)."""
        with self.state.lock:
            return self.state.grid

    @property
    def config(self) -> PlannerConfig:
        """The planner configuration the parameters set now."""
        with self.state.lock:
            return self.state.config

    def map_frame(self) -> str:
        """The frame everything must be in: ``map_frame``, or the map's when it is empty."""
        return self.inputs.map_frame()

    def current_start(self) -> tuple[tuple[float, float, float] | None, str]:
        """The start the next plan would use and where it came from."""
        return self.inputs.current_start()

    def diagnose(self, component: str, level: bytes, status: str, message: str,
                 values: dict[str, Any]) -> None:
        """One ``/diagnostics`` message (:meth:`.outputs.Outputs.diagnose`)."""
        self.outputs.diagnose(component, level, status, message, values)

    # ================================================================ interfaces
    def create_interfaces(self, make_publisher=None, destroy_publisher=None) -> None:
        """Create the output publishers, the input subscriptions and ``plan_path``."""
        node = self.node
        make_publisher = make_publisher or node.create_publisher
        destroy_publisher = destroy_publisher or node.destroy_publisher
        pubs = self.outputs.create_publishers(make_publisher)
        # Inputs: the map in its own group (conversion + inflation), poses serialised.
        map_group = MutuallyExclusiveCallbackGroup()
        pose_group = MutuallyExclusiveCallbackGroup()
        # plan_path waits for its result in the callback: one call at a time (its own
        # mutually exclusive group), so waiting calls hold one executor thread, never all of
        # them; with EXECUTOR_THREADS >= the number of groups, parameters (the node's default
        # group), maps and poses always find a thread. Further calls queue in DDS.
        service_group = MutuallyExclusiveCallbackGroup()
        subs = self.inputs.create_subscriptions(map_group, pose_group)
        goal_subs, service = self.requests.create_interfaces(pose_group, service_group)
        subs += goal_subs
        self._interfaces = [(destroy_publisher, x) for x in pubs] + \
            [(node.destroy_subscription, x) for x in subs] + [(node.destroy_service, service)]
        if self.nav2 is not None:
            self._interfaces += self.nav2.create_interfaces(make_publisher, destroy_publisher)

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
        state = self.state
        try:
            with state.lock:
                old_planner, grid = state.planner, state.grid
            if old_planner is None:  # unconfigured: configure reads the parameters
                return
            if config_matches(old_planner.config, cfg):
                planner = old_planner  # same inflation: keep the prepared map
            else:
                planner = Planner(cfg)
                if grid is not None:
                    planner.prepare(grid)
            with state.lock:
                state.planner, state.config = planner, cfg
            self.node.get_logger().info(f"planner parameters updated: {describe_change(params)}")
        except Exception as exc:  # never out of a callback
            self.node.get_logger().error(
                f"applying parameters failed: {type(exc).__name__}: {exc}")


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


def make_executor(context: Any = None) -> MultiThreadedExecutor:
    """The entry points' executor (:data:`EXECUTOR_THREADS` threads; ``context``: rclpy's
    default context when None)."""
    return MultiThreadedExecutor(num_threads=EXECUTOR_THREADS, context=context)


def main(args: list[str] | None = None) -> int:
    """``ros2 run biastar_ms_ros planner [--ros-args ...]``."""
    return run_main(args, "planner", "BiA*-MS global planner node. Parameters: see "
                    "config/planner.yaml; e.g. --ros-args --params-file config/planner.yaml "
                    "-p robot_radius:=0.2", PlannerNode, make_executor,
                    (ValueError, ParameterException), switch_interval_s=GIL_SWITCH_INTERVAL_S)


__all__ = ["EXECUTOR_THREADS", "LATCHED_QOS", "MAX_REPLANS", "OUTPUT_TOPICS", "POSE_QOS",
           "PlanRequest", "PlannerNode", "PlannerWiring", "checked_config", "main",
           "parameter_table", "parse_start_parameter"]


if __name__ == "__main__":
    raise SystemExit(main())
