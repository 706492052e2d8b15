"""The browser teleop's logic, free of ROS and of the web server (pure Python/numpy, Pillow for frames).

``web_teleop`` serves a page that shows the simulator's camera and the episode, and
turns the person's keyboard, mouse and gamepad into velocity events sent over a
websocket. Here:

- the settings (:class:`WebSettings`, :class:`MouseConfig`, :class:`GamepadConfig`)
  and the bind rule: on a loopback address no token is needed; anywhere else a
  ``token`` is required, and then every request and the websocket must carry it
  (:func:`is_loopback`, :func:`token_problem`, :func:`authorised`, :func:`same_origin`);
- what the page is told at connection (:func:`page_config`: the key map of
  ``keyboard_teleop``, the mouse and gamepad mappings, the speed limit);
- the events the page sends, validated at the door (:func:`parse_event`): a JSON
  object of a known type with exactly its fields, velocities finite and within
  ``max_speed``; anything else is a :class:`BadEvent`, counted by reason;
- the mapping to the recorder's pose + clutch stream (:class:`WebControl`): the
  velocity is integrated by :class:`dac_ros.devices.PoseIntegrator`, exactly as for
  ``device_teleop``, so an event counts for at most ``timeout`` s (a page that stops
  sending stops the pose and releases the clutch). The page opened last drives; the
  others only watch;
- camera frames as JPEG (:func:`jpeg_frame`) at most ``frame_rate`` a second (:class:`RateGate`);
- the status the page shows (:func:`page_status`).
"""
from __future__ import annotations

import hmac
import io
import ipaddress
import json
import math
import string
from dataclasses import dataclass, field
from typing import Any, ClassVar, Mapping
from urllib.parse import urlsplit

import numpy as np

from dac_ros.settings import documented, positive, problems
from dac_ros.devices import (BACKSPACE, COMMANDS, DIRECTIONS, DOWN, EPISODE_ACTIONS, LEFT, PAGE_DOWN, PAGE_UP, RIGHT,
                             UP, JoyConfig, KeyboardConfig, PoseIntegrator, RecorderStatus, StreamConfig, button,
                             three_finite, three_indices)

TOKEN_MIN_LENGTH = 16
TOKEN_CHARS = frozenset(string.ascii_letters + string.digits + "-_.~")
TOKEN_QUERY = "token"          # ?token=... on the page's address and the websocket's
TOKEN_COOKIE = "web_teleop_token"
MAX_EVENT_CHARS = 1024
#: Relative slack on the speed limit: the page clips to max_speed in floating point.
SPEED_SLACK = 1e-6


# ---------------------------------------------------------------- settings

def _validate(config, prefix: str) -> None:
    """Raise ValueError naming every field of ``config`` whose check fails (as ``prefix.field``)."""
    bad = problems(config, prefix + ".")
    if bad:
        raise ValueError("; ".join(bad))


def port_number(value: int) -> str | None:
    return None if 0 <= value <= 65535 else "must be a port number 0..65535 (0: any free port)"


def token_problem(token: str) -> str | None:
    """What is wrong with ``token`` ("" is no token), or None."""
    if token == "":
        return None
    if len(token) < TOKEN_MIN_LENGTH:
        return f"must be at least {TOKEN_MIN_LENGTH} characters"
    if not set(token) <= TOKEN_CHARS:
        return "may hold only letters, digits and - _ . ~ (it travels in the page's address)"
    return None


def jpeg_quality(value: int) -> str | None:
    return None if 1 <= value <= 95 else "must be 1..95"


def is_loopback(host: str) -> bool:
    """Whether binding ``host`` keeps the page on this machine (127.0.0.0/8, ::1, localhost)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: it may resolve to any address


@dataclass(frozen=True)
class WebSettings:
    """Where ``web_teleop`` serves its page, and what it sends there."""

    PREFIX: ClassVar[str] = "web"
    host: str = documented("127.0.0.1", "address to serve the page on; any address that is not loopback "
                                        "(127.0.0.1, ::1, localhost) needs web.token")
    port: int = documented(8090, "port to serve the page on (0: any free port; the URL is printed)", check=port_number)
    token: str = documented("", "secret every request and the websocket must carry (?token=... in the page's "
                                "address), at least 16 letters, digits or - _ . ~; required off loopback",
                            check=token_problem)
    timeout: float = documented(0.25, "a page silent for this long (s) is stale: the pose stops and the clutch "
                                      "is released", check=positive)
    send_period: float = documented(0.05, "the page sends its input state this often (s), and at once on every "
                                          "change; must be below web.timeout", check=positive)
    image_topic: str = documented("camera/image_raw", "camera topic shown on the page (sensor_msgs/Image, rgb8; "
                                                      "start kuka_sim with publish_images:=true)")
    goal_topic: str = documented("episode_goal", "episode goal topic (dac_msgs/EpisodeGoal, latched)")
    frame_rate: float = documented(20.0, "at most this many camera frames a second go to each page", check=positive)
    jpeg_quality: int = documented(80, "JPEG quality of the camera frames (1-95)", check=jpeg_quality)

    def __post_init__(self) -> None:
        _validate(self, self.PREFIX)
        if not self.send_period < self.timeout:
            raise ValueError(f"web.send_period = {self.send_period!r} must be below web.timeout = {self.timeout!r}, "
                             "or a page that is still there would count as stale")
        if not is_loopback(self.host) and not self.token:
            raise ValueError(f"web.host = {self.host!r} is not a loopback address: set web.token too (at least "
                             f"{TOKEN_MIN_LENGTH} characters), which every request must then carry")


@dataclass(frozen=True)
class MouseConfig:
    """Mouse drag: pressing the button on the drag pad is the clutch; the drag's offset from where it
    started is a joystick (up = +x, left = +y; with Shift held, up = +z)."""

    PREFIX: ClassVar[str] = "mouse"
    speed: float = documented(0.2, "speed (m/s) of a drag of mouse.radius pixels or more", check=positive)
    radius: float = documented(100.0, "drag offset (pixels) that gives mouse.speed", check=positive)

    def __post_init__(self) -> None:
        _validate(self, self.PREFIX)


@dataclass(frozen=True)
class GamepadConfig(JoyConfig):
    """A gamepad through the browser's Gamepad API, "standard" mapping (axes 0/1 left stick x/y,
    2/3 right stick x/y, down and right positive; buttons 0 A, 3 Y, 4 LB, 8 Back, 9 Start)."""

    PREFIX: ClassVar[str] = "gamepad"
    axes: tuple[int, int, int] = documented((1, 0, 3), "gamepad axis that drives the robot's x, y, z velocity "
                                                       "(-1: none); default left stick up = +x, left = +y, "
                                                       "right stick up = +z", check=three_indices)
    scale: tuple[float, float, float] = documented((-0.15, -0.15, -0.15), "robot m/s at full deflection on x, y, "
                                                                          "z (the API's up and left are negative)",
                                                   check=three_finite)
    deadman_button: int = documented(4, "button held for motion, the clutch (-1: none, held while a gamepad is "
                                        "connected); default LB", check=button)
    start_button: int = documented(9, "button that starts an episode (-1: none); default Start", check=button)
    stop_button: int = documented(8, "button that stops the episode, kept as a cut one (-1: none); default Back",
                                  check=button)
    discard_button: int = documented(3, "button that discards the episode in progress (-1: none); default Y",
                                     check=button)


#: keyboard_teleop's terminal keys as a browser's KeyboardEvent.key names.
BROWSER_KEYS = {UP: "ArrowUp", DOWN: "ArrowDown", LEFT: "ArrowLeft", RIGHT: "ArrowRight", PAGE_UP: "PageUp",
                PAGE_DOWN: "PageDown", BACKSPACE: "Backspace", "\x08": "Backspace"}


def page_config(stream: StreamConfig, web: WebSettings, keys: KeyboardConfig, mouse: MouseConfig,
                gamepad: GamepadConfig) -> dict[str, Any]:
    """What the page is told when it connects: the key map (keyboard_teleop's: dac_ros.devices),
    the speeds and the mouse and gamepad mappings. Quit is a terminal's key, not the page's."""
    return {
        "max_speed": stream.max_speed,
        "send_period_ms": web.send_period * 1000.0,
        "keys": {
            "directions": {BROWSER_KEYS.get(k, k): list(v) for k, v in DIRECTIONS.items()},
            "commands": {BROWSER_KEYS.get(k, k): c for k, c in COMMANDS.items() if c != "quit"},
            "speed": min(keys.speed, stream.max_speed),
            "speed_factor": keys.speed_factor,
        },
        "mouse": {"speed": mouse.speed, "radius": mouse.radius},
        "gamepad": {"axes": list(gamepad.axes), "scale": list(gamepad.scale), "deadband": gamepad.deadband,
                    "deadman_button": gamepad.deadman_button, "buttons": gamepad.episode_buttons()},
    }


# ---------------------------------------------------------------- access

def authorised(token: str, *offered: str | None) -> bool:
    """Whether a request may pass: no token set, or one of the ``offered`` values (query, cookie,
    ``Authorization: Bearer``) is it (compared in constant time)."""
    if not token:
        return True
    expected = token.encode()
    return any(value is not None and hmac.compare_digest(value.encode(), expected) for value in offered)


def bearer(header: str | None) -> str | None:
    """The token of an ``Authorization: Bearer <token>`` header, else None."""
    if header and header[:7].lower() == "bearer ":
        return header[7:].strip()
    return None


def same_origin(origin: str | None, host: str | None) -> bool:
    """Whether a websocket's ``Origin`` is the page's own (``Host``): another site's page in the same
    browser must not drive the arm. No ``Origin`` (a program, not a browser page) passes."""
    if origin is None:
        return True
    if not host:
        return False
    return urlsplit(origin).netloc.lower() == host.lower()


# ---------------------------------------------------------------- events from the page

@dataclass(frozen=True)
class InputEvent:
    """The page's input state: robot-frame velocity (m/s) and whether the clutch is held."""

    velocity: tuple[float, float, float]
    clutch: bool


@dataclass(frozen=True)
class EpisodeEvent:
    """A start / stop / discard button or key: call the recorder's service."""

    action: str


Event = InputEvent | EpisodeEvent


class BadEvent(ValueError):
    """An event refused at the door; ``reason`` is what it is counted under."""

    def __init__(self, reason: str, text: str):
        super().__init__(text)
        self.reason = reason


FIELDS = {"input": {"type", "velocity", "clutch"}, "episode": {"type", "action"}}


def _no_constant(name: str) -> Any:
    raise BadEvent("non-finite", f"{name} is not a number JSON allows")


def parse_event(text: Any, max_speed: float) -> Event:
    """One websocket message from the page -> an :class:`Event`; raises :class:`BadEvent`.

    ``{"type": "input", "velocity": [x, y, z], "clutch": bool}`` (m/s, each finite, the norm at
    most ``max_speed``) or ``{"type": "episode", "action": "start" | "stop" | "discard"}``;
    exactly these fields, in a text message of at most 1024 characters.
    """
    if not isinstance(text, str):
        raise BadEvent("not text", "events are JSON text messages")
    if len(text) > MAX_EVENT_CHARS:
        raise BadEvent("too long", f"event of {len(text)} characters (at most {MAX_EVENT_CHARS})")
    try:
        data = json.loads(text, parse_constant=_no_constant)
    except BadEvent:
        raise
    except ValueError as error:
        raise BadEvent("not JSON", f"not JSON: {error}") from None
    if not isinstance(data, dict):
        raise BadEvent("not an object", "an event is a JSON object")
    kind = data.get("type")
    if kind not in FIELDS:
        raise BadEvent("unknown type", f"unknown event type {kind!r}; expected one of {', '.join(FIELDS)}")
    unknown, missing = set(data) - FIELDS[kind], FIELDS[kind] - set(data)
    if unknown:
        raise BadEvent("unknown field", f"{kind} event with unknown fields {', '.join(sorted(unknown))}")
    if missing:
        raise BadEvent("missing field", f"{kind} event without {', '.join(sorted(missing))}")
    if kind == "episode":
        if data["action"] not in EPISODE_ACTIONS:
            raise BadEvent("bad value", f"episode action {data['action']!r}; expected one of "
                                        f"{', '.join(EPISODE_ACTIONS)}")
        return EpisodeEvent(data["action"])
    velocity, clutch = data["velocity"], data["clutch"]
    if not (isinstance(velocity, list) and len(velocity) == 3
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in velocity)):
        raise BadEvent("bad value", "velocity must be a list of 3 numbers")
    if not all(math.isfinite(v) for v in velocity):  # e.g. 1e999, which JSON reads as infinity
        raise BadEvent("non-finite", f"velocity {velocity} is not finite")
    speed = math.sqrt(sum(float(v) ** 2 for v in velocity))
    if speed > max_speed * (1 + SPEED_SLACK):
        raise BadEvent("out of range", f"speed {speed:.4g} m/s is above stream.max_speed = {max_speed:g}")
    if not isinstance(clutch, bool):
        raise BadEvent("bad value", "clutch must be true or false")
    return InputEvent(tuple(float(v) for v in velocity), clutch)


# ---------------------------------------------------------------- the pose stream

class WebControl:
    """Pages' input events -> the integrated pose + clutch (see the module docstring).

    ``integrator`` keeps the position; times are seconds on one clock (the node's arrival times).
    """

    def __init__(self, integrator: PoseIntegrator):
        self.integrator = integrator
        self.driver: int | None = None   # the page whose events move the arm

    def page_opened(self, page: int) -> None:
        """A page connected: it drives from now on (a reload or a second window takes over)."""
        self.driver = page

    def page_closed(self, now: float, page: int) -> None:
        """A page went away: if it was driving, the motion stops and the clutch is released at once."""
        if page == self.driver:
            self.driver = None
            self.integrator.command(now, np.zeros(3), clutch=False)

    def apply(self, now: float, page: int, event: InputEvent) -> bool:
        """Feed one input event; returns False (and ignores it) if ``page`` is not the one driving."""
        if page != self.driver:
            return False
        self.integrator.command(now, event.velocity, event.clutch)
        return True

    def advance(self, now: float) -> tuple[np.ndarray, bool]:
        return self.integrator.advance(now)


# ---------------------------------------------------------------- camera frames

class RateGate:
    """Lets at most ``rate`` events a second through (seconds on one clock)."""

    def __init__(self, rate: float):
        self.period = 1.0 / rate
        self._next: float | None = None

    def due(self, now: float) -> bool:
        if self._next is not None and now < self._next:
            return False
        # The next slot follows the previous one (not now), so that a camera at the limit is not
        # halved by jitter; after a gap it starts afresh.
        late = self._next is None or now - self._next >= self.period
        self._next = now + self.period if late else self._next + self.period
        return True


def jpeg_frame(width: int, height: int, encoding: str, step: int, data: bytes, quality: int) -> bytes:
    """A sensor_msgs/Image's fields (rgb8) -> JPEG bytes; raises ValueError for another encoding or
    a size that does not add up."""
    from PIL import Image

    if encoding != "rgb8":
        raise ValueError(f"camera image encoding {encoding!r}; only rgb8 is shown")
    if width <= 0 or height <= 0 or step < 3 * width or len(data) < step * height:
        raise ValueError(f"camera image of {width} x {height}, step {step}, does not fit its {len(data)} bytes")
    pixels = np.frombuffer(data, np.uint8, count=step * height).reshape(height, step)[:, :3 * width]
    out = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(pixels).reshape(height, width, 3), "RGB").save(out, "JPEG",
                                                                                        quality=quality)
    return out.getvalue()


# ---------------------------------------------------------------- what the page shows

@dataclass
class GoalView:
    """The latest dac_msgs/EpisodeGoal, as the page shows it."""

    episode_id: int
    task: str
    description: str


@dataclass
class PageCounts:
    """Events from the pages, and why some were refused."""

    accepted: int = 0
    ignored: int = 0          # from a page that is not driving
    rejected: dict[str, int] = field(default_factory=dict)
    last_rejection: str = ""

    def reject(self, error: BadEvent) -> None:
        self.rejected[error.reason] = self.rejected.get(error.reason, 0) + 1
        self.last_rejection = str(error)


def page_status(recorder: RecorderStatus, goal: GoalView | None, counts: PageCounts, clutch: bool,
                driving: bool) -> dict[str, Any]:
    """The status message for one page (JSON-ready); ``driving``: whether that page drives."""
    return {
        "type": "status",
        "recorder": "up" if recorder.ready else "not found",
        "goal": goal.description if goal else "",
        "goal_episode": goal.episode_id if goal else None,
        "task": goal.task if goal else "",
        "episode": recorder.episode_id,
        "step": recorder.step,
        "ended": recorder.ended,
        "successes": recorder.successes,
        "last_result": recorder.last_result,
        "message": recorder.message,
        "clutch": clutch,
        "driving": driving,
        "rejected": dict(counts.rejected),
        "last_rejection": counts.last_rejection,
    }


def status_json(status: Mapping[str, Any]) -> str:
    return json.dumps(status, separators=(",", ":"))
