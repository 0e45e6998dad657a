"""Nav2 interface latency: ``compute_path_to_pose`` goal sent -> result received, and the
``is_path_valid`` check.

Runs the planner node and a client node in one process, each on its own executor (the
node's entry-point MultiThreadedExecutor; a SingleThreadedExecutor for the client, as
Nav2's nodes have their own), each spinning in a background thread; goals and results go
through DDS on loopback. The map is a seeded
warehouse-size costmap, 1674 x 1006 cells at 3 cm (50 x 30 m: rack rows with aisles,
inflated as Nav2's costmap does, :func:`inflate_to_costmap`), planned in ``costmap`` mode.
For N seeded start/goal pairs at least ``--min-distance`` (default 10 m) apart, the client
sends ``ComputePathToPose`` (``use_start: true``, planner id ``GridBased``) and times the
result. Prints median / p90 / max (issue 21: p90 <= 60 ms) of goal sent -> result
received (as Python objects, rclpy's conversion of the ~1000-pose path included) and ->
result taken off the wire (before that conversion: what a C++ client such as Nav2's
behaviour tree sees, give or take its own ~0.1 ms deserialization), and the breakdown
between the hand-off points the node stamps
(:attr:`~biastar_ms_ros.ros.nav2_server.Nav2Server.timings`, :data:`SEGMENTS`). The
client sends each goal and requests its result from its executor's thread and is woken
by the result (no polling).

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
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from biastar_ms_ros.planning.costmap import inflate_to_costmap  # noqa: E402
from biastar_ms_ros.bench.sampling import sample_free_pairs  # noqa: E402
from biastar_ms_ros.planning.grid import GridMap  # noqa: E402
from biastar_ms_ros.planning.planner import Planner, PlannerConfig  # noqa: E402
from biastar_ms_ros.ros import messages as conv  # noqa: E402
from biastar_ms_ros.ros.entry import set_switch_interval  # noqa: E402
from biastar_ms_ros.ros.path_validity import invalid_poses  # noqa: E402
from biastar_ms_ros.ros.planner_node import EXECUTOR_THREADS, PlannerNode  # noqa: E402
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


class _TimedActionClient(ActionClient):
    """rclpy's ActionClient as Nav2's C++ clients use theirs: :meth:`send` sends a goal from
    the client's own executor thread (``goal_sent`` stamped just before) and the result is
    requested as soon as the goal response arrives, in that thread too (rclpy registers a
    pending request only after sending it: from another thread, a fast response can be
    dropped as unexpected). Stamps (``time.perf_counter()``): ``take`` / ``taken`` before
    and after rclpy takes the result response and converts it to Python objects,
    ``received`` once its future is done; :attr:`answered` is set then (the bench waits on
    it, no polling)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.stamps: dict[str, float] = {}
        self.answered = threading.Event()
        self.goal_future = self.result_future = None
        self._goal = None

    def send(self, executor, goal) -> None:
        """Send ``goal`` from ``executor``'s thread (the one spinning this client)."""
        self.answered.clear()
        self.stamps.clear()
        self.goal_future = self.result_future = None
        self._goal = goal
        executor.create_task(self._send)

    def _send(self) -> None:
        self.stamps["goal_sent"] = time.perf_counter()
        self.goal_future = self.send_goal_async(self._goal)

    def take_data(self):
        t0 = time.perf_counter()
        data = super().take_data()
        if "result" in data:
            self.stamps.update(take=t0, taken=time.perf_counter())
        return data

    async def execute(self, taken_data):
        await super().execute(taken_data)
        if "goal" in taken_data and self.goal_future is not None and self.goal_future.done():
            handle = self.goal_future.result()
            if handle.accepted:
                self.result_future = handle.get_result_async()
            else:
                self.answered.set()
        if "result" in taken_data:
            self.stamps["received"] = time.perf_counter()
            self.answered.set()


class Client(Node):
    def __init__(self, context):
        super().__init__("nav2_bench", context=context)
        self.map_pub = self.create_publisher(OccupancyGrid, "map", LATCHED_QOS)
        self.action = _TimedActionClient(self, ComputePathToPose, "compute_path_to_pose")
        self.valid = self.create_client(IsPathValid, "is_path_valid")


def wait_future(future, timeout_s: float) -> bool:
    """Wait (without polling) until ``future`` is done, at most ``timeout_s`` seconds."""
    event = threading.Event()
    future.add_done_callback(lambda _f: event.set())
    return event.wait(timeout_s) or future.done()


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


#: The hand-off points of one goal, in order (perf_counter stamps: the bench client's and
#: the node's, :attr:`~biastar_ms_ros.ros.nav2_server.Nav2Server.timings`), with what the
#: segment that ends there holds.
SEGMENTS = (
    ("goal_sent", "client: send_goal_async"),
    ("execute", "goal request in, accepted, goal response, execute task started"),
    ("queued", "request checked (start, tf, endpoints) and queued"),
    ("started", "worker thread picked it up"),
    ("planned", "planning (Planner.plan)"),
    ("published", "plan/smoothed built and published"),
    ("reported", "log line and /diagnostics"),
    ("resumed", "report -> the goal's execute coroutine resumed"),
    ("result_path", "result path as a nav_msgs/Path object"),
    ("plan_published", "planning_time, plan published"),
    ("answered", "goal succeeded (status published)"),
    ("sent", "rclpy: result future, get_result response sent"),
    ("take", "transport + the client's executor wake-up"),
    ("taken", "client: rclpy converts the result to Python objects"),
    ("received", "client: result future done"),
)


def breakdown(records: list[dict[str, float]]) -> None:
    """Median / p90 (ms) of each segment between consecutive hand-off points."""
    if not records:
        return
    print("  breakdown, ms between consecutive points (median / p90 over "
          f"{len(records)} goals):")
    prev = SEGMENTS[0][0]
    for point, what in SEGMENTS[1:]:
        d = [(r[point] - r[prev]) * 1e3 for r in records if point in r and prev in r]
        if d:
            print(f"    {point:<12} {np.median(d):7.2f} / {np.percentile(d, 90):7.2f}  {what}")
            prev = point
    total = [(r["received"] - r["goal_sent"]) * 1e3 for r in records if "received" in r]
    print(f"    {'total':<12} {np.median(total):7.2f} / {np.percentile(total, 90):7.2f}")
    late = [(r["companions"] - r["reported"]) * 1e3 for r in records
            if "companions" in r and "reported" in r]
    if late:
        print(f"    plan/raw, critical, trajectory, markers done, after the report (the "
              f"answer first): {np.median(late):.2f} / {np.percentile(late, 90):.2f} ms")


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
    # The node spins as its entry point spins it (a MultiThreadedExecutor of
    # EXECUTOR_THREADS, make_executor); the client, as Nav2's nodes, on one of its own.
    executors = [MultiThreadedExecutor(num_threads=EXECUTOR_THREADS, context=context),
                 SingleThreadedExecutor(context=context)]
    executors[0].add_node(node)
    executors[1].add_node(client)
    spinners = [threading.Thread(target=e.spin, daemon=True) for e in executors]
    for t in spinners:
        t.start()
    latencies, planning, statuses, paths, stamps, poses, wire = [], [], {}, [], [], [], []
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
            action = client.action
            action.send(executors[-1], g)
            if not action.answered.wait(60.0) or action.result_future is None \
                    or not action.result_future.done():
                print(f"goal {i}: not accepted or no result")
                continue
            t0, t1 = action.stamps["goal_sent"], action.stamps["received"]
            res = action.result_future.result().result
            key = "ok" if res.error_code == 0 and res.path.poses else str(res.error_code)
            if i < args.warmup:
                continue
            statuses[key] = statuses.get(key, 0) + 1
            if key != "ok":
                print(f"goal {i}: error {res.error_code}: {res.error_msg}")
                continue
            latencies.append((t1 - t0) * 1e3)
            wire.append((action.stamps["take"] - t0) * 1e3)
            timings = getattr(node.wiring.nav2, "timings", None)  # (a node without them)
            server = timings[-1] if timings else {}
            if server.get("execute", 0.0) >= t0:
                stamps.append(dict(server, **action.stamps))
            planning.append(res.planning_time.sec * 1e3 + res.planning_time.nanosec / 1e6)
            paths.append(res.path)
            poses.append(len(res.path.poses))
        print(f"compute_path_to_pose on a warehouse costmap {W} x {H} at {RES} m (seed "
              f"{args.seed}), goals >= {args.min_distance} m apart, algorithm "
              f"{args.algorithm}, costmap mode: {len(latencies)}/{args.goals} ok {statuses}")
        if latencies:
            lat = np.array(latencies)
            print(f"  goal sent -> result received ms: {stats(lat)}")
            print("    (as Python objects: rclpy's conversion of the path included)")
            print(f"  goal sent -> result taken ms:    {stats(wire)}")
            print("    (off the wire, before rclpy converts it: what a C++ client sees)")
            print(f"  result.planning_time ms:         {stats(planning)}")
            for what, values in (("received", lat), ("taken", wire)):
                print(f"  target p90 <= 60 ms, {what}: "
                      f"{'met' if np.percentile(values, 90) <= 60 else 'NOT met'}")
            print(f"  result path poses:               {stats(poses)}")
            breakdown(stamps)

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
                if wait_future(fut, 10.0):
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
        for e in executors:
            e.shutdown(timeout_sec=2.0)
        for t in spinners:
            t.join(timeout=5.0)
        node.destroy_node()
        client.destroy_node()
        rclpy.try_shutdown(context=context)
    return 0 if len(latencies) == args.goals else 1


if __name__ == "__main__":
    raise SystemExit(main())
