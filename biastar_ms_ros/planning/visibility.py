"""Exact grid line of sight between cell centres (the "supercover" of a segment).

All coordinates here are in CELLS of one grid: a cell is ``(row, col)`` (ints), its square covers
``[row, row+1] x [col, col+1]`` and its centre is ``(row + 0.5, col + 0.5)``. ``blocked`` is a
bool ``(H, W)`` array, True = not traversable (see ``grid.inflate``). No ROS imports.

:func:`line_of_sight` tests the straight segment between two CELL CENTRES. It is free only if every
cell whose CLOSED square the segment meets is free: cells it passes through, cells it touches at a
corner (where the segment goes exactly through a grid vertex, all 4 cells around that vertex count)
and cells beside an edge it runs along (impossible between two cell centres, which sit at
half-integer coordinates, but the maths below would include both). This is the "supercover" of the
segment and is exactly consistent with the 8-connected no-corner-cutting movement rule: a straight
step touches its 2 cells, a diagonal step from (r, c) to (r+1, c+1) passes through the vertex
(r+1, c+1) and therefore needs (r, c+1) and (r+1, c) free as well. All crossing parameters are
handled in exact integer arithmetic (no floating point tolerance).

:func:`segment_cells` lists that supercover, :func:`visible_from` tests one anchor against many
targets.
"""

from __future__ import annotations

import numpy as np

Cell = tuple[int, int]

# Segments whose Chebyshev length is at most this use the pure Python walk (early exit, no numpy
# call overhead); longer ones use the vectorised version, whose fixed cost (~20 numpy calls) equals
# a walk of roughly 100-150 cells (measured with benchmarks/bench_critical_nodes.py).
_PY_WALK_MAX = 96


def _inside(shape: tuple[int, int], r: int, c: int) -> bool:
    return 0 <= r < shape[0] and 0 <= c < shape[1]


def _los_walk(blocked: np.ndarray, r0: int, c0: int, r1: int, c1: int) -> bool:
    """Exact supercover walk in pure Python (early exit). Endpoints must be inside the grid.

    Crossing parameters are compared as integers: along the segment from centre a to centre b,
    the k-th row line is crossed at t = (2k-1) / (2|dr|) and the m-th column line at
    t = (2m-1) / (2|dc|); multiplying by 2|dr||dc| gives the keys (2k-1)|dc| and (2m-1)|dr|.
    Equal keys mean the segment goes through a grid vertex (all 4 cells around it count).
    """
    if blocked[r0, c0]:
        return False
    dr, dc = r1 - r0, c1 - c0
    sr = 1 if dr > 0 else -1
    sc = 1 if dc > 0 else -1
    nr, nc = abs(dr), abs(dc)
    key_r, key_c = nc, nr  # keys of the first row / column crossing
    step_r, step_c = 2 * nc, 2 * nr
    r, c = r0, c0
    while nr or nc:
        if nr and (not nc or key_r < key_c):
            r += sr
            key_r += step_r
            nr -= 1
        elif nc and (not nr or key_c < key_r):
            c += sc
            key_c += step_c
            nc -= 1
        else:  # through a grid vertex: both side cells are touched
            if blocked[r + sr, c] or blocked[r, c + sc]:
                return False
            r += sr
            c += sc
            key_r += step_r
            key_c += step_c
            nr -= 1
            nc -= 1
        if blocked[r, c]:
            return False
    return True


def _crossing_cells(r0: int, c0: int, dr: np.ndarray, dc: np.ndarray, k: np.ndarray):
    """Cells touched where segments from centre (r0, c0) cross their k-th ROW grid line.

    ``dr``, ``dc`` (A, 1) int offsets to the target cells, ``k`` (K,) or (A, K) crossing indices
    (1 based, <= |dr|; callers clamp or mask the rest). The crossing point lies between rows rb
    and ra; its column coordinate is x = Nx / (2|dr|) with Nx = (2 c0 + 1)|dr| + dc (2k - 1).
    If x is an integer the point is a grid vertex and columns x-1 and x are both touched.
    Returns (rb, ra, col, exact). For column crossings call with rows and columns swapped.
    """
    adr = np.abs(dr)
    sr = np.where(dr >= 0, 1, -1)  # dr == 0: keeps masked garbage indices in range
    den = np.maximum(2 * adr, 1)
    num = (2 * c0 + 1) * adr + dc * (2 * k - 1)
    col = num // den
    exact = (num % den) == 0
    rb = r0 + sr * (k - 1)
    ra = rb + sr
    return rb, ra, col, exact


def _los_numpy(blocked: np.ndarray, r0: int, c0: int, r1: int, c1: int) -> bool:
    """Vectorised exact test for one segment (all crossing cells at once), Python int inputs.

    Row line k (k = 1..|dr|) is crossed between rows r0 + sr (k-1) and r0 + sr k at column
    coordinate x = ((2 c0 + 1)|dr| + dc (2k - 1)) / (2|dr|); an integer x is a grid vertex, whose
    4 cells are checked here (a vertex is also a column crossing, so the column pass below only
    needs the 2 cells beside each crossing).
    """
    if blocked[r0, c0] or blocked[r1, c1]:
        return False
    dr, dc = r1 - r0, c1 - c0
    if dr:
        adr, sr = abs(dr), (1 if dr > 0 else -1)
        col, rem = np.divmod((2 * c0 + 1) * adr + dc * np.arange(1, 2 * adr, 2), 2 * adr)
        rows = np.arange(r0, r0 + sr * (adr + 1), sr)  # rows r0 .. r1
        if blocked[rows[:-1], col].any() or blocked[rows[1:], col].any():
            return False
        ex = rem == 0
        if ex.any():
            cm = col[ex] - 1
            if blocked[rows[:-1][ex], cm].any() or blocked[rows[1:][ex], cm].any():
                return False
    if dc:
        adc, sc = abs(dc), (1 if dc > 0 else -1)
        row = ((2 * r0 + 1) * adc + dr * np.arange(1, 2 * adc, 2)) // (2 * adc)
        cols = np.arange(c0, c0 + sc * (adc + 1), sc)
        if blocked[row, cols[:-1]].any() or blocked[row, cols[1:]].any():
            return False
    return True


def line_of_sight(blocked: np.ndarray, a: Cell, b: Cell) -> bool:
    """True if the straight segment between the centres of cells ``a`` and ``b`` is free.

    ``a``, ``b``: ``(row, col)`` cells. ``blocked``: bool (H, W), True = not traversable. Free means
    every cell whose closed square the segment meets (passes through, touches at a vertex, or runs
    along an edge of) is free, see the module docstring. Endpoints outside the grid give False;
    ``a == b`` is free iff that cell is free.
    """
    r0, c0 = int(a[0]), int(a[1])
    r1, c1 = int(b[0]), int(b[1])
    shape = blocked.shape
    if not (_inside(shape, r0, c0) and _inside(shape, r1, c1)):
        return False
    if max(abs(r1 - r0), abs(c1 - c0)) <= _PY_WALK_MAX:
        return _los_walk(blocked, r0, c0, r1, c1)
    return _los_numpy(blocked, r0, c0, r1, c1)


def segment_cells(a: Cell, b: Cell) -> np.ndarray:
    """All cells whose closed square the segment between the centres of ``a`` and ``b`` meets.

    Returns an int array (K, 2) of ``(row, col)``, without duplicates, ordered from ``a`` to ``b``
    along the segment (the two side cells of a vertex crossing come right after each other).
    ``K = 1 + |dr| + |dc| + (number of vertex crossings)``. May contain cells outside a grid if
    ``a``/``b`` are outside it. ``line_of_sight(blocked, a, b)`` equals
    ``not blocked[cells[:, 0], cells[:, 1]].any()`` for endpoints inside the grid.
    """
    r0, c0 = int(a[0]), int(a[1])
    dr, dc = int(b[0]) - r0, int(b[1]) - c0
    nr, nc = abs(dr), abs(dc)
    sr = 1 if dr > 0 else -1
    sc = 1 if dc > 0 else -1
    keys = np.concatenate([np.arange(1, 2 * nr, 2) * nc, np.arange(1, 2 * nc, 2) * nr])
    is_row = np.concatenate([np.ones(nr, dtype=np.int64), np.zeros(nc, dtype=np.int64)])
    order = np.lexsort((1 - is_row, keys))  # by key, row crossing first at a vertex
    keys, is_row = keys[order], is_row[order]
    steps = np.stack([is_row * sr, (1 - is_row) * sc], axis=1)
    start = np.array([[r0, c0]], dtype=np.int64)
    cells = np.vstack([start, start + np.cumsum(steps, axis=0)])
    # a row event i and a column event i+1 at the same parameter: the segment meets a grid vertex
    vertex = np.nonzero((keys[:-1] == keys[1:]) & (is_row[:-1] == 1) & (is_row[1:] == 0))[0]
    if vertex.size:
        other_side = cells[vertex] + np.array([0, sc])
        cells = np.insert(cells, vertex + 2, other_side, axis=0)
    return cells.astype(np.int64)


def visible_from(blocked: np.ndarray, anchor: Cell, targets: np.ndarray) -> np.ndarray:
    """Line of sight from one cell centre to many: bool (M,) for ``targets`` int (M, 2).

    Same exact test as :func:`line_of_sight`, vectorised over targets. The crossings of all targets
    are examined in growing chunks (2, 4, 8, ... crossings), and a target drops out at the first
    chunk that touches a blocked cell, so blocked segments cost little even when they are long.
    """
    targets = np.asarray(targets, dtype=np.int64).reshape(-1, 2)
    blocked = np.asarray(blocked, dtype=bool)
    out = np.zeros(len(targets), dtype=bool)
    h, w = blocked.shape
    r0, c0 = int(anchor[0]), int(anchor[1])
    if not _inside(blocked.shape, r0, c0) or blocked[r0, c0] or len(targets) == 0:
        return out
    tr, tc = targets[:, 0], targets[:, 1]
    ok = (tr >= 0) & (tr < h) & (tc >= 0) & (tc < w)
    idx = np.nonzero(ok)[0]
    idx = idx[~blocked[tr[idx], tc[idx]]]
    dr = (tr[idx] - r0)[:, None]
    dc = (tc[idx] - c0)[:, None]
    adr, adc = np.abs(dr), np.abs(dc)
    nmax = np.maximum(adr, adc)[:, 0]
    k0, chunk = 1, 2
    has_r, has_c = (adr > 0)[:, 0], (adc > 0)[:, 0]
    while idx.size:
        k = np.arange(k0, k0 + chunk)[None, :]
        # Row crossings k..k+chunk-1, clamped to the last real crossing (repeats are harmless).
        # Targets without row crossings get in-range garbage indices and are masked by has_r.
        rb, ra, col, ex = _crossing_cells(r0, c0, dr, dc, np.minimum(k, adr))
        colm = col - (ex & has_r[:, None])
        t = blocked[rb, col] | blocked[ra, col] | blocked[rb, colm] | blocked[ra, colm]
        hit = t.any(axis=1) & has_r
        # Column crossings; a grid vertex is also a row crossing, so its 4 cells are done above.
        cb, ca, row, _ = _crossing_cells(c0, r0, dc, dr, np.minimum(k, adc))
        t = blocked[row, cb] | blocked[row, ca]
        hit |= t.any(axis=1) & has_c
        done = ~hit & (nmax < k0 + chunk)
        out[idx[done]] = True
        keep = ~hit & ~done
        if not keep.all():
            idx, dr, dc, adr, adc = idx[keep], dr[keep], dc[keep], adr[keep], adc[keep]
            nmax, has_r, has_c = nmax[keep], has_r[keep], has_c[keep]
        k0 += chunk
        chunk *= 2
    return out
