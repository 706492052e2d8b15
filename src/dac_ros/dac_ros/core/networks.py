"""Networks: the deterministic actor, the twin critics, the discriminators.

Initialisation follows ``torch.nn.Linear``'s default (weights and biases uniform
in ``+-1/sqrt(fan_in)``) but draws from an explicit generator, so a seed fixes
every network.
"""
from __future__ import annotations

import math
from typing import Sequence

import torch
from torch import nn


def _uniform_(tensor: torch.Tensor, fan_in: int, generator: torch.Generator) -> None:
    bound = 1.0 / math.sqrt(fan_in)
    with torch.no_grad():
        tensor.uniform_(-bound, bound, generator=generator)


class MLP(nn.Module):
    """``(B, in_dim)`` -> ``(B, out_dim)``: Linear layers with ``activation`` between them."""

    def __init__(self, in_dim: int, hidden: Sequence[int], out_dim: int, activation: type[nn.Module],
                 generator: torch.Generator, out_activation: nn.Module | None = None):
        super().__init__()
        sizes = [in_dim, *hidden, out_dim]
        layers: list[nn.Module] = []
        for i, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:])):
            linear = nn.Linear(fan_in, fan_out)
            _uniform_(linear.weight, fan_in, generator)
            _uniform_(linear.bias, fan_in, generator)
            layers.append(linear)
            if i < len(sizes) - 2:
                layers.append(activation())
        if out_activation is not None:
            layers.append(out_activation)
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class Actor(nn.Module):
    """Deterministic policy ``(B, obs_dim) -> (B, act_dim)`` in ``[-1, 1]`` (ReLU MLP, tanh output).

    With ``orthogonal`` (the authors' initialisation): orthogonal hidden weights, an output
    layer of gain 0.01 (the policy starts near the zero action, far from tanh's
    saturation), zero biases. Otherwise ``torch.nn.Linear``'s default.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int], generator: torch.Generator,
                 orthogonal: bool = True):
        super().__init__()
        self.mlp = MLP(obs_dim, hidden, act_dim, nn.ReLU, generator, out_activation=nn.Tanh())
        if orthogonal:
            orthogonal_init_(self.mlp, generator)
            nn.init.orthogonal_(self.mlp.net[-2].weight, 0.01, generator=generator)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.mlp(obs)


class TwinCritic(nn.Module):
    """``n`` independent Q-networks evaluated together: ``(B, in_dim) -> (n, B)``.

    The input ``x`` is ``[obs, action]`` concatenated. The first layers of all members
    share one matrix product (they see the same input); deeper layers are one
    batched product over the members. Numerically this is ``n`` separate MLPs.
    """

    def __init__(self, in_dim: int, hidden: Sequence[int], generator: torch.Generator, n: int = 2,
                 orthogonal: bool = True):
        super().__init__()
        if not hidden:
            raise ValueError("the critic needs at least one hidden layer")
        self.n = n
        self.hidden = tuple(hidden)

        def init_(w: torch.Tensor, b: torch.Tensor, fan_in: int) -> None:
            """One member's layer: orthogonal weights and zero bias (the authors'), or torch's default."""
            if orthogonal:
                nn.init.orthogonal_(w, 1.0, generator=generator)
                nn.init.zeros_(b)
            else:
                _uniform_(w, fan_in, generator)
                _uniform_(b, fan_in, generator)

        # First layer, all members side by side: (in_dim, n * h1).
        self.w0 = nn.Parameter(torch.empty(in_dim, n * hidden[0]))
        self.b0 = nn.Parameter(torch.empty(n * hidden[0]))
        for k in range(n):
            cols = slice(k * hidden[0], (k + 1) * hidden[0])
            init_(self.w0.data[:, cols], self.b0.data[cols], in_dim)
        sizes = [*hidden, 1]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            w = torch.empty(n, fan_in, fan_out)
            b = torch.empty(n, 1, fan_out)
            for k in range(n):
                init_(w[k], b[k], fan_in)
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(b))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, in_dim)`` -> ``(n, B)`` Q-values."""
        batch = x.shape[0]
        h = torch.relu(torch.addmm(self.b0, x, self.w0))  # (B, n * h1)
        h = h.view(batch, self.n, self.hidden[0]).transpose(0, 1)  # (n, B, h1)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = torch.baddbmm(b, h, w)
            if i < last:
                h = torch.relu(h)
        return h.squeeze(-1)

    def q1(self, x: torch.Tensor, detach_parameters: bool = False) -> torch.Tensor:
        """The first member only: ``(B, in_dim)`` -> ``(B,)``.

        With ``detach_parameters`` gradients flow to ``x`` but not into the critic's
        weights (the actor update needs ``dQ/da`` only).
        """
        h1 = self.hidden[0]

        def p(t: torch.Tensor) -> torch.Tensor:
            return t.detach() if detach_parameters else t

        h = torch.relu(torch.addmm(p(self.b0)[:h1], x, p(self.w0)[:, :h1]))
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = torch.addmm(p(b)[0], h, p(w)[0])
            if i < last:
                h = torch.relu(h)
        return h.squeeze(-1)


def orthogonal_init_(module: nn.Module, generator: torch.Generator, gain: float = 1.0) -> nn.Module:
    """Orthogonal weights (``gain``) and zero biases for every Linear layer of ``module``.

    The authors' discriminator used this initialisation. It matters with the gradient
    penalty: it starts the logit's input gradient near unit norm, so the penalty does
    not first inflate a random function that the GAN loss must then turn around.
    """
    for m in module.modules():
        if isinstance(m, nn.Linear):
            nn.init.orthogonal_(m.weight, gain, generator=generator)
            nn.init.zeros_(m.bias)
    return module


class Discriminator(nn.Module):
    """GAIL discriminator ``D(s, a) = sigmoid(logit)``; logit ``(B,)``, high means expert-like."""

    uses_next_obs = False

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int], generator: torch.Generator,
                 gamma: float = 0.99):
        super().__init__()
        self.mlp = orthogonal_init_(MLP(obs_dim + act_dim, hidden, 1, nn.Tanh, generator), generator)

    def forward(self, obs: torch.Tensor, act: torch.Tensor, next_obs: torch.Tensor | None = None,
                next_weight: torch.Tensor | None = None) -> torch.Tensor:
        """``obs (B, obs_dim)``, ``act (B, act_dim)`` -> logits ``(B,)``; ``next_*`` are ignored."""
        return self.mlp(torch.cat([obs, act], dim=-1)).squeeze(-1)

    def logits_with_input_grad(self, x: torch.Tensor, n_grad: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Logits of ``x = [obs, act]`` ``(N, in)`` -> ``(N,)``, and ``d logit / d x`` of the last
        ``n_grad`` rows, ``(n_grad, in)``.

        The input gradient is written out by the chain rule for the tanh MLP, so it is an
        ordinary (first-order) function of the parameters: the gradient penalty then needs
        one backward pass and no double backpropagation. Equal to ``autograd.grad`` of
        :meth:`forward` (tested).
        """
        linears = [m for m in self.mlp.net if isinstance(m, nn.Linear)]
        hidden = []
        h = x
        for layer in linears[:-1]:
            h = torch.tanh(layer(h))
            hidden.append(h[-n_grad:])
        logits = linears[-1](h).squeeze(-1)
        grad = linears[-1].weight.expand(n_grad, -1)  # d logit / d h_last
        for layer, h in zip(reversed(linears[:-1]), reversed(hidden)):
            grad = (grad * (1.0 - h * h)) @ layer.weight
        return logits, grad


class AIRLDiscriminator(nn.Module):
    """AIRL-structured logit ``f(s, s') = g(s) + gamma * w * h(s') - h(s)`` (Fu et al. 2018).

    ``g`` is a state-only reward term and ``h`` a shaping potential, both tanh MLPs.
    With TD3's deterministic policy there is no ``log pi`` term, so ``f`` is the
    discriminator logit directly. ``w`` (``next_weight``) is 1 except on a terminal
    transition without absorbing states, where the next state has no value (0).
    """

    uses_next_obs = True

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int], generator: torch.Generator,
                 gamma: float = 0.99):
        super().__init__()
        self.gamma = gamma
        self.g = orthogonal_init_(MLP(obs_dim, hidden, 1, nn.Tanh, generator), generator)
        self.h = orthogonal_init_(MLP(obs_dim, hidden, 1, nn.Tanh, generator), generator)

    def forward(self, obs: torch.Tensor, act: torch.Tensor, next_obs: torch.Tensor | None = None,
                next_weight: torch.Tensor | None = None) -> torch.Tensor:
        """``obs, next_obs (B, obs_dim)``, ``next_weight (B,)`` -> logits ``(B,)``; ``act`` is unused."""
        assert next_obs is not None, "the AIRL discriminator needs next observations"
        both = self.h(torch.cat([obs, next_obs], dim=0)).squeeze(-1)
        h_now, h_next = both[: obs.shape[0]], both[obs.shape[0]:]
        if next_weight is not None:
            h_next = h_next * next_weight
        return self.g(obs).squeeze(-1) + self.gamma * h_next - h_now


class FixedDiscriminator(nn.Module):
    """The untrained-discriminator ablation: logit 0 (``D = 0.5``) for every input."""

    uses_next_obs = False

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int], generator: torch.Generator,
                 gamma: float = 0.99):
        super().__init__()

    def forward(self, obs: torch.Tensor, act: torch.Tensor, next_obs: torch.Tensor | None = None,
                next_weight: torch.Tensor | None = None) -> torch.Tensor:
        return torch.zeros(obs.shape[0], dtype=obs.dtype)


DISCRIMINATORS: dict[str, type[nn.Module]] = {
    "gail": Discriminator, "airl": AIRLDiscriminator, "fixed": FixedDiscriminator,
}
