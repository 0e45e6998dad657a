"""The Python sweep loop of ``theta`` string pulling as it was before it was compiled whole
(``string_pulling.theta_pull`` up to main faddf20): the reference the compiled sweeps
(``_theta_kernel``) must match cell for cell.  It calls the same compiled moves, so a
difference is the sweep loop's: the order of the examinations, the move chosen, the
insertion, deletion and the dirty marks."""
from __future__ import annotations

import math

import numpy as np

from biastar_ms_ros.planning.budget import UNLIMITED, Budget
from biastar_ms_ros.planning.string_pulling import (_NEIGHBOURS, _NO_COST, _best_via_kernel,
                                                    _cut_corner_kernel, _flip_kernel,
                                                    _pick_kernel)
from biastar_ms_ros.planning.visibility import (COST_RTOL, _weighted_length_kernel, as_blocked,
                                                as_cells, as_cost, cells_inside, walk)

Cell = tuple[int, int]


def _polyline_wlen(cost, pts, limit):
    total = 0.0
    for i in range(len(pts) - 1):
        total += _weighted_length_kernel(cost, pts[i][0], pts[i][1], pts[i + 1][0],
                                         pts[i + 1][1])
        if total > limit:
            break
    return total


def _replace_ok(cost, old, new):
    ref = _polyline_wlen(cost, old, np.inf)
    limit = ref + COST_RTOL * max(1.0, ref)
    return _polyline_wlen(cost, new, limit) <= limit


def _dist(a: Cell, b: Cell) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def _cut_corner(blocked, a, b, c, cost=None):
    found, length, p0, p1, q0, q1 = _cut_corner_kernel(
        blocked, cost is not None, _NO_COST if cost is None else cost, a[0], a[1], b[0], b[1],
        c[0], c[1])
    return (length, [(p0, p1), (q0, q1)]) if found else None


def _pick(blocked, a, b, c, found, cost):
    lengths, cells, first = found
    if first < 0:
        return None
    if cost is not None:
        first = _pick_kernel(blocked, cost, a[0], a[1], b[0], b[1], c[0], c[1], cells, first)
        if first < 0:
            return None
    return float(lengths[first]), [(int(cells[first, 0]), int(cells[first, 1]))]


def _slide(blocked, a, b, c, cost=None):
    base = _dist(a, b) + _dist(b, c)
    probes = np.array(b, dtype=np.int64) + _NEIGHBOURS
    return _pick(blocked, a, b, c, _best_via_kernel(blocked, a[0], a[1], c[0], c[1], base, probes),
                 cost)


def _flip(blocked, a, b, c, cost=None, reach=8):
    base = _dist(a, b) + _dist(b, c)
    return _pick(blocked, a, b, c, _flip_kernel(blocked, a[0], a[1], c[0], c[1], base, reach),
                 cost)


def theta_pull_reference(blocked: np.ndarray, nodes: np.ndarray, max_passes: int = 100,
                         budget: Budget = UNLIMITED, cost: np.ndarray | None = None,
                         stage: str = "string pulling") -> np.ndarray:
    """The old ``theta_pull``, line for line (its budget polled before every examination)."""
    blocked = as_blocked(blocked)
    nodes = as_cells(np.asarray(nodes).reshape(-1, 2), "nodes")
    if not cells_inside(blocked.shape, nodes).all():
        raise ValueError(f"nodes leave the grid {blocked.shape}")
    cost = None if cost is None else as_cost(cost, blocked.shape)
    pts = [(int(r), int(c)) for r, c in nodes]
    if len(pts) <= 2:
        return np.array(pts, dtype=np.int64).reshape(-1, 2)
    dirty = [True] * len(pts)
    moves_left = 200 * len(pts) + 1000
    for _ in range(max_passes):
        if not any(dirty[1:-1]):
            break
        i = 1
        while i < len(pts) - 1 and moves_left > 0:
            if not dirty[i]:
                i += 1
                continue
            budget.check(stage)
            a, b, c = pts[i - 1], pts[i], pts[i + 1]
            if (walk(blocked, a[0], a[1], c[0], c[1]) > 0
                    and (cost is None or _replace_ok(cost, [a, b, c], [a, c]))):
                del pts[i], dirty[i]
                dirty[i - 1] = True
                dirty[i] = True
                i = max(i - 1, 1)
                moves_left -= 1
                continue
            moves = [m for m in (_cut_corner(blocked, a, b, c, cost),
                                 _slide(blocked, a, b, c, cost),
                                 _flip(blocked, a, b, c, cost)) if m is not None]
            if not moves:
                dirty[i] = False
                i += 1
                continue
            new = min(moves, key=lambda m: m[0])[1]
            pts[i:i + 1] = new
            dirty[i:i + 1] = [True] * len(new)
            dirty[i - 1] = True
            dirty[i + len(new)] = True
            i = max(i - 1, 1)
            moves_left -= 1
    return np.array(pts, dtype=np.int64)
