"""Figures like the paper's Fig. 1 / 4 / 5 / 7: map, inflation zone, expanded nodes, paths.

matplotlib is an optional dependency (in requirements.txt for the pip route;
``python3-matplotlib`` on apt). Only this module imports it, lazily.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .planning.grid import GridMap
from .planning.inflation import InflatedGrid


def _pyplot():
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    return plt


def map_image(inflated: InflatedGrid, expanded_mask: np.ndarray | None = None) -> np.ndarray:
    """RGB image ``(H, W, 3)`` (row 0 = map origin): free white, inflation zone grey,
    obstacles black, unknown (counted as obstacle) slate, expanded cells light blue
    (the paper's colours)."""
    h, w = inflated.blocked.shape
    img = np.ones((h, w, 3))
    if expanded_mask is not None and expanded_mask.shape == (h, w):
        img[expanded_mask & ~inflated.blocked] = (0.70, 0.85, 1.0)
    img[inflated.blocked] = (0.72, 0.72, 0.72)
    img[inflated.occupied] = (0.0, 0.0, 0.0)
    img[inflated.occupied & (inflated.grid.data < 0)] = (0.35, 0.38, 0.45)  # unknown
    return img


def known_extent(grid: GridMap, margin_cells: int = 5) -> tuple[tuple[int, int], tuple[int, int]]:
    """Row and column ranges (cells) of the known part of the map, plus a margin, so
    figures of maps that are mostly unknown (SLAM maps) show the interesting part."""
    known = grid.data >= 0
    if not known.any():
        return (0, grid.height), (0, grid.width)
    rows = np.flatnonzero(known.any(axis=1))
    cols = np.flatnonzero(known.any(axis=0))
    return ((max(0, rows[0] - margin_cells), min(grid.height, rows[-1] + 1 + margin_cells)),
            (max(0, cols[0] - margin_cells), min(grid.width, cols[-1] + 1 + margin_cells)))


def draw_plan(ax: Any, inflated: InflatedGrid, result: Any, title: str = "",
              show_expanded: bool = True, show: Sequence[str] = ("raw", "critical", "smoothed"),
              ) -> None:
    """Draw one plan on a matplotlib axis in grid coordinates (cells; x = column,
    y = row, so the map frame's orientation is kept for unrotated maps)."""
    grid: GridMap = inflated.grid
    mask = getattr(result, "expanded_mask", None) if show_expanded else None
    ax.imshow(map_image(inflated, mask), origin="lower", interpolation="nearest",
              extent=(0, grid.width, 0, grid.height))

    def to_grid(xy: np.ndarray) -> np.ndarray:
        return grid.world_to_grid(np.asarray(xy, dtype=float)[:, :2]) if len(xy) else np.zeros((0, 2))

    styles = {
        "raw": dict(color="#e377c2", lw=1.2, marker=".", ms=3, label="raw search path"),
        "critical": dict(color="#d62728", lw=1.6, marker="o", ms=4, mfc="#ffdd00",
                         label="critical path"),
        "smoothed": dict(color="#1f3fbf", lw=1.8, label="smoothed trajectory"),
    }
    for key in show:
        pts = getattr(result, key, None)
        if pts is None or len(pts) == 0:
            continue
        rc = to_grid(pts)
        ax.plot(rc[:, 1], rc[:, 0], **styles[key])
    if getattr(result, "start_cell", None) is not None:
        ax.plot(result.start_cell[1] + 0.5, result.start_cell[0] + 0.5, "s", color="#2ca02c",
                ms=7, label="start")
    if getattr(result, "goal_cell", None) is not None:
        ax.plot(result.goal_cell[1] + 0.5, result.goal_cell[0] + 0.5, "s", color="#ff0000",
                ms=7, label="goal")
    (r0, r1), (c0, c1) = known_extent(grid)
    ax.set_xlim(c0, c1)
    ax.set_ylim(r0, r1)
    ax.set_aspect("equal")
    ax.set_xlabel("column (cells)")
    ax.set_ylabel("row (cells)")
    if title:
        ax.set_title(title, fontsize=9)


def save_plan_png(path: str | Path, inflated: InflatedGrid, result: Any, title: str = "",
                  dpi: int = 130) -> Path:
    """Write a PNG of one plan (map, inflation zone, expanded nodes, three paths)."""
    plt = _pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    (r0, r1), (c0, c1) = known_extent(inflated.grid)
    aspect = (r1 - r0) / max(c1 - c0, 1)
    fig, ax = plt.subplots(figsize=(7.5, max(3.0, min(7.5 * aspect, 12.0)) + 0.6))
    draw_plan(ax, inflated, result, title=title)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", fontsize=7, framealpha=0.85)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
