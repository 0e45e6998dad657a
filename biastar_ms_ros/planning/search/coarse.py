"""The coarse-grid lower bound (``distance='coarse'``): an obstacle-aware heuristic set up per
query in about a millisecond, for unidirectional A* on large, live maps.

Blocks: the grid is cut into ``B x B`` cells blocks (``B`` = :data:`COARSE_BLOCK`; the last
row and column of blocks may be partial).  A block is *passable* when any of its cells is
free.

Set-up (per query, :func:`coarse_table`): ``K(X)`` = the number of steps of a shortest
8-connected path of passable blocks from ``X`` to the goal's block ``G`` (a breadth-first
search over the blocks from ``G``, ``K(G) = 0``); a passable block not reached gets
:data:`UNSEEN`, a block with no free cell :data:`WALL`.  Which blocks are passable depends on
the map only and is kept on the :class:`~.search_grid.SearchGrid` (``coarse`` slot); ``K`` is
made again by every query.

Heuristic of a cell ``v`` in block ``X`` (cells; :func:`coarse_h`)::

    hc(v) = min over the passable Y in N(X) with K(Y) finite of  B K(Y) + d(v, Y)

with ``N(X)`` the 3 x 3 blocks around ``X`` (``X`` included) and ``d(v, Y)`` the Chebyshev
distance in cells from ``v`` to the (nominal ``B x B``) square of ``Y``, 0 for ``Y = X``.
Since ``K(Y) >= K(X) - 1`` for adjacent reached blocks, only ``Y = X`` and the neighbours with
``K(Y) = K(X) - 1`` can reach the minimum, so it is ``B (K(X) - 1) + min(B, min d(v, Y) over
those neighbours)``, and 0 in ``G``.  A cell of an :data:`UNSEEN` block gets
:data:`UNREACHABLE`: it has no path to the goal (every cell of a path to ``t`` lies in a
passable block, consecutive ones adjacent, so its block is connected to ``G``).  The search
takes ``h(v) = max(euclid(v, t), hc(v))`` (and the landmark terms when asked).

Consistent: ``|hc(u) - hc(v)| <= 1`` for a legal move u -> v (u in ``X``, v in ``X'``), and
every move costs at least 1 (multipliers >= 1, :class:`~.search_grid.SearchGrid`).  Let ``Y*``
give ``hc(u)``.  If ``Y*`` is in ``N(X')``, the same term bounds ``hc(v)`` with ``d(v, Y*) <=
d(u, Y*) + 1`` (a distance to a set is 1-Lipschitz).  Else ``Y*`` and ``X'`` lie on opposite
sides of ``X`` along an axis, ``u`` is in ``X``'s last cells toward ``X'``, so ``d(u, Y*) >=
B`` and ``hc(u) >= B K(Y*) + B >= B K(X)`` (``X`` and ``Y*`` are adjacent reached blocks: a
breadth-first search gives them steps that differ by at most 1), hence ``hc(u) = B K(X)`` and
``hc(v) <= B K(X) + d(v, X) = hc(u) + 1``.  Swapping ``u`` and ``v`` gives the other side.
Admissible: ``hc(t) = 0`` (``t`` is in ``G``), so along any path from ``v`` to ``t``,
``hc(v) <= hc(t) +`` the sum of its moves' costs.  The maximum with the consistent Euclidean
and landmark terms is consistent too, and weighted A* without re-expansions keeps its bound:
cost <= w x the optimum.

It knows walls at the block scale only: a wall thinner than a block, or with a gap, is no
wall to it (it then falls back to the Euclidean distance there), and it ignores the costs
above 1 (the Euclidean term does too).  Budget: the passable blocks are found band by band
of block rows and the budget is polled between bands and after the breadth-first search
(stage :data:`STAGE`).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ..budget import UNLIMITED, Budget

__all__ = ["COARSE_BLOCK", "STAGE", "UNREACHABLE", "UNSEEN", "WALL", "coarse_h",
           "coarse_table", "no_coarse"]

#: Side of a block in cells.
COARSE_BLOCK = 8
#: The stage a stopped set-up names.
STAGE = "coarse heuristic set-up"
#: ``K`` of a block with no free cell (and of the table's one-block border).
WALL = -2
#: ``K`` of a passable block the breadth-first search did not reach.
UNSEEN = -1
#: :func:`coarse_h` of a cell in an :data:`UNSEEN` block: it has no path to the goal.
UNREACHABLE = 1e300
#: _LOWEST[m]: the index of the lowest set bit of the 9-bit set m (0 for m = 0).
_LOWEST = np.array([0] + [(m & -m).bit_length() - 1 for m in range(1, 512)], dtype=np.int64)
#: Block rows per compiled call of the passability pass (the budget is polled between).
_BAND_ROWS = 32


def no_coarse() -> tuple[np.ndarray, int, int]:
    """The loops' coarse arguments when the coarse bound is off: (table, block 0, width)."""
    return _NONE, 0, 1


_NONE = np.full(1, WALL, dtype=np.int32)


@njit(cache=True, nogil=True)
def _passable_band(blocked, block, cwp, out, br0, br1):
    """``out[(br + 1) * cwp + bc + 1]`` = UNSEEN where block (br, bc) has a free cell, else
    WALL, for block rows ``br0 <= br < br1`` of the bool (H, W) grid ``blocked``."""
    h, w = blocked.shape
    cw = cwp - 2
    for br in range(br0, br1):
        r0 = br * block
        r1 = min(r0 + block, h)
        for bc in range(cw):
            c0 = bc * block
            c1 = min(c0 + block, w)
            val = WALL
            for r in range(r0, r1):
                for c in range(c0, c1):
                    if not blocked[r, c]:
                        val = UNSEEN
                        break
                if val == UNSEEN:
                    break
            out[(br + 1) * cwp + bc + 1] = val


@njit(cache=True, nogil=True)
def _bfs(k, cwp, seed, queue):
    """Breadth-first search over the passable blocks of ``k`` (UNSEEN on entry, WALL
    elsewhere, a WALL border) from padded block index ``seed`` (a passable block),
    8-connected: ``k`` = steps from the seed.  Returns the blocks reached."""
    head = 0
    k[seed] = 0
    queue[0] = seed
    tail = 1
    while head < tail:
        i = queue[head]
        head += 1
        nk = k[i] + 1
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                j = i + dr * cwp + dc
                if k[j] == UNSEEN:
                    k[j] = nk
                    queue[tail] = j
                    tail += 1
    return tail


@njit(cache=True, nogil=True)
def _pack(k, cwp, out):
    """``out[i] = K * 512 + lower`` for every reached block ``i`` of the table ``k`` (K >= 0),
    ``lower`` the bit set of its neighbours (bit ``3 * (dr + 1) + dc + 1``, the centre bit 4
    never set) with ``K - 1``; WALL / UNSEEN kept as they are."""
    for i in range(cwp + 1, len(k) - cwp - 1):
        x = k[i]
        if x < 0:
            out[i] = x
            continue
        lower = 0
        if x > 0:
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    if k[i + dr * cwp + dc] == x - 1:
                        lower |= 1 << (3 * (dr + 1) + dc + 1)
        out[i] = x * 512 + lower


@njit(cache=True, nogil=True, inline="always")
def coarse_h(table, block, cwp, r, c):
    """The coarse bound (cells) of in-map cell (``r``, ``c``) (unpadded) from the packed block
    table of :func:`coarse_table` (module notes)."""
    br = r // block
    bc = c // block
    val = table[(br + 1) * cwp + bc + 1]
    if val < 512:  # K = 0, or (val < 0) a block the search did not reach
        return 0.0 if val >= 0 else UNREACHABLE
    lower = val & 511
    lr = r - br * block
    lc = c - bc * block
    best = block
    while lower:
        j = _LOWEST[lower]
        lower &= lower - 1
        dr = j // 3 - 1
        dc = j - 3 * (dr + 1) - 1
        ay = 0 if dr == 0 else (lr + 1 if dr < 0 else block - lr)
        ax = 0 if dc == 0 else (lc + 1 if dc < 0 else block - lc)
        d = ay if ay > ax else ax
        if d < best:
            best = d
    return float(block * ((val >> 9) - 1) + best)


def _passable(sg, block: int, budget: Budget) -> np.ndarray:
    """The map's passable-block template (int32, UNSEEN / WALL, padded by one WALL block),
    made band by band with ``budget`` polled in between and kept on ``sg``."""
    kept = sg.coarse
    if kept is not None and kept[0] == block:
        return kept[1]
    ch = -(-sg.height // block)
    cw = -(-sg.width // block)
    cwp = cw + 2
    out = np.full((ch + 2) * cwp, WALL, dtype=np.int32)
    blocked = sg.blocked
    for br0 in range(0, ch, _BAND_ROWS):
        if budget is not UNLIMITED:
            budget.check(STAGE, f"{br0} of {ch} block rows scanned")
        _passable_band(blocked, block, cwp, out, br0, min(ch, br0 + _BAND_ROWS))
    out.setflags(write=False)
    sg.coarse = (block, out)
    return out


def coarse_table(sg, goal: tuple[int, int], budget: Budget = UNLIMITED,
                 block: int = COARSE_BLOCK) -> tuple[np.ndarray, int, int]:
    """The block table of goal cell ``goal`` (row, col, a free in-map cell) on search grid
    ``sg``: (int32 table of (ceil(H / B) + 2) x (ceil(W / B) + 2) padded blocks, ``K * 512 +``
    the bit set of the neighbours with ``K - 1`` where reached, else WALL / UNSEEN;
    ``block``; the padded block width), the arguments of :func:`coarse_h` and the loops.  Raises ValueError
    for a goal outside the map or a block size below 1, and
    :class:`~biastar_ms_ros.planning.budget.PlanInterrupted` (stage :data:`STAGE`) when
    ``budget`` is spent (polled between bands of the passability pass and after the
    breadth-first search)."""
    if isinstance(block, bool) or not isinstance(block, (int, np.integer)) or block < 1:
        raise ValueError(f"coarse block must be an integer >= 1, got {block!r}")
    r, c = goal
    if not (0 <= r < sg.height and 0 <= c < sg.width):
        raise ValueError(f"goal {goal} is outside the {sg.height} x {sg.width} grid")
    block = int(block)
    template = _passable(sg, block, budget)
    cwp = -(-sg.width // block) + 2
    k = template.copy()
    _bfs(k, cwp, (r // block + 1) * cwp + c // block + 1, np.empty(len(k), dtype=np.int32))
    table = np.empty_like(k)
    table[:cwp + 1] = WALL
    table[len(k) - cwp - 1:] = WALL
    _pack(k, cwp, table)
    if budget is not UNLIMITED:
        budget.check(STAGE, "breadth-first search done")
    return table, block, cwp
