"""The OSQP solver of minimum snap: the paper's tool on the sparse QP (all constraints
l = u).

ADMM runs to eps_abs = eps_rel = 1e-6, then polishing solves the reduced KKT system, which
for this equality-constrained problem gives the solution to ~1e-10 relative (tighter ADMM
tolerances only cost iterations).  The answer is verified: status 'solved' and physical
constraint violations below :data:`~..problem.ACCEPT_TOL`.  The OSQP object is reused for
the second axis (only l/u change) and across re-solves with new times or points of the
same :class:`~..problem.MinimumSnapProblem` (``update(Ax=..., l=..., u=...)``; P is
constant).  Every solve gets ``time_limit_s()`` (seconds; None: unbounded) as OSQP's
``time_limit``; one stopped by it raises ``interrupted(detail)`` (the plan's
:class:`~biastar_ms_ros.planning.budget.PlanInterrupted`), never a fallback.
"""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from ....polyline import as_points
from ....budget import PlanInterrupted
from ...errors import MinSnapError
from ...osqp_interface import (OSQP_DEFAULT_RHO, new_osqp, osqp_legacy, osqp_module,
                               osqp_settings, reset_rho, set_time_limit, solve_call,
                               solve_status, timed_out)
from ..problem import MinimumSnapProblem, check_solution


def solve_osqp(problem: MinimumSnapProblem, points: np.ndarray, durations: np.ndarray,
               defaults: dict, time_limit_s: Callable[[], Optional[float]],
               interrupted: Callable[[str], PlanInterrupted]) -> tuple[np.ndarray, str]:
    """OSQP solve of both axes (the problem's OSQP object reused) -> ((S, 8, 2)
    tau-coefficients in metres, status string).

    Args:
        problem: the scaled problem of S segments; points (S+1, 2) metres; durations (S,) s.
        defaults: OSQP settings under the problem's own overrides (osqp 1.x names).
        time_limit_s: called before the set-up and before every solve: OSQP's
            ``time_limit`` (seconds) or None (unbounded); it raises when nothing is left.
        interrupted: the exception (detail -> PlanInterrupted) of a solve OSQP stopped at its
            time limit.

    Raises :class:`MinSnapError` if OSQP is unavailable, does not report 'solved', or the
    returned point violates the equality constraints; ``interrupted(...)`` when OSQP
    stopped at its time limit.
    """
    osqp = osqp_module()
    pts = as_points(points)
    a, b, zscale, origin = problem.scaled(pts, durations)
    legacy = osqp_legacy(osqp)
    try:
        if problem.osqp is None:
            solver = new_osqp(osqp)
            settings = osqp_settings(problem.user_osqp_settings, legacy, defaults)
            limit = time_limit_s()  # before the set-up: OSQP counts it too
            if limit is not None:
                settings["time_limit"] = limit
            solver.setup(problem.p_triu, np.zeros(problem.num_vars), a, b[:, 0], b[:, 0].copy(),
                         **settings)
            problem.osqp = solver
            problem.osqp_setups += 1
        else:
            problem.osqp.update(Ax=a.data.copy())
            problem.osqp.update(l=b[:, 0].copy(), u=b[:, 0].copy())
            problem.osqp_updates += 1
        z = np.zeros((problem.num_vars, 2))
        statuses = []
        rho = float(osqp_settings(problem.user_osqp_settings, False, defaults).get("rho", OSQP_DEFAULT_RHO))
        for axis in (0, 1):
            if axis == 1:
                problem.osqp.update(l=b[:, 1].copy(), u=b[:, 1].copy())
            if axis == 1 or problem.osqp_updates:
                reset_rho(problem.osqp, rho)
                limit = time_limit_s()
                if limit is not None:
                    set_time_limit(problem.osqp, limit)
            res = solve_call(problem.osqp)
            ok, status = solve_status(res)
            statuses.append(status)
            if not ok and timed_out(res):
                raise interrupted(f"OSQP stopped at its time limit (axis {'xy'[axis]}, "
                                  f"status '{status}')")
            if not ok:
                raise MinSnapError(f"OSQP status '{status}' (axis {'xy'[axis]})")
            x = np.asarray(res.x, dtype=float)
            if x.shape != (problem.num_vars,) or not np.isfinite(x).all():
                raise MinSnapError("OSQP returned no finite solution")
            z[:, axis] = x
    except (MinSnapError, PlanInterrupted):
        raise
    except Exception as exc:
        problem.osqp = None
        raise MinSnapError(f"OSQP error: {exc}") from exc
    coeffs = problem.unscale(z, zscale, origin)
    check_solution(coeffs, durations, pts, "OSQP")
    return coeffs, statuses[-1]
