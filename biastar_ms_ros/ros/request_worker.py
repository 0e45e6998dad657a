"""The planning request queue: one worker thread, the newest request wins.

A node hands every checked request (a goal message or a ``plan_path`` call) to
:meth:`RequestWorker.submit`. The worker thread runs one request at a time through
the ``execute`` callable it was given. A new request

* cancels the running one (its ``cancel`` event is set; the planner polls it and
  ends ``cancelled``; ``superseded_by`` names the new request), and
* replaces the one still waiting, which is reported at once through ``drop``
  (status ``cancelled``, "superseded by request N before it started").

Every request is reported exactly once (:meth:`PlanRequest.claim_report`): by the worker,
through ``drop``, or, when the worker stops (:meth:`RequestWorker.stop`), the waiting one
through ``stopped``; so a caller waiting on ``done`` (a ``plan_path`` call, a Nav2 goal)
always gets an answer, within about one cancellation latency of a shutdown.

So at most one request runs and at most one waits. :meth:`is_latest` tells
``execute`` whether its request is still the newest, under the same lock the
node holds while it publishes, so a superseded result is never published.
No ROS imports: the node supplies ``execute`` and ``drop``.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

from biastar_ms_ros.planning.planner import PlanResult


def thread_cpu() -> tuple[int, float]:
    """``(this thread's id, its CPU time in seconds)``: one end of a segment's CPU time."""
    return threading.get_ident(), time.thread_time()


@dataclass
class PlanRequest:
    """One planning request (a goal message or a service call).

    ``start`` / ``goal`` are ``(x, y, yaw)`` in metres and radians, map frame;
    ``received`` is ``time.perf_counter()`` when the request arrived (seconds).
    ``done`` is set once the request has its ``result`` (published or not).
    ``stamps``: ``time.perf_counter()`` (s) where it passed the hand-off points
    (:meth:`stamp`: ``queued``, ``started`` on the worker, ``planned``, ``published``
    (``plan/smoothed``), ``reported``, ``companions`` (published after the report)), for
    the latency breakdown (docs/performance.md); ``cpu``: at the same points, the stamping
    thread's id and its CPU time (``time.thread_time()``, s), so a segment whose two ends
    ran in one thread has a CPU time too (a loaded machine stretches the wall times).
    """

    id: int
    source: str
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    tolerance_m: float
    received: float = field(default_factory=time.perf_counter)
    cancel: threading.Event = field(default_factory=threading.Event)
    done: threading.Event = field(default_factory=threading.Event)
    superseded_by: int | None = None
    result: PlanResult | None = None
    smoothed_path: Any = None  # the published nav_msgs/Path (or its serialized bytes), if any
    smoothed_header: tuple[str, Any] | None = None  # its (frame_id, stamp)
    plan_stamp: str = ""
    replans: int = 0
    stamps: dict[str, float] = field(default_factory=dict, repr=False, compare=False)
    cpu: dict[str, tuple[int, float]] = field(default_factory=dict, repr=False, compare=False)
    _claim: threading.Lock = field(default_factory=threading.Lock, repr=False, compare=False)

    def stamp(self, point: str, at: float | None = None,
              cpu: tuple[int, float] | None = None) -> None:
        """Record ``time.perf_counter()`` (or ``at``) and :func:`thread_cpu` (or ``cpu``)
        at ``point``, the first time only."""
        if point not in self.stamps:
            self.cpu[point] = thread_cpu() if cpu is None else cpu
            self.stamps[point] = time.perf_counter() if at is None else at

    def claim_report(self) -> bool:
        """True exactly once: the caller reports this request (so no request is reported
        twice, whichever of the worker, a cancellation or a shutdown gets there first)."""
        return self._claim.acquire(blocking=False)


class RequestWorker:
    """One thread that plans the newest request; see the module docstring.

    ``lock`` is shared with the node: the node holds it while it swaps its map or
    configuration and while it publishes, so those are atomic with respect to
    :meth:`submit`. ``execute(req)`` must set ``req.done`` (through its report);
    an exception out of it is reported by ``fail(req, exc)``.
    """

    def __init__(self, execute: Callable[[PlanRequest], None],
                 drop: Callable[[PlanRequest, int], None],
                 fail: Callable[[PlanRequest, BaseException], None],
                 lock: threading.Condition | None = None,
                 name: str = "biastar_planner",
                 stopped: Callable[[PlanRequest], None] | None = None) -> None:
        self.lock = lock if lock is not None else threading.Condition()
        self._execute, self._drop, self._fail = execute, drop, fail
        self._stopped = stopped
        self._next_id = 0
        self._latest_id = 0
        self._pending: PlanRequest | None = None
        self._active: PlanRequest | None = None
        self._stopping = False
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ state
    def new_id(self) -> int:
        """A fresh request id (1, 2, ...)."""
        with self.lock:
            self._next_id += 1
            return self._next_id

    def is_latest(self, req: PlanRequest) -> bool:
        """Whether ``req`` is the newest request and not cancelled (call under ``lock``
        to make the answer hold while publishing)."""
        return req.id == self._latest_id and not req.cancel.is_set()

    def is_alive(self) -> bool:
        """Whether the worker thread runs."""
        return self._thread.is_alive()

    # ------------------------------------------------------------------ queue
    def submit(self, req: PlanRequest) -> None:
        """Queue ``req`` as the newest request; cancel the running and the waiting one."""
        with self.lock:
            if self._stopping:
                dropped, req = req, None
            else:
                self._latest_id = req.id
                req.stamp("queued")
                dropped = self._pending
                if self._active is not None:
                    self._active.superseded_by = req.id
                    self._active.cancel.set()
                self._pending = req
                self.lock.notify_all()
        if dropped is not None and req is not None:
            dropped.superseded_by = req.id
            dropped.cancel.set()
            self._drop(dropped, req.id)
        elif dropped is not None:  # submitted during shutdown
            self._abandon(dropped)

    def _abandon(self, req: PlanRequest) -> None:
        """Report a request the worker will never run (stopped): ``stopped(req)``, which
        must set ``req.done``; without one, or if it fails, ``done`` is set here."""
        req.cancel.set()
        try:
            if self._stopped is not None:
                self._stopped(req)
        except Exception:  # noqa: BLE001 - never out of a shutdown
            pass
        req.done.set()

    def cancel_all(self) -> None:
        """Cancel the running and the waiting request (e.g. on deactivation); the worker
        still reports both (``cancelled``): see :meth:`wait_idle`."""
        with self.lock:
            for r in (self._active, self._pending):
                if r is not None:
                    r.cancel.set()

    def wait_idle(self, timeout_s: float = 5.0) -> bool:
        """Wait until no request runs or waits (each one reported), at most ``timeout_s``
        seconds (a cancelled plan stops within its cancellation latency); whether it is."""
        deadline = time.perf_counter() + timeout_s
        with self.lock:
            while self._active is not None or self._pending is not None:
                if not self._thread.is_alive():
                    return False
                left = deadline - time.perf_counter()
                if left <= 0 or self._thread is threading.current_thread():
                    return False
                self.lock.wait(min(left, 0.05))
            return True

    def stop(self, timeout_s: float = 5.0) -> None:
        """Cancel everything and end the thread (waits up to ``timeout_s`` seconds; a
        cancelled plan stops within its cancellation latency, whatever its time limit).
        The waiting request is reported at once through ``stopped`` (never left without a
        result); the running one is reported by the worker when its plan stops."""
        with self.lock:
            self._stopping = True
            pending, self._pending = self._pending, None
            for r in (self._active, pending):
                if r is not None:
                    r.cancel.set()
            self.lock.notify_all()
        if pending is not None:
            self._abandon(pending)
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=timeout_s)

    def _loop(self) -> None:
        while True:
            with self.lock:
                while self._pending is None and not self._stopping:
                    self.lock.wait()
                if self._stopping:
                    return
                req, self._pending = self._pending, None
                self._active = req
            req.stamp("started")
            try:
                self._execute(req)
            except Exception as exc:  # the worker must survive anything
                try:
                    self._fail(req, exc)
                except Exception:
                    pass
                req.done.set()
            finally:
                with self.lock:
                    self._active = None
                    self.lock.notify_all()  # wait_idle


__all__ = ["PlanRequest", "RequestWorker", "thread_cpu"]
