"""Tests for the corridor QP in Hermite knot variables
(planning/smoothing/corridor/solvers/knots.py): the same optimum as the banded KKT interior
point solver (solvers/ipm.py) and OSQP on the same problem, feasible, C3 by construction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biastar_ms_ros.planning.smoothing.backend import default_backend
from biastar_ms_ros.planning.smoothing.bernstein import BEZIER_TO_POWER
from biastar_ms_ros.planning.smoothing.corridor.problem import CorridorQp
from biastar_ms_ros.planning.smoothing.corridor.solvers import ipm, knots

from test_corridor_ipm import _continuity_residual, _objective, _staircase


def _inside(ctrl, lo, hi, tol=1e-9) -> bool:
    return bool((ctrl >= lo[:, None, :] - tol).all() and (ctrl <= hi[:, None, :] + tol).all())


@pytest.mark.parametrize("m, seed, acc_w", [(1, 0, 0.0), (2, 1, 100.0), (3, 8, 0.0),
                                            (5, 2, 0.0), (12, 3, 100.0), (30, 4, 145.0),
                                            (40, 5, 0.0), (120, 6, 145.0)])
def test_knot_solver_matches_the_kkt_solver_and_osqp_on_random_corridors(m, seed, acc_w):
    rng = np.random.default_rng(seed)
    lo, hi, start, goal, seeds, tn = _staircase(m, rng)
    weights = rng.uniform(0.5, 2.0, max(m - 1, 0))
    out = knots.solve_corridor(lo, hi, start, goal, tn, seeds, weights, 1e-3, acc_w)
    ref_kkt = ipm.solve_corridor(lo, hi, start, goal, tn, seeds, weights, 1e-3, acc_w)
    assert out is not None and ref_kkt is not None
    ctrl, steps = out
    assert ctrl.shape == (m, 8, 2) and steps >= (2 if m > 1 else 0)
    qp = CorridorQp(lo, hi, start, goal, 10.0, 10.0, default_backend(), seeds=seeds,
                    seed_weights=weights, junction_weight=1e-3, acceleration_weight=acc_w)
    ok, status, ref_osqp = qp.solve(tn)
    assert ok, status
    # feasible: in the boxes, C3 at the junctions (by construction), exactly at rest at the ends
    assert _inside(ctrl, lo, hi)
    assert _continuity_residual(ctrl, tn) <= 1e-6
    assert np.array_equal(ctrl[0, :4], np.repeat(start[None], 4, 0))
    assert np.array_equal(ctrl[-1, 4:], np.repeat(goal[None], 4, 0))
    assert np.array_equal(ctrl[1:, 0], ctrl[:-1, 7])
    # optimal: the same objective as the KKT solver (both stop at the same duality
    # measure) and not above OSQP's (its tolerance 1e-5); the points agree
    f = _objective(qp, tn, ctrl)
    f_kkt, f_osqp = _objective(qp, tn, ref_kkt[0]), _objective(qp, tn, ref_osqp)
    assert f <= f_kkt + 1e-7 * abs(f_kkt) + 1e-12, (f, f_kkt)
    assert f <= f_osqp + 1e-4 * abs(f_osqp) + 1e-9, (f, f_osqp)
    assert np.abs(ctrl - ref_kkt[0]).max() <= 5e-3
    assert np.abs(ctrl - ref_osqp).max() <= 2e-2


def test_knot_solver_holds_active_bounds():
    """The L of two boxes the straight line would cut: the curve presses on the walls, stays
    inside them and matches the KKT solver."""
    lo = np.array([[0.0, 0.0], [8.0, 0.0]])
    hi = np.array([[10.0, 2.0], [10.0, 12.0]])
    start, goal = np.array([0.5, 1.0]), np.array([9.0, 11.5])
    seeds, tn = np.array([[9.0, 1.0]]), np.array([1.0, 1.0])
    ctrl, _ = knots.solve_corridor(lo, hi, start, goal, tn, seeds, np.ones(1), 1e-3, 0.0)
    ref, _ = ipm.solve_corridor(lo, hi, start, goal, tn, seeds, np.ones(1), 1e-3, 0.0)
    gap = np.minimum(ctrl - lo[:, None, :], hi[:, None, :] - ctrl)
    assert gap.min() >= -1e-12
    assert (gap[:, 1:-1] <= 1e-5).sum() >= 2  # interior control points on the walls
    qp = CorridorQp(lo, hi, start, goal, 10.0, 10.0, default_backend(), seeds=seeds,
                    seed_weights=np.ones(1), junction_weight=1e-3)
    assert _objective(qp, tn, ctrl) <= _objective(qp, tn, ref) * (1 + 1e-7) + 1e-12
    assert np.abs(ctrl - ref).max() <= 1e-3


def test_knot_matrices_give_the_control_points_of_the_knot_states():
    """A random septic piece: its end states (p, v, a, j) from the power basis, scaled by the
    knots' h, map through E to its own Bezier control points (the module doc's formulas)."""
    rng = np.random.default_rng(2)
    tn = np.array([0.7, 1.9, 1.2])
    h, e = knots.knot_matrices(tn)
    assert np.allclose(h, [0.7, math.sqrt(0.7 * 1.9), math.sqrt(1.9 * 1.2), 1.2])
    for i in range(3):
        ctrl = rng.normal(size=8) * 3.0
        c = BEZIER_TO_POWER @ ctrl  # power basis in tau = t / T
        T = tn[i]

        def state(tau):
            return np.array([sum(math.perm(k, r) * c[k] * tau ** (k - r) for k in range(r, 8))
                             / T ** r for r in range(4)])

        xs = np.concatenate((state(0.0) * h[i] ** np.arange(4),
                             state(1.0) * h[i + 1] ** np.arange(4)))
        assert np.allclose(e[i] @ xs, ctrl, atol=1e-10)


def test_knot_solver_polls_gives_up_and_refuses_empty_boxes():
    rng = np.random.default_rng(7)
    lo, hi, start, goal, seeds, tn = _staircase(20, rng)
    calls = []
    out = knots.solve_corridor(lo, hi, start, goal, tn, seeds, np.ones(19), 1e-3, 0.0,
                               poll=lambda: calls.append(1))
    assert out is not None and len(calls) == out[1]  # one poll per step, both axes

    class Stop(Exception):
        pass

    def stop():
        raise Stop

    with pytest.raises(Stop):
        knots.solve_corridor(lo, hi, start, goal, tn, seeds, np.ones(19), 1e-3, 0.0, poll=stop)
    bad_hi = hi.copy()
    bad_hi[5] = lo[5] - 1.0
    assert knots.solve_corridor(lo, bad_hi, start, goal, tn, seeds, np.ones(19), 1e-3, 0.0) is None
    # too few steps: not converged -> None (the caller runs the windows)
    pull = 1e-3 * float(np.mean(tn ** -7.0)) * np.ones(19)
    assert knots.solve_axis(lo[:, 0], hi[:, 0], np.full(4, start[0]), np.full(4, goal[0]), tn,
                            seeds[:, 0], pull, 0.0, max_iter=2) is None
    with pytest.raises(ValueError):
        knots.solve_axis(lo[:, 0], hi[:, 0], np.full(4, start[0]), np.full(4, goal[0]),
                         -tn, seeds[:, 0], pull, 0.0)


def _dense_from_lower(w: np.ndarray) -> np.ndarray:
    n, kl = w.shape[0], w.shape[1] - 1
    k = np.zeros((n, n))
    for j in range(n):
        for d in range(min(kl, n - 1 - j) + 1):
            k[j + d, j] = k[j, j + d] = w[j, d]
    return k


def test_band_ldl_solves_like_a_dense_solve_and_refuses_an_indefinite_matrix():
    rng = np.random.default_rng(4)
    n = 45
    w = rng.normal(size=(n, 8))
    k = _dense_from_lower(w)
    w[:, 0] += max(0.0, -np.linalg.eigvalsh(k).min()) + 1.0  # positive definite
    k = _dense_from_lower(w)
    b = rng.normal(size=n)
    f = w.copy()
    assert knots.band_ldl(f)
    x = b.copy()
    knots.band_ldl_solve(f, x)
    assert np.allclose(x, np.linalg.solve(k, b), rtol=1e-9, atol=1e-11)
    bad = w.copy()
    bad[10, 0] = -50.0  # indefinite: refused, not a wrong answer
    assert not knots.band_ldl(bad)


def test_knot_solver_agrees_with_the_kkt_solver_on_a_long_corridor():
    """The comb maze's long corridor (> 60 pieces, the QP the corridor hands the banded
    solver), spied from a real corridor run: the knot solver's objective is not above the
    KKT solver's (to 1e-7), the points agree within 1e-2 cells, inside the boxes, C3."""
    from biastar_ms_ros.planning.inflation import inflate
    from biastar_ms_ros.planning.smoothing.backend import QpBackend
    from biastar_ms_ros.planning.smoothing.corridor import smoother as corr

    from corridor_cases import LIM, comb_maze

    got = []

    class Spy(QpBackend):
        def solve_corridor(self, *args, **kwargs):
            got.append(args[:9])
            return super().solve_corridor(*args, **kwargs)

    grid, pts_rc = comb_maze()
    corr.corridor_trajectory(grid.grid_to_world(pts_rc), inflate(grid, 0.0), LIM, backend=Spy())
    assert got, "the comb maze did not reach the banded solver"
    lo, hi, start, goal, tn, seeds, weights, jw, aw = got[0]
    assert tn.shape[0] > 60
    ctrl, _ = knots.solve_corridor(*got[0])
    ref, _ = ipm.solve_corridor(*got[0])
    qp = CorridorQp(lo, hi, start, goal, 10.0, 10.0, default_backend(), seeds=seeds,
                    seed_weights=weights, junction_weight=jw, acceleration_weight=aw)
    f, f_kkt = _objective(qp, tn, ctrl), _objective(qp, tn, ref)
    assert f <= f_kkt + 1e-7 * abs(f_kkt), (f, f_kkt)
    assert np.abs(ctrl - ref).max() <= 1e-2
    assert _inside(ctrl, lo, hi) and _continuity_residual(ctrl, tn) <= 1e-6


def test_parallel_axes_give_the_sequential_numbers_and_stop_together():
    """A corridor of PARALLEL_MIN_PIECES pieces or more solves its y axis in the worker
    thread: the same control points and steps as one axis after the other (bit for bit);
    a poll that raises in either thread is raised by solve_corridor (and the other axis
    stops); an axis that does not converge gives None either way."""
    import threading

    m = knots.PARALLEL_MIN_PIECES + 17
    rng = np.random.default_rng(21)
    lo, hi, start, goal, seeds, tn = _staircase(m, rng)
    w = np.ones(m - 1)
    threads = set()
    seq = knots.solve_corridor(lo, hi, start, goal, tn, seeds, w, 1e-3, 100.0, parallel=False)
    par = knots.solve_corridor(lo, hi, start, goal, tn, seeds, w, 1e-3, 100.0,
                               poll=lambda: threads.add(threading.current_thread().name))
    assert seq is not None and par is not None
    assert np.array_equal(seq[0], par[0]) and seq[1] == par[1]
    assert len(threads) == 2  # both axes polled, each in its own thread

    class Stop(Exception):
        pass

    for where in ("corridor-axis", "MainThread"):
        calls = {"n": 0}

        def poll(where=where):
            name = threading.current_thread().name
            calls["n"] += 1
            if name.startswith(where) and calls["n"] > 6:
                raise Stop(name)

        with pytest.raises(Stop, match=where):
            knots.solve_corridor(lo, hi, start, goal, tn, seeds, w, 1e-3, 100.0, poll=poll)
    bad_hi = hi.copy()
    bad_hi[m // 2, 1] = lo[m // 2, 1] - 1.0  # the y axis has an empty box
    assert knots.solve_corridor(lo, bad_hi, start, goal, tn, seeds, w, 1e-3, 100.0) is None
    bad_hi = hi.copy()
    bad_hi[m // 2, 0] = lo[m // 2, 0] - 1.0  # the x axis
    assert knots.solve_corridor(lo, bad_hi, start, goal, tn, seeds, w, 1e-3, 100.0) is None
