"""Unit tests of biastar_ms_ros.ros.action_server.resume (no nav2_msgs needed): a task
waiting on a Future is resumed in the thread that completes it, or the executor is woken
to resume it (rclpy Tasks, no DDS)."""
from __future__ import annotations

import threading

from rclpy.task import Future, Task

from biastar_ms_ros.ros.action_server import resume


class _Executor:
    """Counts wake-ups (rclpy's Executor.wake)."""

    def __init__(self) -> None:
        self.wakes = 0

    def wake(self) -> None:
        self.wakes += 1


def _waiting_task(future: Future, log: list) -> Task:
    async def body():
        log.append(("waiting", threading.current_thread().name))
        value = await future
        log.append(("resumed", threading.current_thread().name, value))
        return value
    return Task(body)


def test_resume_runs_the_waiting_task_in_the_calling_thread():
    future, log, ex = Future(), [], _Executor()
    task = _waiting_task(future, log)
    task()  # runs to its await
    assert not task.done() and log == [("waiting", threading.current_thread().name)]
    assert not resume(task, ex) and ex.wakes == 1  # still waiting: the executor is woken

    def complete():
        future.set_result(42)
        assert resume(task, ex)

    worker = threading.Thread(target=complete, name="completer")
    worker.start()
    worker.join(5.0)
    assert task.done() and task.result() == 42
    assert log[-1] == ("resumed", "completer", 42)  # resumed there, not by the executor
    assert ex.wakes == 1


def test_resume_of_a_task_running_elsewhere_wakes_the_executor():
    """A task that completes its own future (a goal refused in its execute callback), or
    one another thread runs at the moment, is not run twice: the executor is woken and
    resumes it later; without an executor or a task, nothing fails."""
    future, ex = Future(), _Executor()
    outcome = {}

    async def body():
        future.set_result("refused")
        outcome["inline"] = resume(task, ex)  # this task runs: the call does nothing
        return await future

    task = Task(body)
    task()
    assert task.done() and task.result() == "refused"
    assert outcome["inline"] is False and ex.wakes == 1
    assert resume(task, ex) and ex.wakes == 1  # done: nothing to do
    assert not resume(None, ex) and ex.wakes == 2
    assert not resume(None, None)

    held, release = threading.Event(), threading.Event()
    other = Future()

    async def slow():
        held.set()
        release.wait(5.0)  # another thread holds the task here
        return await other

    t2 = Task(slow)
    runner = threading.Thread(target=t2)
    runner.start()
    assert held.wait(5.0)
    other.set_result(1)
    assert not resume(t2, ex) and ex.wakes == 3  # running elsewhere: woken, not run twice
    release.set()
    runner.join(5.0)
    assert t2.done() and t2.result() == 1
