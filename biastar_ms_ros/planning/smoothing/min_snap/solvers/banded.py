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
# Read-only: they are constants, and the refinement kernels (timing_kernels.py) see them as
# frozen read-only globals, so a Python call of _banded_kernel with these same arrays has the
# same numba signature as those kernels' call and no plan compiles a second one.
for _table in (_HERMITE_INV, _HERMITE_COST, _K00, _K11, _K01, _K0P, _K1P):
    _table.flags.writeable = False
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


@njit(cache=True, nogil=True, error_model="numpy")
def _banded_kernel(p, t, k00, k11, k01, k0p, k1p, hinv, out):
    """Minimum snap coefficients by elimination (see :func:`solve_coefficients_banded`).

    Contract (checked by :func:`solve_prepared`): p (S+1, 2) control points minus
    the first one, t (S,) finite durations > 0 (seconds), both C-contiguous float64; the
    Hermite tables of this module (``k0p``, ``k1p``: rows summing to 0, used through their
    second column on segment vectors); out (S, 8, 2) receives the tau-coefficients
    (relative to the first point).  Returns 0, or i > 0 when the i-th leading minor of the
    equilibrated system is not positive definite (``out`` undefined then).  Divisions are
    IEEE (``error_model='numpy'``): durations so far apart that tn^7 under- or overflows
    give inf / NaN, i.e. a failed minor or non-finite coefficients, which the callers
    reject (with numba's default model it raised ``ZeroDivisionError`` there, or not,
    depending on which caller compiled it first: a callee keeps its first caller's model).

    The system is built block by block straight into its band (``hb[i, d]`` = the
    equilibrated H[i, i - d]); the Cholesky rows and the two substitutions are written out
    for the full band (rows >= 5) with both axes in one pass, each sum in the order of
    the generic loop (q ascending), so the values do not depend on that layout."""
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
        band = _BAND_U
        diag = np.empty((3, 3))  # H[block k, block k]
        coup = np.empty((3, 3))  # H[block k - 1, block k]
        hb = np.zeros((n, band + 1))  # hb[i, d] = H[i, i - d] * scale[i] * scale[i - d]
        rhs = np.empty((n, 2))
        scale = np.empty(n)  # Jacobi equilibration: 1 / sqrt(H[i, i])
        for k in range(kn):
            e, f = k, k + 1  # segment ending at the knot, segment starting at it
            for a in range(3):
                for b in range(3):
                    diag[a, b] = (w[e] * sc[e, a] * sc[e, b] * k11[a, b]
                                  + w[f] * sc[f, a] * sc[f, b] * k00[a, b])
                for ax in range(2):  # by segment vectors: K0P, K1P rows sum to 0 (translation)
                    g = (w[e] * sc[e, a] * k1p[a, 1] * (p[e + 1, ax] - p[e, ax])
                         + w[f] * sc[f, a] * k0p[a, 1] * (p[f + 1, ax] - p[f, ax]))
                    rhs[3 * k + a, ax] = -g
            for a in range(3):
                scale[3 * k + a] = 1.0 / math.sqrt(diag[a, a])
            for a in range(3):
                i = 3 * k + a
                for b in range(a + 1):  # this block, columns <= i
                    hb[i, a - b] = diag[a, b] * scale[i] * scale[3 * k + b]
                if k > 0:  # the previous block: H[i, j] = H[j, i] = coup[b, a]
                    for b in range(3):
                        j = 3 * (k - 1) + b
                        if i - j <= band:
                            hb[i, i - j] = coup[b, a] * scale[i] * scale[j]
            if k < kn - 1:
                for a in range(3):
                    for b in range(3):
                        coup[a, b] = w[f] * sc[f, a] * sc[f, b] * k01[a, b]
        low = np.zeros((n, band + 1))  # low[i, d] = L[i, i - d] of the Cholesky factor
        for i in range(min(n, band)):  # the first rows: a partial band
            for j in range(i + 1):
                acc = hb[i, i - j]
                for q in range(j):
                    acc -= low[i, i - q] * low[j, j - q]
                if i == j:
                    if not acc > 0.0:
                        return i + 1
                    low[i, 0] = math.sqrt(acc)
                else:
                    low[i, i - j] = acc / low[j, 0]
        for i in range(band, n):  # the full band (band = 5), q = i - 5 .. j - 1 in order
            l5 = hb[i, 5] / low[i - 5, 0]
            l4 = (hb[i, 4] - l5 * low[i - 4, 1]) / low[i - 4, 0]
            l3 = (hb[i, 3] - l5 * low[i - 3, 2] - l4 * low[i - 3, 1]) / low[i - 3, 0]
            l2 = (hb[i, 2] - l5 * low[i - 2, 3] - l4 * low[i - 2, 2]
                  - l3 * low[i - 2, 1]) / low[i - 2, 0]
            l1 = (hb[i, 1] - l5 * low[i - 1, 4] - l4 * low[i - 1, 3] - l3 * low[i - 1, 2]
                  - l2 * low[i - 1, 1]) / low[i - 1, 0]
            acc = hb[i, 0] - l5 * l5 - l4 * l4 - l3 * l3 - l2 * l2 - l1 * l1
            if not acc > 0.0:
                return i + 1
            low[i, 0] = math.sqrt(acc)
            low[i, 1] = l1
            low[i, 2] = l2
            low[i, 3] = l3
            low[i, 4] = l4
            low[i, 5] = l5
        y = np.empty((n, 2))
        for i in range(n):  # L y = scale * rhs
            acc0 = rhs[i, 0] * scale[i]
            acc1 = rhs[i, 1] * scale[i]
            if i >= band:
                acc0 = (acc0 - low[i, 5] * y[i - 5, 0] - low[i, 4] * y[i - 4, 0]
                        - low[i, 3] * y[i - 3, 0] - low[i, 2] * y[i - 2, 0]
                        - low[i, 1] * y[i - 1, 0])
                acc1 = (acc1 - low[i, 5] * y[i - 5, 1] - low[i, 4] * y[i - 4, 1]
                        - low[i, 3] * y[i - 3, 1] - low[i, 2] * y[i - 2, 1]
                        - low[i, 1] * y[i - 1, 1])
            else:
                for q in range(i):
                    acc0 -= low[i, i - q] * y[q, 0]
                    acc1 -= low[i, i - q] * y[q, 1]
            y[i, 0] = acc0 / low[i, 0]
            y[i, 1] = acc1 / low[i, 0]
        for i in range(n - 1, -1, -1):  # L^T z = y
            acc0 = y[i, 0]
            acc1 = y[i, 1]
            if i + band < n:
                acc0 = (acc0 - low[i + 1, 1] * y[i + 1, 0] - low[i + 2, 2] * y[i + 2, 0]
                        - low[i + 3, 3] * y[i + 3, 0] - low[i + 4, 4] * y[i + 4, 0]
                        - low[i + 5, 5] * y[i + 5, 0])
                acc1 = (acc1 - low[i + 1, 1] * y[i + 1, 1] - low[i + 2, 2] * y[i + 2, 1]
                        - low[i + 3, 3] * y[i + 3, 1] - low[i + 4, 4] * y[i + 4, 1]
                        - low[i + 5, 5] * y[i + 5, 1])
            else:
                for q in range(i + 1, n):
                    acc0 -= low[q, q - i] * y[q, 0]
                    acc1 -= low[q, q - i] * y[q, 1]
            y[i, 0] = acc0 / low[i, 0]
            y[i, 1] = acc1 / low[i, 0]
        for i in range(n):
            x[i // 3 + 1, i % 3, 0] = y[i, 0] * scale[i]
            x[i // 3 + 1, i % 3, 1] = y[i, 1] * scale[i]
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
                acc = 0.0  # (never -0: skipping the exact zeros of hinv changes no bit)
                for q in range(8):
                    h = hinv[r, q]
                    if h != 0.0:
                        acc += h * d[q]
                out[i, r, ax] = acc
            out[i, 0, ax] += p[i, ax]
    return 0
