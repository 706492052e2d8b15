"""Deploy mode, free of ROS: a trained policy drives simulators, and holds still when it should.

``dac_learner`` with ``mode:=deploy`` feeds :class:`PolicyDriver` the observations that arrive
(reset answers and transitions) and the time now and then; it sends the :class:`Command` s
and logs the :class:`Warning` s it gets back. The policy acts on each fresh observation;
the command is zero displacement (hold still):

- while paused (the node's ``~/pause`` service);
- for an observation the step check refuses (wrong size, NaN, outside the layout's bounds,
  a foreign frame): a broken sensor reading must not move the arm;
- once per ``command_timeout`` for a simulator that sent no observation for that long (counted
  from the last observation, or from the reset the node asked of it at start-up).
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np

from dac_ros.learner import Command, Output, Warning
from dac_ros.transitions import Rejected, StepCheck, as_vector


class PolicyDriver:
    """Commands for ``sims`` from ``policy`` (observation -> action in [-1, 1])."""

    def __init__(self, policy: Callable[[np.ndarray], Any], sims: list[str], check: StepCheck,
                 command_timeout: float, now: float):
        self.policy, self.check, self.command_timeout = policy, check, float(command_timeout)
        self.sims = list(sims)
        self.paused = False
        self.heard = {sim: now for sim in self.sims}   # last observation (or zero command) per simulator
        self._hold = np.zeros(check.act_dim, np.float32)

    def asked(self, sim: str, now: float) -> None:
        """A reset was asked of ``sim``: its silence counts from ``now`` (no hold while the answer is due)."""
        self.heard[sim] = now

    def on_reset(self, sim: str, observation: Any, now: float) -> list[Output]:
        """A reset was answered with its first observation."""
        try:
            obs = as_vector(observation, self.check.obs_dim, "initial observation")
            self.check.check_observation(obs, "initial observation")
        except Rejected as error:
            return self._refused(sim, error, now)
        return self._act(sim, obs, now)

    def on_transition(self, sim: str, frame: str | None, observation: Any, action: Any, next_observation: Any,
                      reward: float, now: float) -> list[Output]:
        """A step arrived: the policy acts on where it ended."""
        try:
            _, _, next_obs = self.check(frame, observation, action, next_observation, reward)
        except Rejected as error:
            return self._refused(sim, error, now)
        return self._act(sim, next_obs, now)

    def tick(self, now: float) -> list[Output]:
        """Zero displacement for every simulator silent for ``command_timeout`` (once per period)."""
        outputs: list[Output] = []
        for sim in self.sims:
            if now - self.heard[sim] > self.command_timeout:
                self.heard[sim] = now
                outputs.append(Command(sim, self._hold.copy()))
        return outputs

    def pause(self, paused: bool) -> list[Output]:
        """Pause (every simulator is told to hold still at once) or resume (on the next observation)."""
        self.paused = bool(paused)
        return [Command(sim, self._hold.copy()) for sim in self.sims] if self.paused else []

    def _act(self, sim: str, obs: np.ndarray, now: float) -> list[Output]:
        self.heard[sim] = now
        if self.paused:
            return [Command(sim, self._hold.copy())]
        return [Command(sim, np.asarray(self.policy(obs), np.float32))]

    def _refused(self, sim: str, error: Rejected, now: float) -> list[Output]:
        self.heard[sim] = now
        return [Warning(f"deploy-{error.reason}", f"{sim or '/'}: {error}; holding still"),
                Command(sim, self._hold.copy())]
