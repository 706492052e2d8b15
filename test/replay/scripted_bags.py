"""Bags for the replay tests (and benchmarks/bench_replay.py), written from the scripted expert's episodes.

``write_session``: one bag per episode, laid out and described as ``demo_recorder`` writes them
(``/delta_twist_cmds``, ``/transition``, ``/episode_summary``; the recorder's metadata).
``write_recording``: one multi-episode bag on several namespaced topics, with offered QoS
profiles, as ``ros2 bag record`` writes them.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

STEP_NS = 100_000_000          # 10 Hz control
COMMAND_LEAD_NS = 5_000_000    # the command goes out 5 ms before the step it causes
START_NS = 1_700_000_000 * 10**9


def _messages(episode: dict, episode_id: int, task: str, t0: int, max_step: float = 0.03, hz: float = 10.0):
    """(time, kind, message, step) of one episode: a command before each step, then the summary (step -1)."""
    from builtin_interfaces.msg import Time
    from dac_msgs.msg import EpisodeSummary, Transition
    from geometry_msgs.msg import TwistStamped

    out = []
    length = len(episode["actions"])
    for step in range(length):
        t = t0 + (step + 1) * STEP_NS
        stamp = Time(sec=t // 10**9, nanosec=t % 10**9)
        command = TwistStamped()
        command.header.stamp, command.header.frame_id = stamp, "world"
        command.twist.linear.x, command.twist.linear.y, command.twist.linear.z = (
            float(a) * max_step * hz for a in episode["actions"][step])
        out.append((t - COMMAND_LEAD_NS, "cmd", command, step))
        last = step == length - 1
        msg = Transition(episode_id=episode_id, step=step, task=task,
                         observation=episode["observations"][step].astype(np.float32).tolist(),
                         action=episode["actions"][step].astype(np.float32).tolist(),
                         next_observation=episode["next_observations"][step].astype(np.float32).tolist(),
                         reward=float(episode["rewards"][step]),
                         terminated=bool(last and episode["terminated"]),
                         truncated=bool(last and not episode["terminated"]))
        msg.header.stamp, msg.header.frame_id = stamp, "world"   # kuka_sim's frame
        out.append((t, "transition", msg, step))
    summary = EpisodeSummary(episode_id=episode_id, task=task, target=int(episode["target"]), length=length,
                             success=bool(episode["success"]), episode_return=float(np.sum(episode["rewards"])),
                             evaluation=False)
    out.append((t0 + length * STEP_NS + 1_000_000, "summary", summary, -1))
    return out


TYPES = {"cmd": ("delta_twist_cmds", "geometry_msgs/msg/TwistStamped"),
         "transition": ("transition", "dac_msgs/msg/Transition"),
         "summary": ("episode_summary", "dac_msgs/msg/EpisodeSummary")}


def scripted_episodes(count: int, task: str = "KukaReach-v0", seed: int = 0, noise: float = 0.1) -> list[dict]:
    from dac_kuka_sim.experts import collect_demonstrations

    return collect_demonstrations(task, count, noise=noise, seed=seed)


def write_session(session: Path, episodes: list[dict], task: str = "KukaReach-v0", storage: str = "mcap") -> list[Path]:
    """One recorder-style bag per episode in ``session``; returns the bag paths."""
    from dac_kuka_sim.layout import LAYOUT_VERSION
    from rclpy.serialization import serialize_message

    from dac_ros.bags import EpisodeBagWriter

    paths = []
    for index, episode in enumerate(episodes):
        t0 = START_NS + index * 20 * 10**9
        writer = EpisodeBagWriter(session / f"episode_{index:06d}", storage=storage)
        for t, kind, msg, _ in _messages(episode, 40 + index, task, t0):
            name, msgtype = TYPES[kind]
            writer.write(f"/{name}", msgtype, t, serialize_message(msg))
        paths.append(writer.close({
            "task": task, "operator": "scripted", "episode_id": 40 + index, "observation_layout": LAYOUT_VERSION,
            "target": int(episode["target"]), "success": bool(episode["success"]),
            "length": len(episode["actions"]), "ended_by": "simulator"}))
    return paths


def qos(reliable: bool = True, transient_local: bool = False, depth: int = 10):
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    forever = QosTime(sec=9223372036, nsec=854775807)
    return Qos(history=QosHistory.KEEP_LAST, depth=depth,
               reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               durability=QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
               deadline=forever, lifespan=forever, liveliness=QosLiveliness.AUTOMATIC,
               liveliness_lease_duration=forever, avoid_ros_namespace_conventions=False)


def write_recording(path: Path, episodes: list[dict], namespace: str = "/sim0", task: str = "KukaReach-v0",
                    cut_first: int = 0, gap_steps: int = 3) -> Path:
    """A ``ros2 bag record``-style bag: every episode on ``namespace``'s topics, one after another,
    ``gap_steps`` control periods apart, plus a best-effort ``/rosout``-like ``/status`` (std_msgs/String) at
    each episode's start. ``cut_first`` drops the first episode's first steps (recording started late)."""
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer
    from std_msgs.msg import String

    from dac_ros.bags import typestore

    rows = []
    t0 = START_NS
    for index, episode in enumerate(episodes):
        rows.append((t0, "/status", "std_msgs/msg/String", serialize_message(String(data=f"episode {index}"))))
        for t, kind, msg, step in _messages(episode, index, task, t0):
            if index == 0 and 0 <= step < cut_first:
                continue
            name, msgtype = TYPES[kind]
            rows.append((t, f"{namespace}/{name}", msgtype, serialize_message(msg)))
        t0 += (len(episode["actions"]) + gap_steps) * STEP_NS
    rows.sort(key=lambda r: r[0])
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {}
        for topic, msgtype in sorted({(r[1], r[2]) for r in rows}):
            offers = [qos(reliable=topic != "/status", depth=100 if "transition" in topic else 10)]
            connections[topic] = writer.add_connection(topic, msgtype, typestore=typestore(),
                                                       offered_qos_profiles=offers)
        for t, topic, _, data in rows:
            writer.write(connections[topic], t, data)
    return path


def failed(episode: dict, length: int) -> dict:
    """The episode cut at ``length`` steps by the time limit: unsuccessful."""
    arrays = ("observations", "actions", "next_observations", "rewards")
    cut = {k: v[:length] for k, v in episode.items() if k in arrays}
    return {**episode, **cut, "terminated": False, "truncated": True, "success": False}


def bag_messages(path: Path) -> list[tuple[str, int, bytes]]:
    """(topic, time, bytes) of every message in the bag, in its order."""
    from rosbags.highlevel import AnyReader

    from dac_ros.bags import typestore

    with AnyReader([path], default_typestore=typestore()) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
