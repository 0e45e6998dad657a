"""Jump Point Search (Harabor & Grastien 2011) for the movement rule WITHOUT corner cutting:
an optimal search on a uniform-cost grid that expands only jump points.

Movement rule (:mod:`.search_grid`): 8-connected, straight steps cost 1, diagonal steps
sqrt 2, a diagonal move needs both side cells free.  A cell's legal-move byte (``bits``) says
which of its 8 moves are legal, so every test below reads bytes only: for a free cell x,
``bits[x]`` bit s (straight s) is set iff x + s is free.

Pruning (x reached from the previous cell p = x - d by the move d):

* d straight (say east, p = x - E), side s (north or south): the neighbours kept are x + d
  and, when x + s is free but p + s is blocked (a FORCED neighbour: ``bits[x] & ~bits[p]``
  bit s), x + s and x + d + s (if that diagonal is legal).  The others are dominated: p + s
  and p are p's own neighbours (cheaper from p); when p + s is free, x + s is one diagonal
  from p (sqrt 2 < 2; legal: p + s, x, x + s free) and x + d + s is reached as cheaply by
  p -> x + s -> x + d + s (sqrt 2 + 1: diagonal first, the canonical order of the ties).
* d diagonal (a vertical + b horizontal): kept are x + a, x + b and x + d.  There are no
  forced neighbours without corner cutting: the legal move p -> x has p + a = x - b and
  p + b = x - a free, so x - b, x - a, p are cheaper from p, and x + a - b (x - a + b) is two
  straight steps from p over x - b (x - a): 2 < 2 sqrt 2.
* The root keeps every legal move.

Jumping: a straight scan from x along d stops with a jump point at the first y that is the
target or has a forced neighbour, or with none where the next move is illegal.  A diagonal
scan steps along d and stops at the first y that is the target, or from which a straight
scan along a or b finds a jump point (y is then the jump point); none where the next
diagonal move is illegal.  This is the search of the canonical (diagonal-first) optimal
paths: A* over the jump points, edge costs the straight/diagonal line lengths, with the
octile or Euclidean distance (consistent on those edges: a metric, and a line's cost is at
least its endpoints' distance), optionally raised to the differential (landmark) bound of
:mod:`.landmarks` (exact grid distances: consistent too) -- so closed nodes are final
and the path is optimal (cost exactly A*'s optimum: a sum of j * step terms;
test/planning/search/test_jps.py checks it against an independent Dijkstra).  With ``w > 1`` (f = g + w h) the usual weighted-A*
bound, cost <= w x optimal, holds on the same graph.

State (package notes): ``g[v]`` cost-so-far at jump points only, 0 = not reached, NEGATED
once closed; the lazy open list of :mod:`.heap` whose keep byte holds the ARRIVAL direction
(0-7; 255 at the root = every move); closed jump points in order, with their arrival
directions.  ``expansions`` = jump points popped (closed); ``scanned`` = cell visits of the
scans (a cell two scans pass counts twice), the honest measure of its work.

Budget: the loop is resumable at every step of a scan (one straight scan, or one diagonal
step with its two straight sub-scans, at most 2 max(H, W) + 1 cell visits), and the chunk
driver (:mod:`.chunks`) counts work in units of :data:`SCAN_UNIT` cell visits, so a deadline
or cancel flag stops it within a few milliseconds however open the map is.

The path: from the target, each closed jump point's arrival direction leads back along one
line to a closed node w with ``g(w) + j * step == g(v)`` (bit-exact: computed so in the
loop); every cell of the line is emitted, so the result is the full 8-connected cell path.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..budget import Budget, PlanInterrupted
from .astar import check_distance, free_index
from .chunks import CONTINUE, EXHAUSTED, FOUND, GROW, run_chunked
from .heap import heap_pop, heap_push
from .keys import cell_distance
from .search_grid import SearchGrid, Workspace

__all__ = ["JpsOutcome", "SCAN_UNIT", "jps_chunk", "jps_walk", "run_jps"]

#: Cell visits per work unit of the chunk driver: its chunks of 1024 .. 32768 units are
#: 32 k .. 1 M cell visits (about 0.1 .. 3 ms).
SCAN_UNIT = 32

# Directions, in the order of grid.MOVES: 0 N, 1 S, 2 W, 3 E, 4 NW, 5 NE, 6 SW, 7 SE.
#: PERP[k]: bits of the two straight directions perpendicular to straight k.
PERP = np.array([0b1100, 0b1100, 0b0011, 0b0011], dtype=np.int64)
#: DIAG[k, s]: the diagonal direction of straight k turned toward straight s (-1: none).
DIAG = np.full((4, 4), -1, dtype=np.int64)
DIAG[0, 2], DIAG[0, 3], DIAG[1, 2], DIAG[1, 3] = 4, 5, 6, 7
DIAG[2, 0], DIAG[3, 0], DIAG[2, 1], DIAG[3, 1] = 4, 5, 6, 7
#: COMP[k - 4]: (vertical, horizontal) straight components of diagonal k.
COMP = np.array([[0, 2], [0, 3], [1, 2], [1, 3]], dtype=np.int64)
#: The root's arrival code (every legal move is a successor).
ROOT_DIR = 255


@njit(cache=True, nogil=True, inline="always")
def _straight_scan(bits, off, k, pm, x, target, scan_max):
    """Scan from ``x`` along straight ``k`` (offset ``off``, perpendicular bits ``pm``):
    (jump point or -1, steps taken).  ``scan_max`` bounds the steps (a broken border
    would otherwise loop; never reached on a padded grid)."""
    j = 0
    while j < scan_max:
        bx = bits[x]
        if not (bx >> k) & 1:
            return -1, j
        x += off
        j += 1
        if x == target or (bits[x] & ~bx & pm) != 0:
            return x, j
    return -1, j


@njit(cache=True, nogil=True, inline="always")
def _successors(bits, offsets, u, a):
    """The directions worth jumping from ``u`` reached by arrival direction ``a`` (the
    pruning rules of the module notes; ROOT_DIR: every legal move), as a move byte."""
    b = np.int64(bits[u])
    if a == ROOT_DIR:
        return b
    if a < 4:
        m = b & (1 << a)
        forced = b & ~np.int64(bits[u - offsets[a]]) & PERP[a]
        for s in range(4):
            if (forced >> s) & 1:
                m |= (1 << s) | (b & (1 << DIAG[a, s]))
        return m
    return b & ((1 << a) | (1 << COMP[a - 4, 0]) | (1 << COMP[a - 4, 1]))


@njit(cache=True, nogil=True)
def jps_chunk(bits, offsets, d_rows, d_cols, steps, lm, target, t_row, t_col, wp, w, dist,
              scan_max, g, hk, hp, hg, closed, dirs, state, stop_at):
    """Run JPS until ``state[3]`` (cell visits of the scans) reaches ``stop_at``.

    ``state`` (int64, in and out) = [heap size, closed count, expansions, cell visits,
    u, pending directions, direction k, scan cell z, scan steps j]: ``u`` = -1 between
    expansions, else the jump point whose successors are being scanned (``g[u]`` already
    negated), ``k`` = -1 between scans, else the diagonal being scanned, at cell ``z`` after
    ``j`` steps.  Returns :data:`~.chunks.CONTINUE`, ``FOUND`` (target closed),
    ``EXHAUSTED`` or ``GROW`` (fewer than 8 free heap slots or a full closed list; nothing
    changed).  Indices are not checked: :func:`run_jps` validates every array."""
    size = state[0]
    nc = state[1]
    n = state[2]
    scanned = state[3]
    u = state[4]
    mask = state[5]
    k = state[6]
    z = state[7]
    j = state[8]
    cap = hk.shape[0]
    ccap = closed.shape[0]
    gu = -g[u] if u >= 0 else 0.0
    code = CONTINUE
    while True:
        if scanned >= stop_at:
            break
        if size + 8 > cap or nc >= ccap:
            code = GROW
            break
        if u < 0:  # pop the next jump point
            if size == 0:
                code = EXHAUSTED
                break
            _key, v, gp, a, size = heap_pop(hk, hp, hg, size)
            gv = g[v]
            if gv < 0.0 or gp != gv:  # closed already, or not its latest entry
                continue
            g[v] = -gv
            closed[nc] = v
            dirs[nc] = a
            nc += 1
            n += 1
            if v == target:
                code = FOUND
                break
            u = v
            gu = gv
            mask = _successors(bits, offsets, u, a)
            k = -1
            continue
        if k < 0:  # the next direction of u
            if mask == 0:
                u = -1
                continue
            kk = 0
            while not (mask >> kk) & 1:
                kk += 1
            mask &= ~(1 << kk)
            if kk < 4:  # a straight scan, whole
                y, jj = _straight_scan(bits, offsets[kk], kk, PERP[kk], u, target, scan_max)
                scanned += jj
                if y >= 0:
                    size = _relax(g, hk, hp, hg, size, y, gu + jj * steps[kk], kk, lm, target,
                                  wp, t_row, t_col, w, dist)
                continue
            k = kk
            z = u
            j = 0
        # one step of the diagonal scan k, with its two straight sub-scans
        if not (bits[z] >> k) & 1:
            k = -1
            continue
        z += offsets[k]
        j += 1
        scanned += 1
        found = z == target
        if not found:
            for c in range(2):
                s = COMP[k - 4, c]
                y, jj = _straight_scan(bits, offsets[s], s, PERP[s], z, target, scan_max)
                scanned += jj
                if y >= 0:
                    found = True
                    break
        if found:
            size = _relax(g, hk, hp, hg, size, z, gu + j * steps[k], k, lm, target, wp,
                          t_row, t_col, w, dist)
            k = -1
    state[0] = size
    state[1] = nc
    state[2] = n
    state[3] = scanned
    state[4] = u
    state[5] = mask
    state[6] = k
    state[7] = z
    state[8] = j
    return code


@njit(cache=True, nogil=True, inline="always")
def _relax(g, hk, hp, hg, size, y, ng, k, lm, target, wp, t_row, t_col, w, dist):
    """Give jump point ``y`` the cost ``ng`` (arrival direction ``k``) if it is not closed
    and that is strictly lower than its g; returns the heap size.  h: the base distance to
    the target, raised to the differential (landmark) bound over the rows of ``lm``."""
    gy = g[y]
    if gy == 0.0 or ng < gy:  # a closed y (negative g) never passes
        g[y] = ng
        yr = y // wp
        h = cell_distance(dist, yr - t_row, y - yr * wp - t_col)
        for i in range(lm.shape[0]):
            d = abs(lm[i, y] - lm[i, target])
            if d > h:
                h = d
        size = heap_push(hk, hp, hg, size, ng + w * h, y, ng, k)
    return size


@njit(cache=True, nogil=True)
def jps_walk(offsets, steps, g, closed, dirs, nc, node, root, scan_max, out):
    """The cell path from closed ``node`` back to ``root`` written to ``out`` (flat indices,
    node first); returns its length, or -1 if a line back finds no closed predecessor (a
    broken invariant) or ``out`` is too short.  Each closed jump point's arrival direction
    (``dirs`` of its ``closed`` slot) points back along a line; the first closed cell w on
    it with ``g(w) + j * step == g(v)`` (bit-exact, the loop's own sum) is a predecessor
    (the line was scanned: its moves are legal)."""
    cl = closed[:nc]
    order = np.argsort(cl)
    srt = cl[order]
    cap = out.shape[0]
    out[0] = node
    n = 1
    v = node
    while v != root:
        i = np.searchsorted(srt, v)
        if i >= nc or srt[i] != v:
            return -1
        k = dirs[order[i]]
        if k > 7:
            return -1
        gv = -g[v]
        x = v
        jj = 0
        while True:
            x -= offsets[k]
            jj += 1
            if n >= cap or jj > scan_max:
                return -1
            out[n] = x
            n += 1
            gx = g[x]
            if gx < 0.0 and jj * steps[k] - gx == gv:
                break
        v = x
    return n


@dataclass
class JpsOutcome:
    """What :func:`run_jps` found: ``code`` FOUND or EXHAUSTED (None when ``stop`` is set:
    the budget's stop), ``nodes`` the flat cell path start..target (empty unless FOUND),
    ``expanded`` jump points closed, ``scanned`` cell visits of the scans, ``closed`` the
    closed flat indices (a view)."""

    code: int | None
    nodes: np.ndarray
    expanded: int
    scanned: int
    closed: np.ndarray
    stop: PlanInterrupted | None = None


def _check(sg: SearchGrid, ws: Workspace, dirs: np.ndarray) -> None:
    """The kernel's array contract (ValueError): every array 1-D C-contiguous of its dtype
    and length."""
    for name, a, dtype, n in (("bits", sg.bits, np.uint8, sg.size),
                              ("g", ws.g, np.float64, sg.size)):
        if a.dtype != dtype or a.ndim != 1 or a.shape[0] != n or not a.flags.c_contiguous:
            raise ValueError(f"search array {name}: expected C-contiguous {np.dtype(dtype)} "
                             f"({n},), got {a.dtype} {a.shape}")
    if not (len(ws.hk) == len(ws.hp) == len(ws.hg) >= 8) or ws.hk.dtype != np.float64 \
            or ws.hp.dtype != np.int64 or ws.hg.dtype != np.float64 \
            or ws.closed.dtype != np.int32 or dirs.dtype != np.uint8 \
            or dirs.shape != ws.closed.shape:
        raise ValueError("search heap, closed or direction arrays of the wrong length or dtype")
    for name, a in (("offsets", sg.offsets), ("d_rows", sg.d_rows), ("d_cols", sg.d_cols)):
        if a.dtype != np.int64 or a.shape != (8,):
            raise ValueError(f"{name} must be int64 (8,)")
    if sg.steps.dtype != np.float64 or sg.steps.shape != (8,):
        raise ValueError("steps must be float64 (8,)")


def run_jps(sg: SearchGrid, ws: Workspace, s: int, t: int, w: float, dist: int,
            budget: Budget, lm: np.ndarray | None = None, stage: str = "search") -> JpsOutcome:
    """JPS from flat index ``s`` to ``t`` in workspace ``ws`` (every g at 0 on entry; the
    caller resets it after), f = g + ``w`` h (``w`` >= 1; 1 = optimal) with base distance
    code ``dist``, raised to the differential heuristic over the rows of ``lm`` (float64
    (K, size) exact distances of K landmarks, :mod:`.landmarks`; None or K = 0: none; still
    consistent, so still optimal).  Contract checked here: an occupancy grid (no cost),
    ``s`` and ``t`` in-map free cells, the arrays of the grid.  A spent ``budget`` ends it with
    ``stop`` set (the workspace holds the expansions so far)."""
    if sg.has_cost:
        raise ValueError("jump point search needs uniform move costs (no cost grid)")
    check_distance(dist)
    if not (w >= 1.0 and w < np.inf):
        raise ValueError(f"weight must be finite and >= 1, got {w!r}")
    for name, i in (("start", s), ("target", t)):
        if not (0 <= i < sg.size and free_index(sg, i)):
            raise ValueError(f"{name} index {i} is not a free cell of the grid")
    if lm is None:
        lm = np.zeros((0, 1), dtype=np.float64)
    if lm.dtype != np.float64 or lm.ndim != 2 or not lm.flags.c_contiguous \
            or (lm.shape[0] and lm.shape[1] != sg.size):
        raise ValueError(f"landmark table: expected C-contiguous float64 (K, {sg.size}), "
                         f"got {lm.dtype} {lm.shape}")
    ws.start(s)
    dirs = np.empty(len(ws.closed), dtype=np.uint8)
    _check(sg, ws, dirs)
    state = np.zeros(9, dtype=np.int64)
    state[0] = 1
    state[4] = -1
    state[6] = -1
    t_row, t_col = divmod(t, sg.padded_width)
    scan_max = max(sg.height, sg.width) + 2
    args = (sg.bits, sg.offsets, sg.d_rows, sg.d_cols, sg.steps, lm, int(t), int(t_row),
            int(t_col), int(sg.padded_width), float(w), int(dist), int(scan_max))

    def chunk(stop_at: int) -> int:
        code = jps_chunk(*args, ws.g, ws.hk, ws.hp, ws.hg, ws.closed, dirs, state,
                         int(stop_at) * SCAN_UNIT)
        ws.size, ws.nc, ws.n = int(state[0]), int(state[1]), int(state[2])
        return code

    def grow() -> None:
        nonlocal dirs
        ws.grow()
        if len(dirs) != len(ws.closed):
            d = np.empty(len(ws.closed), dtype=np.uint8)
            d[:ws.nc] = dirs[:ws.nc]
            dirs = d
        _check(sg, ws, dirs)

    stop = None
    code: int | None = None
    try:
        code = run_chunked(chunk, grow, lambda: int(state[3]) // SCAN_UNIT, budget, stage)
    except PlanInterrupted as exc:
        stop = exc
    nodes = np.zeros(0, dtype=np.int64)
    if code == FOUND:
        gt = abs(float(ws.g[t]))
        out = np.empty(int(gt) + 2, dtype=np.int64)  # every step costs >= 1 cell
        n = jps_walk(sg.offsets, sg.steps, ws.g, ws.closed, dirs, ws.nc, int(t), int(s),
                     int(scan_max), out)
        if n < 0:  # pragma: no cover - would mean a broken g / direction invariant
            raise RuntimeError("jump point search: path reconstruction failed")
        nodes = out[:n][::-1].copy()
    elif code is not None and code != EXHAUSTED:  # pragma: no cover
        raise RuntimeError(f"jump point search ended with code {code}")
    return JpsOutcome(code=code, nodes=nodes, expanded=int(ws.n), scanned=int(state[3]),
                      closed=ws.closed_indices(), stop=stop)
