"""Nav2's planner-server interface of the planner nodes, driven as Nav2's behaviour tree
drives it: ``compute_path_to_pose`` / ``compute_path_through_poses`` action clients, the
``is_path_valid`` client, and tf published by the test (``map`` -> ``odom`` static,
``odom`` -> ``base_link`` dynamic) on ``/tf_static`` and ``/tf``. In-process executor, no
launch_testing.
"""
from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

nav2_action = pytest.importorskip(
    "nav2_msgs.action", reason="nav2_msgs is not built here (scripts/env.sh builds it into "
    ".venv where a C compiler and the Python headers exist)")
tf2_msg = pytest.importorskip("tf2_msgs.msg", reason="tf2_msgs is not built here (scripts/env.sh)")

from action_msgs.msg import GoalStatus  # noqa: E402
from geometry_msgs.msg import PoseStamped, TransformStamped  # noqa: E402
from lifecycle_msgs.msg import Transition  # noqa: E402
from nav_msgs.msg import Path  # noqa: E402
from nav2_msgs.srv import IsPathValid  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from trajectory_msgs.msg import MultiDOFJointTrajectory  # noqa: E402

from biastar_ms_ros.planning.grid import GridMap  # noqa: E402
from biastar_ms_ros.planning.planner import Planner  # noqa: E402
from biastar_ms_ros.ros import messages as conv  # noqa: E402
from biastar_ms_ros.ros.managed_planner import ManagedPlannerNode  # noqa: E402
from biastar_ms_ros.ros.nav2_server import ERROR_NAMES, MAX_VIAPOINTS  # noqa: E402
from biastar_ms_ros.ros.planner_node import PlannerNode  # noqa: E402
from biastar_ms_ros.ros.qos import LATCHED_QOS  # noqa: E402
from test_planner_node import RADIUS, RES, Harness, cell_xy, room_map  # noqa: E402
from test_robustness import hold_first_plan, hold_first_plan_until_cancelled  # noqa: E402

ToPose = nav2_action.ComputePathToPose
Through = nav2_action.ComputePathThroughPoses
TFMessage = tf2_msg.TFMessage

def compose(transform, pose):
    """``transform * pose`` in the plane: ``pose`` (x, y, yaw) of a child frame in the parent,
    given the child frame's pose ``transform`` in the parent."""
    tx, ty, tyaw = transform
    x, y, yaw = pose
    c, s = math.cos(tyaw), math.sin(tyaw)
    return (tx + c * x - s * y, ty + s * x + c * y,
            math.atan2(math.sin(tyaw + yaw), math.cos(tyaw + yaw)))


def inverse(t):
    """The inverse of a planar transform ``(x, y, yaw)``."""
    c, s = math.cos(t[2]), math.sin(t[2])
    return (-(c * t[0] + s * t[1]), -(-s * t[0] + c * t[1]), -t[2])


#: map -> odom (static) and odom -> base_link (dynamic) of the tests: (x, y, yaw); the
#: robot stands at ROBOT in the map (a free cell near START).
MAP_ODOM = (0.3, -0.2, 0.25)
ROBOT = (-0.55, -1.55, 0.1)
ODOM_BASE = compose(inverse(MAP_ODOM), ROBOT)
STATIC_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


def pose_stamped(x: float, y: float, yaw: float = 0.0, frame: str = "map") -> PoseStamped:
    ps = PoseStamped()
    ps.header.frame_id = frame
    ps.pose = conv.xyyaw_to_pose(x, y, yaw)
    return ps


def transform(parent: str, child: str, xyyaw, stamp) -> TransformStamped:
    t = TransformStamped()
    t.header.frame_id, t.child_frame_id = parent, child
    t.header.stamp = stamp
    t.transform.translation.x, t.transform.translation.y = xyyaw[0], xyyaw[1]
    t.transform.rotation = conv.quaternion_from_yaw(xyyaw[2])
    return t


class Nav2Client:
    """What Nav2's planner BT nodes do: action goals, cancels, is_path_valid; plus tf."""

    def __init__(self, h: Harness):
        self.h = h
        n = h.node
        self.to_pose = ActionClient(n, ToPose, "compute_path_to_pose")
        self.through = ActionClient(n, Through, "compute_path_through_poses")
        self.valid = n.create_client(IsPathValid, "is_path_valid")
        self.plans: list[Path] = []
        self.trajectories: list[MultiDOFJointTrajectory] = []
        n.create_subscription(Path, "plan", self.plans.append, LATCHED_QOS)
        n.create_subscription(MultiDOFJointTrajectory, "plan/trajectory",
                              self.trajectories.append, LATCHED_QOS)
        self.tf_pub = n.create_publisher(TFMessage, "/tf", 50)
        self.tf_static_pub = n.create_publisher(TFMessage, "/tf_static", STATIC_QOS)
        self._tf_timer = None
        assert h.spin(lambda: self.to_pose.server_is_ready() and self.through.server_is_ready()
                      and self.valid.service_is_ready(), 5.0), "Nav2 interface not found"

    def publish_tf(self, robot=ROBOT) -> None:
        """``map`` -> ``odom`` once (static) and ``odom`` -> ``base_link`` at 20 Hz, the
        robot at ``robot`` (map frame)."""
        odom_base = compose(inverse(MAP_ODOM), robot)
        now = self.h.node.get_clock().now().to_msg()
        self.tf_static_pub.publish(TFMessage(transforms=[transform("map", "odom", MAP_ODOM,
                                                                   now)]))

        def tick():
            stamp = self.h.node.get_clock().now().to_msg()
            self.tf_pub.publish(TFMessage(transforms=[transform("odom", "base_link", odom_base,
                                                                stamp)]))
        tick()
        self._tf_timer = self.h.node.create_timer(0.05, tick)
        self.h.spin(lambda: False, 0.3)  # let the planner's buffer receive both

    def send(self, client, goal, timeout_s: float = 30.0):
        fut = client.send_goal_async(goal)
        assert self.h.spin(fut.done, timeout_s), "goal not answered"
        return fut.result()

    def result(self, handle, timeout_s: float = 15.0):
        fut = handle.get_result_async()
        assert self.h.spin(fut.done, timeout_s), "no result"
        r = fut.result()
        return r.status, r.result

    def plan_to(self, goal: PoseStamped, start: PoseStamped | None = None, planner_id="",
                timeout_s: float = 15.0):
        g = ToPose.Goal(goal=goal, planner_id=planner_id, use_start=start is not None)
        if start is not None:
            g.start = start
        handle = self.send(self.to_pose, g)
        assert handle.accepted
        return self.result(handle, timeout_s)

    def plan_through(self, goals: list[PoseStamped], start: PoseStamped | None = None,
                     planner_id="", timeout_s: float = 15.0):
        g = Through.Goal(goals=goals, planner_id=planner_id, use_start=start is not None)
        if start is not None:
            g.start = start
        handle = self.send(self.through, g)
        assert handle.accepted
        return self.result(handle, timeout_s)

    def is_valid(self, path: Path, timeout_s: float = 10.0):
        fut = self.valid.call_async(IsPathValid.Request(path=path))
        assert self.h.spin(fut.done, timeout_s)
        return fut.result()


@pytest.fixture
def nav2(rclpy_context, executor, spin):
    """A planner node with the room map and the Nav2 client (tf not published yet)."""

    def make(node_type=PlannerNode, map_grid: GridMap | None = None, **params):
        overrides = [Parameter("robot_radius", value=RADIUS)]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        node = node_type(context=rclpy_context, parameter_overrides=overrides)
        executor.add_node(node)
        h = Harness(rclpy_context, executor, spin)
        if node_type is PlannerNode:
            h.wait_matched(node)
            h.send_map(map_grid or room_map())
        h.planner = node
        return node, h, (Nav2Client(h) if node_type is PlannerNode else None)

    return make


def xy(path: Path) -> np.ndarray:
    return conv.path_to_array(path)[:, :2]


START = (-0.65, -1.65, 0.0)   # cell (3, 3) of room_map
GOAL = (2.35, -1.45, 0.5)     # right of the inner wall


# ============================================================================ to pose
def test_to_pose_with_use_start(nav2):
    node, h, c = nav2()
    status, res = c.plan_to(pose_stamped(*GOAL), pose_stamped(*START))
    assert status == GoalStatus.STATUS_SUCCEEDED, res.error_msg
    assert res.error_code == ToPose.Result.NONE and res.error_msg == ""
    p = res.path
    assert p.header.frame_id == "map" and len(p.poses) >= 2
    assert math.dist(xy(p)[0], START[:2]) <= RES and math.dist(xy(p)[-1], GOAL[:2]) <= RES
    assert abs(math.remainder(conv.path_to_array(p)[-1, 2] - GOAL[2], 2 * math.pi)) < 1e-6
    steps = np.hypot(*np.diff(xy(p), axis=0).T)
    assert steps.max() <= RES + 1e-9  # sampled by arc length, as plan/smoothed
    assert res.planning_time.sec > 0 or res.planning_time.nanosec > 0
    # The same path on 'plan' and on plan/smoothed.
    assert h.spin(lambda: c.plans and len(c.plans[-1].poses) == len(p.poses))
    assert h.spin(lambda: h.got["smoothed"] and len(h.got["smoothed"][-1].poses) == len(p.poses))
    assert np.array_equal(xy(c.plans[-1]), xy(p))


def test_to_pose_start_from_tf(nav2):
    node, h, c = nav2()
    c.publish_tf()
    robot = compose(MAP_ODOM, ODOM_BASE)
    assert math.dist(robot[:2], ROBOT[:2]) < 1e-9
    status, res = c.plan_to(pose_stamped(*GOAL))
    assert status == GoalStatus.STATUS_SUCCEEDED, res.error_msg
    assert math.dist(xy(res.path)[0], robot[:2]) <= RES
    assert math.dist(xy(res.path)[-1], GOAL[:2]) <= RES


def test_start_and_goal_in_the_odom_frame_are_transformed(nav2):
    node, h, c = nav2()
    c.publish_tf()
    # The start given in odom: its map pose is MAP_ODOM * start_odom.
    start_odom = compose(inverse(MAP_ODOM), (-0.65, -1.55, 0.2))
    start_map = compose(MAP_ODOM, start_odom)
    goal_odom = compose(inverse(MAP_ODOM), GOAL)
    status, res = c.plan_to(pose_stamped(*goal_odom, frame="odom"),
                            pose_stamped(*start_odom, frame="odom"))
    assert status == GoalStatus.STATUS_SUCCEEDED, res.error_msg
    assert res.path.header.frame_id == "map"
    assert math.dist(xy(res.path)[0], start_map[:2]) <= RES
    assert math.dist(xy(res.path)[-1], GOAL[:2]) <= RES


def _smoothed_like(h, n_poses: int) -> Path:
    """The latest plan/smoothed message with ``n_poses`` poses."""
    assert h.spin(lambda: h.got["smoothed"] and len(h.got["smoothed"][-1].poses) == n_poses)
    return h.got["smoothed"][-1]


def test_results_are_plan_smoothed_pose_for_pose_sent_from_cdr(nav2, monkeypatch):
    """Both actions' results go out from their CDR bytes (:mod:`~biastar_ms_ros.ros.wire`)
    and are plan/smoothed's message: every pose's position, orientation, stamp and frame,
    the header. A late get_result of the first goal, after a second goal to elsewhere,
    gets the first goal's path (nothing shared between results)."""
    from biastar_ms_ros.ros import wire
    sent_as_wire = []
    real = wire.wire_response

    def recording(response):
        out = real(response)
        sent_as_wire.append(out is not None)
        return out

    monkeypatch.setattr(wire, "wire_response", recording)
    node, h, c = nav2()
    sent_as_wire.clear()  # the node's check of the route (wire.available) made some
    handle = c.send(c.to_pose, ToPose.Goal(goal=pose_stamped(*GOAL), start=pose_stamped(*START),
                                           use_start=True))
    status, res = c.result(handle)
    assert status == GoalStatus.STATUS_SUCCEEDED, res.error_msg
    assert sent_as_wire == [True]
    assert res.path == _smoothed_like(h, len(res.path.poses))
    assert len({(p.header.stamp.sec, p.header.stamp.nanosec) for p in res.path.poses}) > 1
    assert h.spin(lambda: c.plans and c.plans[-1] == res.path)

    goals = [(0.4, 0.55, 0.0), (2.2, 0.4, 0.0)]
    status2, res2 = c.plan_through([pose_stamped(*g) for g in goals], pose_stamped(*START))
    assert status2 == GoalStatus.STATUS_SUCCEEDED, res2.error_msg
    assert sent_as_wire == [True, True]
    assert res2.path == _smoothed_like(h, len(res2.path.poses))
    assert res2.path != res.path

    again_status, again = c.result(handle)  # the first goal's result, asked again
    assert again_status == GoalStatus.STATUS_SUCCEEDED and again == res


def test_a_result_whose_cdr_route_fails_is_sent_as_objects(nav2, monkeypatch):
    """Bytes the RMW cannot read (here: cut short): the struct is not filled, rclpy
    raises, and the result goes out with its path as Python objects, the same message."""
    from biastar_ms_ros.ros import wire
    monkeypatch.setattr(wire, "response_bytes", lambda response, path: b"\x00\x01\x00\x00\x04")
    node, h, c = nav2()
    status, res = c.plan_to(pose_stamped(*GOAL), pose_stamped(*START))
    assert status == GoalStatus.STATUS_SUCCEEDED, res.error_msg
    assert len(res.path.poses) >= 2
    assert res.path == _smoothed_like(h, len(res.path.poses))


# ============================================================================ through poses
def test_through_three_poses_one_trajectory_without_stops(nav2):
    node, h, c = nav2()
    goals = [(0.4, 0.55, 0.0), (2.2, 0.4, 0.0), (2.35, -1.45, 0.3)]
    status, res = c.plan_through([pose_stamped(*g) for g in goals], pose_stamped(*START))
    assert status == GoalStatus.STATUS_SUCCEEDED, res.error_msg
    pts = xy(res.path)
    for g in goals:  # the path passes each goal within a cell
        assert np.hypot(*(pts - g[:2]).T).min() <= RES, g
    assert math.dist(pts[-1], goals[-1][:2]) <= RES
    # plan/trajectory carries the whole trajectory; it does not stop at the intermediates.
    assert h.spin(lambda: c.trajectories and len(c.trajectories[-1].points) > 10)
    traj = c.trajectories[-1]
    tx = np.array([[p.transforms[0].translation.x, p.transforms[0].translation.y]
                   for p in traj.points])
    speed = np.array([math.hypot(p.velocities[0].linear.x, p.velocities[0].linear.y)
                      for p in traj.points])
    assert math.dist(tx[0], START[:2]) <= RES and math.dist(tx[-1], goals[-1][:2]) <= RES
    for g in goals[:-1]:
        i = int(np.argmin(np.hypot(*(tx - g[:2]).T)))
        assert np.hypot(*(tx[i] - g[:2])) <= RES
        assert speed[i] > 0.05, (g, speed[i])  # passes without stopping
    assert speed[-1] < 1e-6 and speed[0] < 1e-6
    assert (speed[1:-1] > 0).all()  # at rest only at the start and the last goal


# ============================================================================ error codes
def _blocked_cell(grid: GridMap) -> tuple[float, float]:
    return cell_xy(grid, 10, 20)  # on the inner wall


@pytest.mark.parametrize("case", ["invalid_planner", "tf_error", "start_outside_map",
                                  "goal_outside_map", "start_occupied", "goal_occupied",
                                  "timeout", "no_path", "no_viapoints"])
def test_every_error_code(nav2, case, monkeypatch):
    grid = room_map()
    if case == "no_path":  # a closed box around the goal
        data = grid.data.copy()
        data[10:16, 28:34] = 100
        data[11:15, 29:33] = 0
        grid = GridMap(width=grid.width, height=grid.height, resolution=grid.resolution,
                       origin_x=grid.origin_x, origin_y=grid.origin_y, data=data)
    params = {"max_planning_time": 1e-4} if case == "timeout" else {}
    node, h, c = nav2(map_grid=grid, **params)
    start, goal, pid = pose_stamped(*START), pose_stamped(*GOAL), ""
    through = False
    if case == "invalid_planner":
        pid = "Nope"
    elif case == "tf_error":
        start = None  # use_start false, no tf published
    elif case == "start_outside_map":
        start = pose_stamped(9.0, 9.0)
    elif case == "goal_outside_map":
        goal = pose_stamped(-9.0, 9.0)
    elif case == "start_occupied":
        start = pose_stamped(*_blocked_cell(grid))
    elif case == "goal_occupied":
        goal = pose_stamped(*_blocked_cell(grid))
    elif case == "no_path":
        goal = pose_stamped(*cell_xy(grid, 13, 31))
    elif case == "no_viapoints":
        through = True
    if through:
        status, res = c.plan_through([], start)
        want = Through.Result.NO_VIAPOINTS_GIVEN
    else:
        status, res = c.plan_to(goal, start, planner_id=pid)
        want = getattr(ToPose.Result, ERROR_NAMES[case])
    assert status == GoalStatus.STATUS_ABORTED
    assert res.error_code == want, res.error_msg
    assert res.error_msg and "\n" not in res.error_msg
    if case == "invalid_planner":
        assert "GridBased" in res.error_msg
    # ... and the next goal plans.
    if case not in ("no_path", "timeout"):
        status, res = c.plan_to(pose_stamped(*GOAL), pose_stamped(*START))
        assert status == GoalStatus.STATUS_SUCCEEDED, res.error_msg


def test_a_failing_leg_gives_its_code_and_names_the_leg(nav2):
    node, h, c = nav2()
    grid = room_map()
    goals = [pose_stamped(0.4, 0.55), pose_stamped(*_blocked_cell(grid)), pose_stamped(*GOAL)]
    status, res = c.plan_through(goals, pose_stamped(*START))
    assert status == GoalStatus.STATUS_ABORTED
    assert res.error_code == Through.Result.GOAL_OCCUPIED
    assert "leg 2 of 3" in res.error_msg


def test_planner_ids_with_overrides(nav2):
    node, h, c = nav2(planner_ids=["GridBased", "Paper"],
                      **{"Paper.algorithm": "astar", "Paper.robot_radius": 0.0})
    for pid in ("GridBased", "Paper"):
        status, res = c.plan_to(pose_stamped(*GOAL), pose_stamped(*START), planner_id=pid)
        assert status == GoalStatus.STATUS_SUCCEEDED, (pid, res.error_msg)
    # Two ids: an empty id is not enough.
    status, res = c.plan_to(pose_stamped(*GOAL), pose_stamped(*START))
    assert res.error_code == ToPose.Result.INVALID_PLANNER
    assert "GridBased" in res.error_msg and "Paper" in res.error_msg
    # The Paper id plans with radius 0: a cell next to the wall is free for it only.
    near = pose_stamped(*cell_xy(room_map(), 10, 21))
    status, res = c.plan_to(near, pose_stamped(*START), planner_id="Paper")
    assert status == GoalStatus.STATUS_SUCCEEDED, res.error_msg
    status, res = c.plan_to(near, pose_stamped(*START), planner_id="GridBased")
    assert res.error_code == ToPose.Result.GOAL_OCCUPIED


# ============================================================================ preemption, cancel
def test_new_goal_preempts_the_running_one(nav2, monkeypatch):
    node, h, c = nav2()
    entered = hold_first_plan_until_cancelled(monkeypatch)  # until the second goal's arrival
    first = c.send(c.to_pose, ToPose.Goal(goal=pose_stamped(*GOAL), start=pose_stamped(*START),
                                          use_start=True))
    assert h.spin(entered.is_set, 10.0)
    second = c.send(c.to_pose, ToPose.Goal(goal=pose_stamped(2.2, 0.4),
                                           start=pose_stamped(*START), use_start=True))
    s1, r1 = c.result(first)
    s2, r2 = c.result(second)
    assert s1 == GoalStatus.STATUS_ABORTED and "superseded" in r1.error_msg
    assert r1.error_code == ToPose.Result.NONE  # as planner_server's preemption
    assert s2 == GoalStatus.STATUS_SUCCEEDED, r2.error_msg
    assert math.dist(xy(r2.path)[-1], (2.2, 0.4)) <= RES


def test_cancel_ends_the_goal_canceled(nav2, monkeypatch):
    node, h, c = nav2()
    entered = hold_first_plan_until_cancelled(monkeypatch)  # until the cancel request
    handle = c.send(c.to_pose, ToPose.Goal(goal=pose_stamped(*GOAL), start=pose_stamped(*START),
                                           use_start=True))
    assert h.spin(entered.is_set, 10.0)
    fut = handle.cancel_goal_async()
    assert h.spin(fut.done, 10.0)
    status, res = c.result(handle)
    assert status == GoalStatus.STATUS_CANCELED
    status, res = c.plan_to(pose_stamped(*GOAL), pose_stamped(*START))
    assert status == GoalStatus.STATUS_SUCCEEDED


# ============================================================================ hand-offs
def test_goal_hand_offs_wait_for_no_executor_wake_up(nav2, executor, monkeypatch):
    """The thread that accepts a goal starts its execute callback before it returns (the
    request is queued then, not at a later executor wake-up); the planning thread answers
    the goal and sends its result (no executor wake-up between the plan and the answer);
    the execute tasks are not the executor's (it neither wakes up for them nor polls
    them); a preempted goal and a refused one are answered as before. The node records
    each goal's hand-off times."""
    from biastar_ms_ros.ros.action_server import PromptActionServer
    from biastar_ms_ros.ros.nav2_server import Nav2Server

    threads: dict[str, list[str]] = {"built": [], "planned": [], "answered": [], "sent": []}
    on_return: list[tuple[int, str]] = []

    def recording(name, real):
        def wrapper(*args, **kwargs):
            threads[name].append(threading.current_thread().name)
            return real(*args, **kwargs)
        return wrapper

    monkeypatch.setattr(Nav2Server, "_to_pose_request",
                        recording("built", Nav2Server._to_pose_request))
    monkeypatch.setattr(Nav2Server, "_answer", recording("answered", Nav2Server._answer))
    monkeypatch.setattr(Nav2Server, "_result_sent", recording("sent", Nav2Server._result_sent))
    real_notify = PromptActionServer.notify_execute

    def notify(self, goal_handle, execute_callback):
        before = len(threads["built"])
        real_notify(self, goal_handle, execute_callback)
        on_return.append((len(threads["built"]) - before, threading.current_thread().name))

    monkeypatch.setattr(PromptActionServer, "notify_execute", notify)
    requested = []  # get_result requests the server took
    real_get = PromptActionServer._execute_get_result_request

    async def get_result(self, request):
        requested.append(1)
        return await real_get(self, request)

    monkeypatch.setattr(PromptActionServer, "_execute_get_result_request", get_result)
    entered, release = hold_first_plan(monkeypatch, 10.0)
    monkeypatch.setattr(Planner, "plan", recording("planned", Planner.plan))
    created = []  # what the executor is given to run
    real_create = executor.create_task

    def create_task(callback, *args, **kwargs):
        created.append(getattr(callback, "__name__", repr(callback)))
        return real_create(callback, *args, **kwargs)

    monkeypatch.setattr(executor, "create_task", create_task)
    node, h, c = nav2()

    # As Nav2's clients: the result is requested as soon as the goal is accepted.
    first = c.send(c.to_pose, ToPose.Goal(goal=pose_stamped(*GOAL), start=pose_stamped(*START),
                                          use_start=True))
    f1 = first.get_result_async()
    assert h.spin(entered.is_set, 5.0)
    second = c.send(c.to_pose, ToPose.Goal(goal=pose_stamped(2.2, 0.4),
                                           start=pose_stamped(*START), use_start=True))
    f2 = second.get_result_async()
    assert h.spin(lambda: len(requested) == 2, 5.0)  # both wait for their results
    release.set()  # the first plan (superseded) ends, then the second one plans
    assert h.spin(lambda: f1.done() and f2.done(), 15.0)
    (s1, r1), (s2, r2) = [(f.result().status, f.result().result) for f in (f1, f2)]
    assert s1 == GoalStatus.STATUS_ABORTED and "superseded" in r1.error_msg
    assert s2 == GoalStatus.STATUS_SUCCEEDED, r2.error_msg
    s3, r3 = c.plan_to(pose_stamped(*GOAL), pose_stamped(*START), planner_id="nope")
    assert s3 == GoalStatus.STATUS_ABORTED and r3.error_code == ToPose.Result.INVALID_PLANNER

    assert [n for n, _ in on_return] == [1, 1, 1]  # each built before notify_execute returned
    assert "_execute_goal" not in created
    assert threads["built"] == [t for _, t in on_return]
    worker = threads["planned"][0]
    assert set(threads["planned"]) == {worker} and len(threads["planned"]) == 2
    # The planned goals are answered and their results sent by the planning thread; the
    # refused one by the thread that accepted it.
    assert threads["answered"] == [worker, worker, on_return[2][1]]
    assert threads["sent"][:2] == [worker, worker]  # requested before: sent at once
    timings = list(node.wiring.nav2.timings)
    assert len(timings) == 3
    points = ("goal_ready", "goal_taken", "accepted", "execute", "queued", "started",
              "planned", "published", "reported", "resumed", "result_path", "plan_published",
              "answered", "sent")
    done = timings[1]  # the second goal: planned and published
    assert [p for p in points if p in done] == list(points)
    assert [done[p] for p in points] == sorted(done[p] for p in points)
    assert h.spin(lambda: "companions" in done, 5.0)  # published after the answer
    assert done["companions"] >= done["reported"]
    # The same points' (thread, thread CPU time): the accepting thread's up to the queue,
    # the worker's from its start to the result sent, each thread's CPU time not decreasing.
    cpu = list(node.wiring.nav2.cpu_timings)[1]
    assert [p for p in points if p in cpu] == list(points)
    # goal_ready: the executor's waiting thread; from goal_taken on, the thread that
    # handles the goal request accepts it, starts its execute task and queues it.
    accepting, worker_points = ("goal_taken", "accepted", "execute", "queued"), points[5:]
    assert len({cpu[p][0] for p in accepting}) == 1
    assert len({cpu[p][0] for p in worker_points}) == 1
    assert cpu["execute"][0] != cpu["started"][0]
    for part in (accepting, worker_points):
        assert [cpu[p][1] for p in part] == sorted(cpu[p][1] for p in part)


def test_finished_results_are_kept_for_action_server_result_timeout(nav2):
    """As planner_server: a finished goal's result is kept for action_server_result_timeout
    (default 10 s, read-only) for a late get_result request, then dropped (status UNKNOWN),
    so the goal-status array published at every goal holds only the recent goals."""
    node, h, c = nav2(action_server_result_timeout=0.5)
    handle = c.send(c.to_pose, ToPose.Goal(goal=pose_stamped(*GOAL), start=pose_stamped(*START),
                                           use_start=True))
    status, res = c.result(handle)
    assert status == GoalStatus.STATUS_SUCCEEDED, res.error_msg
    assert c.result(handle)[0] == GoalStatus.STATUS_SUCCEEDED  # asked again: still kept

    def expired() -> bool:
        h.spin(lambda: False, 0.2)
        return c.result(handle)[0] == GoalStatus.STATUS_UNKNOWN

    assert any(expired() for _ in range(50)), "the result was never dropped"
    from biastar_ms_ros.ros.nav2_params import NAV2_PARAMETERS
    spec = next(p for p in NAV2_PARAMETERS if p.name == "action_server_result_timeout")
    assert spec.default == 10.0 and spec.read_only


def test_managed_node_serves_only_while_active(nav2):
    node, h, _ = nav2(node_type=ManagedPlannerNode)
    from test_managed_planner import Lifecycle
    life = Lifecycle(h, node)
    assert life.change(Transition.TRANSITION_CONFIGURE)
    h.wait_matched(node)
    h.send_map(room_map())
    c = Nav2Client(h)
    goal = ToPose.Goal(goal=pose_stamped(*GOAL), start=pose_stamped(*START), use_start=True)
    assert not c.send(c.to_pose, goal).accepted  # inactive: rejected
    assert life.change(Transition.TRANSITION_ACTIVATE)
    status, res = c.result(c.send(c.to_pose, goal))
    assert status == GoalStatus.STATUS_SUCCEEDED, res.error_msg
    assert c.is_valid(res.path).is_valid
    assert life.change(Transition.TRANSITION_DEACTIVATE)
    assert not c.send(c.to_pose, goal).accepted
    assert not c.is_valid(res.path).is_valid  # inactive: answered, not valid


def test_deactivation_answers_the_running_goal(nav2, monkeypatch):
    node, h, _ = nav2(node_type=ManagedPlannerNode)
    from test_managed_planner import Lifecycle
    life = Lifecycle(h, node)
    assert life.change(Transition.TRANSITION_CONFIGURE)
    h.wait_matched(node)
    h.send_map(room_map())
    c = Nav2Client(h)
    assert life.change(Transition.TRANSITION_ACTIVATE)
    entered = hold_first_plan_until_cancelled(monkeypatch)  # only the deactivation ends it
    handle = c.send(c.to_pose, ToPose.Goal(goal=pose_stamped(*GOAL), start=pose_stamped(*START),
                                           use_start=True))
    assert h.spin(entered.is_set, 10.0)
    assert life.change(Transition.TRANSITION_DEACTIVATE)
    status, res = c.result(handle)
    assert status == GoalStatus.STATUS_ABORTED
    assert res.error_code == ToPose.Result.UNKNOWN and res.error_msg


# ============================================================================ is_path_valid
def test_is_path_valid_then_invalid_after_a_costmap_update(nav2):
    grid = room_map()
    node, h, c = nav2(map_grid=grid)
    status, res = c.plan_to(pose_stamped(*GOAL), pose_stamped(*START))
    assert status == GoalStatus.STATUS_SUCCEEDED
    path = res.path
    answer = c.is_valid(path)
    assert answer.is_valid and len(answer.invalid_pose_indices) == 0
    assert not c.is_valid(Path()).is_valid  # an empty path is invalid
    # An obstacle on the path: the poses on (or within the radius of) it become invalid.
    pts = xy(path)
    mid = pts[len(pts) // 2]
    cell = grid.world_to_cell(*mid)
    data = grid.data.copy()
    data[cell[0], cell[1]] = 100
    new = GridMap(width=grid.width, height=grid.height, resolution=grid.resolution,
                  origin_x=grid.origin_x, origin_y=grid.origin_y, data=data)
    h.send_map(new)
    blocked = Planner(node.config).prepare(new).blocked
    cells, inside = new.world_to_cells(pts)
    want = [i for i in range(len(pts)) if not inside[i] or blocked[cells[i, 0], cells[i, 1]]]
    answer = c.is_valid(path)
    assert not answer.is_valid
    assert list(answer.invalid_pose_indices) == want and len(want) > 0
    # With the robot (tf) past the obstacle, only the poses from the closest one are checked
    # (those passed already are not): valid again.
    first = max(want) + 3
    c.publish_tf(robot=(float(pts[first, 0]), float(pts[first, 1]), 0.0))
    answer = c.is_valid(path)
    assert answer.is_valid and len(answer.invalid_pose_indices) == 0


# ============================================================================ bad input
#: Goals of the "too many goals" case (10 x MAX_VIAPOINTS; 10^5 is bench_nav2.py's case:
#: rclpy converts a goal to Python objects at tens of microseconds per pose first).
MANY_GOALS = 10 * MAX_VIAPOINTS

def test_bad_goals_get_a_code_a_log_line_and_the_next_goal_plans(nav2):
    node, h, c = nav2()
    nan_goal = pose_stamped(math.nan, 0.0)
    zero_q = pose_stamped(*GOAL)
    q = zero_q.pose.orientation
    q.x = q.y = q.z = q.w = 0.0
    inf_start = pose_stamped(math.inf, 0.0)
    cases = [(nan_goal, pose_stamped(*START), ToPose.Result.UNKNOWN),
             (zero_q, pose_stamped(*START), ToPose.Result.UNKNOWN),
             (pose_stamped(*GOAL), inf_start, ToPose.Result.UNKNOWN),
             (pose_stamped(*GOAL, frame="nowhere"), pose_stamped(*START),
              ToPose.Result.TF_ERROR),
             (pose_stamped(*GOAL, frame=""), pose_stamped(*START), ToPose.Result.TF_ERROR)]
    n0 = len(h.diags("plan"))
    for goal, start, code in cases:
        status, res = c.plan_to(goal, start)
        assert status == GoalStatus.STATUS_ABORTED and res.error_code == code, res.error_msg
    h.wait_diags(n0 + len(cases))  # one diagnostics message (and log line) each
    many = [pose_stamped(0.4, 0.55)] * MANY_GOALS
    t0 = time.monotonic()
    status, res = c.plan_through(many, pose_stamped(*START), timeout_s=60.0)
    assert status == GoalStatus.STATUS_ABORTED and res.error_code == Through.Result.UNKNOWN
    assert str(MAX_VIAPOINTS) in res.error_msg
    assert time.monotonic() - t0 < 30.0
    status, res = c.plan_to(pose_stamped(*GOAL), pose_stamped(*START))
    assert status == GoalStatus.STATUS_SUCCEEDED, res.error_msg


#: Poses of the "huge path" case: rclpy itself turns a request into Python objects at tens
#: of microseconds per pose (both ways) before the callback runs, so 10^6 poses is
#: benchmarks/bench_nav2.py's case; here the bound of our side is checked on fewer.
HUGE_PATH_POSES = 20_000


def test_goal_before_any_map_and_a_huge_path(rclpy_context, executor, spin):
    node = PlannerNode(context=rclpy_context,
                       parameter_overrides=[Parameter("robot_radius", value=RADIUS)])
    executor.add_node(node)
    h = Harness(rclpy_context, executor, spin)
    h.planner = node
    c = Nav2Client(h)
    status, res = c.plan_to(pose_stamped(*GOAL), pose_stamped(*START))
    assert status == GoalStatus.STATUS_ABORTED and res.error_code == ToPose.Result.UNKNOWN
    assert "no map" in res.error_msg
    assert not c.is_valid(Path(poses=[pose_stamped(*GOAL)])).is_valid
    h.wait_matched(node)
    h.send_map(room_map())
    huge = Path()
    huge.header.frame_id = "map"
    one = pose_stamped(*GOAL)
    huge.poses = [one] * HUGE_PATH_POSES + [pose_stamped(99.0, 99.0)]
    answer = c.is_valid(huge, timeout_s=120.0)
    assert not answer.is_valid
    assert list(answer.invalid_pose_indices) == [HUGE_PATH_POSES]
    status, res = c.plan_to(pose_stamped(*GOAL), pose_stamped(*START))
    assert status == GoalStatus.STATUS_SUCCEEDED, res.error_msg
