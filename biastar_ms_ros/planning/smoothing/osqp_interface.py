"""The OSQP interface of the smoothers: settings, set-up, status, time limit, and a general
QP kept for warm-started re-solves (:class:`OsqpProblem`, the corridor's).

Supports osqp 0.6.x and 1.x (setting names ``polish``/``polishing``,
``warm_start``/``warm_starting``; ``solve()`` with or without ``raise_error``; status via
``status_val == 1``).  A solve that OSQP stops at its ``time_limit`` (seconds, handed in by the
caller: what the plan has left) raises the caller's
:class:`~biastar_ms_ros.planning.budget.PlanInterrupted`, never returns an unchecked iterate.
"""

from __future__ import annotations

import functools
from typing import Callable, Optional

import numpy as np

from ..budget import UNLIMITED, PlanInterrupted
from .errors import MinSnapError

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


def osqp_module():
    try:
        import osqp  # noqa: F401
    except Exception as exc:  # pragma: no cover - depends on the installation
        raise MinSnapError(f"osqp not available: {exc}") from exc
    return osqp


#: The shortest ``time_limit`` handed to OSQP (seconds): it rejects 0 (which would also mean
#: "no limit" in 0.6) and prints on stdout for values <= 0.
MIN_OSQP_TIME_LIMIT_S = 1e-6


@functools.lru_cache(maxsize=1)
def osqp_algebra() -> Optional[str]:
    """The algebra osqp 1.x would pick by default (None: 0.6 / not selectable).

    ``osqp.OSQP()`` without ``algebra`` looks the default up on every construction by
    trying to import the 'cuda' and 'mkl' extension modules; failed imports are not
    cached, so every setup searched ``sys.path`` again.  Resolved once per
    process with osqp's own ``default_algebra()`` (same choice, including the
    ``OSQP_ALGEBRA_BACKEND`` environment variable) and passed explicitly.
    """
    try:
        from osqp import interface
        return str(interface.default_algebra())
    except Exception:  # noqa: BLE001 - osqp 0.6 or an unusual build: let osqp decide
        return None


def new_osqp(osqp):
    """``osqp.OSQP()`` with the cached default algebra when the interface accepts it."""
    algebra = None if osqp_legacy(osqp) else osqp_algebra()
    if algebra is not None:
        try:
            return osqp.OSQP(algebra=algebra)
        except TypeError:  # pragma: no cover - an interface without the keyword
            pass
    return osqp.OSQP()


def osqp_legacy(osqp) -> bool:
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


def solve_call(solver):
    try:
        return solver.solve(raise_error=False)
    except TypeError:  # osqp 0.6: no raise_error argument
        return solver.solve()


#: OSQP's default initial rho (same in 0.6 and 1.x).
OSQP_DEFAULT_RHO = 0.1


def reset_rho(solver, rho: float) -> None:
    """Set rho back to its initial value before a re-solve.

    Adaptive rho ends a solve at whatever suited that problem; starting the other axis or
    new times from there takes many more iterations (docs/decisions.md).  Best effort:
    older interfaces without ``update_settings(rho=...)`` keep the adapted value.
    """
    try:
        solver.update_settings(rho=float(rho))
    except Exception:  # noqa: BLE001 - only a speed hint
        pass


def timed_out(res) -> bool:
    """Whether OSQP stopped at its ``time_limit`` (status 'run time limit reached'; status
    value 8 in osqp 1.x, -6 in 0.6)."""
    return "time limit" in str(getattr(res.info, "status", "")).lower()


def set_time_limit(solver, seconds: float) -> None:
    """OSQP's ``time_limit`` for the next solve (seconds, > 0; it includes the set-up or update
    time since the last solve)."""
    solver.update_settings(time_limit=float(seconds))


def solve_status(res) -> tuple[bool, str]:
    info = res.info
    status = str(getattr(info, "status", "unknown"))
    val = getattr(info, "status_val", None)
    try:
        ok = int(val) == 1
    except (TypeError, ValueError):
        ok = status.strip().lower() == "solved"
    return ok, status


class OsqpProblem:
    """One OSQP problem of a fixed sparsity, re-solved with new values (warm started).

    ``update(px=..., ax=..., lower=..., upper=...)`` changes the data (same sparsity: the
    ``data`` arrays of matrices built the same way); ``solve()`` returns
    (ok, status, x).  Works with osqp 0.6 and 1.x.  ``time_limit_s``: called before every
    solve (:meth:`~.backend.QpBackend.solve_time_limit_s`), its value is OSQP's ``time_limit``;
    a solve stopped by it raises ``interrupted(detail)`` (a
    :class:`~biastar_ms_ros.planning.budget.PlanInterrupted`; by default a ``timeout`` of
    stage ``smoothing``).
    """

    def __init__(self, p_triu, q, a, lower, upper, settings: dict,
                 time_limit_s: Optional[Callable[[], Optional[float]]] = None,
                 interrupted: Optional[Callable[[str], PlanInterrupted]] = None):
        osqp = osqp_module()
        legacy = osqp_legacy(osqp)
        self.solves = 0
        self._time_limit_s = time_limit_s
        self._interrupted = interrupted or (lambda detail: UNLIMITED.interrupted("smoothing", detail))
        self._fresh = True  # set up, not solved yet: the set-up carries the time limit
        settings = osqp_settings(settings, legacy)
        limit = None if time_limit_s is None else time_limit_s()
        if limit is not None:
            settings["time_limit"] = limit
        try:
            self._solver = new_osqp(osqp)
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
        """(solved, OSQP status, x or None); raises ``interrupted(...)`` when the time limit
        stopped it (or nothing was left)."""
        limit = None
        if self._time_limit_s is not None and not self._fresh:
            limit = self._time_limit_s()
        self._fresh = False
        self.solves += 1
        try:
            if limit is not None:
                set_time_limit(self._solver, limit)
            res = solve_call(self._solver)
        except Exception as exc:  # noqa: BLE001
            return False, f"OSQP error: {exc}", None
        ok, status = solve_status(res)
        if not ok and timed_out(res):
            raise self._interrupted(f"OSQP stopped at its time limit (status '{status}')")
        x = getattr(res, "x", None)
        if ok and (x is None or not np.isfinite(np.asarray(x, dtype=float)).all()):
            return False, "OSQP returned no finite solution", None
        return ok, status, (np.asarray(x, dtype=float) if ok else None)
