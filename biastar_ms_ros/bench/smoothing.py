"""The smoothers side by side on the same critical paths (issue 13): corridor, minimum snap,
Bezier and stop-and-turn.

Cases: seeded pairs on the shared ROS maps (radius 0.2 m, v = a = 0.5), the long queries
(top decile by optimal length) of every shared Moving AI map (radius 0, v = a = 1 in cells)
and a thin 12 m L-shaped corridor with knots every 0.8 m (v = a = 0.5).  For each case the
critical path of the paper's pipeline is smoothed by every smoother with ``smooth_safe``
(the planner's call), timed, and checked independently: the curve sampled every quarter
cell against the inflated grid, the exact (root-found) speed and acceleration maxima
against the limits, rest at both ends.  The duration is compared with the trapezoid bound
critical length / v_max + v_max / a_max and with stop-and-turn on the same path.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import numpy as np

from .. import io as map_io
from ..planning.grid import GridMap
from ..planning.inflation import InflatedGrid
from ..planning.metrics import trajectory_metrics
from ..planning.planner import Planner, PlannerConfig
from ..planning.smoothing.bezier import bezier_evaluate
from ..planning.smoothing import smooth_safe
from ..planning.polyline import densify_polyline
from ..planning.trajectory import Limits
from .common import BenchContext, Section, fmt, md_table, median

KEY = "smoothing"
TITLE = "Smoothers on the same critical paths: corridor, minimum snap, Bézier, stop-and-turn"
METHODS = ("corridor", "minimum_snap", "bezier", "none")
LABELS = {"corridor": "corridor", "minimum_snap": "minimum snap", "bezier": "Bézier",
          "none": "stop-and-turn"}
ROS_MAPS = ("tb3_sandbox", "depot")


@dataclass
class Case:
    """One critical path to smooth (metres, map frame) on its inflated grid."""

    group: str  # 'ros', 'movingai', 'thin_l'
    name: str
    inflated: InflatedGrid
    critical: np.ndarray
    limits: Limits
    cells: float  # path length in cells (for 'longest' selections)


def thin_l_case() -> Case:
    """An L of 5.7 m + 6 m in corridors 0.6 m wide at 5 cm cells, radius 0.2 m (a free strip
    of 4 cells), with a knot every 0.8 m along both legs (the collinear knots of issue 3's
    closing note), v = a = 0.5."""
    res, size = 0.05, 140
    data = np.full((size, size), 100, dtype=np.int8)
    data[4:16, 5:131] = 0  # horizontal leg, centre row 10
    data[4:136, 119:131] = 0  # vertical leg, centre col 125
    grid = GridMap(width=size, height=size, resolution=res, data=data)
    inflated = Planner(PlannerConfig(robot_radius_m=0.2)).prepare(grid)
    start, corner, goal = (np.array(grid.cell_to_world(*c)) for c in ((10, 11), (10, 125), (130, 125)))
    knots = [start]
    for a, b in ((start, corner), (corner, goal)):
        n = int(math.ceil(np.hypot(*(b - a)) / 0.8))
        knots += [a + (b - a) * k / n for k in range(1, n + 1)]
    pts = np.vstack(knots)
    return Case("thin_l", "thin L 11.7 m", inflated, pts, Limits(0.5, 0.5), 234.0)


def cases(maps_dir: Optional[Path], ros_pairs: int = 10, movingai_per_map: int = 5,
          seed: int = 1) -> list[Case]:
    """The benchmark's cases (critical paths of the default pipeline)."""
    out = [thin_l_case()]
    if maps_dir is None:
        return out
    from .rosmaps import random_pairs

    ros = maps_dir / "ros"
    for name in ROS_MAPS:
        if not (ros / f"{name}.yaml").is_file():
            continue
        grid = map_io.load_map_server_yaml(ros / f"{name}.yaml")
        planner = Planner(PlannerConfig(robot_radius_m=0.2, smoother="none", time_limit_s=60))
        inflated = planner.prepare(grid)
        for p in random_pairs(inflated, ros_pairs, seed, name):
            r = planner.plan(grid, grid.cell_to_world(*p.start), grid.cell_to_world(*p.goal))
            if r.ok and len(r.critical) >= 2:
                out.append(Case("ros", name, inflated, r.critical, Limits(0.5, 0.5),
                                r.metrics["critical_length_m"] / grid.resolution))
    mai = maps_dir / "movingai"
    for mpath in sorted(mai.glob("*.map")) if mai.is_dir() else []:
        grid = map_io.load_movingai_map(mpath)
        scen = map_io.load_movingai_scen(mpath.with_suffix(".map.scen"))
        scen = sorted(scen, key=lambda s: s.optimal)
        top = scen[int(0.9 * len(scen)):]
        pick = [top[int(i * (len(top) - 1) / max(1, movingai_per_map - 1))]
                for i in range(min(movingai_per_map, len(top)))]
        planner = Planner(PlannerConfig(robot_radius_m=0.0, smoother="none", time_limit_s=60))
        inflated = planner.prepare(grid)
        for sc in pick:
            r = planner.plan(grid, grid.cell_to_world(*sc.start_cell), grid.cell_to_world(*sc.goal_cell))
            if r.ok and len(r.critical) >= 2:
                out.append(Case("movingai", mpath.stem, inflated, r.critical, Limits(1.0, 1.0),
                                float(sc.optimal)))
    return out


def dense_positions(sm, quarter_cell_m: float) -> np.ndarray:
    """The smoothed curve sampled at most a quarter cell apart (independent of the
    smoother's own collision samples)."""
    if sm.polynomial is not None:
        poly = sm.polynomial
        vmax = max(poly.max_speed(), 1e-12)
        n = int(math.ceil(poly.duration_s * vmax / quarter_cell_m)) + 2
        if n > 5_000_000:
            n = 5_000_000
        return poly.evaluate(np.linspace(0.0, poly.duration_s, n))
    if sm.method == "bezier":
        ctrl = sm.control_points
        bound = float(np.max(np.hypot(*np.diff(ctrl, axis=0).T))) * (len(ctrl) - 1)
        return bezier_evaluate(ctrl, np.linspace(0.0, 1.0, int(bound / quarter_cell_m) + 2))
    return densify_polyline(sm.trajectory.positions(), quarter_cell_m)


def run_case(case: Case, sample_period_s: float = 0.1) -> list[dict[str, Any]]:
    """Rows (one per smoother) for one case."""
    inflated, lim = case.inflated, case.limits
    res = inflated.grid.resolution
    bound = (float(np.hypot(*np.diff(case.critical, axis=0).T).sum()) / lim.max_velocity
             + lim.max_velocity / lim.max_acceleration)
    rows = []
    for method in METHODS:
        t0 = time.perf_counter()
        sm = smooth_safe(case.critical, lim, inflated.points_free, 0.5 * res, method=method,
                         inflated=inflated, sample_period_s=sample_period_s)
        ms = (time.perf_counter() - t0) * 1e3
        if sm.status != "ok":  # e.g. more control points than the smoother takes: a row
            nan = math.nan     # that counts as not smooth, never hidden
            rows.append(dict(group=case.group, map=case.name, method=method, ms=ms,
                             fallback=sm.status, free=False, limits_ok=False, at_rest=False,
                             duration=nan, ratio=nan, curvature=nan, curvature_m=nan, snap=nan,
                             boxes=0, cells=case.cells, sm=sm))
            continue
        m = trajectory_metrics(sm.trajectory, polynomial=sm.polynomial)
        tr = sm.trajectory
        dense_free = bool(inflated.points_free(dense_positions(sm, 0.25 * res)).all())
        tol = 1e-6
        limits_ok = (m["max_speed"] <= lim.max_velocity * (1 + tol)
                     and m["max_acceleration"] <= lim.max_acceleration * (1 + tol))
        at_rest = bool(np.allclose([tr.vx[[0, -1]], tr.vy[[0, -1]]], 0.0, atol=1e-9 * lim.max_velocity))
        rows.append(dict(group=case.group, map=case.name, method=method, ms=ms,
                         fallback=sm.fallback, free=dense_free and sm.collision_free,
                         limits_ok=limits_ok, at_rest=at_rest, duration=tr.duration_s,
                         ratio=tr.duration_s / bound, curvature=m["max_curvature"] * res,
                         curvature_m=m["max_curvature"], snap=m["integrated_snap_sq"],
                         boxes=len(sm.corridor.boxes) if sm.corridor is not None else 0,
                         cells=case.cells, sm=sm))
    stop = next(r["duration"] for r in rows if r["method"] == "none")
    for r in rows:
        r["vs_stop"] = r["duration"] / stop
    return rows


def targets(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The numbers of issue 13's targets for ``corridor``."""
    cor = [r for r in rows if r["method"] == "corridor"]
    ok = [r for r in cor if r["fallback"] is None and r["free"] and r["limits_ok"] and r["at_rest"]]
    ros = [r for r in cor if r["group"] == "ros"]
    ros_ms = [r for r in rows if r["method"] == "minimum_snap" and r["group"] == "ros"]
    mai = [r for r in cor if r["group"] == "movingai" and r["cells"] >= 1024]
    out = dict(
        plans=len(cor), smooth_ok=len(ok),
        ratio_median=median(r["ratio"] for r in cor),
        slower_than_stop=sum(r["vs_stop"] > 1.0 + 1e-9 for r in cor),
        thin_l=[(r["ratio"], r["vs_stop"]) for r in cor if r["group"] == "thin_l"],
        ros_ms_median=median(r["ms"] for r in ros) if ros else math.nan,
        mai_long_ms_median=median(r["ms"] for r in mai) if mai else math.nan,
        mai_long=len(mai),
        curvature_gain=(median(r["curvature_m"] for r in ros_ms) / median(r["curvature_m"] for r in ros)
                        if ros else math.nan))
    return out


def table(rows: list[dict[str, Any]]) -> str:
    """Markdown: per group and smoother, the medians and counts."""
    head = ["cases", "smoother", "plans", "no fallback + free + limits + rest",
            "duration / bound (median)", "slower than stop-and-turn", "time ms (median / max)",
            "max curvature 1/m (median)", "snap integral (median)"]
    out = []
    for group, label in (("ros", "ROS maps"), ("movingai", "Moving AI long"), ("thin_l", "thin L")):
        for method in METHODS:
            rs = [r for r in rows if r["group"] == group and r["method"] == method]
            if not rs:
                continue
            good = sum(r["fallback"] is None and r["free"] and r["limits_ok"] and r["at_rest"] for r in rs)
            out.append([label, LABELS[method], len(rs), good, fmt(median(r["ratio"] for r in rs)),
                        sum(r["vs_stop"] > 1 + 1e-9 for r in rs),
                        f"{fmt(median(r['ms'] for r in rs))} / {fmt(max(r['ms'] for r in rs))}",
                        fmt(median(r["curvature_m"] for r in rs)),
                        fmt(median(r["snap"] for r in rs))])
    return md_table(head, out)


def boxes_figure(path: Path, rows: list[dict[str, Any]], cases_: list[Case]) -> Path:
    """Up to two ROS cases and the thin L: the corridor's boxes, its curve and minimum snap's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    picks = [c for c in cases_ if c.group == "ros"][:2] + [c for c in cases_ if c.group == "thin_l"]
    fig, axes = plt.subplots(1, len(picks), figsize=(5.5 * len(picks), 5.0), squeeze=False)
    for ax, case in zip(axes[0], picks):
        rs = {r["method"]: r for r in rows if r["map"] == case.name and r["sm"].status == "ok"
              and np.array_equal(r["sm"].trajectory.positions()[0], case.critical[0])}
        grid = case.inflated.grid
        lo = case.critical.min(axis=0) - 0.6
        hi = case.critical.max(axis=0) + 0.6
        corners = grid.grid_to_world(np.array([[0, 0], [grid.height, grid.width]]))
        ax.imshow(case.inflated.blocked, origin="lower", cmap="Greys", alpha=0.6,
                  extent=(corners[0, 0], corners[1, 0], corners[0, 1], corners[1, 1]))
        cor = rs.get("corridor")
        if cor is not None and cor["sm"].corridor is not None:
            for rect in cor["sm"].corridor.world_rectangles(grid):
                ax.add_patch(Polygon(rect, closed=True, fill=True, alpha=0.12, edgecolor="tab:blue",
                                     facecolor="tab:blue", lw=0.8))
        ax.plot(case.critical[:, 0], case.critical[:, 1], "k.--", lw=0.8, label="critical path")
        for method, color in (("corridor", "tab:blue"), ("minimum_snap", "tab:red")):
            if method in rs:
                p = rs[method]["sm"].trajectory.positions()
                ax.plot(p[:, 0], p[:, 1], color=color, lw=1.5,
                        label=f"{LABELS[method]} ({rs[method]['duration']:.1f} s)")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_title(case.name, fontsize=9)
        ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def summary_lines(t: dict[str, Any]) -> list[str]:
    """The issue-13 targets as text lines."""
    return [
        f"1. smooth, no fallback, dense-free, within limits, at rest: {t['smooth_ok']} / {t['plans']}",
        f"2. duration / (L / v + v / a) median {t['ratio_median']:.3f} (target <= 1.10); "
        f"slower than stop-and-turn on {t['slower_than_stop']} of {t['plans']}; thin L: "
        + ", ".join(f"ratio {a:.3f}, vs stop-and-turn {b:.3f}" for a, b in t["thin_l"]),
        f"3. smoothing time median {t['ros_ms_median']:.1f} ms on the ROS maps (target <= 20), "
        f"{t['mai_long_ms_median']:.1f} ms on {t['mai_long']} Moving AI queries >= 1024 cells "
        "(target <= 50)",
        f"4. max curvature median, minimum snap / corridor on the ROS maps: "
        f"{t['curvature_gain']:.2f} x (target >= 3)",
    ]


def run(ctx: BenchContext) -> list[Section]:
    cs = cases(ctx.maps_dir, ros_pairs=2 if ctx.quick else 10, movingai_per_map=1 if ctx.quick else 5,
               seed=ctx.seed)
    if ctx.quick:
        cs = [c for c in cs if c.group != "movingai"][:3]
    rows = [r for c in cs for r in run_case(c)]
    t = targets(rows)
    png = boxes_figure(ctx.figure("smoothing_corridor.png"), rows, cs)
    body = (__doc__.split("\n\n", 1)[1] + "\n" + table(rows) + "\n\nTargets of issue 13 for "
            "`corridor` (this run):\n\n" + "\n".join(summary_lines(t)) + "\n\n"
            + ctx.link(png, "corridor boxes and curves") + "\n")
    return [Section(KEY, TITLE, body, [png])]
