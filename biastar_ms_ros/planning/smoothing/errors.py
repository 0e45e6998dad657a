"""The errors of the smoothing stage (one module, imported by every smoother and solver).

:class:`SmoothingError` is the root of the failures a smoother handles itself (it falls back
and says so in ``SmoothResult.message``); none of them leaves :func:`~.safe.smooth_safe`.  A
plan's stop (time limit or cancel) is not one of them: it is
:class:`~biastar_ms_ros.planning.budget.PlanInterrupted`, raised through to the planner.
"""

from __future__ import annotations


class SmoothingError(RuntimeError):
    """A smoother or one of its solvers could not produce its result (the message says why)."""


class MinSnapError(SmoothingError):
    """A minimum snap solve failed (the smoother falls back: KKT, stops, stop-and-turn)."""


class CorridorFailure(SmoothingError):
    """The corridor smoother could not produce a trajectory (it falls back to minimum snap)."""


class WindowFailure(SmoothingError):
    """A window's QP of the windowed corridor solve was not solved (which and why: the
    message)."""


class CorridorError(ValueError):
    """The corridor's boxes cannot be built from the given polyline (why: the message)."""
