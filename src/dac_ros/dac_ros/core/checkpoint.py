"""A DAC agent's checkpoint: everything needed to resume it, as tensors and plain containers only
(for ``torch.save`` and ``torch.load(weights_only=True)``).

Layout (format 1): ``format``, ``kind`` ("dac"), ``obs_dim``, ``act_dim``, ``seed``, ``config``
(:meth:`AgentConfig.to_dict`); the TD3 networks and optimisers (:data:`dac_ros.core.td3.STATE_KEYS`);
``discriminator`` and ``discriminator_optimizer`` when there is one; ``counters``; ``torch_rng``
and ``numpy_rng``; ``normalizer``, ``expert`` and (optionally) ``replay`` when present.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

from dac_ros.core.buffers import TransitionBuffer
from dac_ros.core.device import to_cpu
from dac_ros.core.normalization import ObservationNormalizer

if TYPE_CHECKING:
    from dac_ros.core.agent import DACAgent

CHECKPOINT_FORMAT = 1


def agent_state(agent: "DACAgent", include_replay: bool = False) -> dict[str, Any]:
    """The checkpoint of ``agent``; with ``include_replay`` its replay buffer too (to resume exactly)."""
    state: dict[str, Any] = {
        "format": CHECKPOINT_FORMAT, "kind": "dac",
        "obs_dim": agent.obs_dim, "act_dim": agent.act_dim, "seed": agent.seed,
        "config": agent.config.to_dict(),
        **agent.td3.state_dict(),
        "counters": {"env_steps": agent.env_steps, "episodes": agent.episodes, "td3_steps": agent.td3.steps,
                     "actor_steps": agent.td3.actor_steps, "discriminator_steps": agent.discriminator_steps,
                     "episode_steps": agent._episode_steps, "owed": agent._owed, "owed_td3": agent._owed_td3},
        "torch_rng": agent.generator.get_state(),
        "numpy_rng": agent.rng.bit_generator.state,
    }
    if agent.reward_model is not None:
        state.update(agent.reward_model.state_dict())
    if agent.normalizer is not None:
        state["normalizer"] = agent.normalizer.state_dict()
    if agent.expert is not None:
        state["expert"] = agent.expert.state_dict()
    if include_replay:
        state["replay"] = agent.replay.state_dict()
    return to_cpu(state)   # loads on any machine, whatever device the agent ran on


def load_agent_state(agent: "DACAgent", state: dict[str, Any]) -> None:
    """Restore ``agent`` (built with the checkpoint's dimensions) from :func:`agent_state`'s output:
    networks, optimisers, counters, randomness, buffers."""
    if state.get("format") != CHECKPOINT_FORMAT or state.get("kind") != "dac":
        raise ValueError("not a DAC agent checkpoint of this format")
    if (state["obs_dim"], state["act_dim"]) != (agent.obs_dim, agent.act_dim):
        raise ValueError(f"checkpoint dims ({state['obs_dim']}, {state['act_dim']}) differ from the agent's")
    agent.td3.load_state_dict(state)
    if agent.reward_model is not None:
        agent.reward_model.load_state_dict(state)
    if "normalizer" in state:
        agent.normalizer = ObservationNormalizer.from_state_dict(state["normalizer"])
    if "expert" in state:
        agent.expert = TransitionBuffer(agent.obs_dim + 1, agent.act_dim, int(state["expert"]["capacity"]),
                                        agent.generator, agent.device)
        agent.expert.load_state_dict(state["expert"])
    if "replay" in state:
        agent.replay.load_state_dict(state["replay"])
    c = state["counters"]
    agent.env_steps, agent.episodes = int(c["env_steps"]), int(c["episodes"])
    agent.td3.steps, agent.td3.actor_steps = int(c["td3_steps"]), int(c["actor_steps"])
    if agent.reward_model is not None:
        agent.reward_model.steps = int(c["discriminator_steps"])
    agent._episode_steps, agent._owed = int(c["episode_steps"]), float(c["owed"])
    agent._owed_td3 = float(c.get("owed_td3", c["owed"]))
    agent.generator.set_state(state["torch_rng"])
    agent.rng.bit_generator.state = state["numpy_rng"]
