"""Resident memory of the planner node process on a large map (issue 12: <= 400 MiB on
4000 x 4000).

Starts ``planner`` (``python -m biastar_ms_ros.ros.planner_node``) as its own process,
publishes a seeded synthetic map (``bench_node_latency.synthetic_map``) latched on ``map``,
waits for the map's diagnostics, then sends ``--plans`` ``plan_path`` requests (start and
goal in the request, seeded free pairs) and prints the node process's ``VmRSS`` before the
map, after it and after the plans, and its peak ``VmHWM``, against issue 23's targets (<= 400
MiB after the plans, <= 200 MiB before the map). Where the fixed part goes:
``benchmarks/rss_fixed.py``. DDS on loopback only.

    python benchmarks/rss_node.py [--size 4000] [--resolution 0.05] [--plans 10]
"""
from __future__ import annotations

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # before rclpy is imported
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 200))

import argparse  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from nav_msgs.msg import OccupancyGrid  # noqa: E402
from nav_msgs.srv import GetPlan  # noqa: E402

from bench_node_latency import sample_pairs, synthetic_map  # noqa: E402
from biastar_ms_ros.ros import messages as conv  # noqa: E402
from biastar_ms_ros.ros.qos import LATCHED_QOS  # noqa: E402


def status_mib(pid: int, key: str) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=4000)
    ap.add_argument("--resolution", type=float, default=0.05)
    ap.add_argument("--plans", type=int, default=10)
    ap.add_argument("--radius", type=float, default=0.2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    grid = synthetic_map(args.size, args.resolution, args.seed)
    pairs = sample_pairs(grid, args.radius, args.plans, args.seed, 5.0)
    msg = conv.grid_map_to_occupancy_grid(grid)
    del grid
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-m", "biastar_ms_ros.ros.planner_node",
                             "--ros-args", "-p", f"robot_radius:={args.radius}",
                             "-p", "max_planning_time:=30.0", "--log-level", "warn"],
                            env=env, cwd=REPO)
    rclpy.init()
    node = rclpy.create_node("rss_bench")
    maps = []
    node.create_subscription(DiagnosticArray, "/diagnostics",
                             lambda m: maps.extend(s for s in m.status
                                                   if s.name.endswith(": map")), 10)
    pub = node.create_publisher(OccupancyGrid, "map", LATCHED_QOS)
    client = node.create_client(GetPlan, "plan_path")
    code = 1
    try:
        if not client.wait_for_service(timeout_sec=60.0):
            print("planner not up")
            return 1
        rss_idle = status_mib(proc.pid, "VmRSS")
        pub.publish(msg)
        deadline = time.monotonic() + 120.0
        while not maps and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        if not maps:
            print("map not accepted")
            return 1
        rss_map = status_mib(proc.pid, "VmRSS")
        ok = 0
        for start, goal in pairs:
            req = GetPlan.Request()
            req.start.header.frame_id = req.goal.header.frame_id = "map"
            req.start.pose = conv.xyyaw_to_pose(*start)
            req.goal.pose = conv.xyyaw_to_pose(*goal)
            fut = client.call_async(req)
            rclpy.spin_until_future_complete(node, fut, timeout_sec=60.0)
            ok += bool(fut.done() and fut.result().plan.poses)
        rss_end = status_mib(proc.pid, "VmRSS")
        peak = status_mib(proc.pid, "VmHWM")
        print(f"planner node process on a {args.size} x {args.size} map at {args.resolution} m "
              f"({args.plans} plan_path calls, {ok} with a path): VmRSS {rss_idle:.0f} MiB "
              f"before the map, {rss_map:.0f} MiB after it, {rss_end:.0f} MiB after the plans; "
              f"peak VmHWM {peak:.0f} MiB (the map's preparation); targets (issue 23): "
              f"<= 400 MiB after the plans "
              + ("met" if rss_end <= 400 else "NOT met")
              + ", <= 200 MiB before the map " + ("met" if rss_idle <= 200 else "NOT met")
              + ", peak <= 400 MiB " + ("met" if peak <= 400 else "NOT met"))
        code = 0
    finally:
        proc.send_signal(2)  # SIGINT: the node's own clean shutdown
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
