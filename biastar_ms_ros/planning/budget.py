"""The one way a plan stops: a :class:`Budget` (deadline and cancel flag) and
:class:`PlanInterrupted`.

Every stage that may run long (map preparation, landmark set-up, search, critical node
retention, smoothing and its QP solves, metrics) takes the plan's ``Budget``, polls
:meth:`Budget.check` between bounded units of work and asks :meth:`Budget.time_left` for the
limit of a solver call it cannot poll itself. A spent budget raises :class:`PlanInterrupted`
with the status (``timeout`` or ``cancelled``) and the stage that stopped; the planner turns
that into the plan's status and message in one place. No ROS imports; times are seconds of
:data:`clock` (``time.perf_counter``).
"""
from __future__ import annotations

import math
import threading
import time
from typing import Callable

__all__ = ["Budget", "PlanInterrupted", "CancelFlag", "UNLIMITED", "clock", "now"]

#: The clock every deadline is on (seconds; ``time.perf_counter``). Tests substitute a fake
#: one (``monkeypatch.setattr(budget, "clock", fake)``) to move a plan's time by events
#: instead of sleeping; nothing else changes it.
clock: Callable[[], float] = time.perf_counter


def now() -> float:
    """Seconds on :data:`clock`: a plan's start, its deadline and its time left use it."""
    return clock()

#: A cancel flag: None (never), a ``threading.Event`` or a callable returning True to stop.
CancelFlag = Callable[[], bool] | threading.Event | None

#: The statuses a spent budget ends a plan with.
STATUSES = ("timeout", "cancelled")


class PlanInterrupted(Exception):
    """The plan's budget is spent: ``status`` is ``timeout`` or ``cancelled``, ``stage`` names
    what was running (e.g. ``search``, ``critical node retention``, ``smoothing``), ``detail``
    says more (may be empty). ``str()`` is the plan's message."""

    def __init__(self, status: str, stage: str, detail: str = "") -> None:
        if status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {status!r}")
        self.status = status
        self.stage = stage
        self.detail = detail
        what = "time limit reached" if status == "timeout" else "cancelled"
        super().__init__(f"{what} during {stage}" + (f" ({detail})" if detail else ""))


def _poll_fn(cancel: CancelFlag) -> Callable[[], bool] | None:
    """The poll function of a cancel flag; TypeError for anything but None, an Event-like
    object (``is_set``) or a callable."""
    if cancel is None:
        return None
    if hasattr(cancel, "is_set"):
        return cancel.is_set  # threading.Event
    if callable(cancel):
        return cancel  # type: ignore[return-value]
    raise TypeError("cancel must be a callable returning bool or a threading.Event")


class Budget:
    """A plan's deadline (seconds of :data:`clock`, None: none) and cancel flag.

    Cheap to poll (one clock read and one flag read). Cancellation wins over the deadline
    when both hold, so a cancelled plan says ``cancelled``.
    """

    __slots__ = ("deadline", "_cancel", "_poll")

    def __init__(self, deadline: float | None = None, cancel: CancelFlag = None) -> None:
        if deadline is not None and not isinstance(deadline, (int, float)):
            raise TypeError("deadline must be a number (seconds of budget.clock) or None")
        self.deadline = None if deadline is None or math.isinf(deadline) else float(deadline)
        self._cancel = cancel
        self._poll = _poll_fn(cancel)

    @classmethod
    def within(cls, seconds: float | None, cancel: CancelFlag = None) -> "Budget":
        """A budget of ``seconds`` from now (None: no time limit)."""
        if seconds is None:
            return cls(None, cancel)
        return cls(clock() + float(seconds), cancel)

    @property
    def cancel(self) -> CancelFlag:
        """The cancel flag this budget polls."""
        return self._cancel

    def cancelled(self) -> bool:
        """True once the cancel flag is set."""
        return self._poll is not None and bool(self._poll())

    def expired(self) -> bool:
        """True once the deadline has passed."""
        return self.deadline is not None and clock() >= self.deadline

    def stop_status(self) -> str | None:
        """``cancelled``, ``timeout`` or None (go on)."""
        if self.cancelled():
            return "cancelled"
        if self.expired():
            return "timeout"
        return None

    def should_stop(self) -> bool:
        """True when the budget is spent (a poll for code that cannot raise)."""
        return self.stop_status() is not None

    def check(self, stage: str, detail: str = "") -> None:
        """Raise :class:`PlanInterrupted` naming ``stage`` when the budget is spent."""
        status = self.stop_status()
        if status is not None:
            raise PlanInterrupted(status, stage, detail)

    def time_left(self) -> float:
        """Seconds until the deadline (``inf`` without one; <= 0 once passed)."""
        if self.deadline is None:
            return math.inf
        return self.deadline - clock()

    def interrupted(self, stage: str, detail: str = "") -> PlanInterrupted:
        """The :class:`PlanInterrupted` a stop now would raise (``timeout`` when the budget is
        not spent: the caller's own time limit, e.g. a solver's, ran out)."""
        return PlanInterrupted(self.stop_status() or "timeout", stage, detail)


#: A budget that never stops (tests, benchmarks, warm-up).
UNLIMITED = Budget(None, None)
