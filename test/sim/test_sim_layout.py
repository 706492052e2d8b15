"""The observation layout: one definition, matching the documentation and the simulator's state."""
from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from dac_kuka_sim.config import SimConfig
from dac_kuka_sim.env import KukaBlockEnv
from dac_kuka_sim.layout import GOAL_POSITION_SCALE, NUM_BLOCKS, STATE_POSITION_SCALE, approach_point, observation_layout

PACKAGE = Path(__file__).resolve().parents[2] / "src" / "dac_kuka_sim"
README = (PACKAGE / "README.md").read_text()
TASKS = ("KukaReach-v0", "KukaPushNext-v0")


def _readme_table(task: str) -> str:
    match = re.search(rf"<!-- layout {re.escape(task)} -->\n(.*?)\n<!-- /layout -->", README, re.S)
    assert match, f"README has no layout section for {task}"
    return match.group(1).strip()


@pytest.mark.parametrize("task", TASKS)
def test_readme_table_is_the_layout(task):
    assert _readme_table(task) == observation_layout(task).markdown_table()


@pytest.mark.parametrize("task,dim,encoding", [("KukaReach-v0", 42, ["target", "target_pos"]),
                                               ("KukaPushNext-v0", 54, ["push", "next_to", "push_pos", "next_to_pos", "approach_pos",
                                                                         "approach_fine"])])
def test_fields_are_contiguous_and_complete(task, dim, encoding):
    layout = observation_layout(task)
    assert layout.dim == dim
    expected = [f"block_{i}_{part}" for i in range(NUM_BLOCKS) for part in ("pos", "rot")] + ["ee_pos", "ee_rot"]
    assert list(layout.names) == expected + encoding
    start = 0
    for field in layout.fields:
        assert field.start == start and field.size > 0
        start += field.size
    assert start == dim
    low, high = layout.bounds()
    assert low.shape == high.shape == (dim,) and np.all(low < high)


@pytest.mark.parametrize("task", TASKS)
def test_observation_matches_simulator_state(task):
    env = KukaBlockEnv(task=task)
    try:
        layout = env.layout
        obs, info = env.reset(seed=4, options={"target": 2})
        for _ in range(3):  # also after moving
            tool, blocks = env.tool_position, env.block_positions
            parts = layout.split(obs)
            for i in range(NUM_BLOCKS):
                np.testing.assert_allclose(parts[f"block_{i}_pos"] * STATE_POSITION_SCALE, blocks[i] - tool, atol=1e-6)
                rot = parts[f"block_{i}_rot"].reshape(2, 3)
                np.testing.assert_allclose(rot @ rot.T, np.eye(2), atol=1e-5)  # two orthonormal axes
            centre = (np.array(env.config.workspace_low) + np.array(env.config.workspace_high)) / 2
            np.testing.assert_allclose(parts["ee_pos"] * STATE_POSITION_SCALE, tool - centre, atol=1e-6)
            # pointing down: the tool's x axis is world -x, its y axis world +y
            np.testing.assert_allclose(parts["ee_rot"], [-1, 0, 0, 0, 1, 0], atol=1e-3)
            key = "target" if task == "KukaReach-v0" else "push"
            np.testing.assert_array_equal(parts[key], np.eye(3, dtype=np.float32)[2])
            np.testing.assert_allclose(parts[f"{key}_pos"] * GOAL_POSITION_SCALE, blocks[2] - tool, atol=1e-6)
            if task == "KukaPushNext-v0":
                partner = info["next_to"]
                assert parts["next_to"].sum() == 1 and np.argmax(parts["next_to"]) == partner != 2
                np.testing.assert_allclose(parts["next_to_pos"] * GOAL_POSITION_SCALE, blocks[partner] - blocks[2],
                                           atol=1e-6)
                to_approach = approach_point(blocks[2], blocks[partner]) - tool
                np.testing.assert_allclose(parts["approach_pos"] * GOAL_POSITION_SCALE, to_approach, atol=1e-6)
                np.testing.assert_allclose(parts["approach_fine"], np.clip(to_approach / 0.02, -1, 1), atol=1e-5)
            obs, *_ = env.step(np.array([0.5, -1.0, -1.0]))
    finally:
        env.close()


def test_approach_point_by_hand():
    """9 cm behind the block on the line from its partner, 1 cm below the block's centre."""
    np.testing.assert_allclose(approach_point([0.5, 0.0, 0.025], [0.5, 0.2, 0.025]), [0.5, -0.09, 0.015])
    np.testing.assert_allclose(approach_point([0.6, 0.1, 0.025], [0.3, -0.3, 0.025]),
                               [0.6 + 0.09 * 0.6, 0.1 + 0.09 * 0.8, 0.015])
    obs = observation_layout("KukaPushNext-v0").encode(
        np.array([0.6, 0.0, 0.2]), np.array([-1.0, 0, 0, 0, 1, 0]),
        np.array([[0.5, 0.0, 0.025], [0.5, 0.2, 0.025], [0.7, 0.2, 0.025]]), np.tile([1.0, 0, 0, 0, 1, 0], (3, 1)),
        np.array([0.585, 0.0, 0.16]), np.array([1, 0, 0, 0, 1, 0], np.float32))
    np.testing.assert_allclose(observation_layout("KukaPushNext-v0").get(obs, "approach_pos"), [-1.0, -0.9, -1.85],
                               atol=1e-5)
    np.testing.assert_array_equal(observation_layout("KukaPushNext-v0").get(obs, "approach_fine"), [-1, -1, -1])


def test_approach_fine_magnifies_the_last_centimetres():
    """approach_pos in 2 cm units, clipped: 1 cm -> 0.5, -0.5 cm -> -0.25, 3 cm -> 1 (clipped)."""
    layout = observation_layout("KukaPushNext-v0")
    blocks = np.array([[0.5, 0.0, 0.025], [0.5, 0.2, 0.025], [0.7, 0.2, 0.025]])
    tool = np.array([0.5, -0.09, 0.015]) - np.array([0.01, -0.005, 0.03])   # approach point minus the offset
    obs = layout.encode(tool, np.array([-1.0, 0, 0, 0, 1, 0]), blocks, np.tile([1.0, 0, 0, 0, 1, 0], (3, 1)),
                        np.array([0.585, 0.0, 0.16]), np.array([1, 0, 0, 0, 1, 0], np.float32))
    np.testing.assert_allclose(layout.get(obs, "approach_fine"), [0.5, -0.25, 1.0], atol=1e-5)
    np.testing.assert_allclose(layout.get(obs, "approach_pos"), [0.1, -0.05, 0.3], atol=1e-5)


def test_block_yaw_is_readable_from_rot():
    env = KukaBlockEnv()
    try:
        obs, _ = env.reset(seed=9)
        _, quats = env.scene.block_poses()
        for i, quat in enumerate(quats):
            x, y, z, w = quat
            yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
            rot = env.layout.get(obs, f"block_{i}_rot")
            assert np.arctan2(rot[1], rot[0]) == pytest.approx(yaw, abs=1e-5)
    finally:
        env.close()


def test_params_yaml_lists_the_node_defaults():
    from dac_kuka_sim.kuka_sim_node import Parameters

    params = yaml.safe_load((PACKAGE / "config" / "kuka_sim.yaml").read_text())["kuka_sim"]["ros__parameters"]
    assert params == dataclasses.asdict(Parameters())
    assert all(f.metadata["help"] for f in dataclasses.fields(Parameters))   # every parameter described
    # The settings passed on to the simulator are SimConfig's, default and description.
    config, described = SimConfig(), {f.name: f.metadata["help"] for f in dataclasses.fields(SimConfig)}
    node_help = {f.name: f.metadata["help"] for f in dataclasses.fields(Parameters)}
    for name, sim_name in (("control_hz", "control_hz"), ("substeps", "substeps"), ("max_step", "max_step"),
                           ("max_episode_steps", "max_episode_steps"), ("gui", "gui"),
                           ("image_width", "render_width"), ("image_height", "render_height")):
        assert params[name] == getattr(config, sim_name)
        assert node_help[name].startswith(described[sim_name]), name
