"""The corridor's retiming (planning/smoothing/corridor/retime.py): TOPP speeds, the smoothed
time law, the exact chain rule of the refitted pieces."""

from __future__ import annotations

import re

import numpy as np
import pytest

from biastar_ms_ros.planning.inflation import inflate
from biastar_ms_ros.planning.smoothing.bernstein import BEZIER_TO_POWER
from biastar_ms_ros.planning.smoothing.corridor import smoother as corr
from biastar_ms_ros.planning.smoothing.corridor.retime import retime_curve
from biastar_ms_ros.planning.trajectory import Limits

from corridor_cases import RES, retime_case, room


def test_short_move_is_not_slowed_by_the_retiming_kernel():
    """A 5 cm move with v_max / a_max = 6.7 s never gets near v_max: its time-optimal
    rest-to-rest time is 2 sqrt(L / a) (closed form); the smoothing kernel is capped at a
    tenth of the move, so the trajectory stays within 20 % of it."""
    grid = room()
    inflated = inflate(grid, 0.1)
    pts = np.array([grid.cell_to_world(50, 10), grid.cell_to_world(50, 11)])
    lim = Limits(2.0, 0.3)
    r = corr.corridor_trajectory(pts, inflated, lim)
    bang = 2.0 * np.sqrt(RES / 0.3)
    assert re.search(r"retimed \d+ piece\(s\)", r.message), r.message
    assert bang <= r.polynomial.duration_s <= 1.2 * bang
    assert r.polynomial.max_acceleration() <= 0.3 * (1 + 1e-9)


def test_topp_speeds_match_closed_forms():
    """The compiled forward / backward passes against closed forms: on a straight line the
    speed is min(v_max, sqrt(2 a s), sqrt(2 a (L - s))); on an arc of curvature kappa the
    cruise speed is min(v_max, sqrt(a_max / kappa)), and it is never exceeded."""
    from biastar_ms_ros.planning.smoothing.corridor.retime import topp_speeds

    ds = np.full(999, 0.01)
    s = np.concatenate(([0.0], np.cumsum(ds)))
    v = topp_speeds(ds, np.zeros(1000), 1.0, 0.5)
    want = np.minimum(1.0, np.sqrt(2.0 * 0.5 * np.minimum(s, s[-1] - s)))
    assert np.allclose(v, want, atol=1e-12)
    v = topp_speeds(ds, np.full(1000, 4.0), 1.0, 1.0)
    assert v.max() <= 0.5 + 1e-12 and abs(v[500] - 0.5) < 1e-3
    assert v[0] == 0.0 and v[-1] == 0.0


def test_time_law_reproduces_linear_samples_and_its_kernel_is_a_partition_of_unity():
    """Closed forms for the quintic B-spline time law: its kernel sums to 1 over the
    integer shifts (derivatives sum to 0), and linear samples ss_k = a + b k give
    S(t) = a + b t / dt, S' = b / dt, S'' = S''' = 0 away from the clamped ends."""
    from biastar_ms_ros.planning.smoothing.corridor.retime import bspline5, time_law

    x = np.linspace(0.0, 1.0, 37)
    for r in range(4):
        total = sum(bspline5(x - k, r) for k in range(-4, 5))
        assert np.allclose(total, 1.0 if r == 0 else 0.0, atol=1e-9), r
    dt = 0.05
    ss = 2.0 + 0.3 * np.arange(200)
    tc = np.linspace(10 * dt, 180 * dt, 101)
    law = time_law(ss, dt, tc)
    assert np.allclose(law[:, 0], 2.0 + 0.3 * tc / dt, atol=1e-9)
    assert np.allclose(law[:, 1], 0.3 / dt, atol=1e-7)
    assert np.allclose(law[:, 2:], 0.0, atol=1e-5)


def test_composed_derivatives_on_a_straight_line_are_the_time_law_along_it():
    """A straight Bezier piece with an uneven parametrisation (control points bunched at
    the start): x(t) = p0 + e S(t) for the unit direction e whatever the parameter speed,
    so every derivative is e times the time law's (closed form), the position on the
    line."""
    from biastar_ms_ros.planning.smoothing.bernstein import POWER_TO_BEZIER
    from biastar_ms_ros.planning.smoothing.corridor.retime import (composed_derivatives, stations,
                                                                   time_law)

    p0, e, length = np.array([1.0, 2.0]), np.array([0.6, 0.8]), 5.0
    w = np.array([0.0, 0.02, 0.05, 0.1, 0.3, 0.6, 0.85, 1.0])
    ctrl = (p0[None] + w[:, None] * length * e[None])[None]
    c = np.matmul(np.linalg.inv(POWER_TO_BEZIER), ctrl)
    u_st, s, _, _, _ = stations(c, 64)
    assert s[-1] == pytest.approx(length, rel=1e-9)
    dt = 0.01
    tg = np.arange(400) * dt
    ss = length * (1.0 - np.cos(np.pi * np.clip(tg / tg[-1], 0, 1))) / 2.0
    tc = np.linspace(0.3, 3.7, 23)
    der = composed_derivatives(c, u_st, s, ss, dt, tc)
    law = time_law(ss, dt, tc)
    for r in range(4):
        want = (p0[None] if r == 0 else 0.0) + law[:, r][:, None] * e[None]
        assert np.allclose(der[:, r], want, atol=1e-6 * max(1.0, np.abs(want).max())), r


@pytest.mark.parametrize("bulge", [12.0, -12.0], ids=["up", "down"])
def test_retimed_pieces_are_subdivided_until_they_stay_in_the_box(bulge):
    """A rest-to-rest piece bulging toward its box's edge (the box 0.01 cells around the
    curve): the Hermite refit of two retimed pieces leaves the box, so the piece is cut into
    four, whose control points (their convex hull) are inside it."""
    p0, q, p1 = np.array([0.0, 0.0]), np.array([20.0, bulge]), np.array([40.0, 0.0])
    ctrl = np.array([[p0, p0, p0, p0, q, p1, p1, p1]])
    tau = np.linspace(0.0, 1.0, 20001)
    xy = np.matmul(np.vander(tau, 8, increasing=True),
                   np.matmul(BEZIER_TO_POWER, ctrl[0]))  # the curve, densely
    lo, hi = xy.min(axis=0)[None] - 0.01, xy.max(axis=0)[None] + 0.01
    args = (ctrl, lo, hi, 5.0, 5.0, 0.5)
    assert retime_curve(*args, max_level=1, fit_tol=1e9, tol=0.0) is None  # two leave it
    r = retime_curve(*args, fit_tol=1e9, tol=0.0)
    assert r is not None and r.durations.shape[0] == 4, r
    assert (r.ctrl >= lo[0]).all() and (r.ctrl <= hi[0]).all()


def test_compiled_time_law_matches_the_numpy_sums():
    """The compiled time law that composed_derivatives uses against :func:`time_law`'s
    numpy sums (the reference) on random monotone samples, including times beyond both
    ends (clamped coefficients)."""
    from biastar_ms_ros.planning.smoothing.corridor.retime import _time_law_kernel, time_law

    rng = np.random.default_rng(11)
    ss = np.cumsum(rng.uniform(0.0, 1.0, 400))
    dt = 0.0173
    tc = np.sort(rng.uniform(-5 * dt, 405 * dt, 700))
    want = time_law(ss, dt, tc)
    got = np.zeros_like(want)
    _time_law_kernel(ss, dt, tc, got)
    scale = np.abs(want).max(axis=0)
    # the sums cancel terms up to 20 * 6^5 (rounding ~1e-10 of the scale, either way)
    assert (np.abs(got - want).max(axis=0) <= 1e-9 * scale).all(), np.abs(got - want).max(axis=0)


def test_compiled_smoothed_law_matches_the_numpy_steps():
    """The compiled grid law (exact between stations, padded, kernel-smoothed, clipped,
    non-decreasing) against the same steps in numpy."""
    from biastar_ms_ros.planning.smoothing.corridor.retime import _cubic_bspline, _smoothed_law

    rng = np.random.default_rng(5)
    ds = rng.uniform(0.01, 0.2, 300)
    s = np.concatenate(([0.0], np.cumsum(ds)))
    v = np.concatenate(([0.0], rng.uniform(0.2, 1.0, 299), [0.0]))
    t = np.concatenate(([0.0], np.cumsum(2.0 * ds / (v[:-1] + v[1:]))))
    tg = np.linspace(0.0, t[-1], 2001)
    kern = _cubic_bspline(np.linspace(-2.0, 2.0, 17))
    kern /= kern.sum()
    total = float(s[-1])
    seg = np.clip(np.searchsorted(t, tg, side="right") - 1, 0, ds.shape[0] - 1)
    acc = (v[1:] ** 2 - v[:-1] ** 2) / (2.0 * ds)
    d = tg - t[seg]
    sg = np.minimum(s[seg] + v[seg] * d + 0.5 * acc[seg] * d * d, s[seg + 1])
    want = np.convolve(np.concatenate((np.zeros(16), sg, np.full(16, total))), kern, mode="valid")
    want = np.maximum.accumulate(np.clip(want, 0.0, total))
    got = np.empty(tg.shape[0] + 16)
    _smoothed_law(t, s, v, ds, tg, 0, 0.0, kern, total, got)
    assert got.shape == want.shape and np.abs(got - want).max() <= 1e-12 * total
    # each output summed in the kernel's order (eight at a time, each as one alone)
    padded, rk = np.concatenate((np.zeros(16), sg, np.full(16, total))), kern[::-1]
    seq = np.empty(got.shape[0])
    for i in range(seq.shape[0]):
        c = 0.0
        for q in range(17):
            c += float(padded[i + q]) * float(rk[q])
        seq[i] = c
    assert np.array_equal(got, np.maximum.accumulate(np.clip(seq, 0.0, total)))
    uniform = np.empty(tg.shape[0] + 16)  # the grid's times computed inside: the same numbers
    _smoothed_law(t, s, v, ds, np.empty(0), tg.shape[0], float(t[-1]), kern, total, uniform)
    assert np.array_equal(uniform, got)


@pytest.mark.parametrize("which", ["comb", "room", "two_bulges"])
def test_incremental_refit_equals_refitting_every_piece(which):
    """Refitting only the curve pieces whose level changed gives the pieces, durations and
    control points of refitting all of them at every level (the reference), on a long
    corridor where some pieces are cut finer and others not."""
    a, k = retime_case(which)
    fast = retime_curve(*a, **k)
    full = retime_curve(*a, **dict(k, incremental=False))
    assert fast is not None and full is not None
    counts = np.bincount(full.piece)
    assert counts.min() < counts.max(), counts  # levels differ between curve pieces
    assert np.array_equal(fast.piece, full.piece)
    assert np.array_equal(fast.durations, full.durations)
    assert np.abs(fast.ctrl - full.ctrl).max() <= 1e-12 * max(1.0, np.abs(full.ctrl).max())
