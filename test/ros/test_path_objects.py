"""Unit tests of biastar_ms_ros.ros.path_objects: the fast-built ``nav_msgs/Path`` objects
are the reference builder's messages (no DDS, no executor)."""
from __future__ import annotations

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from nav_msgs.msg import Path
from rclpy.serialization import deserialize_message, serialize_message

from biastar_ms_ros.ros import cdr
from biastar_ms_ros.ros import messages as msgs
from biastar_ms_ros.ros import path_objects
from biastar_ms_ros.ros.path_objects import FILLED_SLOTS, path_message, slots_match
from test_cdr import FRAMES, _random_path


def test_the_filled_slots_are_every_slot_of_this_rosidl():
    """The fast builder fills every slot of each class (else it would build messages with
    missing fields; it then falls back to make_path)."""
    assert slots_match()
    for cls, slots in FILLED_SLOTS.items():
        assert tuple(cls.__slots__) == slots, cls


@pytest.mark.parametrize("frame", FRAMES)
def test_fast_path_is_the_reference_message(frame):
    """path_message == make_path, field for field (exact floats), and rclpy's conversion
    reads the fast objects back as that message, for every optional argument; the result
    also equals plan/smoothed's bytes read back."""
    rng = np.random.default_rng(3 + len(frame))
    stamp = Time(sec=1_797_450_000, nanosec=987_654_321)
    for n in (0, 1, 2, 7, 333):
        pts = _random_path(rng, n)
        times = np.sort(rng.uniform(0.0, 90.0, n))
        cases = [dict(), dict(goal_yaw=0.7), dict(yaw=rng.uniform(-3.2, 3.2, n)),
                 dict(times_s=times), dict(times_s=times, goal_yaw=-3.0),
                 dict(times_s=times - 2e9),  # stamps before 0 clamp at 0
                 dict(times_s=times + 0.5e-9)]  # half nanoseconds round as make_path's
        for kw in cases:
            want = msgs.make_path(pts, frame, stamp, **kw)
            got = path_message(pts, frame, stamp, **kw)
            assert type(got) is Path and got == want, (n, kw)
            # (bytes are not compared: rclpy's serializer leaves alignment padding unset)
            assert deserialize_message(serialize_message(got), Path) == want, (n, kw)
            assert deserialize_message(cdr.serialize_path(pts, frame, stamp, **kw), Path) == got
        xyyaw = np.column_stack((pts, rng.uniform(-3, 3, n)))
        assert path_message(xyyaw, frame, Time()) == msgs.make_path(xyyaw, frame, Time())


def test_fast_path_objects_behave_as_constructed_ones():
    """The objects take assignments (the setters read ``_check_fields``), compare, print
    and copy as the constructor's do."""
    import copy

    pts = np.array([[0.0, 0.0], [0.5, 0.25], [1.0, 1.0]])
    got = path_message(pts, "map", Time(sec=5), times_s=np.array([0.0, 1.0, 2.5]))
    ref = msgs.make_path(pts, "map", Time(sec=5), times_s=np.array([0.0, 1.0, 2.5]))
    assert repr(got) == repr(ref)
    assert copy.deepcopy(got) == ref
    got.poses[1].header.frame_id = "odom"
    got.poses[1].pose.position.x = 7.0
    assert got != ref and got.poses[1].header.frame_id == "odom"
    assert deserialize_message(serialize_message(got), Path) == got


def test_fast_path_falls_back_to_the_reference():
    """Values make_path handles itself (a NaN or huge time, a stamp past int32 seconds,
    fewer times than points) give its message or its error; classes with other slots make
    the builder use make_path."""
    def outcome(make):
        try:
            return make()
        except Exception as exc:  # noqa: BLE001 - the error type is the outcome
            return type(exc)

    pts = np.array([[0.0, 0.0], [1.0, 0.0]])
    late = Time(sec=2 ** 31 - 1, nanosec=0)
    for stamp in (late, Time(sec=3)):
        for times in (np.array([0.0, 5.0]), np.array([0.0, np.nan]), np.array([0.0, 1e300]),
                      np.array([0.0])):
            ref = outcome(lambda: msgs.make_path(pts, "map", stamp, times_s=times))
            got = outcome(lambda: path_message(pts, "map", stamp, times_s=times))
            assert got == ref, (stamp, times)
    assert outcome(lambda: path_message(pts, "map", Time(sec=2 ** 31))) is msgs.StampRangeError


def test_fast_path_uses_the_reference_when_the_slots_differ(monkeypatch):
    calls = []

    def reference(*args, **kwargs):
        calls.append(args)
        return msgs.make_path(*args, **kwargs)

    monkeypatch.setattr(path_objects, "_SLOTS_MATCH", False)
    monkeypatch.setattr(path_objects, "make_path", reference)
    pts = np.array([[0.0, 0.0], [1.0, 0.0]])
    assert path_message(pts, "map", Time(sec=1)) == msgs.make_path(pts, "map", Time(sec=1))
    assert len(calls) == 1
