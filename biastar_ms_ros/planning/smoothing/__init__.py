"""Stage 3 of BiA*-MS: smoothing the critical nodes into a timed trajectory.

One concern per module: :mod:`.polynomial` (degree-7 algebra, the piecewise polynomial),
:mod:`.time_allocation` (segment durations, speed profiles), :mod:`.qp` (the minimum snap
problem, eq. 11-18), :mod:`.osqp_backend` (the solver backend object), :mod:`.banded`
(the exact O(S) solve), :mod:`.min_snap` (the paper's smoother), :mod:`.bezier` (the
paper's baseline, eq. 19), :mod:`.stop_and_turn`, and :mod:`.safe` (the collision check /
repair loop and the one smoother registry, :data:`~.safe.SMOOTHERS`).
"""

from .safe import SMOOTHERS, SmoothingOptions, SmoothResult, smooth_safe

__all__ = ["SMOOTHERS", "SmoothResult", "SmoothingOptions", "smooth_safe"]
