"""The solver backend of the minimum snap QP: the exact banded solve (default), OSQP, and
the exact KKT solve behind both.

* :meth:`QpBackend.solve_banded`: the QP's exact optimum by eliminating its equality
  constraints (:func:`~.banded.solve_coefficients_banded`, O(S)), verified like the others.
* :meth:`QpBackend.solve_osqp`: OSQP on the sparse QP (all constraints l = u).  ADMM runs
  to eps_abs = eps_rel = 1e-6, then polishing solves the reduced KKT system, which for this
  equality-constrained problem gives the solution to ~1e-10 relative (tighter ADMM
  tolerances only cost iterations).  The answer is verified: status 'solved' and physical
  constraint violations below ``qp.ACCEPT_TOL``.  The OSQP object is reused for the second
  axis (only l/u change) and across re-solves with new times or points of the same
  :class:`~.qp.MinimumSnapSolver` (``update(Ax=..., l=..., u=...)``; P is constant).
  Supports osqp 0.6.x and 1.x (setting names ``polish``/``polishing``,
  ``warm_start``/``warm_starting``; ``solve()`` with or without ``raise_error``; status via
  ``status_val == 1``).
* :meth:`QpBackend.solve_kkt`: the KKT system [[2H, A^T], [A, 0]] [c; lambda] = [0; b]
  solved with a sparse LU (scipy ``splu``), both axes as two right-hand sides of one
  factorisation.  No dense inverse anywhere.

Time budget: a backend bound to a clock (:meth:`QpBackend.bounded`, ``time_left_s``: seconds
left for the plan) hands every OSQP solve -- minimum snap's and the general QPs of
:meth:`QpBackend.open_qp` (the corridor's) -- what is left as OSQP's ``time_limit``
(:meth:`QpBackend.solve_time_limit_s`), so one long solve stops at the plan's deadline.  A
solve stopped that way (or with nothing left before it starts) raises :class:`QpTimeLimit`:
never a fallback to the (unbounded) KKT solve, never an unchecked iterate.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
from dataclasses import dataclass, field
from typing import Callable, Iterator, Optional

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..polyline import as_points
from .banded import solve_coefficients_banded
from .qp import MinimumSnapSolver, MinSnapError, _check_solution

#: OSQP settings of every minimum snap solve (osqp 1.x names).
DEFAULT_OSQP_SETTINGS = {
    "eps_abs": 1e-6,
    "eps_rel": 1e-6,
    "max_iter": 4000,
    "polishing": True,
    "polish_refine_iter": 10,
    "warm_starting": True,
    "verbose": False,
}


_RENAMED_OSQP_SETTINGS = {"polishing": "polish", "warm_starting": "warm_start"}  # 1.x -> 0.6


def _osqp_module():
    try:
        import osqp  # noqa: F401
    except Exception as exc:  # pragma: no cover - depends on the installation
        raise MinSnapError(f"osqp not available: {exc}") from exc
    return osqp


class QpTimeLimit(RuntimeError):
    """A QP solve ran out of the time it was given (OSQP's ``time_limit``, or none left before
    it started).  Not a :class:`MinSnapError`: the smoothers do not fall back on it; the
    planner maps it to ``timeout`` (or ``cancelled``)."""


#: The shortest ``time_limit`` handed to OSQP (seconds): it rejects 0 (which would also mean
#: "no limit" in 0.6) and prints on stdout for values <= 0.
MIN_OSQP_TIME_LIMIT_S = 1e-6


@functools.lru_cache(maxsize=1)
def _osqp_algebra() -> Optional[str]:
    """The algebra osqp 1.x would pick by default (None: 0.6 / not selectable).

    ``osqp.OSQP()`` without ``algebra`` looks the default up on every construction by
    trying to import the 'cuda' and 'mkl' extension modules; failed imports are not
    cached, so that search of ``sys.path`` cost ~0.5 ms per setup.  Resolved once per
    process with osqp's own ``default_algebra()`` (same choice, including the
    ``OSQP_ALGEBRA_BACKEND`` environment variable) and passed explicitly.
    """
    try:
        from osqp import interface
        return str(interface.default_algebra())
    except Exception:  # noqa: BLE001 - osqp 0.6 or an unusual build: let osqp decide
        return None


def _new_osqp(osqp):
    """``osqp.OSQP()`` with the cached default algebra when the interface accepts it."""
    algebra = None if _osqp_legacy(osqp) else _osqp_algebra()
    if algebra is not None:
        try:
            return osqp.OSQP(algebra=algebra)
        except TypeError:  # pragma: no cover - an interface without the keyword
            pass
    return osqp.OSQP()


def _osqp_legacy(osqp) -> bool:
    version = str(getattr(osqp, "__version__", "1"))
    return version.split(".")[0] == "0"


def osqp_settings(user: Optional[dict], legacy: bool,
                  defaults: Optional[dict] = None) -> dict:
    """``defaults`` (None: :data:`DEFAULT_OSQP_SETTINGS`) merged with ``user``; names
    translated for osqp 0.6 / 1.x."""
    merged = dict(DEFAULT_OSQP_SETTINGS if defaults is None else defaults)
    for k, v in (user or {}).items():
        new = {old: new for new, old in _RENAMED_OSQP_SETTINGS.items()}.get(k, k)
        merged[new] = v
    if legacy:
        merged = {_RENAMED_OSQP_SETTINGS.get(k, k): v for k, v in merged.items()}
    return merged


def _osqp_solve_call(solver):
    try:
        return solver.solve(raise_error=False)
    except TypeError:  # osqp 0.6: no raise_error argument
        return solver.solve()


#: OSQP's default initial rho (same in 0.6 and 1.x).
_OSQP_DEFAULT_RHO = 0.1


def _osqp_reset_rho(solver, rho: float) -> None:
    """Set rho back to its initial value before a re-solve.

    Adaptive rho ends a solve at whatever suited that problem (1e-6 after one axis of a
    2000-segment problem); starting the other axis or new times from there took 20-30x
    more iterations.  Best effort: older interfaces without ``update_settings(rho=...)``
    keep the adapted value.
    """
    try:
        solver.update_settings(rho=float(rho))
    except Exception:  # noqa: BLE001 - only a speed hint
        pass


def _osqp_timed_out(res) -> bool:
    """Whether OSQP stopped at its ``time_limit`` (status 'run time limit reached'; status
    value 8 in osqp 1.x, -6 in 0.6)."""
    return "time limit" in str(getattr(res.info, "status", "")).lower()


def _osqp_set_time_limit(solver, seconds: float) -> None:
    """OSQP's ``time_limit`` for the next solve (seconds, > 0; it includes the set-up or update
    time since the last solve)."""
    solver.update_settings(time_limit=float(seconds))


def _osqp_status(res) -> tuple[bool, str]:
    info = res.info
    status = str(getattr(info, "status", "unknown"))
    val = getattr(info, "status_val", None)
    try:
        ok = int(val) == 1
    except (TypeError, ValueError):
        ok = status.strip().lower() == "solved"
    return ok, status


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
        time_left_s: None (no limit), or a callable returning the seconds left for the
            caller's work (the planner's deadline minus now); see :meth:`bounded`.
    """

    osqp_defaults: dict = field(default_factory=lambda: dict(DEFAULT_OSQP_SETTINGS))
    time_left_s: Optional[Callable[[], float]] = None

    def bounded(self, time_left_s: Optional[Callable[[], float]]) -> "QpBackend":
        """A copy of this backend (same class and settings) whose OSQP solves stop when
        ``time_left_s()`` (seconds) runs out; None: unbounded."""
        return dataclasses.replace(self, time_left_s=time_left_s)

    def solve_time_limit_s(self) -> Optional[float]:
        """The ``time_limit`` (seconds) of the OSQP solve about to run: what ``time_left_s``
        says (at least :data:`MIN_OSQP_TIME_LIMIT_S`), None when unbounded.  Raises
        :class:`QpTimeLimit` when nothing is left (the solve is not started)."""
        if self.time_left_s is None:
            return None
        left = float(self.time_left_s())
        if not left > 0.0:  # also NaN
            raise QpTimeLimit("time limit reached before a QP solve")
        return max(left, MIN_OSQP_TIME_LIMIT_S)

    def solve_banded(self, points: np.ndarray, durations: np.ndarray) -> np.ndarray:
        """The exact optimum by elimination (:func:`~.banded.solve_coefficients_banded`,
        O(S), a few ms at the control point cap) -> (S, 8, 2); verified against the
        constraints.  Not interruptible: bounded, it is not started when no time is left
        (:class:`QpTimeLimit`).  Raises :class:`MinSnapError` when it fails."""
        self.solve_time_limit_s()
        pts = as_points(points)
        coeffs = solve_coefficients_banded(pts, durations)
        _check_solution(coeffs, durations, pts, "banded")
        return coeffs

    def solve_kkt(self, problem: MinimumSnapSolver, points: np.ndarray, durations: np.ndarray) -> np.ndarray:
        """Exact solve of the KKT system (sparse LU, both axes at once) -> (S, 8, 2).  One
        factorisation, not interruptible (~0.1 s at the control point cap): bounded, it is
        not started when no time is left (:class:`QpTimeLimit`)."""
        self.solve_time_limit_s()
        pts = as_points(points)
        a, b, zscale, origin = problem._scaled(pts, durations)
        kkt = sp.bmat([[problem._p_full, a.T], [a, None]], format="csc")
        rhs = np.vstack((np.zeros((problem.num_vars, 2)), b))
        try:
            lu = spla.splu(kkt)
            sol = lu.solve(rhs)
        except Exception as exc:  # singular matrix etc.
            raise MinSnapError(f"KKT solve failed: {exc}") from exc
        if not np.all(np.isfinite(sol)):
            raise MinSnapError("KKT solve produced non-finite values")
        coeffs = problem._unscale(sol[: problem.num_vars], zscale, origin)
        _check_solution(coeffs, durations, pts, "KKT")
        return coeffs

    def solve_osqp(self, problem: MinimumSnapSolver, points: np.ndarray, durations: np.ndarray) -> tuple[np.ndarray, str]:
        """OSQP solve of both axes (solver object reused) -> ((S, 8, 2), status string).

        Raises :class:`MinSnapError` if OSQP is unavailable, does not report 'solved', or
        the returned point violates the equality constraints.
        """
        osqp = _osqp_module()
        pts = as_points(points)
        a, b, zscale, origin = problem._scaled(pts, durations)
        legacy = _osqp_legacy(osqp)
        try:
            if problem._osqp is None:
                solver = _new_osqp(osqp)
                settings = osqp_settings(problem.user_osqp_settings, legacy, self.osqp_defaults)
                limit = self.solve_time_limit_s()  # before the set-up: OSQP counts it too
                if limit is not None:
                    settings["time_limit"] = limit
                solver.setup(problem._p_triu, np.zeros(problem.num_vars), a, b[:, 0], b[:, 0].copy(),
                             **settings)
                problem._osqp = solver
                problem.osqp_setups += 1
            else:
                problem._osqp.update(Ax=a.data.copy())
                problem._osqp.update(l=b[:, 0].copy(), u=b[:, 0].copy())
                problem.osqp_updates += 1
            z = np.zeros((problem.num_vars, 2))
            statuses = []
            rho = float(osqp_settings(problem.user_osqp_settings, False, self.osqp_defaults).get("rho", _OSQP_DEFAULT_RHO))
            for axis in (0, 1):
                if axis == 1:
                    problem._osqp.update(l=b[:, 1].copy(), u=b[:, 1].copy())
                if axis == 1 or problem.osqp_updates:
                    _osqp_reset_rho(problem._osqp, rho)
                    limit = self.solve_time_limit_s()
                    if limit is not None:
                        _osqp_set_time_limit(problem._osqp, limit)
                res = _osqp_solve_call(problem._osqp)
                ok, status = _osqp_status(res)
                statuses.append(status)
                if not ok and _osqp_timed_out(res):
                    raise QpTimeLimit(f"OSQP stopped at its time limit (axis {'xy'[axis]}, "
                                      f"status '{status}')")
                if not ok:
                    raise MinSnapError(f"OSQP status '{status}' (axis {'xy'[axis]})")
                x = np.asarray(res.x, dtype=float)
                if x.shape != (problem.num_vars,) or not np.isfinite(x).all():
                    raise MinSnapError("OSQP returned no finite solution")
                z[:, axis] = x
        except (MinSnapError, QpTimeLimit):
            raise
        except Exception as exc:
            problem._osqp = None
            raise MinSnapError(f"OSQP error: {exc}") from exc
        coeffs = problem._unscale(z, zscale, origin)
        _check_solution(coeffs, durations, pts, "OSQP")
        return coeffs, statuses[-1]


    def open_qp(self, p_triu: sp.csc_matrix, q: np.ndarray, a: sp.csc_matrix, lower: np.ndarray,
                upper: np.ndarray, overrides: Optional[dict] = None) -> "OsqpProblem":
        """A general QP  min 1/2 x'Px + q'x  s.t.  l <= Ax <= u  (the corridor's), set up in
        OSQP and kept for warm-started re-solves (:class:`OsqpProblem`).  Raises
        :class:`MinSnapError` if OSQP is unavailable or rejects the data."""
        return OsqpProblem(p_triu, q, a, lower, upper,
                           dict(self.osqp_defaults, **(overrides or {})),
                           time_limit_s=self.solve_time_limit_s)


class OsqpProblem:
    """One OSQP problem of a fixed sparsity, re-solved with new values (warm started).

    ``update(px=..., ax=..., lower=..., upper=...)`` changes the data (same sparsity: the
    ``data`` arrays of matrices built the same way); ``solve()`` returns
    (ok, status, x).  Works with osqp 0.6 and 1.x.  ``time_limit_s``: called before every
    solve (:meth:`QpBackend.solve_time_limit_s`), its value is OSQP's ``time_limit``;
    a solve stopped by it raises :class:`QpTimeLimit`.
    """

    def __init__(self, p_triu, q, a, lower, upper, settings: dict,
                 time_limit_s: Optional[Callable[[], Optional[float]]] = None):
        osqp = _osqp_module()
        legacy = _osqp_legacy(osqp)
        self.solves = 0
        self._time_limit_s = time_limit_s
        self._fresh = True  # set up, not solved yet: the set-up carries the time limit
        settings = osqp_settings(settings, legacy)
        limit = None if time_limit_s is None else time_limit_s()
        if limit is not None:
            settings["time_limit"] = limit
        try:
            self._solver = _new_osqp(osqp)
            self._solver.setup(p_triu, q, a, lower, upper, **settings)
        except Exception as exc:  # noqa: BLE001 - OSQP's own validation errors
            raise MinSnapError(f"OSQP setup failed: {exc}") from exc

    def update(self, px: Optional[np.ndarray] = None, ax: Optional[np.ndarray] = None,
               lower: Optional[np.ndarray] = None, upper: Optional[np.ndarray] = None,
               q: Optional[np.ndarray] = None) -> None:
        groups = (dict(q=q), dict(Px=px, Ax=ax), dict(l=lower, u=upper))  # one update each
        try:
            for group in groups:
                kw = {k: np.asarray(v, dtype=float).copy() for k, v in group.items()
                      if v is not None}
                if kw:
                    self._solver.update(**kw)
        except Exception as exc:  # noqa: BLE001
            raise MinSnapError(f"OSQP update failed: {exc}") from exc

    def solve(self) -> tuple[bool, str, Optional[np.ndarray]]:
        """(solved, OSQP status, x or None); raises :class:`QpTimeLimit` when the time limit
        stopped it (or nothing was left)."""
        limit = None
        if self._time_limit_s is not None and not self._fresh:
            limit = self._time_limit_s()
        self._fresh = False
        self.solves += 1
        try:
            if limit is not None:
                _osqp_set_time_limit(self._solver, limit)
            res = _osqp_solve_call(self._solver)
        except Exception as exc:  # noqa: BLE001
            return False, f"OSQP error: {exc}", None
        ok, status = _osqp_status(res)
        if not ok and _osqp_timed_out(res):
            raise QpTimeLimit(f"OSQP stopped at its time limit (status '{status}')")
        x = getattr(res, "x", None)
        if ok and (x is None or not np.isfinite(np.asarray(x, dtype=float)).all()):
            return False, "OSQP returned no finite solution", None
        return ok, status, (np.asarray(x, dtype=float) if ok else None)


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
