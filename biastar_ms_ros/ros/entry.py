"""The one ``main()`` shape of this package's nodes (ros2/examples style)."""
from __future__ import annotations

import argparse
import signal
import sys
import threading
from typing import Callable

import rclpy
from rclpy.exceptions import InvalidHandle
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from .malloc import return_large_blocks_to_os


def warm_pipelines(node: Node, configs) -> None:
    """Compile or load the kernels of the planner configurations ``configs`` (the node's
    pipeline and its Nav2 planner ids') that this process has not loaded yet
    (:func:`~biastar_ms_ros.planning.warmup.ensure_warm`), logging it on ``node``'s logger;
    a node calls it when it takes its configuration, before it says it is ready.  The
    other pipelines' kernels are loaded by the first plan that uses them (logged by the
    planner), never inside a plan's time limit."""
    from biastar_ms_ros.planning.warmup import ensure_warm

    seconds, ran = ensure_warm(list(configs))
    if ran:
        node.get_logger().info(
            f"compiled kernels ready in {seconds:.2f} s (the configured pipeline's; other "
            f"pipelines load theirs at their first plan; numba cache: docs/performance.md)")

#: GIL switch interval (s) the planner's entry points set for their process, so the planning
#: thread (CPU-bound Python and numba) does not starve the executor threads: with CPython's
#: default 5 ms every executor thread that waits (rcl wait, take, publish) needs up to 5 ms to
#: get the GIL back, and under a goal stream the reader queues overflow. Measured in the
#: soak section of docs/robustness.md.
GIL_SWITCH_INTERVAL_S = 0.0002


#: Longest wait of one spin_once of a spinning entry point (s): how late a Ctrl-C is seen.
_SHUTDOWN_WAIT_S = 5.0  # s: the executor's shutdown waits at most this for running callbacks
_SPIN_WAIT_S = 0.1
#: Consecutive ``InvalidHandle`` errors of spin_once tolerated (see :func:`spin_once_safely`).
MAX_INVALID_HANDLE_RETRIES = 100


def spin_once_safely(executor: Executor, timeout_sec: float) -> None:
    """``executor.spin_once(timeout_sec)``, tolerating rclpy's executor/destruction race.

    A MultiThreadedExecutor builds its wait set in the spinning thread while callbacks run
    on others; when a callback destroys publishers or subscriptions (the managed planner's
    cleanup and shutdown transitions), their QoS event handlers can be destroyed between
    the executor listing them and adding them to the wait set, and spin_once raises
    ``InvalidHandle: cannot use Destroyable because destruction was requested``
    (ros2/rclpy#1355, #1206). The destroyed entities have left the node's lists by then,
    so the spin is repeated; after :data:`MAX_INVALID_HANDLE_RETRIES` consecutive errors
    the last one is raised (a handle that stays invalid is another problem).
    """
    for attempt in range(MAX_INVALID_HANDLE_RETRIES + 1):
        try:
            executor.spin_once(timeout_sec=timeout_sec)
            return
        except InvalidHandle:
            if attempt == MAX_INVALID_HANDLE_RETRIES:
                raise


def set_switch_interval(seconds: float = GIL_SWITCH_INTERVAL_S) -> None:
    """Lower the process-wide GIL switch interval to ``seconds`` (never raise it). Called by
    entry points (``main()``, the demo, benchmarks), not by node constructors."""
    if sys.getswitchinterval() > seconds:
        sys.setswitchinterval(seconds)


def run_node(argv: list[str] | None, make_node: Callable[[], Node],
             make_executor: Callable[[], Executor], prog: str,
             expected_errors: tuple[type[BaseException], ...] = (ValueError,),
             until: Callable[[Node, Executor], int] | None = None,
             switch_interval_s: float | None = None, warm: bool = False) -> int:
    """Init rclpy with ``argv``, spin ``make_node()`` on ``make_executor()`` until shutdown
    (or run ``until(node, executor)``, which returns the exit code), then clean up.

    Ctrl-C and external shutdown end it quietly (code 0); an ``expected_errors``
    exception (bad parameters, a missing map file) prints one line and returns 1.
    ``switch_interval_s``: the process's GIL switch interval (see
    :func:`set_switch_interval`); None leaves it alone. ``warm``: compile or load every
    compiled kernel (:func:`~biastar_ms_ros.planning.warmup.ensure_warm`) before the node is
    made, so the node's "ready" line comes after it and no plan pays for compilation (a node
    that knows its configuration when it is made warms only its pipeline instead:
    :func:`warm_pipelines`).  Large blocks go back to the OS when freed
    (:func:`~.malloc.return_large_blocks_to_os`: a node holding a map frees map-sized
    arrays), and every warm-up ends by releasing LLVM's code pages
    (:func:`~biastar_ms_ros.planning.warmup.release_compiler_code_after_warm_up`: a node
    whose kernels are loaded runs no compiler code).
    """
    from biastar_ms_ros.planning.warmup import release_compiler_code_after_warm_up

    return_large_blocks_to_os()
    release_compiler_code_after_warm_up()
    argv = sys.argv if argv is None else list(argv)
    if switch_interval_s is not None:
        set_switch_interval(switch_interval_s)
    # Spinning nodes: Ctrl-C is handled here, not by rclpy's handler (which ends the spin but
    # leaves a second Ctrl-C to the default action, mid-shutdown): the executor is spun in
    # short waits so that Python delivers KeyboardInterrupt to this thread; further
    # interrupts are ignored while the node winds down (the finally clause).
    own_sigint = until is None
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO if own_sigint
               else SignalHandlerOptions.ALL)
    node = None
    executor = None
    code = 0
    try:
        executor = make_executor()  # first: an interrupt in the node's set-up finds it whole
        if warm:
            from biastar_ms_ros.planning.warmup import ensure_warm

            seconds, _ = ensure_warm()
            get_logger(prog).info(
                f"compiled kernels ready in {seconds:.2f} s (numba cache: docs/performance.md)")
        node = make_node()
        executor.add_node(node)
        if until is None:
            while rclpy.ok():
                spin_once_safely(executor, _SPIN_WAIT_S)
        else:
            code = until(node, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except expected_errors as exc:
        print(f"{prog}: {exc}")
        code = 1
    finally:
        # A second Ctrl-C while the node winds down (the worker is joined, the executor
        # stopped) must not print a KeyboardInterrupt traceback: the shutdown is bounded,
        # so further interrupts are ignored until it is done.
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        if node is not None:
            node.destroy_node()
        if executor is not None:
            # The executor's thread pool: left to the interpreter's exit, a pool that has run
            # a callback (any service call, e.g. a lifecycle manager's get_state) kept the
            # process from exiting after Ctrl-C.
            executor.shutdown(timeout_sec=_SHUTDOWN_WAIT_S)
        rclpy.try_shutdown()
    return code


def run_main(args: list[str] | None, prog: str, description: str,
             make_node: Callable[[], Node], make_executor: Callable[[], Executor],
             expected_errors: tuple[type[BaseException], ...] = (ValueError,),
             **run_kwargs) -> int:
    """The ``main()`` of a node that takes ROS arguments only: ``--help`` prints
    ``description`` (any other non-ROS argument is an argparse error, exit 2), then
    :func:`run_node` with ``args`` (default ``sys.argv``) and ``run_kwargs``."""
    argv = sys.argv if args is None else list(args)
    argparse.ArgumentParser(prog=prog, description=description).parse_args(
        remove_ros_args(args=argv)[1:])
    return run_node(argv, make_node, make_executor, prog, expected_errors, **run_kwargs)
