"""The paper's experiment (Zhang & An, Sec. IV, Fig. 4-7) on the seeded paper-style maps.

Maps: :func:`~..io.paper_maps.paper_scenario` for 40, 60, 80 and 100
cells per side (seed = size, resolution 1 m per cell, so metres = cells), the
same maps that ship as ``biastar_ms_ros/data/maps/paper_<size>.yaml``.
Protection radius one cell (``robot_radius_m = resolution``), start near
cell (0, 0), goal near the opposite corner.

* Fig. 4: A*, bidirectional A*, optimized BiA* (+ ``balanced`` where the
  planner has it): expanded nodes, path nodes, length, turns, search time
  (median of several repeats of the search stage).
* Fig. 5 / 6: critical node retention (the planner's ``critical_method``,
  ``paper`` for the three paper algorithms) on each raw path: nodes and length
  before / after.
* Fig. 7: over the critical nodes of the optimized BiA* path plus their
  quarter points and midpoints (``extra_control_points=True``): minimum snap
  as solved (:func:`~..planning.smoothing.min_snap.solve.minimum_snap`, no collision repair),
  minimum snap with the planner's collision repair loop (``smooth_safe``),
  and the paper's global Bézier curve, whose collisions are only reported.
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from ..planning.inflation import InflatedGrid
from ..planning.metrics import trajectory_metrics
from ..planning.smoothing.errors import MinSnapError
from ..planning.smoothing.min_snap.solve import add_extra_control_points, minimum_snap
from ..io.paper_maps import PAPER_SIZES, paper_scenario
from ..planning.planner import Planner, PlannerConfig, PlanResult
from ..planning.trajectory import Limits, Trajectory
from . import figures
from .common import ALGORITHM_LABELS, BenchContext, Section, fmt, md_table, median
from .scenarios import bench_algorithms, record

KEY = "paper"
TITLE = "The paper's experiment (Sec. IV, Fig. 4-7)"
#: Repeats of the search stage for the reported (median) search time.
SEARCH_REPEATS = 7
QUICK_SEARCH_REPEATS = 3


def base_config(resolution: float) -> PlannerConfig:
    """Planner settings of the paper experiment: one-cell radius, generous time limit."""
    return PlannerConfig(robot_radius_m=resolution, time_limit_s=60.0)


def _samples_in_collision(inflated: InflatedGrid, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per sample (N, 2 metres): (in the inflation zone or an obstacle, inside an obstacle)."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    bad = ~inflated.points_free(xy)
    cells, inside = inflated.grid.world_to_cells(xy)
    in_obstacle = ~inside | inflated.occupied[cells[:, 0], cells[:, 1]]
    return bad, in_obstacle


def _smoother_row(name: str, traj: Trajectory, metrics: dict[str, Any], inflated: InflatedGrid,
                  control_points: int, note: str) -> dict[str, Any]:
    pts = traj.positions()
    bad, obst = _samples_in_collision(inflated, pts)
    clearance = inflated.clearance_m(pts) if len(pts) else np.zeros(0)
    return dict(smoother=name, control_points=control_points, knots=control_points,
                samples=len(pts),
                bad=int(bad.sum()), in_obstacle=int(obst.sum()),
                min_clearance=float(clearance.min()) if clearance.size else math.nan,
                max_curvature=float(metrics.get("max_curvature", math.nan)),
                jerk=float(metrics.get("integrated_jerk_sq", math.nan)),
                snap=float(metrics.get("integrated_snap_sq", math.nan)),
                duration=float(metrics.get("duration", traj.duration_s)),
                length=float(metrics.get("length", math.nan)),
                note=note, xy=pts, bad_mask=bad)


def _failed_row(name: str, control_points: int, why: str) -> dict[str, Any]:
    """A smoother that produced no trajectory (shown as FAILED, never hidden)."""
    return dict(smoother=name, control_points=control_points, knots=0, samples=0, bad=0,
                in_obstacle=0,
                min_clearance=math.nan, max_curvature=math.nan, jerk=math.nan, snap=math.nan,
                duration=math.nan, length=math.nan, note=f"FAILED: {why[:100]}",
                xy=np.zeros((0, 2)), bad_mask=np.zeros(0, bool), failed=True)


def _planner_smoother_row(name: str, res: PlanResult, inflated: InflatedGrid) -> dict[str, Any]:
    if not res.ok or res.trajectory is None:
        return _failed_row(name, 0, f"{res.status}: {res.message}")
    m = res.metrics
    metrics = dict(max_curvature=m.get("max_curvature"), integrated_jerk_sq=m.get(
        "integrated_jerk_sq"), integrated_snap_sq=m.get("integrated_snap_sq"),
        duration=m.get("duration_s"), length=m.get("smoothed_length_m"))
    info = res.smoother_info
    note = []
    if m.get("collision_fixes"):
        note.append(f"{m['collision_fixes']} midpoint(s) inserted")
    if info.get("fallback"):
        note.append(f"fell back to {info['fallback']}")
    if not info.get("collision_free", True):
        note.append("reported NOT collision free")
    row = _smoother_row(name, res.trajectory, metrics, inflated, 0, "; ".join(note) or "–")
    row["knots"] = int(info.get("control_points", 0))
    if info.get("collision_free") and row["bad"] > 0:
        row["note"] = ("; ".join(note + ["the planner's own check (curve samples <= 0.5 cell "
                                         "apart) passed; these trajectory samples did not"]))
    return row


def smoothing_rows(grid, start, goal, limits: Limits, period_s: float
                   ) -> tuple[list[dict[str, Any]], PlanResult, InflatedGrid]:
    """The Fig. 7 comparison on one map: rows of smoother metrics over the critical nodes of
    the optimized BiA* path."""
    cfg = replace(base_config(grid.resolution), algorithm="optimized",
                  max_velocity=limits.max_velocity, max_acceleration=limits.max_acceleration,
                  sample_period_s=period_s)
    planner = Planner(cfg)
    inflated = planner.prepare(grid)
    rows = []
    repaired = planner.plan(grid, start, goal, config=replace(cfg, extra_control_points=True))
    crit = repaired.critical
    n_extra = len(add_extra_control_points(crit))
    if not repaired.ok:
        raise RuntimeError(f"paper map: optimized BiA* plan failed: {repaired.status} "
                           f"({repaired.message})")
    # 1. minimum snap as solved (no collision repair).
    name = "minimum snap, no repair (`minimum_snap`)"
    try:
        poly = minimum_snap(crit, limits, extra_control_points=True)
        traj = poly.sample(period_s)
        rows.append(_smoother_row(name, traj, trajectory_metrics(traj, polynomial=poly),
                                  inflated, n_extra, "raw QP solution"))
        rows[-1]["knots"] = poly.num_segments + 1
    except (MinSnapError, ValueError) as exc:  # reported, not fatal: the planner falls back
        rows.append(_failed_row(name, n_extra, f"{type(exc).__name__}: {exc}"))
    # 2. minimum snap with the planner's collision repair loop.
    rows.append(_planner_smoother_row("minimum snap + repair (planner, `smooth_safe`)",
                                      repaired, inflated))
    rows[-1]["control_points"] = n_extra
    # 3. the paper's Bezier baseline.
    bez = planner.plan(grid, start, goal, config=replace(cfg, extra_control_points=True,
                                                         smoother="bezier"))
    rows.append(_planner_smoother_row("Bézier (paper baseline, planner)", bez, inflated))
    rows[-1]["control_points"] = n_extra
    # 4. the planner's default: minimum snap + repair over the critical nodes only.
    default = planner.plan(grid, start, goal)
    rows.append(_planner_smoother_row("minimum snap + repair, critical nodes only "
                                      "(planner default)", default, inflated))
    rows[-1]["control_points"] = len(default.critical)
    return rows, repaired, inflated


def run(ctx: BenchContext) -> list[Section]:
    """Run the experiment and return its section."""
    sizes = (PAPER_SIZES[0],) if ctx.quick else PAPER_SIZES
    algos = bench_algorithms()
    repeats = QUICK_SEARCH_REPEATS if ctx.quick else SEARCH_REPEATS
    results: dict[tuple[int, str], PlanResult] = {}
    recs: dict[tuple[int, str], dict[str, Any]] = {}
    inflated_of: dict[int, InflatedGrid] = {}
    smoothing: dict[int, list[dict[str, Any]]] = {}
    smooth_plan: dict[int, tuple[PlanResult, InflatedGrid]] = {}
    limits = Limits(max_velocity=PlannerConfig.max_velocity,
                    max_acceleration=PlannerConfig.max_acceleration)
    period = PlannerConfig.sample_period_s
    with ctx.progress_bar(len(sizes) * (len(algos) + 1), "paper maps") as bar:
        for size in sizes:
            grid, start, goal = paper_scenario(size)
            cfg = base_config(grid.resolution)
            planner = Planner(cfg)
            inflated_of[size] = planner.prepare(grid)
            for a in algos:
                acfg = replace(cfg, algorithm=a)
                res = planner.plan(grid, start, goal, config=acfg)
                rec = record(res)
                # Search time: median over repeats of the search stage alone.
                quick_cfg = replace(acfg, smoother="none")
                times = [rec["search_ms"]] + [
                    planner.plan(grid, start, goal, config=quick_cfg).times_ms.get("search",
                                                                                  math.nan)
                    for _ in range(repeats - 1)]
                rec["search_ms"] = median(times)
                results[(size, a)], recs[(size, a)] = res, rec
                bar.update(note=f"{size} {a}")
            smoothing[size], repaired, inf = smoothing_rows(grid, start, goal, limits, period)
            smooth_plan[size] = (repaired, inf)
            bar.update(note=f"{size} smoothing")
    ctx.data[KEY] = dict(records=recs, smoothing=smoothing, sizes=sizes, algorithms=algos)

    figs = _figures(ctx, sizes, algos, results, recs, inflated_of, smoothing, smooth_plan)
    body = _body(ctx, sizes, algos, recs, smoothing, figs, repeats)
    return [Section(KEY, TITLE, body, list(figs.values()))]


# ------------------------------------------------------------------------------------------
def _figures(ctx, sizes, algos, results, recs, inflated_of, smoothing, smooth_plan):
    figs = {}
    for size in sizes:
        panels = []
        for a in algos:
            r = recs[(size, a)]
            panels.append((inflated_of[size], results[(size, a)],
                           f"{ALGORITHM_LABELS[a]}\nexpanded {r['expanded']}, "
                           f"length {r['raw_length']:.1f}, turns {r['raw_turns']}"))
        figs[f"fig4_{size}"] = figures.plan_panels(
            ctx.figure(f"paper_fig4_search_{size}.png"), panels, ncols=len(algos),
            show=("raw",), suptitle=f"Fig. 4 equivalent: {size} x {size} map, radius 1 cell "
                                    "(expanded nodes and raw paths)")
    panels = []
    for size in sizes:
        for a in algos[:3]:
            r = recs[(size, a)]
            panels.append((inflated_of[size], results[(size, a)],
                           f"{size}x{size} {ALGORITHM_LABELS[a]}: nodes {r['raw_nodes']}"
                           f"->{r['critical_nodes']},\nlength {r['raw_length']:.1f}"
                           f"->{r['critical_length']:.1f}"))
    figs["fig5"] = figures.plan_panels(ctx.figure("paper_fig5_critical.png"), panels, ncols=3,
                                       show=("raw", "critical"), show_expanded=False,
                                       panel_inches=3.3,
                                       suptitle="Fig. 5 equivalent: raw (pink) and critical "
                                                "(red, yellow nodes) paths")
    values = {k: {(s, a): recs[(s, a)][k] for s in sizes for a in algos}
              for k in ("expanded", "search_ms", "raw_nodes", "critical_nodes", "raw_length",
                        "critical_length")}
    figs["fig6"] = figures.paper_bars(ctx.figure("paper_fig6_bars.png"), sizes, algos,
                                      ALGORITHM_LABELS, values)
    panels = []
    styles = [("#1f3fbf", "-"), ("#2ca02c", "-"), ("#9467bd", "--")]
    names = ["minimum snap (no repair)", "minimum snap + repair", "Bézier"]
    for size in sizes:
        repaired, inf = smooth_plan[size]
        rows = smoothing[size][:3]
        curves = [(name, row["xy"], row["bad_mask"], c, st)
                  for name, row, (c, st) in zip(names, rows, styles)]
        panels.append(dict(inflated=inf, critical=repaired.critical,
                           control=add_extra_control_points(repaired.critical), curves=curves,
                           start_cell=repaired.start_cell, goal_cell=repaired.goal_cell,
                           title=f"{size} x {size}: optimized BiA* critical path + quarter "
                                 "points / midpoints"))
    figs["fig7"] = figures.smoothing_panels(ctx.figure("paper_fig7_smoothing.png"), panels,
                                            ncols=2)
    return figs


def _g(x: float) -> str:
    """3 significant digits (jerk / snap integrals span many orders of magnitude)."""
    return f"{x:.3g}" if math.isfinite(x) else fmt(x)


def _body(ctx, sizes, algos, recs, smoothing, figs, repeats) -> str:
    L = ALGORITHM_LABELS
    out = [
        "Seeded paper-style maps (`paper_scenario(size)`, seed = size, 1 m per cell so lengths "
        "are in cells; shipped as `biastar_ms_ros/data/maps/paper_<size>.yaml`), protection "
        "radius one cell, start near the corner (0, 0), goal near the opposite corner. Every "
        "plan is one `Planner.plan` call (search -> critical nodes -> smoothing) with the "
        "planner's defaults otherwise; search time is the median of "
        f"{repeats} runs of the search stage (numba-compiled loops on a shared machine, so compare ratios, not the paper's "
        "MATLAB milliseconds).",
        "",
        "### Search (Fig. 4)",
        "",
    ]
    rows = []
    for s in sizes:
        base = recs[(s, "astar")]
        for a in algos:
            r = recs[(s, a)]
            rows.append([f"{s} x {s}", L[a], r["status"], r["expanded"],
                         r["expanded"] / base["expanded"] if base["expanded"] else math.nan,
                         r["raw_nodes"], r["raw_length"],
                         r["raw_length"] / base["raw_length"] if base["raw_length"] else math.nan,
                         r["raw_turns"], fmt(r["search_ms"], 2)])
    out.append(md_table(["map", "algorithm", "status", "expanded", "expanded / A*", "path nodes",
                         "length", "length / A*", "turns", "search ms"], rows,
                        ["l", "l", "l"] + ["r"] * 7))
    out.append("A* with the Euclidean heuristic is optimal under the movement rule, so "
               "`length / A*` is the suboptimality.\n")
    for s in sizes:
        out.append(ctx.link(figs[f"fig4_{s}"], f"Fig. 4 equivalent, {s} x {s}") + "\n")
    out += ["", "### Critical node retention (Fig. 5, 6)", ""]
    rows = []
    for s in sizes:
        for a in algos:
            r = recs[(s, a)]
            rows.append([f"{s} x {s}", L[a], r["raw_nodes"], r["critical_nodes"],
                         r["raw_length"], r["critical_length"],
                         r["critical_length"] / r["raw_length"] if r["raw_length"] else math.nan,
                         r["critical_length"] / recs[(s, "astar")]["critical_length"],
                         r["raw_turns"], r["critical_turns"]])
    out.append(md_table(["map", "algorithm", "raw nodes", "critical nodes", "raw length",
                         "critical length", "critical / raw", "critical / A* critical",
                         "raw turns", "critical turns"], rows, ["l", "l"] + ["r"] * 8))
    crit = {a: PlannerConfig(algorithm=a).resolved().critical_method for a in algos}
    out.append("Critical node method per algorithm: "
               + ", ".join(f"{L[a]}: `{m}`" for a, m in crit.items()) + ".\n")
    out.append(ctx.link(figs["fig5"], "Fig. 5 equivalent") + "\n")
    out.append(ctx.link(figs["fig6"], "Fig. 6 equivalent") + "\n")
    out += ["", "### Minimum snap vs Bézier (Fig. 7)", ""]
    out.append(
        "Control points: the critical nodes of the optimized BiA* path plus the quarter points "
        "and midpoints of every segment (`extra_control_points=True`), as in the paper's "
        "comparison; the last row is the planner's default (critical nodes only). `curve "
        "knots` are the points the curve is actually built on: minimum snap splits long "
        "segments into pieces (`split_long_segments`) and the repair loop inserts midpoints; "
        "the Bézier curve uses the control points as they are (degree = count - 1). Limits "
        f"v ≤ {PlannerConfig.max_velocity} m/s, a ≤ {PlannerConfig.max_acceleration} m/s², "
        f"samples every {PlannerConfig.sample_period_s} s. `in inflation zone` counts "
        "trajectory samples whose cell is blocked in the inflated map (obstacle or within one "
        "cell of it), `in obstacle` those inside an obstacle cell. Clearance is the distance "
        "from a sample's cell centre to the nearest obstacle cell centre (a free cell has "
        "clearance > 1 cell here). Curvature is evaluated where the speed exceeds 5 % of its "
        "maximum (minimum snap slows down at sharp corners, which is where its maximum "
        "occurs). ∫jerk² / ∫snap² are exact for polynomials; for Bézier they come from the "
        "sampled trajectory; the stop-and-turn fallback has infinite jerk.\n")
    rows = []
    for s in sizes:
        for r in smoothing[s]:
            rows.append([f"{s} x {s}", r["smoother"], r["control_points"], r["knots"],
                         f"{r['bad']}/{r['samples']}", r["in_obstacle"],
                         fmt(r["min_clearance"], 2), fmt(r["max_curvature"], 3),
                         _g(r["jerk"]), _g(r["snap"]), fmt(r["duration"], 1),
                         fmt(r["length"], 1), r["note"]])
    out.append(md_table(["map", "smoother", "control points", "curve knots", "in inflation zone",
                         "in obstacle",
                         "min clearance", "max curvature (1/m)", "∫jerk²", "∫snap²",
                         "duration s", "length", "note"], rows,
                        ["l", "l"] + ["r"] * 10 + ["l"]))
    out.append(ctx.link(figs["fig7"], "Fig. 7 equivalent") + "\n")
    return "\n".join(out)
