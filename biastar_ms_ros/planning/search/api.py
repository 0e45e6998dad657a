"""The search stage's entry point: :func:`search` (validate the query, set up the landmarks
if asked, run one loop, rebuild the path) and its value, :class:`SearchResult`.  The
algorithms, keys and conventions are described in the package notes (:mod:`.`).
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..budget import UNLIMITED, Budget, PlanInterrupted
from ..grid import SQRT2
from .astar import LOWEST_BIT, check_workspace, plain_chunk
from .bidir_call import bidir_finish, bidir_first
from .bidirectional import flat_bidir_chunk
from .chunks import CONTINUE, EXHAUSTED, FIRST_CHUNK, FOUND, GROW, run_chunked
from .jps import run_jps
from .keys import DIST_EUCLIDEAN, DIST_OCTILE, KIND_EXACT, KeyRule
from .landmarks import landmark_distances
from .coarse import coarse_table
from .options import (ALGORITHMS, COARSE_ALGORITHMS, DISTANCES, HEURISTIC_ALIASES, HEURISTICS, MAX_LANDMARKS,
                      MAX_WEIGHT, STOP_RULES, TARGETS, UNIFORM_COST_ALGORITHMS, landmarks_error,
                      weight_error)
from ..multipliers import TABLE_SIZE, Coded
from ..pages import lazy_zeros
from .plain_call import kernel_mult, occupancy_first, plain_args, plain_finish, plain_first
from .search_grid import _BIG_GRID, _POOL_MAX, _POOL_TOUCHED_MAX, SearchGrid

__all__ = ["SearchResult", "search", "warm_up"]

_INF = math.inf


def _empty_path() -> np.ndarray:
    return np.zeros((0, 2), dtype=np.int64)


class _Message:
    """:attr:`SearchResult.message` (a data descriptor of the dataclass field, default ""):
    the text set, or a found path's ``(cells, length)`` pair stored by :func:`search`'s
    hot path and formatted on first read as "path of N cells, length L cells" (the same
    text as the general path's, not formatted when nobody reads it)."""

    __slots__ = ()

    def __get__(self, obj: "SearchResult | None", cls: type | None = None) -> str:
        if obj is None:
            return ""  # the field's default
        m = obj.__dict__["_message"]
        if type(m) is tuple:
            m = obj.__dict__["_message"] = _path_message(*m)
        return m

    def __set__(self, obj: "SearchResult", value: "str | tuple[int, float]") -> None:
        obj.__dict__["_message"] = value


def _path_message(cells: int, length: float) -> str:
    """The message of a found path of ``cells`` cells and ``length`` cells of length."""
    return f"path of {cells} cells, length {length:.4f} cells"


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
        expanded_mask: bool (H, W), True where any search closed the cell (a property: built
            on first read from the closed nodes the result keeps, O(map) then, not per search).
        meeting_cell: (row, col) where the half-paths join (bidirectional), else None.
        message: human-readable detail.
        elapsed_s: wall time of the search in seconds.
        cost: path cost: ``length_cells`` without a cost grid, else the sum of
            ``step * (m[u] + m[v]) / 2`` over the path's moves; inf when no path.
        interrupted: the budget's stop when status is 'timeout' or 'cancelled' (its stage is
            ``search`` or ``landmark set-up``; ``message`` is its text), else None.
        scanned: ``jps`` only (0 for the others): cell visits of its jump scans (its
            ``expanded`` counts the jump points closed, not the cells it looked at).
    """

    status: str
    path: np.ndarray = field(default_factory=_empty_path)
    length_cells: float = _INF
    expanded: int = 0
    expanded_forward: int = 0
    expanded_backward: int = 0
    _mask: "np.ndarray | _ClosedCells | None" = field(default=None, repr=False)
    meeting_cell: tuple[int, int] | None = None
    message: str = _Message()  # type: ignore[assignment]  # a str when read
    elapsed_s: float = 0.0
    cost: float = _INF
    interrupted: PlanInterrupted | None = None
    scanned: int = 0

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def expanded_mask(self) -> np.ndarray | None:
        """bool (H, W): True where any search closed the cell (built on first read)."""
        mask = self._mask
        if isinstance(mask, _ClosedCells):
            mask = self._mask = mask.mask()
        return mask

    @expanded_mask.setter
    def expanded_mask(self, value: np.ndarray | None) -> None:
        self._mask = value


class _ClosedCells:
    """The closed nodes of a search (copies of the workspaces' closed lists, flat padded
    indices) and the grid's shape: :attr:`SearchResult.expanded_mask` is built from them
    when read."""

    __slots__ = ("closed", "height", "width", "size")

    def __init__(self, sg: SearchGrid, closed: list[np.ndarray]) -> None:
        self.closed = closed
        self.height, self.width, self.size = sg.height, sg.width, sg.size

    def mask(self) -> np.ndarray:
        padded = lazy_zeros(self.size, np.bool_)  # resident where a node was expanded
        for idx in self.closed:
            padded[idx] = True
        return padded.reshape(self.height + 2, self.width + 2)[1:-1, 1:-1]  # a view, no copy


def _as_cell(x: object) -> tuple[int, int] | None:
    if type(x) is tuple and len(x) == 2 and type(x[0]) is int and type(x[1]) is int:
        return x  # the common case: a pair of Python ints (bool is not of type int)
    try:
        r, c = x  # type: ignore[misc]
        if isinstance(r, (bool, np.bool_)) or isinstance(c, (bool, np.bool_)):
            return None
        if int(r) != r or int(c) != c:
            return None
        return int(r), int(c)
    except (TypeError, ValueError):
        return None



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
    distance: str = "euclidean",
    budget: Budget | None = None,
) -> SearchResult:
    """Plan a cell path from ``start`` to ``goal`` (both (row, col)) on ``sgrid``.

    Args:
        sgrid: precomputed :class:`SearchGrid` of the map.
        start, goal: cells (row, col).  Outside the map or blocked -> status 'invalid_input'
            (the planner reports the specific reason before calling this).
        algorithm: 'astar', 'bidirectional', 'optimized' (default, the paper's) or 'jps'
            (jump point search, :mod:`.jps`: optimal with the linear key, occupancy grids
            only; ``heuristic`` 'euclidean' or 'weighted', ``landmarks`` and ``distance``
            as for astar; other settings are 'invalid_input').
        heuristic: key weighting, see :class:`KeyRule`: 'exp' (paper), 'weighted' (constant
            ``weight``), 'normalized_exp' (h0 = start-goal distance), 'euclidean' (aliases
            'none', 'plain': f = g + h).  None = the algorithm's default: 'exp' for optimized,
            'euclidean' for astar and bidirectional.  An explicit value is honoured by every
            algorithm (e.g. astar + 'weighted' = weighted A*, astar + 'exp' = the paper's
            weighting in a unidirectional search).
        weight: w for heuristic='weighted', a finite number >= 1 (:func:`weight_error`).
        target: heuristic target of the bidirectional searches: 'current' = the opposite
            search's most recently expanded node (paper eq. 5/7), 'end' = T for forward and S
            for backward.  None = 'current' for optimized, 'end' for bidirectional.  astar
            always aims at the goal.
        stop_rule: 'paper' or 'exact' (see module docstring); ignored by astar, which stops when
            the goal is expanded.
        time_limit_s: wall-clock budget in seconds from the call (a convenience: it builds
            the ``budget``); polled before the first expansion and after every chunk of
            expansions (:mod:`.chunks`) -> status 'timeout'.
        cancel: callable returning True, or a threading.Event, polled at the same points ->
            status 'cancelled' (with ``time_limit_s``, the convenience budget's flag).
        budget: the plan's :class:`~biastar_ms_ros.planning.budget.Budget` instead of
            ``time_limit_s`` / ``cancel`` (giving both is 'invalid_input'); a spent budget
            ends the search with its status and ``interrupted`` set.
        labels: optional int (H, W) connected-component labels (0 = blocked); different labels
            of start and goal -> 'no_path' without searching.
        landmarks: 0 (default) = Euclidean heuristic; K in 1..MAX_LANDMARKS = differential
            heuristic over K
            landmarks (see the module docstring; the first call on a ``sgrid`` pays for K
            Dijkstra passes over the map, later calls reuse them).
        distance: base distance in cells, one of :data:`DISTANCES`: 'euclidean' (default, the
            paper's), 'octile' (tighter, exact on an empty grid; see the module docstring) or
            'coarse' (``astar`` only: the Euclidean distance raised to a coarse-grid bound
            that knows walls, set up per query in about a millisecond, :mod:`.coarse`;
            consistent, so weighted A* keeps its bound).  With landmarks it is the first
            term of the maximum.

    Returns:
        :class:`SearchResult`.  start == goal returns a one-node path immediately.
    """
    t0 = time.perf_counter()
    if algorithm == "astar" and heuristic is None and target is None and labels is None \
            and time_limit_s is None and cancel is None and budget is None \
            and type(weight) is float and weight == 1.0 and type(landmarks) is int \
            and landmarks == 0 and stop_rule == "paper" \
            and (distance == "euclidean" or distance == "octile"):
        # plain A* with every other setting at its default (valid by construction): only
        # the cells are checked here; anything unusual takes the full checks below
        res = _plain_defaults(sgrid, start, goal, distance == "octile")
        if res is not None:
            res.elapsed_s = time.perf_counter() - t0
            return res

    def fail(status: str, message: str) -> SearchResult:
        return SearchResult(status=status, message=message, _mask=_ClosedCells(sgrid, []),
                            elapsed_s=time.perf_counter() - t0)

    # ---- parameters ----------------------------------------------------------------------
    if algorithm not in ALGORITHMS:
        return fail("invalid_input",
                    f"unknown algorithm {algorithm!r}; expected one of {ALGORITHMS}")
    if heuristic is None:
        heuristic = "exp" if algorithm == "optimized" else "euclidean"
    heuristic = HEURISTIC_ALIASES.get(heuristic, heuristic)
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
    if distance not in DISTANCES:
        return fail("invalid_input",
                    f"unknown distance {distance!r}; expected one of {DISTANCES}")
    if distance == "coarse" and algorithm not in COARSE_ALGORITHMS:
        return fail("invalid_input", f"distance 'coarse' is for algorithm "
                                     f"{' or '.join(COARSE_ALGORITHMS)}, got {algorithm!r}")
    # weight_error / landmarks_error, short-cut for the usual types
    problem = "" if type(weight) is float and 1.0 <= weight <= MAX_WEIGHT \
        else weight_error(weight)
    if not problem and not (type(landmarks) is int and 0 <= landmarks <= MAX_LANDMARKS):
        problem = landmarks_error(landmarks)
    if not problem and algorithm in UNIFORM_COST_ALGORITHMS:
        problem = _uniform_cost_error(sgrid, algorithm, heuristic)
    if problem:
        return fail("invalid_input", problem)
    weight = float(weight)
    if budget is None and time_limit_s is None and cancel is None:
        budget = UNLIMITED  # what Budget(None, None) would be (it holds no state)
    elif budget is None:
        try:
            budget = Budget(None if time_limit_s is None else t0 + max(0.0, float(time_limit_s)),
                            cancel)
        except (TypeError, ValueError) as exc:
            return fail("invalid_input", str(exc))
    elif time_limit_s is not None or cancel is not None:
        return fail("invalid_input", "give either budget or time_limit_s / cancel, not both")
    elif not isinstance(budget, Budget):
        return fail("invalid_input", f"budget must be a Budget, got {type(budget).__name__}")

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
                            cost=0.0, _mask=_ClosedCells(sgrid, []),
                            meeting_cell=(None if algorithm in ("astar",) + UNIFORM_COST_ALGORITHMS
                                          else s_cell),
                            message="start == goal", elapsed_s=time.perf_counter() - t0)
    if labels is not None:
        lab = np.asarray(labels)
        if lab.shape != (sgrid.height, sgrid.width):
            return fail("invalid_input", f"labels shape {lab.shape} != grid shape "
                                         f"{(sgrid.height, sgrid.width)}")
        ls, lt = lab[s_cell], lab[t_cell]
        if ls != lt or ls == 0:
            return fail("no_path", "start and goal are in different connected components")

    # the code of keys.DIST_EUCLIDEAN / DIST_OCTILE ('coarse': Euclidean + the block table)
    coarse = distance == "coarse"
    dist = DIST_EUCLIDEAN if coarse else DISTANCES.index(distance)
    h0 = 1.0
    if heuristic == "normalized_exp":  # the only rule that reads the start-goal distance
        dr, dc = abs(s_cell[0] - t_cell[0]), abs(s_cell[1] - t_cell[1])
        h0 = math.hypot(dr, dc) if dist == DIST_EUCLIDEAN \
            else max(dr, dc) + (SQRT2 - 1.0) * min(dr, dc)
    rule = _EUCLIDEAN_RULE if heuristic == "euclidean" else KeyRule.make(heuristic, weight, h0)
    bidir = algorithm != "astar"
    if landmarks:
        try:  # the first search with K landmarks on this grid pays for their set-up
            lm = landmark_distances(sgrid, landmarks, budget)
        except PlanInterrupted as exc:
            res = fail(exc.status, str(exc))
            res.interrupted = exc
            return res
        except ValueError as exc:  # above the memory cap (checked before any set-up)
            return fail("invalid_input", str(exc))
    else:
        lm = _NO_LANDMARKS
    blocks = None
    if coarse:  # the per-query block table (about a millisecond on a 1674 x 1006 map)
        try:
            blocks = coarse_table(sgrid, t_cell, budget)
        except PlanInterrupted as exc:
            res = fail(exc.status, str(exc))
            res.interrupted = exc
            return res
        if _block_of(blocks, s_cell) < 0:  # proved: no path (module notes of .coarse)
            return fail("no_path", "no path: the start's block is not connected to the "
                                   "goal's at the coarse scale")

    if algorithm in UNIFORM_COST_ALGORITHMS:
        res = _run_jps(sgrid, sgrid.index(*s_cell), sgrid.index(*t_cell), rule.weight, dist,
                       budget, lm)
        res.elapsed_s = time.perf_counter() - t0
        return res
    if not bidir:
        # the exact double f on the hot path (linear key, Euclidean h), else quantised
        kind, w, scale = rule.codes(quantised=bool(lm.shape[0]))
        res = _run_plain(sgrid, sgrid.index(*s_cell), sgrid.index(*t_cell), kind, w, scale,
                         lm, budget, dist, blocks)
        res.elapsed_s = time.perf_counter() - t0
        return res
    kind, w, scale = rule.codes(quantised=True)
    res = _run_bidir(sgrid, sgrid.index(*s_cell), sgrid.index(*t_cell), kind, w, scale,
                     target == "current", stop_rule == "exact", lm, budget, dist)
    res.elapsed_s = time.perf_counter() - t0
    return res



def _plain_defaults(sg: SearchGrid, start: object, goal: object,
                    octile: bool) -> SearchResult | None:
    """:func:`search` of ``algorithm='astar'`` with every setting at its default but the
    base distance (Euclidean, or octile when ``octile``) when ``start`` and ``goal`` are
    two distinct free in-map cells given as pairs of Python ints (the planner's and the
    benchmarks' calls); None otherwise, for the full checks to report.  The same loop and
    result as the general path (its fixed cost per call without the option checks); on an
    occupancy grid with a pooled workspace, :func:`_run_plain`'s statements inlined up to
    a path found in the first compiled call, whose result is built without
    ``SearchResult.__init__`` (the same fields; the message formatted when read)."""
    if type(start) is not tuple or type(goal) is not tuple or len(start) != 2 \
            or len(goal) != 2 or start == goal:
        return None
    (sr, sc), (tr, tc) = start, goal
    if type(sr) is not int or type(sc) is not int or type(tr) is not int \
            or type(tc) is not int:
        return None
    h, w = sg.height, sg.width
    if not (0 <= sr < h and 0 <= sc < w and 0 <= tr < h and 0 <= tc < w) \
            or sg.blocked[sr, sc] or sg.blocked[tr, tc]:
        return None
    wp = sg.padded_width
    s, t = (sr + 1) * wp + sc + 1, (tr + 1) * wp + tc + 1
    dist = DIST_OCTILE if octile else DIST_EUCLIDEAN
    pool = sg._pool
    if sg.has_cost or not pool:
        return _run_plain(sg, s, t, KIND_EXACT, 1.0, 1.0, _NO_LANDMARKS, UNLIMITED, dist)
    # _run_plain's statements on this path (an occupancy grid, a pooled workspace, the
    # unlimited budget), inlined: the same calls, workspace and result
    ws = sg._acquire()  # (raises on a retired grid)
    if ws.pos is None or not ws.checked:
        if ws.pos is None:
            ws.pos = lazy_zeros(len(ws.g), np.int32)
            ws.checked = False
        check_workspace(sg, ws, _NO_LANDMARKS)
    state = ws.state
    code, path, diag, closed, reset = occupancy_first(
        sg.bits, sg.offsets, ws.g, ws.hx, ws.pos, ws.closed, state, s, t, wp, 1.0, dist,
        FIRST_CHUNK, -1 if len(pool) >= _POOL_MAX
        else (_POOL_TOUCHED_MAX if sg.size >= _BIG_GRID else _ALWAYS))
    if code != FOUND or diag < 0:  # the rest of the general path
        return _plain_tail(sg, ws, state, None, code, path, diag, closed, reset, s, t,
                           KIND_EXACT, 1.0, 1.0, dist, _NO_LANDMARKS, UNLIMITED)
    if reset:
        pool.append(ws)
    n = len(closed)
    length = (len(path) - 1 - diag) + diag * SQRT2
    res = _new(SearchResult)  # SearchResult(status="ok", path=path, ...) without __init__
    res.__dict__ = {"status": "ok", "path": path, "length_cells": length, "expanded": n,
                    "expanded_forward": n, "expanded_backward": 0,
                    "_mask": _ClosedCells(sg, [closed]), "meeting_cell": None,
                    "_message": (len(path), length), "elapsed_s": 0.0, "cost": length,
                    "interrupted": None, "scanned": 0}  # the message formatted when read
    return res


_new = object.__new__


#: :func:`~.plain_call.plain_finish`'s ``reset_limit`` when any search is reset (pooled).
_ALWAYS = 1 << 62


def _reset_limit(sg: SearchGrid) -> int:
    """The touched cells up to which a plain search resets its workspace for the pool: the
    policy of :meth:`SearchGrid._release` (-1: the pool is full, drop it)."""
    if len(sg._pool) >= _POOL_MAX:
        return -1
    return _POOL_TOUCHED_MAX if sg.size >= _BIG_GRID else _ALWAYS


def _run_plain(sg: SearchGrid, s: int, t: int, kind: int, w: float, scale: float,
               lm: np.ndarray, budget: Budget, dist: int,
               blocks: tuple | None = None) -> SearchResult:
    """Unidirectional A* from flat index ``s`` to ``t`` (both validated free cells) in a
    pooled workspace: :func:`~.plain_call.plain_first` (start, first chunk and, when the
    search ended there, path, closed copy and reset in one compiled call;
    :func:`~.plain_call.occupancy_first` with the exact key on an occupancy grid without
    landmarks or the coarse bound), then chunk by
    chunk with ``budget`` polled between them (:func:`~.chunks.run_chunked`) and
    :func:`~.plain_call.plain_finish`.  The same loop, polls, result and pool policy as
    :func:`~.astar.run_astar` with ``search()``'s walk-back and
    :meth:`SearchGrid._release`.  ``blocks``: the coarse bound's table
    (:func:`~.coarse.coarse_table`), None = off."""
    ws = sg._acquire()
    if ws.pos is None:  # zero pages: only the ones a search touches take memory
        ws.pos = lazy_zeros(len(ws.g), np.int32)
        ws.checked = False
    if not ws.checked or lm is not _NO_LANDMARKS:
        check_workspace(sg, ws, lm)
    if blocks is not None:
        args = plain_args(sg, lm, blocks)
    elif lm is _NO_LANDMARKS:
        args = sg.plain_args
        if args is None:
            args = sg.plain_args = plain_args(sg, lm)
    else:
        args = plain_args(sg, lm)
    wp = sg.padded_width
    t_row, t_col = divmod(t, wp)
    w, scale = float(w), float(scale)
    state = ws.state
    try:
        if budget is not UNLIMITED:  # (it never stops)
            budget.check("search", "after 0 expansions")
    except PlanInterrupted as exc:  # the workspace is untouched: back to the pool
        sg._release(ws)
        return SearchResult(status=exc.status, message=str(exc), interrupted=exc,
                            _mask=_ClosedCells(sg, [np.empty(0, dtype=np.int32)]))
    if kind == KIND_EXACT and not sg.has_cost and lm is _NO_LANDMARKS and blocks is None:
        code, path, diag, closed, reset = occupancy_first(
            sg.bits, sg.offsets, ws.g, ws.hx, ws.pos, ws.closed, state, s, t, wp, w, dist,
            FIRST_CHUNK, _reset_limit(sg))
    else:
        code, path, diag, closed, reset = plain_first(
            *args, t, t_row, t_col, wp, kind, w, scale, dist, ws.g, ws.hx, ws.pos, ws.closed,
            state, s, FIRST_CHUNK, _reset_limit(sg))
    return _plain_tail(sg, ws, state, args, code, path, diag, closed, reset, s, t, kind, w,
                       scale, dist, lm, budget)


def _plain_tail(sg: SearchGrid, ws, state: np.ndarray, args: tuple | None, code: int,
                path: np.ndarray, diag: int, closed: np.ndarray, reset: bool, s: int, t: int,
                kind: int, w: float, scale: float, dist: int, lm: np.ndarray,
                budget: Budget) -> SearchResult:
    """The rest of :func:`_run_plain` after the first compiled call returned ``code`` (and,
    for FOUND / EXHAUSTED, ``path``, ``diag``, ``closed``, ``reset``): the chunks of a long
    search, the pool, the result.  ``args``: :func:`~.plain_call.plain_args` of the search,
    None = the grid's own without landmarks or the coarse bound (made here if needed)."""
    wp = sg.padded_width
    stop: PlanInterrupted | None = None
    if code != FOUND and code != EXHAUSTED:  # a long search: go on chunk by chunk
        ws.flat = True
        if args is None:
            args = sg.plain_args
            if args is None:
                args = sg.plain_args = plain_args(sg, lm)
        t_row, t_col = divmod(t, wp)
        ws.size, ws.nc, ws.n = state.tolist()

        def chunk(stop_at: int) -> int:
            c = plain_chunk(*args, t, t_row, t_col, wp, kind, w, scale, dist, ws.g, ws.hx,
                            ws.pos, ws.closed, state, stop_at)
            ws.size, ws.nc, ws.n = state.tolist()
            return c

        def grow() -> None:
            ws.grow()
            check_workspace(sg, ws, lm)

        try:
            while code == GROW:
                grow()
                code = chunk(FIRST_CHUNK)
            if code == CONTINUE:
                code = run_chunked(chunk, grow, lambda: ws.n, budget, "search",
                                   2 * FIRST_CHUNK)
        except PlanInterrupted as exc:  # the workspace holds the expansions so far
            stop = exc
        path, diag, closed, reset = plain_finish(
            sg.bits, sg.offsets, sg.steps, kernel_mult(sg.mult), sg.has_cost, wp, ws.g, ws.hx,
            ws.pos, ws.closed, state, s, t, stop is None and code == FOUND, _reset_limit(sg))
        if reset:
            ws.size = ws.nc = ws.n = 0
            ws.flat = False
    if reset:  # every g and pos entry back at 0 (else dropped, see SearchGrid._release)
        sg._pool.append(ws)
    n = len(closed)  # the plain loop closes a node on every expansion
    if stop is not None:
        status, message = stop.status, str(stop)
    elif code == FOUND:
        if diag < 0:  # pragma: no cover - would mean a broken g invariant
            raise RuntimeError("path reconstruction failed: no predecessor")
        length, cost = _cells_length_and_cost(sg, path, diag, wp)
        return SearchResult(status="ok", path=path, length_cells=length, cost=cost,
                            expanded=n, expanded_forward=n, _mask=_ClosedCells(sg, [closed]),
                            message=f"path of {len(path)} cells, length {length:.4f} cells")
    elif code == EXHAUSTED:
        status, message = "no_path", "search space exhausted"
    else:  # pragma: no cover - run_chunked returns FOUND or EXHAUSTED only
        raise RuntimeError(f"search loop ended with code {code}")
    return SearchResult(status=status, expanded=n, expanded_forward=n,
                        _mask=_ClosedCells(sg, [closed]), message=message, interrupted=stop)


def _run_bidir(sg: SearchGrid, s: int, t: int, kind: int, w: float, scale: float,
               current: bool, exact: bool, lm: np.ndarray, budget: Budget,
               dist: int) -> SearchResult:
    """Bidirectional search between flat indices ``s`` and ``t`` (distinct validated free
    cells; ``kind`` a quantised key code) in two pooled workspaces on their flat heaps:
    :func:`~.bidir_call.bidir_first` (both starts, first chunk and, when the search ended
    there, the joined path, closed copies and resets in one compiled call), then chunk by
    chunk with ``budget`` polled between them (:func:`~.chunks.run_chunked`) and
    :func:`~.bidir_call.bidir_finish`.  The same expansions, polls, result and pool policy
    as :func:`~.bidirectional.run_bidirectional` with ``search()``'s walk-back and
    :meth:`SearchGrid._release`."""
    ws_f = sg._acquire()
    ws_b = sg._acquire()
    for ws in (ws_f, ws_b):
        if ws.pos is None:  # zero pages: only the ones a search touches
            ws.pos = lazy_zeros(len(ws.g), np.int32)
            ws.checked = False
        if not ws.checked or lm is not _NO_LANDMARKS:
            check_workspace(sg, ws, lm)
    try:
        if budget is not UNLIMITED:  # (it never stops)
            budget.check("search", "after 0 expansions")
    except PlanInterrupted as exc:  # the workspaces are untouched: back to the pool
        sg._release(ws_f)
        sg._release(ws_b)
        return SearchResult(status=exc.status, message=str(exc), interrupted=exc,
                            _mask=_ClosedCells(sg, [np.empty(0, dtype=np.int32)] * 2))
    wp = sg.padded_width
    mult = kernel_mult(sg.mult)
    args = (sg.bits, sg.offsets, sg.d_rows, sg.d_cols, sg.steps, sg.keep_table, LOWEST_BIT,
            mult, sg.has_cost, lm, wp, kind, float(w), float(scale), dist, current, exact)
    ist = np.empty(13, dtype=np.int64)
    fst = np.empty(2, dtype=np.float64)
    code, path, diag, cl_f, cl_b, reset_f, reset_b = bidir_first(
        *args, ws_f.g, ws_f.hx, ws_f.pos, ws_f.closed, ws_b.g, ws_b.hx, ws_b.pos, ws_b.closed,
        ist, fst, s, t, FIRST_CHUNK, _reset_limit(sg))
    stop: PlanInterrupted | None = None
    if code != FOUND and code != EXHAUSTED:  # a long search: go on chunk by chunk
        for ws in (ws_f, ws_b):
            ws.flat, ws.indexed = True, False
        ws_f.size, ws_b.size, ws_f.nc, ws_b.nc, ws_f.n, ws_b.n = ist[:6].tolist()

        def chunk(stop_at: int) -> int:
            c = flat_bidir_chunk(*args, ws_f.g, ws_f.hx, ws_f.pos, ws_f.closed,
                                 ws_b.g, ws_b.hx, ws_b.pos, ws_b.closed, ist, fst, stop_at)
            ws_f.size, ws_b.size, ws_f.nc, ws_b.nc, ws_f.n, ws_b.n = ist[:6].tolist()
            return c

        def grow() -> None:
            for ws in (ws_f, ws_b):
                ws.grow()
                check_workspace(sg, ws, lm)

        try:
            while code == GROW:
                grow()
                code = chunk(FIRST_CHUNK)
            if code == CONTINUE:
                code = run_chunked(chunk, grow, lambda: int(ist[12]), budget, "search",
                                   2 * FIRST_CHUNK)
        except PlanInterrupted as exc:  # the workspaces hold the expansions so far
            stop = exc
        path, diag, cl_f, cl_b, reset_f, reset_b = bidir_finish(
            sg.bits, sg.offsets, sg.steps, mult, sg.has_cost, wp,
            ws_f.g, ws_f.hx, ws_f.pos, ws_f.closed, ws_b.g, ws_b.hx, ws_b.pos, ws_b.closed,
            ist, s, t, stop is None and code == FOUND, _reset_limit(sg))
        for ws, done in ((ws_f, reset_f), (ws_b, reset_b)):
            if done:
                ws.size = ws.nc = ws.n = 0
                ws.flat = ws.indexed = False
    for ws, done in ((ws_f, reset_f), (ws_b, reset_b)):
        if done and len(sg._pool) < _POOL_MAX:  # at rest (else dropped, see _release)
            sg._pool.append(ws)
    n_f, n_b = int(ist[4]), int(ist[5])
    mask = _ClosedCells(sg, [cl_f, cl_b])
    if stop is not None:
        status, message = stop.status, str(stop)
    elif code == FOUND:
        if diag < 0:  # pragma: no cover - would mean a broken g invariant
            raise RuntimeError("path reconstruction failed: no predecessor")
        length, cost = _cells_length_and_cost(sg, path, diag, wp)
        return SearchResult(status="ok", path=path, length_cells=length, cost=cost,
                            expanded=n_f + n_b, expanded_forward=n_f, expanded_backward=n_b,
                            _mask=mask, meeting_cell=sg.cell(int(ist[7])),
                            message=f"path of {len(path)} cells, length {length:.4f} cells")
    elif code == EXHAUSTED:
        status, message = "no_path", "search space exhausted"
    else:  # pragma: no cover - run_chunked returns FOUND or EXHAUSTED only
        raise RuntimeError(f"search loop ended with code {code}")
    return SearchResult(status=status, expanded=n_f + n_b, expanded_forward=n_f,
                        expanded_backward=n_b, _mask=mask, message=message, interrupted=stop)


_NO_LANDMARKS = np.zeros((0, 1), dtype=np.float64)


def _block_of(blocks: tuple, cell: tuple[int, int]) -> int:
    """The block table's entry of in-map ``cell`` (:func:`~.coarse.coarse_table`): < 0 for
    a block the breadth-first search from the goal did not reach."""
    k, block, cwp = blocks
    return int(k[(cell[0] // block + 1) * cwp + cell[1] // block + 1])
#: KeyRule.make("euclidean") (a frozen dataclass: made once).
_EUCLIDEAN_RULE = KeyRule.make("euclidean")


def _uniform_cost_error(sg: SearchGrid, algorithm: str, heuristic: str) -> str:
    """Why ``algorithm`` (one of UNIFORM_COST_ALGORITHMS) cannot run with these settings, or
    ""."""
    if sg.has_cost:
        return (f"algorithm {algorithm!r} needs uniform move costs: not on a cost grid "
                "(costmap mode); use astar, e.g. the 'bounded' preset")
    if heuristic not in ("euclidean", "weighted"):
        return (f"algorithm {algorithm!r} takes heuristic 'euclidean' or 'weighted', "
                f"got {heuristic!r}")
    return ""


def _run_jps(sg: SearchGrid, s: int, t: int, w: float, dist: int, budget: Budget,
             lm: np.ndarray) -> SearchResult:
    """Jump point search (:func:`~.jps.run_jps`) in a pooled workspace, as a result (a stop
    by ``budget``: its status, the jump points closed so far)."""
    ws = sg._acquire()
    finished = False
    try:
        out = run_jps(sg, ws, s, t, w, dist, budget, lm)
        finished = True
        padded = np.zeros(sg.size, dtype=bool)
        padded[out.closed] = True
        mask = padded.reshape(sg.height + 2, sg.padded_width)[1:-1, 1:-1]
        res = SearchResult(status="ok", expanded=out.expanded, expanded_forward=out.expanded,
                           _mask=mask, scanned=out.scanned, interrupted=out.stop)
        if out.stop is not None:
            res.status, res.message = out.stop.status, str(out.stop)
        elif out.code == EXHAUSTED:
            res.status, res.message = "no_path", "search space exhausted"
        else:
            nodes = out.nodes
            res.path = sg.cells_of(nodes)
            step = np.abs(np.diff(nodes))
            diag = int(np.count_nonzero((step != 1) & (step != sg.padded_width)))
            res.length_cells = res.cost = (len(nodes) - 1 - diag) + diag * SQRT2
            res.message = (f"path of {len(nodes)} cells, length {res.length_cells:.4f} cells "
                           f"({out.expanded} jump points, {out.scanned} cells scanned)")
        return res
    finally:
        if finished:  # after an exception mid-loop the buffers are simply dropped
            sg._release(ws)


def _cells_length_and_cost(sg: SearchGrid, path: np.ndarray, diag: int,
                           wp: int) -> tuple[float, float]:
    """``(length, cost)`` in cells of an 8-connected cell path (``(row, col)`` rows) with
    ``diag`` diagonal steps, on ``sg`` (padded width ``wp``): the cost is the length without
    a cost grid, else :func:`_path_cost` of the path's flat padded indices."""
    length = (len(path) - 1 - diag) + diag * SQRT2
    if not sg.has_cost:
        return length, length
    return length, _path_cost(sg, (path[:, 0] + 1) * wp + (path[:, 1] + 1))


def _path_cost(sg: SearchGrid, nodes: np.ndarray) -> float:
    """Sum of ``step * (m[u] + m[v]) / 2`` over consecutive flat indices (cost grid)."""
    m = sg.multipliers_at(nodes)
    diag = np.abs(np.diff(nodes)) % sg.padded_width
    step = np.where((diag != 0) & (np.abs(np.diff(nodes)) > 1), SQRT2, 1.0)
    return float(np.sum(step * (0.5 * (m[:-1] + m[1:]))))


def warm_up(algorithms: tuple[str, ...] = ALGORITHMS, costs: tuple[bool, ...] = (False, True),
            landmark_algorithms: tuple[str, ...] = ("astar",)) -> None:
    """Compile (or load from numba's cache) every kernel of the search stage on a small grid
    with a wall: the search-grid set-up with and without a cost grid, both loops (every
    algorithm, both stop rules, every base distance), the landmark Dijkstras, the coarse
    bound's set-up and the path walk, so that no plan pays for it.  Raises whatever a search
    raises (callers decide).
    One pipeline's subset (:mod:`~biastar_ms_ros.planning.warmup`): ``algorithms``, ``costs``
    (False: no cost grid, True: a cost grid) and the algorithms run with landmarks."""
    blocked = np.zeros((24, 24), dtype=bool)
    blocked[4:20, 11:13] = True  # a wall with gaps at both ends
    # A costmap's multipliers come coded from its own read-only cells (the planner's
    # ``CostLayers.coded``), a caller's float grid is coded by value: the same coded layout
    # for the loops (and without a cost grid), so only the set-up differs.
    codes = np.full(blocked.shape, 1, dtype=np.uint8)
    codes.setflags(write=False)
    table = np.ones(TABLE_SIZE)
    table[1] = 2.0
    if True in costs:
        SearchGrid(blocked, cost=Coded(codes, table))
    for cost in [np.full(blocked.shape, 2.0) if c else None for c in costs]:
        sg = SearchGrid(blocked, cost=cost)
        for algorithm in algorithms:
            if cost is not None and algorithm in UNIFORM_COST_ALGORITHMS:
                continue
            extra = [dict(distance="coarse")] if algorithm in COARSE_ALGORITHMS else []
            for kw in [dict(), dict(stop_rule="exact"), dict(distance="octile")] + extra:
                res = search(sg, (0, 0), (23, 23), algorithm=algorithm, **kw)
                if res.status != "ok":
                    raise RuntimeError(f"search warm-up: {algorithm} {kw}: {res.message}")
        for algorithm in landmark_algorithms:
            if cost is None or algorithm not in UNIFORM_COST_ALGORITHMS:
                search(sg, (0, 0), (23, 23), algorithm=algorithm, landmarks=1)
    # Searches beyond the first chunk: the loops' chunk-by-chunk continuation and the
    # separate finish (search/plain_call.py, bidir_call.py) are called from Python there.
    long_algorithms = [a for a in ("astar", "bidirectional", "optimized") if a in algorithms]
    if long_algorithms:
        walled = np.zeros((120, 120), dtype=bool)
        walled[:119, 60] = True  # open at the bottom row only
        for cost in [np.full(walled.shape, 2.0) if c else None for c in costs]:
            sg = SearchGrid(walled, cost=cost)
            for algorithm in long_algorithms:
                res = search(sg, (0, 0), (0, 119), algorithm=algorithm)
                if res.status != "ok" or res.expanded <= FIRST_CHUNK:
                    raise RuntimeError(f"search warm-up: the long {algorithm} query: "
                                       f"{res.message}, {res.expanded} expansions")
