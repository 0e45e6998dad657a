"""Unit tests of the pre-serialized messages, biastar_ms_ros.ros.cdr: the bytes read back
as the reference builders' messages (no DDS, no executor)."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from builtin_interfaces.msg import Time

from biastar_ms_ros.ros import cdr
from biastar_ms_ros.ros import messages as msgs

FRAMES = ["", "m", "map", "odom", "base_footprint_frame", "f" * 5, "f" * 6, "f" * 7, "\u00e9t\u00e9"]


def _random_path(rng, n):
    return np.cumsum(rng.uniform(-0.05, 0.05, (n, 2)), axis=0) + rng.uniform(-1e3, 1e3, 2)


@pytest.mark.parametrize("frame", FRAMES)
def test_serialized_path_is_the_reference_message(frame):
    """serialize_path bytes, read back by this RMW, are make_path's message, field for field
    (exact float equality), for every frame length mod 8 and every optional argument."""
    from nav_msgs.msg import Path
    from rclpy.serialization import deserialize_message

    assert cdr.fast_serialization_available(), "this RMW does not read the fast path's CDR"
    rng = np.random.default_rng(len(frame))
    stamp = Time(sec=1_797_450_000, nanosec=123_456_789)
    for n in (0, 1, 2, 7, 333):
        pts = _random_path(rng, n)
        times = np.sort(rng.uniform(0.0, 90.0, n))
        cases = [dict(), dict(goal_yaw=0.7), dict(yaw=rng.uniform(-3.2, 3.2, n)),
                 dict(times_s=times), dict(times_s=times, goal_yaw=-3.0),
                 dict(times_s=times - 2e9)]  # stamps before 0 clamp at 0
        for kw in cases:
            want = msgs.make_path(pts, frame, stamp, **kw)
            got = deserialize_message(cdr.serialize_path(pts, frame, stamp, **kw), Path)
            assert got == want, (n, kw)
        xyyaw = np.column_stack((pts, rng.uniform(-3, 3, n)))
        assert deserialize_message(cdr.serialize_path(xyyaw, frame, Time()), Path) == \
            msgs.make_path(xyyaw, frame, Time())


@pytest.mark.parametrize("frame", FRAMES)
def test_serialized_trajectory_is_the_reference_message(frame):
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    rng = np.random.default_rng(7 + len(frame))
    stamp = Time(sec=42, nanosec=999_999_999)
    for n in (0, 1, 2, 9, 250):
        t = np.sort(rng.uniform(3.0, 80.0, n))
        v = rng.uniform(-0.5, 0.5, (n, 2))
        v[: n // 3] = 0.0  # at rest: heading rate 0
        traj = SimpleNamespace(t=t, x=rng.uniform(-9, 9, n), y=rng.uniform(-9, 9, n),
                               vx=v[:, 0], vy=v[:, 1], ax=rng.uniform(-1, 1, n),
                               ay=rng.uniform(-1, 1, n), heading=rng.uniform(-3, 3, n))
        for joint, yaw in (("base_link", None), ("j", rng.uniform(-3, 3, n)), ("", None)):
            want = msgs.make_trajectory_msg(traj, frame, stamp, joint, yaw=yaw)
            got = deserialize_message(cdr.serialize_trajectory(traj, frame, stamp, joint, yaw),
                                      MultiDOFJointTrajectory)
            assert got == want, (n, joint)


def test_serialized_fast_path_falls_back_to_the_reference():
    """Values the writer does not encode (a stamp past the int32 seconds, a NaN time) go
    through the reference builder and rclpy's serializer: the same message, or the same
    error."""
    from nav_msgs.msg import Path
    from rclpy.serialization import deserialize_message, serialize_message

    def outcome(make):
        try:
            return deserialize_message(make(), Path)
        except Exception as exc:  # noqa: BLE001 - the error type is the outcome
            return type(exc)

    pts = np.array([[0.0, 0.0], [1.0, 0.0]])
    late = Time(sec=2 ** 31 - 1, nanosec=0)
    for times in (np.array([0.0, 5.0]), np.array([0.0, np.nan]), np.array([0.0, 1e300])):
        ref = outcome(lambda: serialize_message(msgs.make_path(pts, "map", late, times_s=times)))
        assert outcome(lambda: cdr.serialize_path(pts, "map", late, times_s=times)) == ref
    msg = msgs.make_path(pts, "map", Time(sec=3))
    assert cdr.as_message(msg, Path) is msg
    assert cdr.as_message(serialize_message(msg), Path) == msg


def test_serialized_trajectory_falls_back_to_the_reference():
    """The trajectory's writer falls back like the path's: times it does not encode (NaN,
    infinite, or an offset past 2^62 ns) go through make_trajectory_msg and rclpy's
    serializer, with the same message (times running back more than 146 years clamp at
    0) or the same error (NaN: ValueError, inf: OverflowError, 5e9 s: StampRangeError)."""
    from rclpy.serialization import deserialize_message, serialize_message
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    def outcome(make):
        try:
            return deserialize_message(make(), MultiDOFJointTrajectory)
        except Exception as exc:  # noqa: BLE001 - the error type is the outcome
            return type(exc)

    stamp = Time(sec=7, nanosec=5)
    cases = {"back_5e9_s": [5e9, 1.0, 0.0], "nan": [0.0, np.nan, 2.0],
             "inf": [0.0, 1.0, np.inf], "forward_5e9_s": [0.0, 1.0, 5e9]}
    got = {}
    for name, t in cases.items():
        traj = SimpleNamespace(t=np.array(t), x=np.array([0.0, 1.0, 2.0]), y=np.zeros(3),
                               vx=np.array([0.0, 0.5, 0.0]), vy=np.zeros(3), ax=np.zeros(3),
                               ay=np.zeros(3), heading=np.zeros(3))
        yaw = np.array([0.1, 0.2, 0.3])  # not the heading: the fallback passes every argument
        ref = outcome(lambda: serialize_message(msgs.make_trajectory_msg(traj, "map", stamp,
                                                                         "base", yaw)))
        got[name] = outcome(lambda: cdr.serialize_trajectory(traj, "map", stamp, "base", yaw))
        assert got[name] == ref, name
    back = got["back_5e9_s"]  # a message: every point after the first at 0 s
    assert isinstance(back, MultiDOFJointTrajectory) and len(back.points) == 3
    assert back.joint_names == ["base"] and back.points[1].transforms[0].translation.x == 1.0
    assert [p.time_from_start.sec for p in back.points] == [0, 0, 0]
    assert back.points[2].transforms[0].rotation.z == pytest.approx(math.sin(0.15))
    assert got["nan"] is ValueError and got["inf"] is OverflowError
    assert got["forward_5e9_s"] is msgs.StampRangeError
