"""The one way the dac_ros nodes start and stop: init, spin, and a clean exit (status 0) on Ctrl-C."""
from __future__ import annotations

from typing import Callable, TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

N = TypeVar("N", bound=Node)


def run_node(make_node: Callable[[], N], args: list[str] | None = None,
             on_interrupt: Callable[[N], None] | None = None, on_exit: Callable[[N], None] | None = None) -> None:
    """Build the node and spin it until Ctrl-C, an external shutdown, or ``SystemExit`` from a callback
    (a node that has finished its job). ``on_interrupt`` runs on Ctrl-C / shutdown only (e.g. save a
    checkpoint), ``on_exit`` always, before the node is destroyed."""
    rclpy.init(args=args)
    node: N | None = None
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        if node is not None and on_interrupt is not None:
            on_interrupt(node)
    except SystemExit:
        pass
    finally:
        if node is not None:
            if on_exit is not None:
                on_exit(node)
            node.destroy_node()
        rclpy.try_shutdown()
