"""dac_learner in its own process against kuka_sim in lockstep: training, resume, deploy."""
from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

TRAIN = ["-p", "scripted_demos:=5", "-p", "agent.start_steps:=100", "-p", "eval_episodes:=3", "-p", "eval_every:=1000",
         "-p", "dense_eval_every:=150", "-p", "dense_eval_until:=1000", "-p", "checkpoint_every:=150",
         "-p", "updates_per_tick:=8"]


def test_train_then_resume_then_deploy(node_process, ros_client, tmp_path):
    import torch
    from geometry_msgs.msg import TwistStamped
    from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

    from dac_msgs.msg import TrainingStatus, Transition

    from dac_ros.core.agent import DACAgent

    run_dir = tmp_path / "run"
    statuses = []
    ros_client.node.create_subscription(TrainingStatus, "/training_status", statuses.append,
                                        QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                                                   durability=QoSDurabilityPolicy.TRANSIENT_LOCAL))
    # The learner comes up first and waits for its simulator, reporting its status meanwhile.
    # With a preset: its settings are the agent's defaults, a parameter given beside it still applies.
    learner = node_process("dac_ros", "dac_learner", "--ros-args", "-p", "sim_namespaces:=['/s0']",
                           "-p", f"run_dir:={run_dir}", "-p", "total_steps:=300", *TRAIN,
                           "-p", "preset:=teleop", "-p", "agent.idle_action:=0.1")
    assert ros_client.spin_until(lambda: len(statuses) > 0, timeout=120), learner.log()[-4000:]
    assert statuses[-1].env_steps == 0 and math.isnan(statuses[-1].eval_success_rate)
    node_process("dac_kuka_sim", "kuka_sim", "--ros-args", "-p", "mode:=lockstep", "-r", "__ns:=/s0")
    deadline = time.monotonic() + 240
    while learner.alive() and time.monotonic() < deadline:
        ros_client.spin_for(0.2)
    ros_client.spin_for(0.3)
    assert learner.wait_exit(1) == 0, learner.log()[-4000:]
    # The last status is the final one, published (and acknowledged) before the node exits.
    assert statuses[-1].env_steps == 300 and statuses[-1].eval_env_steps == 300
    assert statuses[-1].gradient_updates > 0 and 0.0 <= statuses[-1].eval_success_rate <= 1.0

    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    evals = [r for r in rows if r["kind"] == "eval"]
    assert [r["env_steps"] for r in evals][0] == 0 and evals[-1]["env_steps"] == 300
    assert all(0.0 <= r["success_rate"] <= 1.0 for r in evals)
    for name in ("config.json", "curve.png", "checkpoints/latest.pt"):
        assert (run_dir / name).is_file(), name
    settings = json.loads((run_dir / "config.json").read_text())
    assert settings["parameters"]["preset"] == "teleop"
    agent_settings = settings["agent"]
    assert (agent_settings["expert_absorbing_weight"], agent_settings["idle_action"]) == (4.0, 0.1)
    assert agent_settings["discriminator"]["gradient_penalty"] == 1.0 and agent_settings["td3"]["exploration_noise"] == 0.2
    state = torch.load(run_dir / "checkpoints" / "latest.pt", weights_only=True)
    agent = DACAgent.from_state_dict(state)
    assert agent.env_steps == 300 and agent.td3_steps > 0

    # A restart with the same run directory resumes from the checkpoint.
    again = node_process("dac_ros", "dac_learner", "--ros-args", "-p", "sim_namespaces:=['/s0']",
                         "-p", f"run_dir:={run_dir}", "-p", "total_steps:=400", *TRAIN)
    assert again.wait_exit(240) == 0, again.log()[-4000:]
    assert "resuming" in again.log()
    resumed = DACAgent.from_state_dict(torch.load(run_dir / "checkpoints" / "latest.pt", weights_only=True))
    assert resumed.env_steps == 400

    # Deploy: the commands are the best checkpoint's deterministic actions on the observations it sees.
    deployed = DACAgent.from_state_dict(torch.load(run_dir / "checkpoints" / "best.pt", weights_only=True))
    commands, transitions = [], []
    ros_client.node.create_subscription(TwistStamped, "/s0/delta_twist_cmds", commands.append,
                                        QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE))
    ros_client.node.create_subscription(Transition, "/s0/transition", transitions.append,
                                        QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE))
    deploy = node_process("dac_ros", "dac_learner", "--ros-args", "-p", "mode:=deploy",
                          "-p", "sim_namespaces:=['/s0']", "-p", f"run_dir:={run_dir}")
    assert ros_client.spin_until(lambda: len(transitions) >= 10, timeout=60), deploy.log()[-3000:]
    ros_client.spin_for(0.3)
    scale = 0.03 * 10.0
    # Each step is the policy's action on the observation it started from, or a documented hold
    # (zero displacement after command_timeout of silence, which a loaded machine can cause).
    acted = 0
    for t in transitions[:10]:
        action = np.asarray(t.action)
        if not action.any():
            continue
        expected = deployed.act(np.asarray(t.observation, np.float32), explore=False)
        np.testing.assert_allclose(action, expected, atol=1e-6)
        acted += 1
    assert acted >= 8, f"only {acted} of 10 steps were the policy's"
    # The deployed policy keeps driving (the simulator auto-resets): its commands reach us once discovered.
    assert ros_client.spin_until(lambda: len(commands) >= 10, timeout=30), deploy.log()[-3000:]
    sent = np.array([[c.twist.linear.x, c.twist.linear.y, c.twist.linear.z] for c in commands]) / scale
    assert np.all(np.abs(sent) <= 1.0 + 1e-6)
    assert deploy.stop() == 0, deploy.log()[-3000:]
