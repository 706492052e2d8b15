"""``synthetic_teleop``: a stand-in for a person with a VR controller, for demos and tests.

Run: ``ros2 run dac_ros synthetic_teleop --ros-args -p seed:=3``.

Reads the simulator's ``transition`` topic (what the operator "sees": block
positions relative to the gripper and the task's target) and publishes what a
real device would, at ``rate`` Hz (90 by default):
    ``controller_pose``   geometry_msgs/PoseStamped (frame ``vr_world``)
    ``controller_clutch`` std_msgs/Bool
The behaviour (curved varied paths, hesitations, detours, tremor, re-clutching)
is dac_ros.synthetic_operator's. It talks only through those topics, so the
recorder cannot tell it from a device; it is not the scripted expert.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from rclpy.node import Node
from rclpy.qos import QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data

from dac_ros.node_runner import run_node
from dac_ros.ros_params import dataclass_from_params, dataclass_params, declare_all
from dac_ros.settings import documented, non_empty, one_of, positive
from dac_ros.synthetic_operator import OperatorConfig, SyntheticOperator

@dataclass
class SyntheticTeleopSettings:
    """The node's own settings; the operator's behaviour is an OperatorConfig (parameters of both)."""

    task: str = documented("KukaReach-v0", "Task the operator solves (KukaReach-v0 or KukaPushNext-v0).",
                           one_of("KukaReach-v0", "KukaPushNext-v0"))
    seed: int = documented(0, "Seed of the operator's behaviour.")
    rate: float = documented(90.0, "Publishing rate of the pose stream and clutch (Hz).", positive)
    pose_topic: str = documented("controller_pose", "Pose topic to publish (geometry_msgs/PoseStamped).", non_empty)
    clutch_topic: str = documented("controller_clutch", "Clutch topic to publish (std_msgs/Bool).", non_empty)


PARAMS = dataclass_params("", SyntheticTeleopSettings()) + dataclass_params("", OperatorConfig())


class SyntheticTeleop(Node):
    def __init__(self) -> None:
        super().__init__("synthetic_teleop")
        from dac_msgs.msg import Transition
        from geometry_msgs.msg import PoseStamped
        from std_msgs.msg import Bool

        self._pose_type, self._bool_type = PoseStamped, Bool
        values = declare_all(self, PARAMS)
        p = dataclass_from_params(SyntheticTeleopSettings(), "", values)
        self.operator = SyntheticOperator(task=p.task, seed=p.seed,
                                          config=dataclass_from_params(OperatorConfig(), "", values))
        self.pose_pub = self.create_publisher(PoseStamped, p.pose_topic, qos_profile_sensor_data)
        self.clutch_pub = self.create_publisher(Bool, p.clutch_topic, QoSProfile(
            depth=10, reliability=QoSReliabilityPolicy.RELIABLE))
        self.create_subscription(Transition, "transition", self.on_transition,
                                 QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE))
        self.create_timer(1.0 / p.rate, self.on_timer)
        self.get_logger().info(f"synthetic operator for {p.task} (seed {p.seed}) at {p.rate:g} Hz")

    def on_transition(self, msg) -> None:
        if msg.terminated or msg.truncated:
            return  # the next episode's first observation will come
        self.operator.observe(np.asarray(msg.next_observation, dtype=np.float64), int(msg.episode_id),
                              time.monotonic())

    def on_timer(self) -> None:
        position, quaternion, clutch = self.operator.sample(time.monotonic())
        msg = self._pose_type()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = "vr_world"
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in position)
        (msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z,
         msg.pose.orientation.w) = (float(v) for v in quaternion)
        self.pose_pub.publish(msg)
        self.clutch_pub.publish(self._bool_type(data=bool(clutch)))


def main(args: list[str] | None = None) -> None:
    run_node(SyntheticTeleop, args)

if __name__ == "__main__":
    main()
