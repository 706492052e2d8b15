"""Starting and stopping the project's nodes from a benchmark script."""
from __future__ import annotations

import signal
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def ros2run(package: str, executable: str, *args: str, log: Path) -> subprocess.Popen:
    """``tools/bin/ros2run package executable args...`` with its output in ``log``."""
    with open(log, "wb") as f:
        return subprocess.Popen([str(ROOT / "tools" / "bin" / "ros2run"), package, executable, *args],
                                stdout=f, stderr=subprocess.STDOUT)


def stop(proc: subprocess.Popen, timeout: float = 20.0) -> None:
    """SIGINT, then kill after ``timeout`` s."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
