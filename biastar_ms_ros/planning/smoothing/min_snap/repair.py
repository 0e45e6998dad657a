"""The minimum snap smoother with its collision repair loop (Richter, Bry & Roy 2016).

Sample the curve with spacing <= ``max_spacing_m`` (per segment, using a Bernstein upper
bound of the speed) and the trajectory handed out, test them with ``is_free`` and the chords
between the curve samples with the input's chord test (:func:`~..base.check_curve`); for
every colliding segment insert the midpoint of its chord as a new control point and
re-solve.  Bounded by ``max_insertions`` / ``max_iterations``;
if still colliding, stop at the colliding segments (:func:`minimum_snap_with_stops`), and if
that does not clear it, fall back to stop-and-turn of the input polyline and say so.
Solver fallback chain: the chosen QP solver -> KKT -> stop-and-turn.  Metres, seconds, map
frame.
"""

from __future__ import annotations

from typing import Callable, ClassVar, Optional

import numpy as np

from ...polyline import remove_duplicate_points
from ...trajectory import Limits, Trajectory
from ..base import ChordsFree, SmoothInput, SmoothResult, all_free
from ..errors import MinSnapError
from ..polynomial import PiecewisePolynomial
from ..sample_check import check_trajectory_samples
from ..stop_and_turn import stop_and_turn_result
from .solve import minimum_snap, resolve_segment_length, rest_to_rest_segment, split_long_segments

#: Most control points a QP smoother (minimum snap, corridor) takes in one plan: the QP's
#: size, its memory and its single solve (stopped by OSQP's time limit, but its set-up is
#: not) grow with them.  More -> ``invalid_input`` (a raw path without critical nodes on a
#: long maze; stop-and-turn has no such cap).  The time at the cap: docs/robustness.md.
MAX_CONTROL_POINTS = 5000


def minimum_snap_with_stops(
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
    chords_free: Optional[ChordsFree] = None,
    inflated=None,
) -> Optional[tuple["PiecewisePolynomial", Trajectory, int, int]]:
    """Last resort of the repair loop before stop-and-turn: stop at some knots.

    The robot comes to rest (velocity, acceleration and jerk zero) at both ends of every
    segment that still collides, and the pieces between stops are solved as independent
    rest-to-rest minimum snap problems, so the whole curve stays C3 (every derivative is zero
    on both sides of a stop).  A piece of one segment between two stops moves along the
    straight segment (a rest-to-rest degree-7 polynomial is monotone and, with the data of
    both coordinates on one line, stays on it), which is collision free when the polyline is:
    so collisions left in the new curve add stops at their segments, until the curve is free.

    ``ctrl``: (K, 2) control points (metres); ``bad``: indices of the colliding segments.
    The curve samples of every piece are checked with ``is_free`` and, with ``chords_free``,
    the chords between them (:func:`~..base.samples_free`), as :func:`~..base.check_curve`:
    the new pieces of a round in one point query and one chord query (the chords between
    two pieces' samples left out).  ``inflated``: the
    :class:`~biastar_ms_ros.planning.inflation.InflatedGrid` ``is_free`` is the
    ``points_free`` of, if so: the trajectory samples of the curve are checked on it in one
    compiled pass (:func:`~..sample_check.check_trajectory_samples`, the same verdict and
    segments).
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
        if samples:  # one point query and one chord query for every new piece
            seg_all = np.concatenate(owners)
            xy_all = np.vstack(samples)
            free_all = all_free(is_free, xy_all)
            if chords_free is not None and xy_all.shape[0] >= 2:
                chord = np.asarray(chords_free(xy_all), dtype=bool).reshape(-1)
                chord[np.cumsum([xy.shape[0] for xy in samples])[:-1] - 1] = True  # joints
                free_all[:-1] &= chord
                free_all[1:] &= chord
            hit_all = seg_all[~free_all]
            if hit_all.size:  # sorted unique (np.unique's values), split by piece
                hit_u = np.flatnonzero(np.bincount(hit_all))
                for a, b in new:
                    lo, hi = np.searchsorted(hit_u, (a, b))
                    if hi > lo:
                        cache[(a, b)] = (cache[(a, b)][0], hit_u[lo:hi])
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
            if inflated is not None and is_free == inflated.points_free:  # handed out
                res = check_trajectory_samples(poly, sample_period_s, inflated,
                                               np.zeros(poly.num_segments, dtype=bool),
                                               keep=True)
                traj_xy, hit = res.positions, np.flatnonzero(res.bad)
            else:
                traj_xy, traj_seg = poly.sample_positions_located(sample_period_s)
                free = all_free(is_free, traj_xy)
                hit = traj_seg[~free]
            if not hit.size:
                traj = poly.sample_located(sample_period_s, positions=traj_xy)[0]
                return poly, traj, len(knots) - 2, solves
        more = (set(hit.tolist()) | set((hit + 1).tolist())) - stops
        if not more:  # a collision the stops cannot clear (the polyline itself collides)
            return None
        stops |= more
    return None  # pragma: no cover - k rounds add every knot


class MinimumSnapSmoother:
    """The paper's smoother: minimum snap through the control points, with the repair loop
    and its fallbacks (the module doc)."""

    name: ClassVar[str] = "minimum_snap"
    aliases: ClassVar[tuple[str, ...]] = ()
    listed_name: ClassVar[str] = "minimum_snap"
    max_control_points: ClassVar[Optional[int]] = MAX_CONTROL_POINTS

    def smooth(self, inp: SmoothInput) -> SmoothResult:
        opt, limits, is_free, max_spacing_m = inp.options, inp.limits, inp.is_free, inp.max_spacing_m
        ctrl = inp.ctrl
        piece = resolve_segment_length(ctrl, limits, opt.max_segment_length_m)
        if piece is not None and opt.max_segment_length_m == "auto":
            piece = max(piece, 4.0 * max_spacing_m)  # pieces under ~2 cells only cost time
        if piece is not None:
            ctrl = split_long_segments(ctrl, piece)

        notes: list[str] = []

        def stop_and_turn(reason: str, fixes: int, iterations: int, fallback: Optional[str]) -> SmoothResult:
            return stop_and_turn_result(inp, reason, fixes, iterations, fallback, tuple(notes))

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
            # the samples handed out are checked too: their positions (the trajectory's
            # own values; not those of segments the dense samples already reject), the
            # whole trajectory only for the curve that passes
            budget = opt.max_insertions - fixes
            final = budget <= 0 or iteration > opt.max_iterations  # then the stops need all
            check = inp.check_polynomial(poly, xy, seg, opt.sample_period_s,
                                         first=None if final else budget)
            if check.ok:
                traj = poly.sample_located(opt.sample_period_s, positions=check.positions)[0]
                msg = f"minimum snap ok after {fixes} insertion(s), {iteration} solve(s); {poly.message}"
                if notes:
                    msg += "; " + "; ".join(notes)
                return inp.result(traj, ctrl, msg, polynomial=poly, collision_fixes=fixes,
                                  solver_used=current, fallback=fallback, collision_free=True,
                                  iterations=iteration)
            bad = check.blocked_segments()
            if final:
                with_stops = minimum_snap_with_stops(
                    ctrl, bad, limits, is_free, max_spacing_m, opt.sample_period_s, current,
                    opt.min_snap_kwargs(), poll=opt.poll, chords_free=inp.chords_free,
                    inflated=inp.inflated)
                if with_stops is not None:
                    poly, traj, n_stops, solves = with_stops
                    msg = (f"minimum snap still collided in {bad.size} segment(s) after {fixes} "
                           f"insertion(s), {iteration} solve(s); fell back to minimum snap with "
                           f"stops at {n_stops} of {len(ctrl) - 2} interior knots ({solves} "
                           "more solve(s))")
                    if notes:
                        msg += "; " + "; ".join(notes)
                    return inp.result(traj, ctrl, msg, polynomial=poly, collision_fixes=fixes,
                                      solver_used=poly.solver_used, fallback="stops",
                                      collision_free=True, iterations=iteration + solves)
                return stop_and_turn(
                    f"minimum snap still collides in {bad.size} segment(s) after {fixes} insertion(s); "
                    "stops at those segments did not clear it within half of the knots; fell back "
                    "to stop-and-turn", fixes, iteration, "stop_and_turn")
            bad = bad[:budget]
            mids = 0.5 * (ctrl[bad] + ctrl[bad + 1])
            ctrl = np.insert(ctrl, bad + 1, mids, axis=0)
            fixes += int(bad.size)
        raise AssertionError("unreachable")  # pragma: no cover
