"""device_teleop as a process: Twist, TwistStamped and Joy in, the controller pose stream out,
a silent device stopping the pose, and Joy buttons calling the recorder's services once per press."""
from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.ros


class Stream:
    def __init__(self, ros_client):
        from geometry_msgs.msg import PoseStamped
        from rclpy.qos import QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
        from std_msgs.msg import Bool

        self.poses: list[np.ndarray] = []
        self.clutch: list[bool] = []
        ros_client.node.create_subscription(PoseStamped, "/controller_pose", lambda m: self.poses.append(
            np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z])), qos_profile_sensor_data)
        ros_client.node.create_subscription(Bool, "/controller_clutch", lambda m: self.clutch.append(m.data),
                                            QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE))


def spin_sending(ros_client, proc, publish, predicate, what: str, timeout: float = 60.0) -> None:
    """Spin, calling ``publish()`` (if any) every step, until ``predicate()``."""
    def step() -> bool:
        assert proc.alive(), proc.log()
        if publish is not None:
            publish()
        return predicate()

    assert ros_client.spin_until(step, timeout=timeout), f"timed out waiting for {what}\n{proc.log()[-3000:]}"


def wait_until_silent_device_stops(ros_client, proc, stream: Stream) -> None:
    spin_sending(ros_client, proc, None, lambda: stream.clutch and not stream.clutch[-1], "the clutch released")
    spin_sending(ros_client, proc, None, lambda: len(stream.poses) >= 2 and np.array_equal(*stream.poses[-2:]),
                 "the pose to stop")
    resting, count = stream.poses[-1], len(stream.poses)
    spin_sending(ros_client, proc, None, lambda: len(stream.poses) > count + 20, "more poses")
    assert np.array_equal(stream.poses[-1], resting) and not any(stream.clutch[-10:])


@pytest.mark.parametrize("stamped", [False, True], ids=["twist", "twist_stamped"])
def test_twist_moves_the_pose_through_the_axis_map_and_a_silent_device_stops_it(ros_client, node_process, stamped):
    from geometry_msgs.msg import Twist, TwistStamped
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy

    stream = Stream(ros_client)
    # Robot z from the twist's angular z (index 5), flipped; robot y unused.
    proc = node_process("dac_ros", "device_teleop", "--ros-args", "-p",
                        f"device.input:={'twist_stamped' if stamped else 'twist'}", "-p", "device.topic:=spacenav/twist",
                        "-p", "device.twist.axes:=[0, -1, 5]", "-p", "device.twist.scale:=[0.5, 1.0, -0.5]")
    pub = ros_client.node.create_publisher(TwistStamped if stamped else Twist, "/spacenav/twist",
                                           QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE))
    twist = Twist()
    twist.linear.x, twist.linear.y, twist.angular.z = 0.2, 0.7, 0.4
    msg = TwistStamped(twist=twist) if stamped else twist
    spin_sending(ros_client, proc, None, lambda: stream.poses and pub.get_subscription_count() > 0, "the node")
    start = stream.poses[-1]
    spin_sending(ros_client, proc, lambda: pub.publish(msg), lambda: stream.poses[-1][0] - start[0] > 0.005,
                 "motion along x")
    moved = stream.poses[-1] - start
    # The clutch is its own topic: its latest message may arrive after the poses that moved.
    spin_sending(ros_client, proc, lambda: pub.publish(msg), lambda: stream.clutch and stream.clutch[-1] is True,
                 "the clutch engaged while the device moves")
    assert moved[1] == 0.0
    assert np.isclose(moved[2], -2 * moved[0], rtol=0.05), moved  # z: -0.5 * 0.4 m/s, x: 0.5 * 0.2 m/s
    wait_until_silent_device_stops(ros_client, proc, stream)


def test_joy_deadman_axes_and_one_service_call_per_button_press(ros_client, node_process):
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy
    from sensor_msgs.msg import Joy
    from std_srvs.srv import Trigger

    calls = {"start": 0, "stop": 0, "discard": 0}

    def server(action):
        def answer(request, response):
            calls[action] += 1
            response.success, response.message = True, f"{action} done"
            return response
        return answer

    for action in calls:
        ros_client.node.create_service(Trigger, f"/demo_recorder/{action}_episode", server(action))
    stream = Stream(ros_client)
    proc = node_process("dac_ros", "device_teleop", "--ros-args", "-p", "device.input:=joy")
    pub = ros_client.node.create_publisher(Joy, "/joy", QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE))

    def joy(axes=(), buttons=()) -> Joy:
        msg = Joy(axes=[0.0] * 6, buttons=[0] * 15)
        for i, v in axes:
            msg.axes[i] = v
        for i in buttons:
            msg.buttons[i] = 1
        return msg

    spin_sending(ros_client, proc, None, lambda: stream.poses and pub.get_subscription_count() > 0, "the node")
    # Left stick up without the deadman (left shoulder, 9): no clutch, no motion.
    spin_sending(ros_client, proc, lambda: pub.publish(joy(axes=[(1, 1.0)])),
                 lambda: len(stream.clutch) > 20, "clutch messages")
    assert not any(stream.clutch[-10:]) and np.array_equal(stream.poses[-1], np.zeros(3))
    # With the deadman: left stick up and to the left -> +x and +y; the right stick up -> +z.
    start = stream.poses[-1]
    spin_sending(ros_client, proc, lambda: pub.publish(joy(axes=[(1, 1.0), (0, 0.5), (3, -1.0)], buttons=[9])),
                 lambda: stream.poses[-1][0] - start[0] > 0.005, "motion")
    moved = stream.poses[-1] - start
    assert stream.clutch[-1] is True
    assert np.isclose(moved[1], moved[0] / 2, rtol=0.05) and np.isclose(moved[2], -moved[0], rtol=0.05), moved
    # START (6) held over many messages is one press; pressed again, a second one; then BACK (4) once.
    for buttons, until in [((6,), lambda: calls["start"] == 1), ((), lambda: True), ((6,), lambda: calls["start"] == 2),
                           ((4,), lambda: calls["stop"] == 1)]:
        sent = [0]

        def publish(buttons=buttons):
            pub.publish(joy(buttons=buttons))
            sent[0] += 1

        spin_sending(ros_client, proc, publish, lambda: until() and sent[0] > 15, f"buttons {buttons}")
    assert calls == {"start": 2, "stop": 1, "discard": 0}
    assert "start_episode: start done" in proc.log()
    wait_until_silent_device_stops(ros_client, proc, stream)


def test_bad_settings_end_with_one_line(node_process):
    proc = node_process("dac_ros", "device_teleop", "--ros-args", "-p", "device.input:=mouse")
    assert proc.popen.wait(60) == 1
    log = proc.log()
    assert "device.input = 'mouse': must be one of twist, twist_stamped, joy" in log, log
    assert "Traceback" not in log and len(log.strip().splitlines()) == 1, log
