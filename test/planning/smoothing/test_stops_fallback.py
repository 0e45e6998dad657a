"""The stops fallback of the repair loop (``minimum_snap_with_stops``) against the code
it replaced (kept here as the reference): the new pieces of a round checked in one point
query and one chord query, and on the inflated grid the curve's trajectory samples in one
compiled pass; the same polynomial, trajectory, stops and solves, bit for bit, on random
polylines over random grids (with the grid's ``points_free`` and with a plain callable),
including a 2-point polyline and pieces of one segment.
"""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np
import pytest

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.inflation import inflate
from biastar_ms_ros.planning.segments import ChordCheck
from biastar_ms_ros.planning.smoothing.base import ChordsFree, all_free, samples_free
from biastar_ms_ros.planning.smoothing.errors import MinSnapError
from biastar_ms_ros.planning.smoothing.min_snap.repair import minimum_snap_with_stops
from biastar_ms_ros.planning.smoothing.min_snap.solve import minimum_snap, rest_to_rest_segment
from biastar_ms_ros.planning.smoothing.polynomial import PiecewisePolynomial
from biastar_ms_ros.planning.trajectory import Limits, Trajectory

FIELDS = ("t", "x", "y", "vx", "vy", "ax", "ay", "jx", "jy", "heading")


def _stops_reference(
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
) -> Optional[tuple["PiecewisePolynomial", Trajectory, int, int]]:
    """The stops fallback before the batched checks (3aca424), the reference."""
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
        if samples:  # one point query for every new piece; chords piece by piece
            seg_all = np.concatenate(owners)
            if chords_free is None:
                free_all = all_free(is_free, np.vstack(samples))
            else:
                free_all = np.concatenate([samples_free(is_free, chords_free, xy)
                                           for xy in samples])
            hit_all = seg_all[~free_all]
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
            traj_xy, traj_seg = poly.sample_positions_located(sample_period_s)  # handed out
            free = all_free(is_free, traj_xy)
            if free.all():
                traj = poly.sample_located(sample_period_s, positions=traj_xy)[0]
                return poly, traj, len(knots) - 2, solves
            hit = traj_seg[~free]
        more = (set(hit.tolist()) | set((hit + 1).tolist())) - stops
        if not more:  # a collision the stops cannot clear (the polyline itself collides)
            return None
        stops |= more
    return None  # pragma: no cover - k rounds add every knot


def _case(seed):
    """A random polyline on a grid with blocked cells near it (never on it: 0.12 - 0.5 m
    from it, where the minimum snap curves swing), and a few 'bad' segments to stop at."""
    rng = np.random.default_rng(seed)
    k = int(rng.integers(2, 14))
    res = 0.1
    pts = np.cumsum(rng.uniform(0.3, 1.2, (k, 2)) * rng.choice([-1, 1], (k, 2)), axis=0)
    pts -= pts.min(axis=0) - 1.5
    w, h = (np.ceil((pts.max(axis=0) + 1.5) / res).astype(int) + 1)
    cy, cx = np.mgrid[0:h, 0:w]
    centres = np.stack(((cx + 0.5) * res, (cy + 0.5) * res), axis=-1).reshape(-1, 2)
    dist = np.full(centres.shape[0], np.inf)
    for a, b in zip(pts[:-1], pts[1:]):  # distance of every cell centre to the polyline
        u = np.clip(((centres - a) @ (b - a)) / max((b - a) @ (b - a), 1e-12), 0.0, 1.0)
        dist = np.minimum(dist, np.hypot(*(centres - (a + u[:, None] * (b - a))).T))
    near = (dist > 0.12 + res) & (dist < 0.5)
    data = np.where(near & (rng.random(near.size) < rng.choice([0.05, 0.2, 0.5])), 100, 0)
    grid = GridMap(width=int(w), height=int(h), resolution=res,
                   data=data.reshape(h, w).astype(np.int8))
    inflated = inflate(grid, 0.0, 65, True)
    bad = np.flatnonzero(rng.random(k - 1) < 0.2)
    return pts, bad, inflated


@pytest.mark.parametrize("seed", range(40))
def test_the_stops_fallback_equals_the_reference(seed):
    pts, bad, inflated = _case(seed)
    limits = Limits(max_velocity=0.5, max_acceleration=0.5)
    opts = dict(time_allocation="profile", max_time_ratio=5.0, osqp_settings=None,
                refine_iterations=3, backend=None, min_segment_length_m=1e-6)
    chords = ChordCheck(inflated)
    plain = lambda q: inflated.points_free(q)  # not the grid's method: no compiled pass
    for period, frac in ((0.1, 0.5), (0.37, 1.0)):  # (1.0: stops at every knot allowed)
        want = _stops_reference(pts, bad, limits, inflated.points_free, 0.05, period, "banded",
                                opts, max_stop_fraction=frac, chords_free=chords)
        for got in (minimum_snap_with_stops(pts, bad, limits, inflated.points_free, 0.05, period,
                                            "banded", opts, max_stop_fraction=frac,
                                            chords_free=chords, inflated=inflated),
                    minimum_snap_with_stops(pts, bad, limits, plain, 0.05, period, "banded",
                                            opts, max_stop_fraction=frac, chords_free=chords,
                                            inflated=inflated),
                    minimum_snap_with_stops(pts, bad, limits, inflated.points_free, 0.05, period,
                                            "banded", opts, max_stop_fraction=frac,
                                            chords_free=chords)):
            assert (got is None) == (want is None)
            if want is None:
                continue
            assert got[2:] == want[2:]
            np.testing.assert_array_equal(got[0].coefficients, want[0].coefficients)
            np.testing.assert_array_equal(got[0].durations, want[0].durations)
            for f in FIELDS:
                np.testing.assert_array_equal(getattr(got[1], f), getattr(want[1], f), err_msg=f)


def test_some_cases_stop_and_some_fail():
    """The cases above reach every outcome (a curve with stops, one without, None)."""
    limits = Limits(max_velocity=0.5, max_acceleration=0.5)
    opts = dict(time_allocation="profile", max_time_ratio=5.0, osqp_settings=None,
                refine_iterations=3, backend=None, min_segment_length_m=1e-6)
    outcomes = set()
    for seed in range(40):
        pts, bad, inflated = _case(seed)
        for frac in (0.5, 1.0):
            r = minimum_snap_with_stops(pts, bad, limits, inflated.points_free, 0.05, 0.37,
                                        "banded", opts, max_stop_fraction=frac,
                                        chords_free=ChordCheck(inflated), inflated=inflated)
            outcomes.add(None if r is None else r[2] > 0)
    assert outcomes == {None, True, False}
