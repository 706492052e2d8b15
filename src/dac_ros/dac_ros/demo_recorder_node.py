"""``demo_recorder``: teleop pose stream -> displacement commands -> one rosbag2 bag per episode.

Run: ``ros2 run dac_ros demo_recorder --ros-args -p operator:=alice`` (here: ``ros2run``).

Subscribes (names are parameters, and remappable):
    ``pose_topic``   geometry_msgs/PoseStamped  the 6-DOF controller pose (30-120 Hz)
    ``clutch_topic`` std_msgs/Bool              deadman: motion counts only while True
    ``transition``   dac_msgs/Transition        every simulator step (recorded as is)
    ``episode_summary`` dac_msgs/EpisodeSummary the simulator's episode ends
Publishes:
    ``delta_twist_cmds`` geometry_msgs/TwistStamped at ``control_rate``: the
        displacement since the previous tick, as a velocity (displacement /
        control period, MoveIt Servo's delta-twist convention); zero while the
        clutch is released or the stream is stale (the watchdog publishes a zero
        at once when the stream stops, within ``stale_timeout`` + 10 ms).
Calls: ``reset_episode`` (dac_msgs/srv/ResetEpisode) to start each episode.
Serves (std_srvs/Trigger): ``~/start_episode``, ``~/stop_episode`` (keep it, as
    a cut episode), ``~/discard_episode`` (delete it).

Each episode goes into its own bag ``<output_dir>/<session>/episode_NNNNNN``
(mcap by default), written under a ``.partial`` name and renamed when closed, so
``kill -9`` loses at most the episode in progress. Recorded topics: the
transitions, the episode summary, the accepted controller poses, the clutch,
and the commands sent. Rejected samples (see dac_ros.teleop) are never recorded
or sent; their counts go into the bag's metadata with the task, target, success,
length and operator.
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

from dac_ros.bags import EpisodeBagWriter, next_episode_index, safe_name
from dac_ros.node_runner import run_node
from dac_ros.ros_params import Param, declare_all
from dac_ros.teleop import TeleopConfig, TeleopMapper, TickStatus

PARAMS = [
    Param("pose_topic", "controller_pose", "Controller pose topic (geometry_msgs/PoseStamped)."),
    Param("clutch_topic", "controller_clutch", "Clutch topic (std_msgs/Bool); motion counts only while true."),
    Param("control_rate", 10.0, "Command rate in Hz; set it to the simulator's control rate."),
    Param("scale", 1.0, "Robot metres per controller metre."),
    Param("device_to_robot_rpy", [0.0, 0.0, 0.0],
          "Rotation from the controller's tracking frame to the robot base frame: roll, pitch, yaw (rad)."),
    Param("max_step", 0.03, "Largest displacement per control tick (m); longer ones are clipped in norm."),
    Param("deadband", 0.0005, "Per-tick displacements shorter than this (m) are sent as zero (jitter filter)."),
    Param("smoothing_tau", 0.02, "Time constant (s) of the low-pass filter on the controller position; 0 = off."),
    Param("tracking_loss_jump", 0.15, "A jump between consecutive samples longer than this (m) is tracking loss."),
    Param("stale_timeout", 0.06, "No accepted pose for this long (s) means the stream stopped: zero displacement."),
    Param("quaternion_tolerance", 0.05, "Poses whose quaternion norm is off 1 by more than this are rejected."),
    Param("output_dir", "demos", "Directory holding recording sessions."),
    Param("session", "", "Session name (a folder of episode bags); empty = demos_<UTC date-time>. "
          "An existing session is continued, never overwritten."),
    Param("storage", "mcap", "Bag storage: mcap or sqlite3."),
    Param("operator", "anonymous", "Name of the person demonstrating, stored in each episode's metadata."),
    Param("task", "", "Task for the simulator's ResetEpisode (empty = the simulator's current task)."),
    Param("num_episodes", 0, "Stop recording after this many completed episodes (0 = no limit)."),
    Param("auto_start", True, "Start an episode as soon as the simulator is up, and the next after each end."),
    Param("exit_when_done", False, "Shut the node down once num_episodes episodes are recorded."),
    Param("reset_seed", -1, "Seed of the first episode's ResetEpisode (-1 = the simulator's own stream); "
          "episode k uses reset_seed + k."),
]

RELIABLE = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
POSE_QOS = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.BEST_EFFORT)
TRANSITIONS_QOS = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE)
WATCHDOG_PERIOD_S = 0.01
RESET_TIMEOUT_S = 5.0


def stamp_seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


class DemoRecorder(Node):
    """Maps teleop input to commands and records each episode into its own bag."""

    def __init__(self) -> None:
        super().__init__("demo_recorder")
        from dac_msgs.msg import EpisodeSummary, Transition
        from dac_msgs.srv import ResetEpisode
        from geometry_msgs.msg import PoseStamped, TwistStamped
        from std_msgs.msg import Bool
        from std_srvs.srv import Trigger

        self._types = dict(Transition=Transition, EpisodeSummary=EpisodeSummary, PoseStamped=PoseStamped,
                           TwistStamped=TwistStamped, Bool=Bool, ResetEpisode=ResetEpisode)
        p = self.p = declare_all(self, PARAMS)
        if p["storage"] not in ("mcap", "sqlite3"):
            raise ValueError(f"parameter storage must be mcap or sqlite3, not {p['storage']!r}")
        if not p["control_rate"] > 0:
            raise ValueError(f"parameter control_rate must be > 0, not {p['control_rate']}")
        self.mapper = TeleopMapper(TeleopConfig(
            scale=p["scale"], device_to_robot_rpy=tuple(p["device_to_robot_rpy"]), max_step=p["max_step"],
            deadband=p["deadband"], smoothing_tau=p["smoothing_tau"], tracking_loss_jump=p["tracking_loss_jump"],
            stale_timeout=p["stale_timeout"], quaternion_tolerance=p["quaternion_tolerance"]))
        session = p["session"] or datetime.now(timezone.utc).strftime("demos_%Y%m%d_%H%M%S")
        self.session_dir = Path(p["output_dir"]).expanduser() / safe_name(session, "session name")
        self.session_dir.mkdir(parents=True, exist_ok=True)
        self.period = 1.0 / p["control_rate"]

        # Episode state.
        self.writer: EpisodeBagWriter | None = None
        self.episode_id: int | None = None
        self.episode_index = next_episode_index(self.session_dir)
        self.episode_started_wall = 0.0
        self.episode_length = 0
        self.episode_target = -1
        self.ending: dict | None = None      # set when the last transition arrived, waiting for the summary
        self.completed = 0
        self.reset_pending = False
        self.reset_sent_at = 0.0
        self.reset_future = None
        self.held_transitions: list[bytes] = []  # arrived while a reset was pending
        self.rejected_at_start = dict(self.mapper.rejected)
        self.last_command_nonzero = False

        # Fully resolved (namespace and remapping applied): the names the bag records under.
        self.topics = {key: self.resolve_topic_name(name) for key, name in (
            ("pose", p["pose_topic"]), ("clutch", p["clutch_topic"]), ("cmd", "delta_twist_cmds"),
            ("transition", "transition"), ("summary", "episode_summary"))}
        self.cmd_pub = self.create_publisher(TwistStamped, "delta_twist_cmds", RELIABLE)
        # Best effort matches both reliable and best-effort device publishers; the depth
        # absorbs bursts of a 120 Hz stream while a bag write or a reset is under way.
        self.create_subscription(PoseStamped, p["pose_topic"], self.on_pose, POSE_QOS, raw=True)
        self.create_subscription(Bool, p["clutch_topic"], self.on_clutch, RELIABLE, raw=True)
        self.create_subscription(Transition, "transition", self.on_transition, TRANSITIONS_QOS, raw=True)
        self.create_subscription(EpisodeSummary, "episode_summary", self.on_summary, RELIABLE, raw=True)
        self.reset_client = self.create_client(ResetEpisode, "reset_episode")
        self.create_service(Trigger, "~/start_episode", self.srv_start)
        self.create_service(Trigger, "~/stop_episode", self.srv_stop)
        self.create_service(Trigger, "~/discard_episode", self.srv_discard)
        self.create_timer(self.period, self.on_tick)
        self.create_timer(WATCHDOG_PERIOD_S, self.on_watchdog)
        self.create_timer(0.2, self.on_housekeeping)
        self.get_logger().info(
            f"recording into {self.session_dir} ({p['storage']}), operator {p['operator']!r}; "
            f"teleop from {self.topics['pose']} + {self.topics['clutch']}")

    # ------------------------------------------------------------------ teleop input

    def on_pose(self, data: bytes) -> None:
        msg = deserialize_message(data, self._types["PoseStamped"])
        now = time.monotonic()
        stamp = stamp_seconds(msg.header.stamp) or time.time()  # an unstamped device: use arrival time
        position = np.array([msg.pose.position.x, msg.pose.position.y, msg.pose.position.z])
        quaternion = np.array([msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z,
                               msg.pose.orientation.w])
        reason = self.mapper.add_pose(stamp, position, quaternion, received_at=now)
        if reason is not None:
            self.get_logger().warning(f"rejected a controller pose: {reason.value}", throttle_duration_sec=1.0)
            return
        self._record(self.topics["pose"], "geometry_msgs/msg/PoseStamped", data)

    def on_clutch(self, data: bytes) -> None:
        msg = deserialize_message(data, self._types["Bool"])
        self.mapper.set_clutch(bool(msg.data))
        self._record(self.topics["clutch"], "std_msgs/msg/Bool", data)

    def on_tick(self) -> None:
        displacement, status = self.mapper.tick(time.monotonic())
        if status is TickStatus.STALE:
            self.get_logger().warning("controller pose stream stale: sending zero displacement",
                                      throttle_duration_sec=2.0)
        self.publish_command(displacement)

    def on_watchdog(self) -> None:
        # Between ticks: the moment the stream goes stale, stop the arm.
        if self.last_command_nonzero and self.mapper.is_stale(time.monotonic()):
            self.publish_command(np.zeros(3))

    def publish_command(self, displacement: np.ndarray) -> None:
        msg = self._types["TwistStamped"]()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = "world"
        velocity = displacement / self.period
        msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = (float(v) for v in velocity)
        self.cmd_pub.publish(msg)
        self.last_command_nonzero = bool(np.any(displacement != 0.0))
        self._record(self.topics["cmd"], "geometry_msgs/msg/TwistStamped",
                     serialize_message(msg))

    # ------------------------------------------------------------------ simulator output

    def on_transition(self, data: bytes) -> None:
        if self.reset_pending:
            # The new episode's first steps can overtake the reset's response: hold them.
            self.held_transitions.append(data)
            return
        if self.writer is None or self.ending is not None:
            return
        msg = deserialize_message(data, self._types["Transition"])
        if self.episode_id is None or msg.episode_id != self.episode_id:
            return  # a step of an earlier episode still in flight
        self._record(self.topics["transition"], "dac_msgs/msg/Transition", data)
        self.episode_length = int(msg.step) + 1
        if msg.terminated or msg.truncated:
            self.ending = {"deadline": time.monotonic() + 1.0, "success": bool(msg.terminated),
                           "ended_by": "terminated" if msg.terminated else "truncated"}

    def on_summary(self, data: bytes) -> None:
        if self.writer is None:
            return
        msg = deserialize_message(data, self._types["EpisodeSummary"])
        if msg.episode_id != self.episode_id:
            return
        self._record(self.topics["summary"], "dac_msgs/msg/EpisodeSummary", data, force=True)
        if self.ending is not None:
            self.ending.update(success=bool(msg.success), target=int(msg.target), length=int(msg.length))
            self.finish_episode()

    def on_housekeeping(self) -> None:
        if self.reset_pending and time.monotonic() - self.reset_sent_at > RESET_TIMEOUT_S:
            # A response lost (e.g. to a discovery race) must not stall recording: ask again.
            self.get_logger().warning(f"no answer from reset_episode within {RESET_TIMEOUT_S:g} s; retrying")
            self.reset_client.remove_pending_request(self.reset_future)
            self.reset_pending, self.held_transitions = False, []
        if self.ending is not None and time.monotonic() > self.ending["deadline"]:
            self.get_logger().warning("no EpisodeSummary for the finished episode; closing it without one")
            self.finish_episode()
        if self.writer is None and not self.reset_pending and self.p["auto_start"] and not self.done():
            self.start_episode()

    # ------------------------------------------------------------------ episodes

    def done(self) -> bool:
        return self.p["num_episodes"] > 0 and self.completed >= self.p["num_episodes"]

    def start_episode(self) -> tuple[bool, str]:
        if self.writer is not None:
            return False, "an episode is already being recorded"
        if self.reset_pending:
            return False, "a reset is already under way"
        if not self.reset_client.service_is_ready():
            self.get_logger().info("waiting for the simulator's reset_episode service",
                                   throttle_duration_sec=5.0)
            return False, "the simulator's reset_episode service is not available"
        request = self._types["ResetEpisode"].Request(task=self.p["task"], target=-1, evaluation=False)
        request.seed = -1 if self.p["reset_seed"] < 0 else self.p["reset_seed"] + self.episode_index
        self.reset_pending = True
        self.reset_sent_at = time.monotonic()
        self.reset_future = self.reset_client.call_async(request)
        self.reset_future.add_done_callback(self.on_reset_done)
        return True, "resetting the simulator"

    def on_reset_done(self, future) -> None:
        self.reset_pending = False
        held, self.held_transitions = self.held_transitions, []
        response = future.result()
        if response is None or not response.success:
            self.get_logger().error(f"reset_episode failed: {getattr(response, 'message', 'no response')}")
            return
        name = f"episode_{self.episode_index:06d}"
        self.writer = EpisodeBagWriter(self.session_dir / name, storage=self.p["storage"])
        self.episode_id = int(response.episode_id)
        self.episode_target = int(response.target)
        self.episode_length = 0
        self.episode_started_wall = time.time()
        self.ending = None
        self.rejected_at_start = dict(self.mapper.rejected)
        self.get_logger().info(f"recording {name}: simulator episode {self.episode_id}, target {self.episode_target}")
        for data in held:
            self.on_transition(data)

    def finish_episode(self, ended_by: str | None = None) -> None:
        """Close the current episode's bag with its metadata."""
        assert self.writer is not None
        ending = self.ending or {"success": False}
        rejected = {r.name.lower(): self.mapper.rejected[r] - self.rejected_at_start[r] for r in self.mapper.rejected}
        metadata = {
            "task": self.p["task"], "operator": self.p["operator"], "episode_id": self.episode_id,
            "observation_layout": LAYOUT_VERSION,
            "target": ending.get("target", self.episode_target), "success": ending.get("success", False),
            "length": ending.get("length", self.episode_length),
            "ended_by": ended_by or ending.get("ended_by", "unknown"),
            "started_at_utc": datetime.fromtimestamp(self.episode_started_wall, timezone.utc).isoformat(),
            "duration_s": f"{time.time() - self.episode_started_wall:.3f}",
            **{f"rejected_{k}": v for k, v in rejected.items()},
        }
        path = self.writer.close(metadata)
        self.get_logger().info(f"saved {path.name}: {metadata['length']} steps, success={metadata['success']}")
        self.writer, self.ending, self.episode_id = None, None, None
        self.episode_index += 1
        self.completed += 1
        if self.done():
            self.get_logger().info(f"recorded {self.completed} episodes into {self.session_dir}")
            if self.p["exit_when_done"]:
                raise SystemExit(0)

    def _record(self, topic: str, msgtype: str, data: bytes, force: bool = False) -> None:
        """Write to the current episode's bag; after its last step only ``force`` writes (the summary)."""
        if self.writer is not None and (self.ending is None or force):
            self.writer.write(topic, msgtype, time.time_ns(), data)

    # ------------------------------------------------------------------ services

    def srv_start(self, request, response):
        response.success, response.message = self.start_episode()
        return response

    def srv_stop(self, request, response):
        if self.writer is None:
            response.success, response.message = False, "no episode is being recorded"
            return response
        # The bag gets a summary of its own, so readers know the episode ended (cut, not terminal).
        summary = self._types["EpisodeSummary"](episode_id=self.episode_id, task=self.p["task"],
                                                target=self.episode_target, length=self.episode_length,
                                                success=False, episode_return=0.0, evaluation=False)
        summary.header.stamp = self.get_clock().now().to_msg()
        self.ending = {"success": False, "ended_by": "operator"}
        self._record(self.topics["summary"], "dac_msgs/msg/EpisodeSummary",
                     serialize_message(summary), force=True)
        name = self.writer.path.name
        self.finish_episode(ended_by="operator")
        response.success, response.message = True, f"kept {name} as a cut episode"
        return response

    def srv_discard(self, request, response):
        if self.writer is None:
            response.success, response.message = False, "no episode is being recorded"
            return response
        name = self.writer.path.name
        self.writer.discard()
        self.writer, self.ending, self.episode_id = None, None, None
        response.success, response.message = True, f"discarded {name}"
        self.get_logger().info(response.message)
        return response

    def close(self) -> None:
        """On shutdown the episode in progress is incomplete: it is discarded, never half-saved."""
        if self.writer is not None:
            self.get_logger().info(f"shutting down: discarding the unfinished {self.writer.path.name}")
            self.writer.discard()
            self.writer = None


def main(args: list[str] | None = None) -> None:
    run_node(DemoRecorder, args, on_exit=DemoRecorder.close)

if __name__ == "__main__":
    main()
