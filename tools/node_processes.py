"""Starting and stopping the project's nodes as processes: the one mechanism behind ``make demo``,
the benchmark scripts and the tests (``test/ros_harness.py``)."""
from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ROS2RUN = ROOT / "tools" / "bin" / "ros2run"


def ros2run(package: str, executable: str, *args: str, log: Path, new_session: bool = False,
            env: dict[str, str] | None = None, terminal: int | None = None) -> subprocess.Popen:
    """``tools/bin/ros2run package executable args...`` with its output (unbuffered) in ``log``.

    ``new_session``: detach the node from the terminal's process group, so that a Ctrl-C
    reaches only the caller, which then stops the node itself (:func:`stop`). ``env``:
    variables set on top of this process's environment. ``terminal``: a pseudo-terminal's
    file descriptor for the node's stdin and stdout (a terminal program such as
    ``keyboard_teleop``); its stderr still goes to ``log``.
    """
    full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
    with open(log, "wb") as f:
        return subprocess.Popen([str(ROS2RUN), package, executable, *args],
                                stdin=subprocess.DEVNULL if terminal is None else terminal,
                                stdout=f if terminal is None else terminal,
                                stderr=subprocess.STDOUT if terminal is None else f,
                                start_new_session=new_session, env=full_env)


def stop(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 20.0) -> int:
    """Send ``sig`` (SIGINT by default), then SIGKILL after ``timeout`` s; returns the exit status."""
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode
