"""dac_learner against kuka_sim, both real processes: online learning, and bad messages kept out."""
from __future__ import annotations

import json
import re
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros


def _evaluations(run_dir):
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    return [r for r in rows if r["kind"] == "eval"]


def _wait_exit(proc, timeout: float, ros_client=None) -> int:
    deadline = time.monotonic() + timeout
    while proc.alive() and time.monotonic() < deadline:
        if ros_client is not None:
            ros_client.spin_for(0.2)
        else:
            time.sleep(0.2)
    assert not proc.alive(), f"{proc.name} still running after {timeout} s:\n{proc.log()[-4000:]}"
    return proc.popen.returncode


def test_online_training_over_ros_beats_the_random_policy(node_process, tmp_path):
    """2500 env steps of DAC over topics from 20 scripted demonstrations, evaluated before and after.

    With ``max_update_lag`` 0 the learner runs exactly the in-process schedule, so this
    run is deterministic; the random policy (the first evaluation) never succeeds. The
    networks are 64-64 (the paper's 400-300 and 100-100 learn the task too, at several times
    the update cost), and the random steps and the actor's warm-up are 500 each instead of
    1000; in-process, ``dac_train --hidden 64,64 --disc-hidden 64,64 --start-steps 500 --set
    agent.td3.actor_warmup_updates=500 --steps 2500`` reaches 0.85.
    """
    run_dir = tmp_path / "run"
    node_process("dac_kuka_sim", "kuka_sim", "--ros-args", "-p", "mode:=lockstep", "-r", "__ns:=/s0")
    learner = node_process("dac_ros", "dac_learner", "--ros-args", "-p", "sim_namespaces:=['/s0']",
                           "-p", f"run_dir:={run_dir}", "-p", "scripted_demos:=20", "-p", "total_steps:=2500",
                           "-p", "max_update_lag:=0", "-p", "eval_episodes:=20", "-p", "eval_every:=2500",
                           "-p", "dense_eval_until:=0", "-p", "checkpoint_every:=2500",
                           "-p", "agent.start_steps:=500", "-p", "agent.td3.actor_warmup_updates:=500",
                           "-p", "agent.td3.actor_hidden:=[64, 64]", "-p", "agent.td3.critic_hidden:=[64, 64]",
                           "-p", "agent.discriminator.hidden:=[64, 64]")
    assert _wait_exit(learner, 400) == 0, learner.log()[-4000:]
    evals = _evaluations(run_dir)
    assert [r["env_steps"] for r in evals] == [0, 2500]
    assert evals[0]["success_rate"] == 0.0
    assert evals[-1]["success_rate"] >= 0.5, [(r["env_steps"], r["success_rate"]) for r in evals]


#: One bad message per check of the learner's door (each breaks one thing only, so that it reaches its own
#: check: values are checked before ids), and the reason it is counted under.
BAD_CASES = {"short_observation": "shape", "nan_action": "non_finite", "unknown_episode": "episode_id",
             "foreign_frame": "frame", "absurd_observation": "out_of_bounds"}


def test_bad_transitions_are_rejected_by_the_node_and_never_stored(node_process, ros_client, tmp_path):
    """Bad messages flooding one simulator's transition topic while the learner drives two over DDS: warned
    about, counted by reason, never stored, and training goes on to its budget with both simulators. (Each
    rejection reason on its own: test_learner_online and test_faults_step_check.)"""
    import torch
    from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

    from dac_kuka_sim.layout import observation_layout
    from dac_msgs.msg import TrainingStatus, Transition

    run_dir = tmp_path / "run"
    statuses = []
    ros_client.node.create_subscription(TrainingStatus, "/training_status", statuses.append, QoSProfile(
        depth=10, reliability=QoSReliabilityPolicy.RELIABLE, durability=QoSDurabilityPolicy.TRANSIENT_LOCAL))
    # The learner first, alone: it waits for the simulator, so the bad messages surely meet it running.
    learner = node_process("dac_ros", "dac_learner", "--ros-args", "-p", "sim_namespaces:=['/s0', '/s1']",
                           "-p", f"run_dir:={run_dir}", "-p", "scripted_demos:=2", "-p", "total_steps:=400",
                           "-p", "eval_episodes:=1", "-p", "eval_every:=400", "-p", "dense_eval_until:=0",
                           "-p", "checkpoint_every:=400")
    pub = ros_client.node.create_publisher(Transition, "/s0/transition",
                                           QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE))
    # Inside the layout's bounds, yet no simulator observation: every one-hot entry is 1.
    marker = observation_layout("KukaReach-v0").bounds()[1]

    def bad(case: str) -> Transition:
        msg = Transition(episode_id=10**9 if case == "unknown_episode" else 0, step=0)
        msg.header.frame_id = "flood_frame" if case == "foreign_frame" else "world"
        obs = marker[:41] if case == "short_observation" else marker
        msg.observation = obs.tolist()
        msg.next_observation = (obs * 1e6 if case == "absurd_observation" else obs).tolist()
        msg.action = [float("nan"), 0.0, 0.0] if case == "nan_action" else [0.1, 0.0, 0.0]
        return msg
    messages = [bad(case) for case in BAD_CASES]

    def publish_all():
        for msg in messages:
            pub.publish(msg)
        ros_client.spin_for(0.05)
    assert ros_client.spin_until(lambda: pub.get_subscription_count() > 0, timeout=60), learner.log()[-3000:]
    for _ in range(20):
        publish_all()
    sims = [node_process("dac_kuka_sim", "kuka_sim", "--ros-args", "-p", "mode:=lockstep", "-p",
                         f"publish_clock:={ns == '/s0'}", "-r", f"__ns:={ns}") for ns in ("/s0", "/s1")]
    deadline = time.monotonic() + 300
    while learner.alive() and time.monotonic() < deadline:
        publish_all()
    assert _wait_exit(learner, 1) == 0, learner.log()[-4000:]
    assert "rejected a transition" in learner.log()
    ros_client.spin_for(0.5)
    rejected = {s.name: s.value for s in statuses[-1].statistics if s.name.startswith("rejected_")}
    expected = {f"rejected_{reason}" for reason in BAD_CASES.values()}
    # Besides the bad messages' own reasons: "unexpected" (a bad message between episodes) and "step_order"
    # (the flood can push one of the simulator's steps out of the queue while the learner writes a checkpoint;
    # the command sent again then brings the step after it, which is out of order).
    also = {"rejected_unexpected", "rejected_step_order"}
    assert all(rejected.get(name, 0) > 0 for name in expected) and set(rejected) <= expected | also, rejected
    assert "Exception in" not in learner.log() and "FATAL" not in learner.log()   # it finished, no error
    agent_state = torch.load(run_dir / "checkpoints" / "latest.pt", weights_only=True)
    rows = agent_state["replay"]["data"].numpy()
    assert np.isfinite(rows).all()
    dim = marker.size
    assert not np.any(np.all(rows[:, :41] == marker[:41], axis=1)), "a bad transition reached the replay buffer"
    assert not np.any(np.abs(rows[:, dim + 3:2 * dim + 3]) > 1e5), "an absurd observation reached the replay buffer"
    assert agent_state["counters"]["env_steps"] == 400
    # Both simulators trained: each says how many steps it took as it stops.
    steps = []
    for sim in sims:
        assert sim.stop() == 0, sim.log()[-3000:]
        steps += [int(n) for n in re.findall(r"stopping after (\d+) steps", sim.log())]
    assert len(steps) == 2 and min(steps) > 50 and sum(steps) >= 400, steps


def test_agent_settings_are_node_parameters(node_process, tmp_path):
    """agent.* parameters reach the agent (the learner writes config.json before any simulator answers)."""
    run_dir = tmp_path / "run"
    learner = node_process("dac_ros", "dac_learner", "--ros-args", "-p", f"run_dir:={run_dir}",
                           "-p", "scripted_demos:=2", "-p", "algo:=gail", "-p", "agent.discriminator.lr:=0.0005",
                           "-p", "agent.td3.actor_hidden:=[64, 64]", "-p", "agent.start_steps:=10")
    deadline = time.monotonic() + 60
    while not (run_dir / "config.json").exists() and time.monotonic() < deadline and learner.alive():
        time.sleep(0.2)
    assert (run_dir / "config.json").exists(), learner.log()[-3000:]
    agent = json.loads((run_dir / "config.json").read_text())["agent"]
    assert agent["discriminator"]["lr"] == 0.0005 and agent["td3"]["actor_hidden"] == [64, 64]
    assert agent["start_steps"] == 10 and agent["subsampling"] == 1
    assert agent["reward"] == "gail" and agent["absorbing"] is False          # from algo
    assert learner.stop() == 0, learner.log()[-3000:]
