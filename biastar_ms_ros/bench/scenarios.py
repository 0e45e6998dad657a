"""Running many start/goal pairs through the planner and summarising them.

Used by the Moving AI section (reference length = the ``.scen`` optimum) and
the ROS map section (reference length = A*'s length, which is optimal under
the movement rule). Every plan goes through :class:`~..planning.planner.Planner`
with the full pipeline (search -> critical nodes -> minimum snap), exactly what
users get; a record keeps only scalars (no arrays), so thousands fit in memory.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Callable, Sequence

from ..planning.grid import GridMap
from ..planning.planner import ALGORITHMS, PlannerConfig, Planner, PlanResult
from .common import ALGORITHM_LABELS, fmt, length_range_label, md_table, median, pct, quantile


def bench_algorithms() -> list[str]:
    """The compared algorithms: the paper's three and, where the planner has it, the
    ``balanced`` preset (weighted BiA* with landmarks and the theta critical nodes)."""
    algos = ["astar", "bidirectional", "optimized"]
    if "balanced" in ALGORITHMS:
        algos.append("balanced")
    return algos


def record(result: PlanResult) -> dict[str, Any]:
    """Scalars of one plan: status, expansions, nodes, lengths (metres, = cells on a
    resolution-1 map), turns, stage times (ms) and smoothing outcome."""
    m = result.metrics
    info = result.smoother_info or {}
    t = result.times_ms
    return dict(
        status=result.status,
        expanded=int(m.get("expanded", 0)),
        raw_nodes=int(m.get("raw_nodes", 0)),
        critical_nodes=int(m.get("critical_nodes", 0)),
        raw_length=float(m.get("raw_length_m", math.nan)),
        critical_length=float(m.get("critical_length_m", math.nan)),
        smoothed_length=float(m.get("smoothed_length_m", math.nan)),
        raw_turns=int(m.get("raw_turns", 0)),
        critical_turns=int(m.get("critical_turns", 0)),
        search_ms=float(t.get("search", math.nan)),
        critical_ms=float(t.get("critical", math.nan)),
        smooth_ms=float(t.get("smooth", math.nan)),
        total_ms=float(t.get("total", math.nan)),
        collision_free=bool(info.get("collision_free", False)),
        fallback=info.get("fallback"),
        collision_fixes=int(m.get("collision_fixes", 0)),
        min_clearance=float(m.get("min_clearance_m", math.nan)),
    )


def smooth_ok(rec: dict[str, Any]) -> bool:
    """The minimum snap trajectory itself was used: collision free, no stops, no stop-and-turn."""
    return (rec["status"] == "ok" and rec["collision_free"]
            and rec["fallback"] not in ("stops", "stop_and_turn"))


def smooth_stops(rec: dict[str, Any]) -> bool:
    """Minimum snap with stops at the segments the repair could not clear (fallback 'stops')."""
    return rec["status"] == "ok" and rec["collision_free"] and rec["fallback"] == "stops"


@dataclass
class Pair:
    """One start/goal query: cells ``(row, col)``, reference length (metres) if known, label."""

    map: str
    start: tuple[int, int]
    goal: tuple[int, int]
    reference: float = math.nan
    tag: str = ""


def run_pairs(grid: GridMap, pairs: Sequence[Pair], base: PlannerConfig,
              algorithms: Sequence[str], tick: Callable[[], None] | None = None
              ) -> list[dict[str, Any]]:
    """Plan every pair with every algorithm on ``grid``; one record per (pair, algorithm).

    Records carry ``map``, ``pair`` (index), ``algorithm``, ``reference`` and the fields of
    :func:`record`. ``tick`` is called after each pair (progress bar).
    """
    planner = Planner(base)
    planner.prepare(grid)
    configs = {a: replace(base, algorithm=a) for a in algorithms}
    out = []
    for i, p in enumerate(pairs):
        s = grid.cell_to_world(*p.start)
        g = grid.cell_to_world(*p.goal)
        for a in algorithms:
            rec = record(planner.plan(grid, s, g, config=configs[a]))
            rec.update(map=p.map, pair=i, algorithm=a, reference=p.reference, tag=p.tag,
                       start=p.start, goal=p.goal)
            out.append(rec)
        if tick is not None:
            tick()
    return out


def add_ratios(records: list[dict[str, Any]], reference_from_astar: bool = False) -> None:
    """Add ``raw_ratio`` / ``critical_ratio`` (length / reference) and ``exp_ratio``
    (expansions / A*'s on the same pair) to every record, in place.

    With ``reference_from_astar`` the reference length of a pair is A*'s raw length.
    """
    astar = {(r["map"], r["pair"]): r for r in records if r["algorithm"] == "astar"}
    for r in records:
        a = astar.get((r["map"], r["pair"]))
        if reference_from_astar:
            r["reference"] = a["raw_length"] if a is not None and a["status"] == "ok" else math.nan
        ref = r["reference"]
        ok = r["status"] == "ok" and ref > 0
        r["raw_ratio"] = r["raw_length"] / ref if ok else math.nan
        r["critical_ratio"] = r["critical_length"] / ref if ok else math.nan
        r["exp_ratio"] = (r["expanded"] / a["expanded"]
                          if ok and a is not None and a["status"] == "ok" and a["expanded"] > 0
                          else math.nan)


def range_index(length: float, edges: Sequence[float]) -> int:
    """Index i with edges[i] <= length < edges[i + 1] (the last range is open)."""
    for i in range(len(edges) - 1, -1, -1):
        if length >= edges[i]:
            return i
    return 0


SUMMARY_HEADERS = ["algorithm", "n", "success", "raw / ref (median)", "raw / ref (p90)",
                   "critical / ref (median)", "expansions / A* (median)", "search ms (median)",
                   "total ms (median)", "min snap used", "with stops"]


def summary_row(recs: Sequence[dict[str, Any]], algorithm: str) -> list[Any]:
    """One table row over ``recs`` (all of one algorithm)."""
    ok = [r for r in recs if r["status"] == "ok"]
    return [ALGORITHM_LABELS.get(algorithm, algorithm), len(recs), pct(len(ok), len(recs)),
            median(r["raw_ratio"] for r in ok), quantile((r["raw_ratio"] for r in ok), 0.9),
            median(r["critical_ratio"] for r in ok), median(r["exp_ratio"] for r in ok),
            fmt(median(r["search_ms"] for r in ok), 2), fmt(median(r["total_ms"] for r in ok), 1),
            pct(sum(smooth_ok(r) for r in ok), len(ok)),
            pct(sum(smooth_stops(r) for r in ok), len(ok))]


def grouped_table(records: Sequence[dict[str, Any]], group: Callable[[dict[str, Any]], Any],
                  groups: Sequence[tuple[Any, str]], algorithms: Sequence[str],
                  group_header: str) -> str:
    """Markdown table with one block of rows per group (``(value, label)``) and algorithm."""
    rows = []
    for value, label in groups:
        sel = [r for r in records if group(r) == value]
        if not sel:
            continue
        for a in algorithms:
            recs = [r for r in sel if r["algorithm"] == a]
            if recs:
                rows.append([label] + summary_row(recs, a))
    return md_table([group_header] + SUMMARY_HEADERS, rows,
                    ["l", "l"] + ["r"] * (len(SUMMARY_HEADERS) - 1))


def range_groups(edges: Sequence[float], unit: str = "") -> list[tuple[int, str]]:
    """``(index, label)`` of the ranges ``[edges[i], edges[i+1])``."""
    bounds = list(edges) + [math.inf]
    return [(i, length_range_label(bounds[i], bounds[i + 1], unit)) for i in range(len(edges))]


def overall(records: Sequence[dict[str, Any]], algorithm: str) -> dict[str, float]:
    """Headline numbers of one algorithm over all records."""
    recs = [r for r in records if r["algorithm"] == algorithm]
    ok = [r for r in recs if r["status"] == "ok"]
    return dict(n=len(recs), ok=len(ok),
                raw_ratio=median(r["raw_ratio"] for r in ok),
                raw_ratio_p90=quantile((r["raw_ratio"] for r in ok), 0.9),
                raw_ratio_max=max((r["raw_ratio"] for r in ok if math.isfinite(r["raw_ratio"])),
                                  default=math.nan),
                critical_ratio=median(r["critical_ratio"] for r in ok),
                exp_ratio=median(r["exp_ratio"] for r in ok),
                search_ms=median(r["search_ms"] for r in ok),
                total_ms=median(r["total_ms"] for r in ok),
                smooth_ok=sum(smooth_ok(r) for r in ok),
                smooth_stops=sum(smooth_stops(r) for r in ok),
                optimal=sum(1 for r in ok if r["raw_ratio"] <= 1.0 + 1e-4))
