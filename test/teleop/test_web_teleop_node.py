"""web_teleop as a process, with a program in place of the browser: websocket events in, the pose +
clutch stream out (a silent page stops it), refused events counted, the recorder's services called,
and the goal and camera frames delivered to the page."""
from __future__ import annotations

import asyncio
import io
import json
import queue
import re
import threading

import numpy as np
import pytest

pytestmark = pytest.mark.ros


class PageClient:
    """A websocket client on its own thread, standing in for the page."""

    def __init__(self, url: str):
        import aiohttp

        self.received: queue.SimpleQueue = queue.SimpleQueue()
        self.loop = asyncio.new_event_loop()
        threading.Thread(target=self.loop.run_forever, daemon=True).start()

        async def open_socket():
            self.session = aiohttp.ClientSession()
            self.ws = await self.session.ws_connect(url)
            asyncio.ensure_future(self._receive())

        asyncio.run_coroutine_threadsafe(open_socket(), self.loop).result(30)

    async def _receive(self):
        async for msg in self.ws:
            self.received.put(msg.data if isinstance(msg.data, bytes) else json.loads(msg.data))

    def send(self, data) -> None:
        text = data if isinstance(data, str) else json.dumps(data)
        asyncio.run_coroutine_threadsafe(self.ws.send_str(text), self.loop).result(30)

    def close(self) -> None:
        async def close():
            await self.ws.close()
            await self.session.close()

        asyncio.run_coroutine_threadsafe(close(), self.loop).result(30)
        self.loop.call_soon_threadsafe(self.loop.stop)


def served_url(ros_client, proc) -> str:
    found = []

    def printed() -> bool:
        assert proc.alive(), proc.log()
        found[:] = re.findall(r"open (http://127\.0\.0\.1:\d+/) in a browser", proc.log())
        return bool(found)

    assert ros_client.spin_until(printed, timeout=60), proc.log()
    return found[0]


def test_events_drive_the_pose_stream_and_the_page_sees_goal_frames_and_refusals(ros_client, node_process):
    from dac_msgs.msg import EpisodeGoal
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import Image
    from std_msgs.msg import Bool
    from std_srvs.srv import Trigger
    from PIL import Image as PilImage

    from dac_ros.web_teleop_node import GOAL_QOS

    calls = []

    def answer(request, response):
        calls.append("start")
        response.success, response.message = True, "episode 0 started"
        return response

    node = ros_client.node
    node.create_service(Trigger, "/demo_recorder/start_episode", answer)
    poses, clutch = [], []
    node.create_subscription(PoseStamped, "/controller_pose", lambda m: poses.append(
        np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z])), qos_profile_sensor_data)
    node.create_subscription(Bool, "/controller_clutch", lambda m: clutch.append(m.data),
                             QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE))
    goal_pub = node.create_publisher(EpisodeGoal, "/episode_goal", GOAL_QOS)
    goal_pub.publish(EpisodeGoal(episode_id=4, task="KukaReach-v0", target=1, target_colour="green", next_to=-1,
                                 description="reach the green block"))
    image_pub = node.create_publisher(Image, "/camera/image_raw", QoSProfile(depth=2))

    proc = node_process("dac_ros", "web_teleop", "--ros-args", "-p", "web.port:=0")
    page = PageClient(served_url(ros_client, proc).replace("http", "ws") + "ws")
    pending = []

    def next_message(predicate, what: str, publish=None):
        """Spin (publishing, if asked) until the page gets a message that ``predicate`` accepts."""
        def got() -> bool:
            if publish is not None:
                publish()
            while not page.received.empty():
                pending.append(page.received.get())
            return any(predicate(m) for m in pending)

        assert ros_client.spin_until(got, timeout=60), f"the page got no {what}: {pending[-5:]}\n{proc.log()}"
        found = next(m for m in pending if predicate(m))
        del pending[:pending.index(found) + 1]
        return found

    try:
        hello = next_message(lambda m: isinstance(m, dict) and m["type"] == "hello", "hello")
        assert hello["config"]["keys"]["directions"]["ArrowUp"] == [1, 0, 0]
        status = next_message(lambda m: isinstance(m, dict) and m["type"] == "status" and m["goal"], "goal")
        assert status["goal"] == "reach the green block" and status["goal_episode"] == 4 and status["driving"]

        # Input events at the page's heartbeat move the pose; the clutch follows.
        assert ros_client.spin_until(lambda: len(poses) > 0, timeout=60), proc.log()
        start = poses[-1]
        move = {"type": "input", "velocity": [0.0, 0.2, -0.1], "clutch": True}
        assert ros_client.spin_until(lambda: page.send(move) or poses[-1][1] - start[1] > 0.01, timeout=60,
                                     step=0.05), proc.log()
        moved = poses[-1] - start
        assert clutch[-1] and moved[0] == 0.0 and np.isclose(moved[2], -moved[1] / 2, rtol=0.05), moved
        # Silence: the pose stops and the clutch is released (web.timeout), with no event to say so.
        assert ros_client.spin_until(lambda: not clutch[-1] and len(poses) > 2
                                     and np.array_equal(poses[-1], poses[-2]), timeout=60), proc.log()
        resting, count = poses[-1], len(poses)
        assert ros_client.spin_until(lambda: len(poses) > count + 20, timeout=60)
        assert np.array_equal(poses[-1], resting)

        # Refused events: a note to the page, counted in its status, and no motion.
        page.send('{"type": "input", "velocity": [NaN, 0, 0], "clutch": true}')
        page.send({"type": "input", "velocity": [2.0, 0.0, 0.0], "clutch": True})
        note = next_message(lambda m: isinstance(m, dict) and m["type"] == "rejected", "refusal")
        assert note["reason"] == "non-finite"
        status = next_message(lambda m: isinstance(m, dict) and m["type"] == "status"
                              and sum(m["rejected"].values()) == 2, "the count of refusals")
        assert status["rejected"] == {"non-finite": 1, "out of range": 1}
        assert np.array_equal(poses[-1], resting)

        # The start button: the recorder's service is called and its answer shown.
        page.send({"type": "episode", "action": "start"})
        status = next_message(lambda m: isinstance(m, dict) and m["type"] == "status"
                              and m["message"] == "start: episode 0 started", "the recorder's answer")
        assert calls == ["start"]

        # A camera image reaches the page as a JPEG of it.
        rgb = np.zeros((24, 32, 3), np.uint8)
        rgb[:, :, 2] = 220
        image = Image(height=24, width=32, encoding="rgb8", step=96, data=rgb.tobytes())
        frame = next_message(lambda m: isinstance(m, bytes), "frame", publish=lambda: image_pub.publish(image))
        decoded = np.asarray(PilImage.open(io.BytesIO(frame)).convert("RGB")).astype(int)
        assert decoded.shape == (24, 32, 3) and np.abs(decoded - (0, 0, 220)).max() < 20
    finally:
        page.close()
    assert proc.stop() == 0, proc.log()


def test_a_host_off_loopback_without_a_token_ends_with_one_line(node_process):
    # The other settings checks are the same code (test_web_teleop.py checks them without a process).
    proc = node_process("dac_ros", "web_teleop", "--ros-args", "-p", "web.host:=0.0.0.0")
    assert proc.popen.wait(60) == 1
    log = proc.log()
    assert log.startswith("web_teleop: error: web.host = '0.0.0.0' is not a loopback address: set web.token too"), log
    assert "Traceback" not in log and len(log.strip().splitlines()) == 1, log
