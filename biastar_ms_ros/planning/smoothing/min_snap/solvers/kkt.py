"""The KKT solver of minimum snap: the exact optimum of the equality-constrained QP.

The KKT system [[2H, A^T], [A, 0]] [c; lambda] = [0; b] of the scaled problem
(:class:`~..problem.MinimumSnapProblem`) solved with a sparse LU (scipy ``splu``), both
axes as two right-hand sides of one factorisation.  No dense inverse anywhere.  The
fallback of the banded and OSQP solvers.

The factorisation is one C call (SuperLU, ~0.1-0.3 s at the 5000-control-point cap) that
cannot be polled.  With a budget it runs where it can be abandoned: on one worker thread
(SuperLU releases the GIL), while the caller polls the budget every
:data:`POLL_INTERVAL_S`; a spent budget raises at once and leaves the factorisation to
finish on the worker, its result dropped.  So a bounded solve returns within one poll of
its deadline, whatever the problem size, and at most ONE factorisation runs on the worker
at a time (a solve that finds the worker busy with an abandoned one waits for it, polled
the same way).  Without a budget the solve runs in the caller's thread.
"""

from __future__ import annotations

import concurrent.futures
import threading
from typing import Callable, Optional

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ....budget import PlanInterrupted
from ....polyline import as_points
from ...errors import MinSnapError
from ..problem import MinimumSnapProblem, check_solution

#: Seconds between two polls of the budget while the factorisation runs on the worker.
POLL_INTERVAL_S = 0.002

_WORKER: Optional[concurrent.futures.ThreadPoolExecutor] = None
_WORKER_LOCK = threading.Lock()


def _worker() -> concurrent.futures.ThreadPoolExecutor:
    """The one thread the bounded factorisations run on (created at the first use)."""
    global _WORKER
    with _WORKER_LOCK:
        if _WORKER is None:
            _WORKER = concurrent.futures.ThreadPoolExecutor(max_workers=1,
                                                            thread_name_prefix="kkt-lu")
        return _WORKER


def _factor_and_solve(kkt: sp.csc_matrix, rhs: np.ndarray) -> np.ndarray:
    """LU of ``kkt`` and the solution for both right-hand sides (the uninterruptible step)."""
    return spla.splu(kkt).solve(rhs)


def solve_kkt(problem: MinimumSnapProblem, points: np.ndarray, durations: np.ndarray,
              poll: Optional[Callable[[], None]] = None) -> np.ndarray:
    """Exact solve of the KKT system (sparse LU, both axes at once) -> (S, 8, 2)
    tau-coefficients (metres), verified against the constraints.  ``points`` (S+1, 2)
    metres, ``durations`` (S,) seconds.

    ``poll``: None (run here, unbounded) or a callable that raises when the plan's budget
    is spent (:class:`~biastar_ms_ros.planning.budget.PlanInterrupted`): the factorisation
    then runs on the worker thread and ``poll`` is called before it and every
    :data:`POLL_INTERVAL_S` while it runs; whatever ``poll`` raises propagates and the
    factorisation is abandoned (module doc).  Raises :class:`MinSnapError` when it fails."""
    pts = as_points(points)
    a, b, zscale, origin = problem.scaled(pts, durations)
    kkt = sp.bmat([[problem.p_full, a.T], [a, None]], format="csc")
    rhs = np.vstack((np.zeros((problem.num_vars, 2)), b))
    try:
        if poll is None:
            sol = _factor_and_solve(kkt, rhs)
        else:
            poll()
            future = _worker().submit(_factor_and_solve, kkt, rhs)
            while True:
                try:
                    sol = future.result(timeout=POLL_INTERVAL_S)
                    break
                except concurrent.futures.TimeoutError:
                    try:
                        poll()
                    except BaseException:
                        future.cancel()  # not started yet: never runs; else runs out, dropped
                        raise
    except PlanInterrupted:
        raise
    except Exception as exc:  # singular matrix etc.
        raise MinSnapError(f"KKT solve failed: {exc}") from exc
    if not np.all(np.isfinite(sol)):
        raise MinSnapError("KKT solve produced non-finite values")
    if poll is not None:
        poll()
    coeffs = problem.unscale(sol[: problem.num_vars], zscale, origin)
    check_solution(coeffs, durations, pts, "KKT")
    return coeffs
