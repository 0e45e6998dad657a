"""The whole corridor QP of a short corridor (at most ``window_pieces`` pieces).

The QP of :class:`~..problem.CorridorQp` solved by ``banded`` (the banded interior point
solve of :mod:`.knots`, when the caller gives it: no limit polygons) or by OSQP,
warm-started through the backend's ``open_qp`` (every solve ``banded`` does not converge
on): first at the given times (again without the acceleration term when OSQP ends
'solved inaccurate' with it), up to ``max_infeasible_retries`` times with 1.5 x longer times
while infeasible, then ``refine_iterations`` ratio steps (each piece's time times its use of
the limits, kept while the total drops).  Units: as the QP (cells, normalised times).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from ....trajectory import Limits
from ...backend import QpBackend
from ...bernstein import BEZIER_TO_POWER
from ...errors import CorridorFailure, MinSnapError
from ...min_snap.time_allocation import limit_neighbour_ratio, segment_limit_factors
from ..problem import CorridorQp


@dataclass
class ShortSolution:
    """The shape of a short corridor: control points (M, 8, 2) cells, the normalised piece
    times (M,) it was solved at, the QP solves and the refinement steps kept."""

    ctrl: np.ndarray
    tn: np.ndarray
    solves: int
    refine_accepted: int
    solver: str = "osqp"


def solve_short(lo: np.ndarray, hi: np.ndarray, start: np.ndarray, goal: np.ndarray,
                tn: np.ndarray, tm: float, res: float, seeds: np.ndarray,
                weights: np.ndarray, vb: float, ab: float, qp_options: dict, limits: Limits,
                backend: QpBackend, max_infeasible_retries: int, refine_iterations: int,
                stop_check: Callable[[], None], num_boxes: int,
                banded: Optional[Callable[[np.ndarray], Optional[np.ndarray]]] = None
                ) -> ShortSolution:
    """The corridor QP of M pieces (the module doc).

    Args:
        lo, hi (M, 2), start, goal (2,): as :class:`~..problem.CorridorQp` (cells);
        tn (M,): normalised piece times of the first solve; tm (s): the time unit; res
        (m per cell); seeds, weights: the junction pull; vb, ab: the limits per normalised
        time unit; qp_options: further :class:`~..problem.CorridorQp` keywords (its
        ``acceleration_weight`` is dropped once if OSQP ends inaccurate with it); limits:
        the physical limits of the refinement's factors; backend: the QP backend;
        stop_check: called before every re-solve (raises to stop); num_boxes: for the
        message; banded: the QP's solve at normalised times tn (M,) -> control points
        (M, 8, 2) cells, or None (not converged: OSQP solves it); None = OSQP only.

    ``ShortSolution.solver`` says which solved the returned shape ('interior_point' or
    'osqp').

    Raises :class:`CorridorFailure` when the QP is not solved or its solver fails.
    """
    m = tn.shape[0]
    acc_w = qp_options.get("acceleration_weight", 0.0)
    qp = CorridorQp(lo, hi, start, goal, vb, ab, backend, seeds=seeds, seed_weights=weights,
                    **qp_options)
    dropped = 0  # solves of a QP given up (with the acceleration term)
    done = {"banded": 0}  # solves by ``banded``

    def solve(qp_: CorridorQp, tn_: np.ndarray):
        """(ok, status, control points, the solver that gave them)."""
        if banded is not None:
            got = banded(tn_)
            if got is not None:
                done["banded"] += 1
                return True, "solved", got, "interior_point"
        return (*qp_.solve(tn_), "osqp")

    def factors(ctrl_cells: np.ndarray, tn_: np.ndarray) -> np.ndarray:
        """Per-piece limit factors (sampled peaks, physical units)."""
        coef = np.matmul(BEZIER_TO_POWER, ctrl_cells) * res
        return segment_limit_factors(coef, tn_ * tm, limits)

    try:
        ok, status, ctrl, which = solve(qp, tn)
        if not ok and acc_w > 0.0:  # OSQP sometimes ends 'solved inaccurate' with the term
            plain = CorridorQp(lo, hi, start, goal, vb, ab, backend, seeds=seeds,
                               seed_weights=weights, **dict(qp_options, acceleration_weight=0.0))
            ok, status, ctrl, which = solve(plain, tn)
            if ok:
                dropped, qp = qp.solves, plain
        retries = 0
        while not ok and retries < max_infeasible_retries:
            stop_check()
            retries += 1
            tn = tn * 1.5
            ok, status, ctrl, which = solve(qp, tn)
        if not ok:
            raise CorridorFailure(
                f"corridor QP not solved ({status}) with {m} piece(s) in {num_boxes} "
                f"box(es), times up to {1.5 ** retries:.3g} x the trapezoid profile's "
                "(a box too thin for the limits?)")
        accepted, gamma = 0, 1.0
        f = factors(ctrl, tn)
        best = float(tn.sum() * f.max())
        for _ in range(max(0, int(refine_iterations))):
            stop_check()
            trial = limit_neighbour_ratio(tn * f ** gamma, 5.0)
            ok2, _st, ctrl2, which2 = solve(qp, trial)
            if ok2:
                f2 = factors(ctrl2, trial)
                value = float(trial.sum() * f2.max())
                if np.isfinite(value) and value < best:
                    tn, ctrl, f, best, which = trial, ctrl2, f2, value, which2
                    accepted += 1
                    continue
            gamma *= 0.5
    except MinSnapError as exc:
        raise CorridorFailure(f"corridor QP solver failed: {exc}") from exc
    return ShortSolution(ctrl=ctrl, tn=tn, solves=qp.solves + dropped + done["banded"],
                         refine_accepted=accepted, solver=which)
