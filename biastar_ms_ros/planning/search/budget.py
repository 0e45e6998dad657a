"""Time budget and cancellation polling shared by the search loops (seconds, wall clock)."""
from __future__ import annotations

import time
from typing import Callable

__all__ = ["cancel_fn", "interrupted"]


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
                 cancel_fn: Callable[[], bool] | None) -> tuple[str, str] | None:
    """(status, message) if the time budget is spent or cancellation was requested."""
    if deadline is not None and time.perf_counter() >= deadline:
        return "timeout", f"time limit reached after {total} expansions"
    if cancel_fn is not None and cancel_fn():
        return "cancelled", f"cancelled after {total} expansions"
    return None

