"""``web_teleop``: a browser page as the recorder's controller, with the simulator's camera.

Run it next to ``kuka_sim`` (realtime, with its camera) and ``demo_recorder``, then open the
URL it prints::

    ros2run dac_kuka_sim kuka_sim --ros-args -p mode:=realtime -p publish_images:=true -p image_rate:=10.0
    ros2run dac_ros demo_recorder
    ros2run dac_ros web_teleop                  # http://127.0.0.1:8090/
    ros2run dac_ros web_teleop --ros-args -p web.host:=0.0.0.0 -p web.token:=$(python3 -c \\
        "import secrets; print(secrets.token_urlsafe(24))")

The page shows the camera (``web.image_topic``, sent as JPEG), the episode's goal
(``web.goal_topic``), the recorder's status (its services, ``transition``,
``episode_summary``), start / stop / discard buttons (the recorder's Trigger services), and
takes three inputs: keyboard_teleop's keys, a mouse drag on the pad (the button is the
clutch) and a gamepad (the Gamepad API). It sends velocity + clutch events over a
websocket; they are integrated into what a 6-DOF controller would publish, at
``stream.rate`` Hz, exactly as for ``device_teleop``:
    ``controller_pose``   geometry_msgs/PoseStamped
    ``controller_clutch`` std_msgs/Bool (released when the page is silent for ``web.timeout`` s)
Validation, the bind and token rules and the mapping are dac_ros.web_teleop's; the server
is dac_ros.web_server's.
"""
from __future__ import annotations

import queue
import time

from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data)

from dac_ros.device_teleop_node import RELIABLE, PoseStream, RecorderServices
from dac_ros.devices import KeyboardConfig, PoseIntegrator, RecorderStatus, StreamConfig
from dac_ros.node_runner import KeyedThrottle, run_node
from dac_ros.ros_params import dataclass_from_params, dataclass_params, declare_all
from dac_ros.web_server import WebServer, display_url
from dac_ros.web_teleop import (BadEvent, EpisodeEvent, GamepadConfig, GoalView, MouseConfig, PageCounts,
                                RateGate, WebControl, WebSettings, jpeg_frame, page_config, page_status,
                                parse_event)

KEYS_SKIP = ("mode", "first_hold", "repeat_hold")  # a page sees key-ups: keys move while held
PARAMS = (dataclass_params(StreamConfig.PREFIX, StreamConfig()) + dataclass_params(WebSettings.PREFIX, WebSettings())
          + dataclass_params(KeyboardConfig.PREFIX, KeyboardConfig(), skip=KEYS_SKIP)
          + dataclass_params(MouseConfig.PREFIX, MouseConfig()) + dataclass_params(GamepadConfig.PREFIX, GamepadConfig()))
GOAL_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
STATUS_PERIOD_S = 0.1
WARN_EVERY_S = 2.0


class WebTeleop(Node):
    def __init__(self) -> None:
        super().__init__("web_teleop")
        from dac_msgs.msg import EpisodeGoal, EpisodeSummary, Transition
        from sensor_msgs.msg import Image

        p = declare_all(self, PARAMS)
        stream = self.stream_config = dataclass_from_params(StreamConfig(), StreamConfig.PREFIX, p)
        web = self.web = dataclass_from_params(WebSettings(), WebSettings.PREFIX, p)
        keys = dataclass_from_params(KeyboardConfig(), KeyboardConfig.PREFIX, p)
        mouse = dataclass_from_params(MouseConfig(), MouseConfig.PREFIX, p)
        gamepad = dataclass_from_params(GamepadConfig(), GamepadConfig.PREFIX, p)
        self.control = WebControl(PoseIntegrator(web.timeout, stream.max_speed))
        self.counts = PageCounts()
        self.status = RecorderStatus()
        self.goal: GoalView | None = None
        self.frames = RateGate(web.frame_rate)
        self.log = KeyedThrottle(self.get_logger(), WARN_EVERY_S)

        # The server's thread hands messages over through this queue and wakes the executor.
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()
        self.wake = self.create_guard_condition(self.on_inbox)
        self.server = WebServer(web.host, web.port, web.token, page_config(stream, web, keys, mouse, gamepad),
                                on_message=lambda now, page, text: self._hand_over(("message", now, page, text)),
                                on_page=lambda now, page, opened: self._hand_over(("page", now, page, opened)))
        port = self.server.start()

        self.pose_stream = PoseStream(self, stream, self.control.integrator)
        self.recorder = RecorderServices(self, stream.recorder, self.on_reply)
        self.create_subscription(Transition, "transition",
                                 lambda m: self.status.on_transition(int(m.episode_id), int(m.step)), RELIABLE)
        self.create_subscription(EpisodeSummary, "episode_summary",
                                 lambda m: self.status.on_summary(bool(m.success), int(m.length)), RELIABLE)
        self.create_subscription(EpisodeGoal, web.goal_topic, self.on_goal, GOAL_QOS)
        self.create_subscription(Image, web.image_topic, self.on_image, qos_profile_sensor_data)
        self.create_timer(STATUS_PERIOD_S, self.send_status)
        url = display_url(web.host, port, bool(web.token))
        print(f"web_teleop: open {url} in a browser", flush=True)
        self.get_logger().info(f"serving {url}; page -> {self.resolve_topic_name(stream.pose_topic)} + "
                               f"{self.resolve_topic_name(stream.clutch_topic)} at {stream.rate:g} Hz; camera "
                               f"{self.resolve_topic_name(web.image_topic)}; recorder {stream.recorder}")

    def _hand_over(self, item) -> None:
        self.inbox.put(item)
        self.wake.trigger()

    def on_inbox(self) -> None:
        while not self.inbox.empty():
            kind, now, page, value = self.inbox.get()
            if kind == "page":
                if value:
                    self.control.page_opened(page)
                else:
                    self.control.page_closed(now, page)
                self.get_logger().info(f"page {page} {'opened: it drives' if value else 'closed'}")
                continue
            try:
                event = parse_event(value, self.stream_config.max_speed)
            except BadEvent as error:
                self.counts.reject(error)
                self.log("warning", error.reason, f"refused an event from page {page}: {error}")
                self.server.send_note(page, {"type": "rejected", "reason": error.reason, "text": str(error)})
                continue
            if isinstance(event, EpisodeEvent):
                if page == self.control.driver:
                    self.get_logger().info(f"page {page}: calling the recorder's {event.action}_episode")
                    self.recorder.call(event.action)
                else:
                    self.counts.ignored += 1
            elif self.control.apply(now, page, event):
                self.counts.accepted += 1
            else:
                self.counts.ignored += 1

    def on_goal(self, msg) -> None:
        self.goal = GoalView(int(msg.episode_id), msg.task, msg.description)

    def on_image(self, msg) -> None:
        if not self.server.pages or not self.frames.due(time.monotonic()):
            return
        try:
            jpeg = jpeg_frame(msg.width, msg.height, msg.encoding, msg.step, bytes(msg.data), self.web.jpeg_quality)
        except ValueError as error:
            self.log("warning", "image", f"camera frame not shown: {error}")
            return
        self.server.send_frame(jpeg)

    def on_reply(self, action: str, success: bool, message: str) -> None:
        self.status.on_reply(action, success, message)
        self.log("info" if success else "warning", f"{action}_episode", f"{action}_episode: {message}", throttle=False)
        self.send_status()

    def send_status(self) -> None:
        self.status.ready = self.recorder.ready()
        clutch = self.control.integrator.clutch_held(time.monotonic())
        status, driver = page_status(self.status, self.goal, self.counts, clutch, driving=False), self.control.driver
        self.server.send_status(lambda page: {**status, "driving": page == driver})

    def close(self) -> None:
        self.server.close()


def main(args: list[str] | None = None) -> None:
    run_node(WebTeleop, args, on_exit=WebTeleop.close, program="web_teleop")


if __name__ == "__main__":
    main()
