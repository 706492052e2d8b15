"""kuka_sim: the Kuka block-world simulator as a ROS 2 node (``ros2 run dac_kuka_sim kuka_sim``).

All names are relative, so ``--ros-args -r __ns:=/sim0`` puts one simulator's
topics under ``/sim0`` (``/clock`` excepted).

Subscribed
    ``delta_twist_cmds`` (geometry_msgs/TwistStamped, reliable, depth 10): tool
    displacement command, MoveIt Servo's delta-twist convention: ``twist.linear`` = wanted
    displacement / control period (m/s) in the world frame (``header.frame_id``
    empty or ``frame_id``); angular is ignored (the tool is held pointing down).
    Rejected, with a throttled warning and no step: non-finite values, another
    frame, a component above ``reject_ratio`` x the maximum step. Components
    above the maximum step are clipped.
Published (reliable)
    ``transition`` (dac_msgs/Transition): one per control step.
    ``episode_summary`` (dac_msgs/EpisodeSummary): when an episode ends
    (success, time limit, or a reset after at least one step).
    ``episode_goal`` (dac_msgs/EpisodeGoal; latched: reliable, transient local,
    depth 1): at every reset, what the new episode asks (task, episode id,
    target block and colour, PushNext's partner block, layout seed, a sentence
    such as "reach the red block"), so that a late subscriber still gets it.
    ``ee_pose`` (geometry_msgs/PoseStamped): the tool point and orientation.
    ``block_poses`` (geometry_msgs/PoseArray): the blocks, index order (red, green, blue).
    ``joint_states`` (sensor_msgs/JointState): the 7 IIWA joints.
    ``scene_markers`` (visualization_msgs/MarkerArray): the arm's link meshes, the
    blocks, the goal in words and the tool point, for RViz2 / Foxglove (dac_kuka_sim.markers).
    ``/clock`` (rosgraph_msgs/Clock): simulated time (control steps x control period);
    absolute, so with several simulators set ``publish_clock`` false on all but one
    (or remap ``/clock``).
    ``camera/image_raw`` (sensor_msgs/Image, rgb8): only with ``publish_images``,
    at ``image_rate`` Hz of simulated time.
    The pose, joint, marker, clock and image topics are only built and sent while they
    have subscribers; transitions and summaries always are.
Served
    ``reset_episode`` (dac_msgs/srv/ResetEpisode): end the episode, start a new
    one (optionally another task, target, seed); the response carries the
    first observation. An episode that has taken no step yet is replaced
    without a summary and keeps its id.

Modes (parameter ``mode``)
    ``lockstep``: every accepted command makes exactly one control step and one
    Transition, as fast as commands arrive (training).
    ``realtime``: a control step every 1/control_hz s of wall time, applying the
    latest accepted command, or zero displacement once it is older than
    ``command_timeout`` s (teleoperation, deployment).

After an episode ends, ``auto_reset`` (default true) starts the next one at
once; with false, the node waits for ``reset_episode`` and drops commands
meanwhile. Every episode's layout is seeded: by the request's seed, or by a
seed drawn from the node's generator (parameter ``seed``), so each episode
can be reproduced in-process with ``env.reset(seed=...)`` (the seed is logged:
at info level for requested episodes, at debug level for automatic resets).
"""
from __future__ import annotations

import signal
import sys
import time
from dataclasses import dataclass, fields

import numpy as np
import rclpy
from dac_msgs.msg import EpisodeGoal, EpisodeSummary, Transition
from dac_msgs.srv import ResetEpisode
from geometry_msgs.msg import PoseArray, PoseStamped, TwistStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Image, JointState
from visualization_msgs.msg import MarkerArray

from . import conversions, markers
from .config import passed_on, same_as, setting
from .episode_goal import describe, goal_message
from .env import KukaBlockEnv
from .layout import BLOCK_COLOURS, TASKS
from .scene import JOINT_NAMES
from .teardown import close_ros

MODES = ("lockstep", "realtime")
RELIABLE = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
#: The episode goal's QoS: a subscriber that joins later gets the goal of the episode in progress.
GOAL_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
WARN_EVERY_S = 5.0


@dataclass(frozen=True)
class Parameters:
    """The node's parameters and their defaults (each with its description), read once at start-up."""

    task: str = setting("KukaReach-v0", f"Task: one of {', '.join(TASKS)}.")
    mode: str = setting("lockstep", "lockstep: one control step per received command (training); realtime: "
                                   "steps at control_hz applying the latest command (teleoperation).")
    seed: int = setting(0, "Seeds the generator that draws every episode's layout seed.")
    control_hz: float = same_as("control_hz", "Realtime mode: also of wall time.")
    substeps: int = same_as("substeps")
    max_step: float = same_as("max_step")
    max_episode_steps: int = same_as("max_episode_steps")
    command_timeout: float = setting(0.1, "Realtime mode: a command older than this (s, wall time since "
                                         "receipt) counts as zero.")
    auto_reset: bool = setting(True, "Start the next episode as soon as one ends (else wait for reset_episode).")
    reject_ratio: float = setting(10.0, "Reject commands with a component above this multiple of the maximum "
                                       "step.")
    frame_id: str = setting("world", "World frame name: header frame of published poses; commands must use it "
                                    "(or leave it empty).")
    publish_clock: bool = setting(True, "Publish /clock (simulated time). With several simulators, keep it on "
                                       "for one only (or remap /clock per simulator).")
    publish_images: bool = setting(False, "Publish camera/image_raw (rgb8).")
    image_rate: float = setting(2.0, "Camera images per second of simulated time.")
    image_width: int = same_as("render_width")
    image_height: int = same_as("render_height")
    gui: bool = same_as("gui", "Needs a display.")


def declare_parameters(node: Node) -> Parameters:
    """Declare every field of :class:`Parameters` on ``node`` (read-only, described) and read them."""
    values = {}
    for f in fields(Parameters):
        name, default = f.name, f.default
        # Floats accept integers too (a YAML "control_hz: 20" is an integer).
        descriptor = ParameterDescriptor(description=f.metadata["help"], read_only=True,
                                         dynamic_typing=isinstance(default, float))
        value = node.declare_parameter(name, default, descriptor).value
        if isinstance(default, float):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"parameter {name} must be a number, got {value!r}")
            value = float(value)
        values[name] = value
    return Parameters(**values)


class WarnThrottle:
    """A warning at most every WARN_EVERY_S per key (rclpy's own throttle inspects the caller's frame on
    every call, about 1 ms: too dear for a node taking a flood of bad commands)."""

    def __init__(self, logger):
        self.logger, self.last = logger, {}

    def __call__(self, key: str, text: str) -> None:
        now = time.monotonic()
        if now - self.last.get(key, -WARN_EVERY_S) >= WARN_EVERY_S:
            self.last[key] = now
            self.logger.warn(text)


class StateTopics:
    """The state topics (tool, blocks, joints, markers, clock, camera), each built and sent only while it has
    subscribers: building unheard messages costs a tenth of a step."""

    def __init__(self, node: Node, p: Parameters):
        self.p = p
        self.ee = node.create_publisher(PoseStamped, "ee_pose", RELIABLE)
        self.blocks = node.create_publisher(PoseArray, "block_poses", RELIABLE)
        self.joints = node.create_publisher(JointState, "joint_states", RELIABLE)
        self.markers = node.create_publisher(MarkerArray, "scene_markers", RELIABLE)
        self.clock = node.create_publisher(ClockMsg, "/clock", RELIABLE) if p.publish_clock else None
        self.image = node.create_publisher(Image, "camera/image_raw", QoSProfile(
            depth=2, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)) \
            if p.publish_images else None
        self.next_image_time = 0.0

    def publish(self, t: float, env: KukaBlockEnv) -> None:
        frame, scene = self.p.frame_id, env.scene
        want_ee, want_blocks, want_markers = (pub.get_subscription_count() > 0
                                              for pub in (self.ee, self.blocks, self.markers))
        tool = scene.tool_pose() if want_markers or want_ee else None
        blocks = scene.block_poses() if want_markers or want_blocks else None
        if want_ee:
            self.ee.publish(conversions.pose_stamped(t, frame, *tool))
        if want_blocks:
            self.blocks.publish(conversions.pose_array(t, frame, *blocks))
        if self.joints.get_subscription_count():
            self.joints.publish(conversions.joint_state(t, JOINT_NAMES, *scene.joint_states()))
        if want_markers:
            goal = env.goal
            self.markers.publish(markers.scene_markers(t, frame, scene.arm_link_frames(), *blocks, tool[0],
                                                       goal.target, goal.next_to, describe(env.task, goal)))
        if self.clock is not None and self.clock.get_subscription_count():
            self.clock.publish(conversions.clock(t))
        if self.image is not None and t >= self.next_image_time:
            self.next_image_time = t + 1.0 / self.p.image_rate
            if self.image.get_subscription_count():
                self.image.publish(conversions.image(t, frame, env.render()))


class KukaSimNode(Node):
    """Holds a KukaBlockEnv; callbacks convert messages, step it, publish."""

    def __init__(self) -> None:
        super().__init__("kuka_sim")
        self.params = declare_parameters(self)
        p = self.params
        if p.mode not in MODES:
            raise ValueError(f"parameter mode must be one of {MODES}, got {p.mode!r}")
        if not p.command_timeout > 0 or not p.reject_ratio >= 1 or not p.image_rate > 0:
            raise ValueError("command_timeout and image_rate must be positive and reject_ratio at least 1")
        self._env_settings = passed_on(p)
        self.env = KukaBlockEnv(task=p.task, **self._env_settings)
        self._period = self.env.config.control_period
        self._seeds = np.random.default_rng(p.seed)
        self._sim_time = 0.0
        self._episode_id = 0
        self._steps = 0
        self._return = 0.0
        self._evaluation = False
        self._episode_over = False
        self._latest: tuple[np.ndarray, float] | None = None   # realtime: (action, receipt time)
        self._counts = {"steps": 0, "rejected": 0}
        self._warn = WarnThrottle(self.get_logger())

        self.pub_transition = self.create_publisher(Transition, "transition", QoSProfile(
            depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE))
        self.pub_summary = self.create_publisher(EpisodeSummary, "episode_summary", RELIABLE)
        self.pub_goal = self.create_publisher(EpisodeGoal, "episode_goal", GOAL_QOS)
        self.state_topics = StateTopics(self, p)
        self.create_subscription(TwistStamped, "delta_twist_cmds", self._on_command, RELIABLE)
        self.create_service(ResetEpisode, "reset_episode", self._on_reset)
        self._new_episode(seed=-1, target=-1, evaluation=False)
        if p.mode == "realtime":
            self.create_timer(self._period, self._on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"{p.mode} simulator ready: {self.env.task}, {p.control_hz:g} Hz x {p.substeps} substeps, "
            f"max step {p.max_step:g} m, observation {self.env.layout.dim} floats")

    # -- callbacks ----------------------------------------------------------------------------
    def _on_command(self, msg: TwistStamped) -> None:
        check = conversions.twist_to_action(msg, self._period, self.env.max_step, self.params.frame_id,
                                            self.params.reject_ratio)
        if check.action is None:
            self._counts["rejected"] += 1
            self._warn(" ".join(check.problem.split()[:2]), f"command rejected: {check.problem}")
            return
        if check.clipped:
            self._warn("clipped", "command beyond the maximum step: clipped")
        if check.angular_ignored:
            self._warn("angular", "angular velocity ignored: the tool is held pointing down")
        if self.params.mode == "realtime":
            self._latest = (check.action, time.monotonic())
        elif self._episode_over:
            self._warn("dropped", "episode over and auto_reset is false: command dropped, call reset_episode")
        else:
            self._step(check.action)

    def _on_tick(self) -> None:
        if self._episode_over:
            return
        action = np.zeros(3, np.float32)
        if self._latest is not None and time.monotonic() - self._latest[1] <= self.params.command_timeout:
            action = self._latest[0]
        self._step(action)

    def _on_reset(self, request: ResetEpisode.Request, response: ResetEpisode.Response) -> ResetEpisode.Response:
        try:
            if request.task and request.task != self.env.task:
                if request.task not in TASKS:
                    raise ValueError(f"unknown task {request.task!r}; expected one of {', '.join(TASKS)}")
                self._finish_episode()
                new_env = KukaBlockEnv(task=request.task, **self._env_settings)
                self.env.close()
                self.env = new_env
            message = self._new_episode(int(request.seed), int(request.target), bool(request.evaluation))
        except (ValueError, RuntimeError) as error:
            response.success = False
            response.message = str(error)
            self.get_logger().warn(f"reset_episode failed: {error}")
            return response
        response.success = True
        response.message = message
        response.episode_id = self._episode_id
        response.target = self.env.goal.target
        response.observation = conversions.float32_array(self.env.observation)
        return response

    # -- episodes -----------------------------------------------------------------------------
    def _new_episode(self, seed: int, target: int, evaluation: bool, requested: bool = True) -> str:
        """End the current episode (if it has steps) and start a new one; returns a description.

        Requested starts (start-up, reset_episode) are logged at info level, automatic ones at debug.
        """
        if target >= len(BLOCK_COLOURS) or target < -1:
            raise ValueError(f"target must be -1 or a block index 0..{len(BLOCK_COLOURS) - 1}, got {target}")
        self._finish_episode()
        if self._steps > 0:
            self._episode_id += 1
        if seed < 0:
            seed = int(self._seeds.integers(2**31))
        _, info = self.env.reset(seed=seed, options={"target": target})
        self._steps, self._return, self._evaluation, self._episode_over = 0, 0.0, evaluation, False
        self.state_topics.publish(self._sim_time, self.env)
        goal = goal_message(self._sim_time, self.params.frame_id, self._episode_id, self.env.task, self.env.goal,
                            seed)
        self.pub_goal.publish(goal)
        message = (f"episode {self._episode_id}: {self.env.task}, target {info['target']} "
                   f"({BLOCK_COLOURS[info['target']]}), seed {seed}: {goal.description}")
        if requested:
            self.get_logger().info(message)
        else:
            self.get_logger().debug(message)
        return message

    def _finish_episode(self, success: bool = False) -> None:
        """Publish the summary of the current episode, if it has steps and was not summarised yet."""
        if self._steps == 0 or self._episode_over:
            return
        self._episode_over = True
        self.pub_summary.publish(conversions.episode_summary(
            self._sim_time, self.params.frame_id, self._episode_id, self.env.task, self.env.goal.target,
            self._steps, success, self._return, self._evaluation))

    def _step(self, action: np.ndarray) -> None:
        observation = self.env.observation
        next_observation, reward, terminated, truncated, info = self.env.step(action)
        self._sim_time += self._period
        self._return += reward
        step = self._steps
        self._steps += 1
        self._counts["steps"] += 1
        self.pub_transition.publish(conversions.transition(
            self._sim_time, self.params.frame_id, self._episode_id, step, self.env.task, observation,
            info["applied_action"], next_observation, reward, terminated, truncated))
        self.state_topics.publish(self._sim_time, self.env)
        if terminated or truncated:
            self._finish_episode(success=info["success"])
            if self.params.auto_reset:
                self._new_episode(seed=-1, target=-1, evaluation=False, requested=False)

    def close(self) -> None:
        message = f"stopping after {self._counts['steps']} steps ({self._counts['rejected']} commands rejected)"
        if self.context.ok():
            self.get_logger().info(message)
        else:  # after Ctrl-C the context is already shut down and /rosout is gone
            print(f"[kuka_sim] {message}", flush=True)
        self.env.close()


def main(args: list[str] | None = None) -> int:
    """Spin until SIGINT or SIGTERM; either lets the callback running at that moment finish (a step
    is never cut halfway through its messages), then closes the node and exits 0."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stop.append(signum))
    node = None
    status = 0
    try:
        node = KukaSimNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    except ExternalShutdownException:
        pass
    except (ValueError, TypeError, RuntimeError, ParameterException) as error:
        print(f"kuka_sim: {error}", file=sys.stderr)
        status = 1
    finally:
        if node is not None:
            node.close()
        close_ros(node, status=status)
    return status


if __name__ == "__main__":
    sys.exit(main())
