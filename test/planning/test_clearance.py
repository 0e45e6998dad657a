"""Clearance (planning/clearance.py). The planner's ``min_clearance_m`` metric
(``InflatedGrid.min_clearance_m``, a compiled pruned ring search) against two independent
oracles: brute force over every obstacle centre, and ``InflatedGrid.clearance_m`` (windowed
distance transforms, scipy); the windowed transform against the full one."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from biastar_ms_ros.planning import clearance
from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.inflation import inflate


def make_grid(data, resolution, origin=(0.0, 0.0, 0.0)) -> GridMap:
    data = np.asarray(data, dtype=np.int8)
    return GridMap(width=data.shape[1], height=data.shape[0], resolution=resolution,
                   origin_x=origin[0], origin_y=origin[1], origin_yaw=origin[2], data=data)


def brute_force_min_clearance_m(grid: GridMap, xy: np.ndarray) -> float:
    """min over the points of the distance (m) from the point's cell centre to the nearest
    obstacle cell centre, by enumerating every obstacle; 0 if a point is outside."""
    if len(xy) == 0:
        return math.inf
    cells, inside = grid.world_to_cells(xy)
    if not inside.all():
        return 0.0
    obstacles = np.argwhere(grid.occupied())
    if len(obstacles) == 0:
        return math.inf
    d2 = ((cells[:, None, :] - obstacles[None, :, :]) ** 2).sum(axis=2)
    return math.sqrt(float(d2.min())) * grid.resolution


def trajectory_like(rng, grid: GridMap, n: int, step_cells: float) -> np.ndarray:
    """A random walk of ``n`` world points with steps of about ``step_cells`` cells, kept
    inside the map (what the metric gets: trajectory samples, consecutive ones close)."""
    h, w = grid.height, grid.width
    rc = np.empty((n, 2))
    rc[0] = rng.uniform(0, 1, 2) * [h, w]
    heading = rng.uniform(0, 2 * math.pi)
    for i in range(1, n):
        heading += rng.normal(0, 0.4)
        nxt = rc[i - 1] + step_cells * rng.uniform(0, 1) * np.array([math.sin(heading),
                                                                     math.cos(heading)])
        if not (0 <= nxt[0] < h and 0 <= nxt[1] < w):
            heading += math.pi
            nxt = rc[i - 1]
        rc[i] = nxt
    return grid.grid_to_world(rc)


@pytest.mark.parametrize("resolution", [0.03, 0.05, 0.1, 1.0])
@pytest.mark.parametrize("seed", range(6))
def test_min_clearance_equals_brute_force_and_clearance_m(resolution, seed):
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(5, 90)), int(rng.integers(5, 90))
    density = [0.0005, 0.003, 0.01, 0.03, 0.1, 0.4][seed]
    data = np.where(rng.random((h, w)) < density, 100, 0).astype(np.int8)
    data[rng.integers(0, h), :] = 0  # some free rows and columns: long clearances too
    g = make_grid(data, resolution, (-1.3, 2.1, [0.0, 0.3, -2.0][seed % 3]))
    inflated = inflate(g, 0.0)
    for n, step in ((1, 1.0), (2, 30.0), (50, 0.3), (400, 1.0), (300, 2.5), (60, 15.0)):
        pts = trajectory_like(rng, g, n, step)
        expected = brute_force_min_clearance_m(g, pts)
        got = inflate(g, 0.0).min_clearance_m(pts)  # fresh: no cached distance field
        assert got == expected or (math.isinf(got) and math.isinf(expected)), (n, step)
        windows = inflated.clearance_m(pts).min()
        assert got == windows or (math.isinf(got) and math.isinf(windows)), (n, step)


def test_min_clearance_on_an_inflated_map_with_robot_radius():
    rng = np.random.default_rng(7)
    data = np.zeros((120, 160), np.int8)
    for r, c in rng.integers(0, (110, 150), size=(25, 2)):
        data[r:r + rng.integers(1, 10), c:c + rng.integers(1, 10)] = 100
    g = make_grid(data, 0.03)
    inflated = inflate(g, 0.2)
    free = np.argwhere(~inflated.blocked)
    pts = g.cells_to_world(free[rng.choice(len(free), 500)]) + rng.uniform(-0.01, 0.01, (500, 2))
    pts = pts[np.argsort(pts[:, 0])]  # nearby points in sequence, jumps between rows
    assert inflated.min_clearance_m(pts) == brute_force_min_clearance_m(g, pts)


def test_min_clearance_special_cases():
    data = np.zeros((20, 30), np.int8)
    data[5, 7] = 100
    g = make_grid(data, 0.05, (1.0, -2.0, 0.0))
    inflated = inflate(g, 0.0)
    on = g.cells_to_world(np.array([[5, 7]]))
    far = g.cells_to_world(np.array([[15, 25]]))
    assert inflated.min_clearance_m(np.zeros((0, 2))) == math.inf
    assert inflated.min_clearance_m(on) == 0.0  # on the obstacle
    assert inflated.min_clearance_m(np.vstack((far, far, far))) == pytest.approx(
        math.hypot(10, 18) * 0.05)  # the same cell three times
    outside = np.vstack((far, g.grid_to_world(np.array([[-1.0, 3.0]]))))
    assert inflated.min_clearance_m(outside) == 0.0
    assert inflated.min_clearance_m(np.array([[math.nan, 0.0]])) == 0.0
    assert inflated.min_clearance_m(np.array([[math.inf, 0.0]])) == 0.0
    empty = inflate(make_grid(np.zeros((10, 12), np.int8), 0.05), 0.0)
    pts = empty.grid.cells_to_world(np.array([[2, 3], [4, 5]]))
    assert empty.min_clearance_m(pts) == math.inf
    with pytest.raises(ValueError):
        inflated.min_clearance_m(np.zeros((3, 3)))
    # with the distance field already computed, the same value from the field
    both = inflate(g, 0.0)
    before = both.min_clearance_m(np.vstack((far, on + 0.07)))
    _ = both.distance_m
    assert both.min_clearance_m(np.vstack((far, on + 0.07))) == before


@pytest.mark.parametrize("seed", range(6))
def test_local_clearance_equals_the_full_distance_transform(seed, monkeypatch):
    # small tiles and margins, so windows grow and tiles meet on these small maps
    monkeypatch.setattr(clearance, "_CLEARANCE_TILE", 5)
    monkeypatch.setattr(clearance, "_CLEARANCE_MARGIN", 1)
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(1, 50)), int(rng.integers(1, 50))
    density = [0.0005, 0.01, 0.1, 0.5, 1.0, 0.002][seed]
    occ = rng.random((h, w)) < density
    if seed == 5:
        occ[:] = False
        occ[h - 1, w - 1] = True  # one far obstacle: windows grow up to the whole map
    cells = np.argwhere(np.ones((h, w), dtype=bool))
    got = clearance.local_clearance_cells(occ, cells).reshape(h, w)
    if not occ.any():
        assert np.isinf(got).all()
    else:
        assert np.array_equal(got, ndimage.distance_transform_edt(~occ))
    some = cells[rng.integers(len(cells), size=7)]  # a few scattered cells
    assert np.array_equal(clearance.local_clearance_cells(occ, some), got[some[:, 0], some[:, 1]])


def test_clearance_m_is_local_and_matches_distance_m():
    rng = np.random.default_rng(4)
    data = np.where(rng.random((60, 80)) < 0.02, 100, 0).astype(np.int8)
    g = make_grid(data, 0.05, (-1.0, 2.0, 0.3))
    pts = g.grid_to_world(rng.uniform(-2, 82, (500, 2)))
    local = inflate(g, 0.1)
    got = local.clearance_m(pts)
    assert local._distance_m is None  # the full field was not computed
    full = inflate(g, 0.1).distance_m  # the full-map transform, as before
    cells, inside = g.world_to_cells(pts)
    assert np.array_equal(got, np.where(inside, full[cells[:, 0], cells[:, 1]], 0.0))
    assert inside.any() and (~inside).any()


@pytest.mark.parametrize("seed", range(5))
def test_min_clearance_is_the_minimum_of_the_full_distance_transform(seed):
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(1, 60)), int(rng.integers(1, 60))
    density = [0.0, 0.001, 0.01, 0.1, 0.5][seed]
    data = np.where(rng.random((h, w)) < density, 100, 0).astype(np.int8)
    g = make_grid(data, 0.05, (-1.0, 2.0, 0.3))
    full = inflate(g, 0.0).distance_m  # the full-map transform
    for n in (1, 3, 40, 400):
        rc = rng.uniform(0, 1, (n, 2)) * [h, w]
        pts = g.grid_to_world(rc)
        cells, inside = g.world_to_cells(pts)
        expected = np.where(inside, full[cells[:, 0], cells[:, 1]], 0.0).min()
        got = inflate(g, 0.0).min_clearance_m(pts)
        assert got == expected or (math.isinf(got) and math.isinf(expected)), (n, got, expected)
    outside = g.grid_to_world(np.array([[-1.0, -1.0], [0.5, 0.5]]))
    assert inflate(g, 0.0).min_clearance_m(outside) == 0.0
    assert inflate(g, 0.0).min_clearance_m(np.zeros((0, 2))) == math.inf
