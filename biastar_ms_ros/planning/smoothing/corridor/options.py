"""The corridor smoother's settings and results (plain data: the corridor travels between
its generation, the optimisation and the trajectory as values).

Units in the names; boxes and paths in cells of the grid frame, the polynomial in metres in
the map frame and seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..polynomial import PiecewisePolynomial

#: Most Bezier pieces of one corridor (16 variables each); longer paths get longer pieces
#: (see :func:`~.pieces.piece_polyline`).  Above ``CorridorOptions.window_pieces`` the QP
#: is solved by the long-corridor solvers (:mod:`.solvers`).
MAX_PIECES = 20000
#: Most boxes of one corridor (after merging); more -> :class:`~..errors.CorridorFailure`.
MAX_BOXES = 20000
#: The solvers of the corridor QP (``CorridorResult.solver``, ``SmoothResult.solver_used``):
#: 'osqp' = OSQP on the whole QP (up to ``window_pieces`` pieces, :mod:`.solvers.osqp`),
#: 'interior_point' = the banded interior point solve of the whole corridor
#: (:mod:`.solvers.knots`), 'osqp_windows' = OSQP in overlapping windows
#: (:mod:`.solvers.windows`).
CORRIDOR_SOLVERS = ("osqp", "interior_point", "osqp_windows")
#: The choices of ``CorridorOptions.long_solver`` (the first is the default).
LONG_SOLVERS = ("banded", "windows")
#: The choices of ``CorridorOptions.short_solver`` (the first is the default).
SHORT_SOLVERS = ("banded", "osqp")


@dataclass(frozen=True)
class CorridorOptions:
    """Settings of the corridor smoother (units in the names).

    Attributes:
        max_growth_cells: how far a box may grow past its seed per side (cells).
        margin_cells: control points stay this far inside the boxes (cells; > 0 keeps
            solver round-off from touching a blocked cell).
        piece_length_m: longest Bezier piece along the polyline (metres); 'auto' =
            max(v_max^2 / a_max, 4 cells, path length / MAX_PIECES).
        velocity_edges, acceleration_edges: sides of the regular polygons inscribed in
            the velocity / acceleration limit circles (even, >= 4; 0 = no such rows: the
            limits are then held by the exact check and time scaling alone).
        junction_weight: weight of the pull of every junction toward its point on the
            polyline (relative to the snap cost; keeps the pieces' progress even so the
            curve cruises instead of one rest-to-rest swing; 0 = pure minimum snap).
        intersection_weight: the same pull (times junction_weight) toward the centre of the
            intersection of two boxes for the junctions between boxes.
        time_allocation: 'path' = one rest-to-rest trapezoid over the whole piece polyline
            (the boxes let the curve round the corners, so no slowing down is planned at
            them; the refinement stretches what the limits need), or 'profile' (cornering
            speeds at the vertices, :func:`~..min_snap.time_allocation.allocate_segment_times`).
        refine_iterations: time refinement steps after the first feasible solve.
        retime: refit the curve to its time-optimal traversal (step 5).
        ramp_fraction: the retiming's smoothing width, as a fraction of v_max / a_max.
        max_infeasible_retries: times the QP may be re-solved with 1.5 x longer times.
        acceleration_weight: weight of int |a|^2 dt next to the snap integral, in units of
            (a_max / v_max)^4 (1/s^4; at cruise speed |a| = v^2 kappa: rounder curves).
        window_pieces: corridors of more pieces get no ratio refinement (the retiming
            sets the times) and are solved by ``long_solver``.
        long_solver: 'banded' = the whole corridor in one banded interior point solve
            (:mod:`.solvers.knots`; without limit polygons only), falling back to the
            windows when it does not converge (said in the message); 'windows' = OSQP in
            overlapping windows of ``window_pieces`` pieces (:mod:`.solvers.windows`).
        short_solver: the QP solver of corridors of up to ``window_pieces`` pieces (every
            solve of :mod:`.solvers.osqp`'s refinement): 'banded' = the banded interior
            point solve (:mod:`.solvers.knots`; without limit polygons only), OSQP for a
            solve it does not converge on; 'osqp' = OSQP.
    """

    max_growth_cells: int = 16
    margin_cells: float = 0.02
    piece_length_m: object = "auto"
    velocity_edges: int = 0
    acceleration_edges: int = 0
    junction_weight: float = 1e-3
    intersection_weight: float = 0.0
    time_allocation: str = "path"
    refine_iterations: int = 3
    retime: bool = True
    ramp_fraction: float = 0.1
    max_infeasible_retries: int = 3
    acceleration_weight: float = 1000.0
    window_pieces: int = 60
    long_solver: str = "banded"
    short_solver: str = "banded"


@dataclass
class Corridor:
    """The boxes of one plan, in cells of the grid frame.

    Attributes:
        boxes: (B, 4) inclusive cell ranges (r0, r1, c0, c1).
        piece_box: (N,) the box of every piece of the returned polynomial.
        path_rc: (M + 1, 2) the polyline the QP's M pieces follow (row_f, col_f), start to
            goal (the retiming may cut each into several pieces of the same box).
    """

    boxes: np.ndarray
    piece_box: np.ndarray
    path_rc: np.ndarray

    def world_rectangles(self, grid) -> list[np.ndarray]:
        """The boxes as (4, 2) world corner polygons (metres, map frame), for figures."""
        out = []
        for r0, r1, c0, c1 in self.boxes:
            rc = np.array([[r0, c0], [r0, c1 + 1], [r1 + 1, c1 + 1], [r1 + 1, c0]], dtype=float)
            out.append(grid.grid_to_world(rc))
        return out


@dataclass
class CorridorResult:
    """A corridor trajectory: the polynomial (world frame), its corridor and the QP work
    (``solver``: one of :data:`CORRIDOR_SOLVERS`, the one that solved the shape)."""

    polynomial: PiecewisePolynomial
    corridor: Corridor
    solves: int
    refine_accepted: int
    time_scale: float
    message: str
    solver: str = "osqp"
