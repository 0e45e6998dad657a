"""Command-line map tools (no ROS imports).

* ``biastar-costmap MAP.yaml OUT.yaml`` (:func:`costmap_main`): a map_server map -> a
  Nav2-style costmap (:func:`~biastar_ms_ros.planning.costmap.inflate_to_costmap`), written
  as a map_server YAML in raw mode.
* ``python -m biastar_ms_ros.map_tools write-demo [DIR]`` (:func:`main`): regenerate the
  bundled demo map (``biastar_ms_ros/data/maps/demo.yaml`` + ``.pgm``).
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from .io import MapLoadError, load_map_server_yaml
from .io.map_server import save_costmap_yaml
from .io.paper_maps import DATA_MAPS_DIR, write_demo_map
from .planning.costmap import (DEFAULT_COST_SCALING_FACTOR, DEFAULT_INFLATION_RADIUS_M, INSCRIBED,
                               LETHAL, inflate_to_costmap)


def costmap_main(argv: list[str] | None = None) -> int:
    """``biastar-costmap MAP.yaml OUT.yaml``: a map_server map -> a Nav2-style costmap."""
    ap = argparse.ArgumentParser(prog="biastar-costmap", description=(
        "Turn a map_server map into a Nav2-style costmap (inflation layer with exponential "
        "decay), written as a map_server YAML in raw mode; plan on it with the node's "
        "map_kind:=costmap"))
    ap.add_argument("map", help="map_server YAML to read")
    ap.add_argument("out", help="YAML to write (the PGM goes next to it)")
    ap.add_argument("--robot-radius", type=float, default=0.2,
                    help="inscribed radius, m (default 0.2, the node's robot_radius)")
    ap.add_argument("--inflation-radius", type=float, default=DEFAULT_INFLATION_RADIUS_M,
                    help=f"m (default {DEFAULT_INFLATION_RADIUS_M}, as nav2_bringup)")
    ap.add_argument("--cost-scaling-factor", type=float, default=DEFAULT_COST_SCALING_FACTOR,
                    help=f"1/m (default {DEFAULT_COST_SCALING_FACTOR}, as nav2_bringup)")
    args = ap.parse_args(argv)
    try:
        grid = load_map_server_yaml(args.map)
        cm = inflate_to_costmap(grid, args.robot_radius, args.inflation_radius,
                                args.cost_scaling_factor)
        save_costmap_yaml(cm, args.out)
    except (MapLoadError, ValueError, OSError) as exc:
        print(f"biastar-costmap: {exc}", file=sys.stderr)
        return 2
    counts = {k: int(np.count_nonzero(v)) for k, v in (
        ("lethal", cm.data == LETHAL), ("inscribed", cm.data == INSCRIBED),
        ("cost", (cm.data > 0) & (cm.data < INSCRIBED)), ("unknown", cm.data < 0))}
    print(f"wrote {args.out}: {cm.width} x {cm.height} cells, " +
          ", ".join(f"{k} {v}" for k, v in counts.items()))
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m biastar_ms_ros.map_tools write-demo [DIR]`` or ``... costmap ...``."""
    parser = argparse.ArgumentParser(prog="python -m biastar_ms_ros.map_tools",
                                     description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="tool")
    demo = sub.add_parser("write-demo", help="write demo.yaml + demo.pgm")
    demo.add_argument("folder", nargs="?", default=str(DATA_MAPS_DIR),
                      help=f"output folder (default {DATA_MAPS_DIR})")
    sub.add_parser("costmap", help="as biastar-costmap (see biastar-costmap --help)",
                   add_help=False)
    args, rest = parser.parse_known_args(argv)
    if args.tool == "write-demo" and not rest:
        print(write_demo_map(args.folder))
        return 0
    if args.tool == "costmap":
        return costmap_main(rest)
    if rest:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    parser.print_help()
    return 0


__all__ = ["costmap_main", "main"]


if __name__ == "__main__":
    raise SystemExit(main())
