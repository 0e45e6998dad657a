"""Trade-off study behind the ``balanced`` preset: search weighting x critical node method vs expansions and length.

``python -m biastar_ms_ros.bench.study`` prints the tables; ``python -m biastar_ms_ros.bench``
puts them, with the trade-off figure, into ``docs/results.md`` (section ``study``).

Every Moving AI map of ``../shared/maps/movingai`` with its ``.scen`` file is used at radius 0
(the ``.scen`` optima are for the bare grid), all lengths in CELLS. Per map two deterministic
subsamples of the scenarios are planned (evenly spaced in file order):

* the LONG HALF: up to :data:`N_LONG` of the scenarios whose optimal length is >= the map's
  median optimal length -- the set of the trade-off objective (median critical length <= 1.00 x optimal, median expansions <= 20 % of A*'s);
* per optimal-length range of :data:`RANGE_EDGES` (the Moving AI section's ranges) up to
  :data:`PER_RANGE` more scenarios, so that short queries are represented in the by-length
  table.

Each scenario is searched once per :data:`variant <Variant>` (the grid search of
:func:`biastar_ms_ros.planning.search.search`, the same loop for all of them) and the raw path
is reduced by BOTH critical node methods ``paper`` and ``theta``
(:func:`biastar_ms_ros.planning.critical_nodes.critical_nodes`); no smoothing (the Moving AI
section runs the full pipeline). Measured per scenario: expansions (forward + backward) / A*'s
expansions on the same scenario (A* = optimal Euclidean A*), raw length / optimal, critical
length / optimal per method, search and critical node time (ms). Tables report medians of these
per-scenario values.

Tails (issue 22, target 3): per map, the critical (theta) length over A* + theta's on the
same scenario, median and worst, against :data:`TAIL_MEDIAN` / :data:`TAIL_WORST` /
:data:`TAIL_EXPANSIONS` (:func:`tails`).  Costmap mode (:func:`run_costmap_study`): the same
variants on the Nav2-style costmaps of the shared ROS maps and a seeded warehouse at 3 cm,
cost / optimum, theta cost / A* + theta's and expansions / A*'s, so that the costmap presets
are chosen by measurement too.

The ``balanced`` and ``bounded`` variants are what
:data:`~biastar_ms_ros.planning.planner.BALANCED_PRESET` and ``BOUNDED_PRESET`` say (read from the planner, so the study always measures the shipped preset). The planner has
no way yet to pass ``landmarks`` to the search; while the preset lacks it, the variant
``balanced_lm`` measures :data:`PROPOSED_PRESET`, the preset this study recommends once
``PlannerConfig`` has a ``landmarks`` field.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..planning import critical_nodes as cn
from .. import io as map_io
from ..planning import search as srch
from ..planning.polyline import path_length
from ..planning.planner import (BALANCED_PRESET, BOUNDED_OCCUPANCY_PRESET, BOUNDED_PRESET,
                                PlannerConfig)
from .common import (DEFAULT_SHARED_MAPS, BenchContext, Progress, Section, fmt,
                     length_range_label, md_table, median, quantile)

KEY = "study"
TITLE = "Beyond the paper: the expansions / path length trade-off"

#: Lower edges (cells) of the optimal-length ranges (same as the Moving AI section).
RANGE_EDGES = (0.0, 16.0, 32.0, 64.0, 128.0, 256.0, 512.0, 1024.0)
#: Scenarios per map in the long half (optimal length >= the map's median).
N_LONG = 40
#: Extra scenarios per map and optimal-length range.
PER_RANGE = 4
#: ``--quick`` (the tests): one small map, few scenarios, one process.
QUICK_MAP = "arena"
QUICK_N_LONG = 6
QUICK_PER_RANGE = 1
#: Per-search time budget (s); a timeout counts as a failure of that variant.
TIME_LIMIT_S = 60.0
#: Critical node methods applied to every raw path.
CRITICAL_METHODS = ("paper", "theta")
#: The trade-off objective on the long half of every map.
OBJECTIVE_CRITICAL = 1.00  # median critical length / optimal <=
OBJECTIVE_EXPANSIONS = 0.20  # median expansions / A*'s <=
#: Issue 22's target 3 (the tails): critical (theta) length / A* + theta's, on the long half
#: of every map: median <=, worst <=; and median expansions / A*'s <=.
TAIL_MEDIAN, TAIL_WORST, TAIL_EXPANSIONS = 1.01, 1.05, 0.10
#: The preset this study recommends once the planner passes ``landmarks`` to the search:
#: the paper's bidirectional loop aiming at the other side's current node (eq. 5/7), the
#: constant weight 1.5 instead of e^h, the differential heuristic over 4 landmarks, and the
#: any-angle critical node pass.
PROPOSED_PRESET: dict[str, Any] = dict(algorithm="optimized", heuristic="weighted", weight=1.5,
                                       heuristic_target="current", landmarks=4,
                                       critical_method="theta")


@dataclass(frozen=True)
class Variant:
    """One search configuration of the study.

    Attributes:
        key: short identifier (table rows, records).
        label: human-readable description.
        search: keyword arguments of :func:`~biastar_ms_ros.planning.search.search`
            (``algorithm``, ``heuristic``, ``weight``, ``target``, ``stop_rule``, ``landmarks``).
        critical: the critical node method this variant is meant with (``balanced``: the
            preset's); the study still measures both :data:`CRITICAL_METHODS` for every variant.
        costmap: the search keyword arguments in costmap mode when they differ (a preset
            that resolves by ``map_kind``: ``bounded``), else None (``search`` in both).
        occupancy_only: left out of the costmap mode (it would repeat another variant there).
    """

    key: str
    label: str
    search: dict[str, Any]
    critical: str = "theta"
    costmap: dict[str, Any] | None = None
    occupancy_only: bool = False

    def search_in(self, costmap: bool) -> dict[str, Any]:
        """The search keyword arguments in costmap (True) or occupancy mode."""
        return self.costmap if costmap and self.costmap is not None else self.search


def preset_variant(key: str, label: str, preset: dict[str, Any]) -> Variant:
    """A :class:`Variant` from planner settings (``PlannerConfig`` field names), resolved the
    way :class:`~biastar_ms_ros.planning.planner.Planner` resolves them ('auto' -> None)."""
    base = PlannerConfig()
    get = lambda name: preset.get(name, getattr(base, name, None))  # noqa: E731
    heuristic, target = get("heuristic"), get("heuristic_target")
    kwargs = dict(algorithm=get("algorithm"),
                  heuristic=None if heuristic == "auto" else heuristic,
                  weight=float(get("weight")),
                  target=None if target == "auto" else target,
                  stop_rule=get("stop_rule"),
                  landmarks=int(preset.get("landmarks", getattr(base, "landmarks", 0)) or 0),
                  distance=get("distance"))
    return Variant(key, label, kwargs, get("critical_method"))


def variants() -> list[Variant]:
    """The compared variants: A* first (the reference of every expansion ratio)."""
    def opt(**kw: Any) -> dict[str, Any]:
        return dict(algorithm="optimized", **kw)

    out = [
        Variant("astar", "A* (optimal, Euclidean h)", dict(algorithm="astar", heuristic="none")),
        Variant("astar_lm", "A* + 4 landmarks (optimal)",
                dict(algorithm="astar", heuristic="none", landmarks=4)),
        Variant("bidirectional", "bidirectional A* (paper rule)", dict(algorithm="bidirectional")),
        Variant("paper", "optimized: e^h·h, current (the paper)", opt(heuristic="exp",
                                                                      target="current")),
        Variant("exp_end", "optimized: e^h·h, end", opt(heuristic="exp", target="end")),
        Variant("w1.5", "optimized: w=1.5, end", opt(heuristic="weighted", weight=1.5,
                                                    target="end")),
        Variant("w2", "optimized: w=2, end", opt(heuristic="weighted", weight=2.0, target="end")),
        Variant("w3", "optimized: w=3, end", opt(heuristic="weighted", weight=3.0, target="end")),
        Variant("nexp", "optimized: e^(h/h0)·h, end", opt(heuristic="normalized_exp",
                                                         target="end")),
        Variant("w1.5_cur", "optimized: w=1.5, current", opt(heuristic="weighted", weight=1.5,
                                                            target="current")),
    ]
    balanced = preset_variant("balanced", "balanced (BALANCED_PRESET)",
                              dict(BALANCED_PRESET))
    out.append(balanced)
    bounded = preset_variant("bounded", "bounded (occupancy: BOUNDED_OCCUPANCY_PRESET, jump "
                                        "point search, 8 landmarks, octile; costmap: "
                                        "BOUNDED_PRESET)",
                             dict(BOUNDED_OCCUPANCY_PRESET))
    costmap = preset_variant("bounded", "", dict(BOUNDED_PRESET))
    out.append(Variant(bounded.key, bounded.label, bounded.search, bounded.critical,
                       costmap=costmap.search))
    # the costmap resolution in occupancy mode too: the occupancy preset before JPS
    wa = preset_variant("bounded_wa", "BOUNDED_PRESET in occupancy mode (weighted A*, w=1.05, "
                                      "8 landmarks, octile)", dict(BOUNDED_PRESET))
    out.append(Variant(wa.key, wa.label, wa.search, wa.critical, occupancy_only=True))
    proposed = preset_variant("balanced_lm", "proposed: w=1.5, current, 4 landmarks",
                              PROPOSED_PRESET)
    if proposed.search != balanced.search or proposed.critical != balanced.critical:
        out.append(proposed)
    return out


# ------------------------------------------------------------------------------------------
# Scenario selection
# ------------------------------------------------------------------------------------------
def range_index(length: float, edges: Sequence[float] = RANGE_EDGES) -> int:
    """Index i with edges[i] <= length < edges[i + 1] (the last range is open)."""
    for i in range(len(edges) - 1, -1, -1):
        if length >= edges[i]:
            return i
    return 0


def _evenly(idx: Sequence[int], n: int) -> list[int]:
    """Up to ``n`` items of ``idx``, evenly spaced (all of them when there are fewer)."""
    if len(idx) <= n:
        return list(idx)
    return [idx[j] for j in np.unique(np.linspace(0, len(idx) - 1, n).round().astype(int))]


def select(scenarios: Sequence[map_io.Scenario], n_long: int, per_range: int
           ) -> tuple[list[int], set[int]]:
    """Indices of the scenarios to plan (sorted) and the subset forming the long half sample.

    Long half: optimal length >= the median optimal length of ALL the map's scenarios, up to
    ``n_long`` of them evenly spaced in file order. Plus up to ``per_range`` per range of
    :data:`RANGE_EDGES`, evenly spaced.
    """
    if not scenarios:
        return [], set()
    opt = np.array([s.optimal for s in scenarios])
    med = float(np.median(opt))
    long_idx = _evenly([i for i in range(len(scenarios)) if opt[i] >= med], n_long)
    by_range: dict[int, list[int]] = {}
    for i, o in enumerate(opt):
        by_range.setdefault(range_index(o), []).append(i)
    chosen = set(long_idx)
    for k in sorted(by_range):
        chosen.update(_evenly(by_range[k], per_range))
    return sorted(chosen), set(long_idx)


# ------------------------------------------------------------------------------------------
# Running (worker side)
# ------------------------------------------------------------------------------------------
_GRIDS: dict[str, tuple[np.ndarray, srch.SearchGrid]] = {}


def _grid(map_path: str) -> tuple[np.ndarray, srch.SearchGrid]:
    """Blocked mask and search structure of a map, cached per process."""
    if map_path not in _GRIDS:
        grid = map_io.load_movingai_map(map_path)
        blocked = grid.data >= 65  # Moving AI: 0 free, 100 blocked; radius 0
        _GRIDS.clear()  # one map at a time per process
        _GRIDS[map_path] = (blocked, srch.SearchGrid(blocked))
    return _GRIDS[map_path]


def run_scenarios(map_path: str, items: Sequence[tuple], variant_list: Sequence[Variant]
                  ) -> list[dict[str, Any]]:
    """Plan ``items`` (``(index, start, goal, optimal, long)``) on one map with every variant;
    one record per (scenario, variant). Critical nodes of identical raw paths are computed once
    (in the maze every variant finds the same path)."""
    blocked, sg = _grid(map_path)
    name = Path(map_path).stem
    k = max((int(v.search.get("landmarks", 0) or 0) for v in variant_list), default=0)
    if k:  # once per map, outside the timed searches
        srch.landmark_distances(sg, k)
    out: list[dict[str, Any]] = []
    for index, start, goal, optimal, is_long in items:
        memo: dict[bytes, dict[str, float]] = {}
        for v in variant_list:
            t = time.perf_counter()
            res = srch.search(sg, start, goal, time_limit_s=TIME_LIMIT_S, **v.search)
            search_ms = (time.perf_counter() - t) * 1e3
            rec: dict[str, Any] = dict(map=name, scenario=index, optimal=optimal, long=is_long,
                                       range=range_index(optimal), variant=v.key,
                                       status=res.status, expanded=int(res.expanded),
                                       raw=float(res.length_cells), search_ms=search_ms,
                                       nodes=int(len(res.path)), scanned=int(res.scanned))
            if res.status == "ok":
                path = np.asarray(res.path, dtype=np.int64)
                key = path.tobytes()
                if key not in memo:
                    crit: dict[str, float] = {}
                    for m in CRITICAL_METHODS:
                        t = time.perf_counter()
                        nodes = cn.critical_nodes(blocked, path, m)
                        crit[f"{m}_ms"] = (time.perf_counter() - t) * 1e3
                        crit[m] = path_length(nodes)
                    memo[key] = crit
                rec.update(memo[key])
            else:
                rec.update({m: math.nan for m in CRITICAL_METHODS})
                rec.update({f"{m}_ms": math.nan for m in CRITICAL_METHODS})
            out.append(rec)
    return out


def _run_task(task: tuple) -> list[dict[str, Any]]:
    return run_scenarios(*task)


# ------------------------------------------------------------------------------------------
# Running (driver side)
# ------------------------------------------------------------------------------------------
@dataclass
class StudyResult:
    """Records of one study run and how they were produced.

    ``records``: one dict per (map, scenario, variant) with ``map``, ``scenario`` (index in the
    ``.scen`` file), ``optimal``, ``long``, ``range``, ``variant``, ``status``, ``expanded``,
    ``raw``, ``paper``, ``theta`` (lengths, cells), ``search_ms``, ``paper_ms``, ``theta_ms``
    and, from :func:`add_ratios`, ``exp_ratio``, ``raw_ratio``, ``paper_ratio``,
    ``theta_ratio``.
    """

    records: list[dict[str, Any]]
    maps: list[str]
    variants: list[Variant]
    n_long: int
    per_range: int
    quick: bool
    jobs: int
    elapsed_s: float
    medians: dict[str, float] = field(default_factory=dict)  # map -> median optimal length
    #: costmap-mode records (:func:`run_costmap_study`), empty when not run
    costmap: list[dict[str, Any]] = field(default_factory=list)


def map_files(folder: Path) -> list[tuple[Path, Path]]:
    """``(map, scen)`` files of a Moving AI folder, sorted by name."""
    return [(m, m.with_name(m.name + ".scen")) for m in sorted(Path(folder).glob("*.map"))
            if m.with_name(m.name + ".scen").is_file()]


def add_ratios(records: list[dict[str, Any]]) -> None:
    """Per-record ratios to the scenario's optimal length and to A*'s expansions, in place."""
    astar = {(r["map"], r["scenario"]): r for r in records if r["variant"] == "astar"}
    for r in records:
        ok = r["status"] == "ok" and r["optimal"] > 0
        a = astar.get((r["map"], r["scenario"]))
        r["raw_ratio"] = r["raw"] / r["optimal"] if ok else math.nan
        for m in CRITICAL_METHODS:
            r[f"{m}_ratio"] = r[m] / r["optimal"] if ok else math.nan
        r["exp_ratio"] = (r["expanded"] / a["expanded"]
                          if ok and a is not None and a["status"] == "ok" and a["expanded"] > 0
                          else math.nan)
        # critical (theta) length over A* + theta's on the same scenario (the tails)
        r["theta_vs_astar"] = (r["theta"] / a["theta"]
                               if ok and a is not None and a["status"] == "ok" and a["theta"] > 0
                               else math.nan)


def default_jobs() -> int:
    """Worker processes: the available cores, at most 2 (the project's machine)."""
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        n = os.cpu_count() or 1
    return max(1, min(2, n))


def run_study(maps_dir: Path, quick: bool = False, n_long: int | None = None,
              per_range: int | None = None, jobs: int | None = None,
              progress: bool = True, variant_list: Sequence[Variant] | None = None
              ) -> StudyResult:
    """Run the study over the Moving AI maps of ``maps_dir`` (the folder holding ``*.map``).

    ``quick``: only :data:`QUICK_MAP`, :data:`QUICK_N_LONG` long and :data:`QUICK_PER_RANGE`
    per-range scenarios, in this process. ``jobs`` > 1 plans in worker processes (tasks of a
    few scenarios; the record order does not depend on it).
    """
    t0 = time.perf_counter()
    files = map_files(maps_dir)
    if quick:
        files = [f for f in files if f[0].stem == QUICK_MAP] or files[:1]
    n_long = (QUICK_N_LONG if quick else N_LONG) if n_long is None else int(n_long)
    per_range = (QUICK_PER_RANGE if quick else PER_RANGE) if per_range is None else int(per_range)
    jobs = (1 if quick else default_jobs()) if jobs is None else max(1, int(jobs))
    vlist = list(variant_list) if variant_list is not None else variants()
    if not vlist or vlist[0].key != "astar":
        raise ValueError("the first variant must be 'astar' (the reference)")
    tasks, medians = [], {}
    for mpath, spath in files:
        scen = map_io.load_movingai_scen(spath)
        chosen, long_set = select(scen, n_long, per_range)
        medians[mpath.stem] = float(np.median([s.optimal for s in scen])) if scen else math.nan
        items = [(i, scen[i].start_cell, scen[i].goal_cell, scen[i].optimal, i in long_set)
                 for i in chosen]
        chunk = 4 if jobs > 1 else max(1, len(items))
        for k in range(0, len(items), chunk):
            tasks.append((str(mpath), items[k:k + chunk], vlist))
    records: list[dict[str, Any]] = []
    bar = Progress(sum(len(t[1]) for t in tasks), "study scenarios", enabled=progress)
    if jobs == 1:
        for task in tasks:
            records += _run_task(task)
            bar.update(len(task[1]), note=Path(task[0]).stem)
    else:
        # Larger maps first so the two workers finish together.
        order = sorted(range(len(tasks)), key=lambda i: -os.path.getsize(tasks[i][0]))
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(_run_task, tasks[i]): i for i in order}
            parts: dict[int, list[dict[str, Any]]] = {}
            for fut in as_completed(futures):
                i = futures[fut]
                parts[i] = fut.result()
                bar.update(len(tasks[i][1]), note=Path(tasks[i][0]).stem)
        for i in range(len(tasks)):
            records += parts[i]
    bar.close()
    add_ratios(records)
    return StudyResult(records, [f[0].stem for f in files], vlist, n_long, per_range, quick,
                       jobs, time.perf_counter() - t0, medians)


# ------------------------------------------------------------------------------------------
# Costmap mode
# ------------------------------------------------------------------------------------------
#: Seeded pairs per map of the costmap mode (``quick``: fewer).
COSTMAP_PAIRS, QUICK_COSTMAP_PAIRS = 20, 3


def _polyline_cost(cost: np.ndarray, nodes: np.ndarray) -> float:
    """Weighted length (cells x multiplier) of a cell polyline on a cost grid."""
    from ..planning.visibility import weighted_length

    return float(sum(weighted_length(cost, tuple(a), tuple(b))
                     for a, b in zip(nodes[:-1], nodes[1:])))


def run_costmap_study(maps_dir: Path | None, quick: bool = False,
                      variant_list: Sequence[Variant] | None = None, seed: int = 0,
                      n_pairs: int | None = None) -> list[dict[str, Any]]:
    """The variants in costmap mode: on the Nav2-style costmap of every map of
    :func:`.costmaps.default_maps` (the shared ROS maps and the seeded warehouse at 3 cm;
    inscribed 0.2 m, inflation 0.55 m, scaling 3, ``lethal_cost`` 99, ``cost_weight`` 2),
    seeded pairs, the grid search on the cost grid (the landmarks are exact costmap
    distances) and the cost-aware ``theta`` critical nodes.  One record per (map, pair,
    variant): ``cost`` (raw weighted cost), ``theta_cost`` (weighted length of the critical
    polyline), ``expanded``, ``search_ms``; with ``cost_ratio`` (over A*'s, the optimum),
    ``theta_ratio`` (over A* + theta's) and ``exp_ratio`` (over A*'s)."""
    from ..planning.costmap import cost_layers, inflate_to_costmap
    from ..planning.inflation import inflate
    from ..planning.labels import free_labels
    from .sampling import sample_free_pairs
    from .costmaps import RADIUS_M, default_maps

    vlist = list(variant_list) if variant_list is not None else variants()
    n = n_pairs or (QUICK_COSTMAP_PAIRS if quick else COSTMAP_PAIRS)
    records: list[dict[str, Any]] = []
    for name, grid, mind in default_maps(maps_dir, quick):
        layers = cost_layers(inflate_to_costmap(grid, RADIUS_M), 99, 2.0, True)
        sg = srch.SearchGrid(layers.blocked, cost=layers.coded)
        mult = layers.multiplier  # the float64 grid, made once per map
        labels = free_labels(layers.blocked)
        k = max((int(v.search_in(True).get("landmarks", 0) or 0) for v in vlist), default=0)
        if k:
            srch.landmark_distances(sg, k)
        pairs = sample_free_pairs(inflate(grid, RADIUS_M), n, seed, min_distance_m=mind)
        for i, (a, b) in enumerate(pairs):
            s, g = grid.world_to_cell(*a[:2]), grid.world_to_cell(*b[:2])
            if s is None or g is None or layers.blocked[s] or layers.blocked[g]:
                continue
            memo: dict[bytes, float] = {}
            for v in vlist:
                if v.occupancy_only:
                    continue
                t = time.perf_counter()
                res = srch.search(sg, s, g, time_limit_s=TIME_LIMIT_S, labels=labels,
                                  **v.search_in(True))
                rec: dict[str, Any] = dict(map=name, pair=i, variant=v.key, status=res.status,
                                           expanded=int(res.expanded), cost=float(res.cost),
                                           search_ms=(time.perf_counter() - t) * 1e3,
                                           theta_cost=math.nan)
                if res.ok:
                    path = np.asarray(res.path, dtype=np.int64)
                    key = path.tobytes()
                    if key not in memo:
                        crit = cn.critical_nodes(layers.blocked, path, "theta",
                                                 cost=mult)
                        memo[key] = _polyline_cost(mult, crit)
                    rec["theta_cost"] = memo[key]
                records.append(rec)
    ref = {(r["map"], r["pair"]): r for r in records if r["variant"] == "astar"}
    for r in records:
        a = ref.get((r["map"], r["pair"]))
        ok = r["status"] == "ok" and a is not None and a["status"] == "ok"
        r["cost_ratio"] = r["cost"] / a["cost"] if ok and a["cost"] > 0 else math.nan
        r["theta_ratio"] = r["theta_cost"] / a["theta_cost"] if ok and a["theta_cost"] > 0 \
            else math.nan
        r["exp_ratio"] = r["expanded"] / a["expanded"] if ok and a["expanded"] > 0 else math.nan
    return records


def costmap_table(records: Sequence[dict[str, Any]], variant_list: Sequence[Variant]) -> str:
    """Markdown: per variant, pooled over the costmap maps: raw cost / optimal (median,
    worst), theta critical cost / A* + theta's (median, worst), expansions / A*'s, search
    time; then the per-map medians of cost ratio and expansions."""
    maps = list(dict.fromkeys(r["map"] for r in records))
    rows = []
    for v in variant_list:
        rs = [r for r in records if r["variant"] == v.key and math.isfinite(r["cost_ratio"])]
        if not rs:
            continue
        per_map = [f"{fmt(median(r['cost_ratio'] for r in rs if r['map'] == m), 3)} · "
                   f"{fmt(median(r['exp_ratio'] for r in rs if r['map'] == m), 3)}"
                   for m in maps]
        rows.append([f"`{v.key}`", len(rs), fmt(median(r["cost_ratio"] for r in rs), 4),
                     fmt(max(r["cost_ratio"] for r in rs), 4),
                     fmt(median(r["theta_ratio"] for r in rs), 4),
                     fmt(max(r["theta_ratio"] for r in rs), 4),
                     fmt(median(r["exp_ratio"] for r in rs), 3),
                     fmt(median(r["search_ms"] for r in rs), 1)] + per_map)
    return md_table(["variant", "n", "cost / opt", "cost / opt (worst)",
                     "theta / A*+theta", "theta / A*+theta (worst)", "expansions / A*",
                     "search ms"] + [f"{m}: cost · expansions" for m in maps], rows,
                    ["l"] + ["r"] * (7 + len(maps)))


# ------------------------------------------------------------------------------------------
# Summaries
# ------------------------------------------------------------------------------------------
def summary(records: Sequence[dict[str, Any]]) -> dict[str, float]:
    """Medians over ``records`` (one variant): n, ok, expansion, raw and critical ratios,
    p90 of the theta ratio, times (ms)."""
    ok = [r for r in records if r["status"] == "ok"]
    out: dict[str, float] = dict(n=len(records), ok=len(ok),
                                 exp_ratio=median(r["exp_ratio"] for r in ok),
                                 raw_ratio=median(r["raw_ratio"] for r in ok),
                                 search_ms=median(r["search_ms"] for r in ok))
    for m in CRITICAL_METHODS:
        out[f"{m}_ratio"] = median(r[f"{m}_ratio"] for r in ok)
        out[f"{m}_p90"] = quantile((r[f"{m}_ratio"] for r in ok), 0.9)
        out[f"{m}_ms"] = median(r[f"{m}_ms"] for r in ok)
    return out


def select_records(result: StudyResult, variant: str | None = None, map_name: str | None = None,
                   long: bool | None = None, rng: int | None = None) -> list[dict[str, Any]]:
    """Records matching the given filters (None = any)."""
    return [r for r in result.records
            if (variant is None or r["variant"] == variant)
            and (map_name is None or r["map"] == map_name)
            and (long is None or r["long"] == long)
            and (rng is None or r["range"] == rng)]


def objective(result: StudyResult, variant: str) -> list[dict[str, Any]]:
    """Per map, on the long half: the variant's median critical length / optimal with ITS
    critical method, median expansions / A*'s and whether both objective bounds hold."""
    v = next(x for x in result.variants if x.key == variant)
    rows = []
    for name in result.maps:
        s = summary(select_records(result, variant, name, long=True))
        crit = s[f"{v.critical}_ratio"]
        rows.append(dict(map=name, n=int(s["n"]), ok=int(s["ok"]), critical=crit,
                         expansions=s["exp_ratio"], raw=s["raw_ratio"],
                         meets=bool(crit <= OBJECTIVE_CRITICAL
                                    and s["exp_ratio"] <= OBJECTIVE_EXPANSIONS),
                         median_optimal=result.medians.get(name, math.nan)))
    return rows


def objective_table(result: StudyResult) -> str:
    """Markdown: the objective per map for ``balanced`` (and the proposed preset)."""
    keys = [k for k in ("balanced", "balanced_lm") if any(v.key == k for v in result.variants)]
    per = {k: objective(result, k) for k in keys}
    headers = ["map", "long half: optimal ≥", "n"]
    for k in keys:
        name = "balanced" if k == "balanced" else "proposed"
        headers += [f"{name}: critical / opt", f"{name}: expansions / A*", f"{name}: meets"]
    rows = []
    for i, name in enumerate(result.maps):
        row: list[Any] = [name, fmt(per[keys[0]][i]["median_optimal"], 1), per[keys[0]][i]["n"]]
        for k in keys:
            o = per[k][i]
            row += [fmt(o["critical"], 3), fmt(o["expansions"], 3),
                    "yes" if o["meets"] else "**no**"]
        rows.append(row)
    return md_table(headers, rows, ["l"] + ["r"] * (len(headers) - 1))


def tails(result: StudyResult) -> list[dict[str, Any]]:
    """Per map and variant (not A*), on the long half: critical (theta) length / A* +
    theta's, median and worst, median expansions / A*'s, the worst scenario and whether
    target 3 holds (:data:`TAIL_MEDIAN`, :data:`TAIL_WORST`, :data:`TAIL_EXPANSIONS`)."""
    rows = []
    for v in result.variants:
        if v.key == "astar":
            continue
        for name in result.maps:
            recs = [r for r in select_records(result, v.key, name, long=True)
                    if r["status"] == "ok" and math.isfinite(r["theta_vs_astar"])]
            if not recs:
                continue
            worst = max(recs, key=lambda r: r["theta_vs_astar"])
            med = median(r["theta_vs_astar"] for r in recs)
            exp = median(r["exp_ratio"] for r in recs)
            ref = [r for r in select_records(result, "astar", name, long=True)
                   if r["status"] == "ok" and r["expanded"] > 0]
            floor = median(r["nodes"] / r["expanded"] for r in ref)
            a_exp = {r["scenario"]: r["expanded"] for r in ref}
            scans = [r["scanned"] / a_exp[r["scenario"]] for r in recs
                     if r.get("scanned") and r["scenario"] in a_exp]
            rows.append(dict(map=name, variant=v.key, n=len(recs), median=med, floor=floor,
                             scanned=median(scans) if scans else math.nan,
                             worst=worst["theta_vs_astar"], worst_scenario=worst["scenario"],
                             worst_raw=worst["raw_ratio"], expansions=exp,
                             meets=bool(med <= TAIL_MEDIAN and worst["theta_vs_astar"]
                                        <= TAIL_WORST and exp <= TAIL_EXPANSIONS)))
    return rows


def tails_table(result: StudyResult,
                keys: Sequence[str] = ("balanced", "bounded_wa", "bounded")) -> str:
    """Markdown: :func:`tails` for the presets ``keys`` (in that order)."""
    rows = [[r["map"], f"`{r['variant']}`", r["n"], fmt(r["median"], 4), fmt(r["worst"], 4),
             f"#{r['worst_scenario']} (raw / opt {fmt(r['worst_raw'], 3)})",
             fmt(r["expansions"], 3), fmt(r["scanned"], 3) if math.isfinite(r["scanned"])
             else "-", fmt(r["floor"], 3), "yes" if r["meets"] else "**no**"]
            for k in keys for r in tails(result) if r["variant"] == k]
    return md_table(["map", "preset", "n", "theta / A*+theta (median)",
                     "theta / A*+theta (worst)", "worst scenario", "expansions / A*",
                     "cells scanned / A*'s expansions", "path cells / A*'s expansions",
                     f"target 3 (<= {TAIL_MEDIAN:g}, <= {TAIL_WORST:g}, <= "
                     f"{TAIL_EXPANSIONS:.0%})"], rows, ["l", "l"] + ["r"] * 8)


def tradeoff_table(result: StudyResult, long: bool | None = True, map_name: str | None = None
                   ) -> str:
    """Markdown: one row per variant, medians over the selected records."""
    rows = []
    for v in result.variants:
        s = summary(select_records(result, v.key, map_name, long=long))
        rows.append([f"`{v.key}`", v.label, f"{int(s['ok'])}/{int(s['n'])}", s["exp_ratio"],
                     s["raw_ratio"], s["paper_ratio"], s["theta_ratio"], s["theta_p90"],
                     fmt(s["search_ms"], 1), fmt(s["paper_ms"], 1), fmt(s["theta_ms"], 1)])
    return md_table(["variant", "search", "ok", "expansions / A*", "raw / opt",
                     "critical / opt (paper)", "critical / opt (theta)", "theta p90",
                     "search ms", "paper ms", "theta ms"], rows,
                    ["l", "l"] + ["r"] * 9)


def map_table(result: StudyResult) -> str:
    """Markdown: long half per map, cells 'expansions / A* · critical (theta) / opt'."""
    rows = []
    for v in result.variants:
        row: list[Any] = [f"`{v.key}`"]
        for name in result.maps:
            s = summary(select_records(result, v.key, name, long=True))
            row.append(f"{fmt(s['exp_ratio'], 3)} · {fmt(s['theta_ratio'], 3)}")
        rows.append(row)
    return md_table(["variant"] + list(result.maps), rows, ["l"] + ["r"] * len(result.maps))


def range_table(result: StudyResult) -> str:
    """Markdown: all planned scenarios by optimal-length range (pooled over maps), cells
    'expansions / A* · critical (theta) / opt'."""
    bounds = list(RANGE_EDGES) + [math.inf]
    present = sorted({r["range"] for r in result.records})
    headers = ["variant"] + [length_range_label(bounds[i], bounds[i + 1]) for i in present]
    rows = []
    for v in result.variants:
        row: list[Any] = [f"`{v.key}`"]
        for i in present:
            s = summary(select_records(result, v.key, rng=i))
            row.append(f"{fmt(s['exp_ratio'], 3)} · {fmt(s['theta_ratio'], 3)}")
        rows.append(row)
    counts = ["n"] + [str(len(select_records(result, "astar", rng=i))) for i in present]
    return md_table(headers, [counts] + rows, ["l"] + ["r"] * len(present))


# ------------------------------------------------------------------------------------------
# Figure
# ------------------------------------------------------------------------------------------
def tradeoff_figure(result: StudyResult, path: Path) -> Path:
    """Expansions / A* (log x) vs critical length / optimal (y), one point per variant and
    critical method (hollow = paper, filled = theta, joined by a line), long half; the first
    panel pools all maps, then one panel per map. The dashed box is the trade-off objective."""
    from ..plotting import _pyplot

    plt = _pyplot()
    panels: list[str | None] = [None] + list(result.maps)
    ncols = min(4, len(panels))
    nrows = int(math.ceil(len(panels) / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.6 * nrows + 0.6),
                             squeeze=False)
    from matplotlib.ticker import NullFormatter

    colors = list(plt.get_cmap("tab10").colors) + ["#000000", "#ff00ff"]
    markers = {"astar": "s", "astar_lm": "s", "bidirectional": "^", "balanced": "*",
               "balanced_lm": "D"}
    for ax, name in zip(axes.flat, panels):
        for j, v in enumerate(result.variants):
            s = summary(select_records(result, v.key, name, long=True))
            x = max(s["exp_ratio"], 1e-4) if math.isfinite(s["exp_ratio"]) else math.nan
            ys = [s[f"{m}_ratio"] for m in CRITICAL_METHODS]
            c = colors[j % len(colors)]
            mk = markers.get(v.key, "o")
            ms = 10 if mk == "*" else 6
            ax.plot([x, x], ys, "-", color=c, lw=1, alpha=0.6)
            ax.plot(x, ys[0], mk, mfc="none", mec=c, ms=ms)
            ax.plot(x, ys[1], mk, color=c, ms=ms, label=v.key)
        ax.axvline(OBJECTIVE_EXPANSIONS, color="k", ls="--", lw=0.8)
        ax.axhline(OBJECTIVE_CRITICAL, color="k", ls="--", lw=0.8)
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_title("all maps (pooled)" if name is None else name, fontsize=9)
        ax.set_xlabel("expansions / A* (median)", fontsize=8)
        ax.set_ylabel("critical length / optimal (median)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3, which="both")
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 7), fontsize=7,
               frameon=False, title="variant (filled: theta, hollow: paper critical nodes)",
               title_fontsize=7)
    fig.tight_layout(rect=(0, 0.6 / (3.6 * nrows + 0.6) + 0.04, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


# ------------------------------------------------------------------------------------------
# Report section and console entry
# ------------------------------------------------------------------------------------------
def _variant_list_md(result: StudyResult) -> str:
    lines = []
    for v in result.variants:
        def kwargs(d: dict[str, Any]) -> str:
            return ", ".join(f"{k}={d[k]!r}" for k in sorted(d) if d[k] is not None)

        more = "" if v.costmap is None else f" (costmap mode: `search({kwargs(v.costmap)})`)"
        lines.append(f"- `{v.key}`: {v.label} -- `search({kwargs(v.search)})`{more}, meant "
                     f"with `{v.critical}` critical nodes")
    return "\n".join(lines)


def verdict_text(result: StudyResult) -> str:
    """One paragraph: which maps the shipped and the proposed preset meet."""
    out = []
    for k, name in (("balanced", "The shipped `balanced` preset"),
                    ("balanced_lm", "The proposed preset")):
        if not any(v.key == k for v in result.variants):
            continue
        rows = objective(result, k)
        ok = [r["map"] for r in rows if r["meets"]]
        bad = [f"{r['map']} (critical {fmt(r['critical'], 3)}, expansions "
               f"{fmt(r['expansions'], 3)})" for r in rows if not r["meets"]]
        out.append(f"{name} meets the objective on {len(ok)} of {len(rows)} maps"
                   + (f"; not on {', '.join(bad)}" if bad else "") + ".")
    return " ".join(out)


def body(result: StudyResult, figure: Path | None = None, ctx: BenchContext | None = None) -> str:
    """Markdown of the section."""
    n_sc = len({(r["map"], r["scenario"]) for r in result.records})
    n_long = len({(r["map"], r["scenario"]) for r in result.records if r["long"]})
    parts = [
        f"{len(result.maps)} Moving AI map(s) ({', '.join(result.maps)}), radius 0, lengths in "
        f"cells; {n_sc} scenarios: per map up to {result.n_long} of the LONG HALF (optimal "
        f"length ≥ the map's median) and up to {result.per_range} per optimal-length range, "
        "evenly spaced in the `.scen` file (deterministic). Each scenario is searched by every "
        "variant (one search loop, `planning/search/`) and its raw path reduced by both "
        "critical node methods (`paper`, `theta`); no smoothing. Ratios are per scenario, then "
        "the median: `expansions / A*` = expansions of both directions / optimal A*'s, "
        "`critical / opt` = critical polyline length / the `.scen` optimal 8-connected length "
        "(below 1 is possible: critical segments are any-angle). Run time "
        f"{result.elapsed_s:.0f} s with {result.jobs} process(es)"
        + (" (quick mode)" if result.quick else "") + ".",
        "",
        "Variants:",
        "",
        _variant_list_md(result),
        "",
        f"### Objective: long half of every map, median critical ≤ {OBJECTIVE_CRITICAL:.2f} x "
        f"optimal and median expansions ≤ {OBJECTIVE_EXPANSIONS:.0%} of A*'s",
        "",
        objective_table(result),
        verdict_text(result),
        "",
        "### Tails: critical (theta) length against A* + theta, long half of every map",
        "",
        "Issue 22's target 3: median <= 1 % and worst <= 5 % longer than A* + `theta` on the "
        "same scenario, at <= 10 % of A*'s expansions (median). `bounded` in occupancy mode "
        "is jump point search over 8 landmarks (octile base h): its RAW path is optimal "
        "(bound 1.0, A*'s length); `bounded_wa` is the costmap resolution (weighted A*, w = 1.05 over 8 "
        "landmarks: raw <= 1.05 x optimal), which was the occupancy preset before. After the "
        "any-angle `theta` pass no bound against A* + `theta` holds (the pass shortens two "
        "different raw paths by different amounts), so the worst case is shown. A search "
        "that closes every cell of its path expands at least the path's cells: `path cells / "
        "A*'s expansions` (A*'s path, median) is that floor for A*-like searches; where it is "
        "above 10 % (short open queries) only a search that skips cells can meet the "
        "expansion target. JPS's `expansions` are the jump points it closes; the work of its "
        "scans is the column `cells scanned / A*'s expansions` (cell visits of the jump "
        "scans, a cell visited by two scans counted twice, over A*'s expansions: not the "
        "same unit, each visit is a byte test, each expansion a heap pop and 8 relaxations).",
        "",
        tails_table(result),
        "",
        f"### Trade-off, long half ({n_long} scenarios, all maps pooled)",
        "",
        tradeoff_table(result, long=True),
    ]
    if figure is not None:
        alt = "expansions vs critical length per variant"
        link = ctx.link(figure, alt) if ctx is not None else f"![{alt}]({figure})"
        parts += [link, ""]
    parts += [
        "### Long half per map (expansions / A* · critical (theta) / optimal)",
        "",
        map_table(result),
        "### All planned scenarios by optimal length (expansions / A* · critical (theta) / "
        "optimal)",
        "",
        range_table(result),
    ]
    if result.costmap:
        maps = list(dict.fromkeys(r["map"] for r in result.costmap))
        parts += [
            "### Costmap mode (the variants on the Nav2-style costmaps)",
            "",
            f"Maps: {', '.join(maps)}, as costmaps (inscribed 0.2 m, inflation 0.55 m, "
            "scaling 3, `lethal_cost` 99, `cost_weight` 2), seeded pairs (2 m apart on the "
            "ROS maps, 10 m on the warehouse); the grid search on the cost grid and the "
            "cost-aware `theta` critical nodes. `cost / opt` = raw weighted cost over A*'s "
            "(the optimum), `theta / A*+theta` = weighted length of the critical polyline "
            "over A* + theta's, `expansions / A*` as above; the per-map columns give the "
            "medians of the cost ratio and of the expansions ratio.",
            "",
            costmap_table(result.costmap, result.variants),
        ]
    return "\n".join(parts)


def run(ctx: BenchContext) -> list[Section]:
    """The ``study`` section of ``docs/results.md`` (hook of :mod:`.__main__`)."""
    folder = ctx.maps_dir / "movingai" if ctx.maps_dir is not None else None
    if folder is None or not folder.is_dir():
        return [Section(KEY, TITLE, f"Not run: the Moving AI maps were not found "
                                    f"(looked in `{folder}`).\n")]
    result = run_study(folder, quick=ctx.quick, progress=ctx.progress)
    result.costmap = run_costmap_study(ctx.maps_dir, quick=ctx.quick, variant_list=result.variants,
                                       seed=ctx.seed)
    ctx.data[KEY] = result
    fig = tradeoff_figure(result, ctx.figure("study_tradeoff.png"))
    return [Section(KEY, TITLE, body(result, fig, ctx), [fig])]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m biastar_ms_ros.bench.study",
                                description="Trade-off study (the balanced preset) over the Moving AI maps "
                                            "(prints the tables).")
    p.add_argument("--maps", type=Path, default=DEFAULT_SHARED_MAPS / "movingai",
                   help="folder of the Moving AI .map/.scen files "
                        f"(default {DEFAULT_SHARED_MAPS / 'movingai'})")
    p.add_argument("--quick", action="store_true",
                   help=f"only {QUICK_MAP}, {QUICK_N_LONG} long-half scenarios (the tests)")
    p.add_argument("--long", type=int, default=None,
                   help=f"long-half scenarios per map (default {N_LONG})")
    p.add_argument("--per-range", type=int, default=None,
                   help=f"extra scenarios per map and length range (default {PER_RANGE})")
    p.add_argument("--jobs", type=int, default=None,
                   help="worker processes (default: cores, at most 2; 1 in quick mode)")
    p.add_argument("--plot", type=Path, default=None, help="also write the figure here (PNG)")
    p.add_argument("--no-costmap", action="store_true",
                   help="skip the costmap mode (the variants on the ROS maps' costmaps and "
                        "the seeded warehouse)")
    p.add_argument("--no-progress", action="store_true", help="no progress on stderr")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    if not args.maps.is_dir():
        print(f"Moving AI maps not found: {args.maps}", file=sys.stderr)
        return 2
    result = run_study(args.maps, quick=args.quick, n_long=args.long, per_range=args.per_range,
                       jobs=args.jobs, progress=not args.no_progress)
    if not args.no_costmap:
        result.costmap = run_costmap_study(args.maps.parent, quick=args.quick,
                                           variant_list=result.variants)
    if args.plot is not None:
        tradeoff_figure(result, args.plot)
    print(body(result, args.plot))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = ["CRITICAL_METHODS", "KEY", "PROPOSED_PRESET", "StudyResult", "TITLE", "Variant",
           "costmap_table", "main", "objective", "run", "run_costmap_study", "run_study",
           "select", "tails", "tails_table", "variants"]
