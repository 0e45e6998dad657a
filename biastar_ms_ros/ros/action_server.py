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
that completes the Future. The executor still drives every task as rclpy's does, and an
rclpy Task never runs in two threads at once (a call on a task that runs elsewhere, or is
done, does nothing), so no goal depends on a shortcut being taken.
"""
from __future__ import annotations

from typing import Any, Callable

from rclpy.action import ActionServer
from rclpy.exceptions import InvalidHandle
from rclpy.task import Future, Task


def resume(task: Task | None, executor: Any) -> bool:
    """Run (resume) ``task`` in this thread, now; whether it is done after that.

    For a task waiting on a Future this thread just completed. When the task runs in
    another thread at this moment (or is None), ``executor`` (if any) is woken, so that it
    resumes the task itself, as it would have without this call.
    """
    if task is not None:
        task()
        if task.done():
            return True
    if executor is not None:
        executor.wake()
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

    #: ``on_execute_task(goal_uuid, task)``: called with each goal's execute task (the
    #: rclpy Task running ``execute_callback``) before it first runs.
    on_execute_task: Callable[[bytes, Task], None] | None = None
    #: ``on_result_sent(result)``: called with each goal's result once it is sent.
    on_result_sent: Callable[[Any], None] | None = None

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
                return super().is_ready(wait_set)
        except InvalidHandle:
            self._is_goal_request_ready = self._is_cancel_request_ready = False
            self._is_result_request_ready = self._is_goal_expired = False
            return False

    def take_data(self) -> dict:
        """As rclpy's; nothing from a server destroyed since it was found ready."""
        try:
            with self._handle:
                return super().take_data()
        except InvalidHandle:
            return {}

    def notify_execute(self, goal_handle: Any, execute_callback: Any) -> None:
        """As rclpy's (the goal's execute task is created on the executor), and the task
        also runs at once, in this thread, to its first ``await``: the goal's work starts
        without waiting for the executor to wake up and hand the task to another thread.
        The executor resumes it afterwards as any task."""
        if execute_callback is None:
            execute_callback = self._execute_callback
        if execute_callback is None:
            return
        task = self._node.executor.create_task(self._execute_goal, execute_callback,
                                               goal_handle)
        if self.on_execute_task is not None:
            self.on_execute_task(bytes(goal_handle.goal_id.uuid), task)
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
        super()._send_result_response(request_header, future)
        if self.on_result_sent is not None:
            self.on_result_sent(future.result().result)


__all__ = ["PromptActionServer", "resume"]
