"""The per-map search structure: padded flat cell indices, legal-move bytes, the neighbour
tables of the loops and the pooled g buffers (reset after each search in O(nodes touched)).

Cells are ``(row, col)`` of a boolean ``blocked`` grid (H, W); flat indices address the grid
PADDED with a one-cell blocked border, so the loops never check bounds.  The movement rule is
:data:`biastar_ms_ros.planning.grid.MOVES` (8-connected, 1 and sqrt 2, no corner cutting).
"""
from __future__ import annotations

import math
import threading
from array import array
from typing import MutableSequence, Sequence

import numpy as np

from ..grid import MOVES

__all__ = ["SearchGrid"]

SQRT2 = math.sqrt(2.0)
_INF = math.inf
# g of a search root: the smallest positive double, so that a closed root (negated g) is
# negative like every other closed node, while root_g + cost == cost exactly.
_ROOT_G = 5e-324
# g buffers are Python lists (fast subscripts) up to this many padded cells (a 2000 x 2000
# map), array('d') above it (no per-element GC traversal, no float object per touched cell).
_LIST_MAX = 1 << 22

# The 8 moves (d_row, d_col) in the order of grid.MOVES; bit k of a cell's move byte says
# move k is legal from it.
_MOVES: tuple[tuple[int, int], ...] = tuple((dr, dc) for dr, dc, _cost in MOVES)


def _keep_masks() -> tuple[tuple[int, ...], ...]:
    """``_KEEP[k][b]``: the moves of a node v worth relaxing when v got its g from parent u by
    move k and u's legal-move byte is b (bit j = move j of v is kept).

    Dropped are the moves from v to u itself and to every cell w that u reaches by ONE legal
    move.  Once u is expanded, such a w is closed (the relaxation test fails on a closed node
    anyway) or has g(w) <= g(u) + c(u, w): u relaxed it, or u skipped it because u's own
    parent p had already given it g(w) <= g(p) + c(p, w) < g(u) + c(u, w) (induction over
    the expansion order).  A single move is shorter than two by at least 2 - sqrt(2) ~ 0.59
    cells (c(u, w) <= c(u, v) + c(v, w) - 0.59 for any moves), so g(v) + c(v, w) > g(w): the
    relaxation v -> w can never succeed, whatever the key.  Skipping it changes nothing but
    the time (on the Moving AI maps about half of the neighbour tests).

    Used by the Euclidean A* loop only: in the shared A* loop and the bidirectional loop the
    same pruning (mask packed into the int heap entries) measured 3 % slower for the paper's
    optimized search and 12 % faster with landmarks, so they were left simple.
    """
    index = {m: k for k, m in enumerate(_MOVES)}
    out = []
    for dr, dc in _MOVES:  # move k: u -> v
        row = []
        for b in range(256):
            keep = 0
            for j, (er, ec) in enumerate(_MOVES):  # move j: v -> w; w - u = (dr + er, dc + ec)
                rel = (dr + er, dc + ec)
                if rel == (0, 0) or (rel in index and b >> index[rel] & 1):
                    continue
                keep |= 1 << j
            row.append(keep)
        out.append(tuple(row))
    return tuple(out)


_KEEP: tuple[tuple[int, ...], ...] = _keep_masks()


class SearchGrid:
    """Per-map precomputation for :func:`search` (build once, reuse for many queries).

    Attributes:
        height, width: map size in cells.
        padded_width: ``width + 2``; flat index of cell (row, col) is
            ``(row + 1) * padded_width + (col + 1)``.
        size: number of padded cells ``(height + 2) * (width + 2)``.
        blocked: read-only bool (H, W) copy of the input mask.
        move_bits: ``bytes`` of length ``size``; bit k set = move k legal from that cell.
        move_table: 256 tuples of ``(index_delta, cost, d_row, d_col)`` per move byte.
        straight_table, diagonal_table: the same 256 move bytes split into their straight
            (cost 1) and diagonal (cost sqrt 2) moves, as ``(index_delta, d_row, d_col,
            keep)`` (the Euclidean A* loop computes ``g + cost`` once per group, not per
            move); ``keep`` is the move's row of :data:`_KEEP`.
        key_shift: bits reserved for the flat index in the packed heap entries
            (``size.bit_length()``).

    Thread safety: instances are read-only during searches except for a small pool of
    g-value buffers (8 bytes per padded cell: a list of floats up to ``_LIST_MAX`` cells, at
    most 2 kept, else ``array('d')``, at most 4 kept), used through atomic list operations;
    concurrent searches on one instance are safe (each takes its own buffers).
    """

    __slots__ = ("height", "width", "padded_width", "size", "blocked", "move_bits",
                 "move_table", "straight_table", "diagonal_table", "move_bit", "key_shift",
                 "_pool", "_landmarks", "_lm_lock")

    def __init__(self, blocked: np.ndarray) -> None:
        blocked = np.asarray(blocked)
        if blocked.ndim != 2 or blocked.shape[0] < 1 or blocked.shape[1] < 1:
            raise ValueError(f"blocked must be a non-empty 2-D array, got shape {blocked.shape}")
        b = np.array(blocked, dtype=bool, copy=True)
        b.setflags(write=False)
        h, w = b.shape
        self.height = int(h)
        self.width = int(w)
        self.padded_width = int(w + 2)
        self.size = int((h + 2) * (w + 2))
        self.blocked = b
        self.move_bits = self._move_bits(b)
        self.move_table = self._move_table(self.padded_width)
        self.straight_table, self.diagonal_table = self._split_tables(self.move_table)
        self.move_bit = {dr * self.padded_width + dc: 1 << k for k, (dr, dc) in enumerate(_MOVES)}
        self.key_shift = self.size.bit_length()
        self._pool: list[MutableSequence[float]] = []
        self._landmarks: tuple[array, ...] = ()
        self._lm_lock = threading.Lock()

    @classmethod
    def from_blocked(cls, blocked: np.ndarray) -> "SearchGrid":
        """Build from a bool (H, W) array, True = not traversable."""
        return cls(blocked)

    @staticmethod
    def _move_bits(b: np.ndarray) -> bytes:
        """Legal-move byte per padded cell (0 on the border and on blocked cells)."""
        h, w = b.shape
        free = np.zeros((h + 2, w + 2), dtype=bool)
        free[1:-1, 1:-1] = ~b

        def shifted(dr: int, dc: int) -> np.ndarray:
            return free[1 + dr:h + 1 + dr, 1 + dc:w + 1 + dc]

        centre = free[1:-1, 1:-1]
        bits = np.zeros((h, w), dtype=np.uint8)
        for k, (dr, dc) in enumerate(_MOVES):
            legal = centre & shifted(dr, dc)
            if dr and dc:  # diagonal: no corner cutting, both side cells must be free
                legal &= shifted(dr, 0) & shifted(0, dc)
            bits |= legal.astype(np.uint8) << np.uint8(k)
        out = np.zeros((h + 2, w + 2), dtype=np.uint8)
        out[1:-1, 1:-1] = bits
        return out.tobytes()

    @staticmethod
    def _move_table(wp: int) -> tuple[tuple[tuple[int, float, int, int], ...], ...]:
        table = []
        for m in range(256):
            entry = []
            for k, (dr, dc) in enumerate(_MOVES):
                if m >> k & 1:
                    entry.append((dr * wp + dc, SQRT2 if (dr and dc) else 1.0, dr, dc))
            table.append(tuple(entry))
        return tuple(table)

    @staticmethod
    def _split_tables(table: tuple) -> tuple[tuple, tuple]:
        keep = {_MOVES.index((dr, dc)): _KEEP[_MOVES.index((dr, dc))] for dr, dc in _MOVES}
        straight = tuple(tuple((d, dr, dc, keep[_MOVES.index((dr, dc))])
                               for d, cost, dr, dc in e if cost == 1.0) for e in table)
        diagonal = tuple(tuple((d, dr, dc, keep[_MOVES.index((dr, dc))])
                               for d, cost, dr, dc in e if cost != 1.0) for e in table)
        return straight, diagonal

    # -- index helpers -----------------------------------------------------------------------
    def index(self, row: int, col: int) -> int:
        """Flat padded index of in-map cell (row, col)."""
        return (row + 1) * self.padded_width + (col + 1)

    def cell(self, idx: int) -> tuple[int, int]:
        """Cell (row, col) of a flat padded index."""
        r, c = divmod(idx, self.padded_width)
        return r - 1, c - 1

    def cells_of(self, idxs: Sequence[int]) -> np.ndarray:
        """(N, 2) int64 array of (row, col) for flat padded indices."""
        a = np.asarray(idxs, dtype=np.int64)
        out = np.empty((a.size, 2), dtype=np.int64)
        out[:, 0] = a // self.padded_width - 1
        out[:, 1] = a % self.padded_width - 1
        return out

    # -- landmarks (differential heuristic) ---------------------------------------------------
    def landmark_distances(self, k: int) -> tuple[array, ...]:
        """Exact grid distances (cells) from ``k`` landmark cells, one ``array('d')`` per
        landmark indexed by flat padded index; 0.0 at cells the landmark cannot reach.

        Landmarks are placed by farthest-point selection inside the largest connected
        component (the first is the cell farthest from an arbitrary cell of it, each next one
        maximises the distance to the nearest chosen one), so in other components the
        differential term is 0 and the heuristic is plain Euclidean there.  Computed with
        ``scipy.sparse.csgraph.dijkstra`` on the movement graph (one Dijkstra per landmark)
        the first time and cached; a later call with a larger ``k`` extends the set.
        Memory: 8 bytes per padded cell and landmark.
        """
        k = int(k)
        with self._lm_lock:
            if len(self._landmarks) < k:
                from .landmarks import select_landmarks
                self._landmarks = self._landmarks + select_landmarks(self, k, self._landmarks)
            return self._landmarks[:k]

    # -- g buffer pool -------------------------------------------------------------------------
    def _acquire(self) -> MutableSequence[float]:
        """A g buffer of ``size`` entries, all +inf: a list (fast subscripts) for maps up to
        ``_LIST_MAX`` padded cells, ``array('d')`` above (compact, invisible to the GC)."""
        try:
            return self._pool.pop()
        except IndexError:
            if self.size <= _LIST_MAX:
                return [_INF] * self.size
            return array("d", [_INF]) * self.size

    def _release(self, g: MutableSequence[float], closed: "_Closed", heap: list,
                 extra: Sequence[int]) -> None:
        """Reset the g entries a search wrote (closed nodes, heap entries, ``extra``) to inf
        and return the buffer to the pool (at most 2 lists or 4 arrays kept).  Cost
        O(nodes touched), not O(map).  ``heap`` holds packed int entries or, from the
        Euclidean A* loop, tuples whose second item is the index."""
        is_list = isinstance(g, list)
        if len(self._pool) >= (2 if is_list else 4):
            return
        if heap and isinstance(heap[0], tuple):
            open_idx = [e[1] for e in heap]
        else:
            imask = (1 << self.key_shift) - 1
            open_idx = [e & imask for e in heap]
        idx = closed.indices()
        inf = _INF
        if is_list:
            for v in idx.tolist():
                g[v] = inf
            for v in open_idx:
                g[v] = inf
            for v in extra:
                g[v] = inf
        else:
            gn = np.frombuffer(g, dtype=np.float64)
            gn[idx] = inf
            gn[np.array(open_idx, dtype=np.intp)] = inf
            gn[np.asarray(extra, dtype=np.intp)] = inf
        self._pool.append(g)


class _Closed:
    """Closed nodes of one search side, in expansion order.

    ``append`` goes to a plain list (cheap in the loop); :meth:`flush` (called every 1024
    expansions) moves them into an ``array('q')``, so a million closed nodes cost 8 MB rather
    than a Python int apiece."""

    __slots__ = ("recent", "done", "append", "_array")

    def __init__(self, size: int) -> None:
        self.recent: list[int] = []
        self.done = array("q")
        self.append = self.recent.append
        self._array: np.ndarray | None = None

    def flush(self) -> None:
        if self.recent:
            self.done.extend(self.recent)
            self.recent.clear()

    def indices(self) -> np.ndarray:
        """int64 array of the flat indices closed so far (kept until more are closed; do not
        modify it)."""
        self.flush()
        if self._array is None or len(self._array) != len(self.done):
            self._array = np.frombuffer(self.done, dtype=np.int64).copy() if self.done \
                else np.zeros(0, dtype=np.int64)
        return self._array


def _walk_back(sg: SearchGrid, g: MutableSequence[float], node: int,
               root: int) -> tuple[list[int], int]:
    """Flat indices from ``node`` back to ``root``, the root of the search that owns ``g``,
    and the number of diagonal steps among them.

    Closed nodes hold ``-g`` (see the module docstring).  From ``v`` we step to any closed
    neighbour ``w`` with ``cost - g[w] == g(v)``, i.e. ``g(w) + cost == g(v)``: the node that
    last lowered ``g(v)`` satisfies it bit-exactly (it was closed at that moment, closed nodes
    never change g, and negation and addition order are exact), and any other ``w`` that
    satisfies it is an equally long legal predecessor whose own g was set the same way.
    g strictly decreases, so the walk ends at the root.
    """
    bits, table = sg.move_bits, sg.move_table
    out = [node]
    v, gv = node, abs(g[node])
    diag = 0
    # Paths mostly go on straight, so the previous step's move is tried first; its bit in
    # v's move byte must be set (a bit-exact g match alone could be a corner-cutting diagonal).
    move_bit = sg.move_bit
    d, cost, bit = 0, 1.0, 0
    while v != root:
        w = v + d
        gw = g[w]
        if not (bits[v] & bit and gw < 0.0 and cost - gw == gv):
            for d, cost, _dr, _dc in table[bits[v]]:
                w = v + d
                gw = g[w]
                if gw < 0.0 and cost - gw == gv:
                    bit = move_bit[d]
                    break
            else:  # pragma: no cover - would mean a broken g invariant
                raise RuntimeError("path reconstruction failed: no predecessor")
        if cost != 1.0:
            diag += 1
        v, gv = w, -gw
        out.append(v)
    return out, diag


