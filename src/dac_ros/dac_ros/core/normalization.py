"""Observation standardisation with fixed (expert) statistics, absorbing-state aware."""
from __future__ import annotations

import numpy as np
import torch

from dac_ros.core.absorbing import Transitions, is_absorbing


class ObservationNormalizer:
    """``x -> (x - mean) / std`` on the observation part of wrapped observations.

    The indicator column is left alone and absorbing states stay all zeros, so
    ``s_a`` keeps its meaning after normalisation.

    An entry whose std is below ``min_std`` (one the demonstrations hold constant, such as the
    tool's orientation on the Kuka tasks) is only centred, not scaled: dividing by a near-zero std
    would turn a millimetre of drift in the policy's own data into a feature that tells it from the
    expert at a glance.

    Args:
        mean, std: ``(obs_dim,)`` statistics of the raw (unwrapped) observations.
        min_std: the std below which an entry is left unscaled.
    """

    def __init__(self, mean: np.ndarray, std: np.ndarray, min_std: float = 1e-3):
        self.mean = np.asarray(mean, dtype=np.float32)
        std = np.asarray(std, dtype=np.float32)
        self.std = np.where(std < min_std, np.float32(1.0), std).astype(np.float32)

    @classmethod
    def from_transitions(cls, transitions: Transitions) -> "ObservationNormalizer":
        """Statistics of the non-absorbing observations (and next observations) of ``transitions``."""
        obs = np.concatenate([transitions.observations, transitions.next_observations])
        obs = obs[~is_absorbing(obs)][:, :-1]
        return cls(obs.mean(axis=0), obs.std(axis=0))

    def __call__(self, wrapped_obs: np.ndarray) -> np.ndarray:
        """``(..., obs_dim + 1)`` -> same shape, float32."""
        out = np.array(wrapped_obs, dtype=np.float32, copy=True)
        absorbing = is_absorbing(out)
        out[..., :-1] = (out[..., :-1] - self.mean) / self.std
        out[absorbing] = 0.0
        out[absorbing, -1] = 1.0
        return out

    def transitions(self, t: Transitions) -> Transitions:
        return t._replace(observations=self(t.observations), next_observations=self(t.next_observations))

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Tensors only, so checkpoints load with ``torch.load(weights_only=True)``."""
        return {"mean": torch.from_numpy(self.mean.copy()), "std": torch.from_numpy(self.std.copy())}

    @classmethod
    def from_state_dict(cls, state: dict[str, torch.Tensor]) -> "ObservationNormalizer":
        return cls(state["mean"].numpy(), state["std"].numpy(), min_std=0.0)
