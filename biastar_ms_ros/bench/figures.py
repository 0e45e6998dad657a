"""Figures of the benchmark report (matplotlib, Agg backend, imported lazily).

Map panels reuse :func:`biastar_ms_ros.plotting.draw_plan` / ``map_image`` (free
white, inflation zone grey, obstacles black, expanded cells light blue, the
paper's colours). Coordinates on map panels are cells (x = column, y = row).
Figures are kept modest (about 100-200 KB each): dpi ~100, no transparency.
"""
from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Sequence

import numpy as np

from ..planning.inflation import InflatedGrid
from ..plotting import _pyplot, draw_plan, known_extent, map_image

DPI = 100


def _save(fig: Any, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    _pyplot().close(fig)
    return path


def plan_panels(path: Path, panels: Sequence[tuple[InflatedGrid, Any, str]], ncols: int,
                show: Sequence[str] = ("raw", "critical", "smoothed"), show_expanded: bool = True,
                panel_inches: float = 3.6, suptitle: str = "") -> Path:
    """A grid of plan panels (map, inflation zone, expanded nodes, chosen paths).

    ``panels``: ``(inflated, result, title)``; ``result`` is a PlanResult or any object with
    the attributes :func:`draw_plan` reads (``raw``, ``critical``, ``smoothed``,
    ``expanded_mask``, ``start_cell``, ``goal_cell``).
    """
    plt = _pyplot()
    n = len(panels)
    ncols = max(1, min(ncols, n))
    nrows = int(math.ceil(n / ncols))
    (r0, r1), (c0, c1) = known_extent(panels[0][0].grid)
    aspect = min(1.5, max(0.3, (r1 - r0) / max(c1 - c0, 1)))
    title_in, legend_in = 0.6, 0.45
    fig_w = panel_inches * ncols
    fig_h = (panel_inches * aspect + title_in) * nrows + legend_in + (0.35 if suptitle else 0)
    fig, axes = plt.subplots(nrows, ncols, figsize=(fig_w, fig_h), squeeze=False)
    for ax, (inflated, result, title) in zip(axes.flat, panels):
        draw_plan(ax, inflated, result, title=title, show_expanded=show_expanded, show=show)
    handles, labels = _tidy_panels(axes, n)
    if show_expanded:
        from matplotlib.patches import Patch
        handles += [Patch(color=(0.70, 0.85, 1.0)), Patch(color=(0.72, 0.72, 0.72)),
                    Patch(color="black")]
        labels += ["expanded nodes", "inflation zone", "obstacle"]
        if np.any(panels[0][0].grid.data < 0):
            handles.append(Patch(color=(0.35, 0.38, 0.45)))
            labels.append("unknown (= obstacle)")
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 7), fontsize=7,
               frameon=False)
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    fig.tight_layout(rect=(0, legend_in / fig_h, 1, 1 - (0.35 / fig_h if suptitle else 0)),
                     h_pad=1.2)
    return _save(fig, path)


def paper_bars(path: Path, sizes: Sequence[int], algorithms: Sequence[str],
               labels: dict[str, str], values: dict[str, dict[tuple[int, str], float]]) -> Path:
    """Bar charts of the paper experiment (Fig. 4 / 6 style): expanded nodes, search time,
    path nodes raw vs critical and path length raw vs critical, per map size and algorithm.

    ``values[key][(size, algorithm)]`` for keys ``expanded``, ``search_ms``, ``raw_nodes``,
    ``critical_nodes``, ``raw_length``, ``critical_length``.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(11, 7))
    x = np.arange(len(sizes))
    k = len(algorithms)
    width = 0.8 / k
    colors = plt.get_cmap("tab10").colors
    panels = [("expanded", None, "(a) expanded nodes", "nodes"),
              ("search_ms", None, "(b) search time", "ms (median)"),
              ("raw_nodes", "critical_nodes", "(c) path nodes: raw (light) / critical (dark)",
               "nodes"),
              ("raw_length", "critical_length", "(d) path length: raw (light) / critical (dark)",
               "cells")]
    for ax, (key, key2, title, unit) in zip(axes.flat, panels):
        for j, a in enumerate(algorithms):
            xs = x - 0.4 + width * (j + 0.5)
            v = [values[key].get((s, a), math.nan) for s in sizes]
            if key2 is None:
                ax.bar(xs, v, width, color=colors[j], label=labels.get(a, a))
            else:
                v2 = [values[key2].get((s, a), math.nan) for s in sizes]
                ax.bar(xs, v, width, color=colors[j], alpha=0.35)
                ax.bar(xs, v2, width * 0.6, color=colors[j], label=labels.get(a, a))
        ax.set_xticks(x, [f"{s} x {s}" for s in sizes])
        ax.set_title(title, fontsize=9)
        ax.set_ylabel(unit, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(axis="y", alpha=0.3)
    axes.flat[0].legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, path)


def smoothing_panels(path: Path, panels: Sequence[dict[str, Any]], ncols: int = 2) -> Path:
    """Fig. 7 style: critical path and control points with several smoothed curves.

    Each panel dict: ``inflated``, ``title``, ``critical`` (K, 2 metres), ``control`` (M, 2
    metres), ``curves``: list of ``(label, xy (N, 2) metres, bad (N,) bool, color, style)``
    -- ``bad`` marks samples in the inflation zone or an obstacle (drawn as crosses) --,
    ``start_cell``, ``goal_cell``.
    """
    plt = _pyplot()
    n = len(panels)
    ncols = max(1, min(ncols, n))
    nrows = int(math.ceil(n / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(5.6 * ncols, 5.6 * nrows + 0.5),
                             squeeze=False)
    for ax, p in zip(axes.flat, panels):
        inflated: InflatedGrid = p["inflated"]
        grid = inflated.grid
        holder = SimpleNamespace(raw=np.zeros((0, 2)), critical=p["critical"],
                                 smoothed=np.zeros((0, 2)), expanded_mask=None,
                                 start_cell=p["start_cell"], goal_cell=p["goal_cell"])
        draw_plan(ax, inflated, holder, title=p["title"], show_expanded=False, show=("critical",))
        ctrl = grid.world_to_grid(np.asarray(p["control"], float))
        ax.plot(ctrl[:, 1], ctrl[:, 0], "o", ms=2.5, color="#ff7f0e", label="control points",
                zorder=4)
        for label, xy, bad, color, style in p["curves"]:
            rc = grid.world_to_grid(np.asarray(xy, float))
            ax.plot(rc[:, 1], rc[:, 0], style, color=color, lw=1.5, label=label, zorder=5)
            if np.any(bad):
                ax.plot(rc[bad, 1], rc[bad, 0], "x", color=color, ms=3, mew=0.8, zorder=6)
    handles, labels = _tidy_panels(axes, n)
    from matplotlib.lines import Line2D
    handles.append(Line2D([], [], ls="", marker="x", color="k"))
    labels.append("sample in inflation zone / obstacle")
    fig.legend(handles, labels, loc="lower center", ncol=4 if ncols > 1 else 3, fontsize=7,
               frameon=False)
    fig.tight_layout(rect=(0, 0.07 if ncols > 1 else 0.1, 1, 1))
    return _save(fig, path)


def _tidy_panels(axes, n: int) -> tuple[list, list]:
    """Small ticks and no axis labels on the first ``n`` panels, unused panels hidden;
    returns the first panel's legend handles and labels for a figure legend."""
    for ax in list(axes.flat)[:n]:
        ax.set_xlabel("")
        ax.set_ylabel("")
        ax.tick_params(labelsize=6)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    return axes.flat[0].get_legend_handles_labels()


def ratio_lines(path: Path, groups: Sequence[str], algorithms: Sequence[str],
                labels: dict[str, str], series: dict[str, dict[str, list[float]]],
                titles: dict[str, str], xlabel: str) -> Path:
    """Line charts of per-group medians (one panel per series key, one line per algorithm).

    ``series[key][algorithm]`` is a list aligned with ``groups``.
    """
    plt = _pyplot()
    keys = list(series)
    fig, axes = plt.subplots(1, len(keys), figsize=(4.6 * len(keys), 3.8), squeeze=False)
    x = np.arange(len(groups))
    for ax, key in zip(axes.flat, keys):
        for a in algorithms:
            ax.plot(x, series[key][a], "o-", ms=3, label=labels.get(a, a))
        ax.set_xticks(x, groups, rotation=30, fontsize=7)
        ax.set_title(titles.get(key, key), fontsize=9)
        ax.set_xlabel(xlabel, fontsize=8)
        ax.grid(alpha=0.3)
        if key.startswith("exp"):
            ax.set_yscale("log")
        ax.tick_params(labelsize=7)
    axes.flat[0].legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, path)


__all__ = ["map_image", "paper_bars", "plan_panels", "ratio_lines", "smoothing_panels"]
