"""Corridor control points in cells -> power-basis coefficients in the map frame.

:func:`world_coefficients` is the arithmetic of :func:`~.smoother._to_world`: the points
shifted by the QP's origin (cells), the Bezier -> power basis change (numpy's stacked
8 x 8 matmul, as before), times the resolution, rotated by the grid's yaw and shifted by
its origin.  The elementwise steps run in two compiled loops instead of eight strided
numpy passes, each number computed by the same operations in the same order (the tests
compare both bit for bit).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..bernstein import BEZIER_TO_POWER, N_COEF


@njit(cache=True)
def _shift_kernel(ctrl, origin, out):
    """out = ctrl + origin (ctrl, out (M, 8, 2); origin (2,))."""
    for i in range(ctrl.shape[0]):
        for j in range(ctrl.shape[1]):
            out[i, j, 0] = ctrl[i, j, 0] + origin[0]
            out[i, j, 1] = ctrl[i, j, 1] + origin[1]


@njit(cache=True)
def _rotate_kernel(mm, res, cos, sin, ox, oy, out):
    """out = R(yaw) (mm * res) per coefficient, the constant terms shifted by (ox, oy)."""
    for i in range(mm.shape[0]):
        for j in range(mm.shape[1]):
            gx = mm[i, j, 0] * res
            gy = mm[i, j, 1] * res
            out[i, j, 0] = cos * gx - sin * gy
            out[i, j, 1] = sin * gx + cos * gy
        out[i, 0, 0] += ox
        out[i, 0, 1] += oy


def world_coefficients(ctrl: np.ndarray, origin: np.ndarray, resolution: float,
                       origin_x: float, origin_y: float, origin_yaw: float) -> np.ndarray:
    """(M, 8, 2) power-basis coefficients (metres, map frame, ascending powers of tau) of
    the Bezier pieces ``ctrl`` (M, 8, 2) in cells (x = column, y = row, relative to
    ``origin`` (2,) cells) on a grid of ``resolution`` m/cell whose cell (0, 0) corner is
    at (origin_x, origin_y) m with yaw origin_yaw rad."""
    ctrl = np.ascontiguousarray(ctrl, dtype=np.float64)
    origin = np.ascontiguousarray(origin, dtype=np.float64).reshape(-1)
    if ctrl.ndim != 3 or ctrl.shape[1:] != (N_COEF, 2) or origin.shape != (2,):
        raise ValueError(f"ctrl must be (M, {N_COEF}, 2) and origin (2,), got {ctrl.shape} "
                         f"and {origin.shape}")
    cells = np.empty(ctrl.shape)
    _shift_kernel(ctrl, origin, cells)
    mm = np.matmul(BEZIER_TO_POWER, cells)
    out = np.empty(ctrl.shape)
    _rotate_kernel(mm, float(resolution), math.cos(origin_yaw), math.sin(origin_yaw),
                   float(origin_x), float(origin_y), out)
    return out
