"""Cooperative interruption of the planning passes (cancellation and the plan's time limit).

A pass that may run long takes ``should_stop``: a callable returning True when the pass must be
abandoned (the planner passes one that checks its cancel flag and its deadline). The pass polls it
in bounded units of work and raises :class:`Interrupted` as soon as it returns True; nothing of
the pass runs on after that. No ROS imports.
"""

from __future__ import annotations

from typing import Callable

#: ``should_stop`` callback of a pass (None: never stop).
StopFn = Callable[[], bool] | None


class Interrupted(Exception):
    """Raised by an interruptible pass when its ``should_stop()`` returned True."""


def check_stop(should_stop: StopFn) -> None:
    """Raise :class:`Interrupted` if ``should_stop`` is given and returns True."""
    if should_stop is not None and should_stop():
        raise Interrupted("critical node retention interrupted")
