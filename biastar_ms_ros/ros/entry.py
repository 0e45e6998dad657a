"""The one ``main()`` shape of this package's nodes (ros2/examples style)."""
from __future__ import annotations

import sys
from typing import Callable

import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node


def run_node(argv: list[str] | None, make_node: Callable[[], Node],
             make_executor: Callable[[], Executor], prog: str,
             expected_errors: tuple[type[BaseException], ...] = (ValueError,),
             until: Callable[[Node, Executor], int] | None = None) -> int:
    """Init rclpy with ``argv``, spin ``make_node()`` on ``make_executor()`` until shutdown
    (or run ``until(node, executor)``, which returns the exit code), then clean up.

    Ctrl-C and external shutdown end it quietly (code 0); an ``expected_errors``
    exception (bad parameters, a missing map file) prints one line and returns 1.
    """
    argv = sys.argv if argv is None else list(argv)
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
