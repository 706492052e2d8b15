"""Behavioural cloning baseline: the TD3-shaped actor regressed onto expert actions (MSE)."""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import torch

from dac_ros.core import losses
from dac_ros.core.absorbing import add_indicator, expert_transitions
from dac_ros.core.config import BCConfig
from dac_ros.core.episodes import Episode
from dac_ros.core.networks import Actor, adam
from dac_ros.core.normalization import ObservationNormalizer

CHECKPOINT_FORMAT = 1


def cloning_steps(actor: torch.nn.Module, optimizer: torch.optim.Optimizer, obs: torch.Tensor,
                  actions: torch.Tensor, steps: int, batch_size: int, generator: torch.Generator) -> float:
    """``steps`` Adam steps of ``actor`` on the squared action error of minibatches drawn uniformly
    (with replacement, by ``generator``) from ``obs (N, obs_dim)`` and ``actions (N, act_dim)``;
    returns the mean loss."""
    total = 0.0
    for _ in range(steps):
        index = torch.randint(len(obs), (batch_size,), generator=generator).to(obs.device)
        loss = losses.cloning_loss(actor(obs[index]), actions[index])
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        total += float(loss.detach())
    return total / max(steps, 1)


class BCAgent:
    """Same ``act`` / ``update`` / ``state_dict`` face as :class:`~dac_ros.core.agent.DACAgent`.

    Args:
        obs_dim, act_dim: dimensions (observation without the indicator).
        config: settings.
        expert_episodes: the demonstrations (absorbing rows are not used).
        subsampling: keep every N-th expert step (random offset per episode), as the
            imitation learners see them.
        seed: fixes initialisation, subsampling and minibatches.
    """

    def __init__(self, obs_dim: int, act_dim: int, config: BCConfig | None = None,
                 expert_episodes: Sequence[Episode] | None = None, subsampling: int = 1, seed: int = 0):
        self.config = config = BCConfig() if config is None else config
        self.obs_dim, self.act_dim, self.seed, self.subsampling = int(obs_dim), int(act_dim), seed, subsampling
        self.generator = torch.Generator().manual_seed(seed)
        self.actor = Actor(obs_dim + 1, act_dim, config.hidden, self.generator)
        self.optimizer = adam(list(self.actor.parameters()), config.lr)
        self.normalizer: ObservationNormalizer | None = None
        self.steps = 0
        self.obs = torch.zeros(0, obs_dim + 1)
        self.actions = torch.zeros(0, act_dim)
        if expert_episodes:
            data = expert_transitions(list(expert_episodes), absorbing=False, subsampling=subsampling,
                                      rng=np.random.default_rng([seed, 1]))
            obs = data.observations
            if config.normalize_observations:
                self.normalizer = ObservationNormalizer.from_transitions(
                    expert_transitions(list(expert_episodes), absorbing=False))
                obs = self.normalizer(obs)
            self.obs, self.actions = torch.from_numpy(obs), torch.from_numpy(data.actions)

    @torch.no_grad()
    def act(self, obs: np.ndarray, explore: bool = False) -> np.ndarray:
        """``(obs_dim,)`` -> ``(act_dim,)`` in ``[-1, 1]``; ``explore`` is ignored (BC is deterministic)."""
        x = add_indicator(np.asarray(obs, np.float32)[None])
        if self.normalizer is not None:
            x = self.normalizer(x)
        return self.actor(torch.from_numpy(x))[0].numpy().astype(np.float32)

    def update(self, num_updates: int = 1) -> dict[str, float]:
        """``num_updates`` Adam steps on the mean squared action error; returns ``bc_loss``."""
        if len(self.obs) == 0:
            raise RuntimeError("behavioural cloning needs expert episodes")
        loss = cloning_steps(self.actor, self.optimizer, self.obs, self.actions, num_updates,
                             self.config.batch_size, self.generator)
        self.steps += num_updates
        return {"bc_loss": loss, "bc_steps": self.steps}

    def state_dict(self, include_replay: bool = False) -> dict[str, Any]:
        state: dict[str, Any] = {"format": CHECKPOINT_FORMAT, "kind": "bc", "obs_dim": self.obs_dim,
                                 "act_dim": self.act_dim, "seed": self.seed, "subsampling": self.subsampling,
                                 "config": {"hidden": list(self.config.hidden), "lr": self.config.lr,
                                            "batch_size": self.config.batch_size,
                                            "normalize_observations": self.config.normalize_observations},
                                 "actor": self.actor.state_dict(), "optimizer": self.optimizer.state_dict(),
                                 "steps": self.steps, "obs": self.obs, "actions": self.actions,
                                 "torch_rng": self.generator.get_state()}
        if self.normalizer is not None:
            state["normalizer"] = self.normalizer.state_dict()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("format") != CHECKPOINT_FORMAT or state.get("kind") != "bc":
            raise ValueError("not a BC checkpoint of this format")
        self.actor.load_state_dict(state["actor"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.steps, self.obs, self.actions = int(state["steps"]), state["obs"], state["actions"]
        if "normalizer" in state:
            self.normalizer = ObservationNormalizer.from_state_dict(state["normalizer"])
        self.generator.set_state(state["torch_rng"])

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> "BCAgent":
        c = state["config"]
        config = BCConfig(hidden=tuple(c["hidden"]), lr=c["lr"], batch_size=c["batch_size"],
                          normalize_observations=c["normalize_observations"])
        agent = cls(state["obs_dim"], state["act_dim"], config, None, state["subsampling"], state["seed"])
        agent.load_state_dict(state)
        return agent
