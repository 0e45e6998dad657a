"""Jump point search against plain A* and nano-astar: search time on the long Moving AI queries.

In the same run on the same grids (the layout of ``bench_search.py --target1``): per shared
Moving AI map, the long queries (top decile by optimal length, ``--max-queries N`` of them
evenly spaced by length), each timed as the best of ``--repeats``, for

* ours ``algorithm='jps'`` with the octile h (no landmarks: the search alone, no per-map
  set-up), and with ``--landmarks K`` also JPS over K landmarks (set up once per map,
  outside the timings; the ``bounded`` preset's occupancy search is K = 8);
* ours plain A* with the octile h (``algorithm='astar', distance='octile'``);
* nano-astar (a C++ A*, requirements-bench.txt) with its octile heuristic.

Every length is checked equal to A*'s (1e-6) and to the .scen optimum (1e-4 relative).
Printed: median ms per column, JPS / nano-astar and JPS / A* time ratios, median A*
expansions, JPS jump points closed (``expanded``) and cell visits of its scans
(``scanned``).  Times on a shared machine are noisy: compare within a run (the columns
alternate per query).

    python benchmarks/bench_jps.py --max-queries 24 --landmarks 8
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from biastar_ms_ros import io as map_io  # noqa: E402
from biastar_ms_ros.planning.search import SearchGrid, landmark_distances, search  # noqa: E402

MOVINGAI = Path(os.environ.get("BIASTAR_SHARED_MAPS", REPO.parent / "shared" / "maps")) / "movingai"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--max-queries", type=int, default=24,
                    help="long queries per map, evenly spaced by length (0 = all)")
    ap.add_argument("--repeats", type=int, default=3, help="each query timed as the best of N")
    ap.add_argument("--landmarks", type=int, default=0,
                    help="also JPS over K landmarks (0 = not)")
    ap.add_argument("--maps", nargs="+", default=None, metavar="NAME",
                    help="only these Moving AI maps (file stems)")
    args = ap.parse_args(argv)
    try:
        import nano_astar
    except ImportError:
        nano_astar = None
        print("nano-astar not installed (pip install -r requirements-bench.txt): its column "
              "is left out")
    from biastar_ms_ros.planning.warmup import warm_up
    print(f"warm-up {warm_up():.2f} s; load {os.getloadavg()[0]:.1f}")
    runs: list[tuple[str, dict | None]] = [("jps", dict(algorithm="jps", distance="octile"))]
    if args.landmarks:
        runs.append((f"jps+{args.landmarks}lm", dict(algorithm="jps", distance="octile",
                                                     landmarks=args.landmarks)))
    runs.append(("astar", dict(algorithm="astar", distance="octile")))
    if nano_astar is not None:
        runs.append(("nano", None))
    names = [n for n, _ in runs]
    head = (f"{'map':16s} {'n':>3s} " + " ".join(f"{n + ' ms':>11s}" for n in names)
            + f" {'jps/nano':>8s} {'jps/A*':>6s} {'A* exp':>7s} {'jps exp':>7s} "
              f"{'jps scan':>8s}" + (f" {'lm exp':>6s} {'lm scan':>7s}" if args.landmarks else ""))
    print(head)
    print("-" * len(head))
    for path in sorted(MOVINGAI.glob("*.map")):
        if args.maps and path.stem not in args.maps:
            continue
        grid = map_io.load_movingai_map(path)
        scen = map_io.load_movingai_scen(str(path) + ".scen")
        blocked = np.asarray(grid.data) != 0
        sg = SearchGrid.from_blocked(blocked)
        if args.landmarks:
            landmark_distances(sg, args.landmarks)
        u8 = np.ascontiguousarray(blocked.astype(np.uint8))
        long = sorted(scen, key=lambda s: s.optimal)[-max(1, len(scen) // 10):]
        if 0 < args.max_queries < len(long):
            idx = np.linspace(0, len(long) - 1, args.max_queries).round().astype(int)
            long = [long[i] for i in idx]
        rows = []
        for s in long:
            best = [math.inf] * len(runs)
            stats: dict[str, tuple[int, int]] = {}
            lengths: dict[str, float] = {}
            for _ in range(args.repeats):
                for j, (name, kw) in enumerate(runs):
                    t = time.perf_counter()
                    if kw is None:
                        p = nano_astar.astar(u8, s.start_cell, s.goal_cell, heuristic="octile",
                                             diagonal=True)
                        length = math.inf if p is None else p[1]
                    else:
                        r = search(sg, s.start_cell, s.goal_cell, **kw)
                        length = r.length_cells
                        stats[name] = (r.expanded, r.scanned)
                    best[j] = min(best[j], time.perf_counter() - t)
                    lengths[name] = length
            ref = lengths["astar"]
            for name, length in lengths.items():
                if abs(length - ref) > 1e-6 * max(1.0, ref) \
                        or abs(length - s.optimal) > 1e-4 * max(1.0, s.optimal):
                    raise SystemExit(f"length differs on {path.stem} {s}: {name} {length} vs "
                                     f"A* {ref}, .scen {s.optimal}")
            extra = [*stats["jps"]] + ([*stats[names[1]]] if args.landmarks else [])
            rows.append((*best, stats["astar"][0], *extra))
        a = np.array(rows, dtype=float)
        med = np.median(a, axis=0)
        col = {n: med[i] for i, n in enumerate(names)}
        k = len(names)
        line = (f"{path.stem:16s} {len(rows):3d} "
                + " ".join(f"{col[n] * 1e3:11.3f}" for n in names)
                + f" {col['jps'] / col['nano'] if 'nano' in col else math.nan:8.2f}"
                  f" {col['jps'] / col['astar']:6.2f} {med[k]:7.0f} {med[k + 1]:7.0f}"
                  f" {med[k + 2]:8.0f}")
        if args.landmarks:
            line += f" {med[k + 3]:6.0f} {med[k + 4]:7.0f}"
        print(line, flush=True)
    print("lengths identical to A*'s and equal to the .scen optima; 'exp' = expansions "
          "(JPS: jump points closed), 'scan' = JPS's cell visits")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
