"""The main job: map publisher + planner node + goal sender in one process.

``python -m biastar_ms_ros.demo`` (console script ``biastar-demo``) starts the
three nodes on one rclpy context and a ``MultiThreadedExecutor``, plans on the
bundled paper-style map (``biastar_ms_ros/data/maps/demo.yaml``, 8 m x 8 m at
0.1 m per cell) from near one corner to near the opposite one, prints a
summary (path nodes, lengths, stage times) and writes ``out/demo.png``: the
map, the inflation zone, the expanded cells, and the raw, critical and
smoothed paths. Exit status 0 when every goal was planned, 1 otherwise.

DDS stays on loopback (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``); unless
``ROS_DOMAIN_ID`` is set, a domain derived from the process id is used so two
demos (or a test run) on one machine do not answer each other's goals.
"""
from __future__ import annotations

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # before rclpy is imported
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 200))
os.environ.setdefault("MPLBACKEND", "Agg")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Sequence  # noqa: E402

import numpy as np  # noqa: E402

from biastar_ms_ros.planning.grid import GridMap  # noqa: E402
from biastar_ms_ros.planning.inflation import inflate  # noqa: E402
from biastar_ms_ros.io.paper_maps import DEMO_MAP_YAML, demo_scenario  # noqa: E402


def plot_demo(grid: GridMap, robot_radius_m: float, outcomes, start, out_png: Path,
              occupied_threshold: int = 65, unknown_is_obstacle: bool = True) -> Path:
    """Write a PNG: obstacles (black), inflation zone (grey), expanded cells (light
    blue), raw (blue), critical (magenta) and smoothed (green) paths, in the map frame."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from biastar_ms_ros.ros.messages import path_to_array

    inflated = inflate(grid, robot_radius_m, occupied_threshold, unknown_is_obstacle)
    img = np.zeros(grid.data.shape)  # 0 free, 1 inflation, 2 obstacle, 0.5 unknown
    img[inflated.blocked] = 1.0
    img[grid.data < 0] = 0.5
    img[inflated.occupied] = 2.0
    rows, cols = np.mgrid[0:grid.height + 1, 0:grid.width + 1]
    corners = grid.grid_to_world(np.column_stack([rows.ravel(), cols.ravel()]))
    X = corners[:, 0].reshape(rows.shape)
    Y = corners[:, 1].reshape(rows.shape)
    cmap = matplotlib.colors.ListedColormap(["white", "#d8d8d8", "#8c8c8c", "black"])
    norm = matplotlib.colors.BoundaryNorm([-0.25, 0.25, 0.75, 1.5, 2.5], cmap.N)

    fig, ax = plt.subplots(figsize=(7.5, 7.5), dpi=120)
    ax.pcolormesh(X, Y, img, cmap=cmap, norm=norm, shading="flat")
    for i, o in enumerate(outcomes):
        label = i == 0
        if o.markers is not None:
            for m in o.markers.markers:
                if m.ns == "expanded" and m.points:
                    pts = np.array([(p.x, p.y) for p in m.points])
                    ax.scatter(pts[:, 0], pts[:, 1], s=6, marker="s", color="#7fb2ff", alpha=0.5,
                               linewidths=0, label="expanded" if label else None, zorder=2)
        if not o.ok:
            continue
        raw, crit, smooth = (path_to_array(p) for p in (o.raw, o.critical, o.smoothed))
        ax.plot(raw[:, 0], raw[:, 1], "-", color="#1f4fd6", lw=1.0, zorder=3,
                label=f"raw ({len(raw)} nodes)" if label else None)
        ax.plot(crit[:, 0], crit[:, 1], "o--", color="#d6158f", lw=1.2, ms=5, zorder=4,
                label=f"critical ({len(crit)} nodes)" if label else None)
        ax.plot(smooth[:, 0], smooth[:, 1], "-", color="#12a312", lw=2.2, zorder=5,
                label="smoothed (minimum snap)" if label else None)
        ax.plot(*o.goal[:2], "*", color="red", ms=14, zorder=6, label="goal" if label else None)
    if start is not None:
        ax.plot(*start[:2], "o", color="#12a312", mec="black", ms=10, zorder=6, label="start")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (map frame)")
    ax.set_ylabel("y [m]")
    ok = [o for o in outcomes if o.ok]
    title = "BiA*-MS on the bundled demo map"
    if ok:
        v = ok[0].values
        title += (f"\nraw {float(v.get('raw_length_m', 'nan')):.2f} m, critical "
                  f"{float(v.get('critical_length_m', 'nan')):.2f} m, smoothed "
                  f"{float(v.get('smoothed_length_m', 'nan')):.2f} m")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="lower right", fontsize=8, framealpha=0.9)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out_png)
    plt.close(fig)
    return out_png


def run(map_yaml: str | Path | None = None, out_png: str | Path = "out/demo.png",
        start: Sequence[float] | None = None, goals: Sequence[Sequence[float]] | None = None,
        timeout_s: float = 60.0, planner_params: dict | None = None) -> int:
    """Run the three nodes until every goal has an answer; returns the exit status."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.parameter import Parameter

    from biastar_ms_ros.ros.goal_sender import GoalSender
    from biastar_ms_ros.ros.map_publisher import MapPublisher
    from biastar_ms_ros.ros.planner_node import PlannerNode

    _, demo_start, demo_goal = demo_scenario()
    if map_yaml is None and start is None and goals is None:
        start, goals = demo_start, [demo_goal]
    if start is None or not goals:
        print("demo: give --start and --goal with --map", file=sys.stderr)
        return 2
    params = dict(publish_expanded=True)
    params.update(planner_params or {})

    context = Context()
    rclpy.init(context=context, args=[])
    nodes = []
    code = 1
    try:
        map_node = MapPublisher(context=context, parameter_overrides=[
            Parameter("yaml_filename", value=str(map_yaml or ""))])
        nodes.append(map_node)
        planner = PlannerNode(context=context, parameter_overrides=[
            Parameter(k, value=v) for k, v in params.items()])
        nodes.append(planner)
        sender = GoalSender(start=tuple(map(float, start)),
                            goals=[tuple(map(float, g)) for g in goals], context=context)
        nodes.append(sender)
        executor = MultiThreadedExecutor(num_threads=4, context=context)
        for n in nodes:
            executor.add_node(n)
        t0 = time.perf_counter()
        executor.spin_until_future_complete(sender.done, timeout_sec=timeout_s)
        wall = time.perf_counter() - t0
        outcomes = list(sender.outcomes)
        all_ok = sender.done.done() and bool(sender.done.result())

        grid = map_node.grid
        cfg = planner.config
        print(f"BiA*-MS demo: map {map_node.map_path} ({grid.width} x {grid.height} cells, "
              f"{grid.resolution} m/cell), robot radius {cfg.robot_radius_m} m, "
              f"algorithm {cfg.algorithm}, smoother {cfg.smoother}")
        print(f"start ({start[0]:.2f}, {start[1]:.2f}, {start[2]:.2f})")
        for o in outcomes:
            print("  " + o.summary())
        if not sender.done.done():
            print(f"demo: no answer within {timeout_s} s")
        png = plot_demo(grid, cfg.robot_radius_m, outcomes, start, Path(out_png),
                        cfg.occupied_threshold, cfg.unknown_is_obstacle)
        print(f"wrote {png} ({wall:.2f} s of ROS time in one process, ROS_DOMAIN_ID="
              f"{os.environ.get('ROS_DOMAIN_ID')})")
        code = 0 if all_ok else 1
    except Exception as exc:
        print(f"demo failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        code = 1
    finally:
        for n in reversed(nodes):
            n.destroy_node()
        rclpy.try_shutdown(context=context)
    return code


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m biastar_ms_ros.demo",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--map",
                        help=f"map_server YAML (default: the bundled {DEMO_MAP_YAML.name})")
    parser.add_argument("--start", nargs=3, type=float, metavar=("X", "Y", "YAW"))
    parser.add_argument("--goal", nargs=3, type=float, action="append", metavar=("X", "Y", "YAW"))
    parser.add_argument("--radius", type=float, help="robot radius, m (default 0.2)")
    parser.add_argument("--algorithm", help="astar | bidirectional | optimized | balanced")
    parser.add_argument("--out", default="out/demo.png", help="PNG to write (default out/demo.png)")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds (default 60)")
    args = parser.parse_args(argv)
    params = {}
    if args.radius is not None:
        params["robot_radius"] = float(args.radius)
    if args.algorithm:
        params["algorithm"] = args.algorithm
    from biastar_ms_ros.ros.entry import set_switch_interval

    set_switch_interval()  # the entry point's job, as in the planner's main()
    from biastar_ms_ros.planning.warmup import ensure_warm

    seconds, _ = ensure_warm()  # before the planner node says ready, as its main() does
    print(f"compiled kernels ready in {seconds:.2f} s", file=sys.stderr)
    return run(args.map, args.out, args.start, args.goal, args.timeout, params)


if __name__ == "__main__":
    raise SystemExit(main())
