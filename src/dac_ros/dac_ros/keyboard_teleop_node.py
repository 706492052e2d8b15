"""``keyboard_teleop``: the keyboard of a terminal as the recorder's controller.

Run it in a terminal of its own, next to ``kuka_sim`` (realtime) and ``demo_recorder``::

    ros2run dac_ros keyboard_teleop                          # hold a key to move
    ros2run dac_ros keyboard_teleop --ros-args -p keys.mode:=toggle

Keys (teleop_twist_keyboard's layout, with t/b for z; dac_ros.devices.HELP):
``i``/``,`` +x/-x, ``j``/``l`` +y/-y, ``t``/``b`` +z/-z, ``u o m .`` the
diagonals, the arrow keys and PageUp/PageDown too; ``k`` stop; space the
clutch; ``w``/``x`` speed up/down; ``r`` start an episode, ``f`` stop it (kept
as a cut episode), Backspace discard it; ``q`` or Ctrl-C quit. A terminal
reports key presses and repeats but no key-ups, so in ``hold`` mode a key
counts as held while its repeats keep coming (``keys.first_hold``,
``keys.repeat_hold``).

Publishes, at ``stream.rate`` Hz, what a 6-DOF controller would:
``controller_pose`` (geometry_msgs/PoseStamped, the keys' velocity integrated)
and ``controller_clutch`` (std_msgs/Bool). Subscribes ``transition`` and
``episode_summary`` for the status line; calls the recorder's Trigger
services. The terminal is put in cbreak mode (keys one at a time, no echo) and
restored on every exit: ``q``, Ctrl-C, SIGTERM, an error. With stdin not a
terminal, keys are read from it as they come (a pipe), and no status line is drawn.
"""
from __future__ import annotations

import codecs
import os
import queue
import select
import shutil
import sys
import termios
import threading
import time
import tty

from rclpy.node import Node

from dac_ros.device_teleop_node import RELIABLE, PoseStream, RecorderServices
from dac_ros.devices import (HELP, KeyboardConfig, KeyboardState, PoseIntegrator, RecorderStatus, StreamConfig,
                             split_keys, status_line)
from dac_ros.node_runner import finish, run_node
from dac_ros.ros_params import dataclass_from_params, dataclass_params, declare_all

PARAMS = dataclass_params(StreamConfig.PREFIX, StreamConfig()) + dataclass_params(KeyboardConfig.PREFIX, KeyboardConfig())
STATUS_PERIOD_S = 0.1


class Terminal:
    """stdin in cbreak mode while keys are read (Ctrl-C stays a signal); :meth:`restore` puts
    back the settings found at start, and may be called any number of times."""

    def __init__(self, fd: int):
        self.fd = fd
        self.is_tty = os.isatty(fd)
        self._saved = termios.tcgetattr(fd) if self.is_tty else None
        self._changed = False

    def enter(self) -> None:
        if self.is_tty:
            tty.setcbreak(self.fd, termios.TCSANOW)
            self._changed = True

    def restore(self) -> None:
        if self._changed:
            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
            self._changed = False


class KeyReader(threading.Thread):
    """Reads the terminal in the background; each chunk goes to ``chunks`` with its arrival
    time, then ``wake()`` runs (it triggers a guard condition of the node)."""

    def __init__(self, fd: int, chunks: queue.SimpleQueue, wake):
        super().__init__(daemon=True, name="key_reader")
        self.fd, self.chunks, self.wake = fd, chunks, wake
        self.stopping = threading.Event()
        self.ended = False  # stdin reached end of file

    def run(self) -> None:
        decoder = codecs.getincrementaldecoder("utf-8")(errors="replace")
        while not self.stopping.is_set():
            ready, _, _ = select.select([self.fd], [], [], 0.1)
            if not ready:
                continue
            data = os.read(self.fd, 256)
            now = time.monotonic()
            if not data:
                self.ended = True
                self.wake()
                return
            self.chunks.put((now, decoder.decode(data)))
            self.wake()


class KeyboardTeleop(Node):
    def __init__(self, terminal: Terminal) -> None:
        super().__init__("keyboard_teleop")
        from dac_msgs.msg import EpisodeSummary, Transition

        p = declare_all(self, PARAMS)
        stream = dataclass_from_params(StreamConfig(), StreamConfig.PREFIX, p)
        self.keys = KeyboardState(dataclass_from_params(KeyboardConfig(), KeyboardConfig.PREFIX, p), stream.max_speed)
        # Commanded at every publish; the timeout only matters if this process stalls.
        self.integrator = PoseIntegrator(max(0.1, 5.0 / stream.rate), stream.max_speed)
        self.stream = PoseStream(self, stream, self.integrator, before_publish=self.command)
        self.status = RecorderStatus()
        self.recorder = RecorderServices(self, stream.recorder, self.on_reply)
        self.create_subscription(Transition, "transition",
                                 lambda m: self.status.on_transition(int(m.episode_id), int(m.step)), RELIABLE)
        self.create_subscription(EpisodeSummary, "episode_summary",
                                 lambda m: self.status.on_summary(bool(m.success), int(m.length)), RELIABLE)
        self.terminal = terminal
        self.draw = terminal.is_tty and sys.stdout.isatty()
        self.chunks: queue.SimpleQueue = queue.SimpleQueue()
        self.wake = self.create_guard_condition(self.on_keys)
        self.reader = KeyReader(terminal.fd, self.chunks, self.wake.trigger)
        if not terminal.is_tty:
            self.get_logger().warning("stdin is not a terminal: reading keys from it as they come")
        self.get_logger().info(f"keys -> {self.resolve_topic_name(stream.pose_topic)} + "
                               f"{self.resolve_topic_name(stream.clutch_topic)} at {stream.rate:g} Hz; "
                               f"recorder {stream.recorder}")
        terminal.enter()
        if self.draw:
            print(HELP, flush=True)
        self.reader.start()
        self.create_timer(STATUS_PERIOD_S, self.redraw)

    def command(self, now: float) -> None:
        self.integrator.command(now, self.keys.velocity(now), self.keys.clutch)

    def on_keys(self) -> None:
        while not self.chunks.empty():
            arrived, text = self.chunks.get()
            for key in split_keys(text):
                action = self.keys.press(key, arrived)
                if action == "quit":
                    finish(self, 0)
                    return
                if action is not None:
                    self.recorder.call(action)
            self.command(arrived)
        if self.reader.ended:
            self.reader.ended = False
            self.get_logger().info("stdin closed: no more keys")
        self.redraw()

    def on_reply(self, action: str, success: bool, message: str) -> None:
        self.status.on_reply(action, success, message)
        if not self.draw:
            (self.get_logger().info if success else self.get_logger().warning)(f"{action}_episode: {message}")
        self.redraw()

    def redraw(self) -> None:
        self.status.ready = self.recorder.ready()
        if self.draw:
            width = shutil.get_terminal_size((120, 24)).columns - 1
            sys.stdout.write("\r" + status_line(self.status, self.keys, time.monotonic(), width) + "\x1b[K")
            sys.stdout.flush()

    def close(self) -> None:
        self.reader.stopping.set()
        if self.draw:
            sys.stdout.write("\n")
            sys.stdout.flush()
        self.terminal.restore()


def main(args: list[str] | None = None) -> None:
    terminal = Terminal(sys.stdin.fileno())
    try:
        run_node(lambda: KeyboardTeleop(terminal), args, on_exit=KeyboardTeleop.close)
    finally:
        terminal.restore()


if __name__ == "__main__":
    main()
