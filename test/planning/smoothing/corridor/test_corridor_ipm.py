"""Tests for the banded interior point solver of the corridor QP
(planning/smoothing/corridor/solvers/ipm.py): the same optimum as OSQP on the same problem."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biastar_ms_ros.planning.smoothing.backend import default_backend
from biastar_ms_ros.planning.smoothing.corridor.problem import CorridorQp
from biastar_ms_ros.planning.smoothing.corridor.solvers.ipm import solve_corridor


def _objective(qp: CorridorQp, tn: np.ndarray, ctrl: np.ndarray) -> float:
    """The cost of control points (M, 8, 2) as OSQP sees the problem (its own matrices:
    independent of the banded solver's assembly)."""
    x = np.concatenate((ctrl[..., 0].ravel(), ctrl[..., 1].ravel()))
    z = x / qp._column_scale(tn)
    p, q, *_ = qp._matrices(tn)
    full = (p + p.T).toarray() - np.diag(p.diagonal())
    return float(0.5 * z @ full @ z + q @ z)


def _continuity_residual(ctrl: np.ndarray, tn: np.ndarray) -> float:
    """Largest jump of the r-th time derivative (r = 0..3) at the junctions, from the
    Bezier derivative formula d^r/dt^r = 7! / (7 - r)! Delta^r P / T^r."""
    worst = 0.0
    for r in range(4):
        fac = math.factorial(7) / math.factorial(7 - r)
        end = sum((-1) ** (r - q) * math.comb(r, q) * ctrl[:-1, 7 - r + q] for q in range(r + 1))
        beg = sum((-1) ** (r - q) * math.comb(r, q) * ctrl[1:, q] for q in range(r + 1))
        jump = fac * (end / tn[:-1, None] ** r - beg / tn[1:, None] ** r)
        worst = max(worst, float(np.abs(jump).max(initial=0.0)))
    return worst


def _staircase(m: int, rng: np.random.Generator):
    """M overlapping boxes along a random walk (cells), the start and goal inside the end
    boxes, junction seeds at the centres of the overlaps."""
    centre = np.cumsum(rng.uniform(-1.5, 1.5, (m, 2)), axis=0)
    half = rng.uniform(1.0, 2.5, (m, 2))
    lo, hi = centre - half, centre + half
    for i in range(1, m):  # force the overlap of consecutive boxes
        lo[i] = np.minimum(lo[i], hi[i - 1] - 0.5)
        hi[i] = np.maximum(hi[i], lo[i - 1] + 0.5)
    start = lo[0] + rng.uniform(0.1, 0.9, 2) * (hi[0] - lo[0])
    goal = lo[-1] + rng.uniform(0.1, 0.9, 2) * (hi[-1] - lo[-1])
    seeds = 0.5 * (np.maximum(lo[:-1], lo[1:]) + np.minimum(hi[:-1], hi[1:]))
    tn = rng.uniform(0.5, 1.5, m)
    return lo, hi, start, goal, seeds, tn / tn.mean()


@pytest.mark.parametrize("m, seed, acc_w", [(1, 0, 0.0), (2, 1, 100.0), (5, 2, 0.0),
                                            (12, 3, 100.0), (30, 4, 145.0), (40, 5, 0.0)])
def test_banded_solver_matches_osqp_on_random_corridors(m, seed, acc_w):
    rng = np.random.default_rng(seed)
    lo, hi, start, goal, seeds, tn = _staircase(m, rng)
    weights = np.ones(max(m - 1, 0))
    out = solve_corridor(lo, hi, start, goal, tn, seeds, weights, 1e-3, acc_w)
    assert out is not None
    ctrl, steps = out
    assert ctrl.shape == (m, 8, 2) and steps >= (2 if m > 1 else 0)
    qp = CorridorQp(lo, hi, start, goal, 10.0, 10.0, default_backend(), seeds=seeds,
                    seed_weights=weights, junction_weight=1e-3, acceleration_weight=acc_w)
    ok, status, ref = qp.solve(tn)
    assert ok, status
    # feasible: every control point in its box, C3 at the junctions, at rest at both ends
    assert (ctrl >= lo[:, None, :] - 1e-9).all() and (ctrl <= hi[:, None, :] + 1e-9).all()
    assert _continuity_residual(ctrl, tn) <= 1e-6
    assert np.array_equal(ctrl[0, :4], np.repeat(start[None], 4, 0))
    assert np.array_equal(ctrl[-1, 4:], np.repeat(goal[None], 4, 0))
    # optimal: OSQP's cost (to its tolerance 1e-5) is not lower, the points agree
    f_band, f_osqp = _objective(qp, tn, ctrl), _objective(qp, tn, ref)
    assert f_band <= f_osqp + 1e-4 * abs(f_osqp) + 1e-9, (f_band, f_osqp)
    assert np.abs(ctrl - ref).max() <= 2e-2


def test_banded_solver_holds_active_bounds():
    """A corner the straight line would cut: the curve presses on the box walls (active
    bounds), stays inside, and matches OSQP."""
    # an L of two boxes: along x, then up y; start and goal far in each leg
    lo = np.array([[0.0, 0.0], [8.0, 0.0]])
    hi = np.array([[10.0, 2.0], [10.0, 12.0]])
    start, goal = np.array([0.5, 1.0]), np.array([9.0, 11.5])
    seeds = np.array([[9.0, 1.0]])
    tn = np.array([1.0, 1.0])
    ctrl, _ = solve_corridor(lo, hi, start, goal, tn, seeds, np.ones(1), 1e-3, 0.0)
    qp = CorridorQp(lo, hi, start, goal, 10.0, 10.0, default_backend(), seeds=seeds,
                    seed_weights=np.ones(1), junction_weight=1e-3)
    ok, _, ref = qp.solve(tn)
    assert ok
    gap = np.minimum(ctrl - lo[:, None, :], hi[:, None, :] - ctrl)
    assert gap.min() >= -1e-9
    assert (gap[:, 1:-1] <= 1e-5).sum() >= 2  # some interior points on the walls
    assert _objective(qp, tn, ctrl) <= _objective(qp, tn, ref) * (1 + 1e-4) + 1e-9
    assert np.abs(ctrl - ref).max() <= 2e-2


def test_banded_solver_polls_and_gives_up():
    rng = np.random.default_rng(7)
    lo, hi, start, goal, seeds, tn = _staircase(20, rng)
    calls = []
    out = solve_corridor(lo, hi, start, goal, tn, seeds, np.ones(19), 1e-3, 0.0,
                         poll=lambda: calls.append(1))
    assert out is not None and len(calls) == out[1]  # one poll per step

    class Stop(Exception):
        pass

    def stop():
        raise Stop

    with pytest.raises(Stop):
        solve_corridor(lo, hi, start, goal, tn, seeds, np.ones(19), 1e-3, 0.0, poll=stop)
    # an empty box (lo > hi) is not solved: None, the caller takes OSQP
    bad_hi = hi.copy()
    bad_hi[5] = lo[5] - 1.0
    assert solve_corridor(lo, bad_hi, start, goal, tn, seeds, np.ones(19), 1e-3, 0.0) is None


def _dense_from_lower(lb: np.ndarray) -> np.ndarray:
    kl, n = lb.shape[0] - 1, lb.shape[1]
    k = np.zeros((n, n))
    for d in range(kl + 1):
        for j in range(n - d):
            k[j + d, j] = k[j, j + d] = lb[d, j]
    return k


def test_band_ldl_solves_a_quasi_definite_system_like_a_dense_solve():
    from biastar_ms_ros.planning.smoothing.corridor.solvers.ipm import ldl_factor, ldl_solve

    rng = np.random.default_rng(3)
    n, kl = 40, 4
    kind = np.where(np.arange(n) % 5 == 4, 2, 1)  # every fifth row a multiplier row
    lb = rng.normal(size=(kl + 1, n))
    lb[:, kind == 2] *= 0.0  # multiplier rows: no coupling among multipliers below ...
    for d in range(1, kl + 1):  # ... and a positive definite y block
        for j in range(n - d):
            if kind[j] == 2 and kind[j + d] == 2:
                lb[d, j] = 0.0
    k = _dense_from_lower(lb)
    ys = kind != 2
    k_yy = k[np.ix_(ys, ys)]
    shift = max(0.0, -np.linalg.eigvalsh(k_yy).min()) + 1.0
    for i in np.nonzero(ys)[0]:
        lb[0, i] += shift
    lb[0, kind == 2] = -1e-3
    k = _dense_from_lower(lb)
    b = rng.normal(size=n)
    w = np.ascontiguousarray(lb.T)  # the kernels' layout: w[j, d] = K[j + d, j]
    assert ldl_factor(w, kind)
    x = b.copy()
    ldl_solve(w, x)
    assert np.allclose(x, np.linalg.solve(k, b), rtol=1e-8, atol=1e-10)
    bad = np.ascontiguousarray(lb.T)
    bad[0, 0] = -5.0  # a y pivot of the wrong sign: refused, not a wrong answer
    assert not ldl_factor(bad, kind)


def test_warm_up_solves_its_problem():
    from biastar_ms_ros.planning.smoothing.corridor.solvers import ipm as corridor_solver

    corridor_solver.warm_up()  # raises when its three-piece corridor is not solved
