"""The chunk driver of the compiled search loops: a loop runs in bounded chunks of
expansions and returns to Python between them, where :func:`run_chunked` polls the plan's
:class:`~biastar_ms_ros.planning.budget.Budget`.

Polls: before the first expansion, after :data:`FIRST_CHUNK` expansions, then after chunks
that double up to :data:`MAX_CHUNK` expansions (a few milliseconds at the loops' speed), so
a deadline or a cancel flag stops a search within about that.  The loop keeps its whole
state in arrays, so a chunk resumes where the last one stopped.
"""
from __future__ import annotations

from typing import Callable

from ..budget import Budget

__all__ = ["FIRST_CHUNK", "MAX_CHUNK", "run_chunked", "CONTINUE", "FOUND", "EXHAUSTED", "GROW"]

#: Expansions before the second poll.
FIRST_CHUNK = 1024
#: Largest chunk of expansions between two polls.
MAX_CHUNK = 1 << 15

# Return codes of the compiled loops.
CONTINUE = 0  # chunk done, poll and resume
FOUND = 1  # the search stopped with a result
EXHAUSTED = 2  # open list empty: no path
GROW = 3  # the heap or the closed list needs more room: grow, then resume


def run_chunked(chunk: Callable[[int], int], grow: Callable[[], None],
                expansions: Callable[[], int], budget: Budget, stage: str,
                size: int = FIRST_CHUNK) -> int:
    """Drive a compiled loop: ``chunk(stop_at)`` runs until ``expansions() == stop_at`` or it
    returns another code; ``grow()`` makes room after :data:`GROW`.  ``size``: the first
    chunk's expansions (a caller that ran the first :data:`FIRST_CHUNK` itself goes on with
    ``2 * FIRST_CHUNK``, the schedule's next).

    Returns :data:`FOUND` or :data:`EXHAUSTED` when the loop ended.  A spent ``budget``
    raises :class:`~biastar_ms_ros.planning.budget.PlanInterrupted` naming ``stage`` (detail:
    the expansions so far); the loop's arrays hold its state at that point.
    """
    while True:
        n = expansions()
        budget.check(stage, f"after {n} expansions")
        stop_at = n + size
        size = min(2 * size, MAX_CHUNK)
        code = chunk(stop_at)
        while code == GROW:
            grow()
            code = chunk(stop_at)
        if code != CONTINUE:
            return code
