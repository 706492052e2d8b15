"""The DAC agent: TD3 with an off-policy discriminator and learned absorbing-state rewards.

This is the only face a node or the trainer sees:

* :meth:`DACAgent.act` maps a raw observation (no indicator) to an action in ``[-1, 1]``;
* :meth:`DACAgent.observe` takes one environment step, wraps it for absorbing states
  and stores it; it also books the updates the schedule owes;
* :meth:`DACAgent.update` runs those updates (discriminator steps, then TD3 steps) and
  returns statistics;
* :meth:`DACAgent.state_dict` / :meth:`DACAgent.load_state_dict` hold tensors and plain
  containers only, for ``torch.save`` / ``torch.load(weights_only=True)``.

The agent holds the data (expert and replay buffers, observation statistics), the
randomness and the schedule; its parts do the learning: :class:`~dac_ros.core.td3.TD3`
and :class:`~dac_ros.core.discriminator.AdversarialReward`. Checkpoints are
:mod:`dac_ros.core.checkpoint`'s.

The paper's schedule (appendix A): after each episode of ``T`` steps, ``T``
discriminator steps and then ``T`` TD3 steps. The per-step schedule books
``updates_per_step`` of each per environment step instead, for live streams.
Rewards are never stored: every TD3 batch is scored by the latest discriminator (the batches of
consecutive TD3 steps together, in one pass).
"""
from __future__ import annotations

from typing import Any, Iterator, Sequence

import numpy as np
import torch

from dac_ros.core import losses
from dac_ros.core.absorbing import Transitions, absorbing_state, add_indicator, expert_transitions, wrap_arrays
from dac_ros.core.bc import cloning_steps
from dac_ros.core.buffers import TransitionBuffer
from dac_ros.core.checkpoint import agent_state, load_agent_state
from dac_ros.core.config import AgentConfig
from dac_ros.core.device import resolve_device
from dac_ros.core.discriminator import AdversarialReward
from dac_ros.core.episodes import Episode
from dac_ros.core.networks import adam
from dac_ros.core.normalization import ObservationNormalizer
from dac_ros.core.td3 import TD3


#: TD3 steps scored in one discriminator pass at most: bounds the rows held at once (the TD3 steps
#: of a 1000-step MuJoCo episode would otherwise gather all their batches together).
SCORED_TOGETHER = 100


class _Stats:
    """Running means of scalar statistics over one :meth:`DACAgent.update` call."""

    def __init__(self) -> None:
        self.sums: dict[str, float] = {}
        self.counts: dict[str, int] = {}

    def add(self, values: dict[str, float | torch.Tensor]) -> None:
        for k, v in values.items():
            self.sums[k] = self.sums.get(k, 0.0) + float(v)
            self.counts[k] = self.counts.get(k, 0) + 1

    def means(self) -> dict[str, float]:
        return {k: self.sums[k] / self.counts[k] for k in self.sums}


class DACAgent:
    """DAC (or one of its variants, see :func:`dac_ros.core.config.variant`).

    Args:
        obs_dim: size of the environment's observation (without the indicator).
        act_dim: size of the action; actions live in ``[-1, 1]``.
        config: the agent's settings.
        expert_episodes: demonstrations; needed (here, through :meth:`add_expert_episodes` or
            :meth:`load_state_dict`) before the first update unless the discriminator is fixed
            or ``config.reward == "env"``.
        seed: fixes network initialisation, sampling, exploration and subsampling.
    """

    def __init__(self, obs_dim: int, act_dim: int, config: AgentConfig | None = None,
                 expert_episodes: Sequence[Episode] | None = None, seed: int = 0):
        self.config = config = AgentConfig() if config is None else config
        self.obs_dim, self.act_dim, self.seed = int(obs_dim), int(act_dim), int(seed)
        self.device = resolve_device(config.device)
        self.generator = torch.Generator().manual_seed(seed)   # on the CPU: the same draws on every device
        self.rng = np.random.default_rng(seed)
        wrapped = self.obs_dim + 1
        self.td3 = TD3(wrapped, act_dim, config.td3, config.absorbing, self.generator, self.device)
        self.reward_model = AdversarialReward(wrapped, act_dim, config, self.generator, self.device) \
            if config.imitation else None
        self.normalizer: ObservationNormalizer | None = None
        self.expert: TransitionBuffer | None = None
        if expert_episodes:
            self.add_expert_episodes(expert_episodes)
        self.replay = TransitionBuffer(wrapped, act_dim, config.replay_capacity, self.generator, self.device)

        self.env_steps = 0  # environment steps observed
        self.episodes = 0  # episodes ended
        self._episode_steps = 0  # steps of the episode in progress
        self._owed = 0.0  # discriminator steps booked by the schedule, not yet run
        self._owed_td3 = 0.0  # TD3 steps booked, not yet run (they follow their batch's discriminator steps)
        #: TD3 steps whose batches are scored in one discriminator pass (1: each on its own). Not a
        #: learning setting: any value gives the same networks.
        self.scored_together = SCORED_TOGETHER

    @property
    def td3_steps(self) -> int:
        """Critic updates so far."""
        return self.td3.steps

    @property
    def actor_steps(self) -> int:
        return self.td3.actor_steps

    @property
    def policy_version(self) -> int:
        """Changes whenever the noise-free policy may have: the actor updates so far (the observation
        normaliser is fixed). Evaluations of one version find the same (``repeat_if_unchanged``)."""
        return self.td3.actor_steps

    @property
    def discriminator_steps(self) -> int:
        return 0 if self.reward_model is None else self.reward_model.steps

    # ----------------------------------------------------------------- data in
    def add_expert_episodes(self, episodes: Sequence[Episode]) -> None:
        """Add demonstrations to the expert buffer (e.g. live ones arriving over ROS).

        Observation statistics for normalisation are those of the first demonstrations.
        """
        episodes, cfg = list(episodes), self.config
        for ep in episodes:
            if (ep.obs_dim, ep.act_dim) != (self.obs_dim, self.act_dim):
                raise ValueError(f"expert episode of dims ({ep.obs_dim}, {ep.act_dim}) for an agent of "
                                 f"({self.obs_dim}, {self.act_dim})")
        first = self.expert is None
        rng = np.random.default_rng([self.seed, 1] if first else [self.seed, 2, len(self.expert)])
        data = expert_transitions(episodes, absorbing=cfg.absorbing, subsampling=cfg.subsampling, rng=rng,
                                  keep_idle=cfg.keep_idle_expert_steps, idle_action=cfg.idle_action,
                                  absorbing_weight=cfg.expert_absorbing_weight)
        if first and cfg.normalize_observations:
            stats = expert_transitions(episodes, absorbing=cfg.absorbing, subsampling=1,
                                       keep_idle=cfg.keep_idle_expert_steps, idle_action=cfg.idle_action)
            self.normalizer = ObservationNormalizer.from_transitions(stats)
        if self.normalizer is not None:
            data = self.normalizer.transitions(data)
        old = None if first else self.expert.state_dict()["data"]
        kept = 0 if old is None else old.shape[0]
        self.expert = TransitionBuffer(self.obs_dim + 1, self.act_dim, kept + data.size, self.generator, self.device)
        if old is not None:
            self.expert.load_state_dict({"data": old, "next": kept, "capacity": self.expert.capacity})
        self.expert.add(data)
        if first and cfg.bc_pretrain_steps > 0:
            self._pretrain_actor(cfg.bc_pretrain_steps)

    def _pretrain_actor(self, steps: int) -> None:
        """``steps`` behavioural-cloning steps of the actor (and its target) on the expert buffer's
        ordinary rows (absorbing ones have no action to copy), with an Adam of its own."""
        rows = self.expert.all()
        keep = losses.actor_weights(rows.masks).bool()
        actor = self.td3.actor
        cloning_steps(actor, adam(list(actor.parameters()), self.config.td3.actor_lr), rows.obs[keep].to(self.device),
                      rows.act[keep].to(self.device), steps, self.config.td3.batch_size, self.generator)
        self.td3.actor_target.load_state_dict(actor.state_dict())

    def observe(self, obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, terminated: bool,
                truncated: bool, reward: float = 0.0) -> None:
        """Store one environment step and book the updates it earns.

        Args:
            obs, next_obs: ``(obs_dim,)`` raw observations (no indicator).
            action: ``(act_dim,)`` the action taken, in ``[-1, 1]``.
            terminated: ``next_obs`` is a true terminal state (adds the absorbing transition).
            truncated: the episode was cut here by a time limit (no absorbing transition;
                the step bootstraps like any other).
            reward: the environment's reward, used only by ``reward="env"``.
        """
        step = wrap_arrays(np.asarray(obs, np.float32)[None], np.asarray(action, np.float32).reshape(1, -1),
                           np.asarray(next_obs, np.float32)[None], np.array([reward], np.float32),
                           bool(terminated), self.config.absorbing)
        self.add_transitions(step)
        self.env_steps += 1
        self._episode_steps += 1
        if self.config.schedule == "step" and self.env_steps >= self.config.start_steps:
            self._book(self.config.updates_per_step * self._earning(1))
        if terminated or truncated:
            self.end_episode()

    def end_episode(self) -> None:
        """Close the episode for the schedule (``observe`` does on ``terminated`` or ``truncated``;
        call it when a stream is cut otherwise: a step budget, an operator). Stores nothing."""
        if self._episode_steps == 0:
            return
        if self.config.schedule == "episode" and self.env_steps >= self.config.start_steps:
            self._book(self._earning(self._episode_steps))
        self._episode_steps = 0
        self.episodes += 1

    def _earning(self, steps: int) -> int:
        """The env steps that earn updates when the last ``steps`` of them are booked: those ``steps``, or
        (``catch_up``) every env step so far when they are the first past ``start_steps``."""
        first = self.env_steps - steps < self.config.start_steps
        return self.env_steps if self.config.catch_up and first else steps

    def _book(self, updates: float) -> None:
        self._owed += updates        # discriminator steps owed
        self._owed_td3 += updates    # TD3 steps owed

    def add_transitions(self, transitions: Transitions) -> None:
        """Store already wrapped transitions (raw observations, indicator included)."""
        if self.normalizer is not None:
            transitions = self.normalizer.transitions(transitions)
        self.replay.add(transitions)

    def add_episode(self, episode: Episode) -> None:
        """Store a whole episode at once (counts its steps; books no updates)."""
        self.add_transitions(wrap_arrays(episode.observations, episode.actions, episode.next_observations,
                                         episode.rewards, episode.terminated, self.config.absorbing))
        self.env_steps += len(episode)
        self.episodes += 1

    # --------------------------------------------------------------- data out
    @torch.no_grad()
    def act(self, obs: np.ndarray, explore: bool) -> np.ndarray:
        """``(obs_dim,)`` raw observation -> ``(act_dim,)`` float32 action in ``[-1, 1]``.

        With ``explore``: uniformly random during the first ``start_steps`` environment
        steps and until the actor's first update (see ``actor_warmup_updates``), then the
        policy plus ``N(0, exploration_noise)``, clipped; an actor pretrained by cloning
        (``bc_pretrain_steps``) explores that way from the start.
        """
        random_start = self.env_steps < self.config.start_steps or self.actor_steps == 0
        if explore and random_start and self.config.bc_pretrain_steps == 0:
            return self.rng.uniform(-1.0, 1.0, self.act_dim).astype(np.float32)
        wrapped = add_indicator(np.asarray(obs, np.float32)[None])
        if self.normalizer is not None:
            wrapped = self.normalizer(wrapped)
        action = self.td3.actor(torch.from_numpy(wrapped).to(self.device))[0].cpu().numpy()
        if explore:
            noise = self.rng.normal(0.0, self.config.td3.exploration_noise, self.act_dim)
            action = np.clip(action + noise, -1.0, 1.0)
        return action.astype(np.float32)

    @property
    def pending_updates(self) -> int:
        """Updates booked by the schedule and not yet (fully) run."""
        return int(max(self._owed, self._owed_td3))

    def update(self, num_updates: int | None = None) -> dict[str, float]:
        """Run ``num_updates`` updates' worth of work (default: every booked one) and return statistics.

        One update is one discriminator step and one TD3 step. Booked updates run in the
        paper's order, all of a batch's discriminator steps before its TD3 steps, however
        the work is split: ``update(4)`` called ``T`` / 4 times gives the very same networks
        as one ``update(T)`` (the ROS learner runs them in such chunks). Updates beyond the
        booked ones run as extra ones.

        Returns:
            Means over this call of the statistics of each step (empty if nothing ran):
            ``disc_loss``, ``disc_gp``, ``expert_logit``, ``policy_logit``, ``logit_spread``
            (expert minus policy mean logit: the reward scale), ``reward``, ``critic_loss``,
            ``q``, ``actor_loss``, ``absorbing_reward`` and ``absorbing_q`` (with absorbing
            states), plus the counters.
        """
        if num_updates is None:
            num_updates = self.pending_updates
        if num_updates <= 0 or len(self.replay) == 0:
            return {}
        trains_discriminator = self.reward_model is not None and self.reward_model.trains
        if trains_discriminator and self.expert is None:
            # (A fixed discriminator has nothing to train: its rewards need no demonstrations.)
            raise RuntimeError(f"reward {self.config.reward!r} needs expert episodes")
        extra = num_updates - self.pending_updates
        if extra > 0:  # explicit updates beyond the booked ones
            self._book(extra)
        if not trains_discriminator:
            self._owed = 0.0
        budget = num_updates * (2 if trains_discriminator else 1)   # steps of work
        stats = _Stats()
        while budget > 0 and self._owed >= 1:
            stats.add(self._discriminator_step())
            self._owed -= 1
            budget -= 1
        if self._owed < 1:  # this batch's discriminator steps are done: its TD3 steps may run
            steps = min(budget, int(self._owed_td3))
            for step_stats in self._td3_steps(steps):
                stats.add(step_stats)
            self._owed_td3 -= steps
        if not stats.sums:
            return {}
        out = stats.means()
        if self.config.absorbing and self.reward_model is not None:
            out.update(self.absorbing_values())
        out.update(td3_steps=self.td3_steps, actor_steps=self.actor_steps, discriminator_steps=self.discriminator_steps,
                   env_steps=self.env_steps, actor_lr=self.td3.actor_lr)
        return out

    def _discriminator_step(self) -> dict[str, torch.Tensor]:
        assert self.reward_model is not None and self.expert is not None
        n = self.config.discriminator.batch_size
        policy, expert = self.replay.sample(n), self.expert.sample(n)
        return self.reward_model.train_step(policy, expert, torch.rand(n, generator=self.generator).to(self.device))

    def _td3_steps(self, count: int) -> Iterator[dict[str, torch.Tensor]]:
        """``count`` TD3 steps. The discriminator does not change during them, so up to
        ``scored_together`` steps' batches are drawn first, in the order one step at a time
        draws them (rows, target noise, then the cloning term's expert rows), and scored in one
        discriminator pass: the same draws and rewards as step by step, with one pass's overhead
        instead of one per step."""
        n = self.config.td3.batch_size
        cloning = self.config.td3.bc_weight > 0 and self.expert is not None
        for first in range(0, count, self.scored_together):
            draws = [(self.replay.sample_index(n), torch.randn((n, self.act_dim), generator=self.generator),
                      self.expert.sample_index(n) if cloning else None)
                     for _ in range(min(self.scored_together, count - first))]
            rows = self.replay.gather(torch.cat([index for index, _, _ in draws]))
            rewards = rows.rewards if self.reward_model is None else self.reward_model.rewards(rows)
            for i, (_, target_noise, expert_index) in enumerate(draws):
                expert = None if expert_index is None else self.expert.gather(expert_index)
                yield self.td3.train_step(rows.rows(i * n, (i + 1) * n), rewards[i * n:(i + 1) * n],
                                          target_noise.to(self.device), expert)

    @torch.no_grad()
    def absorbing_values(self) -> dict[str, float]:
        """The learned value and reward of the absorbing state, ``Q1(s_a, 0)`` and ``r(s_a, 0)``."""
        s_a = torch.from_numpy(absorbing_state(self.obs_dim))[None].to(self.device)
        zero = torch.zeros(1, self.act_dim, device=self.device)
        out = {"absorbing_q": float(self.td3.critic.q1(torch.cat([s_a, zero], dim=1))[0])}
        if self.reward_model is not None:
            out["absorbing_reward"] = self.reward_model.absorbing_reward(s_a, zero)
        return out

    # ------------------------------------------------------------ checkpoints
    def state_dict(self, include_replay: bool = False) -> dict[str, Any]:
        """Everything needed to resume (see :mod:`dac_ros.core.checkpoint`); with ``include_replay``
        the policy replay buffer too (to resume training exactly)."""
        return agent_state(self, include_replay)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict` (networks, optimisers, counters, randomness, buffers)."""
        load_agent_state(self, state)

    @classmethod
    def from_state_dict(cls, state: dict[str, Any], device: str | None = None) -> "DACAgent":
        """A new agent built from a checkpoint alone (the expert buffer comes from the checkpoint), on
        ``device`` (default: the checkpoint's setting)."""
        config = AgentConfig.from_dict(state["config"])
        if device is not None:
            config.device = device
        agent = cls(state["obs_dim"], state["act_dim"], config, None, state["seed"])
        agent.load_state_dict(state)
        return agent
