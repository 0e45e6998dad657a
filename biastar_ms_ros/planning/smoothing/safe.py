"""Collision-safe smoothing: the check / repair loop and the one smoother registry.

:func:`smooth_safe` turns a collision-free polyline (the critical nodes, metres, map frame)
into a timed trajectory with one of the smoothers of :data:`SMOOTHERS`:

* ``minimum_snap`` (the paper's, :mod:`.min_snap`): sample the curve with spacing <=
  ``max_spacing_m`` (per segment, using a Bernstein upper bound of the speed), test samples
  with ``is_free``; for every colliding segment insert the midpoint of its chord as a new
  control point and re-solve (Richter, Bry & Roy 2016).  Bounded by ``max_insertions`` /
  ``max_iterations``; if still colliding, stop at the colliding segments
  (:func:`_minimum_snap_with_stops`), and if that does not clear it, fall back to
  stop-and-turn of the input polyline and say so.  Solver fallback chain: OSQP -> KKT ->
  stop-and-turn.
* ``bezier`` (the paper's baseline, :mod:`.bezier`): collisions are reported, never
  repaired.
* ``corridor`` (:mod:`.corridor`): minimum snap over Bezier pieces whose control points
  stay in boxes of free cells along the polyline, with the limits by construction: collision
  free without a repair loop.  Checked like the others; if the corridor or its QP fails
  (the message says why) it falls back to ``minimum_snap`` (``fallback='minimum_snap'``).
* ``stop_and_turn`` (alias ``none``, :mod:`.stop_and_turn`): no smoothing.

Options of a smoother are one :class:`SmoothingOptions` value.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Optional

import numpy as np

from ..polyline import cumulative_arc_length
from ..polyline import as_points, densify_polyline, remove_duplicate_points
from ..trajectory import MAX_SAMPLES, Limits, SampleCountError, Trajectory
from .bezier import bezier_samples_by_spacing, bezier_trajectory
from .corridor import Corridor, CorridorFailure, CorridorOptions, corridor_trajectory
from .min_snap import (MIN_SEGMENT_LENGTH_M, _resolve_segment_length, add_extra_control_points,
                       minimum_snap, rest_to_rest_segment, split_long_segments)
from .osqp_backend import QpBackend, default_backend
from .polynomial import PiecewisePolynomial
from .qp import MinSnapError
from .stop_and_turn import stop_and_turn_trajectory

#: The smoother names the planner, the CLI and the node accept (one list; ``none`` is
#: stop-and-turn: the polyline timed, no smoothing).
SMOOTHERS = ("minimum_snap", "corridor", "bezier", "none")
#: Other spellings accepted by :func:`smooth_safe` -> the registry name.
_ALIASES = {"none": "stop_and_turn"}
#: Tolerances that scale with the map: control points closer than this fraction of the
#: collision-check spacing (half a cell) are merged (capped at ``MIN_SEGMENT_LENGTH_M``).
MERGE_FRACTION = 1e-5


#: Most control points a QP smoother (minimum snap, corridor) or the Bezier baseline takes
#: in one plan: the QP's size, its memory and its single solve (stopped by OSQP's time
#: limit when ``time_left_s`` is given, but its set-up is not) grow with them.  More -> ``invalid_input`` (a raw path without critical nodes on a
#: long maze; stop-and-turn has no such cap).  About 1.4 s for minimum snap at the cap,
#: 1 s for the Bezier baseline at its own (measured in docs/robustness.md's rows).
MAX_CONTROL_POINTS = 5000
#: The Bezier baseline's cap (one global curve: its cost grows faster than linearly).
MAX_BEZIER_CONTROL_POINTS = 1000


class Interrupted(RuntimeError):
    """``should_stop`` returned True during smoothing (the planner maps it to ``timeout``
    or ``cancelled``)."""


@dataclass(frozen=True)
class SmoothingOptions:
    """Settings of :func:`smooth_safe` (units in the names).

    Attributes:
        method: a name of :data:`SMOOTHERS` (or ``stop_and_turn``).
        max_insertions: minimum snap: total midpoints the repair loop may insert.
        extra_control_points: add 1/4, 1/2, 3/4 points of every segment first (paper).
        solver: minimum snap's QP solver, 'banded' (exact, default), 'osqp' or 'kkt'
            (see :func:`~.min_snap.solve_coefficients`).
        sample_period_s: period of the returned trajectory samples (s).
        max_iterations: maximum re-solves of the repair loop.
        time_allocation, max_time_ratio: see
            :func:`~.time_allocation.allocate_segment_times`.
        refine_iterations: re-solves of :func:`~.time_allocation.refine_segment_times` per
            minimum snap solve (0 = one global time scale only).
        max_segment_length_m: minimum snap only: split longer polyline segments into equal
            pieces first (metres, ``'auto'`` or None; 'auto' here is at least 4 *
            ``max_spacing_m``, about two cells).  The pieces are on the polyline and are
            part of ``control_points``.
        osqp_settings: OSQP overrides (e.g. ``{'max_iter': 1}`` forces a failure).
        backend: the QP solver backend (None: :func:`~.osqp_backend.default_backend`).
        corridor: the ``corridor`` smoother's settings (:class:`~.corridor.CorridorOptions`).
        should_stop: polled between bounded units of work (every QP solve of the repair
            loop, of the stops and of the corridor); True raises :class:`Interrupted`.
        path_spacing_m: largest arc length between the poses of ``SmoothResult.path``
            (metres; None = 2 * max_spacing_m, one cell).
        time_left_s: None, or a callable returning the seconds left (the plan's deadline
            minus now): every OSQP solve gets it as its time limit
            (:meth:`~.osqp_backend.QpBackend.bounded`) and one stopped by it raises
            :class:`~.osqp_backend.QpTimeLimit`.
    """

    method: str = "minimum_snap"
    max_insertions: int = 20
    extra_control_points: bool = False
    solver: str = "banded"
    sample_period_s: float = 0.1
    max_iterations: int = 20
    time_allocation: str = "profile"
    osqp_settings: Optional[dict] = None
    max_time_ratio: Optional[float] = 5.0
    refine_iterations: int = 3
    max_segment_length_m: object = "auto"
    backend: Optional[QpBackend] = None
    corridor: CorridorOptions = CorridorOptions()
    should_stop: Optional[Callable[[], bool]] = None
    path_spacing_m: Optional[float] = None
    time_left_s: Optional[Callable[[], float]] = None

    def min_snap_kwargs(self) -> dict:
        """The keyword arguments of :func:`~.min_snap.minimum_snap` these options set
        (besides the solver and the segment length)."""
        return dict(time_allocation=self.time_allocation, max_time_ratio=self.max_time_ratio,
                    osqp_settings=self.osqp_settings, refine_iterations=self.refine_iterations,
                    backend=self.backend, min_segment_length_m=self.merge_eps_m)

    #: set by :func:`smooth_safe` from the collision-check spacing (metres)
    merge_eps_m: float = MIN_SEGMENT_LENGTH_M

    def poll(self) -> None:
        """Raise :class:`Interrupted` if ``should_stop`` says so."""
        if self.should_stop is not None and self.should_stop():
            raise Interrupted("stopped during smoothing")


@dataclass
class SmoothResult:
    """Outcome of :func:`smooth_safe`.

    Attributes:
        trajectory: sampled trajectory to execute (always present; 0 samples only for
            ``status='invalid_input'``).
        polynomial: the minimum-snap polynomial, or None (Bezier / stop-and-turn / 1 point).
        control_points: (K, 2) control points used (metres) including inserted ones.
        collision_fixes: number of midpoints inserted by the collision loop.
        solver_used: 'banded' | 'osqp' | 'kkt' | 'none'.
        fallback: None | 'minimum_snap' (the corridor failed, see the message) | 'kkt'
            (the banded solve or OSQP failed, exact KKT used) | 'stops' (the repair loop
            ran out: the robot stops at both ends of the segments that still collided, see
            :func:`_minimum_snap_with_stops`) | 'stop_and_turn'.
        message: human-readable explanation.
        collision_free: every dense sample (spacing <= max_spacing_m) and every sample of
            ``trajectory`` passed ``is_free``.
        method: 'minimum_snap' | 'corridor' | 'bezier' | 'stop_and_turn'.
        status: 'ok' or 'invalid_input'.
        iterations: QP solves performed (the collision loop's, or the corridor's).
        corridor: the boxes of the ``corridor`` smoother (None for the others).
        path: (P, 2) the geometric path of ``trajectory`` sampled by ARC LENGTH (metres):
            consecutive poses at most ``path_spacing_m`` apart along the curve, every
            chord between them checked free (see :func:`arc_length_path`); None when
            ``status='invalid_input'``.
        path_times_s: (P,) seconds: when the trajectory passes each point of ``path``.
    """

    trajectory: Trajectory
    polynomial: Optional[PiecewisePolynomial]
    control_points: np.ndarray
    collision_fixes: int
    solver_used: str
    fallback: Optional[str]
    message: str
    collision_free: bool
    method: str = "minimum_snap"
    status: str = "ok"
    iterations: int = 0
    corridor: Optional[Corridor] = None
    path: Optional[np.ndarray] = None
    path_times_s: Optional[np.ndarray] = None


def _empty_trajectory() -> Trajectory:
    z = np.zeros(0)
    return Trajectory(z, z, z, z, z, z, z, z, z, z)


def _all_free(is_free: Callable[[np.ndarray], np.ndarray], xy: np.ndarray) -> np.ndarray:
    return np.asarray(is_free(np.asarray(xy, dtype=float).reshape(-1, 2)), dtype=bool).reshape(-1)


def _minimum_snap_with_stops(
    ctrl: np.ndarray,
    bad: np.ndarray,
    limits: Limits,
    is_free: Callable[[np.ndarray], np.ndarray],
    max_spacing_m: float,
    sample_period_s: float,
    solver: str,
    options: dict,
    max_stop_fraction: float = 0.5,
    poll: Optional[Callable[[], None]] = None,
) -> Optional[tuple["PiecewisePolynomial", Trajectory, int, int]]:
    """Last resort of :func:`smooth_safe` before stop-and-turn: stop at some knots.

    The robot comes to rest (velocity, acceleration and jerk zero) at both ends of every
    segment that still collides, and the pieces between stops are solved as independent
    rest-to-rest minimum snap problems, so the whole curve stays C3 (every derivative is zero
    on both sides of a stop).  A piece of one segment between two stops moves along the
    straight segment (a rest-to-rest degree-7 polynomial is monotone and, with the data of
    both coordinates on one line, stays on it), which is collision free when the polyline is:
    so collisions left in the new curve add stops at their segments, until the curve is free.

    ``ctrl``: (K, 2) control points (metres); ``bad``: indices of the colliding segments.
    Returns (polynomial, trajectory, number of interior stops, solves), or None when the
    pieces cannot be solved, the stops cannot clear a collision (e.g. the polyline itself
    collides) or more than ``max_stop_fraction`` of the interior knots would be stops: the
    caller then falls back to stop-and-turn, which for that many stops is as good (it stops
    at every vertex but merges straight-on ones, and its trapezoidal profile is faster than
    the rest-to-rest polynomials) and far cheaper to compute.
    """
    k = len(ctrl)
    stops = {0, k - 1}
    bad = np.asarray(bad, dtype=int)
    stops.update(bad.tolist())
    stops.update((bad + 1).tolist())
    solves = 0
    # (a, b) -> (piece, its colliding segments as ctrl segment indices); a piece is an
    # independent rest-to-rest curve, so both survive the later rounds unchanged.
    cache: dict[tuple[int, int], tuple[PiecewisePolynomial, np.ndarray]] = {}
    for _ in range(k + 1):  # each round adds a stop or returns
        if poll is not None:
            poll()
        if len(stops) - 2 > max_stop_fraction * max(k - 2, 1):
            return None
        knots = sorted(stops)
        spans = list(zip(knots[:-1], knots[1:]))
        new = [ab for ab in spans if ab not in cache]
        samples, owners = [], []
        for a, b in new:
            if b == a + 1:  # one segment: the rest-to-rest polynomial is fixed
                p = rest_to_rest_segment(ctrl[a], ctrl[b], limits)
            else:
                solves += 1
                try:
                    p = minimum_snap(ctrl[a:b + 1], limits, solver=solver,
                                     max_segment_length_m=None, **options)
                except (MinSnapError, ValueError):
                    return None
                if not np.isfinite(p.coefficients).all() or p.num_segments != b - a:
                    return None  # (the pieces must keep ctrl's segments one to one)
            try:
                xy, seg = p.sample_by_spacing(max_spacing_m)
            except ValueError:
                return None
            cache[(a, b)] = (p, np.zeros(0, dtype=int))
            samples.append(xy)
            owners.append(seg + a)
        if samples:  # one collision query for every new piece
            seg_all = np.concatenate(owners)
            hit_all = seg_all[~_all_free(is_free, np.vstack(samples))]
            for a, b in new:
                hit = np.unique(hit_all[(hit_all >= a) & (hit_all < b)])
                if hit.size:
                    cache[(a, b)] = (cache[(a, b)][0], hit)
        hit = np.concatenate([cache[ab][1] for ab in spans])
        if not hit.size:
            pieces = [cache[ab][0] for ab in spans]
            used = {p.solver_used for p in pieces}
            poly = PiecewisePolynomial(
                np.concatenate([p.coefficients for p in pieces]),
                np.concatenate([p.durations for p in pieces]),
                solver_used="kkt" if "kkt" in used else solver if used - {"none"} else "none",
                points=ctrl,
                message=f"rest-to-rest minimum snap over {len(pieces)} piece(s)",
                info=dict(stops=len(knots) - 2))
            traj, traj_seg = poly._sample_located(sample_period_s)  # handed out: checked too
            free = _all_free(is_free, traj.positions())
            if free.all():
                return poly, traj, len(knots) - 2, solves
            hit = traj_seg[~free]
        more = (set(hit.tolist()) | set((hit + 1).tolist())) - stops
        if not more:  # a collision the stops cannot clear (the polyline itself collides)
            return None
        stops |= more
    return None  # pragma: no cover - k rounds add every knot


@dataclass
class _Input:
    """The cleaned input every smoother of the registry receives."""

    pts: np.ndarray  # (K, 2) polyline without duplicates (metres)
    ctrl: np.ndarray  # control points (with the extra quarter points if asked)
    limits: Limits
    is_free: Callable[[np.ndarray], np.ndarray]
    max_spacing_m: float
    options: SmoothingOptions
    method: str
    polyline_free: bool
    poly_note: str
    inflated: object = None  # the InflatedGrid (the corridor smoother needs it)

    def stop_and_turn(self, reason: str, fixes: int, iterations: int, fallback: Optional[str],
                      notes: tuple = ()) -> SmoothResult:
        """Stop-and-turn along the input polyline, with ``reason`` as the message."""
        traj = stop_and_turn_trajectory(self.pts, self.limits, self.options.sample_period_s)
        msg = "; ".join([reason] + list(notes)) + self.poly_note
        free = self.polyline_free and bool(_all_free(self.is_free, traj.positions()).all())
        return SmoothResult(trajectory=traj, polynomial=None, control_points=self.pts,
                            collision_fixes=fixes, solver_used="none", fallback=fallback,
                            message=msg, collision_free=free, method=self.method, status="ok",
                            iterations=iterations)


def _smooth_stop_and_turn(inp: _Input) -> SmoothResult:
    return inp.stop_and_turn("stop-and-turn along the polyline", 0, 0, None)


def _smooth_bezier(inp: _Input) -> SmoothResult:
    ctrl, opt = inp.ctrl, inp.options
    traj = bezier_trajectory(ctrl, inp.limits, opt.sample_period_s)
    dense = np.vstack((bezier_samples_by_spacing(ctrl, inp.max_spacing_m), traj.positions()))
    n_bad = int(np.count_nonzero(~_all_free(inp.is_free, dense)))
    free = n_bad == 0
    msg = ("Bezier baseline: collision free" if free else
           f"Bezier baseline: {n_bad} of {dense.shape[0]} samples collide (not repaired)")
    return SmoothResult(trajectory=traj, polynomial=None, control_points=ctrl, collision_fixes=0,
                        solver_used="none", fallback=None, message=msg + inp.poly_note,
                        collision_free=free, method=inp.method, status="ok", iterations=1)


def _smooth_minimum_snap(inp: _Input) -> SmoothResult:
    """The paper's minimum snap with the repair loop (see the module docstring)."""
    opt, limits, is_free, max_spacing_m = inp.options, inp.limits, inp.is_free, inp.max_spacing_m
    ctrl = inp.ctrl
    piece = _resolve_segment_length(ctrl, limits, opt.max_segment_length_m)
    if piece is not None and opt.max_segment_length_m == "auto":
        piece = max(piece, 4.0 * max_spacing_m)  # pieces under ~2 cells only cost time
    if piece is not None:
        ctrl = split_long_segments(ctrl, piece)

    notes: list[str] = []

    def stop_and_turn(reason: str, fixes: int, iterations: int, fallback: Optional[str]) -> SmoothResult:
        return inp.stop_and_turn(reason, fixes, iterations, fallback, tuple(notes))

    current = opt.solver
    fallback: Optional[str] = None
    fixes = 0
    for iteration in range(1, opt.max_iterations + 2):
        opt.poll()
        ctrl = remove_duplicate_points(ctrl, opt.merge_eps_m)  # keeps indices aligned
        try:
            poly = minimum_snap(ctrl, limits, solver=current, time_allocation=opt.time_allocation,
                                max_time_ratio=opt.max_time_ratio, osqp_settings=opt.osqp_settings,
                                refine_iterations=opt.refine_iterations, max_segment_length_m=None,
                                backend=opt.backend, min_segment_length_m=opt.merge_eps_m)
        except (MinSnapError, ValueError) as exc:
            return stop_and_turn(f"minimum snap failed ({exc}); fell back to stop-and-turn",
                                 fixes, iteration, "stop_and_turn")
        if poly.solver_used != current:
            notes.append(poly.message)
            fallback = "kkt"
            current = poly.solver_used
        if not np.isfinite(poly.coefficients).all():
            return stop_and_turn("minimum snap produced non-finite values; stop-and-turn",
                                 fixes, iteration, "stop_and_turn")
        try:
            xy, seg = poly.sample_by_spacing(max_spacing_m)
        except ValueError as exc:
            return stop_and_turn(f"minimum snap curve unusable ({exc}); fell back to stop-and-turn",
                                 fixes, iteration, "stop_and_turn")
        traj, traj_seg = poly._sample_located(opt.sample_period_s)  # handed out: checked too
        xy = np.vstack((xy, traj.positions()))
        seg = np.concatenate((seg, traj_seg))
        free = _all_free(is_free, xy)
        if free.all():
            msg = f"minimum snap ok after {fixes} insertion(s), {iteration} solve(s); {poly.message}"
            if notes:
                msg += "; " + "; ".join(notes)
            return SmoothResult(trajectory=traj, polynomial=poly, control_points=ctrl,
                                collision_fixes=fixes, solver_used=current, fallback=fallback,
                                message=msg + inp.poly_note, collision_free=True,
                                method=inp.method, status="ok", iterations=iteration)
        bad = np.unique(seg[~free])
        budget = opt.max_insertions - fixes
        if budget <= 0 or iteration > opt.max_iterations:
            with_stops = _minimum_snap_with_stops(
                ctrl, bad, limits, is_free, max_spacing_m, opt.sample_period_s, current,
                opt.min_snap_kwargs(), poll=opt.poll)
            if with_stops is not None:
                poly, traj, n_stops, solves = with_stops
                msg = (f"minimum snap still collided in {bad.size} segment(s) after {fixes} "
                       f"insertion(s), {iteration} solve(s); fell back to minimum snap with "
                       f"stops at {n_stops} of {len(ctrl) - 2} interior knots ({solves} "
                       "more solve(s))")
                if notes:
                    msg += "; " + "; ".join(notes)
                return SmoothResult(trajectory=traj, polynomial=poly, control_points=ctrl,
                                    collision_fixes=fixes, solver_used=poly.solver_used,
                                    fallback="stops", message=msg + inp.poly_note,
                                    collision_free=True, method=inp.method, status="ok",
                                    iterations=iteration + solves)
            return stop_and_turn(
                f"minimum snap still collides in {bad.size} segment(s) after {fixes} insertion(s); "
                "stops at those segments did not clear it within half of the knots; fell back "
                "to stop-and-turn", fixes, iteration, "stop_and_turn")
        bad = bad[:budget]
        mids = 0.5 * (ctrl[bad] + ctrl[bad + 1])
        ctrl = np.insert(ctrl, bad + 1, mids, axis=0)
        fixes += int(bad.size)
    raise AssertionError("unreachable")  # pragma: no cover


def _smooth_corridor(inp: _Input) -> SmoothResult:
    """Corridor minimum snap (see :mod:`.corridor`); minimum snap when it fails."""
    opt = inp.options
    reason = None
    if inp.inflated is None:
        reason = "the corridor smoother needs the inflated grid"
    else:
        try:
            cres = corridor_trajectory(inp.pts, inp.inflated, inp.limits, opt.corridor,
                                       backend=opt.backend, should_stop=opt.should_stop)
        except CorridorFailure as exc:
            opt.poll()  # a stop request is not a corridor failure
            reason = str(exc)
        else:
            poly = cres.polynomial
            try:
                xy, _seg = poly.sample_by_spacing(inp.max_spacing_m)
            except ValueError as exc:
                xy, reason = None, f"corridor curve unusable ({exc})"
            if xy is not None:
                traj = poly.sample(opt.sample_period_s)
                dense = np.vstack((xy, traj.positions()))
                bad = int(np.count_nonzero(~_all_free(inp.is_free, dense)))
                if bad == 0:
                    return SmoothResult(trajectory=traj, polynomial=poly, control_points=inp.pts,
                                        collision_fixes=0, solver_used="osqp", fallback=None,
                                        message=cres.message + inp.poly_note, collision_free=True,
                                        method=inp.method, status="ok", iterations=cres.solves,
                                        corridor=cres.corridor)
                reason = f"corridor trajectory has {bad} of {dense.shape[0]} samples in blocked cells"
    res = _smooth_minimum_snap(inp)
    return replace(res, fallback="minimum_snap",
                   message=f"corridor failed ({reason}); fell back to minimum snap"
                           + (f" (itself with fallback {res.fallback})" if res.fallback else "")
                           + f": {res.message}")


#: The ONE smoother registry: name -> smoother of the cleaned input.
_REGISTRY: dict[str, Callable[[_Input], SmoothResult]] = {
    "minimum_snap": _smooth_minimum_snap,
    "corridor": _smooth_corridor,
    "bezier": _smooth_bezier,
    "stop_and_turn": _smooth_stop_and_turn,
}


def arc_length_path(result: SmoothResult, is_free: Callable[[np.ndarray], np.ndarray],
                    spacing_m: float, check_spacing_m: float,
                    max_rounds: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """The geometric path of ``result`` (P, 2) metres, sampled by arc length, and the time
    (P,) seconds at which the trajectory passes each point.

    Consecutive points are at most ``spacing_m`` apart along the curve: the polynomial by
    its Bernstein speed bound (:meth:`~.polynomial.PiecewisePolynomial.sample_by_spacing`),
    the Bezier baseline by its hodograph bound, stop-and-turn is the polyline itself.  A
    controller drawing the chords between consecutive points must stay free too: every
    chord is checked every ``check_spacing_m``; while one is not, the spacing is halved
    (at most ``max_rounds`` times).  Raises :class:`SampleCountError` beyond
    :data:`~biastar_ms_ros.planning.trajectory.MAX_SAMPLES` points.  Times: exact on a
    polynomial (segment and parameter of every point), else from the arc length along the
    trajectory's samples (stop-and-turn: the same polyline, so exact up to rounding).
    """
    traj = result.trajectory
    traj_pos = traj.positions()
    step = float(spacing_m)
    path, times = traj_pos, None
    for _ in range(max(1, int(max_rounds))):
        times = None
        if result.polynomial is not None:
            poly = result.polynomial
            try:
                path, seg, tau = poly.sample_by_spacing(step, max_samples=MAX_SAMPLES,
                                                        with_parameters=True)
            except ValueError as exc:
                raise SampleCountError(str(exc)) from exc
            inner = ~((tau == 0.0) & (seg > 0))  # a knot once, not as end and start
            path, seg, tau = path[inner], seg[inner], tau[inner]
            path[0], path[-1] = traj_pos[0], traj_pos[-1]
            times = poly.knot_times[seg] + tau * poly.durations[seg]
        elif result.method == "bezier":
            path = bezier_samples_by_spacing(result.control_points, step)
        else:  # stop-and-turn (or at rest): the polyline, densified
            pts = result.control_points if len(result.control_points) else traj_pos
            path = densify_polyline(pts, step)
        if path.shape[0] > MAX_SAMPLES:
            raise SampleCountError(f"the path would need {path.shape[0]} poses at {step:.3g} m, "
                                   f"more than the cap of {MAX_SAMPLES:.0e}")
        if path.shape[0] < 2 or _all_free(is_free, densify_polyline(path, check_spacing_m)).all():
            break
        step *= 0.5
    if times is None:
        times = _times_by_arc_length(path, traj_pos, np.asarray(traj.t, dtype=float))
    return path, times


def _times_by_arc_length(path: np.ndarray, traj_pos: np.ndarray, traj_t: np.ndarray) -> np.ndarray:
    """Times (s) of path points (P, 2) by their arc length along the path, interpolated in
    the arc length of the trajectory samples (both from start to goal); non-decreasing."""
    s_path, s_traj = cumulative_arc_length(path), cumulative_arc_length(traj_pos)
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
            back to minimum snap).

    ``method`` 'minimum_snap' (repair loop + fallbacks), 'corridor' (boxes + Bezier control
    points inside them, falls back to minimum snap), 'bezier' (paper baseline: one
    global Bezier curve; collisions are only *reported*, never repaired, so
    ``collision_free`` may be False) or 'stop_and_turn' (alias 'none': no smoothing, the
    polyline timed with stop-and-turn).  Raises ``ValueError`` for an unknown method;
    otherwise never raises for bad geometry: invalid input gives ``status='invalid_input'``.
    """
    opt = replace(options or SmoothingOptions(), **overrides)
    limits.validate()
    method = _ALIASES.get(opt.method, opt.method)
    if method not in _REGISTRY:
        raise ValueError(f"unknown method {opt.method!r}")
    if not (max_spacing_m > 0.0 and np.isfinite(max_spacing_m)):
        raise ValueError(f"max_spacing_m must be finite and > 0, got {max_spacing_m!r}")
    opt = replace(opt, merge_eps_m=min(MIN_SEGMENT_LENGTH_M, MERGE_FRACTION * max_spacing_m))
    if opt.time_left_s is not None:  # every QP solve of this call stops at the deadline
        opt = replace(opt, backend=(opt.backend or default_backend()).bounded(opt.time_left_s))

    def invalid(message: str) -> SmoothResult:
        return SmoothResult(trajectory=_empty_trajectory(), polynomial=None,
                            control_points=np.zeros((0, 2)), collision_fixes=0, solver_used="none",
                            fallback=None, message=message, collision_free=False,
                            method=method, status="invalid_input", iterations=0)

    try:
        pts = remove_duplicate_points(as_points(points), opt.merge_eps_m)
    except ValueError as exc:
        return invalid(f"invalid input: {exc}")
    if pts.shape[0] == 1:
        free = bool(_all_free(is_free, pts)[0])
        return SmoothResult(trajectory=Trajectory.at_rest(pts[0]), polynomial=None,
                            control_points=pts, collision_fixes=0, solver_used="none",
                            fallback=None, message="start == goal: trajectory at rest",
                            collision_free=free, method=method, status="ok", iterations=0,
                            path=pts.copy(), path_times_s=np.zeros(1))

    try:
        polyline_free = bool(_all_free(is_free, densify_polyline(pts, max_spacing_m)).all())
        poly_note = "" if polyline_free else "; WARNING: the input polyline itself is not collision free"
        ctrl = add_extra_control_points(pts) if opt.extra_control_points else pts
        cap = MAX_BEZIER_CONTROL_POINTS if method == "bezier" else MAX_CONTROL_POINTS
        if method != "stop_and_turn" and ctrl.shape[0] > cap:
            return invalid(f"invalid input: {ctrl.shape[0]} control points, more than the "
                           f"{cap} the {method} smoother takes in one plan "
                           "(use critical nodes, or smoother none)")
        result = _REGISTRY[method](_Input(pts=pts, ctrl=ctrl, limits=limits, is_free=is_free,
                                          max_spacing_m=max_spacing_m, options=opt, method=method,
                                          polyline_free=polyline_free, poly_note=poly_note,
                                          inflated=inflated))
        spacing = 2.0 * max_spacing_m if opt.path_spacing_m is None else float(opt.path_spacing_m)
        path, times = arc_length_path(result, is_free, spacing, max_spacing_m)
        return replace(result, path=path, path_times_s=times)
    except SampleCountError as exc:
        return invalid(f"invalid input: {exc}")
