"""A replay into a live dac_learner gives it exactly the expert episodes it would load from the same bags."""
from __future__ import annotations

import signal
import time

import numpy as np
import pytest

from ros_harness import start_node
from replay.scripted_bags import failed, scripted_episodes, write_session

pytestmark = [pytest.mark.ros, pytest.mark.timeout(300)]
TASK = "KukaReach-v0"
SEED = 3


def wait_for(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)
    return True


@pytest.fixture(scope="module")
def buffers(tmp_path_factory):
    """(expert buffer of a learner fed by dac_bag play, the same built from the files in-process, its width)."""
    import torch

    from dac_kuka_sim.layout import observation_layout

    from dac_ros.bags import read_demonstrations
    from dac_ros.core.agent import DACAgent
    from dac_ros.core.config import AgentConfig

    tmp = tmp_path_factory.mktemp("replay_learner")
    eps = scripted_episodes(5, task=TASK, seed=11)
    eps.insert(2, failed(eps[2], 7))             # the files' loader drops it; --successful drops it too
    paths = write_session(tmp / "s", eps, task=TASK)
    wanted = sum(e["success"] for e in eps)
    run_dir = tmp / "run"
    # Subsampling 2: the buffer then depends on each episode's length and on the order they came in.
    learner = start_node("dac_ros", "dac_learner", "--ros-args", "-p", f"live_demos:={wanted}", "-p", f"seed:={SEED}",
                         "-p", f"run_dir:={run_dir}", "-p", "agent.subsampling:=2", "-p", f"task:={TASK}", log_dir=tmp)
    player = start_node("dac_ros", "dac_bag", "play", str(tmp / "s"), "--successful", "--task", TASK,
                        "--topics", "/transition", "--remap", "/transition:=/demonstrations", "--rate", "10",
                        "--wait-for-subscribers", "/demonstrations=1", log_dir=tmp)
    try:
        assert player.popen.wait(120) == 0, player.log()
        steps = sum(len(e["actions"]) for e in eps if e["success"])
        assert f"done: {steps} messages" in player.log()
        done = f"live demonstration {wanted}/{wanted}"
        assert wait_for(lambda: done in learner.log() or not learner.alive(), 60) and done in learner.log(), \
            learner.log()
        assert learner.stop(signal.SIGINT) == 0, learner.log()   # SIGINT: latest.pt written
    finally:
        player.stop()
        learner.stop()

    checkpoint = torch.load(run_dir / "checkpoints" / "latest.pt", weights_only=True)
    config = AgentConfig.from_dict(checkpoint["config"])
    assert config.subsampling == 2
    demos = read_demonstrations(paths, TASK)
    assert len(demos) == wanted
    files = DACAgent(observation_layout(TASK).dim, 3, config, demos, seed=SEED).expert.state_dict()
    return checkpoint["expert"], files, observation_layout(TASK).dim + 1


def test_expert_buffer_from_a_replay_equals_the_one_loaded_from_the_files(buffers):
    live, files, wrapped = buffers
    assert set(live) == set(files) and live["next"] == files["next"] and live["capacity"] == files["capacity"]
    live_data, file_data = np.asarray(live["data"]), np.asarray(files["data"])
    assert live_data.shape == file_data.shape
    reward = 2 * wrapped + 3          # columns: obs | action | next_obs | reward | mask | weight
    others = [c for c in range(file_data.shape[1]) if c != reward]
    np.testing.assert_array_equal(live_data[:, others], file_data[:, others])


def test_expert_buffer_rewards_from_a_replay_equal_the_files(buffers):
    live, files, wrapped = buffers
    reward = 2 * wrapped + 3
    np.testing.assert_array_equal(np.asarray(live["data"])[:, reward], np.asarray(files["data"])[:, reward])
