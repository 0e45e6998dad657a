"""Goals under a flood (issue 25 item 5): ``soak_node.py --goals 2000 --rate 200`` failed its
own check because 16-32 goals never reached the node (the ``goal_pose`` subscription keeps
the last 10, KEEP_LAST): they have no request id and no diagnostics. The documented
behaviour is now what happens: the newest goal is always served, older ones may be dropped
by the transport; every goal that reaches the node has exactly one result. The soak's
verdict checks that (a gap in the request ids, or the newest goal without a result)."""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

from biastar_ms_ros.ros.qos import POSE_QOS

REPO = Path(__file__).resolve().parents[2]


def _soak():
    spec = importlib.util.spec_from_file_location("soak_node", REPO / "benchmarks" / "soak_node.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("soak_node", mod)
    spec.loader.exec_module(mod)
    return mod


def _results(seqs_and_ids):
    return {seq: [dict(status="cancelled", request_id=str(rid))] for seq, rid in seqs_and_ids}


def test_goals_dropped_by_the_transport_are_counted_not_failures():
    soak = _soak()
    # goals 3 and 4 never reached the node: the request ids (one per goal that arrived) run on
    results = _results([(0, 1), (1, 2), (2, 3), (5, 4), (6, 5)])
    lost, failures = soak.flood_verdict(7, results)
    assert lost == [3, 4] and failures == []


def test_a_goal_that_reached_the_node_without_a_result_fails_the_soak():
    soak = _soak()
    results = _results([(0, 1), (1, 2), (3, 4), (4, 5)])  # request 3 arrived, no result
    lost, failures = soak.flood_verdict(5, results)
    assert lost == [2] and any("without a result" in f for f in failures)
    lost, failures = soak.flood_verdict(6, _results([(0, 1), (1, 2)]) | {})
    assert any("newest goal" in f for f in failures)


def test_the_goal_topic_keeps_the_last_goals_reliably():
    """The QoS behind the documented behaviour: reliable, KEEP_LAST (a flood drops the
    oldest queued goals, never the newest; a KEEP_ALL queue would grow without bound)."""
    from rclpy.qos import HistoryPolicy, ReliabilityPolicy
    assert POSE_QOS.history == HistoryPolicy.KEEP_LAST and POSE_QOS.depth == 10
    assert POSE_QOS.reliability == ReliabilityPolicy.RELIABLE
