"""web_teleop without a browser or ROS: the bind and token rules, events refused at the door, the
mapping to the pose + clutch stream, camera frames, and the server's access rules and delivery."""
from __future__ import annotations

import asyncio
import io
import json
import math
import queue
import urllib.error
import urllib.request

import numpy as np
import pytest

from dac_ros.devices import DIRECTIONS, KeyboardConfig, PoseIntegrator, StreamConfig
from dac_ros.web_teleop import (BadEvent, EpisodeEvent, GamepadConfig, InputEvent, MouseConfig, RateGate,
                                WebControl, WebSettings, authorised, bearer, is_loopback, jpeg_frame, page_config,
                                parse_event, same_origin, token_problem)

TOKEN = "a-good-token-of-24-chars"
MAX_SPEED = 0.5


# ---------------------------------------------------------------- bind and token rules

@pytest.mark.parametrize("host", ["127.0.0.1", "127.3.2.1", "::1", "localhost"])
def test_loopback_hosts_need_no_token(host):
    assert is_loopback(host)
    assert WebSettings(host=host).token == ""


@pytest.mark.parametrize("host", ["0.0.0.0", "::", "192.168.1.20", "robot.example.org"])
def test_any_other_host_needs_a_token(host):
    assert not is_loopback(host)
    with pytest.raises(ValueError, match=f"web.host = '{host}' is not a loopback address: set web.token"):
        WebSettings(host=host)
    assert WebSettings(host=host, token=TOKEN).host == host


def test_tokens_are_long_and_fit_in_an_address():
    assert token_problem("") is None and token_problem(TOKEN) is None
    assert "at least 16" in token_problem("short")
    assert "letters, digits" in token_problem("spaces are not ok here")
    with pytest.raises(ValueError, match="web.token = 'short': must be at least 16"):
        WebSettings(token="short")


def test_settings_checks_name_the_field():
    with pytest.raises(ValueError, match="web.port = 70000"):
        WebSettings(port=70000)
    with pytest.raises(ValueError, match="web.send_period = 0.3 must be below web.timeout = 0.25"):
        WebSettings(send_period=0.3)
    with pytest.raises(ValueError, match="mouse.radius = 0.0: must be > 0"):
        MouseConfig(radius=0.0)
    with pytest.raises(ValueError, match="gamepad.deadman_button = -2"):
        GamepadConfig(deadman_button=-2)


def test_a_request_passes_only_with_the_token_when_one_is_set():
    assert authorised("", None)
    assert authorised(TOKEN, None, TOKEN) and authorised(TOKEN, TOKEN)
    assert not authorised(TOKEN, None, None, None)
    assert not authorised(TOKEN, TOKEN[:-1], TOKEN + "x", "")
    assert bearer(f"Bearer {TOKEN}") == TOKEN and bearer("Basic abc") is None and bearer(None) is None


def test_a_websocket_from_another_site_is_refused():
    assert same_origin("http://127.0.0.1:8090", "127.0.0.1:8090")
    assert same_origin(None, "127.0.0.1:8090")      # not a browser page
    assert not same_origin("http://evil.example:8090", "127.0.0.1:8090")
    assert not same_origin("http://127.0.0.1:9999", "127.0.0.1:8090")
    assert not same_origin("http://127.0.0.1:8090", None)


# ---------------------------------------------------------------- what the page is told

def test_the_page_gets_keyboard_teleops_keys_under_browser_names():
    config = page_config(StreamConfig(), WebSettings(), KeyboardConfig(speed=0.7), MouseConfig(), GamepadConfig())
    directions = config["keys"]["directions"]
    assert directions["i"] == list(DIRECTIONS["i"]) and directions["ArrowUp"] == [1, 0, 0]
    assert directions["PageDown"] == [0, 0, -1] and directions["ArrowLeft"] == [0, 1, 0]
    commands = config["keys"]["commands"]
    assert commands[" "] == "clutch" and commands["Backspace"] == "discard" and commands["r"] == "start"
    assert "quit" not in commands.values()
    assert config["keys"]["speed"] == 0.5                   # capped at stream.max_speed
    assert config["gamepad"]["buttons"] == {"start": 9, "stop": 8, "discard": 3}
    assert config["send_period_ms"] == 50.0
    json.dumps(config)                                      # it travels as JSON


# ---------------------------------------------------------------- events from the page

def event(**fields) -> str:
    return json.dumps({"type": "input", "velocity": [0.1, 0.0, -0.2], "clutch": True, **fields})


def test_good_events_parse():
    assert parse_event(event(), MAX_SPEED) == InputEvent((0.1, 0.0, -0.2), True)
    assert parse_event(json.dumps({"type": "episode", "action": "discard"}), MAX_SPEED) == EpisodeEvent("discard")
    at_limit = [MAX_SPEED / math.sqrt(3)] * 3
    assert parse_event(event(velocity=at_limit), MAX_SPEED).velocity == tuple(at_limit)


@pytest.mark.parametrize("text, reason", [
    ('{"type": "input", "velocity": [NaN, 0, 0], "clutch": true}', "non-finite"),
    ('{"type": "input", "velocity": [0, Infinity, 0], "clutch": true}', "non-finite"),
    ('{"type": "input", "velocity": [0, 0, -1e999], "clutch": true}', "non-finite"),
    (event(velocity=[0.4, 0.4, 0.0]), "out of range"),
    (event(velocity=[0.0, 0.0, -0.51]), "out of range"),
    (event(extra=1), "unknown field"),
    (json.dumps({"type": "input", "velocity": [0, 0, 0]}), "missing field"),
    (json.dumps({"type": "teleport", "to": [0, 0, 0]}), "unknown type"),
    (json.dumps({"type": "episode", "action": "quit"}), "bad value"),
    (json.dumps({"type": "episode", "action": "start", "force": True}), "unknown field"),
    (event(velocity=[0.1, 0.0]), "bad value"),
    (event(velocity=[True, 0, 0]), "bad value"),
    (event(velocity=["0.1", 0, 0]), "bad value"),
    (event(velocity=None), "bad value"),
    (event(clutch=1), "bad value"),
    ("[1, 2, 3]", "not an object"),
    ("{not json", "not JSON"),
    (b'{"type": "episode", "action": "start"}', "not text"),
    (event(pad="x" * 2000), "too long"),
])
def test_bad_events_are_refused_with_their_reason(text, reason):
    with pytest.raises(BadEvent) as refused:
        parse_event(text, MAX_SPEED)
    assert refused.value.reason == reason, str(refused.value)


# ---------------------------------------------------------------- the pose + clutch stream

def test_the_driving_page_moves_the_pose_and_silence_stops_it():
    control = WebControl(PoseIntegrator(timeout=0.25, max_speed=MAX_SPEED))
    control.page_opened(1)
    control.apply(0.0, 1, InputEvent((0.1, -0.2, 0.0), True))
    position, clutch = control.advance(0.1)
    np.testing.assert_allclose(position, [0.01, -0.02, 0.0])
    assert clutch
    control.apply(0.1, 1, InputEvent((0.1, -0.2, 0.0), True))   # the heartbeat, then nothing
    position, clutch = control.advance(1.0)
    np.testing.assert_allclose(position, [0.035, -0.07, 0.0])   # counted until 0.1 + timeout
    assert not clutch
    # Clutch released: no motion.
    control.apply(1.0, 1, InputEvent((0.1, 0.0, 0.0), False))
    np.testing.assert_allclose(control.advance(1.1)[0], [0.035, -0.07, 0.0])


def test_only_the_page_opened_last_drives_and_its_leaving_releases_the_clutch():
    control = WebControl(PoseIntegrator(timeout=0.25, max_speed=MAX_SPEED))
    control.page_opened(1)
    control.page_opened(2)                                        # a second window takes over
    assert not control.apply(0.0, 1, InputEvent((0.1, 0.0, 0.0), True))
    assert control.advance(0.1) == (pytest.approx(np.zeros(3)), False)
    assert control.apply(0.1, 2, InputEvent((0.0, 0.0, 0.1), True))
    control.page_closed(0.15, 1)                                  # the watcher leaving changes nothing
    assert control.advance(0.2)[1]
    control.page_closed(0.2, 2)
    position, clutch = control.advance(0.21)
    assert not clutch and control.driver is None
    np.testing.assert_allclose(position, [0.0, 0.0, 0.01])        # stopped when the page left, not at timeout


# ---------------------------------------------------------------- camera frames

def test_frames_are_jpeg_of_the_image_and_other_encodings_are_refused():
    from PIL import Image

    rgb = np.zeros((24, 32, 3), np.uint8)
    rgb[:, :16] = (200, 30, 30)
    padded = np.concatenate([rgb, np.full((24, 4, 3), 99, np.uint8)], axis=1)   # step beyond the width
    jpeg = jpeg_frame(32, 24, "rgb8", 36 * 3, padded.tobytes(), 90)
    decoded = np.asarray(Image.open(io.BytesIO(jpeg)).convert("RGB")).astype(int)
    assert decoded.shape == (24, 32, 3)
    assert np.abs(decoded[:, :12] - (200, 30, 30)).max() < 20 and decoded[:, 20:].max() < 20
    with pytest.raises(ValueError, match="only rgb8"):
        jpeg_frame(32, 24, "bgr8", 96, rgb.tobytes(), 90)
    with pytest.raises(ValueError, match="does not fit"):
        jpeg_frame(32, 25, "rgb8", 96, rgb.tobytes(), 90)


def test_frames_are_limited_to_the_rate():
    gate = RateGate(10.0)
    times = np.arange(0.0, 1.0, 0.03)                             # a 33 Hz camera
    passed = [t for t in times if gate.due(t)]
    assert len(passed) == 10 and np.all(np.diff(passed) >= 0.09 - 1e-9)
    assert gate.due(5.0) and not gate.due(5.05) and gate.due(5.1)


# ---------------------------------------------------------------- the server

class Server:
    """A WebServer on a free loopback port, with what it hands over collected in a queue."""

    def __init__(self, token: str = ""):
        from dac_ros.web_server import WebServer

        self.received: queue.SimpleQueue = queue.SimpleQueue()
        self.server = WebServer("127.0.0.1", 0, token, {"max_speed": MAX_SPEED},
                                on_message=lambda now, page, text: self.received.put(("message", page, text)),
                                on_page=lambda now, page, opened: self.received.put(("page", page, opened)))
        self.port = self.server.start()
        self.base = f"http://127.0.0.1:{self.port}"

    def get(self, path: str, headers: dict | None = None) -> tuple[int, bytes, str]:
        request = urllib.request.Request(self.base + path, headers=headers or {})
        try:
            with urllib.request.urlopen(request, timeout=30) as response:
                return response.status, response.read(), response.headers.get("Set-Cookie", "")
        except urllib.error.HTTPError as error:
            return error.code, error.read(), ""


@pytest.fixture
def server_factory():
    servers = []

    def make(**kwargs) -> Server:
        servers.append(Server(**kwargs))
        return servers[-1]

    yield make
    for s in servers:
        s.server.close()


def test_without_a_token_the_page_and_its_files_are_served(server_factory):
    s = server_factory()
    status, body, _ = s.get("/")
    assert status == 200 and b"static/app.js" in body
    assert s.get("/static/app.js")[0] == 200 and s.get("/static/style.css")[0] == 200
    assert s.get("/static/../web_teleop.py")[0] in (403, 404)


def test_with_a_token_every_request_must_carry_it(server_factory):
    s = server_factory(token=TOKEN)
    assert s.get("/")[0] == 403 and s.get("/static/app.js")[0] == 403 and s.get("/ws")[0] == 403
    assert s.get(f"/?token={TOKEN[:-1]}")[0] == 403
    status, _, cookie = s.get(f"/?token={TOKEN}")
    assert status == 200 and cookie.startswith(f"web_teleop_token={TOKEN}") and "HttpOnly" in cookie
    assert s.get("/static/app.js", {"Cookie": f"web_teleop_token={TOKEN}"})[0] == 200
    assert s.get("/static/app.js", {"Authorization": f"Bearer {TOKEN}"})[0] == 200


def run(coroutine):
    return asyncio.new_event_loop().run_until_complete(coroutine)


def test_the_websocket_hands_over_messages_and_delivers_status_and_frames(server_factory):
    import aiohttp

    s = server_factory(token=TOKEN)

    async def page():
        async with aiohttp.ClientSession() as session:
            with pytest.raises(aiohttp.WSServerHandshakeError) as refused:
                await session.ws_connect(f"{s.base}/ws")
            assert refused.value.status == 403
            with pytest.raises(aiohttp.WSServerHandshakeError) as refused:
                await session.ws_connect(f"{s.base}/ws?token={TOKEN}", origin="http://evil.example")
            assert refused.value.status == 403
            async with session.ws_connect(f"{s.base}/ws?token={TOKEN}", origin=s.base) as ws:
                hello = json.loads((await ws.receive(timeout=30)).data)
                assert hello == {"type": "hello", "config": {"max_speed": MAX_SPEED}}
                await ws.send_str(event())
                assert s.received.get(timeout=30) == ("page", 1, True)
                assert s.received.get(timeout=30) == ("message", 1, event())
                s.server.send_status(lambda p: {"type": "status", "page": p})
                assert json.loads((await ws.receive(timeout=30)).data) == {"type": "status", "page": 1}
                s.server.send_frame(b"\xff\xd8jpeg")
                assert (await ws.receive(timeout=30)).data == b"\xff\xd8jpeg"
                s.server.send_note(1, {"type": "rejected", "text": "no"})
                assert json.loads((await ws.receive(timeout=30)).data)["text"] == "no"
            assert s.received.get(timeout=30) == ("page", 1, False)

    run(page())


def test_a_port_in_use_is_a_one_line_error(server_factory):
    from dac_ros.web_server import WebServer

    s = server_factory()
    other = WebServer("127.0.0.1", s.port, "", {}, on_message=print, on_page=print)
    with pytest.raises(ValueError, match=f"cannot serve on 127.0.0.1:{s.port} .*: Address already in use"):
        other.start()
