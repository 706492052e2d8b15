"""Starting and stopping the project's nodes as processes (``make demo``, benchmark scripts)."""
from __future__ import annotations

import signal
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def ros2run(package: str, executable: str, *args: str, log: Path, new_session: bool = False) -> subprocess.Popen:
    """``tools/bin/ros2run package executable args...`` with its output in ``log``.

    ``new_session``: detach the node from the terminal's process group, so that a Ctrl-C
    reaches only the caller, which then stops the node itself (:func:`stop`).
    """
    with open(log, "wb") as f:
        return subprocess.Popen([str(ROOT / "tools" / "bin" / "ros2run"), package, executable, *args],
                                stdout=f, stderr=subprocess.STDOUT, start_new_session=new_session)


def stop(proc: subprocess.Popen, timeout: float = 20.0) -> int:
    """SIGINT, then SIGKILL after ``timeout`` s; returns the exit status."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode
