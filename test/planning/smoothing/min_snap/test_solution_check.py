"""The compiled solution check of minimum snap (problem.check_solution) against the numpy
check it replaced, kept here as the reference: the same verdict and the same error on
random, barely (in)feasible, non-finite, NaN-point and badly shaped inputs; and the
constraint kernel (products formed once, the 9 grid points side by side, one square root
per order) against the one-point-at-a-time kernel it replaced, bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from biastar_ms_ros.planning.smoothing.errors import MinSnapError
from biastar_ms_ros.planning.smoothing.min_snap import problem as problem_
from biastar_ms_ros.planning.smoothing.min_snap.solvers.banded import solve_coefficients_banded
from biastar_ms_ros.planning.smoothing.min_snap.time_allocation import allocate_segment_times

from min_snap_cases import LIM, random_walk


def _check_ref(coeffs, durations, points, who):
    if not np.isfinite(coeffs).all():
        raise MinSnapError(f"{who} produced non-finite coefficients")
    err = problem_.constraint_errors(coeffs, durations, points)
    span = max(1.0, float(np.abs(points - points[0]).max()))
    bad = err["position"] > problem_.ACCEPT_TOL * span
    for r in range(3):
        tol = problem_.ACCEPT_TOL * err["scale"][r] + 1e-12
        bad |= err["continuity"][r] > tol or err["ends"][r] > tol
    if bad:
        raise MinSnapError(f"{who} solution violates the constraints: {err}")


def _outcome(check, *args):
    try:
        with np.errstate(invalid="ignore"):
            check(*args, "banded")
    except (MinSnapError, ValueError) as exc:
        return type(exc).__name__, str(exc)
    return "ok", ""


def _cases():
    rng = np.random.default_rng(9)
    for k in range(120):
        pts = random_walk(int(rng.integers(2, 60)), seed=k, step=10.0 ** rng.uniform(-3, 3))
        t = allocate_segment_times(pts, LIM)
        c = solve_coefficients_banded(pts, t)
        yield c, t, pts  # feasible
        for scale in (1e-9, 1e-7, 1e-5):  # around the tolerance: some pass, some fail
            bent = c.copy()
            bent[int(rng.integers(len(t))), int(rng.integers(8)), int(rng.integers(2))] += (
                scale * rng.normal() * max(1.0, float(np.abs(pts).max())))
            yield bent, t, pts
    c = np.zeros((3, 8, 2))
    pts = random_walk(4)
    yield np.where(np.arange(48).reshape(3, 8, 2) == 7, np.nan, c), np.ones(3), pts
    yield np.where(np.arange(48).reshape(3, 8, 2) == 9, np.inf, c), np.ones(3), pts
    yield c, np.ones(3), np.vstack((pts[:3], [np.nan, 0.0]))  # NaN points: span 1, no error
    far = random_walk(6, seed=5) * 1e6  # a NaN point makes the span 1: 1 mm is then too far
    t_far = allocate_segment_times(far, LIM)
    c_far = solve_coefficients_banded(far, t_far)
    c_far[1, 0, 0] += 1e-3
    yield c_far, t_far, far
    yield c_far, t_far, np.vstack((far[:-1], [far[-1, 0], np.nan]))
    yield c, np.ones(2), pts  # shapes: ValueError
    yield np.full((3, 8, 2), np.nan), np.ones(2), pts  # non-finite before the shape error
    yield c[:, :7], np.ones(3), pts
    yield c.astype(np.float32), np.ones(3, dtype=np.float32), pts


def test_the_compiled_check_gives_the_numpy_verdicts_and_errors():
    verdicts = set()
    for c, t, pts in _cases():
        ref = _outcome(_check_ref, c, t, pts)
        got = _outcome(problem_.check_solution, c, t, pts)
        assert got == ref
        verdicts.add(ref[0] + (ref[1][:15] if ref[0] == "MinSnapError" else ""))
    assert verdicts == {"ok", "ValueError", "MinSnapErrorbanded solution",
                        "MinSnapErrorbanded produced"}


def test_a_fortran_ordered_or_read_only_input_is_checked_the_same():
    pts = random_walk(9, seed=4)
    t = allocate_segment_times(pts, LIM)
    c = solve_coefficients_banded(pts, t)
    c[2, 5, 1] += 1e-3
    ref = _outcome(_check_ref, c, t, pts)
    assert ref[0] == "MinSnapError"
    f = np.asfortranarray(c)
    f.flags.writeable = False
    assert _outcome(problem_.check_solution, f, t, np.asfortranarray(pts)) == ref
    with pytest.raises(MinSnapError, match="violates"):
        problem_.check_solution(c, t, pts, "banded")


@njit(cache=False)
def _constraint_errors_reference(c, t, pts, fall, out):
    """``_constraint_errors_kernel`` before the hoisted products and side-by-side grid."""
    s, n, dim = c.shape
    for k in range(10):
        out[k] = 0.0
    for i in range(s):
        for d in range(dim):
            end = 0.0
            for j in range(n):
                end += c[i, j, d]
            out[0] = max(out[0], abs(c[i, 0, d] - pts[i, d]), abs(end - pts[i + 1, d]))
    for r in range(1, 4):
        for i in range(s):
            tr = t[i] ** r
            for g in range(9):
                x = g / 8.0
                norm2 = 0.0
                for d in range(dim):
                    v = c[i, n - 1, d] * fall[n - 1, r]
                    for k in range(n - 2, r - 1, -1):
                        v = v * x + c[i, k, d] * fall[k, r]
                    norm2 += (v / tr) ** 2
                out[6 + r] = max(out[6 + r], math.sqrt(norm2))
            for d in range(dim):
                d1 = 0.0
                for k in range(r, n):
                    d1 += c[i, k, d] * fall[k, r]
                d1 /= tr
                if i + 1 < s:
                    d0 = c[i + 1, r, d] * fall[r, r] / t[i + 1] ** r
                    out[r] = max(out[r], abs(d1 - d0))
                else:
                    out[3 + r] = max(out[3 + r], abs(d1))
                if i == 0:
                    out[3 + r] = max(out[3 + r], abs(c[0, r, d] * fall[r, r] / tr))


def _kernel_cases():
    rng = np.random.default_rng(31)
    for c, t, pts in _cases():
        if c.shape[1:] == (8, 2) and c.dtype == np.float64 and pts.shape == (t.shape[0] + 1, 2):
            yield np.ascontiguousarray(c), np.ascontiguousarray(t, dtype=float), pts
    c1 = solve_coefficients_banded(np.array([[0.0, 0.0], [3.0, 4.0]]), np.array([2.0]))
    pts1 = np.array([[0.0, 0.0], [3.0, 4.0]])
    yield c1, np.array([2.0]), pts1  # 1 piece
    for dur in (1e-300, 1e-100, 1e-9, 1e9, 1e100, 1e300):  # powers under- / overflow
        yield c1, np.array([dur]), pts1
    pts = random_walk(7, seed=2)
    t = allocate_segment_times(pts, LIM)
    c = solve_coefficients_banded(pts, t)
    for mag in (1e-300, 1e150, 1e300):  # tiny / huge coefficients: squares under- / overflow
        yield c * mag, t, pts * mag
    for bad in (np.nan, np.inf, -np.inf):  # non-finite coefficients, durations, points
        for where in range(3):
            cc, tt, pp = c.copy(), t.copy(), pts.copy()
            (cc.reshape(-1), tt, pp.reshape(-1))[where][int(rng.integers(5))] = bad
            yield cc, tt, pp
    yield c, np.zeros_like(t), pts  # zero durations: inf / NaN everywhere
    yield c, -t, pts
    yield np.zeros_like(c), t, np.zeros_like(pts)  # a constant curve at rest
    line = np.column_stack((np.linspace(0.0, 5.0, 6), np.linspace(0.0, 5.0, 6)))
    t_line = allocate_segment_times(line, LIM)
    yield solve_coefficients_banded(line, t_line), t_line, line  # collinear points


def test_constraint_kernel_equals_the_one_point_at_a_time_kernel_bit_for_bit():
    count = raised = 0
    for c, t, pts in _kernel_cases():
        want, got = np.empty(10), np.empty(10)
        outcome = []
        for kernel, out in ((_constraint_errors_reference, want),
                            (problem_._constraint_errors_kernel, got)):
            try:
                kernel(c, t, pts, problem_._FALLING, out)
                outcome.append(out.tobytes())
            except ZeroDivisionError:  # a zero duration (numba's default error model)
                outcome.append("ZeroDivisionError")
        assert outcome[1] == outcome[0], (got, want)
        raised += outcome[0] == "ZeroDivisionError"
        count += 1
    assert count > 150 and raised == 2  # 1e-300 s (t^3 underflows) and zero durations
