"""Small episode bags for the bag tests: messages built with the rosbags typestore, written by EpisodeBagWriter."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from dac_kuka_sim.layout import LAYOUT_VERSION

from dac_ros.bags import EpisodeBagWriter, typestore

OBS_DIM = 5
RECORDER_METADATA = {"operator": "alice", "task": "KukaReach-v0", "observation_layout": str(LAYOUT_VERSION)}


def transition_cdr(episode_id: int, step: int, obs: np.ndarray, action: np.ndarray, nxt: np.ndarray,
                   terminated: bool, truncated: bool, task: str = "KukaReach-v0") -> bytes:
    ts = typestore()
    T = ts.types
    header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=step, nanosec=0), frame_id="world")
    msg = T["dac_msgs/msg/Transition"](
        header=header, episode_id=episode_id, step=step, task=task,
        observation=obs.astype(np.float32), action=action.astype(np.float32), next_observation=nxt.astype(np.float32),
        reward=float(terminated), terminated=terminated, truncated=truncated)
    return bytes(ts.serialize_cdr(msg, "dac_msgs/msg/Transition"))


def summary_cdr(episode_id: int, length: int, success: bool, target: int) -> bytes:
    ts = typestore()
    T = ts.types
    header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="")
    msg = T["dac_msgs/msg/EpisodeSummary"](header=header, episode_id=episode_id, task="KukaReach-v0", target=target,
                                           length=length, success=success, episode_return=float(success),
                                           evaluation=False)
    return bytes(ts.serialize_cdr(msg, "dac_msgs/msg/EpisodeSummary"))


def recorder_metadata(episode_id: int, length: int, success: bool, target: int = 1) -> dict:
    """What demo_recorder stores for an episode, as the bag tests' recorder bags carry it."""
    return {**RECORDER_METADATA, "episode_id": episode_id, "length": length, "success": success, "target": target}


def write_episode(path: Path, episode_id: int, length: int, terminated: bool, storage: str = "mcap",
                  rng: np.random.Generator | None = None, target: int = 1, with_summary: bool = True,
                  metadata: dict | None = None, steps: list[int] | None = None, nan_at: int | None = None,
                  summary_length: int | None = None):
    """One episode of ``length`` steps into the bag at ``path``; returns (observations, actions).

    ``steps`` overrides the step numbers written (for gaps and repeats); ``nan_at`` puts a NaN into the
    observation of that step; ``summary_length`` overrides the EpisodeSummary's length.
    """
    rng = rng or np.random.default_rng(episode_id)
    obs = rng.normal(size=(length + 1, OBS_DIM)).astype(np.float32)
    actions = rng.uniform(-1, 1, size=(length, 3)).astype(np.float32)
    if nan_at is not None:
        obs[nan_at, 0] = np.nan
    writer = EpisodeBagWriter(path, storage=storage)
    for t, step in enumerate(steps if steps is not None else range(length)):
        last = t == length - 1
        writer.write("/sim/transition", "dac_msgs/msg/Transition", (t + 1) * 100_000_000,
                     transition_cdr(episode_id, step, obs[t], actions[t], obs[t + 1], last and terminated,
                                    last and not terminated))
    if with_summary:
        writer.write("/sim/episode_summary", "dac_msgs/msg/EpisodeSummary", (length + 1) * 100_000_000,
                     summary_cdr(episode_id, length if summary_length is None else summary_length, terminated, target))
    writer.close(RECORDER_METADATA if metadata is None else metadata)
    return obs, actions


def plain_rosbags_bag(path: Path) -> Path:
    """A bag written with rosbags' own Writer (no checksums), holding only standard messages."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    Bool = ts.types["std_msgs/msg/Bool"]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/clutch", "std_msgs/msg/Bool", typestore=ts)
        for i in range(4):
            writer.write(conn, i, ts.serialize_cdr(Bool(data=bool(i % 2)), "std_msgs/msg/Bool"))
    return path


def data_file(bag: Path) -> Path:
    """The one data file of a bag written by EpisodeBagWriter."""
    [file] = [p for p in bag.iterdir() if p.suffix in (".mcap", ".db3")]
    return file
