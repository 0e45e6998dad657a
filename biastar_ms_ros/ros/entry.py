"""The one ``main()`` shape of this package's nodes (ros2/examples style)."""
from __future__ import annotations

import sys
from typing import Callable

import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node

#: GIL switch interval (s) the planner's entry points set for their process, so the planning
#: thread (CPU-bound Python and numba) does not starve the executor threads: with CPython's
#: default 5 ms every executor thread that waits (rcl wait, take, publish) needs up to 5 ms to
#: get the GIL back, and under a goal stream the reader queues overflow. Measured in the
#: soak section of docs/robustness.md.
GIL_SWITCH_INTERVAL_S = 0.0002


def set_switch_interval(seconds: float = GIL_SWITCH_INTERVAL_S) -> None:
    """Lower the process-wide GIL switch interval to ``seconds`` (never raise it). Called by
    entry points (``main()``, the demo, benchmarks), not by node constructors."""
    if sys.getswitchinterval() > seconds:
        sys.setswitchinterval(seconds)


def run_node(argv: list[str] | None, make_node: Callable[[], Node],
             make_executor: Callable[[], Executor], prog: str,
             expected_errors: tuple[type[BaseException], ...] = (ValueError,),
             until: Callable[[Node, Executor], int] | None = None,
             switch_interval_s: float | None = None) -> int:
    """Init rclpy with ``argv``, spin ``make_node()`` on ``make_executor()`` until shutdown
    (or run ``until(node, executor)``, which returns the exit code), then clean up.

    Ctrl-C and external shutdown end it quietly (code 0); an ``expected_errors``
    exception (bad parameters, a missing map file) prints one line and returns 1.
    ``switch_interval_s``: the process's GIL switch interval (see
    :func:`set_switch_interval`); None leaves it alone.
    """
    argv = sys.argv if argv is None else list(argv)
    if switch_interval_s is not None:
        set_switch_interval(switch_interval_s)
    rclpy.init(args=argv)
    node = None
    code = 0
    try:
        node = make_node()
        executor = make_executor()
        executor.add_node(node)
        if until is None:
            executor.spin()
        else:
            code = until(node, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except expected_errors as exc:
        print(f"{prog}: {exc}")
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
