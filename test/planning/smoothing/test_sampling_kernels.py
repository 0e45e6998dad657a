"""The compiled sampling and metric passes against the numpy computations they replace.

``PiecewisePolynomial.sample_located`` / ``sample_positions_located`` (one compiled pass:
locate + Horner), ``heading_from_velocity`` and the sampled maxima of
``trajectory_metrics`` must give the SAME values (bit for bit) as the numpy forms below
(the code they replaced, kept here as the reference), on random and hostile inputs:
1-piece trajectories, constant (zero-length) pieces, pieces of 1e-9 s and of 1e6 s,
times exactly on the knots, unsorted times, NaN velocities, samples at rest.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from biastar_ms_ros.planning.metrics import trajectory_metrics
from biastar_ms_ros.planning.polyline import path_length
from biastar_ms_ros.planning.smoothing import polynomial as poly_
from biastar_ms_ros.planning.smoothing.base import CurveCheck
from biastar_ms_ros.planning.smoothing.min_snap.solve import minimum_snap
from biastar_ms_ros.planning.smoothing.min_snap.time_allocation import rest_to_rest_time
from biastar_ms_ros.planning.smoothing.polynomial import PiecewisePolynomial
from biastar_ms_ros.planning.trajectory import (Limits, Trajectory, heading_from_velocity,
                                                sample_times)


# ---------------------------------------------------------------- numpy references
def _heading_reference(vx, vy, speed_eps=1e-6, default=0.0):
    vx = np.asarray(vx, dtype=float)
    vy = np.asarray(vy, dtype=float)
    n = vx.shape[0]
    if n == 0:
        return np.zeros(0)
    moving = np.hypot(vx, vy) > speed_eps
    if not np.any(moving):
        return np.full(n, float(default))
    raw = np.arctan2(vy, vx)
    idx = np.where(moving, np.arange(n), -1)
    idx = np.maximum.accumulate(idx)
    idx[idx < 0] = int(np.argmax(moving))
    return raw[idx]


def _locate_reference(poly, t):
    knots = poly.knot_times
    t = np.clip(t, 0.0, knots[-1])
    idx = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, poly.num_segments - 1)
    tau = np.clip((t - knots[idx]) / poly.durations[idx], 0.0, 1.0)
    return idx, tau


def _sample_reference(poly, period):
    """sample_located before the compiled pass: _locate, _evaluate, from_derivatives."""
    t = sample_times(poly.duration_s, period)
    idx, tau = _locate_reference(poly, t)
    out = poly_._evaluate(poly.coefficients, idx, tau, poly.durations, 0, 4)
    d = [out[:, r, :] for r in range(4)]
    if poly.points is not None:
        d[0][0] = poly.points[0]
        d[0][-1] = poly.points[-1]
    vel = d[1]
    traj = Trajectory(t=t, x=d[0][:, 0].copy(), y=d[0][:, 1].copy(), vx=vel[:, 0].copy(),
                      vy=vel[:, 1].copy(), ax=d[2][:, 0].copy(), ay=d[2][:, 1].copy(),
                      jx=d[3][:, 0].copy(), jy=d[3][:, 1].copy(),
                      heading=_heading_reference(vel[:, 0], vel[:, 1]),
                      jerk_squared_integral=poly.jerk_cost(),
                      snap_squared_integral=poly.snap_cost())
    return traj, idx


def _metrics_reference(traj, polynomial=None):
    """The sampled part of trajectory_metrics before the compiled pass."""
    vel = traj.velocities()
    acc = traj.accelerations()
    jerk = traj.jerks()
    speed = np.hypot(vel[:, 0], vel[:, 1])
    acc_mag = np.hypot(acc[:, 0], acc[:, 1])
    jerk_mag2 = jerk[:, 0] ** 2 + jerk[:, 1] ** 2
    out = {"length": path_length(traj.positions()),
           "max_speed": float(speed.max()) if speed.size else 0.0,
           "max_acceleration": float(acc_mag.max()) if acc_mag.size else 0.0,
           "max_jerk": float(np.sqrt(jerk_mag2.max())) if jerk_mag2.size else 0.0}
    if polynomial is not None:
        out["max_speed"] = float(polynomial.max_speed())
        out["max_acceleration"] = float(polynomial.max_acceleration())
        out["length"] = float(polynomial.arc_length())
    eps = max(1e-6, 0.05 * out["max_speed"])
    moving = speed > eps
    if np.any(moving):
        cross = np.abs(vel[moving, 0] * acc[moving, 1] - vel[moving, 1] * acc[moving, 0])
        out["max_curvature"] = float(np.max(cross / speed[moving] ** 3))
    else:
        out["max_curvature"] = 0.0
    return out


# ---------------------------------------------------------------- polynomials
def _random_poly(rng, segments, dur_lo=0.05, dur_hi=20.0, points=True):
    c = rng.normal(size=(segments, 8, 2)) * rng.choice([1e-3, 1.0, 50.0], size=(segments, 1, 1))
    d = np.exp(rng.uniform(math.log(dur_lo), math.log(dur_hi), segments))
    pts = rng.normal(size=(segments + 1, 2)) if points else None
    return PiecewisePolynomial(c, d, points=pts)


def _hostile_polys():
    rng = np.random.default_rng(11)
    one = _random_poly(rng, 1)  # 1 piece
    const = PiecewisePolynomial(np.concatenate([np.zeros((2, 8, 2)),
                                                rng.normal(size=(1, 8, 2))]),
                                np.array([0.7, 1.3, 2.0]))  # constant (zero-length) pieces
    tiny = PiecewisePolynomial(rng.normal(size=(5, 8, 2)),
                               np.array([1e-9, 0.5, 1e-9, 1e-9, 0.3]))  # 1e-9 s pieces
    huge = PiecewisePolynomial(rng.normal(size=(3, 8, 2)), np.array([1e6, 3.0, 2e5]))
    real = minimum_snap(np.cumsum(rng.uniform(-1, 1, (30, 2)), axis=0),
                        Limits(max_velocity=0.5, max_acceleration=0.5))
    rest = PiecewisePolynomial(np.zeros((2, 8, 2)), np.array([1.0, 2.0]))  # never moves
    return [one, const, tiny, huge, real, rest]


def _assert_same_trajectory(a: Trajectory, b: Trajectory) -> None:
    for f in ("t", "x", "y", "vx", "vy", "ax", "ay", "jx", "jy", "heading"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    assert a.jerk_squared_integral == b.jerk_squared_integral
    assert a.snap_squared_integral == b.snap_squared_integral


@pytest.mark.parametrize("seed", range(6))
def test_compiled_sampling_equals_the_numpy_sampling_on_random_polynomials(seed):
    rng = np.random.default_rng(seed)
    poly = _random_poly(rng, int(rng.integers(1, 40)), points=bool(seed % 2))
    for period in (0.1, 0.37, 5.0):
        traj, idx = poly.sample_located(period)
        ref, ref_idx = _sample_reference(poly, period)
        _assert_same_trajectory(traj, ref)
        np.testing.assert_array_equal(idx, ref_idx)
        xy, seg = poly.sample_positions_located(period)
        assert xy.flags.c_contiguous and xy.shape == (len(ref.t), 2)
        np.testing.assert_array_equal(xy, ref.positions())
        np.testing.assert_array_equal(seg, ref_idx)
        again, again_idx = poly.sample_located(period, positions=xy)  # derivatives only
        _assert_same_trajectory(again, ref)
        np.testing.assert_array_equal(again_idx, ref_idx)
    with pytest.raises(ValueError):
        poly.sample_located(0.1, positions=np.zeros((3, 2)))


@pytest.mark.parametrize("case", range(6))
def test_compiled_sampling_equals_the_numpy_sampling_on_hostile_polynomials(case):
    poly = _hostile_polys()[case]
    periods = (0.1, 1e-3) if poly.duration_s < 10 else (1.5, 1e4)
    for period in periods:
        traj, idx = poly.sample_located(period)
        ref, ref_idx = _sample_reference(poly, period)
        _assert_same_trajectory(traj, ref)
        np.testing.assert_array_equal(idx, ref_idx)


@pytest.mark.parametrize("case", range(6))
def test_locating_times_on_the_knots_and_unsorted_times(case):
    """Times exactly on every knot (searchsorted side='right': the later segment), outside
    [0, T], repeated and in random order: the compiled pass locates like _locate."""
    poly = _hostile_polys()[case]
    knots = poly.knot_times
    rng = np.random.default_rng(case)
    t_sorted = np.sort(np.concatenate([knots, knots, [-1.0, knots[-1] * 2.0 + 1.0],
                                       rng.uniform(0, knots[-1], 50)]))
    for t in (t_sorted, rng.permutation(t_sorted)):
        rows, seg = poly._sample_rows(t, 4)
        idx, tau = _locate_reference(poly, t)
        np.testing.assert_array_equal(seg, idx)
        ref = poly_._evaluate(poly.coefficients, idx, tau, poly.durations, 0, 4)
        for r in range(4):
            np.testing.assert_array_equal(rows[2 * r:2 * r + 2].T, ref[:, r, :])


def test_compiled_heading_equals_numpy_on_rest_nan_and_empty_inputs():
    rng = np.random.default_rng(3)
    vx, vy = rng.normal(size=500), rng.normal(size=500)
    vx[:40] = vy[:40] = 0.0  # at rest first: the first movement's heading
    vx[200:260] *= 1e-9  # slow (held)
    vy[300] = np.nan  # NaN speed: not moving, held
    vx[-30:] = vy[-30:] = 0.0  # at rest at the end
    # speeds on the threshold (the cheap sqrt cannot decide: hypot does) and beyond the
    # cheap test's safe range (squares over- or underflowing)
    for j, f in enumerate((1.0, 1.0 + 1e-16, 1.0 - 1e-16, 1.0 + 3e-13, 1.0 - 3e-13)):
        vx[100 + j], vy[100 + j] = 0.3 * f * 0.6, 0.3 * f * 0.8
    vx[110:113] = [1e200, -3e-170, 5e155]
    vy[110:113] = [2e199, 1e-170, np.inf]
    for eps in (1e-6, 0.3, 10.0, 0.0, 1e-165, 1e201):
        np.testing.assert_array_equal(heading_from_velocity(vx, vy, eps),
                                      _heading_reference(vx, vy, eps))
    np.testing.assert_array_equal(heading_from_velocity(np.zeros(5), np.zeros(5), default=1.5),
                                  np.full(5, 1.5))
    assert heading_from_velocity(np.zeros(0), np.zeros(0)).shape == (0,)
    with pytest.raises(ValueError):
        heading_from_velocity(np.zeros(3), np.zeros(4))


def _trajectory(rng, n):
    a = rng.normal(size=(9, n))
    return Trajectory(t=np.arange(n) * 0.1, x=np.cumsum(a[0]), y=np.cumsum(a[1]), vx=a[2],
                      vy=a[3], ax=a[4], ay=a[5], jx=a[6], jy=a[7], heading=a[8],
                      jerk_squared_integral=1.0, snap_squared_integral=2.0)


@pytest.mark.parametrize("n", [0, 1, 2, 1000])
def test_compiled_metrics_equal_the_numpy_metrics(n):
    rng = np.random.default_rng(n)
    traj = _trajectory(rng, n)
    got = trajectory_metrics(traj)
    ref = _metrics_reference(traj)
    for k, v in ref.items():
        assert got[k] == v, k
    # slow samples (below the curvature's speed threshold), speeds on the threshold and
    # beyond the cheap test's range, and a trajectory at rest
    traj.vx[: n // 2] *= 1e-9
    traj.vy[: n // 2] *= 1e-9
    got, ref = trajectory_metrics(traj), _metrics_reference(traj)
    assert got["max_curvature"] == ref["max_curvature"]
    if n >= 20:
        eps = max(1e-6, 0.05 * ref["max_speed"])
        for j, f in enumerate((1.0, 1.0 + 1e-16, 1.0 - 1e-16, 1.0 + 3e-13, 1.0 - 3e-13)):
            traj.vx[n // 2 + j], traj.vy[n // 2 + j] = eps * f * 0.6, eps * f * 0.8
            traj.ax[n // 2 + j], traj.ay[n // 2 + j] = 1e3, -2e3  # large curvature there
        traj.vx[n // 2 + 6:n // 2 + 9] = [1e160, 3e-170, 2e-3]
        traj.vy[n // 2 + 6:n // 2 + 9] = [1e160, 1e-170, 1e-165]
        got, ref = trajectory_metrics(traj), _metrics_reference(traj)
        assert got["max_curvature"] == ref["max_curvature"]
        assert got["max_speed"] == ref["max_speed"]
    for f in ("vx", "vy"):
        getattr(traj, f)[:] = 0.0
    assert trajectory_metrics(traj)["max_curvature"] == _metrics_reference(traj)["max_curvature"]


def test_compiled_metrics_propagate_nan_like_numpy():
    traj = _trajectory(np.random.default_rng(1), 50)
    traj.ax[10] = np.nan  # an acceleration NaN: max |a| and the curvature are NaN
    traj.jy[20] = np.nan
    got, ref = trajectory_metrics(traj), _metrics_reference(traj)
    for k in ("max_acceleration", "max_jerk", "max_curvature", "max_speed"):
        assert (math.isnan(got[k]) and math.isnan(ref[k])) or got[k] == ref[k], k
    assert math.isnan(got["max_acceleration"]) and math.isnan(got["max_curvature"])


def test_metrics_with_the_polynomial_equal_the_numpy_metrics():
    for poly in _hostile_polys():
        traj = poly.sample(0.1 if poly.duration_s < 1e4 else 10.0)
        got = trajectory_metrics(traj, polynomial=poly)
        ref = _metrics_reference(traj, polynomial=poly)
        for k, v in ref.items():
            assert got[k] == v, k


def test_blocked_segments_equal_numpy_unique():
    rng = np.random.default_rng(5)
    seg = rng.integers(0, 300, 5000)
    free = rng.random(5000) > 0.01
    check = CurveCheck(free=free, segments=seg)
    np.testing.assert_array_equal(check.blocked_segments(), np.unique(seg[~free]))
    none = CurveCheck(free=np.ones(5, bool), segments=np.arange(5))
    out = none.blocked_segments()
    assert out.shape == (0,) and out.dtype == np.unique(np.arange(5)[:0]).dtype


def _merge_collinear_reference(pts, angle_eps_rad=1e-9):
    """polyline.merge_collinear_points before its compiled pass."""
    if pts.shape[0] < 3:
        return pts.copy()
    kept = [pts[0]]
    for i in range(1, pts.shape[0] - 1):
        d0 = pts[i] - kept[-1]
        d1 = pts[i + 1] - pts[i]
        n0 = float(np.hypot(*d0))
        n1 = float(np.hypot(*d1))
        if n0 == 0.0 or n1 == 0.0:
            continue
        cross = (d0[0] * d1[1] - d0[1] * d1[0]) / (n0 * n1)
        dot = (d0[0] * d1[0] + d0[1] * d1[1]) / (n0 * n1)
        if abs(cross) <= angle_eps_rad and dot > 0.0:
            continue
        kept.append(pts[i])
    kept.append(pts[-1])
    return np.array(kept, dtype=float)


def test_compiled_merge_collinear_equals_the_python_loop():
    from biastar_ms_ros.planning.polyline import merge_collinear_points
    rng = np.random.default_rng(2)
    cells = np.cumsum(rng.integers(-1, 2, (400, 2)), axis=0).astype(float)  # grid moves:
    cells[50:60] = cells[50]  # straight runs, reversals, repeated points
    cases = [cells, cells * 0.05 + 3.0, rng.normal(size=(300, 2)),
             np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [1.0, 0.0], [1.0, 1e-12]]),
             np.array([[0.0, 0.0], [1.0, 1.0]]), np.array([[0.0, 0.0]])]
    for pts in cases:
        for eps in (1e-9, 0.0, 0.2):
            got = merge_collinear_points(pts, eps)
            np.testing.assert_array_equal(got, _merge_collinear_reference(pts, eps))
            assert got.dtype == np.float64


def test_stop_and_turn_headings_are_the_driven_segments_atan2():
    from biastar_ms_ros.planning.smoothing.stop_and_turn import stop_and_turn_trajectory
    rng = np.random.default_rng(4)
    pts = np.cumsum(rng.uniform(-2, 2, (40, 2)), axis=0)
    traj = stop_and_turn_trajectory(pts, Limits(max_velocity=0.5, max_acceleration=0.5), 0.1)
    seg = np.diff(pts, axis=0)
    dirs = seg / np.hypot(seg[:, 0], seg[:, 1])[:, None]
    lim = Limits(max_velocity=0.5, max_acceleration=0.5)
    knots = np.concatenate(([0.0], np.cumsum(rest_to_rest_time(np.hypot(*seg.T), lim))))
    idx = np.clip(np.searchsorted(knots, traj.t, side="right") - 1, 0, len(seg) - 1)
    np.testing.assert_array_equal(traj.heading, np.arctan2(dirs[idx, 1], dirs[idx, 0]))
    assert not np.shares_memory(traj.jx, traj.jy) and not traj.jx.any()


# ------------------------------------------------- the check of a rejected curve
def _skip_masks(rng, segments):
    masks = [np.zeros(segments, bool), np.ones(segments, bool)]
    first, last = np.zeros(segments, bool), np.zeros(segments, bool)
    first[0], last[-1] = True, True
    masks += [first, last, rng.random(segments) < 0.5]
    return masks


@pytest.mark.parametrize("case", range(12))
def test_positions_of_the_segments_not_skipped_equal_the_full_rows(case):
    """sample_positions_located(skip=...) is the full call's rows whose segment is not
    skipped, bit for bit and in order (endpoints included), on random and hostile
    polynomials (1 piece, constant pieces, 1e-9 s and 1e6 s pieces) and masks (none, all,
    the first, the last, random)."""
    rng = np.random.default_rng(100 + case)
    poly = (_hostile_polys()[case] if case < 6
            else _random_poly(rng, int(rng.integers(1, 40)), points=bool(case % 2)))
    periods = (0.1, 1e-3, 0.37) if poly.duration_s < 10 else (1.5, 1e4)
    for period in periods:
        xy, seg = poly.sample_positions_located(period)
        for skip in _skip_masks(rng, poly.num_segments):
            got_xy, got_seg = poly.sample_positions_located(period, skip=skip)
            keep = ~skip[seg]
            np.testing.assert_array_equal(got_xy, xy[keep])
            np.testing.assert_array_equal(got_seg, seg[keep])
            assert got_xy.shape == (int(keep.sum()), 2) and got_seg.dtype == np.int64
    with pytest.raises(ValueError):
        poly.sample_positions_located(0.1, skip=np.zeros(poly.num_segments + 1, bool))


def _blocking_input(rng, poly, spacing):
    """A SmoothInput whose is_free blocks a few random discs along the curve, with the
    exact chord test of a grid around it."""
    from biastar_ms_ros.planning.grid import GridMap
    from biastar_ms_ros.planning.inflation import inflate
    from biastar_ms_ros.planning.segments import ChordCheck
    from biastar_ms_ros.planning.smoothing.base import SmoothInput, SmoothingOptions
    xy, _ = poly.sample_by_spacing(spacing)
    lo = xy.min(axis=0) - 1.0
    res = 0.1
    w, h = (np.ceil((xy.max(axis=0) + 1.0 - lo) / res).astype(int) + 1)
    data = np.zeros((h, w), np.int8)
    for _ in range(int(rng.integers(0, 4))):  # blocked cells where the curve passes
        p = xy[rng.integers(0, len(xy))]
        c, r = ((p - lo) / res).astype(int)
        data[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2] = 100
    grid = GridMap(width=int(w), height=int(h), resolution=res, data=data,
                   origin_x=float(lo[0]), origin_y=float(lo[1]))
    inflated = inflate(grid, 0.0, 65, True)
    return SmoothInput(pts=poly.control_points, ctrl=poly.control_points, limits=None,
                       is_free=inflated.points_free, max_spacing_m=spacing,
                       options=SmoothingOptions(), method="minimum_snap", polyline_free=True,
                       poly_note="", inflated=inflated, chords_free=ChordCheck(inflated))


@pytest.mark.parametrize("seed", range(10))
def test_the_check_of_a_polynomial_names_the_same_segments_as_the_full_check(seed):
    """check_polynomial (the trajectory samples of segments the dense samples already
    reject are not evaluated) gives the verdict and the blocked segments of the full
    check_curve of every sample, and the full positions when the curve passes."""
    rng = np.random.default_rng(seed)
    pts = np.cumsum(rng.uniform(-1.5, 1.5, (int(rng.integers(2, 25)), 2)), axis=0)
    poly = minimum_snap(pts, Limits(max_velocity=0.5, max_acceleration=0.5))
    period = (0.1, 0.013, 0.5)[seed % 3]
    xy, seg = poly.sample_by_spacing(0.05)
    traj_xy, traj_seg = poly.sample_positions_located(period)
    # 1. blocked cells of a grid along the curve (the exact chord test);
    # 2. blocked POINTS: some dense samples, and trajectory samples of other segments
    #    (found only by the trajectory check) and of the same ones
    segs = rng.permutation(poly.num_segments)
    dense_hit, traj_only = segs[:max(1, len(segs) // 4)], segs[len(segs) // 4:][:3]
    blocked = {tuple(xy[rng.choice(np.flatnonzero(seg == j))]) for j in dense_hit}
    blocked |= {tuple(traj_xy[rng.choice(np.flatnonzero(traj_seg == j))])
                for j in np.concatenate((traj_only, dense_hit[:1])) if (traj_seg == j).any()}
    inputs = [_blocking_input(rng, poly, 0.05),
              replace(_blocking_input(rng, poly, 0.05), chords_free=None,
                      is_free=lambda q: np.array([tuple(p) not in blocked for p in q], bool))]
    for inp in inputs:
        full = inp.check(xy, traj_xy, seg, traj_seg)
        got = inp.check_polynomial(poly, xy, seg, period)
        assert got.ok == full.ok
        np.testing.assert_array_equal(got.blocked_segments(), full.blocked_segments())
        if full.ok:
            np.testing.assert_array_equal(got.positions, traj_xy)
        else:
            assert got.positions is None
    if poly.num_segments > 1 and any((traj_seg == j).any() for j in traj_only):
        n = len(xy)  # the trajectory check matters: it finds segments the dense one does not
        assert set(traj_seg[~full.free[n:]].tolist()) - set(seg[~full.free[:n]].tolist())


def _sample_times_reference(duration_s, period):
    """sample_times before its compiled pass (after the same checks)."""
    if not duration_s > 0.0:
        return np.zeros(1)
    n = int(math.floor(duration_s / period + 1e-9))
    t = np.arange(n + 1) * period
    t = t[t < duration_s * (1.0 - 1e-12)]
    return np.append(t, duration_s)


def test_compiled_sample_times_equal_the_numpy_times():
    """The times of sample_times, bit for bit, on random durations and periods and hostile
    ones: durations that are exact multiples of the period (and 1 ulp either side, or within
    the 1e-9 and 1e-12 margins), shorter than the period, 1e6 s at 1 s (1e6 samples), zero,
    1e-300."""
    rng = np.random.default_rng(8)
    cases = [(float(d), float(p)) for d, p in zip(np.exp(rng.uniform(-5, 9, 200)),
                                                   np.exp(rng.uniform(-6, 1, 200)))]
    for p in (0.1, 0.05, 1.0 / 3.0, 0.37):
        for k in (1, 2, 7, 10, 1000, 12345):
            d = k * p
            cases += [(d, p), (np.nextafter(d, 0.0), p), (np.nextafter(d, np.inf), p),
                      (d * (1 + 1e-12), p), (d * (1 - 1e-12), p), (d * (1 + 2e-12), p),
                      (d - 0.5e-9 * p, p), (d + 1e-10 * p, p)]
    cases += [(0.05, 0.1), (1e6, 1.0), (0.0, 0.1), (1e-300, 0.1), (3.0, 5.0)]
    for d, p in cases:
        if d / p > 1e6:
            continue  # SampleCountError, as before
        got = sample_times(d, p)
        ref = _sample_times_reference(d, p)
        assert got.dtype == np.float64 and got.shape == ref.shape, (d, p)
        np.testing.assert_array_equal(got, ref, err_msg=f"{d!r} {p!r}")


def _spacing_reference(poly, spacing, max_samples=5e6):
    """sample_by_spacing before its compiled pass: (xy, seg, tau)."""
    bound = poly._arc_bound()
    steps = np.ceil(bound / spacing)
    total = float(steps.sum())
    if not (total <= max_samples):
        raise ValueError(f"sampling at {spacing} m would need {total:.3g} samples")
    n_int = np.maximum(1, steps.astype(np.int64))
    seg = np.repeat(np.arange(poly.num_segments), n_int + 1)
    starts = np.concatenate(([0], np.cumsum(n_int + 1)[:-1]))
    tau = (np.arange(seg.shape[0]) - starts[seg]) / n_int[seg]
    xy = poly_._evaluate(poly.coefficients, seg, tau, None, 0, 1)[:, 0]
    return xy, seg, tau


@pytest.mark.parametrize("case", range(12))
def test_compiled_spacing_samples_and_path_equal_the_numpy_ones(case):
    """sample_by_spacing and path_by_spacing (one compiled pass each) against the numpy
    code they replaced (arc_length_path's: a knot once, times knot + tau T), bit for bit,
    on hostile (1 piece, constant pieces, 1e-9 s and 1e6 s pieces) and random polynomials,
    with and without the exact speed maxima known; the sample cap raises as before."""
    rng = np.random.default_rng(200 + case)
    poly = (_hostile_polys()[case] if case < 6
            else _random_poly(rng, int(rng.integers(1, 40)), points=bool(case % 2)))
    for spacing in (0.5, 0.05, 3.0) + ((1e-3,) if case < 6 else ()):
        for known in (False, True):
            if known:
                poly.max_speed()  # the exact maxima / peaks cached: another bound
            try:
                ref = _spacing_reference(poly, spacing)
            except ValueError:
                with pytest.raises(ValueError):
                    poly.sample_by_spacing(spacing)
                with pytest.raises(ValueError):
                    poly.path_by_spacing(spacing)
                continue
            xy, seg, tau = poly.sample_by_spacing(spacing, with_parameters=True)
            for got, want in zip((xy, seg, tau), ref):
                assert got.dtype == want.dtype
                np.testing.assert_array_equal(got, want)
            inner = ~((ref[2] == 0.0) & (ref[1] > 0))
            path, times = poly.path_by_spacing(spacing)
            np.testing.assert_array_equal(path, ref[0][inner])
            np.testing.assert_array_equal(
                times, poly.knot_times[ref[1][inner]] + ref[2][inner] * poly.durations[ref[1][inner]])
    if poly._arc_bound().sum() > 0:  # (a curve that never moves has 2 samples per piece)
        with pytest.raises(ValueError):
            poly.path_by_spacing(1e-12, max_samples=10)


# ------------------------------------------------------- stop-and-turn, compiled
def _trapezoid_reference(
    tau: np.ndarray, length: np.ndarray, limits: Limits
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance (m), speed (m/s), acceleration (m/s^2) at local time ``tau`` (s) of a
    rest-to-rest trapezoid over ``length`` metres (``tau`` and ``length`` same shape)."""
    v, a = float(limits.max_velocity), float(limits.max_acceleration)
    v_peak = np.minimum(v, np.sqrt(np.maximum(length, 0.0) * a))
    t_acc = v_peak / a
    d_acc = 0.5 * a * t_acc * t_acc
    t_cruise = np.where(v_peak >= v, np.maximum(length - 2.0 * d_acc, 0.0) / v, 0.0)
    total = 2.0 * t_acc + t_cruise
    tau = np.clip(tau, 0.0, total)
    s = np.empty_like(tau)
    spd = np.empty_like(tau)
    acc = np.empty_like(tau)
    ph1 = tau < t_acc
    ph2 = (~ph1) & (tau < t_acc + t_cruise)
    ph3 = ~(ph1 | ph2)
    s[ph1] = 0.5 * a * tau[ph1] ** 2
    spd[ph1] = a * tau[ph1]
    acc[ph1] = a
    s[ph2] = d_acc[ph2] + v_peak[ph2] * (tau[ph2] - t_acc[ph2])
    spd[ph2] = v_peak[ph2]
    acc[ph2] = 0.0
    rem = total[ph3] - tau[ph3]
    s[ph3] = length[ph3] - 0.5 * a * rem ** 2
    spd[ph3] = a * rem
    acc[ph3] = np.where(rem > 0.0, -a, 0.0)
    return np.clip(s, 0.0, length), spd, acc



def _stop_and_turn_reference(points, limits, period):
    """stop_and_turn_trajectory before its compiled pass (the numpy form)."""
    from biastar_ms_ros.planning.polyline import merge_collinear_points, remove_duplicate_points
    pts = merge_collinear_points(remove_duplicate_points(points))
    if pts.shape[0] < 2:
        return Trajectory.at_rest(pts[0])
    seg = np.diff(pts, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    dirs = seg / lengths[:, None]
    knots = np.concatenate(([0.0], np.cumsum(rest_to_rest_time(lengths, limits))))
    t = sample_times(float(knots[-1]), period)
    idx = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, lengths.shape[0] - 1)
    s, spd, acc = _trapezoid_reference(t - knots[idx], lengths[idx], limits)
    pos = pts[idx] + s[:, None] * dirs[idx]
    pos[-1] = pts[-1]
    vel = spd[:, None] * dirs[idx]
    accel = acc[:, None] * dirs[idx]
    zero = np.zeros(t.shape[0])
    return Trajectory(t=t, x=pos[:, 0].copy(), y=pos[:, 1].copy(), vx=vel[:, 0].copy(),
                      vy=vel[:, 1].copy(), ax=accel[:, 0].copy(), ay=accel[:, 1].copy(),
                      jx=zero, jy=zero.copy(), heading=np.arctan2(dirs[:, 1], dirs[:, 0])[idx],
                      jerk_squared_integral=math.inf, snap_squared_integral=math.inf)


@pytest.mark.parametrize("seed", range(8))
def test_compiled_stop_and_turn_equals_the_numpy_stop_and_turn(seed):
    """stop_and_turn_trajectory (one compiled pass over the samples) against the numpy
    code it replaced, bit for bit: random polylines with short (triangular) and long
    (trapezoid) segments, 2 points, start == goal, collinear runs, segments a rounding
    longer than v^2 / a, tiny and huge limits and periods (a sample exactly on a knot)."""
    from biastar_ms_ros.planning.smoothing.stop_and_turn import stop_and_turn_trajectory
    rng = np.random.default_rng(seed)
    lim = [Limits(max_velocity=0.5, max_acceleration=0.5), Limits(max_velocity=2.0, max_acceleration=0.1),
           Limits(max_velocity=1e-3, max_acceleration=1e3), Limits(max_velocity=0.3, max_acceleration=0.3)]
    polys = [np.cumsum(rng.uniform(-3, 3, (int(rng.integers(2, 60)), 2))
                       * rng.choice([1e-3, 0.05, 1.0, 20.0], size=(1, 1)), axis=0),
             np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([[1.0, 2.0], [1.0, 2.0]]),
             np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 1.0]]),
             np.array([[0.0, 0.0], [0.5, 0.0], [0.5, np.nextafter(0.5, 1.0)]])]
    for pts in polys:
        for limits in lim:
            for period in (0.1, 0.05, 1.0, 0.5):
                if rest_to_rest_time(np.hypot(*np.diff(pts, axis=0).T), limits).sum() / period > 2e5:
                    continue
                got = stop_and_turn_trajectory(pts, limits, period)
                want = _stop_and_turn_reference(pts, limits, period)
                _assert_same_trajectory(got, want)
                assert not np.shares_memory(got.jx, got.jy) and not got.jx.any()


def test_sampled_speed_and_acceleration_maxima_equal_numpy_max_of_hypot():
    """_sample_maxima_kernel's maxima (hypot only where the cheap sqrt cannot rule a
    sample out) == numpy's max of hypot, bit for bit: near-ties a few ulps apart (where
    sqrt(x^2 + y^2) and hypot may order them differently), magnitudes at the ends of the
    cheap range (1e-150, 1e150 and beyond), inf, NaN first / inside / last, all equal."""
    from biastar_ms_ros.planning.metrics import _sample_maxima_kernel
    rng = np.random.default_rng(21)
    cases = []
    for _ in range(300):
        n = int(rng.integers(1, 200))
        x, y = rng.normal(size=n), rng.normal(size=n)
        k = int(rng.integers(0, n))
        top = float(np.max(np.hypot(x, y)))
        for j in range(min(n, 8)):  # near-ties of the maximum, a few ulps apart
            ang = rng.uniform(0, 2 * np.pi)
            r = top * (1 + rng.integers(-4, 5) * 2.2e-16)
            x[(k + j) % n], y[(k + j) % n] = r * np.cos(ang), r * np.sin(ang)
        scale = rng.choice([1.0, 1e-150, 1e150, 1e-160, 1e160, 1e-300, 1e300])
        cases.append((x * scale, y * scale))
    # samples whose hypot beats the best so far while their cheap sqrt only ties it:
    # found by search among points a rounding around the best's radius
    a = np.array([1.3, 0.7])
    h = float(np.hypot(*a))
    ang = rng.uniform(0, 2 * np.pi, 200000)
    r = h * (1 + rng.integers(-3, 4, ang.size) * 1.1e-16)
    px, py = r * np.cos(ang), r * np.sin(ang)
    hit = np.flatnonzero((np.hypot(px, py) > h) & (np.sqrt(px * px + py * py) <= h))
    assert hit.size  # such points exist: the margin matters
    cases.append((np.concatenate(([a[0]], px[hit[:5]])), np.concatenate(([a[1]], py[hit[:5]]))))
    cases += [(np.array([np.nan, 1.0, 2.0]), np.array([0.0, 0.0, 0.0])),
              (np.array([1.0, np.nan, 2.0]), np.zeros(3)), (np.array([3.0, 1.0, np.nan]), np.zeros(3)),
              (np.array([np.inf, 1.0]), np.array([0.0, 1.0])), (np.full(5, 0.3), np.full(5, 0.4)),
              # plateaus (stop-and-turn's cruise): equal samples, one axis equal only, NaN
              (np.repeat(rng.normal(size=30), 7), np.repeat(rng.normal(size=30), 7)),
              (np.array([1.0, 1.0, 1.0, 1.0]), np.array([0.0, 5.0, 0.0, -6.0])),
              (np.array([0.0, 2.0, 2.0, 0.0]), np.array([1.0, 1.0, 1.0, 9.0])),
              (np.array([1.0, np.nan, np.nan, 3.0]), np.array([1.0, 1.0, 1.0, 1.0])),
              (np.array([0.0]), np.array([-0.0]))]
    for x, y in cases:
        x, y = np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(y, dtype=float)
        z = np.zeros_like(x)
        s_best, a_best, _ = _sample_maxima_kernel(x, y, y[::-1].copy(), x[::-1].copy(), z, z, True)
        for got, want in ((s_best, np.max(np.hypot(x, y))),
                          (a_best, np.max(np.hypot(y[::-1], x[::-1])))):
            assert (math.isnan(got) and math.isnan(want)) or got == want, (got, want)


def test_curvature_of_straight_drives_and_near_ties_equals_numpy():
    """The curvature pass skips a sample whose cheap value is at or below the best less
    the margin (a straight drive's samples: cross product exactly 0 once the best is 0):
    the same maximum as numpy's, bit for bit, on stop-and-turn trajectories, straight
    drives with curved samples after them, and curvatures a few ulps to 1e-11 above the
    best so far (they must raise it)."""
    from biastar_ms_ros.planning.smoothing.stop_and_turn import stop_and_turn_trajectory
    rng = np.random.default_rng(8)
    trajs = [stop_and_turn_trajectory(np.cumsum(rng.uniform(-2, 2, (12, 2)), axis=0),
                                      Limits(max_velocity=0.5, max_acceleration=0.7), 0.05)]
    n = 400
    for rel in (0.0, 2.2e-16, 1e-13, 5e-13, 1e-12, 3e-12, 1e-11):
        traj = _trajectory(rng, n)
        traj.vx[:], traj.vy[:] = 0.6, 0.8  # a straight drive: cross = 0 exactly
        traj.ax[:], traj.ay[:] = 0.3, 0.4
        base = n // 2
        for j in range(5):  # curved samples, each `rel` above the one before
            traj.ax[base + 10 * j], traj.ay[base + 10 * j] = 0.0, 2.0 * (1 + rel) ** j
        trajs.append(traj)
    for traj in trajs:
        got, ref = trajectory_metrics(traj), _metrics_reference(traj)
        assert got["max_curvature"] == ref["max_curvature"]
    assert trajs[0].vx.size > 100 and trajectory_metrics(trajs[0])["max_curvature"] >= 0.0
