"""Grid search stage of BiA*-MS: A*, bidirectional A*, the paper's optimized bidirectional A*
and jump point search.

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
* The open list is an array 4-ary heap (:mod:`.heap`) ordered by (key, flat index): with a
  slot index per node (one entry per open node, decrease-key) for every unidirectional A*
  with a target (:func:`~.astar.plain_chunk`: occupancy grids, costmaps, landmarks) and the
  bidirectional loop's linear keys, with lazy deletion elsewhere (the same expansions either way).  Keys are quantised, ``floor(key * 2^32)`` (in key units: cells for the
  linear keys, log-cells for the exponential ones), except on the hot path: unidirectional
  A* with a linear key and the Euclidean heuristic (plain and weighted A*) keeps the exact
  double f.  g stays an exact double everywhere; ties within a quantum are broken by the
  smaller index.  Two keys closer than 2^-32 may pop in either order, so A* lengths can
  exceed the optimum by such amounts only (the tests check 1e-9 against an independent
  Dijkstra and the Moving AI optima to their printed precision).
* Each heap entry carries the moves worth relaxing given the node's parent
  (:func:`~.search_grid.keep_masks`: a move to a cell the parent reached in one move can never
  improve it, about half of them); it changes nothing but the time, and is off on a cost grid.
* The loops run in bounded chunks of expansions (:mod:`.chunks`): between chunks Python polls
  the plan's :class:`~biastar_ms_ros.planning.budget.Budget` (deadline and cancel flag), so
  both stop a search within a few milliseconds.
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
* ``jps``: jump point search (Harabor & Grastien 2011) with the pruning rules of the
  no-corner-cutting movement rule (:mod:`.jps`): optimal like A* with ``heuristic='none'``,
  it closes only jump points (``expanded``) and reports the cell visits of its scans apart
  (``SearchResult.scanned``).  Uniform costs only: on a cost grid it is 'invalid_input'.

Base heuristic (``distance=``, ``landmarks=``): the Euclidean distance in cells by default
(the paper's h).  ``distance='octile'`` takes ``max(|dr|, |dc|) + (sqrt 2 - 1) min(|dr|, |dc|)``
instead: the exact distance on an obstacle-free grid under the movement rule, so it is never
below the Euclidean one, still a lower bound and consistent (A* stays optimal); it is honoured
by every algorithm (for ``target='current'`` too).  ``distance='coarse'`` (``astar`` only,
:mod:`.coarse`) raises the Euclidean distance to a coarse-grid bound set up per query: the
breadth-first steps over 8 x 8-cell blocks (passable when any cell is free) to the goal's
block neighbourhood, times 8 cells, spread within each block so that it stays consistent;
it knows walls at the block scale (a rack row between start and goal), costs nothing to keep
(the passable blocks of a map, 4 B per block), and weighted A* keeps its bound w.  With
``landmarks=K > 0`` it is the differential ("landmark", ALT) heuristic
``h(v, t) = max(euclid(v, t), max_L |d(L, v) - d(L, t)|)`` over K landmark cells L whose
exact grid distances d(L, .) are computed once per :class:`SearchGrid` (see
:func:`~.landmarks.landmark_distances`).  Each term is a lower bound on the grid distance and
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

Layout: :mod:`.options` (the names and validators), :mod:`.api` (:func:`search`,
:class:`SearchResult`), :mod:`.search_grid`, :mod:`.keys`, :mod:`.heap`, :mod:`.chunks`, the
loops :mod:`.astar` and :mod:`.bidirectional`, :mod:`.landmarks`, :mod:`.coarse`.  This
module only re-exports.
"""
from __future__ import annotations

from .api import SearchResult, search, warm_up
from .keys import KeyRule
from .landmarks import landmark_distances, landmarks_ready
from .options import (ALGORITHMS, DISTANCES, HEURISTIC_ALIASES, HEURISTICS, MAX_LANDMARKS,
                      MAX_WEIGHT, STOP_RULES, TARGETS, UNIFORM_COST_ALGORITHMS, landmarks_error,
                      weight_error)
from .search_grid import SearchGrid

__all__ = [
    "ALGORITHMS",
    "DISTANCES",
    "HEURISTICS",
    "HEURISTIC_ALIASES",
    "MAX_LANDMARKS",
    "MAX_WEIGHT",
    "TARGETS",
    "STOP_RULES",
    "UNIFORM_COST_ALGORITHMS",
    "KeyRule",
    "SearchGrid",
    "SearchResult",
    "landmark_distances",
    "landmarks_error",
    "landmarks_ready",
    "search",
    "warm_up",
    "weight_error",
]
