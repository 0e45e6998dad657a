"""Planner node latency: goal message in -> smoothed path message out.

Runs the planner node and a benchmark node in one process (MultiThreadedExecutor
spinning in a background thread; messages still go through DDS on loopback),
publishes the map tb3_sandbox (``../shared/maps/ros/tb3_sandbox.yaml``, robot
radius 0.2 m), then for each of N seeded random start/goal pairs (free after
inflation and connected, at least ``--min-distance`` apart) publishes the start
on ``initialpose`` and the goal on ``goal_pose`` and times the arrival of
``plan/smoothed``. Prints median / p90 / max latency, the planner's own time
(from ``/diagnostics``) and the node overhead. Target: median < 100 ms.

``--synthetic N --resolution R`` uses a seeded N x N map instead (rectangular obstacles,
about 10 % of the cells; issue 12: 1500 x 1500 at 3 cm, p90 <= 60 ms). The resident set
size of this process (planner node + benchmark node) is printed after the map was
accepted and at the end (issue 12: <= 400 MiB on a 4000 x 4000 map).

    python benchmarks/bench_node_latency.py [--goals 50] [--seed 0] [--map PATH]
    python benchmarks/bench_node_latency.py --synthetic 1500 --resolution 0.03 --goals 50
    python benchmarks/bench_node_latency.py --synthetic 4000 --resolution 0.05 --goals 10
    python benchmarks/bench_node_latency.py --synthetic 1500 --message-objects  # the reference

``--message-objects`` makes the node publish message objects instead of the pre-serialized
bytes (``cdr.fast_serialization_available``), to compare the two in one session.

Costmap mode (issue 22 target 4): ``--map-kind costmap`` publishes the map as a Nav2-style
costmap (:func:`~biastar_ms_ros.planning.costmap.inflate_to_costmap`, inscribed radius
``--radius``) and plans in ``map_kind: costmap``; ``--critical-method theta`` with
``--algorithm auto`` is the Nav2 ``GridBased`` id. ``--republish same`` publishes the costmap
again (a new message, the same cells) before every goal and waits until the node accepted
it, as Nav2 republishes its global costmap every second; ``--republish change`` does the same
with a small local change each time (a 0.6 m lethal block at a seeded place, the previous one
gone: cost increases there and decreases where the last one was). The node's own time to
accept each republished map (``prepare_ms`` of its map diagnostics) is printed too.

    python benchmarks/bench_node_latency.py --synthetic 1500 --resolution 0.03 --map-kind costmap \
        --algorithm auto --critical-method theta --republish change
"""
from __future__ import annotations

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # before rclpy is imported
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 200))

import argparse  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped  # noqa: E402
from nav_msgs.msg import OccupancyGrid, Path as PathMsg  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import MultiThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from biastar_ms_ros.planning.costmap import inflate_to_costmap  # noqa: E402
from biastar_ms_ros.planning.grid import GridMap  # noqa: E402
from biastar_ms_ros.planning.inflation import inflate  # noqa: E402
from biastar_ms_ros.bench.costmaps import changed_costmap  # noqa: E402
from biastar_ms_ros.bench.sampling import sample_free_pairs  # noqa: E402
from biastar_ms_ros.io import load_map_server_yaml  # noqa: E402
from biastar_ms_ros.ros import cdr  # noqa: E402
from biastar_ms_ros.ros import messages as conv  # noqa: E402
from biastar_ms_ros.ros.entry import set_switch_interval  # noqa: E402
from biastar_ms_ros.ros.planner_node import PlannerNode  # noqa: E402
from biastar_ms_ros.ros.qos import LATCHED_QOS, POSE_QOS  # noqa: E402

DEFAULT_MAP = REPO.parent / "shared" / "maps" / "ros" / "tb3_sandbox.yaml"


def synthetic_map(size: int, resolution: float, seed: int) -> GridMap:
    """A seeded size x size map: a border wall and random axis-aligned boxes (1-4 % of the
    side each) until about 10 % of the cells are obstacles."""
    rng = np.random.default_rng(seed)
    data = np.zeros((size, size), np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    target = 0.10 * size * size
    while (data == 100).sum() < target:
        h, w = rng.integers(max(2, size // 100), max(3, size // 25), size=2)
        r, c = rng.integers(1, size - h - 1), rng.integers(1, size - w - 1)
        data[r:r + h, c:c + w] = 100
    return GridMap(width=size, height=size, resolution=resolution, data=data)


def rss_mib() -> float:
    """Resident set size of this process (``VmRSS``), MiB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def sample_pairs(grid, radius_m: float, n: int, seed: int, min_distance_m: float):
    """``n`` (start, goal) pairs of free, mutually reachable cell centres (metres, yaw)."""
    return sample_free_pairs(inflate(grid, radius_m), n, seed, min_distance_m)


class Bench(Node):
    def __init__(self, context):
        super().__init__("latency_bench", context=context)
        self.map_pub = self.create_publisher(OccupancyGrid, "map", LATCHED_QOS)
        self.init_pub = self.create_publisher(PoseWithCovarianceStamped, "initialpose", POSE_QOS)
        self.goal_pub = self.create_publisher(PoseStamped, "goal_pose", POSE_QOS)
        self.lock = threading.Lock()
        self.event = threading.Event()
        self.smoothed: list[tuple[float, PathMsg]] = []
        self.diags: list[dict[str, str]] = []
        self.create_subscription(PathMsg, "plan/smoothed", self.on_path, LATCHED_QOS)
        self.create_subscription(DiagnosticArray, "/diagnostics", self.on_diag, 50)

    def on_path(self, msg: PathMsg) -> None:
        t = time.perf_counter()
        with self.lock:
            self.smoothed.append((t, msg))
        self.event.set()

    def on_diag(self, msg: DiagnosticArray) -> None:
        with self.lock:
            for st in msg.status:
                values = {kv.key: kv.value for kv in st.values}
                values["_name"] = st.name
                self.diags.append(values)
        self.event.set()

    def wait(self, predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                if predicate():
                    return True
            self.event.wait(0.01)
            self.event.clear()
        with self.lock:
            return predicate()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--map", default=str(DEFAULT_MAP))
    ap.add_argument("--radius", type=float, default=0.2)
    ap.add_argument("--goals", type=int, default=50)
    ap.add_argument("--warmup", type=int, default=3, help="extra goals first, not counted")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--min-distance", type=float, default=1.0, help="metres between start/goal")
    ap.add_argument("--algorithm", default="optimized")
    ap.add_argument("--synthetic", type=int, default=0, metavar="N",
                    help="a seeded N x N map instead of --map")
    ap.add_argument("--resolution", type=float, default=0.03, help="of --synthetic, m")
    ap.add_argument("--map-kind", default="occupancy", choices=("occupancy", "costmap"),
                    help="costmap: publish the map as a Nav2-style costmap and plan on it")
    ap.add_argument("--critical-method", default=None,
                    help="the node's critical_method (default: its own default)")
    ap.add_argument("--republish", default="none", choices=("none", "same", "change"),
                    help="publish the map again before every goal: the same cells, or with a "
                         "small local change (costmap mode's live global costmap)")
    ap.add_argument("--message-objects", action="store_true",
                    help="the node publishes message objects (messages.make_path ...), "
                         "not the pre-serialized bytes (the reference, for a comparison)")
    args = ap.parse_args(argv)
    if args.message_objects:
        cdr._FAST_OK = False  # read by the node's wiring when it is made
    if args.synthetic:
        grid = synthetic_map(args.synthetic, args.resolution, args.seed)
        map_name = f"synthetic {args.synthetic} x {args.synthetic} (seed {args.seed})"
    elif not Path(args.map).is_file():
        print(f"map not found: {args.map}")
        return 2
    else:
        grid = load_map_server_yaml(args.map)
        map_name = Path(args.map).name
    pairs = sample_pairs(grid, args.radius, args.goals + args.warmup, args.seed,
                         args.min_distance)
    if args.map_kind == "costmap":
        grid = inflate_to_costmap(grid, args.radius)

    set_switch_interval()  # as the planner's entry point does
    context = Context()
    rclpy.init(context=context, args=[])
    overrides = [Parameter("robot_radius", value=args.radius),
                 Parameter("algorithm", value=args.algorithm),
                 Parameter("map_kind", value=args.map_kind)]
    if args.critical_method:
        overrides.append(Parameter("critical_method", value=args.critical_method))
    planner = PlannerNode(context=context, parameter_overrides=overrides)
    planner.get_logger().set_level(rclpy.logging.LoggingSeverity.WARN)
    bench = Bench(context)
    executor = MultiThreadedExecutor(num_threads=4, context=context)
    executor.add_node(planner)
    executor.add_node(bench)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    latencies, plan_ms, internal_ms = [], [], []
    stages, statuses = {"search": [], "critical": [], "smooth": []}, {}
    accept_ms = []
    try:
        ok = bench.wait(lambda: bench.goal_pub.get_subscription_count() > 0
                        and bench.init_pub.get_subscription_count() > 0
                        and bench.map_pub.get_subscription_count() > 0, 10.0)
        if not ok:
            print("planner not discovered")
            return 1
        bench.map_pub.publish(conv.grid_map_to_occupancy_grid(grid))
        if not bench.wait(lambda: any(d["_name"].endswith(": map") for d in bench.diags), 120.0):
            print("map not accepted")
            return 1
        rss_map = rss_mib()
        for i, (start, goal) in enumerate(pairs):
            if args.republish != "none":
                again = grid if args.republish == "same" else changed_costmap(
                    grid, i, args.seed, [grid.world_to_cell(*p[:2]) for p in (start, goal)])
                with bench.lock:
                    n_maps = len(bench.diags)
                bench.map_pub.publish(conv.grid_map_to_occupancy_grid(again))
                maps = lambda: [d for d in bench.diags[n_maps:] if d["_name"].endswith(": map")]  # noqa
                if not bench.wait(lambda: maps(), 60.0):
                    print(f"goal {i}: republished map not accepted")
                    continue
                if i >= args.warmup:
                    accept_ms.append(float(maps()[0].get("prepare_ms", "nan")))
            msg = PoseWithCovarianceStamped()
            msg.header.frame_id = "map"
            msg.pose.pose = conv.xyyaw_to_pose(*start)
            bench.init_pub.publish(msg)
            # Start and goal are separate topics: wait until the planner uses this start.
            def start_taken(want=start) -> bool:
                got = planner.current_start()[0]
                return got is not None and all(abs(a - b) < 1e-6 for a, b in zip(got, want))
            if not bench.wait(start_taken, 5.0):
                print(f"goal {i}: start not taken")
                continue
            with bench.lock:
                n_paths, n_diags = len(bench.smoothed), len(bench.diags)
            g = PoseStamped()
            g.header.frame_id = "map"
            g.pose = conv.xyyaw_to_pose(*goal)
            t0 = time.perf_counter()
            bench.goal_pub.publish(g)
            plans = lambda: [d for d in bench.diags[n_diags:] if d["_name"].endswith(": plan")]  # noqa
            if not bench.wait(lambda: plans(), 30.0):
                print(f"goal {i}: no diagnostics")
                continue
            d = plans()[0]
            status = d["status"]
            if status == "ok":
                if not bench.wait(lambda: len(bench.smoothed) > n_paths, 5.0):
                    print(f"goal {i}: ok but no path")
                    continue
                t1 = bench.smoothed[n_paths][0]
            if i < args.warmup:
                continue
            statuses[status] = statuses.get(status, 0) + 1
            if status != "ok":
                print(f"goal {i}: {status}: {d.get('message')}")
                continue
            latencies.append((t1 - t0) * 1e3)
            plan_ms.append(float(d["time_total_ms"]))
            internal_ms.append(float(d["latency_ms"]))
            for k in stages:
                stages[k].append(float(d.get(f"time_{k}_ms", "nan")))
    finally:
        executor.shutdown(timeout_sec=2.0)
        spinner.join(timeout=5.0)
        planner.destroy_node()
        bench.destroy_node()
        rclpy.try_shutdown(context=context)

    lat = np.array(latencies)
    pm = np.array(plan_ms)
    rss_end = rss_mib()
    print(f"node latency on {map_name} ({grid.width}x{grid.height}, "
          f"{grid.resolution} m, {args.map_kind}), radius {args.radius} m, algorithm "
          f"{args.algorithm}, critical {args.critical_method or 'default'}, republish "
          f"{args.republish}, "
          f"seed {args.seed}, outputs as "
          f"{'message objects' if args.message_objects else 'pre-serialized bytes'}: "
          f"{len(lat)}/{args.goals} goals ok {statuses}")
    if len(lat):
        print(f"  goal -> plan/smoothed latency ms: median {np.median(lat):.1f}  "
              f"p90 {np.percentile(lat, 90):.1f}  max {lat.max():.1f}  mean {lat.mean():.1f}")
        print(f"  planner total ms:               median {np.median(pm):.1f}  "
              f"p90 {np.percentile(pm, 90):.1f}  max {pm.max():.1f}")
        print(f"  node overhead ms (latency - planner): median {np.median(lat - pm):.1f}  "
              f"p90 {np.percentile(lat - pm, 90):.1f}")
        im = np.array(internal_ms)
        print(f"  inside the node, goal callback -> plan/smoothed and diagnostics published "
              f"(the other outputs follow), ms: median {np.median(im):.1f}  "
              f"p90 {np.percentile(im, 90):.1f}")
        print("  stage medians ms: " + ", ".join(f"{k} {np.nanmedian(v):.1f}"
                                                 for k, v in stages.items()))
        print(f"  target median < 100 ms: {'met' if np.median(lat) < 100 else 'NOT met'}; "
              f"p90 <= 60 ms: {'met' if np.percentile(lat, 90) <= 60 else 'NOT met'}")
    if accept_ms:
        am = np.array(accept_ms)
        print(f"  republished map accepted by the node (prepare_ms): median {np.median(am):.1f}  "
              f"p90 {np.percentile(am, 90):.1f}  max {am.max():.1f}")
    print(f"  VmRSS of this process (planner + bench node): {rss_map:.0f} MiB after the map was "
          f"accepted, {rss_end:.0f} MiB at the end")
    return 0 if len(lat) == args.goals else 1


if __name__ == "__main__":
    raise SystemExit(main())
