"""dac_bag play as a process, heard by a subscriber in the test: bytes, order, filters, QoS, /clock, pause, step."""
from __future__ import annotations

import signal
import pytest

from replay.scripted_bags import bag_messages, failed, scripted_episodes, write_recording, write_session

pytestmark = [pytest.mark.ros, pytest.mark.timeout(300)]


@pytest.fixture(scope="module")
def episodes():
    return scripted_episodes(4, seed=5)


def subscribe(ros_client, topic: str, msg_type, reliable: bool = True) -> list[bytes]:
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy

    got: list[bytes] = []
    policy = QoSReliabilityPolicy.RELIABLE if reliable else QoSReliabilityPolicy.BEST_EFFORT
    ros_client.node.create_subscription(msg_type, topic, got.append, QoSProfile(depth=1000, reliability=policy),
                                        raw=True)
    return got


def unpadded(received: list[bytes], recorded: list[bytes]) -> list[bytes]:
    """``received`` with the transport's alignment padding taken off.

    Between processes Fast DDS delivers a payload padded with zero bytes to a multiple of 4 bytes,
    however it was published; anything else (a changed byte, a message missing, out of order, a
    longer tail) still differs from ``recorded``."""
    out = []
    for got, sent in zip(received, recorded):
        tail = got[len(sent):]
        out.append(got[:len(sent)] if len(got) - len(sent) == -len(sent) % 4 and tail == bytes(len(tail)) else got)
    return out + received[len(recorded):]


def wait_exit(ros_client, proc, timeout: float = 120.0) -> int:
    assert ros_client.spin_until(lambda: not proc.alive(), timeout), proc.log()
    ros_client.spin_for(0.2)
    return proc.popen.returncode


def test_played_messages_arrive_byte_identical_and_in_order(node_process, ros_client, tmp_path, episodes):
    from dac_msgs.msg import Transition
    from geometry_msgs.msg import TwistStamped

    paths = write_session(tmp_path / "s", episodes)
    demos = subscribe(ros_client, "/demonstrations", Transition)
    commands = subscribe(ros_client, "/delta_twist_cmds", TwistStamped)
    proc = node_process("dac_ros", "dac_bag", "play", str(tmp_path / "s"), "--remap", "/transition:=/demonstrations",
                        "--rate", "5", "--wait-for-subscribers", "/demonstrations=1",
                        "--wait-for-subscribers", "/delta_twist_cmds=1")
    assert wait_exit(ros_client, proc) == 0, proc.log()
    recorded = [m for p in paths for m in bag_messages(p)]
    expected_demos = [data for topic, _, data in recorded if topic == "/transition"]
    expected_commands = [data for topic, _, data in recorded if topic == "/delta_twist_cmds"]
    assert ros_client.spin_until(lambda: len(demos) >= len(expected_demos) and len(commands) >= len(expected_commands))
    assert unpadded(demos, expected_demos) == expected_demos
    assert unpadded(commands, expected_commands) == expected_commands
    log = proc.log()
    assert f"done: {len(recorded)} messages" in log
    assert f"/demonstrations    dac_msgs/msg/Transition          {len(expected_demos)}" in log


def test_filters_qos_and_clock_on_a_multi_episode_recording(node_process, ros_client, tmp_path, episodes):
    from dac_msgs.msg import Transition
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    bag = write_recording(tmp_path / "rec", [episodes[0], failed(episodes[1], 6), episodes[2], episodes[3]],
                          cut_first=3)
    transitions = subscribe(ros_client, "/sim0/transition", Transition)
    status = subscribe(ros_client, "/status", String, reliable=False)   # recorded best effort
    clock = subscribe(ros_client, "/clock", Clock, reliable=False)
    proc = node_process("dac_ros", "dac_bag", "play", str(bag), "--successful", "--clock", "50", "--rate", "2",
                        "--wait-for-subscribers", "/sim0/transition=1", "--wait-for-subscribers", "/status=1",
                        "--wait-for-subscribers", "/clock=1")
    assert wait_exit(ros_client, proc) == 0, proc.log()
    recorded = bag_messages(bag)
    expected = [data for topic, _, data in recorded if topic == "/sim0/transition"
                and deserialize_message(data, Transition).episode_id in (2, 3)]
    assert ros_client.spin_until(lambda: len(transitions) >= len(expected))
    assert unpadded(transitions, expected) == expected   # episode 0 incomplete, 1 failed: neither is played
    assert "2 episodes kept by the filters" in proc.log()
    lines = [deserialize_message(d, String).data for d in status]
    assert set(lines) <= {"episode 2", "episode 3"} and lines == sorted(lines)
    stamps = [(c.clock.sec * 10**9 + c.clock.nanosec) for c in (deserialize_message(d, Clock) for d in clock)]
    assert len(stamps) > 5 and stamps == sorted(stamps)
    first_kept = min(t for topic, t, data in recorded if topic == "/sim0/transition" and data in expected)
    assert first_kept - 10**9 <= stamps[0] and stamps[-1] <= recorded[-1][1]


def test_start_paused_step_resume_loop_and_ctrl_c(node_process, ros_client, tmp_path, episodes):
    from dac_msgs.msg import Transition
    from std_srvs.srv import SetBool, Trigger

    paths = write_session(tmp_path / "s", episodes[:2])
    expected = [data for p in paths for topic, _, data in bag_messages(p) if topic == "/transition"]
    got = subscribe(ros_client, "/transition", Transition)
    step = ros_client.node.create_client(Trigger, "/dac_bag_play/step")
    pause = ros_client.node.create_client(SetBool, "/dac_bag_play/pause")
    proc = node_process("dac_ros", "dac_bag", "play", str(tmp_path / "s"), "--topics", "/transition",
                        "--start-paused", "--loop", "--rate", "10", "--wait-for-subscribers", "/transition=1")
    assert ros_client.wait_for_service(step) and ros_client.wait_for_service(pause)
    # Playing (past the wait for subscribers) once the first bag's progress line is out.
    assert ros_client.spin_until(lambda: "[1/2]" in proc.log(), 60), proc.log()
    for n in (1, 2):
        response = ros_client.call(step, Trigger.Request(), attempts=1)
        assert response.success, response.message
        assert ros_client.spin_until(lambda: len(got) >= n)
    response = ros_client.call(pause, SetBool.Request(data=True))
    assert response.success and response.message.startswith("paused at")
    assert unpadded(got, expected) == expected[:2]      # paused: nothing beyond the two steps
    assert ros_client.call(pause, SetBool.Request(data=False)).message == "playing"
    assert ros_client.spin_until(lambda: len(got) >= 2 * len(expected) + 1, 120), proc.log()
    assert proc.stop(signal.SIGINT) == 0, proc.log()
    assert unpadded(got[:2 * len(expected)], expected + expected) == expected + expected
    assert "interrupted: " in proc.log()


def test_sigterm_ends_a_replay_with_its_summary(node_process, ros_client, tmp_path, episodes):
    from dac_msgs.msg import Transition

    write_session(tmp_path / "s", episodes[:1])
    got = subscribe(ros_client, "/transition", Transition)
    proc = node_process("dac_ros", "dac_bag", "play", str(tmp_path / "s"), "--topics", "/transition", "--loop",
                        "--wait-for-subscribers", "/transition=1")
    assert ros_client.spin_until(lambda: len(got) > 0, 60), proc.log()
    assert proc.stop(signal.SIGTERM) == 0, proc.log()
    assert "interrupted: " in proc.log() and "Traceback" not in proc.log()


def test_uninstalled_types_and_undecodable_messages_are_refused(ros_client, tmp_path):
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Bool

    from dac_ros.bag_play import PlayError, make_plan, pass_items
    from dac_ros.bag_player import BagPlayer, message_class
    from dac_ros.bags import EpisodeBagWriter

    assert message_class("std_msgs/msg/Bool") is Bool
    for name in ("no_such_msgs/msg/Thing", "std_msgs/msg/NoSuchType", "std_msgs/Bool"):
        with pytest.raises(PlayError, match=f"type {name} is not installed here"):
            message_class(name)
    writer = EpisodeBagWriter(tmp_path / "b")   # a Bool's bytes recorded as a Pose: another definition
    writer.write("/pose", "geometry_msgs/msg/Pose", 1, serialize_message(Bool(data=True)))
    writer.close()
    plan = make_plan([tmp_path / "b"])
    player = BagPlayer(plan, False, ros_client.context)
    try:
        with pytest.raises(PlayError, match="/pose messages do not decode as the installed geometry_msgs/msg/Pose"):
            player.publish(next(pass_items(plan)))
    finally:
        player.destroy_node()


def test_no_subscriber_in_time_is_a_one_line_error(node_process, ros_client, tmp_path, episodes):
    write_session(tmp_path / "s", episodes[:1])
    proc = node_process("dac_ros", "dac_bag", "play", str(tmp_path / "s"), "--remap", "/transition:=/nobody_listens",
                        "--wait-for-subscribers", "/nobody_listens=1", "--wait-timeout", "1")
    assert wait_exit(ros_client, proc) == 1
    errors = [line for line in proc.log().splitlines() if line.startswith("dac_bag: ")]
    assert errors == ["dac_bag: --wait-for-subscribers: only 0 of 1 on /nobody_listens matched within 1 s "
                      "(is the subscriber running, on this ROS_DOMAIN_ID, with a compatible QoS?)"]
    assert "Traceback" not in proc.log()
