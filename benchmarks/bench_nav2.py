"""Nav2 interface latency: ``compute_path_to_pose`` goal sent -> result received, and the
``is_path_valid`` check.

Runs the planner node and a client node in one process (MultiThreadedExecutor spinning in
a background thread; goals and results go through DDS on loopback). The map is a seeded
warehouse-size costmap, 1674 x 1006 cells at 3 cm (50 x 30 m: rack rows with aisles,
inflated as Nav2's costmap does, :func:`inflate_to_costmap`), planned in ``costmap`` mode.
For N seeded start/goal pairs at least ``--min-distance`` (default 10 m) apart, the client
sends ``ComputePathToPose`` (``use_start: true``, planner id ``GridBased``) and times the
result. Prints median / p90 / max (issue 21: p90 <= 60 ms).

``is_path_valid``: a 1000-pose path (a returned path resampled to 1000 poses) checked (a)
inside the node's service callback, called directly (the node's own work: reading the
poses, the robot pose, the check), (b) the vectorised check alone
(:func:`~biastar_ms_ros.ros.path_validity.invalid_poses`), (c) through the service (DDS
round trip, rclpy's message conversion included). Target (a) <= 5 ms. ``--huge`` adds the
callback on a 10^6-pose path built in-process (rclpy's own conversion of such a request
is not counted there; it is printed apart from a serialize/deserialize of 10^5 poses).

    python benchmarks/bench_nav2.py [--goals 30] [--seed 0] [--huge]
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
from nav_msgs.msg import OccupancyGrid, Path as PathMsg  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import MultiThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from biastar_ms_ros.planning.costmap import inflate_to_costmap  # noqa: E402
from biastar_ms_ros.bench.sampling import sample_free_pairs  # noqa: E402
from biastar_ms_ros.planning.grid import GridMap  # noqa: E402
from biastar_ms_ros.planning.planner import Planner, PlannerConfig  # noqa: E402
from biastar_ms_ros.ros import messages as conv  # noqa: E402
from biastar_ms_ros.ros.entry import set_switch_interval  # noqa: E402
from biastar_ms_ros.ros.path_validity import invalid_poses  # noqa: E402
from biastar_ms_ros.ros.planner_node import PlannerNode  # noqa: E402
from biastar_ms_ros.ros.qos import LATCHED_QOS  # noqa: E402

try:
    from nav2_msgs.action import ComputePathToPose  # noqa: E402
    from nav2_msgs.srv import IsPathValid  # noqa: E402
except ImportError as exc:  # pragma: no cover - printed
    print(f"nav2_msgs is not importable ({exc}); run scripts/env.sh")
    raise SystemExit(2)

W, H, RES = 1674, 1006, 0.03
RADIUS_M = 0.2


def warehouse(seed: int) -> GridMap:
    """A seeded 1674 x 1006 warehouse at 3 cm: outer walls, rack rows (1.2 m deep, 6-12 m
    long) separated by 2.4 m aisles, a cross aisle every few racks, a few pallets; as a
    Nav2-style costmap (inscribed radius 0.2 m)."""
    rng = np.random.default_rng(seed)
    data = np.zeros((H, W), np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    cell = lambda m: int(round(m / RES))  # noqa: E731
    row = cell(2.5)
    while row + cell(1.2) < H - cell(2.5):
        col = cell(3.0)
        while col < W - cell(3.0):
            length = cell(rng.uniform(6.0, 12.0))
            data[row:row + cell(1.2), col:min(col + length, W - cell(3.0))] = 100
            col += length + cell(3.0)  # a cross aisle
        row += cell(1.2) + cell(2.4)
    for _ in range(40):  # pallets in the aisles
        r, c = rng.integers(cell(1.0), H - cell(1.0)), rng.integers(cell(1.0), W - cell(1.0))
        data[r:r + cell(0.6), c:c + cell(0.6)] = 100
    return inflate_to_costmap(GridMap(width=W, height=H, resolution=RES, data=data), RADIUS_M)


class Client(Node):
    def __init__(self, context):
        super().__init__("nav2_bench", context=context)
        self.map_pub = self.create_publisher(OccupancyGrid, "map", LATCHED_QOS)
        self.action = ActionClient(self, ComputePathToPose, "compute_path_to_pose")
        self.valid = self.create_client(IsPathValid, "is_path_valid")


def wait(future_or_pred, timeout_s: float) -> bool:
    pred = future_or_pred.done if hasattr(future_or_pred, "done") else future_or_pred
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.0005)
    return pred()


def stats(values) -> str:
    a = np.asarray(values, float)
    return (f"median {np.median(a):.2f}  p90 {np.percentile(a, 90):.2f}  max {a.max():.2f}"
            f"  (n {len(a)})")


def resampled(path: PathMsg, n: int) -> PathMsg:
    pts = conv.path_to_array(path)
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(pts[:, :2], axis=0).T))]
    t = np.linspace(0.0, s[-1], n)
    xy = np.column_stack([np.interp(t, s, pts[:, 0]), np.interp(t, s, pts[:, 1])])
    return conv.make_path(xy, path.header.frame_id, path.header.stamp)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--goals", type=int, default=30)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--min-distance", type=float, default=10.0, help="metres")
    ap.add_argument("--algorithm", default="auto", help="the node's default: auto")
    ap.add_argument("--huge", action="store_true", help="also a 10^6-pose is_path_valid")
    args = ap.parse_args(argv)
    grid = warehouse(args.seed)
    cfg = PlannerConfig(map_kind="costmap", robot_radius_m=RADIUS_M, algorithm=args.algorithm)
    inflated = Planner(cfg).prepare(grid)
    pairs = sample_free_pairs(inflated, args.goals + args.warmup, args.seed, args.min_distance)

    set_switch_interval()  # as the planner's entry point does
    context = Context()
    rclpy.init(context=context, args=[])
    node = PlannerNode(context=context, parameter_overrides=[
        Parameter("robot_radius", value=RADIUS_M), Parameter("map_kind", value="costmap"),
        Parameter("algorithm", value=args.algorithm)])
    node.get_logger().set_level(rclpy.logging.LoggingSeverity.WARN)
    client = Client(context)
    executor = MultiThreadedExecutor(num_threads=4, context=context)
    executor.add_node(node)
    executor.add_node(client)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    latencies, planning, statuses, paths = [], [], {}, []
    try:
        if not wait(lambda: client.action.server_is_ready() and client.valid.service_is_ready()
                    and client.map_pub.get_subscription_count() > 0, 10.0):
            print("planner not discovered")
            return 1
        client.map_pub.publish(conv.grid_map_to_occupancy_grid(grid))
        if not wait(lambda: node.grid is not None, 120.0):
            print("map not accepted")
            return 1
        for i, (start, goal) in enumerate(pairs):
            g = ComputePathToPose.Goal(use_start=True, planner_id="GridBased")
            g.start.header.frame_id = g.goal.header.frame_id = "map"
            g.start.pose, g.goal.pose = conv.xyyaw_to_pose(*start), conv.xyyaw_to_pose(*goal)
            t0 = time.perf_counter()
            fut = client.action.send_goal_async(g)
            if not wait(fut, 30.0) or not fut.result().accepted:
                print(f"goal {i}: not accepted")
                continue
            res_fut = fut.result().get_result_async()
            if not wait(res_fut, 60.0):
                print(f"goal {i}: no result")
                continue
            t1 = time.perf_counter()
            res = res_fut.result().result
            key = "ok" if res.error_code == 0 and res.path.poses else str(res.error_code)
            if i < args.warmup:
                continue
            statuses[key] = statuses.get(key, 0) + 1
            if key != "ok":
                print(f"goal {i}: error {res.error_code}: {res.error_msg}")
                continue
            latencies.append((t1 - t0) * 1e3)
            planning.append(res.planning_time.sec * 1e3 + res.planning_time.nanosec / 1e6)
            paths.append(res.path)
        print(f"compute_path_to_pose on a warehouse costmap {W} x {H} at {RES} m (seed "
              f"{args.seed}), goals >= {args.min_distance} m apart, algorithm "
              f"{args.algorithm}, costmap mode: {len(latencies)}/{args.goals} ok {statuses}")
        if latencies:
            lat = np.array(latencies)
            print(f"  goal sent -> result received ms: {stats(lat)}")
            print(f"  result.planning_time ms:         {stats(planning)}")
            print(f"  target p90 <= 60 ms: "
                  f"{'met' if np.percentile(lat, 90) <= 60 else 'NOT met'}")

        # ------------------------------------------------------------ is_path_valid
        if paths:
            nav2 = node.wiring.nav2
            blocked = Planner(node.config).prepare(node.grid).blocked
            cb, core, rtt = [], [], []
            for p in paths:
                path = resampled(p, 1000)
                req = IsPathValid.Request(path=path)
                t0 = time.perf_counter()
                answer = nav2._on_is_path_valid(req, IsPathValid.Response())
                cb.append((time.perf_counter() - t0) * 1e3)
                assert answer.is_valid, list(answer.invalid_pose_indices)[:5]
                xy = conv.path_to_array(path)[:, :2]
                t0 = time.perf_counter()
                invalid_poses(node.grid, blocked, xy)
                core.append((time.perf_counter() - t0) * 1e3)
                t0 = time.perf_counter()
                fut = client.valid.call_async(req)
                if wait(fut, 10.0):
                    rtt.append((time.perf_counter() - t0) * 1e3)
            print(f"is_path_valid, 1000 poses on {W} x {H}:")
            print(f"  the node's callback ms:          {stats(cb)}; target <= 5 ms: "
                  f"{'met' if np.median(cb) <= 5 else 'NOT met'}")
            print(f"  the vectorised check alone ms:   {stats(core)}")
            print(f"  service round trip (DDS) ms:     {stats(rtt)}")
            if args.huge:
                from rclpy.serialization import deserialize_message, serialize_message
                big = resampled(paths[0], 1_000_000)
                t0 = time.perf_counter()
                answer = nav2._on_is_path_valid(IsPathValid.Request(path=big),
                                                IsPathValid.Response())
                print(f"  10^6 poses, the node's callback: "
                      f"{(time.perf_counter() - t0) * 1e3:.0f} ms, valid {answer.is_valid}")
                small = resampled(paths[0], 100_000)
                t0 = time.perf_counter()
                raw = serialize_message(IsPathValid.Request(path=small))
                t1 = time.perf_counter()
                deserialize_message(raw, IsPathValid.Request)
                t2 = time.perf_counter()
                print(f"  rclpy's own conversion of a 10^5-pose request: serialize "
                      f"{(t1 - t0) * 1e3:.0f} ms, deserialize {(t2 - t1) * 1e3:.0f} ms")
    finally:
        executor.shutdown(timeout_sec=2.0)
        spinner.join(timeout=5.0)
        node.destroy_node()
        client.destroy_node()
        rclpy.try_shutdown(context=context)
    return 0 if len(latencies) == args.goals else 1


if __name__ == "__main__":
    raise SystemExit(main())
