"""Message <-> numpy conversions and command validation, without a ROS graph."""
from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import TwistStamped

from dac_kuka_sim import conversions

PERIOD, MAX_STEP = 0.1, 0.03


def twist(x=0.0, y=0.0, z=0.0, frame="world", angular=(0.0, 0.0, 0.0)) -> TwistStamped:
    msg = TwistStamped()
    msg.header.frame_id = frame
    msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = x, y, z
    msg.twist.angular.x, msg.twist.angular.y, msg.twist.angular.z = angular
    return msg


def check(msg: TwistStamped) -> conversions.CommandCheck:
    return conversions.twist_to_action(msg, PERIOD, MAX_STEP, "world", reject_ratio=10.0)


def test_linear_velocity_is_displacement_over_period():
    # 0.15 m/s for 0.1 s = 1.5 cm = half the maximum step
    result = check(twist(0.15, -0.3, 0.0))
    assert result.problem is None and not result.clipped and not result.angular_ignored
    np.testing.assert_allclose(result.action, [0.5, -1.0, 0.0], rtol=1e-6)
    assert result.action.dtype == np.float32


def test_round_trip_through_action_to_twist():
    action = np.array([0.25, -0.75, 1.0], np.float32)
    msg = conversions.action_to_twist(action, PERIOD, MAX_STEP, "world")
    assert msg.header.frame_id == "world" and msg.twist.linear.y == pytest.approx(-0.225)
    np.testing.assert_allclose(check(msg).action, action, rtol=1e-6)


def test_empty_frame_means_world_and_over_range_is_clipped():
    result = check(twist(0.6, 0.0, -0.45, frame=""))          # 2x and 1.5x the maximum
    np.testing.assert_array_equal(result.action, np.array([1.0, 0.0, -1.0], np.float32))
    assert result.clipped


@pytest.mark.parametrize("msg,reason", [
    (twist(math.nan), "non-finite"),
    (twist(0.0, math.inf), "non-finite"),
    (twist(angular=(0.0, -math.inf, 0.0)), "non-finite"),
    (twist(1e30), "maximum step"),
    (twist(0.0, 0.0, -3.1), "maximum step"),                  # 10.3x the maximum
    (twist(0.1, frame="base_link"), "frame"),
])
def test_bad_commands_are_rejected(msg, reason):
    result = check(msg)
    assert result.action is None and reason in result.problem


def test_angular_part_is_flagged_not_applied():
    result = check(twist(0.3, angular=(0.0, 0.0, 1.0)))
    assert result.angular_ignored
    np.testing.assert_allclose(result.action, [1.0, 0.0, 0.0])


def test_transition_message_round_trip():
    obs = np.arange(39, dtype=np.float32) / 7
    nxt = obs + 0.5
    msg = conversions.transition(1.25, "world", 3, 4, "KukaReach-v0", obs, np.array([0.1, 0.2, -1.0]), nxt,
                                 1.0, True, False)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 250_000_000)
    assert (msg.episode_id, msg.step, msg.task, msg.reward, msg.terminated, msg.truncated) == \
        (3, 4, "KukaReach-v0", 1.0, True, False)
    o, a, n = conversions.transition_arrays(msg)
    assert o.tobytes() == obs.tobytes() and n.tobytes() == nxt.tobytes()
    np.testing.assert_array_equal(a, np.array([0.1, 0.2, -1.0], np.float32))


def test_state_messages():
    pose = conversions.pose_stamped(0.1, "world", [0.5, 0.0, 0.2], [0.0, 1.0, 0.0, 0.0])
    assert pose.header.frame_id == "world" and pose.pose.position.x == 0.5 and pose.pose.orientation.y == 1.0
    poses = conversions.pose_array(0.1, "world", np.eye(3), [[0, 0, 0, 1]] * 3)
    assert [p.position.y for p in poses.poses] == [0.0, 1.0, 0.0]
    joints = conversions.joint_state(0.1, ["a", "b"], np.array([1.0, 2.0]), [0.0, 0.5], [3.0, 4.0])
    assert list(joints.name) == ["a", "b"] and list(joints.position) == [1.0, 2.0]
    assert conversions.clock(2.5).clock.sec == 2
    summary = conversions.episode_summary(3.0, "world", 7, "KukaPushNext-v0", 1, 33, True, 1.0, False)
    assert (summary.episode_id, summary.length, summary.success, summary.target) == (7, 33, True, 1)
    rgb = np.zeros((4, 6, 3), np.uint8)
    rgb[1, 2] = (10, 20, 30)
    image = conversions.image(0.0, "world", rgb)
    assert (image.height, image.width, image.step, image.encoding) == (4, 6, 18, "rgb8")
    assert bytes(image.data) == rgb.tobytes()
