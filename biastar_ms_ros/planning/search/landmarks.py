"""The differential ("landmark", ALT) heuristic: exact grid distances from K landmark cells,
``h(v, t) = max(euclid(v, t), max_L |d(L, v) - d(L, t)|)`` (cells, or cost units on a cost
grid).  Each term is a lower bound on the grid distance and consistent (triangle
inequality), so the maximum is admissible and consistent too.  Set up once per
:class:`~.search_grid.SearchGrid` (:meth:`~.search_grid.SearchGrid.landmark_distances`):
one compiled Dijkstra per landmark (plus one to seed the placement), 8 bytes per padded
cell and landmark, capped at :data:`LANDMARK_MEMORY_CAP_BYTES`.

The set-up is bounded by the caller's deadline and cancel flag: polled inside every Dijkstra
(the compiled loop returns every few thousand expansions, :mod:`.budget`) and between them.
Interrupted, it keeps every landmark finished so far and the next call resumes from there
(the farthest-point placement depends only on the landmarks before, so a resumed set-up is
the same table as an uninterrupted one); the bucket-queue Dijkstra that was cut short is
kept too (its workspace and buckets, ``SearchGrid._lm_pending``) and resumes where it
stopped, so any time limit makes progress; the heap Dijkstra of a cost grid with large
multipliers starts over.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Callable

import numpy as np
from numba import njit

from ..labels import free_labels
from .budget import CONTINUE, EXHAUSTED, GROW, cancel_fn, interrupted, run_chunked
from .search_grid import move_cost

if TYPE_CHECKING:
    from .search_grid import SearchGrid

__all__ = ["LANDMARK_MEMORY_CAP_BYTES", "SetupInterrupted", "extend_landmarks",
           "landmarks_memory_error"]

#: Largest landmark table a search grid builds: K x padded cells x 8 bytes.
LANDMARK_MEMORY_CAP_BYTES = 256 * 2 ** 20


class SetupInterrupted(Exception):
    """The landmark set-up ran out of time or was cancelled (``status``: 'timeout' or
    'cancelled'); ``done``: the landmarks finished before it (kept: the next set-up resumes
    there)."""

    def __init__(self, status: str, message: str, done: int = 0,
                 first_landmark: int | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.done = int(done)
        self.first_landmark = first_landmark  # flat index, once the seed pass found it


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
        mu = mult[u] if has_cost else 1.0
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
    calls when one was interrupted (``SearchGrid._lm_pending``)."""

    __slots__ = ("source", "ws", "nb", "box", "bn", "state")

    def __init__(self, sg: "SearchGrid", ws, source: int, max_cost: float) -> None:
        if ws.g.shape != (sg.size,) or ws.g.dtype != np.float64 or sg.bits.shape != (sg.size,):
            raise ValueError("landmark set-up: arrays do not match the grid")
        self.source, self.ws = int(source), ws
        self.nb = nb = int(math.ceil(max_cost)) + 2
        self.box = [np.empty((nb, 4096), dtype=np.int32), np.empty((nb, 4096), dtype=np.uint8)]
        self.bn = np.zeros(nb, dtype=np.int64)
        ws.g[source] = 5e-324  # the search roots' g (see search_grid._ROOT_G)
        self.box[0][0, 0], self.box[1][0, 0], self.bn[0] = source, 255, 1
        self.state = np.zeros(2, dtype=np.int64)

    def run(self, sg: "SearchGrid", deadline: float | None,
            cancel: Callable[[], bool] | None) -> tuple[int, str, str]:
        """Run :func:`dial_chunk` on from where it stopped; returns run_chunked's
        (code, status, message)."""
        box, bn, state, ws = self.box, self.bn, self.state, self.ws

        def chunk(stop_at: int) -> int:
            return dial_chunk(sg.bits, sg.offsets, sg.steps, sg.keep_table, sg.mult,
                              sg.has_cost, ws.g, box[0], box[1], bn, state, int(stop_at))

        def grow() -> None:
            for i, a in enumerate(box):
                b = np.empty((self.nb, 2 * a.shape[1]), dtype=a.dtype)
                b[:, :a.shape[1]] = a
                box[i] = b

        code, status, message = run_chunked(chunk, grow, lambda: int(state[1]), deadline,
                                            cancel)
        ws.n = int(state[1])
        return code, status, message


def _drop(sg: "SearchGrid", ws) -> None:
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


def _distances(sg: "SearchGrid", source: int, deadline: float | None,
               cancel: Callable[[], bool] | None, row: np.ndarray, nearest: np.ndarray,
               in_largest: np.ndarray, first: bool) -> int:
    """Exact distances from flat index ``source`` (compiled Dijkstra: a bucket queue, or the
    heap loop on a cost grid with large multipliers) folded into ``row`` / ``nearest`` by
    :func:`absorb`; returns the next landmark's index."""
    from .astar import run_astar
    from .keys import KIND_EXACT
    max_cost = math.sqrt(2.0) * (float(sg.mult.max()) if sg.has_cost else 1.0)
    if not (0 <= source < sg.size and sg.bits[source]):
        raise ValueError(f"landmark index {source} is not a cell with a legal move")
    for a, dtype in ((row, np.float64), (nearest, np.float64), (in_largest, np.bool_)):
        if a.shape != (sg.size,) or a.dtype != dtype or not a.flags.c_contiguous:
            raise ValueError("landmark set-up: arrays do not match the grid")
    # A bucket-queue Dijkstra interrupted by an earlier call resumes; any other is dropped.
    dial, sg._lm_pending = sg._lm_pending, None
    if dial is not None and dial.source != source:
        _drop(sg, dial.ws)
        dial = None
    ws = sg._acquire() if dial is None else dial.ws
    kept = False
    try:
        if max_cost <= _DIAL_MAX_COST:
            dial = dial or _DialRun(sg, ws, source, max_cost)
            code, status, message = dial.run(sg, deadline, cancel)
        else:  # the heap loop restarts when interrupted
            code, status, message = run_astar(sg, ws, source, -1, KIND_EXACT, 0.0, 1.0,
                                              np.zeros((0, 1), dtype=np.float64), deadline,
                                              cancel)
        if code == CONTINUE:
            if dial is not None:  # kept for the next call (the caller holds _lm_lock)
                sg._lm_pending, kept = dial, True
            raise SetupInterrupted(status, f"landmark set-up: {message}")
        if code == GROW:  # pragma: no cover - run_chunked grows and resumes
            raise RuntimeError("landmark set-up did not finish")
        nxt = int(absorb(ws.g, int(source), row, nearest, in_largest, bool(first)))
        ws.size = ws.nc = ws.n = 0
        sg._release(ws)  # absorb put every g back to 0
        kept = True
        return nxt
    finally:
        if not kept:
            _drop(sg, ws)


def extend_landmarks(sg: "SearchGrid", table: np.ndarray, done: int,
                     deadline: float | None = None, cancel: object = None,
                     first_landmark: int | None = None) -> int | None:
    """Fill rows ``done ..`` of ``table`` (float64 (K, size), C-contiguous; rows ``< done``
    hold finished landmarks) with the distances of the next landmarks, 0.0 where a landmark
    cannot reach.

    Placement: farthest-point selection inside the largest connected component of the
    movement graph (the first landmark is the cell farthest from the component's first cell
    in flat order, each next one maximises the distance to the nearest chosen one; the
    first of equal candidates in flat order), so in other components the differential term
    is 0 and the heuristic is plain Euclidean there.  ``deadline`` (``time.perf_counter``
    seconds) and ``cancel`` stop it: :class:`SetupInterrupted` with ``done`` = the rows
    finished (final; a later call with that ``done`` resumes and gives the same table) and
    ``first_landmark`` = the first landmark's flat index once the seed pass found it (pass it
    back to skip that pass).  Returns the first landmark's flat index (None: no movement
    graph).
    """
    poll = cancel_fn(cancel)
    k = table.shape[0] if table.ndim == 2 else -1
    if k < 0 or table.shape[1] != sg.size or table.dtype != np.float64 \
            or not table.flags.c_contiguous or not 0 <= done <= k:
        raise ValueError("landmark table of the wrong shape")
    if done == k:
        return first_landmark
    isolated = sg.bits == 0  # cells with no legal move: not nodes of the movement graph
    if isolated.all():
        table[done:] = 0.0
        return None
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
        elif first_landmark is not None:  # resume after the seed pass
            nxt = int(first_landmark)
        else:  # seed: farthest from the largest component's first cell
            scratch = np.empty(sg.size, dtype=np.float64)
            nxt = _distances(sg, int(np.flatnonzero(in_largest)[0]), deadline, poll, scratch,
                             nearest, in_largest, True)
            first_landmark = nxt
        for i in range(done, k):
            if poll is not None or deadline is not None:  # between Dijkstras too
                stop = interrupted(0, deadline, poll)
                if stop:
                    raise SetupInterrupted(stop[0], f"landmark set-up: {stop[0]}")
            nxt = _distances(sg, nxt, deadline, poll, table[i], nearest, in_largest, i == 0)
    except SetupInterrupted as exc:
        what = "time limit reached" if exc.status == "timeout" else "cancelled"
        raise SetupInterrupted(exc.status, f"landmark set-up: {what} with {i} of {k} landmarks "
                               "ready (kept: the next plan on this map resumes there)",
                               done=i, first_landmark=first_landmark) from None
    return first_landmark
