"""The compiled solution check of minimum snap (problem.check_solution) against the numpy
check it replaced, kept here as the reference: the same verdict and the same error on
random, barely (in)feasible, non-finite, NaN-point and badly shaped inputs."""

from __future__ import annotations

import numpy as np
import pytest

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
