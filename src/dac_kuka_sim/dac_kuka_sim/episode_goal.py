"""What an episode asks, in words and as a dac_msgs/EpisodeGoal (message packages only, no rclpy).

``kuka_sim`` publishes :func:`goal_message` at every reset on a latched topic, so a
person (the browser teleop's page, a log) and a late subscriber know the episode's
target without decoding the observation's one-hot entries.
"""
from __future__ import annotations

from dac_msgs.msg import EpisodeGoal

from .conversions import header
from .layout import BLOCK_COLOURS, PUSH_NEXT, REACH
from .tasks import Goal


def colour(block: int) -> str:
    """The colour name of block index ``block``; "" for -1 (no block)."""
    if block == -1:
        return ""
    if not 0 <= block < len(BLOCK_COLOURS):
        raise ValueError(f"block index {block} is not one of 0..{len(BLOCK_COLOURS) - 1}")
    return BLOCK_COLOURS[block]


def describe(task: str, goal: Goal) -> str:
    """The goal as a sentence: "reach the red block", "push the green block next to the blue one"."""
    if task == REACH:
        return f"reach the {colour(goal.target)} block"
    if task == PUSH_NEXT:
        return f"push the {colour(goal.target)} block next to the {colour(goal.next_to)} one"
    raise ValueError(f"unknown task {task!r}")


def goal_message(stamp: float, frame_id: str, episode_id: int, task: str, goal: Goal, seed: int) -> EpisodeGoal:
    """The dac_msgs/EpisodeGoal of one episode (``stamp``: simulated seconds of its reset)."""
    return EpisodeGoal(header=header(stamp, frame_id), episode_id=int(episode_id), task=task,
                       target=int(goal.target), target_colour=colour(goal.target),
                       next_to=int(goal.next_to), next_to_colour=colour(goal.next_to), seed=int(seed),
                       description=describe(task, goal))
