"""Search stage benchmark: time, expansions and microseconds per expansion.

For every search variant (A*, bidirectional with the paper / exact stop rule, the paper's
optimized BiA* and its weighting / target variants) prints, per map, over a set of queries:
the median wall time (ms), median expansions, median us per expansion, the aggregate
us per expansion (total time / total expansions) and the median path length relative to A*
(1.000 = optimal).

Maps: the shared Moving AI maps (``../shared/maps/movingai``, if present; scenarios spread
evenly over each .scen file), and seeded synthetic grids of 100, 500, 1000, 2000 cells square:
``random`` (20 % blocked cells) and ``maze`` (recursive-backtracker maze, corridors 1 cell
wide).  Then the 1000 x 1000 corner-to-corner timing of the default optimized search (20 %
random obstacles; target < 30 ms) and the peak RSS of 4000 x 4000 plans, each in a fresh
subprocess (``resource.getrusage``; target < 1 GiB).

``--target1`` (issue 12, target 1): plain A* against nano-astar (a C++ A*, a peer from
requirements-bench.txt) in the same run on the same grids: per shared Moving AI map, the
median time over the long queries (top decile by optimal length), each query timed as the
best of 3, every length checked equal to ours Euclidean (1e-6) and to the .scen optimum
(printed to 3 decimals or more: 1e-4 relative).  Both run with both base
heuristics: ours with ``distance='euclidean'`` (the paper's h, the default) and
``distance='octile'``, nano-astar with its octile heuristic (the peer as the report runs it)
and its Euclidean one (the same expansions as our Euclidean A*, so that ratio is the time
per expansion).  Issue 23's targets: ours octile / nano-astar octile <= 1.0 and ours
Euclidean <= 1.25 x nano-astar on every map (ns/exp is ours octile's time per expansion).
``--max-queries N`` takes N long queries per map evenly spaced by length (a quicker run),
``--repeats N`` the best of N, ``--maps`` some maps only.

    python benchmarks/bench_search.py            # full run, a few minutes on 2 cores
    python benchmarks/bench_search.py --quick    # about a minute
"""
from __future__ import annotations

import argparse
import math
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy import ndimage

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from biastar_ms_ros.planning.search import SearchGrid, search  # noqa: E402

MOVINGAI = Path(os.environ.get("BIASTAR_SHARED_MAPS", REPO.parent / "shared" / "maps")) / "movingai"

#: name -> keyword arguments of search()
VARIANTS: dict[str, dict] = {
    "astar": dict(algorithm="astar"),
    "bidir-paper": dict(algorithm="bidirectional", stop_rule="paper"),
    "bidir-exact": dict(algorithm="bidirectional", stop_rule="exact"),
    "optimized": dict(algorithm="optimized"),  # exp weighting, target current, paper rule
    "opt-end": dict(algorithm="optimized", target="end"),
    "opt-normexp-end": dict(algorithm="optimized", heuristic="normalized_exp", target="end"),
    "opt-w1.5": dict(algorithm="optimized", heuristic="weighted", weight=1.5),
}


def rss_mb() -> float:
    """Peak resident set size of this process in MiB: ``resource.getrusage`` (KiB on Linux).

    Caveat: on Linux ru_maxrss survives exec, so in a subprocess it starts at the parent's RSS
    at fork time; :func:`hwm_mb` does not have that problem."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def hwm_mb() -> float:
    """Peak RSS of this process image in MiB from /proc/self/status VmHWM (nan elsewhere)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return math.nan


def interpreter() -> str:
    """The interpreter build, which moves these numbers by ~25 %: e.g. Debian 12's
    /usr/bin/python3.11 (static, PGO + LTO) vs a default pyenv build (shared libpython,
    neither)."""
    try:
        with open("/proc/self/maps") as fh:
            shared = "libpython.so" if "libpython" in fh.read() else "libpython linked in"
    except OSError:
        shared = "libpython: unknown"
    return (f"python {sys.version.split()[0]} ({sys.executable} -> "
            f"{Path(sys.executable).resolve()}, {shared})")


# ---------------------------------------------------------------------------------------------
# Maps and queries
# ---------------------------------------------------------------------------------------------
def random_grid(n: int, seed: int, density: float = 0.2) -> np.ndarray:
    """Seeded (n, n) bool grid with ``density`` blocked cells, the 3x3 corners kept free."""
    rng = np.random.default_rng(seed)
    blocked = rng.random((n, n)) < density
    blocked[:3, :3] = blocked[:3, -3:] = blocked[-3:, :3] = blocked[-3:, -3:] = False
    return blocked


def maze_grid(n: int, seed: int) -> np.ndarray:
    """Seeded (n, n) perfect maze (iterative recursive backtracker), corridors 1 cell wide."""
    rng = np.random.default_rng(seed)
    cr, cc = (n - 1) // 2, (n - 1) // 2  # lattice cells at odd coordinates
    blocked = np.ones((n, n), dtype=bool)
    visited = np.zeros((cr, cc), dtype=bool)
    stack = [(0, 0)]
    visited[0, 0] = True
    blocked[1, 1] = False
    steps = ((0, 1), (1, 0), (0, -1), (-1, 0))
    choices = rng.integers(0, 24, size=cr * cc * 2)  # pre-drawn permutation picks
    perms = [(a, b, c, d) for a in range(4) for b in range(4) for c in range(4) for d in range(4)
             if len({a, b, c, d}) == 4]
    k = 0
    while stack:
        r, c = stack[-1]
        order = perms[choices[k % len(choices)]]
        k += 1
        for i in order:
            dr, dc = steps[i]
            nr, nc = r + dr, c + dc
            if 0 <= nr < cr and 0 <= nc < cc and not visited[nr, nc]:
                visited[nr, nc] = True
                blocked[2 * r + 1 + dr, 2 * c + 1 + dc] = False
                blocked[2 * nr + 1, 2 * nc + 1] = False
                stack.append((nr, nc))
                break
        else:
            stack.pop()
    return blocked


def random_queries(blocked: np.ndarray, count: int, seed: int) -> list[tuple[tuple, tuple]]:
    """``count`` seeded start/goal pairs in the largest component (4-connected free cells are
    exactly the components under the no-corner-cutting 8-connected rule), at least a quarter
    of the map's side apart."""
    labels, nlab = ndimage.label(~blocked)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    cells = np.argwhere(labels == int(np.argmax(sizes)))
    rng = np.random.default_rng(seed)
    min_d = max(blocked.shape) / 4
    out: list[tuple[tuple, tuple]] = []
    while len(out) < count:
        a, b = cells[rng.integers(len(cells), size=2)]
        if math.hypot(*(a - b)) >= min_d:
            out.append(((int(a[0]), int(a[1])), (int(b[0]), int(b[1]))))
    return out


def movingai_cases(per_map: int) -> list[tuple[str, np.ndarray, list]]:
    if not MOVINGAI.is_dir():
        print(f"(no Moving AI maps at {MOVINGAI}; skipping them)")
        return []
    from biastar_ms_ros import io as map_io

    cases = []
    for path in sorted(MOVINGAI.glob("*.map")):
        grid = map_io.load_movingai_map(path)
        scen = map_io.load_movingai_scen(str(path) + ".scen")
        idx = np.linspace(0, len(scen) - 1, per_map).round().astype(int)
        queries = [(scen[i].start_cell, scen[i].goal_cell) for i in sorted(set(idx.tolist()))]
        cases.append((path.stem, np.asarray(grid.data) != 0, queries))
    return cases


# ---------------------------------------------------------------------------------------------
# Measurement
# ---------------------------------------------------------------------------------------------
def bench_map(name: str, blocked: np.ndarray, queries: list, variants: list[str],
              summary: dict) -> None:
    t = time.perf_counter()
    sg = SearchGrid.from_blocked(blocked)
    build_ms = (time.perf_counter() - t) * 1e3
    h, w = blocked.shape
    print(f"\n## {name}  ({h} x {w}, {blocked.mean() * 100:.0f} % blocked, {len(queries)} queries, "
          f"SearchGrid build {build_ms:.1f} ms)")
    print(f"{'variant':<16}{'median ms':>10}{'med exp':>10}{'us/exp med':>11}{'us/exp agg':>11}"
          f"{'len/opt med':>12}{'len/opt max':>12}")
    rows: dict[str, list[tuple[float, int, float]]] = {v: [] for v in variants}
    for start, goal in queries:
        opt = None
        for v in variants:
            t = time.perf_counter()
            res = search(sg, start, goal, **VARIANTS[v])
            dt = time.perf_counter() - t
            if res.status != "ok":
                raise RuntimeError(f"{name} {v} {start}->{goal}: {res.status} {res.message}")
            if v == "astar":
                opt = res.length_cells
            ratio = res.length_cells / opt if opt else math.nan
            rows[v].append((dt, res.expanded, ratio))
    for v in variants:
        dts = np.array([r[0] for r in rows[v]])
        exps = np.array([r[1] for r in rows[v]])
        ratios = np.array([r[2] for r in rows[v]])
        us = dts / np.maximum(exps, 1) * 1e6
        agg = dts.sum() / max(exps.sum(), 1) * 1e6
        print(f"{v:<16}{np.median(dts) * 1e3:>10.2f}{np.median(exps):>10.0f}{np.median(us):>11.2f}"
              f"{agg:>11.2f}{np.nanmedian(ratios):>12.3f}{np.nanmax(ratios):>12.3f}")
        summary.setdefault(v, []).extend(rows[v])


def corner_to_corner(n: int, repeats: int) -> None:
    blocked = random_grid(n, seed=1)
    sg = SearchGrid.from_blocked(blocked)
    print(f"\n## {n} x {n} corner to corner, 20 % random obstacles (seed 1), {repeats} repeats")
    print(f"{'variant':<16}{'median ms':>10}{'min ms':>9}{'expanded':>10}{'length':>10}")
    for v in ("optimized", "opt-end", "opt-normexp-end", "opt-w1.5"):
        ts = []
        for _ in range(repeats):
            t = time.perf_counter()
            res = search(sg, (0, 0), (n - 1, n - 1), **VARIANTS[v])
            ts.append(time.perf_counter() - t)
        print(f"{v:<16}{np.median(ts) * 1e3:>10.2f}{min(ts) * 1e3:>9.2f}{res.expanded:>10}"
              f"{res.length_cells:>10.1f}")
    t = time.perf_counter()
    res = search(sg, (0, 0), (n - 1, n - 1), algorithm="astar")
    print(f"{'astar (once)':<16}{(time.perf_counter() - t) * 1e3:>10.2f}{'':>9}{res.expanded:>10}"
          f"{res.length_cells:>10.1f}")


def rss_child(variant: str, n: int) -> None:
    """Run in a subprocess: one n x n corner-to-corner plan, print peak RSS."""
    import gc

    base = hwm_mb()
    blocked = random_grid(n, seed=2)
    gc.collect()
    after_map = hwm_mb()
    t = time.perf_counter()
    sg = SearchGrid.from_blocked(blocked)
    build = time.perf_counter() - t
    after_build = hwm_mb()
    t = time.perf_counter()
    res = search(sg, (0, 0), (n - 1, n - 1), **VARIANTS[variant])
    dt = time.perf_counter() - t
    print(f"{variant:<16}{n:>6}{res.status:>8}{res.expanded:>10}{dt:>9.2f}{build:>9.2f}"
          f"{base:>9.0f}{after_map:>9.0f}{after_build:>9.0f}{hwm_mb():>9.0f}{rss_mb():>12.0f}")


def rss_report(variants: list[str], n: int) -> None:
    print(f"\n## peak RSS of one {n} x {n} corner-to-corner plan (fresh process each, MiB)")
    print("VmHWM after interpreter start / map generation / SearchGrid build / search; last "
          "column getrusage ru_maxrss,\nwhich on Linux also covers the parent's RSS at fork")
    print(f"{'variant':<16}{'n':>6}{'status':>8}{'expanded':>10}{'search s':>9}{'build s':>9}"
          f"{'start':>9}{'+map':>9}{'+sgrid':>9}{'peak':>9}{'ru_maxrss':>12}")
    for v in variants:
        out = subprocess.run([sys.executable, __file__, "--rss-child", v, "--rss-size", str(n)],
                             capture_output=True, text=True, check=False)
        print(out.stdout.rstrip() or f"{v}: failed: {out.stderr.strip()[-300:]}")


def print_us_per_expansion(summary: dict[str, list]) -> None:
    """Per variant: median over queries of (time / expansions) and total time / total
    expansions, in microseconds; ``summary`` maps a variant to (seconds, expansions, ...) rows."""
    for v, rows in summary.items():
        us = [r[0] / max(r[1], 1) * 1e6 for r in rows]
        agg = sum(r[0] for r in rows) / max(sum(r[1] for r in rows), 1) * 1e6
        print(f"  {v:<16} median us/exp {np.median(us):6.2f}   aggregate us/exp {agg:6.2f}"
              f"   ({len(rows)} queries)")


def target1(repeats: int = 3, max_queries: int = 0, maps: list[str] | None = None) -> None:
    """Issue 12 / 23 target 1: plain A* vs nano-astar on the long Moving AI queries (at most
    ``max_queries`` of them per map, evenly spaced by optimal length; 0 = all)."""
    try:
        import nano_astar
    except ImportError:
        print("nano-astar not installed (pip install -r requirements-bench.txt)")
        return
    from biastar_ms_ros import io as map_io
    from biastar_ms_ros.planning.warmup import warm_up
    print(f"warm-up {warm_up():.2f} s; nano-astar {getattr(nano_astar, '__version__', '?')}")
    head = (f"{'map':16s} {'queries':>7s} {'eu ms':>7s} {'oct ms':>7s} {'nano oct':>8s} "
            f"{'nano eu':>8s} {'eu/noct':>7s} {'oct/noct':>8s} {'eu/neu':>6s} {'exp eu':>7s} "
            f"{'exp oct':>7s} {'ns/exp':>6s}")
    print(head)
    print("-" * len(head))
    worst = [0.0, 0.0]
    # (column, who, distance): ours Euclidean (the paper's h), ours octile, nano-astar both
    runs = ((0, "ours", "euclidean"), (1, "ours", "octile"),
            (2, "nano", "octile"), (3, "nano", "euclidean"))
    for path in sorted(MOVINGAI.glob("*.map")):
        if maps and path.stem not in maps:
            continue
        grid = map_io.load_movingai_map(path)
        scen = map_io.load_movingai_scen(str(path) + ".scen")
        blocked = np.asarray(grid.data) != 0
        sg = SearchGrid.from_blocked(blocked)
        u8 = np.ascontiguousarray(blocked.astype(np.uint8))
        long = sorted(scen, key=lambda s: s.optimal)[-max(1, len(scen) // 10):]
        if 0 < max_queries < len(long):
            long = [long[i] for i in np.linspace(0, len(long) - 1, max_queries).round().astype(int)]
        rows = []
        for s in long:
            best = [math.inf] * 4
            expanded = [0, 0]
            for _ in range(repeats):
                for j, who, d in runs:
                    t = time.perf_counter()
                    if who == "ours":
                        r = search(sg, s.start_cell, s.goal_cell, algorithm="astar", distance=d)
                        length = r.length_cells
                        expanded[j] = r.expanded
                    else:
                        p = nano_astar.astar(u8, s.start_cell, s.goal_cell, heuristic=d,
                                             diagonal=True)
                        length = math.inf if p is None else p[1]
                    best[j] = min(best[j], time.perf_counter() - t)
                    ref = length if j == 0 else ref  # ours Euclidean: the others must match it
                    if abs(length - ref) > 1e-6 * max(1.0, ref) \
                            or abs(length - s.optimal) > 1e-4 * max(1.0, s.optimal):
                        raise SystemExit(f"length differs on {path.stem} {s}: {who} {d} "
                                         f"{length} vs ours Euclidean {ref} and the .scen "
                                         f"optimum {s.optimal}")
            rows.append((*best, *expanded))
        a = np.array(rows)
        med = np.median(a, axis=0)
        worst = [max(worst[0], med[0] / med[2]), max(worst[1], med[1] / med[2])]
        print(f"{path.stem:16s} {len(rows):7d} {med[0] * 1e3:7.2f} {med[1] * 1e3:7.2f} "
              f"{med[2] * 1e3:8.2f} {med[3] * 1e3:8.2f} {med[0] / med[2]:7.2f} "
              f"{med[1] / med[2]:8.2f} {med[0] / med[3]:6.2f} {med[4]:7.0f} {med[5]:7.0f} "
              f"{a[:, 1].sum() / a[:, 5].sum() * 1e9:6.0f}", flush=True)
    print(f"worst ours / nano-astar octile: Euclidean {worst[0]:.2f} (target <= 1.25), octile "
          f"{worst[1]:.2f} (target <= 1.0); lengths identical, equal to the .scen optima")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer queries, sizes 100 and 500 only")
    ap.add_argument("--target1", action="store_true", help="only issue 12 target 1 (nano-astar)")
    ap.add_argument("--max-queries", type=int, default=0,
                    help="--target1: at most N long queries per map, evenly spaced by length "
                         "(a quicker run; default 0 = all)")
    ap.add_argument("--maps", nargs="+", metavar="NAME",
                    help="--target1: only these Moving AI maps (file stems)")
    ap.add_argument("--repeats", type=int, default=3,
                    help="--target1: each query timed as the best of N (default 3)")
    ap.add_argument("--rss-child", metavar="VARIANT", help=argparse.SUPPRESS)
    ap.add_argument("--rss-size", type=int, default=4000, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.rss_child:
        rss_child(args.rss_child, args.rss_size)
        return 0
    if args.target1:
        target1(max(1, args.repeats), max(0, args.max_queries), args.maps)
        return 0

    t_all = time.perf_counter()
    variants = list(VARIANTS)
    summary: dict[str, list] = {}
    print(f"{interpreter()}, numpy {np.__version__}; {'quick' if args.quick else 'full'} run")

    for name, blocked, queries in movingai_cases(per_map=6 if args.quick else 20):
        bench_map(f"movingai/{name}", blocked, queries, variants, summary)
    movingai_summary = {v: list(r) for v, r in summary.items()}

    sizes = {100: 10, 500: 4} if args.quick else {100: 20, 500: 10, 1000: 5, 2000: 3}
    for n, count in sizes.items():
        for kind in ("random", "maze"):
            t = time.perf_counter()
            blocked = random_grid(n, seed=n) if kind == "random" else maze_grid(n, seed=n)
            gen_s = time.perf_counter() - t
            bench_map(f"{kind} {n} (generated in {gen_s:.1f} s)", blocked,
                      random_queries(blocked, count, seed=n), variants, summary)

    corner_to_corner(1000, repeats=5 if args.quick else 15)
    rss_report(["optimized"] if args.quick else ["optimized", "astar"], 4000)

    print("\n## summary over all queries above")
    if movingai_summary:
        print("Moving AI maps:")
        print_us_per_expansion(movingai_summary)
    print("all maps (every query above: Moving AI, random and maze grids):")
    print_us_per_expansion(summary)
    for v, rows in summary.items():
        big = [r[0] / r[1] * 1e6 for r in rows if r[1] >= 1000]
        print(f"  {v:<16} median us/exp over queries with >= 1000 expansions: "
              f"{np.median(big) if big else math.nan:6.2f} ({len(big)} queries)")
    print(f"\ntotal benchmark time {time.perf_counter() - t_all:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
