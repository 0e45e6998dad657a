"""The KKT solver of minimum snap: the exact optimum of the equality-constrained QP.

The KKT system [[2H, A^T], [A, 0]] [c; lambda] = [0; b] of the scaled problem
(:class:`~..problem.MinimumSnapProblem`) solved with a sparse LU (scipy ``splu``), both
axes as two right-hand sides of one factorisation.  No dense inverse anywhere.  The
fallback of the banded and OSQP solvers; one factorisation, not interruptible (~0.1 s at
the control point cap).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ....polyline import as_points
from ...errors import MinSnapError
from ..problem import MinimumSnapProblem, check_solution


def solve_kkt(problem: MinimumSnapProblem, points: np.ndarray, durations: np.ndarray) -> np.ndarray:
    """Exact solve of the KKT system (sparse LU, both axes at once) -> (S, 8, 2)
    tau-coefficients (metres), verified against the constraints.  ``points`` (S+1, 2)
    metres, ``durations`` (S,) seconds.  Raises :class:`MinSnapError` when it fails."""
    pts = as_points(points)
    a, b, zscale, origin = problem.scaled(pts, durations)
    kkt = sp.bmat([[problem.p_full, a.T], [a, None]], format="csc")
    rhs = np.vstack((np.zeros((problem.num_vars, 2)), b))
    try:
        lu = spla.splu(kkt)
        sol = lu.solve(rhs)
    except Exception as exc:  # singular matrix etc.
        raise MinSnapError(f"KKT solve failed: {exc}") from exc
    if not np.all(np.isfinite(sol)):
        raise MinSnapError("KKT solve produced non-finite values")
    coeffs = problem.unscale(sol[: problem.num_vars], zscale, origin)
    check_solution(coeffs, durations, pts, "KKT")
    return coeffs
