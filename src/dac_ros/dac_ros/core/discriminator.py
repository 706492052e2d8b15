"""The discriminator as DAC uses it: trained off-policy against the replay buffer, read as a reward.

One training step (section 4.3 of the paper) labels an expert batch 1 and a replay
batch 0 (no importance weights) and adds a gradient penalty at interpolates between
them. The reward of a transition is a function of its logit
(:func:`dac_ros.core.losses.reward_from_logits`); the absorbing state's reward is that
of the transition ``(s_a, 0, s_a)``.
"""
from __future__ import annotations

from typing import Any

import torch

from dac_ros.core import losses
from dac_ros.core.buffers import Batch
from dac_ros.core.config import AgentConfig
from dac_ros.core.networks import DISCRIMINATORS, MLPDiscriminator, adam


class AdversarialReward:
    """A discriminator network, its optimiser, its training step and the rewards it gives.

    Args:
        obs_dim: the network's observation size (indicator included).
        act_dim: action size.
        config: the agent's settings (``discriminator``, ``reward``, ``absorbing``, ``td3.gamma``).
        generator: draws the initial weights (on the CPU, whatever the device).
        device: where the network lives and trains.
    """

    def __init__(self, obs_dim: int, act_dim: int, config: AgentConfig, generator: torch.Generator,
                 device: torch.device | str = "cpu"):
        disc = config.discriminator
        self.reward_kind, self.absorbing, self.penalty = config.reward, config.absorbing, disc.gradient_penalty
        extra = {"inputs": disc.inputs} if disc.kind == "mlp" else {}
        self.network = DISCRIMINATORS[disc.kind](obs_dim, act_dim, disc.hidden, generator,
                                                 config.td3.gamma, **extra).to(device)
        params = list(self.network.parameters())
        self.optimizer = adam(params, disc.lr) if params else None
        #: Train the MLP discriminator with its hand-written gradients (same step as autograd's, faster).
        self.closed_form = isinstance(self.network, MLPDiscriminator)
        self.steps = 0

    @property
    def trains(self) -> bool:
        """It has parameters to learn (the fixed ablation has none and needs no demonstrations)."""
        return self.optimizer is not None

    def next_weight(self, batch: Batch) -> torch.Tensor:
        """``(B,)``: 1 where ``s'`` has a value for the AIRL potential; 0 on terminal steps without absorbing."""
        return torch.ones_like(batch.masks) if self.absorbing else batch.masks.clamp(min=0.0)

    def logits(self, batch: Batch) -> torch.Tensor:
        """``(B,)`` logits, high for expert-like transitions."""
        return self.network(batch.obs, batch.act, batch.next_obs, self.next_weight(batch))

    @torch.no_grad()
    def rewards(self, batch: Batch) -> torch.Tensor:
        """``(B,)`` rewards of the batch under the current discriminator (no gradient)."""
        return losses.reward_from_logits(self.logits(batch), self.reward_kind)

    @torch.no_grad()
    def absorbing_reward(self, absorbing_state: torch.Tensor, zero_action: torch.Tensor) -> float:
        """``r(s_a, 0)`` with ``s' = s_a``: ``absorbing_state (1, obs_dim)``, ``zero_action (1, act_dim)``."""
        logit = self.network(absorbing_state, zero_action, absorbing_state, torch.ones(1, device=zero_action.device))
        return float(losses.reward_from_logits(logit, self.reward_kind)[0])

    def train_step(self, policy: Batch, expert: Batch, alpha: torch.Tensor) -> dict[str, torch.Tensor]:
        """One GAN + gradient-penalty step: ``expert`` labelled 1, ``policy`` 0, both ``B`` rows; the
        penalty is taken at ``alpha * policy + (1 - alpha) * expert``, ``alpha (B,)`` one per pair.

        Returns:
            ``disc_loss`` (GAN part), ``disc_gp``, ``expert_logit`` and ``policy_logit`` (means) and
            ``logit_spread`` (their difference: the reward scale); scalar tensors.
        """
        assert self.optimizer is not None, "a fixed discriminator does not train"
        if self.closed_form:
            policy_x, expert_x = self.network.input_of(policy), self.network.input_of(expert)
            mixed = losses.interpolate([expert_x], [policy_x], alpha)[0]
            loss, gp, e, p = self.network.loss_gradients_(torch.cat([policy_x, expert_x, mixed]),
                                                          policy.obs.shape[0], expert.weights, self.penalty)
        else:
            total, loss, gp, e, p = self.autograd_losses(policy, expert, alpha)
            self.optimizer.zero_grad(set_to_none=True)
            total.backward()
        self.optimizer.step()
        self.steps += 1
        return {"disc_loss": loss, "disc_gp": gp, "expert_logit": e, "policy_logit": p, "logit_spread": e - p}

    def autograd_losses(self, policy: Batch, expert: Batch, alpha: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """``(total, GAN loss, penalty, mean expert logit, mean policy logit)`` of one step, by autograd
        (scalars; only ``total`` carries a gradient). The penalty is taken over the inputs the logit
        depends on (the network's ``penalty_inputs``: ``(s, a)``, or ``(s, s')`` for AIRL and the
        state-only MLP), jointly."""
        lam, fields = self.penalty, self.network.penalty_inputs
        gp = torch.zeros((), device=policy.obs.device)
        policy_logits, expert_logits = self.logits(policy), self.logits(expert)
        if lam > 0:
            mixed = losses.interpolate([*(getattr(expert, f) for f in fields), self.next_weight(expert)],
                                       [*(getattr(policy, f) for f in fields), self.next_weight(policy)], alpha)

            def logit_of(*inputs: torch.Tensor) -> torch.Tensor:
                args = {"obs": None, "act": None, "next_obs": None, **dict(zip(fields, inputs))}
                return self.network(next_weight=inputs[-1], **args)

            gp = losses.gradient_penalty(logit_of, mixed, n_differentiable=len(fields))
        loss = losses.discriminator_loss(expert_logits, policy_logits, expert.weights)
        total = loss + lam * gp if lam > 0 else loss
        return total, loss.detach(), gp.detach(), expert_logits.detach().mean(), policy_logits.detach().mean()

    def state_dict(self) -> dict[str, Any]:
        """``discriminator`` (and ``discriminator_optimizer`` when it trains), as checkpoints hold them."""
        state = {"discriminator": self.network.state_dict()}
        if self.optimizer is not None:
            state["discriminator_optimizer"] = self.optimizer.state_dict()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` wrote (entries it lacks are left as they are)."""
        if "discriminator" in state:
            self.network.load_state_dict(state["discriminator"])
        if self.optimizer is not None and "discriminator_optimizer" in state:
            self.optimizer.load_state_dict(state["discriminator_optimizer"])
