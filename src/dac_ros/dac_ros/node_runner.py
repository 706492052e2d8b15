"""The one way the dac_ros nodes start and stop.

- SIGINT and SIGTERM (Ctrl-C, ``timeout``, systemd, ``docker stop``, a launch system) both
  ask for a clean stop: the callback running at that moment finishes, then ``on_stop``
  runs (e.g. save a checkpoint) and the process exits 0. A second signal during that
  stop is ignored, so a checkpoint is never cut in half.
- A node that finished its job calls :func:`finish` from a callback: once that callback
  returns, the process exits with the status given (the node's ``on_exit`` runs, not
  ``on_stop``).
- User errors while the node is built (a bad parameter, a missing or corrupt file, an
  unwritable folder) end it with one line on stderr, ``<node>: error: <what and where>``, and exit 1;
  set ``DAC_ROS_DEBUG=1`` for the traceback (dac_ros.exits).
"""
from __future__ import annotations

import os
import sys
from typing import Callable, TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from dac_kuka_sim.teardown import close_ros

from dac_ros.exits import USER_ERRORS, StopRequest, report

N = TypeVar("N", bound=Node)

SPIN_PERIOD_S = 0.05


def finish(node: Node, status: int) -> None:
    """End ``node`` with exit status ``status`` once the callback running now returns. (A callback
    that raised SystemExit would end it too, but the EventsExecutor reports that as a FATAL error.)"""
    node.exit_status = int(status)


def run_node(make_node: Callable[[], N], args: list[str] | None = None,
             on_stop: Callable[[N], None] | None = None, on_exit: Callable[[N], None] | None = None,
             program: str | None = None, events_executor: bool = False) -> None:
    """Build the node and spin it until SIGINT/SIGTERM, an external shutdown, or :func:`finish` (or
    ``SystemExit``) from a callback. ``on_stop`` runs on a signal or shutdown only (e.g. save a checkpoint), ``on_exit``
    always, before the node is destroyed. Exits the process with the resulting status.

    ``events_executor``: spin with rclpy's EventsExecutor (each message, timer and answer an event
    in a C++ queue) instead of the SingleThreadedExecutor, which rebuilds its wait set in Python on
    every pass: for a node whose messages arrive fast while it computes (dac_learner)."""
    program = program or os.path.basename(sys.argv[0]) or "node"
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest().install()
    try:
        node = make_node()
    except USER_ERRORS as error:  # bad parameters or files: one line (errors later on are bugs)
        rclpy.try_shutdown()
        sys.exit(report(program, error))
    status = 0
    try:
        if events_executor:
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor()
        else:
            executor = SingleThreadedExecutor()
        executor.add_node(node)
        while stop.signal is None and rclpy.ok() and getattr(node, "exit_status", None) is None:
            executor.spin_once(timeout_sec=SPIN_PERIOD_S)
        if getattr(node, "exit_status", None) is not None:
            status = node.exit_status
        elif on_stop is not None:
            on_stop(node)
    except ExternalShutdownException:
        if on_stop is not None:
            on_stop(node)
    except SystemExit as done:
        status = done.code if isinstance(done.code, int) else (0 if done.code is None else 1)
        if done.code is not None and not isinstance(done.code, int):
            print(f"{program}: {done.code}", file=sys.stderr, flush=True)
    finally:  # also when a callback raised (a bug: its traceback follows)
        try:
            if on_exit is not None:
                on_exit(node)
        finally:
            close_ros(node, status=status)
    sys.exit(status)


class KeyedThrottle:
    """Log lines throttled per key (rclpy's own throttle is per call site, so one site that logs
    different events would hide all but the first of them)."""

    def __init__(self, logger, every_s: float) -> None:
        self.logger, self.every_s = logger, every_s
        self._last: dict[str, float] = {}

    def __call__(self, level: str, key: str, text: str, throttle: bool = True) -> None:
        import time

        now = time.monotonic()
        if throttle and level == "warning" and now - self._last.get(key, -1e9) < self.every_s:
            return
        self._last[key] = now
        # One call site per severity: rclpy refuses a call site whose severity changes.
        if level == "info":
            self.logger.info(text)
        elif level == "warning":
            self.logger.warning(text)
        else:
            self.logger.error(text)
