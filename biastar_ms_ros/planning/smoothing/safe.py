"""Collision-safe smoothing: the dispatch to the smoothers of the registry.

:func:`smooth_safe` turns a collision-free polyline (the critical nodes, metres, map frame)
into a timed trajectory with one of the smoothers of :data:`~.registry.SMOOTHERS`, then
samples its path by arc length (:func:`arc_length_path`):

* ``minimum_snap`` (the paper's, :mod:`.min_snap.repair`): the collision repair loop, then
  stops at the colliding segments, then stop-and-turn, each said in the message.
* ``corridor`` (:mod:`.corridor.smoother`): minimum snap over Bezier pieces whose control
  points stay in boxes of free cells, collision free by construction; checked like the
  others; minimum snap when it fails (``fallback='minimum_snap'``, the message says why).
* ``bezier`` (the paper's baseline, :mod:`.bezier`): collisions are reported, never
  repaired.
* ``stop_and_turn`` (listed as ``none``, :mod:`.stop_and_turn`): no smoothing.

Options of a smoother are one :class:`~.base.SmoothingOptions` value.

Chords: with the inflated grid, every chord this module and the smoothers check (the input
polyline's, the dense curve samples', the published path's) is tested exactly
(:class:`~biastar_ms_ros.planning.segments.ChordCheck`: no blocked cell's closed square
touched, all four cells at a grid vertex); without it, sampled every ``max_spacing_m``.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Callable, Optional

import numpy as np

from ..polyline import (as_points, cumulative_arc_length, densify_polyline, headings,
                        remove_duplicate_points)
from ..trajectory import MAX_SAMPLES, Limits, SampleCountError, Trajectory
from .backend import default_backend
from ..segments import ChordCheck
from .base import (ChordsFree, SmoothInput, SmoothingOptions, SmoothResult, all_free,
                   build_result, invalid_result, sampled_chords)
from .bezier import bezier_samples_by_spacing
from .corridor.solvers import knots
from .min_snap.solve import MIN_SEGMENT_LENGTH_M, add_extra_control_points
from .min_snap.solvers import QP_SOLVERS
from .registry import REGISTRY, SMOOTHERS, resolve
from .stop_and_turn import stop_and_turn_result

#: Tolerances that scale with the map: control points closer than this fraction of the
#: collision-check spacing (half a cell) are merged (capped at ``MIN_SEGMENT_LENGTH_M``).
MERGE_FRACTION = 1e-5


def arc_length_path(result: SmoothResult, chords_free: ChordsFree, spacing_m: float,
                    max_rounds: int = 4, poll: Optional[Callable[[], None]] = None
                    ) -> tuple[np.ndarray, np.ndarray, bool]:
    """The geometric path of ``result`` (P, 2) metres, sampled by arc length, the time
    (P,) seconds at which the trajectory passes each point, and whether every chord of the
    path is free.

    Consecutive points are at most ``spacing_m`` apart along the curve: the polynomial by
    its Bernstein speed bound (:meth:`~.polynomial.PiecewisePolynomial.sample_by_spacing`),
    the Bezier baseline by its hodograph bound, stop-and-turn is the polyline itself.  A
    controller drawing the chords between consecutive points must stay free too: every
    chord is tested with ``chords_free`` (exact on the inflated grid,
    :class:`~biastar_ms_ros.planning.segments.ChordCheck`); while one is not, the spacing is
    halved (at most ``max_rounds`` samplings; the flag is False when the last one still has
    a blocked chord: the caller says so or falls back, never returns it as free).  Raises
    :class:`SampleCountError` beyond
    :data:`~biastar_ms_ros.planning.trajectory.MAX_SAMPLES` points.  Times: exact on a
    polynomial (segment and parameter of every point), else from the arc length along the
    trajectory's samples (stop-and-turn: the same polyline, so exact up to rounding).
    ``poll`` (the plan's budget, raising when spent) bounds the Bezier curve's sampling
    (:func:`~.bezier.bezier_samples_by_spacing`).
    """
    traj = result.trajectory
    poly = result.polynomial
    step = float(spacing_m)
    path, times, free = None, None, False
    for _ in range(max(1, int(max_rounds))):
        times = None
        if poly is not None:
            try:  # every knot once, not as end and start; times exact (knot + tau T)
                path, times = poly.path_by_spacing(step, max_samples=MAX_SAMPLES)
            except ValueError as exc:
                raise SampleCountError(str(exc)) from exc
            path[0, 0], path[0, 1] = traj.x[0], traj.y[0]
            path[-1, 0], path[-1, 1] = traj.x[-1], traj.y[-1]
        elif result.method == "bezier":
            path = bezier_samples_by_spacing(result.control_points, step, poll)
        else:  # stop-and-turn (or at rest): the polyline, densified
            pts = result.control_points if len(result.control_points) else traj.positions()
            path = densify_polyline(pts, step)
        if path.shape[0] > MAX_SAMPLES:
            raise SampleCountError(f"the path would need {path.shape[0]} poses at {step:.3g} m, "
                                   f"more than the cap of {MAX_SAMPLES:.0e}")
        free = bool(path.shape[0] < 2 or np.asarray(chords_free(path), dtype=bool).all())
        if free:
            break
        step *= 0.5
    if times is None:
        times = _times_by_arc_length(path, traj)
    return path, times, free


def _times_by_arc_length(path: np.ndarray, traj: Trajectory) -> np.ndarray:
    """Times (s) of path points (P, 2) by their arc length along the path, interpolated in
    the arc length of the trajectory samples (both from start to goal; the trajectory's
    from its shared :meth:`~biastar_ms_ros.planning.trajectory.Trajectory.step_lengths`,
    :func:`cumulative_arc_length`'s values); non-decreasing."""
    traj_t = np.asarray(traj.t, dtype=float)
    s_path = cumulative_arc_length(path)
    s_traj = np.concatenate(([0.0], np.cumsum(traj.step_lengths()))) if len(traj) else np.zeros(0)
    if s_traj[-1] > 0 and s_path[-1] > 0:
        s_path = s_path * (s_traj[-1] / s_path[-1])
    keep = np.concatenate(([True], np.diff(s_traj) > 0))
    out = np.interp(s_path, s_traj[keep], traj_t[keep]) if keep.sum() > 1 else np.zeros(len(path))
    out[-1] = traj_t[-1]
    return np.maximum.accumulate(out)


def smooth_safe(
    points: np.ndarray,
    limits: Limits,
    is_free: Callable[[np.ndarray], np.ndarray],
    max_spacing_m: float,
    options: Optional[SmoothingOptions] = None,
    *,
    inflated=None,
    **overrides,
) -> SmoothResult:
    """Smooth a collision-free polyline into a timed trajectory that stays collision free.

    Args:
        points: (K, 2) polyline vertices (metres, map frame), e.g. the critical nodes.
        limits: kinematic limits.
        is_free: ``f(xy (N, 2) metres) -> bool (N,)``, True where the point is free in the
            inflated grid (e.g. ``InflatedGrid.points_free``).
        max_spacing_m: maximum distance between collision-check samples (pass half a cell).
        options: the smoother and its settings (:class:`SmoothingOptions`); ``overrides``
            replace single fields of it (``method='bezier'``, ...).
        inflated: the :class:`~biastar_ms_ros.planning.inflation.InflatedGrid` ``is_free`` comes
            from (the ``corridor`` smoother builds its boxes in it; without it, it falls
            back to minimum snap).  With it every chord (input polyline, dense curve
            samples, published path) is tested exactly against its ``blocked`` cells
            (:class:`~biastar_ms_ros.planning.segments.ChordCheck`); without it chords are
            sampled every ``max_spacing_m`` with ``is_free``.

    ``method`` 'minimum_snap' (repair loop + fallbacks), 'corridor' (boxes + Bezier control
    points inside them, falls back to minimum snap), 'bezier' (paper baseline: one
    global Bezier curve; collisions are only *reported*, never repaired, so
    ``collision_free`` may be False) or 'stop_and_turn' (alias 'none': no smoothing, the
    polyline timed with stop-and-turn).  ``path`` (the published one) has every chord
    free when ``collision_free`` is True: when its sampling still has a blocked chord after
    the halvings of :func:`arc_length_path`, the Bezier baseline reports it
    (``collision_free=False``), the others fall back to stop-and-turn of the input polyline
    (``fallback='stop_and_turn'``, the message says why).  Raises ``ValueError`` for an
    unknown method; otherwise never raises for bad geometry: invalid input gives
    ``status='invalid_input'``.
    A spent ``options.budget`` (or a QP solve stopped at its time limit) raises
    :class:`~biastar_ms_ros.planning.budget.PlanInterrupted` (stage ``smoothing``).
    """
    base = options or SmoothingOptions()
    if overrides:
        base = replace(base, **overrides)
    limits.validate()
    method = resolve(base.method)
    smoother_ = REGISTRY[method]()
    if not (max_spacing_m > 0.0 and np.isfinite(max_spacing_m)):
        raise ValueError(f"max_spacing_m must be finite and > 0, got {max_spacing_m!r}")
    # one copy of the options: the merge tolerance, and with a budget the bounded backend
    # (every QP solve of this call stops at the plan's deadline)
    fields = dict(merge_eps_m=min(MIN_SEGMENT_LENGTH_M, MERGE_FRACTION * max_spacing_m))
    if base.budget is not None:
        fields["backend"] = (base.backend or default_backend()).bounded(base.budget)
    opt = replace(base, **fields)

    try:
        pts = remove_duplicate_points(as_points(points), opt.merge_eps_m)
    except ValueError as exc:
        return invalid_result(method, f"invalid input: {exc}")
    chords_free = (ChordCheck(inflated) if inflated is not None
                   else sampled_chords(is_free, max_spacing_m))
    if pts.shape[0] == 1:
        free = bool(all_free(is_free, pts)[0]) and bool(chords_free(np.vstack((pts, pts)))[0])
        return build_result(method, Trajectory.at_rest(pts[0]), pts,
                            "start == goal: trajectory at rest", collision_free=free,
                            path=pts.copy(), path_times_s=np.zeros(1))

    try:
        polyline_free = bool(all_free(is_free, pts).all()) and bool(chords_free(pts).all())
        poly_note = "" if polyline_free else "; WARNING: the input polyline itself is not collision free"
        ctrl = add_extra_control_points(pts) if opt.extra_control_points else pts
        cap = smoother_.max_control_points
        if cap is not None and ctrl.shape[0] > cap:
            return invalid_result(method, f"invalid input: {ctrl.shape[0]} control points, "
                                  f"more than the {cap} the {method} smoother takes in one plan "
                                  "(use critical nodes, or smoother none)")
        inp = SmoothInput(pts=pts, ctrl=ctrl, limits=limits, is_free=is_free,
                          max_spacing_m=max_spacing_m, options=opt, method=method,
                          polyline_free=polyline_free, poly_note=poly_note, inflated=inflated,
                          chords_free=chords_free)
        result = smoother_.smooth(inp)
        spacing = 2.0 * max_spacing_m if opt.path_spacing_m is None else float(opt.path_spacing_m)
        poll = opt.poll if opt.budget is not None else None
        path, times, path_free = arc_length_path(result, chords_free, spacing, poll=poll)
        if not path_free and result.collision_free:
            note = (f"the published path's chords (poses <= {spacing:.3g} m apart, then "
                    "halved until 4 samplings) still touch a blocked cell")
            if method == "bezier":  # reported, never repaired
                result = replace(result, collision_free=False,
                                 message=f"Bezier baseline: {note} (not repaired)" + poly_note)
            else:
                result = stop_and_turn_result(inp, f"{result.message}; but {note}; fell back "
                                              "to stop-and-turn", result.collision_fixes,
                                              result.iterations, "stop_and_turn")
                path, times, path_free = arc_length_path(result, chords_free, spacing, poll=poll)
                if not path_free:  # (the polyline's own chords were free: float rounding)
                    result = replace(result, collision_free=False)
        return replace(result, path=path, path_times_s=times)
    except SampleCountError as exc:
        return invalid_result(method, f"invalid input: {exc}")


def warm_up(points: Optional[np.ndarray] = None, inflated=None,
            limits: Optional[Limits] = None, runs: Optional[list[dict]] = None,
            long_corridor: bool = True) -> list[SmoothResult]:
    """Compile (or load from numba's cache) the smoothing stage's kernels: with ``points``
    (K, 2) metres, a free path in ``inflated`` (an
    :class:`~biastar_ms_ros.planning.inflation.InflatedGrid`), every smoother of the
    registry and every minimum snap solver on it (samples every 0.1 s, collision checks
    every half cell); then the corridor's long-path interior point solver
    (:func:`~.corridor.solvers.knots.warm_up`), which a small map's path does not reach.
    Returns the smoothers' results (the caller warms the metrics on them).  One pipeline's
    subset (:mod:`~biastar_ms_ros.planning.warmup`): ``runs``, the
    :class:`~.base.SmoothingOptions` fields of each smoothing (``method``, ``solver``), and
    ``long_corridor`` (the long-corridor solver)."""
    out = []
    if runs is None:
        runs = [dict(method=m) for m in SMOOTHERS] + [dict(solver=s) for s in QP_SOLVERS]
    if points is not None and inflated is not None:
        limits = limits or Limits(max_velocity=0.5, max_acceleration=1.0)
        spacing = 0.5 * float(inflated.grid.resolution)
        for kw in runs:
            out.append(smooth_safe(points, limits, inflated.points_free, spacing,
                                   SmoothingOptions(sample_period_s=0.1, **kw), inflated=inflated))
        if out and out[0].path is not None:  # the published path's yaws (the planner's)
            headings(out[0].path, 0.0, 0.0)
        for res in out:  # the check of a rejected curve (a free warm path never has one)
            if res.polynomial is not None:
                skip = np.zeros(res.polynomial.num_segments, dtype=bool)
                skip[0] = True
                res.polynomial.sample_positions_located(0.1, skip=skip)
                break
    if long_corridor:
        knots.warm_up()
    return out

