"""The solvers of the corridor QP, one module each: :mod:`.osqp` (OSQP on the whole QP, short
corridors), :mod:`.ipm` (the banded interior point solve of a long corridor) and
:mod:`.windows` (OSQP in overlapping windows, the long corridor's fallback).  Their names:
:data:`~..options.CORRIDOR_SOLVERS`.
"""
