"""rclpy's ActionServer with a goal's hand-offs made prompt, and safe to destroy while an
executor thread builds its wait set.

rclpy (Jazzy, 7.1) moves a goal through the executor at three points; at each one the
next step waits for an executor wake-up (a rebuilt wait set) and a hand-off to another
executor thread, several milliseconds apiece on the loaded 2-core machine
(docs/performance.md, Nav2 section):

1. once the goal is accepted, its execute callback is scheduled as a new executor task;
2. a task awaiting a Future that another thread completes resumes only on the next wake-up;
3. the ``get_result`` response is a done callback of the goal's result future, which the
   executor turns into one more task.

:class:`PromptActionServer` takes step 1 at once in the accepting thread
(:meth:`~PromptActionServer.notify_execute`) and step 3 in the thread that completes the
goal (:meth:`~PromptActionServer.add_future`); :func:`resume` takes step 2 for the thread
that completes the Future. The execute task is not the executor's: rclpy's executor
polls each of its pending tasks at every wake-up (a pool thread steps it, to find it still
waiting), and creating one wakes it once more. An rclpy Task never runs in two threads at
once (a call on a task that runs elsewhere, or is done, does nothing); where the thread
that completes the Future finds the task still running elsewhere, the executor drives it
from then on (:func:`resume`), so no goal waits on a lost race.

The result of a goal that carries its path as CDR arguments (:mod:`.wire`) is sent from
its CDR bytes (:meth:`PromptActionServer._send_result_response`).
"""
from __future__ import annotations

import threading
import time
from typing import Any, Callable

from rclpy.action import ActionServer
from rclpy.exceptions import InvalidHandle
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.task import Future, Task

from biastar_ms_ros.ros import wire
from biastar_ms_ros.ros.request_worker import thread_cpu

RCLError = _rclpy.RCLError

#: Most goals whose arrival stamps are kept until their execute task starts.
_MAX_ARRIVALS = 64


class _OneCycle:
    """Awaited by :func:`_drive`: the task gives the executor back until its next cycle."""

    def __await__(self):
        yield


async def _drive(task: Task) -> None:
    """Run ``task`` at every executor cycle until it is done (:func:`resume`'s fallback)."""
    while True:
        task()
        if task.done():
            return
        await _OneCycle()


def resume(task: Task | None, executor: Any) -> bool:
    """Run (resume) ``task`` in this thread, now; whether it is done after that.

    For a goal's execute task (:meth:`PromptActionServer.notify_execute`, a task the
    executor does not poll) waiting on a Future this thread just completed. When the task
    is still running in another thread at this moment (it has just reached its ``await``
    there) and so does not finish here, ``executor`` (if any) runs it from now on, at
    every cycle until it is done, as rclpy's executor runs its own tasks.
    """
    if task is not None:
        task()
        if task.done():
            return True
        if executor is not None:
            executor.create_task(_drive, task)
    return False


def _keep_no_executor(_executor: Any) -> None:
    """A result future's ``_set_executor`` (:meth:`PromptActionServer.add_future`): ignored."""


class PromptActionServer(ActionServer):
    """rclpy's ActionServer; see the module docstring.

    Also safe to destroy while an executor thread builds its wait set: rclpy's executor
    skips a waitable whose handle it cannot enter (destroyed between its snapshot of the
    node's waitables and the wait set), but still calls its ``add_to_wait_set``, which then
    fails with "action server pointer is invalid" (seen when a lifecycle transition
    destroys the servers while a MultiThreadedExecutor spins). Here a destroyed server adds
    nothing, is never ready and gives no data; a live one is held while it is used.
    """

    #: ``on_execute_task(goal_uuid, task, arrival)``: called with each goal's execute task
    #: (the rclpy Task running ``execute_callback``) before it first runs, and the goal's
    #: arrival stamps: ``goal_ready`` (an executor's wait set found the goal request),
    #: ``goal_taken`` (taken and converted to Python, in the thread that handles it),
    #: ``accepted`` (goal callback, goal response and status sent), each
    #: ``(time.perf_counter(), thread_cpu())``.
    on_execute_task: Callable[[bytes, Task, dict[str, tuple[float, tuple[int, float]]]],
                              None] | None = None
    #: ``on_result_sent(result)``: called with each goal's result once it is sent.
    on_result_sent: Callable[[Any], None] | None = None

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._goal_ready_at: tuple[float, tuple[int, float]] | None = None
        self._arrivals: dict[bytes, dict[str, tuple[float, tuple[int, float]]]] = {}
        self._arrivals_lock = threading.Lock()

    def add_to_wait_set(self, wait_set: Any) -> None:
        try:
            with self._handle:  # InvalidHandle once destroyed
                super().add_to_wait_set(wait_set)
        except InvalidHandle:
            return

    def is_ready(self, wait_set: Any) -> bool:
        """As rclpy's; a destroyed server is never ready. (rclpy's executor asks every
        waitable still listed by the node, and ``destroy()`` invalidates the handle before
        it removes the server from the node: from another thread that gave "action server
        pointer is invalid" in the executor.)"""
        try:
            with self._handle:
                ready = super().is_ready(wait_set)
            if self._is_goal_request_ready and self._goal_ready_at is None:
                self._goal_ready_at = (time.perf_counter(), thread_cpu())
            return ready
        except InvalidHandle:
            self._is_goal_request_ready = self._is_cancel_request_ready = False
            self._is_result_request_ready = self._is_goal_expired = False
            return False

    def take_data(self) -> dict:
        """As rclpy's; nothing from a server destroyed since it was found ready."""
        try:
            with self._handle:
                data = super().take_data()
        except InvalidHandle:
            return {}
        if "goal" in data:
            ready, self._goal_ready_at = self._goal_ready_at, None
            taken = (time.perf_counter(), thread_cpu())
            arrival = {"goal_ready": ready or taken, "goal_taken": taken}
            with self._arrivals_lock:
                self._arrivals[bytes(data["goal"][1].goal_id.uuid)] = arrival
                while len(self._arrivals) > _MAX_ARRIVALS:  # goals never executed
                    self._arrivals.pop(next(iter(self._arrivals)))
        return data

    def notify_execute(self, goal_handle: Any, execute_callback: Any) -> None:
        """As rclpy's, but the goal's execute task runs at once, in this thread, to its
        first ``await``: the goal's work starts without waiting for the executor to wake up
        and hand the task to another thread. The task is not the executor's (rclpy's
        executor would wake up for it and then run it in a pool thread at every cycle
        while it waits): whoever completes what it awaits resumes it (:func:`resume`)."""
        if execute_callback is None:
            execute_callback = self._execute_callback
        if execute_callback is None:
            return
        task = Task(self._execute_goal, (execute_callback, goal_handle))
        key = bytes(goal_handle.goal_id.uuid)
        with self._arrivals_lock:
            arrival = self._arrivals.pop(key, {})
        arrival["accepted"] = (time.perf_counter(), thread_cpu())
        if self.on_execute_task is not None:
            self.on_execute_task(key, task, arrival)
        task()

    def add_future(self, future: Future) -> None:
        """rclpy registers each goal's result future here; its done callbacks send the
        ``get_result`` responses. rclpy's executor gives a waitable's futures itself
        (``_set_executor``) every time the waitable runs, which makes those callbacks
        executor tasks. This server's result futures keep no executor: the response is
        sent at once, in the thread that completes the goal (rclpy's executor threads send
        it from any thread as well)."""
        future._set_executor = _keep_no_executor  # type: ignore[method-assign]
        super().add_future(future)

    def _send_result_response(self, request_header: Any, future: Any) -> None:
        """As rclpy's; a result carrying its path as :class:`~.wire.PathArgs`
        (:func:`~.wire.path_result`) goes out as CDR bytes (:func:`~.wire.wire_response`),
        or, should that fail, with the path as Python objects."""
        response = future.result()
        sent = False
        try:
            wire_msg = wire.wire_response(response)
            if wire_msg is not None:
                self._handle.send_result_response(request_header, wire_msg)
                sent = True
        except RCLError:
            self._logger.warn("Failed to send result response (the client may have gone away)")
            sent = True
        except Exception as exc:  # the bytes route failed: send the objects
            self._logger.warn(f"result sent as Python objects: the CDR route failed "
                              f"({type(exc).__name__}: {exc})")
        if not sent:
            try:
                wire.with_path_objects(response)
            except Exception as exc:  # never out of the answer: send it without the path
                self._logger.error(f"result path not built: {type(exc).__name__}: {exc}")
            super()._send_result_response(request_header, future)
        if self.on_result_sent is not None:
            self.on_result_sent(response.result)


__all__ = ["PromptActionServer", "resume"]
