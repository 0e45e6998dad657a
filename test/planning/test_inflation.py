"""Inflation (planning/inflation.py): the Euclidean disk of cell centres, the unknown policy,
the compiled dilation and collision check of an InflatedGrid."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from biastar_ms_ros.planning import inflation
from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.inflation import inflate


def make_grid(data, resolution=1.0, origin=(0.0, 0.0, 0.0)) -> GridMap:
    data = np.asarray(data, dtype=np.int8)
    return GridMap(width=data.shape[1], height=data.shape[0], resolution=resolution,
                   origin_x=origin[0], origin_y=origin[1], origin_yaw=origin[2], data=data)


def brute_inflate(occ: np.ndarray, radius_cells: float) -> np.ndarray:
    out = np.zeros_like(occ)
    obs = np.argwhere(occ)
    for r in range(occ.shape[0]):
        for c in range(occ.shape[1]):
            if len(obs) and (((obs - [r, c]) ** 2).sum(1) <= radius_cells ** 2 + 1e-9).any():
                out[r, c] = True
    return out


@pytest.mark.parametrize("radius_m", [0.0, 0.05, 0.1, 0.15, 0.2, 0.35, 0.8])
def test_inflation_is_the_euclidean_disk(radius_m):
    rng = np.random.default_rng(7)
    data = np.where(rng.random((25, 30)) < 0.04, 100, 0)
    data[3, 4] = -1
    g = make_grid(data, resolution=0.05)
    ig = inflate(g, radius_m)
    assert (ig.blocked == brute_inflate(g.occupied(), radius_m / 0.05)).all()
    # The distance field agrees with the blocked mask.
    assert ((ig.distance_m <= radius_m + 1e-12) == ig.blocked).all()


def test_unknown_policy_controls_inflation():
    data = np.zeros((5, 5), np.int8)
    data[2, 2] = -1
    assert inflate(make_grid(data), 1.0).blocked.sum() == 5
    assert inflate(make_grid(data), 1.0, unknown_is_obstacle=False).blocked.sum() == 0


def test_invalid_radius():
    g = make_grid(np.zeros((2, 2)))
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="radius"):
            inflate(g, bad)


def test_no_obstacle_map_has_infinite_clearance():
    ig = inflate(make_grid(np.zeros((3, 3))), 0.5)
    assert not ig.blocked.any() and np.isinf(ig.distance_m).all()
    assert ig.labels.max() == 1


def test_points_free_and_nearest_free():
    data = np.zeros((10, 10), np.int8)
    data[:, 5] = 100
    g = make_grid(data, resolution=0.1)
    ig = inflate(g, 0.1)  # columns 4..6 blocked
    assert ig.points_free(np.array([[0.05, 0.05], [0.55, 0.05], [-0.1, 0.0]])).tolist() == \
        [True, False, False]
    assert ig.nearest_free((5, 5), 0.1) is None
    assert ig.nearest_free((5, 5), 0.2) in {(5, 3), (5, 7)}
    right = ig.labels[5, 8]
    assert ig.nearest_free((5, 5), 0.2, label=right) == (5, 7)
    assert ig.nearest_free((5, 4), 0.15, label=right) is None


@pytest.mark.parametrize("resolution, origin", [(0.05, (-12.35, -10.0, 0.0)), (0.1, (2.0, 3.0, 1.0)),
                                                (0.03, (0.0, 0.0, -2.5)), (1.0, (0.0, 0.0, 0.0))])
def test_points_free_is_world_to_cells_and_blocked(resolution, origin):
    # The compiled check against the definition: the cell world_to_cells gives, inside and free;
    # decimal borders, points just off them, far outside and non-finite points included.
    rng = np.random.default_rng(2)
    data = np.where(rng.random((40, 30)) < 0.3, 100, 0).astype(np.int8)
    g = make_grid(data, resolution, origin)
    ig = inflate(g, 0.0)
    k = np.arange(-2, 33)
    borders = g.grid_to_world(np.stack([np.repeat(np.arange(-2, 43), len(k)),
                                        np.tile(k, 45)], axis=1))
    pts = np.vstack([borders, borders + 1e-9, borders - 1e-9,
                     g.grid_to_world(rng.uniform(-3, 43, (3000, 2))),
                     [[np.nan, 0.0], [0.0, np.inf], [-np.inf, np.nan], [1e308, -1e308]]])
    cells, inside = g.world_to_cells(pts)
    expected = inside & ~ig.blocked[cells[:, 0], cells[:, 1]]
    assert ig.points_free(pts).tolist() == expected.tolist()
    assert expected.any() and (~expected).any()
    assert ig.points_free(np.zeros((0, 2))).shape == (0,)
    with pytest.raises(ValueError):
        ig.points_free(np.zeros((3, 3)))


@pytest.mark.parametrize("seed", range(4))
def test_disk_dilation_equals_scipy_binary_dilation(seed):
    rng = np.random.default_rng(seed)
    for radius in (0.5, 1.0, 1.5, 2.0, 2.9999999, 3.0, 4.0, 4.2, 7.5, 10.0, 32.0):
        h, w = int(rng.integers(1, 70)), int(rng.integers(1, 70))
        occ = rng.random((h, w)) < [0.001, 0.02, 0.2, 0.6][seed]
        expected = ndimage.binary_dilation(occ, structure=inflation._disk(radius))
        assert np.array_equal(inflation.disk_dilation(occ, radius), expected), (radius, h, w)
    with pytest.raises(ValueError, match="up to 32 cells"):
        inflation.disk_dilation(np.zeros((3, 3), dtype=bool), 33.0)
