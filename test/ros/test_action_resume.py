"""Unit tests of biastar_ms_ros.ros.action_server.resume (no nav2_msgs needed): a task
waiting on a Future is resumed in the thread that completes it, or, when it runs in
another thread at that moment, handed to the executor, which runs it at every cycle until
it is done (rclpy Tasks, no DDS)."""
from __future__ import annotations

import threading

from rclpy.task import Future, Task

from biastar_ms_ros.ros.action_server import resume


class _Executor:
    """rclpy's Executor.create_task (a task run at every :meth:`cycle` while pending)."""

    def __init__(self) -> None:
        self.tasks: list[Task] = []

    def create_task(self, callback, *args) -> Task:
        task = Task(callback, args)
        self.tasks.append(task)
        return task

    def cycle(self) -> None:
        for t in self.tasks:
            t()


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

    def complete():
        future.set_result(42)
        assert resume(task, ex)

    worker = threading.Thread(target=complete, name="completer")
    worker.start()
    worker.join(5.0)
    assert task.done() and task.result() == 42
    assert log[-1] == ("resumed", "completer", 42)  # resumed there, not by the executor
    assert ex.tasks == []  # the executor was not involved


def test_a_task_that_completes_its_own_future_ends_in_its_own_step():
    """A goal refused in its execute callback: the future is done before the await, which
    then does not wait; the inline resume does not run the task twice."""
    future, ex = Future(), _Executor()
    outcome = {}

    async def body():
        future.set_result("refused")
        outcome["inline"] = resume(task, ex)  # this task runs: the call does nothing here
        return await future

    task = Task(body)
    task()
    assert task.done() and task.result() == "refused" and outcome["inline"] is False
    ex.cycle()  # the executor's copy finds it done
    assert all(t.done() for t in ex.tasks)
    assert resume(task, ex)  # done: nothing to do
    assert not resume(None, ex) and not resume(None, None)


def test_a_task_running_elsewhere_is_driven_by_the_executor_until_done():
    """The lost race: the thread that completes the future finds the task still running
    in another thread (about to wait); the task is not run twice, and the executor runs it
    from then on, so it ends once its future is done (without the hand-over it would wait
    for ever: nothing else runs it)."""
    held, release, ex = threading.Event(), threading.Event(), _Executor()
    other = Future()

    async def slow():
        held.set()
        release.wait(5.0)  # another thread holds the task here
        return await other

    task = Task(slow)
    runner = threading.Thread(target=task)
    runner.start()
    assert held.wait(5.0)
    assert not resume(task, ex) and len(ex.tasks) == 1  # running elsewhere: handed over
    release.set()
    runner.join(5.0)
    assert not task.done()  # it waits on `other`, no one else will run it
    ex.cycle()
    assert not task.done()
    other.set_result(1)
    ex.cycle()
    assert task.done() and task.result() == 1
    assert ex.tasks[0].done()
