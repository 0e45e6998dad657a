"""Bad input, row by row: every row of the table in ``docs/robustness.md`` has a test here.

Each test starts a planner node and the test harness of ``test_planner_node.py`` on the
fixture executor, feeds one bad input and checks

* the documented status (``/diagnostics`` message and level, the ``status`` key),
* one clear log line (read back from ``/rosout``, where rclpy logging also goes),
* that the node keeps working: a valid goal afterwards is planned and published.
"""
from __future__ import annotations

import math
import threading

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid
from nav_msgs.srv import GetPlan
from rcl_interfaces.msg import Log
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.inflation import inflate
from biastar_ms_ros.planning.planner import Planner
from biastar_ms_ros.ros import messages as conv
from fake_clock import fake_clock
from test_planner_node import RADIUS, Harness, assert_path_ok, cell_xy, kv, room_map
from test_planner_node import setup  # noqa: F401  (pytest fixture)

NAN, INF = float("nan"), float("inf")
OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
#: /rosout is transient_local: a subscriber created after the node still gets its log lines.
ROSOUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


# ============================================================================ helpers
class Rig:
    """A planner node, the harness of test_planner_node and the planner's log lines."""

    def __init__(self, node, h: Harness):
        self.node, self.h = node, h
        self.logs: list[Log] = []
        h.node.create_subscription(Log, "/rosout", self.logs.append, ROSOUT_QOS)
        self.grid = room_map()
        self.start = (*cell_xy(self.grid, 3, 3), 0.0)
        self.goal = (*cell_xy(self.grid, 25, 35), 0.5)  # behind the inner wall

    def log(self, text: str, level: int | None = None, timeout_s: float = 3.0) -> Log:
        """The planner's first log line containing ``text`` (and of ``level``)."""
        def find():
            return next((m for m in self.logs if m.name == self.node.get_name()
                         and text in m.msg and (level is None or m.level == level)), None)
        assert self.h.spin(lambda: find() is not None, timeout_s), \
            f"no log line with {text!r}: {[m.msg for m in self.logs]}"
        return find()

    def expect(self, diag: DiagnosticStatus, status: str, level: int, text: str = "") -> dict:
        """Check a diagnostics status (status, level, ``text`` in its message) and the log
        line of the same event; returns the diagnostics key/values."""
        values = kv(diag)
        assert diag.message == status and values["status"] == status, values
        assert diag.level == level, (diag.level, values)
        assert text in values["message"], values
        if diag.name.endswith(": plan"):  # "plan <id> (<source>) ok: ..." / "failed: ..."
            head = f"plan {values['request_id']} ({values['source']}) "
            head += "ok: " if status == "ok" else f"failed: {status}: "
            line = self.log(head, Log.ERROR if level == ERROR else None)
        else:  # "rejected map: ..." / "rejected start on '...': ..."
            line = self.log(text, Log.ERROR)
        assert text in line.msg, line.msg
        return values

    def post_goal(self, x, y, q=None, frame="map", z=0.0) -> DiagnosticStatus:
        """Publish a goal (``q`` = (x, y, z, w), default yaw 0) and return its diagnostics."""
        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = x, y, z
        o = msg.pose.orientation
        o.x, o.y, o.z, o.w = q if q is not None else (0.0, 0.0, 0.0, 1.0)
        n = len(self.h.diags())
        self.h.goal_pub.publish(msg)
        return self.h.wait_diags(n + 1)[n]

    def set_start(self, x: float, y: float, yaw: float = 0.0) -> None:
        """Publish a start on ``initialpose`` and wait until the node uses it."""
        msg = PoseWithCovarianceStamped()
        msg.header.frame_id = "map"
        msg.pose.pose = conv.xyyaw_to_pose(x, y, yaw)
        self.h.init_pub.publish(msg)
        assert self.h.spin(lambda: self.node.current_start()[0] == pytest.approx((x, y, yaw)))

    def map_diag(self, msg: OccupancyGrid) -> DiagnosticStatus:
        self.h.send_map(msg)
        return self.h.diags("map")[-1]

    def still_plans(self, grid: GridMap | None = None) -> None:
        """The node keeps working: a valid goal is planned and its path published."""
        grid = grid or self.grid
        n_pub = len(self.h.got["smoothed"])
        d = self.h.goal_result(*self.goal)
        assert d.message == "ok", kv(d)
        assert self.h.spin(lambda: len(self.h.got["smoothed"]) > n_pub)
        assert_path_ok(self.h.got["smoothed"][-1], self.start, self.goal, grid)


def hold_first_plan(monkeypatch, timeout_s: float) -> tuple[threading.Event, threading.Event]:
    """Make the node's first plan wait (up to ``timeout_s``) until ``release`` is set; it
    sets ``entered`` when it starts. Stands in for a long search, deterministically."""
    entered, release = threading.Event(), threading.Event()
    real_plan = Planner.plan

    def held_first_plan(self, grid, *args, **kwargs):
        if not entered.is_set():
            entered.set()
            release.wait(timeout_s)
        return real_plan(self, grid, *args, **kwargs)

    monkeypatch.setattr(Planner, "plan", held_first_plan)
    return entered, release


def hold_first_plan_until_cancelled(monkeypatch, timeout_s: float = 30.0) -> threading.Event:
    """Make the node's first plan wait (up to ``timeout_s``) until its request is cancelled
    (its ``cancel`` event), then plan (and so end ``cancelled``); the returned event is set
    when it starts waiting. A long search that only a cancellation ends, with no timer."""
    entered = threading.Event()
    real_plan = Planner.plan

    def held_first_plan(self, grid, *args, **kwargs):
        if not entered.is_set():
            entered.set()
            kwargs["cancel"].wait(timeout_s)
        return real_plan(self, grid, *args, **kwargs)

    monkeypatch.setattr(Planner, "plan", held_first_plan)
    return entered


@pytest.fixture
def rig(setup):  # noqa: F811
    """Planner (radius 0.1 m) with the room map and a start already received."""
    node, h = setup()
    r = Rig(node, h)
    h.send_map(r.grid)
    r.set_start(*r.start)
    return r


def map_msg(grid: GridMap) -> OccupancyGrid:
    return conv.grid_map_to_occupancy_grid(grid)


def open_map() -> GridMap:
    """16 x 12 free cells of 0.25 m (exact in binary), origin (-2, -1.5): no walls, so the
    map's own border cells are free."""
    return GridMap(width=16, height=12, resolution=0.25, origin_x=-2.0, origin_y=-1.5)


def pocket_map() -> GridMap:
    """The room map plus a closed box (rows 10..17, cols 27..34) with free cells inside."""
    g = room_map()
    data = g.data.copy()
    data[10:18, 27:35] = 100
    data[12:16, 29:33] = 0
    return GridMap(width=g.width, height=g.height, resolution=g.resolution,
                   origin_x=g.origin_x, origin_y=g.origin_y, data=data)


def yaw_quaternion(yaw: float, scale: float = 1.0) -> tuple[float, float, float, float]:
    return 0.0, 0.0, scale * math.sin(0.5 * yaw), scale * math.cos(0.5 * yaw)


# ============================================================================ maps rejected
def _shorter_data(m):
    m.data = m.data[:-1]


def _zero_width(m):
    m.info.width = 0
    m.data = []


def _value(v):
    def mutate(m):
        m.data[37] = v
    return mutate


def _set_info(field_name, value):
    return lambda m: setattr(m.info, field_name, value)


BAD_MAPS = [
    ("map_data_length", _shorter_data, "width*height"),
    ("map_zero_width", _zero_width, "is not positive"),
    ("map_resolution_zero", _set_info("resolution", 0.0), "resolution must be finite and > 0"),
    ("map_resolution_negative", _set_info("resolution", -0.05), "resolution must be finite"),
    ("map_resolution_nan", _set_info("resolution", NAN), "resolution must be finite"),
    ("map_value_above_100", _value(101), "values must lie in -1..100"),
    ("map_value_below_minus_1", _value(-2), "values must lie in -1..100"),
    ("map_other_frame", lambda m: setattr(m.header, "frame_id", "odom"), "is not map_frame"),
]


@pytest.mark.parametrize("mutate, text", [r[1:] for r in BAD_MAPS], ids=[r[0] for r in BAD_MAPS])
def test_bad_map_rejected_previous_kept(rig, mutate, text):
    msg = map_msg(rig.grid)
    mutate(msg)
    d = rig.map_diag(msg)
    values = rig.expect(d, "invalid_input", ERROR, text)
    assert values["kept_previous"] == "true"
    assert "the previous map is kept" in rig.log(text).msg
    rig.still_plans()  # on the previous map: through the gap of the inner wall
    rows = rig.grid.world_to_grid(conv.path_to_array(rig.h.got["raw"][-1])[:, :2])[:, 0]
    assert rows.max() >= 22


# ============================================================================ odd maps accepted
def test_map_1x1(rig):
    g = GridMap(width=1, height=1, resolution=0.1, origin_x=0.0, origin_y=0.0)
    d = rig.map_diag(map_msg(g))
    assert d.message == "ok" and kv(d)["free_cells"] == "1"
    rig.set_start(0.05, 0.05)
    d = rig.post_goal(0.05, 0.05)  # the only cell: start == goal
    rig.expect(d, "ok", OK, "")
    assert kv(d)["smoothed_points"] == "1"
    d = rig.post_goal(0.15, 0.05)
    rig.expect(d, "goal_outside_map", ERROR, "is outside the map")
    rig.h.send_map(rig.grid)
    rig.set_start(*rig.start)
    rig.still_plans()


@pytest.mark.parametrize("value", [100, -1], ids=["map_all_obstacle", "map_all_unknown"])
def test_map_without_free_cells(rig, value):
    g = rig.grid
    full = GridMap(width=g.width, height=g.height, resolution=g.resolution,
                   origin_x=g.origin_x, origin_y=g.origin_y,
                   data=np.full((g.height, g.width), value, np.int8))
    d = rig.map_diag(map_msg(full))
    assert d.message == "ok" and kv(d)["free_cells"] == "0"
    rig.log("0 free cells after inflation")
    d = rig.post_goal(*rig.goal[:2])
    rig.expect(d, "start_occupied", ERROR, "start cell (3, 3) is inside an obstacle")
    if value == -1:  # unknown cells are free when unknown_is_obstacle is false
        assert rig.node.set_parameters([Parameter("unknown_is_obstacle", value=False)])[0] \
            .successful
        assert rig.post_goal(*rig.goal[:2]).message == "ok"
        assert rig.node.set_parameters([Parameter("unknown_is_obstacle", value=True)])[0] \
            .successful
    rig.h.send_map(rig.grid)
    rig.still_plans()


# ============================================================================ goals
def _goal_rows():
    g = room_map()
    x, y = cell_xy(g, 25, 35)
    return [
        ("goal_nan_x", dict(x=NAN, y=y), "invalid_input", "position is not finite"),
        ("goal_inf_y", dict(x=x, y=INF), "invalid_input", "position is not finite"),
        ("goal_nan_z", dict(x=x, y=y, z=NAN), "invalid_input", "position is not finite"),
        ("goal_nan_quaternion", dict(x=x, y=y, q=(0.0, 0.0, NAN, 1.0)), "invalid_input",
         "orientation is not finite"),
        ("goal_zero_quaternion", dict(x=x, y=y, q=(0.0, 0.0, 0.0, 0.0)), "invalid_input",
         "zero length"),
        ("goal_other_frame", dict(x=x, y=y, frame="odom"), "invalid_input",
         "goal frame 'odom' is not the map frame 'map'"),
        ("goal_empty_frame", dict(x=x, y=y, frame=""), "invalid_input",
         "is not the map frame"),
        ("goal_outside_map", dict(x=5.0, y=5.0), "goal_outside_map", "is outside the map"),
        ("goal_in_wall", dict(x=cell_xy(g, 10, 20)[0], y=cell_xy(g, 10, 20)[1]),
         "goal_occupied", "inside an obstacle or its inflation zone"),
        ("goal_in_inflation_zone", dict(x=cell_xy(g, 10, 21)[0], y=cell_xy(g, 10, 21)[1]),
         "goal_occupied", "goal cell (10, 21) is inside an obstacle or its inflation zone"),
        ("goal_in_unknown", dict(x=cell_xy(g, 6, 6)[0], y=cell_xy(g, 6, 6)[1]),
         "goal_occupied", "inside an obstacle"),
    ]


GOAL_ROWS = _goal_rows()


@pytest.mark.parametrize("pose, status, text", [r[1:] for r in GOAL_ROWS],
                         ids=[r[0] for r in GOAL_ROWS])
def test_bad_goal(rig, pose, status, text):
    assert not rig.h.got["smoothed"]
    d = rig.post_goal(**pose)
    rig.expect(d, status, ERROR, text)
    assert not rig.h.got["smoothed"]  # nothing published for a failed request
    rig.still_plans()


def test_goal_in_inflation_zone_with_tolerance_moves_to_nearest_free_cell(rig):
    x, y = cell_xy(rig.grid, 10, 21)
    assert rig.node.set_parameters([Parameter("tolerance", value=0.25)])[0].successful
    rig.expect(rig.post_goal(x, y), "ok", OK, "")
    assert rig.h.spin(lambda: bool(rig.h.got["smoothed"]))
    end = conv.path_to_array(rig.h.got["smoothed"][-1])[-1, :2]
    assert math.dist(end, (x, y)) <= 0.25 + 1e-9
    assert inflate(rig.grid, RADIUS).points_free(end[None, :]).all()


def test_goal_in_enclosed_pocket(rig):
    grid = pocket_map()
    rig.h.send_map(grid)
    x, y = cell_xy(grid, 13, 30)
    assert not inflate(grid, RADIUS).blocked[13, 30]  # free, but walled in
    rig.expect(rig.post_goal(x, y), "no_path", ERROR, "goal cell (13, 30) is not reachable")
    rig.still_plans(grid)


def test_goal_with_non_normalised_quaternion(rig):
    yaw = 0.7
    d = rig.post_goal(*rig.goal[:2], q=yaw_quaternion(yaw, scale=3.5))
    rig.expect(d, "ok", OK, "")
    assert rig.h.spin(lambda: bool(rig.h.got["smoothed"]))
    assert conv.path_to_array(rig.h.got["smoothed"][-1])[-1, 2] == pytest.approx(yaw)


BORDER_ROWS = [
    # (id, point relative to the map: fraction of width/height or an exact edge)
    ("goal_on_lower_left_corner", (-2.0, -1.5), "ok", (0, 0)),
    ("goal_on_left_edge", (-2.0, 0.0), "ok", (6, 0)),
    ("goal_on_right_edge", (2.0, 0.0), "goal_outside_map", None),
    ("goal_on_top_edge", (0.0, 1.5), "goal_outside_map", None),
    ("goal_just_inside_top_right", (2.0 - 1e-9, 1.5 - 1e-9), "ok", (11, 15)),
]


@pytest.mark.parametrize("xy, status, cell", [r[1:] for r in BORDER_ROWS],
                         ids=[r[0] for r in BORDER_ROWS])
def test_goal_on_map_border(rig, xy, status, cell):
    """Cells are half-open: the edge at the origin belongs to the map, the far edge
    (origin + width * resolution) does not."""
    grid = open_map()
    rig.h.send_map(grid)
    rig.set_start(0.125, 0.125)
    d = rig.post_goal(*xy)
    if status == "ok":
        values = rig.expect(d, "ok", OK, "")
        assert values["goal_cell"] == f"[{cell[0]}, {cell[1]}]"
        assert rig.h.spin(lambda: bool(rig.h.got["smoothed"]))
        end = conv.path_to_array(rig.h.got["smoothed"][-1])[-1, :2]
        assert end == pytest.approx(grid.cell_to_world(*cell))  # the centre of that cell
    else:
        rig.expect(d, status, ERROR, "is outside the map")
    rig.h.send_map(rig.grid)
    rig.set_start(*rig.start)
    rig.still_plans()


def test_start_equals_goal(rig):
    d = rig.post_goal(*rig.start[:2], q=yaw_quaternion(1.0))
    values = rig.expect(d, "ok", OK, "")
    assert values["start_cell"] == values["goal_cell"] == "[3, 3]"
    assert values["smoothed_points"] == "1" and values["smoothed_length_m"] == "0"
    assert rig.h.spin(lambda: bool(rig.h.got["smoothed"]) and bool(rig.h.got["trajectory"]))
    path = conv.path_to_array(rig.h.got["smoothed"][-1])
    assert path.shape == (1, 3) and path[0, 2] == pytest.approx(1.0)
    assert len(rig.h.got["trajectory"][-1].points) == 1
    rig.still_plans()


def test_goal_before_any_map(setup):  # noqa: F811
    node, h = setup(start=[-0.65, -1.65, 0.0])
    r = Rig(node, h)
    r.expect(r.post_goal(*r.goal[:2]), "invalid_input", ERROR, "no map received yet on 'map'")
    h.send_map(r.grid)
    r.still_plans()


# ============================================================================ starts
START_ROWS = [
    ("start_nan_x", dict(x=NAN, y=0.0), "position is not finite"),
    ("start_inf_y", dict(x=0.0, y=-INF), "position is not finite"),
    ("start_zero_quaternion", dict(x=0.0, y=0.0, q=(0.0, 0.0, 0.0, 0.0)), "zero length"),
    ("start_other_frame", dict(x=0.0, y=0.0, frame="odom"), "is not the map frame"),
    ("start_pose_nan", dict(x=NAN, y=0.0, topic="start_pose"), "position is not finite"),
]


@pytest.mark.parametrize("pose, text", [r[1:] for r in START_ROWS],
                         ids=[r[0] for r in START_ROWS])
def test_bad_start_rejected_previous_kept(rig, pose, text):
    topic = pose.pop("topic", "initialpose")
    frame = pose.pop("frame", "map")
    q = pose.pop("q", (0.0, 0.0, 0.0, 1.0))
    msg = PoseWithCovarianceStamped() if topic == "initialpose" else PoseStamped()
    msg.header.frame_id = frame
    p = msg.pose.pose if topic == "initialpose" else msg.pose
    p.position.x, p.position.y = pose["x"], pose["y"]
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = q
    (rig.h.init_pub if topic == "initialpose" else rig.h.start_pub).publish(msg)
    d = rig.h.wait_diags(1, "start")[0]
    rig.expect(d, "invalid_input", ERROR, text)
    assert rig.log(f"rejected start on '{topic}'", Log.ERROR)
    assert rig.node.current_start() == (pytest.approx(rig.start), "initialpose")
    rig.still_plans()


@pytest.mark.parametrize("where, status, text", [
    ("outside", "start_outside_map", "start (9.000, 9.000) is outside the map"),
    ("wall", "start_occupied", "start cell (10, 20) is inside an obstacle"),
], ids=["start_outside_map", "start_in_wall"])
def test_start_that_cannot_be_planned_from(rig, where, status, text):
    xy = (9.0, 9.0) if where == "outside" else cell_xy(rig.grid, 10, 20)
    rig.set_start(*xy)
    rig.expect(rig.post_goal(*rig.goal[:2]), status, ERROR, text)
    rig.set_start(*rig.start)
    rig.still_plans()


@pytest.mark.parametrize("start, tolerance, text", [
    ((NAN, 0.0, 0.0), 0.0, "start: position is not finite"),
    ((0.0, INF, 0.0), 0.0, "start: position is not finite"),
    (None, NAN, "tolerance must be finite and >= 0"),
    (None, -1.0, "tolerance must be finite and >= 0"),
], ids=["service_start_nan", "service_start_inf", "service_tolerance_nan",
        "service_tolerance_negative"])
def test_bad_plan_path_request(rig, start, tolerance, text):
    req = GetPlan.Request()
    req.start.header.frame_id = "map"
    req.start.pose = conv.xyyaw_to_pose(*rig.start)
    if start is not None:
        req.start.pose.position.x, req.start.pose.position.y = start[:2]
    req.goal.header.frame_id = "map"
    req.goal.pose = conv.xyyaw_to_pose(*rig.goal)
    req.tolerance = tolerance
    fut = rig.h.client.call_async(req)
    assert rig.h.spin(fut.done)
    assert len(fut.result().plan.poses) == 0
    rig.expect(rig.h.wait_diags(1)[0], "invalid_input", ERROR, text)
    assert rig.log("(plan_path) failed: invalid_input", Log.ERROR)
    rig.still_plans()


# ============================================================================ map replaced
def test_map_replaced_while_a_plan_runs(rig, monkeypatch):
    """A plan that started on map A finishes after map B arrived: the result computed on A
    is not published; the request is planned again on B and that plan is published."""
    entered, release = hold_first_plan(monkeypatch, 30.0)
    n = rig.h.send_goal(*rig.goal)
    assert rig.h.spin(entered.is_set)
    # Map B: the gap of the inner wall moves from the top (rows >= 22) to the bottom.
    data = rig.grid.data.copy()
    data[1:29, 20] = 100
    data[1:8, 20] = 0
    g = rig.grid
    map_b = GridMap(width=g.width, height=g.height, resolution=g.resolution,
                    origin_x=g.origin_x, origin_y=g.origin_y, data=data)
    rig.h.send_map(map_b)
    release.set()
    d = rig.h.wait_diags(n + 1)[n]
    values = rig.expect(d, "ok", OK, "")
    # One publisher, delivered in order: once the re-plan's path is here, a path planned on
    # map A would have arrived before it.
    stamp = values["plan_stamp"]
    assert rig.h.spin(lambda: any(conv.stamp_key(p.header.stamp) == stamp
                                  for p in rig.h.got["smoothed"]))
    assert [conv.stamp_key(p.header.stamp) for p in rig.h.got["smoothed"]] == [stamp]
    smoothed = conv.path_to_array(rig.h.got["smoothed"][0])[:, :2]
    assert inflate(map_b, RADIUS).points_free(smoothed).all(), "published path crosses map B"
    # raw / critical / trajectory follow the answer (plan/smoothed): wait for that plan's raw
    assert rig.h.spin(lambda: any(conv.stamp_key(p.header.stamp) == stamp
                                  for p in rig.h.got["raw"]))
    raw = [p for p in rig.h.got["raw"] if conv.stamp_key(p.header.stamp) == stamp][-1]
    rows = map_b.world_to_grid(conv.path_to_array(raw)[:, :2])[:, 0]
    assert rows.min() < 8  # through the new gap
    assert values["replans"] == "1", values
    rig.log("re-planning on the current map", Log.INFO)
    rig.still_plans(map_b)


def test_same_map_republished_while_a_plan_runs_does_not_replan(rig, monkeypatch):
    entered, release = hold_first_plan(monkeypatch, 30.0)
    n = rig.h.send_goal(*rig.goal)
    assert rig.h.spin(entered.is_set)
    rig.h.send_map(rig.grid)  # a periodic map server: same content, new message
    release.set()
    values = rig.expect(rig.h.wait_diags(n + 1)[n], "ok", OK, "")
    assert "replans" not in values
    assert rig.h.spin(lambda: bool(rig.h.got["smoothed"]))


# ============================================================================ parameters
PARAM_ROWS = [
    # (id, parameters, reason text, the node's log / diagnostics text or None)
    # rclpy itself rejects range, type and read-only violations before the node's own
    # validation; the node's pre-set check still logs and diagnoses the range violations.
    ("param_radius_negative", [("robot_radius", -0.1)], "out of range",
     "robot_radius must lie in"),
    ("param_velocity_nan", [("max_velocity", NAN)], "out of range", "max_velocity must lie in"),
    ("param_radius_wrong_type", [("robot_radius", "big")], "Wrong parameter type",
     "robot_radius must be of type DOUBLE, got STRING"),
    ("param_read_only_topic", [("map_topic", "other")], "read-only",
     "map_topic is read-only"),
    ("param_unknown_algorithm", [("algorithm", "dijkstra")], "algorithm must be one of",
     "algorithm must be one of"),
    ("param_unknown_smoother", [("smoother", "spline")], "smoother must be one of",
     "smoother must be one of"),
    ("param_velocity_zero", [("max_velocity", 0.0)], "out of range",
     "max_velocity must lie in [0.001, 100.0]"),
    # issue 16: absurd values that cost unbounded samples (PlannerConfig's ranges).
    ("param_sample_period_tiny", [("sample_period", 1e-5)], "out of range",
     "sample_period must lie in [0.001, 10.0]"),
    ("param_velocity_tiny", [("max_velocity", 1e-6)], "out of range",
     "max_velocity must lie in [0.001, 100.0]"),
    ("param_acceleration_tiny", [("max_acceleration", 1e-9)], "out of range",
     "max_acceleration must lie in [0.001, 1000.0]"),
    ("param_ramp_fraction_zero", [("corridor_ramp_fraction", 0.0)], "out of range",
     "corridor_ramp_fraction must lie in [0.01, 10.0]"),
    ("param_ramp_fraction_huge", [("corridor_ramp_fraction", 100.0)], "out of range",
     "corridor_ramp_fraction must lie in [0.01, 10.0]"),
    ("param_start_short", [("start", [1.0])], "start must be [x, y] or [x, y, yaw]",
     "start must be [x, y] or [x, y, yaw]"),
    ("param_start_nan", [("start", [NAN, 0.0])], "start must be finite", "start must be finite"),
    ("param_map_kind_unknown", [("map_kind", "nav2")], "map_kind must be one of",
     "map_kind must be one of"),
    ("param_lethal_cost_zero", [("lethal_cost", 0)], "out of range", "lethal_cost must lie in"),
    ("param_cost_weight_nan", [("cost_weight", NAN)], "out of range", "cost_weight must lie in"),
    ("param_cost_weight_negative", [("cost_weight", -1.0)], "out of range",
     "cost_weight must lie in"),
    ("param_atomic_mixed", [("max_velocity", 0.3), ("heuristic", "manhattan")],
     "heuristic must be one of", "heuristic must be one of"),
]


@pytest.mark.parametrize("params, text, logged", [r[1:] for r in PARAM_ROWS],
                         ids=[r[0] for r in PARAM_ROWS])
def test_invalid_parameter_rejected_old_value_kept(rig, params, text, logged):
    before = {name: rig.node.get_parameter(name).value for name, _ in params}
    config = rig.node.config
    result = rig.node.set_parameters_atomically([Parameter(n, value=v) for n, v in params])
    assert not result.successful and text in result.reason, result.reason
    for name, value in before.items():
        assert rig.node.get_parameter(name).value == value, name
    assert rig.node.config == config
    if logged:
        rig.log(f"rejected parameter change: {logged}", Log.WARN)
        diag = rig.h.wait_diags(1, "parameters")[-1]
        assert diag.message == "invalid_input" and diag.level == ERROR, kv(diag)
        assert logged in kv(diag)["message"]
    rig.still_plans()
    assert kv(rig.h.diags()[-1])["algorithm"] == "optimized"


# ============================================================================ costmaps
def test_costmap_mode_with_bad_costmaps(setup):  # noqa: F811
    """map_kind costmap: values outside -1..100 are rejected (the previous costmap kept);
    start or goal on a cell >= lethal_cost ends start_occupied / goal_occupied; a costmap
    without traversable cells is accepted and every goal fails start_occupied."""
    node, h = setup(map_kind="costmap")
    r = Rig(node, h)
    g = r.grid
    data = np.where(g.data == 100, 100, 0).astype(np.int8)
    data[:22, 19] = data[:22, 21] = 99  # inscribed cells beside the inner wall
    data[1:29, 1:19][::3] = 50  # costs
    costmap = GridMap(width=g.width, height=g.height, resolution=g.resolution,
                      origin_x=g.origin_x, origin_y=g.origin_y, data=data)
    assert r.map_diag(map_msg(costmap)).message == "ok"
    r.set_start(*r.start)
    r.expect(r.post_goal(*r.goal[:2]), "ok", OK, "")
    bad = map_msg(costmap)
    bad.data[40] = 120
    r.expect(r.map_diag(bad), "invalid_input", ERROR, "values must lie in -1..100")
    x, y = cell_xy(g, 10, 19)  # inscribed
    r.expect(r.post_goal(x, y), "goal_occupied", ERROR, "goal cell (10, 19) is inside")
    r.set_start(x, y)
    r.expect(r.post_goal(*r.goal[:2]), "start_occupied", ERROR, "start cell (10, 19) is inside")
    full = GridMap(width=g.width, height=g.height, resolution=g.resolution,
                   origin_x=g.origin_x, origin_y=g.origin_y,
                   data=np.full((g.height, g.width), 99, np.int8))
    d = r.map_diag(map_msg(full))
    assert d.message == "ok" and kv(d)["free_cells"] == "0"
    r.set_start(*r.start)
    r.expect(r.post_goal(*r.goal[:2]), "start_occupied", ERROR, "start cell (3, 3) is inside")


# ============================================================================ checked on arrival
def test_bad_goal_under_load_is_rejected_on_arrival(rig, monkeypatch):
    """While a plan runs, a goal outside the map and one in a wall end goal_outside_map /
    goal_occupied at once (checked in the callback, before queueing), with their own log
    lines, and do not cancel the running plan."""
    entered, release = hold_first_plan(monkeypatch, 30.0)
    n = rig.h.send_goal(*rig.goal)
    assert rig.h.spin(entered.is_set)
    d = rig.post_goal(5.0, 5.0)  # arrives while the first plan is held
    rig.expect(d, "goal_outside_map", ERROR, "goal (5.000, 5.000) is outside the map")
    assert "(on arrival)" in kv(d)["message"]
    wall = cell_xy(rig.grid, 10, 20)
    d = rig.post_goal(*wall)
    rig.expect(d, "goal_occupied", ERROR, "goal cell (10, 20) is inside an obstacle")
    assert not release.is_set()
    release.set()
    first = rig.h.wait_diags(n + 3)[n + 2]
    values = rig.expect(first, "ok", OK, "")  # not cancelled by the rejected goals
    assert "superseded_by" not in values


# ============================================================================ responsiveness
def _get_plan_request(start, goal) -> GetPlan.Request:
    req = GetPlan.Request()
    req.start.header.frame_id = req.goal.header.frame_id = "map"
    req.start.pose = conv.xyyaw_to_pose(*start)
    req.goal.pose = conv.xyyaw_to_pose(*goal)
    return req


def test_concurrent_plan_path_calls_do_not_starve_the_executor(rig, monkeypatch):
    """Issue 16: during a long plan, 4 concurrent GetPlan calls must not hold every executor
    thread: a set_parameters call (parameter service) and a goal on goal_pose are answered
    while the plan is still held, i.e. before any GetPlan returns (order of events, not
    timing). Afterwards every GetPlan call gets its own plan."""
    from rcl_interfaces.srv import SetParameters

    entered, release = hold_first_plan(monkeypatch, 30.0)
    h = rig.h
    events: list[str] = []
    n = h.send_goal(*rig.goal)
    assert h.spin(entered.is_set)
    calls = [h.client.call_async(_get_plan_request(rig.start, rig.goal)) for _ in range(4)]
    for i, fut in enumerate(calls):
        fut.add_done_callback(lambda f, i=i: events.append(f"plan_path {i}"))
    params = h.node.create_client(SetParameters, "planner/set_parameters")
    assert h.spin(params.service_is_ready)
    req = SetParameters.Request()
    req.parameters = [Parameter("tolerance", value=0.05).to_parameter_msg()]
    pfut = params.call_async(req)
    pfut.add_done_callback(lambda f: events.append("set_parameters"))
    assert h.spin(pfut.done, 10.0), "set_parameters starved"
    assert pfut.result().results[0].successful
    assert rig.node.get_parameter("tolerance").value == 0.05
    d = rig.post_goal(5.0, 5.0)  # a goal is still served (rejected on arrival)
    events.append("goal_pose " + d.message)
    assert not release.is_set()
    assert events[:2] == ["set_parameters", "goal_pose goal_outside_map"], events
    release.set()
    assert h.spin(lambda: all(f.done() for f in calls), 20.0)
    assert all(len(f.result().plan.poses) > 0 for f in calls)  # served one after another
    first = next(d for d in h.diags() if kv(d)["request_id"] == "1")
    assert first.message == "cancelled" and kv(first)["superseded_by"]


def test_superseded_plan_path_call_is_logged_and_diagnosed(rig, monkeypatch):
    """A plan_path call superseded by a newer goal returns an empty path; the node says
    'superseded' (log line + plan_path diagnostics), not a failure."""
    entered, release = hold_first_plan(monkeypatch, 30.0)
    fut = rig.h.client.call_async(_get_plan_request(rig.start, rig.goal))
    assert rig.h.spin(entered.is_set)
    rig.h.send_goal(*rig.goal)  # supersedes the call
    # Same publisher, in order: once this goal's rejection is back, the one before was queued.
    rig.expect(rig.post_goal(5.0, 5.0), "goal_outside_map", ERROR, "outside the map")
    release.set()
    assert rig.h.spin(fut.done, 10.0)
    assert len(fut.result().plan.poses) == 0
    line = rig.log("superseded by request", Log.WARN)
    assert "plan_path request 1 superseded by request 2: returning an empty path" in line.msg
    d = rig.h.wait_diags(1, "plan_path")[0]
    assert d.message == "superseded" and d.level == WARN
    assert kv(d)["superseded_by"] == "2"


def test_landmark_set_up_of_a_big_map_is_bounded_by_each_plan_and_resumed(setup,  # noqa: F811
                                                                          monkeypatch):
    """Issue 16: the K Dijkstras of the landmark set-up ran when the map arrived, unbounded.
    Now the plans run them within ``max_planning_time``: the first ones say ``timeout``
    naming the landmark set-up, each keeps what it finished, and a later goal is planned.
    The plans' clock is a fake one that moves 1 s at every read (each budget poll), with a
    limit of 100 s: a plan gets about 100 polls (~5 of the 34 Dijkstras), however fast or
    loaded the machine is; the plan after the set-up needs about 10."""
    node, h = setup(landmarks=33, max_planning_time=100.0)
    rig = Rig(node, h)
    rng = np.random.default_rng(2)
    data = np.zeros((700, 700), np.int8)  # ~1 s of set-up: 34 Dijkstras over 0.5 M cells
    for r, c in rng.integers(30, 650, size=(100, 2)):
        data[r:r + 12, c:c + 12] = 100
    grid = GridMap(width=700, height=700, resolution=0.05, data=data)
    assert rig.map_diag(map_msg(grid)).message == "ok"
    rig.set_start(0.5, 0.5)
    fake_clock(monkeypatch, per_read=1.0)
    statuses, messages = [], []
    for _ in range(60):  # a goal 1.4 m away: once the set-up is done, the plan takes ms
        d = h.goal_result(1.5, 1.5, timeout_s=10.0)
        statuses.append(d.message)
        messages.append(kv(d)["message"])
        if d.message == "ok":
            break
    assert statuses[0] == "timeout" and statuses[-1] == "ok", statuses
    assert set(statuses[:-1]) == {"timeout"}, statuses
    assert messages[0].startswith("time limit reached during landmark set-up ("), messages[0]
    line = rig.log("failed: timeout: time limit reached during landmark set-up (", Log.ERROR)
    assert "landmarks ready (kept: the next plan on this map resumes there)" in line.msg
    ready = [int(m.split("(")[1].split(" of ")[0]) for m in messages[:-1]
             if "during landmark set-up" in m]  # (a plan may run out just after it)
    assert ready == sorted(ready), ready  # each plan resumed where the one before stopped


def test_companions_that_fail_to_publish_leave_the_answer(rig, monkeypatch):
    """plan/raw, plan/critical, plan/trajectory and plan/markers go out after the request is
    answered; when publishing them fails, the plan_path call still returns its path (the
    plan/smoothed message, field for field), the diagnostics say ok, one log line names
    the topics, and the next plan publishes all of them."""
    from biastar_ms_ros.ros.outputs import Outputs

    real = Outputs.publish_companions
    calls = []

    def broken_once(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError("publisher gone")
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Outputs, "publish_companions", broken_once)
    h = rig.h
    fut = h.client.call_async(_get_plan_request(rig.start, rig.goal))
    assert h.spin(fut.done, 10.0)
    plan = fut.result().plan
    assert_path_ok(plan, rig.start, rig.goal, rig.grid)
    assert h.spin(lambda: h.got["smoothed"] and h.got["smoothed"][-1] == plan)
    assert h.wait_diags(1)[0].message == "ok"
    line = rig.log("publishing plan/raw, plan/critical, plan/trajectory and plan/markers "
                   "failed", Log.ERROR)
    assert "publisher gone" in line.msg
    assert not h.got["raw"] and not h.got["markers"]
    d = h.goal_result(*rig.goal)  # waits for every plan/* output of this plan
    assert d.message == "ok" and len(calls) == 2
    h.wait_outputs(d)
