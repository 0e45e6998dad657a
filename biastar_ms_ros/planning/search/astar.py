"""The unidirectional A* loops (cells): the Euclidean hot path for the linear keys and the
shared loop with a pluggable :class:`~.keys.KeyRule` (exponential keys, landmarks).

Both follow the state conventions of the package notes: ``g[v]`` cost-so-far, +inf = not
reached, negated once v is closed; closed nodes recorded in expansion order.
"""
from __future__ import annotations

import heapq
import math
from array import array
from typing import TYPE_CHECKING, Callable, MutableSequence, Sequence

from .budget import interrupted
from .keys import _KEY_SCALE, KeyRule
from .landmarks import lm_h
from .search_grid import _ROOT_G, SQRT2

if TYPE_CHECKING:
    from .search_grid import SearchGrid, _Closed

__all__ = ["astar_euclid_loop", "astar_loop"]


def astar_euclid_loop(sg: SearchGrid, s: int, t: int, w: float, g: MutableSequence[float],
                       rec: "_Closed", heap: list, deadline: float | None,
                       cancel_fn: Callable[[], bool] | None) -> tuple[str, str, int]:
    """Unidirectional A* from flat index ``s`` to ``t`` with the linear key
    ``f = g + w * euclid(v, t)`` (cells; w = 1 is plain, optimal A*): the hot path of
    :func:`astar_loop`, specialised for CPython (about 20 % less time per expansion, same
    expansions up to tie order).

    Same ``g`` / ``rec`` conventions as :func:`astar_loop`.  Differences:

    * heap entries are tuples ``(f, v, dr, dc, keep)``: the exact double f (no quantisation,
      ties broken by the smaller index), v's row/column offset to t, which the children's
      Euclidean distances start from (no divmod per expansion), and the moves of v worth
      relaxing given its parent (:data:`_KEEP`: moves to cells the parent reached in one move
      can never improve, so about half of the neighbour tests are skipped).  The first entry
      of v to be popped is its latest (its g is the lowest, h the same); were two entries'
      f equal by rounding, their parents' g differ by rounding only, far inside the 0.59-cell
      margin that justifies the mask;
    * straight and diagonal moves come from separate tables, so ``g + cost`` is computed once
      per group and each neighbour costs one addition, one subscript and one comparison.

    Returns (status, message, expansions).
    """
    heappush, heappop = heapq.heappush, heapq.heappop
    hypot = math.hypot
    wp = sg.padded_width
    bits, straight, diagonal = sg.move_bits, sg.straight_table, sg.diagonal_table
    D = SQRT2
    tr, tc = divmod(t, wp)
    sr, sc = divmod(s, wp)
    g[s] = _ROOT_G
    heap.append((0.0, s, sr - tr, sc - tc, 255))  # the root relaxes every legal move
    closed_append = rec.append
    n = 0
    next_check = 0
    while heap:
        if n >= next_check:
            next_check += 1024
            rec.flush()
            stop = interrupted(n, deadline, cancel_fn)
            if stop:
                return stop[0], stop[1], n
        _f, u, ar, ac, keep = heappop(heap)
        gu = g[u]
        if gu < 0.0:  # stale entry: u is closed already
            continue
        g[u] = -gu
        closed_append(u)
        n += 1
        if u == t:
            return "ok", "", n
        b = bits[u]
        m = b & keep
        ng = gu + 1.0
        for d, dr, dc, kt in straight[m]:
            v = u + d
            if ng < g[v]:
                g[v] = ng
                x = ar + dr
                y = ac + dc
                heappush(heap, (ng + w * hypot(x, y), v, x, y, kt[b]))
        if m > 15:  # bits 4-7 are the diagonal moves
            ng = gu + D
            for d, dr, dc, kt in diagonal[m]:
                v = u + d
                if ng < g[v]:
                    g[v] = ng
                    x = ar + dr
                    y = ac + dc
                    heappush(heap, (ng + w * hypot(x, y), v, x, y, kt[b]))
    return "no_path", "search space exhausted", n


def astar_loop(sg: SearchGrid, s: int, t: int, rule: KeyRule, g: MutableSequence[float],
                rec: "_Closed", heap: list[int], deadline: float | None,
                cancel_fn: Callable[[], bool] | None, lm: Sequence[array] = (),
                ) -> tuple[str, str, int]:
    """Unidirectional A* from flat index ``s`` to ``t`` with key ``rule`` (h toward t, cells;
    Euclidean, or differential over the landmark tables ``lm`` when given).

    State (see the module docstring): ``g[v]`` cost-so-far in cells, +inf = not reached,
    NEGATED once v is closed (closed nodes are final: :func:`_walk_back` relies on it);
    ``rec`` records the closed nodes in order; ``heap`` (empty on entry) gets packed int
    entries ``floor(key * 2^32) << shift | v``; stale ones (v already closed) are skipped.

    Used for the keys the Euclidean hot path does not take (A* with landmarks or with the
    exponential weighting, study variants), so it calls :meth:`KeyRule.key` and
    :func:`~.landmarks.lm_h` rather than inlining them as the bidirectional loop does.

    Returns (status, message, expansions).
    """
    heappush, heappop = heapq.heappush, heapq.heappop
    hypot, floor = math.hypot, math.floor
    key = rule.key
    Q = _KEY_SCALE
    wp = sg.padded_width
    bits, table = sg.move_bits, sg.move_table
    shift = sg.key_shift
    imask = (1 << shift) - 1
    tr, tc = divmod(t, wp)
    g[s] = _ROOT_G
    heap.append(s)  # alone in the heap: its key does not matter
    closed_append = rec.append
    n = 0
    next_check = 0
    while heap:
        if n >= next_check:
            next_check += 1024
            rec.flush()
            stop = interrupted(n, deadline, cancel_fn)
            if stop:
                return stop[0], stop[1], n
        u = heappop(heap) & imask
        gu = g[u]
        if gu < 0.0:  # stale entry: u is closed already
            continue
        g[u] = -gu
        closed_append(u)
        n += 1
        if u == t:
            return "ok", "", n
        r, c = divmod(u, wp)
        ar = r - tr
        ac = c - tc
        for d, cost, dr, dc in table[bits[u]]:
            v = u + d
            ng = gu + cost
            if ng < g[v]:
                g[v] = ng
                h = hypot(ar + dr, ac + dc)
                if lm:  # differential heuristic (landmarks=K)
                    h = lm_h(lm, v, t, h)
                heappush(heap, floor(key(ng, h) * Q) << shift | v)
    return "no_path", "search space exhausted", n

