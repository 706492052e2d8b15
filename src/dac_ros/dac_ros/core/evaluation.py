"""Evaluation as in the paper: episodes without exploration noise, success rate and normalised return."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

Policy = Callable[[np.ndarray], np.ndarray]


@dataclass
class EvalResult:
    """Outcome of :func:`evaluate` over ``episodes`` episodes.

    Attributes:
        success_rate: fraction of episodes whose last ``info["success"]`` was true.
        mean_return, std_return: undiscounted environment return.
        mean_length: steps per episode.
        returns: per-episode returns.
        cut_after: the episodes run, when the evaluation gave up before ``episodes`` (``give_up_below``):
            the success rate then counts the others as failures (a lower bound); the other figures
            are over the episodes run. ``None``: every episode ran.
    """

    success_rate: float
    mean_return: float
    std_return: float
    mean_length: float
    returns: list[float] = field(default_factory=list)
    cut_after: int | None = None

    @classmethod
    def of(cls, successes: list[bool], returns: list[float], lengths: list[int], episodes: int) -> EvalResult:
        """The result of the episodes that ran (in order) of an evaluation of ``episodes``: fewer ran
        when it gave up (``cut_after``)."""
        r = np.asarray(returns, dtype=float)
        return cls(sum(successes) / episodes, float(r.mean()), float(r.std()), float(np.mean(lengths)),
                   list(returns), cut_after=None if len(returns) >= episodes else len(returns))

    def normalized_return(self, random_return: float | None, expert_return: float | None) -> float | None:
        """``(R - R_random) / (R_expert - R_random)``: 0 = random policy, 1 = expert (paper's score)."""
        if random_return is None or expert_return is None or expert_return == random_return:
            return None
        return (self.mean_return - random_return) / (expert_return - random_return)

    def as_dict(self) -> dict[str, Any]:
        row = {"success_rate": self.success_rate, "mean_return": self.mean_return,
               "std_return": self.std_return, "mean_length": self.mean_length}
        return row if self.cut_after is None else {**row, "cut_after": self.cut_after}


def cannot_reach(successes: int, finished: int, episodes: int, target: float) -> bool:
    """An evaluation of ``episodes`` episodes, ``successes`` of the ``finished`` ones successful, can
    no longer reach a success rate of ``target`` even if every other episode succeeds."""
    return (successes + episodes - finished) / episodes < target


def evaluate(env: Any, policy: Policy, episodes: int, seed: int, give_up_below: float | None = None) -> EvalResult:
    """Run ``episodes`` episodes of ``policy`` on a gymnasium ``env``, episode ``i`` reset with
    seed ``seed + i`` (the same set of starts at every evaluation). ``give_up_below``: stop as soon
    as the success rate can no longer reach it (:func:`cannot_reach`; ``EvalResult.cut_after``)."""
    returns, lengths, successes = [], [], []
    for i in range(episodes):
        if give_up_below is not None and cannot_reach(sum(successes), i, episodes, give_up_below):
            break
        obs, info = env.reset(seed=seed + i)
        total, steps, done = 0.0, 0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            total += float(reward)
            steps += 1
            done = terminated or truncated
        returns.append(total)
        lengths.append(steps)
        successes.append(bool(info.get("success", False)))
    return EvalResult.of(successes, returns, lengths, episodes)


def version_field(policy_version: int | None) -> dict[str, int]:
    """The ``policy_version`` entry of an evaluation row (none for an agent without one)."""
    return {} if policy_version is None else {"policy_version": int(policy_version)}


def repeat_if_unchanged(earlier: list[dict[str, Any]], policy_version: int | None, env_steps: int,
                        episodes: int) -> dict[str, Any] | None:
    """The row of an evaluation that need not run, or None (run it).

    An evaluation is a function of the noise-free policy alone (the same starts every time, no
    noise, a deterministic simulator), and a DAC agent's policy changes only when its actor takes
    a step (``DACAgent.policy_version``). So when the last evaluation's row carries the same
    ``policy_version``, this one would find what that one found: its row is repeated for the new
    step count, marked ``repeated`` (the early stop does not count it as another evaluation in a
    row). Before the actor's first update (the warm-up) this saves every evaluation but the
    first. ``policy_version`` None (an agent without one): always run it. The callers always
    run a run's last evaluation.
    """
    if policy_version is None or not earlier or earlier[-1].get("policy_version") != policy_version:
        return None
    return {**earlier[-1], "env_steps": int(env_steps), "episodes": int(episodes), "repeated": True}


def random_policy(action_dim: int, seed: int) -> Policy:
    """Uniform actions in ``[-1, 1]^action_dim`` (the paper's 0 of the normalised score)."""
    rng = np.random.default_rng(seed)
    return lambda obs: rng.uniform(-1.0, 1.0, action_dim).astype(np.float32)
