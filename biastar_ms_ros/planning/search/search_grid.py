"""The per-map search structure: padded flat cell indices, legal-move bytes, the movement
table and the per-cell cost of the compiled loops, and their pooled, reusable buffers.

Cells are ``(row, col)`` of a boolean ``blocked`` grid (H, W); flat indices address the grid
PADDED with a one-cell blocked border, so the loops never check bounds.  The movement rule is
:data:`biastar_ms_ros.planning.grid.MOVES` (8-connected, 1 and sqrt 2, no corner cutting): bit
k of a cell's move byte says move k is legal from it.

Optional traversal cost: ``cost`` (H, W) of multipliers m >= 1; the cost of a move u -> v is
``step * (m[u] + m[v]) / 2`` (step = 1 or sqrt 2, in cells), symmetric, so the backward search
sees the same edges.  Without it every move costs its step length.  The multipliers are kept
coded (:class:`~..multipliers.Coded`: 1 byte per padded cell into a 256-entry float64 table,
the same float64 values bit for bit) when the free cells hold at most 256 distinct values (a
costmap always does), else as float64 (8 bytes per padded cell); the loops read them through
:func:`~..multipliers.mult_at`.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ..grid import MOVES
from ..multipliers import (TABLE_SIZE, Coded, check_coded, encode, fill_border, is_coded,
                           mult_at)
from ..pages import lazy_zeros
from .heap import new_heap

__all__ = ["SearchGrid", "Workspace", "check_mult", "keep_masks", "walk_back"]

# g of a search root: the smallest positive double, so that a closed root (negated g) is
# negative like every other closed node, while root_g + cost == cost exactly.
_ROOT_G = 5e-324
# Flat indices are int32 in the heaps and closed lists.
_MAX_SIZE = 2 ** 31 - 1
# Pooled workspaces kept per SearchGrid (8 bytes per padded cell each; a bidirectional search
# takes two).
_POOL_MAX = 2
# On a grid of at least _BIG_GRID padded cells (g of 32 MiB and more: numpy's zeros are then
# always fresh mmap'd zero pages) a workspace whose search touched more than
# _POOL_TOUCHED_MAX cells (closed + open) is dropped instead of pooled: its g pages go back
# to the OS and the next search faults in only the pages it touches.  Pooled, the resident
# g would grow to the union of every region the searches ever touched (the node on a
# 4000 x 4000 map: +220 MiB over 10 long plans).  Costs the page faults again (~0.1-0.2 us
# per 512 cells touched), less than the reset it replaces.
_BIG_GRID = 1 << 22
_POOL_TOUCHED_MAX = 1 << 10

# The 8 moves (d_row, d_col) in the order of grid.MOVES.
_MOVES: tuple[tuple[int, int], ...] = tuple((dr, dc) for dr, dc, _cost in MOVES)
# _BIT[dr + 1, dc + 1]: the move-byte bit of move (dr, dc) (0 at the centre, no move).
_BIT = np.zeros((3, 3), dtype=np.uint8)
for _k, (_dr, _dc) in enumerate(_MOVES):
    _BIT[_dr + 1, _dc + 1] = 1 << _k


def keep_masks() -> np.ndarray:
    """``KEEP[k, b]`` (uint8 (8, 256)): the moves of a node v worth relaxing when v got its g from parent u by
    move k and u's legal-move byte is b (bit j = move j of v is kept).

    Dropped are the moves from v to u itself and to every cell w that u reaches by ONE legal
    move.  Once u is expanded, such a w is closed (the relaxation test fails on a closed node
    anyway) or has g(w) <= g(u) + c(u, w): u relaxed it, or u skipped it because u's own
    parent p had already given it g(w) <= g(p) + c(p, w) < g(u) + c(u, w) (induction over
    the expansion order).  A single move is shorter than two by at least 2 - sqrt(2) ~ 0.59
    cells (c(u, w) <= c(u, v) + c(v, w) - 0.59 for any moves), so g(v) + c(v, w) > g(w): the
    relaxation v -> w can never succeed, whatever the key.  Skipping it changes nothing but
    the time (on the Moving AI maps about half of the neighbour tests).

    The argument is about g only, so it holds for every key rule, heuristic target and stop
    rule (a skipped relaxation is one that would have failed); every loop uses it, except on
    a cost grid (multipliers: a single move need not be cheaper than two).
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
        out.append(row)
    return np.array(out, dtype=np.uint8)



KEEP: np.ndarray = keep_masks()
#: Every move kept (no pruning): the table used on cost grids.
KEEP_ALL: np.ndarray = np.full((8, 256), 255, dtype=np.uint8)


class Workspace:
    """Per-search state of one search side, reused across searches on one map.

    ``g`` float64 (size,): cost-so-far, 0 = not reached, NEGATED once closed (closed nodes
    are final; a root starts at ``_ROOT_G``).  ``hk``, ``hp``, ``hg``: the open list (see
    :mod:`.heap`), or, when ``flat`` is set (the plain A* loop, search()'s bidirectional
    loop), ``hx`` and ``pos``: the indexed pair heap of :func:`~.heap.flat_sift_up`
    (``pos`` int32 (size,), 0 = not in the heap, made by the first flat start); ``closed``
    int32: closed nodes in expansion order.  The heap and closed arrays grow on demand
    (doubling) and keep their size for the next search.  :meth:`reset` puts every
    written g back to 0 in O(nodes touched).  0, not +inf, marks "not reached" so that a
    fresh buffer is calloc'd zero pages: only the pages a search touches take memory.
    """

    __slots__ = ("g", "hk", "hp", "hg", "hx", "pos", "flat", "indexed", "closed", "size", "nc",
                 "n", "checked", "state")

    def __init__(self, size: int) -> None:
        self.g = lazy_zeros(size, np.float64)  # normal pages: resident where written
        self.hk, self.hp, self.hg = new_heap(1024)
        self.hx = np.empty(2 * 1024, dtype=np.float64)
        self.pos: np.ndarray | None = None  # hx's slot + 1 per node, made by a flat start
        self.flat = False  # the open list is hx / pos (the flat loops), not hk / hp / hg
        self.indexed = False  # the open list is hk / hp with the index pos (bidirectional)
        self.closed = np.empty(1024, dtype=np.int32)
        self.size = 0  # heap entries
        self.nc = 0  # closed nodes
        self.n = 0  # expansions
        self.checked = False  # arrays validated for the kernels since the last change
        self.state = np.zeros(3, dtype=np.int64)  # the plain loop's [size, nc, n] in and out

    def start(self, root: int, flat: bool = False, indexed: bool = False) -> None:
        """Open ``root`` (flat index) as the only entry (key 0, every move kept): in the pair
        heap ``hx`` / ``pos`` when ``flat``, in ``hk`` / ``hp`` with the index ``pos`` when
        ``indexed`` (the bidirectional loop), else in ``hk`` / ``hp`` / ``hg``."""
        self.g[root] = _ROOT_G
        self.flat = flat
        self.indexed = indexed and not flat
        if flat or indexed:
            if self.pos is None:  # zero pages: only the ones a search touches take memory
                self.pos = lazy_zeros(len(self.g), np.int32)
                self.checked = False
            self.pos[root] = 1
        if flat:
            self.hx[0], self.hx[1] = 0.0, float(root << 8 | 255)
        else:
            self.hk[0], self.hp[0], self.hg[0] = 0.0, root << 8 | 255, _ROOT_G
        self.size, self.nc, self.n = 1, 0, 0

    def grow(self) -> None:
        """Double the heap in use when fewer than 8 free slots remain, the closed list when
        full."""
        if self.flat and self.size + 8 > len(self.hx) // 2:
            b = np.empty(2 * len(self.hx), dtype=np.float64)
            b[:2 * self.size] = self.hx[:2 * self.size]
            self.hx = b
        if not self.flat and self.size + 8 > len(self.hk):
            cap = 2 * len(self.hk)
            for name in ("hk", "hp", "hg"):
                a = getattr(self, name)
                b = np.empty(cap, dtype=a.dtype)
                b[:self.size] = a[:self.size]
                setattr(self, name, b)
        if self.nc >= len(self.closed):
            b = np.empty(2 * len(self.closed), dtype=np.int32)
            b[:self.nc] = self.closed[:self.nc]
            self.closed = b
        self.checked = False

    def closed_indices(self) -> np.ndarray:
        """int32 flat indices closed so far, in order (a view: do not modify)."""
        return self.closed[:self.nc]

    def reset(self) -> None:
        """0 at every node this search wrote (closed or in the heap); every node with a
        finite g was pushed, so it is in one of the two lists."""
        if self.flat:  # the pair heap: payloads at the odd places of hx
            _reset_g(self.g, self.pos, self.closed, self.nc, self.hx[1::2], self.size)
        else:
            _reset_g(self.g, self.pos if self.indexed else _NO_POS, self.closed, self.nc,
                     self.hp, self.size)
        self.size = self.nc = self.n = 0
        self.flat = self.indexed = False


class SearchGrid:
    """Per-map precomputation for :func:`~biastar_ms_ros.planning.search.search` (build once,
    reuse for many queries).

    Attributes:
        height, width: map size in cells.
        padded_width: ``width + 2``; flat index of cell (row, col) is
            ``(row + 1) * padded_width + (col + 1)``.
        size: number of padded cells ``(height + 2) * (width + 2)`` (< 2^31).
        blocked: read-only bool (H, W) copy of the input mask (a read-only view of it with
            ``share_blocked``, see :meth:`from_blocked`).
        bits: uint8 (size,): bit k set = move k of grid.MOVES legal from that cell.
        offsets, d_rows, d_cols: int64 (8,): flat index delta, row and column step of each move.
        steps: float64 (8,): step length of each move (1 or sqrt 2 cells).
        keep_table: uint8 (8, 256): the parent-move pruning table (:func:`keep_masks`;
            :data:`KEEP_ALL` on a cost grid).
        cost: the multipliers as stage 2 reads them, read-only, 1.0 on blocked cells: a
            :class:`~..multipliers.Coded` of uint8 (H, W) codes (a view of ``mult``'s) and
            its table, or a float64 (H, W) view of ``mult``; None without a cost grid (every
            move costs its step).
        mult: the padded multipliers the loops read (:func:`~..multipliers.mult_at`): a
            :class:`~..multipliers.Coded` of uint8 (size,) codes, or float64 (size,); a
            coded dummy of one cell when ``cost`` is None (never read then).
        max_mult: the largest multiplier of a free cell, 1.0 without a cost grid.
        landmarks: the differential heuristic's tables, None until
            :func:`~.landmarks.landmark_distances` sets them up (that module owns them).
        coarse: the passable blocks of ``distance='coarse'``, None until
            :func:`~.coarse.coarse_table` makes them (that module owns them).

    Thread safety: read-only during searches except for a small pool of
    :class:`Workspace` buffers taken and returned through atomic list operations; concurrent
    searches on one instance are safe (each takes its own).

    Recycling: ``SearchGrid(blocked, cost, reuse=old)`` overwrites the arrays of ``old`` (a
    grid of the same shape) instead of allocating (the blocked copy, the move bytes, the
    multipliers when both have them in the same layout, the pooled workspaces).  The caller guarantees that
    no search runs on ``old`` then or later; ``old`` is marked retired and a search started
    on it raises RuntimeError.
    """

    __slots__ = ("height", "width", "padded_width", "size", "blocked", "bits", "offsets",
                 "d_rows", "d_cols", "steps", "keep_table", "cost", "mult", "max_mult",
                 "_pool", "landmarks", "_retired", "_owns_blocked", "plain_args", "coarse")

    def __init__(self, blocked: np.ndarray, cost: "np.ndarray | Coded | None" = None,
                 reuse: "SearchGrid | None" = None, *, coded: bool = True,
                 share_blocked: bool = False) -> None:
        blocked = np.asarray(blocked)
        if blocked.ndim != 2 or blocked.shape[0] < 1 or blocked.shape[1] < 1:
            raise ValueError(f"blocked must be a non-empty 2-D array, got shape {blocked.shape}")
        h, w = blocked.shape
        if (h + 2) * (w + 2) > _MAX_SIZE:
            raise ValueError(f"grid of {h} x {w} cells is too large for the search "
                             f"(at most {_MAX_SIZE} padded cells)")
        if reuse is not None and (reuse.height, reuse.width) != (h, w):
            reuse = None  # another shape: nothing to recycle
        if reuse is not None:
            reuse._retired = True  # its arrays are overwritten from here on
        shared = share_blocked and blocked.dtype == np.bool_ and blocked.flags.c_contiguous
        if shared:
            b = blocked.view()  # a read-only view of the caller's mask (1 B per cell saved)
            b.setflags(write=False)
        elif reuse is not None and reuse._owns_blocked:
            b = reuse.blocked
            b.setflags(write=True)  # owned by ``reuse`` (a copy made by a constructor)
            np.copyto(b, blocked, casting="unsafe")
            b.setflags(write=False)
        else:
            b = np.array(blocked, dtype=np.bool_, copy=True, order="C")
            b.setflags(write=False)
        self._owns_blocked = not shared
        self._retired = False
        self.height = int(h)
        self.width = int(w)
        self.padded_width = wp = int(w + 2)
        self.size = int((h + 2) * (w + 2))
        self.blocked = b
        self.bits = self._move_bits(b, None if reuse is None else reuse.bits)
        self.d_rows = np.array([dr for dr, _dc in _MOVES], dtype=np.int64)
        self.d_cols = np.array([dc for _dr, dc in _MOVES], dtype=np.int64)
        self.offsets = self.d_rows * wp + self.d_cols
        self.steps = np.array([c for _dr, _dc, c in MOVES], dtype=np.float64)
        if cost is None:
            self.cost = None
            self.mult = Coded(np.zeros(1, dtype=np.uint8), np.ones(TABLE_SIZE))
            self.max_mult = 1.0
            self.keep_table = KEEP
        else:
            self.mult, self.cost, self.max_mult = _multipliers(b, cost, reuse, coded)
            self.keep_table = KEEP_ALL
        # workspaces of ``reuse``: the same size, every g back at 0 when released
        self._pool: list[Workspace] = [] if reuse is None else reuse._pool
        if reuse is not None:
            reuse._pool = []
        # The landmark tables of this grid: None until :mod:`.landmarks` sets them up (a
        # ``landmarks.LandmarkTables``, owned and filled by that module).
        self.landmarks: object | None = None
        # The plain A* call's grid arguments without landmarks (a tuple of the arrays above,
        # made by ``search()`` on first use; :func:`~.plain_call.plain_args`).
        self.plain_args: tuple | None = None
        # The coarse bound's passable blocks of this map: None until :mod:`.coarse` makes
        # them ((block size, int32 table), owned by that module).
        self.coarse: tuple | None = None

    @classmethod
    def from_blocked(cls, blocked: np.ndarray, cost: "np.ndarray | Coded | None" = None,
                     reuse: "SearchGrid | None" = None, *, coded: bool = True,
                     share_blocked: bool = False) -> "SearchGrid":
        """Build from a bool (H, W) array, True = not traversable, and optional traversal
        cost multipliers >= 1: a real (H, W) array, or a :class:`~..multipliers.Coded` of
        uint8 (H, W) codes and a float64 (256,) table with an entry 1.0 (a costmap's
        :attr:`~..costmap.CostLayers.coded`: no float grid is made).  A float grid is coded
        when its free cells hold at most 256 distinct values (1 B per padded cell instead
        of 8, the same values); ``coded=False`` keeps it float64.  ``reuse``: a grid no
        search uses any more, whose buffers are recycled (see the class notes).
        ``share_blocked``: keep a read-only view of ``blocked`` instead of a copy when it is
        a C-contiguous bool array (anything else is copied); the caller promises never to
        write it while this grid lives (the planner's preparation: its inflated mask)."""
        return cls(blocked, cost, reuse, coded=coded, share_blocked=share_blocked)

    @property
    def has_cost(self) -> bool:
        """Whether moves cost more than their step length (a cost grid was given)."""
        return self.cost is not None

    def multipliers_at(self, idxs: np.ndarray) -> np.ndarray:
        """float64 multipliers at flat padded indices ``idxs`` (1.0 without a cost grid)."""
        if not self.has_cost:
            return np.ones(np.shape(idxs))
        m = self.mult
        return m.table[m.codes[idxs]] if is_coded(m) else m[idxs]

    def multiplier_grid(self) -> np.ndarray | None:
        """A new float64 (H, W) array of the multipliers (1.0 on blocked cells), or None
        without a cost grid (8 B per cell: for inspection and tests, not the planner)."""
        c = self.cost
        if c is None:
            return None
        return c.table[c.codes] if is_coded(c) else np.array(c)

    @staticmethod
    def _move_bits(b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Legal-move byte per padded cell (0 on the border and on blocked cells); ``b`` a
        C-contiguous bool (H, W) array (see :func:`_move_bits_kernel`); ``out``: a uint8
        buffer of (H + 2) * (W + 2) elements to fill, else a new one."""
        h, w = b.shape
        bits = out if out is not None else np.empty((h + 2) * (w + 2), dtype=np.uint8)
        if bits.shape != ((h + 2) * (w + 2),) or bits.dtype != np.uint8 \
                or not bits.flags.c_contiguous:
            raise ValueError("move-byte buffer of the wrong size or type")
        _move_bits_kernel(b.view(np.uint8), _BIT, bits, np.empty((3, w + 2), dtype=np.uint8))
        return bits

    # -- index helpers -----------------------------------------------------------------------
    def index(self, row: int, col: int) -> int:
        """Flat padded index of in-map cell (row, col)."""
        return (row + 1) * self.padded_width + (col + 1)

    def cell(self, idx: int) -> tuple[int, int]:
        """Cell (row, col) of a flat padded index."""
        r, c = divmod(int(idx), self.padded_width)
        return r - 1, c - 1

    def cells_of(self, idxs) -> np.ndarray:
        """(N, 2) int64 array of (row, col) for flat padded indices."""
        a = np.ascontiguousarray(idxs, dtype=np.int64).reshape(-1)
        out = np.empty((a.size, 2), dtype=np.int64)
        _cells_kernel(a, self.padded_width, out)
        return out

    # -- workspace pool ------------------------------------------------------------------------
    def _acquire(self) -> Workspace:
        """A workspace with every g at 0 = not reached (from the pool, else new).  Raises
        RuntimeError on a retired grid (its buffers were recycled by a newer one)."""
        if self._retired:
            raise RuntimeError("this SearchGrid was recycled for another map (reuse=): "
                               "searching it would read that map")
        try:
            return self._pool.pop()
        except IndexError:
            return Workspace(self.size)

    def _release(self, ws: Workspace) -> None:
        """Reset what the search wrote and return ``ws`` to the pool (at most ``_POOL_MAX``
        kept; on a big grid a search that touched more than ``_POOL_TOUCHED_MAX`` cells
        drops its workspace instead, giving the memory back).  Cost O(nodes touched), not O(map)."""
        if len(self._pool) >= _POOL_MAX \
                or (self.size >= _BIG_GRID and ws.nc + ws.size > _POOL_TOUCHED_MAX):
            return  # dropped: nothing else holds its arrays
        ws.reset()
        self._pool.append(ws)


def _multipliers(b: np.ndarray, cost, reuse: "SearchGrid | None", coded: bool):
    """(mult, cost, max_mult) of :class:`SearchGrid` for the blocked copy ``b`` and the
    caller's ``cost`` (a real (H, W) array or a :class:`~..multipliers.Coded`); ``reuse``'s
    buffer is recycled when it holds the same layout.  Raises ValueError for a free cell
    whose multiplier is not finite or < 1, a cost grid of another shape, or a coded table
    without an entry 1.0."""
    h, w = b.shape
    old = None if reuse is None or reuse.cost is None else reuse.mult
    if is_coded(cost):
        check_coded(cost, b.shape)
        table = np.array(cost.table, dtype=np.float64)  # 2 KiB: the grid's own
        ones = np.flatnonzero(table == 1.0)
        if not len(ones):
            raise ValueError("coded multipliers: the table needs an entry 1.0 (the "
                             "multiplier of blocked cells)")
        out = old.codes.reshape(h + 2, w + 2) if is_coded(old) else \
            np.empty((h + 2, w + 2), dtype=np.uint8)
        used = np.zeros(TABLE_SIZE, dtype=np.bool_)
        _fill_codes(b, cost.codes, int(ones[0]), out, used)
        if not (table[used].min(initial=1.0) >= 1.0):  # unreachable: check_coded did
            raise ValueError("cost multipliers must be finite and >= 1 on free cells")
        return _coded_result(out, table, float(table[used].max(initial=1.0)))
    c = np.asarray(cost)
    if c.shape != b.shape or not np.issubdtype(c.dtype, np.number) \
            or np.issubdtype(c.dtype, np.complexfloating):
        raise ValueError(f"cost must be a real (H, W) = {b.shape} array of multipliers, "
                         f"got {c.dtype} {c.shape}")
    c = np.ascontiguousarray(c, dtype=np.float64)
    if coded:
        out = old.codes.reshape(h + 2, w + 2) if is_coded(old) else \
            np.empty((h + 2, w + 2), dtype=np.uint8)
        table = encode(c, b, out)  # ValueError for an invalid free cell
        if table is not None:
            return _coded_result(out, table, float(table.max()))
    m = old.reshape(h + 2, w + 2) if old is not None and not is_coded(old) else \
        np.empty((h + 2, w + 2), dtype=np.float64)
    if not _fill_multipliers(b, c, m):
        raise ValueError("cost multipliers must be finite and >= 1 on free cells")
    inner = m[1:-1, 1:-1]
    inner.setflags(write=False)
    return m.reshape(-1), inner, float(m.max())


def _coded_result(out: np.ndarray, table: np.ndarray, max_mult: float):
    """(mult, cost, max_mult) of a coded grid: the flat padded codes for the loops, a
    read-only inner (H, W) view of them and a read-only view of the table for stage 2."""
    inner = out[1:-1, 1:-1]
    inner.setflags(write=False)
    ro_table = table.view()
    ro_table.setflags(write=False)
    return Coded(out.reshape(-1), table), Coded(inner, ro_table), max_mult


def check_mult(sg: "SearchGrid") -> None:
    """The loops' contract on ``sg.mult`` (ValueError otherwise): C-contiguous 1-D uint8
    codes of ``sg.size`` cells (1 without a cost grid) and a C-contiguous float64 (256,)
    table, or C-contiguous float64 of ``sg.size`` cells."""
    m, n = sg.mult, sg.size if sg.has_cost else 1
    if is_coded(m):
        c, t = m.codes, m.table
        if c.dtype != np.uint8 or c.ndim != 1 or c.shape[0] != n or not c.flags.c_contiguous \
                or t.dtype != np.float64 or t.shape != (TABLE_SIZE,) or not t.flags.c_contiguous:
            raise ValueError(f"search multipliers: expected C-contiguous uint8 ({n},) codes "
                             f"and float64 ({TABLE_SIZE},) table, got {c.dtype} {c.shape}, "
                             f"{t.dtype} {t.shape}")
    elif m.dtype != np.float64 or m.ndim != 1 or m.shape[0] != sg.size or not sg.has_cost \
            or not m.flags.c_contiguous:
        raise ValueError(f"search multipliers: expected C-contiguous float64 ({sg.size},), "
                         f"got {m.dtype} {m.shape}")


@njit(cache=True, nogil=True)
def _fill_codes(blocked, codes, one, out, used):
    """Write the padded codes into ``out`` (uint8 (H + 2, W + 2)): ``codes[r, c]`` at free
    cells, ``one`` (a code whose table entry is 1.0) at blocked cells and on the border;
    ``used[k]`` set for every code of a free cell.  Contract (checked by the caller):
    ``blocked`` bool and ``codes`` uint8 of the same shape (H, W) (any strides), ``out`` of
    shape (H + 2, W + 2), ``used`` bool (256,)."""
    h, w = blocked.shape
    for c in range(w + 2):
        out[0, c] = one
        out[h + 1, c] = one
    for r in range(h):
        out[r + 1, 0] = one
        out[r + 1, w + 1] = one
        for c in range(w):
            if blocked[r, c]:
                out[r + 1, c + 1] = one
            else:
                k = codes[r, c]
                out[r + 1, c + 1] = k
                used[k] = True


@njit(cache=True, nogil=True)
def _move_bits_kernel(blocked, bit, bits, row_buf):
    """Write the legal-move byte of every padded cell into ``bits`` (uint8, size
    (H + 2) * (W + 2), flat padded index): the move (dr, dc) is legal from a cell when both
    cells are inside the map and free, and for a diagonal both side cells are free too (no
    corner cutting); its bit is ``bit[dr + 1, dc + 1]`` (uint8 (3, 3), 1 << k for move k,
    0 at the centre).  0 on the border and on blocked cells.

    Contract (checked by the caller, not here): ``blocked`` is a C-contiguous uint8 (H, W)
    array of 0 / 1 (a bool array's view) with H, W >= 1, ``bit`` uint8 (3, 3), ``bits`` has
    exactly (H + 2) * (W + 2) elements and ``row_buf`` is uint8 (3, W + 2) (scratch: three
    padded rows of free cells, 1 = free).  One pass over the map, no map-sized temporaries;
    the per-row loops are branch-free (vectorised).
    """
    h, w = blocked.shape
    wp = w + 2
    b00, b01, b02 = bit[0, 0], bit[0, 1], bit[0, 2]
    b10, b12 = bit[1, 0], bit[1, 2]
    b20, b21, b22 = bit[2, 0], bit[2, 1], bit[2, 2]
    for c in range(wp):
        bits[c] = 0
        bits[(h + 1) * wp + c] = 0
        row_buf[0, c] = 0
        row_buf[1, c] = 0
        row_buf[2, c] = 0
    first = blocked[0]
    inner = row_buf[1, 1:w + 1]
    for c in range(w):
        inner[c] = 1 - first[c]
    for r in range(h):
        up = row_buf[r % 3]  # row r - 1 (all 0 above the map)
        cur = row_buf[(r + 1) % 3]  # row r
        dn = row_buf[(r + 2) % 3]  # row r + 1 (all 0 below the map)
        if r + 1 < h:
            nxt = blocked[r + 1]
            dn_in = dn[1:w + 1]
            for c in range(w):
                dn_in[c] = 1 - nxt[c]
        else:
            for c in range(wp):
                dn[c] = 0
        base = (r + 1) * wp
        bits[base] = 0
        bits[base + w + 1] = 0
        out = bits[base + 1:base + w + 1]
        nw, n, ne = up[0:w], up[1:w + 1], up[2:w + 2]
        we, ce, e = cur[0:w], cur[1:w + 1], cur[2:w + 2]
        sw, s, se = dn[0:w], dn[1:w + 1], dn[2:w + 2]
        for c in range(w):  # 0 / 1 flags times the move bits, masked by the cell itself
            v = (n[c] * b01 | s[c] * b21 | we[c] * b10 | e[c] * b12
                 | (n[c] & we[c] & nw[c]) * b00 | (n[c] & e[c] & ne[c]) * b02
                 | (s[c] & we[c] & sw[c]) * b20 | (s[c] & e[c] & se[c]) * b22)
            out[c] = v * ce[c]


@njit(cache=True, nogil=True)
def _cells_kernel(a, wp, out):
    """``out[i]`` = (row, col) of flat padded index ``a[i]`` (padded width ``wp``); ``out``
    int64 (len(a), 2)."""
    for i in range(a.shape[0]):
        r = a[i] // wp
        out[i, 0] = r - 1
        out[i, 1] = a[i] - r * wp - 1


#: :func:`_reset_g`'s ``pos`` for a heap without one (the lazy heap).
_NO_POS = np.zeros(0, dtype=np.int32)


@njit(cache=True, nogil=True)
def _reset_g(g, pos, closed, nc, payloads, size):
    """0 in ``g`` at the ``nc`` closed nodes and at the nodes of the first ``size`` heap
    ``payloads`` (``node << 8 | keep``, int64 or as float64), and in ``pos`` at those
    entries' nodes unless ``pos`` is empty (closed nodes have ``pos`` 0 already).
    Contract (the Workspace's own arrays): nc <= len(closed), size <= len(payloads), every
    listed node < len(g) and, with ``pos``, < len(pos)."""
    for i in range(nc):
        g[closed[i]] = 0.0
    for i in range(size):
        v = np.int64(payloads[i]) >> 8
        g[v] = 0.0
        if pos.shape[0]:
            pos[v] = 0


@njit(cache=True, nogil=True)
def _fill_multipliers(blocked, cost, mult):
    """Write the padded multipliers into ``mult`` (float64 (H + 2, W + 2)): ``cost[r, c]`` at
    free cells, 1.0 at blocked cells and on the border.  Returns False (``mult`` partly
    written) as soon as a free cell's multiplier is not finite or < 1.

    Contract (checked by the caller): ``blocked`` bool and ``cost`` float64 C-contiguous of
    the same shape (H, W), ``mult`` of shape (H + 2, W + 2).
    """
    h, w = blocked.shape
    fill_border(mult, 1.0)
    for r in range(h):
        for c in range(w):
            if blocked[r, c]:
                mult[r + 1, c + 1] = 1.0
            else:
                m = cost[r, c]
                if not (m >= 1.0 and m < np.inf):  # False for NaN too
                    return False
                mult[r + 1, c + 1] = m
    return True


@njit(cache=True, nogil=True, inline="always")
def move_cost(steps, mult, has_cost, k, m_from, v):
    """Cost of move ``k`` into cell ``v`` from a cell of multiplier ``m_from``: the step
    length (1 or sqrt 2 cells), times the mean multiplier of the two cells on a cost grid
    (``(m_from + mult[v]) / 2``, in that order in every loop and in the walk-back, so that
    the bit-exact predecessor test holds; ``mult`` float64 or coded, read through
    :func:`~..multipliers.mult_at`).  ``mult`` is not read without a cost grid."""
    if has_cost:
        return steps[k] * (0.5 * (m_from + mult_at(mult, v)))
    return steps[k]


@njit(cache=True, nogil=True)
def walk_back(bits, offsets, steps, mult, has_cost, g, node, root, out):
    """Flat indices from ``node`` back to ``root`` (the root of the search that owns ``g``)
    written to ``out`` (capacity >= closed nodes + 2); returns (count, diagonal steps), or
    (-1, 0) if no predecessor is found (a broken g invariant).

    Closed nodes hold ``-g``.  From ``v`` we step to a closed neighbour ``w`` with
    ``cost - g[w] == g(v)``, i.e. ``g(w) + cost(w, v) == g(v)``: the node that last lowered
    ``g(v)`` satisfies it bit-exactly (closed nodes never change g; negation, the commutative
    addition and the symmetric cost are exact), and any other ``w`` that does is an equally
    cheap legal predecessor whose own g was set the same way.  g strictly decreases, so the
    walk ends at the root.  The previous step's move is tried first (paths mostly go on
    straight), then the moves in table order; a move's bit in v's byte must be set (a
    bit-exact g match alone could be a corner-cutting diagonal).
    """
    out[0] = node
    n = 1
    v = node
    gv = abs(g[node])
    diag = 0
    pk = -1
    while v != root:
        found = -1
        b = bits[v]
        if pk >= 0 and b & (1 << pk):
            w = v + offsets[pk]
            gw = g[w]
            cost = move_cost(steps, mult, has_cost, pk, mult_at(mult, w) if has_cost else 1.0, v)
            if gw < 0.0 and cost - gw == gv:
                found = pk
        if found < 0:
            for k in range(8):
                if b & (1 << k):
                    w = v + offsets[k]
                    gw = g[w]
                    cost = move_cost(steps, mult, has_cost, k, mult_at(mult, w) if has_cost else 1.0, v)
                    if gw < 0.0 and cost - gw == gv:
                        found = k
                        break
            if found < 0:
                return -1, 0
        pk = found
        w = v + offsets[found]
        if found >= 4:
            diag += 1
        v = w
        gv = -g[w]
        out[n] = v
        n += 1
    return n, diag
