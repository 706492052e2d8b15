"""Transitions at the door: the checks every received step passes before it reaches a
buffer, a bag or physics, and the assembly of steps into episodes (ROS-free).

A step is ``(episode_id, step, observation, action, next_observation, terminated,
truncated)`` with its header frame; :class:`StepCheck` refuses one that must not be used
(its frame, sizes, values, the action's range, the observations' bounds), and
:class:`EpisodeAssembler` builds whole episodes from a stream of them (the learner's
live ``demonstrations`` topic), dropping an episode whose steps do not run 0, 1, 2, ...
Rejections are counted by reason, for the user to see.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dac_ros.settings import documented, non_empty

ACTION_BOUND = 1.0 + 1e-6
#: Float32 slack on the observation bounds (the simulator clips to them exactly).
BOUND_SLACK = 1e-5


class Rejected(ValueError):
    """A step that must not be used; ``reason`` is a short key for counting, the message says more."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


def as_vector(value: Any, size: int, what: str) -> np.ndarray:
    """``value`` as a float32 vector of ``size`` finite entries, else :class:`Rejected`."""
    array = np.asarray(value, dtype=np.float32).reshape(-1)
    if array.shape != (size,):
        raise Rejected("shape", f"{what} has {array.size} entries, expected {size}")
    if not np.all(np.isfinite(array)):
        raise Rejected("non_finite", f"{what} holds NaN or inf")
    return array


def check_continues(episode_id: int, step: int, obs: np.ndarray, running_id: int | None, next_step: int,
                    last_obs: np.ndarray | None) -> None:
    """A step is taken only if it continues the running episode exactly: its id, the next step number,
    starting from the last observation (``None``: not known yet). Raises :class:`Rejected` with reason
    ``episode_id``, ``step_order`` or ``discontinuous``."""
    if episode_id != running_id:
        raise Rejected("episode_id", f"a step of episode {episode_id}, which is not the running episode "
                                     f"({running_id})")
    if step != next_step:
        raise Rejected("step_order", f"step {step} of episode {episode_id}; expected {next_step}")
    if last_obs is not None and not np.array_equal(obs, last_obs):
        raise Rejected("discontinuous", f"step {step} of episode {episode_id} does not start from the last "
                                        "observation")


@dataclass(frozen=True)
class TransitionRules:
    """What every node that takes transitions (demo_recorder, dac_learner) asks of them beyond their
    sizes and values; its fields are node parameters."""

    frame_id: str = documented("world", "The simulators' world frame (kuka_sim's frame_id): transitions stamped "
                                        "with another header frame are refused.", non_empty)


@dataclass(frozen=True)
class StepCheck:
    """The door every received step passes (the recorder's, the learner's, the live demonstrations'):
    its frame, sizes, finiteness, the action within [-1, 1] and both observations within the
    observation layout's bounds (the simulator clips to them, so no real step leaves them).
    ``frame_id`` None or ``bounds`` None skips that check."""

    obs_dim: int
    act_dim: int
    frame_id: str | None = None
    bounds: tuple[np.ndarray, np.ndarray] | None = field(default=None, compare=False)

    @classmethod
    def for_task(cls, task: str | None, obs_dim: int, act_dim: int, frame_id: str | None) -> "StepCheck":
        """With the bounds of ``task``'s layout (or, if ``task`` is empty, of the task whose observations
        have ``obs_dim`` entries; none if no task has)."""
        from dac_kuka_sim.layout import TASKS, observation_layout

        layouts = [observation_layout(task)] if task else [observation_layout(t) for t in TASKS]
        matching = [layout for layout in layouts if layout.dim == obs_dim]
        bounds = matching[0].bounds() if matching else None
        return cls(obs_dim, act_dim, frame_id, bounds)

    def __call__(self, frame: str | None, obs: Any, action: Any, next_obs: Any,
                 reward: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The step's arrays as float32 vectors, or :class:`Rejected` saying what is wrong."""
        if self.frame_id is not None and frame != self.frame_id:
            raise Rejected("frame", f"header frame {frame!r} is not the simulators' {self.frame_id!r}")
        o = as_vector(obs, self.obs_dim, "observation")
        a = as_vector(action, self.act_dim, "action")
        n = as_vector(next_obs, self.obs_dim, "next observation")
        if np.any(np.abs(a) > ACTION_BOUND):
            raise Rejected("action_range", f"action {a.tolist()} is outside [-1, 1]")
        if not math.isfinite(reward):
            raise Rejected("non_finite", "reward is NaN or inf")
        for what, array in (("observation", o), ("next observation", n)):
            self.check_observation(array, what)
        return o, a, n

    def check_observation(self, array: np.ndarray, what: str = "observation") -> None:
        if self.bounds is None:
            return
        low, high = self.bounds
        outside = np.flatnonzero((array < low - BOUND_SLACK) | (array > high + BOUND_SLACK))
        if outside.size:
            k = int(outside[0])
            raise Rejected("out_of_bounds", f"{what} entry {k} = {array[k]:g} is outside the layout's bounds "
                                            f"[{low[k]:g}, {high[k]:g}]")


@dataclass
class EpisodeAssembler:
    """Collects steps per episode id into :class:`~dac_ros.core.episodes.Episode` objects."""

    check: StepCheck
    max_open: int = 64
    rejected: Counter = field(default_factory=Counter)
    _open: dict[int, list[tuple[np.ndarray, np.ndarray, np.ndarray, float]]] = field(default_factory=dict)

    def add(self, episode_id: int, step: int, obs: Any, action: Any, next_obs: Any, terminated: bool,
            truncated: bool, reward: float = 0.0, frame: str | None = None) -> Any:
        """Add one step; returns the finished Episode on its last step, else ``None``.
        Raises :class:`Rejected` (and counts it) for a bad step or one out of order."""
        from dac_ros.core.episodes import Episode

        try:
            o, a, n = self.check(frame, obs, action, next_obs, reward)
            steps = self._open.get(int(episode_id))
            expected = 0 if steps is None else len(steps)
            if int(step) != expected:
                self._open.pop(int(episode_id), None)
                raise Rejected("step_order", f"episode {episode_id}: step {step} arrived, expected {expected}; "
                                             "the episode is dropped")
        except Rejected as error:
            self.rejected[error.reason] += 1
            raise
        if steps is None:
            if len(self._open) >= self.max_open:  # forget the oldest unfinished episode
                self._open.pop(next(iter(self._open)))
            steps = self._open[int(episode_id)] = []
        steps.append((o, a, n, float(reward)))
        if not (terminated or truncated):
            return None
        del self._open[int(episode_id)]
        return Episode(observations=np.stack([s[0] for s in steps]), actions=np.stack([s[1] for s in steps]),
                       next_observations=np.stack([s[2] for s in steps]), terminated=bool(terminated),
                       truncated=not bool(terminated), rewards=np.array([s[3] for s in steps], np.float32))
