"""Writing one episode into its own rosbag2 bag: :class:`EpisodeBagWriter`.

A bag is written under ``<name>.partial`` and renamed to ``<name>`` only after
its data file and metadata.yaml are complete and on disk, so every bag without
the suffix is whole. While it is being written its writer holds a lock on the
``.partial`` folder, so :func:`dac_ros.bags.paths.remove_partial_bags` can tell
a crash's leftovers from an episode being recorded.
"""
from __future__ import annotations

import fcntl
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dac_ros.bags.qos import TopicQos
from dac_ros.bags.storage import McapStorage, Sqlite3Storage, fsync_directory, write_durably
from dac_ros.bags.types import (DATA_SUFFIX, METADATA_VERSION, PARTIAL_SUFFIX, ROS_DISTRO, STORAGES, BagError,
                                dump_yaml, typestore)


@dataclass
class _Topic:
    msgtype: str
    qos: TopicQos
    handle: int          # the storage's channel / topic id
    count: int = 0


class EpisodeBagWriter:
    """Writes one episode into its own rosbag2 bag, made visible atomically on close.

    Messages are written as serialized CDR bytes (what an rclpy ``raw=True``
    subscription delivers, or ``rclpy.serialization.serialize_message``), so
    nothing is decoded and re-encoded on the way into the bag. The bag is
    rosbag2 Jazzy's layout: ``<name>/metadata.yaml`` and ``<name>/<name>_0.mcap``
    (or ``.db3`` with its ``.sha256``), with each topic's offered QoS.
    """

    def __init__(self, path: Path | str, storage: str = "mcap"):
        if storage not in STORAGES:
            raise ValueError(f"unknown bag storage {storage!r}; choose one of {STORAGES}")
        self.path = Path(path)
        self.storage = storage
        self.partial_path = self.path.with_name(self.path.name + PARTIAL_SUFFIX)
        self.data_name = f"{self.path.name}_0{DATA_SUFFIX[storage]}"
        if self.path.exists() or self.partial_path.exists():
            raise BagError(f"{self.path}: a bag of that name already exists; refusing to overwrite it")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self.partial_path.mkdir()
        except FileExistsError:
            raise BagError(f"{self.path}: a bag of that name already exists; refusing to overwrite it") from None
        self._lock = _lock_directory(self.partial_path)
        data_path = self.partial_path / self.data_name
        try:
            self._storage = McapStorage(data_path) if storage == "mcap" else Sqlite3Storage(data_path)
        except Exception as error:  # noqa: BLE001 - say which file could not be created
            self._release()
            shutil.rmtree(self.partial_path, ignore_errors=True)
            raise BagError(f"{data_path}: cannot create the bag's data file ({error})") from None
        self._topics: dict[str, _Topic] = {}
        self._first_ns, self._last_ns = None, None
        self.message_count = 0

    def write(self, topic: str, msgtype: str, stamp_ns: int, cdr: bytes | memoryview,
              qos: TopicQos | None = None) -> None:
        """Append one serialized message on ``topic`` (of ROS type ``msgtype``, e.g. ``std_msgs/msg/Bool``).

        ``qos``: the QoS the topic was offered with, taken from its first message
        (ROS 2's default profile when not given).
        """
        entry = self._topics.get(topic)
        if entry is None:
            qos = qos or TopicQos()
            entry = self._topics[topic] = _Topic(msgtype, qos, self._storage.add_topic(topic, msgtype, qos))
        elif entry.msgtype != msgtype:
            raise BagError(f"{self.path}: topic {topic} already holds {entry.msgtype}, not {msgtype}")
        stamp_ns = int(stamp_ns)
        self._storage.write(entry.handle, stamp_ns, bytes(cdr))
        entry.count += 1
        self.message_count += 1
        self._first_ns = stamp_ns if self._first_ns is None else min(self._first_ns, stamp_ns)
        self._last_ns = stamp_ns if self._last_ns is None else max(self._last_ns, stamp_ns)

    def bag_information(self, metadata: dict[str, str]) -> dict[str, Any]:
        """The bag's ``rosbag2_bagfile_information``, as rosbag2 Jazzy writes it in metadata.yaml."""
        start = self._first_ns or 0
        span = (self._last_ns or 0) - start
        return {
            "version": METADATA_VERSION,
            "storage_identifier": self.storage,
            "duration": {"nanoseconds": span},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self.message_count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": topic, "type": t.msgtype, "serialization_format": "cdr",
                                    "offered_qos_profiles": [t.qos.as_metadata()],
                                    "type_description_hash": typestore().hash_rihs01(t.msgtype)},
                 "message_count": t.count}
                for topic, t in self._topics.items()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.data_name],
            "files": [{"path": self.data_name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": span}, "message_count": self.message_count}],
            "custom_data": metadata or None,
            "ros_distro": ROS_DISTRO,
        }

    def close(self, metadata: dict[str, object] | None = None) -> Path:
        """Store ``metadata`` as the bag's custom data, complete the bag and rename it into place."""
        information = self.bag_information({str(k): str(v) for k, v in (metadata or {}).items()})
        self._storage.close(dump_yaml(information))        # the data file keeps its own copy, as rosbag2's do
        write_durably(self.partial_path / "metadata.yaml", dump_yaml({"rosbag2_bagfile_information": information}))
        fsync_directory(self.partial_path)
        os.rename(self.partial_path, self.path)
        fsync_directory(self.path.parent)
        self._release()
        return self.path

    def discard(self) -> None:
        """Drop the episode: close the writer and delete what was written."""
        try:
            self._storage.abort()
        except Exception:  # noqa: BLE001 - the bag is being deleted anyway
            pass
        shutil.rmtree(self.partial_path, ignore_errors=True)
        self._release()

    def _release(self) -> None:
        if self._lock is not None:
            os.close(self._lock)           # closing the descriptor releases the lock
            self._lock = None


def _lock_directory(path: Path) -> int:
    fd = os.open(path, os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    return fd


def next_episode_index(session_dir: Path) -> int:
    """The first episode index not used in ``session_dir`` by a bag or a partial bag."""
    used = [-1]
    for entry in session_dir.glob("episode_*") if session_dir.is_dir() else []:
        stem = entry.name.removesuffix(PARTIAL_SUFFIX).removeprefix("episode_")
        if stem.isdigit():
            used.append(int(stem))
    return max(used) + 1
