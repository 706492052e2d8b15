"""Choosing the checkpoint to deploy on validation layouts of its own."""
import numpy as np
import pytest
import torch

from dac_ros.core import AgentConfig, DACAgent, TD3Config
from dac_ros.core.bc import BCAgent
from dac_ros.core.config import BCConfig
from dac_ros.run_dir import Run
from dac_ros.selection import choose_checkpoint
from dac_ros.tasks import VALIDATION_SEED


class SignTask:
    """One step: success when the action's first component has the sign the layout asks for.
    Layout seeds at or above ``flip`` ask for a negative one."""

    def __init__(self, flip: int, seeds: list):
        self.flip, self.seeds, self.sign = flip, seeds, 1.0

    def reset(self, seed=None, options=None):
        self.seeds.append(seed)
        self.sign = -1.0 if seed >= self.flip else 1.0
        return np.zeros(2, np.float32), {}

    def step(self, action):
        success = bool(np.sign(action[0]) == self.sign)
        return np.zeros(2, np.float32), float(success), True, False, {"success": success}

    def close(self):
        pass


def agent_pushing(direction: float) -> DACAgent:
    agent = DACAgent(2, 1, AgentConfig(subsampling=1, td3=TD3Config(actor_hidden=(8,), critic_hidden=(8,))), seed=0)
    with torch.no_grad():
        agent.td3.actor.mlp.net[-2].bias.fill_(direction)
    return agent


def bc_pushing(direction: float, steps: int) -> BCAgent:
    agent = BCAgent(2, 1, BCConfig(hidden=(8,)), seed=0)
    with torch.no_grad():
        agent.actor.mlp.net[-2].bias.fill_(direction)
    agent.steps = steps
    return agent


def run_with(tmp_path, best_direction: float, latest_direction: float, best_steps=10, latest_steps=20) -> Run:
    run = Run(tmp_path / "run")
    best, latest = agent_pushing(best_direction), agent_pushing(latest_direction)
    best.env_steps, latest.env_steps = best_steps, latest_steps
    run.record_evaluation(best, {"env_steps": best_steps, "success_rate": 1.0, "mean_return": 1.0})
    run.save(latest)
    return run


def test_the_candidate_that_does_better_on_the_validation_layouts_is_chosen(tmp_path):
    seeds = []
    # the validation layouts ask for a negative push, as only the latest agent does
    run = run_with(tmp_path, best_direction=1.0, latest_direction=-1.0)
    chosen, candidates = choose_checkpoint(run, lambda: SignTask(VALIDATION_SEED, seeds), episodes=5)
    assert chosen.name == "latest.pt" and chosen.path == run.latest
    scores = {c.name: c.validation["success_rate"] for c in candidates}
    assert scores == {"best.pt": 0.0, "latest.pt": 1.0}
    assert {c.name: c.training for c in candidates} == {"best.pt": 1.0, "latest.pt": None}
    assert sorted(seeds) == sorted(2 * list(range(VALIDATION_SEED, VALIDATION_SEED + 5)))


def test_best_wins_when_it_validates_better_and_ties_go_to_the_longer_trained(tmp_path):
    run = run_with(tmp_path, best_direction=1.0, latest_direction=-1.0)
    chosen, _ = choose_checkpoint(run, lambda: SignTask(10 ** 12, []), episodes=3)
    assert chosen.name == "best.pt"
    tie = run_with(tmp_path / "tie", best_direction=1.0, latest_direction=1.0)
    chosen, _ = choose_checkpoint(tie, lambda: SignTask(10 ** 12, []), episodes=3)
    assert chosen.name == "latest.pt"


def test_a_run_without_checkpoints_or_episodes_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        choose_checkpoint(Run(tmp_path / "empty"), lambda: SignTask(0, []), episodes=3)
    with pytest.raises(ValueError, match="at least one episode"):
        choose_checkpoint(Run(tmp_path / "empty"), lambda: SignTask(0, []), episodes=0)


def test_a_behavioural_cloning_run_is_chosen_from_the_same_way(tmp_path):
    run = Run(tmp_path / "bc")
    run.record_evaluation(bc_pushing(1.0, 100), {"env_steps": 0, "bc_steps": 100, "success_rate": 1.0,
                                                 "mean_return": 1.0})
    run.save(bc_pushing(-1.0, 200))
    chosen, candidates = choose_checkpoint(run, lambda: SignTask(VALIDATION_SEED, []), episodes=4)
    assert chosen.name == "latest.pt" and isinstance(chosen.agent, BCAgent)
    assert {c.name: (c.steps, c.validation["success_rate"]) for c in candidates} == {"best.pt": (100, 0.0),
                                                                                      "latest.pt": (200, 1.0)}
    assert "200 gradient steps" in chosen.line()
