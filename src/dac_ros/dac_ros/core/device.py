"""Where an agent's networks and updates run: the ``device`` setting, resolved once.

Every random draw (initial weights, minibatch indices, noise) comes from the agent's CPU
generator and is then moved to the device, so a seed gives the same draws on every device;
the buffers stay in host memory and each minibatch is copied over. Checkpoints hold CPU
tensors, so one written on a GPU loads on a machine without one.
"""
from __future__ import annotations

import os
import re
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import torch

DEVICE_NAMES = r"cpu|auto|cuda(:\d+)?"   # checked without importing torch (settings are plain Python)


THREADS_HELP = "torch CPU threads; 0: one per core"


def cpu_threads(setting: int) -> int:
    """The torch CPU threads a ``threads`` setting asks for (``THREADS_HELP``)."""
    return setting or os.cpu_count() or 1


def device_name(value: Any) -> str | None:
    """The settings check of a ``device`` value (``None`` when valid)."""
    return None if isinstance(value, str) and re.fullmatch(DEVICE_NAMES, value) else \
        "must be cpu, cuda, cuda:N or auto"


def resolve_device(name: str) -> torch.device:
    """``cpu``, ``cuda``, ``cuda:N`` or ``auto`` (CUDA where this machine has it, else the CPU) as a
    torch device; a ValueError that says what to change when this machine has no such device."""
    import torch

    problem = device_name(name)
    if problem:
        raise ValueError(f"device {name!r} {problem}")
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    device = torch.device(name)
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"device {name!r}: this machine has no CUDA device for torch {torch.__version__} "
                             "(use cpu, or auto to take CUDA only where there is one)")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise ValueError(f"device {name!r}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    return device


def to_cpu(state: Any) -> Any:
    """A copy of a (nested) state dict with every tensor in host memory (for checkpoints)."""
    import torch

    if isinstance(state, torch.Tensor):
        return state.cpu()   # no copy for a tensor already in host memory
    if isinstance(state, dict):
        return {k: to_cpu(v) for k, v in state.items()}
    if isinstance(state, (list, tuple)):
        return type(state)(to_cpu(v) for v in state)
    return state
