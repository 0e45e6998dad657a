"""Beyond the paper: real map_server maps (``../shared/maps/ros``) with a 0.2 m radius.

``tb3_sandbox`` and ``depot`` (navigation2's maps; ``testmap`` is a 10 x 10
unit-test map and is left out). Start and goal cells are drawn with a seeded
``numpy.random.default_rng`` uniformly from the free cells (after inflation,
unknown = obstacle) of the largest connected free region, at least
:data:`MIN_DISTANCE_M` apart. The reference length of a pair is A*'s path
length (optimal under the movement rule), in metres.
"""
from __future__ import annotations

import zlib
from typing import Any

import numpy as np

from .. import io as map_io
from ..planning.inflation import InflatedGrid
from ..planning.planner import Planner, PlannerConfig
from . import figures
from .common import ALGORITHM_LABELS, BenchContext, Section, fmt, md_table, pct
from .scenarios import (Pair, add_ratios, bench_algorithms, grouped_table, overall, range_groups,
                        range_index, run_pairs)

KEY = "rosmaps"
TITLE = "Beyond the paper: real ROS maps (0.2 m radius)"
MAPS = ("tb3_sandbox", "depot")
RADIUS_M = 0.2
MIN_DISTANCE_M = 1.0
#: Lower edges (metres) of the A*-length ranges; the last range is open.
RANGE_EDGES = (0.0, 4.0, 8.0, 16.0)
QUICK_MAPS = ("tb3_sandbox",)
QUICK_PAIRS = 2


def random_pairs(inflated: InflatedGrid, n: int, seed: int, name: str) -> list[Pair]:
    """``n`` seeded start/goal pairs in the largest free region, >= MIN_DISTANCE_M apart."""
    labels = inflated.labels
    counts = np.bincount(labels.ravel())
    counts[0] = 0
    if counts.max() == 0:
        return []
    cells = np.argwhere(labels == int(np.argmax(counts)))
    rng = np.random.default_rng([seed, zlib.crc32(name.encode())])
    res = inflated.grid.resolution
    pairs = []
    while len(pairs) < n:
        i, j = rng.integers(0, len(cells), size=2)
        a, b = cells[i], cells[j]
        if np.hypot(*(a - b)) * res >= MIN_DISTANCE_M:
            pairs.append(Pair(name, (int(a[0]), int(a[1])), (int(b[0]), int(b[1]))))
    return pairs


def run(ctx: BenchContext) -> list[Section]:
    folder = ctx.maps_dir / "ros" if ctx.maps_dir is not None else None
    names = QUICK_MAPS if ctx.quick else MAPS
    found = [n for n in names if folder is not None and (folder / f"{n}.yaml").is_file()]
    if not found:
        return [Section(KEY, TITLE, f"Not run: the ROS maps were not found (looked in "
                                    f"`{folder}`).\n")]
    n_pairs = QUICK_PAIRS if ctx.quick else ctx.ros_pairs
    algos = bench_algorithms()
    base = PlannerConfig(robot_radius_m=RADIUS_M, time_limit_s=30.0)
    jobs = []
    for name in found:
        grid = map_io.load_map_server_yaml(folder / f"{name}.yaml")
        inflated = Planner(base).prepare(grid)
        jobs.append((name, grid, inflated, random_pairs(inflated, n_pairs, ctx.seed, name)))
    records: list[dict[str, Any]] = []
    with ctx.progress_bar(sum(len(j[3]) for j in jobs), "ROS map pairs") as bar:
        for name, grid, _inf, pairs in jobs:
            records += run_pairs(grid, pairs, base, algos, tick=lambda: bar.update(note=name))
    add_ratios(records, reference_from_astar=True)
    for r in records:
        r["range"] = range_index(r["reference"], RANGE_EDGES) if r["reference"] > 0 else -1
    ctx.data[KEY] = dict(records=records, grids={j[0]: j[1] for j in jobs},
                         pairs={j[0]: j[3] for j in jobs}, algorithms=algos, base=base)

    figs = [_example_figure(ctx, name, grid, inflated, pairs, records, algos)
            for name, grid, inflated, pairs in jobs]
    groups = range_groups(RANGE_EDGES, "m")
    out = [
        f"Maps {', '.join(f'`{n}`' for n in found)} (`../shared/maps/ros`, read in place), "
        f"radius {RADIUS_M} m, unknown cells are obstacles; {n_pairs} seeded random "
        f"start/goal pairs per map (free cells of the largest free region, at least "
        f"{MIN_DISTANCE_M} m apart; seed {ctx.seed}). `ref` = A*'s path length on the same "
        "pair (optimal under the movement rule).",
        "",
        "### By A* path length",
        "",
        grouped_table(records, lambda r: r["range"], groups, algos, "A* length"),
        "### By map",
        "",
        grouped_table(records, lambda r: r["map"], [(n, n) for n in found], algos, "map"),
    ]
    rows = []
    for a in algos:
        o = overall(records, a)
        rows.append([ALGORITHM_LABELS[a], o["n"], o["ok"], o["raw_ratio"], o["raw_ratio_max"],
                     o["critical_ratio"], o["exp_ratio"], fmt(o["search_ms"], 2),
                     fmt(o["total_ms"], 1), pct(o["smooth_ok"], o["ok"]),
                     pct(o["smooth_stops"], o["ok"])])
    out += ["### Overall", "",
            md_table(["algorithm", "n", "ok", "raw / A* median", "raw / A* max",
                      "critical / A* median", "expansions / A* median", "search ms median",
                      "total ms median", "min snap used", "with stops"], rows)]
    out += [ctx.link(f, f"example plans on {n}") + "\n" for f, n in zip(figs, found)]
    return [Section(KEY, TITLE, "\n".join(out), figs)]


def _example_figure(ctx, name, grid, inflated, pairs, records, algos):
    """The longest pair of a map, planned by each algorithm (full pipeline)."""
    mine = [r for r in records if r["map"] == name and r["algorithm"] == "astar"
            and r["status"] == "ok"]
    best = max(mine, key=lambda r: r["raw_length"]) if mine else None
    pair = pairs[best["pair"]] if best else pairs[0]
    planner = Planner(PlannerConfig(robot_radius_m=RADIUS_M, time_limit_s=30.0))
    panels = []
    for a in algos:
        res = planner.plan(grid, grid.cell_to_world(*pair.start), grid.cell_to_world(*pair.goal),
                           config=PlannerConfig(algorithm=a, robot_radius_m=RADIUS_M,
                                                time_limit_s=30.0))
        m = res.metrics
        panels.append((inflated, res, f"{ALGORITHM_LABELS[a]}: expanded {m.get('expanded', 0)}"
                                      f"\nraw {m.get('raw_length_m', 0):.2f} m, critical "
                                      f"{m.get('critical_length_m', 0):.2f} m"))
    return figures.plan_panels(ctx.figure(f"ros_{name}.png"), panels, ncols=2,
                               panel_inches=4.2,
                               suptitle=f"{name}: the longest of the random pairs, "
                                        f"radius {RADIUS_M} m")
