"""The differential ("landmark", ALT) heuristic: exact grid distances from K landmark cells,
``h(v, t) = max(euclid(v, t), max_L |d(L, v) - d(L, t)|)`` (cells).  Set up once per
:class:`~.search_grid.SearchGrid` (:meth:`~.search_grid.SearchGrid.landmark_distances`).
"""
from __future__ import annotations

from array import array
from typing import TYPE_CHECKING, Sequence

import numpy as np

from .search_grid import SQRT2, _MOVES

if TYPE_CHECKING:
    from .search_grid import SearchGrid

__all__ = ["lm_h", "select_landmarks"]


def select_landmarks(sg: "SearchGrid", k: int, have: tuple[array, ...]) -> tuple[array, ...]:
    """``k - len(have)`` more landmark distance tables (see :meth:`~.search_grid.SearchGrid.landmark_distances`)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components, dijkstra

    bits = np.frombuffer(sg.move_bits, dtype=np.uint8)
    nodes = np.flatnonzero(bits)  # cells with at least one legal move
    if nodes.size == 0:
        return have + tuple(array("d", bytes(8 * sg.size)) for _ in range(k - len(have)))
    local = np.full(sg.size, -1, dtype=np.int64)
    local[nodes] = np.arange(nodes.size)
    src, dst, cost = [], [], []
    for m, (dr, dc) in enumerate(_MOVES):
        i = nodes[(bits[nodes] >> m) & 1 == 1]
        src.append(local[i])
        dst.append(local[i + dr * sg.padded_width + dc])
        cost.append(np.full(i.size, SQRT2 if (dr and dc) else 1.0))
    n = nodes.size
    graph = csr_matrix((np.concatenate(cost), (np.concatenate(src), np.concatenate(dst))),
                       shape=(n, n))
    _n, comp = connected_components(graph, directed=False)
    largest = np.bincount(comp).argmax()
    in_largest = comp == largest
    dists = [np.frombuffer(d, dtype=np.float64)[nodes] for d in have]
    if dists:
        nearest = np.min(dists, axis=0)
    else:  # seed: farthest from the largest component's first cell
        nearest = dijkstra(graph, indices=int(np.flatnonzero(in_largest)[0]))
    out = list(have)
    for _ in range(k - len(have)):
        score = np.where(in_largest & np.isfinite(nearest), nearest, -1.0)
        d = dijkstra(graph, indices=int(score.argmax()))
        full = np.zeros(sg.size, dtype=np.float64)
        full[nodes] = np.where(np.isfinite(d), d, 0.0)
        out.append(array("d", full.tobytes()))
        nearest = np.minimum(nearest, d) if have or len(out) > 1 else d
    return tuple(out)



def lm_h(lm: Sequence[array], v: int, t: int, h: float) -> float:
    """max(h, max_L |d(L, v) - d(L, t)|): the differential heuristic on top of ``h``."""
    for d in lm:
        x = abs(d[v] - d[t])
        if x > h:
            h = x
    return h

