"""Workspace-wide test configuration.

Every test session gets its own ROS_DOMAIN_ID, with discovery kept on this
machine, so that concurrent runs (and leftover processes) never hear each
other. Fixtures for processes and in-test ROS clients live in ros_harness.py.
"""
from __future__ import annotations

import os
import random

import pytest

from ros_harness import RosClient, NodeProcess, start_node  # noqa: F401  (re-exported for tests)


def pytest_configure(config: pytest.Config) -> None:
    if "DAC_TEST_DOMAIN_ID" not in os.environ:
        os.environ["DAC_TEST_DOMAIN_ID"] = str(random.SystemRandom().randint(10, 100))
    os.environ["ROS_DOMAIN_ID"] = os.environ["DAC_TEST_DOMAIN_ID"]
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "0")
    # Torch on one thread, here and in the processes tests start: the networks are small, and on
    # a shared 2-core machine a second OpenMP thread waiting for a busy core slows every op a
    # hundredfold.
    os.environ["OMP_NUM_THREADS"] = "1"


@pytest.fixture(autouse=True, scope="session")
def _one_torch_thread():
    import torch

    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture
def ros_client():
    """An rclpy node in a private context, with helpers to wait on the ROS graph."""
    client = RosClient()
    try:
        yield client
    finally:
        client.close()


@pytest.fixture
def node_process(tmp_path):
    """Factory: ``node_process(package, executable, *args)`` starts a node via ros2run.

    Every process still running at teardown is stopped with SIGINT (then killed).
    """
    started: list[NodeProcess] = []

    def factory(package: str, executable: str, *args: str, **kwargs) -> NodeProcess:
        proc = start_node(package, executable, *args, log_dir=tmp_path, **kwargs)
        started.append(proc)
        return proc

    yield factory
    for proc in started:
        proc.stop()
