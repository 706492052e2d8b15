"""A tiny goal-reaching task with a scripted expert, for tests and quick checks of the loop.

``PointReach`` follows the gymnasium API (``reset(seed=...)``, ``step``) without
depending on gymnasium: a point in the plane moves by ``step_size * action`` per
step towards a random goal; the episode terminates on reaching it and is
truncated at ``max_steps``. The observation is ``[position, goal - position]``
(``(4,)``), the reward 1 on success and 0 otherwise, ``info["success"]`` as in the
Kuka tasks.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from dac_ros.core.episodes import Episode


class PointReach:
    """Reach a goal in ``[-1, 1]^2``; actions in ``[-1, 1]^2``."""

    obs_dim = 4
    act_dim = 2

    def __init__(self, max_steps: int = 30, step_size: float = 0.1, tolerance: float = 0.1):
        self.max_steps, self.step_size, self.tolerance = max_steps, step_size, tolerance
        self._rng = np.random.default_rng(0)
        self.pos = np.zeros(2)
        self.goal = np.zeros(2)
        self.t = 0

    def _obs(self) -> np.ndarray:
        return np.concatenate([self.pos, self.goal - self.pos]).astype(np.float32)

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.pos = self._rng.uniform(-1.0, 1.0, 2)
        self.goal = self._rng.uniform(-1.0, 1.0, 2)
        while np.linalg.norm(self.goal - self.pos) < 3 * self.tolerance:
            self.goal = self._rng.uniform(-1.0, 1.0, 2)
        self.t = 0
        return self._obs(), {"success": False}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.pos = np.clip(self.pos + self.step_size * np.clip(action, -1.0, 1.0), -1.2, 1.2)
        self.t += 1
        success = bool(np.linalg.norm(self.goal - self.pos) < self.tolerance)
        truncated = not success and self.t >= self.max_steps
        return self._obs(), float(success), success, truncated, {"success": success}

    def close(self) -> None:
        pass


def point_reach_demonstrations(num_episodes: int, noise: float = 0.1, seed: int = 0,
                               **env_kwargs: Any) -> list[Episode]:
    """Episodes of a scripted expert (head straight for the goal, Gaussian action noise)."""
    env = PointReach(**env_kwargs)
    rng = np.random.default_rng([seed, 7])
    episodes = []
    for k in range(num_episodes):
        obs, _ = env.reset(seed=seed * 1000 + k)
        rows: dict[str, list] = {"observations": [], "actions": [], "next_observations": [], "rewards": []}
        done = terminated = False
        while not done:
            direction = obs[2:] / env.step_size
            action = np.clip(direction + rng.normal(0.0, noise, 2), -1.0, 1.0).astype(np.float32)
            next_obs, reward, terminated, truncated, _ = env.step(action)
            for key, value in zip(rows, (obs, action, next_obs, reward)):
                rows[key].append(value)
            obs, done = next_obs, terminated or truncated
        episodes.append(Episode(np.array(rows["observations"]), np.array(rows["actions"]),
                                np.array(rows["next_observations"]), terminated=terminated,
                                truncated=not terminated, rewards=np.array(rows["rewards"])))
    return episodes
