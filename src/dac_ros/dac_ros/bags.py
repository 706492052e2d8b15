"""rosbag2 bags <-> demonstration episodes: writing, checking and reading them, without a ROS graph.

The recorder writes with :class:`EpisodeBagWriter`; the bag tools and the
learner read with :func:`read_episodes` / :func:`load_demonstrations` (through
the pure-Python ``rosbags`` reader), on bags of this project and on bags made by
``ros2 bag record`` alike; :func:`verify_bag` checks one bag thoroughly.

What a bag must hold to yield episodes: one or more topics of type
``dac_msgs/msg/Transition``. Transitions are grouped by (topic, episode_id) and
ordered by step; an episode is *complete* when its steps run 0..T-1 without a
gap and it ended: the last step is terminated or truncated, or an
EpisodeSummary for it is in the bag (an operator stopped it; it then counts as
truncated). Incomplete episodes (a
recording that started or stopped mid-episode) are skipped and counted. A
``dac_msgs/msg/EpisodeSummary`` on the same namespace, when present, gives the
episode's target and success; otherwise success means the last step was a
true termination.

Layout of a recording made by ``demo_recorder`` (one bag per episode, so that a
crash can lose at most the episode in progress)::

    <output_dir>/<session>/
        episode_000000/              a complete rosbag2 bag:
            metadata.yaml                rosbag2 Jazzy's metadata (version 9)
            episode_000000_0.mcap        the data file, named as rosbag2 names it
        episode_000001/
        episode_000002.partial/      an episode in progress, or one cut short by a crash: ignored

An episode bag is written under ``<name>.partial`` and renamed to ``<name>``
only after its data file and metadata.yaml are complete and on disk, so every
bag without the suffix is whole. While it is being written its writer holds a
lock on the ``.partial`` folder, so :func:`remove_partial_bags` can tell a
crash's leftovers from an episode being recorded.

Checksums, so that damage is detected instead of read as data:

* mcap (the default): the file stores every CRC the MCAP format has (each
  chunk, the data section, the summary; see :mod:`dac_ros.mcap_file`), so any
  MCAP reader (the ``mcap`` library, Foxglove, ``mcap doctor``) can check it
  too; bags from ``ros2 bag record`` carry chunk and summary CRCs, also checked.
* sqlite3: SQLite stores no checksum, so the writer puts the file's SHA-256
  next to it, ``<data file>.sha256``, in ``sha256sum`` format
  (``sha256sum -c episode_000000_0.db3.sha256`` checks it by hand).

Every read (:func:`read_bag`, hence :func:`read_episodes` and
:func:`load_demonstrations`) checks them first and refuses a damaged bag with
a one-line :class:`BagError` naming the file.
"""
from __future__ import annotations

import fcntl
import functools
import glob
import hashlib
import os
import shutil
import sqlite3
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import yaml

from dac_ros.mcap_file import McapWriter, check_mcap

TRANSITION_TYPE = "dac_msgs/msg/Transition"
SUMMARY_TYPE = "dac_msgs/msg/EpisodeSummary"
PARTIAL_SUFFIX = ".partial"
STORAGES = ("mcap", "sqlite3")
DATA_SUFFIX = {"mcap": ".mcap", "sqlite3": ".db3"}
DIGEST_SUFFIX = ".sha256"
ROS_DISTRO = "jazzy"
METADATA_VERSION = 9          # rosbag2 Jazzy's metadata.yaml version
SQLITE_SCHEMA_VERSION = 4     # rosbag2 Jazzy's sqlite3 storage schema
INFINITE_NS = 2**63 - 1       # rmw's "infinite" duration, written by rosbag2 as sec 9223372036, nsec 854775807


class BagError(Exception):
    """A bag could not be read or written; the message names the file and the problem."""


# --------------------------------------------------------------------------- types


def dac_msgs_definitions() -> dict[str, str]:
    """``{"dac_msgs/msg/Name": msg text}`` for every dac_msgs message, from the installed package.

    Looked up through the ament index only (the ``dac_msgs`` the nodes use),
    never in a source tree, so bags describe the interfaces that were built.
    """
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        raise BagError("cannot look up dac_msgs: ament_index_python is not installed "
                       "(source tools/env.sh, or a ROS 2 setup file)") from None
    try:
        directory = Path(get_package_share_directory("dac_msgs")) / "msg"
    except (PackageNotFoundError, ValueError):
        raise BagError("dac_msgs is not installed where the ament index looks (AMENT_PREFIX_PATH): "
                       "build the workspace and source install/setup.sh (here: tools/env.sh)") from None
    files = sorted(directory.glob("*.msg"))
    if not files:
        raise BagError(f"{directory}: the installed dac_msgs has no .msg files; rebuild the workspace")
    return {f"dac_msgs/msg/{f.stem}": f.read_text() for f in files}


@functools.lru_cache(maxsize=1)
def typestore():
    """A rosbags typestore with ROS 2 Jazzy's standard types plus dac_msgs."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in dac_msgs_definitions().items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


# --------------------------------------------------------------------------- names


def safe_name(name: str, what: str = "name") -> str:
    """Return ``name`` if it is a single safe path component, else raise ValueError.

    Allowed: letters, digits, ``_``, ``-``, ``.``; not empty, not starting with
    ``.``, at most 100 characters. No separators, so a name can never escape
    its parent directory.
    """
    if not name or len(name) > 100 or name.startswith(".") or not all(c.isalnum() or c in "_-." for c in name):
        raise ValueError(f"unsafe {what} {name!r}: use 1-100 letters, digits, '_', '-', '.', not starting with '.'")
    return name


# --------------------------------------------------------------------------- QoS


@dataclass(frozen=True)
class TopicQos:
    """The QoS a topic was offered with, as rosbag2 stores it in ``offered_qos_profiles``.

    The default is ROS 2's default profile (reliable, volatile, keep last 10).
    Durations are in nanoseconds; 0 (rmw's "unspecified") is written as infinite,
    as rosbag2 records a publisher that set none.
    """

    reliability: str = "reliable"        # reliable | best_effort
    durability: str = "volatile"         # volatile | transient_local
    history: str = "keep_last"           # keep_last | keep_all
    depth: int = 10
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    liveliness: str = "automatic"        # automatic | manual_by_topic
    liveliness_lease_duration_ns: int = INFINITE_NS

    @classmethod
    def from_profile(cls, profile: Any) -> TopicQos:
        """From an ``rclpy.qos.QoSProfile`` (or anything with its attribute names).

        ``system_default`` policies are written as what rmw resolves them to (as
        rosbag2 records a publisher's), i.e. this class's defaults.
        """
        def policy(name: str) -> str:
            value = getattr(profile, name).name.lower()
            return getattr(cls, name) if value == "system_default" else value

        def nanoseconds(duration: Any) -> int:
            value = int(getattr(duration, "nanoseconds", 0) or 0)
            return value if value > 0 else INFINITE_NS

        return cls(reliability=policy("reliability"), durability=policy("durability"), history=policy("history"),
                   depth=int(profile.depth), deadline_ns=nanoseconds(profile.deadline),
                   lifespan_ns=nanoseconds(profile.lifespan), liveliness=policy("liveliness"),
                   liveliness_lease_duration_ns=nanoseconds(profile.liveliness_lease_duration))

    def as_metadata(self) -> dict[str, Any]:
        """One entry of rosbag2 Jazzy's ``offered_qos_profiles`` list (metadata version 9)."""
        def duration(ns: int) -> dict[str, int]:
            return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}

        return {"history": self.history, "depth": self.depth, "reliability": self.reliability,
                "durability": self.durability, "deadline": duration(self.deadline_ns),
                "lifespan": duration(self.lifespan_ns), "liveliness": self.liveliness,
                "liveliness_lease_duration": duration(self.liveliness_lease_duration_ns),
                "avoid_ros_namespace_conventions": False}


def _yaml(data: Any) -> str:
    return yaml.dump(data, Dumper=_YAML_DUMPER, sort_keys=False, default_flow_style=False)


def _load_yaml(text: str) -> Any:
    return yaml.load(text, Loader=_YAML_LOADER)


# libyaml's parser when PyYAML has it: the pure-Python one takes ~40 ms for one bag's metadata.
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_YAML_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


# --------------------------------------------------------------------------- writing


@dataclass
class _Topic:
    msgtype: str
    qos: TopicQos
    handle: int          # the storage's channel / topic id
    count: int = 0


class _McapStorage:
    """A rosbag2 mcap data file, written by :class:`dac_ros.mcap_file.McapWriter` (all CRCs stored)."""

    def __init__(self, path: Path):
        self._file = path.open("xb")
        self._mcap = McapWriter(self._file, profile="ros2", library="dac_ros")
        self._schemas: dict[str, int] = {}

    def add_topic(self, topic: str, msgtype: str, qos: TopicQos) -> int:
        store = typestore()
        if msgtype not in self._schemas:
            msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
            self._schemas[msgtype] = self._mcap.add_schema(msgtype, "ros2msg", msgdef.encode())
        return self._mcap.add_channel(topic, self._schemas[msgtype], "cdr", {
            "offered_qos_profiles": _yaml([qos.as_metadata()]).strip(),
            "topic_type_hash": store.hash_rihs01(msgtype)})

    def write(self, handle: int, stamp_ns: int, data: bytes) -> None:
        self._mcap.write(handle, stamp_ns, data)

    def close(self, serialized_metadata: str) -> None:
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": serialized_metadata})
        self._mcap.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()

    def abort(self) -> None:
        self._file.close()


class _Sqlite3Storage:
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
                         (self._topics, topic, msgtype, "cdr", _yaml([qos.as_metadata()]).strip(), digest))
        return self._topics

    def write(self, handle: int, stamp_ns: int, data: bytes) -> None:
        self._db.execute("INSERT INTO messages (topic_id, timestamp, data) VALUES (?, ?, ?)",
                         (handle, stamp_ns, data))

    def close(self, serialized_metadata: str) -> None:
        self._db.execute("INSERT INTO metadata (metadata_version, metadata) VALUES (?, ?)",
                         (METADATA_VERSION, serialized_metadata))
        self._db.execute("COMMIT")
        self._db.close()
        digest = _sha256(self.path)
        _write_durably(self.path.with_name(self.path.name + DIGEST_SUFFIX), f"{digest}  {self.path.name}\n")

    def abort(self) -> None:
        self._db.close()


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _write_durably(path: Path, text: str) -> None:
    with path.open("w") as stream:
        stream.write(text)
        stream.flush()
        os.fsync(stream.fileno())


def _fsync_directory(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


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
            self._storage = _McapStorage(data_path) if storage == "mcap" else _Sqlite3Storage(data_path)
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
        self._storage.close(_yaml(information))        # the data file keeps its own copy, as rosbag2's do
        _write_durably(self.partial_path / "metadata.yaml", _yaml({"rosbag2_bagfile_information": information}))
        _fsync_directory(self.partial_path)
        os.rename(self.partial_path, self.path)
        _fsync_directory(self.path.parent)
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


# --------------------------------------------------------------------------- finding bags


def _expand(text: str) -> tuple[list[Path], list[Path]]:
    """The (bags, partial bags) one path or glob names."""
    matches = [Path(p) for p in sorted(glob.glob(os.path.expanduser(text)))] if glob.has_magic(text) \
        else [Path(text).expanduser()]
    bags: list[Path] = []
    partials: list[Path] = []
    for match in matches:
        if match.name.endswith(PARTIAL_SUFFIX) and match.is_dir():
            partials.append(match)
        elif (match / "metadata.yaml").is_file():
            bags.append(match)
        elif match.is_dir():
            bags.extend(sorted(p.parent for p in match.glob("*/metadata.yaml")))
            partials.extend(sorted(p for p in match.glob(f"*{PARTIAL_SUFFIX}") if p.is_dir()))
        elif match.suffix in (".mcap", ".db3") and (match.parent / "metadata.yaml").is_file():
            bags.append(match.parent)
    return [b for b in bags if not b.name.endswith(PARTIAL_SUFFIX)], partials


def _unique(paths: list[Path]) -> list[Path]:
    return sorted({p.resolve(): p for p in paths}.values(), key=lambda p: str(p))


def scan_paths(paths: Iterable[Path | str]) -> tuple[list[Path], list[Path]]:
    """(bags, partial bags) at ``paths``: bag directories, session directories or globs, sorted.

    Raises BagError naming a path that holds neither.
    """
    bags: list[Path] = []
    partials: list[Path] = []
    for raw in paths:
        found, unfinished = _expand(str(raw))
        if not found and not unfinished:
            raise BagError(f"{raw}: no rosbag2 bag there (a bag is a directory holding metadata.yaml)")
        bags += found
        partials += unfinished
    return _unique(bags), _unique(partials)


def find_bags(paths: Iterable[Path | str]) -> list[Path]:
    """Expand paths and globs into rosbag2 bag directories, sorted, without duplicates.

    A path may be a bag directory (holding ``metadata.yaml``), a directory of
    bags (e.g. a recording session), or a glob of either. Bags with the
    ``.partial`` suffix (in progress or cut short by a crash) are left out.
    Raises BagError naming any path that matches no bag.
    """
    found: list[Path] = []
    for raw in paths:
        bags, _ = _expand(str(raw))
        if not bags:
            raise BagError(f"{raw}: no rosbag2 bag there (a bag is a directory holding metadata.yaml)")
        found.extend(bags)
    return _unique(found)


def partial_bag_in_use(path: Path) -> bool:
    """Whether a ``.partial`` bag is being written now (its writer holds its lock)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def remove_partial_bags(partials: Iterable[Path]) -> tuple[list[Path], list[Path]]:
    """Delete the ``.partial`` bags that no writer holds; returns (removed, left because in use)."""
    removed, in_use = [], []
    for path in partials:
        if not path.name.endswith(PARTIAL_SUFFIX):
            raise BagError(f"{path}: not a partial bag (its name does not end in {PARTIAL_SUFFIX}); not removing it")
        if partial_bag_in_use(path):
            in_use.append(path)
            continue
        shutil.rmtree(path)
        removed.append(path)
    return removed, in_use


# --------------------------------------------------------------------------- checksums


def _bag_information(path: Path) -> dict[str, Any]:
    try:
        info = _load_yaml((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        if not isinstance(info, dict):
            raise TypeError("rosbag2_bagfile_information is not a mapping")
    except (OSError, KeyError, TypeError, yaml.YAMLError) as error:
        raise BagError(f"{path / 'metadata.yaml'}: not a rosbag2 metadata file ({error})") from None
    return info


def _custom_data(info: dict[str, Any]) -> dict[str, str]:
    return {str(k): str(v) for k, v in (info.get("custom_data") or {}).items()}


def _data_files(path: Path, info: dict[str, Any]) -> list[Path]:
    names = info.get("relative_file_paths") or [f.get("path") for f in info.get("files") or []]
    return [path / str(name) for name in names if name]


@dataclass
class FileCheck:
    """What the checksums of one data file of a bag say."""

    file: Path
    checksums: list[str]                 # e.g. ["mcap chunk CRCs", ...]; empty: nothing to check against
    problem: str | None                  # None: every stored checksum matches
    embedded_text: str | None = None     # the copy of the bag information inside the file (YAML), if any

    @property
    def embedded_metadata(self) -> dict[str, Any] | None:
        """The copy of the bag information the data file holds, parsed; None if absent or unreadable."""
        try:
            loaded = _load_yaml(self.embedded_text) if self.embedded_text else None
        except yaml.YAMLError:
            return None
        return loaded if isinstance(loaded, dict) else None


def check_files(path: Path | str, info: dict[str, Any] | None = None) -> list[FileCheck]:
    """Check the checksums of every data file of the bag at ``path`` (mcap CRCs, sqlite3 digests).

    ``info``: the bag's metadata.yaml information, if already read.
    """
    path = Path(path)
    info = info if info is not None else _bag_information(path)
    checks = []
    for file in _data_files(path, info):
        if not file.is_file():
            checks.append(FileCheck(file, [], "missing (named in metadata.yaml)"))
        elif file.suffix == ".mcap":
            result = check_mcap(file)
            names = {"chunk": "chunk CRCs", "data": "data section CRC", "summary": "summary CRC"}
            checks.append(FileCheck(file, [f"mcap {names[k]}" for k in sorted(result.checksums)], result.problem,
                                    result.metadata.get("rosbag2", {}).get("serialized_metadata")))
        elif file.suffix == ".db3":
            checks.append(_check_db3(file))
        else:
            checks.append(FileCheck(file, [], None))      # e.g. a compressed .mcap.zstd: nothing to check
    return checks


def _check_db3(file: Path) -> FileCheck:
    sidecar = file.with_name(file.name + DIGEST_SUFFIX)
    if not sidecar.is_file():
        return FileCheck(file, [], None, _db3_metadata(file))
    try:
        expected = sidecar.read_text().split()[0]
    except (OSError, IndexError):
        return FileCheck(file, ["SHA-256 digest"], f"its digest file {sidecar.name} is unreadable")
    if _sha256(file) != expected:
        return FileCheck(file, ["SHA-256 digest"], f"does not match its SHA-256 digest ({sidecar.name})")
    return FileCheck(file, ["SHA-256 digest"], None, _db3_metadata(file))


def _db3_metadata(file: Path) -> str | None:
    """The bag information a rosbag2 sqlite3 file keeps in its metadata table (schema 4+), if any."""
    try:
        db = sqlite3.connect(f"file:{file}?mode=ro", uri=True)
        try:
            row = db.execute("SELECT metadata FROM metadata ORDER BY id DESC LIMIT 1").fetchone()
        finally:
            db.close()
    except sqlite3.Error:
        return None
    return str(row[0]) if row else None


def _refuse_damaged(path: Path, info: dict[str, Any]) -> list[str]:
    """Raise BagError for the first data file of ``path`` whose checksum fails; return the checksums found."""
    found = []
    for check in check_files(path, info):
        if check.problem is not None:
            raise BagError(f"{check.file}: {check.problem}; not reading this bag")
        found += check.checksums
    return sorted(set(found))


# --------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class RecordedEpisode:
    """One complete episode read from a bag. Arrays are float32; T is the episode length."""

    bag: Path
    topic: str                       # the Transition topic it was recorded from
    episode_id: int
    task: str
    observations: np.ndarray         # (T, obs_dim)
    actions: np.ndarray              # (T, act_dim)
    next_observations: np.ndarray    # (T, obs_dim)
    rewards: np.ndarray              # (T,)
    terminated: bool                 # the last step reached a true terminal state
    truncated: bool                  # the last step hit the time limit
    success: bool
    target: int                      # -1 when unknown
    metadata: dict[str, str] = field(default_factory=dict)

    @property
    def length(self) -> int:
        return int(self.observations.shape[0])

    def as_dict(self) -> dict:
        """The episode in the same dict form the simulator's scripted experts produce."""
        return {
            "observations": self.observations, "actions": self.actions,
            "next_observations": self.next_observations, "rewards": self.rewards,
            "terminated": self.terminated, "truncated": self.truncated,
            "success": self.success, "target": self.target,
        }


@dataclass
class BagContents:
    """What one bag holds: its episodes and what was skipped."""

    path: Path
    storage: str
    topics: dict[str, tuple[str, int]]        # topic -> (msgtype, message count)
    duration_s: float
    metadata: dict[str, str]
    episodes: list[RecordedEpisode]
    incomplete_episodes: int
    checksums: list[str] = field(default_factory=list)   # what the data files were checked against


@dataclass
class _Messages:
    topics: dict[str, tuple[str, int]]
    duration_s: float
    transitions: dict[tuple[str, int], list]      # (topic, episode_id) -> Transition messages, by step
    summaries: dict[tuple[str, int], Any]         # (namespace, episode_id) -> EpisodeSummary


def _namespace(topic: str) -> str:
    return topic.rsplit("/", 1)[0]


def _read_messages(path: Path) -> _Messages:
    from rosbags.highlevel import AnyReader

    transitions: dict[tuple[str, int], list] = {}
    summaries: dict[tuple[str, int], Any] = {}
    try:
        with AnyReader([path], default_typestore=typestore()) as reader:
            topics = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
            duration_s = reader.duration * 1e-9 if reader.message_count else 0.0
            wanted = [c for c in reader.connections if c.msgtype in (TRANSITION_TYPE, SUMMARY_TYPE)]
            # An empty connection list would mean "every connection" to rosbags.
            for connection, _, raw in reader.messages(connections=wanted) if wanted else ():
                msg = reader.deserialize(raw, connection.msgtype)
                if connection.msgtype == TRANSITION_TYPE:
                    transitions.setdefault((connection.topic, int(msg.episode_id)), []).append(msg)
                else:
                    summaries[(_namespace(connection.topic), int(msg.episode_id))] = msg
    except Exception as error:  # noqa: BLE001 - rosbags raises many types; name the file
        raise BagError(f"{path}: cannot read the bag ({type(error).__name__}: {error})") from None
    for msgs in transitions.values():
        msgs.sort(key=lambda m: m.step)
    return _Messages(topics, duration_s, transitions, summaries)


def read_bag(path: Path | str) -> BagContents:
    """Read one bag: its topics and every complete episode in it, after checking its checksums."""
    path = Path(path)
    info = _bag_information(path)
    storage, metadata = str(info.get("storage_identifier", "")), _custom_data(info)
    checksums = _refuse_damaged(path, info)
    messages = _read_messages(path)

    episodes, incomplete = [], 0
    for (topic, episode_id), msgs in sorted(messages.transitions.items()):
        steps = [int(m.step) for m in msgs]
        last = msgs[-1]
        summary = messages.summaries.get((_namespace(topic), episode_id))
        if steps != list(range(len(msgs))) or not (last.terminated or last.truncated or summary is not None):
            incomplete += 1
            continue
        try:
            observations = np.stack([np.asarray(m.observation, dtype=np.float32) for m in msgs])
            actions = np.stack([np.asarray(m.action, dtype=np.float32) for m in msgs])
            next_observations = np.stack([np.asarray(m.next_observation, dtype=np.float32) for m in msgs])
        except ValueError:
            raise BagError(f"{path}: episode {episode_id} on {topic} has observations or actions of varying length") from None
        episodes.append(RecordedEpisode(
            bag=path, topic=topic, episode_id=episode_id, task=str(last.task),
            observations=observations, actions=actions, next_observations=next_observations,
            rewards=np.array([m.reward for m in msgs], dtype=np.float32),
            # Ended without either flag (stopped by an operator, with a summary): a cut, not a terminal state.
            terminated=bool(last.terminated), truncated=not bool(last.terminated),
            success=bool(summary.success) if summary is not None else bool(last.terminated),
            target=int(summary.target) if summary is not None else -1,
            metadata=metadata))
    return BagContents(path=path, storage=storage, topics=messages.topics, duration_s=messages.duration_s,
                       metadata=metadata, episodes=episodes, incomplete_episodes=incomplete, checksums=checksums)


def read_episodes(paths: Iterable[Path | str], task: str | None = None,
                  only_successful: bool = False) -> list[RecordedEpisode]:
    """Every complete episode in the bags at ``paths`` (see :func:`find_bags`), in bag order.

    Args:
        task: keep only episodes of this task (e.g. ``"KukaReach-v0"``); None keeps all.
        only_successful: keep only successful episodes.
    """
    episodes = []
    for bag in find_bags(paths):
        for episode in read_bag(bag).episodes:
            if task is not None and episode.task != task:
                continue
            if only_successful and not episode.success:
                continue
            episodes.append(episode)
    return episodes


def is_recorder_bag(metadata: dict[str, str]) -> bool:
    """Whether a bag's custom data says ``demo_recorder`` wrote it (one episode per bag)."""
    return "operator" in metadata


def _check_layout(episode: RecordedEpisode) -> None:
    """Refuse a demo_recorder bag whose observations follow another version of the simulator's layout.

    Bags without the recorder's metadata (``ros2 bag record``) are taken as they are."""
    if not is_recorder_bag(episode.metadata):
        return
    from dac_kuka_sim.layout import LAYOUT_VERSION

    version = int(episode.metadata.get("observation_layout", 1))
    if version != LAYOUT_VERSION:
        raise BagError(f"{episode.bag}: recorded with observation layout {version}, this dac_kuka_sim uses layout "
                       f"{LAYOUT_VERSION} (observations of another size or meaning: see dac_kuka_sim/layout.py); re-record it")


def load_demonstrations(paths: Sequence[Path | str] | Path | str, task: str,
                        only_successful: bool = True) -> list:
    """Demonstrations from bags as the DAC core's expert episodes.

    Subsampling (every N-th step, random offset per episode, absorbing
    transitions always kept and re-weighted) is not done here: it is the expert
    buffer's job (``dac_ros.core.absorbing.expert_transitions``, driven by the
    agent's configuration), so that it follows one set of rules whatever the
    episodes' source.

    Args:
        paths: bag directories, session directories or globs (see :func:`find_bags`).
        task: the task whose episodes to keep, e.g. ``"KukaReach-v0"``.
        only_successful: drop episodes that did not accomplish the task.
    Returns:
        A list of ``dac_ros.core.episodes.Episode``, in bag order.
    Raises:
        BagError: a path holds no bag, a bag cannot be read or fails its checksum, no
            episode matched, or a demo_recorder bag was recorded with another observation
            layout version.
    """
    from dac_ros.core.episodes import Episode

    if isinstance(paths, (str, Path)):
        paths = [paths]
    recorded = read_episodes(paths, task=task, only_successful=only_successful)
    for r in recorded:
        _check_layout(r)
    if not recorded:
        what = "successful " if only_successful else ""
        raise BagError(f"no complete {what}{task} episodes in {', '.join(map(str, paths))}")
    return [Episode.from_dict(r.as_dict()) for r in recorded]


# --------------------------------------------------------------------------- verifying


def _ranges(values: Iterable[int]) -> str:
    """``1, 3-5, 9`` for [1, 3, 4, 5, 9]."""
    values = sorted(values)
    parts, i = [], 0
    while i < len(values):
        j = i
        while j + 1 < len(values) and values[j + 1] == values[j] + 1:
            j += 1
        parts.append(str(values[i]) if i == j else f"{values[i]}-{values[j]}")
        i = j + 1
    return ", ".join(parts)


def _flag(text: str) -> bool | None:
    lowered = text.strip().lower()
    return True if lowered in ("true", "1", "yes") else False if lowered in ("false", "0", "no") else None


def _episode_problems(label: str, msgs: list, summary: Any, may_start_late: bool, may_stay_open: bool) -> list[str]:
    """What is wrong with one Transition episode (its messages sorted by step)."""
    problems = []
    steps = [int(m.step) for m in msgs]
    if steps[0] != 0 and not may_start_late:
        problems.append(f"{label} starts at step {steps[0]}, not 0")
    repeated = sorted(s for s, n in Counter(steps).items() if n > 1)
    if repeated:
        problems.append(f"{label}: step {_ranges(repeated)} recorded more than once")
    missing = sorted(set(range(steps[0], steps[-1] + 1)) - set(steps))
    if missing:
        problems.append(f"{label}: step {_ranges(missing)} missing")
    early_end = [int(m.step) for m in msgs[:-1] if m.terminated or m.truncated]
    if early_end:
        problems.append(f"{label}: step {_ranges(early_end)} ends the episode, but later steps follow")
    last = msgs[-1]
    if not (last.terminated or last.truncated or summary is not None or may_stay_open):
        problems.append(f"{label} never ends (its last step, {steps[-1]}, is neither terminated nor truncated, "
                        "and no EpisodeSummary)")
    for name in ("observation", "action", "next_observation"):
        sizes = Counter(len(getattr(m, name)) for m in msgs)
        if len(sizes) > 1:
            counts = ", ".join(f"{n} steps of {size}" for size, n in sorted(sizes.items()))
            problems.append(f"{label}: {name} sizes vary ({counts})")
    obs_sizes = {len(m.observation) for m in msgs}
    next_sizes = {len(m.next_observation) for m in msgs}
    if len(obs_sizes) == len(next_sizes) == 1 and obs_sizes != next_sizes:
        problems.append(f"{label}: observations have {obs_sizes.pop()} entries, next observations {next_sizes.pop()}")
    for name in ("observation", "action", "next_observation", "reward"):
        bad = [int(m.step) for m in msgs if not np.all(np.isfinite(np.asarray(getattr(m, name), dtype=np.float64)))]
        if bad:
            problems.append(f"{label}: non-finite {name} (NaN or infinity) at step {_ranges(bad)}")
    if summary is not None:
        if int(summary.length) != len(msgs):
            problems.append(f"{label}: its EpisodeSummary says {int(summary.length)} steps, the bag holds {len(msgs)}")
        if (last.terminated or last.truncated) and bool(summary.success) != bool(last.terminated):
            problems.append(f"{label}: its EpisodeSummary says success={bool(summary.success)}, "
                            f"but its last step says terminated={bool(last.terminated)}")
    return problems


def _recorder_problems(metadata: dict[str, str], key: tuple[str, int], msgs: list, summary: Any) -> list[str]:
    """What in a demo_recorder bag's custom data disagrees with its one episode."""
    problems = []
    topic, episode_id = key
    last = msgs[-1]
    success = bool(summary.success) if summary is not None else bool(last.terminated)
    checks = [("episode_id", episode_id, int), ("length", len(msgs), int), ("success", success, _flag)]
    if summary is not None:
        checks.append(("target", int(summary.target), int))
    if metadata.get("task"):
        checks.append(("task", str(last.task), str))
    for name, actual, parse in checks:
        if name not in metadata:
            continue
        try:
            stated = parse(metadata[name])
        except ValueError:
            stated = None
        if stated != actual:
            problems.append(f"metadata says {name}={metadata[name]}, the bag's episode has {actual}")
    return problems


def verify_bag(path: Path | str) -> list[str]:
    """Every problem found in one bag, each a line of text; an empty list: the bag is good.

    Checks, in order: metadata.yaml is readable; every data file exists and
    matches its checksums (mcap CRCs, sqlite3 SHA-256), and has some (a bag
    without any cannot show damage); metadata.yaml's custom data matches the copy
    inside the data file; then, decoding the Transition episodes: steps 0..T-1
    with no gap and no repeat, nothing after a terminal step, an end (a
    terminal or truncated last step, or an EpisodeSummary), finite numbers,
    one observation and action size per episode, the EpisodeSummary's length
    and success agree with the steps. For ``demo_recorder`` bags also: exactly
    one episode, and the custom data's episode_id, length, success, target and
    task agree with it. In bags from ``ros2 bag record`` the first episode on a
    topic may start late and the last may stay open (the recording cut them).
    """
    path = Path(path)
    try:
        info = _bag_information(path)
        checks = check_files(path, info)
    except BagError as error:
        return [str(error)]
    problems = [f"{c.file.name}: {c.problem}" for c in checks if c.problem is not None]
    if problems:
        return problems                      # damaged data: its content says nothing
    if not checks:
        return ["metadata.yaml names no data file"]
    unchecked = [c.file.name for c in checks if not c.checksums]
    if unchecked:
        problems.append(f"{', '.join(unchecked)}: no checksum stored (no CRC, no digest), so damage would go unseen")
    metadata = _custom_data(info)
    for check in checks:
        if check.embedded_metadata is not None and _custom_data(check.embedded_metadata) != metadata:
            problems.append(f"metadata.yaml's custom_data differs from the copy inside {check.file.name}")

    try:
        messages = _read_messages(path)
    except BagError as error:
        return problems + [str(error).removeprefix(f"{path}: ")]
    by_topic: dict[str, list[int]] = {}
    for topic, episode_id in sorted(messages.transitions):
        by_topic.setdefault(topic, []).append(episode_id)
    recorder = is_recorder_bag(metadata)
    for (topic, episode_id), msgs in sorted(messages.transitions.items()):
        ids = by_topic[topic]
        summary = messages.summaries.get((_namespace(topic), episode_id))
        problems += _episode_problems(f"episode {episode_id} on {topic}", msgs, summary,
                                      may_start_late=not recorder and episode_id == ids[0],
                                      may_stay_open=not recorder and episode_id == ids[-1])
    if recorder:
        keys = sorted(messages.transitions)
        if len(keys) != 1:
            problems.append(f"a demo_recorder bag holds one episode; this one holds {len(keys)}"
                            + (f" ({', '.join(f'{t} episode {e}' for t, e in keys)})" if keys else ""))
        else:
            [key] = keys
            summary = messages.summaries.get((_namespace(key[0]), key[1]))
            problems += _recorder_problems(metadata, key, messages.transitions[key], summary)
    return problems
