"""The planner node in an in-process executor: topics, service, preemption, bad inputs, params.

Each test starts a :class:`PlannerNode` and a small test node on the fixture
executor (no launch_testing), publishes a map, a start and goals, and checks
what comes back on the output topics and ``/diagnostics``.
"""
from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from nav_msgs.srv import GetPlan
from rclpy.event_handler import EventHandler
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.parameter import Parameter
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.inflation import inflate
from biastar_ms_ros.planning.planner import Planner
from biastar_ms_ros.planning.search import MAX_WEIGHT
from biastar_ms_ros.ros import messages as conv
from biastar_ms_ros.ros.planner_node import PlannerNode
from biastar_ms_ros.ros.qos import LATCHED_QOS, POSE_QOS

RES = 0.1
RADIUS = 0.1


def room_map(origin=(-1.0, -2.0)) -> GridMap:
    """40 x 30 cells at 0.1 m: a border wall and an inner wall with a gap at the top."""
    data = np.zeros((30, 40), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    data[:22, 20] = 100  # wall at col 20, open above row 22
    data[5:8, 5:8] = -1  # an unknown patch
    return GridMap(width=40, height=30, resolution=RES, origin_x=origin[0], origin_y=origin[1],
                   data=data)


def cell_xy(grid: GridMap, row: int, col: int) -> tuple[float, float]:
    return grid.cell_to_world(row, col)


class Harness:
    """A test node: publishers for the inputs, recorders for the outputs."""

    def __init__(self, context, executor, spin):
        self.node = Node("planner_test_harness", context=context)
        executor.add_node(self.node)
        self.executor, self.spin_fn = executor, spin
        n = self.node
        self.map_pub = n.create_publisher(OccupancyGrid, "map", LATCHED_QOS)
        self.init_pub = n.create_publisher(PoseWithCovarianceStamped, "initialpose", POSE_QOS)
        self.start_pub = n.create_publisher(PoseStamped, "start_pose", POSE_QOS)
        self.goal_pub = n.create_publisher(PoseStamped, "goal_pose", POSE_QOS)
        self.got: dict[str, list] = {k: [] for k in ("raw", "critical", "smoothed", "trajectory",
                                                     "markers", "diag")}
        for key, typ in (("raw", Path), ("critical", Path), ("smoothed", Path),
                         ("trajectory", MultiDOFJointTrajectory), ("markers", MarkerArray)):
            n.create_subscription(typ, f"plan/{key}", self.got[key].append, LATCHED_QOS)
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 50)
        self.client = n.create_client(GetPlan, "plan_path")
        self.planner: PlannerNode | None = None

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            self.got["diag"].append(st)

    def spin(self, predicate, timeout_s: float = 5.0) -> bool:
        """Spin until ``predicate()`` or ``timeout_s``; an ``InvalidHandle`` from rclpy's
        executor/destruction race (a lifecycle transition destroying interfaces on another
        executor thread, see ``entry.spin_once_safely``) only repeats the spin."""
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                return self.spin_fn(self.executor, predicate,
                                    max(0.0, deadline - time.monotonic()))
            except InvalidHandle:
                continue

    def diags(self, component: str = "plan") -> list[DiagnosticStatus]:
        return [d for d in self.got["diag"] if d.name.endswith(f": {component}")]

    def wait_diags(self, n: int, component: str = "plan", timeout_s: float = 5.0
                   ) -> list[DiagnosticStatus]:
        got = self.spin(lambda: len(self.diags(component)) >= n, timeout_s)
        assert got, f"expected {n} '{component}' diagnostics, got " \
                    f"{[d.message for d in self.diags(component)]}"
        return self.diags(component)

    def wait_matched(self, node: PlannerNode) -> None:
        """Wait until the planner's subscriptions see our publishers (DDS discovery)."""
        self.planner = node
        pubs = (self.map_pub, self.init_pub, self.start_pub, self.goal_pub)
        assert self.spin(lambda: all(p.get_subscription_count() > 0 for p in pubs)
                         and self.client.service_is_ready()
                         and node.count_subscribers("/diagnostics") > 0, 5.0)

    def send_map(self, grid_or_msg, node: PlannerNode | None = None) -> None:
        msg = grid_or_msg if isinstance(grid_or_msg, OccupancyGrid) else \
            conv.grid_map_to_occupancy_grid(grid_or_msg)
        before = len(self.diags("map"))
        self.map_pub.publish(msg)
        self.wait_diags(before + 1, "map")

    def send_start(self, x, y, yaw=0.0, frame="map", topic="initialpose") -> None:
        if topic == "initialpose":
            msg = PoseWithCovarianceStamped()
            msg.header.frame_id = frame
            msg.pose.pose = conv.xyyaw_to_pose(x, y, yaw)
            self.init_pub.publish(msg)
        else:
            msg = PoseStamped()
            msg.header.frame_id = frame
            msg.pose = conv.xyyaw_to_pose(x, y, yaw)
            self.start_pub.publish(msg)
        # Separate topics are not ordered: wait until the planner took this start, or
        # reported it rejected (a 'start' diagnostics), before anything else is sent.
        want = (x, y, yaw)
        n = len(self.diags("start"))

        def arrived() -> bool:
            got = self.planner.current_start()[0]
            return len(self.diags("start")) > n or (
                got is not None and all(math.isclose(a, b, abs_tol=1e-9)
                                        for a, b in zip(got, want)))
        assert self.spin(arrived), f"start {want} neither used nor rejected"

    def send_goal(self, x, y, yaw=0.0, frame="map") -> int:
        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.pose = conv.xyyaw_to_pose(x, y, yaw)
        n = len(self.diags("plan"))
        self.goal_pub.publish(msg)
        return n

    def goal_result(self, x, y, yaw=0.0, frame="map", timeout_s=5.0) -> DiagnosticStatus:
        """The ``plan`` diagnostics of a goal; for a published plan, once every ``plan/*``
        output of it has arrived too (see :meth:`wait_outputs`)."""
        n = self.send_goal(x, y, yaw, frame)
        d = self.wait_diags(n + 1, "plan", timeout_s)[n]
        self.wait_outputs(d, timeout_s)
        return d

    def wait_outputs(self, d: DiagnosticStatus, timeout_s: float = 5.0) -> None:
        """Wait until the last message on every ``plan/*`` topic is the plan that ``d``
        reports (its ``plan_stamp``). The outputs and ``/diagnostics`` are separate topics,
        delivered in no particular order: reading ``got[...][-1]`` right after the
        diagnostics could see the previous plan (once the outputs were built fast enough
        for the diagnostics to overtake them)."""
        stamp = kv(d).get("plan_stamp")
        if d.message != "ok" or not stamp:
            return

        def stamp_of(key: str, msg) -> str:
            header = msg.markers[-1].header if key == "markers" else msg.header
            return conv.stamp_key(header.stamp)

        keys = ("raw", "critical", "smoothed", "trajectory", "markers")
        assert self.spin(lambda: all(self.got[k] and stamp_of(k, self.got[k][-1]) == stamp
                                     for k in keys), timeout_s), \
            f"the outputs of plan {stamp} did not all arrive"


def kv(status: DiagnosticStatus) -> dict[str, str]:
    return {v.key: v.value for v in status.values}


@pytest.fixture
def setup(rclpy_context, executor, spin):
    """A planner node (radius 0.1 m) and a harness, discovered and ready (the earlier
    tests' garbage is collected by ``conftest.rclpy_context``: see there why)."""

    def make(**params):
        overrides = [Parameter("robot_radius", value=RADIUS)]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        node = PlannerNode(context=rclpy_context, parameter_overrides=overrides)
        executor.add_node(node)
        h = Harness(rclpy_context, executor, spin)
        h.wait_matched(node)
        return node, h

    return make


def assert_path_ok(path: Path, start, goal, grid: GridMap) -> None:
    assert path.header.frame_id == "map"
    assert all(p.header.frame_id == "map" for p in path.poses)
    pts = conv.path_to_array(path)
    assert len(pts) >= 2
    assert math.dist(pts[0, :2], start[:2]) <= grid.resolution
    assert math.dist(pts[-1, :2], goal[:2]) <= grid.resolution
    assert abs(math.remainder(pts[-1, 2] - goal[2], 2 * math.pi)) < 1e-6  # goal yaw last


# ============================================================================ topics
def test_goal_produces_paths_trajectory_markers_and_diagnostics(setup):
    node, h = setup(publish_expanded=True, trajectory_joint_name="robot_base")
    grid = room_map()
    h.send_map(grid)
    assert h.diags("map")[-1].message == "ok"
    start = (*cell_xy(grid, 3, 3), 0.3)
    goal = (*cell_xy(grid, 4, 36), -1.2)
    h.send_start(*start)
    diag = h.goal_result(*goal)
    assert diag.message == "ok", kv(diag)
    assert diag.level in (DiagnosticStatus.OK, DiagnosticStatus.WARN)
    values = kv(diag)
    for key in ("status", "message", "time_search_ms", "time_critical_ms", "time_smooth_ms",
                "time_total_ms", "expanded", "raw_length_m", "critical_length_m",
                "smoothed_length_m", "collision_fixes", "smoother_fallback", "plan_stamp"):
        assert key in values, key
    assert int(values["expanded"]) > 0

    assert h.spin(lambda: all(h.got[k] for k in ("raw", "critical", "smoothed", "trajectory",
                                                 "markers")))
    raw, crit, smooth = h.got["raw"][-1], h.got["critical"][-1], h.got["smoothed"][-1]
    for p in (raw, crit, smooth):
        assert_path_ok(p, start, goal, grid)
        assert conv.stamp_key(p.header.stamp) == values["plan_stamp"]
    assert len(crit.poses) < len(raw.poses)
    # The path must go around the wall, through the gap above row 22.
    rows = grid.world_to_grid(conv.path_to_array(raw)[:, :2])[:, 0]
    assert rows.max() >= 22

    # Smoothed path: collision free on the inflated map, timed poses.
    inflated = inflate(grid, RADIUS)
    pts = conv.path_to_array(smooth)[:, :2]
    assert inflated.points_free(pts).all()
    t_pose = np.array([conv.time_to_ns(p.header.stamp) for p in smooth.poses])
    assert t_pose[0] == conv.time_to_ns(smooth.header.stamp)
    assert (np.diff(t_pose) > 0).all()

    traj = h.got["trajectory"][-1]
    assert traj.header.frame_id == "map" and traj.joint_names == ["robot_base"]
    tfs = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec
                    for p in traj.points])
    assert tfs[0] == 0.0 and (np.diff(tfs) > 0).all()
    # the path is sampled by arc length (poses at most a cell apart), each pose stamped when
    # the trajectory passes it: from 0 to the trajectory's duration
    assert np.hypot(*np.diff(pts, axis=0).T).max() <= grid.resolution * (1 + 1e-9)
    assert math.isclose((t_pose[-1] - t_pose[0]) * 1e-9, tfs[-1], abs_tol=1e-6)
    first, last = traj.points[0], traj.points[-1]
    assert math.isclose(first.transforms[0].translation.x, start[0], abs_tol=RES)
    assert math.isclose(last.transforms[0].translation.y, goal[1], abs_tol=RES)
    speeds = [math.hypot(p.velocities[0].linear.x, p.velocities[0].linear.y) for p in traj.points]
    assert max(speeds) > 0.05 and len(traj.points[5].accelerations) == 1

    markers = {m.ns: m for m in h.got["markers"][-1].markers if m.action == Marker.ADD}
    assert markers["critical"].type == Marker.SPHERE_LIST
    assert len(markers["critical"].points) == len(crit.poses)
    assert markers["expanded"].type == Marker.CUBE_LIST and len(markers["expanded"].points) > 0


def test_start_sources_start_pose_parameter_and_odometry(setup):
    node, h = setup(start=[-0.65, -1.65, 0.0], odom_topic="odom")
    grid = room_map()
    h.send_map(grid)
    goal = (*cell_xy(grid, 26, 10), 0.0)
    # 1. The start parameter is the fallback.
    assert h.goal_result(*goal).message == "ok"
    assert math.dist(conv.path_to_array(h.got["raw"][-1])[0, :2], (-0.65, -1.65)) < RES
    # 2. start_pose overrides it.
    s2 = cell_xy(grid, 10, 12)
    h.send_start(*s2, topic="start_pose")
    assert h.goal_result(*goal).message == "ok"
    assert math.dist(conv.path_to_array(h.got["raw"][-1])[0, :2], s2) < RES
    # 3. Odometry in the map frame is used; odometry in "odom" is ignored.
    odom_pub = h.node.create_publisher(Odometry, "odom", 10)
    assert h.spin(lambda: odom_pub.get_subscription_count() > 0)
    s3 = cell_xy(grid, 15, 4)
    # One publisher, one subscription: delivered in order. Once the map-frame message is
    # the start, the "odom"-frame one before it was seen and ignored.
    for frame, xy in (("odom", cell_xy(grid, 20, 30)), ("map", s3)):
        msg = Odometry()
        msg.header.frame_id = frame
        msg.pose.pose = conv.xyyaw_to_pose(*xy, 0.0)
        odom_pub.publish(msg)
    assert h.spin(lambda: node.current_start()[1] == "odometry")
    assert node.current_start()[0] == pytest.approx((*s3, 0.0))
    assert h.goal_result(*goal).message == "ok"
    assert math.dist(conv.path_to_array(h.got["raw"][-1])[0, :2], s3) < RES


# ============================================================================ service
def test_plan_path_service(setup):
    node, h = setup()
    grid = room_map()
    h.send_map(grid)
    start = (*cell_xy(grid, 3, 3), 0.0)
    goal = (*cell_xy(grid, 25, 35), 1.0)

    def call(start_pose, goal_pose, tolerance=0.0, start_frame="map", goal_frame="map"):
        req = GetPlan.Request()
        req.start.header.frame_id = start_frame
        req.start.pose = conv.xyyaw_to_pose(*start_pose)
        req.goal.header.frame_id = goal_frame
        req.goal.pose = conv.xyyaw_to_pose(*goal_pose)
        req.tolerance = float(tolerance)
        fut = h.client.call_async(req)
        assert h.spin(fut.done, 5.0)
        return fut.result().plan

    n = len(h.diags())
    plan = call(start, goal)
    assert_path_ok(plan, start, goal, grid)
    assert h.spin(lambda: h.got["smoothed"] and len(h.got["smoothed"][-1].poses) == len(plan.poses))
    assert h.wait_diags(n + 1)[n].message == "ok"

    # A goal in the wall: empty path, diagnostics say why; with a tolerance it plans.
    wall = (*cell_xy(grid, 10, 20), 0.0)
    plan = call(start, wall)
    assert len(plan.poses) == 0 and plan.header.frame_id == "map"
    assert h.wait_diags(n + 2)[n + 1].message == "goal_occupied"
    plan = call(start, wall, tolerance=0.35)
    assert len(plan.poses) > 0 and math.dist(conv.path_to_array(plan)[-1, :2], wall[:2]) <= 0.35
    # An empty start frame means "the node's current start" -- none is known yet.
    plan = call(start, goal, start_frame="")
    assert len(plan.poses) == 0
    d = h.wait_diags(n + 4)[n + 3]
    assert d.message == "invalid_input" and "no start pose known" in kv(d)["message"]
    h.send_start(*start)
    assert len(call(start, goal, start_frame="").poses) > 0
    # A goal in another frame.
    assert len(call(start, goal, goal_frame="odom").poses) == 0
    assert "not the map frame" in kv(h.wait_diags(n + 6)[n + 5])["message"]


# ============================================================================ preemption
def serpentine_map(size: int = 700, resolution: float = 0.05) -> GridMap:
    """Long horizontal walls with alternating gaps: A* has to expand most of the map."""
    data = np.zeros((size, size), dtype=np.int8)
    for i, r in enumerate(range(4, size - 4, 6)):
        data[r, :] = 100
        if i % 2:
            data[r, :4] = 0
        else:
            data[r, -4:] = 0
    return GridMap(width=size, height=size, resolution=resolution, data=data)


def test_new_goal_preempts_running_plan(setup, monkeypatch):
    """A new goal cancels the plan in progress: the first plan is held (an event) until its
    cancel flag is set, then runs the real search, which must notice the flag."""
    entered, cancel_seen = threading.Event(), threading.Event()
    real_plan = Planner.plan

    def held_first_plan(self, grid, *args, cancel=None, **kwargs):
        if not entered.is_set():
            entered.set()
            if cancel.wait(10.0):  # set by the second goal's arrival
                cancel_seen.set()
        return real_plan(self, grid, *args, cancel=cancel, **kwargs)

    monkeypatch.setattr(Planner, "plan", held_first_plan)
    node, h = setup(algorithm="astar", robot_radius=0.0, max_planning_time=60.0)
    grid = serpentine_map()
    h.send_map(grid)
    start = (*cell_xy(grid, 1, 1), 0.0)
    far = (*cell_xy(grid, grid.height - 2, 1), 0.0)
    near = (*cell_xy(grid, 2, 30), 0.0)
    h.send_start(*start)
    n = h.send_goal(*far)
    assert h.spin(entered.is_set)  # the far plan is now running
    assert len(h.diags()) == n
    h.send_goal(*near)
    diags = h.wait_diags(n + 2, timeout_s=10.0)
    assert cancel_seen.is_set()
    first, second = diags[n], diags[n + 1]
    assert first.message == "cancelled", kv(first)
    assert first.level == DiagnosticStatus.WARN
    assert kv(first)["superseded_by"] == kv(second)["request_id"]
    assert second.message == "ok"
    # Only the newest plan was published: one publisher, delivered in order, so once the
    # second plan's path is here an earlier one would have arrived before it.
    stamp = kv(second)["plan_stamp"]
    assert h.spin(lambda: any(conv.stamp_key(p.header.stamp) == stamp
                              for p in h.got["smoothed"]))
    assert [conv.stamp_key(p.header.stamp) for p in h.got["smoothed"]] == [stamp]
    end = conv.path_to_array(h.got["smoothed"][0])[-1, :2]
    assert math.dist(end, near[:2]) <= grid.resolution


def test_max_planning_time_gives_timeout(setup):
    # 1500 x 1500 serpentine: plain A* expands about 2 million cells, far more than any
    # machine does in 10 ms, so the limit decides, not the machine's speed. The generous
    # result timeout covers a first plan that still has to load compiled kernels.
    node, h = setup(algorithm="astar", robot_radius=0.0, max_planning_time=0.01)
    grid = serpentine_map(1500)
    h.send_map(grid)
    h.send_start(*cell_xy(grid, 1, 1))
    d = h.goal_result(*cell_xy(grid, grid.height - 2, 1), timeout_s=60.0)
    assert d.message == "timeout" and d.level == DiagnosticStatus.ERROR
    assert not h.got["smoothed"]


# ============================================================================ bad inputs
def test_bad_inputs_are_reported_and_node_keeps_serving(setup):
    node, h = setup()
    grid = room_map()
    start = (*cell_xy(grid, 3, 3), 0.0)
    goal = (*cell_xy(grid, 25, 35), 0.0)

    # No map yet.
    h.send_start(*start)
    d = h.goal_result(*goal)
    assert d.message == "invalid_input" and "no map" in kv(d)["message"]

    h.send_map(grid)
    assert h.goal_result(*goal).message == "ok"

    # Malformed maps are rejected and the previous map is kept.
    bad = conv.grid_map_to_occupancy_grid(grid)
    bad.info.width = 41
    h.send_map(bad)
    d = h.diags("map")[-1]
    assert d.message == "invalid_input" and d.level == DiagnosticStatus.ERROR
    assert "width*height" in kv(d)["message"]
    for mutate, text in ((lambda m: setattr(m.info, "resolution", float("nan")), "resolution"),
                         (lambda m: setattr(m.info.origin.position, "x", float("inf")), "origin"),
                         (lambda m: setattr(m.header, "frame_id", ""), "frame_id"),
                         (lambda m: setattr(m.header, "frame_id", "odom"), "frame")):
        bad = conv.grid_map_to_occupancy_grid(grid)
        mutate(bad)
        h.send_map(bad)
        assert h.diags("map")[-1].message == "invalid_input"
        assert text in kv(h.diags("map")[-1])["message"]
    bad = conv.grid_map_to_occupancy_grid(grid)
    bad.data[5] = 101
    h.send_map(bad)
    assert "-1..100" in kv(h.diags("map")[-1])["message"]

    # Goals that cannot be planned.
    cases = [
        ((5.0, 5.0, 0.0, "map"), "goal_outside_map", "outside"),
        ((*cell_xy(grid, 10, 20), 0.0, "map"), "goal_occupied", "obstacle"),
        ((*cell_xy(grid, 6, 6), 0.0, "map"), "goal_occupied", "obstacle"),  # unknown cells
        ((*goal[:2], 0.0, "odom"), "invalid_input", "not the map frame"),
        ((float("nan"), 0.0, 0.0, "map"), "invalid_input", "not finite"),
    ]
    for (x, y, yaw, frame), status, text in cases:
        d = h.goal_result(x, y, yaw, frame)
        assert d.message == status and text in kv(d)["message"], (status, kv(d))
        assert d.level == DiagnosticStatus.ERROR

    # A zero quaternion goal is rejected.
    msg = PoseStamped()
    msg.header.frame_id = "map"
    msg.pose.position.x, msg.pose.position.y = goal[:2]
    msg.pose.orientation.w = 0.0
    n = len(h.diags())
    h.goal_pub.publish(msg)
    d = h.wait_diags(n + 1)[n]
    assert d.message == "invalid_input" and "zero length" in kv(d)["message"]

    # NaN and foreign-frame starts are rejected; the previous start stays.
    h.send_start(float("nan"), 1.0)
    h.send_start(0.5, 0.5, frame="odom")
    starts = h.wait_diags(2, "start")
    assert [s.message for s in starts] == ["invalid_input", "invalid_input"]
    assert node.current_start()[0] == pytest.approx(start)

    # Everything above was survived: the next valid goal plans on the old map.
    n_published = len(h.got["smoothed"])
    assert h.goal_result(*goal).message == "ok"
    assert h.spin(lambda: len(h.got["smoothed"]) > n_published)
    assert_path_ok(h.got["smoothed"][-1], start, goal, grid)


def test_no_start_known(setup):
    node, h = setup()
    h.send_map(room_map())
    d = h.goal_result(0.5, 0.5)
    assert d.message == "invalid_input" and "no start pose known" in kv(d)["message"]


# ============================================================================ parameters
def test_parameter_validation_and_rebuild(setup):
    node, h = setup()
    grid = room_map()
    h.send_map(grid)
    bad = [("robot_radius", -0.1), ("algorithm", "dijkstra"), ("max_velocity", 0.0),
           ("smoother", "spline"), ("start", [1.0]), ("start", "here"),
           ("occupied_threshold", 0), ("weight", 0.5), ("weight", 2 * MAX_WEIGHT)]
    for name, value in bad:
        res = node.set_parameters([Parameter(name, value=value)])[0]
        assert not res.successful, (name, value)
    assert not node.set_parameters([Parameter("map_topic", value="other")])[0].successful
    assert node.get_parameter("robot_radius").value == RADIUS
    # The node takes every weight the API takes (search.MAX_WEIGHT), not only up to 100.
    assert node.set_parameters([Parameter("weight", value=MAX_WEIGHT)])[0].successful
    assert node.set_parameters([Parameter("weight", value=1.5)])[0].successful

    # Accepted changes rebuild the planner: a 0.45 m radius closes the 0.7 m gap between
    # the inner wall and the border (and blocks the start next to the border).
    start = (*cell_xy(grid, 3, 3), 0.0)
    goal = (*cell_xy(grid, 4, 36), 0.0)
    h.send_start(*start)
    assert node.set_parameters([Parameter("algorithm", value="astar")])[0].successful
    d = h.goal_result(*goal)
    assert d.message == "ok" and kv(d)["algorithm"] == "astar"
    assert node.set_parameters([Parameter("robot_radius", value=0.45)])[0].successful
    d = h.goal_result(*goal, timeout_s=5.0)
    assert d.message in ("start_occupied", "no_path"), kv(d)
    assert node.set_parameters([Parameter("robot_radius", value=RADIUS),
                                Parameter("start", value=[1, 0])])[0].successful
    assert h.goal_result(*goal).message == "ok"


def test_corridor_ramp_fraction_parameter_reaches_the_corridor_options(setup, monkeypatch):
    """corridor_ramp_fraction: start-up override and run-time change -> node.config ->
    the CorridorOptions the corridor smoother plans with; out of range is rejected."""
    from biastar_ms_ros.planning.smoothing.corridor import smoother as corridor_smoother

    seen = []
    real = corridor_smoother.corridor_trajectory

    def spy(pts, inflated, limits, options, **kw):
        seen.append(options.ramp_fraction)
        return real(pts, inflated, limits, options, **kw)

    monkeypatch.setattr(corridor_smoother, "corridor_trajectory", spy)
    node, h = setup(smoother="corridor", corridor_ramp_fraction=0.5)
    assert node.config.corridor_ramp_fraction == 0.5
    grid = room_map()
    h.send_map(grid)
    h.send_start(*cell_xy(grid, 3, 3), 0.0)
    goal = (*cell_xy(grid, 4, 36), 0.0)
    assert h.goal_result(*goal).message == "ok"
    assert seen and seen[-1] == 0.5
    assert node.set_parameters([Parameter("corridor_ramp_fraction", value=2.0)])[0].successful
    assert node.config.corridor_ramp_fraction == 2.0
    assert h.goal_result(*goal).message == "ok"
    assert seen[-1] == 2.0
    for bad in (0.0, 100.0):
        assert not node.set_parameters([Parameter("corridor_ramp_fraction", value=bad)])[0].successful
    assert node.get_parameter("corridor_ramp_fraction").value == 2.0


def test_max_map_cells_rejects_a_larger_map_and_keeps_the_previous(setup):
    """max_map_cells (default io.MAX_MAP_CELLS) rejects a map declaring more cells
    before it is copied or inflated (map invalid_input, the previous map kept)."""
    from biastar_ms_ros.io import MAX_MAP_CELLS

    grid = room_map()
    node, h = setup(max_map_cells=grid.width * grid.height)
    default = PlannerNode(context=node.context, node_name="planner_default")
    try:
        assert default.get_parameter("max_map_cells").value == MAX_MAP_CELLS
    finally:
        default.destroy_node()
    h.send_map(grid)
    assert h.diags("map")[-1].message == "ok"
    wide = GridMap(width=grid.width + 1, height=grid.height, resolution=RES,
                   origin_x=grid.origin_x, origin_y=grid.origin_y)
    h.send_map(wide)
    d = h.diags("map")[-1]
    assert d.message == "invalid_input" and kv(d)["kept_previous"] == "true"
    assert "= 1230 cells, more than max_map_cells = 1200" in kv(d)["message"]
    assert node.grid.width == grid.width
    assert not node.set_parameters([Parameter("max_map_cells", value=10 ** 9)])[0].successful


def test_a_planner_that_cannot_start_releases_its_node(rclpy_context, executor):
    """Invalid start-up parameters raise ValueError, and the node is destroyed at once (its
    name's /rosout publisher is not held until the exception is collected)."""
    with pytest.raises(ValueError, match="algorithm must be one of") as refused:
        PlannerNode(context=rclpy_context, node_name="refused_planner",
                    parameter_overrides=[Parameter("algorithm", value="dijkstra")])
    assert refused.value.__traceback__ is not None  # still references the node
    probe = Node("graph_probe", context=rclpy_context)
    executor.add_node(probe)
    assert "refused_planner" not in [n for n, _ in probe.get_node_names_and_namespaces()]


def test_output_publishers_add_no_qos_event_waitables(rclpy_context):
    """The node's own publishers (plan/*, plan, /diagnostics) create no QoS event handlers
    (each is a waitable the executor polls at every wake-up); its subscriptions keep
    rclpy's default incompatible-QoS and incompatible-type warnings, two each; two more
    are rclpy's own /parameter_events publisher's."""
    node = PlannerNode(context=rclpy_context, node_name="events_probe")
    try:
        handlers = sum(isinstance(w, EventHandler) for w in node.waitables)
        topics = {p.topic_name for p in node.publishers}
        assert {"/plan/smoothed", "/plan/raw", "/plan", "/diagnostics"} <= topics
        assert handlers == 2 * len(list(node.subscriptions)) + 2
    finally:
        node.destroy_node()


def test_declared_parameters_match_config_file():
    import yaml

    from biastar_ms_ros.ros.parameters import parameter_table

    cfg = yaml.safe_load(open(__import__("pathlib").Path(__file__).resolve().parents[2]
                              / "config" / "planner.yaml"))
    params = cfg["planner"]["ros__parameters"]
    table = {name: default for name, default, _ in parameter_table()}
    assert set(params) == set(table) - {"start"}
    for name, value in params.items():
        assert value == table[name], name
    for name, _, desc in parameter_table():
        assert desc.description, name


# ============================================================================ companions
def test_map_publisher_and_goal_sender_with_the_bundled_map(rclpy_context, executor, spin):
    from biastar_ms_ros.io.paper_maps import demo_scenario
    from biastar_ms_ros.ros.goal_sender import GoalSender
    from biastar_ms_ros.ros.map_publisher import MapPublisher

    grid, start, goal = demo_scenario()
    map_node = MapPublisher(context=rclpy_context)  # empty yaml_filename: the bundled map
    executor.add_node(map_node)
    assert np.array_equal(map_node.grid.data, grid.data)
    planner = PlannerNode(context=rclpy_context)
    executor.add_node(planner)
    second = (grid.cell_to_world(40, 3)[0], grid.cell_to_world(40, 3)[1], 0.0)
    sender = GoalSender(start=start, goals=[goal, (100.0, 100.0, 0.0), second],
                        context=rclpy_context)
    executor.add_node(sender)
    assert spin(executor, sender.done.done, 15.0)
    assert sender.done.result() is False  # the goal outside the map failed
    first, outside, third = sender.outcomes
    assert first.ok and third.ok
    assert outside.status == "goal_outside_map" and not outside.ok
    for o, g in ((first, goal), (third, second)):
        for path in (o.raw, o.critical, o.smoothed):
            assert_path_ok(path, start, g, grid)  # the start was sent once, for every goal
        assert o.raw.header.stamp == o.smoothed.header.stamp
    assert "ok | nodes raw" in first.summary()

    # A map that does not load is rejected at run time and the old one stays.
    res = map_node.set_parameters([Parameter("yaml_filename", value="/nonexistent/map.yaml")])
    assert not res[0].successful and "not found" in res[0].reason
    assert np.array_equal(map_node.grid.data, grid.data)


def test_map_publisher_max_cells_caps_the_map_size(rclpy_context, executor, tmp_path):
    """max_cells (default io.MAX_MAP_CELLS, as the CLI's --max-map-cells) refuses a map
    declaring more cells: at start-up with MapLoadError, at run time by rejecting the change."""
    from biastar_ms_ros.io import MAX_MAP_CELLS, MapLoadError
    from biastar_ms_ros.io.paper_maps import demo_scenario
    from biastar_ms_ros.ros.map_publisher import MapPublisher

    grid, _, _ = demo_scenario()
    cells = grid.width * grid.height
    with pytest.raises(MapLoadError, match="more than the maximum") as refused:
        MapPublisher(context=rclpy_context, node_name="refused_map_publisher",
                     parameter_overrides=[Parameter("max_cells", value=cells - 1)])
    # The refused node is gone at once (not when the exception is collected: until then it
    # would hold its name's /rosout publisher), though the exception still references it.
    assert refused.value.__traceback__ is not None
    probe = Node("graph_probe", context=rclpy_context)
    executor.add_node(probe)
    assert "refused_map_publisher" not in [n for n, _ in probe.get_node_names_and_namespaces()]
    node = MapPublisher(context=rclpy_context,
                        parameter_overrides=[Parameter("max_cells", value=cells)])
    executor.add_node(node)
    assert np.array_equal(node.grid.data, grid.data)
    # A map one column wider than the cap is refused at run time; the old map stays.
    (tmp_path / "wide.pgm").write_bytes(
        f"P5 {grid.width + 1} {grid.height} 255\n".encode() + bytes(cells + grid.height))
    (tmp_path / "wide.yaml").write_text("image: wide.pgm\nresolution: 0.1\n"
                                        "origin: [0.0, 0.0, 0.0]\nnegate: 0\n"
                                        "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    res = node.set_parameters([Parameter("yaml_filename", value=str(tmp_path / "wide.yaml"))])
    assert not res[0].successful and "more than the maximum" in res[0].reason
    assert np.array_equal(node.grid.data, grid.data)
    default = MapPublisher(context=rclpy_context, node_name="map_publisher_default")
    executor.add_node(default)
    assert default.get_parameter("max_cells").value == MAX_MAP_CELLS
    assert not default.set_parameters([Parameter("max_cells", value=1)])[0].successful  # read-only


def test_goal_sender_arguments():
    from biastar_ms_ros.ros.goal_sender import parse_args

    a = parse_args(["--start", "1", "2", "0.5", "--goal", "3", "4", "0", "--goal", "5", "6", "1"])
    assert a.start == [1.0, 2.0, 0.5] and a.goal == [[3.0, 4.0, 0.0], [5.0, 6.0, 1.0]]


def test_demo_runs_and_writes_png(tmp_path):
    from biastar_ms_ros import demo
    from biastar_ms_ros.io.paper_maps import DEMO_MAP_YAML

    out = tmp_path / "demo.png"
    assert demo.main(["--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # A goal in the border wall: the demo reports the failure with a non-zero status.
    assert demo.main(["--out", str(tmp_path / "bad.png"), "--map", str(DEMO_MAP_YAML),
                      "--start", "0.35", "0.35", "0", "--goal", "0.05", "0.05", "0"]) == 1


def test_costmap_mode_with_the_map_publishers_costmap(rclpy_context, executor, spin):
    """map_publisher costmap:=true publishes the Nav2-style costmap of the bundled map; the
    planner in map_kind costmap plans on it without inflation of its own."""
    from biastar_ms_ros.planning.costmap import inflate_to_costmap
    from biastar_ms_ros.io.paper_maps import demo_scenario
    from biastar_ms_ros.ros.map_publisher import MapPublisher

    grid, start, goal = demo_scenario()
    map_node = MapPublisher(context=rclpy_context, parameter_overrides=[
        Parameter("costmap", value=True), Parameter("inscribed_radius", value=0.15)])
    executor.add_node(map_node)
    costmap = inflate_to_costmap(grid, 0.15)
    assert np.array_equal(map_node.grid.data, costmap.data)
    node = PlannerNode(context=rclpy_context, parameter_overrides=[
        Parameter("map_kind", value="costmap"), Parameter("robot_radius", value=0.0)])
    executor.add_node(node)
    h = Harness(rclpy_context, executor, spin)
    h.wait_matched(node)
    assert h.spin(lambda: node.grid is not None)
    assert np.array_equal(node.grid.data, costmap.data)
    h.send_start(*start)
    d = h.goal_result(*goal)
    assert d.message == "ok", kv(d)
    assert h.spin(lambda: bool(h.got["smoothed"]))
    pts = conv.path_to_array(h.got["smoothed"][-1])[:, :2]
    cells = costmap.world_to_grid(pts).astype(int)
    assert (costmap.data[cells[:, 0], cells[:, 1]] < 99).all()  # never through inscribed
    assert_path_ok(h.got["smoothed"][-1], start, goal, grid)


def test_every_planner_config_field_is_a_parameter():
    """Every PlannerConfig field (including ones added later) is reachable as a node
    parameter, with PlannerConfig's default."""
    import dataclasses

    from biastar_ms_ros.planning.planner import PlannerConfig
    from biastar_ms_ros.ros.parameters import CONFIG_PARAMS, PARAMETERS

    fields = {f.name for f in dataclasses.fields(PlannerConfig)}
    assert set(CONFIG_PARAMS.values()) == fields
    d = PlannerConfig()
    for p in PARAMETERS:
        if p.field:
            assert p.default == getattr(d, p.field), p.name
