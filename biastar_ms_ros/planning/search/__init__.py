"""Grid search stage of BiA*-MS: A*, bidirectional A* and the paper's optimized bidirectional A*.

Everything here works in CELL units on a boolean ``blocked`` grid of shape (H, W) indexed
``[row, col]`` (True = not traversable).  There is no notion of metres or frames in this module.

Movement rule (same as ``grid.py`` and the Moving AI benchmarks): 8-connected, cost 1 for a
straight step and sqrt(2) for a diagonal step, NO corner cutting -- a diagonal step needs both
side cells free.

Implementation notes (compiled with numba, ``@njit(cache=True, nogil=True)``; the Python
wrappers validate every array and index before a kernel runs):

* :class:`SearchGrid` is built once per map.  Cells are flat indices into a grid PADDED with a
  one-cell blocked border, so the loops never check bounds.  For every cell a byte holds the
  8-bit set of legal moves of ``grid.MOVES`` (neighbour free, and for a diagonal both side
  cells free), so the loops touch no blocked mask and never test corner cutting.  An optional
  per-cell cost (multipliers m >= 1) makes a move u -> v cost ``step * (m[u] + m[v]) / 2``.
* Per-search state is flat, one :class:`~.search_grid.Workspace` per direction (pooled per
  SearchGrid and reset after each search in O(nodes touched), no per-query whole-map
  allocation but the result's ``expanded_mask``): ``g[v]`` is the cost-so-far in cells, 0 =
  not reached (a new buffer is zero pages: only the pages a search touches take memory),
  NEGATED when v is closed, so "closed" needs no separate array and a closed node never
  passes the relaxation test ``g[v] == 0 or g(u) + cost < g[v]`` (a search root starts at
  g = 5e-324, not 0, so that it reads as reached and its negation is negative too;
  5e-324 + cost == cost).  Closed nodes are recorded in expansion order (for the mask and
  the reset).
* The open list is an array 4-ary heap (:mod:`.heap`) with lazy deletion, ordered by
  (key, flat index).  Keys are quantised, ``floor(key * 2^32)`` (in key units: cells for the
  linear keys, log-cells for the exponential ones), except on the hot path: unidirectional
  A* with a linear key and the Euclidean heuristic (plain and weighted A*) keeps the exact
  double f.  g stays an exact double everywhere; ties within a quantum are broken by the
  smaller index.  Two keys closer than 2^-32 may pop in either order, so A* lengths can
  exceed the optimum by such amounts only (the tests check 1e-9 against an independent
  Dijkstra and the Moving AI optima to their printed precision).
* Each heap entry carries the moves worth relaxing given the node's parent
  (:func:`~.search_grid.keep_masks`: a move to a cell the parent reached in one move can never
  improve it, about half of them); it changes nothing but the time, and is off on a cost grid.
* The loops run in bounded chunks of expansions (:mod:`.budget`): between chunks Python polls
  the deadline and the cancel flag, so both stop a search within a few milliseconds.
* There are no per-node objects and no parent arrays: a path is rebuilt by walking
  from a node to a closed neighbour ``w`` with ``g(w) + cost(w, v) == g(v)`` (bit-exact,
  because ``g(v)`` was computed as exactly that sum by a closed node whose g never changes
  again; :func:`~.search_grid.walk_back`).

Algorithms (``algorithm=``):

* ``astar``: forward A*, Euclidean heuristic toward the goal; optimal with ``heuristic='none'``.
* ``bidirectional``: forward from S and backward from T, one expansion each in turn, Euclidean
  heuristic toward the far end (T for forward, S for backward) by default.
* ``optimized`` (default): the paper's Algorithm 1 with eq. 9-10, f = g + e^h * h, where h is
  the Euclidean distance in cells to the CURRENT node of the opposite search (the node it
  expanded most recently, eq. 5 and 7); ``target='end'`` gives the front-to-end variant.

Base heuristic (``distance=``, ``landmarks=``): the Euclidean distance in cells by default
(the paper's h).  ``distance='octile'`` takes ``max(|dr|, |dc|) + (sqrt 2 - 1) min(|dr|, |dc|)``
instead: the exact distance on an obstacle-free grid under the movement rule, so it is never
below the Euclidean one, still a lower bound and consistent (A* stays optimal); it is honoured
by every algorithm (for ``target='current'`` too).  With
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

import math
import threading
import time
from array import array
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

__all__ = [
    "ALGORITHMS",
    "DISTANCES",
    "HEURISTICS",
    "HEURISTIC_ALIASES",
    "MAX_LANDMARKS",
    "TARGETS",
    "STOP_RULES",
    "KeyRule",
    "SearchGrid",
    "SearchResult",
    "landmarks_error",
    "search",
    "weight_error",
]

# THE lists of names (the planner, the CLI and the node import them from here; the planner
# adds its presets and 'auto' on top).
ALGORITHMS: tuple[str, ...] = ("astar", "bidirectional", "optimized")
HEURISTICS: tuple[str, ...] = ("exp", "weighted", "normalized_exp", "euclidean")
#: Other spellings :func:`search` accepts for ``heuristic='euclidean'`` (f = g + h).
HEURISTIC_ALIASES: dict[str, str] = {"none": "euclidean", "plain": "euclidean"}
#: Base heuristics (``distance=``): the distance in cells the keys weight (paper: Euclidean).
DISTANCES: tuple[str, ...] = ("euclidean", "octile")
TARGETS: tuple[str, ...] = ("current", "end")
STOP_RULES: tuple[str, ...] = ("paper", "exact")
#: Largest number of landmarks (differential heuristic) a search grid sets up.
MAX_LANDMARKS = 64
#: Largest constant weight w of ``heuristic='weighted'``: above ~1e6 w * h dominates g for
#: any map (pure greedy search), and w near 1e300 overflows the keys (w * h = inf).
MAX_WEIGHT = 1e6


def weight_error(weight: object) -> str:
    """Why ``weight`` (the constant w of ``heuristic='weighted'``, f = g + w h) is not valid,
    or "" when it is: a finite number in [1, MAX_WEIGHT] (w < 1 would deflate h, for which no
    search here is meant; w = 1 is plain A*)."""
    msg = f"weight must be a finite number >= 1 and <= {MAX_WEIGHT:g}, got {weight!r}"
    if isinstance(weight, bool) or not isinstance(weight, (int, float, np.integer, np.floating)):
        return msg
    if not (math.isfinite(float(weight)) and 1.0 <= float(weight) <= MAX_WEIGHT):
        return msg
    return ""


def landmarks_error(landmarks: object) -> str:
    """Why ``landmarks`` (K of the differential heuristic) is not valid, or "" when it is: an
    integer in 0..MAX_LANDMARKS."""
    if isinstance(landmarks, (bool, np.bool_)) or not isinstance(landmarks, (int, np.integer)) \
            or not 0 <= landmarks <= MAX_LANDMARKS:
        return f"landmarks must be an integer in 0..{MAX_LANDMARKS}, got {landmarks!r}"
    return ""


from .astar import run_astar  # noqa: E402  (after the names: keys.py imports them)
from .bidirectional import run_bidirectional  # noqa: E402
from .budget import EXHAUSTED, FOUND, cancel_fn  # noqa: E402
from .keys import DIST_EUCLIDEAN, DIST_OCTILE, KeyRule  # noqa: E402
from .landmarks import SetupInterrupted  # noqa: E402
from .search_grid import SQRT2, SearchGrid, Workspace, walk_back  # noqa: E402

_INF = math.inf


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
        cost: path cost: ``length_cells`` without a cost grid, else the sum of
            ``step * (m[u] + m[v]) / 2`` over the path's moves; inf when no path.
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
    cost: float = _INF

    @property
    def ok(self) -> bool:
        return self.status == "ok"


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
) -> SearchResult:
    """Plan a cell path from ``start`` to ``goal`` (both (row, col)) on ``sgrid``.

    Args:
        sgrid: precomputed :class:`SearchGrid` of the map.
        start, goal: cells (row, col).  Outside the map or blocked -> status 'invalid_input'
            (the planner reports the specific reason before calling this).
        algorithm: 'astar', 'bidirectional' or 'optimized' (default, the paper's).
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
        time_limit_s: wall-clock budget in seconds; checked before the first expansion and
            every 1024 expansions -> status 'timeout'.
        cancel: callable returning True, or a threading.Event, checked at the same points ->
            status 'cancelled'.
        labels: optional int (H, W) connected-component labels (0 = blocked); different labels
            of start and goal -> 'no_path' without searching.
        landmarks: 0 (default) = Euclidean heuristic; K in 1..MAX_LANDMARKS = differential
            heuristic over K
            landmarks (see the module docstring; the first call on a ``sgrid`` pays for K
            Dijkstra passes over the map, later calls reuse them).
        distance: base distance in cells, one of :data:`DISTANCES`: 'euclidean' (default, the
            paper's) or 'octile' (tighter, exact on an empty grid; see the module docstring).
            With landmarks it is the first term of the maximum.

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
    problem = weight_error(weight) or landmarks_error(landmarks)
    if problem:
        return fail("invalid_input", problem)
    weight = float(weight)
    try:
        poll = cancel_fn(cancel)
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
                            cost=0.0,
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

    dist = DISTANCES.index(distance)  # the code of keys.DIST_EUCLIDEAN / DIST_OCTILE
    dr, dc = abs(s_cell[0] - t_cell[0]), abs(s_cell[1] - t_cell[1])
    h0 = math.hypot(dr, dc) if dist == DIST_EUCLIDEAN \
        else max(dr, dc) + (SQRT2 - 1.0) * min(dr, dc)  # start-goal distance (normalized_exp)
    rule = KeyRule.make(heuristic, weight, h0)
    deadline = None if time_limit_s is None else t0 + max(0.0, float(time_limit_s))
    bidir = algorithm != "astar"
    if landmarks:
        try:  # the first search with K landmarks on this grid pays for their set-up
            lm = sgrid.landmark_distances(landmarks, deadline=deadline, cancel=poll)
        except SetupInterrupted as exc:
            return fail(exc.status, str(exc))
        except ValueError as exc:  # above the memory cap (checked before any set-up)
            return fail("invalid_input", str(exc))
    else:
        lm = _NO_LANDMARKS

    res = _run(sgrid, sgrid.index(*s_cell), sgrid.index(*t_cell), rule, bidir,
               current=bidir and target == "current",
               exact=bidir and stop_rule == "exact",
               deadline=deadline, cancel_fn=poll, lm=lm, dist=dist)
    res.elapsed_s = time.perf_counter() - t0
    return res



def _run(sg: SearchGrid, s: int, t: int, rule: KeyRule, bidir: bool, current: bool,
         exact: bool, deadline: float | None,
         cancel_fn: Callable[[], bool] | None, lm: np.ndarray, dist: int) -> SearchResult:
    """Take workspaces, run the A* or bidirectional loop, build the result, reset."""
    ws_f = sg._acquire()
    ws_b = sg._acquire() if bidir else None
    finished = False
    try:
        if bidir:
            assert ws_b is not None
            kind, w, scale = rule.codes(quantised=True)
            code, status, message, meet = run_bidirectional(
                sg, ws_f, ws_b, s, t, kind, w, scale, current, exact, lm, deadline, cancel_fn,
                dist)
        else:
            # the exact double f on the hot path (linear key, Euclidean h), else quantised
            kind, w, scale = rule.codes(quantised=bool(lm.shape[0]))
            code, status, message = run_astar(sg, ws_f, s, t, kind, w, scale, lm, deadline,
                                              cancel_fn, dist)
            meet = t
        finished = True
        if code == FOUND:
            status = "ok"
        elif code == EXHAUSTED:
            status, message = "no_path", "search space exhausted"

        if status == "ok":
            fwd, diag_f = _walk(sg, ws_f, meet, s)
            if ws_b is not None:
                bwd, diag_b = _walk(sg, ws_b, meet, t)
                nodes = np.concatenate([fwd[::-1], bwd[1:]])
            else:
                nodes, diag_b = fwd[::-1], 0
            path = sg.cells_of(nodes)
            diag = diag_f + diag_b
            length = (len(nodes) - 1 - diag) + diag * SQRT2
            cost = length if not sg.has_cost else _path_cost(sg, nodes)
            message = message or f"path of {len(path)} cells, length {length:.4f} cells"
            meeting_cell = sg.cell(meet) if bidir else None
        else:
            path, length, cost, meeting_cell = _empty_path(), _INF, _INF, None

        padded = np.zeros(sg.size, dtype=bool)
        padded[ws_f.closed_indices()] = True
        n_f, n_b = ws_f.n, 0
        if ws_b is not None:
            padded[ws_b.closed_indices()] = True
            n_b = ws_b.n
        mask = padded.reshape(sg.height + 2, sg.padded_width)[1:-1, 1:-1]  # a view, no copy
        return SearchResult(status=status, path=path, length_cells=length, cost=cost,
                            expanded=n_f + n_b, expanded_forward=n_f, expanded_backward=n_b,
                            expanded_mask=mask, meeting_cell=meeting_cell, message=message)
    finally:
        # Back to the pool, resetting only what this search wrote.  After an exception
        # (e.g. KeyboardInterrupt mid-loop) the buffers are simply dropped.
        if finished:
            for ws in (ws_f, ws_b):
                if ws is not None:
                    sg._release(ws)


_NO_LANDMARKS = np.zeros((0, 1), dtype=np.float64)
assert DISTANCES.index("euclidean") == DIST_EUCLIDEAN and DISTANCES.index("octile") == DIST_OCTILE


def _walk(sg: SearchGrid, ws: Workspace, node: int, root: int) -> tuple[np.ndarray, int]:
    """int64 flat indices from ``node`` back to ``root`` over ``ws``'s closed nodes, and the
    number of diagonal steps among them."""
    out = np.empty(ws.nc + 2, dtype=np.int64)
    if not (0 <= node < sg.size and 0 <= root < sg.size and ws.g[node] != 0.0):
        raise RuntimeError("path reconstruction: the node was not reached")
    n, diag = walk_back(sg.bits, sg.offsets, sg.steps, sg.mult, sg.has_cost, ws.g,
                        int(node), int(root), out)
    if n < 0:  # pragma: no cover - would mean a broken g invariant
        raise RuntimeError("path reconstruction failed: no predecessor")
    return out[:n], int(diag)


def _path_cost(sg: SearchGrid, nodes: np.ndarray) -> float:
    """Sum of ``step * (m[u] + m[v]) / 2`` over consecutive flat indices (cost grid)."""
    m = sg.mult[nodes]
    diag = np.abs(np.diff(nodes)) % sg.padded_width
    step = np.where((diag != 0) & (np.abs(np.diff(nodes)) > 1), SQRT2, 1.0)
    return float(np.sum(step * (0.5 * (m[:-1] + m[1:]))))
