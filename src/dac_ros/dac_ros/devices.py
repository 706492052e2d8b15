"""Velocity devices and the keyboard as a controller pose stream (pure Python/numpy, no rclpy).

``demo_recorder`` takes one input: a controller pose (``PoseStamped``) and a
clutch (``Bool``), mapped to the arm by :mod:`dac_ros.teleop` with its filter,
watchdog and validation. A device that gives velocities instead of poses (a
SpaceMouse's ``spacenav/twist``, ``teleop_twist_joy``'s or
``teleop_twist_keyboard``'s ``cmd_vel``, a gamepad's ``joy`` axes, the
keyboard of a terminal) goes through the same mapping by integrating its
velocity into a pose::

    p(t) = p(t0) + sum over commands k of v_k * (min(t, t_k + timeout, t_{k+1}) - t_k)

where ``v_k`` is the device's k-th velocity (robot-frame m/s, clipped in norm
to ``max_speed``) and ``t_k`` its arrival time. A velocity counts only while
the clutch is held and for at most ``timeout`` s after it arrived: a device
that stops sending (unplugged, crashed) stops the pose, and its clutch is
released. Only the position is integrated; the recorder does not map the
controller's orientation, so the stream's orientation is the identity.

Device values become a velocity by an axis map: ``v[i] = scale[i] *
values[axes[i]]`` (``axes[i] = -1``: no input drives robot axis ``i``; a
negative ``scale`` flips it), with inputs smaller in magnitude than
``deadband`` read as zero.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar, Sequence

import numpy as np

from dac_ros.settings import documented, non_negative, one_of, positive, problems

INPUTS = ("twist", "twist_stamped", "joy")
USUAL_TOPICS = {"twist": "cmd_vel", "twist_stamped": "cmd_vel", "joy": "joy"}
EPISODE_ACTIONS = ("start", "stop", "discard")


def three_indices(value: Sequence[int]) -> str | None:
    ok = len(value) == 3 and all(int(v) == v and v >= -1 for v in value)
    return None if ok else "must be 3 indices, each >= 0, or -1 for none"


def three_finite(value: Sequence[float]) -> str | None:
    return None if len(value) == 3 and all(math.isfinite(v) for v in value) else "must be 3 finite numbers"


def button(value: int) -> str | None:
    return None if value >= -1 else "must be a button index >= 0, or -1 for none"


def above_one(value: float) -> str | None:
    return None if value > 1 else "must be > 1"


def _validate(config, prefix: str) -> None:
    """Raise ValueError naming every field of ``config`` whose check fails (as ``prefix.field``)."""
    bad = problems(config, prefix + ".")
    if bad:
        raise ValueError("; ".join(bad))


@dataclass(frozen=True)
class StreamConfig:
    """The pose stream a device adapter publishes, and the recorder it talks to."""

    PREFIX: ClassVar[str] = "stream"  # of the ROS parameters
    pose_topic: str = documented("controller_pose", "pose topic to publish (geometry_msgs/PoseStamped)")
    clutch_topic: str = documented("controller_clutch", "clutch topic to publish (std_msgs/Bool)")
    frame_id: str = documented("teleop_world", "frame_id of the published poses")
    rate: float = documented(100.0, "publishing rate of the pose and the clutch (Hz); the recorder's "
                                    "stale_timeout (0.1 s) needs at least 20 Hz", check=positive)
    max_speed: float = documented(0.5, "speeds above this (m/s) are clipped in norm", check=positive)
    recorder: str = documented("demo_recorder", "name of the recorder node whose start_episode, stop_episode and "
                                                "discard_episode services the episode keys and buttons call")

    def __post_init__(self) -> None:
        _validate(self, self.PREFIX)


@dataclass(frozen=True)
class AxisMap:
    """Device values -> robot-frame velocity (m/s): ``v[i] = scale[i] * values[axes[i]]``."""

    PREFIX: ClassVar[str] = "device.twist"
    axes: tuple[int, int, int] = documented((0, 1, 2), "index of the twist value that drives the robot's "
                                                       "x, y, z velocity: 0-2 linear x, y, z, 3-5 angular "
                                                       "x, y, z (-1: none)", check=three_indices)
    scale: tuple[float, float, float] = documented((0.2, 0.2, 0.2), "robot m/s per device unit on x, y, z; "
                                                                    "a negative value flips the axis",
                                                   check=three_finite)
    deadband: float = documented(0.0, "device values smaller in magnitude than this count as zero",
                                 check=non_negative)

    def __post_init__(self) -> None:
        _validate(self, self.PREFIX)

    def velocity(self, values: Sequence[float]) -> np.ndarray:
        """Velocity (3,) in m/s from one message's values; raises ValueError for a missing index."""
        out = np.zeros(3)
        for i, (index, scale) in enumerate(zip(self.axes, self.scale)):
            if index < 0:
                continue
            if index >= len(values):
                raise ValueError(f"axis index {index} is beyond the device's {len(values)} values")
            value = float(values[index])
            if not math.isfinite(value):
                raise ValueError(f"device value {index} is {value}")
            out[i] = 0.0 if abs(value) < self.deadband else scale * value
        return out


@dataclass(frozen=True)
class JoyConfig(AxisMap):
    """A gamepad (``sensor_msgs/Joy``). Defaults: the ``joy`` package's game_controller_node layout."""

    PREFIX: ClassVar[str] = "device.joy"
    axes: tuple[int, int, int] = documented((1, 0, 3), "index in Joy.axes that drives the robot's x, y, z "
                                                       "velocity (-1: none); default left stick up = +x, "
                                                       "left = +y, right stick up = +z", check=three_indices)
    scale: tuple[float, float, float] = documented((0.15, 0.15, 0.15), "robot m/s at full deflection on x, y, z; "
                                                                       "a negative value flips the axis",
                                                   check=three_finite)
    deadband: float = documented(0.1, "stick deflections smaller than this (of 1) count as zero", check=non_negative)
    deadman_button: int = documented(9, "button that must be held for motion: the clutch (-1: none, the "
                                        "clutch is held while the device sends); default left shoulder",
                                     check=button)
    start_button: int = documented(6, "button that starts an episode (-1: none); default START", check=button)
    stop_button: int = documented(4, "button that stops the episode and keeps it as a cut one (-1: none); "
                                     "default BACK", check=button)
    discard_button: int = documented(3, "button that discards the episode in progress (-1: none); default Y",
                                     check=button)

    def episode_buttons(self) -> dict[str, int]:
        return {action: getattr(self, f"{action}_button") for action in EPISODE_ACTIONS}


@dataclass(frozen=True)
class DeviceConfig:
    """Which velocity device ``device_teleop`` reads, and how."""

    PREFIX: ClassVar[str] = "device"
    input: str = documented("twist", "message type read: twist (geometry_msgs/Twist), twist_stamped "
                                     "(geometry_msgs/TwistStamped) or joy (sensor_msgs/Joy)", check=one_of(*INPUTS))
    topic: str = documented("", "topic to read; empty: cmd_vel for twist and twist_stamped, joy for joy")
    timeout: float = documented(0.25, "a device silent for this long (s) is stale: the pose stops and the "
                                      "clutch is released", check=positive)
    twist: AxisMap = field(default_factory=AxisMap)
    joy: JoyConfig = field(default_factory=JoyConfig)

    def __post_init__(self) -> None:
        _validate(self, self.PREFIX)

    def resolved_topic(self) -> str:
        return self.topic or USUAL_TOPICS[self.input]


class PoseIntegrator:
    """Integrates a device's velocity commands into a position (see the module docstring).

    Times are seconds on one clock (the adapter's arrival times). ``timeout``: how long a
    command keeps counting; ``max_speed``: norm clip of every velocity (m/s).
    """

    def __init__(self, timeout: float, max_speed: float, position: Sequence[float] = (0.0, 0.0, 0.0)):
        if not (timeout > 0 and max_speed > 0):
            raise ValueError(f"timeout and max_speed must be > 0, not {timeout} and {max_speed}")
        self.timeout, self.max_speed = float(timeout), float(max_speed)
        self.position = np.asarray(position, dtype=np.float64).reshape(3).copy()
        self._velocity = np.zeros(3)
        self._clutch = False
        self._received: float | None = None  # arrival of the last command
        self._time: float | None = None      # the position is integrated up to here

    def command(self, now: float, velocity: Sequence[float], clutch: bool = True) -> None:
        """A device message arrived at ``now`` with ``velocity`` (3,) m/s and the clutch state."""
        self._integrate(now)
        v = np.asarray(velocity, dtype=np.float64).reshape(3)
        speed = float(np.linalg.norm(v))
        if not math.isfinite(speed):
            v, clutch = np.zeros(3), False
        elif speed > self.max_speed:
            v = v * (self.max_speed / speed)
        self._velocity, self._clutch, self._received = v, bool(clutch), now

    def advance(self, now: float) -> tuple[np.ndarray, bool]:
        """The position (3,) at ``now`` and whether the clutch is held (false once stale)."""
        self._integrate(now)
        return self.position.copy(), self.clutch_held(now)

    def is_stale(self, now: float) -> bool:
        return self._received is None or now - self._received > self.timeout

    def clutch_held(self, now: float) -> bool:
        return self._clutch and not self.is_stale(now)

    def _integrate(self, now: float) -> None:
        if self._time is None or now <= self._time:
            self._time = now if self._time is None else self._time
            return
        if self._received is not None and self._clutch:
            end = min(now, self._received + self.timeout)
            if end > self._time:
                self.position += self._velocity * (end - self._time)
        self._time = now


class ButtonEdges:
    """Button presses (released -> pressed) of named buttons, one per press.

    ``buttons``: action name -> button index (-1: unused). The first message is the
    baseline, so a button already held when the device appears is not a press.
    """

    def __init__(self, buttons: dict[str, int]):
        self.buttons = dict(buttons)
        self._last: dict[str, bool] | None = None

    def update(self, pressed: Sequence[int]) -> list[str]:
        """Actions whose button went down since the previous message, in ``buttons`` order."""
        state = {name: 0 <= i < len(pressed) and bool(pressed[i]) for name, i in self.buttons.items()}
        last, self._last = self._last, state
        if last is None:
            return []
        return [name for name, down in state.items() if down and not last[name]]


# ---------------------------------------------------------------- keyboard

UP, DOWN, RIGHT, LEFT, PAGE_UP, PAGE_DOWN = "\x1b[A", "\x1b[B", "\x1b[C", "\x1b[D", "\x1b[5~", "\x1b[6~"
BACKSPACE = "\x7f"
_DIAGONAL = 1 / math.sqrt(2)
#: Motion keys, robot-frame unit directions (teleop_twist_keyboard's layout, t/b for z; the arrows too).
DIRECTIONS: dict[str, tuple[float, float, float]] = {
    "i": (1, 0, 0), ",": (-1, 0, 0), "j": (0, 1, 0), "l": (0, -1, 0), "t": (0, 0, 1), "b": (0, 0, -1),
    "u": (_DIAGONAL, _DIAGONAL, 0), "o": (_DIAGONAL, -_DIAGONAL, 0),
    "m": (-_DIAGONAL, _DIAGONAL, 0), ".": (-_DIAGONAL, -_DIAGONAL, 0),
    UP: (1, 0, 0), DOWN: (-1, 0, 0), LEFT: (0, 1, 0), RIGHT: (0, -1, 0), PAGE_UP: (0, 0, 1), PAGE_DOWN: (0, 0, -1),
}
#: Command keys -> what they do.
COMMANDS = {" ": "clutch", "k": "halt", "w": "faster", "x": "slower", "r": "start", "f": "stop",
            BACKSPACE: "discard", "\x08": "discard", "q": "quit"}
HELP = """\
  u i o      i/, : +x/-x    j/l : +y/-y    u o m . : diagonals    (or the arrow keys)
  j k l      t/b : +z/-z (or PageUp/PageDown)    k : stop
  m , .      space : clutch on/off    w/x : speed +/-10 %
  r : start an episode    f : stop it, keep as a cut episode    Backspace : discard it    q / Ctrl-C : quit"""


@dataclass(frozen=True)
class KeyboardConfig:
    """How ``keyboard_teleop`` turns keys into motion."""

    PREFIX: ClassVar[str] = "keys"
    mode: str = documented("hold", "hold: a motion key moves while it is held (while the terminal's key "
                                   "repeats keep coming); toggle: it moves until k, another motion key or "
                                   "the clutch key", check=one_of("hold", "toggle"))
    speed: float = documented(0.1, "speed of a motion key at start-up (m/s); w and x change it by speed_factor",
                              check=positive)
    speed_factor: float = documented(1.1, "factor w multiplies and x divides the speed by", check=above_one)
    first_hold: float = documented(0.6, "hold mode: a key counts as held this long (s) after it is first "
                                        "pressed, waiting for the terminal's first repeat (its repeat "
                                        "delay, typically 0.25-0.66 s); a single tap moves this long",
                                   check=positive)
    repeat_hold: float = documented(0.15, "hold mode: once repeats come, a key counts as held this long (s) "
                                          "after each (the repeat interval is typically 0.03-0.05 s)",
                                    check=positive)

    def __post_init__(self) -> None:
        _validate(self, self.PREFIX)


def split_keys(text: str) -> list[str]:
    """Keys in a chunk of terminal input: escape sequences (arrows, PageUp...) as one key each."""
    keys, i = [], 0
    while i < len(text):
        if text.startswith("\x1b[", i):
            j = i + 2
            while j < len(text) and not ("@" <= text[j] <= "~"):
                j += 1
            keys.append(text[i:j + 1])
            i = j + 1
        else:
            keys.append(text[i])
            i += 1
    return keys


class KeyboardState:
    """Keys -> a velocity and a clutch. A terminal gives key presses and repeats, never a
    key-up: in hold mode a key counts as held while its repeats keep coming (``first_hold``
    until the first repeat, ``repeat_hold`` after each)."""

    def __init__(self, config: KeyboardConfig, max_speed: float):
        self.config, self.max_speed = config, max_speed
        self.speed = min(config.speed, max_speed)
        self.clutch = False
        self._key: str | None = None   # the motion key in effect
        self._last = 0.0               # when it was last pressed or repeated
        self._repeats = 0

    def press(self, key: str, now: float) -> str | None:
        """Handle one key at ``now``; returns ``start``, ``stop``, ``discard`` or ``quit`` for the
        node to act on, else None."""
        if key in DIRECTIONS:
            if self.config.mode == "hold" and key == self._key and self._held(now):
                self._repeats += 1
            else:
                self._key, self._repeats = key, 0
            self._last = now
            return None
        command = COMMANDS.get(key)
        if command == "clutch":
            self.clutch = not self.clutch
            self._key = None
        elif command == "halt":
            self._key = None
        elif command == "faster":
            self.speed = min(self.speed * self.config.speed_factor, self.max_speed)
        elif command == "slower":
            self.speed = self.speed / self.config.speed_factor
        elif command in ("start", "stop", "discard", "quit"):
            return command
        return None

    def _held(self, now: float) -> bool:
        if self._key is None:
            return False
        if self.config.mode == "toggle":
            return True
        limit = self.config.first_hold if self._repeats == 0 else self.config.repeat_hold
        return now - self._last <= limit

    def moving_key(self, now: float) -> str | None:
        return self._key if self._held(now) else None

    def velocity(self, now: float) -> np.ndarray:
        """Robot-frame velocity (3,) in m/s at ``now``."""
        key = self.moving_key(now)
        return np.zeros(3) if key is None else self.speed * np.asarray(DIRECTIONS[key], dtype=np.float64)


@dataclass
class RecorderStatus:
    """What the status line shows about the recorder, from the topics and service replies."""

    ready: bool = False              # the recorder's services are up
    episode_id: int | None = None    # the simulator episode the last transition belonged to
    step: int = 0                    # its steps so far
    ended: int = 0                   # episode ends seen (episode_summary)
    successes: int = 0
    last_result: str = ""
    message: str = ""                # the last service reply, or why a call failed

    def on_transition(self, episode_id: int, step: int) -> None:
        self.episode_id, self.step = episode_id, step + 1

    def on_summary(self, success: bool, length: int) -> None:
        self.ended += 1
        self.successes += int(success)
        self.last_result = f"{'success' if success else 'failure'} in {length} steps"

    def on_reply(self, action: str, success: bool, message: str) -> None:
        self.message = f"{action}: {message}" if success else f"{action} refused: {message}"


def status_line(status: RecorderStatus, keys: KeyboardState, now: float, width: int = 200) -> str:
    """One line (at most ``width`` characters) for the bottom of the terminal."""
    recorder = "recorder up" if status.ready else "recorder not found"
    episode = "no episode yet" if status.episode_id is None else f"episode {status.episode_id} step {status.step}"
    ended = f"{status.ended} ended ({status.successes} ok)" + (f", last {status.last_result}" if status.last_result
                                                              else "")
    moving = keys.moving_key(now)
    motion = "still" if moving is None else "moving " + _key_name(moving)
    parts = [recorder, episode, ended, f"clutch {'ON' if keys.clutch else 'off'}",
             f"{keys.speed:.3f} m/s {keys.config.mode}, {motion}"]
    if status.message:
        parts.append(status.message)
    line = " | ".join(parts)
    return line if len(line) <= width else line[:max(width - 1, 0)] + "~"


def _key_name(key: str) -> str:
    names = {UP: "up", DOWN: "down", LEFT: "left", RIGHT: "right", PAGE_UP: "PageUp", PAGE_DOWN: "PageDown"}
    return names.get(key, repr(key))
