"""Saved plans, compared bit for bit across a refactor (a check, not a benchmark).

``python benchmarks/golden_plans.py save out/golden.npz`` plans a fixed, seeded set of queries
(the demo map, paper-style maps, the shared ROS maps as occupancy grids and as costmaps, the
shared Moving AI maps) with the default, corridor, balanced and A* pipelines and stores every
status, cell path, world path and trajectory sample; ``... check out/golden.npz`` plans them
again and reports every difference larger than ``--atol`` (default 1e-12). Exit status 1 when
anything differs. Uses only the public planning API, imported from wherever it lives, so the
same script runs on both sides of a module move. Plans run without a time limit that could
bind (600 s) so a loaded machine gives the same answers.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SHARED = ROOT.parent / "shared" / "maps"


def _first(*names: str):
    """The first importable ``module:attr`` of ``names``."""
    for spec in names:
        mod, attr = spec.split(":")
        try:
            return getattr(importlib.import_module(mod), attr)
        except (ImportError, AttributeError):
            continue
    raise ImportError(f"none of {names} is importable")


def _api():
    planner = importlib.import_module("biastar_ms_ros.planning.planner")
    load_map = _first("biastar_ms_ros.io:load_map", "biastar_ms_ros.planning.io:load_map",
                      "biastar_ms_ros.planning.map_io:load_map")
    load_scen = _first("biastar_ms_ros.io:load_movingai_scen",
                       "biastar_ms_ros.planning.io:load_movingai_scen",
                       "biastar_ms_ros.planning.map_io:load_movingai_scen")
    to_costmap = _first("biastar_ms_ros.planning.costmap:inflate_to_costmap")
    inflate = _first("biastar_ms_ros.planning.inflation:inflate",
                     "biastar_ms_ros.planning.grid:inflate")
    pairs = _first("biastar_ms_ros.planning.labels:sample_free_pairs",
                   "biastar_ms_ros.bench.sampling:sample_free_pairs",
                   "biastar_ms_ros.planning.sampling:sample_free_pairs",
                   "biastar_ms_ros.planning.grid:sample_free_pairs")
    paper = _first("biastar_ms_ros.io.paper_maps:paper_scenario",
                   "biastar_ms_ros.planning.paper_maps:paper_scenario")
    demo = _first("biastar_ms_ros.io.paper_maps:demo_scenario",
                  "biastar_ms_ros.planning.paper_maps:demo_scenario")
    return planner, load_map, load_scen, to_costmap, inflate, pairs, paper, demo


PIPELINES = {
    "default": {},
    "corridor": {"smoother": "corridor"},
    "balanced": {"algorithm": "balanced"},
    "astar_theta": {"algorithm": "astar", "critical_method": "theta"},
    "bezier": {"smoother": "bezier"},
}


def cases(quick: bool = False):
    """(name, grid, start, goal, config overrides) of every saved plan."""
    planner, load_map, load_scen, to_costmap, inflate, pairs, paper, demo = _api()
    out = []
    g, s, t = demo()
    out.append(("demo", g, s, t, {}))
    for size, seed in ((60, 1), (100, 2)):
        g, s, t = paper(size, seed)
        out.append((f"paper{size}_{seed}", g, s, t, {}))
    if SHARED.is_dir():
        for name in ("tb3_sandbox", "depot"):
            g = load_map(SHARED / "ros" / f"{name}.yaml")
            prs = pairs(inflate(g, 0.2), 2 if quick else 3, seed=7, min_distance_m=2.0)
            for i, (s, t) in enumerate(prs):
                out.append((f"{name}_{i}", g, s, t, {}))
            cm = to_costmap(g, 0.2)
            for i, (s, t) in enumerate(prs[:2]):
                out.append((f"{name}_costmap_{i}", cm, s, t, {"map_kind": "costmap"}))
        for name in ("arena", "Berlin_0_256", "maze512-1-0"):
            mp = SHARED / "movingai" / f"{name}.map"
            g = load_map(mp)
            scen = load_scen(Path(str(mp) + ".scen"))
            picks = [scen[len(scen) // 2], scen[-1]] if not quick else [scen[len(scen) // 2]]
            for i, sc in enumerate(picks):
                s = g.cell_to_world(*sc.start_cell)
                t = g.cell_to_world(*sc.goal_cell)
                out.append((f"{name}_{i}", g, s, t, {"robot_radius_m": 0.0}))
    return planner, out


def run(quick: bool = False) -> dict[str, np.ndarray]:
    planner, items = cases(quick)
    arrays: dict[str, np.ndarray] = {}
    for name, grid, start, goal, extra in items:
        for pname, over in PIPELINES.items():
            if "costmap" in name and pname == "bezier":
                continue
            cfg = planner.PlannerConfig(**{**over, **extra, "time_limit_s": 600.0})
            res = planner.Planner(cfg).plan(grid, start, goal)
            key = f"{name}/{pname}"
            arrays[f"{key}/status"] = np.array(res.status)
            arrays[f"{key}/raw_cells"] = np.asarray(res.raw_cells)
            arrays[f"{key}/critical_cells"] = np.asarray(res.critical_cells)
            arrays[f"{key}/smoothed"] = np.asarray(res.smoothed)
            arrays[f"{key}/smoothed_times_s"] = np.asarray(res.smoothed_times_s)
            tr = res.trajectory
            if tr is not None:
                for f in ("t", "x", "y", "vx", "vy", "ax", "ay", "jx", "jy", "heading"):
                    arrays[f"{key}/traj_{f}"] = np.asarray(getattr(tr, f))
            for m in ("expanded", "raw_length_m", "critical_length_m"):
                if m in res.metrics:
                    arrays[f"{key}/m_{m}"] = np.asarray(res.metrics[m])
    return arrays


def compare(saved: dict[str, np.ndarray], now: dict[str, np.ndarray], atol: float) -> list[str]:
    diffs = []
    for k in sorted(set(saved) | set(now)):
        if k not in saved or k not in now:
            diffs.append(f"{k}: only in {'saved' if k in saved else 'new'}")
            continue
        a, b = saved[k], now[k]
        if a.dtype.kind in "US" or b.dtype.kind in "US":
            if str(a) != str(b):
                diffs.append(f"{k}: {a} -> {b}")
        elif a.shape != b.shape:
            diffs.append(f"{k}: shape {a.shape} -> {b.shape}")
        elif a.size and float(np.max(np.abs(a.astype(float) - b.astype(float)))) > atol:
            diffs.append(f"{k}: max diff {float(np.max(np.abs(a - b))):.3g}")
    return diffs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=("save", "check"))
    ap.add_argument("file")
    ap.add_argument("--atol", type=float, default=1e-12)
    ap.add_argument("--quick", action="store_true", help="fewer queries (a minute less)")
    a = ap.parse_args(argv)
    now = run(a.quick)
    if a.mode == "save":
        Path(a.file).parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(a.file, **now)
        n = sum(1 for k in now if k.endswith("/status"))
        print(f"saved {n} plans ({len(now)} arrays) to {a.file}")
        return 0
    saved = dict(np.load(a.file, allow_pickle=False))
    diffs = compare(saved, now, a.atol)
    n = sum(1 for k in now if k.endswith("/status"))
    for d in diffs[:50]:
        print(d)
    print(f"{n} plans, {len(diffs)} differences (atol {a.atol:g})")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
