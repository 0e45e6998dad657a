"""The corridor QP: minimum snap over degree-7 Bezier pieces inside boxes.

The paper's objective, the integral of squared snap (eq. 14), in the Bernstein basis: the
snap of piece i is 840 / T_i^4 sum_m Delta^4 P_{i,m} b_{m,3}(tau), so
J = sum_i 840^2 T_i^-7 (D4 P_i)^T G3 (D4 P_i) with G3 the Gram matrix of the cubic
Bernstein basis.  Constraints: C0..C3 continuity at the junctions (a junction is a
control point of both pieces), zero v, a, j at both ends, every control point inside its
box (the convex hull property keeps the curve in the box), optionally the velocity /
acceleration control points inside regular polygons inscribed in the limit circles.
Solved with OSQP through the backend's ``open_qp``, warm-started across re-solves with
new times.  Units: cells (x = column, y = row, relative to the start) and normalised times.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
import scipy.sparse as sp

from ..backend import QpBackend
from ..bernstein import ACCELERATION_GRAM_TRIU, DEGREE, N_COEF, SNAP_GRAM

#: OSQP settings of the corridor QP (over the backend's defaults).  ADMM to 1e-5 without
#: polishing: the control points keep ``margin_cells`` (0.02 cells) from the box edges, the
#: retiming refits the curve C3, and the result is checked exactly (limits) and densely
#: (collisions).
CORRIDOR_OSQP = {"eps_abs": 1e-5, "eps_rel": 1e-5, "max_iter": 8000, "polishing": False,
                 "polish_refine_iter": 10, "warm_starting": True, "verbose": False}

_GRAM_TRIU = np.triu(SNAP_GRAM)
_FULL_TRIU = np.triu(np.ones((N_COEF, N_COEF)))


def _polygon_normals(edges: int) -> np.ndarray:
    """(edges / 2, 2) unit normals of half the sides of a regular polygon inscribed in the
    unit circle (the other half are their opposites); its sides are at cos(pi / edges)."""
    k = np.arange(edges // 2)
    ang = (2.0 * k + 1.0) * math.pi / edges
    return np.column_stack((np.cos(ang), np.sin(ang)))


def _block_diagonal(blk: sp.csc_matrix, count: int) -> sp.csc_matrix:
    """``count`` copies of the square CSC block on the diagonal (what
    ``scipy.sparse.block_diag`` gives, built directly from the block's arrays)."""
    n, nnz = blk.shape[0], blk.nnz
    b = np.arange(count)
    indices = (blk.indices[None, :] + n * b[:, None]).ravel()
    indptr = np.concatenate(((blk.indptr[:-1][None, :] + nnz * b[:, None]).ravel(), [nnz * count]))
    return sp.csc_matrix((np.tile(blk.data, count), indices, indptr), shape=(n * count, n * count))


def _four(p: np.ndarray) -> np.ndarray:
    """(4, 2) control points: a (2,) point repeated (at rest) or the given (4, 2)."""
    p = np.asarray(p, dtype=float)
    return np.repeat(p.reshape(1, 2), 4, axis=0) if p.shape == (2,) else p.reshape(4, 2).copy()


class CorridorQp:
    """The corridor QP of M pieces for given normalised times; re-solved warm-started.

    Variables x = (P_x of all pieces, P_y of all pieces), 8 per piece and axis, in cells
    relative to the start; x axis along columns, y along rows.

    Args:
        lo, hi: (M, 2) per piece, the box of its control points (x, y cells, margin
            already applied).
        start, goal: (2,) the fixed end points (cells), at rest; or (4, 2) the first /
            last four control points (a given position, velocity, acceleration and jerk:
            the boundary of a window, :mod:`.solvers.windows`); goal None = a free end.
        vb, ab: the velocity / acceleration limits in cells per normalised time unit.
        backend: the QP backend (its ``open_qp``).
        junction_weight: weight of the pull of the junctions toward ``seeds`` (relative to
            the snap cost; 0 = pure minimum snap); ``seed_weights`` (M - 1,) per junction.
        velocity_edges, acceleration_edges: sides of the limit polygons (0 = no rows).
        acceleration_weight: w with the cost sum_i (snap_i + w tn_i^4 acc_i) in the
            normalised units (w = w_phys (42 / 840)^2 t_m^4 for a physical weight w_phys
            in s^4 on int |a|^2 dt next to int |snap|^2 dt, t_m the time unit).
    """

    def __init__(self, lo: np.ndarray, hi: np.ndarray, start: np.ndarray,
                 goal: Optional[np.ndarray],
                 vb: float, ab: float, backend: QpBackend, junction_weight: float = 1e-3,
                 velocity_edges: int = 0, acceleration_edges: int = 0,
                 seeds: Optional[np.ndarray] = None, seed_weights: Optional[np.ndarray] = None,
                 acceleration_weight: float = 0.0):
        m = lo.shape[0]
        self.acceleration_weight = float(acceleration_weight)
        self.junction_weight = float(junction_weight)
        self.seeds = np.zeros((max(m - 1, 0), 2)) if seeds is None else np.asarray(seeds, float)
        self.seed_weights = (np.ones(max(m - 1, 0)) if seed_weights is None
                             else np.asarray(seed_weights, dtype=float))
        self.m = m
        self.n = 2 * N_COEF * m
        self.vb, self.ab = vb, ab
        self.backend = backend
        self.nv = _polygon_normals(velocity_edges)
        self.na = _polygon_normals(acceleration_edges)
        self.cos_v = math.cos(math.pi / max(velocity_edges, 1))
        self.cos_a = math.cos(math.pi / max(acceleration_edges, 1))
        # bounds of every control point (box shrunk by the margin), ends fixed
        blo = np.repeat(lo, N_COEF, axis=0)  # (8M, 2)
        bhi = np.repeat(hi, N_COEF, axis=0)
        self.start = _four(start)
        self.goal = None if goal is None else _four(goal)
        blo[:4] = bhi[:4] = self.start
        if self.goal is not None:
            blo[-4:] = bhi[-4:] = self.goal
        self.box_lo = np.concatenate((blo[:, 0], blo[:, 1]))
        self.box_hi = np.concatenate((bhi[:, 0], bhi[:, 1]))
        self._build_structure()
        self._problem = None

    def var(self, piece: np.ndarray, k: int, axis: int) -> np.ndarray:
        return axis * N_COEF * self.m + N_COEF * piece + k

    def _build_structure(self) -> None:
        m = self.m
        rows, cols, kind = [], [], []  # kind: how the entry's value depends on the times
        vals = []
        row = 0
        ident = np.arange(self.n)
        rows.append(ident), cols.append(ident), vals.append(np.ones(self.n))
        kind.append(np.zeros(self.n, dtype=np.int64))
        row = self.n
        self.r_cont = row
        # continuity of derivative r at junction j (both axes): Delta^r at the end of
        # piece j minus (T_j / T_{j+1})^r Delta^r at the start of piece j+1
        j = np.arange(m - 1)
        self.cont_r = []
        for axis in (0, 1):
            for r in range(4):
                rr = row + np.arange(m - 1)
                for q in range(r + 1):
                    coef = (-1) ** (r - q) * math.comb(r, q)
                    rows.append(rr), cols.append(self.var(j, DEGREE - r + q, axis))
                    vals.append(np.full(m - 1, float(coef))), kind.append(np.zeros(m - 1, np.int64))
                    rows.append(rr), cols.append(self.var(j + 1, q, axis))
                    vals.append(np.full(m - 1, -float(coef))), kind.append(np.full(m - 1, r + 1))
                row += m - 1
        self.r_vel = row
        pieces = np.arange(m)
        for nrm in self.nv:
            for k in range(DEGREE):
                rr = row + pieces
                for axis in (0, 1):
                    for q, c in ((k + 1, 7.0), (k, -7.0)):
                        rows.append(rr), cols.append(self.var(pieces, q, axis))
                        vals.append(np.full(m, c * nrm[axis])), kind.append(np.zeros(m, np.int64))
                row += m
        self.r_acc = row
        for nrm in self.na:
            for k in range(DEGREE - 1):
                rr = row + pieces
                for axis in (0, 1):
                    for q, c in ((k + 2, 42.0), (k + 1, -84.0), (k, 42.0)):
                        rows.append(rr), cols.append(self.var(pieces, q, axis))
                        vals.append(np.full(m, c * nrm[axis])), kind.append(np.zeros(m, np.int64))
                row += m
        self.num_rows = row
        r = np.concatenate(rows)
        c = np.concatenate(cols)
        self._base = np.concatenate(vals)
        self._kind = np.concatenate(kind)
        # the junction of an entry of kind r + 1 (continuity rows): row - start of block
        self._junction = np.where(self._kind > 0, (r - self.r_cont) % max(m - 1, 1), 0)
        self._entry_col = c
        self._perm = np.lexsort((r, c))
        self._a_indices = r[self._perm]
        self._a_indptr = np.concatenate(([0], np.cumsum(np.bincount(c, minlength=self.n))))
        # cost: block diagonal, one Gram block per piece and axis, weight T_i^-7
        # (a diagonal entry on every variable keeps one pattern for the junction pull)
        blk = sp.csc_matrix(_GRAM_TRIU + 1e-300 * _FULL_TRIU)  # the full upper triangle
        self._p_pattern = _block_diagonal(blk, 2 * m)
        self._acc_data = np.tile(sp.csc_matrix(ACCELERATION_GRAM_TRIU + 1e-300 * _FULL_TRIU).data, 2 * m)
        self._p_piece = np.repeat(np.tile(np.arange(m), 2), blk.nnz)  # block order = column order
        jv = np.concatenate([self.var(np.arange(m - 1), DEGREE, axis) for axis in (0, 1)])
        self._junction_vars = jv
        pattern = self._p_pattern.tocoo()
        diag = pattern.row == pattern.col
        pos = np.full(self.n, -1, dtype=np.int64)
        # data index of the diagonal entry of every variable (CSC order = coo order here)
        pos[pattern.col[diag]] = np.nonzero(diag)[0]
        self._junction_diag = pos[jv]

    def _column_scale(self, tn: np.ndarray) -> np.ndarray:
        """x = scale * z: piece i's variables scaled by tn_i^3.5, so the snap cost
        tn_i^-7 P'GP is the constant z'Gz (as in :mod:`..min_snap.problem`; it keeps OSQP's
        iterations low, docs/decisions.md)."""
        return np.tile(np.repeat(tn ** 3.5, N_COEF), 2)

    def _matrices(self, tn: np.ndarray):
        cs = self._column_scale(tn)
        vals = self._base.copy()
        cont = self._kind > 0
        ratio = tn[self._junction[cont]] / tn[self._junction[cont] + 1]
        vals[cont] *= ratio ** (self._kind[cont] - 1)
        vals *= cs[self._entry_col]
        a = sp.csc_matrix((vals[self._perm], self._a_indices, self._a_indptr),
                          shape=(self.num_rows, self.n))
        p = self._p_pattern.copy()
        if self.acceleration_weight > 0.0:
            p.data += self.acceleration_weight * tn[self._p_piece] ** 4 * self._acc_data
        q = np.zeros(self.n)
        if self.junction_weight > 0 and self.m > 1:
            jv = self._junction_vars
            pull = (self.junction_weight * float(np.mean(tn ** -7.0))
                    * np.tile(self.seed_weights, 2))
            p.data[self._junction_diag] += pull * cs[jv] ** 2
            q[jv] = -pull * cs[jv] * np.concatenate((self.seeds[:, 0], self.seeds[:, 1]))
        lower = np.full(self.num_rows, -np.inf)
        upper = np.full(self.num_rows, np.inf)
        lower[:self.n], upper[:self.n] = self.box_lo, self.box_hi
        lower[self.r_cont:self.r_vel] = upper[self.r_cont:self.r_vel] = 0.0
        vmax = np.tile(self.vb * self.cos_v * tn, self.nv.shape[0] * DEGREE)
        upper[self.r_vel:self.r_acc], lower[self.r_vel:self.r_acc] = vmax, -vmax
        amax = np.tile(self.ab * self.cos_a * tn ** 2, self.na.shape[0] * (DEGREE - 1))
        upper[self.r_acc:], lower[self.r_acc:] = amax, -amax
        return p, q, a, lower, upper

    def solve(self, tn: np.ndarray) -> tuple[bool, str, Optional[np.ndarray]]:
        """Solve for normalised times ``tn`` (M,); returns (ok, status, control points
        (M, 8, 2) in cells or None)."""
        p, q, a, lower, upper = self._matrices(tn)
        if self._problem is None:
            self._problem = self.backend.open_qp(p, q, a, lower, upper, CORRIDOR_OSQP)
        else:
            self._problem.update(px=p.data, q=q, ax=a.data, lower=lower, upper=upper)
        ok, status, x = self._problem.solve()
        if not ok:
            return False, status, None
        x = x * self._column_scale(tn)
        ctrl = np.stack((x[:N_COEF * self.m].reshape(self.m, N_COEF),
                         x[N_COEF * self.m:].reshape(self.m, N_COEF)), axis=2)
        # ADMM holds the equalities to its tolerance: make the ends exactly at rest and the
        # junctions exactly continuous in position (a shift of ~1e-5 cells, inside the margin)
        ctrl[0, :4] = self.start
        if self.goal is not None:
            ctrl[-1, 4:] = self.goal
        mid = 0.5 * (ctrl[:-1, -1] + ctrl[1:, 0])
        ctrl[:-1, -1] = ctrl[1:, 0] = mid
        return True, status, ctrl

    @property
    def solves(self) -> int:
        return 0 if self._problem is None else self._problem.solves
