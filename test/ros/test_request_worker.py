"""The request worker answers every request exactly once (issue 25 item 1): ``stop()`` left a
waiting request without a result (``done`` never set, no report), so a ``plan_path`` call
waiting behind it blocked for ``max_planning_time + 30`` s and shutdown took that long."""
from __future__ import annotations

import threading
import time

from biastar_ms_ros.planning.planner import PlanResult
from biastar_ms_ros.ros.request_worker import PlanRequest, RequestWorker


class Recorder:
    """execute: a 'plan' that polls its cancel flag (the planner's cancellation latency)."""

    def __init__(self) -> None:
        self.reports: list[tuple[int, str]] = []
        self.running = threading.Event()
        self.lock = threading.Lock()

    def report(self, req: PlanRequest, status: str) -> None:
        if not req.claim_report():
            return
        with self.lock:
            self.reports.append((req.id, status))
        req.done.set()

    def execute(self, req: PlanRequest) -> None:
        self.running.set()
        while not req.cancel.wait(0.005):  # a plan with an hour's limit, cancellable
            pass
        self.report(req, "cancelled")

    def worker(self) -> RequestWorker:
        return RequestWorker(self.execute, lambda r, by: self.report(r, f"dropped by {by}"),
                             lambda r, exc: self.report(r, "failed"),
                             stopped=lambda r: self.report(r, "stopped"))


def _req(worker: RequestWorker) -> PlanRequest:
    return PlanRequest(id=worker.new_id(), source="plan_path", start=(0.0, 0.0, 0.0),
                       goal=(1.0, 0.0, 0.0), tolerance_m=0.0)


def test_stop_reports_the_waiting_request_and_the_running_one_exactly_once():
    rec = Recorder()
    worker = rec.worker()
    running = _req(worker)
    worker.submit(running)
    assert rec.running.wait(5.0)
    waiting = _req(worker)
    with worker.lock:  # queue it without preempting (as if it arrived during the stop)
        worker._pending = waiting
        worker._latest_id = waiting.id
    t0 = time.perf_counter()
    worker.stop(timeout_s=30.0)
    assert time.perf_counter() - t0 < 10.0  # one cancellation latency, not the plan's limit
    assert not worker.is_alive()
    assert waiting.done.is_set() and running.done.is_set()
    assert sorted(rec.reports) == [(running.id, "cancelled"), (waiting.id, "stopped")]
    late = _req(worker)
    worker.submit(late)  # after the stop: answered at once, never left waiting
    assert late.done.is_set() and (late.id, "stopped") in rec.reports
    assert len(rec.reports) == 3


def test_a_caller_waiting_on_a_queued_request_is_answered_when_the_worker_stops():
    rec = Recorder()
    worker = rec.worker()
    first = _req(worker)
    worker.submit(first)
    assert rec.running.wait(5.0)
    second = _req(worker)
    with worker.lock:
        worker._pending = second
    answered = threading.Event()
    threading.Thread(target=lambda: second.done.wait(60.0) and answered.set(),
                     daemon=True).start()
    worker.stop()
    assert answered.wait(5.0), "the waiting caller got no answer"


def test_wait_idle_returns_once_cancelled_requests_are_reported():
    rec = Recorder()
    worker = rec.worker()
    req = _req(worker)
    worker.submit(req)
    assert rec.running.wait(5.0)
    assert not worker.wait_idle(0.05)  # still running
    worker.cancel_all()
    assert worker.wait_idle(10.0)
    assert req.done.is_set() and rec.reports == [(req.id, "cancelled")]
    worker.stop()


def test_a_request_is_reported_once_whoever_reports_it():
    req = PlanRequest(id=1, source="goal_pose", start=(0, 0, 0), goal=(1, 0, 0),
                      tolerance_m=0.0)
    assert req.claim_report() and not req.claim_report()
    assert isinstance(PlanResult(status="ok"), PlanResult)


def test_a_cancelled_request_is_no_longer_the_latest_though_no_newer_one_came():
    """``is_latest`` (what the node checks under the lock before it publishes) is False once
    the request's cancel flag is set by ``cancel_all`` (a deactivation), although it is
    still the newest request: a plan that finished just then is not published."""
    rec = Recorder()
    worker = rec.worker()
    req = _req(worker)
    worker.submit(req)
    assert rec.running.wait(5.0)
    with worker.lock:
        assert worker.is_latest(req)
    worker.cancel_all()
    with worker.lock:
        assert not worker.is_latest(req) and worker._latest_id == req.id
    assert req.done.wait(5.0) and rec.reports == [(req.id, "cancelled")]
    worker.stop()
