"""demo_recorder under ordinary faults, through the real nodes: a simulator killed and restarted in the
middle of an episode (the recorder recovers, no bag mixes two episodes, every saved bag verifies),
bad parameters (one line), and parameter changes it cannot apply (refused)."""
from __future__ import annotations

import signal
from pathlib import Path

import pytest

from ros_harness import wait_for

pytestmark = pytest.mark.ros
SIM_ARGS = ["--ros-args", "-p", "mode:=realtime", "-p", "seed:=7"]


def saved_bags(session: Path) -> list[Path]:
    return sorted(p for p in session.glob("episode_*") if not p.name.endswith(".partial")) if session.exists() else []


def test_a_simulator_restarted_mid_episode_aborts_that_episode_and_recording_goes_on(node_process, ros_client,
                                                                                     tmp_path):
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy

    from dac_msgs.msg import Transition

    from dac_ros.bags import read_bag, verify_bag

    latest: list[Transition] = []

    def on_transition(msg: Transition) -> None:
        latest[:] = [msg]
    ros_client.node.create_subscription(Transition, "/transition", on_transition,
                                        QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE))
    sim = node_process("dac_kuka_sim", "kuka_sim", *SIM_ARGS)
    teleop = node_process("dac_ros", "synthetic_teleop", "--ros-args", "-p", "seed:=1")
    recorder = node_process("dac_ros", "demo_recorder", "--ros-args", "-p", f"output_dir:={tmp_path}",
                            "-p", "session:=faults", "-p", "reset_seed:=100", "-p", "step_timeout:=0.5",
                            "-p", "step_retries:=2")
    session = tmp_path / "faults"
    wait_for(lambda: len(saved_bags(session)) >= 1, 240, [sim, teleop, recorder], "a first episode")

    def mid_episode() -> bool:
        ros_client.spin_for(0.05)
        return bool(latest) and latest[0].step >= 4 and any(session.glob("*.partial"))
    wait_for(mid_episode, 120, [sim, teleop, recorder], "an episode in progress")
    before = len(saved_bags(session))
    sim.stop(signal.SIGKILL)
    sim = node_process("dac_kuka_sim", "kuka_sim", *SIM_ARGS)
    wait_for(lambda: len(saved_bags(session)) >= before + 2, 240, [sim, teleop, recorder], "recording to go on")
    assert "aborted" in recorder.log(), recorder.log()[-3000:]

    for bag in saved_bags(session):
        assert verify_bag(bag) == [], (bag, verify_bag(bag))
        [episode] = read_bag(bag).episodes           # one episode per bag, never two mixed
        assert episode.metadata["length"] == str(episode.length)
    assert recorder.stop(signal.SIGTERM) == 0
    assert not any(session.glob("*.partial"))         # the episode in progress is discarded, not half-saved


@pytest.mark.parametrize("args, name", [
    (["-p", "control_rate:=-1.0"], "control_rate"),
    (["-p", "max_step:=-0.03"], "max_step"),
    (["-p", "pose_topic:=''"], "pose_topic"),
    (["-p", "session:=../../etc"], "session"),
    (["-p", "storage:=zip"], "storage"),
])
def test_a_bad_parameter_ends_the_recorder_with_one_line_naming_it(node_process, tmp_path, args, name):
    proc = node_process("dac_ros", "demo_recorder", "--ros-args", "-p", f"output_dir:={tmp_path / 'out'}", *args)
    assert proc.wait_exit(120) == 1, proc.log()
    [line] = [line for line in proc.log().splitlines() if "error:" in line]
    assert line.startswith("demo_recorder: error: parameter ") and name in line
    assert "Traceback" not in proc.log()


def test_recorder_parameters_are_read_only_and_undecodable_bytes_on_its_topics_do_not_kill_it(
        node_process, ros_client, tmp_path):
    from geometry_msgs.msg import PoseStamped
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy
    from std_msgs.msg import Bool

    from dac_msgs.msg import EpisodeSummary, Transition

    recorder = node_process("dac_ros", "demo_recorder", "--ros-args", "-p", f"output_dir:={tmp_path}")
    client = ros_client.node.create_client(SetParameters, "/demo_recorder/set_parameters")
    assert ros_client.wait_for_service(client, 120)
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=5.0)
    [result] = ros_client.call(client, SetParameters.Request(parameters=[Parameter(name="stale_timeout",
                                                                                   value=value)]), timeout=30).results
    assert not result.successful and "read-only" in result.reason

    bare_cdr_header = b"\x00\x01\x00\x00"      # no message of any of these types
    reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
    for topic, msg_type in (("/controller_pose", PoseStamped), ("/controller_clutch", Bool),
                            ("/transition", Transition), ("/episode_summary", EpisodeSummary)):
        pub = ros_client.node.create_publisher(msg_type, topic, reliable)
        assert ros_client.spin_until(lambda: pub.get_subscription_count() > 0, timeout=60), topic

        def refused() -> bool:
            # Published until heard: the publisher can match the recorder's reader before the reader has
            # matched it, and what is published in between never arrives.
            pub.publish(bare_cdr_header)
            return f"on {topic} that does not decode" in recorder.log()

        wait_for(refused, 60, [recorder], topic)
    assert recorder.alive() and ros_client.wait_for_service(client, 30)
