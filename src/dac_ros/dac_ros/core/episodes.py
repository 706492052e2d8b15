"""Episodes: the one representation of demonstrations and rollouts that enters the core.

Whatever their source (scripted experts, recorded bags, a live environment), data
reaches the learner as :class:`Episode` objects. An episode keeps ``terminated``
(the last step reached a true terminal state) and ``truncated`` (it was cut by a
time limit or an operator) apart; DAC's absorbing-state masks are derived from
them inside the core (:mod:`dac_ros.core.absorbing`), never stored here.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np


def _as_float_matrix(name: str, value: Any) -> np.ndarray:
    array = np.asarray(value, dtype=np.float32)
    if array.ndim == 1:  # a single scalar feature per step
        array = array[:, None]
    if array.ndim != 2:
        raise ValueError(f"{name} must have shape (T, dim), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains non-finite values")
    return array


@dataclass(frozen=True)
class Episode:
    """One trajectory of ``T >= 1`` steps.

    Attributes:
        observations: ``(T, obs_dim)`` float32, the state before each action.
        actions: ``(T, act_dim)`` float32, the action taken.
        next_observations: ``(T, obs_dim)`` float32, the state after each action.
        terminated: the last step ended in a true terminal state (task solved or failed).
        truncated: the episode was cut short (time limit, operator) without terminating.
        rewards: ``(T,)`` float32 environment rewards, or ``None`` when unknown (e.g. human demos).
        metadata: free-form scalars about the episode (``success``, ``seed``, ...).
    """

    observations: np.ndarray
    actions: np.ndarray
    next_observations: np.ndarray
    terminated: bool
    truncated: bool = False
    rewards: np.ndarray | None = None
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        obs = _as_float_matrix("observations", self.observations)
        act = _as_float_matrix("actions", self.actions)
        nxt = _as_float_matrix("next_observations", self.next_observations)
        if len(obs) == 0:
            raise ValueError("an episode needs at least one step")
        if act.shape[0] != obs.shape[0] or nxt.shape != obs.shape:
            raise ValueError(f"inconsistent shapes: observations {obs.shape}, actions {act.shape}, "
                             f"next_observations {nxt.shape}")
        rewards = None
        if self.rewards is not None:
            rewards = np.asarray(self.rewards, dtype=np.float32).reshape(-1)
            if rewards.shape != (len(obs),):
                raise ValueError(f"rewards must have shape ({len(obs)},), got {rewards.shape}")
        for name, array in (("observations", obs), ("actions", act), ("next_observations", nxt)):
            array.setflags(write=False)
            object.__setattr__(self, name, array)
        if rewards is not None:
            rewards.setflags(write=False)
        object.__setattr__(self, "rewards", rewards)
        object.__setattr__(self, "terminated", bool(self.terminated))
        object.__setattr__(self, "truncated", bool(self.truncated))
        object.__setattr__(self, "metadata", dict(self.metadata))

    def __len__(self) -> int:
        return int(self.observations.shape[0])

    @property
    def obs_dim(self) -> int:
        return int(self.observations.shape[1])

    @property
    def act_dim(self) -> int:
        return int(self.actions.shape[1])

    @property
    def episode_return(self) -> float | None:
        """Undiscounted sum of rewards, or ``None`` when rewards are unknown."""
        return None if self.rewards is None else float(self.rewards.sum())

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Episode":
        """Build from a mapping with keys ``observations``, ``actions``, ``next_observations``,
        ``terminated`` and optionally ``truncated``, ``rewards``; every other scalar key
        (``success``, ``target``, ``seed``, ...) goes to :attr:`metadata`."""
        known = {"observations", "actions", "next_observations", "terminated", "truncated", "rewards"}
        missing = {"observations", "actions", "next_observations", "terminated"} - set(d)
        if missing:
            raise KeyError(f"episode dict lacks {sorted(missing)}")
        metadata = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in d.items()
                    if k not in known and np.ndim(v) == 0}
        return cls(observations=d["observations"], actions=d["actions"],
                   next_observations=d["next_observations"], terminated=bool(d["terminated"]),
                   truncated=bool(d.get("truncated", False)), rewards=d.get("rewards"), metadata=metadata)
