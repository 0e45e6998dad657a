"""``python -m biastar_ms_ros.bench`` / ``biastar-bench``: run the benchmark, write the report.

    python -m biastar_ms_ros.bench                 # everything -> docs/results.md, docs/figures/
    python -m biastar_ms_ros.bench --quick --out /tmp/r   # smallest cases only (the tests)
    python -m biastar_ms_ros.bench --only peers    # re-run some sections, keep the others
    python -m biastar_ms_ros.bench --write-paper-maps      # regenerate data/maps/paper_*.yaml

Sections (``--only`` keys, in report order): ``summary`` (claims vs
measurements, rebuilt when ``paper``, ``movingai`` and ``rosmaps`` all ran), ``paper``,
``movingai``, ``rosmaps``, ``peers``, then OPTIONAL modules -- any module
named in :data:`OPTIONAL_SECTIONS` that exists in this package (e.g.
``biastar_ms_ros/bench/study.py``, the trade-off study) is run after the built-in
ones -- and the hand-written ``discussion`` (:mod:`.discussion`).

A section module exposes ``KEY`` (str), ``TITLE`` (str) and
``run(ctx: BenchContext) -> list[Section]``; it may read what earlier
sections left in ``ctx.data`` (e.g. ``ctx.data['movingai']['records']``).
For example ``biastar_ms_ros/bench/study.py``::

    from .common import BenchContext, Section, md_table

    KEY, TITLE = "study", "Trade-off study"

    def run(ctx: BenchContext) -> list[Section]:
        ...                                    # ctx.quick: keep it to a few seconds
        png = ctx.figure("study_tradeoff.png")  # docs/figures/study_tradeoff.png
        ...
        return [Section(KEY, TITLE, md_table(headers, rows) + ctx.link(png, "trade-off"),
                        [png])]

and ``python -m biastar_ms_ros.bench --only study`` re-runs just that section
(the other sections and the header of the last full run are kept).
"""
from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path
from typing import Sequence

from .common import (DEFAULT_SHARED_MAPS, REPO_ROOT, BenchContext, Section, assemble,
                     machine_info, md_table)

#: Built-in sections, in run order (the summary is built after them).
BUILTIN_SECTIONS = ("paper", "movingai", "rosmaps", "peers")
#: Modules of this package that are included when present (``run(ctx)``, ``KEY``, ``TITLE``).
OPTIONAL_SECTIONS = ("study", "costmaps", "smoothing", "speed")
#: Order of the sections in the report.
REPORT_ORDER = ("summary",) + BUILTIN_SECTIONS + OPTIONAL_SECTIONS + ("discussion",)


def _optional_module(name: str):
    """The optional section module ``name`` of this package, or None if it does not exist."""
    full = f"{__package__ or 'biastar_ms_ros.bench'}.{name}"
    try:
        return importlib.import_module(full)
    except ModuleNotFoundError as exc:
        if exc.name == full:
            return None
        raise


def section_modules(only: Sequence[str] | None = None, with_optional: bool = True
                    ) -> list[tuple[str, object]]:
    """``(key, module)`` of the sections to run (``only``: restrict to these keys)."""
    mods = [(k, importlib.import_module(f"biastar_ms_ros.bench.{k}")) for k in BUILTIN_SECTIONS]
    if with_optional:
        for name in OPTIONAL_SECTIONS:
            mod = _optional_module(name)
            if mod is not None:
                mods.append((getattr(mod, "KEY", name), mod))
    if only:
        mods = [(k, m) for k, m in mods if k in only]
    return mods


def write_paper_maps(folder: Path | None = None) -> list[Path]:
    """Write the paper maps as map_server YAML + PGM (``paper_<size>.yaml``)."""
    from ..io import save_map_server_yaml
    from ..io.paper_maps import DATA_MAPS_DIR, PAPER_SIZES, paper_scenario

    folder = Path(folder) if folder is not None else DATA_MAPS_DIR
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for size in PAPER_SIZES:
        grid, _s, _g = paper_scenario(size)
        path = folder / f"paper_{size}.yaml"
        save_map_server_yaml(grid, path)
        out.append(path)
    return out


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="biastar-bench", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true",
                   help="only the smallest cases: 40x40 paper map, a few arena scenarios, "
                        "two pairs on tb3_sandbox (the test suite's mode)")
    p.add_argument("--out", type=Path, default=REPO_ROOT / "docs",
                   help="folder of results.md and figures/ (default: the repository's docs/)")
    p.add_argument("--maps", type=Path, default=DEFAULT_SHARED_MAPS,
                   help=f"folder of the shared real maps (default {DEFAULT_SHARED_MAPS})")
    p.add_argument("--only", default="",
                   help="comma-separated section keys to run; the other sections of an "
                        f"existing results.md are kept ({', '.join(REPORT_ORDER)})")
    p.add_argument("--no-optional", action="store_true",
                   help=f"skip the optional sections ({', '.join(OPTIONAL_SECTIONS)})")
    p.add_argument("--seed", type=int, default=0, help="seed of the random ROS map pairs")
    p.add_argument("--per-range", type=int, default=10,
                   help="Moving AI scenarios per map and optimal-length range (default 10)")
    p.add_argument("--ros-pairs", type=int, default=40,
                   help="random start/goal pairs per ROS map (default 40)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    p.add_argument("--write-paper-maps", metavar="DIR", nargs="?", const="",
                   help="write paper_40/60/80/100.yaml + .pgm (default: the package's "
                        "data/maps) and exit")
    return p


def _header(ctx: BenchContext, argv: Sequence[str], timings: dict[str, float],
            skipped: Sequence[str]) -> str:
    info = machine_info()
    cmd = "python -m biastar_ms_ros.bench" + ("".join(f" {a}" for a in argv) if argv else "")
    lines = [
        "# BiA*-MS benchmark report",
        "",
        f"Generated by `{cmd}` -- do not edit by hand: every table, figure and the summary "
        "are produced by `biastar_ms_ros/bench/`; the discussion at the end is kept in "
        "`biastar_ms_ros/bench/discussion.py`. Figures are in `figures/`.",
        "",
        md_table(["", ""], [[k, v] for k, v in info.items()]
                 + [["mode", "quick" if ctx.quick else "full"],
                    ["run time", ", ".join(f"{k} {v:.0f} s" for k, v in timings.items())
                     + f" (total {sum(timings.values()):.0f} s)"]], ["l", "l"]),
    ]
    if skipped:
        lines.append("Optional sections not present: " + ", ".join(skipped) + ".\n")
    return "\n".join(lines)


def run_bench(argv: Sequence[str] | None = None) -> tuple[BenchContext, Path]:
    """Parse ``argv``, run the sections, write the report; returns the context (with every
    section's data in ``ctx.data``) and the report's path. Raises SystemExit(2) for bad
    arguments."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = _parser()
    args = parser.parse_args(argv)
    only = [k.strip() for k in args.only.split(",") if k.strip()]
    unknown = [k for k in only if k not in REPORT_ORDER]
    if unknown:
        parser.error(f"unknown section(s) {', '.join(unknown)}; known: {', '.join(REPORT_ORDER)}")
    maps = args.maps if args.maps.is_dir() else None
    ctx = BenchContext(out_dir=args.out.resolve(), maps_dir=maps, quick=args.quick,
                       seed=args.seed, progress=not args.no_progress, per_range=args.per_range,
                       ros_pairs=args.ros_pairs)
    mods = section_modules(only or None, with_optional=not args.no_optional)
    skipped = [n for n in OPTIONAL_SECTIONS if _optional_module(n) is None]
    sections: list[Section] = []
    timings: dict[str, float] = {}
    for key, mod in mods:
        t = time.perf_counter()
        sections += mod.run(ctx)
        timings[key] = time.perf_counter() - t
    from . import discussion, summary
    # The summary needs the paper, Moving AI and ROS data of this run; a partial re-run
    # without them keeps the summary of the last full run.
    if all(k in ctx.data for k in ("paper", "movingai", "rosmaps")) or not only:
        sections = summary.run(ctx) + sections
    if not only or "discussion" in only:
        sections.append(discussion.section(ctx))
    report = ctx.out_dir / "results.md"
    info = machine_info()
    note = (f"sections {', '.join(only)} by `python -m biastar_ms_ros.bench "
            f"{' '.join(argv)}` on {info['date (UTC)']} UTC (revision {info['revision']})")
    assemble(report, _header(ctx, argv, timings, skipped), sections, REPORT_ORDER,
             keep_others=bool(only), rerun_note=note if only else "")
    ctx.data["timings"] = timings
    print(f"wrote {report} ({sum(len(s.figures) for s in sections)} figures in "
          f"{ctx.figures_dir}) in {sum(timings.values()):.0f} s", file=sys.stderr)
    return ctx, report


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(argv)
    if args.write_paper_maps is not None:
        for path in write_paper_maps(Path(args.write_paper_maps) if args.write_paper_maps
                                     else None):
            print(path)
        return 0
    run_bench(argv)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
