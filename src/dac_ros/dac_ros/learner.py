"""The online learner's logic, free of ROS: N simulators, one agent, one replay buffer.

The ``dac_learner`` node feeds :class:`OnlineLearner` what arrives (reset
responses, transitions) and carries out what it returns (:class:`Reset` and
:class:`Command` requests); everything that decides anything lives here, so it
is tested without a ROS graph.

Schedule, matching the in-process trainer (``dac_ros.core.training``): training
episode ``k`` (counted over all simulators, in the order they start) resets with
seed ``train_seed + k``; when the agent's environment steps pass the next
evaluation point, every simulator finishes its training episode and then runs
evaluation episodes (no exploration noise, ``evaluation=True`` in the reset,
seeds ``eval_seed + i`` for ``i < eval_episodes``) until all are done;
training then resumes. Evaluation steps never enter the replay buffer and
count no environment steps. Updates are booked by the agent's own schedule
(after each episode, or per step) and run by the caller through
:meth:`OnlineLearner.run_updates`; while more than ``max_update_lag`` are
owed, simulators wait (the control loop never runs ahead of learning by more
than that).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dac_ros.core.training import LoopConfig, next_eval_step


@dataclass(frozen=True)
class Reset:
    """Ask simulator ``sim`` to start an episode."""

    sim: str
    seed: int
    evaluation: bool


@dataclass(frozen=True)
class Command:
    """Send ``action`` (act_dim,) in [-1, 1] to simulator ``sim``."""

    sim: str
    action: np.ndarray


Output = Reset | Command


@dataclass
class OnlineConfig:
    """Settings of an online run (the node's parameters map onto these)."""

    loop: LoopConfig = field(default_factory=LoopConfig)
    max_update_lag: int = 100
    """Simulators wait while more than this many updates are owed (0: strictly alternate like in-process)."""
    max_steps_per_episode: int = 10_000
    """A sanity bound: a training episode longer than this is a simulator without a time limit."""


@dataclass
class _Sim:
    name: str
    phase: str = "idle"            # idle | resetting | running | waiting
    episode_id: int | None = None
    evaluation: bool = False
    obs: np.ndarray | None = None
    step: int = 0
    episode_return: float = 0.0
    seed: int = 0


class RejectedTransition(ValueError):
    """A transition that must not enter any buffer; the message says why."""


class OnlineLearner:
    """Drives simulators for one agent (see the module docstring)."""

    def __init__(self, agent: Any, sims: list[str], obs_dim: int, act_dim: int, config: OnlineConfig):
        if not sims or len(set(sims)) != len(sims):
            raise ValueError(f"need distinct simulator names, got {sims}")
        self.agent, self.cfg = agent, config
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.sims = {name: _Sim(name) for name in sims}
        self.training_episodes_started = agent.episodes
        # A fresh agent is evaluated before training, as in-process.
        self.next_eval = next_eval_step(agent.env_steps, config.loop) if agent.env_steps > 0 else 0
        self.eval_started = 0          # evaluation episodes handed out in the current evaluation
        self.eval_results: list[tuple[bool, float, int]] = []   # (success, return, length)
        self.evaluations: list[dict[str, Any]] = []
        self.new_evaluations: list[dict[str, Any]] = []       # not yet taken by the caller
        self.final_evaluation_done = False
        self.finished = False

    # ------------------------------------------------------------------ state

    @property
    def done_training(self) -> bool:
        return self.agent.env_steps >= self.cfg.loop.total_steps

    @property
    def evaluation_due(self) -> bool:
        """An evaluation is due or running (training episodes finish, then evaluation episodes run)."""
        return not self.final_evaluation_done and (self.agent.env_steps >= self.next_eval or self.done_training)

    def _lagging(self) -> bool:
        return self.agent.pending_updates > self.cfg.max_update_lag

    def updates_allowed(self) -> bool:
        """Updates run except during evaluation episodes (the evaluated policy stays fixed)."""
        return not any(s.evaluation and s.phase in ("resetting", "running") for s in self.sims.values())

    # ------------------------------------------------------------------ decisions

    def start(self) -> list[Output]:
        """The first resets, one per simulator (or evaluation first, as in-process, for a fresh agent)."""
        return [out for sim in self.sims.values() for out in self._next_episode(sim)]

    def _next_episode(self, sim: _Sim) -> list[Output]:
        """What ``sim`` does once its episode is over: evaluate, train, or stop."""
        loop = self.cfg.loop
        sim.phase = "idle"
        if self.finished:
            return []
        if self.evaluation_due:
            if self.agent.pending_updates > 0:
                return []  # evaluate the policy after its updates, as in-process; poll() starts it
            if self.eval_started < loop.eval_episodes:
                seed = loop.eval_seed + self.eval_started
                self.eval_started += 1
                return self._reset(sim, seed, evaluation=True)
            return self._maybe_finish_evaluation()
        if self.done_training:
            self.finished = all(s.phase == "idle" for s in self.sims.values())
            return []
        seed = loop.train_seed + self.training_episodes_started
        self.training_episodes_started += 1
        return self._reset(sim, seed, evaluation=False)

    def _reset(self, sim: _Sim, seed: int, evaluation: bool) -> list[Output]:
        sim.phase, sim.evaluation, sim.episode_id, sim.obs = "resetting", evaluation, None, None
        sim.step, sim.episode_return, sim.seed = 0, 0.0, int(seed)
        return [Reset(sim.name, int(seed), evaluation)]

    def _maybe_finish_evaluation(self) -> list[Output]:
        loop = self.cfg.loop
        if len(self.eval_results) < loop.eval_episodes or any(s.phase != "idle" for s in self.sims.values()):
            return []
        successes = [s for s, _, _ in self.eval_results]
        returns = [r for _, r, _ in self.eval_results]
        lengths = [n for _, _, n in self.eval_results]
        row = {"env_steps": self.agent.env_steps, "episodes": self.agent.episodes,
               # The same keys as the in-process trainer's evaluations (EvalResult.as_dict).
               "success_rate": float(np.mean(successes)), "mean_return": float(np.mean(returns)),
               "std_return": float(np.std(returns)), "mean_length": float(np.mean(lengths))}
        self.evaluations.append(row)
        self.new_evaluations.append(row)
        self.eval_results, self.eval_started = [], 0
        if self.done_training:
            self.final_evaluation_done = True
        self.next_eval = next_eval_step(self.agent.env_steps, loop)
        outputs: list[Output] = []
        for sim in self.sims.values():
            outputs += self._next_episode(sim)
        return outputs

    def poll(self) -> list[Output]:
        """Called after updates ran: release simulators that waited on the backlog."""
        outputs: list[Output] = []
        for sim in self.sims.values():
            if sim.phase == "waiting" and not self._lagging():
                outputs += self._act(sim)
            elif sim.phase == "idle" and not self.finished and self.agent.pending_updates == 0:
                outputs += self._next_episode(sim)
        return outputs

    def on_reset(self, sim_name: str, success: bool, episode_id: int, observation: np.ndarray) -> list[Output]:
        """The reset requested for ``sim_name`` was answered."""
        sim = self.sims[sim_name]
        if sim.phase != "resetting":
            return []
        if not success:
            return self._reset(sim, sim.seed, sim.evaluation)  # ask again; the node logs why it failed
        obs = self._check_obs(observation, "initial observation")
        sim.phase, sim.episode_id, sim.obs = "running", int(episode_id), obs
        return self._act(sim)

    def _check_obs(self, obs: Any, what: str) -> np.ndarray:
        arr = np.asarray(obs, dtype=np.float32)
        if arr.shape != (self.obs_dim,):
            raise RejectedTransition(f"{what} has {arr.size} entries, expected {self.obs_dim}")
        if not np.all(np.isfinite(arr)):
            raise RejectedTransition(f"{what} holds NaN or inf")
        return arr

    def on_transition(self, sim_name: str, episode_id: int, step: int, observation: Any, action: Any,
                      next_observation: Any, terminated: bool, truncated: bool, reward: float) -> list[Output]:
        """One simulator step. Raises RejectedTransition for anything that must not be learned from."""
        sim = self.sims.get(sim_name)
        if sim is None:
            raise RejectedTransition(f"transition from unknown simulator {sim_name!r}")
        if sim.phase != "running" or episode_id != sim.episode_id:
            raise RejectedTransition(f"transition of episode {episode_id} on {sim_name!r}, which is not the "
                                     f"running episode ({sim.episode_id})")
        if step != sim.step:
            raise RejectedTransition(f"step {step} of episode {episode_id} on {sim_name!r}; expected {sim.step}")
        obs = self._check_obs(observation, "observation")
        next_obs = self._check_obs(next_observation, "next observation")
        act = np.asarray(action, dtype=np.float32)
        if act.shape != (self.act_dim,) or not np.all(np.isfinite(act)) or np.any(np.abs(act) > 1.0 + 1e-6):
            raise RejectedTransition(f"action {act.tolist()} is not {self.act_dim} finite values in [-1, 1]")
        sim.step += 1
        sim.episode_return += float(reward)
        ended = bool(terminated or truncated)
        if not sim.evaluation:
            if self.done_training:
                # Another simulator used up the step budget: this episode is cut, its step unused.
                return self._next_episode(sim)
            self.agent.observe(obs, act, next_obs, bool(terminated), bool(truncated), reward=float(reward))
            if not ended and (self.done_training or sim.step >= self.cfg.max_steps_per_episode):
                self.agent.end_episode()  # cut by the budget (or a simulator without a time limit)
                ended = True
        sim.obs = next_obs
        if not ended:
            return self._act(sim)
        if sim.evaluation:
            self.eval_results.append((bool(terminated), sim.episode_return, sim.step))
        return self._next_episode(sim)

    def _act(self, sim: _Sim) -> list[Output]:
        if not sim.evaluation and self._lagging():
            sim.phase = "waiting"
            return []
        sim.phase = "running"
        assert sim.obs is not None
        action = self.agent.act(sim.obs, explore=not sim.evaluation)
        return [Command(sim.name, np.asarray(action, dtype=np.float32))]

    def run_updates(self, max_updates: int) -> dict[str, float]:
        """Run up to ``max_updates`` of the owed updates; returns their statistics."""
        owed = self.agent.pending_updates
        if owed <= 0 or max_updates <= 0 or not self.updates_allowed():
            return {}
        return self.agent.update(min(owed, max_updates))
