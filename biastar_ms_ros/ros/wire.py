"""Action results whose path goes to rclpy as CDR bytes, not as ~1000 Python messages.

rclpy sends an action result by converting the Python response into its C struct: the
``_CONVERT_FROM_PY`` function of the response's class (rosidl_generator_py's generated C,
e.g. ``nav_msgs/msg/_path_s.c``), which for every pose of a ``nav_msgs/Path`` reads about
fifteen Python properties and formats six class names, after the node has built six
Python objects per pose (:mod:`.path_objects`). Here the node writes the response's CDR
bytes with numpy (:func:`~.cdr.write_path`, the writer ``plan/smoothed`` is published
with) and the C struct is filled from them by the RMW's own deserializer
(``rmw_deserialize``, the call rclpy's ``deserialize_message`` makes, into the struct
rclpy created): :func:`wire_response` gives an instance of a subclass of the response
class whose ``_CONVERT_FROM_PY`` is a ctypes function doing that. rclpy looks that
function up on the message's class, so nothing of rclpy is patched; the RMW then
serializes the struct as it would the converted one. The same result, ~15x less CPU for
1000 poses (docs/performance.md, Nav2 section).

:func:`available` checks once per action type, against rclpy's own conversion of the same
result built from Python objects (:func:`~.messages.make_path`), that the struct filled
from the bytes serializes to that message (frame ids of every length mod 8, so every
alignment occurs; compared as messages: the RMW leaves padding bytes unset); where it
does not, or ``rmw_deserialize`` is not found, the node sends Python objects as before.
"""
from __future__ import annotations

import ctypes
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration, Time
from rclpy.serialization import deserialize_message, serialize_message

from biastar_ms_ros.ros import cdr
from biastar_ms_ros.ros.messages import make_path
from biastar_ms_ros.ros.path_objects import path_message


@dataclass(frozen=True)
class PathArgs:
    """A ``nav_msgs/Path`` as :func:`~.messages.make_path` arguments: ``points`` (N x 2 or
    N x 3: x, y (m) and yaw (rad), ``frame_id``), ``stamp`` and ``times_s`` (each pose's
    stamp is ``stamp + times_s[i]``; None: ``stamp``)."""

    points: np.ndarray
    frame_id: str
    stamp: Time
    times_s: np.ndarray | None = None

    def message(self) -> Any:
        """The ``nav_msgs/Path`` object (:func:`~.path_objects.path_message`)."""
        return path_message(self.points, self.frame_id, self.stamp, times_s=self.times_s)


class _SerializedMessage(ctypes.Structure):
    """``rmw_serialized_message_t`` (``rcutils_uint8_array_t``): buffer, length, capacity,
    allocator (five pointers; not used by a deserialization)."""

    _fields_ = [("buffer", ctypes.c_void_p), ("buffer_length", ctypes.c_size_t),
                ("buffer_capacity", ctypes.c_size_t), ("allocator", ctypes.c_void_p * 5)]


_CONVERT = ctypes.CFUNCTYPE(ctypes.c_bool, ctypes.py_object, ctypes.c_void_p)


def _loaded_rcl() -> str | None:
    """The path of the ``librcl.so`` rclpy loaded (its dependencies hold the RMW's
    ``rmw_deserialize``: ``librmw_implementation`` on the apt route, the RMW itself on the
    pip route)."""
    try:
        with open("/proc/self/maps") as f:
            for line in f:
                path = line.rsplit(None, 1)[-1]
                if path.endswith("/librcl.so"):
                    return path
    except OSError:
        pass
    return None


class _Rmw:
    """``rmw_deserialize`` and ``PyCapsule_GetPointer`` / ``PyCapsule_New``, loaded once."""

    def __init__(self) -> None:
        import rclpy.impl.implementation_singleton  # noqa: F401 - loads librcl
        path = _loaded_rcl()
        lib = ctypes.CDLL(path if path is not None else "librcl.so")
        self.deserialize = lib.rmw_deserialize
        self.deserialize.restype = ctypes.c_int
        self.deserialize.argtypes = [ctypes.POINTER(_SerializedMessage), ctypes.c_void_p,
                                     ctypes.c_void_p]
        self.capsule_pointer = ctypes.pythonapi.PyCapsule_GetPointer
        self.capsule_pointer.restype = ctypes.c_void_p
        self.capsule_pointer.argtypes = [ctypes.py_object, ctypes.c_char_p]
        new = ctypes.pythonapi.PyCapsule_New
        new.restype = ctypes.py_object
        new.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_void_p]
        self.convert = _CONVERT(_convert_from_wire)  # kept alive as long as the module
        self.convert_capsule = new(ctypes.cast(self.convert, ctypes.c_void_p), None, None)


_RMW: _Rmw | None = None
_LOCK = threading.Lock()
_TYPES: dict[type, type] = {}  # response class -> its wire subclass
_RESULT_TYPES: dict[type, type] = {}  # result class -> its subclass carrying PathArgs
_AVAILABLE: dict[Any, bool] = {}  # action type -> self-check passed


def _convert_from_wire(message: Any, ros_message: int) -> bool:
    """The wire classes' ``_CONVERT_FROM_PY``: fill the C struct at ``ros_message`` from
    ``message._wire`` (CDR bytes); False on any failure (rclpy then raises and
    :func:`send` sends the Python objects)."""
    try:
        data = message._wire
        buf = _SerializedMessage(ctypes.cast(ctypes.c_char_p(data), ctypes.c_void_p),
                                 len(data), len(data))
        return _RMW.deserialize(ctypes.byref(buf), type(message)._WIRE_TYPE_SUPPORT,
                                ros_message) == 0
    except BaseException:  # noqa: BLE001 - never out of a C callback
        return False


def _rmw() -> _Rmw:
    global _RMW
    with _LOCK:
        if _RMW is None:
            _RMW = _Rmw()
        return _RMW


def _wire_type(response_type: type) -> type:
    """The subclass of ``response_type`` whose instances rclpy converts from ``_wire``."""
    with _LOCK:
        cls = _TYPES.get(response_type)
        if cls is None:
            rmw = _RMW
            meta = type(response_type)
            if meta._TYPE_SUPPORT is None:  # imported on first use (rclpy does the same)
                meta.__import_type_support__()
            support = rmw.capsule_pointer(meta._TYPE_SUPPORT, None)
            cls = type(response_type)(f"{response_type.__name__}Wire", (response_type,), {
                "__slots__": ("_wire",), "_CONVERT_FROM_PY": rmw.convert_capsule,
                "_WIRE_TYPE_SUPPORT": support, "__module__": response_type.__module__})
            _TYPES[response_type] = cls
        return cls


def path_result_type(result_type: type) -> type:
    """The subclass of an action's ``Result`` class whose instances carry their path as
    :class:`PathArgs` (slot ``wire_path``) instead of in ``path`` (left empty), and the
    response bytes once written (``wire_cache``: ``(status, bytes)``)."""
    with _LOCK:
        cls = _RESULT_TYPES.get(result_type)
        if cls is None:
            # Named after its class, as a prefix: where the path goes as objects after all
            # (:func:`with_path_objects`), the generated C compares that prefix (an assert).
            cls = type(result_type)(f"{result_type.__name__}WithPath", (result_type,), {
                "__slots__": ("wire_path", "wire_cache"), "__module__": result_type.__module__})
            _RESULT_TYPES[result_type] = cls
        return cls


def path_result(result_type: type, path: PathArgs) -> Any:
    """A ``result_type`` (an action's Result) whose path is ``path``, sent as CDR bytes by
    :func:`wire_response` (check :func:`available` first)."""
    out = path_result_type(result_type)()
    out.wire_path, out.wire_cache = path, None
    return out


def response_bytes(response: Any, path: PathArgs) -> bytes:
    """The CDR of a ``GetResult`` response (``int8 status``, then the Result: ``path``,
    ``planning_time``, ``error_code``, ``error_msg``) with ``path`` as its path.

    Raises:
        cdr.Unserializable: a path value the writer does not encode.
    """
    result = response.result
    w = cdr.CdrWriter()
    w.i8(response.status)
    cdr.write_path(w, path.points, path.frame_id, path.stamp, times_s=path.times_s)
    w.i32(result.planning_time.sec)
    w.u32(result.planning_time.nanosec)
    w.u16(result.error_code)
    w.string(result.error_msg)
    return w.getvalue()


def wire_response(response: Any) -> Any | None:
    """``response`` (rclpy's ``GetResult`` response) as an instance of its wire subclass,
    when its result carries :class:`PathArgs` (:func:`path_result`); else None."""
    result = response.result
    path = getattr(result, "wire_path", None)
    if path is None:
        return None
    cached = result.wire_cache  # the bytes of the first send, for a late get_result
    if cached is not None and cached[0] == response.status:
        data = cached[1]
    else:
        try:
            data = response_bytes(response, path)
        except cdr.Unserializable:
            return None
        result.wire_cache = (response.status, data)
    out = _wire_type(type(response))()
    out._wire = data
    return out


def with_path_objects(response: Any) -> Any:
    """``response`` with its result's path as Python objects (the fallback of
    :func:`wire_response`): its ``path`` filled from ``wire_path``."""
    path = getattr(response.result, "wire_path", None)
    if path is not None:
        response.result.path = path.message()
    return response


def _self_check(action_type: Any) -> bool:
    response_type = action_type.Impl.GetResultService.Response
    pts = np.array([[0.5, -1.25, 0.3], [1.0, 2.0, -2.9], [1e-3, 7.0, 1.0]])
    t = np.array([0.0, 0.7, 1.3000000001])
    stamp = Time(sec=1_700_000_000, nanosec=999_999_999)
    for k in range(0, 9):
        for times in (None, t):
            frame, text = "f" * (k + 1), "e" * k
            ref = response_type(status=4 + k % 3, result=action_type.Result(
                path=make_path(pts[:k % 4], frame, stamp, times_s=None if times is None
                               else times[:k % 4]),
                planning_time=Duration(sec=k, nanosec=123_456_789), error_code=k,
                error_msg=text))
            got = response_type(status=ref.status, result=path_result(
                action_type.Result, PathArgs(pts[:k % 4], frame, stamp,
                                             None if times is None else times[:k % 4])))
            got.result.planning_time, got.result.error_code = ref.result.planning_time, k
            got.result.error_msg = text
            wire = wire_response(got)
            if wire is None or deserialize_message(serialize_message(wire),
                                                   response_type) != ref:
                return False
    return True


def available(action_type: Any) -> bool:
    """Whether results of ``action_type`` (a Nav2 action whose Result is ``path``,
    ``planning_time``, ``error_code``, ``error_msg``) may go out through
    :func:`wire_response`: checked once per process and type (see the module docstring)."""
    ok = _AVAILABLE.get(action_type)
    if ok is None:
        try:
            _rmw()
            ok = _self_check(action_type)
        except Exception:  # no librcl / rmw_deserialize, another message layout, ...
            ok = False
        _AVAILABLE[action_type] = ok
    return ok


__all__ = ["PathArgs", "available", "path_result", "path_result_type", "response_bytes",
           "wire_response", "with_path_objects"]
