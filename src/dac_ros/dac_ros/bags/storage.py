"""The data files of a rosbag2 bag, one class per storage: mcap (the ``mcap`` library) and sqlite3.

Both take serialized CDR messages and store them as rosbag2 Jazzy's storage
plugins do: schemas as ``ros2msg`` text, messages as ``cdr``, each topic's
offered QoS and type hash, and a copy of the bag information (``metadata.yaml``'s
content) inside the file. Both leave something to check the file against:

* mcap: the ``mcap`` library's writer with every CRC the format has turned on
  (each chunk's, the data section's, the summary's), so that any MCAP reader
  (the ``mcap`` library, Foxglove, ``mcap doctor``) can check the file too.
  Chunks are zstd-compressed (the default of the ``mcap`` library and of
  libmcap's writer; bags come out about 40% smaller than uncompressed, and
  ``zstandard`` is a requirement of ``mcap`` in any case).
* sqlite3: SQLite stores no checksum, so the file's SHA-256 goes next to it,
  ``<data file>.sha256``, in ``sha256sum`` format.
"""
from __future__ import annotations

import hashlib
import os
import sqlite3
from pathlib import Path

from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from dac_ros.bags.qos import TopicQos
from dac_ros.bags.types import DIGEST_SUFFIX, METADATA_VERSION, ROS_DISTRO, SQLITE_SCHEMA_VERSION, dump_yaml, typestore

MCAP_CHUNK_SIZE = 1 << 20     # bytes of records per chunk before it is compressed and written


def _qos_text(qos: TopicQos) -> str:
    return dump_yaml([qos.as_metadata()]).strip()


class McapStorage:
    """A rosbag2 mcap data file (profile ``ros2``), with chunk, data-section and summary CRCs."""

    def __init__(self, path: Path):
        self._file = path.open("xb")
        self._mcap = Writer(self._file, chunk_size=MCAP_CHUNK_SIZE, compression=CompressionType.ZSTD,
                            enable_crcs=True, enable_data_crcs=True)
        self._mcap.start(profile="ros2", library=f"dac_ros ({LIBRARY_IDENTIFIER})")
        self._schemas: dict[str, int] = {}
        self._sequence: dict[int, int] = {}

    def add_topic(self, topic: str, msgtype: str, qos: TopicQos) -> int:
        store = typestore()
        if msgtype not in self._schemas:
            msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
            self._schemas[msgtype] = self._mcap.register_schema(msgtype, "ros2msg", msgdef.encode())
        channel = self._mcap.register_channel(topic, "cdr", self._schemas[msgtype], {
            "offered_qos_profiles": _qos_text(qos), "topic_type_hash": store.hash_rihs01(msgtype)})
        self._sequence[channel] = 0
        return channel

    def write(self, handle: int, stamp_ns: int, data: bytes) -> None:
        sequence = self._sequence[handle]
        self._sequence[handle] = (sequence + 1) & 0xFFFFFFFF
        self._mcap.add_message(handle, log_time=stamp_ns, data=data, publish_time=stamp_ns, sequence=sequence)

    def close(self, serialized_metadata: str) -> None:
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": serialized_metadata})
        self._mcap.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()

    def abort(self) -> None:
        self._file.close()



class Sqlite3Storage:
    """A rosbag2 sqlite3 data file (rosbag2 Jazzy's schema, version 4), one transaction per bag."""

    SCHEMA = """
        CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
        CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL, metadata TEXT NOT NULL);
        CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
                            serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL,
                            type_description_hash TEXT NOT NULL);
        CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL, encoding TEXT NOT NULL,
                                         encoded_message_definition TEXT NOT NULL,
                                         type_description_hash TEXT NOT NULL);
        CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp INTEGER NOT NULL,
                              data BLOB NOT NULL);
        CREATE INDEX timestamp_idx ON messages (timestamp ASC);
    """

    def __init__(self, path: Path):
        self.path = path
        self._db = sqlite3.connect(path, isolation_level=None)
        self._db.executescript(self.SCHEMA)
        self._db.execute("BEGIN")
        self._db.execute("INSERT INTO schema VALUES (?, ?)", (SQLITE_SCHEMA_VERSION, ROS_DISTRO))
        self._types: set[str] = set()
        self._topics = 0

    def add_topic(self, topic: str, msgtype: str, qos: TopicQos) -> int:
        store = typestore()
        digest = store.hash_rihs01(msgtype)
        if msgtype not in self._types:
            msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
            self._db.execute("INSERT INTO message_definitions (topic_type, encoding, encoded_message_definition, "
                             "type_description_hash) VALUES (?, ?, ?, ?)", (msgtype, "ros2msg", msgdef, digest))
            self._types.add(msgtype)
        self._topics += 1
        self._db.execute("INSERT INTO topics VALUES (?, ?, ?, ?, ?, ?)",
                         (self._topics, topic, msgtype, "cdr", _qos_text(qos), digest))
        return self._topics

    def write(self, handle: int, stamp_ns: int, data: bytes) -> None:
        self._db.execute("INSERT INTO messages (topic_id, timestamp, data) VALUES (?, ?, ?)",
                         (handle, stamp_ns, data))

    def close(self, serialized_metadata: str) -> None:
        self._db.execute("INSERT INTO metadata (metadata_version, metadata) VALUES (?, ?)",
                         (METADATA_VERSION, serialized_metadata))
        self._db.execute("COMMIT")
        self._db.close()
        digest = sha256_of(self.path)
        write_durably(self.path.with_name(self.path.name + DIGEST_SUFFIX), f"{digest}  {self.path.name}\n")

    def abort(self) -> None:
        self._db.close()


def sha256_of(path: Path) -> str:
    """The file's SHA-256, as hex."""
    digest = hashlib.sha256()
    with path.open("rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def write_durably(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` and make it reach the disk before returning."""
    with path.open("w") as stream:
        stream.write(text)
        stream.flush()
        os.fsync(stream.fileno())


def fsync_directory(path: Path) -> None:
    """Make a directory's entries (a new or renamed file) reach the disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
