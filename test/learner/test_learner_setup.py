"""What a dac_learner run starts from (dac_ros.learner_setup), without ROS: its settings read from
parameter values, its run directory resumed or created and kept, its status, its live demonstrations."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from dac_ros.core.agent import DACAgent
from dac_ros.core.config import AgentConfig, TD3Config, variant
from dac_ros.learner_setup import (LearnerPlan, LiveDemonstrations, RunKeeper, learner_params, open_training,
                                   status_numbers)
from dac_ros.ros_params import ParameterError
from dac_ros.transitions import Rejected, StepCheck

CHECK = StepCheck.for_task("KukaReach-v0", 42, 3, "world")
LOW, HIGH = CHECK.bounds
MID = ((LOW + HIGH) / 2).astype(np.float32)


def agent_without_demos() -> DACAgent:
    cfg = variant("dac", AgentConfig(td3=TD3Config(actor_hidden=(8,), critic_hidden=(8,))))
    return DACAgent(42, 3, cfg, None, seed=0)


def send_episode(live: LiveDemonstrations, agent, episode_id: int, length: int = 3):
    lines = []
    for step in range(length):
        lines.append(live.add(agent, episode_id, step, MID, np.zeros(3), MID, step == length - 1, False, 0.0,
                              frame="world"))
    return lines


def test_live_demonstrations_wait_for_the_wanted_number_then_arrive_one_by_one():
    agent, live = agent_without_demos(), LiveDemonstrations(CHECK, wanted=2)
    assert send_episode(live, agent, 7)[-1] == "live demonstration 1/2: 3 steps"
    assert agent.expert is None                                    # held: training has no expert buffer yet
    assert send_episode(live, agent, 8)[-1] == "live demonstration 2/2: 3 steps"
    assert agent.expert is not None
    before = len(agent.expert)
    assert send_episode(live, agent, 9)[:-1] == [None, None]       # nothing to say until an episode completes
    assert len(agent.expert) > before


def test_a_live_demonstration_with_nothing_left_to_learn_from_is_skipped_with_the_reason():
    agent, live = agent_without_demos(), LiveDemonstrations(CHECK, wanted=1)
    assert agent.config.subsampling == 20
    send_episode(live, agent, 1)
    before = len(agent.expert)
    lines = [live.add(agent, 2, step, MID, np.zeros(3), MID, False, step == 2, 0.0, frame="world")
             for step in range(3)]   # cut by a time limit (no absorbing transition); this offset of 20 falls past its end
    assert lines[-1].startswith("skipped a live demonstration of 3 steps: no demonstration step is left")
    assert len(agent.expert) == before


def test_a_bad_live_demonstration_step_is_refused_and_counted():
    agent, live = agent_without_demos(), LiveDemonstrations(CHECK, wanted=1)
    with pytest.raises(Rejected):
        live.add(agent, 1, 0, MID, np.array([np.nan, 0, 0]), MID, True, False, 0.0, frame="world")
    with pytest.raises(Rejected):
        live.add(agent, 2, 0, MID, np.zeros(7), MID, True, False, 0.0, frame="world")
    assert live.rejected == {"non_finite": 1, "shape": 1} and agent.expert is None


def plan(tmp_path, **values) -> LearnerPlan:
    return LearnerPlan.from_values({"run_dir": str(tmp_path / "run"), "scripted_demos": 2,
                                    "agent.td3.actor_hidden": [8], "agent.td3.critic_hidden": [8], **values})


def test_the_plan_reads_every_setting_from_the_parameter_values_and_names_a_bad_one(tmp_path):
    p = plan(tmp_path, seed=3, sim_namespaces=["/s0/", "/s1"], frame_id="map", **{"agent.td3.gamma": 0.9})
    assert p.sims == ["/s0", "/s1"] and p.check.frame_id == "map" and p.agent.td3.gamma == 0.9
    assert p.loop.train_seed != plan(tmp_path).loop.train_seed       # the training seeds follow the seed
    assert p.record()["agent"]["td3"]["gamma"] == 0.9
    with pytest.raises(ParameterError, match="agent.td3.gamma"):
        plan(tmp_path, **{"agent.td3.gamma": 2.0})
    with pytest.raises(ParameterError, match="agent.device"):
        plan(tmp_path, **{"agent.device": "tpu"})
    if not torch.cuda.is_available():   # a device this machine lacks is refused up front, by name
        with pytest.raises(ParameterError, match="agent.device 'cuda': this machine has no CUDA device"):
            plan(tmp_path, **{"agent.device": "cuda"})


def test_a_preset_sets_the_agents_defaults_and_the_parameters_given_still_apply(tmp_path):
    paper, teleop = plan(tmp_path).agent, plan(tmp_path, preset="teleop").agent
    assert (paper.expert_absorbing_weight, paper.discriminator.gradient_penalty, paper.td3.exploration_noise) == \
        (1.0, 10.0, 0.1)
    assert (teleop.expert_absorbing_weight, teleop.idle_action, teleop.discriminator.gradient_penalty,
            teleop.td3.exploration_noise) == (4.0, 0.05, 1.0, 0.2)
    given = plan(tmp_path, preset="teleop", **{"agent.discriminator.gradient_penalty": 10.0}).agent
    assert given.discriminator.gradient_penalty == 10.0 and given.expert_absorbing_weight == 4.0
    with pytest.raises(ParameterError, match="parameter preset"):
        plan(tmp_path, preset="vr")
    # The node declares the agent's parameters with the preset's defaults.
    defaults = {p.name: p.default for p in learner_params("teleop", skip=("preset",))}
    assert "preset" not in defaults and defaults["agent.expert_absorbing_weight"] == 4.0
    assert defaults["agent.td3.exploration_noise"] == 0.2


def test_a_run_directory_is_created_once_ready_and_resumed_with_its_agent(tmp_path):
    p, said = plan(tmp_path), []
    agent, run, learner = open_training(p, said.append)
    assert len(said) == 1 and said[0].startswith("2 demonstrations, ") and run.path.is_dir()
    agent.env_steps = 123
    run.save(agent)
    resumed, _, _ = open_training(plan(tmp_path, seed=99), said.append)   # the checkpoint's agent, not a new one
    assert resumed.env_steps == 123 and resumed.seed == agent.seed
    assert said[-1].startswith("resuming ")


def test_no_run_directory_is_left_when_the_demonstrations_are_missing(tmp_path):
    with pytest.raises(ParameterError, match="needs demonstrations"):
        open_training(plan(tmp_path, scripted_demos=0), print)
    with pytest.raises(ValueError, match="no rosbag2 bag there"):
        open_training(plan(tmp_path, scripted_demos=0, demos=[str(tmp_path / "nothing")]), print)
    assert not (tmp_path / "run").exists()


def evaluate(learner, success: bool) -> None:
    """One whole evaluation round, as the learner's evaluation episodes would report it."""
    rounds = learner.evaluation
    while rounds.next_seed() is not None:
        rounds.record(success, 1.0 if success else 0.0, 7)
    rounds.close(learner.agent.env_steps, learner.agent.episodes, final=False)


def test_the_run_keeper_checkpoints_on_schedule_and_books_each_evaluation_once(tmp_path):
    p = plan(tmp_path, checkpoint_every=100)
    agent, run, learner = open_training(p, print)
    keeper = RunKeeper(run, agent, learner, p.settings)
    agent.env_steps = 99
    assert keeper.save_if_due() == [] and not run.latest.exists()
    agent.env_steps = 150
    (line,) = keeper.save_if_due()
    assert "150 env steps" in line and run.latest.exists() and keeper.next_checkpoint == 200
    assert keeper.save_if_due() == []                               # not again before 200
    assert [r["env_steps"] for r in run.rows() if r["kind"] == "checkpoint"] == [150]

    evaluate(learner, success=False)
    (line,) = keeper.take_evaluations()
    assert "success 0.00" in line and keeper.take_evaluations() == []  # each row is booked once
    assert run.best.exists()                                        # the first evaluation is the best so far
    best_before = run.best.stat().st_mtime_ns
    evaluate(learner, success=False)
    keeper.take_evaluations()
    assert run.best.stat().st_mtime_ns == best_before               # no better: best.pt stays
    assert [r["success_rate"] for r in run.evaluations()] == [0.0, 0.0]


def test_the_status_says_the_latest_evaluation_and_every_count(tmp_path):
    agent, _, learner = open_training(plan(tmp_path), print)
    fields, statistics = status_numbers(agent, learner, {"critic_loss": 0.5}, {"shape": 2})
    assert np.isnan(fields["eval_success_rate"]) and fields["eval_env_steps"] == 0
    assert statistics == {"critic_loss": 0.5, "rejected_demo_shape": 2.0}
    learner.rejected["frame"] += 3
    agent.env_steps = 40
    evaluate(learner, success=True)
    fields, statistics = status_numbers(agent, learner, {}, {})
    assert fields["eval_success_rate"] == 1.0 and fields["eval_env_steps"] == 40 and fields["env_steps"] == 40
    assert statistics == {"rejected_frame": 3.0}
    fields, statistics = status_numbers(agent, None, {}, {})        # deploy mode: no learner
    assert np.isnan(fields["eval_success_rate"]) and statistics == {}
