"""Success, termination and reward of both tasks; scripted experts; demonstration collection."""
from __future__ import annotations

import numpy as np
import pytest

from dac_kuka_sim.config import SimConfig
from dac_kuka_sim.env import KukaBlockEnv
from dac_kuka_sim.experts import collect_demonstrations, episode_seeds, make_expert
from dac_kuka_sim.scene import BLOCK_HALF_SIZE
from dac_kuka_sim.tasks import Goal, PushNext, Reach, blocks_on_table

TASKS = ("KukaReach-v0", "KukaPushNext-v0")
Z = BLOCK_HALF_SIZE


def test_reach_success_distance():
    task = Reach(SimConfig())
    blocks = np.array([[0.5, 0.0, Z], [0.6, 0.1, Z], [0.6, -0.1, Z]])
    assert task.success(Goal(1), blocks[1] + [0.0, 0.0, 0.049], blocks)
    assert not task.success(Goal(1), blocks[1] + [0.0, 0.0, 0.051], blocks)
    assert not task.success(Goal(0), blocks[1] + [0.0, 0.0, 0.03], blocks)  # the wrong block


def test_push_next_success_needs_adjacency_and_blocks_on_table():
    task = PushNext(SimConfig())
    blocks = np.array([[0.5, 0.0, Z], [0.575, 0.02, Z], [0.65, -0.15, Z]])
    tool = np.array([0.5, 0.2, 0.2])
    assert task.success(Goal(0, 1), tool, blocks)          # 7.8 cm apart
    assert task.success(Goal(1, 0), tool, blocks)
    assert not task.success(Goal(0, 2), tool, blocks)      # the wrong partner
    far = blocks.copy()
    far[1, 0] = 0.585                                      # 8.7 cm apart
    assert not task.success(Goal(0, 1), tool, far)
    for knocked in ([1.3, 0.3, Z], [0.65, -0.15, -0.5], [0.5, 0.02, Z + 0.05]):  # off the edge, on the floor, stacked
        moved = blocks.copy()
        moved[2] = knocked
        assert not blocks_on_table(moved)
        assert not task.success(Goal(0, 1), tool, moved)


def test_layouts_respect_the_constraints():
    config = SimConfig()
    rng = np.random.default_rng(0)
    for cls in (Reach, PushNext):
        task = cls(config)
        for _ in range(200):
            xy, yaw, goal = task.sample(rng, None)
            assert np.all(xy >= config.spawn_low) and np.all(xy <= config.spawn_high)
            d = np.linalg.norm(xy[:, None] - xy[None], axis=-1)[np.triu_indices(3, 1)]
            assert d.min() >= config.min_block_separation
            assert np.all(np.abs(yaw) <= np.pi / 4)
            if cls is PushNext:
                assert goal.target != goal.next_to and task.feasible(xy, goal.target, goal.next_to)
                assert np.linalg.norm(xy[goal.target] - xy[goal.next_to]) >= config.push_start_distance
    with pytest.raises(ValueError):
        PushNext(config).sample(rng, {"target": 1, "next_to": 1})


@pytest.mark.parametrize("task", TASKS)
def test_expert_succeeds_in_at_least_95_of_100_episodes(task):
    episodes = collect_demonstrations(task, 100, noise=0.1, seed=0)
    successes = sum(e["success"] for e in episodes)
    assert successes >= 95, f"{task}: expert succeeded in {successes}/100"
    lengths = [len(e["actions"]) for e in episodes if e["success"]]
    if task == "KukaReach-v0":
        assert 6 <= np.median(lengths) <= 20
    else:
        assert np.median(lengths) > 12


@pytest.mark.parametrize("task,episodes", [("KukaReach-v0", 100), ("KukaPushNext-v0", 40)])
def test_random_policy_rarely_succeeds(task, episodes):
    env = KukaBlockEnv(task=task)
    rng = np.random.default_rng(1)
    try:
        successes = 0
        for seed in range(episodes):
            env.reset(seed=seed)
            terminated = truncated = False
            while not (terminated or truncated):
                _, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 3))
            successes += info["success"]
        assert successes <= 0.1 * episodes
    finally:
        env.close()


@pytest.mark.parametrize("task", TASKS)
def test_termination_truncation_and_reward(task):
    env = KukaBlockEnv(task=task, max_episode_steps=60)
    expert = make_expert(task)
    try:
        obs, info = env.reset(seed=21)
        rewards = []
        while True:
            obs, reward, terminated, truncated, info = env.step(expert.act(obs))
            rewards.append(reward)
            assert terminated == info["success"] and not (terminated and truncated)
            if terminated or truncated:
                break
        assert terminated and rewards[-1] == 1.0 and sum(rewards) == 1.0
        # Standing still never succeeds and is cut at the time limit, with zero reward.
        env.reset(seed=21)
        for step in range(1, 61):
            _, reward, terminated, truncated, info = env.step(np.zeros(3))
            assert reward == 0.0 and not terminated and truncated == (step == 60)
        assert info["episode_step"] == 60
    finally:
        env.close()


@pytest.mark.parametrize("task", TASKS)
def test_demonstrations_have_the_contract_shape_and_replay_exactly(task):
    episodes = collect_demonstrations(task, 3, noise=0.2, seed=7)
    dim = {"KukaReach-v0": 42, "KukaPushNext-v0": 54}[task]
    assert [e["seed"] for e in episodes] == episode_seeds(7, 3)
    for e in episodes:
        steps = len(e["actions"])
        assert e["observations"].shape == e["next_observations"].shape == (steps, dim)
        assert e["actions"].shape == (steps, 3) and e["rewards"].shape == (steps,)
        for key in ("observations", "actions", "next_observations", "rewards"):
            assert e[key].dtype == np.float32
        assert np.all(np.abs(e["actions"]) <= 1)
        np.testing.assert_array_equal(e["observations"][1:], e["next_observations"][:-1])
        assert e["terminated"] == e["success"] and e["terminated"] != e["truncated"]
        assert isinstance(e["target"], int) and isinstance(e["seed"], int)
    env = KukaBlockEnv(task=task)
    try:
        episode = episodes[0]
        obs, info = env.reset(seed=episode["seed"])
        assert info["target"] == episode["target"]
        replay = [obs]
        for action in episode["actions"]:
            obs, *_ = env.step(action)
            replay.append(obs)
        replay = np.array(replay)
        assert replay[:-1].tobytes() == episode["observations"].tobytes()
        assert replay[1:].tobytes() == episode["next_observations"].tobytes()
    finally:
        env.close()


def test_expert_noise_is_seeded_and_bounded():
    a, b = make_expert("KukaReach-v0", noise=0.5, seed=3), make_expert("KukaReach-v0", noise=0.5, seed=3)
    from dac_kuka_sim.layout import observation_layout, one_hot

    layout = observation_layout("KukaReach-v0")
    observation = np.zeros(layout.dim, np.float32)      # a hand-made Reach observation, target block 0
    observation[layout["target"]] = one_hot(0)
    observation[layout["block_0_pos"]] = np.array([0.1, -0.2, -0.15]) / layout.field("block_0_pos").scale
    # (block 0 10 cm ahead, 20 cm right, 15 cm down of the tool, in metres)
    actions = np.array([a.act(observation) for _ in range(50)])
    np.testing.assert_array_equal(actions, [b.act(observation) for _ in range(50)])
    assert np.all(np.abs(actions) <= 1) and actions.std(axis=0).min() > 0.1
    clean = make_expert("KukaReach-v0").act(observation)
    # straight at the point 3.5 cm above the block, 2 cm per step on the longest axis
    np.testing.assert_allclose(clean, np.array([0.1, -0.2, -0.115]) / 0.2 * (0.02 / 0.03), rtol=1e-5)
    with pytest.raises(ValueError):
        make_expert("KukaReach-v0").act(np.zeros(layout.dim - 3))
