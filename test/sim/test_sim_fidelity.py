"""Action fidelity: a commanded displacement moves the tool point by that much, anywhere in the box."""
from __future__ import annotations

import numpy as np
import pytest

from dac_kuka_sim.diagnostics import probe_action_fidelity
from dac_kuka_sim.env import KukaBlockEnv


@pytest.fixture(scope="module")
def report():
    env = KukaBlockEnv()
    try:
        yield probe_action_fidelity(env, grid=(4, 4, 3), probes_per_point=8, seed=0)
    finally:
        env.close()


def test_probes_cover_the_box(report):
    assert report.points == 48 and report.ratio.size >= 250


def test_commanded_step_is_achieved(report):
    step = 0.03
    assert report.ratio.mean() >= 0.95
    assert report.ratio.min() >= 0.8, "a step stalled (joint limit or unreachable target)"
    assert report.ratio.max() <= 1.05
    assert report.off_axis.mean() < 0.05 * step and report.off_axis.max() < 0.2 * step


def test_joints_stay_within_limits_and_target_tracks_the_arm(report):
    assert report.min_joint_margin > 0.05
    assert report.max_tracking_error < 0.005


def test_random_walk_with_blocks_stays_in_box_and_limits():
    env = KukaBlockEnv(max_episode_steps=400)
    rng = np.random.default_rng(3)
    try:
        env.reset(seed=3)
        low = np.array(env.config.workspace_low) - 0.01
        high = np.array(env.config.workspace_high) + 0.01
        scene = env.scene
        for _ in range(300):
            action = rng.choice([-1.0, 1.0], 3) if rng.random() < 0.5 else rng.uniform(-1, 1, 3)
            _, _, _, _, info = env.step(action)
            tool = env.tool_position
            assert np.all(tool >= low) and np.all(tool <= high), tool
            assert np.all(info["tool_target"] >= env.scene.workspace_low)
            assert np.all(info["tool_target"] <= env.scene.workspace_high)
            joints = scene.joint_states()[0]
            assert np.all(joints > scene.joint_lower) and np.all(joints < scene.joint_upper)
    finally:
        env.close()


def test_zero_action_holds_position():
    env = KukaBlockEnv()
    try:
        env.reset(seed=0)
        start = env.tool_position
        np.testing.assert_allclose(start, env.config.start_position, atol=1e-4)
        for _ in range(20):
            env.step(np.zeros(3))
        assert np.linalg.norm(env.tool_position - start) < 5e-4
    finally:
        env.close()
