"""Seeded grid maps in the style of the paper's figures, and the bundled demo map.

Zhang & An evaluate BiA*-MS on square grid maps of 40x40, 60x60, 80x80 and
100x100 cells with rectangular obstacle blocks (their Fig. 4-7), a protection
radius of one cell around obstacles, the start near one corner and the target
near the opposite one. Their exact maps are not published, so
:func:`paper_style_map` draws maps of that kind from a seed: the same
``(size_cells, seed, ...)`` always gives the same map, on every platform
(``numpy.random.default_rng``, PCG64).

Conventions: ``GridMap`` (see :mod:`biastar_ms_ros.planning.grid`), row 0 at the origin (lowest y),
occupancy 100 for obstacles and 0 for free cells (no unknown cells). The start
is near cell ``(0, 0)`` (bottom-left in the map frame), the goal near
``(size-1, size-1)`` (top-right). With the default ``resolution=1.0`` a cell is
one unit, so lengths come out in cells like the paper's; the protection radius
of one cell is then ``robot_radius_m = resolution``.

Regenerate the bundled demo map (``biastar_ms_ros/data/maps/demo.yaml`` + ``.pgm``)::

    python -m biastar_ms_ros.map_tools write-demo
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.inflation import inflate

from .map_server import save_map_server_yaml

#: The map sizes (cells per side) of the paper's experiments.
PAPER_SIZES: tuple[int, ...] = (40, 60, 80, 100)

#: The paper's protection radius around obstacles, in cells.
PAPER_PROTECTION_RADIUS_CELLS = 1

#: Bundled demo map: an 80 x 80 cell paper-style map at 0.1 m per cell (8 m x 8 m),
#: with passages wide enough for the node's default 0.2 m (2 cell) robot radius.
DEMO_SIZE_CELLS = 80
DEMO_SEED = 7
DEMO_RESOLUTION_M = 0.1
DEMO_CLEARANCE_CELLS = 2

#: Folder of the bundled maps inside the package.
DATA_MAPS_DIR = Path(__file__).resolve().parents[1] / "data" / "maps"
DEMO_MAP_YAML = DATA_MAPS_DIR / "demo.yaml"


def paper_endpoints(size_cells: int, border: bool = True,
                    clearance_cells: int = PAPER_PROTECTION_RADIUS_CELLS
                    ) -> tuple[tuple[int, int], tuple[int, int]]:
    """Start and goal cells ``(row, col)`` of a paper-style map: near the corner
    ``(0, 0)`` and near the opposite corner, just clear of the border wall's
    inflation zone (``clearance_cells``)."""
    off = (1 if border else 0) + int(clearance_cells)
    return (off, off), (size_cells - 1 - off, size_cells - 1 - off)


def paper_style_map(size_cells: int, seed: int = 0, resolution: float = 1.0, *,
                    density: float = 0.2, border: bool = True,
                    clearance_cells: int = PAPER_PROTECTION_RADIUS_CELLS,
                    origin: tuple[float, float] = (0.0, 0.0),
                    max_attempts: int | None = None) -> GridMap:
    """A square grid map of rectangular obstacle blocks, like the paper's figures.

    Blocks are axis-aligned rectangles: compact blocks (sides 2 .. size/8
    cells) and thin walls (1-2 cells thick, size/5 .. size/2 long), placed
    uniformly at random. A block is kept only if the start and goal of
    :func:`paper_endpoints` stay free and connected (8-connected, no corner
    cutting) once obstacles are inflated by ``clearance_cells``; blocks are
    added until the obstacle fraction reaches ``density`` or the attempts run
    out. So every map has a path for a robot of radius ``clearance_cells``.

    Args:
        size_cells: cells per side (the paper: 40, 60, 80, 100); >= 10.
        seed: random seed; same arguments, same map.
        resolution: metres per cell (default 1.0: lengths in cells).
        density: target fraction of obstacle cells, border wall excluded (0..0.6).
        border: surround the map with a one-cell wall.
        clearance_cells: protection radius (cells) under which start and goal
            must stay connected (the paper: 1).
        origin: map-frame ``(x, y)`` of the outer corner of cell (0, 0), metres.
        max_attempts: block placements to try (default ``4 * size_cells``).

    Returns:
        A :class:`GridMap` (frame ``map``), occupancy 100 = obstacle, 0 = free.
    """
    size = int(size_cells)
    if size < 10:
        raise ValueError(f"size_cells must be >= 10, got {size_cells}")
    if not 0.0 <= density <= 0.6:
        raise ValueError(f"density must lie in 0..0.6, got {density}")
    rng = np.random.default_rng(int(seed))
    occ = np.zeros((size, size), dtype=bool)
    if border:
        occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    base = occ.copy()
    start, goal = paper_endpoints(size, border, clearance_cells)
    # Keep a small square around start and goal clear of blocks.
    keep_clear = np.zeros_like(occ)
    pad = int(clearance_cells) + 2
    for r, c in (start, goal):
        keep_clear[max(0, r - pad):r + pad + 1, max(0, c - pad):c + pad + 1] = True
    radius_m = float(clearance_cells) * float(resolution)

    def connected(mask: np.ndarray) -> bool:
        g = GridMap(width=size, height=size, resolution=resolution,
                    data=np.where(mask, 100, 0).astype(np.int8))
        inf = inflate(g, radius_m)
        return bool(not inf.blocked[start] and not inf.blocked[goal] and inf.reachable(start, goal))

    inner = float((~base).sum())
    attempts = int(max_attempts) if max_attempts is not None else 4 * size
    for _ in range(attempts):
        if (occ & ~base).sum() / inner >= density:
            break
        if rng.random() < 0.35:  # a thin wall, horizontal or vertical
            length = int(rng.integers(max(3, size // 5), max(4, size // 2) + 1))
            thick = int(rng.integers(1, 3))
            h, w = (thick, length) if rng.random() < 0.5 else (length, thick)
        else:  # a compact block
            hi = max(3, size // 8) + 1
            h, w = int(rng.integers(2, hi)), int(rng.integers(2, hi))
        r0 = int(rng.integers(0, size - h + 1))
        c0 = int(rng.integers(0, size - w + 1))
        if keep_clear[r0:r0 + h, c0:c0 + w].any():
            continue
        trial = occ.copy()
        trial[r0:r0 + h, c0:c0 + w] = True
        if connected(trial):
            occ = trial
    return GridMap(width=size, height=size, resolution=float(resolution),
                   origin_x=float(origin[0]), origin_y=float(origin[1]),
                   data=np.where(occ, 100, 0).astype(np.int8), frame_id="map")


def paper_scenario(size: int, seed: int | None = None, resolution: float = 1.0, **kwargs
                   ) -> tuple[GridMap, tuple[float, float], tuple[float, float]]:
    """One paper-style experiment: ``(grid, start_xy, goal_xy)``.

    ``seed`` defaults to ``size`` (so the 40/60/80/100 maps are fixed);
    ``start_xy`` / ``goal_xy`` are the world coordinates (metres, map frame)
    of the centres of :func:`paper_endpoints`. Extra keyword arguments go to
    :func:`paper_style_map`. Plan with ``robot_radius_m = resolution`` (one cell).
    """
    seed = int(size) if seed is None else int(seed)
    grid = paper_style_map(size, seed, resolution, **kwargs)
    s, g = paper_endpoints(size, kwargs.get("border", True),
                           kwargs.get("clearance_cells", PAPER_PROTECTION_RADIUS_CELLS))
    return grid, grid.cell_to_world(*s), grid.cell_to_world(*g)


def demo_map() -> GridMap:
    """The bundled demo map as generated (see :data:`DEMO_SIZE_CELLS` and friends)."""
    return paper_style_map(DEMO_SIZE_CELLS, DEMO_SEED, DEMO_RESOLUTION_M,
                           clearance_cells=DEMO_CLEARANCE_CELLS)


def demo_scenario() -> tuple[GridMap, tuple[float, float, float], tuple[float, float, float]]:
    """``(grid, start, goal)`` of the demo: poses ``(x, y, yaw)`` in metres / radians.

    The start faces the goal's corner (yaw pi/4), the goal keeps that heading.
    """
    grid = demo_map()
    s, g = paper_endpoints(DEMO_SIZE_CELLS, True, DEMO_CLEARANCE_CELLS)
    (sx, sy), (gx, gy) = grid.cell_to_world(*s), grid.cell_to_world(*g)
    return grid, (sx, sy, math.pi / 4), (gx, gy, math.pi / 4)


def write_demo_map(folder: str | Path = DATA_MAPS_DIR) -> Path:
    """Write the demo map as ``demo.yaml`` + ``demo.pgm`` (map_server format) into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    yaml_path = folder / "demo.yaml"
    save_map_server_yaml(demo_map(), yaml_path)
    return yaml_path
