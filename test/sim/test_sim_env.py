"""The gymnasium environment: API, registration, determinism, settings, rendering."""
from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dac_kuka_sim
from dac_kuka_sim.config import SimConfig
from dac_kuka_sim.env import KukaBlockEnv
from dac_kuka_sim.experts import make_expert

TASKS = ("KukaReach-v0", "KukaPushNext-v0")


@pytest.fixture(params=TASKS)
def env(request):
    env = KukaBlockEnv(task=request.param)
    yield env
    env.close()


def test_import_registers_ids_without_rclpy():
    code = ("import sys, gymnasium, dac_kuka_sim, dac_kuka_sim.experts; "
            "assert 'rclpy' not in sys.modules, 'rclpy imported'; "
            "assert {'dac_kuka_sim/KukaReach-v0', 'dac_kuka_sim/KukaPushNext-v0'} <= set(gymnasium.registry)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr


@pytest.mark.parametrize("task", TASKS)
def test_gymnasium_env_checker(task):
    env = gym.make(dac_kuka_sim.GYM_IDS[task], render_mode="rgb_array")
    try:
        check_env(env.unwrapped)
    finally:
        env.close()


@pytest.mark.parametrize("task,dim", [("KukaReach-v0", 42), ("KukaPushNext-v0", 54)])
def test_make_exposes_contract_attributes(task, dim):
    # (gym.make's own max_episode_steps argument adds gymnasium's TimeLimit wrapper instead.)
    env = gym.make(f"dac_kuka_sim/{task}", control_hz=20.0, substeps=12, max_step=0.02)
    try:
        base = env.unwrapped
        assert base.task == base.task_name == task
        limit = 50 if task == "KukaReach-v0" else 100
        assert (base.max_step, base.control_hz, base.max_episode_steps) == (0.02, 20.0, limit)
        obs, info = env.reset(seed=1)
        assert obs.shape == (dim,) and obs.dtype == np.float32
        assert {"success", "target"} <= set(info) and info["success"] is False
        obs, reward, terminated, truncated, info = env.step(np.array([2.0, -0.5, 0.0]))
        assert isinstance(info["target"], int)
        applied = info["applied_action"]
        assert applied.dtype == np.float32 and applied.shape == (3,)
        np.testing.assert_array_equal(applied, np.array([1.0, -0.5, 0.0], np.float32))
    finally:
        env.close()


def test_reset_option_selects_target(env):
    for target in range(3):
        _, info = env.reset(seed=3, options={"target": target})
        assert info["target"] == target == env.goal.target
    if env.task == "KukaPushNext-v0":
        _, info = env.reset(seed=3, options={"target": 0, "next_to": 2})
        assert (info["target"], info["next_to"]) == (0, 2)
    targets = {env.reset(seed=s, options={"target": -1})[1]["target"] for s in range(30)}
    assert targets == {0, 1, 2}
    with pytest.raises(ValueError):
        env.reset(options={"target": 3})


def test_bad_actions_raise(env):
    with pytest.raises(RuntimeError):
        env.step(np.zeros(3))
    env.reset(seed=0)
    for bad in ([np.nan, 0, 0], [0, np.inf, 0], [0.0, 0.0], np.zeros((1, 3))):
        with pytest.raises(ValueError):
            env.step(np.array(bad, dtype=np.float64))


def _rollout(env, seed, steps, noise_seed):
    expert = make_expert(env.task, noise=0.3, seed=noise_seed)
    obs, _ = env.reset(seed=seed)
    frames = [obs]
    for _ in range(steps):
        obs, *_ = env.step(expert.act(obs))
        frames.append(obs)
    return np.array(frames)


@pytest.mark.parametrize("task", TASKS)
def test_same_seed_and_actions_give_bit_identical_observations(task):
    first, second = KukaBlockEnv(task=task), KukaBlockEnv(task=task)
    try:
        reference = _rollout(first, seed=11, steps=40, noise_seed=5)
        # Another episode in between must not leak into the next one (contacts, velocities, caches).
        _rollout(first, seed=12, steps=25, noise_seed=6)
        again = _rollout(first, seed=11, steps=40, noise_seed=5)
        fresh = _rollout(second, seed=11, steps=40, noise_seed=5)
        assert reference.tobytes() == again.tobytes() == fresh.tobytes()
        other = _rollout(second, seed=13, steps=40, noise_seed=5)
        assert not np.array_equal(reference, other)
    finally:
        first.close()
        second.close()


def test_render_returns_rgb_frame():
    env = KukaBlockEnv(render_width=64, render_height=48)
    try:
        env.reset(seed=0)
        frame = env.render()
        assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8
        assert frame.std() > 5  # a picture, not a blank
    finally:
        env.close()


def test_settings_are_validated():
    with pytest.raises(TypeError, match="unknown simulator setting"):
        KukaBlockEnv(control_rate=10)
    for bad in (dict(control_hz=0.0), dict(substeps=0), dict(max_step=-0.01), dict(max_episode_steps=-1),
                dict(workspace_low=(0.8, -0.25, 0.02))):
        with pytest.raises(ValueError):
            SimConfig(**bad)
    with pytest.raises(ValueError, match="unknown task"):
        KukaBlockEnv(task="KukaStack-v0")
    with pytest.raises(ValueError, match="not reachable"):
        KukaBlockEnv(start_position=(1.5, 0.0, 0.2))


def test_physics_rate_follows_settings():
    env = KukaBlockEnv(control_hz=20.0, substeps=12)
    try:
        assert env.config.physics_dt == pytest.approx(1 / 240)
        assert env.config.control_period == pytest.approx(0.05)
    finally:
        env.close()
