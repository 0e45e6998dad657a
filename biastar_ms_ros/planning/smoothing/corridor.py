"""Corridor minimum snap: Bezier pieces whose control points stay inside free boxes.

The safe corridor formulation (Gao, Wu, Lin, Shen 2018; Liu et al. 2017; MINCO / GCOPTER,
Wang et al. 2022), on the inflated grid:

1. Corridor (:mod:`.corridor_boxes`): axis-aligned boxes of free cells along the critical
   polyline, consecutive boxes sharing at least one cell.  Boxes are split along long
   stretches into pieces of at most ``piece_length_m`` (several pieces may share a box).
2. QP: one degree-7 Bezier piece per box, control points P_{i,0..7} (both axes); the
   paper's objective, the integral of squared snap (eq. 14), here in the Bernstein basis:
   snap of piece i is 840 / T_i^4 sum_m Delta^4 P_{i,m} b_{m,3}(tau), so
   J = sum_i 840^2 T_i^-7 (D4 P_i)^T G3 (D4 P_i) with G3 the Gram matrix of the cubic
   Bernstein basis.  Constraints: C0..C3 continuity at the junctions, which are free
   inside the intersection of their two boxes (a junction is a control point of both
   pieces); zero v, a, j at both ends (P_0 = P_1 = P_2 = P_3 = start, likewise the goal);
   every control point inside its box shrunk by ``margin_cells`` (the convex hull property
   keeps the whole curve in the box, so the curve is collision free by construction).
3. Limits by construction: the velocity control points 7 (P_{k+1} - P_k) / T and the
   acceleration control points 42 Delta^2 P_k / T^2 lie inside regular polygons inscribed
   in the limit circles (linear inequalities; the hodograph's convex hull then bounds
   |v| and |a|).  The exact maxima are then computed (real roots) and the times scaled
   by one factor so one limit is active.
4. Times: a trapezoidal profile over the piece polyline with cornering speeds
   (:func:`~.time_allocation.allocate_segment_times`), then ``refine_iterations`` ratio
   steps: each piece's time is multiplied by its use of the limits (hull maxima over the
   limits, <= 1), re-solved warm-started, kept while the total time drops.  An infeasible
   QP gets 1.5 x the times, up to ``max_infeasible_retries`` times.

Units: the QP works in cells of the grid frame (x along columns, y along rows, relative
to the start) and normalised times; the returned polynomial is in metres in the map frame
and seconds.  Failures raise :class:`CorridorFailure` with the reason (the registry falls
back to minimum snap and counts it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
import scipy.sparse as sp

from ..grid import cell_path_length
from ..trajectory import Limits
from .corridor_boxes import CorridorError, corridor_boxes
from .osqp_backend import QpBackend, default_backend
from .polynomial import DEGREE, N_COEF, PiecewisePolynomial, _bernstein_matrix
from .qp import MinSnapError
from .time_allocation import (allocate_segment_times, limit_neighbour_ratio, limit_time_scale,
                              profile_segment_times, segment_limit_factors)

#: Most Bezier pieces of one corridor problem (16 variables each); longer paths get longer
#: pieces (see :func:`_piece_polyline`).
MAX_PIECES = 400
#: Most boxes of one corridor (after merging); more -> :class:`CorridorFailure`.
MAX_BOXES = 200

#: OSQP settings of the corridor QP (over the backend's defaults).
CORRIDOR_OSQP = {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 8000, "polishing": True,
                 "polish_refine_iter": 10, "warm_starting": True, "verbose": False}


class CorridorFailure(RuntimeError):
    """The corridor smoother could not produce a trajectory (the message says why)."""


@dataclass(frozen=True)
class CorridorOptions:
    """Settings of the corridor smoother (units in the names).

    Attributes:
        max_growth_cells: how far a box may grow past its seed per side (cells).
        margin_cells: control points stay this far inside the boxes (cells; > 0 keeps
            solver round-off from touching a blocked cell).
        piece_length_m: longest Bezier piece along the polyline (metres); 'auto' =
            max(v_max^2 / a_max, 4 cells, path length / MAX_PIECES).
        velocity_edges, acceleration_edges: sides of the regular polygons inscribed in
            the velocity / acceleration limit circles (even, >= 4; 0 = no such rows: the
            limits are then held by the exact check and time scaling alone).
        junction_weight: weight of the pull of every junction toward its point on the
            polyline (relative to the snap cost; keeps the pieces' progress even so the
            curve cruises instead of one rest-to-rest swing; 0 = pure minimum snap).
        intersection_weight: the same pull (times junction_weight) toward the centre of the
            intersection of two boxes for the junctions between boxes.
        time_allocation: 'path' = one rest-to-rest trapezoid over the whole piece polyline
            (the boxes let the curve round the corners, so no slowing down is planned at
            them; the refinement stretches what the limits need), or 'profile' (cornering
            speeds at the vertices, :func:`~.time_allocation.allocate_segment_times`).
        refine_iterations: time refinement steps after the first feasible solve.
        max_infeasible_retries: times the QP may be re-solved with 1.5 x longer times.
    """

    max_growth_cells: int = 16
    margin_cells: float = 0.02
    piece_length_m: object = "auto"
    velocity_edges: int = 0
    acceleration_edges: int = 0
    junction_weight: float = 1e-3
    intersection_weight: float = 0.0
    time_allocation: str = "path"
    refine_iterations: int = 3
    max_infeasible_retries: int = 3


@dataclass
class Corridor:
    """The boxes of one plan, in cells of the grid frame.

    Attributes:
        boxes: (B, 4) inclusive cell ranges (r0, r1, c0, c1).
        piece_box: (M,) the box of every Bezier piece.
        path_rc: (M + 1, 2) the polyline the pieces follow (row_f, col_f), start to goal.
    """

    boxes: np.ndarray
    piece_box: np.ndarray
    path_rc: np.ndarray

    def world_rectangles(self, grid) -> list[np.ndarray]:
        """The boxes as (4, 2) world corner polygons (metres, map frame), for figures."""
        out = []
        for r0, r1, c0, c1 in self.boxes:
            rc = np.array([[r0, c0], [r0, c1 + 1], [r1 + 1, c1 + 1], [r1 + 1, c0]], dtype=float)
            out.append(grid.grid_to_world(rc))
        return out


@dataclass
class CorridorResult:
    """A corridor trajectory: the polynomial (world frame), its corridor and the QP work."""

    polynomial: PiecewisePolynomial
    corridor: Corridor
    solves: int
    refine_accepted: int
    time_scale: float
    message: str


# ------------------------------------------------------------------------------ constants
def _bezier_snap_gram() -> np.ndarray:
    """(8, 8) matrix G with P^T G P = int_0^1 |d^4 B / dtau^4|^2 dtau / 840^2 for one axis
    of a degree-7 Bezier curve with control points P (8,)."""
    d4 = np.zeros((4, N_COEF))
    for m in range(4):
        for q in range(5):
            d4[m, m + q] = (-1) ** (4 - q) * math.comb(4, q)
    g3 = np.array([[math.comb(3, j) * math.comb(3, k) / (math.comb(6, j + k) * 7.0)
                    for k in range(4)] for j in range(4)])
    return d4.T @ g3 @ d4


_GRAM = _bezier_snap_gram()
_GRAM = _GRAM / np.abs(_GRAM).max()
_GRAM_TRIU = np.triu(_GRAM)
#: Bezier control points -> ascending power-basis coefficients (degree 7).
_B2P = np.linalg.inv(_bernstein_matrix(DEGREE))


def _polygon_normals(edges: int) -> np.ndarray:
    """(edges / 2, 2) unit normals of half the sides of a regular polygon inscribed in the
    unit circle (the other half are their opposites); its sides are at cos(pi / edges)."""
    k = np.arange(edges // 2)
    ang = (2.0 * k + 1.0) * math.pi / edges
    return np.column_stack((np.cos(ang), np.sin(ang)))


# ------------------------------------------------------------------------------ pieces
def merge_boxes(boxes: np.ndarray) -> np.ndarray:
    """Drop every box whose neighbours already overlap (by at least one cell): the chain
    stays connected from the first box to the last, with fewer, larger boxes."""
    out: list[np.ndarray] = []
    for b in np.asarray(boxes):
        while len(out) >= 2 and _overlap(out[-2], b):
            out.pop()
        out.append(b)
    return np.array(out, dtype=np.int64).reshape(-1, 4)


def _overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two inclusive cell ranges share at least one cell."""
    return max(a[0], b[0]) <= min(a[1], b[1]) and max(a[2], b[2]) <= min(a[3], b[3])


def _box_junctions(boxes: np.ndarray, goal_rc: np.ndarray) -> np.ndarray:
    """(B, 2) points (row_f, col_f): the centre of the intersection of boxes i and i+1, and
    the goal last; the segment from each to the next lies in one box (boxes are convex)."""
    a, b = boxes[:-1], boxes[1:]
    r = 0.5 * (np.maximum(a[:, 0], b[:, 0]) + np.minimum(a[:, 1], b[:, 1]) + 1)
    c = 0.5 * (np.maximum(a[:, 2], b[:, 2]) + np.minimum(a[:, 3], b[:, 3]) + 1)
    return np.vstack((np.column_stack((r, c)), np.asarray(goal_rc, dtype=float)[None, :]))


def _piece_polyline(joints_rc: np.ndarray, start_rc: np.ndarray, box_of_joint: np.ndarray,
                    piece_cells: float) -> tuple[np.ndarray, np.ndarray]:
    """Split the box stretches (start -> joints[0] -> joints[1] ...) into pieces no longer
    than ``piece_cells``; returns (path (M + 1, 2) cells, box index (M,))."""
    pts = np.vstack((start_rc[None, :], joints_rc))
    seg = np.diff(pts, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    n = np.maximum(1, np.ceil(length / piece_cells - 1e-9)).astype(np.int64)
    idx = np.repeat(np.arange(seg.shape[0]), n)
    starts = np.concatenate(([0], np.cumsum(n)[:-1]))
    frac = (np.arange(idx.shape[0]) - starts[idx]) / n[idx]
    path = np.vstack((pts[idx] + frac[:, None] * seg[idx], pts[-1:]))
    path[starts] = pts[:-1]
    return path, box_of_joint[idx]


def _drop_empty_pieces(path: np.ndarray, piece_box: np.ndarray, eps: float):
    """Merge pieces of (almost) zero length into their neighbour (a joint at a vertex)."""
    seg = np.hypot(*np.diff(path, axis=0).T)
    keep = seg > eps
    if keep.all():
        return path, piece_box
    if not keep.any():
        return path[[0, -1]], piece_box[:1]
    pts = [path[0]]
    boxes = []
    for i in np.nonzero(keep)[0]:
        pts.append(path[i + 1])
        boxes.append(piece_box[i])
    pts[-1] = path[-1]
    return np.array(pts), np.array(boxes, dtype=np.int64)


def path_trapezoid_times(points: np.ndarray, limits: Limits) -> np.ndarray:
    """Durations (s) of the segments of a polyline (K, 2) metres under ONE rest-to-rest
    trapezoidal speed profile over its whole length (no stops or slow-downs at vertices)."""
    seg = np.hypot(*np.diff(points, axis=0).T)
    s = np.concatenate(([0.0], np.cumsum(seg)))
    total = s[-1]
    a, v = limits.max_acceleration, limits.max_velocity
    speed = np.minimum(v, np.sqrt(2.0 * a * np.minimum(s, total - s)))
    return np.maximum(profile_segment_times(seg, speed, limits), 1e-9)


# ------------------------------------------------------------------------------ the QP
class _CorridorQp:
    """The corridor QP of M pieces for given normalised times; re-solved warm-started.

    Variables x = (P_x of all pieces, P_y of all pieces), 8 per piece and axis, in cells
    relative to the start; x axis along columns, y along rows.
    """

    def __init__(self, lo: np.ndarray, hi: np.ndarray, start: np.ndarray, goal: np.ndarray,
                 vb: float, ab: float, opts: CorridorOptions, backend: QpBackend,
                 seeds: Optional[np.ndarray] = None, seed_weights: Optional[np.ndarray] = None):
        m = lo.shape[0]
        self.junction_weight = float(opts.junction_weight)
        self.seeds = np.zeros((max(m - 1, 0), 2)) if seeds is None else np.asarray(seeds, float)
        self.seed_weights = (np.ones(max(m - 1, 0)) if seed_weights is None
                             else np.asarray(seed_weights, dtype=float))
        self.m = m
        self.n = 2 * N_COEF * m
        self.vb, self.ab = vb, ab
        self.backend = backend
        self.nv = _polygon_normals(opts.velocity_edges)
        self.na = _polygon_normals(opts.acceleration_edges)
        self.cos_v = math.cos(math.pi / max(opts.velocity_edges, 1))
        self.cos_a = math.cos(math.pi / max(opts.acceleration_edges, 1))
        # bounds of every control point (box shrunk by the margin), ends fixed
        blo = np.repeat(lo, N_COEF, axis=0)  # (8M, 2)
        bhi = np.repeat(hi, N_COEF, axis=0)
        for axis in (0, 1):
            blo[:4, axis] = bhi[:4, axis] = start[axis]
            blo[-4:, axis] = bhi[-4:, axis] = goal[axis]
        self.start, self.goal = np.asarray(start, float), np.asarray(goal, float)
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
        blk = sp.csc_matrix(_GRAM_TRIU + 1e-300 * np.eye(N_COEF))
        self._p_pattern = sp.block_diag([blk] * (2 * m), format="csc")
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
        tn_i^-7 P'GP is the constant z'Gz (as in :mod:`.qp`; OSQP needed 10x the
        iterations on the unscaled weights)."""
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
        ctrl[-1, 4:] = self.goal
        mid = 0.5 * (ctrl[:-1, -1] + ctrl[1:, 0])
        ctrl[:-1, -1] = ctrl[1:, 0] = mid
        return True, status, ctrl

    @property
    def solves(self) -> int:
        return 0 if self._problem is None else self._problem.solves


# ------------------------------------------------------------------------------ smoother
def corridor_trajectory(points_world: np.ndarray, inflated, limits: Limits,
                        options: CorridorOptions = CorridorOptions(),
                        backend: Optional[QpBackend] = None,
                        should_stop: Optional[Callable[[], bool]] = None) -> CorridorResult:
    """The corridor minimum snap trajectory along a free polyline.

    Args:
        points_world: (K >= 2, 2) polyline (metres, map frame), e.g. the critical nodes;
            free under the supercover rule on ``inflated.blocked``.
        inflated: the :class:`~biastar_ms_ros.planning.grid.InflatedGrid` the polyline is
            free in.
        limits: kinematic limits (m/s, m/s^2).
        options: :class:`CorridorOptions`; backend: the QP backend (None: the default).
        should_stop: polled between solves; True raises :class:`CorridorFailure` ('stopped').

    Returns a :class:`CorridorResult` whose polynomial is in metres (map frame) and seconds.
    Raises :class:`CorridorFailure` with the reason (corridor, infeasible QP, solver).
    """
    limits.validate()
    backend = backend or default_backend()
    grid = inflated.grid
    res = float(grid.resolution)
    rc = grid.world_to_grid(np.asarray(points_world, dtype=float))
    try:
        boxes, joints, _owner = corridor_boxes(inflated.blocked, rc, options.max_growth_cells)
    except CorridorError as exc:
        raise CorridorFailure(f"no corridor: {exc}") from exc
    boxes = merge_boxes(boxes)
    if boxes.shape[0] > MAX_BOXES:
        raise CorridorFailure(f"the corridor has {boxes.shape[0]} boxes, more than {MAX_BOXES} "
                              "for one QP (a long winding path)")
    joints = _box_junctions(boxes, rc[-1])
    total_cells = cell_path_length(np.vstack((rc[:1], joints)))
    piece_m = options.piece_length_m
    if piece_m == "auto":
        piece_m = max(limits.max_velocity ** 2 / limits.max_acceleration, 4.0 * res)
    piece_cells = max(float(piece_m) / res, total_cells / MAX_PIECES, 1e-9)
    path, piece_box = _piece_polyline(joints, rc[0], np.arange(boxes.shape[0]), piece_cells)
    path, piece_box = _drop_empty_pieces(path, piece_box, 1e-6)
    corridor = Corridor(boxes=boxes, piece_box=piece_box, path_rc=path)
    m = piece_box.shape[0]
    # QP coordinates: x = column, y = row (the grid frame), cells relative to the start
    origin = path[0, ::-1].copy()
    b = boxes[piece_box]
    mg = float(options.margin_cells)
    lo = np.column_stack((b[:, 2] + mg, b[:, 0] + mg)) - origin
    hi = np.column_stack((b[:, 3] + 1 - mg, b[:, 1] + 1 - mg)) - origin
    start = path[0, ::-1] - origin
    goal = path[-1, ::-1] - origin
    if options.time_allocation == "path":
        t = limit_neighbour_ratio(path_trapezoid_times(path * res, limits), 5.0)
    else:
        t = allocate_segment_times(path * res, limits, options.time_allocation, max_ratio=5.0)
    tm = float(t.mean())
    tn = t / tm
    vb = limits.max_velocity * tm / res  # cells per normalised time unit
    ab = limits.max_acceleration * tm * tm / res
    seeds = path[1:-1, ::-1] - origin
    # the pull keeps the progress along a box's stretch even (the split points); the
    # junctions between boxes are free in the boxes' intersection
    weights = np.where(piece_box[1:] == piece_box[:-1], 1.0, options.intersection_weight)
    qp = _CorridorQp(lo, hi, start, goal, vb, ab, options, backend, seeds, weights)

    def stop_check() -> None:
        if should_stop is not None and should_stop():
            raise CorridorFailure("stopped (time limit or cancel) during the corridor QP")

    def factors(ctrl_cells: np.ndarray, tn_: np.ndarray) -> np.ndarray:
        """Per-piece limit factors (sampled peaks, physical units)."""
        coef = np.matmul(_B2P, ctrl_cells) * res
        return segment_limit_factors(coef, tn_ * tm, limits)

    try:
        ok, status, ctrl = qp.solve(tn)
        retries = 0
        while not ok and retries < options.max_infeasible_retries:
            stop_check()
            retries += 1
            tn = tn * 1.5
            ok, status, ctrl = qp.solve(tn)
        if not ok:
            raise CorridorFailure(
                f"corridor QP not solved ({status}) with {m} piece(s) in {boxes.shape[0]} "
                f"box(es), times up to {1.5 ** retries:.3g} x the trapezoid profile's "
                "(a box too thin for the limits?)")
        accepted, gamma = 0, 1.0
        f = factors(ctrl, tn)
        best = float(tn.sum() * f.max())
        for _ in range(max(0, int(options.refine_iterations))):
            stop_check()
            trial = limit_neighbour_ratio(tn * f ** gamma, 5.0)
            ok2, _st, ctrl2 = qp.solve(trial)
            if ok2:
                f2 = factors(ctrl2, trial)
                value = float(trial.sum() * f2.max())
                if np.isfinite(value) and value < best:
                    tn, ctrl, f, best = trial, ctrl2, f2, value
                    accepted += 1
                    continue
            gamma *= 0.5
    except MinSnapError as exc:
        raise CorridorFailure(f"corridor QP solver failed: {exc}") from exc
    poly = _to_world(ctrl, tn * tm, origin, grid, points_world)
    k = limit_time_scale(poly, limits, allow_speedup=True)
    poly = poly.time_scaled(k)
    msg = (f"corridor: {boxes.shape[0]} box(es), {m} piece(s), {qp.solves} QP solve(s), "
           f"{accepted} refinement step(s) kept, time scale {k:.4g}")
    poly.message = msg
    return CorridorResult(polynomial=poly, corridor=corridor, solves=qp.solves,
                          refine_accepted=accepted, time_scale=k, message=msg)


def _to_world(ctrl: np.ndarray, durations: np.ndarray, origin: np.ndarray, grid,
              points_world: np.ndarray) -> PiecewisePolynomial:
    """Control points (M, 8, 2) in cells (x = column, y = row, relative to ``origin``) ->
    the power-basis polynomial in metres in the map frame."""
    res = float(grid.resolution)
    cells = ctrl + origin[None, None, :]
    coef_g = np.matmul(_B2P, cells) * res  # grid-frame metres (gx, gy), ascending powers
    cos, sin = math.cos(grid.origin_yaw), math.sin(grid.origin_yaw)
    coef = np.empty_like(coef_g)
    coef[..., 0] = cos * coef_g[..., 0] - sin * coef_g[..., 1]
    coef[..., 1] = sin * coef_g[..., 0] + cos * coef_g[..., 1]
    coef[:, 0, 0] += grid.origin_x
    coef[:, 0, 1] += grid.origin_y
    pw = np.asarray(points_world, dtype=float)
    knots = np.vstack((coef[:, 0, :], coef[-1].sum(axis=0)[None, :]))
    knots[0], knots[-1] = pw[0], pw[-1]
    return PiecewisePolynomial(coef, durations, solver_used="osqp", points=knots)
