"""Faults: publishers and subscribers that vanish and come back, and a smoother that fails.

* The map publisher is destroyed (the planner keeps planning on its map) and a new one
  starts with a different map: the planner takes the new map.
* The planner is restarted next to a running map publisher: it gets the latched map.
* An RViz-like subscriber joining late gets the latched map and the LAST plan on every
  ``plan/*`` topic (transient_local, depth 1).
* OSQP not converging (forced through its iteration limit) falls back to the exact KKT
  solve; KKT failing too falls back to the timed critical path (stop-and-turn). The
  result, the diagnostics and the log line say so.
"""
from __future__ import annotations

import math
import threading
from dataclasses import replace

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import OccupancyGrid, Path
from rcl_interfaces.msg import Log
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.inflation import inflate
from biastar_ms_ros.io import save_map_server_yaml
from biastar_ms_ros.io.paper_maps import demo_scenario
from biastar_ms_ros.planning.planner import Planner, PlannerConfig
from biastar_ms_ros.planning.smoothing.backend import QpBackend, default_backend, using_backend
from biastar_ms_ros.planning.smoothing.errors import MinSnapError
from biastar_ms_ros.ros import messages as conv
from biastar_ms_ros.ros.map_publisher import MapPublisher
from biastar_ms_ros.ros.planner_node import PlannerNode
from biastar_ms_ros.ros.qos import LATCHED_QOS
from test_planner_node import Harness, kv, room_map

PLAN_TOPICS = {"raw": Path, "critical": Path, "smoothed": Path,
               "trajectory": MultiDOFJointTrajectory, "markers": MarkerArray}


def map_b() -> GridMap:
    """A different map than the bundled demo map: 60 x 30 cells of 0.2 m, one wall."""
    data = np.zeros((30, 60), np.int8)
    data[:20, 30] = 100
    return GridMap(width=60, height=30, resolution=0.2, data=data)


def start_nodes(context, executor, spin, **params):
    planner = PlannerNode(context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()])
    executor.add_node(planner)
    h = Harness(context, executor, spin)
    h.wait_matched(planner)
    return planner, h


def destroy(executor, node) -> None:
    executor.remove_node(node)
    node.destroy_node()


def plan_ok(h: Harness, start, goal) -> DiagnosticStatus:
    h.send_start(*start)
    d = h.goal_result(*goal)
    assert d.message == "ok", kv(d)
    return d


# ============================================================================ map publisher
def test_map_publisher_restarted_with_a_different_map(rclpy_context, executor, spin, tmp_path):
    demo, start, goal = demo_scenario()
    pub_a = MapPublisher(context=rclpy_context)  # the bundled demo map
    executor.add_node(pub_a)
    planner, h = start_nodes(rclpy_context, executor, spin)
    d = h.wait_diags(1, "map")[0]
    assert kv(d)["width"] == str(demo.width) and kv(d)["resolution"] == str(demo.resolution)
    plan_ok(h, start, goal)

    destroy(executor, pub_a)  # the map server goes away: the planner keeps its map
    assert h.spin(lambda: planner.count_publishers("map") == 1)  # only the harness's left
    plan_ok(h, start, goal)
    assert len(h.diags("map")) == 1

    b = map_b()
    yaml_b = tmp_path / "b.yaml"
    save_map_server_yaml(b, yaml_b)
    pub_b = MapPublisher(context=rclpy_context,
                         parameter_overrides=[Parameter("yaml_filename", value=str(yaml_b))])
    executor.add_node(pub_b)
    d = h.wait_diags(2, "map")[1]
    assert d.message == "ok"
    assert (kv(d)["width"], kv(d)["height"], kv(d)["resolution"]) == ("60", "30", "0.2")
    assert np.array_equal(planner.grid.data, b.data)
    # (11, 2) m is outside the 8 x 8 m demo map but inside map B, behind its wall.
    s_b, g_b = b.cell_to_world(2, 5), b.cell_to_world(2, 55)
    assert demo.world_to_cell(*g_b) is None
    plan_ok(h, (*s_b, 0.0), (*g_b, 0.0))
    pts = conv.path_to_array(h.got["smoothed"][-1])[:, :2]
    assert inflate(b, planner.config.robot_radius_m).points_free(pts).all()
    assert b.world_to_grid(pts)[:, 0].max() > 20  # around the top of B's wall


def test_planner_restarted_gets_the_latched_map(rclpy_context, executor, spin):
    demo, start, goal = demo_scenario()
    executor.add_node(MapPublisher(context=rclpy_context))
    first, h = start_nodes(rclpy_context, executor, spin)
    h.wait_diags(1, "map")
    destroy(executor, first)
    executor.remove_node(h.node)
    h.node.destroy_node()
    second, h2 = start_nodes(rclpy_context, executor, spin)  # the map is not re-published
    assert h2.spin(lambda: second.grid is not None)
    assert np.array_equal(second.grid.data, demo.data)
    plan_ok(h2, start, goal)


# ============================================================================ late subscriber
class LateJoiner:
    """An RViz-like display: the map and every plan topic with transient_local QoS."""

    def __init__(self, context, executor, name: str):
        self.node = Node(name, context=context)
        executor.add_node(self.node)
        self.got: dict[str, list] = {k: [] for k in ("map", *PLAN_TOPICS)}
        self.node.create_subscription(OccupancyGrid, "map", self.got["map"].append,
                                      LATCHED_QOS)
        for key, typ in PLAN_TOPICS.items():
            self.node.create_subscription(typ, f"plan/{key}", self.got[key].append,
                                          LATCHED_QOS)

    def complete(self) -> bool:
        return all(self.got.values())


def stamp_of(key: str, msg) -> str:
    header = msg.markers[-1].header if key == "markers" else msg.header
    return conv.stamp_key(header.stamp)


def test_late_subscriber_gets_latched_map_and_last_plan(rclpy_context, executor, spin):
    demo, start, goal = demo_scenario()
    executor.add_node(MapPublisher(context=rclpy_context))
    planner, h = start_nodes(rclpy_context, executor, spin)
    h.wait_diags(1, "map")
    plan_ok(h, start, goal)
    second_goal = (*demo.cell_to_world(40, 3), 0.0)
    last = kv(plan_ok(h, start, second_goal))["plan_stamp"]

    late = LateJoiner(rclpy_context, executor, "rviz_like")
    assert late.node.count_publishers("plan/smoothed") == 1
    assert spin(executor, late.complete, 5.0), {k: len(v) for k, v in late.got.items()}
    spin(executor, lambda: False, 0.2)
    got = conv.occupancy_grid_to_grid_map(late.got["map"][0])
    assert np.array_equal(got.data, demo.data)
    for key in PLAN_TOPICS:  # exactly one message: the last plan, not the first
        assert len(late.got[key]) == 1, key
        assert stamp_of(key, late.got[key][0]) == last, key
    end = conv.path_to_array(late.got["smoothed"][0])[-1, :2]
    assert math.dist(end, second_goal[:2]) <= demo.resolution

    # The late joiner then follows live plans like any subscriber.
    newest = kv(plan_ok(h, start, goal))["plan_stamp"]
    assert spin(executor, lambda: len(late.got["smoothed"]) == 2, 5.0)
    assert stamp_of("smoothed", late.got["smoothed"][-1]) == newest


# ============================================================================ smoother faults
@pytest.fixture
def osqp_not_converging():
    """OSQP stops after one ADMM iteration without polishing: status 'maximum iterations
    reached', which the minimum snap solver must not accept.  Installed as the default
    solver backend (the node builds its own planner)."""
    settings = dict(default_backend().osqp_defaults, max_iter=1, polishing=False)
    with using_backend(replace(default_backend(), osqp_defaults=settings)) as backend:
        yield backend


class KktFailing(QpBackend):
    """The backend with a KKT solve that always fails."""

    def solve_kkt(self, problem, points, durations):
        raise MinSnapError("KKT solve failed: forced singular matrix (test)")


@pytest.fixture
def kkt_failing():
    """The default backend (with the OSQP settings a fixture before set) whose KKT fails."""
    with using_backend(KktFailing(osqp_defaults=dict(default_backend().osqp_defaults))) as backend:
        yield backend


def room_plan() -> tuple:
    grid = room_map()
    return grid, (*grid.cell_to_world(3, 3), 0.0), (*grid.cell_to_world(25, 35), 0.0)


def on_polyline(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Distance (m) of each point to a polyline."""
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    t = np.einsum("nkd,kd->nk", points[:, None, :] - a[None], ab) / np.einsum("kd,kd->k", ab, ab)
    closest = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
    return np.linalg.norm(points[:, None, :] - closest, axis=2).min(axis=1)


def test_osqp_not_converging_falls_back_to_exact_kkt(osqp_not_converging):
    grid, start, goal = room_plan()
    r = Planner(PlannerConfig(robot_radius_m=0.1, qp_solver="osqp")).plan(grid, start, goal)
    assert r.ok and r.smoother_info["fallback"] == "kkt" and r.smoother_info["solver"] == "kkt"
    assert "OSQP failed" in r.smoother_info["message"]
    assert "maximum iterations" in r.smoother_info["message"].lower()
    assert r.message.startswith("smoother fell back to kkt")
    assert r.metrics["smoother_fallback"] == "kkt" and r.metrics["collision_free"] is True
    assert np.isfinite(r.metrics["integrated_snap_sq"])  # still a minimum snap polynomial
    assert inflate(grid, 0.1).points_free(r.smoothed[:, :2]).all()


def test_osqp_and_kkt_failing_fall_back_to_timed_critical_path(osqp_not_converging, kkt_failing):
    grid, start, goal = room_plan()
    cfg = PlannerConfig(robot_radius_m=0.1, max_velocity=0.4, max_acceleration=0.8,
                        qp_solver="osqp")
    r = Planner(cfg).plan(grid, start, goal)
    assert r.ok and r.smoother_info["fallback"] == "stop_and_turn"
    assert r.smoother_info["solver"] == "none"
    assert "forced singular" in r.smoother_info["message"]
    assert "stop-and-turn" in r.message and r.message.startswith("smoother fell back to")
    assert r.metrics["collision_free"] is True
    pts = r.smoothed[:, :2]
    assert on_polyline(pts, r.critical).max() < 1e-9  # exactly on the critical path,
    assert np.allclose(pts[[0, -1]], r.critical[[0, -1]])  # from start to goal,
    assert r.metrics["max_speed"] <= 0.4 + 1e-9  # timed within the limits
    assert r.metrics["max_acceleration"] <= 0.8 + 1e-9
    assert math.isinf(r.metrics["integrated_jerk_sq"])  # it stops and turns at each node


@pytest.mark.parametrize("faults, fallback, solver", [
    (("osqp_not_converging",), "kkt", "kkt"),
    (("osqp_not_converging", "kkt_failing"), "stop_and_turn", "none"),
], ids=["osqp_fails", "osqp_and_kkt_fail"])
def test_node_reports_smoother_fallback(request, rclpy_context, executor, spin, faults,
                                        fallback, solver):
    for name in faults:
        request.getfixturevalue(name)
    planner, h = start_nodes(rclpy_context, executor, spin, robot_radius=0.1, qp_solver="osqp")
    logs: list[Log] = []
    h.node.create_subscription(Log, "/rosout", logs.append, QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    grid, start, goal = room_plan()
    h.send_map(grid)
    d = plan_ok(h, start, goal)
    values = kv(d)
    assert d.level == DiagnosticStatus.WARN  # ok, but degraded
    assert values["smoother_fallback"] == fallback and values["smoother_solver"] == solver
    assert f"smoother fell back to {fallback}" in values["message"]
    line = f"plan {values['request_id']} (goal_pose) ok: "
    assert h.spin(lambda: any(m.msg.startswith(line) and m.level == Log.WARN for m in logs))
    assert h.spin(lambda: bool(h.got["smoothed"]))
    pts = conv.path_to_array(h.got["smoothed"][-1])[:, :2]
    assert inflate(grid, 0.1).points_free(pts).all()


# ============================================================================ Ctrl-C
_SIGINT_BIT = 1 << (2 - 1)  # SIGINT (2) in /proc/<pid>/status's SigIgn mask


#: Run first in every child: Python's own Ctrl-C handler (KeyboardInterrupt), as in a
#: terminal. A process started with SIGINT ignored (a suite run in the background from a
#: script or with nohup: the shell sets SIG_IGN, and children inherit it) keeps it ignored,
#: and the node would never see these tests' SIGINTs (it timed out exactly so).
_DEFAULT_SIGINT = "import signal; signal.signal(signal.SIGINT, signal.default_int_handler)"


def _module_main(module: str) -> list[str]:
    """``python -m module`` with Python's default SIGINT handler (see _DEFAULT_SIGINT)."""
    return ["-c", f"{_DEFAULT_SIGINT}; import runpy; "
                  f"runpy.run_module({module!r}, run_name='__main__', alter_sys=True)"]


class _Child:
    """A Python child process whose output a thread collects, so that the test waits for
    its lines (or its state) and never for a length of time."""

    def __init__(self, args: list[str], **kwargs) -> None:
        import os
        import subprocess
        import sys
        from pathlib import Path as FsPath

        repo = FsPath(__file__).resolve().parents[2]
        env = dict(os.environ, PYTHONPATH=str(repo), PYTHONUNBUFFERED="1",
                   PYTHONFAULTHANDLER="1")  # SIGABRT on a hang: every thread's stack
        self.proc = subprocess.Popen([sys.executable, *args], cwd=repo, env=env,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, **kwargs)
        self.lines: list[str] = []
        self._ended = False
        self._cv = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            with self._cv:
                self.lines.append(line)
                self._cv.notify_all()
        with self._cv:
            self._ended = True
            self._cv.notify_all()

    def text(self) -> str:
        with self._cv:
            return "".join(self.lines)

    def wait_line(self, text: str, timeout_s: float = 120.0) -> bool:
        """Wait until a line contains ``text`` (False: the output ended first, or no such
        line within ``timeout_s``, a bound on a hang)."""
        def seen() -> bool:
            return any(text in x for x in self.lines)
        with self._cv:
            self._cv.wait_for(lambda: seen() or self._ended, timeout_s)
            return seen()

    def ignores_sigint(self) -> bool:
        try:
            with open(f"/proc/{self.proc.pid}/status") as f:
                mask = next(x for x in f if x.startswith("SigIgn:")).split()[1]
        except (OSError, StopIteration):
            return False
        return bool(int(mask, 16) & _SIGINT_BIT)

    def finish(self, timeout_s: float = 60.0) -> int:
        """The exit code; a hang dumps every thread's stack (faulthandler) into the output,
        then fails the test with it."""
        import signal
        import subprocess
        try:
            code = self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.send_signal(signal.SIGABRT)
            try:
                self.proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
            self._reader.join(10.0)
            pytest.fail(f"no exit {timeout_s} s after the signals:\n{self.text()}")
        self._reader.join(10.0)
        return code

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


@pytest.mark.parametrize("executable", ["planner_node", "managed_planner"])
def test_two_sigints_during_shutdown_print_no_traceback(executable):
    """Issue 16: Ctrl-C twice ends the process with code 0 and without a KeyboardInterrupt
    traceback. The second is sent once the first has been taken (the process ignores SIGINT
    while it winds down: /proc's SigIgn), or after the process ended: no gap in time is
    assumed. A hang fails with every thread's stack."""
    import signal

    child = _Child(_module_main(f"biastar_ms_ros.ros.{executable}"))
    try:
        ready = "planner ready" if executable == "planner_node" else "(unconfigured)"
        assert child.wait_line(ready), child.text()
        # Issue 12: the kernels are compiled or loaded before the node says it is ready.
        lines = child.text().splitlines()
        warm = [i for i, x in enumerate(lines) if "compiled kernels ready in" in x]
        assert warm and warm[0] < len(lines) - 1, "\n".join(lines)
        child.proc.send_signal(signal.SIGINT)
        poll = threading.Event()  # never set: its wait is the poll interval of a state
        for _ in range(60_000):  # a bound on a hang (~60 s), not a timing
            if child.proc.poll() is not None or child.ignores_sigint():
                break
            poll.wait(0.001)
        child.proc.send_signal(signal.SIGINT)  # no-op once the process has ended
        code = child.finish()
    finally:
        child.kill()
    text = child.text()
    assert code == 0, text
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text


@pytest.mark.parametrize("executable, service", [("planner_node", "get_parameters"),
                                                 ("managed_planner", "get_parameters"),
                                                 ("managed_planner", "get_state")])
def test_ctrl_c_after_a_served_service_call_ends_the_process(executable, service):
    """A node that has served a service call (its get_parameters; the managed node's
    get_state, as a lifecycle manager asks it) ends on Ctrl-C with code 0: the entry point
    shuts the executor's thread pool down (left to the interpreter's exit, the managed
    planner hung after a get_state). A hang fails with every thread's stack."""
    import signal

    import rclpy
    from lifecycle_msgs.srv import GetState
    from rcl_interfaces.srv import GetParameters
    from rclpy.executors import SingleThreadedExecutor

    child = _Child(_module_main(f"biastar_ms_ros.ros.{executable}"))
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        ready = "planner ready" if executable == "planner_node" else "(unconfigured)"
        assert child.wait_line(ready), child.text()
        node = rclpy.create_node("sigint_client", context=context)
        if service == "get_state":
            client = node.create_client(GetState, "/planner/get_state")
            request = GetState.Request()
        else:
            client = node.create_client(GetParameters, "/planner/get_parameters")
            request = GetParameters.Request(names=["robot_radius"])
        assert client.wait_for_service(timeout_sec=60.0), child.text()  # a bound on a hang
        future = client.call_async(request)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.spin_until_future_complete(future, timeout_sec=60.0)
        assert future.done() and future.result() is not None, child.text()
        child.proc.send_signal(signal.SIGINT)  # the client stays, as a lifecycle manager does
        code = child.finish()
        node.destroy_node()
    finally:
        child.kill()
        rclpy.try_shutdown(context=context)
    text = child.text()
    assert code == 0, text
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text


_PROBE = _DEFAULT_SIGINT + """
import sys
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from biastar_ms_ros.ros import entry

class Probe(Node):
    def __init__(self):
        super().__init__("sigint_probe")
        self.ready = self.create_timer(0.0, self.spinning)

    def spinning(self):  # in the spin loop: a SIGINT from here on ends the spin
        self.ready.cancel()
        print("probe spinning", flush=True)

    def destroy_node(self):
        print("winding down", flush=True)
        sys.stdin.readline()  # held here until the test has sent its second SIGINT
        print("wound down", flush=True)
        super().destroy_node()

sys.exit(entry.run_node(["probe"], Probe, SingleThreadedExecutor, "probe"))
"""


def test_a_sigint_during_the_wind_down_is_ignored():
    """The entry point's wind-down (the node destroyed, rclpy shut down) ignores Ctrl-C:
    a probe node holds its destroy_node until the test has sent the second SIGINT (events,
    not a time gap); the process still ends with code 0 and no traceback."""
    import signal
    import subprocess

    child = _Child(["-c", _PROBE], stdin=subprocess.PIPE)
    try:
        assert child.wait_line("probe spinning"), child.text()
        child.proc.send_signal(signal.SIGINT)
        assert child.wait_line("winding down", 60.0), child.text()
        assert child.ignores_sigint()
        child.proc.send_signal(signal.SIGINT)
        child.proc.stdin.write("go\n")
        child.proc.stdin.flush()
        code = child.finish()
    finally:
        child.kill()
    text = child.text()
    assert code == 0 and "wound down" in text, text
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text


def test_entry_point_survives_the_executor_destruction_race():
    """rclpy's executor raises InvalidHandle from spin_once when a callback on another
    thread destroys interfaces while the wait set is built (ros2/rclpy#1355; seen here as
    a flake of test_managed_planner's shutdown transition): the entry point spins again
    instead of dying with a traceback, and still gives up on a handle that stays invalid."""
    import threading

    import rclpy
    from rclpy.exceptions import InvalidHandle

    from biastar_ms_ros.ros import entry

    class RacyExecutor:
        """Raises InvalidHandle ``failures`` times, then ends the run (rclpy shutdown)."""

        def __init__(self, failures: int) -> None:
            self.failures, self.spins = failures, 0

        def add_node(self, node) -> None:
            pass

        def shutdown(self, timeout_sec=None) -> bool:
            return True

        def spin_once(self, timeout_sec=None) -> None:
            self.spins += 1
            if self.spins <= self.failures:
                raise InvalidHandle("cannot use Destroyable because destruction was requested")
            rclpy.shutdown()

    def run(failures: int):
        ex = RacyExecutor(failures)
        out: dict = {}

        def target():  # not the main thread: run_node leaves pytest's SIGINT handler alone
            try:
                out["code"] = entry.run_node(["probe"], lambda: Node("race_probe"), lambda: ex,
                                             "probe")
            except BaseException as exc:  # noqa: BLE001 - the outcome under test
                out["error"] = exc

        t = threading.Thread(target=target)
        t.start()
        t.join(30.0)
        return ex, out

    ex, out = run(3)
    assert out == {"code": 0} and ex.spins == 4
    ex, out = run(entry.MAX_INVALID_HANDLE_RETRIES + 1)
    assert isinstance(out.get("error"), InvalidHandle)
    assert ex.spins == entry.MAX_INVALID_HANDLE_RETRIES + 1
