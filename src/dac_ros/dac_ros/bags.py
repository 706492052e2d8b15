"""rosbag2 bags <-> demonstration episodes, with the pure-Python ``rosbags`` library.

No ROS graph is needed: the recorder writes with :class:`EpisodeBagWriter`, and
the bag tools and the learner read with :func:`read_episodes` /
:func:`load_demonstrations`, on bags of this project and on bags made by
``ros2 bag record`` alike.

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
        episode_000000/        a complete rosbag2 bag (metadata.yaml + .mcap or .db3)
        episode_000001/
        episode_000002.partial/  an episode in progress, or one cut short by a crash: ignored

An episode bag is written under ``<name>.partial`` and renamed to ``<name>``
only after its writer closed cleanly, so every bag without the suffix is whole.
"""
from __future__ import annotations

import functools
import glob
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import yaml

TRANSITION_TYPE = "dac_msgs/msg/Transition"
SUMMARY_TYPE = "dac_msgs/msg/EpisodeSummary"
PARTIAL_SUFFIX = ".partial"
STORAGES = ("mcap", "sqlite3")


class BagError(Exception):
    """A bag could not be read or written; the message names the file and the problem."""


# --------------------------------------------------------------------------- types


def dac_msgs_definitions() -> dict[str, str]:
    """``{"dac_msgs/msg/Name": msg text}`` for every dac_msgs message.

    Looked up through the ament index (an installed workspace), else in the
    source tree next to this package.
    """
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory("dac_msgs")) / "msg")
    except Exception:  # noqa: BLE001 - ament index absent or package not installed
        pass
    candidates.append(Path(__file__).resolve().parents[2] / "dac_msgs" / "msg")
    for directory in candidates:
        files = sorted(directory.glob("*.msg"))
        if files:
            return {f"dac_msgs/msg/{f.stem}": f.read_text() for f in files}
    raise BagError(f"cannot find the dac_msgs .msg files (looked in {', '.join(map(str, candidates))})")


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


# --------------------------------------------------------------------------- writing


class EpisodeBagWriter:
    """Writes one episode into its own rosbag2 bag, made visible atomically on close.

    Messages are written as serialized CDR bytes (what an rclpy ``raw=True``
    subscription delivers, or ``rclpy.serialization.serialize_message``), so
    nothing is decoded and re-encoded on the way into the bag.
    """

    def __init__(self, path: Path | str, storage: str = "mcap"):
        from rosbags.rosbag2 import StoragePlugin, Writer

        if storage not in STORAGES:
            raise ValueError(f"unknown bag storage {storage!r}; choose one of {STORAGES}")
        self.path = Path(path)
        self.partial_path = self.path.with_name(self.path.name + PARTIAL_SUFFIX)
        if self.path.exists() or self.partial_path.exists():
            raise BagError(f"{self.path}: a bag of that name already exists; refusing to overwrite it")
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = Writer(self.partial_path, version=9, storage_plugin=plugin)
        self._writer.open()
        self._connections: dict[str, object] = {}
        self.message_count = 0

    def write(self, topic: str, msgtype: str, stamp_ns: int, cdr: bytes | memoryview) -> None:
        """Append one serialized message on ``topic`` (of ROS type ``msgtype``, e.g. ``std_msgs/msg/Bool``)."""
        connection = self._connections.get(topic)
        if connection is None:
            connection = self._writer.add_connection(topic, msgtype, typestore=typestore())
            self._connections[topic] = connection
        elif connection.msgtype != msgtype:
            raise BagError(f"{self.path}: topic {topic} already holds {connection.msgtype}, not {msgtype}")
        self._writer.write(connection, int(stamp_ns), bytes(cdr))
        self.message_count += 1

    def close(self, metadata: dict[str, object] | None = None) -> Path:
        """Store ``metadata`` as the bag's custom data, close it and rename it into place."""
        for key, value in (metadata or {}).items():
            self._writer.set_custom_data(str(key), str(value))
        self._writer.close()
        os.rename(self.partial_path, self.path)
        return self.path

    def discard(self) -> None:
        """Drop the episode: close the writer and delete what was written."""
        try:
            self._writer.close()
        except Exception:  # noqa: BLE001 - the bag is being deleted anyway
            pass
        shutil.rmtree(self.partial_path, ignore_errors=True)


def next_episode_index(session_dir: Path) -> int:
    """The first episode index not used in ``session_dir`` by a bag or a partial bag."""
    used = [-1]
    for entry in session_dir.glob("episode_*") if session_dir.is_dir() else []:
        stem = entry.name.removesuffix(PARTIAL_SUFFIX).removeprefix("episode_")
        if stem.isdigit():
            used.append(int(stem))
    return max(used) + 1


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


def find_bags(paths: Iterable[Path | str]) -> list[Path]:
    """Expand paths and globs into rosbag2 bag directories, sorted, without duplicates.

    A path may be a bag directory (holding ``metadata.yaml``), a directory of
    bags (e.g. a recording session), or a glob of either. Bags with the
    ``.partial`` suffix (in progress or cut short by a crash) are left out.
    Raises BagError naming any path that matches no bag.
    """
    found: list[Path] = []
    for raw in paths:
        text = str(raw)
        matches = [Path(p) for p in sorted(glob.glob(os.path.expanduser(text)))] if glob.has_magic(text) else [Path(text).expanduser()]
        bags: list[Path] = []
        for match in matches:
            if (match / "metadata.yaml").is_file():
                bags.append(match)
            elif match.is_dir():
                bags.extend(sorted(p.parent for p in match.glob("*/metadata.yaml")))
            elif match.suffix in (".mcap", ".db3") and (match.parent / "metadata.yaml").is_file():
                bags.append(match.parent)
        bags = [b for b in bags if not b.name.endswith(PARTIAL_SUFFIX)]
        if not bags:
            raise BagError(f"{text}: no rosbag2 bag there (a bag is a directory holding metadata.yaml)")
        found.extend(bags)
    unique = sorted({b.resolve(): b for b in found}.values(), key=lambda b: str(b))
    return unique


def _bag_metadata(path: Path) -> tuple[str, dict[str, str]]:
    try:
        info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except (OSError, KeyError, TypeError, yaml.YAMLError) as error:
        raise BagError(f"{path / 'metadata.yaml'}: not a rosbag2 metadata file ({error})") from None
    custom = info.get("custom_data") or {}
    return str(info.get("storage_identifier", "")), {str(k): str(v) for k, v in custom.items()}


def _namespace(topic: str) -> str:
    return topic.rsplit("/", 1)[0]


def read_bag(path: Path | str) -> BagContents:
    """Read one bag: its topics and every complete episode in it."""
    from rosbags.highlevel import AnyReader

    path = Path(path)
    storage, metadata = _bag_metadata(path)
    transitions: dict[tuple[str, int], list] = {}
    summaries: dict[tuple[str, int], object] = {}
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

    episodes, incomplete = [], 0
    for (topic, episode_id), msgs in sorted(transitions.items()):
        msgs.sort(key=lambda m: m.step)
        steps = [int(m.step) for m in msgs]
        last = msgs[-1]
        if steps != list(range(len(msgs))) or not (last.terminated or last.truncated):
            incomplete += 1
            continue
        try:
            observations = np.stack([np.asarray(m.observation, dtype=np.float32) for m in msgs])
            actions = np.stack([np.asarray(m.action, dtype=np.float32) for m in msgs])
            next_observations = np.stack([np.asarray(m.next_observation, dtype=np.float32) for m in msgs])
        except ValueError:
            raise BagError(f"{path}: episode {episode_id} on {topic} has observations or actions of varying length") from None
        summary = summaries.get((_namespace(topic), episode_id))
        episodes.append(RecordedEpisode(
            bag=path, topic=topic, episode_id=episode_id, task=str(last.task),
            observations=observations, actions=actions, next_observations=next_observations,
            rewards=np.array([m.reward for m in msgs], dtype=np.float32),
            # Ended without either flag (stopped by an operator, with a summary): a cut, not a terminal state.
            terminated=bool(last.terminated), truncated=not bool(last.terminated),
            success=bool(summary.success) if summary is not None else bool(last.terminated),
            target=int(summary.target) if summary is not None else -1,
            metadata=metadata))
    return BagContents(path=path, storage=storage, topics=topics, duration_s=duration_s, metadata=metadata,
                       episodes=episodes, incomplete_episodes=incomplete)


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


def _check_layout(episode: RecordedEpisode) -> None:
    """Refuse a demo_recorder bag whose observations follow another version of the simulator's layout.

    Bags without the recorder's metadata (``ros2 bag record``) are taken as they are."""
    if "operator" not in episode.metadata:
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
        BagError: a path holds no bag, a bag cannot be read, no episode matched, or a
            demo_recorder bag was recorded with another observation layout version.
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
