"""The corridor smoother (GCOPTER's shape: corridor generation, optimisation and the
trajectory apart, the corridor travelling between them as plain data):

* :mod:`.boxes`, :mod:`.pieces`: the boxes of free cells along the polyline and the pieces
  that follow them;
* :mod:`.problem`: the QP (minimum snap over Bezier pieces inside the boxes);
* :mod:`.solvers`: OSQP (short corridors), the banded interior point solve and the windows
  (long corridors);
* :mod:`.timing`, :mod:`.retime`: the first times and the time-optimal retiming;
* :mod:`.smoother`: :func:`~.smoother.corridor_trajectory`, the whole pipeline;
  :mod:`.options`: its settings and results.
"""

from .options import Corridor, CorridorOptions, CorridorResult

__all__ = ["Corridor", "CorridorOptions", "CorridorResult"]
