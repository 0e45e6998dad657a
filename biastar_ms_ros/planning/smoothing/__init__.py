"""Stage 3 of BiA*-MS: smoothing the critical nodes into a timed trajectory.

One protocol (:mod:`.base`: :class:`~.base.Smoother`, the options, one collision check of a
curve, one result builder), one registry (:mod:`.registry`, :data:`SMOOTHERS`), one dispatch
(:mod:`.safe`, :func:`smooth_safe`) and the smoothers:

* :mod:`.min_snap`: the paper's minimum snap (eq. 11-18): the problem, one module per solver
  (banded, OSQP, KKT), the time allocation and the collision repair loop;
* :mod:`.corridor`: minimum snap over Bezier pieces inside boxes of free cells;
* :mod:`.bezier`: the paper's baseline (eq. 19); :mod:`.stop_and_turn`: no smoothing.

Shared: :mod:`.bernstein` (the bases), :mod:`.polynomial` (the piecewise polynomial),
:mod:`.backend` (the QP solver backend, passed in), :mod:`.osqp_interface`, :mod:`.errors`.
"""

from .base import SmoothingOptions, SmoothResult
from .registry import SMOOTHERS
from .safe import smooth_safe, warm_up

__all__ = ["SMOOTHERS", "SmoothResult", "SmoothingOptions", "smooth_safe", "warm_up"]
