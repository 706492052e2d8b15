"""Reading bags: every complete episode in a bag, checked first; demonstrations for the DAC core.

What a bag must hold to yield episodes: one or more topics of type
``dac_msgs/msg/Transition``. Transitions are grouped by (topic, episode_id) and
ordered by step; an episode is *complete* when its steps run 0..T-1 without a
gap and it ended: the last step is terminated or truncated, or an
EpisodeSummary for it is in the bag (an operator stopped it; it then counts as
truncated). Incomplete episodes (a recording that started or stopped
mid-episode) are skipped and counted. A ``dac_msgs/msg/EpisodeSummary`` on the
same namespace, when present, gives the episode's target and success;
otherwise success means the last step was a true termination.

Messages are read with the pure-Python ``rosbags`` reader, after the data
files were checked against their checksums (:func:`dac_ros.bags.checksums.refuse_damaged`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from dac_ros.bags.checksums import custom_data, read_bag_information, refuse_damaged
from dac_ros.bags.paths import find_bags
from dac_ros.bags.types import SUMMARY_TYPE, TRANSITION_TYPE, BagError, typestore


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
class BagMessages:
    """A bag's topics and its decoded episode messages (Transitions and EpisodeSummaries)."""

    topics: dict[str, tuple[str, int]]
    duration_s: float
    transitions: dict[tuple[str, int], list]      # (topic, episode_id) -> Transition messages, by step
    summaries: dict[tuple[str, int], Any]         # (namespace, episode_id) -> EpisodeSummary


def namespace_of(topic: str) -> str:
    """``/sim`` for ``/sim/transition``: Transitions and EpisodeSummaries of one source share it."""
    return topic.rsplit("/", 1)[0]


def read_messages(path: Path) -> BagMessages:
    """Decode the bag's Transition and EpisodeSummary messages (no checksum check: callers do that first)."""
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
                    summaries[(namespace_of(connection.topic), int(msg.episode_id))] = msg
    except Exception as error:  # noqa: BLE001 - rosbags raises many types; name the file
        raise BagError(f"{path}: cannot read the bag ({type(error).__name__}: {error})") from None
    for msgs in transitions.values():
        msgs.sort(key=lambda m: m.step)
    return BagMessages(topics, duration_s, transitions, summaries)


def read_bag(path: Path | str) -> BagContents:
    """Read one bag: its topics and every complete episode in it, after checking its checksums."""
    path = Path(path)
    info = read_bag_information(path)
    storage, metadata = str(info.get("storage_identifier", "")), custom_data(info)
    checksums = refuse_damaged(path, info)
    messages = read_messages(path)

    episodes, incomplete = [], 0
    for (topic, episode_id), msgs in sorted(messages.transitions.items()):
        steps = [int(m.step) for m in msgs]
        last = msgs[-1]
        summary = messages.summaries.get((namespace_of(topic), episode_id))
        if steps != list(range(len(msgs))) or not (last.terminated or last.truncated or summary is not None):
            incomplete += 1
            continue
        try:
            observations = np.stack([np.asarray(m.observation, dtype=np.float32) for m in msgs])
            actions = np.stack([np.asarray(m.action, dtype=np.float32) for m in msgs])
            next_observations = np.stack([np.asarray(m.next_observation, dtype=np.float32) for m in msgs])
        except ValueError:
            raise BagError(f"{path}: episode {episode_id} on {topic} has observations or actions "
                           "of varying length") from None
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
                       f"{LAYOUT_VERSION} (observations of another size or meaning: see dac_kuka_sim/layout.py); "
                       "re-record it")


def read_demonstrations(paths: Sequence[Path | str] | Path | str, task: str,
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
