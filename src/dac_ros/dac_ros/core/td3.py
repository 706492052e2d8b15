"""TD3 (Fujimoto et al. 2018) as DAC uses it: the networks, their optimisers and one training step.

A step takes its batch, the batch's rewards and the target-smoothing noise from the
caller, so it neither samples nor knows where the rewards came from (the environment,
or a discriminator: :mod:`dac_ros.core.discriminator`). With absorbing states
(:mod:`dac_ros.core.absorbing`) every transition bootstraps, the target action is zero
at the absorbing state and absorbing rows stay out of the actor loss.
"""
from __future__ import annotations

import copy
from typing import Any

import torch

from dac_ros.core import losses
from dac_ros.core.buffers import Batch
from dac_ros.core.config import TD3Config
from dac_ros.core.networks import Actor, TwinCritic, adam

#: The entries of a checkpoint that :meth:`TD3.state_dict` fills.
STATE_KEYS = ("actor", "actor_target", "critic", "critic_target", "actor_optimizer", "critic_optimizer")


class TD3:
    """Actor, twin critics, their targets and optimisers.

    Args:
        obs_dim: the networks' observation size (indicator included).
        act_dim: action size; actions live in ``[-1, 1]``.
        config: the TD3 settings.
        absorbing: the transitions use DAC's absorbing states (see :func:`dac_ros.core.losses.td3_target`).
        generator: draws the initial weights (on the CPU, whatever the device).
        device: where the networks live and train.
    """

    def __init__(self, obs_dim: int, act_dim: int, config: TD3Config, absorbing: bool, generator: torch.Generator,
                 device: torch.device | str = "cpu"):
        self.config, self.absorbing = config, absorbing
        self.actor = Actor(obs_dim, act_dim, config.actor_hidden, generator, config.orthogonal_init).to(device)
        self.critic = TwinCritic(obs_dim + act_dim, config.critic_hidden, generator,
                                 orthogonal=config.orthogonal_init, layer_norm=config.critic_layer_norm).to(device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_optimizer = adam(list(self.actor.parameters()), config.actor_lr)
        self.critic_optimizer = adam(list(self.critic.parameters()), config.critic_lr)
        self.steps = 0  # critic updates
        self.actor_steps = 0  # actor updates
        self._target_params = [*self.critic_target.parameters(), *self.actor_target.parameters()]
        self._online_params = [*self.critic.parameters(), *self.actor.parameters()]

    @property
    def actor_lr(self) -> float:
        return self.actor_optimizer.param_groups[0]["lr"]

    def train_step(self, batch: Batch, rewards: torch.Tensor, target_noise: torch.Tensor,
                   expert: Batch | None = None) -> dict[str, torch.Tensor]:
        """One critic update; every ``policy_delay``-th one also the actor (after its warm-up) and the targets.

        Args:
            batch: ``B`` transitions.
            rewards: ``(B,)`` their rewards (no gradient).
            target_noise: ``(B, act_dim)`` standard-normal draws for the target-policy smoothing.
            expert: demonstration transitions for the cloning term of the actor loss (``bc_weight``).
        Returns:
            ``critic_loss``, ``q`` (mean Q1 of the batch), ``reward`` (mean), and ``actor_loss``
            when the actor moved; scalar tensors.
        """
        cfg = self.config
        critic_loss, q = self.critic_loss(batch, rewards, target_noise)
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()
        self.steps += 1
        stats = {"critic_loss": critic_loss.detach(), "q": q, "reward": rewards.mean()}
        if self.steps % cfg.policy_delay:
            return stats
        if self.steps > cfg.actor_warmup_updates:
            stats["actor_loss"] = self._actor_step(batch, expert)
        losses.polyak_update_(self._target_params, self._online_params, cfg.tau)
        return stats

    def _actor_step(self, batch: Batch, expert: Batch | None) -> torch.Tensor:
        cfg = self.config
        lr = cfg.actor_lr * cfg.actor_lr_decay ** (self.steps // cfg.actor_lr_decay_every)
        for group in self.actor_optimizer.param_groups:
            group["lr"] = lr
        actor_loss = self.actor_loss(batch.obs, batch.masks, expert)
        self.actor_optimizer.zero_grad(set_to_none=True)
        actor_loss.backward()
        if cfg.actor_grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(self.actor.parameters(), cfg.actor_grad_clip, foreach=True)
        self.actor_optimizer.step()
        self.actor_steps += 1
        return actor_loss.detach()

    def critic_loss(self, batch: Batch, rewards: torch.Tensor,
                    target_noise: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(critic loss, mean Q1)``; the target carries no gradient."""
        cfg = self.config
        with torch.no_grad():
            next_action = losses.smoothed_target_action(self.actor_target(batch.next_obs), cfg.policy_noise,
                                                        cfg.noise_clip, noise=target_noise)
            if self.absorbing:
                next_action = losses.mask_target_action(next_action, batch.masks)
            next_q = self.critic_target(torch.cat([batch.next_obs, next_action], dim=1))
            target = losses.td3_target(rewards, next_q, batch.masks, cfg.gamma, self.absorbing)
        q = self.critic(batch.obs_act)
        return losses.critic_loss(q, target), q.detach()[0].mean()

    def actor_loss(self, obs: torch.Tensor, masks: torch.Tensor, expert: Batch | None = None) -> torch.Tensor:
        """``-mean Q1(s, pi(s))`` over the non-absorbing rows; gradients reach the actor only. With
        ``bc_weight`` and an ``expert`` batch, TD3+BC's: the Q term over its mean magnitude plus
        ``bc_weight`` times the cloning loss on the expert's non-absorbing rows."""
        action = self.actor(obs)
        q1 = self.critic.q1(torch.cat([obs, action], dim=1), detach_parameters=True)
        loss = losses.actor_loss(q1, masks)
        if self.config.bc_weight == 0 or expert is None:
            return loss
        keep = losses.actor_weights(expert.masks).bool()
        cloning = losses.cloning_loss(self.actor(expert.obs[keep]), expert.act[keep])
        return loss / q1.detach().abs().mean().clamp(min=1e-6) + self.config.bc_weight * cloning

    def state_dict(self) -> dict[str, Any]:
        """The networks' and optimisers' states under :data:`STATE_KEYS` (counters are the caller's)."""
        return {name: getattr(self, name).state_dict() for name in STATE_KEYS}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for name in STATE_KEYS:
            getattr(self, name).load_state_dict(state[name])
