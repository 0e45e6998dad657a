"""The bidirectional loop (the paper's Algorithm 1 with eq. 5-10), both stop rules: ``paper``
(a node closed by both searches) and ``exact`` (mu <= min key), heuristic target ``current``
(the other search's most recently expanded node) or ``end``.  Cells throughout.
"""
from __future__ import annotations

import heapq
import math
from array import array
from typing import TYPE_CHECKING, Callable, MutableSequence, Sequence

from .budget import interrupted
from .keys import _EXP_LIMIT, _KEY_SCALE, KeyRule
from .search_grid import _ROOT_G

if TYPE_CHECKING:
    from .search_grid import SearchGrid, _Closed

__all__ = ["bidir_loop"]

_INF = math.inf


def bidir_loop(sg: SearchGrid, s: int, t: int, rule: KeyRule, current: bool, exact: bool,
                g_f: MutableSequence[float], g_b: MutableSequence[float],
                rec_f: "_Closed", rec_b: "_Closed", heap_f: list[int], heap_b: list[int],
                deadline: float | None, cancel_fn: Callable[[], bool] | None,
                lm: Sequence[array] = (),
                ) -> tuple[str, str, int, int, int]:
    """Bidirectional search (Algorithm 1): forward from ``s``, backward from ``t``, in turn.

    Same state conventions as :func:`~.astar.astar_loop`, once per direction (a node is closed by a
    side when its g in that side's buffer is negative).  ``current`` aims each side's
    heuristic at the node the other side expanded most recently (initially the other side's
    root); keys are computed when a node is pushed, as in Algorithm 1 lines 13/30.  ``exact``
    selects the mu-based stop rule, else the paper's 'closed by both' rule.  ``lm``: landmark
    distance tables (differential heuristic toward each side's target).

    Returns (status, message, meeting index or -1, forward expansions, backward expansions).
    """
    heappush, heappop = heapq.heappush, heapq.heappop
    hypot, log, exp, floor, ceil = math.hypot, math.log, math.exp, math.floor, math.ceil
    Q = _KEY_SCALE
    INF = _INF
    wp = sg.padded_width
    bits, table = sg.move_bits, sg.move_table
    shift = sg.key_shift
    imask = (1 << shift) - 1
    linear = rule.kind == "linear"
    w, scale = rule.weight, rule.scale
    sr, sc = divmod(s, wp)
    tr, tc = divmod(t, wp)
    g_f[s] = _ROOT_G
    g_b[t] = _ROOT_G
    heap_f.append(s)  # each root alone in its heap: its key does not matter
    heap_b.append(t)
    # target='current': a node pushed twice may get a LARGER key the second time (the target
    # moved).  Algorithm 1 line 18 updates the node's f in the open list, so only the latest
    # entry is valid; older entries are skipped on pop.
    keys_f: dict[int, int] | None = {s: s} if current else None
    keys_b: dict[int, int] | None = {t: t} if current else None
    tgt_f = [tr, tc]  # forward heuristic target (padded row, col)
    tgt_b = [sr, sc]
    sides = (
        (heap_f, g_f, rec_f, g_b, keys_f, tgt_f, tgt_b),
        (heap_b, g_b, rec_b, g_f, keys_b, tgt_b, tgt_f),
    )
    n_exp = [0, 0]
    total = 0
    next_check = 0
    mu = INF  # exact rule: best g_F(v) + g_B(v) seen, at node `meet`
    mu_entry: float | int = INF  # ceil(key_of_cost(mu) * 2^32) << shift: compared to heap tops
    meet = -1
    side = 0

    while True:
        if total >= next_check:
            next_check += 1024
            rec_f.flush()
            rec_b.flush()
            stop = interrupted(total, deadline, cancel_fn)
            if stop:
                return stop[0], stop[1], -1, n_exp[0], n_exp[1]
        if exact:
            # Drop stale tops so both min keys are real, then test mu against them.
            for hp, gg, ks in ((heap_f, g_f, keys_f), (heap_b, g_b, keys_b)):
                while hp:
                    e = hp[0]
                    u = e & imask
                    if gg[u] < 0.0 or (ks is not None and ks[u] != e):
                        heappop(hp)
                    else:
                        break
            if not heap_f or not heap_b:
                if meet >= 0:
                    return "ok", "", meet, n_exp[0], n_exp[1]
                return "no_path", "search space exhausted", -1, n_exp[0], n_exp[1]
            if mu_entry <= heap_f[0] or mu_entry <= heap_b[0]:
                return "ok", "", meet, n_exp[0], n_exp[1]

        heap, g, rec, og, ks, my_tgt, other_tgt = sides[side]
        u = -1
        while heap:
            e = heappop(heap)
            u = e & imask
            if g[u] < 0.0 or (ks is not None and ks[u] != e):
                u = -1
                continue
            break
        if u < 0:  # this side exhausted its component (paper rule: the sides never met)
            return "no_path", "search space exhausted", -1, n_exp[0], n_exp[1]
        gu = g[u]
        g[u] = -gu
        rec.append(u)
        n_exp[side] += 1
        total += 1
        if og[u] < 0.0:  # closed by the other side too
            if not exact:  # Algorithm 1 lines 7 / 24
                return "ok", "", u, n_exp[0], n_exp[1]
            # Exact rule, 'nipping' (Kwa's BS*): u is closed on the other side too, so any
            # path through u costs >= g(u) + g_other(u) >= mu; its neighbours need no visit.
            side ^= 1
            continue

        r, c = divmod(u, wp)
        ar = r - my_tgt[0]
        ac = c - my_tgt[1]
        if lm:  # landmark distances of this side's current target
            ti = my_tgt[0] * wp + my_tgt[1]
            lm_t = [(dl, dl[ti]) for dl in lm]
        for d, cost, dr, dc in table[bits[u]]:
            v = u + d
            ng = gu + cost
            # Algorithm 1 lines 11-20 / 28-37 as meant, not as written: g (and so the parent
            # implied by g) changes only on strict improvement; closed nodes (negative g)
            # stay closed.
            if ng < g[v]:
                g[v] = ng
                h = hypot(ar + dr, ac + dc)
                if lm:  # differential heuristic (landmarks=K)
                    for dl, dt in lm_t:
                        x = abs(dl[v] - dt)
                        if x > h:
                            h = x
                # KeyRule.key and _lm_h inlined (this is the paper's search, the hot path)
                if linear:
                    k = ng + w * h
                else:  # log(g + h e^(h*scale)), overflow-free; see KeyRule
                    e = h * scale
                    k = log(ng + h * exp(e)) if e < _EXP_LIMIT else e + log(h)
                e = floor(k * Q) << shift | v
                heappush(heap, e)
                if ks is not None:
                    ks[v] = e
                if exact:
                    ogv = og[v]
                    m = ng + (-ogv if ogv < 0.0 else ogv)
                    if m < mu:
                        mu, meet = m, v
                        mu_entry = ceil(rule.key_of_cost(m) * Q) << shift
        if current:
            other_tgt[0] = r
            other_tgt[1] = c
        side ^= 1
