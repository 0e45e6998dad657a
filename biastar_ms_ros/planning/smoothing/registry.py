"""The one smoother registry: names and aliases derived from the smoother classes.

Every smoother is a class of the :class:`~.base.Smoother` protocol; its ``name`` is the
registry key (and the ``SmoothResult.method`` it reports), its ``aliases`` the other
spellings :func:`~.safe.smooth_safe` accepts, its ``listed_name`` the spelling offered to
the planner, the CLI and the node (:data:`SMOOTHERS`).
"""

from __future__ import annotations

from .base import Smoother
from .bezier import BezierSmoother
from .corridor.smoother import CorridorSmoother
from .min_snap.repair import MinimumSnapSmoother
from .stop_and_turn import StopAndTurnSmoother

#: The smoother classes, in the order of :data:`SMOOTHERS`.
SMOOTHER_CLASSES: tuple[type, ...] = (MinimumSnapSmoother, CorridorSmoother, BezierSmoother,
                                      StopAndTurnSmoother)
#: name -> smoother class.
REGISTRY: dict[str, type] = {cls.name: cls for cls in SMOOTHER_CLASSES}
#: every accepted spelling (names, listed names and aliases) -> the registry name.
ALIASES: dict[str, str] = {spelling: cls.name for cls in SMOOTHER_CLASSES
                           for spelling in (cls.name, cls.listed_name, *cls.aliases)}
#: The smoother names the planner, the CLI and the node accept (``none`` is stop-and-turn:
#: the polyline timed, no smoothing).
SMOOTHERS: tuple[str, ...] = tuple(cls.listed_name for cls in SMOOTHER_CLASSES)


def resolve(method: str) -> str:
    """The registry name of ``method`` (a name or an alias); ``ValueError`` when unknown."""
    try:
        return ALIASES[method]
    except (KeyError, TypeError):
        raise ValueError(f"unknown method {method!r}") from None


def smoother(method: str) -> Smoother:
    """A smoother object for ``method`` (a name or an alias); ``ValueError`` when unknown."""
    return REGISTRY[resolve(method)]()
