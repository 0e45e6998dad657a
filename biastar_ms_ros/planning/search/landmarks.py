"""The differential ("landmark", ALT) heuristic: exact grid distances from K landmark cells,
``h(v, t) = max(euclid(v, t), max_L |d(L, v) - d(L, t)|)`` (cells, or cost units on a cost
grid).  Each term is a lower bound on the grid distance and consistent (triangle
inequality), so the maximum is admissible and consistent too.

This module owns the tables: :func:`landmark_distances` sets them up once per
:class:`~.search_grid.SearchGrid` (kept in its ``landmarks`` slot, a :class:`LandmarkTables`
this module fills; the search grid knows nothing else of them): one compiled Dijkstra per
landmark (plus one to seed the placement), 8 bytes per padded cell and landmark, capped at
:data:`LANDMARK_MEMORY_CAP_BYTES`.

The set-up is bounded by the plan's :class:`~biastar_ms_ros.planning.budget.Budget`: polled
inside every Dijkstra (the compiled loop returns every few thousand expansions,
:mod:`.chunks`) and between them; a spent budget raises
:class:`~biastar_ms_ros.planning.budget.PlanInterrupted` (stage ``landmark set-up``, detail
"N of K landmarks ready ...").  Interrupted, it keeps every landmark finished so far and the
next call resumes from there (the farthest-point placement depends only on the landmarks
before, so a resumed set-up is the same table as an uninterrupted one); the Dijkstra that
was cut short is kept too (``LandmarkTables.pending``: the bucket queue's workspace and
buckets, or the heap loop's workspace, heap and closed list on a cost grid with large
multipliers) and resumes where it stopped, so any time limit makes progress and no
expansion is done twice.

Borrowed tables (:func:`borrow_landmarks`): a search grid ``sg`` may use the tables of
another grid ``base`` of the same shape whose metric is a lower bound of its own: every cell
free in ``sg`` is free in ``base`` with a multiplier no larger (a costmap republished with
costs that only went up, new obstacles included).  Proof that the heuristic stays admissible
and consistent on ``sg``: every legal move of ``sg`` is a legal move of ``base`` (its cells
and, for a diagonal, its side cells are free there too) and costs at least as much, since
``step * (m'[u] + m'[v]) / 2 >= step * (m[u] + m[v]) / 2``; so ``d_base(x, y) <= d_sg(x, y)``
for all cells.  The costs are symmetric, so the triangle inequality in ``base`` gives
``|d_base(L, v) - d_base(L, t)| <= d_base(v, t) <= d_sg(v, t)`` (admissible), and for a move
u -> v of ``sg``, ``|d_base(L, u) - d_base(L, v)| <= d_base(u, v) <= c_sg(u, v)`` (consistent:
each term changes by at most the move's cost, and so does their maximum with the octile or
Euclidean term).  A landmark that cannot reach ``v`` in ``base`` (table 0) cannot reach it
in ``sg`` either, and cells connected in ``sg`` are connected in ``base``, so the zero terms
stay 0 on both ends.  Weighted A* without reopening therefore keeps its bound
(cost <= w x the optimum of ``sg``).  A grid whose costs went DOWN somewhere borrows from
the cell-wise minimum of both metrics instead (:func:`envelope`), whose tables are set up
once and then serve every later map above it.
"""
from __future__ import annotations

import math
import threading

import numpy as np
from numba import njit

from ..budget import UNLIMITED, Budget, PlanInterrupted
from ..labels import free_labels
from .astar import run_astar
from .chunks import CONTINUE, EXHAUSTED, GROW, run_chunked
from .keys import KIND_EXACT
from ..multipliers import is_coded, mult_at
from .search_grid import SearchGrid, move_cost

__all__ = ["LANDMARK_MEMORY_CAP_BYTES", "LandmarkTables", "STAGE", "borrow_landmarks",
           "envelope", "extend_landmarks", "landmark_distances", "landmark_source",
           "landmarks_memory_error", "landmarks_ready", "lower_bound_error"]

#: Largest landmark table a search grid builds: K x padded cells x 8 bytes.
LANDMARK_MEMORY_CAP_BYTES = 256 * 2 ** 20
#: The stage a stopped set-up names.
STAGE = "landmark set-up"


class LandmarkTables:
    """The landmark state of one search grid (its ``landmarks`` slot): ``rows`` the finished
    distance tables (float64 (done, size), final once written), ``table`` the buffer they
    are rows of, ``first`` the first landmark's flat index once the seed pass found it,
    ``pending`` a Dijkstra an interrupted set-up left to resume (a :class:`_DialRun` or a
    :class:`_HeapRun`), ``lock`` held by the thread that extends the set."""

    __slots__ = ("rows", "table", "first", "pending", "lock")

    def __init__(self) -> None:
        self.rows = np.zeros((0, 1), dtype=np.float64)
        self.table: np.ndarray | None = None
        self.first: int | None = None
        self.pending: _DialRun | _HeapRun | None = None
        self.lock = threading.Lock()


_SLOT_LOCK = threading.Lock()  # fills an empty ``landmarks`` slot once


class _Borrowed:
    """The ``landmarks`` slot of a grid that uses another grid's tables (``base``, whose
    metric is a lower bound of its own: :func:`borrow_landmarks`)."""

    __slots__ = ("base",)

    def __init__(self, base: SearchGrid) -> None:
        self.base = base


def landmark_source(sg: SearchGrid) -> SearchGrid:
    """The grid whose tables ``sg``'s landmark heuristic reads: ``sg`` itself, or the grid
    it borrows them from."""
    tables = sg.landmarks
    return tables.base if isinstance(tables, _Borrowed) else sg


def lower_bound_error(base: SearchGrid, sg: SearchGrid) -> str:
    """Why the metric of ``base`` is not a lower bound of that of ``sg`` (so its landmark
    tables would not be admissible there), or "": both of the same shape, both with a cost
    grid or both without, and every cell free in ``sg`` free in ``base`` with a multiplier
    no larger (see the module notes)."""
    if (base.height, base.width) != (sg.height, sg.width):
        return (f"the grids differ in shape: {base.height} x {base.width} and "
                f"{sg.height} x {sg.width}")
    if base.has_cost != sg.has_cost:
        return "one grid has a cost grid and the other has none"
    free = ~sg.blocked
    if np.any(free & base.blocked):
        return "a cell free here is blocked in the base grid"
    if sg.has_cost and np.any(free & _below(sg.cost, base.cost)):
        return "a free cell's multiplier is below the base grid's"
    return ""


def _below(a, b) -> np.ndarray:
    """bool (H, W): where the multiplier of cost grid ``a`` is below that of ``b`` (float
    (H, W) arrays or coded grids).  Two coded grids of one table are compared through the
    ranks of its values (uint8 per cell, no float64 grid)."""
    if is_coded(a) and is_coded(b) and np.array_equal(a.table, b.table):
        rank = np.unique(a.table, return_inverse=True)[1].astype(np.uint8)  # equal values: equal ranks
        return rank[a.codes] < rank[b.codes]
    return _cell_multipliers(a) < _cell_multipliers(b)


def _cell_multipliers(c) -> np.ndarray:
    """The float64 (H, W) multipliers of a cost grid (``SearchGrid.cost``; a new array when
    they are coded: ``table[codes]``, the same doubles the loops read)."""
    return c.table[c.codes] if is_coded(c) else np.asarray(c)


def borrow_landmarks(sg: SearchGrid, base: SearchGrid) -> str:
    """Make ``sg`` use the landmark tables of ``base`` (or of the grid ``base`` borrows
    from): finished, under way or not yet set up, they are set up on that grid and shared.
    Returns "" when done, else why not (:func:`lower_bound_error`, or ``sg`` has tables of
    its own).  The heuristic then stays admissible and consistent on ``sg`` (module
    notes)."""
    if sg.landmarks is not None:
        return "this grid has landmark tables of its own"
    src = landmark_source(base)
    problem = lower_bound_error(src, sg)
    if problem:
        return problem
    with _SLOT_LOCK:
        if sg.landmarks is not None:
            return "this grid has landmark tables of its own"
        sg.landmarks = _Borrowed(src)
    return ""


def envelope(a: SearchGrid, b: SearchGrid) -> SearchGrid:
    """A new grid whose metric is a lower bound of both ``a``'s and ``b``'s (same shape,
    both with a cost grid or both without): a cell is free where it is free in either, with
    the smaller of the multipliers it has where it is free."""
    if (a.height, a.width) != (b.height, b.width) or a.has_cost != b.has_cost:
        raise ValueError("envelope of grids of different shapes or kinds")
    blocked = a.blocked & b.blocked
    if not a.has_cost:
        return SearchGrid(blocked)
    cost = np.minimum(np.where(a.blocked, np.inf, _cell_multipliers(a.cost)),
                      np.where(b.blocked, np.inf, _cell_multipliers(b.cost)))
    cost[blocked] = 1.0
    return SearchGrid(blocked, cost=cost)


def _tables(sg: SearchGrid) -> LandmarkTables:
    """``sg``'s landmark state (of the grid it borrows from), created on first use."""
    sg = landmark_source(sg)
    tables = sg.landmarks
    if tables is None:
        with _SLOT_LOCK:
            if sg.landmarks is None:
                sg.landmarks = LandmarkTables()
            tables = sg.landmarks
    return tables


def landmarks_ready(sg: SearchGrid) -> int:
    """Landmarks of ``sg`` whose distance tables are finished (an interrupted set-up keeps
    them; borrowed ones count)."""
    tables = landmark_source(sg).landmarks
    return 0 if tables is None else len(tables.rows)


def landmark_distances(sg: SearchGrid, k: int, budget: Budget = UNLIMITED) -> np.ndarray:
    """Exact grid distances (cells, or cost units on a cost grid) from ``k`` landmark cells
    of ``sg``: float64 (k, size) indexed by flat padded index; 0.0 at cells the landmark
    cannot reach.  See :func:`extend_landmarks` for the placement.

    Computed the first time and cached; a later call with a larger ``k`` extends the set.
    Raises ValueError above the memory cap (:func:`landmarks_memory_error`, checked before
    any work), :class:`~biastar_ms_ros.planning.budget.PlanInterrupted` when ``budget`` is
    spent, also while another thread's set-up holds the table: the landmarks finished so
    far are kept and the next call resumes from them.  A grid that borrows its tables
    (:func:`borrow_landmarks`) gets (and sets up) those of the grid it borrows from.
    """
    sg = landmark_source(sg)
    k = int(k)
    problem = landmarks_memory_error(k, sg.size)
    if problem:
        raise ValueError(problem)
    tables = _tables(sg)
    if len(tables.rows) >= k:  # finished rows are final: no lock needed to read them
        return tables.rows[:k]
    _acquire_within(tables.lock, budget,
                    "while waiting for another search's set-up of this map")
    try:
        done = len(tables.rows)
        if done < k:
            table = tables.table
            if table is None or table.shape[0] < k:  # room for k rows (untouched: no RSS)
                table = np.empty((k, sg.size), dtype=np.float64)
                table[:done] = tables.rows
                tables.table = table
                tables.rows = table[:done]
            extend_landmarks(sg, tables, table[:k], budget)
        return tables.rows[:k]
    finally:
        tables.lock.release()


#: Longest wait (seconds) between two polls of the budget in :func:`_acquire_within`.
LOCK_POLL_S = 0.05


def _acquire_within(lock: threading.Lock, budget: Budget, detail: str) -> None:
    """Acquire ``lock`` (the caller releases it), polling ``budget`` every
    :data:`LOCK_POLL_S` while another thread holds it: a spent budget raises
    :class:`~biastar_ms_ros.planning.budget.PlanInterrupted` (``detail``), the lock not
    taken."""
    if lock.acquire(blocking=False):  # free: no poll (the holder's work polls its own)
        return
    while True:
        budget.check(STAGE, detail)
        wait = min(LOCK_POLL_S, budget.time_left())
        if lock.acquire(timeout=max(wait, 0.0)):
            return


def landmarks_memory_error(k: int, size: int) -> str:
    """Why ``k`` landmarks on a grid of ``size`` padded cells exceed the memory cap, or ""."""
    need = 8 * int(k) * int(size)
    if need <= LANDMARK_MEMORY_CAP_BYTES:
        return ""
    most = LANDMARK_MEMORY_CAP_BYTES // (8 * int(size))
    return (f"landmarks={k} need {need / 2 ** 20:.0f} MiB of distance tables on this map "
            f"({size} padded cells x 8 bytes each), above the cap of "
            f"{LANDMARK_MEMORY_CAP_BYTES // 2 ** 20} MiB: at most {most} landmarks here")


#: Bucket queue (Dial) for the set-up Dijkstras when a move costs at most this much (cells):
#: ceil(max cost) + 2 buckets; above it (a cost grid with large multipliers) the heap loop.
_DIAL_MAX_COST = 30.0


@njit(cache=True, nogil=True)
def dial_chunk(bits, offsets, steps, keep_table, mult, has_cost, g, bk, bkm, bn, state,
               stop_at):
    """Dijkstra from the root already in bucket 0 over everything reachable, with a bucket
    queue of width 1 cell: bucket b holds nodes with floor(g) == b (``bk[b % NB, :bn[b % NB]]``,
    their keep bytes in ``bkm``).  Every move costs >= 1, so no node of the current bucket
    can lower another one's g: a bucket's nodes are final in any order, and each g is the
    same minimum over the same closed neighbours as in a heap Dijkstra (bit-identical).
    A move costs < NB - 1, so the live buckets fit in the NB slots.

    ``state`` = [current bucket, expansions] in and out.  Returns CONTINUE (``stop_at``
    expansions reached), EXHAUSTED (done) or GROW (a bucket needs more room; nothing
    changed).  Indices are not checked: the caller validates the arrays.
    """
    nb = bk.shape[0]
    cap = bk.shape[1]
    b = state[0]
    n = state[1]
    code = CONTINUE
    while True:
        if n >= stop_at:
            break
        slot = b % nb
        if bn[slot] == 0:
            nxt = -1
            for j in range(1, nb):
                if bn[(b + j) % nb] > 0:
                    nxt = b + j
                    break
            if nxt < 0:
                code = EXHAUSTED
                break
            b = nxt
            continue
        full = False
        for j in range(nb):
            if bn[j] + 8 > cap:
                full = True
        if full:
            code = GROW
            break
        bn[slot] -= 1
        i = bn[slot]
        u = bk[slot, i]
        gu = g[u]
        if gu < 0.0:  # closed already (an older entry)
            continue
        g[u] = -gu
        n += 1
        bu = bits[u]
        m = bu & bkm[slot, i]
        mu = mult_at(mult, u) if has_cost else 1.0
        for k in range(8):
            if m & (1 << k):
                v = u + offsets[k]
                ng = gu + move_cost(steps, mult, has_cost, k, mu, v)
                gv = g[v]
                if gv == 0.0 or ng < gv:
                    g[v] = ng
                    s2 = np.int64(ng) % nb
                    bk[s2, bn[s2]] = v
                    bkm[s2, bn[s2]] = keep_table[k, bu]
                    bn[s2] += 1
    state[0] = b
    state[1] = n
    return code


class _DialRun:
    """One bucket-queue Dijkstra from ``source`` in workspace ``ws``, resumable: its whole
    state (g in ``ws``, the buckets ``box`` = [nodes, keep bytes], their fill ``bn``,
    ``state`` = [current bucket, expansions]) is kept between chunks, and between set-up
    calls when one was interrupted (``LandmarkTables.pending``)."""

    __slots__ = ("source", "ws", "nb", "box", "bn", "state")

    def __init__(self, sg: SearchGrid, ws, source: int, max_cost: float) -> None:
        if ws.g.shape != (sg.size,) or ws.g.dtype != np.float64 or sg.bits.shape != (sg.size,):
            raise ValueError("landmark set-up: arrays do not match the grid")
        self.source, self.ws = int(source), ws
        self.nb = nb = int(math.ceil(max_cost)) + 2
        self.box = [np.empty((nb, 4096), dtype=np.int32), np.empty((nb, 4096), dtype=np.uint8)]
        self.bn = np.zeros(nb, dtype=np.int64)
        ws.g[source] = 5e-324  # the search roots' g (see search_grid._ROOT_G)
        self.box[0][0, 0], self.box[1][0, 0], self.bn[0] = source, 255, 1
        self.state = np.zeros(2, dtype=np.int64)

    def run(self, sg: SearchGrid, budget: Budget) -> int:
        """Run :func:`dial_chunk` on from where it stopped; returns run_chunked's code (a
        spent ``budget`` raises, the run's state kept as it is)."""
        box, bn, state, ws = self.box, self.bn, self.state, self.ws

        def chunk(stop_at: int) -> int:
            return dial_chunk(sg.bits, sg.offsets, sg.steps, sg.keep_table, sg.mult,
                              sg.has_cost, ws.g, box[0], box[1], bn, state, int(stop_at))

        def grow() -> None:
            for i, a in enumerate(box):
                b = np.empty((self.nb, 2 * a.shape[1]), dtype=a.dtype)
                b[:, :a.shape[1]] = a
                box[i] = b

        try:
            return run_chunked(chunk, grow, lambda: int(state[1]), budget, STAGE)
        finally:
            ws.n = int(state[1])


class _HeapRun:
    """A heap-loop Dijkstra from ``source`` (:func:`~.astar.run_astar` without a target) that
    a spent budget stopped: its whole state is in workspace ``ws`` (g, heap, closed list,
    counts), so the next call resumes it (``run_astar(..., resume=True)``)."""

    __slots__ = ("source", "ws")

    def __init__(self, source: int, ws) -> None:
        self.source, self.ws = int(source), ws


def _drop(sg: SearchGrid, ws) -> None:
    """Reset a set-up workspace (the whole component may be touched: a full reset is the
    cheap one) and give it back to the pool."""
    ws.g.fill(0.0)
    ws.size = ws.nc = ws.n = 0
    sg._release(ws)


@njit(cache=True, nogil=True)
def absorb(g, source, row, nearest, in_largest, first):
    """Fold one finished Dijkstra (``g``: closed nodes negated) into the set-up, in one pass:
    ``row`` = its distances (0.0 where unreachable, at the source too), ``nearest`` = the
    distance to the nearest landmark so far (this one's distances if ``first``; +inf where
    unreachable), ``g`` back to 0 (not reached).  Returns the next landmark: the first cell of the
    largest component with the largest finite ``nearest`` (0 if there is none)."""
    best = -1.0
    best_i = 0
    for i in range(g.shape[0]):
        gi = g[i]
        d = -gi if gi < 0.0 else np.inf
        if i == source:
            d = 0.0
        row[i] = d if d != np.inf else 0.0
        ne = d if first else min(nearest[i], d)
        nearest[i] = ne
        if in_largest[i] and ne != np.inf and ne > best:
            best = ne
            best_i = i
        g[i] = 0.0
    return best_i


def _distances(sg: SearchGrid, source: int, budget: Budget, tables: LandmarkTables,
               row: np.ndarray, nearest: np.ndarray, in_largest: np.ndarray,
               first: bool) -> int:
    """Exact distances from flat index ``source`` (compiled Dijkstra: a bucket queue, or the
    heap loop on a cost grid with large multipliers) folded into ``row`` / ``nearest`` by
    :func:`absorb`; returns the next landmark's index.  A spent ``budget`` raises
    :class:`~biastar_ms_ros.planning.budget.PlanInterrupted`; the run is then kept in
    ``tables.pending`` (the caller holds ``tables.lock``)."""
    max_cost = math.sqrt(2.0) * sg.max_mult
    if not (0 <= source < sg.size and sg.bits[source]):
        raise ValueError(f"landmark index {source} is not a cell with a legal move")
    for a, dtype in ((row, np.float64), (nearest, np.float64), (in_largest, np.bool_)):
        if a.shape != (sg.size,) or a.dtype != dtype or not a.flags.c_contiguous:
            raise ValueError("landmark set-up: arrays do not match the grid")
    # A Dijkstra of this source interrupted by an earlier call resumes; any other is dropped.
    use_dial = max_cost <= _DIAL_MAX_COST
    run, tables.pending = tables.pending, None
    if run is not None and (run.source != source or isinstance(run, _DialRun) != use_dial):
        _drop(sg, run.ws)
        run = None
    ws = sg._acquire() if run is None else run.ws
    kept = False
    try:
        if use_dial:
            dial = run or _DialRun(sg, ws, source, max_cost)
            try:
                code = dial.run(sg, budget)
            except PlanInterrupted:
                tables.pending, kept = dial, True  # resumed by the next call
                raise
        else:
            try:
                code = run_astar(sg, ws, source, -1, KIND_EXACT, 0.0, 1.0,
                                 np.zeros((0, 1), dtype=np.float64), budget, stage=STAGE,
                                 resume=run is not None)
            except PlanInterrupted:
                tables.pending, kept = _HeapRun(source, ws), True  # resumed by the next call
                raise
        if code != EXHAUSTED:  # pragma: no cover - run_chunked grows and resumes
            raise RuntimeError("landmark set-up did not finish")
        nxt = int(absorb(ws.g, int(source), row, nearest, in_largest, bool(first)))
        ws.size = ws.nc = ws.n = 0
        sg._release(ws)  # absorb put every g back to 0
        kept = True
        return nxt
    finally:
        if not kept:
            _drop(sg, ws)


def extend_landmarks(sg: SearchGrid, tables: LandmarkTables, table: np.ndarray,
                     budget: Budget = UNLIMITED) -> None:
    """Fill the rows of ``table`` (float64 (K, size), C-contiguous) after the
    ``len(tables.rows)`` finished ones with the distances of the next landmarks, 0.0 where a
    landmark cannot reach; each finished row is published at once (``tables.rows``, final),
    and ``tables.first`` once the seed pass found the first landmark.  The caller holds
    ``tables.lock``.

    Placement: farthest-point selection inside the largest connected component of the
    movement graph (the first landmark is the cell farthest from the component's first cell
    in flat order, each next one maximises the distance to the nearest chosen one; the
    first of equal candidates in flat order), so in other components the differential term
    is 0 and the heuristic is plain Euclidean there.  A spent ``budget`` raises
    :class:`~biastar_ms_ros.planning.budget.PlanInterrupted` (stage :data:`STAGE`, detail
    "N of K landmarks ready ..."); a later call resumes from the published state and gives
    the same table.
    """
    k = table.shape[0] if table.ndim == 2 else -1
    done = len(tables.rows)
    if k < 0 or table.shape[1] != sg.size or table.dtype != np.float64 \
            or not table.flags.c_contiguous or not 0 <= done <= k:
        raise ValueError("landmark table of the wrong shape")
    if done == k:
        return
    isolated = sg.bits == 0  # cells with no legal move: not nodes of the movement graph
    if isolated.all():
        table[done:] = 0.0
        tables.rows = table
        return
    # Components of the movement graph = 4-connected components of the other cells (a
    # diagonal move needs both side cells free, so it never joins two 4-components).
    labels = free_labels(isolated.reshape(sg.height + 2, sg.padded_width)).reshape(-1)
    counts = np.bincount(labels)
    counts[0] = 0
    in_largest = np.ascontiguousarray(labels == int(counts.argmax()))
    nearest = np.empty(sg.size, dtype=np.float64)
    i = done
    try:
        if done:  # resume: the nearest-landmark distance of the finished ones
            np.min(table[:done], axis=0, out=nearest)
            nxt = int(np.where(in_largest & np.isfinite(nearest), nearest, -1.0).argmax())
        elif tables.first is not None:  # resume after the seed pass
            nxt = int(tables.first)
        else:  # seed: farthest from the largest component's first cell
            scratch = np.empty(sg.size, dtype=np.float64)
            nxt = _distances(sg, int(np.flatnonzero(in_largest)[0]), budget, tables, scratch,
                             nearest, in_largest, True)
            tables.first = nxt
        for i in range(done, k):
            budget.check(STAGE)  # between Dijkstras too
            nxt = _distances(sg, nxt, budget, tables, table[i], nearest, in_largest, i == 0)
            tables.rows = table[:i + 1]
    except PlanInterrupted as exc:
        raise PlanInterrupted(exc.status, STAGE,
                              f"{i} of {k} landmarks ready (kept: the next plan on this map "
                              "resumes there)") from None
