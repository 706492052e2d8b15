"""The scene as a MarkerArray (dac_kuka_sim.markers) for RViz2 / Foxglove: the arm's meshes at its link
frames, the blocks, the goal in words and the tool point; built in-process, then from a kuka_sim process."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dac_kuka_sim import markers
from dac_kuka_sim.env import KukaBlockEnv
from dac_kuka_sim.episode_goal import describe
from dac_kuka_sim.scene import BLOCK_HALF_SIZE, BLOCK_RGBA, TOOL_OFFSET


def build(task: str, seed: int):
    env = KukaBlockEnv(task=task)
    try:
        env.reset(seed=seed)
        for _ in range(3):   # the arm away from its start pose
            env.step(np.array([0.7, -0.5, -0.4], np.float32))
        scene, goal = env.scene, env.goal
        array = markers.scene_markers(2.5, "world", scene.arm_link_frames(), *scene.block_poses(),
                                      scene.tool_pose()[0], goal.target, goal.next_to, describe(task, goal))
        return array, scene.block_poses(), scene.tool_pose()[0], goal
    finally:
        env.close()


def by_ns(array):
    found: dict[str, list] = {}
    for m in array.markers:
        found.setdefault(m.ns, []).append(m)
    return found


def position(m) -> np.ndarray:
    return np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z])


@pytest.mark.parametrize("task", ["KukaReach-v0", "KukaPushNext-v0"])
def test_markers_show_the_arm_the_blocks_the_goal_and_the_tool_where_they_are(task):
    from visualization_msgs.msg import Marker

    array, (block_positions, _), tool, goal = build(task, seed=5)
    ns = by_ns(array)
    assert set(ns) == {"arm", "blocks", "goal", "tool"}
    for group in ns.values():
        assert len({m.id for m in group}) == len(group)          # ids unique within a namespace
    assert all(m.header.frame_id == "world" and m.header.stamp.sec == 2 for m in array.markers)

    arm = ns["arm"]
    assert len(arm) == 8 and all(m.type == Marker.MESH_RESOURCE for m in arm)     # the base and 7 links
    for m in arm:
        assert m.mesh_resource.startswith("file://") and Path(m.mesh_resource[7:]).is_file(), m.mesh_resource
    # The last link's frame is the flange: the tool point is TOOL_OFFSET below it (the tool points down).
    np.testing.assert_allclose(position(arm[-1]) - [0, 0, TOOL_OFFSET], tool, atol=2e-3)
    assert len({tuple(np.round(position(m), 3)) for m in arm}) >= 6              # the links are spread out

    blocks = ns["blocks"]
    for i, m in enumerate(sorted(blocks, key=lambda m: m.id)):
        np.testing.assert_allclose(position(m), block_positions[i], atol=1e-9)
        assert m.type == Marker.CUBE and m.scale.x == pytest.approx(2 * BLOCK_HALF_SIZE)
        assert (m.color.r, m.color.g, m.color.b) == pytest.approx(BLOCK_RGBA[i][:3])
    np.testing.assert_allclose(position(ns["tool"][0]), tool, atol=1e-9)

    text = next(m for m in ns["goal"] if m.type == Marker.TEXT_VIEW_FACING)
    assert text.text == describe(task, goal)
    assert np.allclose(position(text)[:2], block_positions[goal.target][:2])     # above the target block
    rings = sorted((m for m in ns["goal"] if m.type == Marker.SPHERE_LIST), key=lambda m: m.id)
    ringed = [goal.target] + ([goal.next_to] if goal.next_to >= 0 else [])
    assert len(rings) == len(ringed)
    for ring, block in zip(rings, ringed):
        centre = np.mean([[p.x, p.y] for p in ring.points], axis=0)
        np.testing.assert_allclose(centre, block_positions[block][:2], atol=1e-9)
        assert (ring.color.r, ring.color.g, ring.color.b) == pytest.approx(BLOCK_RGBA[block][:3])


@pytest.mark.ros
def test_kuka_sim_publishes_the_markers_of_the_episode_in_progress(node_process, ros_client):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from visualization_msgs.msg import MarkerArray

    from sim.test_sim_node import SimClient

    proc = node_process("dac_kuka_sim", "kuka_sim", "--ros-args", "-p", "auto_reset:=false")
    arrays = []
    ros_client.node.create_subscription(MarkerArray, "/scene_markers", arrays.append,
                                        QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    sim = SimClient(ros_client, proc)
    sim.wait_ready()
    sim.reset(target=2, seed=7)
    transition = sim.step(np.zeros(3))
    assert ros_client.spin_until(lambda: arrays and arrays[-1].markers[0].header.stamp == transition.header.stamp,
                                 timeout=20), proc.log()
    ns = by_ns(arrays[-1])
    assert set(ns) == {"arm", "blocks", "goal", "tool"} and len(ns["arm"]) == 8
    assert next(m.text for m in ns["goal"] if m.text) == "reach the blue block"
    assert proc.stop() == 0, proc.log()
