"""The compiled collision check of a polynomial's trajectory samples on the inflated grid.

:meth:`~.base.SmoothInput.check_polynomial` checks the samples a minimum snap curve hands
out (every ``sample_period_s`` seconds, :func:`~biastar_ms_ros.planning.trajectory.sample_times`)
against the inflated grid.  :func:`check_trajectory_samples` does it in one compiled pass
instead of three (the times, the positions, ``InflatedGrid.points_free``), with the same
verdict: every sample's position is
:meth:`~.polynomial.PiecewisePolynomial.sample_positions_located`'s (the same segment,
tau and Horner operations, the exact end points), its cell
:func:`~biastar_ms_ros.planning.grid.world_cell`'s (``points_free``'s rule); the times are
computed, not stored.  It evaluates less where the answer cannot change:

* the samples of segments already rejected (``skip``: the dense samples found them) and,
  once a sample of a segment is blocked, the rest of that segment's samples;
* with ``need`` > 0 (the repair loop inserts at most that many midpoints), every segment
  after the point where ``need`` blocked segments are known below it (the first ``need``
  of the sorted blocked segments are then the full check's);
* the positions are kept only while every sample so far is free (``keep``: the
  trajectory of a curve that passes is built from them).

Metres, seconds, map frame.
"""

from __future__ import annotations

from typing import NamedTuple, Optional

import numpy as np
from numba import njit

from ..grid import world_cell
from ..trajectory import sample_time_count
from .polynomial import PiecewisePolynomial, _horner_position, _locate_sample


class SampleCheck(NamedTuple):
    """What :func:`check_trajectory_samples` found.

    Attributes:
        bad: (S,) bool, True for the segments with a blocked trajectory sample among those
            evaluated (never a ``skip``-ped one).
        positions: (N, 2) metres, every trajectory sample's position (C-contiguous, the
            values of ``sample_positions_located``) when ``keep`` was asked, no segment
            skipped and no sample is blocked; else None.
    """

    bad: np.ndarray
    positions: Optional[np.ndarray]


def check_trajectory_samples(poly: PiecewisePolynomial, sample_period_s: float, inflated,
                             skip: np.ndarray, need: int = 0, keep: bool = False) -> SampleCheck:
    """The trajectory samples of ``poly`` every ``sample_period_s`` seconds checked against
    ``inflated`` (an :class:`~biastar_ms_ros.planning.inflation.InflatedGrid`; a sample is
    free when ``inflated.points_free`` says so), see the module doc.  ``skip``: bool (S,),
    the segments already rejected; ``need``: > 0 to stop once the first ``need`` blocked
    segments (of ``skip`` and the ones found) are known, 0 for all; ``keep``: return the
    positions when no segment is skipped and every sample is free.  Raises as :func:`sample_times` (a bad period,
    too many samples)."""
    count, final = sample_time_count(poly.duration_s, sample_period_s)
    s_count = poly.num_segments
    skip = np.ascontiguousarray(skip, dtype=np.bool_).reshape(-1)
    if skip.shape[0] != s_count:
        raise ValueError(f"skip must be ({s_count},), got {skip.shape}")
    keep = bool(keep) and not skip.any()  # (a skipped segment's samples are not evaluated)
    below = np.zeros(s_count + 1, dtype=np.int64)  # skipped segments below each segment
    np.cumsum(skip, out=below[1:])
    ends = np.zeros((2, 2))
    has_ends = poly.points is not None
    if has_ends:
        ends[0], ends[1] = poly.points[0], poly.points[-1]
    bad = np.zeros(s_count, dtype=np.bool_)
    out = np.empty((count if keep else 0, 2))
    blocked = np.ascontiguousarray(inflated.blocked, dtype=np.bool_)
    kept = _check_samples_kernel(
        np.ascontiguousarray(poly.coefficients, dtype=np.float64),
        np.ascontiguousarray(poly.durations, dtype=np.float64),
        np.ascontiguousarray(poly.knot_times), count, float(sample_period_s), final,
        ends, has_ends, skip, below, int(need), blocked, *inflated.grid.cell_transform(),
        bool(keep), out, bad)
    return SampleCheck(bad=bad, positions=out if kept else None)


@njit(cache=True, nogil=True, inline="always")
def _cell_blocked(x, y, blocked, ox, oy, cs, sn, res, tol):
    """Whether the world point (x, y) is outside the map or in a blocked cell
    (``points_free``'s rule, :func:`~biastar_ms_ros.planning.grid.world_cell`)."""
    r, col = world_cell(x, y, ox, oy, cs, sn, res, tol, blocked.shape[0], blocked.shape[1])
    return r < 0 or blocked[r, col]


@njit(cache=True, nogil=True, inline="always")
def _horner8(c0, c1, c2, c3, c4, c5, c6, c7, tau):
    """:func:`~.polynomial._horner_position`'s degree-7 Horner on coefficients held in
    registers (the same operations in the same order)."""
    v = c7
    v = v * tau + c6
    v = v * tau + c5
    v = v * tau + c4
    v = v * tau + c3
    v = v * tau + c2
    v = v * tau + c1
    return v * tau + c0


#: Samples evaluated per block of a run (positions first, then their cells).
_BLOCK = 256


@njit(cache=True, nogil=True)
def _check_samples_kernel(c, dur, knots, count, period, final, ends, has_ends, skip, below,
                          need, blocked, ox, oy, cs, sn, res, tol, keep, out, bad):
    """The pass of :func:`check_trajectory_samples`.  Sample j's time is float64(j) *
    ``period`` for j < count - 1 and ``final`` for the last (:func:`sample_times`'s
    values); its segment and tau are :func:`~.polynomial._locate_sample`'s (called for
    the first sample of every run of samples in one unclipped segment; the later samples
    of a run, all before the next knot, have that segment and tau = (t - knot) / T
    clipped to [0, 1], its formula), evaluated in blocks of :data:`_BLOCK` (positions,
    then cells).  The first and the last sample are the exact end points when
    ``has_ends``.  Sets bad[s] for the segments with a blocked sample; returns whether
    ``keep`` held to the end (no blocked sample: out holds every position).  Contract: c
    (S, n, 2), dur (S,) > 0, knots (S + 1,) their cumulative sum from 0, count >= 1,
    period > 0, skip bool (S,), below (S + 1,) int64 its prefix counts, blocked
    C-contiguous bool (H, W), out (count, 2) when keep, bad bool (S,) False."""
    s_count = c.shape[0]
    degree7 = c.shape[1] == 8
    last = knots[s_count]
    found = 0  # segments found bad (all below the current one)
    bx = np.empty(_BLOCK)
    by = np.empty(_BLOCK)
    s_prev = -1
    i = 0
    while i < count:
        x = final if i == count - 1 else float(i) * period
        s, s_prev, tau = _locate_sample(knots, dur, s_count, last, x, s_prev)
        if need > 0 and below[s] + found >= need:
            break  # the first ``need`` blocked segments are all below s
        # the run: the later regular samples before the next knot (same segment)
        j_end = i + 1
        if 0 <= s_prev < s_count and i + 1 < count - 1:
            end_t = knots[s_prev + 1]
            est = end_t / period
            if not est < count - 1:
                j_end = count - 1
            else:
                j_end = max(i + 1, int(est))
            while j_end > i + 1 and float(j_end - 1) * period >= end_t:
                j_end -= 1
            while j_end < count - 1 and float(j_end) * period < end_t:
                j_end += 1
        if skip[s] or bad[s]:
            i = j_end
            continue
        # the run's first sample: located (the end points, clipped times)
        px = _horner_position(c, s, 0, tau)
        py = _horner_position(c, s, 1, tau)
        if has_ends:
            if i == 0:
                px, py = ends[0, 0], ends[0, 1]
            if i == count - 1:
                px, py = ends[1, 0], ends[1, 1]
        if keep:
            out[i, 0] = px
            out[i, 1] = py
        hit = _cell_blocked(px, py, blocked, ox, oy, cs, sn, res, tol)
        knot = knots[s]
        t_s = dur[s]
        if degree7:
            a0, a1, a2, a3 = c[s, 0, 0], c[s, 1, 0], c[s, 2, 0], c[s, 3, 0]
            a4, a5, a6, a7 = c[s, 4, 0], c[s, 5, 0], c[s, 6, 0], c[s, 7, 0]
            b0, b1, b2, b3 = c[s, 0, 1], c[s, 1, 1], c[s, 2, 1], c[s, 3, 1]
            b4, b5, b6, b7 = c[s, 4, 1], c[s, 5, 1], c[s, 6, 1], c[s, 7, 1]
        j0 = i + 1
        while j0 < j_end and not hit:
            m = min(_BLOCK, j_end - j0)
            for q in range(m):
                tj = (float(j0 + q) * period - knot) / t_s
                if tj < 0.0:
                    tj = 0.0
                if tj > 1.0:
                    tj = 1.0
                if degree7:
                    bx[q] = _horner8(a0, a1, a2, a3, a4, a5, a6, a7, tj)
                    by[q] = _horner8(b0, b1, b2, b3, b4, b5, b6, b7, tj)
                else:
                    bx[q] = _horner_position(c, s, 0, tj)
                    by[q] = _horner_position(c, s, 1, tj)
            if keep:
                for q in range(m):
                    out[j0 + q, 0] = bx[q]
                    out[j0 + q, 1] = by[q]
            for q in range(m):
                if _cell_blocked(bx[q], by[q], blocked, ox, oy, cs, sn, res, tol):
                    hit = True
                    break
            j0 += m
        if hit:
            bad[s] = True
            found += 1
            keep = False
        i = j_end
    return keep
