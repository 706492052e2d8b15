"""The DAC agent: TD3 with an off-policy discriminator and learned absorbing-state rewards.

This is the only face a node or the trainer sees:

* :meth:`DACAgent.act` maps a raw observation (no indicator) to an action in ``[-1, 1]``;
* :meth:`DACAgent.observe` takes one environment step, wraps it for absorbing states
  and stores it; it also books the updates the schedule owes;
* :meth:`DACAgent.update` runs those updates (discriminator steps, then TD3 steps) and
  returns statistics;
* :meth:`DACAgent.state_dict` / :meth:`DACAgent.load_state_dict` hold tensors and plain
  containers only, for ``torch.save`` / ``torch.load(weights_only=True)``.

The paper's schedule (appendix A): after each episode of ``T`` steps, ``T``
discriminator steps and then ``T`` TD3 steps. The per-step schedule books
``updates_per_step`` of each per environment step instead, for live streams.
Rewards are never stored: every TD3 batch is scored by the latest discriminator.
"""
from __future__ import annotations

import copy
from typing import Any, Sequence

import numpy as np
import torch

from dac_ros.core import losses
from dac_ros.core.absorbing import Transitions, absorbing_state, add_indicator, expert_transitions, wrap_arrays
from dac_ros.core.buffers import Batch, TransitionBuffer
from dac_ros.core.config import AgentConfig
from dac_ros.core.episodes import Episode
from dac_ros.core.networks import DISCRIMINATORS, Actor, Discriminator, TwinCritic
from dac_ros.core.normalization import ObservationNormalizer

CHECKPOINT_FORMAT = 1


def _adam(params: Sequence[torch.nn.Parameter], lr: float) -> torch.optim.Adam:
    try:
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, TypeError):  # a build without the fused CPU kernel
        return torch.optim.Adam(params, lr=lr, foreach=True)


class _Stats:
    """Running means of scalar statistics over one :meth:`DACAgent.update` call."""

    def __init__(self) -> None:
        self.sums: dict[str, float] = {}
        self.counts: dict[str, int] = {}

    def add(self, **values: float | torch.Tensor) -> None:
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
        expert_episodes: demonstrations; needed (here or through :meth:`load_state_dict`)
            before the first update unless ``config.reward == "env"``.
        seed: fixes network initialisation, sampling, exploration and subsampling.
    """

    def __init__(self, obs_dim: int, act_dim: int, config: AgentConfig | None = None,
                 expert_episodes: Sequence[Episode] | None = None, seed: int = 0):
        self.config = config = AgentConfig() if config is None else config
        self.obs_dim, self.act_dim, self.seed = int(obs_dim), int(act_dim), int(seed)
        wrapped = self.obs_dim + 1
        self.generator = torch.Generator().manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        td3 = config.td3

        self.actor = Actor(wrapped, act_dim, td3.actor_hidden, self.generator, td3.orthogonal_init)
        self.critic = TwinCritic(wrapped + act_dim, td3.critic_hidden, self.generator,
                                 orthogonal=td3.orthogonal_init, layer_norm=td3.critic_layer_norm)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_optimizer = _adam(list(self.actor.parameters()), td3.actor_lr)
        self.critic_optimizer = _adam(list(self.critic.parameters()), td3.critic_lr)

        disc = config.discriminator
        self.discriminator: torch.nn.Module | None = None
        self.discriminator_optimizer: torch.optim.Optimizer | None = None
        if config.imitation:
            self.discriminator = DISCRIMINATORS[disc.kind](wrapped, act_dim, disc.hidden, self.generator, td3.gamma)
            params = list(self.discriminator.parameters())
            if params:
                self.discriminator_optimizer = _adam(params, disc.lr)

        self.normalizer: ObservationNormalizer | None = None
        self.expert: TransitionBuffer | None = None
        if expert_episodes:
            self._set_expert(list(expert_episodes))
        self.replay = TransitionBuffer(wrapped, act_dim, config.replay_capacity, self.generator)

        self.env_steps = 0  # environment steps observed
        self.episodes = 0  # episodes ended
        self.td3_steps = 0  # critic updates
        self.actor_steps = 0  # actor updates
        self.discriminator_steps = 0
        self._episode_steps = 0  # steps of the episode in progress
        self._owed = 0.0  # discriminator steps booked by the schedule, not yet run
        self._owed_td3 = 0.0  # TD3 steps booked, not yet run (they follow their batch's discriminator steps)
        self._target_params = [*self.critic_target.parameters(), *self.actor_target.parameters()]
        self._online_params = [*self.critic.parameters(), *self.actor.parameters()]

    # ----------------------------------------------------------------- data in
    def _set_expert(self, episodes: list[Episode]) -> None:
        cfg = self.config
        for ep in episodes:
            if ep.obs_dim != self.obs_dim or ep.act_dim != self.act_dim:
                raise ValueError(f"expert episode of dims ({ep.obs_dim}, {ep.act_dim}) for an agent of "
                                 f"({self.obs_dim}, {self.act_dim})")
        rng = np.random.default_rng([self.seed, 1])
        data = expert_transitions(episodes, absorbing=cfg.absorbing, subsampling=cfg.subsampling, rng=rng,
                                  keep_idle=cfg.keep_idle_expert_steps)
        if cfg.normalize_observations:
            stats = expert_transitions(episodes, absorbing=cfg.absorbing, subsampling=1,
                                       keep_idle=cfg.keep_idle_expert_steps)
            self.normalizer = ObservationNormalizer.from_transitions(stats)
            data = self.normalizer.transitions(data)
        self.expert = TransitionBuffer(self.obs_dim + 1, self.act_dim, data.size, self.generator)
        self.expert.add(data)

    def add_expert_episodes(self, episodes: Sequence[Episode]) -> None:
        """Add demonstrations to the expert buffer (e.g. live ones arriving over ROS).

        Observation statistics for normalisation stay those of the first demonstrations.
        """
        episodes = list(episodes)
        if self.expert is None:
            self._set_expert(episodes)
            return
        cfg = self.config
        for ep in episodes:
            if ep.obs_dim != self.obs_dim or ep.act_dim != self.act_dim:
                raise ValueError(f"expert episode of dims ({ep.obs_dim}, {ep.act_dim}) for an agent of "
                                 f"({self.obs_dim}, {self.act_dim})")
        rng = np.random.default_rng([self.seed, 2, len(self.expert)])
        data = expert_transitions(episodes, absorbing=cfg.absorbing, subsampling=cfg.subsampling, rng=rng,
                                  keep_idle=cfg.keep_idle_expert_steps)
        if self.normalizer is not None:
            data = self.normalizer.transitions(data)
        old = self.expert.state_dict()["data"]
        grown = TransitionBuffer(self.obs_dim + 1, self.act_dim, old.shape[0] + data.size, self.generator)
        grown.load_state_dict({"data": old, "next": old.shape[0], "capacity": grown.capacity})
        grown.add(data)
        self.expert = grown

    def _preprocess(self, wrapped_obs: np.ndarray) -> np.ndarray:
        return wrapped_obs if self.normalizer is None else self.normalizer(wrapped_obs)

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
        training = self.env_steps >= self.config.start_steps
        if self.config.schedule == "step" and training:
            self._book(self.config.updates_per_step)
        if terminated or truncated:
            if self.config.schedule == "episode" and training:
                self._book(self._episode_steps)
            self._episode_steps = 0
            self.episodes += 1

    def _book(self, updates: float) -> None:
        self._owed += updates        # discriminator steps owed
        self._owed_td3 += updates    # TD3 steps owed

    def end_episode(self) -> None:
        """The stream was cut after the last observed step without ``terminated`` or ``truncated``
        (a step budget, an operator): close the episode for the schedule. Stores nothing."""
        if self._episode_steps == 0:
            return
        if self.config.schedule == "episode" and self.env_steps >= self.config.start_steps:
            self._book(self._episode_steps)
        self._episode_steps = 0
        self.episodes += 1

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
        policy plus ``N(0, exploration_noise)``, clipped.
        """
        if explore and (self.env_steps < self.config.start_steps or self.actor_steps == 0):
            return self.rng.uniform(-1.0, 1.0, self.act_dim).astype(np.float32)
        x = torch.from_numpy(self._preprocess(add_indicator(np.asarray(obs, np.float32)[None])))
        action = self.actor(x)[0].numpy()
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
        if self.expert is None and self.discriminator_optimizer is not None:
            # (A fixed discriminator has nothing to train: its rewards need no demonstrations.)
            raise RuntimeError(f"reward {self.config.reward!r} needs expert episodes")
        extra = num_updates - self.pending_updates
        if extra > 0:  # explicit updates beyond the booked ones
            self._owed += extra
            self._owed_td3 += extra
        trains_discriminator = self.discriminator_optimizer is not None
        budget = num_updates * (2 if trains_discriminator else 1)   # steps of work
        stats = _Stats()
        if not trains_discriminator:
            self._owed = 0.0
        while budget > 0 and self._owed >= 1:
            self._discriminator_step(stats)
            self._owed -= 1
            budget -= 1
        if self._owed < 1:  # this batch's discriminator steps are done: its TD3 steps may run
            while budget > 0 and self._owed_td3 >= 1:
                self._td3_step(stats)
                self._owed_td3 -= 1
                budget -= 1
        if not stats.sums:
            return {}
        out = stats.means()
        if self.config.absorbing and self.discriminator is not None:
            out.update(self.absorbing_values())
        out.update(td3_steps=self.td3_steps, actor_steps=self.actor_steps, discriminator_steps=self.discriminator_steps,
                   env_steps=self.env_steps, actor_lr=self.actor_optimizer.param_groups[0]["lr"])
        return out

    # ------------------------------------------------------------- the steps
    def _next_weight(self, batch: Batch) -> torch.Tensor:
        """1 where ``s'`` has a value for the AIRL potential; 0 on terminal steps without absorbing."""
        return torch.ones_like(batch.masks) if self.config.absorbing else batch.masks.clamp(min=0.0)

    def _logits(self, batch: Batch) -> torch.Tensor:
        assert self.discriminator is not None
        return self.discriminator(batch.obs, batch.act, batch.next_obs, self._next_weight(batch))

    def _discriminator_step(self, stats: _Stats) -> None:
        """One GAN + gradient-penalty step: expert batch labelled 1, replay batch 0 (no importance
        weights); penalty at ``alpha * policy + (1 - alpha) * expert``, one ``alpha`` per pair."""
        assert self.discriminator is not None and self.discriminator_optimizer is not None
        assert self.expert is not None
        n = self.config.discriminator.batch_size
        policy = self.replay.sample(n)
        expert = self.expert.sample(n)
        alpha = torch.rand(n, generator=self.generator)
        if isinstance(self.discriminator, Discriminator):   # gradients in closed form
            mixed = losses.interpolate([expert.obs_act], [policy.obs_act], alpha)[0]
            loss, gp, e, p = self.discriminator.loss_gradients_(
                torch.cat([policy.obs_act, expert.obs_act, mixed]), n, expert.weights,
                self.config.discriminator.gradient_penalty)
        else:
            total, loss, gp, e, p = self._airl_losses(policy, expert, alpha)
            self.discriminator_optimizer.zero_grad(set_to_none=True)
            total.backward()
        self.discriminator_optimizer.step()
        self.discriminator_steps += 1
        stats.add(disc_loss=loss, disc_gp=gp, expert_logit=e, policy_logit=p, logit_spread=e - p)

    def _airl_losses(self, policy: Batch, expert: Batch, alpha: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """``(total, GAN loss, penalty, mean expert logit, mean policy logit)`` of one AIRL step
        (scalars), by autograd: the logit is a function of ``(s, s')`` and the penalty is taken
        over both. (The GAIL discriminator computes the same quantities, and their gradients,
        in closed form: :meth:`Discriminator.loss_gradients_`.)"""
        d, lam = self.discriminator, self.config.discriminator.gradient_penalty
        gp = torch.zeros(())
        policy_logits, expert_logits = self._logits(policy), self._logits(expert)
        if lam > 0:
            mixed = losses.interpolate([expert.obs, expert.next_obs, self._next_weight(expert)],
                                       [policy.obs, policy.next_obs, self._next_weight(policy)], alpha)
            gp = losses.gradient_penalty(lambda s, s2, w: d(s, None, s2, w), mixed, n_differentiable=2)
        loss = losses.discriminator_loss(expert_logits, policy_logits, expert.weights)
        total = loss + lam * gp if lam > 0 else loss
        return total, loss.detach(), gp.detach(), expert_logits.detach().mean(), policy_logits.detach().mean()

    def _rewards(self, batch: Batch) -> torch.Tensor:
        if not self.config.imitation:
            return batch.rewards
        return losses.reward_from_logits(self._logits(batch), self.config.reward)

    def _td3_step(self, stats: _Stats) -> None:
        cfg = self.config.td3
        batch = self.replay.sample(cfg.batch_size)
        target_noise = torch.randn((cfg.batch_size, self.act_dim), generator=self.generator)
        critic_loss, q, reward = self._critic_losses(batch, target_noise)
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()
        self.td3_steps += 1
        stats.add(critic_loss=critic_loss.detach(), q=q, reward=reward)

        if self.td3_steps % cfg.policy_delay:
            return
        if self.td3_steps > cfg.actor_warmup_updates:
            lr = cfg.actor_lr * cfg.actor_lr_decay ** (self.td3_steps // cfg.actor_lr_decay_every)
            for group in self.actor_optimizer.param_groups:
                group["lr"] = lr
            actor_loss = self._actor_loss(batch.obs, batch.masks)
            self.actor_optimizer.zero_grad(set_to_none=True)
            actor_loss.backward()
            if cfg.actor_grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(self.actor.parameters(), cfg.actor_grad_clip, foreach=True)
            self.actor_optimizer.step()
            self.actor_steps += 1
            stats.add(actor_loss=actor_loss.detach())
        losses.polyak_update_(self._target_params, self._online_params, cfg.tau)

    def _critic_losses(self, batch: Batch, target_noise: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """``(critic loss, mean Q1, mean reward)``; ``target_noise (B, act_dim)`` is N(0, 1) for the
        target-policy smoothing. The reward and the target carry no gradient."""
        cfg = self.config.td3
        with torch.no_grad():
            rewards = self._rewards(batch)
            next_action = losses.smoothed_target_action(self.actor_target(batch.next_obs), cfg.policy_noise,
                                                        cfg.noise_clip, noise=target_noise)
            if self.config.absorbing:
                next_action = losses.mask_target_action(next_action, batch.masks)
            next_q = self.critic_target(torch.cat([batch.next_obs, next_action], dim=1))
            target = losses.td3_target(rewards, next_q, batch.masks, cfg.gamma, self.config.absorbing)
        q = self.critic(batch.obs_act)
        return losses.critic_loss(q, target), q.detach()[0].mean(), rewards.mean()

    def _actor_loss(self, obs: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
        action = self.actor(obs)
        q1 = self.critic.q1(torch.cat([obs, action], dim=1), detach_parameters=True)
        return losses.actor_loss(q1, masks)

    @torch.no_grad()
    def absorbing_values(self) -> dict[str, float]:
        """The learned reward and value of the absorbing state, ``r(s_a, 0)`` and ``Q1(s_a, 0)``."""
        s_a = torch.from_numpy(absorbing_state(self.obs_dim))[None]
        zero = torch.zeros(1, self.act_dim)
        out = {"absorbing_q": float(self.critic.q1(torch.cat([s_a, zero], dim=1))[0])}
        if self.discriminator is not None:
            logit = self.discriminator(s_a, zero, s_a, torch.ones(1))
            out["absorbing_reward"] = float(losses.reward_from_logits(logit, self.config.reward)[0])
        return out

    @torch.no_grad()
    def discriminator_logits(self, transitions: Transitions) -> np.ndarray:
        """Logits ``(N,)`` of raw wrapped transitions under the current discriminator (diagnostics)."""
        if self.discriminator is None:
            raise RuntimeError("this agent has no discriminator")
        if self.normalizer is not None:
            transitions = self.normalizer.transitions(transitions)
        buf = TransitionBuffer(self.obs_dim + 1, self.act_dim, max(1, transitions.size), self.generator)
        buf.add(transitions)
        return self._logits(buf.all()).numpy()

    # ------------------------------------------------------------ checkpoints
    def state_dict(self, include_replay: bool = False) -> dict[str, Any]:
        """Everything needed to resume, as tensors and plain containers.

        Args:
            include_replay: also store the policy replay buffer (to resume training exactly).
        """
        state: dict[str, Any] = {
            "format": CHECKPOINT_FORMAT, "kind": "dac",
            "obs_dim": self.obs_dim, "act_dim": self.act_dim, "seed": self.seed,
            "config": self.config.to_dict(),
            "actor": self.actor.state_dict(), "actor_target": self.actor_target.state_dict(),
            "critic": self.critic.state_dict(), "critic_target": self.critic_target.state_dict(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "counters": {"env_steps": self.env_steps, "episodes": self.episodes, "td3_steps": self.td3_steps,
                         "actor_steps": self.actor_steps,
                         "discriminator_steps": self.discriminator_steps,
                         "episode_steps": self._episode_steps, "owed": self._owed,
                         "owed_td3": self._owed_td3},
            "torch_rng": self.generator.get_state(),
            "numpy_rng": self.rng.bit_generator.state,
        }
        if self.discriminator is not None:
            state["discriminator"] = self.discriminator.state_dict()
        if self.discriminator_optimizer is not None:
            state["discriminator_optimizer"] = self.discriminator_optimizer.state_dict()
        if self.normalizer is not None:
            state["normalizer"] = self.normalizer.state_dict()
        if self.expert is not None:
            state["expert"] = self.expert.state_dict()
        if include_replay:
            state["replay"] = self.replay.state_dict()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict` (networks, optimisers, counters, randomness, buffers)."""
        if state.get("format") != CHECKPOINT_FORMAT or state.get("kind") != "dac":
            raise ValueError("not a DAC agent checkpoint of this format")
        if (state["obs_dim"], state["act_dim"]) != (self.obs_dim, self.act_dim):
            raise ValueError(f"checkpoint dims ({state['obs_dim']}, {state['act_dim']}) differ from the agent's")
        for name in ("actor", "actor_target", "critic", "critic_target", "actor_optimizer", "critic_optimizer"):
            getattr(self, name).load_state_dict(state[name])
        if self.discriminator is not None and "discriminator" in state:
            self.discriminator.load_state_dict(state["discriminator"])
        if self.discriminator_optimizer is not None and "discriminator_optimizer" in state:
            self.discriminator_optimizer.load_state_dict(state["discriminator_optimizer"])
        if "normalizer" in state:
            self.normalizer = ObservationNormalizer.from_state_dict(state["normalizer"])
        if "expert" in state:
            self.expert = TransitionBuffer(self.obs_dim + 1, self.act_dim, int(state["expert"]["capacity"]),
                                           self.generator)
            self.expert.load_state_dict(state["expert"])
        if "replay" in state:
            self.replay.load_state_dict(state["replay"])
        c = state["counters"]
        self.env_steps, self.episodes = int(c["env_steps"]), int(c["episodes"])
        self.td3_steps, self.discriminator_steps = int(c["td3_steps"]), int(c["discriminator_steps"])
        self.actor_steps = int(c["actor_steps"])
        self._episode_steps, self._owed = int(c["episode_steps"]), float(c["owed"])
        self._owed_td3 = float(c.get("owed_td3", c["owed"]))
        self.generator.set_state(state["torch_rng"])
        self.rng.bit_generator.state = state["numpy_rng"]

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> "DACAgent":
        """A new agent built from a checkpoint alone (the expert buffer comes from the checkpoint)."""
        agent = cls(state["obs_dim"], state["act_dim"], AgentConfig.from_dict(state["config"]), None,
                    state["seed"])
        agent.load_state_dict(state)
        return agent
