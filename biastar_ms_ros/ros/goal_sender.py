"""Goal sender (console script ``goal_sender``): start + goals in, plan summary out.

Publishes a start on ``initialpose`` (``geometry_msgs/PoseWithCovarianceStamped``)
and then one goal after the other on ``goal_pose`` (``geometry_msgs/PoseStamped``),
all in the map frame. After each goal it waits for the planner's diagnostics
about that goal and, when the plan succeeded, for the ``plan/smoothed`` path
(and ``plan/raw`` / ``plan/critical``) with the same stamp, then prints a
one-line summary. Exit status 0 when every goal was planned, 1 otherwise.

Poses come from parameters or from arguments (arguments win)::

    ros2 run biastar_ms_ros goal_sender --ros-args -p start:="[0.35, 0.35, 0.0]" \\
        -p goals:="[7.65, 7.65, 0.0, 1.0, 7.0, 3.14]"
    ros2 run biastar_ms_ros goal_sender --start 0.35 0.35 0 --goal 7.65 7.65 0 --goal 1 7 3.14

``goals`` is a flat list of ``x, y, yaw`` triples (metres, radians).
"""
from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass, field
from typing import Any, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Path
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.task import Future
from rclpy.utilities import remove_ros_args
from visualization_msgs.msg import MarkerArray

from biastar_ms_ros.ros import messages as conv
from biastar_ms_ros.ros.qos import LATCHED_QOS, POSE_QOS
from biastar_ms_ros.ros.entry import run_node

Pose3 = tuple[float, float, float]


@dataclass
class GoalOutcome:
    """What the planner answered for one goal."""

    goal: Pose3
    status: str = "no_answer"
    message: str = ""
    values: dict[str, str] = field(default_factory=dict)
    raw: Path | None = None
    critical: Path | None = None
    smoothed: Path | None = None
    markers: MarkerArray | None = None

    @property
    def ok(self) -> bool:
        return self.status == "ok" and self.smoothed is not None

    def summary(self) -> str:
        v = self.values
        if self.status != "ok":
            return f"goal ({self.goal[0]:.2f}, {self.goal[1]:.2f}): {self.status}: {self.message}"

        def num(key: str, fmt: str = ".2f") -> str:
            try:
                return format(float(v[key]), fmt)
            except (KeyError, ValueError):
                return "?"
        return (f"goal ({self.goal[0]:.2f}, {self.goal[1]:.2f}): ok"
                f" | nodes raw {v.get('raw_nodes', '?')} critical {v.get('critical_nodes', '?')}"
                f" smoothed {v.get('smoothed_points', '?')}"
                f" | length m raw {num('raw_length_m')} critical {num('critical_length_m')}"
                f" smoothed {num('smoothed_length_m')} | expanded {v.get('expanded', '?')}"
                f" | ms search {num('time_search_ms', '.1f')}"
                f" critical {num('time_critical_ms', '.1f')}"
                f" smooth {num('time_smooth_ms', '.1f')} total {num('time_total_ms', '.1f')}"
                f" | duration {num('duration_s', '.1f')} s"
                + (f" | fallback {v['smoother_fallback']}" if v.get("smoother_fallback") else ""))


def _triples(values: Sequence[float], what: str) -> list[Pose3]:
    vals = [float(v) for v in values]
    if len(vals) % 3:
        raise ValueError(f"{what} must be x, y, yaw triples, got {len(vals)} numbers")
    out = [(vals[i], vals[i + 1], vals[i + 2]) for i in range(0, len(vals), 3)]
    if not all(math.isfinite(c) for p in out for c in p):
        raise ValueError(f"{what} must be finite")
    return out


def _parse_list(text: str) -> list[float]:
    """Parse ``"[1, 2, 3]"`` style text (as stored in the planner's diagnostics)."""
    text = text.strip().strip("[]")
    return [float(t) for t in text.split(",") if t.strip()] if text else []


class GoalSender(Node):
    """Sends a start and goals to the planner and collects its answers."""

    def __init__(self, start: Pose3 | None = None, goals: Sequence[Pose3] | None = None,
                 node_name: str = "goal_sender", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.declare_parameter("start", None, ParameterDescriptor(
            description="start [x, y, yaw] published on initialpose; unset = publish none "
                        "(the planner's current start is used)", dynamic_typing=True))
        self.declare_parameter("goals", None, ParameterDescriptor(
            description="flat list of goal x, y, yaw triples (metres, radians)",
            dynamic_typing=True))
        self.declare_parameter("frame_id", "map", ParameterDescriptor(
            description="frame of the start and goals"))
        self.declare_parameter("timeout", 60.0, ParameterDescriptor(
            description="seconds to wait for each answer"))
        self.declare_parameter("discovery_timeout", 10.0, ParameterDescriptor(
            description="seconds to wait for the planner to appear"))
        if start is None:
            p = list(self.get_parameter("start").value or [])
            start = _triples(p, "start")[0] if p else None
        if goals is None:
            p = list(self.get_parameter("goals").value or [])
            goals = _triples(p, "goals")
        self.start: Pose3 | None = start
        self.goals: list[Pose3] = [tuple(map(float, g)) for g in goals]  # type: ignore[misc]
        self.frame = str(self.get_parameter("frame_id").value)
        self.timeout = float(self.get_parameter("timeout").value)
        self.discovery_timeout = float(self.get_parameter("discovery_timeout").value)
        self.outcomes: list[GoalOutcome] = []
        self.done = Future()

        self._init_pub = self.create_publisher(PoseWithCovarianceStamped, "initialpose", POSE_QOS)
        self._goal_pub = self.create_publisher(PoseStamped, "goal_pose", POSE_QOS)
        self._paths: dict[str, dict[str, Path]] = {"raw": {}, "critical": {}, "smoothed": {}}
        self._markers: dict[str, MarkerArray] = {}
        for key in self._paths:
            self.create_subscription(Path, f"plan/{key}", self._path_cb(key), LATCHED_QOS)
        self.create_subscription(MarkerArray, "plan/markers", self._on_markers, LATCHED_QOS)
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 50)

        self._state = "discover"
        self._t_state = time.monotonic()
        self._index = 0
        self._current: GoalOutcome | None = None
        self._retries = 0
        self._timer = self.create_timer(0.05, self._step)
        if not self.goals:
            self.get_logger().error("no goals given (parameter 'goals' or --goal x y yaw)")
            self._finish()

    # ------------------------------------------------------------------ callbacks
    def _path_cb(self, key: str):
        def cb(msg: Path) -> None:
            self._paths[key][conv.stamp_key(msg.header.stamp)] = msg
        return cb

    def _on_markers(self, msg: MarkerArray) -> None:
        if msg.markers:
            self._markers[conv.stamp_key(msg.markers[0].header.stamp)] = msg

    def _on_diag(self, msg: DiagnosticArray) -> None:
        cur = self._current
        if cur is None or self._state != "wait_answer":
            return
        for st in msg.status:
            if not st.name.endswith(": plan"):
                continue
            values = {kv.key: kv.value for kv in st.values}
            if values.get("source") != "goal_pose" or not self._is_our_goal(values, cur.goal):
                continue
            cur.status, cur.message, cur.values = st.message, values.get("message", ""), values
            self._set_state("wait_paths")

    @staticmethod
    def _is_our_goal(values: dict[str, str], goal: Pose3) -> bool:
        try:
            g = _parse_list(values.get("goal", ""))
        except ValueError:
            return False
        if len(g) < 2 or any(math.isnan(v) for v in g[:2]):
            # A request rejected before planning: the planner could not read the goal;
            # it is ours when it names no goal at all and arrived while we wait.
            return True
        return math.hypot(g[0] - goal[0], g[1] - goal[1]) < 1e-4

    # ------------------------------------------------------------------ state machine
    def _set_state(self, state: str) -> None:
        self._state, self._t_state = state, time.monotonic()

    def _elapsed(self) -> float:
        return time.monotonic() - self._t_state

    def _step(self) -> None:
        try:
            self._step_inner()
        except Exception as exc:  # never out of a callback
            self.get_logger().error(f"goal sender failed: {type(exc).__name__}: {exc}")
            self._finish()

    def _step_inner(self) -> None:
        if self.done.done():
            return
        if self._state == "discover":
            ready = (self._goal_pub.get_subscription_count() > 0
                     and (self.start is None or self._init_pub.get_subscription_count() > 0))
            if ready:
                self._send_start()
            elif self._elapsed() > self.discovery_timeout:
                self.get_logger().error(
                    f"no planner subscribed to '{self._goal_pub.topic_name}' after "
                    f"{self.discovery_timeout} s")
                self._finish()
        elif self._state == "start_sent":
            if self._elapsed() > 0.3:  # the start must arrive before the goal
                self._send_goal()
        elif self._state == "wait_answer":
            if self._elapsed() > self.timeout:
                self._current.message = f"no answer within {self.timeout} s"
                self._next_goal()
        elif self._state == "wait_paths":
            cur = self._current
            if cur.status != "ok":
                retry = cur.status == "invalid_input" and (
                    "no map" in cur.message or "no start" in cur.message)
                if retry and self._retries < 20:  # the planner is still getting ready
                    self._retries += 1
                    self.get_logger().info(f"planner not ready ({cur.message}); retrying")
                    self._send_start()
                    return
                self._next_goal()
                return
            stamp = cur.values.get("plan_stamp", "")
            if all(stamp in self._paths[k] for k in self._paths):
                cur.raw = self._paths["raw"][stamp]
                cur.critical = self._paths["critical"][stamp]
                cur.smoothed = self._paths["smoothed"][stamp]
                cur.markers = self._markers.get(stamp)
                if cur.markers is None and self._elapsed() < 1.0:
                    return  # markers are on their way
                self._next_goal()
            elif self._elapsed() > self.timeout:
                cur.status, cur.message = "no_answer", "diagnostics said ok but no path arrived"
                self._next_goal()

    def _send_start(self) -> None:
        if self.start is not None:
            msg = PoseWithCovarianceStamped()
            msg.header.frame_id = self.frame
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.pose.pose = conv.xyyaw_to_pose(*self.start)
            self._init_pub.publish(msg)
            self.get_logger().info(f"start ({self.start[0]:.3f}, {self.start[1]:.3f}, "
                                   f"{self.start[2]:.3f}) on '{self._init_pub.topic_name}'")
        self._set_state("start_sent")

    def _send_goal(self) -> None:
        goal = self.goals[self._index]
        if self._current is None or self._current.goal is not goal:
            self._current = GoalOutcome(goal=goal)
        msg = PoseStamped()
        msg.header.frame_id = self.frame
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.pose = conv.xyyaw_to_pose(*goal)
        self._set_state("wait_answer")
        self._goal_pub.publish(msg)
        self.get_logger().info(f"goal {self._index + 1}/{len(self.goals)} ({goal[0]:.3f}, "
                               f"{goal[1]:.3f}, {goal[2]:.3f}) on '{self._goal_pub.topic_name}'")

    def _next_goal(self) -> None:
        cur = self._current
        self.outcomes.append(cur)
        log = self.get_logger()
        if cur.ok:
            log.info(cur.summary())
        else:
            log.error(cur.summary())
        self._index += 1
        self._current, self._retries = None, 0
        if self._index >= len(self.goals):
            self._finish()
        else:
            self._send_goal()

    def _finish(self) -> None:
        self._set_state("done")
        if not self.done.done():
            self.done.set_result(all(o.ok for o in self.outcomes) and
                                 len(self.outcomes) == len(self.goals) and bool(self.goals))


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="goal_sender", description=__doc__.split("\n\n")[0])
    parser.add_argument("--start", nargs=3, type=float, metavar=("X", "Y", "YAW"),
                        help="start pose (metres, radians, map frame)")
    parser.add_argument("--goal", nargs=3, type=float, action="append", metavar=("X", "Y", "YAW"),
                        help="a goal pose; repeat for several goals")
    return parser.parse_args(list(argv) if argv is not None else None)


def main(args: list[str] | None = None) -> int:
    """``ros2 run biastar_ms_ros goal_sender [--start X Y YAW] [--goal X Y YAW ...]``."""
    import sys

    argv = sys.argv if args is None else args
    opts = parse_args(remove_ros_args(args=argv)[1:])

    def until_done(node: GoalSender, executor) -> int:
        executor.spin_until_future_complete(node.done)
        print(f"goal_sender: {sum(o.ok for o in node.outcomes)}/{len(node.goals)} goals planned")
        for o in node.outcomes:
            print("  " + o.summary())
        return 0 if node.done.result() else 1

    def make() -> GoalSender:
        return GoalSender(start=tuple(opts.start) if opts.start else None,
                          goals=[tuple(g) for g in opts.goal] if opts.goal else None)

    code = run_node(argv, make, SingleThreadedExecutor, "goal_sender", (ValueError,),
                    until=until_done)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
