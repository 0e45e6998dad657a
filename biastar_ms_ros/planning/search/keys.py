"""Priority keys of the search loops: f = g + w * h (linear) and the paper's f = g + e^h * h
(eq. 9-10) with its normalised variant, as overflow-free, order-preserving heap keys.

Units: g and h in cells (cost units when a cost grid is given).  The loops in
:mod:`.astar` and :mod:`.bidirectional` take a :class:`KeyRule`; nothing else here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .options import DISTANCES, HEURISTICS

__all__ = ["DIST_EUCLIDEAN", "DIST_OCTILE", "KIND_EXACT", "KIND_EXP", "KIND_LINEAR", "KeyRule",
           "cell_distance", "heap_key", "key_of_cost"]

_INF = math.inf
# exp(709.78) overflows a double; above this exponent the g term is far below one ulp.
_EXP_LIMIT = 700.0
# Quantised heap keys are ``floor(key * _KEY_SCALE)`` (see the package notes).
_KEY_SCALE = 2.0 ** 32

# Key codes of the compiled loops (:func:`heap_key`).
#: f = g + w * h as the exact double (the Euclidean A* hot path).
KIND_EXACT = 0
#: floor((g + w * h) * 2^32).
KIND_LINEAR = 1
#: floor(log(g + h * exp(h * scale)) * 2^32), overflow-free (see :class:`KeyRule`).
KIND_EXP = 2

# Base distance codes of the compiled loops (:func:`cell_distance`), in the order of
# :data:`~.options.DISTANCES`.
#: sqrt(dr^2 + dc^2), the paper's h.
DIST_EUCLIDEAN = 0
#: max(|dr|, |dc|) + (sqrt 2 - 1) min(|dr|, |dc|): the exact distance on an empty grid.
DIST_OCTILE = 1
_TWO_M_SQRT2 = 2.0 - math.sqrt(2.0)
assert DISTANCES.index("euclidean") == DIST_EUCLIDEAN and DISTANCES.index("octile") == DIST_OCTILE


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
        """Map a plain cost value ``f`` (cells) into the key domain (identity or log).

        The unquantised Python model of the compiled :func:`key_of_cost` (the searches
        use that one), as :meth:`key` is of :func:`heap_key`; kept for the tests that
        pin the key domain (test_search.py)."""
        if self.kind == "linear":
            return f
        if f == _INF:
            return _INF
        return math.log(f) if f > 0.0 else -_INF

    def codes(self, quantised: bool = True) -> tuple[int, float, float]:
        """(key code, weight, scale) for the compiled loops; ``quantised=False`` gives the
        exact-double code for a linear rule."""
        if self.kind == "linear":
            return (KIND_LINEAR if quantised else KIND_EXACT), float(self.weight), 1.0
        return KIND_EXP, 1.0, float(self.scale)

    @staticmethod
    def make(heuristic: str, weight: float = 1.0, h0: float = 1.0) -> "KeyRule":
        """Build the rule for a heuristic name; ``h0`` is the start-goal distance in cells."""
        if heuristic in ("euclidean", "none", "plain"):
            return KeyRule("linear", 1.0, 1.0)
        if heuristic == "weighted":
            return KeyRule("linear", float(weight), 1.0)
        if heuristic == "exp":
            return KeyRule("exp", 1.0, 1.0)
        if heuristic == "normalized_exp":
            return KeyRule("exp", 1.0, 1.0 / max(float(h0), 1e-12))
        raise ValueError(f"unknown heuristic {heuristic!r}; expected one of {HEURISTICS}")



@njit(cache=True, nogil=True)
def cell_distance(dist: int, dr: float, dc: float) -> float:
    """Base heuristic (cells) of a cell offset (``dr``, ``dc``) under distance code ``dist``:
    :data:`DIST_EUCLIDEAN` or :data:`DIST_OCTILE`.  Both are lower bounds on the grid distance
    under the movement rule (straight 1, diagonal sqrt 2, no corner cutting; and on a cost grid,
    whose multipliers are >= 1) and consistent (|h(u) - h(v)| <= step(u, v)); octile is the
    tighter, exact on an obstacle-free grid."""
    if dist == DIST_OCTILE:  # a + b - (2 - sqrt 2) min(a, b), written without a branch
        a = abs(dr)
        b = abs(dc)
        return a + b - _TWO_M_SQRT2 * min(a, b)
    return math.sqrt(dr * dr + dc * dc)


@njit(cache=True, nogil=True)
def heap_key(kind: int, g: float, h: float, w: float, scale: float) -> float:
    """Heap key of cost-so-far ``g`` and heuristic ``h`` (cells) under key code ``kind``
    (:data:`KIND_EXACT`, :data:`KIND_LINEAR`, :data:`KIND_EXP`): the compiled
    :meth:`KeyRule.key`, quantised to 2^-32 for the two last codes (an integer-valued
    double, so ties fall to the node index)."""
    if kind == KIND_EXACT:
        return g + w * h
    if kind == KIND_LINEAR:
        k = g + w * h
    else:
        e = h * scale
        if e < _EXP_LIMIT:
            x = g + h * math.exp(e)
            k = math.log(x) if x > 0.0 else -np.inf
        else:
            k = e + math.log(h)
    return np.floor(k * _KEY_SCALE)


@njit(cache=True, nogil=True)
def key_of_cost(kind: int, f: float) -> float:
    """The quantised key of a plain cost ``f`` (cells), rounded UP: compared with heap keys
    by the exact stop rule (``mu <= min key``)."""
    if kind == KIND_EXP:
        if f == np.inf:
            return np.inf
        k = math.log(f) if f > 0.0 else -np.inf
    else:
        k = f
    return np.ceil(k * _KEY_SCALE)
