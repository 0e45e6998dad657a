"""The shared bases of the degree-7 smoothers: falling factorials, the power-basis
derivative grids, the power <-> Bernstein (Bezier) conversion and the Bezier Gram matrices.

A segment is p(tau) = sum_j c_j tau^j on tau in [0, 1] (power basis, ascending) or
p(tau) = sum_k P_k b_{k,n}(tau) with the Bernstein polynomials b_{k,n} (Bezier control points
P_k).  Every table here is a constant, built once (read-only where cached); units are those
of the coefficients.
"""

from __future__ import annotations

import functools
import math

import numpy as np

#: Degree of every polynomial / Bezier piece of the smoothers.
DEGREE = 7
#: Coefficients (or control points) per piece and axis.
N_COEF = DEGREE + 1


def falling(j: int, r: int) -> float:
    """j! / (j - r)!  (0 if j < r): coefficient of tau^(j-r) in d^r/dtau^r tau^j."""
    if j < r:
        return 0.0
    out = 1.0
    for k in range(j - r + 1, j + 1):
        out *= k
    return out


@functools.lru_cache(maxsize=4)
def falling_table(n: int) -> np.ndarray:
    """(n, n) read-only table F[k, r] = k! / (k - r)! (0 for k < r)."""
    table = np.array([[falling(k, r) for r in range(n)] for k in range(n)], dtype=np.float64)
    table.setflags(write=False)
    return table


@functools.lru_cache(maxsize=16)
def derivative_basis(num_points: int, order: int) -> np.ndarray:
    """(G, 8) read-only matrix B with (B @ c)[g] = d^order p / dtau^order at tau_g = g / (G - 1).

    ``np.matmul(B, coeffs)`` evaluates (S, 8, D) coefficients on the grid -> (S, G, D).
    """
    tau = np.linspace(0.0, 1.0, num_points)
    out = np.zeros((num_points, N_COEF))
    for j in range(order, N_COEF):
        out[:, j] = falling(j, order) * tau ** (j - order)
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=16)
def power_to_bernstein(degree: int) -> np.ndarray:
    """(n+1, n+1) read-only matrix M with Bernstein coefficients b = M @ a of the power-basis
    coefficients a (ascending) of a degree-n polynomial on [0, 1]: b_k = sum_{j<=k}
    C(k, j) / C(n, j) a_j."""
    n = int(degree)
    m = np.zeros((n + 1, n + 1))
    for k in range(n + 1):
        for j in range(k + 1):
            m[k, j] = math.comb(k, j) / math.comb(n, j)
    m.setflags(write=False)
    return m


#: power basis (ascending, tau) -> Bezier control points of a degree-7 piece (8, 8).
POWER_TO_BEZIER = np.asarray(power_to_bernstein(DEGREE))
#: Bezier control points -> ascending power-basis coefficients of a degree-7 piece (8, 8).
BEZIER_TO_POWER = np.linalg.inv(power_to_bernstein(DEGREE))


def bezier_snap_gram() -> np.ndarray:
    """(8, 8) matrix G with P^T G P = int_0^1 |d^4 B / dtau^4|^2 dtau / 840^2 for one axis
    of a degree-7 Bezier curve with control points P (8,)."""
    d4 = np.zeros((4, N_COEF))
    for m in range(4):
        for q in range(5):
            d4[m, m + q] = (-1) ** (4 - q) * math.comb(4, q)
    g3 = np.array([[math.comb(3, j) * math.comb(3, k) / (math.comb(6, j + k) * 7.0)
                    for k in range(4)] for j in range(4)])
    return d4.T @ g3 @ d4


def bezier_acceleration_gram() -> np.ndarray:
    """(8, 8) matrix A with P^T A P = int_0^1 |d^2 B / dtau^2|^2 dtau / 42^2 for one axis
    of a degree-7 Bezier curve with control points P (8,)."""
    d2 = np.zeros((6, N_COEF))
    for m in range(6):
        d2[m, m:m + 3] = (1.0, -2.0, 1.0)
    g5 = np.array([[math.comb(5, j) * math.comb(5, k) / (math.comb(10, j + k) * 11.0)
                    for k in range(6)] for j in range(6)])
    return d2.T @ g5 @ d2


_GRAM_SCALE = np.abs(bezier_snap_gram()).max()
#: The snap Gram of one piece and axis normalised to a largest entry of 1 (8, 8): the cost
#: matrix of every solver of the corridor QP.
SNAP_GRAM = bezier_snap_gram() / _GRAM_SCALE
#: The upper triangle of the acceleration Gram on the same scale (the corridor's cost is
#: snap + weight * acceleration).
ACCELERATION_GRAM_TRIU = np.triu(bezier_acceleration_gram() / _GRAM_SCALE)
