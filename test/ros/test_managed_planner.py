"""The managed planner (``managed_planner``) driven through the standard lifecycle services.

Every transition goes through ``planner/change_state`` and every state is read back
through ``planner/get_state``, as Nav2's lifecycle manager does. The node plans only
while active; a goal or ``plan_path`` call in another state gets ``inactive``.
"""
from __future__ import annotations

import threading

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from nav_msgs.srv import GetPlan
from rcl_interfaces.msg import Log
from rclpy.parameter import Parameter

from biastar_ms_ros.planning.planner import Planner
from biastar_ms_ros.ros import messages as conv
from biastar_ms_ros.ros.managed_planner import ManagedPlannerNode
from biastar_ms_ros.ros.outputs import Outputs
from biastar_ms_ros.ros.parameters import PARAMETERS
from test_planner_node import RADIUS, Harness, assert_path_ok, cell_xy, kv, room_map
from test_robustness import ROSOUT_QOS

T = Transition


class Lifecycle:
    """Clients of the planner's lifecycle services, and its log lines."""

    def __init__(self, h: Harness, node: ManagedPlannerNode):
        self.h, self.node = h, node
        self.change_client = h.node.create_client(ChangeState, "planner/change_state")
        self.get_client = h.node.create_client(GetState, "planner/get_state")
        self.logs: list[Log] = []
        h.node.create_subscription(Log, "/rosout", self.logs.append, ROSOUT_QOS)
        assert h.spin(lambda: self.change_client.service_is_ready()
                      and self.get_client.service_is_ready())

    def call(self, client, request):
        fut = client.call_async(request)
        assert self.h.spin(fut.done, 10.0), "no answer from the lifecycle service"
        return fut.result()

    def change(self, transition_id: int) -> bool:
        req = ChangeState.Request()
        req.transition.id = transition_id
        return self.call(self.change_client, req).success

    def state(self) -> str:
        return self.call(self.get_client, GetState.Request()).current_state.label

    def log(self, text: str) -> Log:
        def find():
            return next((m for m in self.logs if m.name == "planner" and text in m.msg), None)
        assert self.h.spin(lambda: find() is not None), [m.msg for m in self.logs]
        return find()


@pytest.fixture
def managed(rclpy_context, executor, spin):
    def make(**params):
        overrides = [Parameter("robot_radius", value=RADIUS)]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        node = ManagedPlannerNode(context=rclpy_context, parameter_overrides=overrides)
        executor.add_node(node)
        h = Harness(rclpy_context, executor, spin)
        return node, h, Lifecycle(h, node)
    return make


def plan_path(h: Harness, start, goal):
    req = GetPlan.Request()
    req.start.header.frame_id = req.goal.header.frame_id = "map"
    req.start.pose = conv.xyyaw_to_pose(*start)
    req.goal.pose = conv.xyyaw_to_pose(*goal)
    fut = h.client.call_async(req)
    assert h.spin(fut.done, 10.0)
    return fut.result().plan


def expect_inactive(h: Harness, goal, state: str) -> None:
    """A goal and a plan_path call are refused with ``inactive``; nothing is published."""
    n_pub = len(h.got["smoothed"])
    d = h.goal_result(*goal)
    assert d.message == "inactive" and d.level == DiagnosticStatus.ERROR, kv(d)
    assert f"lifecycle state '{state}'" in kv(d)["message"]
    n = len(h.diags())
    plan = plan_path(h, goal, goal)
    assert len(plan.poses) == 0
    assert h.wait_diags(n + 1)[n].message == "inactive"
    assert len(h.got["smoothed"]) == n_pub


def test_every_transition_through_the_lifecycle_services(managed):
    node, h, lc = managed()
    grid = room_map()
    start, goal = (*cell_xy(grid, 3, 3), 0.0), (*cell_xy(grid, 25, 35), 0.5)
    assert lc.state() == "unconfigured"
    assert node.count_subscribers("goal_pose") == 0  # nothing but the parameters yet

    # A transition that does not exist in this state is refused, and the node survives.
    assert not lc.change(T.TRANSITION_ACTIVATE)
    assert lc.state() == "unconfigured"
    assert "transition '3' refused in state 'unconfigured'" in lc.log("refused").msg
    d = h.wait_diags(1, "lifecycle")[-1]
    assert d.message == "bad_transition" and d.level == DiagnosticStatus.ERROR

    # configure with an invalid parameter fails with a log line; the node stays unconfigured.
    assert node.set_parameters([Parameter("algorithm", value="dijkstra")])[0].successful
    assert not lc.change(T.TRANSITION_CONFIGURE)
    assert lc.state() == "unconfigured"
    assert "algorithm must be one of" in lc.log("configure failed").msg
    d = h.wait_diags(2, "lifecycle")[-1]
    assert d.message == "invalid_input" and "algorithm must be one of" in kv(d)["message"]
    assert node.count_subscribers("goal_pose") == 0
    assert node.set_parameters([Parameter("algorithm", value="astar")])[0].successful

    # configure: interfaces exist, maps are taken, but nothing is planned.
    assert lc.change(T.TRANSITION_CONFIGURE)
    assert lc.state() == "inactive"
    h.wait_matched(node)
    assert node.config.algorithm == "astar"
    h.send_map(grid)
    assert h.diags("map")[-1].message == "ok"
    h.send_start(*start)
    expect_inactive(h, goal, "inactive")
    # Once configured, parameter changes are validated again.
    assert not node.set_parameters([Parameter("algorithm", value="dijkstra")])[0].successful

    # activate: plans and publishes.
    assert lc.change(T.TRANSITION_ACTIVATE)
    assert lc.state() == "active"
    d = h.goal_result(*goal)
    assert d.message == "ok" and kv(d)["algorithm"] == "astar", kv(d)
    assert h.spin(lambda: bool(h.got["smoothed"]))
    assert_path_ok(h.got["smoothed"][-1], start, goal, grid)
    assert len(plan_path(h, start, goal).poses) > 0

    # deactivate: no planning.
    assert lc.change(T.TRANSITION_DEACTIVATE)
    assert lc.state() == "inactive"
    expect_inactive(h, goal, "inactive")

    # cleanup: back to unconfigured; map, start and interfaces are gone.
    assert lc.change(T.TRANSITION_CLEANUP)
    assert lc.state() == "unconfigured"
    assert node.grid is None and node.current_start() == (None, "")
    assert h.spin(lambda: node.count_subscribers("goal_pose") == 0)

    # configure + activate again: the latched map arrives again; the start must be re-sent.
    n_maps = len(h.diags("map"))
    assert lc.change(T.TRANSITION_CONFIGURE) and lc.change(T.TRANSITION_ACTIVATE)
    h.wait_matched(node)
    h.wait_diags(n_maps + 1, "map")
    assert node.grid is not None
    d = h.goal_result(*goal)
    assert d.message == "invalid_input" and "no start pose known" in kv(d)["message"]
    h.send_start(*start)
    assert h.goal_result(*goal).message == "ok"

    # shutdown from active: finalized, the worker thread ended.
    assert lc.change(T.TRANSITION_ACTIVE_SHUTDOWN)
    assert lc.state() == "finalized"
    assert not node.worker_alive()
    assert not lc.change(T.TRANSITION_CONFIGURE)  # nothing leaves finalized
    assert lc.state() == "finalized"


@pytest.mark.parametrize("path, shutdown", [
    ((), T.TRANSITION_UNCONFIGURED_SHUTDOWN),
    ((T.TRANSITION_CONFIGURE,), T.TRANSITION_INACTIVE_SHUTDOWN),
], ids=["from_unconfigured", "from_inactive"])
def test_shutdown_from_any_state(managed, path, shutdown):
    node, h, lc = managed()
    for t in path:
        assert lc.change(t)
    assert lc.change(shutdown)
    assert lc.state() == "finalized"
    assert not node.worker_alive()
    assert node.count_subscribers("goal_pose") == 0


def test_managed_planner_has_the_planners_parameters_topics_and_service(managed):
    """Same parameters, topics and service as ``planner`` (one code path)."""
    node, h, lc = managed()
    assert all(node.has_parameter(p.name) for p in PARAMETERS)
    assert lc.change(T.TRANSITION_CONFIGURE)
    want = {"pub": {"/plan/raw", "/plan/critical", "/plan/smoothed", "/plan/trajectory",
                    "/plan/markers", "/diagnostics"},
            "sub": {"/map", "/goal_pose", "/initialpose", "/start_pose"},
            "srv": {"/plan_path", "/planner/change_state", "/planner/get_state"}}

    def absolute(name: str) -> str:
        return name if name.startswith("/") else "/" + name
    got = {"pub": {absolute(p.topic_name) for p in node.publishers},
           "sub": {absolute(s.topic_name) for s in node.subscriptions},
           "srv": {absolute(s.srv_name) for s in node.services}}
    for k in want:
        assert want[k] <= got[k], (k, got[k])


# ============================================================== deactivation during a plan
def _active_with_map(managed):
    """A managed planner configured and active, with the room map and a start."""
    node, h, lc = managed()
    grid = room_map()
    start, goal = (*cell_xy(grid, 3, 3), 0.0), (*cell_xy(grid, 25, 35), 0.5)
    assert lc.change(T.TRANSITION_CONFIGURE)
    h.wait_matched(node)
    h.send_map(grid)
    h.send_start(*start)
    assert lc.change(T.TRANSITION_ACTIVATE)
    return node, h, lc, start, goal


def _record_publishing(monkeypatch) -> list[str]:
    """Every plan/* publication the node attempts (a deactivated lifecycle publisher would
    drop it silently: the attempt is what must not happen)."""
    calls: list[str] = []
    real_smoothed, real_companions = Outputs.publish_smoothed, Outputs.publish_companions

    def smoothed(self, *args, **kwargs):
        calls.append("smoothed")
        return real_smoothed(self, *args, **kwargs)

    def companions(self, *args, **kwargs):
        calls.append("companions")
        return real_companions(self, *args, **kwargs)

    monkeypatch.setattr(Outputs, "publish_smoothed", smoothed)
    monkeypatch.setattr(Outputs, "publish_companions", companions)
    return calls


def _hold(monkeypatch, cls, name: str, before: bool) -> tuple[threading.Event, threading.Event]:
    """Make ``cls.name`` wait for ``release`` (set by the test; at most 30 s) before or after
    running; ``entered`` is set when it waits. Event-driven: no sleeps, no timing."""
    entered, release = threading.Event(), threading.Event()
    real = getattr(cls, name)

    def held(self, *args, **kwargs):
        if before:
            entered.set()
            release.wait(30.0)
            return real(self, *args, **kwargs)
        out = real(self, *args, **kwargs)
        entered.set()
        release.wait(30.0)
        return out

    monkeypatch.setattr(cls, name, held)
    return entered, release


def _request(h: Harness, source: str, start, goal):
    """A goal_pose goal or a plan_path call; returns (number of plan diagnostics before,
    the call's future or None)."""
    if source == "goal_pose":
        return h.send_goal(*goal), None
    n = len(h.diags())
    req = GetPlan.Request()
    req.start.header.frame_id = req.goal.header.frame_id = "map"
    req.start.pose = conv.xyyaw_to_pose(*start)
    req.goal.pose = conv.xyyaw_to_pose(*goal)
    return n, h.client.call_async(req)


def _deactivate_while_held(h, lc, entered, release, source, n, fut):
    """Deactivate while the plan is held, then let it go; the request's plan diagnostics
    (and the plan_path response) once it is answered."""
    assert h.spin(entered.is_set, 10.0), "the plan never started"
    assert lc.change(T.TRANSITION_DEACTIVATE)  # returns once the requests are cancelled
    assert lc.state() == "inactive"
    release.set()
    d = h.wait_diags(n + 1, timeout_s=30.0)[n]
    if fut is not None:
        assert h.spin(fut.done, 30.0), "plan_path got no answer"
        assert len(fut.result().plan.poses) == 0, "a path was returned after deactivation"
    return d


@pytest.mark.parametrize("source", ["goal_pose", "plan_path"])
def test_deactivation_during_a_held_plan_cancels_it_and_nothing_is_published(managed,
                                                                              monkeypatch,
                                                                              source):
    """Issue 24: ``deactivate`` cancels the plan in progress (the topic goal and the
    plan_path call alike, as the Nav2 goals): the plan, held in its start until the
    deactivation is done, then runs with its cancel flag set and ends ``cancelled``; the
    node attempts no plan/* publication, plan_path returns an empty path."""
    node, h, lc, start, goal = _active_with_map(managed)
    calls = _record_publishing(monkeypatch)
    n_pub = len(h.got["smoothed"])
    entered, release = _hold(monkeypatch, Planner, "plan", before=True)
    n, fut = _request(h, source, start, goal)
    d = _deactivate_while_held(h, lc, entered, release, source, n, fut)
    assert d.message == "cancelled", kv(d)
    assert kv(d)["source"] == source and "cancelled during" in kv(d)["message"], kv(d)
    assert calls == [] and len(h.got["smoothed"]) == n_pub
    expect_inactive(h, goal, "inactive")
    assert calls == []


@pytest.mark.parametrize("source", ["goal_pose", "plan_path"])
def test_a_plan_finished_as_the_node_is_deactivated_is_not_published(managed, monkeypatch,
                                                                     source):
    """The narrow race (issue 24): the plan ended ``ok`` and its path message is built when
    the deactivation cancels it, before the publish. The check made under the lock before
    publishing (``RequestWorker.is_latest``) must see the cancel flag: the request is still
    the newest one, so only the flag tells. Forced by holding the worker right after the
    message is built until the deactivation is done."""
    node, h, lc, start, goal = _active_with_map(managed)
    calls = _record_publishing(monkeypatch)
    n_pub = len(h.got["smoothed"])
    entered, release = _hold(monkeypatch, Outputs, "smoothed_message", before=False)
    n, fut = _request(h, source, start, goal)
    d = _deactivate_while_held(h, lc, entered, release, source, n, fut)
    assert d.message == "cancelled" and "not published" in kv(d)["message"], kv(d)
    assert calls == [] and len(h.got["smoothed"]) == n_pub
