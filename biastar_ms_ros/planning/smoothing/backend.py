"""The solver backend of the smoothers' QPs: an object passed in (toppra style), so a test
injects a failing or non-converging solver by passing another backend instead of patching
module internals.

* :meth:`QpBackend.solve_banded`: minimum snap's exact optimum by elimination
  (:mod:`.min_snap.solvers.banded`, O(S)), verified like the others.
* :meth:`QpBackend.solve_osqp`: OSQP on minimum snap's sparse QP
  (:mod:`.min_snap.solvers.osqp`).
* :meth:`QpBackend.solve_kkt`: minimum snap's exact KKT solve (:mod:`.min_snap.solvers.kkt`),
  the fallback of both.
* :meth:`QpBackend.open_qp`: a general OSQP problem kept for warm-started re-solves (the
  corridor's, :class:`~.osqp_interface.OsqpProblem`).
* :meth:`QpBackend.solve_corridor`: the banded interior point solve of a long corridor
  (:func:`~.corridor.solvers.knots.solve_corridor`; None when it does not converge).

Time budget: a backend bound to the plan's :class:`~biastar_ms_ros.planning.budget.Budget`
(:meth:`QpBackend.bounded`) hands every OSQP solve ``budget.time_left()`` as OSQP's
``time_limit`` (:meth:`QpBackend.solve_time_limit_s`), so one long solve stops at the plan's
deadline.  A solve stopped that way, or one with nothing left before it starts, raises
:class:`~biastar_ms_ros.planning.budget.PlanInterrupted` (stage ``smoothing``, the detail
naming the solver; :meth:`QpBackend.interrupted`): never a fallback to the (unbounded) KKT
solve, never an unchecked iterate.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable, Iterator, Optional

import numpy as np
import scipy.sparse as sp

from ..budget import UNLIMITED, Budget, PlanInterrupted
from ..polyline import as_points
from .min_snap.problem import MinimumSnapProblem, check_solution
from .min_snap.solvers.banded import solve_coefficients_banded
from .min_snap.solvers.kkt import solve_kkt
from .min_snap.solvers.osqp import solve_osqp
from .corridor.solvers.knots import solve_corridor
from .osqp_interface import DEFAULT_OSQP_SETTINGS, MIN_OSQP_TIME_LIMIT_S, OsqpProblem


@dataclass
class QpBackend:
    """The solvers of the minimum snap QP: the exact banded solve or OSQP, then the exact
    KKT solve.

    A value passed to the smoothers (``SmoothingOptions.backend``; code that builds its
    own planner, like the ROS node, uses :func:`using_backend`) instead of module state,
    so a test injects a failing or
    non-converging solver by passing another backend (e.g. a subclass whose
    ``solve_kkt`` raises, or ``QpBackend(osqp_defaults={..., 'max_iter': 1})``).

    Attributes:
        osqp_defaults: OSQP settings before the per-problem overrides (osqp 1.x names;
            translated for 0.6).
        budget: None (no limit), or the plan's budget: every solve is told
            ``budget.time_left()``; see :meth:`bounded`.
    """

    osqp_defaults: dict = field(default_factory=lambda: dict(DEFAULT_OSQP_SETTINGS))
    budget: Optional[Budget] = None

    def bounded(self, budget: Optional[Budget]) -> "QpBackend":
        """A copy of this backend (same class and settings) whose solves stop when
        ``budget`` is spent (its deadline: OSQP's time limit); None: unbounded."""
        return dataclasses.replace(self, budget=budget)

    def interrupted(self, detail: str) -> PlanInterrupted:
        """The :class:`~biastar_ms_ros.planning.budget.PlanInterrupted` of a solve stopped at
        its time limit (stage ``smoothing``; ``timeout`` unless the budget says
        ``cancelled``)."""
        return (self.budget or UNLIMITED).interrupted("smoothing", detail)

    def solve_time_limit_s(self) -> Optional[float]:
        """The ``time_limit`` (seconds) of the solve about to run: ``budget.time_left()`` (at
        least :data:`MIN_OSQP_TIME_LIMIT_S`), None when unbounded (no budget, or no
        deadline).  Raises :class:`~biastar_ms_ros.planning.budget.PlanInterrupted` when no
        time is left (the solve is not started; the cancel flag is the smoothers' own
        check between solves)."""
        if self.budget is None:
            return None
        left = float(self.budget.time_left())
        if not left > 0.0:  # also NaN
            raise self.interrupted("time limit reached before a QP solve")
        if math.isinf(left):
            return None
        return max(left, MIN_OSQP_TIME_LIMIT_S)

    def solve_banded(self, points: np.ndarray, durations: np.ndarray) -> np.ndarray:
        """The exact optimum by elimination (:func:`~.min_snap.solvers.banded.solve_coefficients_banded`,
        O(S), a few ms at the control point cap) -> (S, 8, 2); verified against the
        constraints.  Not interruptible: bounded, it is not started when no time is left
        (:class:`~biastar_ms_ros.planning.budget.PlanInterrupted`).  Raises :class:`MinSnapError` when it fails."""
        self.solve_time_limit_s()
        pts = as_points(points)
        coeffs = solve_coefficients_banded(pts, durations)
        check_solution(coeffs, durations, pts, "banded")
        return coeffs

    def solve_kkt(self, problem: MinimumSnapProblem, points: np.ndarray, durations: np.ndarray) -> np.ndarray:
        """Exact solve of the KKT system (:func:`~.min_snap.solvers.kkt.solve_kkt`) ->
        (S, 8, 2).  Bounded, it is not started when no time is left, and its one sparse LU
        (~0.1-0.3 s at the control point cap, not interruptible itself) runs where it can be
        abandoned: the budget is polled every ``kkt.POLL_INTERVAL_S`` while it runs, and a
        spent one (deadline or cancel) raises
        :class:`~biastar_ms_ros.planning.budget.PlanInterrupted` at once."""
        self.solve_time_limit_s()
        if self.budget is None:
            return solve_kkt(problem, points, durations)
        budget = self.budget

        def poll() -> None:
            budget.check("smoothing", "the KKT factorisation was abandoned")

        return solve_kkt(problem, points, durations, poll)

    def solve_osqp(self, problem: MinimumSnapProblem, points: np.ndarray, durations: np.ndarray) -> tuple[np.ndarray, str]:
        """OSQP solve of both axes (:func:`~.min_snap.solvers.osqp.solve_osqp`, the problem's
        OSQP object reused) -> ((S, 8, 2), status string), every solve told
        :meth:`solve_time_limit_s`.

        Raises :class:`MinSnapError` if OSQP is unavailable, does not report 'solved', or
        the returned point violates the equality constraints.
        """
        return solve_osqp(problem, points, durations, self.osqp_defaults, self.solve_time_limit_s,
                          self.interrupted)

    def solve_corridor(self, lo: np.ndarray, hi: np.ndarray, start: np.ndarray, goal: np.ndarray,
                       tn: np.ndarray, seeds: np.ndarray, seed_weights: np.ndarray,
                       junction_weight: float, acceleration_weight: float,
                       poll: Optional[Callable[[], None]] = None) -> Optional[tuple[np.ndarray, int]]:
        """The whole corridor QP without limit polygons in one banded interior point solve
        (:func:`~.corridor.solvers.knots.solve_corridor`, same arguments) -> (control points
        (M, 8, 2) cells, steps), or None when it does not converge (the corridor then solves
        it in windows).  ``poll`` is called before every step (the budget)."""
        return solve_corridor(lo, hi, start, goal, tn, seeds, seed_weights, junction_weight,
                              acceleration_weight, poll)

    def open_qp(self, p_triu: sp.csc_matrix, q: np.ndarray, a: sp.csc_matrix, lower: np.ndarray,
                upper: np.ndarray, overrides: Optional[dict] = None) -> "OsqpProblem":
        """A general QP  min 1/2 x'Px + q'x  s.t.  l <= Ax <= u  (the corridor's), set up in
        OSQP and kept for warm-started re-solves (:class:`OsqpProblem`).  Raises
        :class:`MinSnapError` if OSQP is unavailable or rejects the data."""
        return OsqpProblem(p_triu, q, a, lower, upper,
                           dict(self.osqp_defaults, **(overrides or {})),
                           time_limit_s=self.solve_time_limit_s, interrupted=self.interrupted)


_DEFAULT_BACKEND = QpBackend()


def default_backend() -> QpBackend:
    """The backend used where none is passed (the one set by :func:`using_backend`)."""
    return _DEFAULT_BACKEND


@contextlib.contextmanager
def using_backend(backend: QpBackend) -> Iterator[QpBackend]:
    """Within the ``with`` block, :func:`default_backend` is ``backend`` (process-wide:
    for code that builds its own planner, e.g. the ROS node under test)."""
    global _DEFAULT_BACKEND
    previous, _DEFAULT_BACKEND = _DEFAULT_BACKEND, backend
    try:
        yield backend
    finally:
        _DEFAULT_BACKEND = previous
