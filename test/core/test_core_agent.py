"""The agent: the discriminator learns, checkpoints round-trip, seeds reproduce, schedules book updates."""
import dataclasses
import math

import numpy as np
import pytest
import torch

from dac_ros.core.absorbing import wrap_episode
from dac_ros.core.agent import DACAgent
from dac_ros.core.bc import BCAgent
from dac_ros.core.episodes import Episode
from dac_ros.core.config import AgentConfig, DiscriminatorConfig, TD3Config, variant
from dac_ros.core.toy import PointReach, point_reach_demonstrations

SMALL = AgentConfig(subsampling=1, start_steps=20, td3=TD3Config(actor_hidden=(32, 32), critic_hidden=(32, 32)),
                    discriminator=DiscriminatorConfig(hidden=(32, 32)))


@pytest.fixture(scope="module")
def demos():
    return point_reach_demonstrations(5, seed=0)


def fill(agent: DACAgent, steps: int, seed: int = 3) -> None:
    env = PointReach()
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        action = agent.act(obs, explore=True)
        nxt, r, term, trunc, _ = env.step(action)
        agent.observe(obs, action, nxt, term, trunc, r)
        obs = env.reset()[0] if term or trunc else nxt


def test_discriminator_separates_a_toy_batch():
    """Expert and policy visit the same states but act differently: D must tell them apart."""
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1, 1, (200, 4)).astype(np.float32)
    expert = Episode(obs, np.full((200, 2), 0.5, np.float32), obs, terminated=False, truncated=True)
    agent = DACAgent(4, 2, dataclasses.replace(SMALL, absorbing=False), [expert], seed=0)
    agent.replay.add(wrap_episode(Episode(obs, np.full((200, 2), -0.5, np.float32), obs, terminated=False,
                                          truncated=True), absorbing=False))
    first = agent.update(1)
    for _ in range(10):
        last = agent.update(20)
    assert last["disc_loss"] < first["disc_loss"] - 0.3
    assert last["expert_logit"] > last["policy_logit"] + 0.5
    assert last["logit_spread"] == pytest.approx(last["expert_logit"] - last["policy_logit"])


def test_checkpoint_round_trip_reproduces_actions(demos, tmp_path):
    agent = DACAgent(4, 2, SMALL, demos, seed=1)
    fill(agent, 60)
    agent.update()
    path = tmp_path / "agent.pt"
    torch.save(agent.state_dict(include_replay=True), path)
    restored = DACAgent.from_state_dict(torch.load(path, weights_only=True))
    obs = np.random.default_rng(5).uniform(-1, 1, (10, 4)).astype(np.float32)
    for o in obs:
        np.testing.assert_array_equal(agent.act(o, explore=False), restored.act(o, explore=False))
    # training continues identically (same buffers, optimisers and random state)
    a, b = agent.update(3), restored.update(3)
    assert a == b
    np.testing.assert_array_equal(agent.act(obs[0], explore=True), restored.act(obs[0], explore=True))


def test_same_seed_same_result(demos):
    results = []
    for _ in range(2):
        agent = DACAgent(4, 2, SMALL, demos, seed=7)
        fill(agent, 50)
        results.append(agent.update(4))
    assert results[0] == results[1]
    other = DACAgent(4, 2, SMALL, demos, seed=8)
    fill(other, 50)
    assert other.update(4) != results[0]


def test_episode_schedule_books_the_episode_length_after_warmup(demos):
    agent = DACAgent(4, 2, dataclasses.replace(SMALL, start_steps=5), demos, seed=0)
    o = np.zeros(4, np.float32)
    a = np.zeros(2, np.float32)
    for i in range(4):  # an episode ending before the warm-up is over books nothing
        agent.observe(o, a, o, False, i == 3)
    assert agent.pending_updates == 0
    for i in range(6):
        agent.observe(o, a, o, i == 5, False)
    assert agent.pending_updates == 6
    stats = agent.update()
    assert stats["td3_steps"] == 6 and stats["discriminator_steps"] == 6
    assert agent.pending_updates == 0 and agent.update() == {}


@pytest.mark.parametrize("catch_up", [False, True])
def test_catch_up_books_the_random_steps_once_when_they_are_done(demos, catch_up):
    agent = DACAgent(4, 2, dataclasses.replace(SMALL, start_steps=5, catch_up=catch_up), demos, seed=0)
    o = np.zeros(4, np.float32)
    a = np.zeros(2, np.float32)
    for i in range(4):  # an episode that ends before start_steps: nothing yet, either way
        agent.observe(o, a, o, False, i == 3)
    assert agent.pending_updates == 0
    for i in range(6):  # the episode that crosses start_steps (env steps 5-10)
        agent.observe(o, a, o, i == 5, False)
    assert agent.pending_updates == (10 if catch_up else 6)   # every env step so far, or only its own
    for i in range(3):  # later episodes earn their own steps only
        agent.observe(o, a, o, i == 2, False)
    assert agent.pending_updates == (13 if catch_up else 9)
    assert agent.update()["td3_steps"] == agent.td3_steps == (13 if catch_up else 9)


@pytest.mark.parametrize("catch_up", [False, True])
def test_catch_up_with_the_step_schedule_books_every_step_at_start_steps(demos, catch_up):
    agent = DACAgent(4, 2, dataclasses.replace(SMALL, start_steps=4, schedule="step", updates_per_step=0.5,
                                               catch_up=catch_up), demos, seed=0)
    o = np.zeros(4, np.float32)
    for _ in range(3):
        agent.observe(o, np.zeros(2, np.float32), o, False, False)
    assert agent.pending_updates == 0
    agent.observe(o, np.zeros(2, np.float32), o, False, False)   # the 4th step: start_steps done
    assert agent.pending_updates == (2 if catch_up else 0)      # 4 x 0.5, or 0.5
    for _ in range(2):
        agent.observe(o, np.zeros(2, np.float32), o, False, False)
    assert agent.pending_updates == (3 if catch_up else 1)      # 3.0, or 1.5


def test_catch_up_without_random_steps_changes_nothing(demos):
    booked = []
    for catch_up in (False, True):
        agent = DACAgent(4, 2, dataclasses.replace(SMALL, start_steps=0, catch_up=catch_up), demos, seed=0)
        o = np.zeros(4, np.float32)
        for i in range(7):
            agent.observe(o, np.zeros(2, np.float32), o, i in (2, 6), False)
        booked.append(agent.pending_updates)
    assert booked == [7, 7]


def test_step_schedule_books_the_ratio(demos):
    agent = DACAgent(4, 2, dataclasses.replace(SMALL, start_steps=0, schedule="step", updates_per_step=0.5),
                     demos, seed=0)
    o = np.zeros(4, np.float32)
    for _ in range(5):
        agent.observe(o, np.zeros(2, np.float32), o, False, False)
    assert agent.pending_updates == 2  # 2.5 booked, 2 whole ones to run
    assert agent.update()["td3_steps"] == 2


def test_warmup_actions_are_random_then_the_policy_acts(demos):
    agent = DACAgent(4, 2, dataclasses.replace(SMALL, start_steps=3), demos, seed=0)
    o = np.zeros(4, np.float32)
    random_actions = [agent.act(o, explore=True) for _ in range(3)]
    assert not np.allclose(random_actions[0], random_actions[1])
    greedy = agent.act(o, explore=False)
    np.testing.assert_array_equal(greedy, agent.act(o, explore=False))
    assert greedy.shape == (2,) and np.all(np.abs(greedy) <= 1)


@pytest.mark.parametrize("name", ["dac", "gail", "logd", "airl", "airl-noabs", "fixed-gail", "dac-noabs"])
def test_every_variant_updates(demos, name):
    agent = DACAgent(4, 2, variant(name, SMALL), demos, seed=0)
    fill(agent, 40)
    stats = agent.update()  # every booked update: discriminator steps, then TD3 steps
    assert stats["td3_steps"] > 0 and all(math.isfinite(v) for v in stats.values())
    if name == "fixed-gail":
        assert "disc_loss" not in stats and stats["reward"] == pytest.approx(math.log(2))
    if name == "logd":
        assert stats["reward"] < 0
    if name == "gail":
        assert stats["reward"] > 0
    if variant(name).absorbing and name != "fixed-gail":
        assert "absorbing_reward" in stats


def test_observation_normalisation_uses_expert_statistics(demos):
    agent = DACAgent(4, 2, dataclasses.replace(SMALL, normalize_observations=True), demos, seed=0)
    expert = agent.expert.all()
    ordinary = expert.obs[expert.masks != -1][:, :-1]
    assert ordinary.mean(dim=0).abs().max() < 0.5  # roughly standardised
    absorbing = expert.obs[expert.masks == -1]
    torch.testing.assert_close(absorbing, torch.tensor([[0.0, 0, 0, 0, 1]]).expand_as(absorbing))


def test_td3_alone_needs_no_demonstrations():
    agent = DACAgent(4, 2, variant("td3", SMALL), None, seed=0)
    fill(agent, 40)
    stats = agent.update(3)
    assert "disc_loss" not in stats and stats["td3_steps"] == 3


def test_behavioural_cloning_fits_and_round_trips(demos, tmp_path):
    bc = BCAgent(4, 2, expert_episodes=demos, seed=0)
    first = bc.update(1)["bc_loss"]
    last = bc.update(200)["bc_loss"]
    assert last < first / 3
    torch.save(bc.state_dict(), tmp_path / "bc.pt")
    restored = BCAgent.from_state_dict(torch.load(tmp_path / "bc.pt", weights_only=True))
    o = demos[0].observations[0]
    np.testing.assert_array_equal(bc.act(o), restored.act(o))


def test_booked_updates_give_the_same_networks_in_chunks(demos):
    """update(T) and T/4 calls of update(4) run the same steps in the same order."""
    whole, chunked = (DACAgent(4, 2, SMALL, demos, seed=0) for _ in range(2))
    for agent in (whole, chunked):
        fill(agent, 60)
    booked = whole.pending_updates
    assert booked > 8
    whole.update()
    first = chunked.update(4)
    assert first["discriminator_steps"] == 8 and first["td3_steps"] == 0   # the batch's discriminator steps first
    while chunked.pending_updates:
        chunked.update(4)
    assert chunked.td3_steps == whole.td3_steps == booked and chunked.discriminator_steps == booked
    probe = np.linspace(-1, 1, 4).astype(np.float32)
    np.testing.assert_array_equal(chunked.act(probe, explore=False), whole.act(probe, explore=False))


def test_a_fixed_discriminator_learns_from_no_demonstrations():
    """The survival-bonus ablation: D = 0.5 everywhere needs no expert buffer (nothing to train)."""
    from dac_ros.core.config import variant
    from dac_ros.core.toy import PointReach

    agent = DACAgent(PointReach.obs_dim, PointReach.act_dim, variant("fixed-gail"), None, seed=0)
    env = PointReach()
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        action = agent.act(obs, explore=True)
        nxt, _, term, trunc, _ = env.step(action)
        agent.observe(obs, action, nxt, term, trunc)
        obs = nxt if not (term or trunc) else env.reset(seed=1)[0]
    stats = agent.update(5)
    assert agent.td3_steps == 5 and agent.discriminator_steps == 0 and agent.expert is None
    assert abs(stats["reward"] - 0.6931) < 1e-3   # -log(1 - 0.5) on every step: a pure survival bonus


def test_demonstrations_of_other_dimensions_are_refused_first_and_later(demos):
    wrong = Episode(np.zeros((3, 5), np.float32), np.zeros((3, 2), np.float32), np.zeros((3, 5), np.float32),
                    terminated=True, truncated=False)
    with pytest.raises(ValueError, match=r"expert episode of dims \(5, 2\) for an agent of \(4, 2\)"):
        DACAgent(4, 2, SMALL, [wrong], seed=0)
    agent = DACAgent(4, 2, SMALL, demos, seed=0)
    before = len(agent.expert)
    with pytest.raises(ValueError, match=r"dims \(5, 2\)"):
        agent.add_expert_episodes([demos[0], wrong])
    assert len(agent.expert) == before   # nothing added
    agent.add_expert_episodes(demos[:1])
    assert len(agent.expert) > before


def test_the_mlp_discriminator_was_called_gail_and_old_files_still_load(demos, tmp_path):
    """Checkpoints and config.json files written before the rename say kind "gail"."""
    old = variant("dac", SMALL).to_dict()
    old["discriminator"]["kind"] = "gail"
    assert AgentConfig.from_dict(old) == variant("dac", SMALL)
    assert AgentConfig.from_dict(old).discriminator.kind == "mlp"
    agent = DACAgent(4, 2, SMALL, demos, seed=2)
    fill(agent, 40)
    agent.update()
    state = agent.state_dict(include_replay=True)
    state["config"]["discriminator"]["kind"] = "gail"
    torch.save(state, tmp_path / "old.pt")
    restored = DACAgent.from_state_dict(torch.load(tmp_path / "old.pt", weights_only=True))
    assert restored.config.discriminator.kind == "mlp"
    probe = np.full(4, 0.2, np.float32)
    np.testing.assert_array_equal(restored.act(probe, explore=False), agent.act(probe, explore=False))
    assert restored.update(2) == agent.update(2)


@pytest.mark.parametrize("inputs", ["state-action", "states"])
def test_the_closed_form_discriminator_step_is_autograds(demos, inputs):
    """The hand-written gradients of the MLP discriminator's step equal those of autograd (to rounding),
    on D(s, a) and on the state-only D(s, s')."""
    config = dataclasses.replace(SMALL, discriminator=dataclasses.replace(SMALL.discriminator, inputs=inputs))
    agents = [DACAgent(4, 2, config, demos, seed=3) for _ in range(2)]
    for agent in agents:
        fill(agent, 40)
    closed, auto = (a.reward_model for a in agents)
    auto.closed_form = False
    assert closed.closed_form
    policy, expert = agents[0].replay.sample(50), agents[0].expert.sample(50)
    alpha = torch.rand(50, generator=torch.Generator().manual_seed(0))
    a, b = closed.train_step(policy, expert, alpha), auto.train_step(policy, expert, alpha)
    assert a.keys() == b.keys() and a["disc_gp"] > 0
    for key in a:
        torch.testing.assert_close(a[key], b[key])
    for p, q in zip(closed.network.parameters(), auto.network.parameters()):
        assert p.grad is not None and p.grad.abs().sum() > 0
        torch.testing.assert_close(p.grad, q.grad)


def test_the_state_only_discriminator_is_blind_to_the_action(demos):
    """D(s, s') scores a transition by where it went: a different action with the same next state
    gets the same logit, a different next state does not (D(s, a) is the other way round)."""
    config = dataclasses.replace(SMALL, discriminator=dataclasses.replace(SMALL.discriminator, inputs="states"))
    agent = DACAgent(4, 2, config, demos, seed=0)
    fill(agent, 40)
    agent.update(20)
    batch = agent.replay.sample(16)
    model = agent.reward_model
    other_action = batch._replace(act=-batch.act)
    other_next = batch._replace(next_obs=batch.next_obs + 0.3)
    torch.testing.assert_close(model.logits(other_action), model.logits(batch))
    assert (model.logits(other_next) - model.logits(batch)).abs().max() > 1e-3
    paper = DACAgent(4, 2, SMALL, demos, seed=0).reward_model
    torch.testing.assert_close(paper.logits(other_next), paper.logits(batch))
    assert (paper.logits(other_action) - paper.logits(batch)).abs().max() > 1e-3


def test_a_cloned_actor_acts_like_the_demonstrations_from_the_first_step(demos):
    """bc_pretrain_steps: before any env step the actor already reaches the toy goal most of the time
    (the untrained one never does), and exploring uses it (plus noise) instead of uniform draws."""
    def successes(agent: DACAgent) -> int:
        env, reached = PointReach(), 0
        for episode in range(20):
            obs, _ = env.reset(seed=100 + episode)
            for _ in range(100):
                obs, _, terminated, truncated, _ = env.step(agent.act(obs, explore=False))
                if terminated or truncated:
                    break
            reached += int(terminated)
        return reached

    cloned = DACAgent(4, 2, dataclasses.replace(SMALL, bc_pretrain_steps=500), demos, seed=0)
    plain = DACAgent(4, 2, SMALL, demos, seed=0)
    assert successes(cloned) >= 10 and successes(plain) == 0
    assert cloned.env_steps == 0 and cloned.actor_steps == 0
    probe = np.full(4, 0.3, np.float32)
    greedy = cloned.act(probe, explore=False)
    noise = SMALL.td3.exploration_noise
    explored = np.stack([cloned.act(probe, explore=True) for _ in range(200)])
    assert np.abs(explored.mean(axis=0) - greedy).max() < 3 * noise / np.sqrt(200) + 0.02
    assert explored.std(axis=0).max() < 2 * noise          # uniform draws in [-1, 1] have std 0.58
    wrapped = torch.from_numpy(np.append(probe, 0.0).astype(np.float32)[None])
    np.testing.assert_array_equal(cloned.td3.actor_target(wrapped).detach().numpy()[0], greedy)   # targets too


def test_the_cloning_term_pulls_the_actor_to_the_demonstrations_the_same_however_batches_are_scored(demos):
    """td3.bc_weight: the actor's loss gains TD3+BC's cloning term, so after the same updates its actions
    are nearer the demonstrations' than without it; scoring the TD3 batches together or one by one
    still gives the same networks, bit for bit."""
    def trained(bc_weight: float, scored_together: int) -> DACAgent:
        td3 = dataclasses.replace(SMALL.td3, bc_weight=bc_weight, actor_warmup_updates=0)
        agent = DACAgent(4, 2, dataclasses.replace(SMALL, td3=td3), demos, seed=5)
        agent.scored_together = scored_together
        fill(agent, 60)
        agent.update(300)
        return agent

    def cloning_error(agent: DACAgent) -> float:
        rows = agent.expert.all()
        keep = rows.masks != -1
        with torch.no_grad():
            return float(((agent.td3.actor(rows.obs[keep]) - rows.act[keep]) ** 2).sum(dim=1).mean())

    plain, cloned, one_by_one = trained(0.0, 100), trained(2.0, 100), trained(2.0, 1)
    assert cloned.actor_steps > 100
    assert cloning_error(cloned) < 0.5 * cloning_error(plain)
    for p, q in zip(cloned.td3.actor.parameters(), one_by_one.td3.actor.parameters()):
        assert torch.equal(p, q)
