"""The retiming's compiled rounds (planning/smoothing/corridor/retime.py,
``retime_curve(compiled=True)``, the default) against its numpy rounds
(``compiled=False``, the reference), bit for bit: the grid's times, the junction times
(``np.interp``) and the subdivision rounds (boundary states, fits, the levels), on random
curves and on hostile ones (one piece, a piece of zero length, levels raised twice in a
round, no level left, pieces of zero duration)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from biastar_ms_ros.planning.smoothing.bernstein import BEZIER_TO_POWER
from biastar_ms_ros.planning.smoothing.corridor.retime import (_junction_times, _linspace_at,
                                                               retime_curve)

from corridor_cases import retime_case


def _same(a, b) -> None:
    """Both None, or the same pieces, durations and control points bit for bit."""
    assert (a is None) == (b is None), (a, b)
    if a is None:
        return
    assert np.array_equal(a.piece, b.piece)
    assert np.array_equal(a.durations, b.durations)
    assert np.array_equal(a.ctrl, b.ctrl)
    assert a.topp_duration_s == b.topp_duration_s


def _both(args, kw) -> object:
    """The compiled and the numpy rounds on the same arguments (both incremental and not);
    returns the compiled result."""
    out = None
    for inc in (True, False):
        got = retime_curve(*args, **dict(kw, incremental=inc))
        want = retime_curve(*args, **dict(kw, incremental=inc, compiled=False))
        _same(got, want)
        out = got if inc else out
    return out


def _bounding_boxes(ctrl: np.ndarray, pad: float) -> tuple[np.ndarray, np.ndarray]:
    """Per piece the bounding box of its curve (dense samples) grown by ``pad`` cells."""
    basis = np.vander(np.linspace(0.0, 1.0, 2001), 8, increasing=True)
    xy = np.matmul(basis[None], np.matmul(BEZIER_TO_POWER, ctrl))
    return xy.min(axis=1) - pad, xy.max(axis=1) + pad


def _random_curve(rng, m: int) -> np.ndarray:
    """(m, 8, 2) Bezier pieces, C1 at the junctions (shared end points and tangents),
    at rest at both ends (the first and last four points equal)."""
    knots = np.cumsum(rng.uniform(-3.0, 3.0, (m + 1, 2)) + [4.0, 0.0], axis=0)
    tang = rng.uniform(-1.0, 1.0, (m + 1, 2))
    ctrl = np.empty((m, 8, 2))
    for i in range(m):
        a, b = knots[i], knots[i + 1]
        ctrl[i, :4] = a + np.outer(np.arange(4) / 7.0, b - a) + 0.3 * tang[i]
        ctrl[i, 4:] = a + np.outer(np.arange(4, 8) / 7.0, b - a) - 0.3 * tang[i + 1]
        ctrl[i, 0], ctrl[i, 7] = a, b
    ctrl[0, :4] = knots[0]
    ctrl[-1, 4:] = knots[-1]
    return ctrl


def test_compiled_rounds_equal_the_numpy_rounds_on_random_curves():
    """12 random curves of 1-40 pieces, boxes 0.05-1 cell around them, various limits and
    finest levels: most are retimed (pieces cut to different levels), some give None."""
    done = 0
    for seed in range(12):
        rng = np.random.default_rng(seed)
        m = int(rng.integers(1, 40))
        ctrl = _random_curve(rng, m)
        lo, hi = _bounding_boxes(ctrl, float(rng.choice([0.05, 0.3, 1.0])))
        kw = dict(fit_tol=float(rng.choice([0.01, 0.05, 1e9])), tol=0.0,
                  max_level=int(rng.integers(3, 7)), samples=int(rng.choice([4, 16])))
        r = _both((ctrl, lo, hi, float(rng.uniform(0.5, 5.0)), float(rng.uniform(0.5, 5.0)),
                   float(rng.uniform(0.05, 2.0))), kw)
        done += r is not None
    assert done >= 6, done


def test_compiled_rounds_equal_the_numpy_rounds_on_hostile_curves():
    """One piece; a piece of zero length between two others; levels raised twice in one
    round (out of the box and over a limit: ratio 4); no level left (max_level 1 and 0:
    None from both); a grid so coarse that retimed pieces get no duration."""
    p0, p1 = np.array([0.0, 0.0]), np.array([40.0, 0.0])
    one = np.array([[p0, p0, p0, p0, [20.0, 12.0], p1, p1, p1]])
    lo, hi = _bounding_boxes(one, 0.01)
    args = (one, lo, hi, 5.0, 5.0, 0.5)
    assert _both(args, dict(fit_tol=1e9, tol=0.0)).durations.shape[0] == 4
    for level in (0, 1):
        assert _both(args, dict(fit_tol=1e9, tol=0.0, max_level=level)) is None
    a, k = retime_case("two_bulges")
    r = _both(a, k)
    assert np.bincount(r.piece).max() >= 32  # some level raised twice in a round
    q = np.array([20.0, 5.0])
    zero = np.array([[p0, p0, p0, p0, [8.0, 2.0], [15.0, 4.0], [18.0, 5.0], q],
                     [q] * 8,
                     [q, [22.0, 5.0], [25.0, 6.0], [30.0, 3.0], p1, p1, p1, p1]])
    lo, hi = _bounding_boxes(zero, 0.5)
    _both((zero, lo, hi, 2.0, 2.0, 0.3), dict(tol=0.0))
    # a time law grid of 8 steps for a 3-piece curve cut 16-fold: junction times repeat
    _both((zero, lo, hi, 2.0, 2.0, 0.3), dict(tol=0.0, max_grid=8, ramp_share=1.0))


@pytest.mark.parametrize("which", ["comb", "room"])
def test_compiled_rounds_equal_the_numpy_rounds_on_corridor_curves(which):
    """The curves the corridor retimes: a winding comb of > 200 boxes and the room case
    whose pieces get cut into 16 at ramp fraction 0.7."""
    a, k = retime_case(which)
    r = _both(a, k)
    counts = np.bincount(r.piece)
    assert counts.min() < counts.max(), counts  # levels differ between curve pieces


def test_junction_times_equal_np_interp():
    """:func:`_junction_times` against ``np.interp(x, ss, np.arange(len(ss)) * dt)`` bit for
    bit: flat stretches (ties) at the ends and inside, exact hits, points below and above
    the samples, two samples."""
    rng = np.random.default_rng(3)
    for g in (2, 3, 5, 200, 5000):
        steps = rng.uniform(0.0, 1.0, g - 1) * (rng.uniform(size=g - 1) > 0.3)
        ss = np.concatenate(([0.0], np.cumsum(steps)))
        dt = float(rng.uniform(1e-3, 0.1))
        x = np.concatenate((rng.uniform(-0.5, ss[-1] + 0.5, 300), ss[rng.integers(0, g, 50)],
                            [0.0, ss[-1], -1.0, ss[-1] + 1.0]))
        out = np.empty(x.shape[0])
        _junction_times(x, ss, dt, out)
        assert np.array_equal(out, np.interp(x, ss, np.arange(g) * dt)), g


def test_linspace_at_equals_np_linspace():
    for num, stop in ((2, 1.0), (9, 3.7), (1001, 7580.123), (200_001, 4253.9), (5, 1e-320),
                      (5, 5e-324)):  # the last: a step that underflows to 0
        want = np.linspace(0.0, stop, num)
        got = np.array([_linspace_at(i, num, stop, stop / (num - 1)) for i in range(num)])
        assert np.array_equal(got, want), num


def test_stations_compiled_equal_the_numpy_steps():
    """:func:`stations` compiled against its numpy steps bit for bit: one piece, two, many,
    pieces of zero length (parameter speed 0: no curvature) and curves at rest at their ends,
    1-16 samples per piece."""
    from biastar_ms_ros.planning.smoothing.bernstein import BEZIER_TO_POWER
    from biastar_ms_ros.planning.smoothing.corridor.retime import stations

    rng = np.random.default_rng(8)
    curves = [_random_curve(rng, m) for m in (1, 2, 3, 57)]
    still = _random_curve(rng, 5)
    still[2] = still[2, 0]  # a piece of zero length inside
    curves += [still, np.full((1, 8, 2), 3.0), np.full((3, 8, 2), -1.5)]
    for ctrl in curves:
        c = np.matmul(BEZIER_TO_POWER, ctrl)
        for samples in (1, 4, 16):
            got = stations(c, samples)
            want = stations(c, samples, compiled=False)
            assert len(got) == len(want) == 5
            for g, w in zip(got, want):
                assert g.dtype == w.dtype and np.array_equal(g, w), (ctrl.shape, samples)


@njit(cache=False)
def _every_hypot(xy):
    """The loop the fits ran before (compiled: numba's hypot, not CPython's)."""
    out = 0.0
    for g in range(xy.shape[0]):
        out = max(out, math.hypot(xy[g, 0], xy[g, 1]))
    return out


def test_peak_norm_is_the_max_of_every_hypot():
    """The fits' sampled peak (hypot only near the largest square) against the loop it
    replaces (``out = max(out, hypot(x, y))`` over every row from 0), bit for bit: near
    ties (the same radius at many angles, whose squares and hypots round differently),
    magnitudes whose squares underflow or overflow, a NaN, an inf, all zero."""
    from biastar_ms_ros.planning.smoothing.corridor.retime import _PEAK_TINY, _peak_norm

    rng = np.random.default_rng(21)
    cases = []
    for _ in range(300):
        r = 10.0 ** rng.uniform(-3, 3)
        ang = rng.uniform(0, 2 * np.pi, 9)
        cases.append(np.column_stack((r * np.cos(ang), r * np.sin(ang))))
    cases += [rng.normal(size=(9, 2)) * s for s in (1e-160, 1e-150, 1e160, 1e200, 0.0)]
    nan = rng.normal(size=(9, 2))
    nan[4, 1] = np.nan
    inf = rng.normal(size=(9, 2))
    inf[2, 0] = np.inf
    cases += [nan, inf]
    for xy in cases:
        pk = np.zeros((9, 6))
        pk[:, 0:2] = xy
        with np.errstate(over="ignore", invalid="ignore"):  # the squares of 1e200: inf
            pk[:, 4] = xy[:, 0] * xy[:, 0] + xy[:, 1] * xy[:, 1]
        m2 = max(pk[:, 4].max(), 0.0) if np.isfinite(pk[:, 4]).all() else np.nan
        every = not (np.isfinite(pk[:, 4]).all() and m2 >= _PEAK_TINY)
        want = _every_hypot(np.ascontiguousarray(xy))
        got = _peak_norm(pk, 0, m2 if np.isfinite(m2) else 0.0, every)
        assert got == want, (xy, got, want)
