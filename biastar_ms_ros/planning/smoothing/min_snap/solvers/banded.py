"""The banded solver of minimum snap: the exact optimum by elimination, O(S) (the default,
and the cheap re-solves of the time refinement).

Every segment is the Hermite septic of its end derivatives (p, v, a, j), so fixing the
positions and the zero end derivatives leaves the velocity, acceleration and jerk at the
S-1 interior knots as the free unknowns; the snap cost (eq. 14) is a block-tridiagonal
(3 x 3 blocks) positive definite quadratic in them, solved with a banded Cholesky
(bandwidth 5) in one compiled pass (:func:`_banded_kernel`).  Same optimum as the QP
backends up to rounding (the tests compare them; the measured gap: docs/performance.md).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ....polyline import as_points
from ...bernstein import N_COEF, falling
from ...errors import MinSnapError
from ...polynomial import cost_matrix


def _hermite_matrices() -> tuple[np.ndarray, np.ndarray]:
    """(M^-1, K) for degree 7: c = M^-1 D with D = (p, dp, d2p, d3p) (tau derivatives) at
    tau = 0 and at tau = 1, and c^T Q_4 c = D^T K D.  M is a constant 8 x 8 matrix."""
    m = np.zeros((N_COEF, N_COEF))
    for r in range(4):
        m[r, r] = falling(r, r)
        m[4 + r, :] = [falling(j, r) for j in range(N_COEF)]
    m_inv = np.linalg.solve(m, np.eye(N_COEF))  # constant 8 x 8, not the problem size
    return m_inv, m_inv.T @ cost_matrix(4) @ m_inv


_HERMITE_INV, _HERMITE_COST = (np.ascontiguousarray(a) for a in _hermite_matrices())
_F0, _F1, _POS = [1, 2, 3], [5, 6, 7], [0, 4]  # rows of D: start / end (v, a, j), positions
_K00, _K11, _K01, _K0P, _K1P = (np.ascontiguousarray(_HERMITE_COST[np.ix_(r, c)])
                                for r, c in ((_F0, _F0), (_F1, _F1), (_F0, _F1), (_F0, _POS),
                                             (_F1, _POS)))
_BAND_U = 5  # bandwidth of a 3 x 3 block-tridiagonal matrix


def solve_coefficients_banded(points: np.ndarray, durations: np.ndarray) -> np.ndarray:
    """Exact minimum-snap coefficients by eliminating the equality constraints.

    Every segment is the Hermite septic of its end derivatives (p, v, a, j), so fixing
    the positions and the zero end derivatives leaves the velocity, acceleration and
    jerk at the S-1 interior knots as the free unknowns (continuity then holds by
    construction).  The snap cost is a block-tridiagonal (3 x 3 blocks) positive
    definite quadratic in them; it is Jacobi-equilibrated and solved with a banded
    Cholesky in O(S) (compiled, :func:`_banded_kernel`).  Same optimum as the KKT / OSQP
    solves (the tests compare them); used for the cheap re-solves of the time
    refinement (:func:`refine_segment_times`).

    Args: points (S+1, 2) metres without consecutive duplicates; durations (S,) s > 0.
    Returns (S, 8, 2) tau-coefficients.  Raises :class:`MinSnapError` on failure.
    """
    return solve_prepared(prepare_points(points), durations)


def prepare_points(points: np.ndarray) -> tuple:
    """The duration-independent part of :func:`solve_coefficients_banded` for one set of
    control points (the time refinement re-solves the same points several times):
    (points (S+1, 2), origin (2,), points - origin as C-contiguous float64).  Raises
    ``ValueError`` for non-finite points (:func:`~biastar_ms_ros.planning.polyline.as_points`)."""
    pts = as_points(points)
    origin = pts[0]
    return pts, origin, np.ascontiguousarray(pts - origin, dtype=np.float64)


def solve_prepared(prep: tuple, durations: np.ndarray) -> np.ndarray:
    """:func:`solve_coefficients_banded` for ``prep`` = :func:`prepare_points` of the points.
    Validates the durations (finite, > 0, one per segment) before the compiled kernel."""
    pts, origin, p = prep
    t = np.ascontiguousarray(durations, dtype=np.float64).reshape(-1)
    s = t.shape[0]
    if pts.shape[0] != s + 1 or s < 1:
        raise MinSnapError("need len(points) == len(durations) + 1 >= 2")
    if not (t > 0).all() or not np.isfinite(t).all():
        raise MinSnapError("durations must be finite and > 0")
    c = np.empty((s, N_COEF, 2))
    info = _banded_kernel(p, t, _K00, _K11, _K01, _K0P, _K1P, _HERMITE_INV, c)
    if info > 0:
        raise MinSnapError(f"banded solve failed: {info}th leading minor not positive definite")
    c[:, 0, :] += origin
    if not np.isfinite(c).all():
        raise MinSnapError("banded solve produced non-finite values")
    return c


@njit(cache=True, nogil=True)
def _band_entry(diag, coup, i, j):
    """H[i, j] (j <= i <= j + 5) of the block-tridiagonal H: diagonal blocks ``diag``
    (K, 3, 3), coupling blocks ``coup`` (K - 1, 3, 3) = H[block k, block k + 1]."""
    bi, a = i // 3, i % 3
    bj, b = j // 3, j % 3
    if bi == bj:
        return diag[bi, a, b]
    if bi == bj + 1:
        return coup[bj, b, a]  # H[i, j] = H[j, i], j in block bi - 1
    return 0.0


@njit(cache=True, nogil=True)
def _banded_kernel(p, t, k00, k11, k01, k0p, k1p, hinv, out):
    """Minimum snap coefficients by elimination (see :func:`solve_coefficients_banded`).

    Contract (checked by :func:`solve_prepared`): p (S+1, 2) control points minus
    the first one, t (S,) finite durations > 0 (seconds), both C-contiguous float64; the
    Hermite tables of this module (``k0p``, ``k1p``: rows summing to 0, used through their
    second column on segment vectors); out (S, 8, 2) receives the tau-coefficients
    (relative to the first point).  Returns 0, or i > 0 when the i-th leading minor of the
    equilibrated system is not positive definite (``out`` undefined then)."""
    s = t.shape[0]
    mean = 0.0
    for i in range(s):
        mean += t[i]
    mean /= s
    sc = np.empty((s, 3))  # tn, tn^2, tn^3 per segment
    w = np.empty(s)  # tn^-7
    for i in range(s):
        tn = t[i] / mean
        sc[i, 0] = tn
        sc[i, 1] = tn * tn
        sc[i, 2] = tn * tn * tn
        w[i] = 1.0 / (sc[i, 2] * sc[i, 2] * tn)
    x = np.zeros((s + 1, 3, 2))  # (v, a, j) per knot in normalised time; the ends stay 0
    if s > 1:
        kn = s - 1  # free knots 1..S-1 -> block k = knot k + 1
        n = 3 * kn
        diag = np.empty((kn, 3, 3))
        coup = np.empty((max(kn - 1, 1), 3, 3))
        rhs = np.empty((n, 2))
        for k in range(kn):
            e, f = k, k + 1  # segment ending at the knot, segment starting at it
            for a in range(3):
                for b in range(3):
                    diag[k, a, b] = (w[e] * sc[e, a] * sc[e, b] * k11[a, b]
                                     + w[f] * sc[f, a] * sc[f, b] * k00[a, b])
                    if k < kn - 1:
                        coup[k, a, b] = w[f] * sc[f, a] * sc[f, b] * k01[a, b]
                for ax in range(2):  # by segment vectors: K0P, K1P rows sum to 0 (translation)
                    g = (w[e] * sc[e, a] * k1p[a, 1] * (p[e + 1, ax] - p[e, ax])
                         + w[f] * sc[f, a] * k0p[a, 1] * (p[f + 1, ax] - p[f, ax]))
                    rhs[3 * k + a, ax] = -g
        scale = np.empty(n)
        for i in range(n):
            scale[i] = 1.0 / math.sqrt(diag[i // 3, i % 3, i % 3])
        band = 5
        low = np.zeros((n, band + 1))  # low[i, d] = L[i, i - d] of the Cholesky factor
        for i in range(n):
            for j in range(max(0, i - band), i + 1):
                acc = _band_entry(diag, coup, i, j) * scale[i] * scale[j]
                for q in range(max(0, i - band), j):
                    acc -= low[i, i - q] * low[j, j - q]
                if i == j:
                    if not acc > 0.0:
                        return i + 1
                    low[i, 0] = math.sqrt(acc)
                else:
                    low[i, i - j] = acc / low[j, 0]
        y = np.empty((n, 2))
        for ax in range(2):
            for i in range(n):  # L y = scale * rhs
                acc = rhs[i, ax] * scale[i]
                for q in range(max(0, i - band), i):
                    acc -= low[i, i - q] * y[q, ax]
                y[i, ax] = acc / low[i, 0]
            for i in range(n - 1, -1, -1):  # L^T z = y
                acc = y[i, ax]
                for q in range(i + 1, min(n, i + band + 1)):
                    acc -= low[q, q - i] * y[q, ax]
                y[i, ax] = acc / low[i, 0]
            for i in range(n):
                x[i // 3 + 1, i % 3, ax] = y[i, ax] * scale[i]
    d = np.empty(8)
    for i in range(s):
        for ax in range(2):
            # the septic of the segment relative to its start point (exact shift: only c_0
            # changes), so no coefficient is a difference of two large absolute positions
            d[0] = 0.0
            d[4] = p[i + 1, ax] - p[i, ax]
            for a in range(3):
                d[1 + a] = sc[i, a] * x[i, a, ax]
                d[5 + a] = sc[i, a] * x[i + 1, a, ax]
            for r in range(8):
                acc = 0.0
                for q in range(8):
                    acc += hinv[r, q] * d[q]
                out[i, r, ax] = acc
            out[i, 0, ax] += p[i, ax]
    return 0
