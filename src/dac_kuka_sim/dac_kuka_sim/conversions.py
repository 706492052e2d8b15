"""ROS message <-> numpy conversions used by the kuka_sim node.

Only message packages are imported here, never rclpy, so every conversion and
every bad-command case is testable by building messages directly.

Command convention (MoveIt Servo's delta twist): ``TwistStamped.twist.linear``
is the tool point's velocity in m/s, i.e. the wanted displacement divided by the
control period, in the world frame (``header.frame_id`` empty or the simulator's
``frame_id``). The normalised action is ``linear * control_period / max_step``.
The angular part is ignored: the simulator holds the tool pointing down.
"""
from __future__ import annotations

import array
import math
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from dac_msgs.msg import EpisodeSummary, Transition
from geometry_msgs.msg import Pose, PoseArray, PoseStamped, TwistStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Header


@dataclass(frozen=True)
class CommandCheck:
    """The outcome of validating one command.

    ``action`` is the normalised action clipped to [-1, 1] (float32 (3,)), or None if the command
    was rejected; ``problem`` says why it was rejected (None if accepted); ``clipped`` is True if an
    accepted command exceeded the maximum step and was scaled into range; ``angular_ignored`` is
    True if it carried a non-zero angular velocity.
    """

    action: np.ndarray | None
    problem: str | None = None
    clipped: bool = False
    angular_ignored: bool = False


def twist_to_action(msg: TwistStamped, control_period: float, max_step: float, frame_id: str,
                    reject_ratio: float = 10.0) -> CommandCheck:
    """Validate a delta-twist command and convert it to a normalised action.

    Rejected: non-finite numbers; a ``header.frame_id`` other than ``""`` or ``frame_id``; any
    component asking for more than ``reject_ratio`` times the maximum step (an absurd magnitude).
    Accepted commands are clipped per component to [-1, 1].
    """
    linear, angular = msg.twist.linear, msg.twist.angular
    values = (linear.x, linear.y, linear.z, angular.x, angular.y, angular.z)
    if not all(math.isfinite(v) for v in values):
        return CommandCheck(None, "non-finite value in the command")
    if msg.header.frame_id not in ("", frame_id):
        return CommandCheck(None, f"command frame {msg.header.frame_id!r} is not {frame_id!r}")
    raw = np.array((linear.x, linear.y, linear.z), dtype=np.float64) * (control_period / max_step)
    peak = float(np.abs(raw).max())
    if peak > reject_ratio:
        return CommandCheck(None, f"command asks for {peak:.3g} x the maximum step (limit {reject_ratio:g})")
    action = np.clip(raw, -1.0, 1.0).astype(np.float32)
    return CommandCheck(action, None, clipped=peak > 1.0 + 1e-6,
                        angular_ignored=any(v != 0.0 for v in values[3:]))


def action_to_twist(action, control_period: float, max_step: float, frame_id: str = "world",
                    stamp: Time | None = None) -> TwistStamped:
    """The delta-twist command that asks for normalised ``action`` (inverse of :func:`twist_to_action`)."""
    msg = TwistStamped()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    scale = max_step / control_period
    msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = (float(a) * scale for a in action)
    return msg


def float32_array(values) -> array.array:
    """A float32 sequence field's value from any array-like (fast path for numpy arrays)."""
    return array.array("f", np.ascontiguousarray(values, dtype=np.float32).tobytes())


def time_msg(seconds: float) -> Time:
    nanoseconds = int(round(seconds * 1e9))
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def header(seconds: float, frame_id: str) -> Header:
    return Header(stamp=time_msg(seconds), frame_id=frame_id)


def pose(position, quaternion) -> Pose:
    """A Pose from a position (x, y, z) and an xyzw quaternion."""
    msg = Pose()
    msg.position.x, msg.position.y, msg.position.z = (float(v) for v in position)
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = (float(v) for v in quaternion)
    return msg


def pose_stamped(stamp: float, frame_id: str, position, quaternion) -> PoseStamped:
    return PoseStamped(header=header(stamp, frame_id), pose=pose(position, quaternion))


def pose_array(stamp: float, frame_id: str, positions, quaternions) -> PoseArray:
    return PoseArray(header=header(stamp, frame_id), poses=[pose(p, q) for p, q in zip(positions, quaternions)])


def joint_state(stamp: float, names, positions, velocities, efforts) -> JointState:
    return JointState(header=header(stamp, ""), name=list(names), position=[float(v) for v in positions],
                      velocity=[float(v) for v in velocities], effort=[float(v) for v in efforts])


def clock(stamp: float) -> Clock:
    return Clock(clock=time_msg(stamp))


def transition(stamp: float, frame_id: str, episode_id: int, step: int, task: str, observation, action,
               next_observation, reward: float, terminated: bool, truncated: bool) -> Transition:
    """A dac_msgs/Transition (``step`` is the 0-based index of the step within its episode)."""
    return Transition(header=header(stamp, frame_id), episode_id=int(episode_id), step=int(step), task=task,
                      observation=float32_array(observation), action=float32_array(action),
                      next_observation=float32_array(next_observation), reward=float(reward),
                      terminated=bool(terminated), truncated=bool(truncated))


def transition_arrays(msg: Transition) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(observation, action, next_observation)`` of a Transition as float32 arrays."""
    return (np.frombuffer(msg.observation, np.float32).copy(), np.frombuffer(msg.action, np.float32).copy(),
            np.frombuffer(msg.next_observation, np.float32).copy())


def episode_summary(stamp: float, frame_id: str, episode_id: int, task: str, target: int, length: int,
                    success: bool, episode_return: float, evaluation: bool) -> EpisodeSummary:
    return EpisodeSummary(header=header(stamp, frame_id), episode_id=int(episode_id), task=task, target=int(target),
                          length=int(length), success=bool(success), episode_return=float(episode_return),
                          evaluation=bool(evaluation))


def image(stamp: float, frame_id: str, rgb: np.ndarray) -> Image:
    """An ``rgb8`` Image from an ``(H, W, 3)`` uint8 array."""
    height, width, _ = rgb.shape
    return Image(header=header(stamp, frame_id), height=height, width=width, encoding="rgb8", is_bigendian=0,
                 step=3 * width, data=np.ascontiguousarray(rgb, dtype=np.uint8).tobytes())
