"""Which checkpoint to deploy, chosen on layouts of its own.

A run (DAC's or BC's) leaves two candidates: ``best.pt``, the agent at its best evaluation,
and ``latest.pt``, the agent at the end. The learner's evaluations picked ``best.pt`` out of
many, on the same few layouts each time, so its figure flatters it. Here each candidate is
scored afresh on the validation layouts (:data:`dac_ros.tasks.VALIDATION_SEED`), which neither
training nor those evaluations used, and the better one is chosen; on a tie, the one trained
longer. A figure to report then comes from a third set, the held-out layouts, which chose
nothing.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from dac_ros.core.agent import DACAgent
from dac_ros.core.bc import BCAgent
from dac_ros.run_dir import Run, load_checkpoint
from dac_ros.tasks import VALIDATION_SEED


@dataclass(frozen=True)
class Candidate:
    """One checkpoint, its agent (loaded once, to score and then to use) and how it scored:
    ``training`` (its evaluation during training, if it had one) and ``validation`` (the rows
    of :meth:`EvalResult.as_dict`)."""

    name: str
    path: Path
    agent: Any = field(repr=False, compare=False)
    training: float | None = None
    validation: dict[str, Any] = field(default_factory=dict)

    @property
    def steps(self) -> int:
        """How long it trained: env steps (DAC) or gradient steps (BC)."""
        return int(self.agent.steps if isinstance(self.agent, BCAgent) else self.agent.env_steps)

    @property
    def unit(self) -> str:
        return "gradient steps" if isinstance(self.agent, BCAgent) else "env steps"

    def line(self) -> str:
        trained = "" if self.training is None else f", {self.training:.2f} during training"
        return (f"{self.name} ({self.steps} {self.unit}): validation success "
                f"{self.validation['success_rate']:.2f}{trained}")


def load_agent(state: dict[str, Any]) -> Any:
    """The agent a checkpoint holds: a :class:`BCAgent` (``kind`` ``"bc"``) or a :class:`DACAgent`."""
    return BCAgent.from_state_dict(state) if state.get("kind") == "bc" else DACAgent.from_state_dict(state)


def score(agent: Any, make_env: Callable[[], Any], episodes: int, seed: int) -> dict[str, Any]:
    """``agent``'s noise-free policy on ``episodes`` layouts (seeds ``seed + i``) of a fresh
    environment from ``make_env``: the keys of :meth:`EvalResult.as_dict`."""
    from dac_ros.core.evaluation import evaluate

    env = make_env()
    try:
        return evaluate(env, lambda obs: agent.act(obs, explore=False), episodes, seed).as_dict()
    finally:
        env.close()


def choose_checkpoint(run: Run, make_env: Callable[[], Any], episodes: int,
                      seed: int = VALIDATION_SEED) -> tuple[Candidate, list[Candidate]]:
    """Score ``run``'s ``best.pt`` and ``latest.pt`` on ``episodes`` validation layouts (seeds
    ``seed + i``) in an environment from ``make_env``; returns the chosen one and all of them."""
    if episodes < 1:
        raise ValueError(f"validation needs at least one episode, got {episodes}")
    candidates = []
    for name, path in (("best.pt", run.best), ("latest.pt", run.latest)):
        if not path.exists():
            continue
        state = load_checkpoint(path)
        agent = load_agent(state)
        training = state.get("evaluation", {}).get("success_rate")
        candidates.append(Candidate(name, path, agent, None if training is None else float(training),
                                    score(agent, make_env, episodes, seed)))
    if not candidates:
        raise FileNotFoundError(f"{run.checkpoints}: no checkpoint to choose from")
    chosen = max(candidates, key=lambda c: (c.validation["success_rate"], c.validation["mean_return"], c.steps))
    return chosen, candidates
