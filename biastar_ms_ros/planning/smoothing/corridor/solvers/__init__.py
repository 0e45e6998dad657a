"""The solvers of the corridor QP, one module each: :mod:`.osqp` (OSQP on the whole QP, short
corridors), :mod:`.knots` (the banded interior point solve of a long corridor in Hermite
knot variables), :mod:`.ipm` (the same QP through its banded KKT system: the reference the
tests compare with; its band LDL^T kernels) and
:mod:`.windows` (OSQP in overlapping windows, the long corridor's fallback).  Their names:
:data:`~..options.CORRIDOR_SOLVERS`.
"""
