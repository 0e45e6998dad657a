"""The compiled check of a polynomial's trajectory samples (``sample_check``) against the
computation it replaced: ``sample_positions_located`` + ``InflatedGrid.points_free``.

The segments it finds blocked, the positions it keeps and, with ``need``, the first
``need`` blocked segments must be the reference's, on random and hostile polynomials
(1 piece, constant pieces, 1e-9 s and 1e6 s pieces, sample times exactly on the knots,
samples outside the map), grids blocking random cells, and the plans of 2 cells and of
start == goal.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.inflation import inflate
from biastar_ms_ros.planning.planner import Planner, PlannerConfig
from biastar_ms_ros.planning.smoothing import base as base_
from biastar_ms_ros.planning.smoothing.min_snap.solve import minimum_snap
from biastar_ms_ros.planning.smoothing.polynomial import PiecewisePolynomial
from biastar_ms_ros.planning.smoothing.sample_check import check_trajectory_samples
from biastar_ms_ros.planning.trajectory import Limits, sample_time_count, sample_times


def _random_poly(rng, segments, dur_lo=0.05, dur_hi=20.0, points=True, scale=None):
    scale = rng.choice([1e-3, 1.0, 5.0], size=(segments, 1, 1)) if scale is None else scale
    c = rng.normal(size=(segments, 8, 2)) * scale
    d = np.exp(rng.uniform(math.log(dur_lo), math.log(dur_hi), segments))
    pts = rng.normal(size=(segments + 1, 2)) if points else None
    return PiecewisePolynomial(c, d, points=pts)


def _hostile_polys():
    rng = np.random.default_rng(5)
    one = _random_poly(rng, 1)  # 1 piece
    const = PiecewisePolynomial(np.concatenate([np.zeros((2, 8, 2)),
                                                rng.normal(size=(1, 8, 2))]),
                                np.array([0.7, 1.3, 2.0]))  # constant (zero-length) pieces
    tiny = PiecewisePolynomial(rng.normal(size=(5, 8, 2)),
                               np.array([1e-9, 0.5, 1e-9, 1e-9, 0.3]),
                               points=rng.normal(size=(6, 2)))  # 1e-9 s pieces
    huge = PiecewisePolynomial(rng.normal(size=(3, 8, 2)), np.array([1e6, 3.0, 2e5]))
    knots = PiecewisePolynomial(rng.normal(size=(6, 8, 2)),  # samples exactly on the knots
                                np.array([0.5, 0.25, 1.0, 0.125, 0.5, 2.0]),
                                points=rng.normal(size=(7, 2)))
    real = minimum_snap(np.cumsum(rng.uniform(-1, 1, (30, 2)), axis=0),
                        Limits(max_velocity=0.5, max_acceleration=0.5))
    deg5 = PiecewisePolynomial(rng.normal(size=(4, 6, 2)), np.array([0.3, 1.0, 0.2, 2.0]))
    return [one, const, tiny, huge, knots, real, deg5]


def _grid_around(rng, poly, period, fraction):
    """An inflated grid around the trajectory samples (some of them outside it), its
    cells blocked with probability ``fraction``."""
    xy, _ = poly.sample_positions_located(period)
    fin = xy[np.isfinite(xy).all(axis=1)]
    lo, hi = fin.min(axis=0), fin.max(axis=0)
    span = float(max(hi - lo)) or 1.0
    res = span / 40.0
    w, h = int(np.ceil((hi[0] - lo[0]) / res)) + 1, int(np.ceil((hi[1] - lo[1]) / res)) + 1
    data = np.where(rng.random((h, w)) < fraction, 100, 0).astype(np.int8)
    # a margin of a few cells cut off on one side: some samples fall outside the map
    grid = GridMap(width=w, height=h, resolution=res, data=data,
                   origin_x=float(lo[0]) + 2 * res * rng.integers(0, 2), origin_y=float(lo[1]))
    return inflate(grid, 0.0, 65, True)


def _reference(poly, period, inflated, skip):
    """The segments with a blocked sample (not skipped), by the code the kernel replaced,
    and every sample's position."""
    xy, seg = poly.sample_positions_located(period)
    free = inflated.points_free(xy)
    bad = np.zeros(poly.num_segments, bool)
    bad[seg[~free & ~skip[seg]]] = True
    return bad, xy, bool(free.all())


def _periods(poly):
    return (0.1, 0.125, 1e-3) if poly.duration_s < 10 else (1.5, 1e4)


def _cases():
    rng = np.random.default_rng(77)
    polys = _hostile_polys() + [_random_poly(rng, int(rng.integers(1, 30)), points=bool(i % 2))
                                for i in range(6)]
    return polys


@pytest.mark.parametrize("case", range(13))
def test_the_compiled_check_finds_the_segments_of_the_reference(case):
    poly = _cases()[case]
    rng = np.random.default_rng(case)
    for period in _periods(poly):
        for fraction in (0.0, 0.02, 0.3):
            inflated = _grid_around(rng, poly, period, fraction)
            masks = [np.zeros(poly.num_segments, bool), rng.random(poly.num_segments) < 0.4]
            for skip in masks:
                ref_bad, ref_xy, all_free = _reference(poly, period, inflated, skip)
                got = check_trajectory_samples(poly, period, inflated, skip)
                np.testing.assert_array_equal(got.bad, ref_bad)
                assert got.positions is None  # not asked
                got = check_trajectory_samples(poly, period, inflated, skip, keep=True)
                np.testing.assert_array_equal(got.bad, ref_bad)
                if all_free and not skip.any():
                    np.testing.assert_array_equal(got.positions, ref_xy)  # bit for bit
                    assert got.positions.flags.c_contiguous
                else:
                    assert got.positions is None


@pytest.mark.parametrize("case", range(13))
def test_with_need_the_first_blocked_segments_are_the_full_checks(case):
    """need = k: the first k of sorted(skip | bad) equal the full check's first k."""
    poly = _cases()[case]
    rng = np.random.default_rng(50 + case)
    for period in _periods(poly):
        inflated = _grid_around(rng, poly, period, 0.3)
        for skip in (np.zeros(poly.num_segments, bool), rng.random(poly.num_segments) < 0.3):
            full = np.flatnonzero(_reference(poly, period, inflated, skip)[0] | skip)
            for k in range(1, poly.num_segments + 2):
                got = check_trajectory_samples(poly, period, inflated, skip, need=k)
                part = np.flatnonzero(got.bad | skip)
                np.testing.assert_array_equal(part[:k], full[:k])


def test_sample_time_count_is_the_length_and_the_end_of_sample_times():
    rng = np.random.default_rng(3)
    cases = [(0.0, 0.1), (-1.0, 0.1), (0.3, 0.1), (1.0, 0.1), (1e6, 1.0), (2.5, 0.5),
             (1e-12, 0.1), (7.0, 7.0),
             # k * period exactly on the bound duration (1 - 1e-12): that time is left out
             (2.000000000002, 0.5), (3.000000000003, 0.1), (1.75000000000175, 0.25)
             ] + [(float(d), float(p)) for d, p in
                                          zip(rng.uniform(0, 50, 40), rng.uniform(1e-3, 2, 40))]
    f = 1.0 - 1e-12
    assert any(duration * f in np.arange(200) * period for duration, period in cases[8:11])
    for duration, period in cases:
        t = sample_times(duration, period)
        count, last = sample_time_count(duration, period)
        assert count == t.shape[0] and last == t[-1]
        np.testing.assert_array_equal(np.arange(count - 1) * period, t[:-1])
    with pytest.raises(ValueError):
        sample_time_count(1.0, 0.0)
    with pytest.raises(ValueError):  # SampleCountError
        sample_time_count(1e12, 1e-3)


def _plan_checks(monkeypatch, grid, start, goal):
    """Plan, and record every check_polynomial call's result with the reference's."""
    seen = []
    orig = base_.SmoothInput.check_polynomial

    def spy(self, poly, xy, seg, period, first=None):
        got = orig(self, poly, xy, seg, period, first)
        ref = orig(base_.SmoothInput(**{**self.__dict__, "is_free": lambda q: self.inflated.points_free(q)}),
                   poly, xy, seg, period)  # the numpy path (is_free not the grid's method)
        seen.append((got, ref, first))
        return got

    monkeypatch.setattr(base_.SmoothInput, "check_polynomial", spy)
    planner = Planner(PlannerConfig(robot_radius_m=0.0, max_velocity=0.5, max_acceleration=0.5))
    return planner.plan(grid, start, goal), seen


def _assert_checks_agree(seen):
    for got, ref, first in seen:
        assert got.ok == ref.ok
        k = ref.blocked_segments().size if first is None else first
        np.testing.assert_array_equal(got.blocked_segments()[:k], ref.blocked_segments()[:k])
        if ref.ok:
            np.testing.assert_array_equal(got.positions, ref.positions)


def test_plans_of_two_cells_and_of_start_equal_goal_check_like_the_reference(monkeypatch):
    data = np.zeros((6, 6), np.int8)
    grid = GridMap(width=6, height=6, resolution=0.1, data=data)
    res, seen = _plan_checks(monkeypatch, grid, (0.05, 0.05), (0.15, 0.15))  # 2 cells
    assert res.ok and seen
    _assert_checks_agree(seen)
    res, seen = _plan_checks(monkeypatch, grid, (0.25, 0.25), (0.25, 0.25))  # start == goal
    assert res.ok
    _assert_checks_agree(seen)


def test_a_repairing_plan_checks_like_the_reference(monkeypatch):
    """A maze-like map where the repair loop inserts points (first = its budget) and
    still fails at the end (first None): every check agrees with the reference."""
    rng = np.random.default_rng(4)
    data = np.zeros((60, 60), np.int8)
    for r in range(4, 56, 6):  # walls with gaps: a zig-zag corridor
        data[r, :] = 100
        gap = 2 + 54 * ((r // 6) % 2)
        data[r, gap:gap + 2] = 0
    data[rng.random((60, 60)) < 0.01] = 100
    data[1, 1] = data[58, 58] = 0
    grid = GridMap(width=60, height=60, resolution=0.05, data=data)
    res, seen = _plan_checks(monkeypatch, grid, (0.075, 0.075), (2.925, 2.925))
    assert res.ok and len(seen) >= 2
    assert any(first is not None and not got.ok for got, _ref, first in seen)
    _assert_checks_agree(seen)
