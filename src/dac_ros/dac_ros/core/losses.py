"""The maths of DAC as small pure functions (tensors in, tensors out), each tested by hand.

Conventions: ``B`` is the batch size, masks are in {1, 0, -1} (see
:mod:`dac_ros.core.absorbing`), discriminator logits are high for expert-like
inputs (expert labelled 1).
"""
from __future__ import annotations

from typing import Callable, Iterable, Sequence

import torch
import torch.nn.functional as F

from dac_ros.core.absorbing import ABSORBING


def smoothed_target_action(next_action: torch.Tensor, noise_std: float, noise_clip: float,
                           generator: torch.Generator | None = None,
                           noise: torch.Tensor | None = None) -> torch.Tensor:
    """TD3 target policy smoothing: ``clip(a' + clip(eps, -c, c), -1, 1)``, ``eps ~ N(0, std)``.

    ``next_action (B, act_dim)`` -> ``(B, act_dim)``. ``noise``: the standard-normal draws
    ``(B, act_dim)`` to use (drawn here from ``generator`` when not given).
    """
    if noise is None:
        noise = torch.randn(next_action.shape, generator=generator, dtype=next_action.dtype).to(next_action.device)
    noise = noise * noise_std
    return (next_action + noise.clamp(-noise_clip, noise_clip)).clamp(-1.0, 1.0)


def mask_target_action(next_action: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
    """``pi'(s') * max(0, mask)``: zero the target action where ``s'`` is absorbing.

    ``next_action (B, act_dim)``, ``masks (B,)`` -> ``(B, act_dim)``. Masks 0 (step into
    ``s_a``) and -1 (``s_a -> s_a``) both have ``s' = s_a``, where the only action is 0.
    """
    return next_action * masks.clamp(min=0.0).unsqueeze(-1)


def td3_target(rewards: torch.Tensor, next_q: torch.Tensor, masks: torch.Tensor, gamma: float,
               absorbing: bool) -> torch.Tensor:
    """The critic target ``y`` ``(B,)``.

    Args:
        rewards: ``(B,)``.
        next_q: ``(n, B)`` target-critic values at ``(s', a')``; the minimum over critics is used.
        masks: ``(B,)``.
        gamma: discount.
        absorbing: with absorbing states every transition bootstraps,
            ``y = r + gamma * min Q'(s', a')`` (``s_a`` has a learned value); without them
            terminal transitions do not, ``y = r + gamma * max(0, mask) * min Q'``.
    """
    q = next_q.min(dim=0).values
    if not absorbing:
        q = q * masks.clamp(min=0.0)
    return rewards + gamma * q


def critic_loss(q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Sum over the ``n`` critics of the mean squared TD error: ``q (n, B)``, ``target (B,)`` -> scalar.

    Absorbing rows are included: they are what teaches ``Q(s_a, 0) = r(s_a) / (1 - gamma)``.
    """
    return (q - target.unsqueeze(0)).pow(2).mean(dim=1).sum()


def actor_weights(masks: torch.Tensor) -> torch.Tensor:
    """``(B,)`` -> ``(B,)``: 1 for rows that enter the actor loss, 0 for absorbing rows (mask -1)."""
    return (masks != ABSORBING).to(masks.dtype)


def actor_loss(q1: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
    """``-mean Q1(s, pi(s))`` over non-absorbing rows: ``q1 (B,)``, ``masks (B,)`` -> scalar."""
    w = actor_weights(masks)
    return -(q1 * w).sum() / w.sum().clamp(min=1.0)


def cloning_loss(actions: torch.Tensor, expert_actions: torch.Tensor) -> torch.Tensor:
    """Behavioural cloning: the squared action error ``(B, act_dim)`` summed over components, mean over rows."""
    return (actions - expert_actions).pow(2).sum(dim=1).mean()


def reward_from_logits(logits: torch.Tensor, kind: str) -> torch.Tensor:
    """Per-transition reward ``(B,)`` from discriminator logits ``(B,)`` (``D = sigmoid(logit)``).

    * ``dac``: ``log D - log(1 - D)`` = the logit itself (either sign);
    * ``gail``: ``-log(1 - D)`` = ``softplus(logit)`` > 0 (a survival bonus);
    * ``logd``: ``log D`` = ``-softplus(-logit)`` < 0 (a step penalty).
    """
    if kind == "dac":
        return logits
    if kind == "gail":
        return F.softplus(logits)
    if kind == "logd":
        return -F.softplus(-logits)
    raise ValueError(f"no discriminator reward {kind!r}")


def discriminator_loss(expert_logits: torch.Tensor, policy_logits: torch.Tensor,
                       expert_weights: torch.Tensor | None = None) -> torch.Tensor:
    """GAN cross-entropy, expert labelled 1, policy 0: ``mean(w * -log D(e)) + mean(-log(1 - D(p)))``.

    ``expert_logits (B_e,)``, ``policy_logits (B_p,)``, ``expert_weights (B_e,)`` -> scalar.
    A discriminator at chance (``D = 0.5``) scores ``2 log 2 = 1.386``.
    """
    expert = F.softplus(-expert_logits)
    if expert_weights is not None:
        expert = expert * expert_weights
    return expert.mean() + F.softplus(policy_logits).mean()


def interpolate(expert: Sequence[torch.Tensor], policy: Sequence[torch.Tensor],
                alpha: torch.Tensor) -> list[torch.Tensor]:
    """``x_hat = alpha * policy + (1 - alpha) * expert`` per input; ``alpha (B,)``, one per sample."""
    out = []
    for e, p in zip(expert, policy):
        a = alpha.view(-1, *([1] * (e.dim() - 1)))
        out.append(a * p + (1.0 - a) * e)
    return out


def gradient_penalty(logit_fn: Callable[..., torch.Tensor], inputs: Sequence[torch.Tensor],
                     n_differentiable: int | None = None) -> torch.Tensor:
    """``mean((||grad_x logit(x)||_2 - 1)^2)`` at ``inputs`` (Gulrajani et al. 2017), differentiable.

    Args:
        logit_fn: maps ``*inputs`` to logits ``(B,)``.
        inputs: the interpolated points, each ``(B, ...)``; the first ``n_differentiable``
            (default all) are the ones the norm is taken over, jointly.
    """
    n = len(inputs) if n_differentiable is None else n_differentiable
    points = [x.detach().requires_grad_(i < n) for i, x in enumerate(inputs)]
    logits = logit_fn(*points)
    grads = torch.autograd.grad(logits.sum(), points[:n], create_graph=True)
    return penalty_from_gradients(torch.cat([g.flatten(1) for g in grads], dim=1))


def penalty_from_gradients(grad: torch.Tensor) -> torch.Tensor:
    """``mean((||g||_2 - 1)^2)`` over the rows of input gradients ``grad (B, in)``."""
    return (grad.pow(2).sum(dim=1).add(1e-12).sqrt() - 1.0).pow(2).mean()


@torch.no_grad()
def polyak_update_(target: Iterable[torch.Tensor], source: Iterable[torch.Tensor], tau: float) -> None:
    """In place, ``target <- (1 - tau) * target + tau * source`` for every pair of tensors."""
    target, source = list(target), list(source)
    torch._foreach_lerp_(target, source, tau)
