"""The episode goal: the sentence for each task, and kuka_sim's latched episode_goal topic (a real process)."""
from __future__ import annotations

import numpy as np
import pytest

from dac_kuka_sim.env import KukaBlockEnv
from dac_kuka_sim.episode_goal import describe, goal_message
from dac_kuka_sim.tasks import Goal


def test_the_goal_in_words_names_the_blocks_by_colour():
    assert describe("KukaReach-v0", Goal(0)) == "reach the red block"
    assert describe("KukaPushNext-v0", Goal(1, 2)) == "push the green block next to the blue one"
    msg = goal_message(1.5, "world", 4, "KukaReach-v0", Goal(2), 77)
    assert (msg.episode_id, msg.target, msg.target_colour, msg.next_to, msg.next_to_colour, msg.seed) == \
        (4, 2, "blue", -1, "", 77)
    assert msg.header.stamp.sec == 1 and msg.header.stamp.nanosec == 500_000_000
    with pytest.raises(ValueError, match="block index 3"):
        describe("KukaReach-v0", Goal(3))
    with pytest.raises(ValueError, match="unknown task"):
        describe("Kuka", Goal(0))


class Goals:
    """A latched (transient local) subscription to /episode_goal."""

    def __init__(self, ros_client):
        from dac_msgs.msg import EpisodeGoal

        from dac_kuka_sim.kuka_sim_node import GOAL_QOS

        self.received = []
        self.sub = ros_client.node.create_subscription(EpisodeGoal, "/episode_goal", self.received.append, GOAL_QOS)


def in_process_goal(task: str, seed: int, target: int = -1) -> tuple[int, int]:
    env = KukaBlockEnv(task=task)
    try:
        _, info = env.reset(seed=seed, options={"target": target})
        return info["target"], info["next_to"]
    finally:
        env.close()


@pytest.mark.ros
def test_every_reset_publishes_its_goal_and_a_late_subscriber_gets_the_current_one(node_process, ros_client):
    from sim.test_sim_node import SimClient

    proc = node_process("dac_kuka_sim", "kuka_sim", "--ros-args", "-p", "max_episode_steps:=2")
    goals = Goals(ros_client)
    sim = SimClient(ros_client, proc)
    sim.wait_ready()
    # The start-up episode's goal was published before this subscriber existed: it arrives all the same.
    assert ros_client.spin_until(lambda: goals.received), proc.log()
    assert goals.received[0].episode_id == 0 and goals.received[0].task == "KukaReach-v0"

    response = sim.reset(target=2, seed=7)
    assert ros_client.spin_until(lambda: goals.received[-1].seed == 7), proc.log()
    goal = goals.received[-1]
    assert (goal.episode_id, goal.task, goal.target, goal.target_colour, goal.next_to, goal.next_to_colour) == \
        (response.episode_id, "KukaReach-v0", response.target, "blue", -1, "")
    assert goal.description == "reach the blue block"
    assert ros_client.spin_until(lambda: "seed 7: reach the blue block" in proc.log()), proc.log()

    # A random target and the other task: the goal is the reset's, and its seed reproduces the layout.
    pushed = sim.reset(task="KukaPushNext-v0", seed=11)
    assert ros_client.spin_until(lambda: goals.received[-1].seed == 11), proc.log()
    goal = goals.received[-1]
    assert (goal.episode_id, goal.task, goal.target) == (pushed.episode_id, "KukaPushNext-v0", pushed.target)
    assert (goal.target, goal.next_to) == in_process_goal("KukaPushNext-v0", 11)
    colours = ("red", "green", "blue")
    assert goal.description == f"push the {colours[goal.target]} block next to the {colours[goal.next_to]} one"

    # An automatic reset after the time limit publishes the next episode's goal too.
    count = len(goals.received)
    sim.step(np.zeros(3))
    assert sim.step(np.zeros(3)).truncated
    assert ros_client.spin_until(lambda: len(goals.received) > count), proc.log()
    automatic = goals.received[-1]
    assert automatic.episode_id == pushed.episode_id + 1
    assert (automatic.target, automatic.next_to) == in_process_goal("KukaPushNext-v0", automatic.seed)

    # A subscriber that joins now gets exactly the goal of the episode in progress (depth 1).
    late = Goals(ros_client)
    assert ros_client.spin_until(lambda: late.received), proc.log()
    ros_client.spin_for(0.3)
    assert late.received == [automatic]
    assert proc.stop() == 0, proc.log()
