"""``biastar-plan``: run the BiA*-MS planner on a map file from the command line.

    biastar-plan MAP --start X Y --goal X Y [--algorithm astar|bidirectional|optimized|balanced]
                 [--robot-radius M] [--tolerance M] [--smoother minimum_snap|corridor|bezier|none]
                 [--max-velocity V] [--max-acceleration A] [--corridor-ramp-fraction F]
                 [--map-kind occupancy|costmap] [--landmarks K] [--time-limit S] ...
                 [--png FILE] [--json]
                 [--max-map-cells N]
    biastar-plan MAP --scen FILE [--first N] [--algorithm ...] --json

Every PlannerConfig field is an option (``biastar-plan --help`` lists them, generated from
planning/config.py: the node's parameters with ``-`` for ``_``, except ``--time-limit`` for
max_planning_time), with the configuration's default and range.

MAP is a map_server YAML (coordinates in metres in the map frame) or a Moving AI
``.map`` (coordinates are cells: x = column, y = row, as in ``.scen`` files;
lengths in cells; the robot radius defaults to 0 there). With ``--json`` every
plan prints one strict JSON object on its own line (non-finite numbers as
``null``); nothing else is written to stdout (libraries that print, such as
OSQP's C code, go to stderr). The exit code is 0 when every plan ran, whatever
its status, and 2 for bad arguments or files (one-line error on stderr).
"""
from __future__ import annotations

import argparse
import contextlib
import ctypes
import json
import math
import os
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from . import io as map_io
from .planning.grid import GridMap
from .planning.config import cli_flag, config_fields
from .planning.planner import PlanResult, Planner, PlannerConfig, result_to_dict
from .planning.warmup import ensure_warm


class CliError(Exception):
    """A bad argument or file: reported as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit code 2)."""

    def error(self, message: str):  # type: ignore[override]
        raise CliError(message)


def _add_config_options(p: argparse.ArgumentParser) -> None:
    """One option per PlannerConfig field, generated from its spec (planning/config.py):
    ``--robot-radius``, ``--sample-period``, ``--landmarks``, ``--map-kind``, ... Every
    option defaults to None (not given): the configuration's own default then applies."""
    for f, s in config_fields(PlannerConfig):
        unit = "" if s.unit == "-" else f", {s.unit}"
        default = ("0.2; 0 on Moving AI maps" if f.name == "robot_radius_m"
                   else repr(f.default) if s.kind is not str else f.default)
        help_text = f"{s.description} ({f.name}{unit}; default {default})"
        help_text = help_text.replace("%", "%%")
        if s.kind is bool:
            p.add_argument(cli_flag(f), dest=f.name, default=None,
                           action=argparse.BooleanOptionalAction, help=help_text)
        elif s.kind is str:
            p.add_argument(cli_flag(f), dest=f.name, default=None, choices=s.choices,
                           help=help_text)
        else:
            p.add_argument(cli_flag(f), dest=f.name, default=None,
                           type=int if s.kind is int else float, help=help_text)
    p.add_argument("--unknown-is-free", dest="unknown_is_obstacle", action="store_false",
                   help="treat unknown cells as free (= --no-unknown-is-obstacle)")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="biastar-plan", description=__doc__.split("\n\n")[0],
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("map", help="map_server YAML or Moving AI .map")
    p.add_argument("--start", nargs=2, type=float, metavar=("X", "Y"))
    p.add_argument("--goal", nargs=2, type=float, metavar=("X", "Y"))
    p.add_argument("--scen", help="Moving AI .map.scen file: plan every scenario in it")
    p.add_argument("--first", type=int, help="only the first N scenarios")
    _add_config_options(p)
    p.add_argument("--png", help="write a figure of the (last) plan to this PNG file")
    p.add_argument("--json", action="store_true", help="one JSON object per plan and line")
    p.add_argument("--no-trajectory", action="store_true",
                   help="leave the sampled trajectory out of the JSON")
    p.add_argument("--max-map-cells", type=int, default=map_io.MAX_MAP_CELLS,
                   help="refuse maps declaring more cells than this (default %(default)s)")
    return p


def _load(path: str, max_cells: int) -> tuple[GridMap, bool]:
    """Load MAP; returns (grid, is_movingai)."""
    try:
        grid = map_io.load_map(path, max_cells=max_cells)
    except (map_io.MapLoadError, OSError, ValueError) as exc:
        raise CliError(str(exc)) from None
    except MemoryError:
        raise CliError(f"{path}: not enough memory to load this map") from None
    return grid, Path(path).suffix.lower() == ".map"


@contextlib.contextmanager
def _library_output_to_stderr():
    """While planning, send anything written to stdout (fd 1 or ``sys.stdout``) to stderr:
    OSQP's C code prints ``ERROR in validate_data`` with printf, which would break the
    ``--json`` lines. Our own lines are printed outside this block."""
    for stream in (sys.stdout, sys.__stdout__):
        with contextlib.suppress(AttributeError, OSError, ValueError):
            stream.flush()  # what is already printed stays on stdout
    with contextlib.redirect_stdout(sys.stderr):
        try:
            saved = os.dup(1)
        except (AttributeError, OSError, ValueError):  # no usable fd 1: nothing to guard
            yield
            return
        try:
            os.dup2(2, 1)
            yield
        finally:
            _flush_c_stdio()
            os.dup2(saved, 1)
            os.close(saved)


def _flush_c_stdio() -> None:
    """fflush(NULL): push what C code printf'ed into its buffer while fd 1 was stderr."""
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass


def _strict(v: Any) -> Any:
    """``v`` with every non-finite float replaced by None (strict JSON has no NaN / inf)."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _strict(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_strict(x) for x in v]
    return v


def _dumps(line: dict[str, Any]) -> str:
    return json.dumps(_strict(line), allow_nan=False)


def _to_world(grid: GridMap, movingai: bool, x: float, y: float) -> tuple[float, float]:
    # Moving AI coordinates are cells (x = column, y = row); their centre in world units.
    return (x + 0.5, y + 0.5) if movingai else (x, y)


def _points_out(movingai: bool, pts: np.ndarray) -> list:
    pts = np.asarray(pts, dtype=float)
    if movingai and len(pts):
        pts = pts[:, :2] - 0.5
    return np.round(pts, 6).tolist()


def _line(result: PlanResult, movingai: bool, include_trajectory: bool) -> dict[str, Any]:
    d = result_to_dict(result, include_trajectory=include_trajectory)
    d["raw"] = _points_out(movingai, result.raw)
    d["critical"] = _points_out(movingai, result.critical)
    if include_trajectory and result.trajectory is not None and movingai:
        d["trajectory"]["x"] = (np.asarray(result.trajectory.x) - 0.5).tolist()
        d["trajectory"]["y"] = (np.asarray(result.trajectory.y) - 0.5).tolist()
    d["units"] = "cells" if movingai else "m"
    return d


def _check_ranges(args: argparse.Namespace) -> None:
    """One-line errors for numeric options outside their field's range (planning/config.py:
    the same range as the API's and the node's) and for coordinates that are not finite (a
    finite one far outside the map plans to ``*_outside_map``)."""
    for f, s in config_fields(PlannerConfig):
        v = getattr(args, f.name)
        if v is None or s.range is None:
            continue
        lo, hi = s.range
        if s.kind is int and not lo <= v <= hi:
            raise CliError(f"{cli_flag(f)} must be an integer in {int(lo)}..{int(hi)}, got {v}")
        if s.kind is float and not (math.isfinite(v) and lo <= v <= hi
                                    and not (s.min_exclusive and v == lo)):
            low = "(" if s.min_exclusive else "["
            raise CliError(f"{cli_flag(f)} must be a number in {low}{lo:g}, {hi:g}], "
                           f"got {v:.6g}")
    for name in ("start", "goal"):
        v = getattr(args, name)
        if v is not None and not all(math.isfinite(c) for c in v):
            raise CliError(f"--{name} must be finite numbers")
    if args.max_map_cells <= 0:
        raise CliError("--max-map-cells must be > 0")


def _warn_scen_size(scen: str, scenarios: list, grid: GridMap, err) -> None:
    """Warn (stderr) when the .scen's declared map size differs from the loaded map's."""
    sizes = sorted({(sc.width, sc.height) for sc in scenarios} - {(grid.width, grid.height)})
    if sizes:
        declared = ", ".join(f"{w} x {h}" for w, h in sizes[:3]) + (", ..." if len(sizes) > 3
                                                                     else "")
        print(f"biastar-plan: warning: {scen} declares map size {declared} but the map is "
              f"{grid.width} x {grid.height}; its scenarios may not belong to this map",
              file=err)


def _config(args: argparse.Namespace, movingai: bool) -> PlannerConfig:
    """The PlannerConfig of the given options (the others keep the configuration's defaults;
    the robot radius is 0 on a Moving AI map, whose units are cells)."""
    given = {f.name: getattr(args, f.name) for f, _ in config_fields(PlannerConfig)
             if getattr(args, f.name) is not None}
    if movingai:
        given.setdefault("robot_radius_m", 0.0)
    cfg = PlannerConfig(**given)
    errors = cfg.validate()
    if errors:
        raise CliError("; ".join(errors))
    return cfg


def _human(result: PlanResult, units: str) -> str:
    m, t = result.metrics, result.times_ms
    if not result.ok:
        return f"status: {result.status} ({result.message})"
    return (f"status: ok  algorithm: {result.algorithm}  expanded: {m.get('expanded')}\n"
            f"raw: {m.get('raw_nodes')} nodes, {m.get('raw_length_m', 0):.3f} {units}  "
            f"critical: {m.get('critical_nodes')} nodes, {m.get('critical_length_m', 0):.3f} {units}  "
            f"smoothed: {m.get('smoothed_length_m', 0):.3f} {units}, "
            f"{m.get('duration_s', 0):.2f} s\n"
            f"times (ms): search {t.get('search', 0):.1f}, critical {t.get('critical', 0):.1f}, "
            f"smooth {t.get('smooth', 0):.1f}, total {t.get('total', 0):.1f}"
            + (f"\nnote: {result.message}" if result.message else ""))


def run(argv: Sequence[str] | None = None, out=None, err=None) -> int:
    """Parse ``argv``, plan, print to ``out`` (default ``sys.stdout``, warnings to ``err``);
    returns the exit code; raises :class:`CliError` for bad arguments or files."""
    out = sys.stdout if out is None else out
    err = sys.stderr if err is None else err
    args = build_parser().parse_args(argv)
    if args.scen is None and (args.start is None or args.goal is None):
        raise CliError("give --start X Y and --goal X Y, or --scen FILE")
    if args.first is not None and args.first < 0:
        raise CliError("--first must be >= 0")
    _check_ranges(args)
    grid, movingai = _load(args.map, args.max_map_cells)
    cfg = _config(args, movingai)
    planner = Planner(cfg)
    ensure_warm()  # compile / load the kernels first: stage times never include compilation
    units = "cells" if movingai else "m"
    include_traj = not args.no_trajectory

    if args.scen is not None:
        try:
            scenarios = map_io.load_movingai_scen(args.scen)
        except (map_io.MapLoadError, OSError, ValueError) as exc:
            raise CliError(str(exc)) from None
        if args.first is not None:
            scenarios = scenarios[: args.first]
        _warn_scen_size(args.scen, scenarios, grid, err)
        result = None
        for sc in scenarios:
            start = _to_world(grid, movingai, sc.start_x, sc.start_y)
            goal = _to_world(grid, movingai, sc.goal_x, sc.goal_y)
            with _library_output_to_stderr():
                result = planner.plan(grid, start, goal)
            line = _line(result, movingai, include_traj)
            line.update(optimal=sc.optimal, bucket=sc.bucket,
                        start=[sc.start_x, sc.start_y], goal=[sc.goal_x, sc.goal_y])
            if args.json:
                print(_dumps(line), file=out)
            else:
                print(f"[{sc.bucket}] ({sc.start_x},{sc.start_y})->({sc.goal_x},{sc.goal_y}) "
                      f"optimal {sc.optimal:.3f}: {result.status} raw "
                      f"{line['raw_length']:.3f} critical {line['critical_length']:.3f}", file=out)
    else:
        start = _to_world(grid, movingai, *args.start)
        goal = _to_world(grid, movingai, *args.goal)
        with _library_output_to_stderr():
            result = planner.plan(grid, start, goal)
        if args.json:
            print(_dumps(_line(result, movingai, include_traj)), file=out)
        else:
            print(_human(result, units), file=out)
    if args.png and result is not None:
        from .plotting import save_plan_png
        save_plan_png(args.png, planner.prepare(grid), result,
                      title=f"{Path(args.map).name}: {cfg.algorithm} / {cfg.smoother} "
                            f"({result.status})")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    try:
        return run(argv)
    except CliError as exc:
        print(f"biastar-plan: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
