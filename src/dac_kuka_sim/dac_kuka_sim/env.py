"""The gymnasium environment: Kuka-Reach and Kuka-PushNext.

Registered (on ``import dac_kuka_sim``) as ``dac_kuka_sim/KukaReach-v0`` and
``dac_kuka_sim/KukaPushNext-v0``; keyword arguments of ``gymnasium.make`` are
the fields of :class:`dac_kuka_sim.config.SimConfig` plus ``render_mode``,
except ``max_episode_steps``, which ``gymnasium.make`` keeps for itself (it adds
its TimeLimit wrapper on top, which truncates at the smaller of the two
limits); pass it to :class:`KukaBlockEnv` directly to change the
environment's own limit.

* Observation: see :mod:`dac_kuka_sim.layout` (42 entries for Reach, 54 for PushNext).
* Action: ``(dx, dy, dz)`` in [-1, 1]^3, float32; the tool point's target is its
  measured position plus ``action * max_step`` metres (3 cm by default), clipped
  to the workspace box; the tool is held pointing down.
* Reward: 1.0 on the step that succeeds, else 0.0 (sparse, for evaluation only).
* ``terminated``: the task succeeded (the only terminal state). ``truncated``:
  the time limit (``max_episode_steps``) was reached without success.
* ``info``: ``success`` (bool), ``target`` (int: the block to reach / to push),
  ``next_to`` (PushNext: the partner block, -1 for Reach), ``episode_step``;
  after ``step`` also ``applied_action`` (float32 (3,), the action after
  clipping) and ``tool_target`` (the commanded tool point, metres).
* ``reset(seed=..., options={"target": k, "next_to": j})``: -1 or absent draws
  at random.
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .config import SimConfig
from .layout import ACTION_DIM, REACH
from .scene import KukaScene, rot6
from .tasks import Goal, make_task


class KukaBlockEnv(gym.Env):
    """A Kuka IIWA, a table and three blocks; one of the two tasks."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, task: str = REACH, render_mode: str | None = None, **settings: Any):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array' (gui=True opens pybullet's GUI), "
                             f"got {render_mode!r}")
        self.config = SimConfig.from_kwargs(**settings)
        self.task_def = make_task(task, self.config)
        self.task: str = task
        self.layout = self.task_def.layout
        self.render_mode = render_mode
        self.max_step: float = float(self.config.max_step)
        self.control_hz: float = float(self.config.control_hz)
        self.substeps: int = int(self.config.substeps)
        self.max_episode_steps: int = self.config.episode_limit(task)
        self.metadata = dict(self.metadata, render_fps=self.control_hz)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32)
        low, high = self.layout.bounds()
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        self.scene = KukaScene(self.config)
        self._workspace_centre = 0.5 * (self.scene.workspace_low + self.scene.workspace_high)
        self._goal = Goal(-1)
        self._task_vector = np.zeros(0, np.float32)   # set by reset()
        self._tool_pos = np.zeros(3)
        self._block_pos = np.zeros((3, 3))
        self._obs = np.zeros(self.layout.dim, np.float32)
        self._steps = 0
        self._needs_reset = True

    # -- gymnasium API --------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        block_xy, block_yaw, self._goal = self.task_def.sample(self.np_random, options)
        self._task_vector = self.task_def.task_vector(self._goal)
        self.scene.reset(block_xy, block_yaw)
        self._steps = 0
        self._needs_reset = False
        obs = self._observe()
        return obs, self._info(self.task_def.success(self._goal, self._tool_pos, self._block_pos))

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        applied = self.clip_action(action)
        target = self.scene.move_tool(self._tool_pos, applied.astype(np.float64) * self.max_step, self.substeps)
        self._steps += 1
        obs = self._observe()
        success = self.task_def.success(self._goal, self._tool_pos, self._block_pos)
        truncated = not success and self._steps >= self.max_episode_steps
        info = self._info(success)
        info["applied_action"] = applied
        info["tool_target"] = target
        return obs, float(success), success, truncated, info

    def render(self) -> np.ndarray:
        """An RGB frame ``(render_height, render_width, 3)`` uint8 from the fixed camera."""
        return self.scene.render(self.config.render_width, self.config.render_height)

    def close(self) -> None:
        self.scene.close()

    # -- helpers --------------------------------------------------------------------------------
    @staticmethod
    def clip_action(action) -> np.ndarray:
        """The action as applied: float32 ``(3,)`` clipped to [-1, 1]; non-finite or misshapen -> ValueError."""
        array = np.asarray(action, dtype=np.float32)
        if array.shape != (3,):
            raise ValueError(f"action must have shape (3,), got {array.shape}")
        if not np.all(np.isfinite(array)):
            raise ValueError(f"action must be finite, got {array}")
        return np.clip(array, -1.0, 1.0)

    @property
    def task_name(self) -> str:
        """The task's name, e.g. ``"KukaReach-v0"`` (same as :attr:`task`)."""
        return self.task

    @property
    def goal(self) -> Goal:
        """The current episode's goal (target block, and partner block for PushNext)."""
        return self._goal

    @property
    def episode_step(self) -> int:
        return self._steps

    @property
    def observation(self) -> np.ndarray:
        """The latest observation (a copy)."""
        return self._obs.copy()

    @property
    def tool_position(self) -> np.ndarray:
        """The tool point's position, metres, world frame (a copy)."""
        return self._tool_pos.copy()

    @property
    def block_positions(self) -> np.ndarray:
        """``(3, 3)`` block centres, metres, world frame (a copy)."""
        return self._block_pos.copy()

    def _observe(self) -> np.ndarray:
        tool_pos, tool_quat = self.scene.tool_pose()
        block_pos, block_quat = self.scene.block_poses()
        self._tool_pos, self._block_pos = tool_pos, block_pos
        self._obs = self.layout.encode(tool_pos, rot6(tool_quat), block_pos, np.array([rot6(q) for q in block_quat]),
                                       self._workspace_centre, self._task_vector)
        return self._obs.copy()

    def _info(self, success: bool) -> dict[str, Any]:
        return {"success": bool(success), "target": self._goal.target, "next_to": self._goal.next_to,
                "episode_step": self._steps}
