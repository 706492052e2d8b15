"""Idle (zero-action) demonstration steps are dropped from the expert buffer, except the ends."""
import numpy as np

from dac_ros.core.absorbing import ABSORBING, DONE, NOT_DONE, drop_idle, expert_transitions, wrap_episode
from dac_ros.core.episodes import Episode


def _episode(actions, terminated=True):
    actions = np.asarray(actions, np.float32)
    obs = np.arange(len(actions), dtype=np.float32)[:, None] * np.ones((1, 2), np.float32)
    return Episode(obs, actions, obs + 1, terminated=terminated)


def test_idle_steps_are_dropped_but_the_terminal_and_absorbing_rows_stay():
    ep = _episode([[0, 0], [0.5, 0], [0, 0], [0, -0.2], [0, 0]])   # the last (terminal) step is idle too
    kept = drop_idle(wrap_episode(ep, absorbing=True))
    np.testing.assert_array_equal(kept.observations[:, 0], [1, 3, 4, 0])       # rows 1, 3, terminal 4, absorbing
    np.testing.assert_array_equal(kept.masks, [NOT_DONE, NOT_DONE, DONE, ABSORBING])


def test_expert_transitions_drop_idle_by_default_and_keep_them_on_request():
    ep = _episode([[0, 0], [1, 1], [0, 0]], terminated=False)                  # truncated: no terminal row
    assert expert_transitions([ep], absorbing=True).size == 1
    assert expert_transitions([ep], absorbing=True, keep_idle=True).size == 3
    moving = _episode([[0.1, 0], [0, 0.3]])
    assert expert_transitions([moving], absorbing=True).size == 3                # nothing idle: 2 steps + absorbing


def test_the_absorbing_weight_scales_only_the_absorbing_rows_and_reaches_the_expert_buffer():
    from dac_ros.core import AgentConfig, DACAgent

    episodes = [_episode([[0.1, 0], [0, 0.3]]), _episode([[0.2, 0.1]]), _episode([[0.5, 0]], terminated=False)]
    plain = expert_transitions(episodes, absorbing=True)
    heavy = expert_transitions(episodes, absorbing=True, absorbing_weight=4.0)
    absorbing = plain.masks == ABSORBING
    assert absorbing.sum() == 2                                       # the truncated episode has none
    np.testing.assert_array_equal(heavy.weights[absorbing], 4 * plain.weights[absorbing])
    np.testing.assert_array_equal(heavy.weights[~absorbing], plain.weights[~absorbing])
    agent = DACAgent(2, 2, AgentConfig(subsampling=1, expert_absorbing_weight=4.0), episodes, seed=0)
    stored = agent.expert.state_dict()["data"]
    weights, indicator = stored[:, -1], stored[:, 2]                   # the last column, and s's indicator
    np.testing.assert_array_equal(np.sort(weights[indicator == 1]), [4.0, 4.0])
    assert set(weights[indicator == 0].tolist()) == {1.0}


def test_a_larger_idle_threshold_also_drops_hesitations_and_reaches_the_expert_buffer():
    from dac_ros.core import AgentConfig, DACAgent

    ep = _episode([[0.04, 0], [0.5, 0.02], [0, -0.03], [0.05, 0.01], [0.02, 0]])   # the last (terminal) step small
    kept = expert_transitions([ep], absorbing=True, idle_action=0.045)
    np.testing.assert_array_equal(kept.observations[:, 0], [1, 3, 4, 0])         # 0.5 and 0.05 moves, terminal, absorbing
    assert expert_transitions([ep], absorbing=True).size == 6                     # the default: nothing is exactly zero
    agent = DACAgent(2, 2, AgentConfig(subsampling=1, idle_action=0.045), [ep], seed=0)
    assert len(agent.expert) == 4
