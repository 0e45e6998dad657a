"""The sampled limit scale from the QP's control points in cells
(planning/smoothing/corridor/sampled.py) against the same bound of the map-frame polynomial
(``smoother.sampled_scale`` of ``_to_world``'s result), and the lower-bound contract."""

from __future__ import annotations

import numpy as np
import pytest

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.smoothing.corridor import smoother as corr
from biastar_ms_ros.planning.smoothing.corridor.sampled import sampled_scale_cells
from biastar_ms_ros.planning.smoothing.min_snap.time_allocation import limit_time_scale
from biastar_ms_ros.planning.trajectory import Limits


def _grid(yaw: float, res: float) -> GridMap:
    return GridMap(width=4, height=4, resolution=res, data=np.zeros((4, 4), dtype=np.int8),
                   origin_x=-3.2, origin_y=7.9, origin_yaw=yaw)


def _both(ctrl, dur, yaw, res, lim):
    grid = _grid(yaw, res)
    origin = np.array([11.0, -4.0])
    pw = np.array([[0.0, 0.0], [1.0, 1.0]])
    poly = corr._to_world(ctrl, dur, origin, grid, pw, "interior_point")
    return sampled_scale_cells(ctrl, dur, res, lim), corr.sampled_scale(poly, lim), poly


@pytest.mark.parametrize("seed", range(8))
def test_sampled_scale_in_cells_equals_the_map_frame_bound(seed):
    """Random pieces (1-60), durations, rotations and resolutions: the same factor to
    1e-12 relative, and never above the exact (root-found) scale."""
    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, 60))
    ctrl = np.cumsum(rng.normal(size=(m, 8, 2)), axis=1) * rng.uniform(0.1, 50.0)
    dur = rng.uniform(0.01, 3.0, m)
    lim = Limits(float(rng.uniform(0.2, 3.0)), float(rng.uniform(0.2, 3.0)))
    got, want, poly = _both(ctrl, dur, float(rng.uniform(-np.pi, np.pi)),
                            float(rng.choice([0.05, 1.0, 0.031])), lim)
    assert got == pytest.approx(want, rel=1e-12, abs=0.0)
    assert 0.0 < got <= limit_time_scale(poly, lim, allow_speedup=True) * (1 + 1e-12)


def test_sampled_scale_in_cells_on_hostile_pieces():
    """One piece; a piece of zero length (all points equal) among moving ones; a
    curve at rest (every piece of zero length: factor 0); bad shapes and durations
    raise ValueError."""
    lim = Limits(0.5, 0.5)
    one = np.linspace([0.0, 0.0], [7.0, 3.0], 8)[None]
    got, want, _ = _both(one, np.array([2.0]), 0.3, 0.05, lim)
    assert got == pytest.approx(want, rel=1e-12) and got > 0.0
    still = np.full((1, 8, 2), 4.0)
    mixed = np.concatenate((one, still + one[0, -1] - 4.0, one + one[0, -1]))
    got, want, _ = _both(mixed, np.array([1.0, 0.5, 2.0]), -1.2, 1.0, lim)
    assert got == pytest.approx(want, rel=1e-12) and got > 0.0
    assert sampled_scale_cells(still, np.array([1.0]), 0.05, lim) == 0.0
    for bad_ctrl, bad_dur in ((one[:, :7], [1.0]), (one, [0.0]), (one, [1.0, 2.0]),
                              (one[:0], np.empty(0))):
        with pytest.raises(ValueError):
            sampled_scale_cells(bad_ctrl, np.asarray(bad_dur, dtype=float), 0.05, lim)
