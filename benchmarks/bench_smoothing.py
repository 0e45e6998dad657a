"""The issue-13 targets for the corridor smoother, against minimum snap, Bezier and
stop-and-turn on the same critical paths (see :mod:`biastar_ms_ros.bench.smoothing`).

Usage: ``python benchmarks/bench_smoothing.py [--maps ../shared/maps] [--ros-pairs 10]
[--movingai-per-map 5] [--long-only]``.  Prints the per-group table and the four targets.  Times are
wall clock on a shared machine: compare the smoothers within one run.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from biastar_ms_ros.bench import smoothing as bs  # noqa: E402
from biastar_ms_ros.bench.common import DEFAULT_SHARED_MAPS  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--maps", type=Path, default=DEFAULT_SHARED_MAPS)
    p.add_argument("--ros-pairs", type=int, default=10)
    p.add_argument("--movingai-per-map", type=int, default=5)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--long-only", action="store_true",
                   help="only the Moving AI queries of >= 1024 cells (target 3's long group)")
    a = p.parse_args(argv)
    maps = a.maps if a.maps.is_dir() else None
    cases = bs.cases(maps, a.ros_pairs, a.movingai_per_map, a.seed)
    if a.long_only:
        cases = [c for c in cases if c.group == "movingai" and c.cells >= 1024]
        if not cases:
            print("no Moving AI query of >= 1024 cells in --maps")
            return 1
    from biastar_ms_ros.planning.warmup import warm_up

    warm_up()  # every kernel compiled / loaded (numba cache), OSQP imported: not measured
    bs.run_case(cases[0])
    rows = []
    for i, c in enumerate(cases):
        rows += bs.run_case(c)
        print(f"[{i + 1}/{len(cases)}] {c.group} {c.name} {c.cells:.0f} cells: " + ", ".join(
            f"{r['method']} {r['ms']:.1f} ms ratio {r['ratio']:.3f} fb={r['fallback']}"
            for r in rows[-len(bs.METHODS):]), flush=True)
    print()
    print(bs.table(rows))
    print()
    print("\n".join(bs.summary_lines(bs.targets(rows))))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
