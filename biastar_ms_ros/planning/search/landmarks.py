"""The differential ("landmark", ALT) heuristic: exact grid distances from K landmark cells,
``h(v, t) = max(euclid(v, t), max_L |d(L, v) - d(L, t)|)`` (cells, or cost units on a cost
grid).  Each term is a lower bound on the grid distance and consistent (triangle
inequality), so the maximum is admissible and consistent too.  Set up once per
:class:`~.search_grid.SearchGrid` (:meth:`~.search_grid.SearchGrid.landmark_distances`):
one compiled Dijkstra per landmark (plus one to seed the placement), 8 bytes per padded
cell and landmark, capped at :data:`LANDMARK_MEMORY_CAP_BYTES`.
"""
from __future__ import annotations

import time
from typing import TYPE_CHECKING, Callable

import numpy as np
from scipy import ndimage

from .budget import CONTINUE, cancel_fn

if TYPE_CHECKING:
    from .search_grid import SearchGrid

__all__ = ["LANDMARK_MEMORY_CAP_BYTES", "SetupInterrupted", "landmarks_memory_error",
           "select_landmarks"]

#: Largest landmark table a search grid builds: K x padded cells x 8 bytes.
LANDMARK_MEMORY_CAP_BYTES = 256 * 2 ** 20


class SetupInterrupted(Exception):
    """The landmark set-up ran out of time or was cancelled (``status``: 'timeout' or
    'cancelled'); the landmarks finished before it are kept."""

    def __init__(self, status: str, message: str) -> None:
        super().__init__(message)
        self.status = status


def landmarks_memory_error(k: int, size: int) -> str:
    """Why ``k`` landmarks on a grid of ``size`` padded cells exceed the memory cap, or ""."""
    need = 8 * int(k) * int(size)
    if need <= LANDMARK_MEMORY_CAP_BYTES:
        return ""
    most = LANDMARK_MEMORY_CAP_BYTES // (8 * int(size))
    return (f"landmarks={k} need {need / 2 ** 20:.0f} MiB of distance tables on this map "
            f"({size} padded cells x 8 bytes each), above the cap of "
            f"{LANDMARK_MEMORY_CAP_BYTES // 2 ** 20} MiB: at most {most} landmarks here")


def _distances(sg: "SearchGrid", source: int, deadline: float | None,
               cancel: Callable[[], bool] | None) -> np.ndarray:
    """float64 (size,) exact distances from flat index ``source`` (compiled Dijkstra), +inf
    where unreachable."""
    from .astar import run_astar
    from .keys import KIND_EXACT
    ws = sg._acquire()
    try:
        code, status, message = run_astar(sg, ws, source, -1, KIND_EXACT, 0.0, 1.0,
                                          np.zeros((0, 1), dtype=np.float64), deadline, cancel)
        if code == CONTINUE:
            raise SetupInterrupted(status, f"landmark set-up: {message}")
        d = np.where(ws.g < 0.0, -ws.g, np.inf)
        d[source] = 0.0
        return d
    finally:
        sg._release(ws)


def select_landmarks(sg: "SearchGrid", k: int, have: np.ndarray, deadline: float | None = None,
                     cancel: object = None) -> np.ndarray:
    """The table of ``have`` extended to ``k`` landmarks: float64 (k, size), 0.0 where a
    landmark cannot reach.

    Placement: farthest-point selection inside the largest connected component of the
    movement graph (the first landmark is the cell farthest from the component's first cell
    in flat order, each next one maximises the distance to the nearest chosen one; the
    first of equal candidates in flat order), so in other components the differential term
    is 0 and the heuristic is plain Euclidean there.  ``deadline`` (``time.perf_counter``
    seconds) and ``cancel`` stop it (:class:`SetupInterrupted`); the landmarks done by
    then are kept in the grid's cache by the caller only when complete (this returns them
    only on success).
    """
    poll = cancel_fn(cancel)
    have = np.asarray(have, dtype=np.float64)
    if have.ndim != 2 or (len(have) and have.shape[1] != sg.size):
        raise ValueError("landmark table of the wrong shape")
    free = sg.bits != 0  # cells with at least one legal move (the movement graph's nodes)
    if not free.any():
        return np.zeros((k, sg.size), dtype=np.float64)
    # Components of the movement graph = 4-connected components of those cells (a diagonal
    # move needs both side cells free, so it never joins two 4-components).
    labels, _n = ndimage.label(free.reshape(sg.height + 2, sg.padded_width))
    labels = labels.reshape(-1)
    counts = np.bincount(labels)
    counts[0] = 0
    in_largest = labels == int(counts.argmax())
    out = np.empty((k, sg.size), dtype=np.float64)
    out[:len(have)] = have
    if len(have):
        nearest = np.where(in_largest, have.min(axis=0), -1.0)
    else:  # seed: farthest from the largest component's first cell
        nearest = _distances(sg, int(np.flatnonzero(in_largest)[0]), deadline, poll)
    for i in range(len(have), k):
        score = np.where(in_largest & np.isfinite(nearest), nearest, -1.0)
        d = _distances(sg, int(score.argmax()), deadline, poll)
        out[i] = np.where(np.isfinite(d), d, 0.0)
        nearest = np.minimum(nearest, d) if (len(have) or i > 0) else d
    return out


def landmark_setup_seconds(sg: "SearchGrid", k: int) -> float:
    """Wall time of a fresh ``k``-landmark set-up on ``sg`` (benchmarks)."""
    t0 = time.perf_counter()
    select_landmarks(sg, k, np.zeros((0, sg.size)))
    return time.perf_counter() - t0


