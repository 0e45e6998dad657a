"""Pre-serialized ``nav_msgs/Path`` and ``MultiDOFJointTrajectory`` (what the node publishes).

:func:`serialize_path` / :func:`serialize_trajectory` write the same messages as
:func:`~.messages.make_path` / :func:`~.messages.make_trajectory_msg` (the reference),
as CDR bytes built with numpy, for ``Publisher.publish``. Whether this RMW reads them
back as those messages is checked once per process (:func:`fast_serialization_available`);
:func:`as_message` turns either form back into a message.
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from nav_msgs.msg import Path
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import MultiDOFJointTrajectory

from biastar_ms_ros.ros.messages import (NS_PER_S, StampRangeError, check_stamp, make_path,
                                         make_trajectory_msg, path_pose_arrays, time_to_ns,
                                         trajectory_arrays)

# Building a Path of N poses as Python objects costs ~10 us per pose (six message objects,
# a checked setter per field), and publishing it converts every field back (docs/
# performance.md). The node instead writes the serialized message with numpy: CDR
# (little-endian, XCDR1: every primitive aligned to its size, offsets counted after the
# 4-byte encapsulation header), one structured-array row per pose. Whether this RMW
# serializes that way is checked once per process (:func:`fast_serialization_available`)
# by deserializing a few such messages; if not, the node publishes the message objects.

_CDR_LE_HEADER = b"\x00\x01\x00\x00"
_INT32_MAX = 2 ** 31 - 1
_F8, _U4, _I4 = "<f8", "<u4", "<i4"
_POSE_FIELDS = (("x", _F8), ("y", _F8), ("z", _F8),
                ("qx", _F8), ("qy", _F8), ("qz", _F8), ("qw", _F8))
_TRAJ_POINT_FIELDS = (
    ("n_transforms", _U4), ("tx", _F8), ("ty", _F8), ("tz", _F8),
    ("qx", _F8), ("qy", _F8), ("qz", _F8), ("qw", _F8),
    ("n_velocities", _U4), ("vx", _F8), ("vy", _F8), ("vz", _F8),
    ("wx", _F8), ("wy", _F8), ("wz", _F8),
    ("n_accelerations", _U4), ("ax", _F8), ("ay", _F8), ("az", _F8),
    ("alx", _F8), ("aly", _F8), ("alz", _F8),
    ("sec", _I4), ("nanosec", _U4))


class Unserializable(ValueError):
    """A value the fast writer does not encode (the reference builder handles it)."""


def _cdr_string(text: str) -> bytes:
    return text.encode("utf-8") + b"\x00"


def _record_dtype(fields: Sequence[tuple[str, str]], start: int) -> np.dtype:
    """The structured dtype of one CDR record starting at payload offset ``start``: each
    field at a multiple of its size (strings and bytes: 1), no padding after the last."""
    names, formats, offsets = [], [], []
    pos = start
    for name, fmt in fields:
        dt = np.dtype(fmt)
        align = dt.itemsize if dt.kind in "iuf" else 1
        pos += -pos % align
        names.append(name)
        formats.append(dt)
        offsets.append(pos - start)
        pos += dt.itemsize
    return np.dtype({"names": names, "formats": formats, "offsets": offsets,
                     "itemsize": pos - start})


class CdrWriter:
    """Appends CDR fields; ``pos`` is the payload offset (after the encapsulation header)."""

    def __init__(self) -> None:
        self._parts = [_CDR_LE_HEADER]
        self.pos = 0

    def _raw(self, data: bytes) -> None:
        self._parts.append(data)
        self.pos += len(data)

    def _align(self, n: int) -> None:
        if self.pos % n:
            self._raw(bytes(-self.pos % n))

    def i8(self, value: int) -> None:
        self._raw(int(value).to_bytes(1, "little", signed=True))

    def u16(self, value: int) -> None:
        self._align(2)
        self._raw(int(value).to_bytes(2, "little", signed=False))

    def u32(self, value: int) -> None:
        self._align(4)
        self._raw(int(value).to_bytes(4, "little", signed=False))

    def i32(self, value: int) -> None:
        self._align(4)
        self._raw(int(value).to_bytes(4, "little", signed=True))

    def string(self, text: str) -> None:
        data = _cdr_string(text)
        self.u32(len(data))
        self._raw(data)

    def records(self, fields: Sequence[tuple[str, str]], count: int,
                columns: dict[str, Any]) -> None:
        """``count`` records of ``fields``; ``columns`` maps a field to a scalar or an array
        of ``count`` values (unnamed fields stay 0). Records are laid out from ``pos``: all
        rows of one layout at once (a record whose size is a multiple of 8 leaves the next
        one at the same alignment)."""
        i = 0
        while i < count:
            dt = _record_dtype(fields, self.pos)
            n = count - i if dt.itemsize % 8 == 0 else 1
            rows = np.zeros(n, dtype=dt)
            for name, col in columns.items():
                rows[name] = col if np.ndim(col) == 0 else col[i:i + n]
            self._raw(rows.tobytes())
            i += n

    def getvalue(self) -> bytes:
        return b"".join(self._parts)


def _split_ns(ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(sec, nanosec)`` of int64 nanoseconds clamped at 0 (as :func:`ns_to_time`); a second
    count past int32 raises :class:`~.messages.StampRangeError`, as the reference builders do
    (rejected, never wrapped)."""
    ns = np.maximum(ns, 0)
    sec, nsec = np.divmod(ns, NS_PER_S)
    if len(sec) and sec.max() > _INT32_MAX:
        raise StampRangeError(f"stamp {int(sec.max())} s is past builtin_interfaces' int32 "
                              f"seconds (at most {_INT32_MAX} s, 2038-01-19): rejected")
    return sec, nsec


def _rounded_ns(seconds: np.ndarray) -> np.ndarray:
    """``int(round(s * 1e9))`` of every element (half to even, as Python's ``round``)."""
    with np.errstate(over="ignore", invalid="ignore"):
        scaled = np.asarray(seconds, dtype=float) * NS_PER_S
    if not np.isfinite(scaled).all() or (len(scaled) and np.abs(scaled).max() >= 2.0 ** 62):
        raise Unserializable("a time that is not finite or too large")
    return np.rint(scaled).astype(np.int64)


def _write_header(w: CdrWriter, stamp: Time, frame_id: str) -> None:
    check_stamp(stamp)  # StampRangeError, as make_path
    w.i32(stamp.sec)
    w.u32(stamp.nanosec)
    w.string(frame_id)


def write_path(w: CdrWriter, points: np.ndarray, frame_id: str, stamp: Time,
               yaw: np.ndarray | None = None, goal_yaw: float | None = None,
               times_s: np.ndarray | None = None) -> None:
    """Append the ``nav_msgs/Path`` of :func:`make_path` with the same arguments to ``w``,
    at ``w.pos`` (so a Path inside a larger message, e.g. an action result, is aligned as
    there).

    Raises:
        Unserializable: a value this writer does not encode (non-finite times).
        StampRangeError: as :func:`make_path`.
    """
    pts, sz, cz = path_pose_arrays(points, yaw, goal_yaw)
    n = len(pts)
    if times_s is None:
        sec, nsec = int(stamp.sec), int(stamp.nanosec)
    else:
        offsets = _rounded_ns(np.asarray(times_s, dtype=float)[:n])
        if len(offsets) != n:
            raise Unserializable("fewer times than points")
        sec, nsec = _split_ns(time_to_ns(stamp) + offsets)
    frame = _cdr_string(frame_id)
    _write_header(w, stamp, frame_id)
    w.u32(n)
    w.records((("sec", _I4), ("nanosec", _U4), ("frame_len", _U4),
               ("frame", f"S{len(frame)}")) + _POSE_FIELDS, n,
              dict(sec=sec, nanosec=nsec, frame_len=len(frame), frame=frame,
                   x=pts[:, 0], y=pts[:, 1], qz=sz, qw=cz))


def serialize_path(points: np.ndarray, frame_id: str, stamp: Time,
                   yaw: np.ndarray | None = None, goal_yaw: float | None = None,
                   times_s: np.ndarray | None = None) -> bytes:
    """The serialized ``nav_msgs/Path`` of :func:`make_path` with the same arguments, for
    ``Publisher.publish`` (check :func:`fast_serialization_available` first). Values the
    writer does not encode (non-finite times) go through :func:`make_path` and rclpy's
    serializer, with its errors. A stamp whose seconds do not fit int32 (past 2038-01-19,
    the header's or ``stamp + times_s[i]``) raises :class:`~.messages.StampRangeError` here
    and in :func:`make_path` alike: rejected, never wrapped."""
    try:
        w = CdrWriter()
        write_path(w, points, frame_id, stamp, yaw, goal_yaw, times_s)
        return w.getvalue()
    except Unserializable:
        return serialize_message(make_path(points, frame_id, stamp, yaw, goal_yaw, times_s))


def serialize_trajectory(traj, frame_id: str, stamp: Time, joint_name: str = "base_link",
                         yaw: np.ndarray | None = None) -> bytes:
    """The serialized ``MultiDOFJointTrajectory`` of :func:`make_trajectory_msg` with the
    same arguments (see :func:`serialize_path`)."""
    try:
        w = CdrWriter()
        _write_header(w, stamp, frame_id)
        w.u32(1)
        w.string(joint_name)
        n = len(traj.t)
        w.u32(n)
        if n:
            a = trajectory_arrays(traj, yaw)
            sec, nsec = _split_ns(_rounded_ns(a["t"] - float(a["t"][0])))
            w.records(_TRAJ_POINT_FIELDS, n, dict(
                n_transforms=1, tx=a["x"], ty=a["y"], qz=a["sz"], qw=a["cz"],
                n_velocities=1, vx=a["vx"], vy=a["vy"], wz=a["omega"],
                n_accelerations=1, ax=a["ax"], ay=a["ay"], sec=sec, nanosec=nsec))
        return w.getvalue()
    except Unserializable:
        return serialize_message(make_trajectory_msg(traj, frame_id, stamp, joint_name, yaw))


def _self_check() -> bool:
    """Whether this RMW reads :func:`serialize_path` / :func:`serialize_trajectory` bytes
    back as the messages :func:`make_path` / :func:`make_trajectory_msg` build (frame and
    joint names of every length mod 8, so every record alignment occurs)."""
    from types import SimpleNamespace

    pts = np.array([[0.5, -1.25, 0.3], [1.0, 2.0, -2.9], [1e-3, 7.0, 1.0]])
    t = np.array([0.0, 0.7, 1.3000000001])
    traj = SimpleNamespace(t=t + 5.0, x=pts[:, 0], y=pts[:, 1], vx=pts[:, 1], vy=pts[:, 0],
                           ax=pts[:, 2], ay=-pts[:, 2], heading=pts[:, 2])
    stamp = Time(sec=1_700_000_000, nanosec=999_999_999)
    for k in range(1, 10):
        name = "f" * k
        for times in (None, t):
            if deserialize_message(serialize_path(pts, name, stamp, times_s=times), Path) \
                    != make_path(pts, name, stamp, times_s=times):
                return False
        if deserialize_message(serialize_trajectory(traj, name, stamp, "j" * (k + 2)),
                               MultiDOFJointTrajectory) \
                != make_trajectory_msg(traj, name, stamp, "j" * (k + 2)):
            return False
    return True


_FAST_OK: bool | None = None


def fast_serialization_available() -> bool:
    """Whether the node may publish :func:`serialize_path` / :func:`serialize_trajectory`
    bytes: checked once per process against this RMW's own deserializer (False, and the
    node publishes message objects, on any mismatch or error)."""
    global _FAST_OK
    if _FAST_OK is None:
        try:
            _FAST_OK = _self_check()
        except Exception:  # an RMW that cannot deserialize such bytes at all
            _FAST_OK = False
    return _FAST_OK


def as_message(msg_or_bytes, msg_type):
    """``msg_or_bytes`` as a ``msg_type`` message (bytes from :func:`serialize_path` and
    the like are deserialized; a message is returned as it is)."""
    if isinstance(msg_or_bytes, bytes):
        return deserialize_message(msg_or_bytes, msg_type)
    return msg_or_bytes


__all__ = ["CdrWriter", "Unserializable", "as_message", "fast_serialization_available",
           "serialize_path", "serialize_trajectory", "write_path"]
