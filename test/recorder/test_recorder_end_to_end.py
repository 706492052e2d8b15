"""Recording through the real nodes, each in its own process: simulator, synthetic operator, recorder."""
from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from dac_kuka_sim.layout import LAYOUT_VERSION

from dac_ros.bags import find_bags, read_bag

from ros_harness import wait_for

pytestmark = pytest.mark.ros
SIM_ARGS = ["--ros-args", "-p", "mode:=realtime", "-p", "seed:=7"]


def start_pipeline(node_process, tmp_path: Path, num_episodes: int, session: str = "e2e", teleop_seed: int = 1,
                   ros_client=None, subscription=None):
    """Simulator, operator, recorder. With ``subscription`` (of ``ros_client``), the operator and the
    recorder start only once it is matched to the simulator, so it sees every message from the first."""
    sim = node_process("dac_kuka_sim", "kuka_sim", *SIM_ARGS)
    if subscription is not None:
        assert ros_client.spin_until(lambda: subscription.get_publisher_count() > 0, timeout=60), sim.log()
        ros_client.spin_for(0.5)
    teleop = node_process("dac_ros", "synthetic_teleop", "--ros-args", "-p", f"seed:={teleop_seed}")
    recorder = node_process("dac_ros", "demo_recorder", "--ros-args", "-p", f"output_dir:={tmp_path}",
                            "-p", f"session:={session}", "-p", f"num_episodes:={num_episodes}",
                            "-p", "operator:=synthetic", "-p", "reset_seed:=100")
    return sim, teleop, recorder


def complete_bags(session_dir: Path) -> list[Path]:
    return [p for p in session_dir.glob("episode_*") if not p.name.endswith(".partial")] if session_dir.exists() else []


def test_three_episodes_recorded_and_equal_to_what_the_simulator_published(node_process, ros_client, tmp_path):
    from dac_msgs.msg import Transition
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy

    published: dict[tuple[int, int], Transition] = {}
    sub = ros_client.node.create_subscription(
        Transition, "/transition", lambda m: published.__setitem__((m.episode_id, m.step), m),
        QoSProfile(depth=200, reliability=QoSReliabilityPolicy.RELIABLE))
    procs = start_pipeline(node_process, tmp_path, num_episodes=3, ros_client=ros_client, subscription=sub)
    session = tmp_path / "e2e"

    deadline = time.monotonic() + 180
    while len(complete_bags(session)) < 3:
        assert time.monotonic() < deadline, "\n".join(p.log()[-2000:] for p in procs)
        for proc in procs:
            assert proc.alive(), proc.log()
        ros_client.spin_for(0.1)
    episodes = [e for bag in find_bags([session]) for e in read_bag(bag).episodes]
    assert len(episodes) == 3
    wanted = {(e.episode_id, step) for e in episodes for step in range(e.length)}
    assert ros_client.spin_until(lambda: wanted <= set(published), timeout=30), sorted(wanted - set(published))[:5]
    # The operator drives the arm through the recorder: most episodes end in success, not the time limit.
    assert sum(e.success for e in episodes) >= 2, [(e.length, e.success) for e in episodes]
    for episode in episodes:
        assert episode.metadata["operator"] == "synthetic"
        assert episode.metadata["observation_layout"] == str(LAYOUT_VERSION)
        assert episode.metadata["length"] == str(episode.length)
        for step in range(episode.length):
            msg = published[(episode.episode_id, step)]
            np.testing.assert_array_equal(episode.observations[step], np.asarray(msg.observation, np.float32))
            np.testing.assert_array_equal(episode.actions[step], np.asarray(msg.action, np.float32))
            np.testing.assert_array_equal(episode.next_observations[step], np.asarray(msg.next_observation, np.float32))
        last = published[(episode.episode_id, episode.length - 1)]
        assert episode.terminated == last.terminated and episode.success == last.terminated
    contents = read_bag(find_bags([session])[0])
    for topic in ("/controller_pose", "/controller_clutch", "/transition", "/episode_summary"):
        assert topic in contents.topics, contents.topics
    # Each topic's QoS is the one its publisher offered, as rosbag2 records it.
    import yaml

    info = yaml.safe_load((find_bags([session])[0] / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    offered = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"][0]
               for t in info["topics_with_message_count"]}
    # (Discovery carries no history depth: rosbag2 records 0 for a discovered publisher too.)
    assert offered["/transition"]["reliability"] in ("reliable", 1)
    assert offered["/controller_pose"]["reliability"] in ("best_effort", 2)   # synthetic_teleop's sensor-data QoS
    assert any(msgtype == "geometry_msgs/msg/TwistStamped" for msgtype, _ in contents.topics.values())


def test_kill_9_loses_at_most_the_episode_in_progress(node_process, tmp_path):
    sim, teleop, recorder = start_pipeline(node_process, tmp_path, num_episodes=0, session="crash")
    session = tmp_path / "crash"
    procs = (sim, teleop, recorder)
    wait_for(lambda: len(complete_bags(session)) >= 1 and any(session.glob("*.partial")), 120, procs,
             "one finished episode and one in progress")
    os.kill(recorder.popen.pid, signal.SIGKILL)
    recorder.popen.wait(10)
    finished = complete_bags(session)
    assert finished
    for bag in find_bags([session]):
        assert len(read_bag(bag).episodes) == 1, f"{bag} is not a readable complete episode"
    assert len(find_bags([session])) == len(finished)  # the partial one is ignored
    # A restarted recorder continues the session without touching what is there.
    before = {p.name for p in session.iterdir()}
    again = node_process("dac_ros", "demo_recorder", "--ros-args", "-p", f"output_dir:={tmp_path}",
                         "-p", "session:=crash", "-p", "num_episodes:=1")
    wait_for(lambda: len(complete_bags(session)) > len(finished), 120, (sim, teleop, again), "a new episode")
    new = {p.name for p in session.iterdir()} - before
    assert new and all(int(n.split("_")[1].split(".")[0]) > max(int(b.split("_")[1].split(".")[0]) for b in before)
                       for n in new)
