"""Corridor minimum snap: Bezier pieces whose control points stay inside free boxes.

The safe corridor formulation (Gao, Wu, Lin, Shen 2018; Liu et al. 2017; MINCO / GCOPTER,
Wang et al. 2022), on the inflated grid:

1. Corridor (:mod:`.boxes`): axis-aligned boxes of free cells along the critical
   polyline, consecutive boxes sharing at least one cell (:mod:`.pieces`: merged,
   then split along long stretches into pieces of at most ``piece_length_m``; several
   pieces may share a box).
2. Shape, the QP (:mod:`.problem`): one degree-7 Bezier piece per piece, the paper's
   objective (the integral of squared snap, eq. 14, in the Bernstein basis) plus
   ``acceleration_weight`` times the integral of squared acceleration (at the planned
   cruise speed |a| = v^2 kappa: rounder curves); C0..C3 continuity at the junctions,
   which are free inside the intersection of their two boxes; zero v, a, j at both ends;
   every control point inside its box shrunk by ``margin_cells`` (the convex hull
   property keeps the whole curve in the box: collision free by construction).  Times:
   one rest-to-rest trapezoid over the piece polyline, then ``refine_iterations`` ratio
   steps (each piece's time times its use of the limits, kept while the total drops);
   they only steer the shape.  More than ``window_pieces`` pieces: the whole corridor in
   one banded interior point solve (:mod:`.solvers.knots`), or OSQP in overlapping
   windows (:mod:`.solvers.windows`); both cost linear in the path length.
3. Time (:mod:`.retime`): the curve traversed as fast as the limits allow
   (TOPP-style passes, the time law smoothed so it stays C3 and at rest at the ends) and
   refitted as degree-7 pieces whose control points stay in the boxes; then one exact
   limit scale (real-root maxima; ~1.00-1.05 after the retiming).  Kept when it is
   faster than the QP's own timing (which is scaled the same way).
4. Limits by construction (optional, off by default): the velocity control points
   7 (P_{k+1} - P_k) / T and the acceleration control points 42 Delta^2 P_k / T^2 inside
   regular polygons inscribed in the limit circles (``velocity_edges`` /
   ``acceleration_edges``).  Off: the retiming already holds the limits up to the final
   exact scale (why: docs/decisions.md).

Units: the QP works in cells of the grid frame (x along columns, y along rows, relative
to the start) and normalised times; the returned polynomial is in metres in the map frame
and seconds.  Failures raise :class:`~..errors.CorridorFailure` with the reason (the dispatch falls
back to minimum snap and says so).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Callable, ClassVar, Optional

import numpy as np

from ...polyline import path_length
from ...trajectory import Limits
from ..backend import QpBackend, default_backend
from ..base import SmoothInput, SmoothResult
from ...budget import Budget
from ..errors import CorridorError, CorridorFailure, MinSnapError, WindowFailure
from ..min_snap.repair import MAX_CONTROL_POINTS, MinimumSnapSmoother
from ..min_snap.time_allocation import (allocate_segment_times, limit_neighbour_ratio,
                                        limit_time_scale)
from ..polynomial import PiecewisePolynomial
from .boxes import corridor_boxes
from .options import MAX_BOXES, MAX_PIECES, Corridor, CorridorOptions, CorridorResult
from .pieces import box_junctions, drop_empty_pieces, merge_boxes, piece_polyline
from .retime import retime_curve
from .sampled import sampled_scale_cells
from .world import world_coefficients
from .solvers.osqp import solve_short
from .solvers.windows import solve_windows
from .timing import path_trapezoid_times


# ------------------------------------------------------------------------------ smoother
def corridor_trajectory(points_world: np.ndarray, inflated, limits: Limits,
                        options: CorridorOptions = CorridorOptions(),
                        backend: Optional[QpBackend] = None,
                        budget: Optional[Budget] = None) -> CorridorResult:
    """The corridor minimum snap trajectory along a free polyline.

    Args:
        points_world: (K >= 2, 2) polyline (metres, map frame), e.g. the critical nodes;
            free under the supercover rule on ``inflated.blocked``.
        inflated: the :class:`~biastar_ms_ros.planning.inflation.InflatedGrid` the polyline is
            free in.
        limits: kinematic limits (m/s, m/s^2).
        options: :class:`CorridorOptions`; backend: the QP backend (None: the default).
        budget: the plan's budget (None: none), checked between solves and before every
            interior point step and window; spent, it raises
            :class:`~biastar_ms_ros.planning.budget.PlanInterrupted` (not a corridor failure).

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
        if budget is not None:
            budget.check("smoothing")

    if m > max(int(options.window_pieces), 2):
        banded = None
        if (options.long_solver == "banded" and options.velocity_edges == 0
                and options.acceleration_edges == 0):
            banded = backend.solve_corridor(lo, hi, start, goal, tn, seeds, weights,
                                            options.junction_weight, acc_w,
                                            _budgeted(stop_check, backend))
        if banded is not None:
            ctrl, steps = banded
            return _finish(ctrl, tn, tm, boxes, piece_box, path, lo, hi, origin, grid,
                           points_world, limits, options, stop_check, 1, 0,
                           f"{m} piece(s) in one banded interior point solve ({steps} steps)",
                           "interior_point")
        try:
            ctrl, solves = solve_windows(lo, hi, start, goal, tn, seeds, weights, vb, ab, backend,
                                         options.window_pieces, qp_options, stop_check)
        except (WindowFailure, MinSnapError) as exc:
            raise CorridorFailure(f"windowed corridor QP failed: {exc}") from exc
        note = ("" if options.long_solver != "banded" else
                " (the banded solve did not converge)")
        return _finish(ctrl, tn, tm, boxes, piece_box, path, lo, hi, origin, grid, points_world,
                       limits, options, stop_check, solves, 0, f"{m} piece(s) in windows of "
                       f"{options.window_pieces}{note}", "osqp_windows")
    banded_short = None
    if (options.short_solver == "banded" and options.velocity_edges == 0
            and options.acceleration_edges == 0):
        def banded_short(tn_: np.ndarray) -> Optional[np.ndarray]:
            out = backend.solve_corridor(lo, hi, start, goal, tn_, seeds, weights,
                                         options.junction_weight, acc_w,
                                         _budgeted(stop_check, backend))
            return None if out is None else out[0]
    short = solve_short(lo, hi, start, goal, tn, tm, res, seeds, weights, vb, ab, qp_options,
                        limits, backend, options.max_infeasible_retries,
                        options.refine_iterations, stop_check, boxes.shape[0], banded_short)
    what = f"{m} piece(s)" + (" (banded interior point)" if short.solver == "interior_point" else "")
    return _finish(short.ctrl, short.tn, tm, boxes, piece_box, path, lo, hi, origin, grid,
                   points_world, limits, options, stop_check, short.solves, short.refine_accepted,
                   what, short.solver)


def _budgeted(stop_check: Callable[[], None], backend: QpBackend) -> Callable[[], None]:
    """The poll of the banded solve: ``stop_check``, then the backend's time budget for one
    QP solve (:meth:`~..backend.QpBackend.solve_time_limit_s`, what OSQP would get as its
    ``time_limit``; None: unbounded) -- past it, ``backend.interrupted(...)`` (a
    :class:`~biastar_ms_ros.planning.budget.PlanInterrupted`, never a fallback, as for
    OSQP)."""
    limit_s = backend.solve_time_limit_s()
    if limit_s is None:
        return stop_check
    deadline = time.perf_counter() + float(limit_s)

    def poll() -> None:
        stop_check()
        if time.perf_counter() > deadline:
            raise backend.interrupted(f"the banded corridor QP stopped at its time limit "
                                      f"({limit_s:.3g} s)")

    return poll


def _finish(ctrl, tn, tm, boxes, piece_box, path, lo, hi, origin, grid, points_world,
            limits: Limits, options: CorridorOptions, stop_check, solves: int, accepted: int,
            what: str, solver: str) -> CorridorResult:
    """The QP's curve (cells) -> the result: timed by the QP's times and one exact limit
    scale, or retimed (:mod:`.retime`) when that is faster."""
    res = float(grid.resolution)
    corridor = Corridor(boxes=boxes, piece_box=piece_box, path_rc=path)
    qp_t = tn * tm
    qp_duration_s = float(np.asarray(qp_t, dtype=float).sum())  # the QP polynomial's
    qp_cache: list[PiecewisePolynomial] = []

    def qp_poly() -> PiecewisePolynomial:  # built only when the QP's timing may be kept
        if not qp_cache:
            qp_cache.append(_to_world(ctrl, qp_t, origin, grid, points_world, solver))
        return qp_cache[0]

    poly, k, k_qp = None, 1.0, None  # k_qp: the exact scale of the QP's timing, when needed
    retimed = "off"
    if options.retime:
        stop_check()
        rt = retime_curve(ctrl, lo, hi, limits.max_velocity / res, limits.max_acceleration / res,
                          options.ramp_fraction * limits.max_velocity / limits.max_acceleration,
                          tol=0.5 * float(options.margin_cells))
        retimed = "failed (a retimed piece leaves its box)"
        if rt is not None:
            cand = _to_world(rt.ctrl, rt.durations, origin, grid, points_world, solver)
            k2 = limit_time_scale(cand, limits, allow_speedup=True)
            # the QP's timing scaled to the limits takes at least its sampled bound: the
            # exact (root-found) scale only when that bound does not already lose
            if k2 * cand.duration_s >= sampled_scale_cells(ctrl, qp_t, res, limits) * qp_duration_s:
                k_qp = limit_time_scale(qp_poly(), limits, allow_speedup=True)
            if k_qp is None or k2 * cand.duration_s < k_qp * qp_duration_s:
                poly, k = cand.time_scaled(k2), k2
                corridor = Corridor(boxes=boxes, piece_box=piece_box[rt.piece], path_rc=path)
                retimed = f"{rt.durations.shape[0]} piece(s)"
            else:
                retimed = f"slower ({k2 * cand.duration_s:.4g} s)"
    if poly is None:
        k = k_qp if k_qp is not None else limit_time_scale(qp_poly(), limits, allow_speedup=True)
        poly = qp_poly().time_scaled(k)
    msg = (f"corridor: {boxes.shape[0]} box(es), {what}, {solves} QP solve(s), "
           f"{accepted} refinement step(s) kept, retimed {retimed}, time scale {k:.4g}")
    poly.message = msg
    return CorridorResult(polynomial=poly, corridor=corridor, solves=solves,
                          refine_accepted=accepted, time_scale=k, message=msg, solver=solver)


def sampled_scale(poly: PiecewisePolynomial, limits: Limits, samples: int = 9) -> float:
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
              points_world: np.ndarray, solver: str) -> PiecewisePolynomial:
    """Control points (M, 8, 2) in cells (x = column, y = row, relative to ``origin``) ->
    the power-basis polynomial in metres in the map frame (``solver``: the one that solved
    the shape, see :data:`~.options.CORRIDOR_SOLVERS`)."""
    coef = world_coefficients(ctrl, origin, float(grid.resolution), grid.origin_x,
                              grid.origin_y, grid.origin_yaw)
    pw = np.asarray(points_world, dtype=float)
    knots = np.vstack((coef[:, 0, :], coef[-1].sum(axis=0)[None, :]))
    knots[0], knots[-1] = pw[0], pw[-1]
    return PiecewisePolynomial(coef, durations, solver_used=solver, points=knots)


class CorridorSmoother:
    """Corridor minimum snap (:func:`corridor_trajectory`), checked like every curve; minimum
    snap (``fallback='minimum_snap'``) when the corridor or its QP fails, the message says
    why."""

    name: ClassVar[str] = "corridor"
    aliases: ClassVar[tuple[str, ...]] = ()
    listed_name: ClassVar[str] = "corridor"
    max_control_points: ClassVar[Optional[int]] = MAX_CONTROL_POINTS

    def smooth(self, inp: SmoothInput) -> SmoothResult:
        opt = inp.options
        reason = None
        if inp.inflated is None:
            reason = "the corridor smoother needs the inflated grid"
        else:
            try:
                cres = corridor_trajectory(inp.pts, inp.inflated, inp.limits, opt.corridor,
                                           backend=opt.backend, budget=opt.budget)
            except CorridorFailure as exc:
                reason = str(exc)
            else:
                poly = cres.polynomial
                try:
                    xy, _seg = poly.sample_by_spacing(inp.max_spacing_m)
                except ValueError as exc:
                    xy, reason = None, f"corridor curve unusable ({exc})"
                if xy is not None:
                    traj = poly.sample(opt.sample_period_s)
                    check = inp.check(xy, traj)
                    if check.ok:
                        return inp.result(traj, inp.pts, cres.message, polynomial=poly,
                                          solver_used=cres.solver, collision_free=True,
                                          iterations=cres.solves, corridor=cres.corridor)
                    reason = (f"corridor trajectory has {check.blocked} of {check.size} samples "
                              "in blocked cells")
        res = MinimumSnapSmoother().smooth(inp)
        return replace(res, fallback="minimum_snap",
                       message=f"corridor failed ({reason}); fell back to minimum snap"
                               + (f" (itself with fallback {res.fallback})" if res.fallback else "")
                               + f": {res.message}")

