"""Scripted experts for both tasks, and demonstration collection.

An expert maps an observation to an action with :meth:`ScriptedExpert.act`; it
reads only the observation (through :mod:`dac_kuka_sim.layout`), so it can drive
the environment in-process or the ``kuka_sim`` node from its ``transition``
messages alike. ``noise`` is the standard deviation of Gaussian noise added to
every action component (in action units, before clipping to [-1, 1]), drawn
from the expert's own generator (``seed``).

* :class:`ReachExpert` moves the tool point in a straight line to
  :data:`REACH_HOVER` above the target block's centre at :data:`REACH_SPEED`
  (2 cm per step: two thirds of the default maximum, a demonstrator's pace that
  leaves the action room on both sides), which takes 8-11 control steps from
  the start pose.
* :class:`PushNextExpert` decides from the geometry at every step: if the
  tool is low, behind the block to push and on the line through the two
  blocks, it pushes along that line (steering back onto it); if it is above the
  spot behind the block, it descends; otherwise it rises to a safe height and
  travels there. A push that goes astray therefore restarts by itself.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .layout import PUSH_APPROACH_DISTANCE, PUSH_HEIGHT, PUSH_NEXT, REACH, approach_point, observation_layout

#: Reach: the expert aims this far above the target block's centre (inside the 5 cm success distance).
REACH_HOVER = 0.035
#: Reach: the expert's cruising speed, metres per control step, per axis (at most max_step).
REACH_SPEED = 0.02
#: PushNext: tool height above the block centres while travelling.
SAFE_HEIGHT = 0.075
#: PushNext: speed of the push, metres per control step.
PUSH_SPEED = 0.02


class ScriptedExpert:
    """Base class: ``act(obs) -> action``, optionally noisy."""

    task: str

    def __init__(self, max_step: float = 0.03, noise: float = 0.0, seed: int | None = None):
        if not (max_step > 0 and np.isfinite(max_step)):
            raise ValueError(f"max_step must be positive, got {max_step}")
        if not (noise >= 0 and np.isfinite(noise)):
            raise ValueError(f"noise must be >= 0, got {noise}")
        self.layout = observation_layout(self.task)
        self.max_step = float(max_step)
        self.noise = float(noise)
        self.rng = np.random.default_rng(seed)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The action for observation ``obs`` (``(dim,)``): float32 ``(3,)`` in [-1, 1]."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape != (self.layout.dim,):
            raise ValueError(f"{self.task} observations have shape ({self.layout.dim},), got {obs.shape}")
        action = self.clean_action(obs)
        if self.noise > 0:
            action = action + self.rng.normal(0.0, self.noise, size=3)
        return np.clip(action, -1.0, 1.0).astype(np.float32)

    def clean_action(self, obs: np.ndarray) -> np.ndarray:
        """The noise-free action (may be overridden per task)."""
        raise NotImplementedError

    def _block(self, obs: np.ndarray, index: int) -> np.ndarray:
        """Block ``index``'s centre relative to the tool point, metres."""
        return self.layout.metres(obs, f"block_{index}_pos")

    def _move(self, displacement: np.ndarray, limit: float = 1.0) -> np.ndarray:
        """The action that moves the tool by ``displacement`` metres, scaled down (keeping its
        direction) so that no component exceeds ``limit``."""
        action = np.asarray(displacement, dtype=np.float64) / self.max_step
        peak = np.abs(action).max()
        return action * (limit / peak) if peak > limit else action


class ReachExpert(ScriptedExpert):
    """Straight to just above the target block."""

    task = REACH

    def clean_action(self, obs: np.ndarray) -> np.ndarray:
        target = int(np.argmax(self.layout.get(obs, "target")))
        return self._move(self._block(obs, target) + np.array([0.0, 0.0, REACH_HOVER]),
                          limit=min(1.0, REACH_SPEED / self.max_step))


class PushNextExpert(ScriptedExpert):
    """Get behind the block, lower the tool, push it along the line to its partner."""

    task = PUSH_NEXT

    def clean_action(self, obs: np.ndarray) -> np.ndarray:
        push = self._block(obs, int(np.argmax(self.layout.get(obs, "push"))))
        partner = self._block(obs, int(np.argmax(self.layout.get(obs, "next_to"))))
        line = partner[:2] - push[:2]
        direction = line / max(np.linalg.norm(line), 1e-9)
        height = -push[2]                       # tool point above the block's centre
        tool_from_block = -push[:2]
        along = float(tool_from_block @ direction)
        lateral = tool_from_block - along * direction
        to_approach = approach_point(push, partner)[:2]   # to the spot behind the block (tool-relative)
        lowered = height < PUSH_HEIGHT + 0.008
        if lowered and np.linalg.norm(lateral) < 0.02 and -PUSH_APPROACH_DISTANCE - 0.02 < along < -0.04:
            xy = PUSH_SPEED * direction - 0.5 * lateral
            return self._move(np.array([xy[0], xy[1], PUSH_HEIGHT - height]))
        if np.linalg.norm(to_approach) < 0.01:
            return self._move(np.array([to_approach[0], to_approach[1], PUSH_HEIGHT - height]))
        if height < SAFE_HEIGHT - 0.01:
            return self._move(np.array([0.0, 0.0, SAFE_HEIGHT - height]))
        return self._move(np.array([to_approach[0], to_approach[1], SAFE_HEIGHT - height]))


def make_expert(task: str, max_step: float = 0.03, noise: float = 0.0, seed: int | None = None) -> ScriptedExpert:
    """The scripted expert of ``task`` (``"KukaReach-v0"`` or ``"KukaPushNext-v0"``)."""
    for cls in (ReachExpert, PushNextExpert):
        if cls.task == task:
            return cls(max_step=max_step, noise=noise, seed=seed)
    raise ValueError(f"no scripted expert for task {task!r}")


def episode_seeds(seed: int, count: int) -> list[int]:
    """``count`` environment seeds derived from ``seed`` (distinct streams for distinct seeds)."""
    return [int(s) for s in np.random.SeedSequence(seed).generate_state(count)]


def collect_demonstrations(task: str, num_episodes: int, noise: float = 0.0, seed: int = 0,
                           **env_kwargs: Any) -> list[dict[str, Any]]:
    """Run the scripted expert of ``task`` for ``num_episodes`` episodes; every episode is returned.

    Episode ``i`` is reset with ``seed=episode_seeds(seed, num_episodes)[i]`` (stored as ``seed``), so
    replaying its actions after ``env.reset(seed=...)`` reproduces its observations bit for bit.

    Args:
        task: ``"KukaReach-v0"`` or ``"KukaPushNext-v0"``.
        num_episodes: number of episodes to run.
        noise: the expert's action noise (standard deviation, action units).
        seed: seeds both the episodes' layouts and the expert's noise.
        env_kwargs: settings of :class:`dac_kuka_sim.env.KukaBlockEnv` (e.g. ``max_episode_steps``).
    Returns:
        One dict per episode: ``observations`` (T, obs_dim), ``actions`` (T, 3) (as applied),
        ``next_observations`` (T, obs_dim), ``rewards`` (T,), all float32; ``terminated`` (success,
        a true terminal state), ``truncated`` (time limit), ``success``, ``target`` (int), ``next_to``
        (int, -1 for Reach), ``seed`` (int).
    """
    from .env import KukaBlockEnv

    if num_episodes < 0:
        raise ValueError("num_episodes must be >= 0")
    env = KukaBlockEnv(task=task, **env_kwargs)
    try:
        expert = make_expert(task, max_step=env.max_step, noise=noise, seed=seed)
        episodes = []
        for episode_seed in episode_seeds(seed, num_episodes):
            obs, info = env.reset(seed=episode_seed)
            observations, actions, next_observations, rewards = [], [], [], []
            terminated = truncated = False
            while not (terminated or truncated):
                next_obs, reward, terminated, truncated, step_info = env.step(expert.act(obs))
                observations.append(obs)
                actions.append(step_info["applied_action"])
                next_observations.append(next_obs)
                rewards.append(reward)
                obs = next_obs
            episodes.append({
                "observations": np.array(observations, dtype=np.float32),
                "actions": np.array(actions, dtype=np.float32),
                "next_observations": np.array(next_observations, dtype=np.float32),
                "rewards": np.array(rewards, dtype=np.float32),
                "terminated": bool(terminated), "truncated": bool(truncated),
                "success": bool(step_info["success"]), "target": int(info["target"]),
                "next_to": int(info["next_to"]), "seed": episode_seed,
            })
        return episodes
    finally:
        env.close()
