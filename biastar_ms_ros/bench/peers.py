"""Optional: other grid A* implementations on the same grids and start/goal pairs.

Peers (``pip install -r requirements-bench.txt``; the bench runs without them):

* ``nano-astar`` (C++ A*, nanobind): ``nano_astar.astar(grid, start, goal,
  heuristic='octile', diagonal=True)``; documented as 8-connected, diagonal
  cost sqrt(2), no corner cutting.
* ``pathfinding`` (python-pathfinding, pure Python): ``AStarFinder`` with
  ``DiagonalMovement.only_when_no_obstacle`` (a diagonal step needs both side
  cells walkable -- our rule; ``if_at_most_one_obstacle`` and ``always``
  would cut corners), octile heuristic.

Before lengths are compared, :func:`movement_rule_checks` runs each peer on
tiny grids that tell the rules apart (diagonal squeeze, one side blocked,
open diagonal), and every returned path is checked with our
:func:`~..planning.grid.path_is_valid`. Our side of every time ratio is the
planner's search stage (``times_ms['search']``, A* and optimized BiA*), run
right before the peer on the same pair so both see the same machine load.
Peers get the planner's inflated ``blocked`` grid.
"""
from __future__ import annotations

import importlib
import math
import time
from dataclasses import replace
from typing import Any, Callable

import numpy as np

from ..planning.grid import path_is_valid
from ..planning.polyline import path_length
from ..planning.planner import Planner, PlannerConfig
from .common import BenchContext, Section, fmt, md_table, median, pct

KEY = "peers"
TITLE = "Peers (optional benchmark extra)"
#: python-pathfinding is pure Python: at most this many pairs per map.
PATHFINDING_PAIRS_PER_MAP = 12
QUICK_PATHFINDING_PAIRS = 4


# ------------------------------------------------------------------------------------------
# Peer adapters: blocked (H, W) bool, start/goal (row, col) -> (path (N, 2) | None, expanded)
# ------------------------------------------------------------------------------------------
class NanoAstar:
    name = "nano-astar"
    module = "nano_astar"

    def __init__(self) -> None:
        self.mod = importlib.import_module("nano_astar")
        self.version = getattr(self.mod, "__version__", "?")

    def prepare(self, blocked: np.ndarray) -> Any:
        return np.ascontiguousarray(blocked.astype(np.uint8))

    def solve(self, prepared: Any, start, goal):
        r = self.mod.astar(prepared, start, goal, heuristic="octile", diagonal=True)
        return None if r is None else np.asarray(r[0], dtype=np.int64)

    def expanded(self, prepared: Any, start, goal) -> int:
        r = self.mod.astar(prepared, start, goal, heuristic="octile", diagonal=True,
                           return_history=True)
        return -1 if r is None else int(len(r[2]))


class PythonPathfinding:
    name = "python-pathfinding"
    module = "pathfinding"

    def __init__(self) -> None:
        from pathfinding.core.diagonal_movement import DiagonalMovement
        from pathfinding.core.grid import Grid
        from pathfinding.finder.a_star import AStarFinder
        self.version = _dist_version("pathfinding")
        self._grid, self._finder = Grid, AStarFinder
        self._diag = DiagonalMovement.only_when_no_obstacle
        self._runs = 0

    def prepare(self, blocked: np.ndarray) -> Any:
        return self._grid(matrix=(~blocked).astype(np.int8).tolist())  # >0 = walkable

    def solve(self, grid: Any, start, goal):
        finder = self._finder(diagonal_movement=self._diag)
        path, runs = finder.find_path(grid.node(start[1], start[0]), grid.node(goal[1], goal[0]),
                                      grid)
        self._runs = int(runs)
        if not path:
            return None
        return np.array([(n.y, n.x) for n in path], dtype=np.int64)

    def expanded(self, grid: Any, start, goal) -> int:
        return self._runs  # iterations of the last solve (one node closed per iteration)


PEERS: tuple[type, ...] = (NanoAstar, PythonPathfinding)


def _dist_version(dist: str) -> str:
    try:
        from importlib.metadata import version
        return version(dist)
    except Exception:  # noqa: BLE001
        return "?"


def load_peers() -> tuple[list[Any], dict[str, str]]:
    """Instances of the installed peers, and ``name -> reason`` for the missing ones."""
    found, missing = [], {}
    for cls in PEERS:
        try:
            found.append(cls())
        except ImportError as exc:
            missing[cls.name] = f"not installed ({exc.name or exc})"
        except Exception as exc:  # noqa: BLE001 - a broken install is reported, not fatal
            missing[cls.name] = f"unusable ({type(exc).__name__}: {exc})"
    return found, missing


# ------------------------------------------------------------------------------------------
# Movement rule checks
# ------------------------------------------------------------------------------------------
def _rule_cases() -> list[tuple[str, np.ndarray, tuple[int, int], tuple[int, int], float]]:
    """(description, blocked, start, goal, expected length under OUR rule; inf = no path)."""
    squeeze = np.array([[0, 1], [1, 0]], bool)
    one_side = np.array([[0, 1], [0, 0]], bool)
    open3 = np.zeros((3, 3), bool)
    return [
        ("diagonal between two blocked side cells", squeeze, (0, 0), (1, 1), math.inf),
        ("diagonal past one blocked side cell", one_side, (0, 0), (1, 1), 2.0),
        ("open diagonal, 2 steps", open3, (0, 0), (2, 2), 2.0 * math.sqrt(2.0)),
    ]


def movement_rule_checks(peer: Any) -> list[tuple[str, str, str, bool]]:
    """Per case: (description, expected, got, same as ours)."""
    out = []
    for desc, blocked, s, g, expected in _rule_cases():
        path = peer.solve(peer.prepare(blocked), s, g)
        got = math.inf if path is None else path_length(path.astype(float))
        ok = (math.isinf(expected) and math.isinf(got)) or abs(got - expected) < 1e-9
        out.append((desc, "no path" if math.isinf(expected) else f"{expected:.3f}",
                    "no path" if math.isinf(got) else f"{got:.3f}", ok))
    return out


# ------------------------------------------------------------------------------------------
def _pairs_from(ctx: BenchContext) -> list[tuple[str, Any, list, PlannerConfig]]:
    """(map name, grid, pairs, base config) of the Moving AI and ROS sections' runs,
    recomputed deterministically when those sections were not run in this process."""
    out = []
    for key, mod_name in (("movingai", "movingai"), ("rosmaps", "rosmaps")):
        data = ctx.data.get(key)
        if data is None:
            mod = importlib.import_module(f"biastar_ms_ros.bench.{mod_name}")
            probe = BenchContext(ctx.out_dir, ctx.maps_dir, ctx.quick, ctx.seed, False,
                                 ctx.per_range, ctx.ros_pairs)
            data = _pairs_only(mod, probe)
        if data is None:
            continue
        for name, grid in data["grids"].items():
            out.append((f"{key}/{name}", grid, data["pairs"][name], data["base"]))
    return out


def _pairs_only(mod, ctx: BenchContext):
    """Pairs of a section without planning them (Moving AI subsample / ROS random pairs)."""
    from .. import io as map_io
    from .scenarios import Pair
    if mod.KEY == "movingai":
        folder = ctx.maps_dir / "movingai" if ctx.maps_dir is not None else None
        if folder is None or not folder.is_dir():
            return None
        files = mod.map_files(folder)
        per_range = ctx.per_range
        if ctx.quick:
            files = [f for f in files if f[0].stem == mod.QUICK_MAP] or files[:1]
            per_range = mod.QUICK_PER_RANGE
        grids, pairs = {}, {}
        for mpath, spath in files:
            grids[mpath.stem] = map_io.load_movingai_map(mpath)
            pairs[mpath.stem] = [Pair(mpath.stem, sc.start_cell, sc.goal_cell, sc.optimal)
                                 for sc in mod.subsample(map_io.load_movingai_scen(spath),
                                                         per_range)]
        return dict(grids=grids, pairs=pairs,
                    base=PlannerConfig(robot_radius_m=0.0, time_limit_s=mod.TIME_LIMIT_S))
    folder = ctx.maps_dir / "ros" if ctx.maps_dir is not None else None
    names = [n for n in (mod.QUICK_MAPS if ctx.quick else mod.MAPS)
             if folder is not None and (folder / f"{n}.yaml").is_file()]
    if not names:
        return None
    base = PlannerConfig(robot_radius_m=mod.RADIUS_M, time_limit_s=30.0)
    grids, pairs = {}, {}
    for n in names:
        grids[n] = map_io.load_map_server_yaml(folder / f"{n}.yaml")
        pairs[n] = mod.random_pairs(Planner(base).prepare(grids[n]),
                                    mod.QUICK_PAIRS if ctx.quick else ctx.ros_pairs, ctx.seed, n)
    return dict(grids=grids, pairs=pairs, base=base)


def _timed(fn: Callable[[], Any]) -> tuple[Any, float]:
    t = time.perf_counter()
    out = fn()
    return out, (time.perf_counter() - t) * 1e3


def run(ctx: BenchContext) -> list[Section]:
    peers, missing = load_peers()
    lines = [
        "Other A* implementations on the same grids (the planner's inflated `blocked` grid) and "
        "the same start/goal pairs as the two sections above. Install them with "
        "`pip install -r requirements-bench.txt`; each missing one is reported as not installed.",
        "",
    ]
    status_rows = [[p.name, f"installed ({p.version})"] for p in peers]
    status_rows += [[name, why] for name, why in missing.items()]
    lines.append(md_table(["peer", "status"], status_rows, ["l", "l"]))
    if not peers:
        lines.append("No peer is installed, so there is nothing to compare.\n")
        return [Section(KEY, TITLE, "\n".join(lines))]

    lines += ["### Movement rules", "",
              "Each peer on tiny grids whose answers differ between movement rules (ours: "
              "8-connected, cost 1 / sqrt(2), a diagonal step needs both side cells free):", ""]
    rule_rows, rules_ok = [], {}
    for p in peers:
        checks = movement_rule_checks(p)
        rules_ok[p.name] = all(c[3] for c in checks)
        rule_rows += [[p.name, d, e, g, "yes" if ok else "**NO**"] for d, e, g, ok in checks]
    lines.append(md_table(["peer", "case", "our rule", "peer's answer", "same"], rule_rows,
                          ["l", "l", "r", "r", "l"]))

    jobs = _pairs_from(ctx)
    if not jobs:
        lines.append("No maps found, so there are no pairs to compare on.\n")
        return [Section(KEY, TITLE, "\n".join(lines))]
    pf_limit = QUICK_PATHFINDING_PAIRS if ctx.quick else PATHFINDING_PAIRS_PER_MAP
    stats: dict[str, list[dict[str, Any]]] = {p.name: [] for p in peers}
    prep_ms: dict[str, list[float]] = {p.name: [] for p in peers}
    total = sum(len(pairs) for _, _, pairs, _ in jobs)
    with ctx.progress_bar(total, "peers") as bar:
        for name, grid, pairs, base in jobs:
            planner = Planner(replace(base, smoother="none", critical_method="none"))
            blocked = planner.prepare(grid).blocked
            cfg_a = replace(planner.config, algorithm="astar")
            cfg_o = replace(planner.config, algorithm="optimized")
            prepared = {}
            for p in peers:
                prepared[p.name], ms = _timed(lambda p=p: p.prepare(blocked))
                prep_ms[p.name].append(ms)
            pf_pick = set(np.unique(np.linspace(0, len(pairs) - 1, min(pf_limit, len(pairs)))
                                    .round().astype(int)).tolist()) if pairs else set()
            for i, pair in enumerate(pairs):
                s, g = grid.cell_to_world(*pair.start), grid.cell_to_world(*pair.goal)
                ours = planner.plan(grid, s, g, config=cfg_a)
                opt = planner.plan(grid, s, g, config=cfg_o)
                for p in peers:
                    if p.name == PythonPathfinding.name and i not in pf_pick:
                        continue
                    path, ms = _timed(lambda p=p: p.solve(prepared[p.name], pair.start,
                                                          pair.goal))
                    exp = p.expanded(prepared[p.name], pair.start, pair.goal)
                    length = math.inf if path is None else path_length(
                        path.astype(float)) * grid.resolution
                    stats[p.name].append(dict(
                        map=name, ok_ours=ours.ok, found=path is not None,
                        valid=path is not None and path_is_valid(blocked, path)
                        and tuple(path[0]) == pair.start and tuple(path[-1]) == pair.goal,
                        same_length=ours.ok and path is not None and abs(
                            length - ours.metrics["raw_length_m"]) <= 1e-9 * max(1.0, length),
                        ms=ms, ours_ms=ours.times_ms.get("search", math.nan),
                        opt_ms=opt.times_ms.get("search", math.nan) if opt.ok else math.nan,
                        expanded=exp, ours_expanded=ours.metrics.get("expanded", 0)))
                bar.update(note=name)

    lines += ["### Same pairs", "",
              "Times are one call each (ms); ratios are per pair, then the median. "
              "`peer / our A*` > 1 means the peer is slower. Our A* uses the Euclidean "
              "heuristic, the peers octile (both admissible, so all lengths should be optimal "
              "and equal; expansions differ with the heuristic and tie-breaking). "
              "python-pathfinding's time includes the reset of every node that its "
              "`find_path` does before each search; nano-astar's expansions come from a "
              "second, untimed call with `return_history=True`.", ""]
    rows = []
    for p in peers:
        recs = stats[p.name]
        maps = sorted({r["map"] for r in recs})
        for m in maps + ["all"]:
            sel = [r for r in recs if m == "all" or r["map"] == m]
            if not sel:
                continue
            rows.append([p.name, m, len(sel), pct(sum(r["found"] for r in sel), len(sel)),
                         pct(sum(r["valid"] for r in sel), len(sel)),
                         pct(sum(r["same_length"] for r in sel), len(sel)),
                         fmt(median(r["ms"] for r in sel), 3),
                         fmt(median(r["ours_ms"] for r in sel), 3),
                         fmt(median(r["ms"] / r["ours_ms"] for r in sel if r["ours_ms"] > 0), 3),
                         fmt(median(r["ms"] / r["opt_ms"] for r in sel if r["opt_ms"] > 0), 3),
                         fmt(median(r["expanded"] / r["ours_expanded"] for r in sel
                                    if r["ours_expanded"] > 0 and r["expanded"] >= 0), 3)])
    lines.append(md_table(["peer", "maps", "pairs", "path found", "valid under our rule",
                           "length = our A*", "peer ms (median)", "our A* ms (median)",
                           "peer / our A* time", "peer / our optimized time",
                           "peer / our A* expansions"], rows, ["l", "l"] + ["r"] * 9))
    prep_rows = [[p.name, fmt(median(prep_ms[p.name]), 2), fmt(max(prep_ms[p.name]), 2)]
                 for p in peers]
    lines += ["Grid preparation per map, not included above (ms): nano-astar converts to a "
              "contiguous uint8 array, python-pathfinding builds one node object per cell; our "
              "planner's inflation and search grid are cached per map the same way.", "",
              md_table(["peer", "median ms per map", "max ms"], prep_rows)]
    for p in peers:
        verdict = ("same movement rule as ours (checked), so lengths are comparable"
                   if rules_ok[p.name] else "a DIFFERENT movement rule: lengths are not "
                                            "comparable")
        lines.append(f"- {p.name}: {verdict}.")
    lines.append("")
    ctx.data[KEY] = dict(stats=stats, rules_ok=rules_ok, missing=missing)
    return [Section(KEY, TITLE, "\n".join(lines))]
