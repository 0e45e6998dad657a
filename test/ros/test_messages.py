"""Unit tests of the ROS message conversions, biastar_ms_ros.ros.messages (no DDS, no
executor)."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, Quaternion
from nav_msgs.msg import OccupancyGrid
from std_msgs.msg import Header

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.polyline import headings
from biastar_ms_ros.ros import messages as conv


def sample_grid(yaw: float = 0.0) -> GridMap:
    rng = np.random.default_rng(3)
    data = rng.choice(np.array([-1, 0, 50, 100], dtype=np.int8), size=(7, 11))
    return GridMap(width=11, height=7, resolution=0.05, origin_x=2.0, origin_y=-3.0,
                   origin_yaw=yaw, data=data, frame_id="map")


# ============================================================================ quaternions
@pytest.mark.parametrize("yaw", [0.0, 0.3, -1.2, math.pi / 2, 3.0, -3.0])
def test_yaw_quaternion_round_trip(yaw):
    q = conv.quaternion_from_yaw(yaw)
    assert math.isclose(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2, 1.0)
    assert math.isclose(conv.yaw_from_quaternion(q), yaw, abs_tol=1e-12)


def test_unnormalised_quaternion_is_normalised_and_zero_rejected():
    q = conv.quaternion_from_yaw(0.7)
    scaled = Quaternion(x=q.x * 3, y=q.y * 3, z=q.z * 3, w=q.w * 3)
    assert math.isclose(conv.yaw_from_quaternion(scaled), 0.7)
    assert np.allclose(conv.normalized_quaternion(scaled), (q.x, q.y, q.z, q.w))
    with pytest.raises(conv.PoseError, match="zero length"):
        conv.yaw_from_quaternion(Quaternion(x=0.0, y=0.0, z=0.0, w=0.0))
    with pytest.raises(conv.PoseError, match="not finite"):
        conv.yaw_from_quaternion(Quaternion(x=0.0, y=0.0, z=float("nan"), w=1.0))


@pytest.mark.parametrize("q, yaw", [
    ((0.0, 0.0, 1e200, 1e200), math.pi / 2),     # the squares overflow without scaling
    ((0.0, 0.0, 1e-170, 1e-170), math.pi / 2),   # the squares underflow to 0 without it
    ((0.0, 0.0, 0.0, 5e-324), 0.0),              # the smallest float is still a rotation
    ((0.0, 0.0, -1e308, 1e308), -math.pi / 2),
    ((0.0, 0.0, 1.0, 0.0), math.pi),
])
def test_quaternion_is_normalised_by_its_largest_component(q, yaw):
    quat = Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])
    assert math.isclose(abs(conv.yaw_from_quaternion(quat)), abs(yaw), abs_tol=1e-12)
    if yaw not in (0.0, math.pi):
        assert math.copysign(1.0, conv.yaw_from_quaternion(quat)) == math.copysign(1.0, yaw)
    n = conv.normalized_quaternion(quat)
    assert math.isclose(math.fsum(c * c for c in n), 1.0, rel_tol=1e-15)


def test_yaw_of_a_rolled_quaternion_ignores_roll():
    # Rotation: yaw 0.5 then roll 0.4 (intrinsic z-y-x); the yaw is still 0.5.
    cy, sy, cr, sr = math.cos(0.25), math.sin(0.25), math.cos(0.2), math.sin(0.2)
    q = Quaternion(w=cy * cr, x=cy * sr, y=sy * sr, z=sy * cr)  # q_yaw * q_roll
    assert math.isclose(conv.yaw_from_quaternion(q), 0.5, abs_tol=1e-12)


# ============================================================================ poses
def test_pose_checks():
    pose = conv.xyyaw_to_pose(1.0, 2.0, 0.5)
    assert conv.pose_to_xyyaw(pose) == pytest.approx((1.0, 2.0, 0.5))
    assert conv.stamped_pose_to_xyyaw(Header(frame_id="map"), pose, "map") == \
        pytest.approx((1.0, 2.0, 0.5))
    with pytest.raises(conv.PoseError, match="not the map frame 'map'"):
        conv.stamped_pose_to_xyyaw(Header(frame_id="odom"), pose, "map", "goal")
    with pytest.raises(conv.PoseError, match="not the map frame"):
        conv.stamped_pose_to_xyyaw(Header(frame_id=""), pose, "map")
    for bad in (float("nan"), float("inf")):
        p = conv.xyyaw_to_pose(1.0, 2.0, 0.0)
        p.position.y = bad
        with pytest.raises(conv.PoseError, match="goal: position is not finite"):
            conv.stamped_pose_to_xyyaw(Header(frame_id="map"), p, "map", "goal")


def test_time_helpers():
    t = Time(sec=12, nanosec=345)
    assert conv.time_to_ns(t) == 12_000_000_345
    assert conv.ns_to_time(12_000_000_345) == t
    d = conv.seconds_to_duration(1.25)
    assert (d.sec, d.nanosec) == (1, 250_000_000)
    assert conv.stamp_key(t) == "12.000000345"


# ============================================================================ maps
@pytest.mark.parametrize("yaw", [0.0, 1.0])
def test_grid_map_occupancy_grid_round_trip(yaw):
    grid = sample_grid(yaw)
    msg = conv.grid_map_to_occupancy_grid(grid, stamp=Time(sec=5))
    assert msg.header.frame_id == "map" and msg.info.map_load_time.sec == 5
    assert (msg.info.width, msg.info.height) == (11, 7)
    # OccupancyGrid.data is row-major with row 0 at the origin: same layout as GridMap.data.
    assert list(msg.data) == grid.data.reshape(-1).tolist()
    assert math.isclose(conv.yaw_from_quaternion(msg.info.origin.orientation), yaw)
    back = conv.occupancy_grid_to_grid_map(msg)
    assert np.array_equal(back.data, grid.data) and back.data.dtype == np.int8
    assert (back.origin_x, back.origin_y) == (2.0, -3.0)
    assert math.isclose(back.origin_yaw, yaw, abs_tol=1e-12)
    # World <-> cell agree between the two (rotated origin included).
    for rc in ((0, 0), (6, 10), (3, 4)):
        xy = grid.cell_to_world(*rc)
        assert back.world_to_cell(*xy) == rc
        assert np.allclose(back.cell_to_world(*rc), xy)


def test_rotated_origin_cell_position():
    grid = sample_grid(math.pi / 2)  # +col points along +y, +row along -x
    back = conv.occupancy_grid_to_grid_map(conv.grid_map_to_occupancy_grid(grid))
    x, y = back.cell_to_world(0, 2)
    assert x == pytest.approx(2.0 - 0.025) and y == pytest.approx(-3.0 + 2.5 * 0.05)


def test_float32_resolution_is_read_as_the_intended_decimal():
    msg = conv.grid_map_to_occupancy_grid(sample_grid())
    msg.info.resolution = float(np.float32(0.05))  # what arrives over DDS
    assert conv.occupancy_grid_to_grid_map(msg).resolution == 0.05
    assert conv.float32_to_decimal(float(np.float32(0.1))) == 0.1


def _bad_maps():
    def base():
        return conv.grid_map_to_occupancy_grid(sample_grid())

    m = base(); m.info.width = 12; yield m, "width*height"  # noqa: E702
    m = base(); m.info.width, m.info.height, m.data = 0, 0, []; yield m, "not positive"  # noqa
    m = base(); m.info.resolution = 0.0; yield m, "resolution"  # noqa: E702
    m = base(); m.info.resolution = float("nan"); yield m, "resolution"  # noqa: E702
    m = base(); m.info.origin.position.x = float("inf"); yield m, "origin"  # noqa: E702
    m = base(); m.info.origin.orientation = Quaternion(w=0.0); yield m, "origin"  # noqa
    m = base(); m.data[3] = 101; yield m, "-1..100"  # noqa: E702
    m = base(); m.data[3] = -2; yield m, "-1..100"  # noqa: E702
    m = base(); m.header.frame_id = ""; yield m, "frame_id"  # noqa: E702


@pytest.mark.parametrize("msg,text", list(_bad_maps()))
def test_malformed_maps_are_rejected(msg, text):
    assert text in conv.validate_occupancy_grid(msg)
    with pytest.raises(conv.MapError, match=text.replace("*", r"\*").replace(".", r"\.")):
        conv.occupancy_grid_to_grid_map(msg)


def _origin_quaternion(roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0) -> Quaternion:
    """Quaternion of intrinsic z-y-x (yaw, pitch, roll), the closed form."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return Quaternion(w=cr * cp * cy + sr * sp * sy, x=sr * cp * cy - cr * sp * sy,
                      y=cr * sp * cy + sr * cp * sy, z=cr * cp * sy - sr * sp * cy)


@pytest.mark.parametrize("roll, pitch, degrees", [
    (math.pi, 0.0, 180.0),        # a mirrored map
    (0.0, math.pi / 2, 90.0),     # a map standing on its edge
    (0.01, 0.0, 0.572958),
    (0.0, -0.3, 17.1887),
])
def test_map_origin_that_is_not_a_pure_yaw_is_rejected(roll, pitch, degrees):
    msg = conv.grid_map_to_occupancy_grid(sample_grid())
    msg.info.origin.orientation = _origin_quaternion(roll, pitch, 0.7)
    problem = conv.validate_occupancy_grid(msg)
    assert problem.startswith("map origin orientation (") and "is not a pure yaw" in problem
    assert f"tilted {degrees:.6g} degrees" in problem
    with pytest.raises(conv.MapError, match="not a pure yaw"):
        conv.occupancy_grid_to_grid_map(msg)


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5, math.pi])
def test_pure_yaw_map_origins_are_accepted(yaw):
    msg = conv.grid_map_to_occupancy_grid(sample_grid())
    q = _origin_quaternion(0.0, 0.0, yaw)
    msg.info.origin.orientation = Quaternion(x=q.x * 1e200, y=q.y * 1e200, z=q.z * 1e200,
                                             w=q.w * 1e200)  # and not normalised
    assert conv.validate_occupancy_grid(msg) is None
    grid = conv.occupancy_grid_to_grid_map(msg)
    assert math.isclose(math.cos(grid.origin_yaw), math.cos(yaw), abs_tol=1e-12)
    assert math.isclose(math.sin(grid.origin_yaw), math.sin(yaw), abs_tol=1e-12)
    assert conv.map_origin_tilt_rad(_origin_quaternion(1e-9, 0.0, yaw)) < conv.MAX_MAP_TILT_RAD


@pytest.mark.parametrize("field, value, text", [
    ("resolution", 1e30, "outside the supported range"),  # float32 on the wire
    ("resolution", 1e-30, "outside the supported range"),
    ("origin_x", 1e308, "origin_x 1e+308 m is beyond"),
])
def test_map_fields_the_planner_cannot_handle_are_a_map_error(field, value, text):
    msg = conv.grid_map_to_occupancy_grid(sample_grid())
    if field == "resolution":
        msg.info.resolution = value
    else:
        msg.info.origin.position.x = value
    with pytest.raises(conv.MapError, match=text.replace("+", r"\+")):
        conv.occupancy_grid_to_grid_map(msg)


def test_converted_map_is_read_only():
    grid = conv.occupancy_grid_to_grid_map(conv.grid_map_to_occupancy_grid(sample_grid()))
    assert not grid.data.flags.writeable


def test_map_conversion_is_vectorised_on_a_big_map():
    big = GridMap(width=2000, height=1500, resolution=0.05,
                  data=np.tile(np.array([0, 100, -1], np.int8), 1_000_000).reshape(1500, 2000))
    msg = conv.grid_map_to_occupancy_grid(big)
    assert conv.validate_occupancy_grid(msg) is None
    back = conv.occupancy_grid_to_grid_map(msg)
    assert np.array_equal(back.data, big.data)


# ============================================================================ paths
def test_make_path_yaw_is_the_one_headings_rule():
    """Without a yaw, make_path uses planning.polyline.headings (the planner's rule, the one
    the golden plans pin): start yaw 0 until the path moves, then the next segment's
    direction, held over zero-length segments; the last pose keeps the last segment's
    direction without a goal yaw."""
    pts = np.array([[0, 0], [0, 0], [0, 1], [0, 1], [1, 1]], float)
    arr = conv.path_to_array(conv.make_path(pts, "map", Time(sec=1)))
    assert arr[:, 2] == pytest.approx(headings(pts))
    assert arr[:, 2] == pytest.approx([0.0, math.pi / 2, math.pi / 2, 0.0, 0.0])
    arr = conv.path_to_array(conv.make_path(pts, "map", Time(sec=1), goal_yaw=0.25))
    assert arr[-1, 2] == pytest.approx(0.25)


def test_make_path_frames_orientations_and_stamps():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    stamp = Time(sec=10, nanosec=500_000_000)
    path = conv.make_path(pts, "map", stamp, goal_yaw=-0.5)
    assert path.header.frame_id == "map" and path.header.stamp == stamp
    assert all(p.header.frame_id == "map" and p.header.stamp == stamp for p in path.poses)
    arr = conv.path_to_array(path)
    assert arr[:, :2] == pytest.approx(pts)
    assert arr[:, 2] == pytest.approx([0.0, math.pi / 2, -0.5])
    # Timed poses: stamp + t; a third column is the yaw.
    timed = conv.make_path(np.column_stack([pts, [0.1, 0.2, 0.3]]), "map", stamp,
                           times_s=np.array([0.0, 0.75, 1.5]))
    ns = [conv.time_to_ns(p.header.stamp) for p in timed.poses]
    assert ns == [10_500_000_000, 11_250_000_000, 12_000_000_000]
    assert conv.path_to_array(timed)[:, 2] == pytest.approx([0.1, 0.2, 0.3])
    assert len(conv.make_path(np.zeros((0, 2)), "map", stamp).poses) == 0


def test_trajectory_message():
    t = np.linspace(0.0, 2.0, 5)
    traj = SimpleNamespace(t=t, x=t * 0.5, y=np.zeros(5), vx=np.full(5, 0.5), vy=np.zeros(5),
                           ax=np.zeros(5), ay=np.array([0, 0.1, 0.1, 0.1, 0]),
                           heading=np.zeros(5))
    msg = conv.make_trajectory_msg(traj, "map", Time(sec=3), "base_link",
                                   yaw=np.array([0, 0, 0, 0, 1.0]))
    assert msg.header.frame_id == "map" and msg.joint_names == ["base_link"]
    assert len(msg.points) == 5
    p = msg.points[2]
    assert p.transforms[0].translation.x == pytest.approx(0.5)
    assert (p.time_from_start.sec, p.time_from_start.nanosec) == (1, 0)
    assert p.velocities[0].linear.x == pytest.approx(0.5)
    assert p.accelerations[0].linear.y == pytest.approx(0.1)
    assert p.velocities[0].angular.z == pytest.approx(0.1 * 0.5 / 0.25)  # heading rate
    assert conv.yaw_from_quaternion(msg.points[-1].transforms[0].rotation) == pytest.approx(1.0)


def test_xyyaw_to_pose_is_planar():
    p: Pose = conv.xyyaw_to_pose(1.0, -2.0, 0.3)
    assert (p.position.x, p.position.y, p.position.z) == (1.0, -2.0, 0.0)
    assert (p.orientation.x, p.orientation.y) == (0.0, 0.0)


def test_occupancy_grid_default_message_is_rejected():
    assert "frame_id" in conv.validate_occupancy_grid(OccupancyGrid())
