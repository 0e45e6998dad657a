"""Beyond the paper: every Moving AI map in ``../shared/maps/movingai``.

Each ``.map`` with its ``.map.scen`` is planned with every algorithm (full
pipeline: search, critical nodes, minimum snap with collision repair) on a
deterministic subsample of its scenarios: the scenarios are grouped by
optimal length into the ranges of :data:`RANGE_EDGES` and, per map and range,
``per_range`` of them are taken evenly spaced in file order (all of them when
the range has fewer). Radius 0 (the benchmark's optima are for the bare grid),
lengths in cells (resolution 1).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .. import io as map_io
from ..planning.planner import PlannerConfig
from . import figures
from .common import ALGORITHM_LABELS, BenchContext, Section, fmt, md_table, median, pct
from .scenarios import (Pair, add_ratios, bench_algorithms, grouped_table, overall, range_groups,
                        range_index, run_pairs)

KEY = "movingai"
TITLE = "Beyond the paper: Moving AI benchmark maps"
#: Lower edges (cells) of the optimal-length ranges; the last range is open.
RANGE_EDGES = (0.0, 16.0, 32.0, 64.0, 128.0, 256.0, 512.0, 1024.0)
#: --quick: only this map, this many scenarios per range.
QUICK_MAP = "arena"
QUICK_PER_RANGE = 2
#: Generous per-plan limit: a timeout counts as a failure.
TIME_LIMIT_S = 30.0


def map_files(folder: Path) -> list[tuple[Path, Path]]:
    """``(map, scen)`` files of a Moving AI folder, sorted by name."""
    out = []
    for m in sorted(folder.glob("*.map")):
        scen = m.with_name(m.name + ".scen")
        if scen.is_file():
            out.append((m, scen))
    return out


def subsample(scenarios: list[map_io.Scenario], per_range: int) -> list[map_io.Scenario]:
    """Up to ``per_range`` scenarios per optimal-length range, evenly spaced in file order."""
    chosen = []
    by_range: dict[int, list[int]] = {}
    for i, sc in enumerate(scenarios):
        by_range.setdefault(range_index(sc.optimal, RANGE_EDGES), []).append(i)
    for k in sorted(by_range):
        idx = by_range[k]
        if len(idx) <= per_range:
            pick = idx
        else:
            pick = [idx[j] for j in np.unique(np.linspace(0, len(idx) - 1, per_range).round()
                                              .astype(int))]
        chosen += [scenarios[i] for i in pick]
    return chosen


def run(ctx: BenchContext) -> list[Section]:
    folder = ctx.maps_dir / "movingai" if ctx.maps_dir is not None else None
    if folder is None or not folder.is_dir():
        return [Section(KEY, TITLE, f"Not run: the Moving AI maps were not found "
                                    f"(looked in `{folder}`).\n")]
    files = map_files(folder)
    per_range = ctx.per_range
    if ctx.quick:
        files = [f for f in files if f[0].stem == QUICK_MAP] or files[:1]
        per_range = QUICK_PER_RANGE
    algos = bench_algorithms()
    base = PlannerConfig(robot_radius_m=0.0, time_limit_s=TIME_LIMIT_S)
    jobs = []
    for mpath, spath in files:
        grid = map_io.load_movingai_map(mpath)
        scen = subsample(map_io.load_movingai_scen(spath), per_range)
        pairs = [Pair(mpath.stem, sc.start_cell, sc.goal_cell, sc.optimal) for sc in scen]
        jobs.append((mpath.stem, grid, pairs))
    total = sum(len(p) for _, _, p in jobs)
    records: list[dict[str, Any]] = []
    with ctx.progress_bar(total, "Moving AI scenarios") as bar:
        for name, grid, pairs in jobs:
            records += run_pairs(grid, pairs, base, algos, tick=lambda: bar.update(note=name))
    add_ratios(records)
    for r in records:
        r["range"] = range_index(r["reference"], RANGE_EDGES)
    ctx.data[KEY] = dict(records=records, grids={n: g for n, g, _ in jobs},
                         pairs={n: p for n, _, p in jobs}, algorithms=algos, base=base)

    groups = [g for g in range_groups(RANGE_EDGES, "cells")
              if any(r["range"] == g[0] for r in records)]
    fig = figures.ratio_lines(
        ctx.figure("movingai_ratios.png"), [g[1] for g in groups], algos, ALGORITHM_LABELS,
        {key: {a: [_median_of(records, a, g[0], key) for g in groups] for a in algos}
         for key in ("raw_ratio", "critical_ratio", "exp_ratio")},
        {"raw_ratio": "raw length / optimal (median)",
         "critical_ratio": "critical length / optimal (median)",
         "exp_ratio": "expansions / A* (median, log)"}, "optimal length (cells)")
    body = _body(ctx, files, per_range, records, algos, groups, fig)
    return [Section(KEY, TITLE, body, [fig])]


def _median_of(records, algorithm, rng, key) -> float:
    return median(r[key] for r in records
                  if r["algorithm"] == algorithm and r["range"] == rng and r["status"] == "ok")


def _body(ctx, files, per_range, records, algos, groups, fig) -> str:
    n_pairs = len({(r["map"], r["pair"]) for r in records})
    out = [
        f"{len(files)} map(s) ({', '.join(f[0].stem for f in files)}), {n_pairs} scenarios: per "
        f"map up to {per_range} per optimal-length range, evenly spaced in the `.scen` file "
        "(deterministic). Radius 0, lengths in cells; each scenario is planned by every "
        "algorithm with the full pipeline. `raw / ref` = raw search path length / the "
        "scenario's optimal length, `critical / ref` = critical path length / optimal (below "
        "1 is possible: straight segments between critical nodes are any-angle); "
        "`expansions / A*` = per-scenario ratio to A*'s expansions, then the median; `min snap "
        "used` = plans whose minimum snap trajectory was collision free without a fallback, "
        "`with stops` = plans that needed the last resort before stop-and-turn: stops at the "
        "segments the midpoint repair could not clear, rest-to-rest minimum snap between them "
        "(radius 0 means the paths hug walls, so the curve often cuts a corner and is "
        "repaired or replaced); the rest fell back to stop-and-turn.",
        "",
        "### By optimal length (all maps)",
        "",
        grouped_table(records, lambda r: r["range"], groups, algos, "optimal length"),
        "### By map (all lengths)",
        "",
        grouped_table(records, lambda r: r["map"], [(f[0].stem, f[0].stem) for f in files],
                      algos, "map"),
    ]
    rows = []
    for a in algos:
        o = overall(records, a)
        rows.append([ALGORITHM_LABELS[a], o["n"], o["ok"], o["optimal"], o["raw_ratio"],
                     o["raw_ratio_p90"], o["raw_ratio_max"], o["critical_ratio"],
                     o["exp_ratio"], fmt(o["search_ms"], 2), pct(o["smooth_ok"], o["ok"]),
                     pct(o["smooth_stops"], o["ok"])])
    out += ["### Overall", "",
            md_table(["algorithm", "n", "ok", "raw path optimal", "raw / opt median",
                      "raw / opt p90", "raw / opt max", "critical / opt median",
                      "expansions / A* median", "search ms median", "min snap used",
                      "with stops"], rows),
            ctx.link(fig, "Moving AI medians by optimal length") + "\n"]
    return "\n".join(out)


__all__ = ["RANGE_EDGES", "map_files", "run", "subsample"]
