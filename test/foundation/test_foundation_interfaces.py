"""Every dac_msgs message and service crosses two processes over DDS intact."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from foundation.interface_samples import TOPIC_PREFIX, message_samples, reset_request, reset_response_for

pytestmark = pytest.mark.ros
PEER = Path(__file__).resolve().parent / "echo_peer.py"


@pytest.fixture(scope="module")
def echo_peer(tmp_path_factory):
    log_path = tmp_path_factory.mktemp("peer") / "echo_peer.log"
    with open(log_path, "wb") as log:
        proc = subprocess.Popen([sys.executable, str(PEER)], stdout=log, stderr=subprocess.STDOUT)
    yield proc, log_path
    proc.send_signal(subprocess.signal.SIGINT)
    try:
        proc.wait(15)
    except subprocess.TimeoutExpired:
        proc.kill()


def test_every_interface_is_covered_by_a_sample():
    import dac_msgs.msg
    import dac_msgs.srv

    share = Path(__import__("ament_index_python").get_package_share_directory("dac_msgs"))
    declared_msgs = {p.stem for p in (share / "msg").glob("*.msg")}
    declared_srvs = {p.stem for p in (share / "srv").glob("*.srv")}
    assert declared_msgs == set(message_samples()), "add a sample for each new message"
    assert declared_srvs == {"ResetEpisode"}, "add a round-trip case for each new service"
    for name in declared_msgs:
        assert hasattr(dac_msgs.msg, name)


@pytest.mark.parametrize("name", sorted(message_samples()))
def test_message_round_trip_between_processes(echo_peer, ros_client, name):
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy

    proc, log_path = echo_peer
    sample = message_samples()[name]
    qos = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
    received = []
    publisher = ros_client.node.create_publisher(type(sample), f"{TOPIC_PREFIX}/in/{name}", qos)
    ros_client.node.create_subscription(type(sample), f"{TOPIC_PREFIX}/out/{name}", received.append, qos)
    matched = ros_client.spin_until(
        lambda: publisher.get_subscription_count() > 0
        and ros_client.node.count_publishers(f"{TOPIC_PREFIX}/out/{name}") > 0, timeout=30)
    assert matched, f"peer not discovered; peer alive={proc.poll() is None}, log:\n{log_path.read_text()}"
    # Subscriptions on the peer's side can match a moment after the publisher sees them; resend until echoed.
    for _ in range(50):
        publisher.publish(sample)
        if ros_client.spin_until(lambda: bool(received), timeout=0.2):
            break
    assert received, "nothing came back from the peer"
    assert received[0] == sample
    assert received[0] is not sample


def test_reset_episode_service_between_processes(echo_peer, ros_client):
    from dac_msgs.srv import ResetEpisode

    client = ros_client.node.create_client(ResetEpisode, f"{TOPIC_PREFIX}/reset_episode")
    assert ros_client.wait_for_service(client, timeout=30)
    request = reset_request()
    response = ros_client.call(client, request)
    assert response == reset_response_for(request)
    assert response.episode_id == 2**33 + 6 and list(response.observation) == [1.0, 0.5, -2.0, 1.0]
