"""Conversions between ROS 2 messages and the planning core's numpy types.

Everything here is a small pure function (no node, no executor), so it is unit
tested without DDS. Conventions (REP 103 / REP 105):

* Positions are metres, angles radians, counter-clockwise about +z; the map
  frame is ``map`` unless a parameter says otherwise.
* ``GridMap.data`` is int8 ``(height, width)`` with row 0 at the map origin,
  which is exactly the row-major layout of ``nav_msgs/OccupancyGrid.data``, so
  the conversion is one ``np.frombuffer`` (no Python loop per cell).
* Poses handed to the planner are ``(x, y, yaw)`` tuples of floats.

Quaternion policy: a quaternion is normalised before its yaw is read (the yaw
of ``q`` and ``k*q`` is the same for any ``k > 0``), dividing by its largest
component first so that neither huge (1e200) nor tiny (1e-170) components
overflow or underflow; the all-zero quaternion, or one that holds NaN/inf, is
rejected with :class:`PoseError`. Roll and pitch of a goal or start are ignored
(2D planning); a map origin must be a pure yaw (:data:`MAX_MAP_TILT_RAD`): a
rolled or pitched origin would be a mirrored or tilted map.

The messages the node publishes are written pre-serialized by :mod:`.cdr`
(the builders here are its reference); RViz markers are :mod:`.markers`.
"""
from __future__ import annotations

import array
import math

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import (Point, Pose, PoseStamped, Quaternion, Transform, Twist,
                               Vector3)
from nav_msgs.msg import OccupancyGrid, Path
from std_msgs.msg import Header
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.polyline import headings

#: Largest roll / pitch of a map origin (radians) still taken as a pure yaw.
MAX_MAP_TILT_RAD = 1e-6

#: Nanoseconds per second (builtin_interfaces stamps).
NS_PER_S = 1_000_000_000


class PoseError(ValueError):
    """A pose message cannot be used: wrong frame, NaN/inf, or a zero quaternion."""


class MapError(ValueError):
    """An ``OccupancyGrid`` is malformed (sizes, resolution, origin, values, frame)."""


# =============================================================================
# Quaternions and yaw
# =============================================================================
def quaternion_from_yaw(yaw: float) -> Quaternion:
    """Unit quaternion of a rotation by ``yaw`` radians about +z."""
    half = 0.5 * float(yaw)
    return Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))


def normalized_quaternion(q: Quaternion) -> tuple[float, float, float, float]:
    """``(x, y, z, w)`` of ``q`` scaled to unit length (first by its largest component,
    so the squares neither overflow nor underflow).

    Raises:
        PoseError: a component is NaN/inf, or every component is 0.
    """
    comps = (float(q.x), float(q.y), float(q.z), float(q.w))
    if not all(math.isfinite(c) for c in comps):
        raise PoseError(f"orientation is not finite: {comps}")
    biggest = max(abs(c) for c in comps)
    if biggest == 0.0:
        raise PoseError("orientation quaternion has (near) zero length 0")
    scaled = [c / biggest for c in comps]
    norm = math.sqrt(sum(c * c for c in scaled))  # in [1, 2]
    return tuple(c / norm for c in scaled)  # type: ignore[return-value]


def map_origin_tilt_rad(q: Quaternion) -> float:
    """Angle (rad) between the rotated z axis of ``q`` and +z: 0 for a pure yaw, pi for a
    180 degree roll (a mirrored map). Raises :class:`PoseError` like
    :func:`normalized_quaternion`."""
    x, y, _z, _w = normalized_quaternion(q)
    return 2.0 * math.asin(min(1.0, math.hypot(x, y)))


def yaw_from_quaternion(q: Quaternion) -> float:
    """Yaw (rad, in (-pi, pi]) of a quaternion; normalised first (see module docstring)."""
    x, y, z, w = normalized_quaternion(q)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


# =============================================================================
# Poses
# =============================================================================
def pose_to_xyyaw(pose: Pose) -> tuple[float, float, float]:
    """``(x, y, yaw)`` in metres / radians of a ``geometry_msgs/Pose``.

    Raises:
        PoseError: position not finite, or orientation unusable.
    """
    x, y, z = float(pose.position.x), float(pose.position.y), float(pose.position.z)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise PoseError(f"position is not finite: ({x}, {y}, {z})")
    return x, y, yaw_from_quaternion(pose.orientation)


def check_frame(frame_id: str, map_frame: str, what: str = "pose") -> None:
    """Raise :class:`PoseError` unless ``frame_id == map_frame`` (there is no TF here)."""
    if frame_id != map_frame:
        raise PoseError(f"{what} frame '{frame_id}' is not the map frame '{map_frame}' "
                        "(this planner does no TF transforms)")


def stamped_pose_to_xyyaw(header: Header, pose: Pose, map_frame: str,
                          what: str = "pose") -> tuple[float, float, float]:
    """Frame check plus :func:`pose_to_xyyaw` for a stamped pose (``header`` + ``pose``)."""
    check_frame(header.frame_id, map_frame, what)
    try:
        return pose_to_xyyaw(pose)
    except PoseError as exc:
        raise PoseError(f"{what}: {exc}") from None


def xyyaw_to_pose(x: float, y: float, yaw: float) -> Pose:
    """A ``geometry_msgs/Pose`` at ``(x, y, 0)`` with heading ``yaw``."""
    return Pose(position=Point(x=float(x), y=float(y), z=0.0),
                orientation=quaternion_from_yaw(yaw))


# =============================================================================
# Time
# =============================================================================
def time_to_ns(stamp: Time) -> int:
    """Nanoseconds of a ``builtin_interfaces/Time``."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


#: The largest second count of ``builtin_interfaces/Time`` and ``Duration`` (int32 on the
#: wire: 2038-01-19T03:14:07Z as a stamp).
MAX_STAMP_SEC = 2 ** 31 - 1


class StampRangeError(ValueError):
    """A stamp or duration whose seconds do not fit ``builtin_interfaces``' int32: rejected,
    never wrapped (rclpy's serializer would write 2^31 s as -2^31 s, a stamp in 1901)."""


def check_stamp(stamp: Time, what: str = "stamp") -> Time:
    """``stamp`` when its seconds fit int32 and its nanoseconds are below 1e9, else
    :class:`StampRangeError` (the one rule of :func:`make_path`, :func:`make_trajectory_msg`
    and the pre-serialized writers of :mod:`.cdr`)."""
    sec, nsec = int(stamp.sec), int(stamp.nanosec)
    if not (-MAX_STAMP_SEC - 1 <= sec <= MAX_STAMP_SEC and 0 <= nsec < NS_PER_S):
        raise StampRangeError(f"{what} {sec}.{nsec:09d} s is outside builtin_interfaces' "
                              f"int32 seconds (at most {MAX_STAMP_SEC} s, 2038-01-19): rejected")
    return stamp


def ns_to_time(ns: int) -> Time:
    """``builtin_interfaces/Time`` of a nanosecond count (negative: 0);
    :class:`StampRangeError` past :data:`MAX_STAMP_SEC` seconds."""
    ns = max(0, int(ns))
    if ns // NS_PER_S > MAX_STAMP_SEC:
        raise StampRangeError(f"stamp {ns // NS_PER_S} s is past builtin_interfaces' int32 "
                              f"seconds (at most {MAX_STAMP_SEC} s, 2038-01-19): rejected")
    return Time(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def seconds_to_duration(seconds: float) -> Duration:
    """``builtin_interfaces/Duration`` of a time in seconds (negative: 0);
    :class:`StampRangeError` past :data:`MAX_STAMP_SEC` seconds."""
    ns = max(0, int(round(float(seconds) * NS_PER_S)))
    if ns // NS_PER_S > MAX_STAMP_SEC:
        raise StampRangeError(f"duration {ns // NS_PER_S} s is past builtin_interfaces' int32 "
                              f"seconds (at most {MAX_STAMP_SEC} s): rejected")
    return Duration(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def stamp_key(stamp: Time) -> str:
    """``"sec.nanosec"`` text of a stamp (used to pair diagnostics with paths)."""
    return f"{int(stamp.sec)}.{int(stamp.nanosec):09d}"


# =============================================================================
# Maps
# =============================================================================
def float32_to_decimal(value: float) -> float:
    """The shortest decimal that rounds to the same float32 as ``value``.

    ``OccupancyGrid.info.resolution`` is a float32, so 0.05 arrives as
    0.05000000074505806. Inflation by a radius that is a whole number of cells
    (0.2 m = 4 cells) would then lose its outer ring (3.99999994 cells), so the
    map's resolution is read back as the decimal the publisher meant.
    """
    return float(np.format_float_positional(np.float32(value), unique=True, trim="0"))


def validate_occupancy_grid(msg: OccupancyGrid, max_cells: int | None = None) -> str | None:
    """Why ``msg`` cannot be used as a map, or None when it is fine.

    Checks: non-empty frame, width and height > 0, at most ``max_cells`` cells (when
    given: the planner's ``max_map_cells``), ``width * height == len(data)``, resolution finite and > 0, finite origin and a usable origin
    quaternion that is a pure yaw (tilt at most :data:`MAX_MAP_TILT_RAD`), every value in
    -1..100. Vectorised over ``data`` (C speed). Field ranges the planner cannot handle
    (``grid.MIN_RESOLUTION_M`` ...) are :class:`~.grid.GridMap`'s, raised as
    :class:`MapError` by :func:`occupancy_grid_to_grid_map`.
    """
    info = msg.info
    if not msg.header.frame_id:
        return "map header.frame_id is empty"
    w, h = int(info.width), int(info.height)
    if w <= 0 or h <= 0:
        return f"map size {w} x {h} is not positive"
    if max_cells is not None and w * h > max_cells:
        return (f"map declares {w} x {h} = {w * h} cells, more than max_map_cells = {max_cells} "
                "(raise the parameter if this map is real)")
    if w * h != len(msg.data):
        return f"map has {len(msg.data)} cells but width*height = {w}*{h} = {w * h}"
    res = float(info.resolution)
    if not math.isfinite(res) or res <= 0.0:
        return f"map resolution must be finite and > 0, got {res}"
    p = info.origin.position
    if not all(math.isfinite(float(v)) for v in (p.x, p.y, p.z)):
        return f"map origin is not finite: ({p.x}, {p.y}, {p.z})"
    try:
        tilt = map_origin_tilt_rad(info.origin.orientation)
    except PoseError as exc:
        return f"map origin {exc}"
    if tilt > MAX_MAP_TILT_RAD:
        o = info.origin.orientation
        return (f"map origin orientation ({o.x:.6g}, {o.y:.6g}, {o.z:.6g}, {o.w:.6g}) is not a "
                f"pure yaw: tilted {math.degrees(tilt):.6g} degrees out of the plane (a rolled "
                "or pitched origin is a mirrored or tilted map; a 2D planner cannot use it)")
    data = np.frombuffer(msg.data, dtype=np.int8) if isinstance(msg.data, array.array) \
        else np.asarray(msg.data)
    lo, hi = int(data.min()), int(data.max())
    if lo < -1 or hi > 100:
        return f"map values must lie in -1..100, got {lo}..{hi}"
    return None


def occupancy_grid_to_grid_map(msg: OccupancyGrid, max_cells: int | None = None) -> GridMap:
    """Convert a validated ``nav_msgs/OccupancyGrid`` to a :class:`GridMap`.

    The data is copied once with ``np.frombuffer`` (no per-cell Python loop);
    the origin yaw is read from ``info.origin.orientation``; origin z is ignored;
    the float32 resolution is read with :func:`float32_to_decimal`.

    Raises:
        MapError: when :func:`validate_occupancy_grid` finds a problem (``max_cells``: see
            there).
    """
    problem = validate_occupancy_grid(msg, max_cells)
    if problem is not None:
        raise MapError(problem)
    info = msg.info
    if isinstance(msg.data, array.array):
        data = np.frombuffer(msg.data, dtype=np.int8).copy()
    else:
        data = np.asarray(msg.data, dtype=np.int8)
    data.flags.writeable = False  # GridMap keeps this read-only array without a second copy
    try:
        return GridMap(width=int(info.width), height=int(info.height),
                       resolution=float32_to_decimal(info.resolution),
                       origin_x=float(info.origin.position.x),
                       origin_y=float(info.origin.position.y),
                       origin_yaw=yaw_from_quaternion(info.origin.orientation),
                       data=data.reshape(int(info.height), int(info.width)),
                       frame_id=msg.header.frame_id)
    except ValueError as exc:  # a range GridMap does not support (resolution, origin)
        raise MapError(str(exc)) from None


def grid_map_to_occupancy_grid(grid: GridMap, stamp: Time | None = None,
                               frame_id: str | None = None) -> OccupancyGrid:
    """Convert a :class:`GridMap` to a ``nav_msgs/OccupancyGrid`` (one buffer copy).

    ``frame_id`` defaults to ``grid.frame_id``; ``stamp`` (header stamp and
    ``info.map_load_time``) defaults to zero.
    """
    msg = OccupancyGrid()
    msg.header.frame_id = frame_id if frame_id is not None else grid.frame_id
    if stamp is not None:
        msg.header.stamp = stamp
        msg.info.map_load_time = stamp
    msg.info.width = int(grid.width)
    msg.info.height = int(grid.height)
    msg.info.resolution = float(grid.resolution)
    msg.info.origin = xyyaw_to_pose(grid.origin_x, grid.origin_y, grid.origin_yaw)
    msg.data = array.array("b", np.ascontiguousarray(grid.data, dtype=np.int8).tobytes())
    return msg


# =============================================================================
# Paths and trajectories
# =============================================================================
def path_pose_arrays(points: np.ndarray, yaw: np.ndarray | None, goal_yaw: float | None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(pts (N, >=2), sin(yaw / 2), cos(yaw / 2))`` of the poses of :func:`make_path`."""
    pts = np.asarray(points, dtype=float)
    pts = pts.reshape(-1, pts.shape[-1] if pts.ndim == 2 and pts.size else 2)
    if yaw is None and pts.shape[1] >= 3:
        yaw = pts[:, 2]
    if yaw is None:
        yaw = headings(pts[:, :2], goal_yaw)
    yaw = np.asarray(yaw, dtype=float).copy()
    if goal_yaw is not None and len(yaw):
        yaw[-1] = float(goal_yaw)
    half = 0.5 * yaw
    return pts, np.sin(half), np.cos(half)


def make_path(points: np.ndarray, frame_id: str, stamp: Time,
              yaw: np.ndarray | None = None, goal_yaw: float | None = None,
              times_s: np.ndarray | None = None) -> Path:
    """A ``nav_msgs/Path`` through ``points`` ``(N, 2)`` metres.

    Args:
        points: ``(N, 2)`` or ``(N, 3)`` (a third column is taken as yaw).
        frame_id, stamp: header of the path and of every pose.
        yaw: per-point yaw; default :func:`~biastar_ms_ros.planning.polyline.headings`
            with ``goal_yaw``.
        goal_yaw: yaw of the last pose (overrides ``yaw[-1]``) when given.
        times_s: per-point seconds after ``stamp``; each pose is stamped
            ``stamp + times_s[i]`` (the smoothed path's timing).

    The node publishes :func:`~.cdr.serialize_path` of the same arguments (the same message,
    built without a Python object per field); this is the reference.
    """
    pts, sz, cz = path_pose_arrays(points, yaw, goal_yaw)
    path = Path()
    path.header.frame_id = frame_id
    path.header.stamp = check_stamp(stamp)
    base_ns = time_to_ns(stamp)
    poses = []
    for i in range(len(pts)):
        ps = PoseStamped()
        ps.header.frame_id = frame_id
        ps.header.stamp = stamp if times_s is None else ns_to_time(
            base_ns + int(round(float(times_s[i]) * NS_PER_S)))
        ps.pose.position.x = float(pts[i, 0])
        ps.pose.position.y = float(pts[i, 1])
        ps.pose.orientation.z = float(sz[i])
        ps.pose.orientation.w = float(cz[i])
        poses.append(ps)
    path.poses = poses
    return path


def path_to_array(path: Path) -> np.ndarray:
    """``(N, 3)`` array of ``(x, y, yaw)`` of a ``nav_msgs/Path``."""
    out = np.zeros((len(path.poses), 3))
    for i, ps in enumerate(path.poses):
        out[i, 0] = ps.pose.position.x
        out[i, 1] = ps.pose.position.y
        out[i, 2] = yaw_from_quaternion(ps.pose.orientation)
    return out


def trajectory_arrays(traj, yaw: np.ndarray | None) -> dict[str, np.ndarray]:
    """Per-sample arrays of :func:`make_trajectory_msg`: ``t``, ``x``, ``y``, ``vx``, ``vy``,
    ``ax``, ``ay``, ``omega`` (heading rate, rad/s), ``sz``, ``cz`` (yaw quaternion)."""
    t = np.asarray(traj.t, dtype=float)
    vx, vy = np.asarray(traj.vx, float), np.asarray(traj.vy, float)
    ax, ay = np.asarray(traj.ax, float), np.asarray(traj.ay, float)
    yaw = np.asarray(traj.heading if yaw is None else yaw, dtype=float)
    speed2 = vx * vx + vy * vy
    with np.errstate(divide="ignore", invalid="ignore"):
        omega = np.where(speed2 > 1e-12, (vx * ay - vy * ax) / speed2, 0.0)
    half = 0.5 * yaw
    return dict(t=t, x=np.asarray(traj.x, float), y=np.asarray(traj.y, float), vx=vx, vy=vy,
                ax=ax, ay=ay, omega=omega, sz=np.sin(half), cz=np.cos(half))


def make_trajectory_msg(traj, frame_id: str, stamp: Time, joint_name: str = "base_link",
                        yaw: np.ndarray | None = None) -> MultiDOFJointTrajectory:
    """A one-joint ``trajectory_msgs/MultiDOFJointTrajectory`` of a planner trajectory.

    Args:
        traj: a :class:`~biastar_ms_ros.planning.trajectory.Trajectory` (fields
            ``t, x, y, vx, vy, ax, ay, heading``; seconds, metres, m/s, m/s^2).
        frame_id, stamp: header; ``time_from_start`` of each point is ``t[i] - t[0]``.
        joint_name: the single joint (the robot base).
        yaw: per-sample yaw (default ``traj.heading``), e.g. with the goal's yaw last.

    Each point holds one transform (translation x, y and the yaw quaternion),
    one velocity and one acceleration ``Twist`` (linear x, y in the map frame;
    ``angular.z`` of the velocity is the heading rate ``(vx*ay - vy*ax) / |v|^2``,
    0 where the robot is at rest). The node publishes :func:`~.cdr.serialize_trajectory` of
    the same arguments; this is the reference.
    """
    msg = MultiDOFJointTrajectory()
    msg.header.frame_id = frame_id
    msg.header.stamp = check_stamp(stamp)
    msg.joint_names = [joint_name]
    if len(traj.t) == 0:
        return msg
    a = trajectory_arrays(traj, yaw)
    t, sz, cz = a["t"], a["sz"], a["cz"]
    t0 = float(t[0])
    points = []
    for i in range(len(t)):
        p = MultiDOFJointTrajectoryPoint()
        p.transforms = [Transform(translation=Vector3(x=float(a["x"][i]), y=float(a["y"][i]),
                                                      z=0.0),
                                  rotation=Quaternion(z=float(sz[i]), w=float(cz[i])))]
        p.velocities = [Twist(linear=Vector3(x=float(a["vx"][i]), y=float(a["vy"][i])),
                              angular=Vector3(z=float(a["omega"][i])))]
        p.accelerations = [Twist(linear=Vector3(x=float(a["ax"][i]), y=float(a["ay"][i])))]
        p.time_from_start = seconds_to_duration(float(t[i]) - t0)
        points.append(p)
    msg.points = points
    return msg


__all__ = [
    "MAX_MAP_TILT_RAD", "MAX_STAMP_SEC", "StampRangeError", "check_stamp", "MapError", "NS_PER_S", "PoseError", "check_frame",
    "float32_to_decimal", "grid_map_to_occupancy_grid", "make_path",
    "make_trajectory_msg", "map_origin_tilt_rad", "normalized_quaternion", "ns_to_time",
    "occupancy_grid_to_grid_map", "path_pose_arrays", "path_to_array", "pose_to_xyyaw",
    "quaternion_from_yaw", "seconds_to_duration", "stamp_key", "stamped_pose_to_xyyaw",
    "time_to_ns", "trajectory_arrays", "validate_occupancy_grid", "xyyaw_to_pose",
]
