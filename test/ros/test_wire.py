"""biastar_ms_ros.ros.wire: a Nav2 action result whose path goes to rclpy as CDR bytes is
the message the Python objects give (rclpy's own conversion and serializer as the
reference), for both actions; its bytes are fixed at the first send; paths the writer does
not encode fall back to the objects."""
from __future__ import annotations

import numpy as np
import pytest

nav2_action = pytest.importorskip(
    "nav2_msgs.action", reason="nav2_msgs is not built here (scripts/env.sh builds it into "
    ".venv where a C compiler and the Python headers exist)")

from builtin_interfaces.msg import Duration, Time  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from biastar_ms_ros.ros import wire  # noqa: E402
from biastar_ms_ros.ros.messages import make_path  # noqa: E402

ACTIONS = (nav2_action.ComputePathToPose, nav2_action.ComputePathThroughPoses)


def _path(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A planner-like path: ``n`` poses ~0.9 cell (3 cm) apart, headings, increasing
    times (s)."""
    rng = np.random.default_rng(seed)
    heading = np.cumsum(rng.normal(0.0, 0.05, n))
    xy = np.cumsum(0.027 * np.column_stack([np.cos(heading), np.sin(heading)]), axis=0)
    return np.column_stack([xy, heading]), np.cumsum(rng.uniform(0.01, 0.03, n)) - 0.01


def _pair(action, pts, times, frame="map", status=4, error_msg="", code=0):
    """(reference response built from Python objects, the same as a wire result)."""
    stamp = Time(sec=1_766_500_000, nanosec=987_654_321)
    duration = Duration(sec=0, nanosec=23_456_789)
    response_type = action.Impl.GetResultService.Response
    ref = response_type(status=status, result=action.Result(
        path=make_path(pts, frame, stamp, times_s=times), planning_time=duration,
        error_code=code, error_msg=error_msg))
    got = response_type(status=status, result=wire.path_result(
        action.Result, wire.PathArgs(pts, frame, stamp, times)))
    got.result.planning_time, got.result.error_code = duration, code
    got.result.error_msg = error_msg
    return ref, got


@pytest.mark.parametrize("action", ACTIONS, ids=["to_pose", "through_poses"])
def test_available_here(action):
    """This machine (and CI) take the CDR route: the node's Nav2 tests go through it."""
    assert wire.available(action)


@pytest.mark.parametrize("action", ACTIONS, ids=["to_pose", "through_poses"])
def test_a_wire_result_is_the_object_built_message_pose_for_pose(action):
    """The bytes, read back by the RMW, and the struct rclpy fills from them
    (``_CONVERT_FROM_PY``), serialized again, both equal rclpy's conversion of the
    Python objects: every pose's position, orientation, stamp and frame, and the result's
    status, planning time, code and message; frames of every length mod 8."""
    assert wire.available(action)
    pts, times = _path(1000)
    for k, frame in enumerate(["m", "map", "odom_123", "a_long_frame_name"]):
        ref, got = _pair(action, pts, times, frame, status=4 + k % 3,
                         error_msg="é" * k, code=k)
        data = wire.response_bytes(got, got.result.wire_path)
        response_type = type(ref)
        assert deserialize_message(data, response_type) == ref
        sent = wire.wire_response(got)
        assert isinstance(sent, response_type) and type(sent) is not response_type
        back = deserialize_message(serialize_message(sent), response_type)
        assert back == ref
        poses = back.result.path.poses
        assert len(poses) == 1000 and back.result.path.header.frame_id == frame
        assert poses[10].header.frame_id == frame
        t10 = poses[10].header.stamp
        assert (t10.sec, t10.nanosec) == (ref.result.path.poses[10].header.stamp.sec,
                                          ref.result.path.poses[10].header.stamp.nanosec)
        assert poses[-1].pose.position.x == pts[-1, 0]  # exact floats, not re-rounded


def test_a_result_keeps_the_bytes_of_its_first_send():
    """A late get_result of a goal sends what its first answer sent, whatever happens to
    the arrays it was built from afterwards (no state shared between results)."""
    action = ACTIONS[0]
    pts, times = _path(50)
    ref, got = _pair(action, pts.copy(), times)
    first = wire.wire_response(got)
    got.result.wire_path.points[:] = 0.0  # the planner reuses or changes the array
    other_ref, other = _pair(action, _path(50, seed=1)[0], times)
    wire.wire_response(other)  # another goal's result in between
    again = wire.wire_response(got)
    response_type = type(ref)
    assert again._wire == first._wire
    assert deserialize_message(serialize_message(again), response_type) == ref
    assert deserialize_message(serialize_message(wire.wire_response(other)),
                               response_type) == other_ref


def test_a_path_the_writer_does_not_encode_goes_as_objects():
    """Non-finite times: no wire message (no bytes written); :func:`with_path_objects`
    then gives the objects route, with make_path's own error for such a path."""
    action = ACTIONS[0]
    pts, times = _path(5)
    _ref, got = _pair(action, pts, times)
    bad = times.copy()
    bad[2] = np.nan
    got.result.wire_path = wire.PathArgs(pts, "map", got.result.wire_path.stamp, bad)
    assert wire.wire_response(got) is None and got.result.wire_cache is None
    with pytest.raises(ValueError):
        make_path(pts, "map", got.result.wire_path.stamp, times_s=bad)
    with pytest.raises(ValueError):
        wire.with_path_objects(got)
    got.result.wire_path = wire.PathArgs(pts, "map", got.result.wire_path.stamp, times)
    wire.with_path_objects(got)
    assert got.result.path == make_path(pts, "map", got.result.wire_path.stamp, times_s=times)


def test_a_plain_result_is_not_sent_as_wire():
    """A result without wire arguments (a failure, or a node without the CDR route) is
    sent by rclpy's own conversion."""
    action = ACTIONS[0]
    response = action.Impl.GetResultService.Response(status=6, result=action.Result(
        error_code=308, error_msg="no_path: ..."))
    assert wire.wire_response(response) is None
    assert wire.with_path_objects(response) is response and not response.result.path.poses
