"""The synthetic operator, closed loop through the teleop mapping into the simulator library (no ROS)."""
from __future__ import annotations

import numpy as np

from dac_ros.synthetic_operator import SyntheticOperator
from dac_ros.teleop import TeleopConfig, TeleopMapper

RATE_HZ = 90.0


def run_episode(seed: int, task: str = "KukaReach-v0"):
    """One episode: operator at 90 Hz -> mapper -> env at its control rate. Returns (info, steps, poses)."""
    import gymnasium as gym

    import dac_kuka_sim  # noqa: F401  (registers the environments)

    env = gym.make(f"dac_kuka_sim/{task}")
    sim = env.unwrapped
    obs, info = env.reset(seed=seed)
    operator = SyntheticOperator(task=task, seed=seed)
    mapper = TeleopMapper(TeleopConfig(max_step=sim.max_step))
    period = 1.0 / sim.control_hz
    t, next_tick, steps, poses = 0.0, period, 0, []
    operator.observe(obs, episode_id=0, now=t)
    while True:
        position, quaternion, clutch = operator.sample(t)
        poses.append(position)
        mapper.set_clutch(clutch)
        assert mapper.add_pose(t, position, quaternion) is None
        t += 1.0 / RATE_HZ
        if t >= next_tick:
            next_tick += period
            displacement, _ = mapper.tick(t)
            obs, reward, terminated, truncated, info = env.step((displacement / sim.max_step).astype(np.float32))
            steps += 1
            operator.observe(obs, episode_id=0, now=t)
            if terminated or truncated:
                env.close()
                return info, steps, np.array(poses)


def test_operator_solves_reach_most_of_the_time():
    results = [run_episode(seed) for seed in range(8)]
    successes = sum(bool(info["success"]) for info, _, _ in results)
    assert successes >= 6, [(bool(i["success"]), n) for i, n, _ in results]


def test_operator_is_seeded_and_varied():
    _, steps_a, poses_a = run_episode(3)
    _, steps_b, poses_b = run_episode(3)
    assert steps_a == steps_b and np.array_equal(poses_a, poses_b)
    _, _, poses_c = run_episode(4)
    assert not np.array_equal(poses_a[:50], poses_c[:50])


def test_stream_is_noisy_like_a_hand():
    _, _, poses = run_episode(1)
    jitter = np.diff(poses, n=2, axis=0)  # second differences: the high-frequency part
    assert 1e-5 < float(np.median(np.abs(jitter))) < 5e-3
