"""Absorbing states (DAC section 4.2): the indicator dimension, the masks, the wrapping.

Every observation gets one extra trailing indicator dimension, 0 for ordinary
states. The absorbing state ``s_a`` is all zeros with the indicator set to 1.
Each transition carries a mask:

* :data:`NOT_DONE` (1): an ordinary step, including the last step of an episode
  cut by a time limit (a time limit is not a terminal state; it bootstraps);
* :data:`DONE` (0): the step into a true terminal state. With absorbing states
  on, its next observation is replaced by ``s_a``; with them off, its target does
  not bootstrap (the classic ``1 - done``);
* :data:`ABSORBING` (-1): the extra transition ``(s_a, 0, s_a)`` appended after a
  true termination, only when absorbing states are on.

The same layout (indicator column included) is used with absorbing states off,
so that networks and buffers have one shape for every variant; the indicator is
then always 0.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from dac_ros.core.episodes import Episode

NOT_DONE = 1.0
DONE = 0.0
ABSORBING = -1.0


class Transitions(NamedTuple):
    """A stack of ``N`` wrapped transitions (numpy, float32).

    Attributes:
        observations: ``(N, obs_dim + 1)``, indicator last.
        actions: ``(N, act_dim)``; zeros on absorbing rows.
        next_observations: ``(N, obs_dim + 1)``.
        rewards: ``(N,)`` environment rewards (0 on absorbing rows; unused by imitation).
        masks: ``(N,)`` in {1, 0, -1}, see the module docstring.
        weights: ``(N,)`` sample weights for the discriminator loss (1 unless subsampled or weighted).
    """

    observations: np.ndarray
    actions: np.ndarray
    next_observations: np.ndarray
    rewards: np.ndarray
    masks: np.ndarray
    weights: np.ndarray

    @property
    def size(self) -> int:
        """The number of transitions ``N`` (``len()`` of a NamedTuple counts its fields)."""
        return int(self.masks.shape[0])

    def select(self, index: np.ndarray) -> "Transitions":
        """Rows ``index`` (indices or a boolean mask) of every field."""
        return Transitions(*(field[index] for field in self))

    @staticmethod
    def concatenate(parts: list["Transitions"]) -> "Transitions":
        return Transitions(*(np.concatenate(fields, axis=0) for fields in zip(*parts)))


def add_indicator(obs: np.ndarray) -> np.ndarray:
    """Append a zero indicator: ``(..., obs_dim)`` -> ``(..., obs_dim + 1)`` float32."""
    obs = np.asarray(obs, dtype=np.float32)
    return np.concatenate([obs, np.zeros(obs.shape[:-1] + (1,), dtype=np.float32)], axis=-1)


def absorbing_state(obs_dim: int) -> np.ndarray:
    """The absorbing state ``s_a``: ``(obs_dim + 1,)`` zeros with the indicator 1."""
    state = np.zeros(obs_dim + 1, dtype=np.float32)
    state[-1] = 1.0
    return state


def is_absorbing(obs: np.ndarray) -> np.ndarray:
    """``(..., obs_dim + 1)`` -> ``(...,)`` bool: the indicator is set."""
    return np.asarray(obs)[..., -1] > 0.5


def wrap_arrays(observations: np.ndarray, actions: np.ndarray, next_observations: np.ndarray,
                rewards: np.ndarray | None, terminated: bool, absorbing: bool) -> Transitions:
    """Wrap ``T`` consecutive steps whose last one may be a true termination.

    Args:
        observations, next_observations: ``(T, obs_dim)``.
        actions: ``(T, act_dim)``.
        rewards: ``(T,)`` or ``None`` (zeros).
        terminated: the last step entered a true terminal state.
        absorbing: add absorbing states (DAC) or use the classic done mask.
    Returns:
        ``T`` transitions, or ``T + 1`` when ``terminated and absorbing``.
    """
    obs = add_indicator(observations)
    nxt = add_indicator(next_observations)
    act = np.asarray(actions, dtype=np.float32)
    steps = obs.shape[0]
    rew = np.zeros(steps, np.float32) if rewards is None else np.asarray(rewards, np.float32).reshape(steps)
    masks = np.full(steps, NOT_DONE, dtype=np.float32)
    if terminated:
        masks[-1] = DONE
    wrapped = Transitions(obs, act, nxt, rew, masks, np.ones(steps, dtype=np.float32))
    if not (terminated and absorbing):
        return wrapped
    s_a = absorbing_state(obs.shape[1] - 1)
    nxt[-1] = s_a
    extra = Transitions(s_a[None], np.zeros((1, act.shape[1]), np.float32), s_a[None].copy(),
                        np.zeros(1, np.float32), np.full(1, ABSORBING, np.float32), np.ones(1, np.float32))
    return Transitions.concatenate([wrapped, extra])


def wrap_episode(episode: Episode, absorbing: bool = True) -> Transitions:
    """WrapForAbsorbingStates of the paper's algorithm box for one episode.

    A truncated (time-limited) episode gets no absorbing transition and keeps
    mask 1 on its last step.
    """
    return wrap_arrays(episode.observations, episode.actions, episode.next_observations,
                       episode.rewards, episode.terminated, absorbing)


def subsample(transitions: Transitions, rate: int, offset: int) -> Transitions:
    """Keep every ``rate``-th ordinary transition starting at ``offset``, and every
    absorbing transition, the latter weighted by ``1 / rate``.

    Args:
        transitions: one wrapped episode.
        rate: the stride ``N`` (1 keeps everything).
        offset: index of the first kept ordinary transition, in ``[0, rate)``.
    """
    if rate < 1 or not 0 <= offset < rate:
        raise ValueError(f"need rate >= 1 and 0 <= offset < rate, got rate={rate}, offset={offset}")
    absorbing_rows = transitions.masks == ABSORBING
    ordinary = np.flatnonzero(~absorbing_rows)
    keep = np.zeros(transitions.size, dtype=bool)
    keep[ordinary[offset::rate]] = True
    keep |= absorbing_rows
    return scale_absorbing_weights(transitions.select(keep), 1.0 / rate)


def scale_absorbing_weights(transitions: Transitions, factor: float) -> Transitions:
    """The transitions with the weights of their absorbing rows multiplied by ``factor``."""
    if factor == 1.0:
        return transitions
    weights = transitions.weights.copy()
    weights[transitions.masks == ABSORBING] *= factor
    return transitions._replace(weights=weights)


#: An action whose every component is at most this in magnitude is idle (a zero displacement).
IDLE_ACTION = 1e-6


def drop_idle(transitions: Transitions, threshold: float = IDLE_ACTION) -> Transitions:
    """Remove the ordinary idle transitions (every action component at most ``threshold`` in
    magnitude, mask 1) of one wrapped episode.

    Teleoperated demonstrations hold many: the operator's reaction time, pauses,
    re-clutching (about half the steps of the synthetic operator's Kuka-Reach
    episodes). Kept, they teach the discriminator that standing still is expert
    behaviour. Each transition ``(s, a, s')`` is a valid sample on its own, so
    removing some leaves the rest valid; the step into a terminal state and the
    absorbing transition are always kept.
    """
    idle = (np.abs(transitions.actions).max(axis=1) <= threshold) & (transitions.masks == NOT_DONE)
    return transitions.select(~idle) if idle.any() and not idle.all() else transitions


def expert_transitions(episodes: list[Episode], absorbing: bool = True, subsampling: int = 1,
                       rng: np.random.Generator | None = None, keep_idle: bool = False,
                       absorbing_weight: float = 1.0, idle_action: float = IDLE_ACTION) -> Transitions:
    """Wrap and subsample expert episodes, a fresh random offset per episode.

    Idle transitions (no action component above ``idle_action``) are dropped first (see
    :func:`drop_idle`) unless ``keep_idle``; the
    absorbing transitions' weights are multiplied by ``absorbing_weight``. Raises ``ValueError``
    when no transition is left (a subsampling stride longer than every episode and no absorbing one).
    """
    if not episodes:
        raise ValueError("no expert episodes")
    rng = np.random.default_rng(0) if rng is None else rng
    parts = []
    for episode in episodes:
        wrapped = wrap_episode(episode, absorbing)
        if not keep_idle:
            wrapped = drop_idle(wrapped, idle_action)
        offset = int(rng.integers(subsampling)) if subsampling > 1 else 0
        parts.append(subsample(wrapped, subsampling, offset))
    data = Transitions.concatenate(parts)
    if data.size == 0:
        steps = sum(len(e) for e in episodes)
        raise ValueError(f"no demonstration step is left of {len(episodes)} episodes ({steps} steps): subsampling "
                         f"{subsampling} kept none; use a smaller subsampling or more demonstrations")
    return scale_absorbing_weights(data, absorbing_weight)
