"""The solvers of the minimum snap QP, one module each: :mod:`.banded` (the exact optimum by
elimination, O(S), the default), :mod:`.osqp` (OSQP, the paper's tool) and :mod:`.kkt` (the
exact KKT system by sparse LU, the fallback of both).  The backend object that runs them
(and that tests replace) is :class:`~...backend.QpBackend`.
"""

#: The solvers of the minimum snap QP (``solver=``; the first is the default):
#: 'banded' = the exact optimum by elimination, 'osqp' = OSQP (the paper's solver; same
#: optimum within its tolerance), 'kkt' = the exact KKT system by sparse LU.
QP_SOLVERS = ("banded", "osqp", "kkt")
