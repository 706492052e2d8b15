"""Replay buffers: the policy's replay buffer and the (fixed) expert buffer.

Both hold wrapped transitions (:class:`~dac_ros.core.absorbing.Transitions`) in one
preallocated float32 tensor whose columns are ``[obs | action | next_obs | reward |
mask | weight]``; a batch is one row gather, and ``[obs | action]`` (the critic's and
the discriminator's input) is a view of it, not a copy.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from dac_ros.core.absorbing import Transitions


class Batch(NamedTuple):
    """A sampled minibatch of ``B`` transitions (views into one gathered tensor).

    Attributes:
        obs: ``(B, obs_dim)`` (wrapped, indicator last).
        act: ``(B, act_dim)``.
        obs_act: ``(B, obs_dim + act_dim)``, ``[obs, act]``.
        next_obs: ``(B, obs_dim)``.
        rewards, masks, weights: ``(B,)``.
    """

    obs: torch.Tensor
    act: torch.Tensor
    obs_act: torch.Tensor
    next_obs: torch.Tensor
    rewards: torch.Tensor
    masks: torch.Tensor
    weights: torch.Tensor

    def rows(self, start: int, stop: int) -> "Batch":
        """Rows ``start:stop`` of the batch (views, not copies)."""
        return Batch(*(t[start:stop] for t in self))


class TransitionBuffer:
    """A ring buffer of wrapped transitions with uniform sampling (with replacement).

    Args:
        obs_dim: wrapped observation size (indicator included).
        act_dim: action size.
        capacity: maximum number of transitions; the oldest are overwritten.
        generator: the source of randomness for :meth:`sample`.
        device: where :meth:`sample` puts its minibatches.
    """

    def __init__(self, obs_dim: int, act_dim: int, capacity: int, generator: torch.Generator,
                 device: torch.device | str = "cpu"):
        if capacity < 1:
            raise ValueError("capacity must be positive")
        self.obs_dim, self.act_dim, self.capacity = obs_dim, act_dim, int(capacity)
        self.width = 2 * obs_dim + act_dim + 3
        # torch.empty leaves the pages untouched: a large capacity costs memory only as it fills.
        self._data = torch.empty(self.capacity, self.width, dtype=torch.float32)
        self._size = 0
        self._next = 0
        self.generator = generator
        self.device = torch.device(device)   # where sampled minibatches go (the rows stay in host memory)

    def __len__(self) -> int:
        return self._size

    def add(self, transitions: Transitions) -> None:
        """Append ``N`` transitions (numpy arrays, see :class:`Transitions`)."""
        rows = np.concatenate([transitions.observations, transitions.actions, transitions.next_observations,
                               transitions.rewards[:, None], transitions.masks[:, None],
                               transitions.weights[:, None]], axis=1).astype(np.float32, copy=False)
        if rows.shape[1] != self.width:
            raise ValueError(f"transition width {rows.shape[1]} != buffer width {self.width}")
        rows_t = torch.from_numpy(rows)
        n = rows_t.shape[0]
        if n >= self.capacity:
            rows_t, n = rows_t[-self.capacity:], self.capacity
        first = min(n, self.capacity - self._next)
        self._data[self._next:self._next + first] = rows_t[:first]
        if first < n:
            self._data[: n - first] = rows_t[first:]
        self._next = (self._next + n) % self.capacity
        self._size = min(self._size + n, self.capacity)

    def _split(self, rows: torch.Tensor) -> Batch:
        o, a = self.obs_dim, self.act_dim
        return Batch(obs=rows[:, :o], act=rows[:, o:o + a], obs_act=rows[:, :o + a],
                     next_obs=rows[:, o + a:2 * o + a], rewards=rows[:, -3], masks=rows[:, -2],
                     weights=rows[:, -1])

    def sample(self, batch_size: int) -> Batch:
        """``batch_size`` transitions drawn uniformly with replacement."""
        return self.gather(self.sample_index(batch_size))

    def sample_index(self, batch_size: int) -> torch.Tensor:
        """The rows :meth:`sample` would gather: ``(batch_size,)`` indices drawn uniformly with replacement."""
        if self._size == 0:
            raise RuntimeError("cannot sample from an empty buffer")
        return torch.randint(self._size, (batch_size,), generator=self.generator)

    def gather(self, index: torch.Tensor) -> Batch:
        """The transitions at ``index`` (from :meth:`sample_index`), on the buffer's device."""
        return self._split(self._data.index_select(0, index).to(self.device))   # no copy on the CPU

    def all(self) -> Batch:
        """Every stored transition (in storage order)."""
        return self._split(self._data[: self._size])

    def state_dict(self) -> dict[str, torch.Tensor | int]:
        return {"data": self._data[: self._size].clone(), "next": self._next, "capacity": self.capacity}

    def load_state_dict(self, state: dict) -> None:
        data = state["data"]
        if data.shape[1] != self.width or data.shape[0] > self.capacity:
            raise ValueError(f"buffer state of shape {tuple(data.shape)} does not fit "
                             f"({self.capacity}, {self.width})")
        self._data[: data.shape[0]] = data
        self._size = int(data.shape[0])
        self._next = int(state["next"]) % self.capacity
