"""``nav_msgs/Path`` message objects built fast, for the answers that must be Python objects.

The topics carry pre-serialized bytes (:mod:`.cdr`), but an action result (the Nav2
``compute_path_to_pose`` path) and a service response (``plan_path``) go through rclpy's
conversion of a Python message, so they need the objects. rclpy's own
``deserialize_message`` and :func:`~.messages.make_path` run each message class's
constructor (which first builds default sub-messages, then has them replaced) and its
setters: six objects and about twelve constructor calls per pose, ~50-130 us per pose on
the loaded 2-core machine. :func:`path_message` makes the same objects with
``object.__new__`` and fills their slots directly: about 10x faster
(docs/performance.md, Nav2 section). The message is equal to
:func:`~.messages.make_path`'s with the same arguments (``test_path_objects.py``); where
this rosidl's classes have other slots than the ones filled here, or a value needs
:func:`~.messages.make_path`'s own handling (non-finite times, a stamp past int32
seconds), that function builds it.
"""
from __future__ import annotations

import os

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion
from nav_msgs.msg import Path
from std_msgs.msg import Header

from biastar_ms_ros.ros.messages import (MAX_STAMP_SEC, NS_PER_S, check_stamp, make_path,
                                         path_pose_arrays, time_to_ns)

#: The slots :func:`path_message` fills, per class (rosidl_generator_py, Jazzy): a class
#: with others is built through :func:`~.messages.make_path`.
FILLED_SLOTS = {
    Time: ("_sec", "_nanosec", "_check_fields"),
    Header: ("_stamp", "_frame_id", "_check_fields"),
    Point: ("_x", "_y", "_z", "_check_fields"),
    Quaternion: ("_x", "_y", "_z", "_w", "_check_fields"),
    Pose: ("_position", "_orientation", "_check_fields"),
    PoseStamped: ("_header", "_pose", "_check_fields"),
}

# What the generated constructors set ``_check_fields`` to (ROS_PYTHON_CHECK_FIELDS).
_CHECK_FIELDS = os.getenv("ROS_PYTHON_CHECK_FIELDS", default="") == "1"

#: Largest |time| (s) converted here (beyond it, or not finite: make_path).
_MAX_TIME_S = 2.0 ** 62 / NS_PER_S


def slots_match() -> bool:
    """Whether every class's slots are exactly :data:`FILLED_SLOTS` (else the objects
    would miss a field, and :func:`path_message` uses :func:`~.messages.make_path`)."""
    return all(tuple(getattr(cls, "__slots__", ())) == slots
               for cls, slots in FILLED_SLOTS.items())


_SLOTS_MATCH = slots_match()


def path_message(points: np.ndarray, frame_id: str, stamp: Time,
                 yaw: np.ndarray | None = None, goal_yaw: float | None = None,
                 times_s: np.ndarray | None = None) -> Path:
    """:func:`~.messages.make_path` of the same arguments (see there), built fast.

    Raises:
        StampRangeError: as :func:`~.messages.make_path`.
    """
    if not _SLOTS_MATCH:
        return make_path(points, frame_id, stamp, yaw, goal_yaw, times_s)
    check_stamp(stamp)
    pts, sz, cz = path_pose_arrays(points, yaw, goal_yaw)
    n = len(pts)
    if times_s is None:
        secs, nsecs = None, None
    else:
        t = np.asarray(times_s, dtype=float).reshape(-1)[:n]
        if len(t) != n or not np.isfinite(t).all() or (n and np.abs(t).max() >= _MAX_TIME_S):
            return make_path(points, frame_id, stamp, yaw, goal_yaw, times_s)
        ns = np.maximum(time_to_ns(stamp) + np.rint(t * NS_PER_S).astype(np.int64), 0)
        sec, nsec = np.divmod(ns, NS_PER_S)
        if n and int(sec.max()) > MAX_STAMP_SEC:  # make_path raises StampRangeError
            return make_path(points, frame_id, stamp, yaw, goal_yaw, times_s)
        secs, nsecs = sec.tolist(), nsec.tolist()
    frame = str(frame_id)
    xs, ys = pts[:, 0].tolist(), pts[:, 1].tolist()
    qzs, qws = sz.tolist(), cz.tolist()
    new, check = object.__new__, _CHECK_FIELDS
    poses = []
    append = poses.append
    for i in range(n):
        if secs is None:
            t_i = stamp
        else:
            t_i = new(Time)
            t_i._sec, t_i._nanosec, t_i._check_fields = secs[i], nsecs[i], check
        h = new(Header)
        h._stamp, h._frame_id, h._check_fields = t_i, frame, check
        p = new(Point)
        p._x, p._y, p._z, p._check_fields = xs[i], ys[i], 0.0, check
        q = new(Quaternion)
        q._x, q._y, q._z, q._w, q._check_fields = 0.0, 0.0, qzs[i], qws[i], check
        pose = new(Pose)
        pose._position, pose._orientation, pose._check_fields = p, q, check
        ps = new(PoseStamped)
        ps._header, ps._pose, ps._check_fields = h, pose, check
        append(ps)
    path = Path()
    path.header.frame_id = frame
    path.header.stamp = stamp
    path.poses = poses
    return path


__all__ = ["FILLED_SLOTS", "path_message", "slots_match"]
