"""The agent's update is the paper's algorithm box: the same networks, bit for bit, as the steps
written out plainly from the agent's own networks, optimisers, buffers and random generator and
the (hand-tested) maths of ``dac_ros.core.losses``."""
import dataclasses

import numpy as np
import pytest
import torch

from dac_ros.core import losses
from dac_ros.core.agent import DACAgent
from dac_ros.core.config import AgentConfig, DiscriminatorConfig, TD3Config, variant
from dac_ros.core.toy import PointReach, point_reach_demonstrations

# Small networks; an actor warm-up and a learning-rate decay that both happen within the test.
CONFIG = AgentConfig(subsampling=2, start_steps=30,
                     td3=TD3Config(actor_hidden=(16, 16), critic_hidden=(16, 16), batch_size=32,
                                   actor_warmup_updates=5, actor_lr_decay_every=8, actor_grad_clip=0.5),
                     discriminator=DiscriminatorConfig(hidden=(16, 16), batch_size=24))


def filled_agent(config: AgentConfig, seed: int = 4) -> DACAgent:
    demos = None if config.reward == "env" else point_reach_demonstrations(4, seed=0)
    agent = DACAgent(PointReach.obs_dim, PointReach.act_dim, config, demos, seed=seed)
    env = PointReach()
    obs, _ = env.reset(seed=seed)
    while agent.env_steps < 80 or agent.pending_updates == 0:
        action = agent.act(obs, explore=True)
        nxt, r, term, trunc, _ = env.step(action)
        agent.observe(obs, action, nxt, term, trunc, r)
        obs = env.reset()[0] if term or trunc else nxt
    return agent


def reference_update(agent: DACAgent, n: int) -> None:
    """``n`` discriminator steps, then ``n`` TD3 steps scored by the discriminator they leave."""
    cfg, td3, g = agent.config, agent.config.td3, agent.generator
    reward_model = agent.reward_model
    if reward_model is not None and reward_model.trains:
        d, lam = reward_model.network, cfg.discriminator.gradient_penalty
        b = cfg.discriminator.batch_size
        for _ in range(n):
            policy, expert = agent.replay.sample(b), agent.expert.sample(b)
            alpha = torch.rand(b, generator=g)
            if reward_model.closed_form:
                mixed = losses.interpolate([expert.obs_act], [policy.obs_act], alpha)[0]
                d.loss_gradients_(torch.cat([policy.obs_act, expert.obs_act, mixed]), b, expert.weights, lam)
            else:  # AIRL: the penalty over (s, s') by double backpropagation
                w_p, w_e = (torch.ones_like(x.masks) if cfg.absorbing else x.masks.clamp(min=0) for x in (policy, expert))
                policy_logits = d(policy.obs, None, policy.next_obs, w_p)
                expert_logits = d(expert.obs, None, expert.next_obs, w_e)
                mixed = losses.interpolate([expert.obs, expert.next_obs, w_e], [policy.obs, policy.next_obs, w_p], alpha)
                gp = losses.gradient_penalty(lambda s, s2, w: d(s, None, s2, w), mixed, n_differentiable=2)
                gan = losses.discriminator_loss(expert_logits, policy_logits, expert.weights)
                reward_model.optimizer.zero_grad(set_to_none=True)
                (gan + lam * gp).backward()
            reward_model.optimizer.step()
    parts = agent.td3
    actor, critic, actor_target, critic_target = parts.actor, parts.critic, parts.actor_target, parts.critic_target
    for _ in range(n):
        batch = agent.replay.sample(td3.batch_size)
        noise = torch.randn((td3.batch_size, agent.act_dim), generator=g)
        with torch.no_grad():
            if reward_model is None:
                rewards = batch.rewards
            else:
                w = torch.ones_like(batch.masks) if cfg.absorbing else batch.masks.clamp(min=0)
                rewards = losses.reward_from_logits(reward_model.network(batch.obs, batch.act, batch.next_obs, w),
                                                    cfg.reward)
            next_action = losses.smoothed_target_action(actor_target(batch.next_obs), td3.policy_noise,
                                                        td3.noise_clip, noise=noise)
            if cfg.absorbing:
                next_action = losses.mask_target_action(next_action, batch.masks)
            target = losses.td3_target(rewards, critic_target(torch.cat([batch.next_obs, next_action], 1)),
                                       batch.masks, td3.gamma, cfg.absorbing)
        critic_loss = losses.critic_loss(critic(batch.obs_act), target)
        parts.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        parts.critic_optimizer.step()
        parts.steps += 1
        if parts.steps % td3.policy_delay:
            continue
        if parts.steps > td3.actor_warmup_updates:
            for group in parts.actor_optimizer.param_groups:
                group["lr"] = td3.actor_lr * td3.actor_lr_decay ** (parts.steps // td3.actor_lr_decay_every)
            q1 = critic.q1(torch.cat([batch.obs, actor(batch.obs)], 1), detach_parameters=True)
            parts.actor_optimizer.zero_grad(set_to_none=True)
            losses.actor_loss(q1, batch.masks).backward()
            torch.nn.utils.clip_grad_norm_(actor.parameters(), td3.actor_grad_clip, foreach=True)
            parts.actor_optimizer.step()
            parts.actor_steps += 1
        losses.polyak_update_([*critic_target.parameters(), *actor_target.parameters()],
                              [*critic.parameters(), *actor.parameters()], td3.tau)


def tensors(agent: DACAgent) -> dict[str, torch.Tensor]:
    """Every parameter and optimiser moment of the agent's networks, by name."""
    modules = {"actor": agent.td3.actor, "critic": agent.td3.critic, "actor_target": agent.td3.actor_target,
               "critic_target": agent.td3.critic_target}
    optimisers = {"actor_opt": agent.td3.actor_optimizer, "critic_opt": agent.td3.critic_optimizer}
    if agent.reward_model is not None:
        modules["discriminator"] = agent.reward_model.network
        if agent.reward_model.optimizer is not None:
            optimisers["discriminator_opt"] = agent.reward_model.optimizer
    out = {f"{m}.{k}": v for m, module in modules.items() for k, v in module.state_dict().items()}
    for o, opt in optimisers.items():
        for i, state in opt.state_dict()["state"].items():
            out.update({f"{o}.{i}.{k}": v for k, v in state.items()})
    return out


@pytest.mark.parametrize("name", ["dac", "gail", "airl-noabs", "fixed-gail", "td3"])
def test_update_is_the_algorithm_box_bit_for_bit(name):
    ours, reference = filled_agent(variant(name, CONFIG)), filled_agent(variant(name, CONFIG))
    assert tensors(ours).keys() == tensors(reference).keys()
    for _ in range(3):   # three episodes' updates, one call each
        booked = ours.pending_updates
        assert booked == reference.pending_updates > 0
        stats = ours.update()
        reference_update(reference, booked)
        reference._owed = reference._owed_td3 = 0.0
        assert stats["td3_steps"] == ours.td3_steps == reference.td3_steps
        mine, theirs = tensors(ours), tensors(reference)
        for key in mine:
            assert torch.equal(mine[key], theirs[key]), key
        assert torch.equal(ours.generator.get_state(), reference.generator.get_state())
        for agent in (ours, reference):  # one more episode of data, the same for both
            obs = np.full(4, 0.3, np.float32)
            for t in range(12):
                agent.observe(obs, agent.act(obs, explore=True), obs * 0.9, False, t == 11)
    assert ours.actor_steps > 0 and ours.td3.actor_lr < CONFIG.td3.actor_lr   # warm-up and decay were reached


def test_update_in_chunks_is_the_algorithm_box_too():
    """The node's way of running booked updates (a few per callback) changes nothing."""
    config = dataclasses.replace(variant("dac", CONFIG), schedule="step", updates_per_step=0.5)
    ours, reference = filled_agent(config), filled_agent(config)
    booked = ours.pending_updates
    while ours.pending_updates:
        ours.update(min(3, ours.pending_updates))   # as the learner does (more would run extra updates)
    assert ours.td3_steps == ours.discriminator_steps == booked
    reference_update(reference, booked)
    mine, theirs = tensors(ours), tensors(reference)
    assert all(torch.equal(mine[k], theirs[k]) for k in mine)
