"""Core tests run torch on one thread: the networks are small, and on a shared machine a
second OpenMP thread that must wait for a busy core slows every operation a hundredfold."""
import pytest
import torch


@pytest.fixture(autouse=True, scope="session")
def _one_torch_thread():
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)
