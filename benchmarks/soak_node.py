"""Load and soak test of the planner node: many goals at a fixed rate, one process.

Runs the planner node and a soak node in one process (MultiThreadedExecutor in a
background thread; messages still go through DDS, on loopback only), publishes the map
tb3_sandbox (``../shared/maps/ros/tb3_sandbox.yaml``, robot radius 0.2 m) and one start,
then sends ``--goals`` goals at ``--rate`` Hz on ``goal_pose`` without waiting for results,
so most plans are preempted by the next goal. Every ``--bad-every``-th goal lies outside
the map (a documented failure). Goal ``i`` carries its sequence number in its yaw, which
``/diagnostics`` reports back (key ``goal``), so each goal is matched to its own result.

Checks (exit status 1 if one fails):

1. the node is alive: its worker thread runs and a ``plan_path`` call afterwards plans;
2. every goal that reached the node got exactly one result in ``/diagnostics`` with a
   documented status (the request ids of the results have no gap, and the newest goal has
   one; older goals may be dropped by the transport before the node takes them: the
   ``goal_pose`` subscription keeps the last 10, see ``ros/qos.py``; they are counted):
   ``ok`` (then its path was published: ``plan_stamp`` equals the stamp of a received
   ``plan/smoothed``), ``cancelled`` (superseded, ``superseded_by`` names a later request)
   or another failure status (a goal outside the map: always ``goal_outside_map``, decided
   on arrival); no path was published for a request that did not end ``ok``;
3. the last goal's plan is the one published: the last ``plan/smoothed`` received, and
   the one a late (transient_local) subscriber gets, has the last goal's ``plan_stamp``
   and ends at the last goal;
4. resident memory (``VmRSS`` of this process) grew by less than ``--max-rss-growth-mib``
   (default 20 MiB) from goal ``--rss-from`` (default 100) to the end.

    python benchmarks/soak_node.py [--goals 1000] [--rate 20] [--seed 0] [--map PATH]
"""
from __future__ import annotations

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # before rclpy is imported
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 200))

import argparse  # noqa: E402
import collections  # noqa: E402
import math  # noqa: E402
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
from nav_msgs.srv import GetPlan  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import MultiThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from biastar_ms_ros.planning.inflation import inflate  # noqa: E402
from biastar_ms_ros.bench.sampling import sample_free_pairs  # noqa: E402
from biastar_ms_ros.io import load_map_server_yaml  # noqa: E402
from biastar_ms_ros.planning.planner import STATUSES  # noqa: E402
from biastar_ms_ros.ros import messages as conv  # noqa: E402
from biastar_ms_ros.ros.entry import set_switch_interval  # noqa: E402
from biastar_ms_ros.ros.planner_node import PlannerNode  # noqa: E402
from biastar_ms_ros.ros.qos import LATCHED_QOS, POSE_QOS  # noqa: E402

DEFAULT_MAP = REPO.parent / "shared" / "maps" / "ros" / "tb3_sandbox.yaml"
#: Goal i has yaw YAW0 + i * step (step = YAW_SPAN / goals): unique, within (-pi, pi).
YAW0, YAW_SPAN = -3.1, 6.2
#: Receive every plan (the node's publisher keeps 1; a deeper reader queue loses none).
RECORD_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


def rss_mib() -> float:
    """Resident set size of this process (``VmRSS`` in /proc/self/status), MiB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


class Soak(Node):
    """Publishes the map, the start and the goals; records results compactly (only a few
    fields per goal, so the recorder itself does not grow the RSS being measured)."""

    def __init__(self, context, goals: int):
        super().__init__("soak", context=context)
        self.step = YAW_SPAN / goals
        self.map_pub = self.create_publisher(OccupancyGrid, "map", LATCHED_QOS)
        self.init_pub = self.create_publisher(PoseWithCovarianceStamped, "initialpose", POSE_QOS)
        self.goal_pub = self.create_publisher(PoseStamped, "goal_pose", POSE_QOS)
        self.client = self.create_client(GetPlan, "plan_path")
        self.lock = threading.Lock()
        self.results: dict[int, list[dict[str, str]]] = collections.defaultdict(list)
        self.other_diags: list[tuple[str, str]] = []
        self.paths: list[tuple[str, float, float]] = []  # (stamp, end x, end y)
        self.create_subscription(PathMsg, "plan/smoothed", self.on_path, RECORD_QOS)
        self.create_subscription(DiagnosticArray, "/diagnostics", self.on_diag, 1000)

    def goal_msg(self, seq: int, x: float, y: float) -> PoseStamped:
        msg = PoseStamped()
        msg.header.frame_id = "map"
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.pose = conv.xyyaw_to_pose(x, y, YAW0 + seq * self.step)
        return msg

    def on_path(self, msg: PathMsg) -> None:
        last = msg.poses[-1].pose.position if msg.poses else None
        with self.lock:
            self.paths.append((conv.stamp_key(msg.header.stamp),
                               last.x if last else math.nan, last.y if last else math.nan))

    def on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            if not st.name.endswith(": plan") or values.get("source") != "goal_pose":
                with self.lock:
                    self.other_diags.append((st.name, st.message))
                continue
            seq = self.seq_of(values.get("goal", ""))
            keep = {k: values.get(k, "") for k in ("status", "request_id", "plan_stamp",
                                                    "superseded_by", "latency_ms", "message")}
            keep["message"] = keep["message"][:120]
            with self.lock:
                self.results[seq].append(keep)

    def seq_of(self, goal_text: str) -> int:
        """Sequence number from the diagnostics' ``goal`` ``[x, y, yaw]``; -1 if unknown."""
        try:
            yaw = float(goal_text.strip("[]").split(",")[2])
        except (IndexError, ValueError):
            return -1
        seq = (yaw - YAW0) / self.step
        return int(round(seq)) if abs(seq - round(seq)) < 0.05 else -1


def wait_until(predicate, timeout_s: float, poll_s: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll_s)
    return predicate()



def flood_verdict(n_goals: int, results: dict[int, list[dict]]) -> tuple[list[int], list[str]]:
    """``(lost, failures)`` of a goal flood: ``lost``, the goals without a result (the
    transport dropped them before the node: a goal that reaches the node gets a request id
    and a result); ``failures``: a gap in the results' request ids (a goal that reached the
    node and was never answered) or the newest goal without a result."""
    lost = [i for i in range(n_goals) if i not in results]
    ids = sorted({int(r["request_id"]) for i, rs in results.items() if i >= 0 for r in rs
                  if str(r.get("request_id", "")).lstrip("-").isdigit()})
    failures = []
    gaps = sorted(set(range(ids[0], ids[-1] + 1)) - set(ids)) if ids else []
    if gaps:
        failures.append(f"{len(gaps)} requests reached the node without a result, "
                        f"e.g. ids {gaps[:5]}")
    if n_goals and (n_goals - 1) in lost:
        failures.append("the newest goal has no result")
    return lost, failures

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--map", default=str(DEFAULT_MAP))
    ap.add_argument("--radius", type=float, default=0.2, help="robot radius, metres")
    ap.add_argument("--goals", type=int, default=1000)
    ap.add_argument("--rate", type=float, default=20.0, help="goals per second")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--bad-every", type=int, default=50,
                    help="every N-th goal is outside the map (0 = none)")
    ap.add_argument("--rss-from", type=int, default=100, help="goal of the first RSS reading")
    ap.add_argument("--max-rss-growth-mib", type=float, default=20.0)
    ap.add_argument("--drain", type=float, default=30.0,
                    help="seconds to wait for the last results")
    args = ap.parse_args(argv)
    if not Path(args.map).is_file():
        print(f"map not found: {args.map}")
        return 2
    if not 0 < args.rss_from < args.goals:
        print("--rss-from must lie between 0 and --goals")
        return 2

    grid = load_map_server_yaml(args.map)
    inflated = inflate(grid, args.radius)
    pairs = sample_free_pairs(inflated, args.goals + 1, seed=args.seed, min_distance_m=1.0)
    start = pairs[0][0]
    goals = [p[1][:2] for p in pairs[1:]]
    outside = (grid.origin_x - 5.0, grid.origin_y - 5.0)
    for i in range(args.goals - 1):  # the last goal stays valid
        if args.bad_every and i % args.bad_every == args.bad_every - 1:
            goals[i] = outside

    set_switch_interval()  # as the planner's entry point does
    context = Context()
    rclpy.init(context=context)
    executor = MultiThreadedExecutor(num_threads=4, context=context)
    planner = PlannerNode(context=context,
                          parameter_overrides=[Parameter("robot_radius", value=args.radius)])
    soak = Soak(context, args.goals)
    executor.add_node(planner)
    executor.add_node(soak)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    failures: list[str] = []
    try:
        assert wait_until(lambda: soak.goal_pub.get_subscription_count() > 0
                          and soak.map_pub.get_subscription_count() > 0
                          and soak.init_pub.get_subscription_count() > 0, 10.0), "discovery"
        soak.map_pub.publish(conv.grid_map_to_occupancy_grid(grid))
        assert wait_until(lambda: planner.grid is not None, 10.0), "map not accepted"
        msg = PoseWithCovarianceStamped()
        msg.header.frame_id = "map"
        msg.pose.pose = conv.xyyaw_to_pose(*start)
        soak.init_pub.publish(msg)
        assert wait_until(lambda: planner.current_start()[0] is not None, 5.0), "no start"
        print(f"map {Path(args.map).name}: {grid.width} x {grid.height} cells at "
              f"{grid.resolution} m, radius {args.radius} m; start ({start[0]:.2f}, "
              f"{start[1]:.2f}); {args.goals} goals at {args.rate:g} Hz "
              f"(every {args.bad_every}-th outside the map)")

        rss: dict[int, float] = {0: rss_mib()}
        period = 1.0 / args.rate
        t0 = time.perf_counter()
        for i, (x, y) in enumerate(goals):
            delay = t0 + i * period - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            soak.goal_pub.publish(soak.goal_msg(i, x, y))
            if (i + 1) % 100 == 0 or i + 1 == args.rss_from:
                rss[i + 1] = rss_mib()
        send_s = time.perf_counter() - t0
        got_all = wait_until(lambda: len(soak.results) >= args.goals
                             and bool(soak.results.get(args.goals - 1)), args.drain)
        time.sleep(0.5)  # late duplicates, if any, would arrive now
        rss_end = rss_mib()
        with soak.lock:
            results = {k: list(v) for k, v in soak.results.items()}
            paths = list(soak.paths)
            others = list(soak.other_diags)

        # 2. every goal: exactly one documented result; published iff ok.
        statuses = collections.Counter()
        missing = [i for i in range(args.goals) if i not in results]
        dupes = [i for i, r in results.items() if len(r) != 1]
        unmatched = results.get(-1, [])
        stamps = {p[0] for p in paths}
        ok_stamps = set()
        problems = []
        for i in range(args.goals):
            for r in results.get(i, []):
                statuses[r["status"]] += 1
                if r["status"] not in STATUSES:
                    problems.append(f"goal {i}: undocumented status {r['status']!r}")
                if goals[i] == outside:  # rejected on arrival, never queued or cancelled
                    if r["status"] != "goal_outside_map":
                        problems.append(f"goal {i}: outside the map but {r['status']}")
                elif r["status"] == "ok":
                    ok_stamps.add(r["plan_stamp"])
                    if r["plan_stamp"] not in stamps:
                        problems.append(f"goal {i}: ok but its path was not received")
                elif r["status"] == "cancelled":  # superseded, possibly before it started
                    if not r["superseded_by"]:
                        problems.append(f"goal {i}: cancelled without superseded_by")
        orphans = stamps - ok_stamps
        latencies = np.array([float(r["latency_ms"]) for i in range(args.goals)
                              for r in results.get(i, []) if r["status"] == "ok"])
        print(f"sent {args.goals} goals in {send_s:.1f} s ({args.goals / send_s:.1f} Hz); "
              f"results for {args.goals - len(missing)} goals"
              + ("" if got_all else f" (waited {args.drain} s)"))
        print("statuses: " + ", ".join(f"{k} {v}" for k, v in statuses.most_common()))
        print(f"paths received on plan/smoothed: {len(paths)} (ok results {len(ok_stamps)}, "
              f"published for a non-ok request: {len(orphans)})")
        if latencies.size:
            print(f"latency of completed plans (goal in -> result): median "
                  f"{np.median(latencies):.1f} ms, p90 {np.percentile(latencies, 90):.1f} ms, "
                  f"max {latencies.max():.1f} ms")
        bad_others = [o for o in others if "map" not in o[0] or o[1] != "ok"]
        lost, unanswered = flood_verdict(args.goals, results)
        if lost:
            print(f"goals the transport dropped before the node (goal_pose depth "
                  f"{POSE_QOS.depth}, KEEP_LAST; never reached it, no request id): {len(lost)}, "
                  f"e.g. {lost[:5]}")
        failures += unanswered
        if dupes:
            failures.append(f"{len(dupes)} goals with several results, e.g. {dupes[:5]}")
        if unmatched:
            failures.append(f"{len(unmatched)} results not matched to a goal")
        if problems:
            failures.append(f"{len(problems)} problems, e.g. {problems[:3]}")
        if orphans:
            failures.append(f"{len(orphans)} paths published for requests that did not end ok")
        if bad_others:
            failures.append(f"unexpected diagnostics: {bad_others[:3]}")

        # 3. the last goal's plan is the one published (also to a late subscriber).
        last = results.get(args.goals - 1, [{}])[0]
        late: list[str] = []
        late_node = Node("soak_late_subscriber", context=context)
        late_node.create_subscription(PathMsg, "plan/smoothed",
                                      lambda m: late.append(conv.stamp_key(m.header.stamp)),
                                      LATCHED_QOS)
        executor.add_node(late_node)
        wait_until(lambda: bool(late), 5.0)
        end_ok = bool(paths) and math.dist(paths[-1][1:], goals[-1]) <= grid.resolution
        print(f"last goal: {last.get('status')}, plan_stamp {last.get('plan_stamp')}; last "
              f"path received {paths[-1][0] if paths else None}; late subscriber got "
              f"{late[-1] if late else None}")
        if not (last.get("status") == "ok" and paths and paths[-1][0] == last["plan_stamp"]
                and late == [last["plan_stamp"]] and end_ok):
            failures.append("the last goal's plan is not the one published")

        # 1. alive: worker thread and a service call.
        req = GetPlan.Request()
        req.goal.header.frame_id = "map"
        req.goal.pose = conv.xyyaw_to_pose(*goals[-1], 0.0)
        future = soak.client.call_async(req)
        served = wait_until(future.done, 10.0) and len(future.result().plan.poses) > 0
        alive = planner.worker_alive() and spinner.is_alive() and served
        print(f"node alive: worker thread {planner.worker_alive()}, executor "
              f"{spinner.is_alive()}, plan_path served a plan: {served}")
        if not alive:
            failures.append("the node is not alive")

        # 4. memory.
        growth = rss_end - rss[args.rss_from]
        marks = sorted(rss)
        print("VmRSS MiB by goal: " + ", ".join(f"{k}: {rss[k]:.1f}" for k in marks)
              + f", end: {rss_end:.1f}")
        print(f"RSS growth from goal {args.rss_from} to the end: {growth:+.1f} MiB "
              f"(limit {args.max_rss_growth_mib:g} MiB)")
        if not growth < args.max_rss_growth_mib:
            failures.append(f"RSS grew {growth:.1f} MiB")
    except AssertionError as exc:
        failures.append(f"setup failed: {exc}")
    finally:
        executor.shutdown(timeout_sec=2.0)
        planner.destroy_node()
        soak.destroy_node()
        rclpy.try_shutdown(context=context)
    print("PASS" if not failures else "FAIL: " + "; ".join(failures))
    return 0 if not failures else 1


if __name__ == "__main__":
    raise SystemExit(main())
