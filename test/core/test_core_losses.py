"""The pure functions of DAC against hand-computed values."""
import math

import pytest
import torch

from dac_ros.core import losses


def test_td3_target_with_absorbing_states_always_bootstraps():
    r = torch.tensor([1.0, 2.0, 3.0])
    next_q = torch.tensor([[10.0, 20.0, 30.0], [12.0, 18.0, 40.0]])  # min: 10, 18, 30
    masks = torch.tensor([1.0, 0.0, -1.0])
    y = losses.td3_target(r, next_q, masks, gamma=0.5, absorbing=True)
    torch.testing.assert_close(y, torch.tensor([1 + 5.0, 2 + 9.0, 3 + 15.0]))


def test_td3_target_without_absorbing_states_stops_at_termination():
    r = torch.tensor([1.0, 2.0])
    next_q = torch.tensor([[10.0, 20.0], [12.0, 18.0]])
    y = losses.td3_target(r, next_q, torch.tensor([1.0, 0.0]), gamma=0.5, absorbing=False)
    torch.testing.assert_close(y, torch.tensor([6.0, 2.0]))


def test_target_action_is_zeroed_at_absorbing_next_states():
    a = torch.tensor([[0.5, -0.5], [0.3, 0.2], [0.9, 0.9]])
    out = losses.mask_target_action(a, torch.tensor([1.0, 0.0, -1.0]))
    torch.testing.assert_close(out, torch.tensor([[0.5, -0.5], [0.0, 0.0], [0.0, 0.0]]))


def test_target_smoothing_noise_is_clipped():
    a = torch.zeros(1000, 1)
    out = losses.smoothed_target_action(a, noise_std=10.0, noise_clip=0.5, generator=torch.Generator().manual_seed(0))
    assert out.abs().max() <= 0.5 + 1e-6 and out.std() > 0.4


def test_absorbing_rows_are_left_out_of_the_actor_loss():
    q1 = torch.tensor([1.0, 3.0, 1000.0])
    loss = losses.actor_loss(q1, torch.tensor([1.0, 0.0, -1.0]))
    assert loss.item() == pytest.approx(-2.0)


def test_critic_loss_sums_the_mse_of_each_critic():
    q = torch.tensor([[1.0, 2.0], [0.0, 0.0]])
    target = torch.tensor([2.0, 2.0])
    assert losses.critic_loss(q, target).item() == pytest.approx(0.5 + 4.0)


def test_gradient_penalty_of_a_linear_discriminator():
    w = torch.tensor([3.0, 4.0])  # ||grad|| = 5 everywhere -> (5 - 1)^2 = 16
    x = torch.randn(7, 2)
    gp = losses.gradient_penalty(lambda x: x @ w + 1.0, [x])
    assert gp.item() == pytest.approx(16.0)
    # over two inputs jointly: grad = (3, 4 | 12) -> norm 13 -> 144
    gp2 = losses.gradient_penalty(lambda s, a: s @ w + 12.0 * a[:, 0], [x, torch.randn(7, 1)])
    assert gp2.item() == pytest.approx(144.0)


def test_gradient_penalty_is_differentiable_in_the_parameters():
    w = torch.tensor([0.6, 0.0], requires_grad=True)
    gp = losses.gradient_penalty(lambda x: x @ w, [torch.randn(5, 2)])
    gp.backward()  # d/dw (||w|| - 1)^2 = 2 (||w|| - 1) w / ||w|| = (-0.8, 0)
    torch.testing.assert_close(w.grad, torch.tensor([-0.8, 0.0]))


def test_interpolation_uses_one_alpha_per_sample():
    e, p = torch.zeros(2, 3), torch.ones(2, 3)
    (mixed,) = losses.interpolate([e], [p], torch.tensor([0.25, 1.0]))
    torch.testing.assert_close(mixed, torch.tensor([[0.25] * 3, [1.0] * 3]))


def test_reward_variants_signs_and_values():
    logits = torch.tensor([-2.0, 0.0, 2.0])
    d = torch.sigmoid(logits)
    dac = losses.reward_from_logits(logits, "dac")
    gail = losses.reward_from_logits(logits, "gail")
    logd = losses.reward_from_logits(logits, "logd")
    torch.testing.assert_close(dac, torch.log(d) - torch.log(1 - d))
    torch.testing.assert_close(gail, -torch.log(1 - d))
    torch.testing.assert_close(logd, torch.log(d))
    assert dac[0] < 0 < dac[2] and dac[1] == 0  # either sign
    assert (gail > 0).all()  # survival bonus
    assert (logd < 0).all()  # step penalty
    assert gail[1].item() == pytest.approx(math.log(2))  # the fixed discriminator's reward
    with pytest.raises(ValueError):
        losses.reward_from_logits(logits, "nope")


def test_discriminator_loss_expert_labelled_one():
    zero = torch.zeros(4)
    assert losses.discriminator_loss(zero, zero).item() == pytest.approx(2 * math.log(2))
    good = losses.discriminator_loss(torch.full((4,), 5.0), torch.full((4,), -5.0))
    bad = losses.discriminator_loss(torch.full((4,), -5.0), torch.full((4,), 5.0))
    assert good < 0.02 < 10 < bad
    weighted = losses.discriminator_loss(torch.zeros(2), torch.zeros(2), torch.tensor([1.0, 0.5]))
    assert weighted.item() == pytest.approx(0.75 * math.log(2) + math.log(2))


def test_polyak_update():
    target, source = [torch.tensor([1.0, 2.0])], [torch.tensor([3.0, 6.0])]
    losses.polyak_update_(target, source, tau=0.25)
    torch.testing.assert_close(target[0], torch.tensor([1.5, 3.0]))
