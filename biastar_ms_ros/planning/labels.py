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
    _label_kernel(blocked, out, parent)
    return out


@njit(cache=True, nogil=True)
def _find(parent, x):
    while parent[x] != x:
        parent[x] = parent[parent[x]]  # path halving
        x = parent[x]
    return x


@njit(cache=True, nogil=True)
def _label_kernel(blocked, out, parent):
    """Two-pass 4-connected labelling (see free_labels), run by run: each run of free cells
    in a row takes one provisional label, new when no labelled cell is above it, else the
    smallest root among those above (the others are united with it). Provisional labels
    grow in raster order and a union keeps the smaller root, so a component's root is the label of its first
    cell and roots numbered in increasing order give scipy's numbering. Contract: blocked bool
    (H, W), out int32 (H, W), parent int32 with room for every provisional label + 1."""
    h, w = blocked.shape
    nxt = 1
    for r in range(h):
        c = 0
        while c < w:
            if blocked[r, c]:
                out[r, c] = 0
                c += 1
                continue
            start = c  # a run of free cells [start, c) in row r: one label
            while c < w and not blocked[r, c]:
                c += 1
            lab = 0
            if r > 0:
                prev = 0
                for x in range(start, c):
                    u = out[r - 1, x]
                    if u == 0 or u == prev:
                        continue
                    prev = u
                    a = _find(parent, u)
                    if lab == 0:
                        lab = a
                    elif a != lab:
                        if a < lab:
                            parent[lab] = a
                            lab = a
                        else:
                            parent[a] = lab
            if lab == 0:
                parent[nxt] = nxt
                lab = nxt
                nxt += 1
            for x in range(start, c):
                out[r, x] = lab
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
    for r in range(h):
        for c in range(w):
            v = out[r, c]
            if v:
                out[r, c] = parent[v]
    return count



__all__ = ["free_labels"]
