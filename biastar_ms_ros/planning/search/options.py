"""THE names and validators of the search's options: algorithms, key weightings, heuristic
targets, stop rules, base distances, and the ranges of the weight and the landmark count.

The planner, the CLI, the ROS parameters and the search itself take them from here (the
planner adds its preset and ``auto`` on top).  This module imports nothing of the package
above it, so any module may import it.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["ALGORITHMS", "COARSE_ALGORITHMS", "DISTANCES", "HEURISTICS", "HEURISTIC_ALIASES",
           "MAX_LANDMARKS", "MAX_WEIGHT", "STOP_RULES", "TARGETS", "UNIFORM_COST_ALGORITHMS", "landmarks_error",
           "weight_error"]

#: Search loops (``algorithm=``): forward A*, bidirectional A*, the paper's optimized one,
#: jump point search (:mod:`.jps`: optimal, occupancy grids only).
ALGORITHMS: tuple[str, ...] = ("astar", "bidirectional", "optimized", "jps")
#: The algorithms of :data:`ALGORITHMS` that need uniform move costs (no cost grid), and
#: take only the linear keys (``heuristic`` 'euclidean' or 'weighted').
UNIFORM_COST_ALGORITHMS: tuple[str, ...] = ALGORITHMS[3:]
#: Key weightings (``heuristic=``), see :class:`~.keys.KeyRule`.
HEURISTICS: tuple[str, ...] = ("exp", "weighted", "normalized_exp", "euclidean")
#: Other spellings :func:`~.api.search` accepts for ``heuristic='euclidean'`` (f = g + h).
HEURISTIC_ALIASES: dict[str, str] = {"none": "euclidean", "plain": "euclidean"}
#: Base heuristics (``distance=``): the distance in cells the keys weight (paper: Euclidean).
#: The order is that of the compiled loops' codes (:data:`~.keys.DIST_EUCLIDEAN`, ...);
#: ``coarse`` (:mod:`.coarse`, the Euclidean distance raised to a per-query coarse-grid
#: bound that knows walls, ``astar`` only) is the Euclidean code plus the block table.
DISTANCES: tuple[str, ...] = ("euclidean", "octile", "coarse")
#: The algorithms that take ``distance='coarse'``.
COARSE_ALGORITHMS: tuple[str, ...] = ("astar",)
#: Heuristic targets of the bidirectional searches (``target=``).
TARGETS: tuple[str, ...] = ("current", "end")
#: Stop rules of the bidirectional searches (``stop_rule=``).
STOP_RULES: tuple[str, ...] = ("paper", "exact")
#: Largest number of landmarks (differential heuristic) a search grid sets up.
MAX_LANDMARKS = 64
#: Largest constant weight w of ``heuristic='weighted'``: above ~1e6 w * h dominates g for
#: any map (pure greedy search), and w near 1e300 overflows the keys (w * h = inf).
MAX_WEIGHT = 1e6


def weight_error(weight: object) -> str:
    """Why ``weight`` (the constant w of ``heuristic='weighted'``, f = g + w h) is not valid,
    or "" when it is: a finite number in [1, MAX_WEIGHT] (w < 1 would deflate h, for which no
    search here is meant; w = 1 is plain A*)."""
    if not isinstance(weight, bool) and isinstance(weight, (int, float, np.integer, np.floating)) \
            and math.isfinite(float(weight)) and 1.0 <= float(weight) <= MAX_WEIGHT:
        return ""
    return f"weight must be a finite number >= 1 and <= {MAX_WEIGHT:g}, got {weight!r}"


def landmarks_error(landmarks: object) -> str:
    """Why ``landmarks`` (K of the differential heuristic) is not valid, or "" when it is: an
    integer in 0..MAX_LANDMARKS."""
    if isinstance(landmarks, (bool, np.bool_)) or not isinstance(landmarks, (int, np.integer)) \
            or not 0 <= landmarks <= MAX_LANDMARKS:
        return f"landmarks must be an integer in 0..{MAX_LANDMARKS}, got {landmarks!r}"
    return ""
