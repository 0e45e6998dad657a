"""The exact minimum snap solve by elimination, O(S) (the cheap re-solves).

Every segment is the Hermite septic of its end derivatives (p, v, a, j), so fixing the
positions and the zero end derivatives leaves the velocity, acceleration and jerk at the
S-1 interior knots as the free unknowns; the snap cost (eq. 14) is a block-tridiagonal
(3 x 3 blocks) positive definite quadratic in them, solved with a banded Cholesky
(LAPACK ``pbsv``).  Same optimum as the QP backends (the tests compare them).
"""

from __future__ import annotations

import functools

import numpy as np

from ..trajectory import as_points
from .polynomial import N_COEF, _falling, cost_matrix
from .qp import MinSnapError


def _hermite_matrices() -> tuple[np.ndarray, np.ndarray]:
    """(M^-1, K) for degree 7: c = M^-1 D with D = (p, dp, d2p, d3p) (tau derivatives) at
    tau = 0 and at tau = 1, and c^T Q_4 c = D^T K D.  M is a constant 8 x 8 matrix."""
    m = np.zeros((N_COEF, N_COEF))
    for r in range(4):
        m[r, r] = _falling(r, r)
        m[4 + r, :] = [_falling(j, r) for j in range(N_COEF)]
    m_inv = np.linalg.solve(m, np.eye(N_COEF))  # constant 8 x 8, not the problem size
    return m_inv, m_inv.T @ cost_matrix(4) @ m_inv


_HERMITE_INV, _HERMITE_COST = _hermite_matrices()
_F0, _F1, _POS = [1, 2, 3], [5, 6, 7], [0, 4]  # rows of D: start / end (v, a, j), positions
_K00 = _HERMITE_COST[np.ix_(_F0, _F0)]
_K11 = _HERMITE_COST[np.ix_(_F1, _F1)]
_K01 = _HERMITE_COST[np.ix_(_F0, _F1)]
_K0P = _HERMITE_COST[np.ix_(_F0, _POS)]
_K1P = _HERMITE_COST[np.ix_(_F1, _POS)]
_BAND_U = 5  # upper bandwidth of a 3 x 3 block-tridiagonal matrix
_TRIU3 = np.triu_indices(3)
_FULL3 = tuple(a.ravel() for a in np.meshgrid(np.arange(3), np.arange(3), indexing="ij"))


@functools.lru_cache(maxsize=64)
def _banded_structure(num_segments: int):
    """Index tables of :func:`solve_coefficients_banded` for S >= 2 segments (read-only).

    Returns (flat positions in the (u + 1, n) upper-form band of the diagonal-block
    entries then the coupling-block entries, their flat indices in a 3 x 3 block, the
    row of H each band entry belongs to clipped at 0, and whether that row exists).
    """
    s = int(num_segments)
    u = _BAND_U
    n_free = 3 * (s - 1)
    base = 3 * np.arange(s - 1)
    rr, cc = _TRIU3
    rows = [(u + rr - cc)[None, :].repeat(s - 1, axis=0).ravel()]
    cols = [(base[:, None] + cc[None, :]).ravel()]
    src_diag = 3 * rr + cc
    rr, cc = _FULL3
    src_off = 3 * rr + cc
    if s > 2:  # coupling of knot k (start of segment k) and knot k+1 (its end)
        rows.append((u + rr - cc - 3)[None, :].repeat(s - 2, axis=0).ravel())
        cols.append((base[:-1, None] + 3 + cc[None, :]).ravel())
    flat = np.concatenate(rows) * n_free + np.concatenate(cols)
    band_rows = np.arange(n_free)[None, :] - (u - np.arange(u + 1))[:, None]  # row of ab[d, j]
    valid = band_rows >= 0
    band_rows = np.clip(band_rows, 0, None)
    out = (flat, src_diag, src_off, band_rows, valid)
    for arr in out:
        arr.setflags(write=False)
    return out


@functools.lru_cache(maxsize=1)
def _lapack_pbsv():
    from scipy.linalg import lapack

    return lapack.dpbsv


_POWERS_123 = np.arange(1, 4)[None, :]


def solve_coefficients_banded(points: np.ndarray, durations: np.ndarray) -> np.ndarray:
    """Exact minimum-snap coefficients by eliminating the equality constraints.

    Every segment is the Hermite septic of its end derivatives (p, v, a, j), so fixing
    the positions and the zero end derivatives leaves the velocity, acceleration and
    jerk at the S-1 interior knots as the free unknowns (continuity then holds by
    construction).  The snap cost is a block-tridiagonal (3 x 3 blocks) positive
    definite quadratic in them; it is Jacobi-equilibrated and solved with a banded
    Cholesky (``scipy.linalg.solveh_banded``) in O(S).  Same optimum as the KKT / OSQP
    solves (the tests compare them); used for the cheap re-solves of the time
    refinement (:func:`refine_segment_times`).

    Args: points (S+1, 2) metres without consecutive duplicates; durations (S,) s > 0.
    Returns (S, 8, 2) tau-coefficients.  Raises :class:`MinSnapError` on failure.
    """
    return _solve_banded_prepared(_banded_points(points), durations)


def _banded_points(points: np.ndarray) -> tuple:
    """The duration-independent part of :func:`solve_coefficients_banded` for one set of
    control points (the time refinement re-solves the same points several times):
    (points, origin, points - origin, K1P @ (P_i, P_i+1) of segments 0..S-2,
    K0P @ (P_i, P_i+1) of segments 1..S-1, Hermite data template with the positions)."""
    pts = as_points(points)
    origin = pts[0]
    p = pts - origin
    pp = np.stack((p[:-1], p[1:]), axis=1)  # (S, 2 positions, 2 axes)
    d = np.zeros((pts.shape[0] - 1, N_COEF, 2))
    d[:, 0] = p[:-1]
    d[:, 4] = p[1:]
    return pts, origin, p, np.matmul(_K1P, pp[:-1]), np.matmul(_K0P, pp[1:]), d


def _solve_banded_prepared(prep: tuple, durations: np.ndarray) -> np.ndarray:
    pts, origin, p, k1p, k0p, d_template = prep
    t = np.asarray(durations, dtype=float).reshape(-1)
    s = t.shape[0]
    if pts.shape[0] != s + 1 or s < 1:
        raise MinSnapError("need len(points) == len(durations) + 1 >= 2")
    if not (t > 0).all() or not np.isfinite(t).all():
        raise MinSnapError("durations must be finite and > 0")
    tn = t / t.mean()
    sc = tn[:, None] ** _POWERS_123  # (S, 3): tn, tn^2, tn^3
    w = tn ** -7.0
    x = np.zeros((s + 1, 3, 2))  # (v, a, j) per knot in normalised time, ends stay 0
    if s > 1:
        n_free = 3 * (s - 1)
        # per-segment blocks w * diag(sc) K diag(sc) in the (v, a, j) of its two knots
        wsc = w[:, None, None] * sc[:, :, None]  # (S, 3, 1)
        outer = wsc * sc[:, None, :]  # (S, 3, 3)
        # knot k = 1..S-1 collects the end of segment k-1 and the start of segment k
        diag = outer[:-1] * _K11 + outer[1:] * _K00
        grad = (wsc[:-1] * k1p + wsc[1:] * k0p).reshape(n_free, 2)
        scale = 1.0 / np.sqrt(diag.reshape(s - 1, 9)[:, ::4].reshape(-1))  # the diagonals
        flat, src_diag, src_off, band_rows, valid = _banded_structure(s)
        ab = np.zeros((_BAND_U + 1, n_free))  # upper form: ab[u + i - j, j] = H[i, j], i <= j
        vals = diag.reshape(s - 1, 9)[:, src_diag].ravel()
        if s > 2:  # coupling of knot k (start of segment k) and knot k+1 (its end)
            vals = np.concatenate((vals, (outer[1:-1] * _K01).reshape(s - 2, 9)[:, src_off].ravel()))
        ab.reshape(-1)[flat] = vals
        ab *= scale[None, :] * np.where(valid, scale[band_rows], 0.0)
        # LAPACK pbsv directly: what scipy.linalg.solveh_banded(lower=False) calls for
        # a band of more than two rows, without its per-call validation
        _, sol, info = _lapack_pbsv()(ab, -grad * scale[:, None], lower=0)
        if info > 0:
            raise MinSnapError(f"banded solve failed: {info}th leading minor not positive definite")
        if info < 0:
            raise MinSnapError(f"banded solve failed: illegal value in {-info}th argument of pbsv")
        x[1:-1] = (sol * scale[:, None]).reshape(s - 1, 3, 2)
    d = d_template.copy()
    sc3 = sc[:, :, None]
    d[:, 1:4] = sc3 * x[:-1]
    d[:, 5:8] = sc3 * x[1:]
    c = np.matmul(_HERMITE_INV, d)
    c[:, 0, :] += origin
    if not np.isfinite(c).all():
        raise MinSnapError("banded solve produced non-finite values")
    return c
