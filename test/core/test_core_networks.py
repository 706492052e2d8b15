"""Networks: the fused twin critic is two independent MLPs; the AIRL logit has its structure."""
import pytest
import torch

from dac_ros.core.networks import AIRLDiscriminator, FixedDiscriminator, TwinCritic


def reference_member(critic: TwinCritic, k: int, x: torch.Tensor) -> torch.Tensor:
    def act(h: torch.Tensor) -> torch.Tensor:
        if critic.layer_norm:  # by hand: zero mean, unit (biased) variance over the units, eps 1e-5
            h = (h - h.mean(-1, keepdim=True)) / torch.sqrt(h.var(-1, unbiased=False, keepdim=True) + 1e-5)
        return torch.relu(h)

    h1 = critic.hidden[0]
    h = act(x @ critic.w0[:, k * h1:(k + 1) * h1] + critic.b0[k * h1:(k + 1) * h1])
    for i, (w, b) in enumerate(zip(critic.weights, critic.biases)):
        h = h @ w[k] + b[k]
        if i < len(critic.weights) - 1:
            h = act(h)
    return h.squeeze(-1)


def test_twin_critic_members_are_separate_mlps():
    critic = TwinCritic(5, (7, 6), torch.Generator().manual_seed(0))
    x = torch.randn(4, 5)
    q = critic(x)
    assert q.shape == (2, 4)
    for k in range(2):
        torch.testing.assert_close(q[k], reference_member(critic, k, x))
    torch.testing.assert_close(critic.q1(x), q[0])
    assert not torch.allclose(q[0], q[1])  # independently initialised


def test_layer_normalised_twin_critic_members_are_separate_normalised_mlps():
    critic = TwinCritic(5, (7, 6), torch.Generator().manual_seed(0), layer_norm=True)
    x = torch.randn(4, 5) * 10
    q = critic(x)
    for k in range(2):
        torch.testing.assert_close(q[k], reference_member(critic, k, x))
    torch.testing.assert_close(critic.q1(x), q[0])
    plain = TwinCritic(5, (7, 6), torch.Generator().manual_seed(0))
    assert not torch.allclose(plain(x), q)  # same weights, the normalisation changes the values
    # bounded extrapolation: scaling the input far out barely moves a normalised critic
    far = critic(x * 1000)
    assert far.abs().max() < 10 * q.abs().max() + 10 and plain(x * 1000).abs().max() > 100 * plain(x).abs().max()


def test_q1_with_detached_parameters_passes_gradient_to_the_input_only():
    critic = TwinCritic(3, (8, 8), torch.Generator().manual_seed(0))
    x = torch.randn(4, 3, requires_grad=True)
    critic.q1(x, detach_parameters=True).sum().backward()
    assert x.grad is not None and x.grad.abs().sum() > 0
    assert all(p.grad is None for p in critic.parameters())


def test_airl_logit_is_g_plus_discounted_h_next_minus_h():
    d = AIRLDiscriminator(3, 1, (8,), torch.Generator().manual_seed(0), gamma=0.9)
    s, s2 = torch.randn(5, 3), torch.randn(5, 3)
    w = torch.tensor([1.0, 1.0, 0.0, 1.0, 0.0])
    out = d(s, torch.zeros(5, 1), s2, w)
    expected = d.g(s).squeeze(-1) + 0.9 * w * d.h(s2).squeeze(-1) - d.h(s).squeeze(-1)
    torch.testing.assert_close(out, expected)


def test_fixed_discriminator_outputs_one_half():
    d = FixedDiscriminator(3, 1, (8,), torch.Generator())
    assert list(d.parameters()) == []
    torch.testing.assert_close(torch.sigmoid(d(torch.randn(4, 3), torch.randn(4, 1))), torch.full((4,), 0.5))


def test_closed_form_input_gradient_matches_autograd():
    from dac_ros.core.networks import MLPDiscriminator

    d = MLPDiscriminator(4, 2, (16, 8), torch.Generator().manual_seed(0))
    x = torch.randn(9, 6)
    logits, grad = d.logits_with_input_grad(x, n_grad=3)
    torch.testing.assert_close(logits, d(x[:, :4], x[:, 4:]))
    xg = x[-3:].clone().requires_grad_(True)
    (expected,) = torch.autograd.grad(d(xg[:, :4], xg[:, 4:]).sum(), xg)
    torch.testing.assert_close(grad, expected)
    # and its gradient in the parameters equals double backpropagation's
    from dac_ros.core import losses

    params = list(d.parameters())[:-1]  # the output bias does not move the input gradient
    closed = torch.autograd.grad(losses.penalty_from_gradients(grad), params)
    double = torch.autograd.grad(losses.gradient_penalty(d, [x[-3:, :4], x[-3:, 4:]]), params)
    for a, b in zip(closed, double):
        torch.testing.assert_close(a, b)


def test_hand_written_discriminator_step_gradients_equal_autograd():
    """loss_gradients_ gives the autograd loss, penalty and parameter gradients, for any depth,
    with and without the penalty, with expert weights."""
    from dac_ros.core import losses
    from dac_ros.core.networks import MLPDiscriminator

    n = 6
    for hidden in [(16, 8), (5,), (7, 6, 4)]:
        d = MLPDiscriminator(4, 2, hidden, torch.Generator().manual_seed(1))
        x = torch.randn(3 * n, 6, generator=torch.Generator().manual_seed(2))
        w = torch.tensor([1.0, 0.5, 2.0, 1.0, 0.05, 1.0])
        for lam in (10.0, 0.0):
            d.zero_grad(set_to_none=True)
            logits, grad = d.logits_with_input_grad(x, n)
            gan = losses.discriminator_loss(logits[n:2 * n], logits[:n], w)
            gp = losses.penalty_from_gradients(grad)
            (gan + lam * gp).backward()
            expected = [p.grad.clone() for p in d.parameters()]
            d.zero_grad(set_to_none=True)
            out = d.loss_gradients_(x, n, w, lam)
            torch.testing.assert_close(out[0], gan.detach())
            torch.testing.assert_close(out[1], gp.detach())
            torch.testing.assert_close(out[2], logits[n:2 * n].mean().detach())
            torch.testing.assert_close(out[3], logits[:n].mean().detach())
            for p, e in zip(d.parameters(), expected):
                torch.testing.assert_close(p.grad, e)


@pytest.mark.parametrize("kernel", [{"fused": True}, {"foreach": True},
                                    {"fused": True, "weight_decay": 0.1, "decoupled_weight_decay": True},
                                    {"fused": True, "weight_decay": 0.1, "maximize": True}])
def test_lean_adam_steps_exactly_as_torch_adam_and_its_state_round_trips(kernel):
    from dac_ros.core.networks import LeanAdam

    def net():
        torch.manual_seed(0)
        return torch.nn.Sequential(torch.nn.Linear(5, 16), torch.nn.ReLU(), torch.nn.Linear(16, 2))

    ours, theirs = net(), net()
    lean = LeanAdam(list(ours.parameters()), lr=1e-2, **kernel)
    plain = torch.optim.Adam(list(theirs.parameters()), lr=1e-2, **kernel)
    x = torch.randn(32, 5, generator=torch.Generator().manual_seed(1))

    def step(model, optimizer, k):
        optimizer.zero_grad(set_to_none=True)
        (model(x * k) ** 2).mean().backward()
        optimizer.step()

    for k in range(1, 6):
        step(ours, lean, k)
        step(theirs, plain, k)
    for a, b in zip(ours.parameters(), theirs.parameters()):
        assert torch.equal(a, b)
    import copy as copying

    saved = copying.deepcopy(plain.state_dict())   # torch's state_dict shares the live state tensors
    assert all(torch.equal(lean.state_dict()["state"][i]["exp_avg_sq"], saved["state"][i]["exp_avg_sq"])
               and int(lean.state_dict()["state"][i]["step"]) == 5 for i in saved["state"])
    # A checkpoint loaded into it: it goes on from the loaded state, not from the one it collected before.
    copy = net()
    copy.load_state_dict(theirs.state_dict())
    resumed = LeanAdam(list(copy.parameters()), lr=1e-2, **kernel)
    step(copy, resumed, 1)                 # creates (and collects) a fresh state ...
    copy.load_state_dict(theirs.state_dict())
    resumed.load_state_dict(saved)         # ... replaced by the checkpoint's
    for k in (6, 7):
        step(copy, resumed, k)
        step(theirs, plain, k)
    for a, b in zip(copy.parameters(), theirs.parameters()):
        assert torch.equal(a, b)
    assert all(p.grad is None for p in ours.parameters()) is False
    lean.zero_grad()
    assert all(p.grad is None for p in ours.parameters())
    # Its step runs outside torch's step wrapper: no step hooks (torch's Adam runs them).
    calls = []
    from torch.optim.optimizer import register_optimizer_step_pre_hook

    handle = register_optimizer_step_pre_hook(lambda opt, *_: calls.append(type(opt).__name__))
    try:
        step(ours, lean, 8)
        step(theirs, plain, 8)
    finally:
        handle.remove()
    assert calls == ["Adam"]


def test_logistic_tanh_is_tanh_with_tanh_derivatives():
    """The discriminators' activation is tanh to float32 rounding, with its first and second derivatives
    (the autograd gradient penalty differentiates through it twice), and keeps tanh's limits."""
    from dac_ros.core.networks import LogisticTanh, MLPDiscriminator, logistic_tanh

    x = torch.cat([torch.linspace(-30.0, 30.0, 120_001), torch.tensor([0.0, -0.0, 1e-6, -1e-6, 1e-30])])
    assert (logistic_tanh(x) - torch.tanh(x)).abs().max() <= 2e-7
    limits = logistic_tanh(torch.tensor([float("inf"), -float("inf"), 100.0, -100.0, float("nan")]))
    assert limits[:4].tolist() == [1.0, -1.0, 1.0, -1.0] and torch.isnan(limits[4])
    z = torch.linspace(-8.0, 8.0, 2001, dtype=torch.float64, requires_grad=True)
    first, = torch.autograd.grad(logistic_tanh(z).sum(), z, create_graph=True)
    second, = torch.autograd.grad(first.sum(), z)
    t = torch.tanh(z.detach())
    torch.testing.assert_close(first.detach(), 1.0 - t * t)
    torch.testing.assert_close(second, -2.0 * t * (1.0 - t * t))
    d = MLPDiscriminator(4, 2, (16, 8), torch.Generator().manual_seed(0))
    assert sum(isinstance(m, LogisticTanh) for m in d.mlp.net) == 2
