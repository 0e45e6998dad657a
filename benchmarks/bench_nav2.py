"""Nav2 interface latency: ``compute_path_to_pose`` goal sent -> result, and the
``is_path_valid`` check.

Runs the planner node and a client node in one process, each on its own executor (the
node's entry-point MultiThreadedExecutor; a SingleThreadedExecutor for the client, as
Nav2's nodes have their own), each spinning in a background thread; goals and results go
through DDS on loopback. The map is a seeded warehouse-size costmap, 1674 x 1006 cells at
3 cm (50 x 30 m: rack rows with aisles, inflated as Nav2's costmap does,
:func:`inflate_to_costmap`), planned in ``costmap`` mode. The compiled kernels are warmed
up first (as the node's entry point does), then ``--warmup`` goals are not counted. For N
seeded start/goal pairs at least ``--min-distance`` (default 10 m) apart, the client sends
``ComputePathToPose`` (``use_start: true``, planner id ``GridBased``: ``auto`` = weighted
A* w = 1.5 + ``theta`` + minimum snap) and times the result at two END POINTS, each as
median / p90 / max (issue 21's target: p90 <= 60 ms):

  [1] goal sent -> result TAKEN off the wire, before rclpy converts it into Python objects:
      what a C++ client such as Nav2's behaviour tree sees (give or take its own ~0.1 ms
      deserialization into structs);
  [2] goal sent -> result RECEIVED as rclpy Python objects: [1] plus rclpy's C -> Python
      conversion of the ~1000-pose path (what an rclpy client sees).

Also ``result.planning_time`` (the node's own: execute callback -> result built), the load
average and the CPU time per goal (the process: node + client, every thread), and the
breakdown between the hand-off points the node stamps
(:attr:`~biastar_ms_ros.ros.nav2_server.Nav2Server.timings`, :data:`SEGMENTS`): wall time
and, where both ends of a segment ran in one thread, its CPU time (the machine's load
stretches the wall times, not the CPU times). The client sends each goal and requests its
result from its executor's thread and is woken by the result (no polling).

``is_path_valid``: a 1000-pose path (a returned path resampled to 1000 poses) checked (a)
inside the node's service callback, called directly (the node's own work: reading the
poses, the robot pose, the check), (b) the vectorised check alone
(:func:`~biastar_ms_ros.ros.path_validity.invalid_poses`), (c) through the service (DDS
round trip, rclpy's message conversion included). Target (a) <= 5 ms. ``--huge`` adds the
callback on a 10^6-pose path built in-process (rclpy's own conversion of such a request
is not counted there; it is printed apart from a serialize/deserialize of 10^5 poses).

    python benchmarks/bench_nav2.py [--goals 20] [--seed 0] [--huge]
"""
from __future__ import annotations

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # before rclpy is imported
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 200))

import argparse  # noqa: E402
import multiprocessing  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import rclpy  # noqa: E402
from builtin_interfaces.msg import Time  # noqa: E402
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
from biastar_ms_ros.planning.warmup import ensure_warm  # noqa: E402
from biastar_ms_ros.ros.planner_node import EXECUTOR_THREADS, PlannerNode  # noqa: E402
from biastar_ms_ros.ros.request_worker import thread_cpu  # noqa: E402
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
    dropped as unexpected). Stamps (``time.perf_counter()``, and in :attr:`cpu` the
    thread's CPU time, :func:`_client_thread_cpu`): ``take`` /
    ``taken`` before and after rclpy takes the result response and converts it to Python
    objects, ``received`` once its future is done; :attr:`answered` is set then (the bench
    waits on it, no polling). Only the current goal's answer counts: a late result of an
    earlier goal (one the bench gave up on) is ignored."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.stamps: dict[str, float] = {}
        self.cpu: dict[str, tuple[int, float]] = {}
        self.answered = threading.Event()
        self.goal_future = self.result_future = None
        self._goal = None
        self._take: tuple = ()

    def send(self, executor, goal) -> None:
        """Send ``goal`` from ``executor``'s thread (the one spinning this client)."""
        self.answered.clear()
        self.stamps, self.cpu = {}, {}
        self.goal_future = self.result_future = None
        self._goal = goal
        executor.create_task(self._send)

    def _send(self) -> None:
        self.cpu["goal_sent"] = _client_thread_cpu()
        self.stamps["goal_sent"] = time.perf_counter()
        self.goal_future = self.send_goal_async(self._goal)

    def take_data(self):
        t0, c0 = time.perf_counter(), _client_thread_cpu()
        data = super().take_data()
        if "result" in data:
            self._take = (t0, c0, time.perf_counter(), _client_thread_cpu())
        return data

    async def execute(self, taken_data):
        await super().execute(taken_data)
        if "goal" in taken_data and self.goal_future is not None and self.goal_future.done() \
                and self.result_future is None:
            handle = self.goal_future.result()
            if handle.accepted:
                self.result_future = handle.get_result_async()
            else:
                self.answered.set()
        if "result" in taken_data and self.result_future is not None \
                and self.result_future.done() and not self.answered.is_set():
            t0, c0, t1, c1 = self._take
            self.stamps.update(take=t0, taken=t1, received=time.perf_counter())
            self.cpu.update(take=c0, taken=c1, received=_client_thread_cpu())
            self.answered.set()


class Client(Node):
    """The bench's side in the node's process: the map and ``is_path_valid``."""

    def __init__(self, context):
        super().__init__("nav2_bench", context=context)
        self.map_pub = self.create_publisher(OccupancyGrid, "map", LATCHED_QOS)
        self.valid = self.create_client(IsPathValid, "is_path_valid")


def _client_thread_cpu() -> tuple[str, float]:
    """:func:`thread_cpu` of the client process, its thread id made unlike the node's (a
    segment between the two processes has no CPU time)."""
    tid, cpu = thread_cpu()
    return f"client {tid}", cpu


def client_process(conn) -> None:
    """The goal sender, in a process of its own as Nav2's behaviour tree is (its rclpy
    conversions do not share the node's GIL): on ``(start, goal)`` from ``conn`` it sends one
    ``ComputePathToPose`` goal and answers a dict (stamps, CPU stamps, the result's fields,
    the path's points, this process's CPU time for the goal); ``None`` ends it. The stamps
    are ``time.perf_counter()``: CLOCK_MONOTONIC, the same clock in both processes."""
    context = Context()
    rclpy.init(context=context, args=[])
    node = Node("nav2_bench_client", context=context)
    action = _TimedActionClient(node, ComputePathToPose, "compute_path_to_pose")
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        conn.send(wait(action.server_is_ready, 20.0))
        while True:
            job = conn.recv()
            if job is None:
                break
            start, goal = job
            g = ComputePathToPose.Goal(use_start=True, planner_id="GridBased")
            g.start.header.frame_id = g.goal.header.frame_id = "map"
            g.start.pose, g.goal.pose = conv.xyyaw_to_pose(*start), conv.xyyaw_to_pose(*goal)
            c0 = time.process_time()
            action.send(executor, g)
            if not action.answered.wait(60.0) or action.result_future is None \
                    or not action.result_future.done():
                conn.send(None)
                continue
            cpu_ms = (time.process_time() - c0) * 1e3
            res = action.result_future.result().result
            conn.send(dict(stamps=dict(action.stamps), cpu=dict(action.cpu), cpu_ms=cpu_ms,
                           error_code=int(res.error_code), error_msg=str(res.error_msg),
                           planning_ms=res.planning_time.sec * 1e3
                           + res.planning_time.nanosec / 1e6,
                           poses=len(res.path.poses), frame=res.path.header.frame_id,
                           xy=conv.path_to_array(res.path)[:, :2]))
    finally:
        executor.shutdown(timeout_sec=2.0)
        spinner.join(timeout=5.0)
        action.destroy()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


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
    ("goal_ready", "client conversion, DDS, the node's wait set wakes on the goal request"),
    ("goal_taken", "executor hands it to a pool thread, which takes it (C -> Python)"),
    ("accepted", "goal callback, goal response and status sent"),
    ("execute", "execute task created and started (same thread)"),
    ("queued", "request checked (start, tf, endpoints) and queued"),
    ("started", "worker thread picked it up"),
    ("planned", "planning (Planner.plan)"),
    ("published", "plan/smoothed built and published"),
    ("reported", "log line and /diagnostics"),
    ("resumed", "report -> the goal's execute coroutine resumed"),
    ("result_path", "result built (its path as CDR arguments, wire.py)"),
    ("plan_published", "planning_time, plan published"),
    ("answered", "goal succeeded (status published)"),
    ("sent", "result CDR written, rclpy fills the C struct from it, RMW sends"),
    ("take", "transport + the client's executor wake-up"),
    ("taken", "client: rclpy converts the result C -> Python"),
    ("received", "client: result future done"),
)


def thread_cpu_s() -> dict[str, float]:
    """CPU seconds (user + system) of every thread of this process by name: Python threads
    by their ``threading`` name, the others (the middleware's) by their kernel name
    (``/proc/self/task/*/comm``); threads of one name are summed."""
    names = {t.native_id: t.name for t in threading.enumerate()}
    tick = os.sysconf("SC_CLK_TCK")
    out: dict[str, float] = {}
    for task in Path("/proc/self/task").iterdir():
        try:
            stat = (task / "stat").read_text()
            comm = (task / "comm").read_text().strip()
        except OSError:  # ended meanwhile
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        name = names.get(int(task.name), comm)
        out[name] = out.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / tick
    return out


def _ms(values) -> str:
    return (f"{np.median(values):7.2f} / {np.percentile(values, 90):7.2f}" if len(values)
            else f"{'-':>7} / {'-':>7}")


def breakdown(records: list[tuple[dict[str, float], dict[str, tuple[int, float]]]]) -> None:
    """Median / p90 (ms) of each segment between consecutive hand-off points: wall time,
    and CPU time over the goals whose segment ran in one thread."""
    if not records:
        return
    print(f"  breakdown over {len(records)} goals, ms between consecutive points, median / p90"
          " (cpu: the thread's CPU time, where both ends ran in one thread):")
    print(f"    {'point':<14} {'wall':>17}  {'cpu':>17}  segment")
    prev = SEGMENTS[0][0]
    for point, what in SEGMENTS[1:]:
        pairs = [(w, c) for w, c in records if point in w and prev in w]
        if not pairs:
            continue
        wall = [(w[point] - w[prev]) * 1e3 for w, _c in pairs]
        cpu = [(c[point][1] - c[prev][1]) * 1e3 for _w, c in pairs
               if point in c and prev in c and c[point][0] == c[prev][0]]
        print(f"    {point:<14} {_ms(wall)}  {_ms(cpu)}  {what}")
        prev = point
    total = [(w["received"] - w["goal_sent"]) * 1e3 for w, _c in records if "received" in w]
    print(f"    {'total':<14} {_ms(total)}")
    late = [(w["companions"] - w["sent"]) * 1e3 for w, _c in records
            if "companions" in w and "sent" in w]
    late_cpu = [(c["companions"][1] - c["sent"][1]) * 1e3 for _w, c in records
                if "companions" in c and "sent" in c and c["companions"][0] == c["sent"][0]]
    if late:
        print(f"    {'companions':<14} {_ms(late)}  {_ms(late_cpu)}  after the result is sent: "
              "plan/raw, critical, trajectory, markers (worker)")


#: The parameters a Nav2 user runs the planner with (its ``planner_server`` section).
NAV2_PARAMS = REPO / "config" / "nav2_planner_server.yaml"


def nav2_parameters(path: str, algorithm: str | None) -> list[Parameter]:
    """The node's parameters: ``path``'s ``planner_server`` section (nested keys joined by
    dots, as ``--params-file`` reads them; ``map_topic`` left at ``map``, where the bench
    publishes), or the node's defaults for ``''``; costmap mode and the bench's robot
    radius; ``algorithm`` (if given) for the node and every planner id."""
    params: dict[str, object] = {}
    if path:
        import yaml
        doc = yaml.safe_load(Path(path).read_text())["planner_server"]["ros__parameters"]

        def flat(prefix: str, d: dict) -> None:
            for k, v in d.items():
                if isinstance(v, dict):
                    flat(f"{prefix}{k}.", v)
                else:
                    params[f"{prefix}{k}"] = v
        flat("", doc)
        params.pop("map_topic", None)
    params.update(robot_radius=RADIUS_M, map_kind="costmap")
    if algorithm:
        params["algorithm"] = algorithm
        for pid in params.get("planner_ids", ["GridBased"]):
            if f"{pid}.algorithm" in params:
                params[f"{pid}.algorithm"] = algorithm
    return [Parameter(k, value=v) for k, v in params.items()]


def describe_grid_based(params: list[Parameter]) -> str:
    """``GridBased``'s algorithm, critical nodes and smoother (its overrides or the
    node's values or defaults)."""
    values = {p.name: p.value for p in params}
    base = PlannerConfig()
    out = []
    for name in ("algorithm", "critical_method", "smoother"):
        out.append(f"{name} {values.get('GridBased.' + name, values.get(name, getattr(base, name)))}")
    return ", ".join(out)


def resampled(path: PathMsg, n: int) -> PathMsg:
    pts = conv.path_to_array(path)
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(pts[:, :2], axis=0).T))]
    t = np.linspace(0.0, s[-1], n)
    xy = np.column_stack([np.interp(t, s, pts[:, 0]), np.interp(t, s, pts[:, 1])])
    return conv.make_path(xy, path.header.frame_id, path.header.stamp)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--goals", type=int, default=20)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--min-distance", type=float, default=10.0, help="metres")
    ap.add_argument("--algorithm", default=None,
                    help="the node's algorithm instead of the configuration file's")
    ap.add_argument("--params", default=str(NAV2_PARAMS),
                    help="the node's parameters (default: the Nav2 planner server's file; "
                         "'' for the node's defaults)")
    ap.add_argument("--huge", action="store_true", help="also a 10^6-pose is_path_valid")
    args = ap.parse_args(argv)
    grid = warehouse(args.seed)
    overrides = nav2_parameters(args.params, args.algorithm)
    cfg = PlannerConfig(map_kind="costmap", robot_radius_m=RADIUS_M)
    inflated = Planner(cfg).prepare(grid)
    pairs = sample_free_pairs(inflated, args.goals + args.warmup, args.seed, args.min_distance)

    warm_s, _ran = ensure_warm()  # the compiled kernels, as the node's entry point does
    set_switch_interval()  # as the planner's entry point does
    context = Context()
    rclpy.init(context=context, args=[])
    node = PlannerNode(context=context, parameter_overrides=overrides)
    node.get_logger().set_level(rclpy.logging.LoggingSeverity.WARN)
    client = Client(context)
    # The node spins as its entry point spins it (a MultiThreadedExecutor of
    # EXECUTOR_THREADS, make_executor); the map publisher and the is_path_valid client on
    # one of their own; the goal sender in a process of its own (client_process).
    executors = [MultiThreadedExecutor(num_threads=EXECUTOR_THREADS, context=context),
                 SingleThreadedExecutor(context=context)]
    executors[0].add_node(node)
    executors[1].add_node(client)
    spinners = [threading.Thread(target=e.spin, daemon=True) for e in executors]
    for t in spinners:
        t.start()
    latencies, planning, statuses, paths, stamps, poses, wire = [], [], {}, [], [], [], []
    cpu_goal, cpu_client = [], []
    ctx = multiprocessing.get_context("spawn")  # a fresh interpreter: rclpy never forked
    conn, child_conn = ctx.Pipe()
    sender = ctx.Process(target=client_process, args=(child_conn,), daemon=True)
    sender.start()
    load0 = os.getloadavg()
    try:
        if not (conn.poll(60.0) and conn.recv()) or not wait(
                lambda: client.valid.service_is_ready()
                and client.map_pub.get_subscription_count() > 0, 10.0):
            print("planner not discovered")
            return 1
        client.map_pub.publish(conv.grid_map_to_occupancy_grid(grid))
        if not wait(lambda: node.grid is not None, 120.0):
            print("map not accepted")
            return 1
        nav2 = node.wiring.nav2
        threads0 = thread_cpu_s()
        for i, (start, goal) in enumerate(pairs):
            if i == args.warmup:
                threads0 = thread_cpu_s()
            c0 = time.process_time()
            conn.send((tuple(start), tuple(goal)))
            got = conn.recv() if conn.poll(90.0) else None
            c1 = time.process_time()
            if got is None:
                print(f"goal {i}: not accepted or no result within 60 s; stopping")
                break
            key = "ok" if got["error_code"] == 0 and got["poses"] else str(got["error_code"])
            if i < args.warmup:
                continue
            statuses[key] = statuses.get(key, 0) + 1
            if key != "ok":
                print(f"goal {i}: error {got['error_code']}: {got['error_msg']}")
                continue
            t0 = got["stamps"]["goal_sent"]
            latencies.append((got["stamps"]["received"] - t0) * 1e3)
            wire.append((got["stamps"]["take"] - t0) * 1e3)
            cpu_goal.append((c1 - c0) * 1e3)
            cpu_client.append(got["cpu_ms"])
            with nav2._lock:  # the latest goal's stamps
                server = nav2.timings[-1] if nav2.timings else {}
                server_cpu = nav2.cpu_timings[-1] if nav2.cpu_timings else {}
            if server.get("execute", 0.0) >= t0:
                stamps.append((dict(server, **got["stamps"]), dict(server_cpu, **got["cpu"])))
            planning.append(got["planning_ms"])
            paths.append((got["xy"], got["frame"]))  # messages built after the goals
            poses.append(got["poses"])
        load1 = os.getloadavg()
        threads1 = thread_cpu_s()
        print(f"compute_path_to_pose on a seeded warehouse costmap {W} x {H} at {RES} m (seed "
              f"{args.seed}), goals >= {args.min_distance} m apart, planner id GridBased "
              f"({describe_grid_based(overrides)}; parameters: {args.params or 'defaults'}): "
              f"{len(latencies)}/{args.goals} ok {statuses}")
        print(f"  load average (1 min) {load0[0]:.2f} before, {load1[0]:.2f} after, on "
              f"{os.cpu_count()} cores; kernels warmed up in {warm_s:.1f} s before, "
              f"{args.warmup} goals not counted")
        if latencies:
            lat = np.array(latencies)
            print("  END POINTS, goal sent -> ... (ms):")
            print(f"  [1] result TAKEN off the wire:     {stats(wire)}")
            print("      (before rclpy converts it: what Nav2's C++ behaviour tree sees)")
            print(f"  [2] result RECEIVED as objects:    {stats(lat)}")
            print("      ([1] + rclpy's C -> Python conversion of the path: an rclpy client)")
            print(f"  result.planning_time:              {stats(planning)}")
            print("      (the node's: execute callback -> result built)")
            print(f"  CPU per goal, the node's process:  {stats(cpu_goal)}")
            print(f"  CPU per goal, the client's process:{stats(cpu_client)}")
            print("      (every thread of each; the machine's load does not stretch these)")
            print(f"  result path poses:                 {stats(poses)}")
            for what, values in (("[1] taken", wire), ("[2] received", lat)):
                print(f"  target p90 <= 60 ms, {what}: p90 {np.percentile(values, 90):.1f} ms "
                      f"{'met' if np.percentile(values, 90) <= 60 else 'NOT met'}")
            breakdown(stamps)
            per = {k: (v - threads0.get(k, 0.0)) * 1e3 / len(latencies)
                   for k, v in threads1.items()}
            top = sorted(per.items(), key=lambda kv: -kv[1])[:8]
            print("  the node's process, CPU ms per goal by thread (over the counted goals; "
                  "the kernel's 10 ms ticks): " + ", ".join(f"{k} {v:.1f}" for k, v in top))

        # ------------------------------------------------------------ is_path_valid
        paths = [conv.make_path(xy, frame, Time()) for xy, frame in paths]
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
        try:
            conn.send(None)
        except OSError:
            pass
        sender.join(timeout=10.0)
        if sender.is_alive():
            sender.terminate()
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
