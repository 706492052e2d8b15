"""Observation standardisation with the demonstrations' statistics."""
from __future__ import annotations

import numpy as np

from dac_ros.core.absorbing import Transitions, absorbing_state, add_indicator, wrap_arrays
from dac_ros.core.normalization import ObservationNormalizer


def _transitions(obs: np.ndarray) -> Transitions:
    """One terminated episode through ``obs`` (its absorbing transition included)."""
    return wrap_arrays(obs[:-1], np.zeros((len(obs) - 1, 2), np.float32), obs[1:], None, terminated=True,
                       absorbing=True)


def test_varying_entries_are_standardised_and_constant_ones_only_centred():
    rng = np.random.default_rng(0)
    obs = np.stack([rng.normal(3.0, 2.0, 500), np.full(500, 0.7)], axis=1).astype(np.float32)
    norm = ObservationNormalizer.from_transitions(_transitions(obs))
    out = norm(add_indicator(obs))
    assert abs(out[:, 0].mean()) < 0.02 and abs(out[:, 0].std() - 1.0) < 0.02
    # A millimetre of drift on the entry the demonstrations never vary stays a millimetre.
    drifted = norm(add_indicator(np.array([[3.0, 0.701]], np.float32)))
    assert np.isclose(drifted[0, 1], 0.001, atol=1e-5)


def test_absorbing_states_stay_absorbing():
    obs = np.array([[1.0, 2.0], [3.0, 2.0]], np.float32)
    norm = ObservationNormalizer.from_transitions(_transitions(obs))
    s_a = absorbing_state(2)[None]
    assert np.array_equal(norm(s_a), s_a)


def test_the_statistics_survive_a_checkpoint():
    norm = ObservationNormalizer(np.array([1.0, 2.0]), np.array([0.5, 0.0]))
    back = ObservationNormalizer.from_state_dict(norm.state_dict())
    x = add_indicator(np.array([[2.0, 2.5]], np.float32))
    assert np.array_equal(back(x), norm(x))
