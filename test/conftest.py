"""Shared test fixtures.

DDS is forced onto loopback and onto a domain of this test run's own *before*
rclpy is imported anywhere, so tests never talk to other machines or to other
ROS processes on this one.
"""
from __future__ import annotations

import gc
import os
import time
from pathlib import Path
from typing import Callable, Iterator

import pytest

#: Held for the whole run: the lock of this run's ROS domain (see _claim_domain_id).
_DOMAIN_LOCK: list = []


def _claim_domain_id() -> int:
    """A ROS domain (1..200) no other test run on this machine uses: from ``1 + pid % 200``
    on, the first whose lock file (``<tmp>/biastar-ros-domain-<id>.lock``, an exclusive
    ``flock`` held until this process ends, released by the kernel even on a crash) no other
    run holds. With ``pid % 200`` alone, two suites at once shared a domain about once in ten
    runs, and their planner nodes answered each other's lifecycle services and maps."""
    import fcntl
    import tempfile

    first = os.getpid() % 200
    for k in range(200):
        domain = 1 + (first + k) % 200
        f = open(os.path.join(tempfile.gettempdir(), f"biastar-ros-domain-{domain}.lock"), "a")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # another run holds it
            f.close()
            continue
        _DOMAIN_LOCK.append(f)
        return domain
    return 1 + first  # 200 runs at once: share one


os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
# A domain of this run's own: parallel runs on one machine stay apart too.
os.environ["ROS_DOMAIN_ID"] = str(_claim_domain_id())
os.environ.setdefault("MPLBACKEND", "Agg")

REPO_ROOT = Path(__file__).resolve().parents[1]
#: Third-party maps shared with the project (read in place, never copied).
SHARED_MAPS = Path(os.environ.get("BIASTAR_SHARED_MAPS", REPO_ROOT.parent / "shared" / "maps"))


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels() -> float:
    """Compile (or load from numba's cache) every kernel once before the first test, as the
    node and the CLI do before they say ready: otherwise the first plan of a cold run (a
    fresh clone, the NUMBA_BOUNDSCHECK pass) spends its time limit compiling."""
    from biastar_ms_ros.planning.warmup import ensure_warm
    return ensure_warm()[0]


@pytest.fixture(scope="session")
def shared_maps() -> Path:
    """Folder of the real maps (``../shared/maps``); skips where it is absent."""
    if not (SHARED_MAPS / "movingai").is_dir() or not (SHARED_MAPS / "ros").is_dir():
        pytest.skip(f"real maps not found at {SHARED_MAPS} (a fresh clone without ../shared)")
    return SHARED_MAPS


@pytest.fixture
def rclpy_context() -> Iterator[object]:
    """A fresh rclpy context for one test, shut down afterwards.

    The garbage of earlier tests (destroyed nodes and shut-down contexts, some in reference
    cycles) is collected first: finalized later, in the middle of a test, it can take a live
    node's logger name off ``/rosout`` (rcl keeps one rosout publisher per logger name per
    process), and the node's later log lines are lost to tests that read ``/rosout``.
    """
    import rclpy
    from rclpy.context import Context

    gc.collect()
    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        if context.ok():
            rclpy.shutdown(context=context)


@pytest.fixture
def executor(rclpy_context) -> Iterator[object]:
    """An in-process multi-threaded executor on the test's context (no launch_testing)."""
    from rclpy.executors import MultiThreadedExecutor

    ex = MultiThreadedExecutor(num_threads=4, context=rclpy_context)
    try:
        yield ex
    finally:
        for node in list(ex.get_nodes()):
            ex.remove_node(node)
            node.destroy_node()
        ex.shutdown(timeout_sec=2.0)


def spin_until(executor, predicate: Callable[[], bool], timeout_s: float = 5.0) -> bool:
    """Spin ``executor`` until ``predicate()`` is true or ``timeout_s`` passes."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=0.02)
    return predicate()


@pytest.fixture
def spin() -> Callable[..., bool]:
    """``spin(executor, predicate, timeout_s)``: see :func:`spin_until`."""
    return spin_until
