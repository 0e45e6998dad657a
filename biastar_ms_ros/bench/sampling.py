"""Seeded start / goal sampling for benchmarks and tests on maps without a .scen file.

Poses are ``(x, y, yaw)`` in metres and radians in the map frame, at centres of free cells
of an :class:`~biastar_ms_ros.planning.inflation.InflatedGrid`.
"""
from __future__ import annotations

import math

import numpy as np

from ..planning.inflation import InflatedGrid


def sample_free_pairs(inflated: InflatedGrid, n: int, seed: int = 0,
                      min_distance_m: float = 0.0,
                      max_tries: int = 100_000) -> list[tuple[tuple[float, float, float],
                                                               tuple[float, float, float]]]:
    """``n`` seeded (start, goal) poses ``(x, y, yaw)`` (metres, radians, map frame) at
    centres of free cells of the largest connected free region, at least
    ``min_distance_m`` apart: benchmark and test scenarios on maps without a .scen file."""
    labels = inflated.labels
    if not (labels > 0).any():
        return []
    biggest = int(np.bincount(labels[labels > 0]).argmax())
    cells = np.argwhere(labels == biggest)
    rng = np.random.default_rng(seed)
    pairs = []
    for _ in range(max_tries):
        if len(pairs) >= n:
            break
        a, b = cells[rng.integers(len(cells), size=2)]
        sa, sb = inflated.grid.cell_to_world(*a), inflated.grid.cell_to_world(*b)
        if math.dist(sa, sb) < min_distance_m:
            continue
        pairs.append(((*sa, float(rng.uniform(-math.pi, math.pi))),
                      (*sb, float(rng.uniform(-math.pi, math.pi)))))
    return pairs


__all__ = ["sample_free_pairs"]
