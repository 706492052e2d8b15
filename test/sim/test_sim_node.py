"""The kuka_sim node in its own process, driven over real topics and services."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from ament_index_python.packages import get_package_share_directory

from dac_kuka_sim import conversions
from dac_kuka_sim.layout import observation_layout
from dac_kuka_sim.env import KukaBlockEnv
from dac_kuka_sim.experts import make_expert

pytestmark = pytest.mark.ros
PERIOD, MAX_STEP = 0.1, 0.03


class SimClient:
    """Test-side endpoints of one simulator: cmd publisher, transition/summary subscribers, reset client."""

    def __init__(self, ros_client, proc, namespace: str = ""):
        from dac_msgs.msg import EpisodeSummary, Transition
        from dac_msgs.srv import ResetEpisode
        from geometry_msgs.msg import PoseStamped, TwistStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self.ros = ros_client
        self.proc = proc
        node = ros_client.node
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.transitions, self.summaries, self.poses = [], [], []
        self.subs = [node.create_subscription(Transition, f"{namespace}/transition", self.transitions.append, reliable),
                     node.create_subscription(EpisodeSummary, f"{namespace}/episode_summary", self.summaries.append,
                                              reliable),
                     node.create_subscription(PoseStamped, f"{namespace}/ee_pose", self.poses.append, reliable)]
        self.cmd = node.create_publisher(TwistStamped, f"{namespace}/delta_twist_cmds", QoSProfile(depth=10,
                                         reliability=ReliabilityPolicy.RELIABLE))
        self.reset_client = node.create_client(ResetEpisode, f"{namespace}/reset_episode")
        self._request = ResetEpisode.Request

    def wait_ready(self, timeout: float = 30.0) -> None:
        matched = self.ros.spin_until(lambda: self.cmd.get_subscription_count() > 0
                                      and all(s.get_publisher_count() > 0 for s in self.subs), timeout)
        assert matched, f"the simulator's topics were not discovered:\n{self.proc.log()}"
        assert self.ros.wait_for_service(self.reset_client, timeout), f"no reset_episode:\n{self.proc.log()}"

    def reset(self, **fields):
        request = self._request(task=fields.get("task", ""), target=fields.get("target", -1),
                                seed=fields.get("seed", -1), evaluation=fields.get("evaluation", False))
        response = self.ros.call(self.reset_client, request)
        assert response.success, response.message
        return response

    def send(self, action=None, frame: str = "world", linear=None) -> None:
        if linear is not None:
            msg = conversions.action_to_twist(np.zeros(3), PERIOD, MAX_STEP, frame)
            msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = linear
        else:
            msg = conversions.action_to_twist(action, PERIOD, MAX_STEP, frame)
        self.cmd.publish(msg)

    def step(self, action, timeout: float = 10.0):
        """Send one command and wait for its Transition (lockstep)."""
        count = len(self.transitions)
        self.send(action)
        assert self.ros.spin_until(lambda: len(self.transitions) > count, timeout), \
            f"no transition:\n{self.proc.log()}"
        assert len(self.transitions) == count + 1
        return self.transitions[-1]


def share_config() -> str:
    return str(Path(get_package_share_directory("dac_kuka_sim")) / "config" / "kuka_sim.yaml")


def test_lockstep_episode_matches_in_process_env(node_process, ros_client):
    proc = node_process("dac_kuka_sim", "kuka_sim", "--ros-args", "--params-file", share_config(),
                        "-p", "auto_reset:=false")
    sim = SimClient(ros_client, proc)
    sim.wait_ready()
    response = sim.reset(target=0, seed=123, evaluation=True)
    env = KukaBlockEnv()
    expert = make_expert("KukaReach-v0")
    try:
        obs, info = env.reset(seed=123, options={"target": 0})
        assert response.target == 0 and np.frombuffer(response.observation, np.float32).tobytes() == obs.tobytes()
        for step in range(60):
            action = expert.act(obs)
            msg = sim.step(action)
            expected, reward, terminated, truncated, info = env.step(action)
            o, a, n = conversions.transition_arrays(msg)
            assert (msg.episode_id, msg.step, msg.task) == (response.episode_id, step, "KukaReach-v0")
            assert o.tobytes() == obs.tobytes() and n.tobytes() == expected.tobytes()
            np.testing.assert_array_equal(a, info["applied_action"])
            assert (msg.reward, msg.terminated, msg.truncated) == (reward, terminated, truncated)
            obs = expected
            if terminated or truncated:
                break
        assert msg.terminated and msg.reward == 1.0
        assert ros_client.spin_until(lambda: len(sim.summaries) == 1), proc.log()
        summary = sim.summaries[0]
        assert (summary.episode_id, summary.length, summary.success, summary.target, summary.evaluation) == \
            (response.episode_id, step + 1, True, 0, True)
        assert summary.episode_return == 1.0 and summary.task == "KukaReach-v0"
        assert sim.poses and sim.poses[-1].header.frame_id == "world"
    finally:
        env.close()
    # auto_reset is false: a command after the end is dropped until reset_episode.
    sim.send(np.ones(3))
    assert ros_client.spin_until(lambda: "command dropped" in proc.log()), proc.log()
    second = sim.reset()
    assert second.episode_id == response.episode_id + 1
    assert sim.step(np.zeros(3)).step == 0
    assert len(sim.summaries) == 1
    assert proc.stop() == 0, proc.log()


def test_bad_commands_never_step_and_node_survives(node_process, ros_client):
    proc = node_process("dac_kuka_sim", "kuka_sim")
    sim = SimClient(ros_client, proc)
    sim.wait_ready()
    sim.reset(seed=1)
    sim.send(linear=(math.nan, 0.0, 0.0))
    sim.send(linear=(0.0, math.inf, 0.0))
    sim.send(linear=(0.0, 0.0, -1e12))
    sim.send(np.ones(3), frame="tool0")
    msg = sim.step(np.array([2.0, 0.0, -0.5]))            # 2x the maximum: clipped, applied
    assert msg.step == 0 and len(sim.transitions) == 1
    np.testing.assert_array_equal(conversions.transition_arrays(msg)[1], np.array([1.0, 0.0, -0.5], np.float32))
    assert ros_client.spin_until(lambda: proc.log().count("command rejected") >= 1), proc.log()
    assert proc.alive()
    sim.reset()                                           # ends the 1-step episode: summarised as unfinished
    assert ros_client.spin_until(lambda: len(sim.summaries) == 1), proc.log()
    assert (sim.summaries[0].length, sim.summaries[0].success, sim.summaries[0].episode_id) == (1, False, 0)
    assert proc.stop() == 0, proc.log()
    assert "4 commands rejected" in proc.log()


def test_realtime_stale_command_means_zero_motion(node_process, ros_client):
    proc = node_process("dac_kuka_sim", "kuka_sim", "--ros-args", "-p", "mode:=realtime",
                        "-p", "command_timeout:=0.5", "-p", "max_episode_steps:=400")
    sim = SimClient(ros_client, proc)
    sim.wait_ready()
    assert ros_client.spin_until(lambda: len(sim.transitions) >= 2), proc.log()  # it steps on its own
    assert not np.any(conversions.transition_arrays(sim.transitions[-1])[1])
    sim.send(np.array([0.0, 1.0, 0.0]))                             # one command, then silence
    moving = lambda m: conversions.transition_arrays(m)[1][1] == 1.0  # noqa: E731
    assert ros_client.spin_until(lambda: any(moving(m) for m in sim.transitions)), proc.log()
    first = next(i for i, m in enumerate(sim.transitions) if moving(m))
    assert ros_client.spin_until(lambda: len(sim.transitions) >= first + 14), proc.log()
    after = sim.transitions[first:first + 14]
    actions = np.array([conversions.transition_arrays(m)[1] for m in after])
    moved = [i for i, a in enumerate(actions) if a[1] == 1.0]
    assert moved == list(range(len(moved))) and 1 <= len(moved) <= 7    # ~0.5 s at 10 Hz, then stale
    assert not np.any(actions[len(moved):])
    layout = observation_layout("KukaReach-v0")
    ee = np.array([layout.metres(conversions.transition_arrays(m)[2], "ee_pos") for m in after])   # next ee_pos
    start = layout.metres(conversions.transition_arrays(after[0])[0], "ee_pos")
    np.testing.assert_allclose(ee[len(moved) - 1] - start, [0.0, 0.03 * len(moved), 0.0], atol=2e-3)
    stale = ee[len(moved):]
    assert np.abs(stale - stale[0]).max() < 5e-4, "the arm kept moving on a stale command"
    assert proc.stop() == 0, proc.log()


def test_params_file_namespace_and_task_switch(node_process, ros_client, tmp_path):
    params = tmp_path / "sim.yaml"
    # "/**/kuka_sim" matches the node in any namespace (a bare "kuka_sim" only matches /kuka_sim).
    params.write_text("/**/kuka_sim:\n  ros__parameters:\n    task: KukaPushNext-v0\n    seed: 5\n"
                      "    max_episode_steps: 3\n    control_hz: 20\n    publish_images: true\n"
                      "    image_rate: 10.0\n    image_width: 32\n    image_height: 24\n")
    proc = node_process("dac_kuka_sim", "kuka_sim", "--ros-args", "--params-file", str(params),
                        "-r", "__ns:=/sim7")
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image

    images = []
    sub = ros_client.node.create_subscription(Image, "/sim7/camera/image_raw", images.append,
                                              QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    sim = SimClient(ros_client, proc, "/sim7")
    sim.wait_ready()
    assert ros_client.spin_until(lambda: sub.get_publisher_count() > 0), proc.log()
    response = sim.reset(target=2)
    assert len(response.observation) == 54 and response.target == 2
    messages = [sim.step(np.array([0.0, 0.0, -1.0])) for _ in range(3)]
    assert [m.truncated for m in messages] == [False, False, True] and messages[0].task == "KukaPushNext-v0"
    assert messages[-1].header.stamp.nanosec == 150_000_000          # 3 steps at 20 Hz of simulated time
    assert ros_client.spin_until(lambda: len(sim.summaries) == 1), proc.log()
    assert (sim.summaries[0].length, sim.summaries[0].success) == (3, False)
    switched = sim.reset(task="KukaReach-v0", target=1)             # auto-reset episode had no step: same id
    assert len(switched.observation) == 42 and switched.episode_id == messages[-1].episode_id + 1
    assert sim.step(np.zeros(3)).task == "KukaReach-v0"
    # 10 images per simulated second at 20 Hz control: one every other step. The node publishes only
    # once it has discovered this subscriber, which may take a few steps more than the other way round.
    for _ in range(40):
        if images:
            break
        sim.step(np.zeros(3))
    assert ros_client.spin_until(lambda: len(images) >= 1), proc.log()
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in images]
    assert all(t % 100_000_000 == 0 for t in stamps) and len(set(stamps)) == len(stamps)
    assert (images[0].width, images[0].height, images[0].encoding, len(images[0].data)) == (32, 24, "rgb8", 2304)
    bad = ros_client.call(sim.reset_client, sim._request(task="KukaStack-v0", target=-1, seed=-1))
    assert not bad.success and "unknown task" in bad.message
    assert proc.stop() == 0, proc.log()
