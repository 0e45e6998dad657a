"""Time budget and cancellation of the compiled search loops (seconds, wall clock).

A compiled loop runs in bounded chunks of expansions and returns to Python between them,
where :func:`run_chunked` polls the deadline and the cancel flag: before the first expansion,
after 1024 expansions, then after chunks that double up to ``MAX_CHUNK`` expansions (a few
milliseconds at the loops' speed), so ``cancel`` and ``time_limit_s`` stop a search within
about that.  The loop keeps its whole state in arrays, so a chunk resumes where the last
one stopped.
"""
from __future__ import annotations

import threading
import time
from typing import Callable

__all__ = ["FIRST_CHUNK", "MAX_CHUNK", "acquire_within", "cancel_fn", "interrupted", "run_chunked",
           "CONTINUE", "FOUND", "EXHAUSTED", "GROW"]

#: Expansions before the second poll.
FIRST_CHUNK = 1024
#: Largest chunk of expansions between two polls.
MAX_CHUNK = 1 << 15

# Return codes of the compiled loops.
CONTINUE = 0  # chunk done, poll and resume
FOUND = 1  # the search stopped with a result
EXHAUSTED = 2  # open list empty: no path
GROW = 3  # the heap or the closed list needs more room: grow, then resume


def cancel_fn(cancel: object) -> Callable[[], bool] | None:
    """The poll function of a ``cancel`` argument: None, a callable returning bool or a
    ``threading.Event``; anything else raises TypeError."""
    if cancel is None:
        return None
    if hasattr(cancel, "is_set"):
        return cancel.is_set  # threading.Event
    if callable(cancel):
        return cancel  # type: ignore[return-value]
    raise TypeError("cancel must be a callable returning bool or a threading.Event")


def interrupted(total: int, deadline: float | None,
                cancel: Callable[[], bool] | None) -> tuple[str, str] | None:
    """(status, message) if the time budget is spent or cancellation was requested."""
    if deadline is not None and time.perf_counter() >= deadline:
        return "timeout", f"time limit reached after {total} expansions"
    if cancel is not None and cancel():
        return "cancelled", f"cancelled after {total} expansions"
    return None


def run_chunked(chunk: Callable[[int], int], grow: Callable[[], None],
                expansions: Callable[[], int], deadline: float | None,
                cancel: Callable[[], bool] | None) -> tuple[int, str, str]:
    """Drive a compiled loop: ``chunk(stop_at)`` runs until ``expansions() == stop_at`` or it
    returns another code; ``grow()`` makes room after :data:`GROW`.

    Returns (code, status, message): (:data:`FOUND` | :data:`EXHAUSTED`, "", "") when the
    loop ended, (:data:`CONTINUE`, 'timeout' | 'cancelled', message) when interrupted.
    """
    size = FIRST_CHUNK
    while True:
        n = expansions()
        stop = interrupted(n, deadline, cancel)
        if stop:
            return CONTINUE, stop[0], stop[1]
        stop_at = n + size
        size = min(2 * size, MAX_CHUNK)
        code = chunk(stop_at)
        while code == GROW:
            grow()
            code = chunk(stop_at)
        if code != CONTINUE:
            return code, "", ""


#: Longest wait (seconds) between two polls of the cancel flag in :func:`acquire_within`.
LOCK_POLL_S = 0.05


def acquire_within(lock: threading.Lock, deadline: float | None,
                   cancel: Callable[[], bool] | None) -> tuple[str, str] | None:
    """Acquire ``lock``, waiting at most until ``deadline`` and polling ``cancel`` every
    :data:`LOCK_POLL_S`; None once held (the caller releases it), else (status, message) as
    :func:`interrupted` (the lock not taken)."""
    if lock.acquire(blocking=False):  # free: no poll (the holder's work polls its own)
        return None
    while True:
        stop = interrupted(0, deadline, cancel)
        if stop:
            return stop[0], "time limit reached" if stop[0] == "timeout" else "cancelled"
        wait = LOCK_POLL_S if deadline is None else min(LOCK_POLL_S, deadline - time.perf_counter())
        if lock.acquire(timeout=max(wait, 0.0)):
            return None
