"""``device_teleop``: a velocity device (SpaceMouse, gamepad, ``teleop_twist_*``) as the recorder's controller.

Run, next to ``kuka_sim`` (realtime) and ``demo_recorder``::

    ros2 run spacenav spacenav_node &   ros2run dac_ros device_teleop --ros-args -p device.topic:=spacenav/twist
    ros2 run joy game_controller_node & ros2run dac_ros device_teleop --ros-args -p device.input:=joy

Subscribes ``device.topic``: ``geometry_msgs/Twist`` (``device.input:=twist``),
``TwistStamped`` (``twist_stamped``) or ``sensor_msgs/Joy`` (``joy``: the axes
drive the motion, a deadman button is the clutch, buttons start, stop and
discard episodes through the recorder's ``std_srvs/Trigger`` services).
Publishes what a 6-DOF controller would, at ``stream.rate`` Hz:
    ``controller_pose``   geometry_msgs/PoseStamped, the device's velocity integrated
    ``controller_clutch`` std_msgs/Bool, held while the device sends (and the deadman is down)
The mapping is dac_ros.devices'; the recorder applies its own (dac_ros.teleop) on top.
"""
from __future__ import annotations

import time
from typing import Callable

from rclpy.node import Node
from rclpy.qos import QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data

from dac_ros.devices import EPISODE_ACTIONS, ButtonEdges, DeviceConfig, PoseIntegrator, StreamConfig
from dac_ros.node_runner import run_node
from dac_ros.ros_params import dataclass_from_params, dataclass_params, declare_all

PARAMS = dataclass_params(StreamConfig.PREFIX, StreamConfig()) + dataclass_params(DeviceConfig.PREFIX, DeviceConfig())
RELIABLE = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
# Best effort matches reliable and best-effort device drivers alike.
DEVICE_QOS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.BEST_EFFORT)


class PoseStream:
    """Publishes ``integrator``'s pose and clutch at ``config.rate`` Hz; ``before_publish(now)``,
    if given, runs first (the keyboard sets its velocity there)."""

    def __init__(self, node: Node, config: StreamConfig, integrator: PoseIntegrator,
                 before_publish: Callable[[float], None] | None = None):
        from geometry_msgs.msg import PoseStamped
        from std_msgs.msg import Bool

        self.node, self.config, self.integrator, self.before_publish = node, config, integrator, before_publish
        self._pose_type, self._bool_type = PoseStamped, Bool
        self.pose_pub = node.create_publisher(PoseStamped, config.pose_topic, qos_profile_sensor_data)
        self.clutch_pub = node.create_publisher(Bool, config.clutch_topic, RELIABLE)
        node.create_timer(1.0 / config.rate, self.publish)

    def publish(self) -> None:
        now = time.monotonic()
        if self.before_publish is not None:
            self.before_publish(now)
        position, clutch = self.integrator.advance(now)
        msg = self._pose_type()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.header.frame_id = self.config.frame_id
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in position)
        msg.pose.orientation.w = 1.0
        self.pose_pub.publish(msg)
        self.clutch_pub.publish(self._bool_type(data=clutch))


class RecorderServices:
    """The recorder's start / stop / discard Trigger services; ``on_reply(action, success, message)``
    gets each answer, or why there was none."""

    def __init__(self, node: Node, recorder: str, on_reply: Callable[[str, bool, str], None]):
        from std_srvs.srv import Trigger

        self._request_type = Trigger.Request
        self.on_reply = on_reply
        self.clients = {action: node.create_client(Trigger, f"{recorder}/{action}_episode")
                        for action in EPISODE_ACTIONS}

    def ready(self) -> bool:
        return all(client.service_is_ready() for client in self.clients.values())

    def call(self, action: str) -> None:
        client = self.clients[action]
        if not client.service_is_ready():
            self.on_reply(action, False, f"{client.srv_name} is not available (is the recorder running?)")
            return
        future = client.call_async(self._request_type())
        future.add_done_callback(lambda f: self._answered(action, f))

    def _answered(self, action: str, future) -> None:
        response = future.result()
        if response is None:
            self.on_reply(action, False, "no answer")
        else:
            self.on_reply(action, bool(response.success), response.message)


class DeviceTeleop(Node):
    def __init__(self) -> None:
        super().__init__("device_teleop")
        p = declare_all(self, PARAMS)
        stream = dataclass_from_params(StreamConfig(), StreamConfig.PREFIX, p)
        self.device = dataclass_from_params(DeviceConfig(), DeviceConfig.PREFIX, p)
        self.integrator = PoseIntegrator(self.device.timeout, stream.max_speed)
        self.stream = PoseStream(self, stream, self.integrator)
        topic = self.device.resolved_topic()
        if self.device.input == "joy":
            from sensor_msgs.msg import Joy

            self.buttons = ButtonEdges(self.device.joy.episode_buttons())
            self.recorder = RecorderServices(self, stream.recorder, self.on_reply)
            self.create_subscription(Joy, topic, self.on_joy, DEVICE_QOS)
        else:
            from geometry_msgs.msg import Twist, TwistStamped

            stamped = self.device.input == "twist_stamped"
            self.create_subscription(TwistStamped if stamped else Twist, topic,
                                     lambda msg: self.on_twist(msg.twist if stamped else msg), DEVICE_QOS)
        self.get_logger().info(f"{self.device.input} from {self.resolve_topic_name(topic)} -> "
                               f"{self.resolve_topic_name(stream.pose_topic)} + "
                               f"{self.resolve_topic_name(stream.clutch_topic)} at {stream.rate:g} Hz")

    def on_twist(self, twist) -> None:
        values = [twist.linear.x, twist.linear.y, twist.linear.z, twist.angular.x, twist.angular.y, twist.angular.z]
        self._command(lambda: self.device.twist.velocity(values), clutch=True)

    def on_joy(self, msg) -> None:
        joy = self.device.joy
        deadman = joy.deadman_button
        if deadman >= len(msg.buttons):
            self.get_logger().warning(f"device.joy.deadman_button {deadman} is beyond the device's "
                                      f"{len(msg.buttons)} buttons: no motion", throttle_duration_sec=2.0)
        held = deadman < 0 or (deadman < len(msg.buttons) and bool(msg.buttons[deadman]))
        self._command(lambda: joy.velocity(msg.axes), clutch=held)
        for action in self.buttons.update(msg.buttons):
            self.get_logger().info(f"{action} button: calling the recorder's {action}_episode")
            self.recorder.call(action)

    def _command(self, velocity: Callable, clutch: bool) -> None:
        try:
            v = velocity()
        except ValueError as error:  # e.g. an axis index the device does not have
            self.get_logger().warning(f"ignored a device message: {error}", throttle_duration_sec=2.0)
            return
        self.integrator.command(time.monotonic(), v, clutch)

    def on_reply(self, action: str, success: bool, message: str) -> None:
        log = self.get_logger().info if success else self.get_logger().warning
        log(f"{action}_episode: {message}")


def main(args: list[str] | None = None) -> None:
    run_node(DeviceTeleop, args)


if __name__ == "__main__":
    main()
