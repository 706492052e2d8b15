"""Absorbing-state wrapping, expert subsampling and the Episode type, against hand-built values."""
import numpy as np
import pytest

from dac_ros.core.absorbing import (ABSORBING, DONE, NOT_DONE, absorbing_state, add_indicator,
                                    expert_transitions, subsample, wrap_episode)
from dac_ros.core.agent import DACAgent
from dac_ros.core.config import AgentConfig
from dac_ros.core.episodes import Episode


def episode(steps: int, terminated: bool, truncated: bool = False, obs_dim: int = 2) -> Episode:
    obs = np.arange(steps * obs_dim, dtype=np.float32).reshape(steps, obs_dim) + 1.0
    return Episode(obs, np.full((steps, 1), 0.5, np.float32), obs + 100.0, terminated=terminated,
                   truncated=truncated, rewards=np.ones(steps, np.float32))


def test_indicator_and_absorbing_state():
    np.testing.assert_array_equal(add_indicator(np.array([[3.0, 4.0]])), [[3.0, 4.0, 0.0]])
    np.testing.assert_array_equal(absorbing_state(2), [0.0, 0.0, 1.0])


def test_true_termination_adds_one_absorbing_transition():
    t = wrap_episode(episode(3, terminated=True))
    assert t.size == 4
    np.testing.assert_array_equal(t.masks, [NOT_DONE, NOT_DONE, DONE, ABSORBING])
    np.testing.assert_array_equal(t.next_observations[2], absorbing_state(2))  # s_T -> s_a
    np.testing.assert_array_equal(t.observations[3], absorbing_state(2))  # (s_a, 0, s_a)
    np.testing.assert_array_equal(t.next_observations[3], absorbing_state(2))
    np.testing.assert_array_equal(t.actions[3], [0.0])
    np.testing.assert_array_equal(t.observations[:3, -1], 0.0)
    np.testing.assert_array_equal(t.next_observations[:2, :2], [[101, 102], [103, 104]])


def test_time_limit_adds_no_absorbing_transition():
    t = wrap_episode(episode(3, terminated=False, truncated=True))
    assert t.size == 3
    np.testing.assert_array_equal(t.masks, [NOT_DONE] * 3)  # bootstraps like any other step
    np.testing.assert_array_equal(t.next_observations[-1], [105.0, 106.0, 0.0])


def test_without_absorbing_states_termination_is_a_done_mask():
    t = wrap_episode(episode(3, terminated=True), absorbing=False)
    assert t.size == 3
    np.testing.assert_array_equal(t.masks, [NOT_DONE, NOT_DONE, DONE])
    np.testing.assert_array_equal(t.next_observations[-1], [105.0, 106.0, 0.0])


def test_subsampling_keeps_every_nth_and_all_absorbing_weighted():
    t = wrap_episode(episode(10, terminated=True))  # 10 ordinary + 1 absorbing
    kept = subsample(t, rate=4, offset=1)
    np.testing.assert_array_equal(kept.observations[:3, 0], t.observations[[1, 5, 9], 0])
    assert kept.size == 4
    assert kept.masks[-1] == ABSORBING
    np.testing.assert_allclose(kept.weights, [1.0, 1.0, 1.0, 0.25])


def test_expert_transitions_draw_a_fresh_offset_per_episode():
    episodes = [episode(40, terminated=True) for _ in range(30)]
    data = expert_transitions(episodes, subsampling=20, rng=np.random.default_rng(0))
    ordinary = data.masks != ABSORBING
    assert (data.masks == ABSORBING).sum() == 30  # every absorbing transition kept
    assert ordinary.sum() == 60  # two of every 40 steps
    first_obs = data.observations[ordinary][::2, 0]  # the first kept step of each episode: its offset
    assert len(np.unique(first_obs)) > 5
    np.testing.assert_allclose(data.weights[~ordinary], 1 / 20)


def test_demonstrations_with_no_step_left_are_refused_with_the_reason():
    # Truncated 5-step episodes (no absorbing transition): offsets 17, 12 and 10 of 20 fall past their ends.
    short = [episode(5, terminated=False, truncated=True) for _ in range(3)]
    with pytest.raises(ValueError, match=r"of 3 episodes \(15 steps\): subsampling 20 kept none"):
        expert_transitions(short, subsampling=20, rng=np.random.default_rng(0))
    # a terminated episode keeps its absorbing transition however it is subsampled
    assert expert_transitions([episode(5, terminated=True)], subsampling=20, rng=np.random.default_rng(0)).size == 1


def test_agent_observe_wraps_a_live_stream_like_an_episode():
    ep = episode(3, terminated=True)
    agent = DACAgent(2, 1, AgentConfig(reward="env", absorbing=True, start_steps=0), seed=0)
    for i in range(3):
        agent.observe(ep.observations[i], ep.actions[i], ep.next_observations[i], terminated=i == 2,
                      truncated=False, reward=1.0)
    stored = agent.replay.all()
    expected = wrap_episode(ep)
    np.testing.assert_array_equal(stored.obs.numpy(), expected.observations)
    np.testing.assert_array_equal(stored.next_obs.numpy(), expected.next_observations)
    np.testing.assert_array_equal(stored.masks.numpy(), expected.masks)
    assert agent.pending_updates == 3  # paper schedule: as many updates as the episode's steps


def test_episode_from_dict_and_validation():
    d = {"observations": np.zeros((4, 3)), "actions": np.zeros((4, 2)), "next_observations": np.zeros((4, 3)),
         "rewards": np.zeros(4), "terminated": True, "truncated": False, "success": True, "target": 1,
         "seed": 7}
    ep = Episode.from_dict(d)
    assert len(ep) == 4 and ep.terminated and not ep.truncated
    assert ep.metadata == {"success": True, "target": 1, "seed": 7}
    assert ep.observations.dtype == np.float32
    with pytest.raises(ValueError):
        Episode(np.zeros((4, 3)), np.zeros((3, 2)), np.zeros((4, 3)), terminated=False)
    with pytest.raises(ValueError):
        Episode(np.zeros((4, 3)), np.zeros((4, 2)), np.full((4, 3), np.nan), terminated=False)
    with pytest.raises(KeyError):
        Episode.from_dict({"observations": np.zeros((1, 1))})
