"""Helpers for tests that start ROS 2 processes and talk to them over DDS."""
from __future__ import annotations

import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
import node_processes  # noqa: E402  (the one way nodes are started and stopped)

ROS2RUN = node_processes.ROS2RUN


class NodeProcess:
    """A node started in its own process (tools/node_processes.py); output goes to a log file."""

    def __init__(self, popen: subprocess.Popen, log_path: Path, name: str):
        self.popen = popen
        self.log_path = log_path
        self.name = name

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def alive(self) -> bool:
        return self.popen.poll() is None

    def stop(self, sig: int = signal.SIGINT, timeout: float = 15.0) -> int:
        """Send ``sig`` and wait; kill after ``timeout`` s. Returns the exit code."""
        return node_processes.stop(self.popen, sig, timeout)

    def wait_exit(self, timeout: float) -> int:
        """Wait for the process to end on its own (asserting it does within ``timeout`` s); its exit code."""
        deadline = time.monotonic() + timeout
        while self.alive() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not self.alive(), f"{self.name} still running after {timeout} s:\n{self.log()[-4000:]}"
        return self.popen.returncode


def wait_for(predicate: Callable[[], bool], timeout: float, procs, what: str) -> None:
    """Wait until ``predicate()`` holds, asserting every process in ``procs`` stays alive meanwhile."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        for proc in procs:
            assert proc.alive(), f"{proc.name} died while waiting for {what}:\n{proc.log()[-3000:]}"
        time.sleep(0.1)
    logs = "\n\n".join(f"--- {p.name}\n{p.log()[-3000:]}" for p in procs)
    raise AssertionError(f"timed out waiting for {what}\n{logs}")


def start_node(package: str, executable: str, *args: str, log_dir: Path,
               env: dict[str, str] | None = None) -> NodeProcess:
    """Start ``ros2run package executable args...`` with the test's ROS environment."""
    log_path = Path(log_dir) / f"{package}.{executable}.{uuid.uuid4().hex[:6]}.log"
    popen = node_processes.ros2run(package, executable, *args, log=log_path, env=env)
    return NodeProcess(popen, log_path, f"{package}/{executable}")


class RosClient:
    """An rclpy node in a private context for use inside a test."""

    def __init__(self, name: str | None = None):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name or f"test_client_{uuid.uuid4().hex[:8]}", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate: Callable[[], bool], timeout: float = 20.0, step: float = 0.02) -> bool:
        """Spin until ``predicate()`` holds or ``timeout`` s pass. Returns the predicate's last value."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=step)
        return predicate()

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def wait_for_service(self, client, timeout: float = 20.0) -> bool:
        ready = self.spin_until(lambda: client.service_is_ready(), timeout)
        if ready:
            # The server can see the request topic before it has matched our response reader;
            # a moment of spinning lets discovery finish so the first response is not lost.
            self.spin_for(0.3)
        return ready

    def call(self, client, request, timeout: float = 20.0, attempts: int = 3):
        """Call a service and spin until the response arrives; raises TimeoutError.

        A response lost to a discovery race is re-requested: ``attempts`` tries share
        ``timeout``. Only for services where a repeated request is harmless.
        """
        for _ in range(attempts):
            future = client.call_async(request)
            if self.spin_until(future.done, timeout / attempts):
                return future.result()
            client.remove_pending_request(future)
        raise TimeoutError(f"no response from {client.srv_name} within {timeout} s ({attempts} attempts)")

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()
