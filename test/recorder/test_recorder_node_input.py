"""demo_recorder in its own process: commands from a pose stream, bad input, and the watchdog.

No simulator is needed: the recorder publishes a command every control tick
whether or not it is recording.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros


@pytest.fixture
def recorder(node_process, ros_client, tmp_path):
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
    from std_msgs.msg import Bool

    proc = node_process("dac_ros", "demo_recorder", "--ros-args", "-p", f"output_dir:={tmp_path}",
                        "-p", "control_rate:=20.0", "-p", "smoothing_tau:=0.0", "-p", "deadband:=0.0",
                        "-p", "auto_start:=false")
    node = ros_client.node
    commands: list[tuple[float, np.ndarray]] = []

    def on_cmd(msg):
        commands.append((time.monotonic(), np.array([msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z])))

    reliable = QoSProfile(depth=50, reliability=QoSReliabilityPolicy.RELIABLE)
    node.create_subscription(TwistStamped, "delta_twist_cmds", on_cmd, reliable)
    pose_pub = node.create_publisher(PoseStamped, "controller_pose", qos_profile_sensor_data)
    clutch_pub = node.create_publisher(Bool, "controller_clutch", QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE))
    assert ros_client.spin_until(lambda: pose_pub.get_subscription_count() > 0 and clutch_pub.get_subscription_count() > 0
                                 and commands, timeout=40), proc.log()

    class Rig:
        pass

    rig = Rig()
    rig.proc, rig.commands = proc, commands

    def send(x: float, q=(0.0, 0.0, 0.0, 1.0), stamp: float | None = None):
        msg = PoseStamped()
        t = time.time() if stamp is None else stamp
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int((t % 1) * 1e9)
        msg.pose.position.x = float(x)
        msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z, msg.pose.orientation.w = map(float, q)
        pose_pub.publish(msg)

    def clutch(held: bool):
        for _ in range(3):
            clutch_pub.publish(Bool(data=held))
            ros_client.spin_for(0.02)

    def stream(duration: float, start_x: float, speed: float, rate: float = 90.0, **kw):
        """Publish a pose stream moving along x; returns the final x."""
        t0 = time.monotonic()
        x = start_x
        while time.monotonic() - t0 < duration:
            x = start_x + speed * (time.monotonic() - t0)
            send(x, **kw)
            ros_client.spin_for(1.0 / rate)
        return x

    rig.send, rig.clutch, rig.stream, rig.client = send, clutch, stream, ros_client
    yield rig
    assert proc.stop() == 0, proc.log()


def moving(commands, since: float) -> list[np.ndarray]:
    return [v for t, v in commands if t >= since and np.linalg.norm(v) > 1e-9]


def test_clutched_motion_becomes_commands_and_released_motion_does_not(recorder):
    recorder.clutch(False)
    t0 = time.monotonic()
    recorder.stream(0.6, 0.0, 0.1)
    assert moving(recorder.commands, t0) == []
    recorder.clutch(True)
    t1 = time.monotonic()
    recorder.stream(1.0, 0.06, 0.1)
    sent = moving(recorder.commands, t1)
    assert len(sent) >= 5
    # 0.1 m/s along device x maps (identity rotation, scale 1) to about 0.1 m/s robot x.
    median = np.median(np.array(sent), axis=0)
    assert 0.05 < median[0] < 0.2 and abs(median[1]) < 1e-6 and abs(median[2]) < 1e-6


@pytest.mark.parametrize("bad", ["nan", "inf", "quaternion", "backwards", "jump"])
def test_bad_samples_never_reach_the_robot(recorder, bad):
    recorder.clutch(True)
    recorder.stream(0.4, 0.0, 0.0)           # a still hand: zero commands
    t0 = time.monotonic()
    for i in range(30):
        if bad == "nan":
            recorder.send(math.nan)
        elif bad == "inf":
            recorder.send(math.inf)
        elif bad == "quaternion":
            recorder.send(0.05, q=(0.0, 0.0, 0.0, 2.0))
        elif bad == "backwards":
            recorder.send(0.05, stamp=time.time() - 10.0)
        elif bad == "jump":
            recorder.send(1.0 + 0.5 * (i % 2))  # alternating big jumps: tracking loss every sample
        recorder.client.spin_for(1 / 90)
    recorder.client.spin_for(0.2)
    assert moving(recorder.commands, t0) == [], f"bad input ({bad}) moved the arm"
    assert recorder.proc.alive()
    assert "rejected a controller pose" in recorder.proc.log()


def test_watchdog_zeroes_the_command_once_the_stream_stops(recorder):
    recorder.clutch(True)
    recorder.stream(1.0, 0.0, 0.15)
    stopped = time.monotonic()
    assert moving(recorder.commands, stopped - 0.3), "the stream should have been moving the arm"
    assert recorder.client.spin_until(
        lambda: any(np.linalg.norm(v) < 1e-9 for t, v in recorder.commands if t >= stopped), timeout=30), \
        "no zero command after the stream stopped"
    recorder.client.spin_for(0.3)
    after = [v for t, v in recorder.commands if t >= stopped]
    first_zero = next(i for i, v in enumerate(after) if np.linalg.norm(v) < 1e-9)
    # Counted in commands, not in wall time: at 20 Hz the last samples still move the arm for at most the
    # ticks within the stale timeout (0.1 s: 2 ticks, and one more in flight), then only zeros follow.
    assert first_zero <= 3, f"{first_zero} moving commands after the stream stopped"
    assert all(np.linalg.norm(v) < 1e-9 for v in after[first_zero:])


@pytest.mark.parametrize("onset", [True, False])
def test_a_motion_from_rest_is_sent_at_once_or_on_the_next_tick(node_process, ros_client, tmp_path, onset):
    """With a 2 s tick the two rules are seconds apart, so the command stamps tell them apart on any load:
    onset_command sends the first command of a motion when the pose moves, not at the next tick."""
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
    from std_msgs.msg import Bool

    period = 2.0
    proc = node_process("dac_ros", "demo_recorder", "--ros-args", "-p", f"output_dir:={tmp_path}",
                        "-p", f"control_rate:={1 / period}", "-p", "smoothing_tau:=0.0", "-p", "auto_start:=false",
                        "-p", f"onset_command:={str(onset).lower()}", "-p", "stale_timeout:=5.0")
    node = ros_client.node
    stamps: list[tuple[float, float]] = []   # (command stamp, |velocity|)
    node.create_subscription(TwistStamped, "delta_twist_cmds", lambda m: stamps.append(
        (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, math.hypot(m.twist.linear.x, m.twist.linear.y,
                                                                        m.twist.linear.z))),
        QoSProfile(depth=50, reliability=QoSReliabilityPolicy.RELIABLE))
    pose_pub = node.create_publisher(PoseStamped, "controller_pose", qos_profile_sensor_data)
    clutch_pub = node.create_publisher(Bool, "controller_clutch", QoSProfile(depth=10,
                                                                            reliability=QoSReliabilityPolicy.RELIABLE))

    def send(x: float) -> None:
        msg = PoseStamped()
        t = time.time()
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int((t % 1) * 1e9)
        msg.pose.position.x, msg.pose.orientation.w = float(x), 1.0
        pose_pub.publish(msg)

    assert ros_client.spin_until(lambda: pose_pub.get_subscription_count() > 0
                                 and clutch_pub.get_subscription_count() > 0, timeout=40), proc.log()
    for _ in range(3):
        clutch_pub.publish(Bool(data=True))
        send(0.0)
        ros_client.spin_for(0.05)
    # A still hand until a tick has been seen after the clutch and the first pose: the arm is at rest.
    seen = len(stamps)
    assert ros_client.spin_until(lambda: len(stamps) > seen + 1, timeout=30, step=0.02), proc.log()
    last_tick = stamps[-1][0]
    assert stamps[-1][1] == 0.0
    x = 0.0
    while not any(v > 0 for _, v in stamps):        # then move at 0.1 m/s until a command moves the arm
        x += 0.001
        send(x)
        ros_client.spin_for(0.01)
        assert x < 1.0, proc.log()
    first = next(t for t, v in stamps if v > 0)
    if onset:
        assert first - last_tick < period / 2, (first - last_tick, stamps)   # at once (about 10 ms in)
    else:
        assert first - last_tick > period / 2, (first - last_tick, stamps)   # on the next tick, 2 s later
    # Either way, one command per tick afterwards: the onset re-phases the ticks, it adds no burst.
    ros_client.spin_until(lambda: len([t for t, _ in stamps if t > first]) >= 2, timeout=15)
    later = [t for t, _ in stamps if t >= first]
    assert len(later) >= 3 and all(b - a > period / 2 for a, b in zip(later, later[1:])), later
    assert proc.stop() == 0, proc.log()
