"""The project's own tf buffer (ros/tf_buffer.py): chains, time, errors, bounded history; the
tf2_ros adapter's rules on a stand-in buffer; and one in-process run with real /tf and
/tf_static publishers."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from biastar_ms_ros.ros.tf_buffer import (MAX_SAMPLES_PER_FRAME, OwnTfLookup, Tf2RosLookup,
                                          TfBuffer, TfError, Transform)


class Clock:
    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def _quat(roll=0.0, pitch=0.0, yaw=0.0):
    return tuple(Rotation.from_euler("xyz", [roll, pitch, yaw]).as_quat())  # x, y, z, w


def _matrix(translation, quat) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(quat).as_matrix()
    m[:3, 3] = translation
    return m


def _project(m: np.ndarray):
    return m[0, 3], m[1, 3], math.atan2(m[1, 0], m[0, 0])


def _tree(clock: Clock) -> tuple[TfBuffer, dict]:
    """map -(static)- odom -(dynamic)- base_link -(static)- laser, base_link -(static)- camera,
    with roll and pitch on the way so the 3D composition matters."""
    buf = TfBuffer(clock)
    edges = {
        ("map", "odom"): ((1.0, 2.0, 0.0), _quat(yaw=0.5), True),
        ("odom", "base_link"): ((3.0, -1.0, 0.1), _quat(roll=0.05, pitch=-0.04, yaw=1.2), False),
        ("base_link", "laser"): ((0.2, 0.0, 0.3), _quat(pitch=0.3, yaw=-0.7), True),
        ("base_link", "camera"): ((0.1, 0.1, 0.5), _quat(roll=0.2, yaw=2.0), True),
    }
    for (parent, child), (t, q, static) in edges.items():
        assert buf.set_transform(parent, child, clock.t, t, q, static=static)
    mats = {k: _matrix(t, q) for k, (t, q, _) in edges.items()}
    return buf, mats


def test_chain_of_any_depth_composes_in_3d_then_projects():
    clock = Clock()
    buf, m = _tree(clock)
    lookup = OwnTfLookup(buf)
    map_laser = m["map", "odom"] @ m["odom", "base_link"] @ m["base_link", "laser"]
    assert lookup.lookup("map", "laser") == pytest.approx(_project(map_laser), abs=1e-12)
    # The other way round, and between siblings (common ancestor base_link, not the root).
    assert lookup.lookup("laser", "map") == pytest.approx(
        _project(np.linalg.inv(map_laser)), abs=1e-12)
    laser_camera = np.linalg.inv(m["base_link", "laser"]) @ m["base_link", "camera"]
    assert lookup.lookup("laser", "camera") == pytest.approx(_project(laser_camera), abs=1e-12)
    # A pose given in the camera frame, in map.
    pose = _matrix((0.5, -0.2, 0.1), _quat(roll=0.1, yaw=0.3))
    got = lookup.transform_pose("map", "camera", (0.5, -0.2, 0.1), _quat(roll=0.1, yaw=0.3))
    want = m["map", "odom"] @ m["odom", "base_link"] @ m["base_link", "camera"] @ pose
    assert got == pytest.approx(_project(want), abs=1e-12)
    # Same frame: identity, even for a frame tf has never heard of (a goal already in map).
    assert lookup.lookup("nowhere", "nowhere") == (0.0, 0.0, 0.0)
    assert lookup.lookup("/map", "map") == (0.0, 0.0, 0.0)


def test_transform_algebra_against_matrices():
    rng = np.random.default_rng(3)
    for _ in range(50):
        ta, tb = rng.normal(size=3), rng.normal(size=3)
        qa, qb = Rotation.random(random_state=rng).as_quat(), Rotation.random(
            random_state=rng).as_quat()
        a, b = Transform(tuple(ta), tuple(qa)), Transform(tuple(tb), tuple(qb))
        ab = a.compose(b)
        want = _matrix(ta, qa) @ _matrix(tb, qb)
        np.testing.assert_allclose(_matrix(ab.translation, ab.rotation), want, atol=1e-12)
        inv = a.inverse()
        np.testing.assert_allclose(_matrix(inv.translation, inv.rotation),
                                   np.linalg.inv(_matrix(ta, qa)), atol=1e-12)


def test_lookup_at_a_stamp_interpolates_between_the_bracketing_samples():
    clock = Clock(10.0)
    buf = TfBuffer(clock)
    buf.set_transform("odom", "base_link", 9.0, (0.0, 0.0, 0.0), _quat(yaw=0.0))
    buf.set_transform("odom", "base_link", 10.0, (2.0, 4.0, 0.0), _quat(yaw=1.0))
    lookup = OwnTfLookup(buf)
    assert lookup.lookup("odom", "base_link", stamp=9.25) == pytest.approx((0.5, 1.0, 0.25))
    assert lookup.lookup("odom", "base_link", stamp=9.0) == pytest.approx((0.0, 0.0, 0.0))
    # Slerp goes the short way round across +-pi.
    buf.set_transform("odom", "b2", 9.0, (0.0, 0.0, 0.0), _quat(yaw=3.0))
    buf.set_transform("odom", "b2", 10.0, (0.0, 0.0, 0.0), _quat(yaw=-3.0))
    yaw = lookup.lookup("odom", "b2", stamp=9.5)[2]
    assert abs(abs(yaw) - math.pi) < 1e-9


def test_stamp_outside_the_history_takes_the_end_sample_only_within_the_tolerance():
    clock = Clock(10.0)
    buf = TfBuffer(clock)
    buf.set_transform("odom", "base_link", 9.0, (0.0, 0.0, 0.0), _quat())
    buf.set_transform("odom", "base_link", 10.0, (1.0, 0.0, 0.0), _quat())
    lookup = OwnTfLookup(buf)
    assert lookup.lookup("odom", "base_link", stamp=10.05, tolerance_s=0.1)[0] == 1.0
    assert lookup.lookup("odom", "base_link", stamp=8.95, tolerance_s=0.1)[0] == 0.0
    with pytest.raises(TfError, match="newest is 0.500 s older"):
        lookup.lookup("odom", "base_link", stamp=10.5, tolerance_s=0.1)
    with pytest.raises(TfError, match="oldest kept is 1.000 s later"):
        lookup.lookup("odom", "base_link", stamp=8.0, tolerance_s=0.1)


def test_latest_lookup_uses_the_latest_common_time_and_is_stale_past_the_tolerance():
    clock = Clock(20.0)
    buf = TfBuffer(clock)
    buf.set_transform("map", "odom", 19.0, (0.0, 0.0, 0.0), _quat())
    buf.set_transform("map", "odom", 20.0, (1.0, 0.0, 0.0), _quat())
    buf.set_transform("odom", "base_link", 19.5, (0.0, 0.0, 0.0), _quat())
    lookup = OwnTfLookup(buf)
    # Latest common time 19.5: map <- odom interpolated there (x = 0.5).
    assert lookup.lookup("map", "base_link", tolerance_s=1.0)[0] == pytest.approx(0.5)
    assert lookup.lookup("map", "base_link", stamp=0.0, tolerance_s=1.0)[0] == pytest.approx(0.5)
    with pytest.raises(TfError, match=r"stale transform map <- base_link: .* 0\.500 s old"):
        lookup.lookup("map", "base_link", tolerance_s=0.2)
    # Static links only: never stale, whatever the clock says.
    buf.set_transform("base_link", "laser", 0.0, (0.1, 0.0, 0.0), _quat(), static=True)
    clock.t = 1e6
    assert lookup.lookup("base_link", "laser", tolerance_s=0.0) == (0.1, 0.0, 0.0)


def test_unknown_frames_disconnected_trees_and_loops_are_clear_errors():
    clock = Clock()
    buf, _ = _tree(clock)
    lookup = OwnTfLookup(buf)
    with pytest.raises(TfError, match=r"unknown frame 'base_footprint' \(known: base_link, "):
        lookup.lookup("map", "base_footprint")
    with pytest.raises(TfError, match="known: none yet"):
        OwnTfLookup(TfBuffer(clock)).lookup("map", "base_link")
    buf.set_transform("world", "other", clock.t, (0, 0, 0), _quat(), static=True)
    with pytest.raises(TfError, match="'map' and 'other' are not connected"):
        lookup.lookup("map", "other")
    buf.set_transform("a", "b", clock.t, (0, 0, 0), _quat(), static=True)
    buf.set_transform("b", "c", clock.t, (0, 0, 0), _quat(), static=True)
    buf.set_transform("c", "a", clock.t, (0, 0, 0), _quat(), static=True)
    with pytest.raises(TfError, match="loop in the tf tree: (a|b|c) -> .* -> "):
        lookup.lookup("map", "a")
    with pytest.raises(TfError, match="empty frame id"):
        lookup.lookup("", "map")
    with pytest.raises(TfError, match="tolerance"):
        lookup.lookup("map", "laser", tolerance_s=float("nan"))
    with pytest.raises(TfError, match="non-finite stamp"):
        lookup.lookup("map", "laser", stamp=float("inf"))
    with pytest.raises(TfError, match="norm"):
        lookup.transform_pose("map", "laser", (0, 0, 0), (0, 0, 0, 0))


def test_bad_transforms_are_refused_and_counted_not_raised():
    clock = Clock()
    buf = TfBuffer(clock)
    cases = [("map", "odom", 1.0, (math.nan, 0, 0), _quat()),
             ("map", "odom", 1.0, (0, 0, 0), (0, 0, 0, 0)),
             ("map", "odom", 1.0, (0, 0, 0), (0, 0, math.inf, 1)),
             ("map", "odom", math.nan, (0, 0, 0), _quat()),
             ("", "odom", 1.0, (0, 0, 0), _quat()),
             ("odom", "/odom", 1.0, (0, 0, 0), _quat()),
             ("map", "odom", 1.0, (0, 0), _quat())]
    for case in cases:
        assert buf.set_transform(*case) is False, case
    assert buf.rejected == len(cases) and buf.frames() == set()
    assert "own parent" not in buf.last_rejection  # the last one: 3 + 4 numbers
    # A non-unit quaternion is normalised, not refused.
    assert buf.set_transform("map", "odom", 1.0, (0, 0, 0), (0, 0, 2 * math.sin(0.25),
                                                              2 * math.cos(0.25)))
    assert OwnTfLookup(buf).lookup("map", "odom", stamp=1.0)[2] == pytest.approx(0.5)


def test_history_is_bounded_in_time_and_count_and_takes_samples_out_of_order():
    clock = Clock()
    buf = TfBuffer(clock, cache_time_s=10.0)
    for i in range(200):  # 20 s at 10 Hz
        buf.set_transform("odom", "base_link", i * 0.1, (i * 0.1, 0, 0), _quat())
    link = buf._links["base_link"]
    assert link.times[-1] - link.times[0] <= 10.0 + 1e-9 and len(link.times) <= 101
    lookup = OwnTfLookup(buf)
    with pytest.raises(TfError, match="oldest kept"):
        lookup.lookup("odom", "base_link", stamp=5.0, tolerance_s=0.1)
    # Out of order: a late sample lands in its place; the same stamp again replaces.
    buf.set_transform("odom", "base_link", 15.05, (100.0, 0, 0), _quat())
    assert lookup.lookup("odom", "base_link", stamp=15.05)[0] == 100.0
    buf.set_transform("odom", "base_link", 15.05, (-1.0, 0, 0), _quat())
    assert lookup.lookup("odom", "base_link", stamp=15.05)[0] == -1.0
    assert link.times == sorted(link.times)
    # A flood of samples inside the window is capped by count.
    flood = TfBuffer(clock, cache_time_s=10.0)
    for i in range(MAX_SAMPLES_PER_FRAME + 500):
        flood.set_transform("odom", "base_link", 1.0 + i * 1e-6, (0, 0, 0), _quat())
    assert len(flood._links["base_link"].times) == MAX_SAMPLES_PER_FRAME


def test_reparenting_and_static_to_dynamic_replace_the_link():
    clock = Clock()
    buf = TfBuffer(clock)
    buf.set_transform("odom", "base_link", clock.t, (1, 0, 0), _quat())
    buf.set_transform("map", "odom", clock.t, (0, 0, 0), _quat(), static=True)
    buf.set_transform("map", "base_link", clock.t, (5, 0, 0), _quat(), static=True)
    assert OwnTfLookup(buf).lookup("map", "base_link") == (5.0, 0.0, 0.0)
    assert buf._links["base_link"].parent == "map"


# ============================================================================ tf2_ros adapter
class _FakeTf2Error(Exception):
    pass


class _FakeTf2Buffer:
    """tf2_ros.Buffer's lookup_transform as far as the adapter uses it, answering from our own
    buffer, with tf2's behaviour: a time of 0 is the latest (stamped with the latest common
    time, 0 for static links only); another time must lie within the history."""

    def __init__(self, buf: TfBuffer) -> None:
        self.buf = buf

    def lookup_transform(self, target, source, when):
        from geometry_msgs.msg import TransformStamped

        try:
            if when == 0.0:
                tr = self.buf.lookup_transform(target, source, None, tolerance_s=math.inf)
                up_s, up_t = self.buf._chain(source), self.buf._chain(target)
                common = next(f for f in up_s if f in up_t)
                chain = up_s[:up_s.index(common)] + up_t[:up_t.index(common)]
                dyn = [self.buf._links[f].times[-1] for f in chain
                       if not self.buf._links[f].static]
                stamp = min(dyn) if dyn else 0.0
            else:
                tr = self.buf.lookup_transform(target, source, when, tolerance_s=0.0)
                stamp = when
        except TfError as exc:
            raise _FakeTf2Error(str(exc)) from exc
        msg = TransformStamped()
        msg.header.stamp.sec = int(stamp)
        msg.header.stamp.nanosec = int(round((stamp - int(stamp)) * 1e9))
        msg.transform.translation.x, msg.transform.translation.y, \
            msg.transform.translation.z = tr.translation
        (msg.transform.rotation.x, msg.transform.rotation.y, msg.transform.rotation.z,
         msg.transform.rotation.w) = tr.rotation
        return msg


def test_tf2_ros_adapter_gives_the_same_answers_and_errors_as_the_own_buffer():
    clock = Clock(10.0)
    buf, _ = _tree(clock)
    buf.set_transform("odom", "base_link", 9.0, (3.0, -1.0, 0.1), _quat(yaw=1.0))
    own = OwnTfLookup(buf)
    adapter = Tf2RosLookup(_FakeTf2Buffer(buf), clock, _FakeTf2Error, lambda s: s)
    for args in [("map", "laser"), ("laser", "camera"), ("map", "base_link")]:
        assert adapter.lookup(*args) == pytest.approx(own.lookup(*args), abs=1e-9)
        assert adapter.lookup(*args, stamp=9.5) == pytest.approx(own.lookup(*args, stamp=9.5),
                                                                  abs=1e-9)
    # Within the tolerance past the newest sample: the latest one.
    assert adapter.lookup("map", "base_link", stamp=10.05, tolerance_s=0.1) == pytest.approx(
        own.lookup("map", "base_link", stamp=10.05, tolerance_s=0.1), abs=1e-9)
    with pytest.raises(TfError, match="within 0.100 s"):
        adapter.lookup("map", "base_link", stamp=11.0, tolerance_s=0.1)
    clock.t = 12.0
    with pytest.raises(TfError, match="stale transform map <- base_link: .* 2.000 s old"):
        adapter.lookup("map", "base_link", tolerance_s=0.5)
    assert adapter.lookup("base_link", "laser", tolerance_s=0.0) == pytest.approx(
        own.lookup("base_link", "laser"))  # static only: never stale
    with pytest.raises(TfError, match="unknown frame 'nowhere'"):
        adapter.lookup("map", "nowhere")
    assert adapter.transform_pose("map", "camera", (1, 2, 3), _quat(yaw=0.4),
                                  stamp=9.5) == pytest.approx(
        own.transform_pose("map", "camera", (1, 2, 3), _quat(yaw=0.4), stamp=9.5), abs=1e-9)


# ============================================================================ in-process, rclpy
def test_listener_over_real_tf_and_tf_static_publishers():
    """A static map -> odom published before the listener exists (transient_local must
    deliver it), a dynamic odom -> base_link published while it runs."""
    pytest.importorskip("tf2_msgs.msg", reason="tf2_msgs is not built here (interfaces/)")
    import rclpy
    from geometry_msgs.msg import TransformStamped
    from rclpy.executors import SingleThreadedExecutor
    from tf2_msgs.msg import TFMessage

    from biastar_ms_ros.ros.tf_buffer import make_tf_lookup, tf_qos

    def stamped(parent, child, t, xyz, yaw):
        msg = TransformStamped()
        msg.header.frame_id, msg.child_frame_id = parent, child
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int(round((t % 1) * 1e9))
        msg.transform.translation.x, msg.transform.translation.y, \
            msg.transform.translation.z = xyz
        msg.transform.rotation.z, msg.transform.rotation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        return msg

    rclpy.init()
    try:
        pub_node = rclpy.create_node("tf_test_publisher")
        dynamic_qos, static_qos = tf_qos()
        static_pub = pub_node.create_publisher(TFMessage, "/tf_static", static_qos)
        tf_pub = pub_node.create_publisher(TFMessage, "/tf", dynamic_qos)
        static_pub.publish(TFMessage(transforms=[stamped("map", "odom", 0.0, (1.0, 0.0, 0.0),
                                                         math.pi / 2)]))
        node = rclpy.create_node("tf_test_listener")
        lookup, listener = make_tf_lookup(node, use_tf2_ros=False)
        assert lookup.backend == "own buffer"
        executor = SingleThreadedExecutor()
        executor.add_node(pub_node)
        executor.add_node(node)
        now = node.get_clock().now().nanoseconds * 1e-9
        got, deadline = None, time.monotonic() + 20.0
        while got is None and time.monotonic() < deadline:
            tf_pub.publish(TFMessage(transforms=[stamped("odom", "base_link", now,
                                                         (2.0, 0.0, 0.0), 0.0)]))
            executor.spin_once(timeout_sec=0.1)
            try:
                got = lookup.lookup("map", "base_link", tolerance_s=30.0)
            except TfError:
                pass
        assert got == pytest.approx((1.0, 2.0, math.pi / 2), abs=1e-9)
        with pytest.raises(TfError, match="unknown frame 'laser'"):
            lookup.lookup("map", "laser")
        listener.destroy()
        executor.shutdown()
        node.destroy_node()
        pub_node.destroy_node()
    finally:
        rclpy.shutdown()
