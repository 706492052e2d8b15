"""A synthetic human operator: a VR-controller-like pose stream that solves the Kuka tasks.

Pure Python/numpy (no rclpy); the ``synthetic_teleop`` node runs it at 90 Hz.
It sees what a person in the headset would see, taken from the simulator's
``Transition`` observation (block positions relative to the tool, the task's
one-hot encoding; see ``dac_kuka_sim.layout``), and moves a virtual hand. Its
motion is meant to look like a person's, not like the scripted experts':

* a reaction delay at the start of each episode;
* curved, varied paths: each reach is a minimum-jerk move along a quadratic
  Bezier curve whose control point is pushed sideways by a random amount in a
  random direction, so repeated episodes take different (multi-modal) routes;
* speed drawn per move; hesitations (the hand stops for a moment mid-move);
* occasional sub-optimal detours: heading first toward a wrong block, then
  correcting;
* physiological tremor (8-12 Hz), sensor noise and a slow drift of the hand;
* re-clutching: when the hand has wandered too far from a comfortable spot the
  operator releases the clutch, brings the hand back, and presses it again;
* closed loop: after each move it looks again (new observation) and plans a
  correction from where the tool actually is.

Hand motion maps to the robot as the recorder maps it:
``d_robot = scale * R(device_to_robot_rpy) @ d_hand``, so the operator moves its
hand by ``R^T d_robot / scale``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from dac_ros.settings import documented, non_negative, positive, unit_interval
from dac_ros.teleop import rotation_from_rpy


def _range(value) -> str | None:
    return None if len(value) == 2 and 0 <= value[0] <= value[1] else "must be [low, high] with 0 <= low <= high"


@dataclass(frozen=True)
class OperatorConfig:
    """How the synthetic operator behaves (SI units)."""

    scale: float = documented(1.0, "Must equal the recorder's scale (robot metres per hand metre).", positive)
    device_to_robot_rpy: tuple[float, float, float] = documented((0.0, 0.0, 0.0),
        "Must equal the recorder's rotation from the controller frame to the robot frame.")
    speed_range: tuple[float, float] = documented((0.10, 0.22),
        "Hand speed of a move, drawn uniformly per move (m/s of the tool).", _range)
    reaction_delay_range: tuple[float, float] = documented((0.3, 0.9),
        "Delay before the first move of an episode (s).", _range)
    curvature: float = documented(0.35,
        "Sideways offset of a path's Bezier control point, as a fraction of the move's length (max).", non_negative)
    hesitation_probability: float = documented(0.25, "Chance that a move pauses once midway.", unit_interval)
    hesitation_range: tuple[float, float] = documented((0.2, 0.6), "Length of a pause (s).", _range)
    detour_probability: float = documented(0.15,
        "Chance per episode of first heading toward a wrong block (Reach) for part of the way.", unit_interval)
    tremor_amplitude: float = documented(0.0008, "Amplitude of the 8-12 Hz tremor (m).", non_negative)
    sensor_noise: float = documented(0.0003, "Standard deviation of white noise on every sample (m).", non_negative)
    drift_std: float = documented(0.002,
        "Stationary standard deviation of a slow drift of the hand (m).", non_negative)
    reclutch_radius: float = documented(0.25,
        "The operator re-clutches when the hand is this far from its comfortable spot (m).", positive)
    aim_height: float = documented(0.035, "Reach: aim this far above the target block's centre (m).")
    aim_jitter: float = documented(0.008, "Reach: random offset of the aim point per episode (m).", non_negative)


@dataclass
class _Move:
    start_time: float
    duration: float
    p0: np.ndarray      # (3,) tool-relative start (robot frame, m): always zero at planning time
    p1: np.ndarray      # (3,) Bezier control point
    p2: np.ndarray      # (3,) end
    pause_at: float     # fraction of the move where a pause happens (>1: none)
    pause: float        # its length (s)


def _min_jerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10 - 15 * s + 6 * s * s)


@dataclass
class SyntheticOperator:
    """Produces controller samples for one task; feed it observations, ask it for poses.

    Times are seconds on one monotonic clock.
    """

    task: str
    seed: int = 0
    config: OperatorConfig = field(default_factory=OperatorConfig)

    def __post_init__(self) -> None:
        from dac_kuka_sim.layout import observation_layout

        self.layout = observation_layout(self.task)
        self.rng = np.random.default_rng(self.seed)
        self.rotation = rotation_from_rpy(*self.config.device_to_robot_rpy)
        self.home = np.array([0.0, 0.3, 1.1])   # comfortable hand spot in the tracking frame (m)
        self.hand = self.home.copy()             # noiseless hand position
        self.clutch = False
        self.episode_id: int | None = None
        self.obs: np.ndarray | None = None
        self.obs_time = -math.inf
        self.move: _Move | None = None
        self.move_origin_hand = self.hand.copy()
        self.wait_until = 0.0
        self.detour_block: int | None = None
        self.aim_offset = np.zeros(3)
        self.reclutching: tuple[float, np.ndarray, float] | None = None  # (start, hand at start, end)
        self.drift = np.zeros(3)
        self.tremor_phase = self.rng.uniform(0, 2 * math.pi, size=3)
        self.tremor_freq = self.rng.uniform(8.0, 12.0, size=3)
        self.last_time: float | None = None
        self.push_stage = 0

    # ------------------------------------------------------------------ perception

    def observe(self, observation: np.ndarray, episode_id: int, now: float) -> None:
        """The latest observation of the simulator (after a step) and its episode id."""
        if episode_id != self.episode_id:
            self._new_episode(episode_id, now)
        self.obs = np.asarray(observation, dtype=np.float64)
        self.obs_time = now

    def _new_episode(self, episode_id: int, now: float) -> None:
        c = self.config
        self.episode_id = episode_id
        self.move = None
        self.clutch = False
        self.push_stage = 0
        self.wait_until = now + self.rng.uniform(*c.reaction_delay_range)
        self.aim_offset = self.rng.normal(0.0, c.aim_jitter, size=3) * np.array([1.0, 1.0, 0.5])
        self.detour_block = None
        if self.rng.random() < c.detour_probability:
            self.detour_block = -1  # chosen once the target is known

    def _block_offset(self, index: int) -> np.ndarray:
        """Block ``index``'s centre minus the tool point (m, robot frame), from the observation."""
        assert self.obs is not None
        return self.layout.metres(self.obs, f"block_{index}_pos")

    def _one_hot(self, name: str) -> int:
        assert self.obs is not None
        return int(np.argmax(self.layout.get(self.obs, name)))

    def goal_offset(self) -> np.ndarray:
        """Where the tool should go next, relative to the tool (m, robot frame)."""
        if "target" in self.layout.names:
            target = self._one_hot("target")
            if self.detour_block == -1:
                others = [i for i in range(3) if i != target]
                self.detour_block = int(self.rng.choice(others))
            if self.detour_block is not None:
                # Head for the wrong block first; give up on it after one move.
                aim = self._block_offset(self.detour_block) + np.array([0.0, 0.0, 0.08])
                return aim * self.rng.uniform(0.3, 0.6)
            return self._block_offset(target) + np.array([0.0, 0.0, self.config.aim_height]) + self.aim_offset
        return self._push_goal()

    def _push_goal(self) -> np.ndarray:
        """PushNext: get behind the block (seen from its partner), lower, then push it toward the partner."""
        push, partner = self._one_hot("push"), self._one_hot("next_to")
        block, other = self._block_offset(push), self._block_offset(partner)
        direction = other - block
        direction[2] = 0.0
        direction /= max(np.linalg.norm(direction), 1e-6)
        behind = block - 0.07 * direction
        if self.push_stage == 0:            # above the spot behind the block
            goal = behind + np.array([0.0, 0.0, 0.10 - block[2]])
            if np.linalg.norm(goal[:2]) < 0.02:
                self.push_stage = 1
        if self.push_stage == 1:            # down to block height
            goal = behind + np.array([0.0, 0.0, 0.0])
            if abs(goal[2]) < 0.015 and np.linalg.norm(goal[:2]) < 0.025:
                self.push_stage = 2
        if self.push_stage == 2:            # push toward the partner, stopping a block-width short
            goal = other - 0.075 * direction - 0.04 * direction
            goal[2] = block[2]
        return goal

    # ------------------------------------------------------------------ action

    def _plan(self, now: float) -> None:
        c = self.config
        end = self.goal_offset()
        distance = float(np.linalg.norm(end))
        if self.detour_block is not None and self.detour_block >= 0:
            self.detour_block = None  # the detour is this one move
        speed = self.rng.uniform(*c.speed_range)
        duration = max(distance / speed, 0.25)
        side = self.rng.normal(size=3)
        if distance > 1e-6:
            side -= side.dot(end) / distance**2 * end
        side_norm = np.linalg.norm(side)
        side = side / side_norm if side_norm > 1e-9 else np.zeros(3)
        control = 0.5 * end + side * self.rng.uniform(0.0, c.curvature) * distance
        pause_at = self.rng.uniform(0.3, 0.7) if self.rng.random() < c.hesitation_probability else 2.0
        self.move = _Move(now, duration, np.zeros(3), control, end, pause_at, self.rng.uniform(*c.hesitation_range))
        self.move_origin_hand = self.hand.copy()

    def _move_progress(self, now: float) -> tuple[float, bool]:
        """Fraction of the current move reached at ``now`` (with its pause), and whether it is over."""
        m = self.move
        assert m is not None
        elapsed = now - m.start_time
        pause_start = m.pause_at * m.duration
        if elapsed > pause_start:
            elapsed = max(pause_start, elapsed - m.pause)
        s = elapsed / m.duration
        return _min_jerk(s), s >= 1.0

    def _hand_for(self, robot_offset: np.ndarray) -> np.ndarray:
        return self.move_origin_hand + self.rotation.T @ robot_offset / self.config.scale

    def sample(self, now: float) -> tuple[np.ndarray, np.ndarray, bool]:
        """The controller's position (3,), orientation quaternion (4,: x, y, z, w) and clutch at ``now``."""
        c = self.config
        dt = 0.0 if self.last_time is None else max(now - self.last_time, 0.0)
        self.last_time = now
        if self.obs is not None and now >= self.wait_until:
            self._act(now)
        # Slow drift (Ornstein-Uhlenbeck, 2 s time constant) only while the clutch is held.
        theta = 0.5
        if dt > 0:
            self.drift += -theta * self.drift * dt + c.drift_std * math.sqrt(2 * theta * dt) * self.rng.normal(size=3)
        tremor = c.tremor_amplitude * np.sin(2 * math.pi * self.tremor_freq * now + self.tremor_phase)
        noise = self.rng.normal(0.0, c.sensor_noise, size=3)
        position = self.hand + (self.drift if self.clutch else 0.0) + tremor + noise
        tilt = self.rng.normal(0.0, 0.01, size=3)
        quaternion = np.array([tilt[0], tilt[1], tilt[2], 1.0])
        return position, quaternion / np.linalg.norm(quaternion), self.clutch

    def _act(self, now: float) -> None:
        c = self.config
        if self.reclutching is not None:
            start, origin, until = self.reclutching
            s = _min_jerk((now - start) / (until - start))
            self.hand = origin + s * (self.home - origin)
            if now >= until:
                self.reclutching = None
                self.clutch = True
                self.move = None
            return
        if not self.clutch:
            self.clutch = True
            self.move = None
            return
        if np.linalg.norm(self.hand - self.home) > c.reclutch_radius:
            self.clutch = False
            self.reclutching = (now, self.hand.copy(), now + self.rng.uniform(0.4, 0.8))
            return
        if self.move is None:
            # Act only on an observation taken after the previous move ended (look, then move).
            self._plan(now)
        s, over = self._move_progress(now)
        m = self.move
        path = (1 - s) ** 2 * m.p0 + 2 * (1 - s) * s * m.p1 + s * s * m.p2
        self.hand = self._hand_for(path)
        if over:
            self.move = None
            self.wait_until = now + self.rng.uniform(0.05, 0.25)  # a glance before correcting
