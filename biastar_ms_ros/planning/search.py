"""Grid search stage of BiA*-MS: A*, bidirectional A* and the paper's optimized bidirectional A*.

Everything here works in CELL units on a boolean ``blocked`` grid of shape (H, W) indexed
``[row, col]`` (True = not traversable).  There is no notion of metres or frames in this module.

Movement rule (same as ``grid.py`` and the Moving AI benchmarks): 8-connected, cost 1 for a
straight step and sqrt(2) for a diagonal step, NO corner cutting -- a diagonal step needs both
side cells free.

Implementation notes (pure Python + numpy, tuned for CPython):

* :class:`SearchGrid` is built once per map.  Cells are flat indices into a grid PADDED with a
  one-cell blocked border, so the inner loop never checks bounds.  For every cell a byte holds
  the 8-bit set of legal moves (neighbour free, and for a diagonal both side cells free); a
  256-entry table maps that byte to a tuple of ``(index_delta, cost, d_row, d_col)`` so the
  inner loop touches no blocked mask at all and never tests corner cutting.
* Per-search state is flat, one ``g`` buffer per direction (pooled per SearchGrid and reset
  after each search in O(nodes touched)): ``g[v]`` is the cost-so-far in cells, +inf = not
  reached, and it is NEGATED when v is closed, so "closed" needs no separate array and a
  closed node never passes the relaxation test ``g(u) + cost < g[v]`` (a search root starts
  at g = 5e-324, not 0, so that its negation is negative too; 5e-324 + cost == cost).  The
  buffer is a Python list up to 2^22 padded cells (a list subscript costs a fraction of an
  ``array('d')`` one), ``array('d')`` above: a huge list is traversed by every full cyclic-GC
  pass (~0.3 s for a 4000 x 4000 map here) and holds a float object per touched cell.  The
  shared and bidirectional loops allocate no GC-tracked objects; the Euclidean A* loop's
  tuple entries are tracked but hold only numbers, so the collector untracks them on its
  first young-generation pass (with ``gc.disable()`` the Moving AI timings did not change
  measurably).  Closed nodes are also recorded in expansion order (for the mask and the
  reset).
* Heap entries are Python ints ``floor(key * 2^32) << key_shift | index`` in ``heapq`` with
  lazy deletion: one int comparison per heap step instead of a tuple comparison.  Only the
  PRIORITY is quantised (to 2^-32 in key units: cells for the linear keys, log-cells for the
  exponential ones); g stays an exact double, and ties within a quantum are broken by the
  smaller index.  Two keys closer than 2^-32 may pop in either order, so A* lengths can
  exceed the optimum by such amounts only (the tests check 1e-9 against an independent
  Dijkstra and the Moving AI optima to their printed precision).
* Exception, the hot path: unidirectional A* with a linear key and the Euclidean heuristic
  (plain and weighted A*, :func:`_astar_euclid_loop`) pushes tuples ``(f, index, d_row,
  d_col)`` with the exact double f, and takes the straight and diagonal moves from separate
  tables, and each entry carries the moves worth relaxing given the node's parent
  (:data:`_KEEP`: a move to a cell the parent reached in one move can never improve it, which
  is about half of them).  Measured on the Moving AI maps that is about 20 % less time per
  expansion than the shared loop, with the same expansions up to tie order.
* There are no per-node objects and no parent arrays: a path is rebuilt by walking
  from a node to a closed neighbour ``w`` with ``g(w) + cost(w, v) == g(v)`` (bit-exact,
  because ``g(v)`` was computed as exactly that sum by a closed node whose g never changes
  again).

Algorithms (``algorithm=``):

* ``astar``: forward A*, Euclidean heuristic toward the goal; optimal with ``heuristic='none'``.
* ``bidirectional``: forward from S and backward from T, one expansion each in turn, Euclidean
  heuristic toward the far end (T for forward, S for backward) by default.
* ``optimized`` (default): the paper's Algorithm 1 with eq. 9-10, f = g + e^h * h, where h is
  the Euclidean distance in cells to the CURRENT node of the opposite search (the node it
  expanded most recently, eq. 5 and 7); ``target='end'`` gives the front-to-end variant.

Base heuristic (``landmarks=``): the Euclidean distance in cells by default.  With
``landmarks=K > 0`` it is the differential ("landmark", ALT) heuristic
``h(v, t) = max(euclid(v, t), max_L |d(L, v) - d(L, t)|)`` over K landmark cells L whose
exact grid distances d(L, .) are computed once per :class:`SearchGrid` (see
:meth:`SearchGrid.landmark_distances`).  Each term is a lower bound on the grid distance and
consistent (triangle inequality), so the maximum is admissible and consistent too: A* with
``heuristic='none'`` stays optimal and weighted A* keeps its bound w.  It knows about walls
(the far side of a lake, a maze's dead ends) where the Euclidean distance does not, so the
inflated keys stop filling those heuristic depressions.  The weighting (``heuristic=``) is
applied on top of it in the same loops.

Stop rules for the two bidirectional algorithms (``stop_rule=``):

* ``paper``: stop when a node just closed by one search is already closed by the other
  (Algorithm 1 lines 7 and 24); the path is S -> meeting node -> T.
* ``exact``: keep the best meeting cost ``mu = min g_F(v) + g_B(v)`` over nodes reached by both
  searches and stop once ``mu <= min key`` of either open list.  With an admissible key
  (``heuristic='none'`` and ``target='end'``) this returns an optimal path (Goldberg &
  Harrelson's symmetric bidirectional A* criterion).  With inflated keys or
  ``target='current'`` the keys are not lower bounds, so the rule is only "do not stop at the
  first touch"; there is no optimality guarantee.

Deviation from Algorithm 1, on purpose: lines 11-20 / 28-37 overwrite g and the parent of every
not-yet-closed neighbour even when the new g is WORSE, and re-insert closed nodes.  We do what
the pseudo-code means: a neighbour's g (and implicitly its parent) is updated, and it is pushed
with a new key, only when its g strictly improves; closed nodes are final (never reopened).
"""
from __future__ import annotations

import heapq
import math
import threading
import time
from array import array
from dataclasses import dataclass, field
from typing import Callable, MutableSequence, Sequence

import numpy as np

__all__ = [
    "ALGORITHMS",
    "HEURISTICS",
    "TARGETS",
    "STOP_RULES",
    "KeyRule",
    "SearchGrid",
    "SearchResult",
    "path_length_cells",
    "search",
]

ALGORITHMS: tuple[str, ...] = ("astar", "bidirectional", "optimized")
HEURISTICS: tuple[str, ...] = ("exp", "weighted", "normalized_exp", "none", "plain", "euclidean")
TARGETS: tuple[str, ...] = ("current", "end")
STOP_RULES: tuple[str, ...] = ("paper", "exact")

SQRT2 = math.sqrt(2.0)
_INF = math.inf
# exp(709.78) overflows a double; above this exponent the g term is far below one ulp.
_EXP_LIMIT = 700.0
# Heap entries are ints ``floor(key * _KEY_SCALE) << key_shift | index`` (see the module notes).
_KEY_SCALE = 2.0 ** 32
# g of a search root: the smallest positive double, so that a closed root (negated g) is
# negative like every other closed node, while root_g + cost == cost exactly.
_ROOT_G = 5e-324
# g buffers are Python lists (fast subscripts) up to this many padded cells (a 2000 x 2000
# map), array('d') above it (no per-element GC traversal, no float object per touched cell).
_LIST_MAX = 1 << 22

# The 8 moves (d_row, d_col); bit k of a cell's move byte says move k is legal from it.
_MOVES: tuple[tuple[int, int], ...] = (
    (-1, 0), (1, 0), (0, -1), (0, 1),  # straight, cost 1
    (-1, -1), (-1, 1), (1, -1), (1, 1),  # diagonal, cost sqrt(2)
)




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


# --------------------------------------------------------------------------------------------
# Keys (heuristic weighting)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class KeyRule:
    """Priority key of an open node from its cost-so-far ``g`` and heuristic ``h`` (both cells).

    Two families share one search loop:

    * linear (``kind='linear'``): ``key = f = g + weight * h``.  ``heuristic='none'``/``'plain'``
      is weight 1 (admissible and consistent: A* is optimal).  ``heuristic='weighted'`` uses a
      constant ``weight = w``; for unidirectional A* (front-to-end) with this consistent
      Euclidean h, weighted A* without re-expansions returns a path of length <= w * optimal
      (w >= 1).  No such bound is claimed for the bidirectional algorithms with the paper stop
      rule (the first meeting node need not lie on a w-bounded path).
    * exponential (``kind='exp'``): ``f = g + h * exp(h * scale)``.  ``heuristic='exp'`` is the
      paper's eq. 9-10 (scale 1).  ``heuristic='normalized_exp'`` uses scale = 1 / h0 with
      h0 = start-goal Euclidean distance, so the weight exp(h / h0) is e at the start's
      distance and tends to 1 near the target.  It is NOT bounded in general: nodes farther than
      h0 from their target get weights above e (up to exp(diagonal / h0)), and there are no
      re-expansions, so no suboptimality bound is claimed; in practice it is much closer to
      optimal than ``exp``, whose weight e^h makes the search greedy best-first for h >~ 5.

    Finite, order-preserving keys for the exponential family: e^h overflows a double for
    h > 709 (a 20000-cell corridor has h up to 2e4), so the stored key is ``log f`` -- log is
    strictly increasing, so the heap order is the order of f.  It is computed as
    ``log(g + h * exp(h * scale))`` while the exponent is below 700, and as
    ``h * scale + log(h)`` above, which is the same number in double precision (the omitted
    ``log1p(g * exp(-h * scale) / h)`` is < 1e-290 for any g on a real map).  ``g = 0`` and
    ``h = 0`` (only a search root can have g = 0) gives ``f = 0`` and key ``-inf``; ``h = 0``
    alone gives ``log g``.  Resolution: the key is a double near ``h``, so at h = 28300 nodes
    whose f differ by less than ~4e-12 relative tie -- they would tie in f as doubles as well.
    """

    kind: str  # 'linear' or 'exp'
    weight: float = 1.0  # linear: f = g + weight * h
    scale: float = 1.0  # exp: f = g + h * exp(scale * h)

    def key(self, g: float, h: float) -> float:
        """Heap key for cost-so-far ``g`` and heuristic ``h`` (cells); smaller = expanded first."""
        if self.kind == "linear":
            return g + self.weight * h
        e = h * self.scale
        if e < _EXP_LIMIT:
            x = g + h * math.exp(e)
            return math.log(x) if x > 0.0 else -_INF
        return e + math.log(h)

    def key_of_cost(self, f: float) -> float:
        """Map a plain cost value ``f`` (cells) into the key domain (identity or log)."""
        if self.kind == "linear":
            return f
        if f == _INF:
            return _INF
        return math.log(f) if f > 0.0 else -_INF

    @staticmethod
    def make(heuristic: str, weight: float = 1.0, h0: float = 1.0) -> "KeyRule":
        """Build the rule for a heuristic name; ``h0`` is the start-goal distance in cells."""
        if heuristic in ("none", "plain", "euclidean"):
            return KeyRule("linear", 1.0, 1.0)
        if heuristic == "weighted":
            return KeyRule("linear", float(weight), 1.0)
        if heuristic == "exp":
            return KeyRule("exp", 1.0, 1.0)
        if heuristic == "normalized_exp":
            return KeyRule("exp", 1.0, 1.0 / max(float(h0), 1e-12))
        raise ValueError(f"unknown heuristic {heuristic!r}; expected one of {HEURISTICS}")


# --------------------------------------------------------------------------------------------
# Reusable per-map search structure
# --------------------------------------------------------------------------------------------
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
                self._landmarks = self._landmarks + _select_landmarks(self, k,
                                                                      self._landmarks)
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


def _select_landmarks(sg: SearchGrid, k: int, have: tuple[array, ...]) -> tuple[array, ...]:
    """``k - len(have)`` more landmark distance tables (see :meth:`SearchGrid.landmark_distances`)."""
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


# --------------------------------------------------------------------------------------------
# Result
# --------------------------------------------------------------------------------------------
def _empty_path() -> np.ndarray:
    return np.zeros((0, 2), dtype=np.int64)


@dataclass
class SearchResult:
    """Outcome of :func:`search`.

    Attributes:
        status: 'ok', 'no_path', 'timeout', 'cancelled' or 'invalid_input'.
        path: int (N, 2) array of (row, col), start..goal inclusive; (0, 2) when no path.
        length_cells: path length in cells (sum of 1 / sqrt(2) steps); inf when no path.
        expanded: expansions (closed nodes) of both searches together; a node closed by both
            directions counts twice.
        expanded_forward, expanded_backward: per direction (backward is 0 for ``astar``).
        expanded_mask: bool (H, W), True where any search closed the cell.
        meeting_cell: (row, col) where the half-paths join (bidirectional), else None.
        message: human-readable detail.
        elapsed_s: wall time of the search in seconds.
    """

    status: str
    path: np.ndarray = field(default_factory=_empty_path)
    length_cells: float = _INF
    expanded: int = 0
    expanded_forward: int = 0
    expanded_backward: int = 0
    expanded_mask: np.ndarray | None = None
    meeting_cell: tuple[int, int] | None = None
    message: str = ""
    elapsed_s: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def path_length_cells(path: np.ndarray) -> float:
    """Length in cells of an (N, 2) cell path: sum of Euclidean step lengths (1 or sqrt(2))."""
    p = np.asarray(path, dtype=np.float64)
    if p.shape[0] < 2:
        return 0.0
    return float(np.hypot(*np.diff(p, axis=0).T).sum())


# --------------------------------------------------------------------------------------------
# Search
# --------------------------------------------------------------------------------------------
def _as_cell(x: object) -> tuple[int, int] | None:
    try:
        r, c = x  # type: ignore[misc]
        if isinstance(r, (bool, np.bool_)) or isinstance(c, (bool, np.bool_)):
            return None
        if int(r) != r or int(c) != c:
            return None
        return int(r), int(c)
    except (TypeError, ValueError):
        return None


def _cancel_fn(cancel: object) -> Callable[[], bool] | None:
    if cancel is None:
        return None
    if hasattr(cancel, "is_set"):
        return cancel.is_set  # threading.Event
    if callable(cancel):
        return cancel  # type: ignore[return-value]
    raise TypeError("cancel must be a callable returning bool or a threading.Event")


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


def search(
    sgrid: SearchGrid,
    start: tuple[int, int],
    goal: tuple[int, int],
    algorithm: str = "optimized",
    heuristic: str | None = None,
    weight: float = 1.0,
    target: str | None = None,
    stop_rule: str = "paper",
    time_limit_s: float | None = None,
    cancel: Callable[[], bool] | threading.Event | None = None,
    labels: np.ndarray | None = None,
    landmarks: int = 0,
) -> SearchResult:
    """Plan a cell path from ``start`` to ``goal`` (both (row, col)) on ``sgrid``.

    Args:
        sgrid: precomputed :class:`SearchGrid` of the map.
        start, goal: cells (row, col).  Outside the map or blocked -> status 'invalid_input'
            (the planner reports the specific reason before calling this).
        algorithm: 'astar', 'bidirectional' or 'optimized' (default, the paper's).
        heuristic: key weighting, see :class:`KeyRule`: 'exp' (paper), 'weighted' (constant
            ``weight``), 'normalized_exp' (h0 = start-goal distance), 'none' (aliases 'plain',
            'euclidean': f = g + h).  None = the algorithm's default: 'exp' for optimized,
            'none' for astar and bidirectional.  An explicit value is honoured by every
            algorithm (e.g. astar + 'weighted' = weighted A*, astar + 'exp' = the paper's
            weighting in a unidirectional search).
        weight: w for heuristic='weighted' (>= 0; w >= 1 inflates).
        target: heuristic target of the bidirectional searches: 'current' = the opposite
            search's most recently expanded node (paper eq. 5/7), 'end' = T for forward and S
            for backward.  None = 'current' for optimized, 'end' for bidirectional.  astar
            always aims at the goal.
        stop_rule: 'paper' or 'exact' (see module docstring); ignored by astar, which stops when
            the goal is expanded.
        time_limit_s: wall-clock budget in seconds; checked before the first expansion and
            every 1024 expansions -> status 'timeout'.
        cancel: callable returning True, or a threading.Event, checked at the same points ->
            status 'cancelled'.
        labels: optional int (H, W) connected-component labels (0 = blocked); different labels
            of start and goal -> 'no_path' without searching.
        landmarks: 0 (default) = Euclidean heuristic; K > 0 = differential heuristic over K
            landmarks (see the module docstring; the first call on a ``sgrid`` pays for K
            Dijkstra passes over the map, later calls reuse them).

    Returns:
        :class:`SearchResult`.  start == goal returns a one-node path immediately.
    """
    t0 = time.perf_counter()

    def fail(status: str, message: str) -> SearchResult:
        return SearchResult(status=status, message=message,
                            expanded_mask=np.zeros((sgrid.height, sgrid.width), dtype=bool),
                            elapsed_s=time.perf_counter() - t0)

    # ---- parameters ----------------------------------------------------------------------
    if algorithm not in ALGORITHMS:
        return fail("invalid_input",
                    f"unknown algorithm {algorithm!r}; expected one of {ALGORITHMS}")
    if heuristic is None:
        heuristic = "exp" if algorithm == "optimized" else "none"
    if heuristic not in HEURISTICS:
        return fail("invalid_input",
                    f"unknown heuristic {heuristic!r}; expected one of {HEURISTICS}")
    if target is None:
        target = "current" if algorithm == "optimized" else "end"
    if target not in TARGETS:
        return fail("invalid_input", f"unknown target {target!r}; expected one of {TARGETS}")
    if stop_rule not in STOP_RULES:
        return fail("invalid_input",
                    f"unknown stop_rule {stop_rule!r}; expected one of {STOP_RULES}")
    try:
        weight = float(weight)
    except (TypeError, ValueError):
        return fail("invalid_input", f"weight must be a number, got {weight!r}")
    if not (math.isfinite(weight) and weight >= 0.0):
        return fail("invalid_input", f"weight must be finite and >= 0, got {weight}")
    if isinstance(landmarks, (bool, np.bool_)) or not isinstance(landmarks, (int, np.integer)) \
            or not 0 <= landmarks <= 64:
        return fail("invalid_input", f"landmarks must be an int in 0..64, got {landmarks!r}")
    try:
        cancel_fn = _cancel_fn(cancel)
    except TypeError as exc:
        return fail("invalid_input", str(exc))

    # ---- cells ---------------------------------------------------------------------------
    s_cell, t_cell = _as_cell(start), _as_cell(goal)
    for name, cell in (("start", s_cell), ("goal", t_cell)):
        raw = start if name == "start" else goal
        if cell is None:
            return fail("invalid_input", f"{name} must be a (row, col) pair of ints, got {raw!r}")
        r, c = cell
        if not (0 <= r < sgrid.height and 0 <= c < sgrid.width):
            return fail("invalid_input",
                        f"{name} {cell} is outside the {sgrid.height} x {sgrid.width} grid")
        if sgrid.blocked[r, c]:
            return fail("invalid_input", f"{name} {cell} is blocked")
    assert s_cell is not None and t_cell is not None
    if s_cell == t_cell:
        return SearchResult(status="ok", path=np.array([s_cell], dtype=np.int64), length_cells=0.0,
                            expanded_mask=np.zeros((sgrid.height, sgrid.width), dtype=bool),
                            meeting_cell=s_cell if algorithm != "astar" else None,
                            message="start == goal", elapsed_s=time.perf_counter() - t0)
    if labels is not None:
        lab = np.asarray(labels)
        if lab.shape != (sgrid.height, sgrid.width):
            return fail("invalid_input", f"labels shape {lab.shape} != grid shape "
                                         f"{(sgrid.height, sgrid.width)}")
        ls, lt = lab[s_cell], lab[t_cell]
        if ls != lt or ls == 0:
            return fail("no_path", "start and goal are in different connected components")

    h0 = math.hypot(s_cell[0] - t_cell[0], s_cell[1] - t_cell[1])
    rule = KeyRule.make(heuristic, weight, h0)
    deadline = None if time_limit_s is None else t0 + max(0.0, float(time_limit_s))
    bidir = algorithm != "astar"
    lm = sgrid.landmark_distances(landmarks) if landmarks else ()

    res = _run(sgrid, sgrid.index(*s_cell), sgrid.index(*t_cell), rule, bidir,
               current=bidir and target == "current",
               exact=bidir and stop_rule == "exact",
               deadline=deadline, cancel_fn=cancel_fn, lm=lm)
    res.elapsed_s = time.perf_counter() - t0
    return res


def _interrupted(total: int, deadline: float | None,
                 cancel_fn: Callable[[], bool] | None) -> tuple[str, str] | None:
    """(status, message) if the time budget is spent or cancellation was requested."""
    if deadline is not None and time.perf_counter() >= deadline:
        return "timeout", f"time limit reached after {total} expansions"
    if cancel_fn is not None and cancel_fn():
        return "cancelled", f"cancelled after {total} expansions"
    return None


def _lm_h(lm: Sequence[array], v: int, t: int, h: float) -> float:
    """max(h, max_L |d(L, v) - d(L, t)|): the differential heuristic on top of ``h``."""
    for d in lm:
        x = abs(d[v] - d[t])
        if x > h:
            h = x
    return h


def _run(sg: SearchGrid, s: int, t: int, rule: KeyRule, bidir: bool, current: bool,
         exact: bool, deadline: float | None,
         cancel_fn: Callable[[], bool] | None, lm: Sequence[array] = ()) -> SearchResult:
    """Allocate per-search state, run the A* or bidirectional loop, build the result."""
    g_f = sg._acquire()
    g_b = sg._acquire() if bidir else None
    rec_f, rec_b = _Closed(sg.size), _Closed(sg.size)
    heap_f: list[int] = []
    heap_b: list[int] = []
    finished = False
    try:
        if bidir:
            assert g_b is not None
            status, message, meet, n_f, n_b = _bidir_loop(
                sg, s, t, rule, current, exact, g_f, g_b, rec_f, rec_b, heap_f, heap_b,
                deadline, cancel_fn, lm)
        elif rule.kind == "linear" and not lm:
            status, message, n_f = _astar_euclid_loop(sg, s, t, rule.weight, g_f, rec_f,
                                                      heap_f, deadline, cancel_fn)
            meet, n_b = t, 0
        else:
            status, message, n_f = _astar_loop(sg, s, t, rule, g_f, rec_f, heap_f,
                                               deadline, cancel_fn, lm)
            meet, n_b = t, 0
        finished = True

        if status == "ok":
            fwd, diag_f = _walk_back(sg, g_f, meet, s)
            fwd.reverse()
            bwd, diag_b = _walk_back(sg, g_b, meet, t) if g_b is not None else ([meet], 0)
            nodes = fwd + bwd[1:]
            path = sg.cells_of(nodes)
            diag = diag_f + diag_b
            length = (len(nodes) - 1 - diag) + diag * SQRT2
            message = message or f"path of {len(path)} cells, length {length:.4f} cells"
            meeting_cell = sg.cell(meet) if bidir else None
        else:
            path, length, meeting_cell = _empty_path(), _INF, None

        padded = np.zeros(sg.size, dtype=bool)
        for rec in (rec_f, rec_b):
            if rec.done or rec.recent:
                padded[rec.indices()] = True
        mask = padded.reshape(sg.height + 2, sg.padded_width)[1:-1, 1:-1]  # a view, no copy
        return SearchResult(status=status, path=path, length_cells=length,
                            expanded=n_f + n_b, expanded_forward=n_f, expanded_backward=n_b,
                            expanded_mask=mask, meeting_cell=meeting_cell, message=message)
    finally:
        # Back to the pool, resetting only what this search wrote: every node with a finite g
        # was pushed, so it is closed (recorded) or still in the heap.  After an exception
        # (e.g. KeyboardInterrupt mid-loop) the buffers are simply dropped.
        if finished:
            for g, rec, heap in ((g_f, rec_f, heap_f), (g_b, rec_b, heap_b)):
                if g is not None:
                    sg._release(g, rec, heap, (s, t))


def _astar_euclid_loop(sg: SearchGrid, s: int, t: int, w: float, g: MutableSequence[float],
                       rec: "_Closed", heap: list, deadline: float | None,
                       cancel_fn: Callable[[], bool] | None) -> tuple[str, str, int]:
    """Unidirectional A* from flat index ``s`` to ``t`` with the linear key
    ``f = g + w * euclid(v, t)`` (cells; w = 1 is plain, optimal A*): the hot path of
    :func:`_astar_loop`, specialised for CPython (about 20 % less time per expansion, same
    expansions up to tie order).

    Same ``g`` / ``rec`` conventions as :func:`_astar_loop`.  Differences:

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
            stop = _interrupted(n, deadline, cancel_fn)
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


def _astar_loop(sg: SearchGrid, s: int, t: int, rule: KeyRule, g: MutableSequence[float],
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
    :func:`_lm_h` rather than inlining them as the bidirectional loop does.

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
            stop = _interrupted(n, deadline, cancel_fn)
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
                    h = _lm_h(lm, v, t, h)
                heappush(heap, floor(key(ng, h) * Q) << shift | v)
    return "no_path", "search space exhausted", n


def _bidir_loop(sg: SearchGrid, s: int, t: int, rule: KeyRule, current: bool, exact: bool,
                g_f: MutableSequence[float], g_b: MutableSequence[float],
                rec_f: "_Closed", rec_b: "_Closed", heap_f: list[int], heap_b: list[int],
                deadline: float | None, cancel_fn: Callable[[], bool] | None,
                lm: Sequence[array] = (),
                ) -> tuple[str, str, int, int, int]:
    """Bidirectional search (Algorithm 1): forward from ``s``, backward from ``t``, in turn.

    Same state conventions as :func:`_astar_loop`, once per direction (a node is closed by a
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
            stop = _interrupted(total, deadline, cancel_fn)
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
