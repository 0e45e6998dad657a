"""The sampled limit scale of the corridor QP's timing, from its Bezier control points.

:func:`sampled_scale_cells` is the lower bound that :func:`~.smoother._finish` compares the
retimed curve with before it root-finds the exact scale of the QP's own timing (which is
then rarely needed): the speed and acceleration at ``samples`` equal steps of every piece,
straight from the control points in cells (a rotation keeps the norms, so the map frame's
polynomial is not built for it).  Compiled with numba; the inputs are checked here.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ...trajectory import Limits
from ..bernstein import N_COEF


def _hodograph_weights(samples: int, order: int) -> np.ndarray:
    """(G, 8 - order) W with d^order p / dtau^order at tau_g = g / (G - 1) equal to
    sum_k W[g, k] Delta^order P_k for the Bezier piece with control points P (8, D): the
    Bernstein basis of degree 7 - order times 7! / (7 - order)!."""
    n = N_COEF - 1 - order
    tau = np.linspace(0.0, 1.0, int(samples))
    scale = math.factorial(N_COEF - 1) / math.factorial(n)
    cols = [scale * math.comb(n, k) * tau ** k * (1.0 - tau) ** (n - k) for k in range(n + 1)]
    return np.ascontiguousarray(np.stack(cols, axis=1))


@njit(cache=True)
def _sampled_peaks(ctrl, durations, vel, acc):
    """(max speed^2, max acceleration^2) of the pieces ctrl (M, 8, 2) with durations (M,)
    at the grid rows of vel (G, 7) / acc (G, 6), the weights of the control points'
    first / second differences (per second, squared; exactly 0 on a piece at rest)."""
    d1 = np.empty((7, 2))
    d2 = np.empty((6, 2))
    v2 = 0.0
    a2 = 0.0
    for i in range(ctrl.shape[0]):
        for k in range(7):
            for d in range(2):
                d1[k, d] = ctrl[i, k + 1, d] - ctrl[i, k, d]
        for k in range(6):
            for d in range(2):
                d2[k, d] = d1[k + 1, d] - d1[k, d]
        h = durations[i]
        bv = 0.0
        ba = 0.0
        for g in range(vel.shape[0]):
            vx = 0.0
            vy = 0.0
            for k in range(7):
                vx += vel[g, k] * d1[k, 0]
                vy += vel[g, k] * d1[k, 1]
            ax = 0.0
            ay = 0.0
            for k in range(6):
                ax += acc[g, k] * d2[k, 0]
                ay += acc[g, k] * d2[k, 1]
            bv = max(bv, vx * vx + vy * vy)
            ba = max(ba, ax * ax + ay * ay)
        v2 = max(v2, bv / (h * h))
        a2 = max(a2, ba / (h * h * h * h))
    return v2, a2


def sampled_scale_cells(ctrl: np.ndarray, durations: np.ndarray, resolution: float,
                        limits: Limits, samples: int = 9) -> float:
    """A lower bound of the exact limit scale of the pieces ``ctrl`` (M, 8, 2) (Bezier
    control points, cells) timed by ``durations`` (M,) s on a grid of ``resolution``
    m/cell: the factor max(v / v_max, sqrt(a / a_max)) of the speed and acceleration at
    ``samples`` (>= 2) equal steps of every piece (the true peaks are at least these).
    The same bound as :func:`~.smoother.sampled_scale` of their map-frame polynomial, up
    to rounding."""
    ctrl = np.ascontiguousarray(ctrl, dtype=np.float64)
    durations = np.ascontiguousarray(durations, dtype=np.float64).reshape(-1)
    if ctrl.ndim != 3 or ctrl.shape[1:] != (N_COEF, 2) or durations.shape[0] != ctrl.shape[0]:
        raise ValueError(f"ctrl must be (M, {N_COEF}, 2) and durations (M,), got "
                         f"{ctrl.shape} and {durations.shape}")
    if ctrl.shape[0] == 0 or not (durations > 0.0).all() or int(samples) < 2:
        raise ValueError("need at least one piece, positive durations and >= 2 samples")
    v2, a2 = _sampled_peaks(ctrl, durations, _hodograph_weights(int(samples), 1),
                            _hodograph_weights(int(samples), 2))
    res = float(resolution)
    return max(res * math.sqrt(v2) / limits.max_velocity,
               math.sqrt(res * math.sqrt(a2) / limits.max_acceleration))
