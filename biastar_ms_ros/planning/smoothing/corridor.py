"""Corridor minimum snap: Bezier pieces whose control points stay inside free boxes.

The safe corridor formulation (Gao, Wu, Lin, Shen 2018; Liu et al. 2017; MINCO / GCOPTER,
Wang et al. 2022), on the inflated grid:

1. Corridor (:mod:`.corridor_boxes`): axis-aligned boxes of free cells along the critical
   polyline, consecutive boxes sharing at least one cell (:mod:`.corridor_pieces`: merged,
   then split along long stretches into pieces of at most ``piece_length_m``; several
   pieces may share a box).
2. Shape, the QP (:mod:`.corridor_qp`): one degree-7 Bezier piece per piece, the paper's
   objective (the integral of squared snap, eq. 14, in the Bernstein basis) plus
   ``acceleration_weight`` times the integral of squared acceleration (at the planned
   cruise speed |a| = v^2 kappa: rounder curves); C0..C3 continuity at the junctions,
   which are free inside the intersection of their two boxes; zero v, a, j at both ends;
   every control point inside its box shrunk by ``margin_cells`` (the convex hull
   property keeps the whole curve in the box: collision free by construction).  Times:
   one rest-to-rest trapezoid over the piece polyline, then ``refine_iterations`` ratio
   steps (each piece's time times its use of the limits, kept while the total drops);
   they only steer the shape.  More than ``window_pieces`` pieces: the whole corridor in
   one banded interior point solve (:mod:`.corridor_solver`), or OSQP in overlapping
   windows (:mod:`.corridor_windows`); both cost linear in the path length.
3. Time (:mod:`.corridor_retime`): the curve traversed as fast as the limits allow
   (TOPP-style passes, the time law smoothed so it stays C3 and at rest at the ends) and
   refitted as degree-7 pieces whose control points stay in the boxes; then one exact
   limit scale (real-root maxima; ~1.00-1.05 after the retiming).  Kept when it is
   faster than the QP's own timing (which is scaled the same way).
4. Limits by construction (optional, off by default): the velocity control points
   7 (P_{k+1} - P_k) / T and the acceleration control points 42 Delta^2 P_k / T^2 inside
   regular polygons inscribed in the limit circles (``velocity_edges`` /
   ``acceleration_edges``).  Off because the retiming already holds the limits up to the
   final exact scale, and the rows cost 25-35 x the solve time for no shorter duration
   (numbers in docs/performance.md).

Units: the QP works in cells of the grid frame (x along columns, y along rows, relative
to the start) and normalised times; the returned polynomial is in metres in the map frame
and seconds.  Failures raise :class:`CorridorFailure` with the reason (the registry falls
back to minimum snap and counts it).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from ..polyline import path_length
from ..trajectory import Limits
from .corridor_boxes import CorridorError, corridor_boxes
from .corridor_pieces import box_junctions, drop_empty_pieces, merge_boxes, piece_polyline
from .corridor_qp import _B2P, CorridorQp
from .corridor_retime import retime_curve
from .corridor_solver import solve_corridor
from .corridor_timing import path_trapezoid_times
from .corridor_windows import WindowFailure, solve_windows
from .osqp_backend import QpBackend, QpTimeLimit, default_backend
from .polynomial import PiecewisePolynomial
from .qp import MinSnapError
from .time_allocation import (allocate_segment_times, limit_neighbour_ratio, limit_time_scale,
                              segment_limit_factors)

#: Most Bezier pieces of one corridor (16 variables each); longer paths get longer pieces
#: (see :func:`~.corridor_pieces.piece_polyline`).  Above ``CorridorOptions.window_pieces``
#: the QP is solved in windows (:mod:`.corridor_windows`).
MAX_PIECES = 20000
#: Most boxes of one corridor (after merging); more -> :class:`CorridorFailure`.
MAX_BOXES = 20000


class CorridorFailure(RuntimeError):
    """The corridor smoother could not produce a trajectory (the message says why)."""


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
            speeds at the vertices, :func:`~.time_allocation.allocate_segment_times`).
        refine_iterations: time refinement steps after the first feasible solve.
        retime: refit the curve to its time-optimal traversal (step 5).
        ramp_fraction: the retiming's smoothing width, as a fraction of v_max / a_max.
        max_infeasible_retries: times the QP may be re-solved with 1.5 x longer times.
        acceleration_weight: weight of int |a|^2 dt next to the snap integral, in units of
            (a_max / v_max)^4 (1/s^4; at cruise speed |a| = v^2 kappa: rounder curves).
        window_pieces: corridors of more pieces get no ratio refinement (the retiming
            sets the times) and are solved by ``long_solver``.
        long_solver: 'banded' = the whole corridor in one banded interior point solve
            (:mod:`.corridor_solver`; without limit polygons only), falling back to the
            windows when it does not converge (said in the message); 'windows' = OSQP in
            overlapping windows of ``window_pieces`` pieces (:mod:`.corridor_windows`).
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
    """A corridor trajectory: the polynomial (world frame), its corridor and the QP work."""

    polynomial: PiecewisePolynomial
    corridor: Corridor
    solves: int
    refine_accepted: int
    time_scale: float
    message: str


# ------------------------------------------------------------------------------ smoother
def corridor_trajectory(points_world: np.ndarray, inflated, limits: Limits,
                        options: CorridorOptions = CorridorOptions(),
                        backend: Optional[QpBackend] = None,
                        should_stop: Optional[Callable[[], bool]] = None) -> CorridorResult:
    """The corridor minimum snap trajectory along a free polyline.

    Args:
        points_world: (K >= 2, 2) polyline (metres, map frame), e.g. the critical nodes;
            free under the supercover rule on ``inflated.blocked``.
        inflated: the :class:`~biastar_ms_ros.planning.inflation.InflatedGrid` the polyline is
            free in.
        limits: kinematic limits (m/s, m/s^2).
        options: :class:`CorridorOptions`; backend: the QP backend (None: the default).
        should_stop: polled between solves; True raises :class:`CorridorFailure` ('stopped').

    Returns a :class:`CorridorResult` whose polynomial is in metres (map frame) and seconds.
    Raises :class:`CorridorFailure` with the reason (corridor, infeasible QP, solver).
    """
    limits.validate()
    backend = backend or default_backend()
    grid = inflated.grid
    res = float(grid.resolution)
    rc = grid.world_to_grid(np.asarray(points_world, dtype=float))
    try:
        boxes, joints, _owner = corridor_boxes(inflated.blocked, rc, options.max_growth_cells)
    except CorridorError as exc:
        raise CorridorFailure(f"no corridor: {exc}") from exc
    boxes = merge_boxes(boxes)
    if boxes.shape[0] > MAX_BOXES:
        raise CorridorFailure(f"the corridor has {boxes.shape[0]} boxes, more than the "
                              f"{MAX_BOXES} one plan may take (a very long winding path)")
    joints = box_junctions(boxes, rc[-1])
    total_cells = path_length(np.vstack((rc[:1], joints)))
    piece_m = options.piece_length_m
    if piece_m == "auto":
        piece_m = max(limits.max_velocity ** 2 / limits.max_acceleration, 4.0 * res)
    piece_cells = max(float(piece_m) / res, total_cells / MAX_PIECES, 1e-9)
    path, piece_box = piece_polyline(joints, rc[0], np.arange(boxes.shape[0]), piece_cells)
    path, piece_box = drop_empty_pieces(path, piece_box, 1e-6)
    m = piece_box.shape[0]
    # QP coordinates: x = column, y = row (the grid frame), cells relative to the start
    origin = path[0, ::-1].copy()
    b = boxes[piece_box]
    mg = float(options.margin_cells)
    lo = np.column_stack((b[:, 2] + mg, b[:, 0] + mg)) - origin
    hi = np.column_stack((b[:, 3] + 1 - mg, b[:, 1] + 1 - mg)) - origin
    start = path[0, ::-1] - origin
    goal = path[-1, ::-1] - origin
    if options.time_allocation == "path":
        t = limit_neighbour_ratio(path_trapezoid_times(path * res, limits), 5.0)
    else:
        t = allocate_segment_times(path * res, limits, options.time_allocation, max_ratio=5.0)
    tm = float(t.mean())
    tn = t / tm
    vb = limits.max_velocity * tm / res  # cells per normalised time unit
    ab = limits.max_acceleration * tm * tm / res
    seeds = path[1:-1, ::-1] - origin
    # the pull keeps the progress along a box's stretch even (the split points); the
    # junctions between boxes are free in the boxes' intersection
    weights = np.where(piece_box[1:] == piece_box[:-1], 1.0, options.intersection_weight)
    acc_w = (options.acceleration_weight * (limits.max_acceleration / limits.max_velocity) ** 4
             * (tm / 20.0) ** 2 * tm ** 2)
    qp_options = dict(junction_weight=options.junction_weight, acceleration_weight=acc_w,
                      velocity_edges=options.velocity_edges,
                      acceleration_edges=options.acceleration_edges)

    def stop_check() -> None:
        if should_stop is not None and should_stop():
            raise CorridorFailure("stopped (time limit or cancel) during the corridor QP")

    if m > max(int(options.window_pieces), 2):
        banded = None
        if (options.long_solver == "banded" and options.velocity_edges == 0
                and options.acceleration_edges == 0):
            banded = solve_corridor(lo, hi, start, goal, tn, seeds, weights,
                                    options.junction_weight, acc_w,
                                    _budgeted(stop_check, backend.solve_time_limit_s()))
        if banded is not None:
            ctrl, steps = banded
            return _finish(ctrl, tn, tm, boxes, piece_box, path, lo, hi, origin, grid,
                           points_world, limits, options, stop_check, 1, 0,
                           f"{m} piece(s) in one banded interior point solve ({steps} steps)")
        try:
            ctrl, solves = solve_windows(lo, hi, start, goal, tn, seeds, weights, vb, ab, backend,
                                         options.window_pieces, qp_options, stop_check)
        except (WindowFailure, MinSnapError) as exc:
            raise CorridorFailure(f"windowed corridor QP failed: {exc}") from exc
        note = ("" if options.long_solver != "banded" else
                " (the banded solve did not converge)")
        return _finish(ctrl, tn, tm, boxes, piece_box, path, lo, hi, origin, grid, points_world,
                       limits, options, stop_check, solves, 0, f"{m} piece(s) in windows of "
                       f"{options.window_pieces}{note}")
    qp = CorridorQp(lo, hi, start, goal, vb, ab, backend, seeds=seeds, seed_weights=weights,
                    **qp_options)
    dropped = 0  # solves of a QP given up (with the acceleration term)

    def factors(ctrl_cells: np.ndarray, tn_: np.ndarray) -> np.ndarray:
        """Per-piece limit factors (sampled peaks, physical units)."""
        coef = np.matmul(_B2P, ctrl_cells) * res
        return segment_limit_factors(coef, tn_ * tm, limits)

    try:
        ok, status, ctrl = qp.solve(tn)
        if not ok and acc_w > 0.0:  # OSQP sometimes ends 'solved inaccurate' with the term
            plain = CorridorQp(lo, hi, start, goal, vb, ab, backend, seeds=seeds,
                               seed_weights=weights, **dict(qp_options, acceleration_weight=0.0))
            ok, status, ctrl = plain.solve(tn)
            if ok:
                dropped, qp = qp.solves, plain
        retries = 0
        while not ok and retries < options.max_infeasible_retries:
            stop_check()
            retries += 1
            tn = tn * 1.5
            ok, status, ctrl = qp.solve(tn)
        if not ok:
            raise CorridorFailure(
                f"corridor QP not solved ({status}) with {m} piece(s) in {boxes.shape[0]} "
                f"box(es), times up to {1.5 ** retries:.3g} x the trapezoid profile's "
                "(a box too thin for the limits?)")
        accepted, gamma = 0, 1.0
        f = factors(ctrl, tn)
        best = float(tn.sum() * f.max())
        for _ in range(max(0, int(options.refine_iterations))):
            stop_check()
            trial = limit_neighbour_ratio(tn * f ** gamma, 5.0)
            ok2, _st, ctrl2 = qp.solve(trial)
            if ok2:
                f2 = factors(ctrl2, trial)
                value = float(trial.sum() * f2.max())
                if np.isfinite(value) and value < best:
                    tn, ctrl, f, best = trial, ctrl2, f2, value
                    accepted += 1
                    continue
            gamma *= 0.5
    except MinSnapError as exc:
        raise CorridorFailure(f"corridor QP solver failed: {exc}") from exc
    return _finish(ctrl, tn, tm, boxes, piece_box, path, lo, hi, origin, grid, points_world,
                   limits, options, stop_check, qp.solves + dropped, accepted, f"{m} piece(s)")


def _budgeted(stop_check: Callable[[], None], limit_s: Optional[float]) -> Callable[[], None]:
    """The poll of the banded solve: ``stop_check``, then the backend's time budget for one
    QP solve (what OSQP would get as its ``time_limit``; None: unbounded) -- past it,
    :class:`~.osqp_backend.QpTimeLimit` (never a fallback, as for OSQP)."""
    if limit_s is None:
        return stop_check
    deadline = time.perf_counter() + float(limit_s)

    def poll() -> None:
        stop_check()
        if time.perf_counter() > deadline:
            raise QpTimeLimit(f"the banded corridor QP stopped at its time limit ({limit_s:.3g} s)")

    return poll


def _finish(ctrl, tn, tm, boxes, piece_box, path, lo, hi, origin, grid, points_world,
            limits: Limits, options: CorridorOptions, stop_check, solves: int, accepted: int,
            what: str) -> CorridorResult:
    """The QP's curve (cells) -> the result: timed by the QP's times and one exact limit
    scale, or retimed (:mod:`.corridor_retime`) when that is faster."""
    res = float(grid.resolution)
    corridor = Corridor(boxes=boxes, piece_box=piece_box, path_rc=path)
    qp_poly = _to_world(ctrl, tn * tm, origin, grid, points_world)
    poly, k, k_qp = None, 1.0, None  # k_qp: the exact scale of the QP's timing, when needed
    retimed = "off"
    if options.retime:
        stop_check()
        rt = retime_curve(ctrl, lo, hi, limits.max_velocity / res, limits.max_acceleration / res,
                          options.ramp_fraction * limits.max_velocity / limits.max_acceleration,
                          tol=0.5 * float(options.margin_cells))
        retimed = "failed (a retimed piece leaves its box)"
        if rt is not None:
            cand = _to_world(rt.ctrl, rt.durations, origin, grid, points_world)
            k2 = limit_time_scale(cand, limits, allow_speedup=True)
            # the QP's timing scaled to the limits takes at least its sampled bound: the
            # exact (root-found) scale only when that bound does not already lose
            if k2 * cand.duration_s >= _sampled_scale(qp_poly, limits) * qp_poly.duration_s:
                k_qp = limit_time_scale(qp_poly, limits, allow_speedup=True)
            if k_qp is None or k2 * cand.duration_s < k_qp * qp_poly.duration_s:
                poly, k = cand.time_scaled(k2), k2
                corridor = Corridor(boxes=boxes, piece_box=piece_box[rt.piece], path_rc=path)
                retimed = f"{rt.durations.shape[0]} piece(s)"
            else:
                retimed = f"slower ({k2 * cand.duration_s:.4g} s)"
    if poly is None:
        k = k_qp if k_qp is not None else limit_time_scale(qp_poly, limits, allow_speedup=True)
        poly = qp_poly.time_scaled(k)
    msg = (f"corridor: {boxes.shape[0]} box(es), {what}, {solves} QP solve(s), "
           f"{accepted} refinement step(s) kept, retimed {retimed}, time scale {k:.4g}")
    poly.message = msg
    return CorridorResult(polynomial=poly, corridor=corridor, solves=solves,
                          refine_accepted=accepted, time_scale=k, message=msg)


def _sampled_scale(poly: PiecewisePolynomial, limits: Limits, samples: int = 9) -> float:
    """A lower bound of :func:`~.time_allocation.limit_time_scale`: the same factor from
    the speed and acceleration at ``samples`` equal steps of every piece (the true peaks
    are at least these)."""
    s = poly.durations.shape[0]
    seg = np.repeat(np.arange(s), samples)
    tau = np.tile(np.linspace(0.0, 1.0, samples), s)
    v = float(np.hypot(*poly.evaluate_segment(seg, tau, 1).T).max())
    a = float(np.hypot(*poly.evaluate_segment(seg, tau, 2).T).max())
    return max(v / limits.max_velocity, math.sqrt(a / limits.max_acceleration))


def _to_world(ctrl: np.ndarray, durations: np.ndarray, origin: np.ndarray, grid,
              points_world: np.ndarray) -> PiecewisePolynomial:
    """Control points (M, 8, 2) in cells (x = column, y = row, relative to ``origin``) ->
    the power-basis polynomial in metres in the map frame."""
    res = float(grid.resolution)
    cells = ctrl + origin[None, None, :]
    coef_g = np.matmul(_B2P, cells) * res  # grid-frame metres (gx, gy), ascending powers
    cos, sin = math.cos(grid.origin_yaw), math.sin(grid.origin_yaw)
    coef = np.empty_like(coef_g)
    coef[..., 0] = cos * coef_g[..., 0] - sin * coef_g[..., 1]
    coef[..., 1] = sin * coef_g[..., 0] + cos * coef_g[..., 1]
    coef[:, 0, 0] += grid.origin_x
    coef[:, 0, 1] += grid.origin_y
    pw = np.asarray(points_world, dtype=float)
    knots = np.vstack((coef[:, 0, :], coef[-1].sum(axis=0)[None, :]))
    knots[0], knots[-1] = pw[0], pw[-1]
    return PiecewisePolynomial(coef, durations, solver_used="osqp", points=knots)
