"""Connected free regions of a grid under the movement rule (:mod:`.grid`).

Without corner cutting a diagonal move needs both side cells free, so 8-connectivity without
corner cutting has exactly the components of 4-connectivity: :func:`free_labels` labels the
4-connected components of the free cells (a compiled two-pass union-find, the same array as
``scipy.ndimage.label``). Used by :func:`.inflation.inflate`, the planner's cost-mode layers
and the landmark set-up of the search.
"""
from __future__ import annotations

import numpy as np
from numba import njit


def free_labels(blocked: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """int32 (H, W) labels of the 4-connected components of the free cells of ``blocked`` (bool
    (H, W)), 0 on blocked cells, numbered 1, 2, ... in the raster order of each component's first
    cell: the same array as ``scipy.ndimage.label(~blocked)`` (4-connectivity), by a compiled
    two-pass union-find. ``out``: an int32 (H, W) C-contiguous array to fill (a reused buffer)."""
    blocked = np.ascontiguousarray(blocked, dtype=np.bool_)
    if blocked.ndim != 2:
        raise ValueError(f"blocked must be a 2-D grid, got shape {blocked.shape}")
    h, w = blocked.shape
    if out is None:
        out = np.empty((h, w), dtype=np.int32)
    elif out.shape != (h, w) or out.dtype != np.int32 or not out.flags.c_contiguous:
        raise ValueError("out must be a C-contiguous int32 array of the grid's shape")
    # a provisional label per run of free cells at most: <= ceil(W / 2) per row
    parent = np.empty(min(h * w, (h * w + h) // 2) + 2, dtype=np.int32)
    runs = np.empty((2, 3, (w + 1) // 2 + 1), dtype=np.int64)  # two rows of (start, end, label)
    _label_kernel(blocked.view(np.uint8), out, parent, runs)
    return out


@njit(cache=True, nogil=True)
def _find(parent, x):
    while parent[x] != x:
        parent[x] = parent[parent[x]]  # path halving
        x = parent[x]
    return x


@njit(cache=True, nogil=True)
def _label_kernel(blocked, out, parent, runs):
    """Two-pass 4-connected labelling (see free_labels), run by run: each run of free cells
    in a row takes one provisional label, new when no run above it overlaps it, else the
    smallest root among the runs above that overlap it (the others are united with it).
    Provisional labels grow in raster order and a union keeps the smaller root, so a
    component's root is the label of its first cell and roots numbered in increasing order
    give scipy's numbering; when every provisional label stays a root (nothing was united)
    the provisional labels are the final ones and the second pass is skipped.  Contract:
    blocked uint8 (H, W) of 0 / 1 (a bool array's view), out int32 (H, W), parent int32 with
    room for every provisional label + 1, runs int64 (2, 3, ceil(W / 2) + 1) scratch (the
    runs of the previous and of the current row)."""
    h, w = blocked.shape
    nxt = 1
    n_prev = 0
    for r in range(h):
        prv = runs[(r + 1) % 2]
        cur = runs[r % 2]
        row = blocked[r]
        dst = out[r]
        n_cur = 0
        j = 0  # first run of the previous row that may overlap the current run
        c = 0
        while c < w:
            if row[c]:
                dst[c] = 0
                c += 1
                continue
            start = c  # a run of free cells [start, c) in row r: one label
            while c < w and row[c] == 0:
                c += 1
            while j < n_prev and prv[1, j] <= start:
                j += 1
            lab = 0
            k = j
            while k < n_prev and prv[0, k] < c:  # the runs above that overlap [start, c)
                a = _find(parent, prv[2, k])
                if lab == 0:
                    lab = a
                elif a != lab:
                    if a < lab:
                        parent[lab] = a
                        lab = a
                    else:
                        parent[a] = lab
                k += 1
            if lab == 0:
                parent[nxt] = nxt
                lab = nxt
                nxt += 1
            run = dst[start:c]
            for x in range(c - start):
                run[x] = lab
            cur[0, n_cur] = start
            cur[1, n_cur] = c
            cur[2, n_cur] = lab
            n_cur += 1
        n_prev = n_cur
    # parent[k] <= k: flattening in increasing order resolves every root, and roots in
    # increasing order are the components in the raster order of their first cells
    count = 0
    for k in range(1, nxt):
        p = parent[k]
        if p == k:
            count += 1
            parent[k] = count
        else:
            parent[k] = parent[p]  # p < k: already the final label of its root
    if count == nxt - 1:
        return count  # every provisional label k is root number k: already final
    for r in range(h):
        dst = out[r]
        for c in range(w):
            v = dst[c]
            if v:
                dst[c] = parent[v]
    return count



__all__ = ["free_labels"]
