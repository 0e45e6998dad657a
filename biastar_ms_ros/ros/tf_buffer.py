"""tf for the planner: the pose of one frame in another, from ``/tf`` and ``/tf_static``.

One interface, :class:`TfLookup`, two implementations:

* :class:`Tf2RosLookup` -- over ``tf2_ros`` (``Buffer`` + ``TransformListener``), where it is
  importable (an apt install of ROS);
* :class:`OwnTfLookup` -- over :class:`TfBuffer`, this module's own buffer, fed by
  :class:`TfListener` from ``tf2_msgs/TFMessage`` on ``/tf`` and ``/tf_static`` (the pip route,
  where PyPI has no tf2_ros).

:func:`make_tf_lookup` picks one. Both answer the same questions with the same errors:

* ``lookup(target, source, stamp, tolerance_s)`` -> ``(x, y, yaw)``: the pose of ``source``'s
  origin in ``target`` (tf2's ``lookup_transform(target, source)``), metres and radians;
* ``transform_pose(target, frame, position, orientation, stamp, tolerance_s)`` -> ``(x, y,
  yaw)``: a pose given in ``frame``, in ``target``.

**2D from 3D.** Transforms are composed in 3D (translation + unit quaternion) along the whole
chain; only the result is projected onto the plane: ``x``, ``y`` of the translation, and ``yaw =
atan2(R[1,0], R[0,0])``, the heading of the rotated x axis (for a pure yaw rotation, that yaw).

**Time.** Stamps are ROS times in seconds (``float``); ``stamp=None`` or ``0.0`` asks for the
latest transform (as a zero stamp does in tf2):

* *latest*: the newest time that every dynamic link of the chain has (tf2's "latest common
  time"); stale -- a :class:`TfError` -- when that time is more than ``tolerance_s`` older than
  now (the node's clock). A chain of static links only is never stale.
* *at a stamp*: each dynamic link is interpolated between the two samples that bracket the
  stamp (linear in translation, slerp in rotation, as tf2 does). A stamp beyond the newest or
  before the oldest sample takes that sample when it is within ``tolerance_s`` of it, else
  :class:`TfError` (no extrapolation).

**Errors.** Every failure is a :class:`TfError` whose message is one line saying why: an
unknown frame (with the frames that are known), frames in different trees, a loop in the tree,
a stale transform, a stamp outside the history, bad input.
"""
from __future__ import annotations

import bisect
import math
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Protocol

#: A 3-vector and a unit quaternion (x, y, z, w).
Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
Pose2D = tuple[float, float, float]

#: Seconds of dynamic history kept per frame (tf2_ros's default cache time).
DEFAULT_CACHE_TIME_S = 10.0
#: Samples kept per frame at most, whatever their times (bounds memory under a flood).
MAX_SAMPLES_PER_FRAME = 10_000
#: Longest chain walked from a frame to its root (a deeper one is reported as a loop).
MAX_DEPTH = 1000
#: How many known frames an "unknown frame" error lists.
_LISTED_FRAMES = 8


class TfError(Exception):
    """A transform that cannot be given. ``str(err)`` is one line saying why."""


# ============================================================================ 3D rigid transforms
@dataclass(frozen=True)
class Transform:
    """``p_parent = R(rotation) p_child + translation``; rotation a unit quaternion (x, y, z, w)."""

    translation: Vec3 = (0.0, 0.0, 0.0)
    rotation: Quat = (0.0, 0.0, 0.0, 1.0)

    def compose(self, other: Transform) -> Transform:
        """``self * other``: first ``other``, then ``self`` (parent <- mid <- child)."""
        t = _rotate(self.rotation, other.translation)
        return Transform((self.translation[0] + t[0], self.translation[1] + t[1],
                          self.translation[2] + t[2]),
                         _normalised(_qmul(self.rotation, other.rotation)))

    def inverse(self) -> Transform:
        x, y, z, w = self.rotation
        inv = (-x, -y, -z, w)
        t = _rotate(inv, self.translation)
        return Transform((-t[0], -t[1], -t[2]), inv)

    def to_2d(self) -> Pose2D:
        """``(x, y, yaw)``: the translation's x, y and the heading of the rotated x axis."""
        x, y, z, w = self.rotation
        r00 = 1.0 - 2.0 * (y * y + z * z)
        r10 = 2.0 * (x * y + w * z)
        return (self.translation[0], self.translation[1], math.atan2(r10, r00))


def _qmul(a: Quat, b: Quat) -> Quat:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def _rotate(q: Quat, v: Vec3) -> Vec3:
    x, y, z, w = q
    vx, vy, vz = v
    # v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
    cx, cy, cz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
    ccx, ccy, ccz = y * cz - z * cy, z * cx - x * cz, x * cy - y * cx
    return (vx + 2.0 * (w * cx + ccx), vy + 2.0 * (w * cy + ccy), vz + 2.0 * (w * cz + ccz))


def _normalised(q: Quat) -> Quat:
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def checked_transform(translation: Iterable[float], rotation: Iterable[float]) -> Transform:
    """A :class:`Transform` from raw numbers, the quaternion normalised; :class:`TfError` for a
    non-finite number or a quaternion of norm below 1e-6."""
    t = tuple(float(v) for v in translation)
    q = tuple(float(v) for v in rotation)
    if len(t) != 3 or len(q) != 4:
        raise TfError(f"a transform needs 3 + 4 numbers, got {len(t)} + {len(q)}")
    if not all(math.isfinite(v) for v in t + q):
        raise TfError(f"non-finite transform: translation {t}, rotation {q}")
    n = math.sqrt(sum(v * v for v in q))
    if n < 1e-6:
        raise TfError(f"rotation quaternion of norm {n:.3g} (not a rotation)")
    return Transform(t, (q[0] / n, q[1] / n, q[2] / n, q[3] / n))  # type: ignore[arg-type]


def interpolate(a: Transform, b: Transform, s: float) -> Transform:
    """``a`` at ``s = 0``, ``b`` at ``s = 1``: linear in translation, slerp in rotation."""
    t = tuple(a.translation[i] + s * (b.translation[i] - a.translation[i]) for i in range(3))
    qa, qb = a.rotation, b.rotation
    dot = sum(qa[i] * qb[i] for i in range(4))
    if dot < 0.0:  # the shorter way round
        qb, dot = tuple(-v for v in qb), -dot
    if dot > 0.9995:  # nearly equal: normalised lerp
        q = _normalised(tuple(qa[i] + s * (qb[i] - qa[i]) for i in range(4)))  # type: ignore
    else:
        theta = math.acos(dot)
        sa, sb = math.sin((1.0 - s) * theta), math.sin(s * theta)
        q = _normalised(tuple((sa * qa[i] + sb * qb[i]) for i in range(4)))  # type: ignore
    return Transform(t, q)  # type: ignore[arg-type]


# ============================================================================ the interface
class TfLookup(Protocol):
    """What the planner asks of tf (module docstring: frames, time, errors)."""

    #: "tf2_ros" or "own buffer": which implementation answers (for the log).
    backend: str

    def lookup(self, target: str, source: str, stamp: float | None = None,
               tolerance_s: float = 0.1) -> Pose2D:
        """Pose of ``source``'s origin in ``target`` as ``(x, y, yaw)``; raises TfError."""
        ...

    def transform_pose(self, target: str, frame: str, position: Vec3, orientation: Quat,
                       stamp: float | None = None, tolerance_s: float = 0.1) -> Pose2D:
        """A pose in ``frame`` (position, quaternion x y z w) as ``(x, y, yaw)`` in
        ``target``; raises TfError."""
        ...


def _frame_id(frame: str) -> str:
    """tf frame ids carry no leading slash; an empty one is an error."""
    if not isinstance(frame, str):
        raise TfError(f"frame id must be a string, got {type(frame).__name__}")
    name = frame.lstrip("/")
    if not name:
        raise TfError("empty frame id")
    return name


def _check_tolerance(tolerance_s: float) -> float:
    tol = float(tolerance_s)
    if not tol >= 0.0:  # NaN fails too; inf is allowed (no staleness limit)
        raise TfError(f"transform tolerance must be >= 0 s, got {tolerance_s!r}")
    return tol


def _check_stamp(stamp: float | None) -> float | None:
    """None for "latest" (None or 0.0), else the stamp in seconds."""
    if stamp is None:
        return None
    t = float(stamp)
    if not math.isfinite(t):
        raise TfError(f"non-finite stamp {stamp!r}")
    return None if t == 0.0 else t


# ============================================================================ the own buffer
class _Link:
    """One child frame's transform to its parent: static, or a time-sorted history."""

    __slots__ = ("parent", "static", "times", "values")

    def __init__(self, parent: str, static: bool) -> None:
        self.parent = parent
        self.static = static
        self.times: list[float] = []
        self.values: list[Transform] = []

    def insert(self, t: float, value: Transform, cache_time_s: float) -> None:
        if self.static:
            self.times, self.values = [t], [value]
            return
        i = bisect.bisect_right(self.times, t)
        if i > 0 and self.times[i - 1] == t:  # same stamp again: the newer message wins
            self.values[i - 1] = value
        else:
            self.times.insert(i, t)
            self.values.insert(i, value)
        # Bounded history: cache_time_s behind the newest sample, MAX_SAMPLES_PER_FRAME at most.
        cut = bisect.bisect_left(self.times, self.times[-1] - cache_time_s)
        cut = max(cut, len(self.times) - MAX_SAMPLES_PER_FRAME)
        if cut > 0:
            del self.times[:cut]
            del self.values[:cut]

    def at(self, t: float, tolerance_s: float, child: str) -> Transform:
        if self.static:
            return self.values[0]
        times = self.times
        if t >= times[-1]:
            if t - times[-1] <= tolerance_s:
                return self.values[-1]
            raise TfError(f"no transform {self.parent} <- {child} at t = {t:.6f} s: the newest "
                          f"is {t - times[-1]:.3f} s older (tolerance {tolerance_s:.3f} s)")
        if t <= times[0]:
            if times[0] - t <= tolerance_s:
                return self.values[0]
            raise TfError(f"no transform {self.parent} <- {child} at t = {t:.6f} s: the oldest "
                          f"kept is {times[0] - t:.3f} s later (history "
                          f"{times[-1] - times[0]:.3f} s, tolerance {tolerance_s:.3f} s)")
        i = bisect.bisect_right(times, t)
        t0, t1 = times[i - 1], times[i]
        return interpolate(self.values[i - 1], self.values[i], (t - t0) / (t1 - t0))


class TfBuffer:
    """A tf tree: each child frame has one parent, through a static transform or a bounded
    history of dynamic ones (``cache_time_s`` behind the newest sample). Thread-safe: the
    listener's callbacks add while the planner looks up.

    ``now`` gives the current ROS time in seconds (the node's clock), for the staleness of
    latest-time lookups.
    """

    def __init__(self, now: Callable[[], float], cache_time_s: float = DEFAULT_CACHE_TIME_S):
        if not (math.isfinite(cache_time_s) and cache_time_s > 0.0):
            raise ValueError(f"cache_time_s must be finite and > 0, got {cache_time_s!r}")
        self._now = now
        self.cache_time_s = float(cache_time_s)
        self._links: dict[str, _Link] = {}
        self._lock = threading.Lock()
        #: Transforms refused so far (non-finite, zero quaternion, bad frame ids).
        self.rejected = 0
        #: The last refusal's reason, for the log.
        self.last_rejection = ""

    # ------------------------------------------------------------------ input
    def set_transform(self, parent: str, child: str, stamp: float, translation: Iterable[float],
                      rotation: Iterable[float], static: bool = False) -> bool:
        """Adds ``parent <- child`` at ``stamp`` (s). Returns False (and counts it in
        ``rejected``) for bad input instead of raising: a listener must keep going."""
        try:
            p, c = _frame_id(parent), _frame_id(child)
            if p == c:
                raise TfError(f"frame {c!r} cannot be its own parent")
            t = float(stamp)
            if not math.isfinite(t):
                raise TfError(f"non-finite stamp for {p} <- {c}")
            value = checked_transform(translation, rotation)
        except (TfError, TypeError, ValueError) as exc:
            self.rejected += 1
            self.last_rejection = str(exc)
            return False
        with self._lock:
            link = self._links.get(c)
            if link is None or link.parent != p or link.static != static:
                link = self._links[c] = _Link(p, static)  # new, re-parented or re-typed
            link.insert(t, value, self.cache_time_s)
        return True

    def add_message(self, msg, static: bool) -> int:
        """Every ``geometry_msgs/TransformStamped`` of a ``tf2_msgs/TFMessage``; returns how
        many were taken."""
        taken = 0
        for ts in msg.transforms:
            tr, rot = ts.transform.translation, ts.transform.rotation
            stamp = ts.header.stamp.sec + ts.header.stamp.nanosec * 1e-9
            taken += self.set_transform(ts.header.frame_id, ts.child_frame_id, stamp,
                                        (tr.x, tr.y, tr.z), (rot.x, rot.y, rot.z, rot.w), static)
        return taken

    def frames(self) -> set[str]:
        with self._lock:
            return set(self._links) | {link.parent for link in self._links.values()}

    # ------------------------------------------------------------------ queries
    def _chain(self, frame: str) -> list[str]:
        """``[frame, parent, ..., root]``; TfError on a loop."""
        chain = [frame]
        seen = {frame}
        while chain[-1] in self._links:
            parent = self._links[chain[-1]].parent
            if parent in seen or len(chain) > MAX_DEPTH:
                loop = " -> ".join(chain[chain.index(parent):] + [parent]) \
                    if parent in seen else f"more than {MAX_DEPTH} frames"
                raise TfError(f"loop in the tf tree: {loop}")
            seen.add(parent)
            chain.append(parent)
        return chain

    def _unknown(self, frame: str) -> TfError:
        known = sorted(set(self._links) | {link.parent for link in self._links.values()})
        shown = ", ".join(known[:_LISTED_FRAMES]) + (", ..." if len(known) > _LISTED_FRAMES
                                                     else "")
        return TfError(f"unknown frame {frame!r} (known: {shown or 'none yet'})")

    def lookup_transform(self, target: str, source: str, stamp: float | None = None,
                         tolerance_s: float = 0.1) -> Transform:
        """``target <- source`` (3D); module docstring for the time rules."""
        target, source = _frame_id(target), _frame_id(source)
        tol = _check_tolerance(tolerance_s)
        t = _check_stamp(stamp)
        if target == source:  # needs no tf at all (a goal in the map frame, no tf published)
            return Transform()
        with self._lock:
            frames = set(self._links) | {link.parent for link in self._links.values()}
            for f in (target, source):
                if f not in frames:
                    raise self._unknown(f)
            up_s, up_t = self._chain(source), self._chain(target)
            if up_s[-1] != up_t[-1]:
                raise TfError(f"frames {target!r} and {source!r} are not connected (their roots "
                              f"are {up_t[-1]!r} and {up_s[-1]!r})")
            on_t = set(up_t)
            common = next(f for f in up_s if f in on_t)
            links_s = [(f, self._links[f]) for f in up_s[:up_s.index(common)]]
            links_t = [(f, self._links[f]) for f in up_t[:up_t.index(common)]]
            dynamic = [link for _, link in links_s + links_t if not link.static]
            if t is None and dynamic:
                t = min(link.times[-1] for link in dynamic)
                age = float(self._now()) - t
                if age > tol:
                    raise TfError(f"stale transform {target} <- {source}: the latest common time "
                                  f"is {age:.3f} s old (tolerance {tol:.3f} s)")
            t_eval = 0.0 if t is None else t
            # common <- source, common <- target, each composed from the links up to common.
            c_s = Transform()
            for f, link in reversed(links_s):
                c_s = c_s.compose(link.at(t_eval, tol, f))
            c_t = Transform()
            for f, link in reversed(links_t):
                c_t = c_t.compose(link.at(t_eval, tol, f))
        return c_t.inverse().compose(c_s)


class OwnTfLookup:
    """:class:`TfLookup` over a :class:`TfBuffer` (fed by a :class:`TfListener`)."""

    backend = "own buffer"

    def __init__(self, buffer: TfBuffer) -> None:
        self.buffer = buffer

    def lookup(self, target: str, source: str, stamp: float | None = None,
               tolerance_s: float = 0.1) -> Pose2D:
        return self.buffer.lookup_transform(target, source, stamp, tolerance_s).to_2d()

    def transform_pose(self, target: str, frame: str, position: Vec3, orientation: Quat,
                       stamp: float | None = None, tolerance_s: float = 0.1) -> Pose2D:
        pose = checked_transform(position, orientation)
        return self.buffer.lookup_transform(target, frame, stamp, tolerance_s).compose(
            pose).to_2d()


# ============================================================================ tf2_ros adapter
class Tf2RosLookup:
    """:class:`TfLookup` over a ``tf2_ros.Buffer`` (with its ``TransformListener``), giving the
    same answers and errors as :class:`OwnTfLookup`: tf2's exceptions become :class:`TfError`,
    a latest lookup older than the tolerance is stale, a stamp outside tf2's history falls back
    to the latest transform when that is within the tolerance of the stamp.

    ``errors`` is the exception type tf2_ros raises (``tf2_ros.TransformException``);
    ``to_time`` turns seconds into what the buffer takes (``rclpy.time.Time``).
    """

    backend = "tf2_ros"

    def __init__(self, buffer, now: Callable[[], float], errors: type[BaseException] | tuple,
                 to_time: Callable[[float], object]) -> None:
        self.buffer = buffer
        self._now = now
        self._errors = errors
        self._to_time = to_time

    def lookup_transform(self, target: str, source: str, stamp: float | None = None,
                         tolerance_s: float = 0.1) -> Transform:
        target, source = _frame_id(target), _frame_id(source)
        tol = _check_tolerance(tolerance_s)
        t = _check_stamp(stamp)
        if target == source:
            return Transform()
        try:
            if t is not None:
                try:
                    msg = self.buffer.lookup_transform(target, source, self._to_time(t))
                except self._errors as exc:
                    msg = self.buffer.lookup_transform(target, source, self._to_time(0.0))
                    got = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                    if got != 0.0 and abs(got - t) > tol:
                        raise TfError(f"no transform {target} <- {source} at t = {t:.6f} s "
                                      f"within {tol:.3f} s: {exc}") from exc
            else:
                msg = self.buffer.lookup_transform(target, source, self._to_time(0.0))
                got = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                age = float(self._now()) - got
                if got != 0.0 and age > tol:  # stamp 0: only static links
                    raise TfError(f"stale transform {target} <- {source}: the latest common time "
                                  f"is {age:.3f} s old (tolerance {tol:.3f} s)")
        except self._errors as exc:
            raise TfError(f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
                          ) from exc
        tr, rot = msg.transform.translation, msg.transform.rotation
        return checked_transform((tr.x, tr.y, tr.z), (rot.x, rot.y, rot.z, rot.w))

    def lookup(self, target: str, source: str, stamp: float | None = None,
               tolerance_s: float = 0.1) -> Pose2D:
        return self.lookup_transform(target, source, stamp, tolerance_s).to_2d()

    def transform_pose(self, target: str, frame: str, position: Vec3, orientation: Quat,
                       stamp: float | None = None, tolerance_s: float = 0.1) -> Pose2D:
        pose = checked_transform(position, orientation)
        return self.lookup_transform(target, frame, stamp, tolerance_s).compose(pose).to_2d()


# ============================================================================ ROS wiring
def tf_qos():
    """``(dynamic, static)`` QoS of the tf topics, as tf2_ros's listener uses them: /tf
    reliable + volatile, depth 100; /tf_static reliable + transient_local, depth 100 (a
    listener that starts late still gets every static transform)."""
    from .qos import TF_QOS, TF_STATIC_QOS  # rclpy: imported only when wiring a node

    return TF_QOS, TF_STATIC_QOS


class TfListener:
    """Subscribes ``/tf`` and ``/tf_static`` (``tf2_msgs/TFMessage``) on ``node`` and feeds
    ``buffer``. ``destroy()`` drops both subscriptions."""

    def __init__(self, node, buffer: TfBuffer, callback_group=None) -> None:
        from tf2_msgs.msg import TFMessage

        dynamic, static = tf_qos()
        self.node = node
        self.buffer = buffer
        self._subs = [
            node.create_subscription(TFMessage, "/tf", lambda m: buffer.add_message(m, False),
                                     dynamic, callback_group=callback_group),
            node.create_subscription(TFMessage, "/tf_static",
                                     lambda m: buffer.add_message(m, True), static,
                                     callback_group=callback_group),
        ]

    def destroy(self) -> None:
        for sub in self._subs:
            self.node.destroy_subscription(sub)
        self._subs = []


def _clock_seconds(node) -> Callable[[], float]:
    clock = node.get_clock()
    return lambda: clock.now().nanoseconds * 1e-9


def make_tf_lookup(node, cache_time_s: float = DEFAULT_CACHE_TIME_S, use_tf2_ros: bool = True,
                   callback_group=None) -> tuple[TfLookup, object]:
    """``(lookup, listener)`` for ``node``: tf2_ros where importable and ``use_tf2_ros``, else
    the own buffer over ``tf2_msgs``. Keep ``listener`` alive as long as ``lookup`` is used.
    Raises ImportError when neither tf2_ros nor tf2_msgs is importable (the caller logs that
    the Nav2 interface is off)."""
    now = _clock_seconds(node)
    if use_tf2_ros:
        try:
            import tf2_ros
            from rclpy.duration import Duration
            from rclpy.time import Time
        except ImportError:
            pass
        else:
            buffer = tf2_ros.Buffer(cache_time=Duration(seconds=cache_time_s), node=node)
            listener = tf2_ros.TransformListener(buffer, node, spin_thread=False)
            lookup = Tf2RosLookup(buffer, now, tf2_ros.TransformException,
                                  lambda s: Time(nanoseconds=int(round(s * 1e9))))
            return lookup, listener
    buffer = TfBuffer(now, cache_time_s)
    listener = TfListener(node, buffer, callback_group)
    return OwnTfLookup(buffer), listener


__all__ = ["DEFAULT_CACHE_TIME_S", "OwnTfLookup", "Pose2D", "Tf2RosLookup", "TfBuffer",
           "TfError", "TfListener", "TfLookup", "Transform", "checked_transform", "interpolate",
           "make_tf_lookup", "tf_qos"]
