"""Stamps past 2^31 s (issue 25 item 8): ``builtin_interfaces/Time(sec=2**31)`` was accepted
and, when the fast serializer fell back to rclpy's, wrapped silently to 1901. They are now
REJECTED (``StampRangeError``, a ValueError), the same way by the pre-serialized writers
(``cdr.serialize_path`` / ``serialize_trajectory``) and the reference builders (``make_path``
/ ``make_trajectory_msg``, ``ns_to_time``, ``seconds_to_duration``)."""
from __future__ import annotations

import numpy as np
import pytest
from builtin_interfaces.msg import Time

from biastar_ms_ros.planning.trajectory import Trajectory
from biastar_ms_ros.ros import cdr
from biastar_ms_ros.ros.messages import (MAX_STAMP_SEC, StampRangeError, make_path,
                                         make_trajectory_msg, ns_to_time, seconds_to_duration)

POINTS = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.5]])


def _time(sec: int, nanosec: int = 0) -> Time:
    t = Time()
    t.sec, t.nanosec = sec, nanosec  # rclpy's Time takes a value past int32 (it wraps on the wire)
    return t


@pytest.mark.parametrize("writer", ["fast", "reference"])
def test_a_header_stamp_past_int32_is_rejected(writer):
    stamp = _time(2 ** 31)
    with pytest.raises(StampRangeError, match="int32"):
        if writer == "fast":
            cdr.serialize_path(POINTS, "map", stamp)
        else:
            make_path(POINTS, "map", stamp)


@pytest.mark.parametrize("writer", ["fast", "reference"])
def test_pose_stamps_that_cross_int32_are_rejected_not_wrapped(writer):
    """The header fits; ``stamp + times_s`` of the later poses does not (the fast writer
    fell back to rclpy's, which wrote them as 1901)."""
    stamp = _time(MAX_STAMP_SEC - 1, 500_000_000)
    times = np.array([0.0, 1.0, 2.0])
    with pytest.raises(StampRangeError, match="int32"):
        if writer == "fast":
            cdr.serialize_path(POINTS, "map", stamp, times_s=times)
        else:
            make_path(POINTS, "map", stamp, times_s=times)
    # The last representable second still works, in both.
    ok = np.array([0.0, 0.4, 0.8])
    assert cdr.serialize_path(POINTS, "map", stamp, times_s=ok)
    assert make_path(POINTS, "map", stamp, times_s=ok).poses[-1].header.stamp.sec == \
        MAX_STAMP_SEC


def test_time_and_duration_builders_reject_past_int32():
    assert ns_to_time(MAX_STAMP_SEC * 10 ** 9).sec == MAX_STAMP_SEC
    with pytest.raises(StampRangeError):
        ns_to_time((MAX_STAMP_SEC + 1) * 10 ** 9)
    with pytest.raises(StampRangeError):
        seconds_to_duration(float(MAX_STAMP_SEC + 1))
    assert ns_to_time(-5).sec == 0  # negative counts are still clamped at 0 (documented)


def test_trajectory_header_past_int32_is_rejected_by_both_writers():
    traj = Trajectory.at_rest(np.array([0.0, 0.0]))
    stamp = _time(2 ** 31)
    with pytest.raises(StampRangeError):
        cdr.serialize_trajectory(traj, "map", stamp)
    with pytest.raises(StampRangeError):
        make_trajectory_msg(traj, "map", stamp)
