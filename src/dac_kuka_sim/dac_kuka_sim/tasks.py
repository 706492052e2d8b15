"""The two tasks: how an episode's blocks and goal are drawn, and when it succeeds.

Kuka-Reach: bring the tool point within ``reach_distance`` (5 cm) of the target
block's centre. Kuka-PushNext: push block ``push`` along the table until its
centre is within ``adjacency_distance`` (8 cm, horizontally) of block
``next_to``'s, with every block still resting on the table (none knocked off,
stacked or lifted). Both tasks draw three block positions uniformly from the
spawn region, at least ``min_block_separation`` apart, with a random yaw;
PushNext additionally keeps only layouts in which the push can be done: the
pair is at least ``push_start_distance`` apart, the spot behind the block to
push (where the tool starts pushing) lies inside the workspace box and the
third block stands clear of the push's path.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .config import SimConfig
from .layout import NUM_BLOCKS, PUSH_APPROACH_DISTANCE, PUSH_NEXT, REACH, observation_layout, one_hot
from .scene import BLOCK_HALF_SIZE, TABLE_HALF_EXTENTS, TABLE_POSITION

#: PushNext: the third block must be at least this far from the path the pushed block and the tool sweep.
PATH_CLEARANCE = 0.09
#: A block rests on the table while its centre is within this of BLOCK_HALF_SIZE above it.
ON_TABLE_TOLERANCE = 0.01
_MAX_LAYOUT_TRIES = 10_000


@dataclass(frozen=True)
class Goal:
    """What an episode asks for: the target block (Reach) or the block to push and its partner."""

    target: int
    next_to: int = -1


def _option_index(options: Mapping[str, Any] | None, key: str) -> int:
    value = -1 if options is None else options.get(key, -1)
    if value is None:
        return -1
    if isinstance(value, (bool, np.bool_)) or int(value) != value or not -1 <= int(value) < NUM_BLOCKS:
        raise ValueError(f"options[{key!r}] must be -1 (random) or a block index 0..{NUM_BLOCKS - 1}, got {value!r}")
    return int(value)


def blocks_on_table(block_pos: np.ndarray) -> bool:
    """Whether every block rests on the table top (not fallen off, not on another block)."""
    dx = np.abs(block_pos[:, 0] - TABLE_POSITION[0]) <= TABLE_HALF_EXTENTS[0]
    dy = np.abs(block_pos[:, 1] - TABLE_POSITION[1]) <= TABLE_HALF_EXTENTS[1]
    dz = np.abs(block_pos[:, 2] - BLOCK_HALF_SIZE) <= ON_TABLE_TOLERANCE
    return bool(np.all(dx & dy & dz))


def _segment_distance(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = np.clip(np.dot(point - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(point - (a + t * ab)))


class Task:
    """Base class: a task's name, observation layout, episode sampling and success test."""

    name: str

    def __init__(self, config: SimConfig):
        self.config = config
        self.layout = observation_layout(self.name)

    def sample(self, rng: np.random.Generator,
               options: Mapping[str, Any] | None) -> tuple[np.ndarray, np.ndarray, Goal]:
        """Draw ``(block_xy (NUM_BLOCKS, 2), block_yaw (NUM_BLOCKS,), goal)`` for a new episode."""
        raise NotImplementedError

    def task_vector(self, goal: Goal) -> np.ndarray:
        raise NotImplementedError

    def success(self, goal: Goal, tool_pos: np.ndarray, block_pos: np.ndarray) -> bool:
        raise NotImplementedError

    def _draw_blocks(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        low, high = np.array(self.config.spawn_low), np.array(self.config.spawn_high)
        sep2 = self.config.min_block_separation ** 2
        for _ in range(_MAX_LAYOUT_TRIES):
            xy = rng.uniform(low, high, size=(NUM_BLOCKS, 2))
            d2 = ((xy[:, None, :] - xy[None, :, :]) ** 2).sum(-1)
            if np.all(d2[np.triu_indices(NUM_BLOCKS, 1)] >= sep2):
                return xy, rng.uniform(-np.pi / 4, np.pi / 4, size=NUM_BLOCKS)
        raise RuntimeError("could not place the blocks: the spawn region is too small for min_block_separation")


class Reach(Task):
    name = REACH

    def sample(self, rng, options):
        target = _option_index(options, "target")
        xy, yaw = self._draw_blocks(rng)
        if target < 0:
            target = int(rng.integers(NUM_BLOCKS))
        return xy, yaw, Goal(target)

    def task_vector(self, goal):
        return one_hot(goal.target)

    def success(self, goal, tool_pos, block_pos):
        return bool(np.linalg.norm(block_pos[goal.target] - tool_pos) < self.config.reach_distance)


class PushNext(Task):
    name = PUSH_NEXT

    def sample(self, rng, options):
        push = _option_index(options, "target")
        next_to = _option_index(options, "next_to")
        if push >= 0 and push == next_to:
            raise ValueError("options 'target' and 'next_to' must name different blocks")
        if push < 0:
            push = int(rng.choice([i for i in range(NUM_BLOCKS) if i != next_to]))
        if next_to < 0:
            next_to = int(rng.choice([i for i in range(NUM_BLOCKS) if i != push]))
        for _ in range(_MAX_LAYOUT_TRIES):
            xy, yaw = self._draw_blocks(rng)
            if self.feasible(xy, push, next_to):
                return xy, yaw, Goal(push, next_to)
        raise RuntimeError("could not draw a feasible PushNext layout")

    def feasible(self, xy: np.ndarray, push: int, next_to: int) -> bool:
        """Whether ``push`` can be pushed straight next to ``next_to`` without touching the third block."""
        offset = xy[next_to] - xy[push]
        distance = float(np.linalg.norm(offset))
        if distance < self.config.push_start_distance:
            return False
        direction = offset / distance
        approach = xy[push] - PUSH_APPROACH_DISTANCE * direction
        low, high = np.array(self.config.workspace_low[:2]), np.array(self.config.workspace_high[:2])
        if np.any(approach < low + 0.01) or np.any(approach > high - 0.01):
            return False
        third = 3 - push - next_to
        return _segment_distance(xy[third], approach, xy[next_to]) >= PATH_CLEARANCE

    def task_vector(self, goal):
        return np.concatenate([one_hot(goal.target), one_hot(goal.next_to)])

    def success(self, goal, tool_pos, block_pos):
        gap = np.linalg.norm(block_pos[goal.target, :2] - block_pos[goal.next_to, :2])
        return bool(gap < self.config.adjacency_distance and blocks_on_table(block_pos))


def make_task(name: str, config: SimConfig) -> Task:
    for cls in (Reach, PushNext):
        if cls.name == name:
            return cls(config)
    raise ValueError(f"unknown task {name!r}; expected {REACH!r} or {PUSH_NEXT!r}")
