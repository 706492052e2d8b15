"""keyboard_teleop in a real pseudo-terminal (tmux): the status line, keys moving the published
pose, the clutch key, the recorder's services, and the terminal restored on every way out."""
from __future__ import annotations

import os
import shlex
import shutil
import signal
import subprocess
import uuid

import numpy as np
import pytest

from ros_harness import ROS2RUN

# A tap counts as held for 5 s: long enough to be seen on a busy machine (k stops it sooner).
LONG_TAP = ("--ros-args", "-p", "keys.first_hold:=5.0")
pytestmark = [pytest.mark.ros,
              pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux is not installed (.ci/run installs it)")]


class Pane:
    """One tmux session on a private server, running ``command`` in a non-interactive bash
    (no readline touching the terminal), which then prints the exit code and ``stty -a``."""

    def __init__(self, command: str, log_dir):
        self.socket = f"dac_test_{uuid.uuid4().hex[:8]}"
        self.log = log_dir / f"{self.socket}.log"
        script = f"{command} 2>{shlex.quote(str(self.log))}; echo EXIT=$?; stty -a; exec sleep 600"
        self.tmux("new-session", "-d", "-x", "220", "-y", "30", f"bash --norc --noprofile -c {shlex.quote(script)}")

    def tmux(self, *args: str) -> str:
        return subprocess.run(["tmux", "-L", self.socket, "-f", "/dev/null", *args], check=True,
                              capture_output=True, text=True, env=dict(os.environ), timeout=30).stdout

    def screen(self) -> str:
        return self.tmux("capture-pane", "-p", "-J")

    def send(self, *keys: str) -> None:
        self.tmux("send-keys", *keys)

    def tty_modes(self) -> set[str]:
        """``stty -a`` of the pane's terminal, read from outside, as a set of words."""
        tty_path = self.tmux("display-message", "-p", "#{pane_tty}").strip()
        return set(subprocess.run(["stty", "-a", "-F", tty_path], capture_output=True, text=True,
                                  check=True).stdout.split())

    def node_pid(self) -> int:
        """The node: the pane's bash's child (ros2run execs into it)."""
        shell = self.tmux("display-message", "-p", "#{pane_pid}").strip()
        return int(subprocess.run(["pgrep", "-P", shell, "-f", "keyboard_teleop"], capture_output=True,
                                  text=True, check=True).stdout.split()[0])

    def stderr(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""

    def close(self) -> None:
        subprocess.run(["tmux", "-L", self.socket, "kill-server"], capture_output=True, timeout=30)


def cooked(modes: set[str]) -> bool:
    return {"icanon", "echo"} <= modes and not {"-icanon", "-echo"} & modes


def after_exit(screen: str) -> tuple[str, set[str]]:
    """The exit line and the words of the ``stty -a`` the pane printed after the node ended."""
    tail = screen[screen.index("EXIT="):]
    return tail.splitlines()[0], set(tail.split())


@pytest.fixture
def pane_factory(tmp_path):
    panes: list[Pane] = []

    def make(*ros_args: str) -> Pane:
        command = " ".join(shlex.quote(a) for a in (str(ROS2RUN), "dac_ros", "keyboard_teleop", *ros_args))
        panes.append(Pane(command, tmp_path))
        return panes[-1]

    yield make
    for pane in panes:
        pane.close()


class Stream:
    """The published pose and clutch, as a test subscriber sees them."""

    def __init__(self, ros_client):
        from geometry_msgs.msg import PoseStamped, TwistStamped
        from rclpy.qos import QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
        from std_msgs.msg import Bool

        self.poses: list[np.ndarray] = []
        self.clutch: bool | None = None
        self.commands: list[np.ndarray] = []
        node = ros_client.node
        self.pose_sub = node.create_subscription(PoseStamped, "/controller_pose", self._pose, qos_profile_sensor_data)
        node.create_subscription(Bool, "/controller_clutch", lambda m: setattr(self, "clutch", m.data),
                                 QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE))
        node.create_subscription(TwistStamped, "/delta_twist_cmds", lambda m: self.commands.append(
            np.array([m.twist.linear.x, m.twist.linear.y, m.twist.linear.z])),
            QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE))

    def _pose(self, msg) -> None:
        self.poses.append(np.array([msg.pose.position.x, msg.pose.position.y, msg.pose.position.z]))

    def still(self) -> bool:
        return len(self.poses) >= 2 and np.array_equal(self.poses[-1], self.poses[-2])


def wait(ros_client, pane: Pane, predicate, what: str, timeout: float = 60.0) -> None:
    if not ros_client.spin_until(predicate, timeout=timeout):
        raise AssertionError(f"timed out waiting for {what}\n--- screen\n{pane.screen()}\n--- stderr\n"
                             f"{pane.stderr()[-3000:]}")


def test_keys_move_the_pose_the_clutch_key_toggles_and_q_restores_the_terminal(ros_client, pane_factory):
    stream = Stream(ros_client)
    pane = pane_factory(*LONG_TAP)
    wait(ros_client, pane, lambda: "clutch off" in pane.screen() and stream.poses and stream.clutch is not None,
         "the status line, a pose and the clutch")
    assert "recorder not found" in pane.screen() and "no episode yet" in pane.screen()
    assert not cooked(pane.tty_modes())   # while it runs: cbreak, no echo
    assert stream.clutch is False

    pane.send("Space")
    wait(ros_client, pane, lambda: stream.clutch is True and "clutch ON" in pane.screen(), "the clutch on")
    for key, axis, sign in [("i", 0, 1), (",", 0, -1), ("j", 1, 1), ("l", 1, -1), ("t", 2, 1), ("b", 2, -1),
                            ("Up", 0, 1), ("PageDown", 2, -1)]:
        pane.send("k")
        wait(ros_client, pane, lambda: "still" in pane.screen() and stream.still(), "the pose to stop")
        start = stream.poses[-1]
        pane.send(key)
        wait(ros_client, pane, lambda: sign * (stream.poses[-1][axis] - start[axis]) > 0.002,
             f"{key!r} to move axis {axis} by {sign:+d}")
        moved = stream.poses[-1] - start
        others = [i for i in range(3) if i != axis]
        assert np.all(moved[others] == 0.0), (key, moved)

    # Clutch off: a motion key is taken (the status line says so) but the pose stays put.
    pane.send("k", "Space")
    wait(ros_client, pane, lambda: stream.clutch is False and stream.still(), "the clutch off")
    resting = stream.poses[-1]
    pane.send("i")
    wait(ros_client, pane, lambda: "moving 'i'" in pane.screen(), "the key to register")
    count = len(stream.poses)
    wait(ros_client, pane, lambda: len(stream.poses) > count + 20, "more poses")
    assert np.array_equal(stream.poses[-1], resting)

    pane.send("q")
    wait(ros_client, pane, lambda: "EXIT=" in pane.screen(), "the node to quit")
    exit_line, modes = after_exit(pane.screen())
    assert exit_line == "EXIT=0", pane.stderr()
    assert cooked(modes), modes
    assert "Traceback" not in pane.stderr()


@pytest.mark.parametrize("how", ["ctrl-c", "sigterm"])
def test_the_terminal_is_restored_on_ctrl_c_and_sigterm(ros_client, pane_factory, how):
    stream = Stream(ros_client)
    pane = pane_factory()
    wait(ros_client, pane, lambda: "clutch off" in pane.screen() and stream.poses, "the status line")
    assert not cooked(pane.tty_modes())
    if how == "ctrl-c":
        pane.send("C-c")
    else:
        os.kill(pane.node_pid(), signal.SIGTERM)
    wait(ros_client, pane, lambda: "EXIT=" in pane.screen(), "the node to stop")
    exit_line, modes = after_exit(pane.screen())
    assert exit_line == "EXIT=0", pane.stderr()
    assert cooked(modes), modes


def test_keys_reach_the_recorder_as_commands_and_service_calls(ros_client, pane_factory, node_process, tmp_path):
    # No simulator: the recorder still turns the pose stream into commands, and refuses to start.
    stream = Stream(ros_client)
    recorder = node_process("dac_ros", "demo_recorder", "--ros-args", "-p", f"output_dir:={tmp_path}",
                            "-p", "auto_start:=false")
    pane = pane_factory(*LONG_TAP)
    wait(ros_client, pane, lambda: "recorder up" in pane.screen(), "the recorder's services")
    pane.send("Space", "j")
    wait(ros_client, pane, lambda: any(c[1] > 0 for c in stream.commands), "a +y command")
    first = next(c for c in stream.commands if c[1] > 0)
    assert first[0] == 0.0 and first[2] == 0.0, first
    pane.send("r")
    wait(ros_client, pane, lambda: "start refused: the simulator's reset_episode service is not available"
         in pane.screen(), "the recorder's answer")
    pane.send("f")
    wait(ros_client, pane, lambda: "stop refused: no episode is being recorded" in pane.screen(), "the answer")
    assert recorder.alive(), recorder.log()
