"""Peer process for the interface round-trip test.

Echoes every dac_msgs message received on ``/dac_test/in/<Type>`` back on
``/dac_test/out/<Type>`` unchanged, and serves ``/dac_test/reset_episode``
with ``interface_samples.reset_response_for``. Runs until SIGINT.
"""
from __future__ import annotations

import sys
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

sys.path.insert(0, str(Path(__file__).resolve().parent))
from interface_samples import TOPIC_PREFIX, message_samples, reset_response_for  # noqa: E402

QOS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE, durability=QoSDurabilityPolicy.VOLATILE)


def main() -> None:
    from dac_msgs.srv import ResetEpisode

    rclpy.init()
    node = rclpy.create_node("dac_test_echo_peer")
    keep = []
    for name, sample in message_samples().items():
        publisher = node.create_publisher(type(sample), f"{TOPIC_PREFIX}/out/{name}", QOS)
        keep.append(node.create_subscription(type(sample), f"{TOPIC_PREFIX}/in/{name}",
                                             lambda msg, pub=publisher: pub.publish(msg), QOS))

    def serve(request, response):
        return reset_response_for(request)

    keep.append(node.create_service(ResetEpisode, f"{TOPIC_PREFIX}/reset_episode", serve))
    print("echo peer ready", flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
