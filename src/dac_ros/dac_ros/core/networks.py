"""Networks: the deterministic actor, the twin critics, the discriminators.

Initialisation follows ``torch.nn.Linear``'s default (weights and biases uniform
in ``+-1/sqrt(fan_in)``) but draws from an explicit generator, so a seed fixes
every network.
"""
from __future__ import annotations

import math
from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn
from torch.optim.adam import adam as adam_update

from dac_ros.core.buffers import Batch


class LeanAdam(torch.optim.Adam):
    """torch's Adam with a lean step once its state exists: the same arithmetic on the same state
    tensors (``state_dict`` and ``load_state_dict`` are torch's), without ``Optimizer.step``'s per-call
    bookkeeping (the hook and profiler wrapper torch puts around every optimiser class's ``step``,
    collecting the parameters and their state anew, grouping them by device). With the fused kernel
    it increments the step counters and calls ``torch._fused_adam_`` itself; otherwise it steps
    through torch's functional form (``torch.optim.adam.adam``). On networks of this size that
    bookkeeping cost more than the fused update itself (``benchmarks/bench_update_speed.py``)."""

    def __init__(self, params: Sequence[torch.nn.Parameter], **kwargs):
        super().__init__(params, **kwargs)
        if len(self.param_groups) != 1 or self.param_groups[0]["amsgrad"]:
            raise ValueError("LeanAdam takes one parameter group, without amsgrad")
        self._lean: tuple[list[torch.Tensor], ...] | None = None   # exp_avgs, exp_avg_sqs, steps
        self._one_kernel = False

    def _patch_step_function(self) -> None:
        # torch wraps the class's step in its hook and profiler wrapper here; this class runs no
        # step hooks, so its step stays as written (zero_grad's profiler name is all that is kept).
        self._zero_grad_profile_name = f"Optimizer.zero_grad#{type(self).__name__}.zero_grad"

    @torch.no_grad()   # as torch's step (which enables grad for a closure itself)
    def step(self, closure=None):  # noqa: ANN001, ANN201 - torch's signature
        params = self.param_groups[0]["params"]
        grads = [p.grad for p in params]
        if closure is not None or self._lean is None or any(g is None for g in grads):
            loss = super().step(closure)            # creates the state; torch's own path for anything unusual
            if all(p in self.state for p in params):
                state = [self.state[p] for p in params]
                self._lean = ([s["exp_avg"] for s in state], [s["exp_avg_sq"] for s in state],
                              [s["step"] for s in state])
                # One fused call needs every parameter on one device, in one dtype (torch groups them).
                self._one_kernel = len({(p.device, p.dtype) for p in params}) == 1
            return loss
        group = self.param_groups[0]
        exp_avgs, exp_avg_sqs, steps = self._lean
        beta1, beta2 = group["betas"]
        if group["fused"] and self._one_kernel:
            torch._foreach_add_(steps, 1)
            kernel = torch._fused_adamw_ if group["decoupled_weight_decay"] else torch._fused_adam_
            kernel(params, grads, exp_avgs, exp_avg_sqs, [], steps, amsgrad=False, lr=group["lr"], beta1=beta1,
                   beta2=beta2, weight_decay=group["weight_decay"], eps=group["eps"], maximize=group["maximize"],
                   grad_scale=None, found_inf=None)
            return None
        adam_update(params, grads, exp_avgs, exp_avg_sqs, [], steps, foreach=group["foreach"], fused=group["fused"],
                    capturable=False, differentiable=False, decoupled_weight_decay=group["decoupled_weight_decay"],
                    amsgrad=False, beta1=beta1, beta2=beta2, lr=group["lr"], weight_decay=group["weight_decay"],
                    eps=group["eps"], maximize=group["maximize"])
        return None

    def zero_grad(self, set_to_none: bool = True) -> None:
        if not set_to_none:
            super().zero_grad(set_to_none=False)
            return
        for p in self.param_groups[0]["params"]:
            p.grad = None

    def load_state_dict(self, state_dict) -> None:  # noqa: ANN001 - torch's signature
        super().load_state_dict(state_dict)
        self._lean = None                            # new state tensors: collected again at the next step


def adam(params: Sequence[torch.nn.Parameter], lr: float) -> torch.optim.Adam:
    """Adam over ``params`` (:class:`LeanAdam`), with the fused kernel where this build has one (else the
    ``foreach`` one)."""
    try:
        return LeanAdam(params, lr=lr, fused=True)
    except (RuntimeError, TypeError):  # a build without the fused CPU kernel
        return LeanAdam(params, lr=lr, foreach=True)


def _uniform_(tensor: torch.Tensor, fan_in: int, generator: torch.Generator) -> None:
    bound = 1.0 / math.sqrt(fan_in)
    with torch.no_grad():
        tensor.uniform_(-bound, bound, generator=generator)


def logistic_tanh(x: torch.Tensor) -> torch.Tensor:
    """``tanh(x)``, computed as ``2 * sigmoid(2 x) - 1``: the same function (float32 results within
    2e-7 of ``torch.tanh``'s, tested; differentiable, with the same derivatives), about four times
    faster on the CPU: torch's tanh kernel runs there no faster with AVX2 or AVX-512 than without,
    its sigmoid does. The tanh layers were the largest share of the discriminator step's element-wise
    time (``benchmarks/bench_update_speed.py`` measures the full update with each)."""
    return torch.sigmoid(x * 2.0) * 2.0 - 1.0


class LogisticTanh(nn.Module):
    """:func:`logistic_tanh` as a layer (the discriminators' activation, in place of ``nn.Tanh``)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return logistic_tanh(x)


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
                 orthogonal: bool = True, layer_norm: bool = False):
        super().__init__()
        if not hidden:
            raise ValueError("the critic needs at least one hidden layer")
        self.n = n
        self.hidden = tuple(hidden)
        self.layer_norm = bool(layer_norm)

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
        h = torch.addmm(self.b0, x, self.w0).view(batch, self.n, self.hidden[0])  # (B, n, h1)
        h = self._activate(h).transpose(0, 1)  # (n, B, h1)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = torch.baddbmm(b, h, w)
            if i < last:
                h = self._activate(h)
        return h.squeeze(-1)

    def _activate(self, h: torch.Tensor) -> torch.Tensor:
        """ReLU, after a parameter-free layer normalisation over the last (unit) axis if enabled."""
        if self.layer_norm:
            h = F.layer_norm(h, h.shape[-1:])
        return torch.relu(h)

    def q1(self, x: torch.Tensor, detach_parameters: bool = False) -> torch.Tensor:
        """The first member only: ``(B, in_dim)`` -> ``(B,)``.

        With ``detach_parameters`` gradients flow to ``x`` but not into the critic's
        weights (the actor update needs ``dQ/da`` only).
        """
        h1 = self.hidden[0]

        def p(t: torch.Tensor) -> torch.Tensor:
            return t.detach() if detach_parameters else t

        h = self._activate(torch.addmm(p(self.b0)[:h1], x, p(self.w0)[:, :h1]))
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = torch.addmm(p(b)[0], h, p(w)[0])
            if i < last:
                h = self._activate(h)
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


def _accumulate(grads: dict[nn.Parameter, torch.Tensor], param: nn.Parameter, grad: torch.Tensor) -> None:
    grads[param] = grad if param not in grads else grads[param] + grad


class MLPDiscriminator(nn.Module):
    """GAIL's discriminator ``D(s, a) = sigmoid(logit)``, a tanh MLP; logit ``(B,)``, high means expert-like.

    With ``inputs="states"`` it is ``D(s, s')`` instead: the same MLP on the state and the next
    state, blind to the action.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int], generator: torch.Generator,
                 gamma: float = 0.99, inputs: str = "state-action"):
        super().__init__()
        self.judges_actions = inputs == "state-action"
        #: The batch fields the logit depends on, in input order (the gradient penalty is taken over them).
        self.penalty_inputs = ("obs", "act") if self.judges_actions else ("obs", "next_obs")
        width = obs_dim + (act_dim if self.judges_actions else obs_dim)
        self.mlp = orthogonal_init_(MLP(width, hidden, 1, LogisticTanh, generator), generator)

    def forward(self, obs: torch.Tensor, act: torch.Tensor, next_obs: torch.Tensor | None = None,
                next_weight: torch.Tensor | None = None) -> torch.Tensor:
        """``obs (B, obs_dim)`` and ``act (B, act_dim)`` (or ``next_obs (B, obs_dim)``) -> logits ``(B,)``."""
        return self.mlp(torch.cat([obs, act if self.judges_actions else next_obs], dim=-1)).squeeze(-1)

    def input_of(self, batch: Batch) -> torch.Tensor:
        """The MLP's input rows of a batch: ``[obs, act]`` (a view, no copy) or ``[obs, next_obs]``."""
        return batch.obs_act if self.judges_actions else torch.cat([batch.obs, batch.next_obs], dim=-1)

    def _layers(self) -> tuple[list[nn.Linear], list[nn.Module]]:
        """The MLP's linear layers and, between them, its (tanh) activations."""
        return ([m for m in self.mlp.net if isinstance(m, nn.Linear)],
                [m for m in self.mlp.net if not isinstance(m, nn.Linear)])

    def logits_with_input_grad(self, x: torch.Tensor, n_grad: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Logits of ``x = [obs, act]`` ``(N, in)`` -> ``(N,)``, and ``d logit / d x`` of the last
        ``n_grad`` rows, ``(n_grad, in)``.

        The input gradient is written out by the chain rule for the tanh MLP, so it is an
        ordinary (first-order) function of the parameters: a penalty on it needs one backward
        pass and no double backpropagation. Equal to ``autograd.grad`` of :meth:`forward`
        (tested); it is the readable reference that :meth:`loss_gradients_` is tested against.
        """
        linears, activations = self._layers()
        hidden = []
        h = x
        for layer, activation in zip(linears[:-1], activations):
            h = activation(layer(h))
            hidden.append(h[-n_grad:])
        logits = linears[-1](h).squeeze(-1)
        grad = linears[-1].weight.expand(n_grad, -1)  # d logit / d h_last
        for layer, h in zip(reversed(linears[:-1]), reversed(hidden)):
            grad = (grad * (1.0 - h * h)) @ layer.weight
        return logits, grad

    @torch.no_grad()
    def loss_gradients_(self, x: torch.Tensor, n: int, expert_weights: torch.Tensor,
                        penalty: float) -> tuple[torch.Tensor, ...]:
        """One training step's loss and parameter gradients, written out by hand (no autograd).

        ``x (3n, in)`` stacks ``n`` policy rows, ``n`` expert rows and the ``n`` interpolates
        the gradient penalty is taken at; ``expert_weights (n,)``. The loss is
        :func:`dac_ros.core.losses.discriminator_loss` plus ``penalty`` times
        :func:`dac_ros.core.losses.penalty_from_gradients` of the interpolates' input
        gradients, exactly as the autograd path computes it (tested); its gradient is
        stored in every parameter's ``.grad``. The GAN part is ordinary backpropagation; the
        penalty's part runs back through the chain rule of :meth:`logits_with_input_grad`
        and joins the backward pass at each hidden layer. It is kept because it pays: the full
        DAC update runs faster with it than with autograd's step (``benchmarks/REPORT.md``,
        update speed; ``benchmarks/bench_update_speed.py`` measures both).

        Returns:
            ``(GAN loss, penalty, mean expert logit, mean policy logit)``, scalars.
        """
        linears, activations = self._layers()
        hiddens, out = linears[:-1], linears[-1]
        acts = [x]                                    # h_0 = x, h_k = tanh(z_k)
        for layer, activation in zip(hiddens, activations):
            acts.append(activation(torch.addmm(layer.bias, acts[-1], layer.weight.t())))
        logits = torch.addmm(out.bias, acts[-1], out.weight.t()).squeeze(-1)
        policy_l, expert_l = logits[:n], logits[n:2 * n]
        gan = F.softplus(-expert_l).mul(expert_weights).mean() + F.softplus(policy_l).mean()
        slopes = [1.0 - h[2 * n:] * h[2 * n:] for h in acts[1:]]   # tanh' at the interpolates, per layer

        # Input gradient of the interpolates: c_K = w_out, u_k = c_k * s_k, c_{k-1} = u_k W_k.
        chain_c = [out.weight.expand(n, -1)]
        chain_u: list[torch.Tensor] = []
        for layer, s in zip(reversed(hiddens), reversed(slopes)):
            chain_u.append(chain_c[-1] * s)
            chain_c.append(chain_u[-1] @ layer.weight)
        chain_u.reverse()                             # chain_u[k-1] = u_k
        chain_c.reverse()                             # chain_c[k] = c_k, chain_c[0] = d logit / d x
        g = chain_c[0]
        norm = g.pow(2).sum(dim=1).add(1e-12).sqrt()
        gp = (norm - 1.0).pow(2).mean()

        grads: dict[nn.Parameter, torch.Tensor] = {}
        # Backward of the penalty through the chain, k = 1 .. K: what it adds to each d loss / d h_k.
        extra_h: list[torch.Tensor | None] = [None] * len(acts)
        if penalty > 0:
            c_bar = g * ((2.0 * penalty / n) * (norm - 1.0) / norm).unsqueeze(1)   # d loss / d c_0
            for k, layer in enumerate(hiddens, start=1):
                grads[layer.weight] = chain_u[k - 1].t() @ c_bar
                u_bar = c_bar @ layer.weight.t()
                c_bar = u_bar * slopes[k - 1]
                extra_h[k] = -2.0 * acts[k][2 * n:] * (u_bar * chain_c[k])
            grads[out.weight] = c_bar.sum(dim=0, keepdim=True)

        # Ordinary backward over all rows; the interpolates have no GAN term.
        delta = torch.zeros_like(logits)
        delta[:n] = torch.sigmoid(policy_l) / n
        delta[n:2 * n] = -torch.sigmoid(-expert_l) * expert_weights / n
        _accumulate(grads, out.weight, delta.unsqueeze(0) @ acts[-1])
        _accumulate(grads, out.bias, delta.sum().reshape(1))
        h_bar = delta.unsqueeze(1) * out.weight
        for k in range(len(hiddens), 0, -1):
            if extra_h[k] is not None:
                h_bar[2 * n:] += extra_h[k]
            z_bar = h_bar * (1.0 - acts[k] * acts[k])
            layer = hiddens[k - 1]
            _accumulate(grads, layer.weight, z_bar.t() @ acts[k - 1])
            _accumulate(grads, layer.bias, z_bar.sum(dim=0))
            if k > 1:
                h_bar = z_bar @ layer.weight
        for param, grad in grads.items():
            param.grad = grad
        return gan, gp, expert_l.mean(), policy_l.mean()


class AIRLDiscriminator(nn.Module):
    """AIRL-structured logit ``f(s, s') = g(s) + gamma * w * h(s') - h(s)`` (Fu et al. 2018).

    ``g`` is a state-only reward term and ``h`` a shaping potential, both tanh MLPs.
    With TD3's deterministic policy there is no ``log pi`` term, so ``f`` is the
    discriminator logit directly. ``w`` (``next_weight``) is 1 except on a terminal
    transition without absorbing states, where the next state has no value (0).
    """

    penalty_inputs = ("obs", "next_obs")

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int], generator: torch.Generator,
                 gamma: float = 0.99):
        super().__init__()
        self.gamma = gamma
        self.g = orthogonal_init_(MLP(obs_dim, hidden, 1, LogisticTanh, generator), generator)
        self.h = orthogonal_init_(MLP(obs_dim, hidden, 1, LogisticTanh, generator), generator)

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

    penalty_inputs = ()

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int], generator: torch.Generator,
                 gamma: float = 0.99):
        super().__init__()

    def forward(self, obs: torch.Tensor, act: torch.Tensor, next_obs: torch.Tensor | None = None,
                next_weight: torch.Tensor | None = None) -> torch.Tensor:
        return torch.zeros(obs.shape[0], dtype=obs.dtype, device=obs.device)


DISCRIMINATORS: dict[str, type[nn.Module]] = {
    "mlp": MLPDiscriminator, "airl": AIRLDiscriminator, "fixed": FixedDiscriminator,
}
