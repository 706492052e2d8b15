"""``demo_recorder``: teleop pose stream -> displacement commands -> one rosbag2 bag per episode.

Run: ``ros2 run dac_ros demo_recorder --ros-args -p operator:=alice`` (here: ``ros2run``).

Subscribes (names are parameters, and remappable):
    ``pose_topic``   geometry_msgs/PoseStamped  the 6-DOF controller pose (30-120 Hz)
    ``clutch_topic`` std_msgs/Bool              deadman: motion counts only while True
                                                (reliable, depth 100: no press is lost)
    ``transition``   dac_msgs/Transition        every simulator step
    ``episode_summary`` dac_msgs/EpisodeSummary the simulator's episode ends
Publishes:
    ``delta_twist_cmds`` geometry_msgs/TwistStamped at ``control_rate``: the
        displacement since the previous tick, as a velocity (displacement /
        control period, MoveIt Servo's delta-twist convention); zero while the
        clutch is released or the stream is stale (the watchdog publishes a zero
        at once when the stream stops, within ``stale_timeout`` + 10 ms). With
        ``onset_command``, a motion that starts from rest is sent at once and the
        ticks are counted from then.
Calls: ``reset_episode`` (dac_msgs/srv/ResetEpisode) to start each episode.
Serves (std_srvs/Trigger): ``~/start_episode``, ``~/stop_episode`` (keep it, as
    a cut episode), ``~/discard_episode`` (delete it).

What goes into which bag, and when an episode is aborted instead of saved, is
dac_ros.recording's (a ROS-free state machine this node feeds); the pose-to-command
mapping is dac_ros.teleop's. Each episode goes into its own bag
``<output_dir>/<session>/episode_NNNNNN``, written under a ``.partial`` name and
renamed when closed, so ``kill -9`` loses at most the episode in progress; SIGINT
and SIGTERM discard the episode in progress and exit 0. Every parameter is
read-only and checked at start-up.
"""
from __future__ import annotations

import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from rclpy.node import Node
from rclpy.qos import QoSProfile, QoSReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message

from dac_kuka_sim.layout import LAYOUT_VERSION

from dac_ros.bags import EpisodeBagWriter, TopicQos, next_episode_index
from dac_ros.liveness import LivenessConfig, PeerGone
from dac_ros.node_runner import KeyedThrottle, finish, run_node
from dac_ros.recording import EpisodeRecording, Log, RecorderSettings, RequestReset
from dac_ros.ros_params import dataclass_from_params, dataclass_params, declare_all
from dac_ros.teleop import TeleopConfig, TeleopMapper, TickStatus
from dac_ros.transitions import TransitionRules

PARAMS = (dataclass_params("", RecorderSettings()) + dataclass_params("", TeleopConfig())
          + dataclass_params("", LivenessConfig()) + dataclass_params("", TransitionRules()))

RELIABLE = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
CLUTCH_QOS = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE)
POSE_QOS = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.BEST_EFFORT)
TRANSITIONS_QOS = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE)
WATCHDOG_PERIOD_S = 0.01
HOUSEKEEPING_PERIOD_S = 0.1
WARN_EVERY_S = 2.0


def stamp_seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


class TeleopCommands:
    """The recorder's teleop half: the controller pose and clutch in, one displacement command per control
    tick out (dac_ros.teleop's mapping), and the watchdog that stops the arm the moment the stream goes
    stale. Every message it takes or sends goes to ``recorder.rec.record`` (into the bag while an episode
    records)."""

    def __init__(self, recorder: "DemoRecorder", config: TeleopConfig, settings: RecorderSettings):
        from geometry_msgs.msg import PoseStamped, TwistStamped
        from std_msgs.msg import Bool

        self.node, self.rec, self.topics = recorder, recorder.rec, recorder.topics
        self.mapper = TeleopMapper(config)
        self.period, self.onset_command = 1.0 / settings.control_rate, settings.onset_command
        self.last_command_nonzero = False
        self._twist = TwistStamped
        self.pub = recorder.create_publisher(TwistStamped, "delta_twist_cmds", RELIABLE)
        # Best effort matches both reliable and best-effort device publishers; the depth
        # absorbs bursts of a 120 Hz stream while a bag write or a reset is under way.
        recorder.create_subscription(PoseStamped, settings.pose_topic, self.on_pose, POSE_QOS, raw=True)
        recorder.create_subscription(Bool, settings.clutch_topic, self.on_clutch, CLUTCH_QOS, raw=True)
        self.ticks = recorder.create_timer(self.period, self.on_tick)
        recorder.create_timer(WATCHDOG_PERIOD_S, self.on_watchdog)

    def rejections(self) -> dict[str, int]:
        """The poses refused so far, by reason (into each bag's metadata)."""
        return {r.name.lower(): n for r, n in self.mapper.rejected.items()}

    def on_pose(self, data: bytes) -> None:
        msg = self.node.decode(data, "PoseStamped", "pose")
        if msg is None:
            return
        now = time.monotonic()
        stamp = stamp_seconds(msg.header.stamp) or time.time()  # an unstamped device: use arrival time
        p, q = msg.pose.position, msg.pose.orientation
        reason = self.mapper.add_pose(stamp, np.array([p.x, p.y, p.z]), np.array([q.x, q.y, q.z, q.w]),
                                      received_at=now, frame=msg.header.frame_id)
        if reason is not None:
            self.node.log("warning", f"reject-pose-{reason.name}", f"rejected a controller pose: {reason.value}")
            return
        self.rec.record(self.topics["pose"], "geometry_msgs/msg/PoseStamped", data)
        if self.onset_command and not self.last_command_nonzero and self.mapper.moved(now):
            self.ticks.reset()   # a motion starts: its first command leaves now, the next a period later
            self.on_tick()

    def on_clutch(self, data: bytes) -> None:
        msg = self.node.decode(data, "Bool", "clutch")
        if msg is None:
            return
        self.mapper.set_clutch(bool(msg.data))
        self.rec.record(self.topics["clutch"], "std_msgs/msg/Bool", data)

    def on_tick(self) -> None:
        displacement, status = self.mapper.tick(time.monotonic())
        if status is TickStatus.STALE:
            self.node.log("warning", "stale", "controller pose stream stale: sending zero displacement")
        self.publish(displacement)

    def on_watchdog(self) -> None:
        # Between ticks: the moment the stream goes stale, stop the arm.
        if self.last_command_nonzero and self.mapper.is_stale(time.monotonic()):
            self.publish(np.zeros(3))

    def publish(self, displacement: np.ndarray) -> None:
        msg = self._twist()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.header.frame_id = "world"
        velocity = displacement / self.period
        msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = (float(v) for v in velocity)
        self.pub.publish(msg)
        self.last_command_nonzero = bool(np.any(displacement != 0.0))
        self.rec.record(self.topics["cmd"], "geometry_msgs/msg/TwistStamped", serialize_message(msg))


class DemoRecorder(Node):
    """Maps teleop input to commands and records each episode into its own bag."""

    def __init__(self) -> None:
        super().__init__("demo_recorder")
        from dac_msgs.msg import EpisodeSummary, Transition
        from dac_msgs.srv import ResetEpisode
        from geometry_msgs.msg import PoseStamped
        from std_msgs.msg import Bool
        from std_srvs.srv import Trigger

        self._types = dict(Transition=Transition, EpisodeSummary=EpisodeSummary, PoseStamped=PoseStamped,
                           Bool=Bool, ResetEpisode=ResetEpisode)
        values = declare_all(self, PARAMS)
        s = self.s = dataclass_from_params(RecorderSettings(), "", values)
        session = s.session or datetime.now(timezone.utc).strftime("demos_%Y%m%d_%H%M%S")
        session_dir = Path(s.output_dir).expanduser() / session
        session_dir.mkdir(parents=True, exist_ok=True)
        self.log = KeyedThrottle(self.get_logger(), WARN_EVERY_S)

        # Fully resolved (namespace and remapping applied): the names the bag records under.
        self.topics = {key: self.resolve_topic_name(name) for key, name in (
            ("pose", s.pose_topic), ("clutch", s.clutch_topic), ("cmd", "delta_twist_cmds"),
            ("transition", "transition"), ("summary", "episode_summary"))}
        self.rec = EpisodeRecording(
            session_dir, s, dataclass_from_params(LivenessConfig(), "", values),
            open_writer=lambda path: EpisodeBagWriter(path, storage=s.storage), topics=self.topics,
            pose_rejections=lambda: self.teleop.rejections(),
            layout_version=LAYOUT_VERSION, first_index=next_episode_index(session_dir), offered_qos=self.offered_qos,
            rules=dataclass_from_params(TransitionRules(), "", values))
        self.teleop = TeleopCommands(self, dataclass_from_params(TeleopConfig(), "", values), s)
        self.create_subscription(Transition, "transition", self.on_transition, TRANSITIONS_QOS, raw=True)
        self.create_subscription(EpisodeSummary, "episode_summary", self.on_summary, RELIABLE, raw=True)
        self.reset_client = self.create_client(ResetEpisode, "reset_episode")
        self.reset_future = None
        self.create_service(Trigger, "~/start_episode", self.srv_start)
        self.create_service(Trigger, "~/stop_episode", self.srv_stop)
        self.create_service(Trigger, "~/discard_episode", self.srv_discard)
        self.create_timer(HOUSEKEEPING_PERIOD_S, self.on_housekeeping)
        self.get_logger().info(
            f"recording into {session_dir} ({s.storage}), operator {s.operator!r}; "
            f"teleop from {self.topics['pose']} + {self.topics['clutch']}")

    def offered_qos(self, topic: str):
        """The QoS ``topic``'s publisher offers (this node's own for the commands), as the bag stores it."""
        if topic == self.topics["cmd"]:
            return TopicQos.from_profile(RELIABLE)
        publishers = [p for p in self.get_publishers_info_by_topic(topic) if p.node_name != self.get_name()]
        return TopicQos.from_profile(publishers[0].qos_profile) if publishers else None

    # ------------------------------------------------------------------ what arrives

    def decode(self, data: bytes, type_name: str, topic_key: str):
        """The message in ``data``, or None for bytes that are none of ``type_name`` (counted, logged)."""
        try:
            return deserialize_message(data, self._types[type_name])
        except Exception as error:  # rclpy's RMWError: the bytes are no CDR of this type
            self.carry_out(self.rec.on_undecodable(topic_key, str(error).splitlines()[0]))
            return None

    def on_transition(self, data: bytes) -> None:
        m = self.decode(data, "Transition", "transition")
        if m is None:
            return
        self.carry_out(self.rec.on_transition(time.monotonic(), data, int(m.episode_id), int(m.step), m.observation,
                                              m.action, m.next_observation, bool(m.terminated), bool(m.truncated),
                                              float(m.reward), frame=m.header.frame_id))

    def on_summary(self, data: bytes) -> None:
        m = self.decode(data, "EpisodeSummary", "summary")
        if m is None:
            return
        self.carry_out(self.rec.on_summary(time.monotonic(), data, int(m.episode_id), bool(m.success),
                                           int(m.target), int(m.length), float(m.episode_return)))

    def on_housekeeping(self) -> None:
        try:
            self.carry_out(self.rec.tick(time.monotonic(), self.reset_client.service_is_ready()))
        except PeerGone as gone:
            self.get_logger().error(f"{gone}; stopping")
            finish(self, 1)
            return
        if self.rec.episode is None and not self.reset_client.service_is_ready():
            self.get_logger().info("waiting for the simulator's reset_episode service", throttle_duration_sec=5.0)

    def carry_out(self, outputs) -> None:
        for out in outputs:
            if isinstance(out, RequestReset):
                if self.reset_future is not None and not self.reset_future.done():
                    self.reset_client.remove_pending_request(self.reset_future)
                request = self._types["ResetEpisode"].Request(task=out.task, target=-1, seed=out.seed,
                                                              evaluation=False)
                self.reset_future = self.reset_client.call_async(request)
                self.reset_future.add_done_callback(self.on_reset_done)
            elif isinstance(out, Log):
                self.log(out.level, out.key, out.text, out.throttle)
        if self.rec.done() and self.s.exit_when_done:
            self.get_logger().info(f"recorded {self.rec.completed} episodes ({self.rec.successful} successful) "
                                   f"into {self.rec.session_dir}")
            finish(self, 0)

    def on_reset_done(self, future) -> None:
        if future is not self.reset_future:
            return  # an answer to a request given up on
        response = future.result()
        self.carry_out(self.rec.on_reset_answer(
            time.monotonic(), bool(response and response.success), int(response.episode_id) if response else 0,
            int(response.target) if response else -1, response.observation if response else [],
            getattr(response, "message", "no response")))

    # ------------------------------------------------------------------ services

    def srv_start(self, request, response):
        ok, message, outputs = self.rec.start(time.monotonic(), self.reset_client.service_is_ready())
        self.carry_out(outputs)
        response.success, response.message = ok, message
        return response

    def srv_stop(self, request, response):
        def summary(episode_id: int, target: int, length: int) -> bytes:
            msg = self._types["EpisodeSummary"](episode_id=episode_id, task=self.s.task, target=target, length=length,
                                                success=False, episode_return=0.0, evaluation=False)
            msg.header.stamp = self.get_clock().now().to_msg()
            return serialize_message(msg)

        ok, message, outputs = self.rec.stop(time.monotonic(), summary)
        self.carry_out(outputs)
        response.success, response.message = ok, message
        return response

    def srv_discard(self, request, response):
        response.success, response.message = self.rec.discard()
        if response.success:
            self.get_logger().info(response.message)
        return response

    def close(self) -> None:
        """On shutdown the episode in progress is incomplete: it is discarded, never half-saved."""
        message = self.rec.close()
        if message:
            print(f"[demo_recorder] shutting down: {message}", flush=True)


def main(args: list[str] | None = None) -> None:
    run_node(DemoRecorder, args, on_exit=DemoRecorder.close, program="demo_recorder")


if __name__ == "__main__":
    main()
